// vmpp examples — motion compensation ("de-skew") of a LiDAR sweep: each point, measured at its own
// time, is moved into one reference frame through the trajectory of the sensor during the sweep:
//   p_ref = T_world_ref⁻¹ · T_world_body(t_j) · p_j
#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Geometry>

#include <vmpp/core/so3.hpp>

namespace vmpp_examples {

/// `pose_at(t)` gives T_world_body at time t (seconds, the same clock as t_start + dt). Points that are
/// not finite are dropped. Returns the points in the frame T_world_ref.
template <typename PointT, typename PoseAt>
std::vector<Eigen::Vector3d> deskew(const std::vector<PointT>& points_body, const std::vector<float>& dt_s, double t_start,
                                    const PoseAt& pose_at, const Eigen::Isometry3d& T_world_ref) {
  std::vector<Eigen::Vector3d> out;
  out.reserve(points_body.size());
  const Eigen::Isometry3d T_ref_world = T_world_ref.inverse();
  for (std::size_t i = 0; i < points_body.size(); ++i) {
    const Eigen::Vector3d p = points_body[i].template head<3>().template cast<double>();
    if (!p.allFinite() || i >= dt_s.size()) continue;
    out.push_back(T_ref_world * (pose_at(t_start + double(dt_s[i])) * p));
  }
  return out;
}

/// Pose of a body moving with constant body-frame angular rate ω and world-frame velocity v from
/// T0 at t = 0: T(t) = (R0·Exp(ω t), p0 + v t).
inline Eigen::Isometry3d constantTwistPose(const Eigen::Isometry3d& T0, const Eigen::Vector3d& omega_body,
                                           const Eigen::Vector3d& v_world, double t) {
  Eigen::Isometry3d T = T0;
  T.linear() = T0.linear() * vmpp::so3Exp<double>(omega_body * t);
  T.translation() = T0.translation() + v_world * t;
  return T;
}

}  // namespace vmpp_examples
