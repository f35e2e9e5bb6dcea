// PlaneAccumulator (eq. 4–8): the fit against a batch least-squares solve, ∂n/∂pᵢ against numeric
// differentiation, the O(1) covariance against the per-point sum, merge against accumulating the
// union, weighted points (the weighted fit, shares of a point that meet equal the whole point),
// Monte Carlo NEES per main axis / near 45° / far from the origin, and degenerate input.
#include <catch2/catch.hpp>

#include <limits>
#include <vector>

#include <Eigen/Dense>

#include <vmpp/core/plane_accumulator.hpp>

#include "support/test_support.hpp"

using vmpp::Axis;
using vmpp::PlaneAccumulatord;
using vmpp_test::relativeError;

namespace {

struct NoisyPoint {
  Eigen::Vector3d p;
  Eigen::Matrix3d cov;
};

struct TruePlane {
  Eigen::Vector3d normal;  // unit
  Eigen::Vector3d centre;  // a point of the plane at the patch centre
  double d() const { return -normal.dot(centre); }
};

/// `count` points of a side × side patch of `plane`, each with its own random covariance (standard
/// deviations between sigma_lo and sigma_hi, random orientation) and noise drawn from it.
std::vector<NoisyPoint> noisyPatch(std::mt19937_64& rng, const TruePlane& plane, int count, double side,
                                   double sigma_lo, double sigma_hi) {
  const Eigen::Vector3d t1 = plane.normal.unitOrthogonal(), t2 = plane.normal.cross(t1);
  std::vector<NoisyPoint> pts;
  pts.reserve(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) {
    NoisyPoint np;
    np.cov = vmpp_test::randomSpd<3>(rng, sigma_lo * sigma_lo, sigma_hi * sigma_hi);
    const Eigen::Vector3d local = vmpp_test::uniform(rng, -0.5, 0.5) * side * t1 +
                                  vmpp_test::uniform(rng, -0.5, 0.5) * side * t2 +
                                  vmpp_test::sampleGaussian<3>(rng, np.cov);
    np.p = plane.centre + local;
    pts.push_back(np);
  }
  return pts;
}

PlaneAccumulatord accumulate(const std::vector<NoisyPoint>& pts) {
  PlaneAccumulatord acc;
  for (const auto& np : pts) REQUIRE(acc.add(np.p, np.cov));
  return acc;
}

/// Independent batch solve of eq. 4–7 at a fixed anchor and main axis: n = A⁻¹e. With
/// `noise_scatter` (Σᵢ Σ_pᵢ, xyz) the corrected least squares: A's (u, v) block minus
/// (1 − 1/N)·D_uv and e plus (1 − 1/N)·(D_uw, D_vw).
Eigen::Vector3d batchFit(const std::vector<Eigen::Vector3d>& pts, const Eigen::Vector3d& anchor, Axis k,
                         const Eigen::Matrix3d* noise_scatter = nullptr) {
  const auto idx = vmpp::uvwIndices(k);
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d e = Eigen::Vector3d::Zero();
  for (const auto& p : pts) {
    const Eigen::Vector3d r = p - anchor;
    const Eigen::Vector3d q(r(idx[0]), r(idx[1]), 1.0);
    A += q * q.transpose();
    e -= q * r(idx[2]);
  }
  if (noise_scatter) {
    const Eigen::Matrix3d P = vmpp::uvwPermutation<double>(k);
    const Eigen::Matrix3d D = (1.0 - 1.0 / double(pts.size())) * P * (*noise_scatter) * P.transpose();
    A.topLeftCorner<2, 2>() -= D.topLeftCorner<2, 2>();
    e.head<2>() += D.block<2, 1>(0, 2);
  }
  return A.ldlt().solve(e);
}

Eigen::Matrix3d noiseScatter(const std::vector<NoisyPoint>& pts) {
  Eigen::Matrix3d D = Eigen::Matrix3d::Zero();
  for (const auto& np : pts) D += np.cov;
  return D;
}

vmpp::PlaneFitSettings<double> fitMode(bool compensate) {
  vmpp::PlaneFitSettings<double> s;
  s.compensate_noise_bias = compensate;
  return s;
}

Eigen::Vector3d unitNormal(double x, double y, double z) { return Eigen::Vector3d(x, y, z).normalized(); }

}  // namespace

TEST_CASE("accumulator fit equals a batch least-squares solve", "[accumulator]") {
  auto rng = vmpp_test::makeRng(31);
  for (const Eigen::Vector3d& n : {unitNormal(0.9, 0.2, 0.1), unitNormal(-0.1, 0.95, 0.3), unitNormal(0.2, -0.3, 1)}) {
    const TruePlane tp{n, Eigen::Vector3d(40, -30, 5)};
    const auto pts = noisyPatch(rng, tp, 80, 1.0, 0.005, 0.03);
    const Eigen::Matrix3d D = noiseScatter(pts);
    std::vector<Eigen::Vector3d> ps;
    for (const auto& np : pts) ps.push_back(np.p);
    CHECK(relativeError(accumulate(pts).sumOfPointCovariances(), D) < 1e-12);
    for (const bool compensate : {false, true}) {
      const auto fit = accumulate(pts).fit(fitMode(compensate));
      REQUIRE(fit.has_value());
      CHECK(fit->noise_compensated == compensate);
      CHECK(fit->plane.mainAxis() == vmpp::dominantAxis(n));
      const Eigen::Vector3d ref = batchFit(ps, fit->plane.anchor(), fit->plane.mainAxis(), compensate ? &D : nullptr);
      CHECK(relativeError(fit->plane.params().head<2>(), ref.head<2>()) < 1e-9);
      CHECK(std::abs(fit->plane.delta() - ref(2)) < 1e-12);
      CHECK(fit->planar);
      CHECK(fit->num_points == 80);
    }
  }
}

