// SPDX-License-Identifier: BSD-3-Clause
// vmpp — point-to-plane residuals against a VoxelMap for any Kalman filter or optimiser
// (VoxelMap++ eq. 12–14, DESIGN §6).
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "vmpp/core/chi_square.hpp"
#include "vmpp/core/plane.hpp"
#include "vmpp/core/point_noise_model.hpp"
#include "vmpp/core/types.hpp"
#include "vmpp/map/point_cloud_traits.hpp"
#include "vmpp/map/voxel_map.hpp"

namespace vmpp {

/// Settings of the residual search and gate.
template <typename Scalar>
struct ResidualSettings {
  /// Two-sided gate in standard deviations: keep h²/σ² < gate_sigma² (3σ: χ²₁ at 99.73%). σ² is the
  /// residual variance plus the pose term when a pose covariance is given. The reference code gates
  /// the signed h, so every outlier behind the plane passes.
  Scalar gate_sigma = Scalar(3);
  /// When the point's own voxel has no plane or fails the gate, also try the face neighbours on the
  /// point's nearer side of each axis, and keep the most likely plane.
  bool search_neighbours = true;
  /// Match against planes of voxels still collecting points (their own fit), not only converged ones.
  bool use_unconverged_planes = true;

  void validate() const {
    if (!std::isfinite(gate_sigma) || !(gate_sigma > Scalar(0)))
      throw std::invalid_argument("vmpp::ResidualSettings::gate_sigma must be finite and > 0");
  }
};

/// One point-to-plane residual and its derivatives.
///
/// Pose convention: T_world_body = (R, t) perturbed as R·Exp(δθ) (right, body frame) and t + δt
/// (world frame), ordered [δθx δθy δθz δtx δty δtz]:
///   h = n̂ᵀ(R p_b + t − c) + δ/‖Ω‖,  ∂h/∂δθ = −n̂ᵀ R [p_b]×,  ∂h/∂δt = n̂ᵀ,  ∂h/∂p_world = n̂ᵀ.
template <typename Scalar>
struct PointToPlaneResidual {
  Scalar h = Scalar(0);          ///< signed distance of the world point from the plane, m
  Scalar variance = Scalar(0);   ///< σ_h² = J_plane Σ_plane J_planeᵀ + n̂ᵀ R Σ_pb Rᵀ n̂, m² (eq. 14)
  Vec3<Scalar> normal_world = Vec3<Scalar>::UnitZ();  ///< n̂ of the matched plane
  Vec3<Scalar> p_world = Vec3<Scalar>::Zero();
  Eigen::Matrix<Scalar, 1, 6> J_pose = Eigen::Matrix<Scalar, 1, 6>::Zero();  ///< ∂h/∂[δθ δt]
  Eigen::Matrix<Scalar, 1, 3> J_point_world = Eigen::Matrix<Scalar, 1, 3>::Zero();  ///< ∂h/∂p_world
  Eigen::Matrix<Scalar, 1, 3> J_plane = Eigen::Matrix<Scalar, 1, 3>::Zero();  ///< ∂h/∂(a, b, δ)
  /// The matched plane, owned by the map and valid until its next insert: an optimiser can keep
  /// re-evaluating the residual against it (evaluate()) while the correspondence is fixed.
  const Plane<Scalar>* plane = nullptr;
  std::uint32_t father_id = 0;   ///< root voxel id of the plane (own voxel id for unconverged planes)
  std::uint32_t point_index = 0; ///< index of the input point (batch form)
  bool converged_plane = false;  ///< matched a converged voxel's father
};

/// Point-to-plane residuals against a map it references (not owns).
///
/// Thread-safety: all members are const and the map is only read, so any number of threads may
/// compute residuals concurrently while nobody inserts into the map.
template <typename Scalar>
class PointToPlaneMatcher {
 public:
  using Vector3 = Vec3<Scalar>;
  using Matrix3 = Mat3<Scalar>;
  using Matrix6 = Mat6<Scalar>;
  using Pose = Eigen::Transform<Scalar, 3, Eigen::Isometry>;
  using Residual = PointToPlaneResidual<Scalar>;

  /// Throws std::invalid_argument for invalid settings.
  explicit PointToPlaneMatcher(const VoxelMap<Scalar>& map, const ResidualSettings<Scalar>& settings = {})
      : map_(&map), settings_(settings) {
    settings_.validate();
  }

  const ResidualSettings<Scalar>& settings() const noexcept { return settings_; }

