// SPDX-License-Identifier: BSD-3-Clause
// vmpp — incremental 3-DOF least-squares plane fitter with exact first-order covariance
// (VoxelMap++ eq. 4–8, DESIGN §4), O(1) per point, no stored points, exactly mergeable.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "vmpp/core/plane.hpp"
#include "vmpp/core/types.hpp"

namespace vmpp {

/// Settings of PlaneAccumulator::fit.
template <typename Scalar>
struct PlaneFitSettings {
  /// Fewest points that give a fit (at least 3, which is also the minimum accepted).
  std::size_t min_points = 3;
  /// Planarity: the fit is flagged `planar` when the smallest eigenvalue of the point covariance
  /// (scatter/N, m²) is at most this. 0.0025 m² (5 cm RMS thickness) suits 0.5 m voxels: a uniformly
  /// filled 0.5 m cube gives ~0.021; peers use 0.01 for 3 m voxels.
  Scalar planarity_max_min_eigenvalue_m2 = Scalar(0.0025);
  /// Planarity also needs in-plane extent: λ_mid ≥ ratio·λ_min. A voxel whose plane only clips a
  /// corner (a sliver as thin in-plane as it is thick) gives a fit the eq. 8 covariance cannot
  /// describe. 0 disables the condition (the paper's planarity test).
  Scalar planarity_min_mid_to_min_ratio = Scalar(0);
  /// Degeneracy: the set is treated as collinear/coincident when λ_mid ≤ ratio·λ_max (and when the
  /// projected 2x2 normal matrix is as close to singular). Default 1000·ε of the scalar type.
  Scalar degenerate_eigenvalue_ratio = Scalar(1000) * std::numeric_limits<Scalar>::epsilon();
  /// Remove the errors-in-variables bias of the w-on-(u, v) regression: noise in u and v attenuates
  /// the slopes by ~σ²/var(u) (at 45° with 2 cm noise on a 0.5 m patch the slope bias is about one
  /// standard deviation, and the eq. 8 covariance is then inconsistent: NEES ≈ 3.8 instead of 3).
  /// The expected noise scatter (1 − 1/N)·Σᵢ Σ_pᵢ, which the accumulator already holds, is
  /// subtracted from the scatter before solving (corrected least squares). eq. 8 keeps its form with
  /// the corrected normal matrix. Applied only while the noise removes at most 3/4 of the
  /// determinant of the (u, v) scatter (noise ≪ spread); otherwise the plain fit is returned and
  /// PlaneFit::noise_compensated is false. false gives the paper's plain least squares.
  bool compensate_noise_bias = true;
  /// A fit whose slope variance (of a or b) exceeds this is rejected as ill-determined: σ = 1 is a
  /// 45° uncertainty of the normal. Such fits come from nearly collinear points (a few returns down
  /// a pole), where the eq. 8 covariance reaches 1e11 and residual variances computed from it lose
  /// every digit, down to negative values.
  Scalar max_slope_variance = Scalar(1);
  /// Excess scatter: the fit tests whether its points scatter about the plane more than their noise
  /// explains, T = n̂ᵀSn̂ / ((W − 3)/W · n̂ᵀ(Σᵢ wᵢΣ_pᵢ)n̂) ~ χ²_{W−3}/(W − 3) for points on a plane (S the
  /// scatter, W = Σwᵢ, three parameters fitted). A 0.5 m voxel across an edge holds two faces that
  /// pass the planarity test (an L of 20 cm legs has λ_min ≈ (4 cm)²) and gives a plane up to 45°
  /// off both: with 2 cm noise, T ≈ 4. When T is beyond the test, the plane carries
  /// σ_e² = n̂ᵀSn̂/(W − 3) − n̂ᵀ(Σᵢ wᵢΣ_pᵢ)n̂/W, the unexplained mean square (Plane::excessScatterVariance),
  /// which every residual against it adds to its variance; otherwise σ_e² = 0. In a simulated room
  /// whose faces meet in the middle of voxels, the pose NEES of a rigid alignment is 7.37 for 6
  /// without it (scan points within 0.3 m of an edge off by 1.4–2.3× their stated variance) and
  /// 6.21 with it (300 trials, `ctest -R excess`). false: σ_e² = 0 always
  /// (VoxelMap++'s model, where a residual's variance comes from the plane's parameters and the
  /// point alone).
  bool count_excess_scatter = true;
  /// The test's one-sided threshold in standard deviations of the Wilson–Hilferty normal
  /// approximation of χ²_{W−3}/(W − 3) (within 1 % of the exact quantile from 1 degree of freedom
  /// up at this level): 2.33 ≈ 99 %, so a plane within its noise carries σ_e² in about one fit of
  /// a hundred. 0 counts any positive excess.
  Scalar excess_scatter_sigma = Scalar(2.33);