TEST_CASE("dn/dp_i matches numeric differentiation of the batch fit", "[accumulator][jacobian]") {
  auto rng = vmpp_test::makeRng(32);
  for (const Eigen::Vector3d& n : {unitNormal(1, 0.3, -0.2), unitNormal(0.1, -1, 0.4), unitNormal(0.3, 0.2, 1),
                                   unitNormal(0.71, 0.0, 0.70)}) {
    const TruePlane tp{n, Eigen::Vector3d(-7, 12, 3)};
    const auto pts = noisyPatch(rng, tp, 30, 0.8, 0.01, 0.03);
    const Eigen::Matrix3d D = noiseScatter(pts);
    std::vector<Eigen::Vector3d> ps;
    for (const auto& np : pts) ps.push_back(np.p);
    for (const bool compensate : {false, true}) {
      const auto fit = accumulate(pts).fit(fitMode(compensate));
      REQUIRE(fit.has_value());
      REQUIRE(fit->noise_compensated == compensate);
      for (std::size_t i : {std::size_t{0}, std::size_t{7}, std::size_t{29}}) {
        const auto f = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
          auto moved = ps;
          moved[i] = x;
          return batchFit(moved, fit->plane.anchor(), fit->plane.mainAxis(), compensate ? &D : nullptr);
        };
        const Eigen::Matrix3d J = vmpp::fitJacobianWrtPoint(*fit, ps[i]);
        const Eigen::MatrixXd Jn = vmpp_test::numericJacobian(f, ps[i]);
        INFO("compensate " << compensate << " point " << i << "\nanalytic\n" << J << "\nnumeric\n" << Jn);
        CHECK(relativeError(J, Jn) < 1e-6);
      }
    }
  }
}

TEST_CASE("O(1) covariance equals the per-point sum of J_i Sigma_i J_i^T", "[accumulator][covariance]") {
  auto rng = vmpp_test::makeRng(33);
  for (const double far : {0.0, 100.0}) {
    for (const Eigen::Vector3d& n : {unitNormal(1, 0.1, 0.2), unitNormal(0.2, 1, -0.3), unitNormal(-0.2, 0.1, 1),
                                     unitNormal(0.7, 0.05, 0.72)}) {
      for (int trial = 0; trial < 5; ++trial) {
        const TruePlane tp{n, far * vmpp_test::unitVec(rng)};
        // Heterogeneous covariances: 1 mm to 5 cm, random orientations.
        const auto pts = noisyPatch(rng, tp, 60, 1.5, 0.001, 0.05);
        // Accumulator anchored 2 m away from the data, and anchored at its first point.
        for (const bool explicit_anchor : {false, true}) {
          const bool compensate = explicit_anchor == (trial % 2 == 0);
          PlaneAccumulatord acc = explicit_anchor ? PlaneAccumulatord(tp.centre + Eigen::Vector3d(2.0, -1.0, 0.5))
                                                  : PlaneAccumulatord();
          for (const auto& np : pts) REQUIRE(acc.add(np.p, np.cov));
          const auto fit = acc.fit(fitMode(compensate));
          REQUIRE(fit.has_value());
          Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
          for (const auto& np : pts) {
            const Eigen::Matrix3d J = vmpp::fitJacobianWrtPoint(*fit, np.p);
            sum += J * np.cov * J.transpose();
          }
          INFO("far " << far << " explicit anchor " << explicit_anchor << " compensate " << compensate << "\nO(1)\n"
                      << fit->plane.covariance() << "\nsum\n"
                      << sum);
          CHECK(relativeError(fit->plane.covariance(), sum) < 1e-9);
        }
      }
    }
  }
}

TEST_CASE("merge equals accumulating the union", "[accumulator][merge]") {
  auto rng = vmpp_test::makeRng(34);
  for (int trial = 0; trial < 20; ++trial) {
    const TruePlane tp{vmpp_test::unitVec(rng), 30.0 * vmpp_test::gaussVec(rng)};
    const auto pts = noisyPatch(rng, tp, 90, 3.0, 0.005, 0.03);
    PlaneAccumulatord whole;
    PlaneAccumulatord parts[3] = {PlaneAccumulatord(), PlaneAccumulatord(tp.centre + Eigen::Vector3d(5, 0, 0)),
                                  PlaneAccumulatord()};
    for (std::size_t i = 0; i < pts.size(); ++i) {
      REQUIRE(whole.add(pts[i].p, pts[i].cov));
      REQUIRE(parts[(i * 7 + static_cast<std::size_t>(trial)) % 3].add(pts[i].p, pts[i].cov));
    }
    PlaneAccumulatord merged = parts[0];
    REQUIRE(merged.merge(parts[1]));
    REQUIRE(merged.merge(parts[2]));
    REQUIRE(merged.merge(PlaneAccumulatord()));  // merging an empty one changes nothing
    CHECK(merged.size() == whole.size());
    CHECK(relativeError(merged.mean(), whole.mean()) < 1e-12);
    CHECK(relativeError(merged.scatter(), whole.scatter()) < 1e-9);
    const auto fm = merged.fit(), fw = whole.fit();
    REQUIRE(fm.has_value());
    REQUIRE(fw.has_value());
    REQUIRE(fm->plane.mainAxis() == fw->plane.mainAxis());
    const auto fm_at = fm->plane.reanchored(fw->plane.anchor());
    CHECK(relativeError(fm_at.params().head<2>(), fw->plane.params().head<2>()) < 1e-9);
    CHECK(std::abs(fm_at.delta() - fw->plane.delta()) < 1e-9);
    CHECK(relativeError(fm_at.covariance(), fw->plane.covariance()) < 1e-9);
  }
  // Merging into an empty accumulator copies.
  PlaneAccumulatord empty, one;
  one.add(Eigen::Vector3d(1, 2, 3), 1e-4 * Eigen::Matrix3d::Identity());
  REQUIRE(empty.merge(one));
  CHECK(empty.size() == 1);
  CHECK(empty.mean() == Eigen::Vector3d(1, 2, 3));
}

