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

/// The body's pose at time t ∈ [0, period_s] of a sweep, in the frame of the body at the sweep's
/// end, when the body moved through the sweep as `motion` = T_world_prev⁻¹·T_world_end says at a
/// constant rate: body angular rate w = Log(R_m)/period, velocity u = t_m/period in the previous
/// end's frame, so T_end_body(t) = (R_mᵀ·Exp(w t), R_mᵀ(u t − t_m)), the identity at t = period.
class ConstantMotionInSweep {
 public:
  ConstantMotionInSweep(double period_s, const Eigen::Isometry3d& motion) : T_end_prev_(motion.inverse()) {
    const Eigen::AngleAxisd aa(motion.linear());
    w_ = aa.angle() * aa.axis() / period_s;
    v_end_ = T_end_prev_.linear() * (motion.translation() / period_s);
  }
  Eigen::Isometry3d T_end_body(double t) const { return constantTwistPose(T_end_prev_, w_, v_end_, t); }

 private:
  Eigen::Isometry3d T_end_prev_;
  Eigen::Vector3d w_, v_end_;
};

/// De-skew for an odometry without an IMU: the sweep's points (times dt_s, seconds after its start,
/// in [0, period_s]) moved into the body frame at the sweep's end by ConstantMotionInSweep.
/// `motion` is a prediction (constant velocity) or the alignment of this very sweep.
template <typename PointT>
std::vector<Eigen::Vector3d> deskewConstantMotion(const std::vector<PointT>& points_body, const std::vector<float>& dt_s,
                                                  double period_s, const Eigen::Isometry3d& motion) {
  const ConstantMotionInSweep m(period_s, motion);
  return deskew(points_body, dt_s, 0.0, [&](double t) { return m.T_end_body(t); }, Eigen::Isometry3d::Identity());
}

}  // namespace vmpp_examples