  /// Throws std::invalid_argument naming the offending field.
  void validate() const {
    if (min_points < 3)
      throw std::invalid_argument("vmpp::PlaneFitSettings::min_points must be >= 3, got " +
                                  std::to_string(min_points));
    if (!std::isfinite(planarity_max_min_eigenvalue_m2) || planarity_max_min_eigenvalue_m2 <= Scalar(0))
      throw std::invalid_argument("vmpp::PlaneFitSettings::planarity_max_min_eigenvalue_m2 must be finite and > 0");
    if (!std::isfinite(planarity_min_mid_to_min_ratio) || planarity_min_mid_to_min_ratio < Scalar(0))
      throw std::invalid_argument("vmpp::PlaneFitSettings::planarity_min_mid_to_min_ratio must be finite and >= 0");
    if (!std::isfinite(degenerate_eigenvalue_ratio) || degenerate_eigenvalue_ratio <= Scalar(0) ||
        degenerate_eigenvalue_ratio >= Scalar(1))
      throw std::invalid_argument("vmpp::PlaneFitSettings::degenerate_eigenvalue_ratio must be in (0, 1)");
    if (!std::isfinite(max_slope_variance) || !(max_slope_variance > Scalar(0)))
      throw std::invalid_argument("vmpp::PlaneFitSettings::max_slope_variance must be finite and > 0");
    if (!std::isfinite(excess_scatter_sigma) || excess_scatter_sigma < Scalar(0))
      throw std::invalid_argument("vmpp::PlaneFitSettings::excess_scatter_sigma must be finite and >= 0");
  }
};

/// Result of a plane fit.
template <typename Scalar>
struct PlaneFit {
  /// The least-squares plane anchored at the centroid of the points (δ ≈ 0), with the covariance of
  /// eq. 8 propagated from every point's covariance.
  Plane<Scalar> plane;
  /// Eigenvalues of the point covariance scatter/N, ascending, m².
  Vec3<Scalar> eigenvalues = Vec3<Scalar>::Zero();
  /// Unit eigenvector of the smallest eigenvalue (the total-least-squares normal).
  Vec3<Scalar> pca_normal = Vec3<Scalar>::UnitZ();
  /// A = Σ qᵢqᵢᵀ at the plane anchor, (u, v, 1) order (eq. 6); needed for ∂n/∂pᵢ.
  Mat3<Scalar> normal_matrix = Mat3<Scalar>::Identity();
  std::uint64_t num_points = 0;
  /// λ_min ≤ settings.planarity_max_min_eigenvalue_m2.
  bool planar = false;
  /// Whether the errors-in-variables compensation was applied (PlaneFitSettings::compensate_noise_bias).
  bool noise_compensated = false;
  /// T = n̂ᵀSn̂ / ((W − 3)/W · n̂ᵀ(Σᵢ wᵢΣ_pᵢ)n̂), the points' scatter along the normal over what their
  /// noise explains (≈ 1 for points on a plane; PlaneFitSettings::count_excess_scatter); 0 with three
  /// points or fewer, or without noise.
  Scalar misfit = Scalar(0);
};

/// Incremental least-squares plane fitter (add → fit), the estimator of every voxel and father.
///
/// Holds the centred moments (count, mean, scatter) of the points — which serve any main axis, the
/// PCA planarity test and exact merging (Chan's parallel formula) — plus the 60 moments
/// Σᵢ Σ_pᵢ[j,k]·p̃ᵢp̃ᵢᵀ (p̃ = (x, y, z, 1) relative to the accumulator anchor) that make the
/// covariance of eq. 8 an exact function of sums: O(1) work per added point, no stored points.
///
/// Coordinates are kept relative to an anchor (given, or the first accepted point), so points 10 km
/// from the origin lose no precision. With Scalar = float the point count stops being exact in the
/// arithmetic beyond 2²⁴ ≈ 1.7·10⁷ points (and the Welford mean update stalls): use double for
/// accumulators that may collect more, e.g. the father of a very large merged floor.
/// Not thread-safe for concurrent writes; const members may be called concurrently.
template <typename Scalar>
class PlaneAccumulator {
 public:
  using Vector3 = Vec3<Scalar>;
  using Matrix3 = Mat3<Scalar>;
  using Matrix4 = Mat4<Scalar>;
  using MomentMatrix = Eigen::Matrix<Scalar, 10, 6>;