TEST_CASE("weighted points: the weighted least-squares plane, each share's noise counted by its weight",
          "[accumulator][weights]") {
  // Batch reference: minimise Σᵢ wᵢ(n·qᵢ + wᵢ′)² at a fixed anchor and main axis; with compensation
  // the expected noise scatter Σᵢ wᵢΣ_pᵢ − (1/W)·Σᵢ wᵢ²Σ_pᵢ comes off A's (u, v) block and e.
  auto rng = vmpp_test::makeRng(36);
  for (const Eigen::Vector3d& n : {unitNormal(0.9, 0.2, 0.1), unitNormal(0.2, -0.3, 1), unitNormal(0.7, 0.05, 0.72)}) {
    const TruePlane tp{n, Eigen::Vector3d(-20, 35, 4)};
    const auto pts = noisyPatch(rng, tp, 70, 1.2, 0.005, 0.03);
    std::vector<double> w;
    for (std::size_t i = 0; i < pts.size(); ++i) w.push_back(i % 3 == 0 ? 1.0 : vmpp_test::uniform(rng, 0.05, 1.0));
    for (const bool compensate : {false, true}) {
      PlaneAccumulatord acc;
      for (std::size_t i = 0; i < pts.size(); ++i) REQUIRE(acc.add(pts[i].p, pts[i].cov, w[i]));
      const auto fit = acc.fit(fitMode(compensate));
      REQUIRE(fit.has_value());
      CHECK(fit->noise_compensated == compensate);
      CHECK(acc.size() == pts.size());
      double W = 0;
      for (const double wi : w) W += wi;
      CHECK(std::abs(acc.weight() - W) < 1e-12 * W);
      const Axis k = fit->plane.mainAxis();
      const auto idx = vmpp::uvwIndices(k);
      const Eigen::Vector3d c = fit->plane.anchor();
      Eigen::Matrix3d A = Eigen::Matrix3d::Zero(), Dw = Eigen::Matrix3d::Zero(), Dw2 = Eigen::Matrix3d::Zero();
      Eigen::Vector3d e = Eigen::Vector3d::Zero();
      for (std::size_t i = 0; i < pts.size(); ++i) {
        const Eigen::Vector3d r = pts[i].p - c;
        const Eigen::Vector3d q(r(idx[0]), r(idx[1]), 1.0);
        A += w[i] * q * q.transpose();
        e -= w[i] * q * r(idx[2]);
        Dw += w[i] * pts[i].cov;
        Dw2 += w[i] * w[i] * pts[i].cov;
      }
      if (compensate) {
        const Eigen::Matrix3d P = vmpp::uvwPermutation<double>(k);
        const Eigen::Matrix3d D = P * (Dw - Dw2 / W) * P.transpose();
        A.topLeftCorner<2, 2>() -= D.topLeftCorner<2, 2>();
        e.head<2>() += D.block<2, 1>(0, 2);
      }
      const Eigen::Vector3d ref = A.ldlt().solve(e);
      CHECK(relativeError(fit->plane.params().head<2>(), ref.head<2>()) < 1e-9);
      CHECK(std::abs(fit->plane.delta() - ref(2)) < 1e-12);
      CHECK(relativeError(acc.sumOfPointCovariances(), Dw) < 1e-12);
      // The covariance: Σᵢ wᵢ·JᵢΣᵢJᵢᵀ (Jᵢ = fitJacobianWrtPoint; the weighted fit moves by wᵢJᵢ
      // with pᵢ), which bounds the weighted fit's own Σᵢ wᵢ²·JᵢΣᵢJᵢᵀ from above.
      Eigen::Matrix3d by_w = Eigen::Matrix3d::Zero(), by_w2 = Eigen::Matrix3d::Zero();
      for (std::size_t i = 0; i < pts.size(); ++i) {
        const Eigen::Matrix3d J = vmpp::fitJacobianWrtPoint(*fit, pts[i].p);
        by_w += w[i] * J * pts[i].cov * J.transpose();
        by_w2 += w[i] * w[i] * J * pts[i].cov * J.transpose();
      }
      CHECK(relativeError(fit->plane.covariance(), by_w) < 1e-9);
      CHECK(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(fit->plane.covariance() - by_w2).eigenvalues().minCoeff() >
            -1e-12 * by_w2.norm());
    }
  }
}

