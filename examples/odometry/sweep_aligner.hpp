// vmpp examples — continuous-time alignment of one LiDAR sweep to a VoxelMap: the sweep's points were
// measured at different times, so the unknowns are the body's poses at the sweep's start and at its
// end, and each point is placed by the pose interpolated at its own time (the model of CT-ICP,
// Dellenbach et al., ICRA 2022). Solving both poses with the points keeps the sweep's shape and its
// place consistent; de-skewing by a motion and then aligning the de-skewed sweep rigidly, again and
// again, is the fixed-point iteration of the same problem, and on the simulated corridor and street
// more than two such passes made vmpp_lo worse, up to losing the track (README, "vmpp_lo on the
// simulator").
//
//   T(s) = (R_b·Exp(s·φ), (1 − s)·t_b + s·t_e),  φ = Log(R_bᵀ R_e),  s ∈ [0, 1] the point's time
//   as a fraction of the sweep. Perturbations as the residual API's: R·Exp(δθ) (body), t + δt (world),
//   for the start [δθ_b δt_b] and the end [δθ_e δt_e]: a 12-vector.
//
// A continuity prior ties the start to the previous sweep's end (the two are the same instant).
// alignSweepToMap is compiled once, in sweep_aligner.cpp (the vmpp_odometry library).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include <vmpp/core/so3.hpp>
#include <vmpp/residual/point_to_plane.hpp>

#include "odometry/deskew.hpp"
#include "odometry/gauss_newton_aligner.hpp"
#include "odometry/voxel_grid.hpp"

namespace vmpp_examples {

/// Exp(w) and the right Jacobian J_r(w) together (Rodrigues' coefficients shared): the same
/// functions as vmpp::so3Exp and vmpp::so3RightJacobian, with one sin and one cos for both.
inline void so3ExpAndRightJacobian(const Eigen::Vector3d& w, Eigen::Matrix3d& E, Eigen::Matrix3d& Jr) {
  const double a2 = w.squaredNorm();
  const Eigen::Matrix3d W = vmpp::skew<double>(w);
  const Eigen::Matrix3d W2 = W * W;
  double c1, c2, c3;  // sin(a)/a, (1 − cos a)/a², (a − sin a)/a³
  if (a2 < 1e-12) {
    c1 = 1.0;
    c2 = 0.5;
    c3 = 1.0 / 6.0;
  } else {
    const double a = std::sqrt(a2), sa = std::sin(a), ca = std::cos(a);
    c1 = sa / a;
    c2 = (1.0 - ca) / a2;
    c3 = (a - sa) / (a2 * a);
  }
  E = Eigen::Matrix3d::Identity() + c1 * W + c2 * W2;
  Jr = Eigen::Matrix3d::Identity() - c2 * W + c3 * W2;
}

/// The body's motion through one sweep: the poses at its start and at its end, interpolated at
/// constant rate in between (the header's T(s)).
class SweepMotion {
 public:
  SweepMotion(const Eigen::Isometry3d& T_world_begin, const Eigen::Isometry3d& T_world_end)
      : Tb_(T_world_begin), Te_(T_world_end), phi_(so3Log(Tb_.linear().transpose() * Te_.linear())) {
    const Eigen::Matrix3d Jr = vmpp::so3RightJacobian<double>(phi_);
    Jr_inv_ = Jr.inverse();
    Jl_inv_ = Jr_inv_.transpose();  // J_l(φ) = J_r(φ)ᵀ
  }

  const Eigen::Isometry3d& begin() const { return Tb_; }
  const Eigen::Isometry3d& end() const { return Te_; }

  /// T_world_body at fraction s of the sweep.
  Eigen::Isometry3d at(double s) const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Tb_.linear() * vmpp::so3Exp<double>(s * phi_);
    T.translation() = (1.0 - s) * Tb_.translation() + s * Te_.translation();
    return T;
  }

  /// How the rotation at s moves with the ends', to first order: R(s) → R(s)·Exp(A_b δθ_b + A_e δθ_e)
  /// for R_b → R_b·Exp(δθ_b) and R_e → R_e·Exp(δθ_e). With Log(Exp(φ)Exp(δ)) ≈ φ + J_r⁻¹(φ)δ and
  /// Log(Exp(−δ)Exp(φ)) ≈ φ − J_l⁻¹(φ)δ:
  ///   A_e = s·J_r(sφ)·J_r⁻¹(φ),  A_b = Exp(−sφ) − s·J_r(sφ)·J_l⁻¹(φ)   (A_b = I, A_e = 0 at s = 0;
  ///   A_b = 0, A_e = I at s = 1).
  void rotationJacobians(double s, Eigen::Matrix3d& A_b, Eigen::Matrix3d& A_e) const {
    const Eigen::Matrix3d Jr_s = vmpp::so3RightJacobian<double>(s * phi_);
    A_e = s * Jr_s * Jr_inv_;
    A_b = vmpp::so3Exp<double>(-s * phi_) - s * Jr_s * Jl_inv_;
  }