  /// Empty; the anchor becomes the first accepted point.
  PlaneAccumulator() = default;
  /// Empty, anchored at `anchor` (e.g. a voxel centre).
  explicit PlaneAccumulator(const Vector3& anchor) : anchor_(anchor), anchored_(anchor.allFinite()) {}

  /// Adds a world point with its world covariance (m²; the upper triangle is read) and a weight
  /// w in (0, 1] (default 1): the fit is then the weighted least-squares plane (Σᵢ wᵢ·residualᵢ²
  /// minimised). Weights are for one point split into shares (weights summing to 1) between
  /// several accumulators, as VoxelMap's face margin does: the union of all the shares (merge)
  /// is exactly the accumulator of the whole point, fit and eq. 8 covariance alike. The covariance
  /// counts each share's noise as wᵢ·Σ_pᵢ: exact for a point whose shares all meet (they carry one
  /// noise), and conservative where a share is alone (its own contribution is wᵢ²·Σ_pᵢ).
  /// Returns false, leaving the accumulator unchanged, when the point
  /// or covariance is not finite, the covariance has a negative variance or a correlation beyond
  /// ±1, a magnitude is beyond detail::maxMagnitude relative to the anchor, or w is outside (0, 1].
  bool add(const Vector3& p_world, const Matrix3& cov_world, Scalar w = Scalar(1)) {
    if (!p_world.allFinite() || !cov_world.allFinite()) return false;
    if (!(w > Scalar(0) && w <= Scalar(1))) return false;
    // Relative to the anchor; the first point of an unanchored accumulator becomes the anchor.
    Vector3 r = Vector3::Zero();
    if (anchored_) r = p_world - anchor_;
    const Scalar lim = detail::maxMagnitude<Scalar>();
    if (!(r.cwiseAbs().maxCoeff() <= lim) || !(cov_world.cwiseAbs().maxCoeff() <= lim)) return false;
    const Scalar c00 = cov_world(0, 0), c01 = cov_world(0, 1), c02 = cov_world(0, 2);
    const Scalar c11 = cov_world(1, 1), c12 = cov_world(1, 2), c22 = cov_world(2, 2);
    if (c00 < Scalar(0) || c11 < Scalar(0) || c22 < Scalar(0)) return false;
    constexpr Scalar kCorrSlack = Scalar(1.001);
    if (c01 * c01 > kCorrSlack * c00 * c11 || c02 * c02 > kCorrSlack * c00 * c22 ||
        c12 * c12 > kCorrSlack * c11 * c22)
      return false;

    if (!anchored_) {
      anchor_ = p_world;
      anchored_ = true;
    }
    ++count_;
    Eigen::Matrix<Scalar, 6, 1> s;
    s << c00, c01, c02, c11, c12, c22;
    const Vector3 d = r - mean_;
    if (w == Scalar(1)) {
      // Welford update of mean and scatter (relative to the anchor); W − 1 → W.
      const Scalar n = weight();
      mean_ += d / n;
      scatter_.noalias() += ((n - Scalar(1)) / n) * (d * d.transpose());
    } else {
      // West's weighted update: W → W + w, mean += (w/W′)·d, scatter += (w·W/W′)·d·dᵀ.
      const Scalar w_before = weight() - Scalar(1);
      shed_ += Scalar(1) - w;
      const Scalar n = w_before + w;
      mean_ += d * (w / n);
      scatter_.noalias() += (w * w_before / n) * (d * d.transpose());
      // Σᵢ wᵢ(1 − wᵢ)·Σ_pᵢ: the moments' Σᵢ wᵢ·Σ_pᵢ less this is Σᵢ wᵢ²·Σ_pᵢ (noise compensation).
      shed_cov_ += (w * (Scalar(1) - w)) * s;
      s *= w;
    }
    // Eq. 8 moments: C += m(p̃)·(w·s(Σ))ᵀ, one column at a time (GCC -O3 vectorises the
    // outer-product expression poorly for float: 25 ns against 18 ns per add, measured).
    Eigen::Matrix<Scalar, 10, 1> m;
    m << r.x() * r.x(), r.x() * r.y(), r.x() * r.z(), r.y() * r.y(), r.y() * r.z(), r.z() * r.z(), r.x(), r.y(),
        r.z(), Scalar(1);
    for (int j = 0; j < 6; ++j) cov_moments_.col(j) += s(j) * m;
    return true;
  }