TEST_CASE("the raw state holds the weights: round trip, and impossible weight sums rejected", "[accumulator][weights]") {
  auto rng = vmpp_test::makeRng(38);
  const auto pts = noisyPatch(rng, TruePlane{unitNormal(0.1, 0.2, 1), Eigen::Vector3d(3, 4, 5)}, 40, 1.0, 0.01, 0.02);
  PlaneAccumulatord acc;
  for (std::size_t i = 0; i < pts.size(); ++i) REQUIRE(acc.add(pts[i].p, pts[i].cov, i % 2 ? 0.5 : 1.0));
  const auto raw = acc.rawState();
  CHECK(raw.shed == 20 * 0.5);
  const auto back = PlaneAccumulatord::fromRawState(raw);
  REQUIRE(back.has_value());
  CHECK(back->weight() == acc.weight());
  const auto f1 = acc.fit(), f2 = back->fit();
  REQUIRE(f1.has_value());
  REQUIRE(f2.has_value());
  CHECK(f1->plane.params() == f2->plane.params());
  CHECK(f1->plane.covariance() == f2->plane.covariance());
  auto bad = raw;
  bad.shed = -0.1;  // a weight above 1
  CHECK_FALSE(PlaneAccumulatord::fromRawState(bad).has_value());
  bad.shed = 40.0;  // weights summing to 0
  CHECK_FALSE(PlaneAccumulatord::fromRawState(bad).has_value());
  bad = raw;
  bad.shed_cov(3) = -1e-6;  // a negative variance share
  CHECK_FALSE(PlaneAccumulatord::fromRawState(bad).has_value());
  bad = raw;
  bad.shed_cov(1) = std::numeric_limits<double>::quiet_NaN();
  CHECK_FALSE(PlaneAccumulatord::fromRawState(bad).has_value());
}

TEST_CASE("shares of every point that meet in one accumulator equal the whole points", "[accumulator][weights][merge]") {
  // VoxelMap's face margin splits a point between voxels with weights summing to 1; a father of
  // all of them must hold the point once, with its noise once.
  auto rng = vmpp_test::makeRng(37);
  for (int trial = 0; trial < 10; ++trial) {
    const TruePlane tp{vmpp_test::unitVec(rng), 20.0 * vmpp_test::gaussVec(rng)};
    const auto pts = noisyPatch(rng, tp, 80, 2.0, 0.005, 0.03);
    PlaneAccumulatord whole, a(tp.centre + Eigen::Vector3d(0.3, 0, 0)), b, c;
    std::uint64_t adds = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      REQUIRE(whole.add(pts[i].p, pts[i].cov));
      if (i % 4 == 0) {  // whole in a
        REQUIRE(a.add(pts[i].p, pts[i].cov));
        adds += 1;
      } else if (i % 4 == 1) {  // halves in a and b
        REQUIRE(a.add(pts[i].p, pts[i].cov, 0.5));
        REQUIRE(b.add(pts[i].p, pts[i].cov, 0.5));
        adds += 2;
      } else {  // three random shares
        const double u1 = vmpp_test::uniform(rng, 0.1, 0.6), u2 = vmpp_test::uniform(rng, 0.1, 0.3);
        REQUIRE(a.add(pts[i].p, pts[i].cov, u1));
        REQUIRE(b.add(pts[i].p, pts[i].cov, u2));
        REQUIRE(c.add(pts[i].p, pts[i].cov, 1.0 - u1 - u2));
        adds += 3;
      }
    }
    PlaneAccumulatord merged = b;
    REQUIRE(merged.merge(c));
    REQUIRE(merged.merge(a));
    CHECK(merged.size() == adds);
    CHECK(std::abs(merged.weight() - double(pts.size())) < 1e-12 * double(pts.size()));
    CHECK(relativeError(merged.mean(), whole.mean()) < 1e-12);
    CHECK(relativeError(merged.scatter(), whole.scatter()) < 1e-9);
    CHECK(relativeError(merged.sumOfPointCovariances(), whole.sumOfPointCovariances()) < 1e-12);
    for (const bool compensate : {false, true}) {
      const auto fm = merged.fit(fitMode(compensate)), fw = whole.fit(fitMode(compensate));
      REQUIRE(fm.has_value());
      REQUIRE(fw.has_value());
      REQUIRE(fm->plane.mainAxis() == fw->plane.mainAxis());
      const auto fm_at = fm->plane.reanchored(fw->plane.anchor());
      // Exactly equal without compensation. With it, the expected noise scatter of the shares
      // differs from the whole's by (1/N)·Σᵢ(Σ_k w_k(1 − w_k))Σ_pᵢ — a point's shares are treated
      // as independent noises in the (1/W) term —, about 1/N of the compensation, which is itself
      // about one σ of the slopes at 45°: measured at most 0.002σ here (80 points).
      const double tol = compensate ? 0.01 : 1e-9;
      const Eigen::Vector3d d = fm_at.params() - fw->plane.params();
      INFO("compensate " << compensate << ", difference in σ: " << d.cwiseQuotient(fw->plane.covariance().diagonal().cwiseSqrt()).transpose());
      CHECK(d.cwiseAbs().cwiseQuotient(fw->plane.covariance().diagonal().cwiseSqrt()).maxCoeff() < tol);
      CHECK(relativeError(fm_at.covariance(), fw->plane.covariance()) < (compensate ? 0.01 : 1e-9));
    }
  }
}