  /// ∂h/∂[δθ_b δt_b δθ_e δt_e] of a point-to-plane residual h = n̂ᵀ(T(s)·p_body − c) for the point
  /// p_body measured at s, against a plane of world normal n̂ (fixed).
  Eigen::Matrix<double, 1, 12> residualJacobian(const Eigen::Vector3d& n_world, const Eigen::Vector3d& p_body,
                                                double s) const {
    Eigen::Matrix3d E, Jr_s;
    so3ExpAndRightJacobian(s * phi_, E, Jr_s);
    return residualJacobian(n_world, p_body, s, E, Jr_s);
  }

  /// The same with E = Exp(s·φ) and Jr_s = J_r(s·φ) given (so3ExpAndRightJacobian), as the alignment
  /// computes them once per point and iteration when it places the point.
  Eigen::Matrix<double, 1, 12> residualJacobian(const Eigen::Vector3d& n_world, const Eigen::Vector3d& p_body, double s,
                                                const Eigen::Matrix3d& E, const Eigen::Matrix3d& Jr_s) const {
    // ∂h/∂δθ at s (body perturbation): −n̂ᵀ R(s) [p]×, as the residual API's J_pose; then the chain
    // through rotationJacobians' A_b = Eᵀ − s·J_r(sφ)·J_l⁻¹(φ) (Exp(−sφ) = Exp(sφ)ᵀ) and
    // A_e = s·J_r(sφ)·J_r⁻¹(φ).
    const Eigen::RowVector3d J_rot = -(n_world.transpose() * Tb_.linear() * E) * vmpp::skew<double>(p_body);
    const Eigen::RowVector3d J_rot_Jr = s * (J_rot * Jr_s);
    Eigen::Matrix<double, 1, 12> J;
    J << J_rot * E.transpose() - J_rot_Jr * Jl_inv_, (1.0 - s) * n_world.transpose(), J_rot_Jr * Jr_inv_,
        s * n_world.transpose();
    return J;
  }

  /// Rotation vector φ = Log(R_bᵀ R_e) of the sweep.
  const Eigen::Vector3d& phi() const { return phi_; }

  /// The same motion with a 12-vector step applied to both ends.
  SweepMotion updated(const Eigen::Matrix<double, 12, 1>& delta) const {
    Eigen::Isometry3d b = Tb_, e = Te_;
    b.linear() = orthonormal(b.linear() * vmpp::so3Exp<double>(delta.segment<3>(0)));
    b.translation() += delta.segment<3>(3);
    e.linear() = orthonormal(e.linear() * vmpp::so3Exp<double>(delta.segment<3>(6)));
    e.translation() += delta.segment<3>(9);
    return SweepMotion(b, e);
  }

 private:
  static Eigen::Matrix3d orthonormal(const Eigen::Matrix3d& R) { return Eigen::Quaterniond(R).normalized().toRotationMatrix(); }

  Eigen::Isometry3d Tb_, Te_;
  Eigen::Vector3d phi_;
  Eigen::Matrix3d Jr_inv_, Jl_inv_;
};

/// A sweep's point with the fraction of the sweep at which it was measured.
struct SweepPoint {
  Eigen::Vector3d p_body;  ///< in the body frame at its own time
  double s;                ///< time since the sweep's start / sweep period, in [0, 1]
};

/// A sweep as the alignment takes it: `scan`, the cloud de-skewed into the end frame for a rigid
/// alignment, and `sweep`, each of its points in the body frame at its time.
struct PreparedSweep {
  std::vector<Eigen::Vector3d> scan;
  std::vector<SweepPoint> sweep;
};

/// Prepares a sweep from its raw points (body frame at their own times dt_s, seconds after the
/// sweep's start): de-skewed by `motion` at constant rate (deskewConstantMotion), down-sampled with
/// each cell's mean time (voxelGridDownsampleTimed), and each cell's body point at that time
/// recovered by the same motion. Non-finite points are dropped with their times; throws
/// std::invalid_argument when the sizes differ. face_merge_m: see voxelGridDownsample.
template <typename PointT>
PreparedSweep prepareSweep(const std::vector<PointT>& points_body, const std::vector<float>& dt_s, double period_s,
                           const Eigen::Isometry3d& motion, double leaf_m, double min_range_m, double max_range_m,
                           double face_merge_m = 0.0) {
  if (dt_s.size() != points_body.size())
    throw std::invalid_argument("prepareSweep: " + std::to_string(points_body.size()) + " points but " +
                                std::to_string(dt_s.size()) + " point times");
  std::vector<PointT> finite;
  std::vector<float> finite_dt;
  for (std::size_t j = 0; j < points_body.size(); ++j)
    if (points_body[j].allFinite()) finite.push_back(points_body[j]), finite_dt.push_back(dt_s[j]);
  const auto cells = voxelGridDownsampleTimed(deskewConstantMotion(finite, finite_dt, period_s, motion), finite_dt,
                                              leaf_m, min_range_m, max_range_m, face_merge_m);
  const ConstantMotionInSweep m(period_s, motion);
  PreparedSweep out;
  out.scan.reserve(cells.size());
  out.sweep.reserve(cells.size());
  for (const auto& c : cells) {
    out.scan.push_back(c.p);
    out.sweep.push_back({m.T_end_body(c.t_s).inverse() * c.p, std::clamp(c.t_s / period_s, 0.0, 1.0)});
  }
  return out;
}