  /// Adds every point of `other` exactly (Chan's parallel formula for mean and scatter, an exact
  /// anchor shift of the eq. 8 moments): the result equals accumulating the union.
  /// Returns false, leaving this unchanged, if the anchors are too far apart to combine.
  bool merge(const PlaneAccumulator& other) {
    if (other.count_ == 0) return true;
    if (!anchored_) {
      *this = other;
      return true;
    }
    const Vector3 delta = other.anchor_ - anchor_;  // other-relative → this-relative: r + delta
    if (!(delta.cwiseAbs().maxCoeff() <= detail::maxMagnitude<Scalar>())) return false;
    const Scalar na = weight();
    const Scalar nb = other.weight();
    const Scalar nt = na + nb;
    const Vector3 dmu = (other.mean_ + delta) - mean_;
    mean_ += dmu * (nb / nt);
    scatter_ += other.scatter_ + (na * nb / nt) * (dmu * dmu.transpose());
    cov_moments_.noalias() += shiftMatrix(delta) * other.cov_moments_;
    count_ += other.count_;
    shed_ += other.shed_;
    shed_cov_ += other.shed_cov_;
    return true;
  }

  /// Everything the accumulator holds, for serialisation (VoxelMap save/load).
  struct RawState {
    Vector3 anchor = Vector3::Zero();
    Vector3 mean = Vector3::Zero();  ///< relative to the anchor
    Matrix3 scatter = Matrix3::Zero();
    MomentMatrix cov_moments = MomentMatrix::Zero();
    std::uint64_t count = 0;
    bool anchored = false;
    Scalar shed = Scalar(0);  ///< Σᵢ (1 − wᵢ): the weight sum is count − shed
    /// Σᵢ wᵢ(1 − wᵢ)·Σ_pᵢ (xx xy xz yy yz zz)
    Eigen::Matrix<Scalar, 6, 1> shed_cov = Eigen::Matrix<Scalar, 6, 1>::Zero();
  };
  RawState rawState() const {
    return RawState{anchor_, mean_, scatter_, cov_moments_, count_, anchored_, shed_, shed_cov_};
  }
  /// Rebuilds an accumulator from a RawState; empty when the state is not one add() could produce
  /// (non-finite values, an asymmetric or negative scatter diagonal, points without an anchor).
  static std::optional<PlaneAccumulator> fromRawState(const RawState& r) {
    if (!r.anchor.allFinite() || !r.mean.allFinite() || !r.scatter.allFinite() || !r.cov_moments.allFinite())
      return std::nullopt;
    if (r.count > 0 && !r.anchored) return std::nullopt;
    // The incremental update keeps the scatter symmetric and its diagonal non-negative up to rounding.
    const Scalar tol = Scalar(1000) * std::numeric_limits<Scalar>::epsilon() * std::max(Scalar(1), r.scatter.cwiseAbs().maxCoeff());
    if ((r.scatter - r.scatter.transpose()).cwiseAbs().maxCoeff() > tol || (r.scatter.diagonal().array() < -tol).any())
      return std::nullopt;
    if (r.count == 0 && (!r.mean.isZero(Scalar(0)) || !r.scatter.isZero(Scalar(0)))) return std::nullopt;
    // Every weight is in (0, 1]: 0 ≤ Σ(1 − wᵢ) < count, and wᵢ(1 − wᵢ) ≥ 0.
    if (!std::isfinite(r.shed) || !r.shed_cov.allFinite() || r.shed < Scalar(0) ||
        (r.count == 0 ? r.shed != Scalar(0) : !(r.shed < countAsScalar(r.count))))
      return std::nullopt;
    if (r.shed_cov(0) < Scalar(0) || r.shed_cov(3) < Scalar(0) || r.shed_cov(5) < Scalar(0)) return std::nullopt;
    if (r.count > 0 && (r.anchor.cwiseAbs().maxCoeff() > detail::maxMagnitude<Scalar>() ||
                        r.mean.cwiseAbs().maxCoeff() > detail::maxMagnitude<Scalar>()))
      return std::nullopt;
    PlaneAccumulator a;
    a.anchor_ = r.anchor;
    a.mean_ = r.mean;
    a.scatter_ = r.scatter;
    a.cov_moments_ = r.cov_moments;
    a.count_ = r.count;
    a.anchored_ = r.anchored;
    a.shed_ = r.shed;
    a.shed_cov_ = r.shed_cov;
    return a;
  }