namespace {

struct McResult {
  double mean_nees = 0.0;
  double rms_angle_rad = 0.0;
  double rms_offset_m = 0.0;
  std::vector<double> angle, offset;  // per trial, for cross-run comparisons
};

/// Monte Carlo of the fit: `trials` × `count` noisy points on a known plane; NEES of (a, b, δ) at the
/// fit's anchor for the true plane's main axis (the fit is converted when its PCA chose another).
template <typename Scalar>
McResult monteCarlo(const Eigen::Vector3d& normal, const Eigen::Vector3d& centre, int trials, int count,
                    double side, std::uint64_t seed, bool compensate = true) {
  auto rng = vmpp_test::makeRng(seed);
  const TruePlane tp{normal, centre};
  const Axis k_ref = vmpp::dominantAxis(normal);
  McResult res;
  for (int t = 0; t < trials; ++t) {
    const auto pts = noisyPatch(rng, tp, count, side, 0.01, 0.03);
    vmpp::PlaneAccumulator<Scalar> acc;
    for (const auto& np : pts) REQUIRE(acc.add(np.p.cast<Scalar>(), np.cov.cast<Scalar>()));
    vmpp::PlaneFitSettings<Scalar> fs;
    fs.compensate_noise_bias = compensate;
    const auto fit = acc.fit(fs);
    REQUIRE(fit.has_value());
    const auto pl = fit->plane.template cast<double>().withMainAxis(k_ref);
    REQUIRE(pl.has_value());
    const auto truth = vmpp::Planed::fromHessian(normal, tp.d(), pl->anchor(), nullptr, k_ref);
    REQUIRE(truth.has_value());
    const Eigen::Vector3d e = pl->params() - truth->params();
    res.mean_nees += e.dot(pl->covariance().ldlt().solve(e));
    const double ang = std::acos(std::min(1.0, std::abs(pl->normal().dot(normal))));
    const double off = std::abs(pl->signedDistance(centre));
    res.angle.push_back(ang);
    res.offset.push_back(off);
    res.rms_angle_rad += ang * ang;
    res.rms_offset_m += off * off;
  }
  res.mean_nees /= trials;
  res.rms_angle_rad = std::sqrt(res.rms_angle_rad / trials);
  res.rms_offset_m = std::sqrt(res.rms_offset_m / trials);
  return res;
}

}  // namespace

TEST_CASE("Monte Carlo: NEES of the fit is chi2(3) for every main axis, near 45 deg and far away",
          "[accumulator][montecarlo][heavy]") {
  constexpr int kTrials = 1000, kPoints = 50;
  constexpr double kSide = 1.0;
  const auto band = vmpp_test::chi2MeanBand95(3, kTrials);
  struct Case {
    const char* name;
    Eigen::Vector3d normal;
  };
  const Case cases[] = {{"main axis x", unitNormal(1.0, 0.25, -0.15)},
                        {"main axis y", unitNormal(-0.2, 1.0, 0.3)},
                        {"main axis z", unitNormal(0.15, 0.1, 1.0)},
                        {"45 deg x/z", unitNormal(0.72, 0.03, 0.70)},
                        {"45 deg y/z", unitNormal(0.02, 0.70, -0.71)}};
  const Eigen::Vector3d dir = unitNormal(0.48, -0.6, 0.64);
  std::uint64_t seed = 100;
  for (const Case& c : cases) {
    McResult at0;
    for (const double dist : {0.0, 100.0, 10000.0}) {
      // The same seed at every distance: the same local noise, so the fits must agree.
      const McResult r = monteCarlo<double>(c.normal, dist * dir, kTrials, kPoints, kSide, seed);
      INFO(c.name << " at " << dist << " m: mean NEES " << r.mean_nees << " (band " << band.lo << " .. "
                  << band.hi << "), rms angle " << r.rms_angle_rad * 180.0 / static_cast<double>(EIGEN_PI) << " deg, rms offset "
                  << r.rms_offset_m << " m");
      CHECK(band.contains(r.mean_nees));
      if (dist == 0.0) {
        at0 = r;
      } else {
        // No precision lost to the origin: per trial, the fit far away equals the fit at the origin.
        double max_dang = 0.0, max_doff = 0.0;
        for (int t = 0; t < kTrials; ++t) {
          max_dang = std::max(max_dang, std::abs(r.angle[static_cast<std::size_t>(t)] - at0.angle[static_cast<std::size_t>(t)]));
          max_doff = std::max(max_doff, std::abs(r.offset[static_cast<std::size_t>(t)] - at0.offset[static_cast<std::size_t>(t)]));
        }
        INFO("max per-trial difference to the fit at 0 m: angle " << max_dang << " rad, offset " << max_doff << " m");
        CHECK(max_dang < 1e-7);
        CHECK(max_doff < 1e-7);
      }
    }
    ++seed;
  }
}

TEST_CASE("Monte Carlo: the plain (paper) regression is biased near 45 deg, compensation fixes it",
          "[accumulator][montecarlo]") {
  // 0.5 m patches (one voxel), 50 points, 1–3 cm noise. The paper's estimator regresses w on (u, v);
  // noise in u, v attenuates the slopes, which its eq. 8 covariance does not describe.
  constexpr int kTrials = 1000;
  const auto band = vmpp_test::chi2MeanBand95(3, kTrials);
  const Eigen::Vector3d axis_aligned = unitNormal(0.1, -0.05, 1.0), tilted = unitNormal(0.72, 0.03, 0.70);
  const McResult plain_axis = monteCarlo<double>(axis_aligned, Eigen::Vector3d::Zero(), kTrials, 50, 0.5, 41, false);
  const McResult plain_45 = monteCarlo<double>(tilted, Eigen::Vector3d::Zero(), kTrials, 50, 0.5, 42, false);
  const McResult comp_45 = monteCarlo<double>(tilted, Eigen::Vector3d::Zero(), kTrials, 50, 0.5, 42, true);
  INFO("plain, axis-aligned: NEES " << plain_axis.mean_nees << "; plain, 45 deg: NEES " << plain_45.mean_nees
                                    << "; compensated, 45 deg: NEES " << comp_45.mean_nees << " (band " << band.lo
                                    << " .. " << band.hi << ")");
  // Axis-aligned, the plain fit is unbiased; at 0.5 m its first-order covariance is slightly
  // conservative (measured NEES 2.76), never overconfident.
  CHECK(plain_axis.mean_nees < band.hi);
  CHECK(plain_axis.mean_nees > 2.5);
  CHECK(plain_45.mean_nees > band.hi);  // the bias the compensation exists for
  CHECK(comp_45.mean_nees < plain_45.mean_nees);
  CHECK(comp_45.mean_nees > 2.5);  // compensation does not make the covariance wildly conservative
  CHECK(comp_45.rms_angle_rad < plain_45.rms_angle_rad);
}