/// A sweep point's rotation terms at the current motion estimate, Exp(sφ) and J_r(sφ): the
/// working buffer of alignSweepToMap (one per point, 144 bytes).
struct SweepPointRotation {
  Eigen::Matrix3d E, Jr;
};

/// What the points (12×12 H over [δθ_b δt_b δθ_e δt_e]) and the start's prior (information Ω_b)
/// tell of the end pose: the end's information with the start marginalised,
/// H_ee − H_eb (H_bb + Ω_b)⁻¹ H_be (the inverse of the end block of (H + diag(Ω_b, 0))⁻¹ where
/// that inverse exists).
inline Eigen::Matrix<double, 6, 6> endInformation(const Eigen::Matrix<double, 12, 12>& H,
                                                  const Eigen::Matrix<double, 6, 6>& Omega_begin) {
  const Eigen::Matrix<double, 6, 6> Hbb = H.topLeftCorner<6, 6>() + Omega_begin;
  const Eigen::Matrix<double, 6, 6> Hbe = H.topRightCorner<6, 6>();
  const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(Hbb);
  const Eigen::Matrix<double, 6, 6> I = H.bottomRightCorner<6, 6>() - Hbe.transpose() * ldlt.solve(Hbe);
  return 0.5 * (I + I.transpose());
}

struct SweepAlignResult {
  /// The end pose, its covariance (the end's block of the 12×12 H⁻¹ M H⁻¹ with the errors the
  /// points of one plane share, shared_plane_covariance.hpp; of H⁻¹ with
  /// AlignSettings::shared_plane_errors off; plus the sweep's motion model error when
  /// AlignSettings::sweep_model_* are set; [δθ_e δt_e]), iterations,
  /// residuals, convergence, and the end block's relative minimum information; with an end prior,
  /// the end's information from the points and the start's prior (endInformation) in units of the
  /// end prior's (AlignResult::points_over_prior_information).
  AlignResult end;
  Eigen::Isometry3d T_world_begin = Eigen::Isometry3d::Identity();
};

/// Aligns a sweep to the map, both ends free, from `start` (e.g. the previous sweep's end and the
/// rigid alignment of this sweep). The continuity prior is the start's Gaussian about
/// T_world_begin_prior with covariance cov_begin_prior ([δθ δt], on Log(R_priorᵀR_b) and t_b − t_prior).
/// The gate and the Huber kernel are alignToMap's, on the end pose (AlignSettings' prior sigmas
/// for it, halving every iteration). `scan_end` receives the points in the end frame for the final
/// motion, T_end⁻¹·T(s)·p: the de-skewed sweep to insert at the end pose. `workspace` holds the
/// matcher's output and the threads (AlignSettings::threads; the result is bitwise the same for any
/// count) and `rotations` each point's rotation terms: pass the same two (members of the odometry)
/// on every call and, once they have grown to a sweep's size, the alignment allocates nothing. `end_prior`, when given, adds a Gaussian on the end pose (a motion model's
/// prediction, PosePrior); the end's covariance and relative minimum information then include it.
SweepAlignResult alignSweepToMap(const vmpp::PointToPlaneMatcher<double>& matcher,
                                 const std::vector<SweepPoint>& sweep, const vmpp::PointNoiseModeld& noise,
                                 const SweepMotion& start, const Eigen::Isometry3d& T_world_begin_prior,
                                 const Eigen::Matrix<double, 6, 6>& cov_begin_prior, const AlignSettings& a,
                                 AlignWorkspace& workspace, std::vector<SweepPointRotation>& rotations,
                                 std::vector<Eigen::Vector3d>& scan_end, const PosePrior* end_prior = nullptr);

/// The same with a per-point buffer of its own (allocated on every call).
SweepAlignResult alignSweepToMap(const vmpp::PointToPlaneMatcher<double>& matcher,
                                 const std::vector<SweepPoint>& sweep, const vmpp::PointNoiseModeld& noise,
                                 const SweepMotion& start, const Eigen::Isometry3d& T_world_begin_prior,
                                 const Eigen::Matrix<double, 6, 6>& cov_begin_prior, const AlignSettings& a,
                                 AlignWorkspace& workspace,
                                 std::vector<Eigen::Vector3d>& scan_end, const PosePrior* end_prior = nullptr);

}  // namespace vmpp_examples