  void clear() {
    *this = PlaneAccumulator();
  }

  /// Points added (each counted once whatever its weight).
  std::uint64_t size() const noexcept { return count_; }
  /// Σᵢ wᵢ = count − Σᵢ(1 − wᵢ), the sum of the points' weights (exactly size() when every weight
  /// is 1).
  Scalar weight() const noexcept { return countAsScalar(count_) - shed_; }
  bool empty() const noexcept { return count_ == 0; }
  /// Anchor of the internal coordinates (world metres); meaningful once a point was added.
  const Vector3& anchor() const noexcept { return anchor_; }
  /// Centroid of the points (weighted, Σwᵢpᵢ/Σwᵢ), world metres.
  Vector3 mean() const { return anchor_ + mean_; }
  /// Σ wᵢ(pᵢ − mean)(pᵢ − mean)ᵀ, m².
  const Matrix3& scatter() const noexcept { return scatter_; }
  /// Point covariance scatter/Σwᵢ (m²), zero when empty.
  Matrix3 pointCovariance() const {
    return count_ ? Matrix3(scatter_ / weight()) : Matrix3::Zero();
  }
  /// Σᵢ wᵢ·Σ_pᵢ, the sum of the added points' covariances, each by its weight (m²; Σᵢ Σ_pᵢ when
  /// every weight is 1): row "1" of the eq. 8 moments.
  Matrix3 sumOfPointCovariances() const { return symmetric(cov_moments_.row(sym(3, 3)).transpose()); }
  /// The raw eq. 8 moments (rows: xx xy xz yy yz zz x y z 1 of p̃ relative to anchor(); columns:
  /// Σxx Σxy Σxz Σyy Σyz Σzz). Exposed for serialisation and tests.
  const MomentMatrix& covarianceMoments() const noexcept { return cov_moments_; }