TEST_CASE("noise compensation falls back to the plain fit when noise is comparable to the spread",
          "[accumulator]") {
  auto rng = vmpp_test::makeRng(37);
  const TruePlane tp{unitNormal(0.3, 0.2, 1.0), Eigen::Vector3d(1, 1, 1)};
  const auto tiny = accumulate(noisyPatch(rng, tp, 50, 0.04, 0.02, 0.03));  // 4 cm patch, 2–3 cm noise
  const auto fit = tiny.fit();
  if (fit) CHECK_FALSE(fit->noise_compensated);
  const auto wide = accumulate(noisyPatch(rng, tp, 50, 1.0, 0.02, 0.03));
  const auto fit_wide = wide.fit();
  REQUIRE(fit_wide.has_value());
  CHECK(fit_wide->noise_compensated);
}

TEST_CASE("Monte Carlo in float: NEES in band and no precision lost at 10 km", "[accumulator][montecarlo][float]") {
  constexpr int kTrials = 1000, kPoints = 50;
  const auto band = vmpp_test::chi2MeanBand95(3, kTrials);
  const Eigen::Vector3d n = unitNormal(0.2, -0.1, 1.0);
  const Eigen::Vector3d dir = unitNormal(0.48, -0.6, 0.64);
  const McResult r0 = monteCarlo<float>(n, Eigen::Vector3d::Zero(), kTrials, kPoints, 1.0, 7);
  const McResult r10k = monteCarlo<float>(n, 10000.0 * dir, kTrials, kPoints, 1.0, 7);
  INFO("float at 0 m: NEES " << r0.mean_nees << " rms offset " << r0.rms_offset_m << " m; at 10 km: NEES "
                             << r10k.mean_nees << " rms offset " << r10k.rms_offset_m << " m");
  CHECK(band.contains(r0.mean_nees));
  CHECK(band.contains(r10k.mean_nees));
  // Input coordinates at 10 km are quantised to ~1 mm in float; the fit error stays at the 2 cm
  // noise level: within 5% of the error at the origin.
  CHECK(r10k.rms_offset_m < 1.05 * r0.rms_offset_m);
  CHECK(r10k.rms_angle_rad < 1.05 * r0.rms_angle_rad);
}

TEMPLATE_TEST_CASE("degenerate input gives no fit and rejected points leave the accumulator unchanged",
                   "[accumulator][degenerate]", float, double) {
  using S = TestType;
  using V = vmpp::Vec3<S>;
  using M = vmpp::Mat3<S>;
  const M cov = S(1e-4) * M::Identity();
  const S nan = std::numeric_limits<S>::quiet_NaN(), inf = std::numeric_limits<S>::infinity();

  vmpp::PlaneAccumulator<S> acc;
  CHECK_FALSE(acc.fit().has_value());
  acc.add(V(0, 0, 0), cov);
  acc.add(V(1, 0, 0), cov);
  CHECK_FALSE(acc.fit().has_value());  // two points

  vmpp::PlaneAccumulator<S> line;  // exactly collinear
  for (int i = 0; i < 20; ++i) line.add(V(S(1) + S(0.1) * S(i), S(2) + S(0.2) * S(i), S(-3) + S(0.05) * S(i)), cov);
  CHECK_FALSE(line.fit().has_value());

  vmpp::PlaneAccumulator<S> same;  // coincident
  for (int i = 0; i < 20; ++i) same.add(V(S(5), S(6), S(7)), cov);
  CHECK_FALSE(same.fit().has_value());

  vmpp::PlaneAccumulator<S> good;
  for (int i = 0; i < 30; ++i) good.add(V(S(i % 6) * S(0.1), S(i / 6) * S(0.1), S(0.01) * S(i % 3)), cov);
  const auto before = good;
  const auto same_state = [](const vmpp::PlaneAccumulator<S>& x, const vmpp::PlaneAccumulator<S>& y) {
    return x.size() == y.size() && x.anchor() == y.anchor() && x.mean() == y.mean() && x.scatter() == y.scatter() &&
           x.covarianceMoments() == y.covarianceMoments();
  };
  M bad_cov = cov;
  bad_cov(1, 1) = S(-1e-4);
  M nan_cov = cov;
  nan_cov(0, 2) = nan;
  M corr_cov = cov;
  corr_cov(0, 1) = corr_cov(1, 0) = S(2e-4);  // correlation 2
  CHECK_FALSE(good.add(V(nan, 0, 0), cov));
  CHECK_FALSE(good.add(V(0, inf, 0), cov));
  CHECK_FALSE(good.add(V(0, 0, 0), nan_cov));
  CHECK_FALSE(good.add(V(0, 0, 0), bad_cov));
  CHECK_FALSE(good.add(V(0, 0, 0), corr_cov));
  CHECK_FALSE(good.add(V(0, 0, 0), M::Constant(inf)));
  CHECK_FALSE(good.add(V(S(4) * vmpp::detail::maxMagnitude<S>(), 0, 0), cov));  // absurd magnitude vs the anchor
  for (const S w : {S(0), S(-0.5), S(1.5), nan, inf}) CHECK_FALSE(good.add(V(0, 0, 0), cov, w));  // weight outside (0, 1]
  CHECK(same_state(good, before));
  CHECK(good.weight() == S(30));
  const auto fit = good.fit();
  REQUIRE(fit.has_value());
  CHECK(fit->plane.params().allFinite());
  CHECK(fit->plane.covariance().allFinite());

  // A rejected first point does not set the anchor.
  vmpp::PlaneAccumulator<S> fresh;
  CHECK_FALSE(fresh.add(V(nan, 1, 1), cov));
  CHECK(fresh.empty());
  CHECK(fresh.add(V(1, 1, 1), cov));
  CHECK(fresh.anchor() == V(1, 1, 1));

  // Nearly degenerate random sets: a fit is either absent or finite with a usable covariance.
  auto rng = vmpp_test::makeRng(35);
  int ill_determined = 0;
  for (int trial = 0; trial < 300; ++trial) {
    vmpp::PlaneAccumulator<S> a;
    const double spread = std::pow(10.0, vmpp_test::uniform(rng, -12, 0));
    const int npts = 3 + trial % 5;
    const Eigen::Vector3d dirv = vmpp_test::unitVec(rng);
    for (int i = 0; i < npts; ++i) {
      const Eigen::Vector3d p = 1000.0 * dirv + vmpp_test::uniform(rng, -1, 1) * dirv + spread * vmpp_test::gaussVec(rng);
      a.add(p.cast<S>(), cov);
    }
    const auto f = a.fit();
    if (f) {
      CHECK(f->plane.params().allFinite());
      CHECK(f->plane.covariance().allFinite());
      // Usable covariance: slope variance bounded, so quadratic forms keep their sign.
      CHECK(std::max(f->plane.covariance()(0, 0), f->plane.covariance()(1, 1)) <= S(1));
      const vmpp::Vec3<S> j = vmpp_test::unitVec(rng).cast<S>();
      CHECK(j.dot(f->plane.covariance() * j) >= S(-1e-6));
    }
    vmpp::PlaneFitSettings<S> no_guard;
    no_guard.max_slope_variance = std::numeric_limits<S>::max();
    const auto g = a.fit(no_guard);
    if (g && std::max(g->plane.covariance()(0, 0), g->plane.covariance()(1, 1)) > S(1)) ++ill_determined;
  }
  // The sweep does produce the ill-determined fits the guard removes.
  INFO("fits with slope variance > 1 without the guard: " << ill_determined);
  CHECK(ill_determined > 0);
}

