// vmpp examples — iterated Gauss–Newton alignment of a body-frame cloud to a VoxelMap through the
// public residual API: re-match every iteration, Huber kernel on the normalised residual, and a
// gate that accounts for the pose uncertainty (wide while the pose is uncertain, shrinking to the
// post-fit covariance H⁻¹ as the iterations converge).
#pragma once

#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include <vmpp/core/so3.hpp>
#include <vmpp/residual/point_to_plane.hpp>

#include "odometry/chunked_residuals.hpp"
#include "odometry/shared_plane_covariance.hpp"

namespace vmpp_examples {

struct AlignSettings {
  int max_iterations = 30;
  /// Prior uncertainty of the initial pose, used to widen the gate at the first iterations; it
  /// halves every iteration (never below the post-fit covariance).
  double prior_rotation_sigma_rad = 0.05;
  double prior_translation_sigma_m = 0.5;
  /// Huber threshold on |h|/σ_h.
  double huber_k = 1.5;
  /// Stop when the update is below both.
  double converged_rotation_rad = 1e-5;
  double converged_translation_m = 1e-4;
  /// Threads that match the points and form the normal equations each iteration, chunk by chunk
  /// (chunked_residuals.hpp; the threads are kept in the caller's AlignWorkspace); 1 works on the
  /// calling thread. The result is bitwise the same for any count.
  unsigned threads = 1;
  /// With threads > 1: how long a helper polls for the next pass before it sleeps, µs (WorkerPool).
  /// 0 sleeps at once: less CPU time while the caller works alone, and every pass then waits
  /// about 20 µs to wake the helpers.
  unsigned thread_poll_us = WorkerPool::kDefaultSpinMicroseconds;
  /// The result's covariance counts the error that the residuals on one plane share
  /// (shared_plane_covariance.hpp: H⁻¹ M H⁻¹); false gives H⁻¹, which takes each residual's plane
  /// error as its own and is too small where many points match few planes.
  bool shared_plane_errors = true;
  /// alignSweepToMap only (alignToMap ignores them): how far the true motion may depart from the
  /// sweep's constant-rate interpolation T(s), 1σ at the middle of the sweep (rad, m). A constant
  /// acceleration u through the sweep departs from the chord between its ends by 4·s(1 − s)·u·T²/8
  /// at s, with perturbation R(s)·Exp(δθ), t(s) + δt; the interpolation cannot follow it. With these
  /// above 0, the end pose's covariance counts that departure as a consider parameter (Schmidt):
  /// + K Σ_u Kᵀ, K = H⁻¹ Σᵢ wᵢ Jᵢᵀ Gᵢ, Gᵢ = 4sᵢ(1 − sᵢ)·∂hᵢ/∂(δθ, δt) at sᵢ, Σ_u = diag(σ_rot², σ_trans²).
  /// The estimate itself is unchanged. 0 (default): the interpolation is taken as exact.
  double sweep_model_rotation_sigma_rad = 0.0;
  double sweep_model_translation_sigma_m = 0.0;
};

/// Log of a rotation matrix as a rotation vector.
inline Eigen::Vector3d so3Log(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

/// A Gaussian prior on a pose, in the aligners' perturbation (R·Exp(δθ), t + δt): the pose's
/// deviation r = [Log(R_priorᵀR); t − t_prior] costs ½ rᵀ Ω r. With it the normal equations are
/// those of the maximum a posteriori pose (the prediction as a measurement, as in an iterated
/// Kalman update): where the map constrains the pose well, Ω is negligible against the points'
/// information; in a direction the map leaves weak or free, the pose stays with the prior instead
/// of following the noise.
struct PosePrior {
  Eigen::Isometry3d T_world_body = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();  ///< Ω, [δθ δt]

  /// Diagonal Ω from 1σ sigmas; a sigma of 0 leaves that block out (no prior there).
  static PosePrior fromSigmas(const Eigen::Isometry3d& T, double rotation_sigma_rad, double translation_sigma_m) {
    PosePrior p;
    p.T_world_body = T;
    if (rotation_sigma_rad > 0)
      p.information.topLeftCorner<3, 3>().diagonal().setConstant(1.0 / (rotation_sigma_rad * rotation_sigma_rad));
    if (translation_sigma_m > 0)
      p.information.bottomRightCorner<3, 3>().diagonal().setConstant(1.0 / (translation_sigma_m * translation_sigma_m));
    return p;
  }

  /// Adds the prior's terms at pose T to H and g (6×6 and 6×1 blocks, [δθ δt]):
  /// ∂r/∂δθ = J_r⁻¹(Log(R_priorᵀR)), ∂r/∂δt = I.
  template <typename MatH, typename VecG>
  void addTo(const Eigen::Isometry3d& T, MatH&& H, VecG&& g) const {
    Eigen::Matrix<double, 6, 1> r;
    r.head<3>() = so3Log(T_world_body.linear().transpose() * T.linear());
    r.tail<3>() = T.translation() - T_world_body.translation();
    Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Identity();
    J.topLeftCorner<3, 3>() = vmpp::so3RightJacobian<double>(r.head<3>()).inverse();
    const Eigen::Matrix<double, 6, 6> JtO = J.transpose() * information;
    H += JtO * J;
    g += JtO * r;
  }
};

struct AlignResult {
  Eigen::Isometry3d T_world_body = Eigen::Isometry3d::Identity();
  /// [δθ δt]: of the last step, H⁻¹ M H⁻¹ with the errors the residuals of one plane share
  /// (AlignSettings::shared_plane_errors; H⁻¹ without), the pose prior's information included
  /// when one is given; or
  /// the prior (AlignSettings' sigmas) when no step was solved (fewer than 6 residuals at the first
  /// iteration, or a singular H).
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();
  int iterations = 0;
  std::size_t residuals = 0;       ///< residuals of the last iteration
  bool converged = false;
  /// Smallest eigenvalue of H relative to the largest: near 0 means a degenerate geometry.
  double relative_min_information = 0.0;
  /// With a pose prior, the points' information measured in the prior's: the generalised
  /// eigenvalues λ of H_points v = λ Ω_prior v at the last iteration, ascending
  /// (informationOverPrior). λ < 1 in a direction v: the points tell less there than the prior
  /// does, and the pose along v is more the prediction than the map. Unlike
  /// relative_min_information this does not compare radians with metres. +∞ without a prior (or
  /// with a prior that leaves a direction free); 0 with a prior when too few points matched to
  /// solve a step.
  Eigen::Matrix<double, 6, 1> points_over_prior_information =
      Eigen::Matrix<double, 6, 1>::Constant(std::numeric_limits<double>::infinity());
};

/// The generalised eigenvalues λ of H v = λ Ω v, ascending: in each direction, the information H
/// holds in units of Ω's. Invariant under any change of coordinates (rad against m, body against
/// world): with S invertible, (SᵀHS, SᵀΩS) has the same λ. +∞ for all six when Ω is not positive
/// definite or H is not finite.
inline Eigen::Matrix<double, 6, 1> informationOverPrior(const Eigen::Matrix<double, 6, 6>& H,
                                                        const Eigen::Matrix<double, 6, 6>& Omega) {
  const Eigen::Matrix<double, 6, 1> none = Eigen::Matrix<double, 6, 1>::Constant(std::numeric_limits<double>::infinity());
  if (!H.allFinite() || !Omega.allFinite()) return none;
  const Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(Omega);
  if (llt.info() != Eigen::Success) return none;
  // L⁻¹ H L⁻ᵀ, whose ordinary eigenvalues are the generalised ones.
  Eigen::Matrix<double, 6, 6> C = llt.matrixL().solve(H);
  C = llt.matrixL().solve(Eigen::Matrix<double, 6, 6>(C.transpose()));
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(0.5 * (C + C.transpose()), Eigen::EigenvaluesOnly);
  return es.info() == Eigen::Success ? Eigen::Matrix<double, 6, 1>(es.eigenvalues()) : none;
}

/// Re-matching can alternate between two associations of equal merit (a point at the gate of a
/// plane, or on the border of two voxels' planes): the step then flips sign from one iteration to
/// the next and never falls below the thresholds. True when the step `delta` is small (its
/// rotation and translation parts below 10× the convergence thresholds) and undoes `last_delta`
/// (their sum below a tenth of it): both aligners then end the iterations halfway between the two.
template <int N>
bool smallStepUndoesLast(const Eigen::Matrix<double, N, 1>& delta, const Eigen::Matrix<double, N, 1>& last_delta,
                         bool first_iteration, const Eigen::Vector3d& rotation, const Eigen::Vector3d& translation,
                         const AlignSettings& s) {
  const bool small =
      rotation.norm() < 10 * s.converged_rotation_rad && translation.norm() < 10 * s.converged_translation_m;
  return small && !first_iteration && (delta + last_delta).norm() < 0.1 * delta.norm();
}

/// The weight of one residual in every solve of both aligners: wᵢ = ψ(zᵢ)/σᵢ² with the Huber weight
/// ψ(z) = min(1, k/z) on z = |h|/√(σ² + J Σ_pose Jᵀ): h normalised by its predicted spread with the
/// pose uncertainty included (the same variance the gate uses), so that while the pose is uncertain
/// a correct match far off is not down-weighted; as cov_pose shrinks this becomes the plain kernel
/// on h/σ_h.
inline double huberWeight(const vmpp::PointToPlaneResidual<double>& r, const Eigen::Matrix<double, 6, 6>& cov_pose,
                          double huber_k) {
  const double spread2 = r.variance + (r.J_pose * cov_pose * r.J_pose.transpose())(0, 0);
  const double z = std::abs(r.h) / std::sqrt(spread2);
  return (z <= huber_k ? 1.0 : huber_k / z) / r.variance;
}

/// Gauss–Newton normal equations H = Σ wᵢJᵢᵀJᵢ, g = Σ wᵢJᵢᵀhᵢ over the residuals' pose Jacobians,
/// with wᵢ from huberWeight, summed in the residuals' order.
inline void huberNormalEquations(const std::vector<vmpp::PointToPlaneResidual<double>>& residuals,
                                 const Eigen::Matrix<double, 6, 6>& cov_pose, double huber_k,
                                 Eigen::Matrix<double, 6, 6>& H, Eigen::Matrix<double, 6, 1>& g) {
  H.setZero();
  g.setZero();
  for (const auto& r : residuals) {
    const double w = huberWeight(r, cov_pose, huber_k);
    H.noalias() += w * r.J_pose.transpose() * r.J_pose;
    g.noalias() += w * r.J_pose.transpose() * r.h;
  }
}

/// The covariance of the pose huberNormalEquations' H (with `prior_information` added) solves for,
/// counting the error the residuals of one plane share (SharedPlaneCovariance). False, leaving
/// `cov` alone, where H is singular.
inline bool sharedPlanePoseCovariance(const ChunkedResiduals& residuals, const Eigen::Matrix<double, 6, 6>& cov_pose,
                                      double huber_k, const Eigen::Matrix<double, 6, 6>& H,
                                      const Eigen::Matrix<double, 6, 6>& prior_information,
                                      Eigen::Matrix<double, 6, 6>& cov) {
  thread_local SharedPlaneCovariance<6> shared;
  shared.clear();
  residuals.forEach([&](const vmpp::PointToPlaneResidual<double>& r) {
    shared.add(r, r.J_pose, huberWeight(r, cov_pose, huber_k));
  });
  return shared.covariance(H, prior_information, cov);
}

/// One matching pass of `cloud_body` at T_world_body into workspace.residuals, with its
/// huberNormalEquations: each chunk's part is formed on the thread that matched it (on `pool`, or
/// the calling thread without one) and the parts are added in chunk order, so H and g are
/// bitwise the same for any thread count. Each part is summed in locals and stored once: parts
/// share no cache line (NormalEquations), but summing into one would write to memory at every
/// residual. Returns the residual count.
template <typename Cloud>
std::size_t matchHuberNormalEquations(const vmpp::PointToPlaneMatcher<double>& matcher, const Cloud& cloud_body,
                                      const Eigen::Isometry3d& T_world_body, const vmpp::PointNoiseModeld& noise,
                                      const Eigen::Matrix<double, 6, 6>& cov_gate, double huber_k,
                                      AlignWorkspace& workspace, WorkerPool* pool, Eigen::Matrix<double, 6, 6>& H,
                                      Eigen::Matrix<double, 6, 1>& g) {
  const std::size_t n = vmpp::PointCloudTraits<Cloud>::size(cloud_body);
  std::vector<NormalEquations<6>>& parts = workspace.rigid_parts;
  if (parts.size() < ChunkedResiduals::chunksFor(n)) parts.resize(ChunkedResiduals::chunksFor(n));
  workspace.residuals.match(
      matcher, cloud_body, n, T_world_body, noise, &cov_gate, pool, [](std::size_t, std::size_t, std::size_t) {},
      [&](std::size_t k, const std::vector<vmpp::PointToPlaneResidual<double>>& chunk) {
        Eigen::Matrix<double, 6, 6> Hk;
        Eigen::Matrix<double, 6, 1> gk;
        huberNormalEquations(chunk, cov_gate, huber_k, Hk, gk);
        parts[k].H = Hk;
        parts[k].g = gk;
      });
  sumInOrder(parts, workspace.residuals.chunks(), H, g);
  return workspace.residuals.size();
}

/// Aligns `cloud_body` to the map from the initial guess T_world_body. `workspace` holds the
/// matcher's output, overwritten every iteration (it keeps the last iteration's residuals), and the
/// threads: pass the same one on every call (a member of the odometry) and, once it has grown to a
/// scan's size, alignment allocates nothing. With `pose_prior`
/// the steps minimise the residuals plus the prior (PosePrior); the covariance is then the
/// posterior's, while relative_min_information stays the map's alone (what the points constrain).
template <typename Cloud>
AlignResult alignToMap(const vmpp::PointToPlaneMatcher<double>& matcher, const Cloud& cloud_body,
                       const vmpp::PointNoiseModeld& noise, const Eigen::Isometry3d& T_init, const AlignSettings& s,
                       AlignWorkspace& workspace, const PosePrior* pose_prior = nullptr) {
  const ChunkedResiduals& residuals = workspace.residuals;
  WorkerPool* pool = workspace.pool(s.threads, s.thread_poll_us);
  AlignResult res;
  res.T_world_body = T_init;
  Eigen::Matrix<double, 6, 6> prior = Eigen::Matrix<double, 6, 6>::Zero();
  prior.topLeftCorner<3, 3>().diagonal().setConstant(s.prior_rotation_sigma_rad * s.prior_rotation_sigma_rad);
  prior.bottomRightCorner<3, 3>().diagonal().setConstant(s.prior_translation_sigma_m * s.prior_translation_sigma_m);
  Eigen::Matrix<double, 6, 6> cov_gate = prior;
  res.covariance = prior;  // what is known of the pose until a step is solved
  Eigen::Matrix<double, 6, 1> last_delta = Eigen::Matrix<double, 6, 1>::Zero();
  for (int it = 0; it < s.max_iterations; ++it) {
    res.iterations = it + 1;
    Eigen::Matrix<double, 6, 6> H;
    Eigen::Matrix<double, 6, 1> g;
    matchHuberNormalEquations(matcher, cloud_body, res.T_world_body, noise, cov_gate, s.huber_k, workspace, pool, H, g);
    res.residuals = residuals.size();
    if (residuals.size() < 6) {
      if (pose_prior) res.points_over_prior_information.setZero();  // no step: the points told nothing
      return res;
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(H, Eigen::EigenvaluesOnly);
    res.relative_min_information = es.eigenvalues()(0) / es.eigenvalues()(5);
    // The prior's terms, kept apart: the shared-plane covariance needs its information alone.
    Eigen::Matrix<double, 6, 6> prior_information = Eigen::Matrix<double, 6, 6>::Zero();
    if (pose_prior) {
      Eigen::Matrix<double, 6, 1> prior_g = Eigen::Matrix<double, 6, 1>::Zero();
      pose_prior->addTo(res.T_world_body, prior_information, prior_g);
      res.points_over_prior_information = informationOverPrior(H, prior_information);
      H += prior_information;
      g += prior_g;
    }
    const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H);
    Eigen::Matrix<double, 6, 1> delta = -ldlt.solve(g);
    if (!delta.allFinite()) return res;
    // A 2-cycle of re-matching ends halfway (smallStepUndoesLast). Measured: a floor and two walls
    // of noise-free points on voxel faces, aligned to their own map, 2-cycle of 1.4·10⁻⁴ m.
    const bool cycle = smallStepUndoesLast<6>(delta, last_delta, it == 0, delta.head<3>(), delta.tail<3>(), s);
    if (cycle) delta *= 0.5;
    last_delta = delta;
    const bool converged = cycle || (delta.head<3>().norm() < s.converged_rotation_rad &&
                                     delta.tail<3>().norm() < s.converged_translation_m);
    Eigen::Matrix3d R = res.T_world_body.linear() * vmpp::so3Exp<double>(delta.head<3>());
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
    R = svd.matrixU() * svd.matrixV().transpose();  // keep R orthonormal
    res.T_world_body.linear() = R;
    res.T_world_body.translation() += delta.tail<3>();
    res.covariance = ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
    // The returned covariance, at the last iteration: with the shared plane errors (the gate of
    // the iterations keeps H⁻¹).
    if ((converged || it + 1 == s.max_iterations) && s.shared_plane_errors)
      sharedPlanePoseCovariance(residuals, cov_gate, s.huber_k, H, prior_information, res.covariance);
    prior *= 0.25;  // σ halves
    cov_gate = prior + res.covariance;
    if (converged) {
      res.converged = true;
      return res;
    }
  }
  return res;
}

/// Same, with a workspace of its own (allocated, and its threads started, on every call).
template <typename Cloud>
AlignResult alignToMap(const vmpp::PointToPlaneMatcher<double>& matcher, const Cloud& cloud_body,
                       const vmpp::PointNoiseModeld& noise, const Eigen::Isometry3d& T_init,
                       const AlignSettings& s = {}) {
  AlignWorkspace workspace;
  return alignToMap(matcher, cloud_body, noise, T_init, s, workspace);
}

// The odometry's cloud type is compiled once, in gauss_newton_aligner.cpp (the vmpp_odometry
// library): GCC 12 spends about 24 s on this alignment in every file that instantiates it. Other
// cloud types are instantiated where they are used.
extern template AlignResult alignToMap(const vmpp::PointToPlaneMatcher<double>&, const std::vector<Eigen::Vector3d>&,
                                       const vmpp::PointNoiseModeld&, const Eigen::Isometry3d&, const AlignSettings&,
                                       AlignWorkspace&, const PosePrior*);
extern template AlignResult alignToMap(const vmpp::PointToPlaneMatcher<double>&, const std::vector<Eigen::Vector3d>&,
                                       const vmpp::PointNoiseModeld&, const Eigen::Isometry3d&, const AlignSettings&);

}  // namespace vmpp_examples