  /// Least-squares plane for the main axis of the PCA normal (or `main_axis` when given), at the
  /// centroid, with the covariance of eq. 8. Empty for fewer than max(3, min_points) points,
  /// coincident or collinear points, a slope variance above settings.max_slope_variance, or a
  /// non-finite result.
  std::optional<PlaneFit<Scalar>> fit(const PlaneFitSettings<Scalar>& settings = {},
                                      std::optional<Axis> main_axis = std::nullopt) const {
    if (count_ < std::max<std::uint64_t>(3, settings.min_points)) return std::nullopt;
    const Scalar n_pts = weight();  // N, or Σwᵢ for weighted points
    const Matrix3 C = scatter_ / n_pts;
    Eigen::SelfAdjointEigenSolver<Matrix3> es;
    es.computeDirect(C);
    const Vector3 ev = es.eigenvalues();
    const Scalar ratio = settings.degenerate_eigenvalue_ratio;
    if (!ev.allFinite() || !(ev(2) > Scalar(0)) || !(ev(1) > ratio * ev(2))) return std::nullopt;

    PlaneFit<Scalar> out;
    out.eigenvalues = ev.cwiseMax(Scalar(0));
    out.pca_normal = es.eigenvectors().col(0);
    out.num_points = count_;
    out.planar = ev(0) <= settings.planarity_max_min_eigenvalue_m2 &&
                 ev(1) >= settings.planarity_min_mid_to_min_ratio * ev(0);

    const Axis k = main_axis ? *main_axis : dominantAxis(out.pca_normal);
    const auto idx = uvwIndices(k);
    const int iu = idx[0], iv = idx[1], iw = idx[2];
    const Scalar det_plain = scatter_(iu, iu) * scatter_(iv, iv) - scatter_(iu, iv) * scatter_(iu, iv);
    if (!(det_plain > ratio * scatter_(iu, iu) * scatter_(iv, iv))) return std::nullopt;
    // Scatter used by the regression: plain, or minus the expected noise scatter (1 − 1/N)·Σᵢ Σ_pᵢ;
    // with weights Σᵢ wᵢΣ_pᵢ − (1/W)·Σᵢ wᵢ²Σ_pᵢ (W = Σwᵢ) = (1 − 1/W)·Σᵢ wᵢΣ_pᵢ + (1/W)·Σᵢ wᵢ(1 − wᵢ)Σ_pᵢ.
    // Σᵢ wᵢΣ_pᵢ, read once for the compensation and the excess-scatter test below.
    const Matrix3 noise_sum = sumOfPointCovariances();
    Matrix3 S = scatter_;
    if (settings.compensate_noise_bias) {
      const Matrix3 Sc = scatter_ - ((Scalar(1) - Scalar(1) / n_pts) * noise_sum + symmetric(shed_cov_) / n_pts);
      const Scalar det_c = Sc(iu, iu) * Sc(iv, iv) - Sc(iu, iv) * Sc(iu, iv);
      if (Sc(iu, iu) > Scalar(0) && Sc(iv, iv) > Scalar(0) && det_c >= Scalar(0.25) * det_plain) {
        S = Sc;
        out.noise_compensated = true;
      }
    }
    const Scalar suu = S(iu, iu), suv = S(iu, iv), svv = S(iv, iv);
    const Scalar suw = S(iu, iw), svw = S(iv, iw);
    const Scalar det = suu * svv - suv * suv;
    // Eq. 6–7 at the centroid m: A = diag([Suu Suv; Suv Svv], N), e = −(Suw, Svw, 0).
    const Scalar a = -(svv * suw - suv * svw) / det;
    const Scalar b = -(suu * svw - suv * suw) / det;

    // Anchor c: the centroid rounded to Scalar; e_c = m − c is what rounding left (≈ 0).
    const Vector3 c = anchor_ + mean_;
    const Vector3 mu_c = c - anchor_;       // c relative to the accumulator anchor
    const Vector3 m_minus_c = mean_ - mu_c;  // exact small remainder
    Vector3 omega;                           // Ω in xyz
    omega(iu) = a;
    omega(iv) = b;
    omega(iw) = Scalar(1);
    const Scalar delta = -omega.dot(m_minus_c);  // plane through m: Ωᵀ(p − c) + Ωᵀ(c − m) = 0

    // A = Σ qqᵀ at c = [S_uv + N eeᵀ, N e; N eᵀ, N] with e = (m − c)_uv (the cross terms vanish).
    const Scalar eu = m_minus_c(iu), evv = m_minus_c(iv);
    Matrix3 A;
    A << suu + n_pts * eu * eu, suv + n_pts * eu * evv, n_pts * eu, suv + n_pts * eu * evv, svv + n_pts * evv * evv,
        n_pts * evv, n_pts * eu, n_pts * evv, n_pts;

    // Eq. 8: Σ_n = A⁻¹ K A⁻¹, K = Σᵢ Bᵢ Σ_pᵢ Bᵢᵀ, Bᵢ = rᵢE + qᵢΩᵀ, written with the moments:
    //   rᵢ = ρᵀp̃ᵢ, qᵢ = Q p̃ᵢ (p̃ relative to the accumulator anchor).
    Vec4<Scalar> rho;
    rho.template head<3>() = omega;
    rho(3) = delta - omega.dot(mu_c);
    Eigen::Matrix<Scalar, 3, 4> Q = Eigen::Matrix<Scalar, 3, 4>::Zero();
    Q(0, iu) = Scalar(1);
    Q(0, 3) = -mu_c(iu);
    Q(1, iv) = Scalar(1);
    Q(1, 3) = -mu_c(iv);
    Q(2, 3) = Scalar(1);

    // V = Σ_jk Ω_j Ω_k W_jk  (term qqᵀ·ΩᵀΣΩ).
    Eigen::Matrix<Scalar, 6, 1> w_nn;
    w_nn << omega.x() * omega.x(), Scalar(2) * omega.x() * omega.y(), Scalar(2) * omega.x() * omega.z(),
        omega.y() * omega.y(), Scalar(2) * omega.y() * omega.z(), omega.z() * omega.z();
    const Matrix4 V = unpack(cov_moments_ * w_nn);
    Matrix3 K = Q * V * Q.transpose();

    // Quadratic-form weights of ρ over the ten monomials (ρᵀ W ρ = wqᵀ·column).
    Eigen::Matrix<Scalar, 10, 1> wq;
    for (int i = 0; i < 4; ++i)
      for (int j = i; j < 4; ++j) wq(sym(i, j)) = (i == j ? Scalar(1) : Scalar(2)) * rho(i) * rho(j);

    const int uv[2] = {iu, iv};
    for (int r = 0; r < 2; ++r) {
      // Cross term: row r of Σᵢ rᵢ (EΣΩ) qᵢᵀ = (Q U_r ρ)ᵀ, U_r = Σ_k Ω_k W_{uv[r] k}.
      Eigen::Matrix<Scalar, 6, 1> t = Eigen::Matrix<Scalar, 6, 1>::Zero();
      for (int kk = 0; kk < 3; ++kk) t(sym(uv[r], kk)) += omega(kk);
      const Vector3 cross = Q * (unpack(cov_moments_ * t) * rho);
      K.row(r) += cross.transpose();
      K.col(r) += cross;
      // Term Σᵢ rᵢ² EΣE.
      for (int s2 = 0; s2 < 2; ++s2) K(r, s2) += wq.dot(cov_moments_.col(sym(uv[r], uv[s2])));
    }
    const Matrix3 Ainv = A.inverse();
    Matrix3 cov = Ainv * K * Ainv;
    cov = Scalar(0.5) * (cov + cov.transpose());
    if (!cov.allFinite() || !std::isfinite(a) || !std::isfinite(b) || !std::isfinite(delta)) return std::nullopt;
    if (!(std::max(cov(0, 0), cov(1, 1)) <= settings.max_slope_variance)) return std::nullopt;

    const Vector3 n_hat = omega * (Scalar(1) / omega.norm());  // as Plane computes its normal
    Scalar excess = Scalar(0);
    const Scalar dof = n_pts - Scalar(3);
    const Scalar ssr = n_hat.dot(scatter_ * n_hat);  // Σᵢ wᵢ·(distance from the plane)², the plane through m
    const Scalar noise = n_hat.dot(noise_sum * n_hat);
    if (dof > Scalar(0) && noise > Scalar(0) && std::isfinite(ssr)) {
      out.misfit = ssr * n_pts / (noise * dof);
      if (settings.count_excess_scatter) {
        // Wilson–Hilferty: (T)^(1/3) is about normal, mean 1 − 2/(9 dof), variance 2/(9 dof).
        const Scalar c9 = Scalar(2) / (Scalar(9) * dof);
        const Scalar z = (std::cbrt(out.misfit) - (Scalar(1) - c9)) / std::sqrt(c9);
        if (z > settings.excess_scatter_sigma) excess = std::max(Scalar(0), ssr / dof - noise / n_pts);
      }
    }

    out.plane = Plane<Scalar>(k, c, Vector3(a, b, delta), cov, excess);
    out.normal_matrix = A;
    return out;
  }