TEST_CASE("fit settings are validated and a forced main axis is honoured", "[accumulator][settings]") {
  vmpp::PlaneFitSettings<double> s;
  s.min_points = 2;
  CHECK_THROWS_WITH(s.validate(), Catch::Contains("min_points"));
  s = {};
  s.planarity_max_min_eigenvalue_m2 = -1;
  CHECK_THROWS_WITH(s.validate(), Catch::Contains("planarity_max_min_eigenvalue_m2"));
  s = {};
  s.degenerate_eigenvalue_ratio = 2;
  CHECK_THROWS_WITH(s.validate(), Catch::Contains("degenerate_eigenvalue_ratio"));
  s = {};
  s.max_slope_variance = 0;
  CHECK_THROWS_WITH(s.validate(), Catch::Contains("max_slope_variance"));

  auto rng = vmpp_test::makeRng(36);
  const TruePlane tp{unitNormal(0.6, 0.1, 0.79), Eigen::Vector3d(1, 2, 3)};
  const auto acc = accumulate(noisyPatch(rng, tp, 40, 1.0, 0.01, 0.02));
  const auto fz = acc.fit({}, Axis::Z), fx = acc.fit({}, Axis::X);
  REQUIRE(fz.has_value());
  REQUIRE(fx.has_value());
  CHECK(fz->plane.mainAxis() == Axis::Z);
  CHECK(fx->plane.mainAxis() == Axis::X);
  vmpp::PlaneFitSettings<double> strict;
  strict.min_points = 41;
  CHECK_FALSE(acc.fit(strict).has_value());
  strict.min_points = 40;
  strict.planarity_max_min_eigenvalue_m2 = 1e-9;  // far thinner than 1–2 cm noise
  const auto thin = acc.fit(strict);
  REQUIRE(thin.has_value());
  CHECK_FALSE(thin->planar);
}

namespace {

/// `count` points of an edge: half on the face x = 0 (z in [gap, gap + leg]), half on the face
/// z = 0 (x in [gap, gap + leg]), y in [0, 0.5], each with isotropic noise sigma. A 0.5 m voxel
/// across the edge of a wall and a floor holds such a set.
std::vector<NoisyPoint> edgePoints(std::mt19937_64& rng, int count, double gap, double leg, double sigma) {
  std::vector<NoisyPoint> pts;
  for (int i = 0; i < count; ++i) {
    NoisyPoint np;
    np.cov = sigma * sigma * Eigen::Matrix3d::Identity();
    const double s = gap + vmpp_test::uniform(rng, 0.0, leg), y = vmpp_test::uniform(rng, 0.0, 0.5);
    np.p = (i % 2 == 0 ? Eigen::Vector3d(0.0, y, s) : Eigen::Vector3d(s, y, 0.0)) +
           vmpp_test::sampleGaussian<3>(rng, np.cov);
    pts.push_back(np);
  }
  return pts;
}

}  // namespace