  /// Residual of one body point with its body covariance; empty when no plane passes the gate (or
  /// the input is not finite). With cov_pose (6x6, [δθ δt]) the gate also accounts for the pose
  /// uncertainty, J_pose Σ_pose J_poseᵀ, so that an uncertain prediction searches wider; the
  /// reported variance never includes it.
  std::optional<Residual> match(const Vector3& p_body, const Pose& T_world_body, const Matrix3& cov_body,
                                const Matrix6* cov_pose = nullptr) const {
    if (!p_body.allFinite() || !cov_body.allFinite()) return std::nullopt;
    const Matrix3 R = T_world_body.linear();
    const Vector3 p_world = R * p_body + T_world_body.translation();
    const auto key = voxelKeyOf<Scalar>(p_world, map_->settings().voxel_size_m);
    if (!key) return std::nullopt;

    std::optional<Residual> best;
    Scalar best_z2 = Scalar(0), best_var = Scalar(0);
    const Scalar gate2 = settings_.gate_sigma * settings_.gate_sigma;
    const auto consider = [&](const VoxelKey& k) {
      const auto m = map_->lookup(k);
      if (!m || (!m->converged && !settings_.use_unconverged_planes)) return;
      // Value and variance first; the pose Jacobian only for a candidate the gate may keep.
      Residual r;
      const Vector3 a = evaluateValue(*m->plane, R, p_world, cov_body, r);
      // A plane whose covariance has lost its meaning cannot give a likelihood: skip it.
      if (!(r.variance > Scalar(0)) || !std::isfinite(r.variance)) return;
      Scalar gate_var = r.variance;
      if (cov_pose) {
        evaluatePoseJacobian(p_body, a, r);
        gate_var += (r.J_pose * (*cov_pose) * r.J_pose.transpose())(0, 0);
      }
      const Scalar z2 = r.h * r.h / gate_var;
      if (!(z2 < gate2)) return;  // two-sided: |h| beyond the gate on either side
      // Most likely plane: highest Gaussian density of h, i.e. smallest z² + log σ².
      if (best && !(z2 + std::log(gate_var / best_var) < best_z2)) return;
      if (!cov_pose) evaluatePoseJacobian(p_body, a, r);
      r.plane = m->plane;
      r.father_id = m->father_id;
      r.converged_plane = m->converged;
      best.emplace(r);
      best_z2 = z2;
      best_var = gate_var;
    };
    consider(*key);
    if (!best && settings_.search_neighbours) {
      const Scalar size = map_->settings().voxel_size_m;
      const Vector3 centre = key->template centre<Scalar>(size);
      for (int axis = 0; axis < 3; ++axis) {
        const int step = p_world(axis) >= centre(axis) ? 1 : -1;  // the nearer face
        VoxelKey k = *key;
        std::int32_t* comp[3] = {&k.x, &k.y, &k.z};
        if (std::abs(static_cast<std::int64_t>(*comp[axis]) + step) > kMaxVoxelKeyComponent) continue;
        *comp[axis] += step;
        consider(k);
      }
    }
    return best;
  }

  /// Batch form: residuals of every point of `cloud_body` with covariances from `noise`, appended to
  /// `out` after clearing it (its capacity is reused, so a caller-owned buffer allocates only when
  /// it grows). point_index says which input point each residual belongs to. Returns out.size().
  template <typename Cloud>
  std::size_t matchAll(const Cloud& cloud_body, const Pose& T_world_body, const PointNoiseModel<Scalar>& noise,
                       std::vector<Residual>& out, const Matrix6* cov_pose = nullptr) const {
    return matchRange(cloud_body, 0, PointCloudTraits<Cloud>::size(cloud_body), T_world_body, noise, out, cov_pose);
  }

  /// Same for the points [begin, end) of the cloud (used by the parallel helper).
  template <typename Cloud>
  std::size_t matchRange(const Cloud& cloud_body, std::size_t begin, std::size_t end, const Pose& T_world_body,
                         const PointNoiseModel<Scalar>& noise, std::vector<Residual>& out,
                         const Matrix6* cov_pose = nullptr) const {
    using Traits = PointCloudTraits<Cloud>;
    out.clear();
    for (std::size_t i = begin; i < end; ++i) {
      const Vector3 p = Traits::template point<Scalar>(cloud_body, i);
      auto r = match(p, T_world_body, noise.sensorCovariance(p), cov_pose);
      if (r) {
        r->point_index = static_cast<std::uint32_t>(i);
        out.push_back(*r);
      }
    }
    return out.size();
  }

  /// h, σ_h² and the Jacobians of a body point (body covariance cov_body) against a given plane
  /// (eq. 12–14), no gate. With a = Rᵀn̂: ∂h/∂δθ = −n̂ᵀR[p_b]× = (p_b × a)ᵀ and n̂ᵀRΣ_bRᵀn̂ = aᵀΣ_b a.
  static Residual evaluate(const Plane<Scalar>& plane, const Vector3& p_body, const Matrix3& R_world_body,
                           const Vector3& p_world, const Matrix3& cov_body) {
    Residual r;
    evaluatePoseJacobian(p_body, evaluateValue(plane, R_world_body, p_world, cov_body, r), r);
    return r;
  }

 private:
  /// h, n̂, ∂h/∂p_world, ∂h/∂(a, b, δ) and σ_h² into r; returns a = Rᵀn̂ for the pose Jacobian.
  static Vector3 evaluateValue(const Plane<Scalar>& plane, const Matrix3& R_world_body, const Vector3& p_world,
                               const Matrix3& cov_body, Residual& r) {
    r.p_world = p_world;
    r.h = plane.signedDistance(p_world, &r.J_plane, &r.normal_world);
    r.J_point_world = r.normal_world.transpose();
    const Vector3 a = R_world_body.transpose() * r.normal_world;
    r.variance = (r.J_plane * plane.covariance() * r.J_plane.transpose())(0, 0) + a.dot(cov_body * a);
    return a;
  }

  /// ∂h/∂[δθ δt] into r, from a = Rᵀn̂ (needs r.normal_world).
  static void evaluatePoseJacobian(const Vector3& p_body, const Vector3& a, Residual& r) {
    r.J_pose.template leftCols<3>() = p_body.cross(a).transpose();
    r.J_pose.template rightCols<3>() = r.normal_world.transpose();
  }

  const VoxelMap<Scalar>* map_;
  ResidualSettings<Scalar> settings_;
};

}  // namespace vmpp