 private:
  /// Through a signed integer: one instruction on x86-64, where unsigned 64-bit → float is several.
  static Scalar countAsScalar(std::uint64_t n) { return static_cast<Scalar>(static_cast<std::int64_t>(n)); }
  /// Index of monomial p̃_i p̃_j (i, j in 0..3, 3 = the constant) in the 10-vector, and of
  /// covariance entry (j, k) in the 6-vector (the same table restricted to 0..2).
  static constexpr int sym(int i, int j) {
    constexpr int table[4][4] = {{0, 1, 2, 6}, {1, 3, 4, 7}, {2, 4, 5, 8}, {6, 7, 8, 9}};
    return table[i][j];
  }
  /// The symmetric 3x3 matrix of a covariance 6-vector (xx xy xz yy yz zz).
  static Matrix3 symmetric(const Eigen::Matrix<Scalar, 6, 1>& c) {
    Matrix3 S;
    S << c(0), c(1), c(2), c(1), c(3), c(4), c(2), c(4), c(5);
    return S;
  }
  static Matrix4 unpack(const Eigen::Matrix<Scalar, 10, 1>& v) {
    Matrix4 W;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) W(i, j) = v(sym(i, j));
    return W;
  }
  /// L with m(p̃ + Δ̃) = L·m(p̃) over the ten monomials (p̃ + Δ̃ = T p̃, T = [I Δ; 0 1]).
  static Eigen::Matrix<Scalar, 10, 10> shiftMatrix(const Vector3& delta) {
    Matrix4 T = Matrix4::Identity();
    T.template topRightCorner<3, 1>() = delta;
    Eigen::Matrix<Scalar, 10, 10> L = Eigen::Matrix<Scalar, 10, 10>::Zero();
    for (int i = 0; i < 4; ++i)
      for (int j = i; j < 4; ++j)
        for (int k = 0; k < 4; ++k)
          for (int l = 0; l < 4; ++l) {
            // Each unordered monomial (k, l) is stored once: count the (k, l) and (l, k) terms.
            const Scalar coef = T(i, k) * T(j, l);
            if (coef != Scalar(0)) L(sym(i, j), sym(k, l)) += coef;
          }
    return L;
  }