TEMPLATE_TEST_CASE("excess scatter: about one plane in a hundred within its noise carries it",
                   "[accumulator][excess]", float, double) {
  // Patches of 5 to 60 points (the first fit of a voxel to a converged one), 1–3 cm noise of random
  // shape, normals near an axis and near 45°. The test is one-sided at 2.33σ of the Wilson–Hilferty
  // approximation (99 %); with each point's own noise shape the scatter is a weighted sum of χ²₁
  // terms rather than a scaled χ², so the rate is near 1 % rather than exactly it.
  using S = TestType;
  auto rng = vmpp_test::makeRng(71);
  const Eigen::Vector3d normals[] = {unitNormal(0.1, -0.05, 1.0), unitNormal(0.72, 0.03, 0.70)};
  constexpr int kTrials = 4000;
  int fits = 0, with_excess = 0;
  double misfit_sum = 0.0;
  for (int t = 0; t < kTrials; ++t) {
    const int n = 5 + static_cast<int>(vmpp_test::uniform(rng, 0.0, 56.0));
    const TruePlane tp{normals[t % 2], Eigen::Vector3d(1.0, -2.0, 0.5)};
    vmpp::PlaneAccumulator<S> acc;
    for (const auto& np : noisyPatch(rng, tp, n, 0.5, 0.01, 0.03))
      REQUIRE(acc.add(np.p.template cast<S>(), np.cov.template cast<S>()));
    const auto fit = acc.fit();
    if (!fit) continue;
    ++fits;
    misfit_sum += double(fit->misfit);
    const S e = fit->plane.excessScatterVariance();
    CHECK(e >= S(0));
    if (e > S(0)) ++with_excess;
  }
  const double rate = double(with_excess) / fits;
  INFO(fits << " fits, " << with_excess << " with excess scatter (" << 100.0 * rate << " %), mean misfit "
            << misfit_sum / fits);
  REQUIRE(fits > kTrials * 9 / 10);
  // Binomial at 1 %: σ of the rate over ~4000 fits is 0.16 %; the bounds leave room for the
  // approximation (measured: see INFO).
  CHECK(rate > 0.004);
  CHECK(rate < 0.025);
  CHECK(misfit_sum / fits == Approx(1.0).margin(0.05));  // T ≈ 1 for points on a plane
}

TEMPLATE_TEST_CASE("excess scatter: a voxel across an edge carries the scatter its noise does not explain",
                   "[accumulator][excess]", float, double) {
  // Legs of 20 cm from 5 cm off the edge, 2 cm noise: the points pass the 5 cm planarity test, and
  // the fit is the plane through both faces at about 45°. The unexplained scatter is the noise-free
  // set's own mean square about its plane.
  using S = TestType;
  auto rng = vmpp_test::makeRng(72);
  constexpr int kTrials = 400, kPoints = 60;
  constexpr double kSigma = 0.02;
  // Noise-free: the same set's λ_min (its mean square about the best plane), from many points.
  PlaneAccumulatord exact;
  for (const auto& np : edgePoints(rng, 20000, 0.05, 0.2, 0.0)) REQUIRE(exact.add(np.p, Eigen::Matrix3d::Identity() * 1e-12));
  const auto exact_fit = exact.fit();
  REQUIRE(exact_fit.has_value());
  const double model_m2 = exact_fit->eigenvalues(0);
  double excess_sum = 0.0, z2_with = 0.0, z2_without = 0.0;
  int planar = 0, tested = 0;
  vmpp::PlaneFitSettings<S> off;
  off.count_excess_scatter = false;
  for (int t = 0; t < kTrials; ++t) {
    vmpp::PlaneAccumulator<S> acc;
    for (const auto& np : edgePoints(rng, kPoints, 0.05, 0.2, kSigma))
      REQUIRE(acc.add(np.p.template cast<S>(), np.cov.template cast<S>()));
    const auto fit = acc.fit();
    const auto fit_off = acc.fit(off);
    REQUIRE(fit.has_value());
    REQUIRE(fit_off.has_value());
    if (!fit->planar) continue;
    ++planar;
    CHECK(fit->misfit > S(2));
    CHECK(fit_off->plane.excessScatterVariance() == S(0));
    CHECK(fit_off->plane.params() == fit->plane.params());  // the setting changes σ_e² alone
    excess_sum += double(fit->plane.excessScatterVariance());
    // New points of the same edge against the fit: h²/σ_h², σ_h² = plane + point (+ σ_e²).
    for (const auto& np : edgePoints(rng, 20, 0.05, 0.2, kSigma)) {
      const vmpp::Vec3<S> p = np.p.template cast<S>();
      const vmpp::Vec3<S> n = fit->plane.normal();
      S var_plane;
      const S h = fit->plane.signedDistanceAndVariance(p, var_plane);
      const S var_point = n.dot(np.cov.template cast<S>() * n);
      z2_with += double(h * h / (var_plane + var_point + fit->plane.excessScatterVariance()));
      z2_without += double(h * h / (var_plane + var_point));
      ++tested;
    }
  }
  INFO(planar << " of " << kTrials << " fits planar; model scatter " << model_m2 << " m2, mean excess "
              << excess_sum / planar << " m2; mean z2 of new points " << z2_with / tested << " with, "
              << z2_without / tested << " without");
  REQUIRE(planar > kTrials / 2);
  // The estimate of the unexplained scatter: within 15 % of the noise-free set's.
  CHECK(excess_sum / planar == Approx(model_m2).epsilon(0.15));
  // What it is for: a new point's z² averages 1 with it (within 15 %), 3 or more without.
  CHECK(z2_with / tested == Approx(1.0).epsilon(0.15));
  CHECK(z2_without / tested > 3.0);
}

TEST_CASE("excess scatter settings are validated", "[accumulator][excess][settings]") {
  vmpp::PlaneFitSettings<double> s;
  s.excess_scatter_sigma = -1;
  CHECK_THROWS_WITH(s.validate(), Catch::Contains("excess_scatter_sigma"));
  s.excess_scatter_sigma = std::numeric_limits<double>::infinity();
  CHECK_THROWS_WITH(s.validate(), Catch::Contains("excess_scatter_sigma"));
  s.excess_scatter_sigma = 0;
  CHECK_NOTHROW(s.validate());
}