  Vector3 anchor_ = Vector3::Zero();
  Vector3 mean_ = Vector3::Zero();  // relative to anchor_
  Matrix3 scatter_ = Matrix3::Zero();
  MomentMatrix cov_moments_ = MomentMatrix::Zero();
  std::uint64_t count_ = 0;
  bool anchored_ = false;
  Scalar shed_ = Scalar(0);                                              // Σᵢ (1 − wᵢ)
  Eigen::Matrix<Scalar, 6, 1> shed_cov_ = Eigen::Matrix<Scalar, 6, 1>::Zero();  // Σᵢ wᵢ(1 − wᵢ)·Σ_pᵢ
};

/// ∂(a, b, δ)/∂pᵢ for one point pᵢ (world, xyz columns) of the least-squares fit `fit`
/// (eq. 8, DESIGN §4): −A⁻¹ (rᵢ E + qᵢ Ωᵀ) P, with qᵢ = (u′, v′, 1), rᵢ = qᵢᵀn + w′, E = diag(1,1,0),
/// P the xyz → uvw permutation, A = fit.normal_matrix (noise-compensated when the fit was: the
/// compensation does not depend on the points, so the derivative keeps this form). For a point
/// added with weight w the fit moves by w times this.
template <typename Scalar>
Mat3<Scalar> fitJacobianWrtPoint(const PlaneFit<Scalar>& fit, const Vec3<Scalar>& p_world) {
  const Plane<Scalar>& pl = fit.plane;
  const Mat3<Scalar> P = uvwPermutation<Scalar>(pl.mainAxis());
  const Vec3<Scalar> puvw = P * (p_world - pl.anchor());
  const Vec3<Scalar> q(puvw(0), puvw(1), Scalar(1));
  const Vec3<Scalar> omega(pl.a(), pl.b(), Scalar(1));
  const Scalar r = q.dot(pl.params()) + puvw(2);
  Mat3<Scalar> B = q * omega.transpose();
  B(0, 0) += r;
  B(1, 1) += r;
  return -(fit.normal_matrix.inverse() * B) * P;
}

using PlaneAccumulatorf = PlaneAccumulator<float>;
using PlaneAccumulatord = PlaneAccumulator<double>;

}  // namespace vmpp
