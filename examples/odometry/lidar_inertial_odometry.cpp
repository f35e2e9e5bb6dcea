// vmpp examples — LidarInertialOdometry's scan update and initialisation (declared and documented
// in lidar_inertial_odometry.hpp), compiled once into the vmpp_odometry library: the 18-state
// products and solves are among the most expensive templates of the examples to compile.
#include "odometry/lidar_inertial_odometry.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

#include "odometry/deskew.hpp"
#include "odometry/gauss_newton_aligner.hpp"
#include "odometry/shared_plane_covariance.hpp"

namespace vmpp_examples {

LioScanResult LidarInertialOdometry::processScan(const std::vector<Eigen::Vector3f>& points_lidar,
                                                 const std::vector<float>& dt_s, double t_start, double t_end) {
  if (points_lidar.size() != dt_s.size())
    throw std::invalid_argument("processScan: " + std::to_string(points_lidar.size()) + " points but " +
                                std::to_string(dt_s.size()) + " point times");
  LioScanResult out;
  out.t = t_end;
  if (!initialised_) {
    pending_.push_back(Pending{points_lidar, t_end});
    if (imu_.empty() || imu_.back().t < s_.init_static_s) return out;
    initialise();
    out.initialised = true;
    out.T_world_body = x_.pose();
    out.cov_pose = P_.topLeftCorner<6, 6>();
    return out;
  }
  out.initialised = true;
  if (t_end <= t_) throw std::invalid_argument("processScan: scan ends before the previous one");
  if (imu_.empty() || imu_.back().t < t_end - 0.05)
    throw std::runtime_error("processScan: no IMU data up to the scan end t = " + std::to_string(t_end));
  // 1. Propagate to the scan end, keeping the states for the de-skew.
  states_.clear();
  states_.push_back(Sample{t_, x_, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()});
  while (t_ < t_end) {
    // The IMU interval [t_, t_next) uses the mean of the samples bracketing it.
    std::size_t k = 0;
    while (k + 1 < imu_.size() && imu_[k + 1].t <= t_) ++k;
    const ImuMeasurement& a = imu_[k];
    const ImuMeasurement& b = k + 1 < imu_.size() ? imu_[k + 1] : imu_[k];
    const double t_next = std::min(t_end, b.t > t_ ? b.t : t_end);
    const double dt = t_next - t_;
    const Eigen::Vector3d gyro = 0.5 * (a.gyro + b.gyro), acc = 0.5 * (a.acc + b.acc);
    states_.back().gyro = gyro;
    states_.back().acc = acc;
    const Matrix18d F = propagationJacobian(x_, gyro, acc, dt);
    x_ = propagateNominal(x_, gyro, acc, dt);
    P_ = F * P_ * F.transpose() + processNoise(s_.imu, dt);
    t_ = t_next;
    states_.push_back(Sample{t_, x_, gyro, acc});
    while (imu_.size() > 2 && imu_[1].t <= t_) imu_.pop_front();
  }
  // 2. De-skew every point to the body frame at t_end, then down-sample.
  // The pose at time t from the propagated state before it (IMU interval kept constant within).
  std::size_t j = 0;
  const auto pose_at = [&](double t) {
    if (t < states_[j].t) j = 0;
    while (j + 1 < states_.size() && states_[j + 1].t <= t) ++j;
    const Sample& st = states_[j];
    // The LiDAR's pose (points are in the LiDAR frame): the state propagated to t.
    return propagateNominal(st.x, st.gyro, st.acc, t - st.t).pose() * s_.T_body_lidar;
  };
  deskewed_ = deskew(points_lidar, dt_s, t_start, pose_at, x_.pose());
  const auto scan = downsampleBody(deskewed_);
  out.points = scan.size();
  // 3. Iterated update.
  const IeskfUpdateResult up = ieskfUpdate(*matcher_, scan, noise_, x_, P_, s_, workspace_);
  x_ = up.x;
  P_ = up.P;
  out.iterations = up.iterations;
  out.residuals = up.residuals;
  out.T_world_body = x_.pose();
  out.cov_pose = P_.topLeftCorner<6, 6>();
  out.unsure = double(out.residuals) < s_.unsure_inlier_fraction * double(std::max<std::size_t>(1, scan.size()));
  // 4. Map insert with the pose covariance.
  const vmpp::InsertResult ins = map_->insert(scan, out.T_world_body, noise_, out.cov_pose);
  out.reopened_voxels = ins.reopened;
  out.restarted_voxels = ins.restarted_nonplanar;
  return out;
}

IeskfUpdateResult ieskfUpdate(const vmpp::PointToPlaneMatcher<double>& matcher, const std::vector<Eigen::Vector3d>& scan,
                              const vmpp::PointNoiseModeld& noise, const NavState& prior, const Matrix18d& P_prior,
                              const LioSettings& s, AlignWorkspace& workspace) {
  IeskfUpdateResult out;
  const ChunkedResiduals& res = workspace.residuals;
  WorkerPool* pool = workspace.pool(s.threads, s.thread_poll_us);
  const Matrix18d I18 = Matrix18d::Identity();
  const Matrix18d P_inv = P_prior.ldlt().solve(I18);
  NavState xk = prior;
  Matrix18d A = P_inv;
  Eigen::Matrix<double, 6, 6> cov_gate = P_prior.topLeftCorner<6, 6>();
  for (int it = 0; it < s.max_iterations; ++it) {
    out.iterations = it + 1;
    cov_gate = A.ldlt().solve(I18).topLeftCorner<6, 6>();
    Eigen::Matrix<double, 6, 6> HtWH;
    Eigen::Matrix<double, 6, 1> HtWz;
    out.residuals = matchHuberNormalEquations(matcher, scan, xk.pose(), noise, cov_gate, s.huber_k, workspace, pool,
                                              HtWH, HtWz);
    A = P_inv;
    A.topLeftCorner<6, 6>() += HtWH;
    Vector18d b = P_inv * xk.minus(prior);
    b.head<6>() += HtWz;
    const Vector18d delta = -A.ldlt().solve(b);
    if (!delta.allFinite()) break;
    xk = xk.plus(delta);
    if (delta.head<3>().norm() < s.converged_rotation_rad && delta.segment<3>(3).norm() < s.converged_translation_m)
      break;
  }
  out.x = xk;
  out.P = A.ldlt().solve(I18);
  if (s.shared_plane_errors && !res.empty()) {
    // A⁻¹ M A⁻¹ (shared_plane_covariance.hpp): the gradient's covariance with the errors that one
    // plane's residuals share, in the pose block, plus the prior's information (the covariance of
    // its term P̂⁻¹(x ⊟ x̂) in b). The residuals are the last iterate's, which built A.
    thread_local SharedPlaneCovariance<6> shared;
    shared.clear();
    res.forEach([&](const vmpp::PointToPlaneResidual<double>& r) {
      shared.add(r, r.J_pose, huberWeight(r, cov_gate, s.huber_k));
    });
    Matrix18d M = P_inv;
    M.topLeftCorner<6, 6>() += shared.gradientCovariance(Eigen::Matrix<double, 6, 6>::Zero());
    const Matrix18d P_shared = out.P * M * out.P;
    if (P_shared.allFinite()) out.P = P_shared;
  }
  out.P = 0.5 * (out.P + out.P.transpose());
  return out;
}

void LidarInertialOdometry::initialise() {
  std::vector<ImuMeasurement> still;
  for (const auto& m : imu_)
    if (m.t <= s_.init_static_s) still.push_back(m);
  x_ = initialiseFromStatic(still, s_.gravity_mps2);
  P_ = Matrix18d::Zero();
  const auto sq = [](double v) { return v * v; };
  P_.block<3, 3>(0, 0).diagonal() << sq(s_.init_tilt_sigma_rad), sq(s_.init_tilt_sigma_rad), 1e-10;
  P_.block<3, 3>(3, 3).diagonal().setConstant(1e-10);
  P_.block<3, 3>(6, 6).diagonal().setConstant(sq(s_.init_velocity_sigma_mps));
  P_.block<3, 3>(9, 9).diagonal().setConstant(sq(s_.init_gyro_bias_sigma));
  P_.block<3, 3>(12, 12).diagonal().setConstant(sq(s_.init_acc_bias_sigma));
  P_.block<3, 3>(15, 15).diagonal().setConstant(sq(s_.init_gravity_sigma));
  // The platform stood still: every buffered scan is at the initial pose.
  t_ = pending_.back().t_end;
  for (const auto& pd : pending_) {
    std::vector<Eigen::Vector3d> body;
    body.reserve(pd.points_lidar.size());
    for (const auto& p : pd.points_lidar)
      if (p.allFinite()) body.push_back(s_.T_body_lidar * p.cast<double>());
    map_->insert(downsampleBody(body), x_.pose(), noise_, Eigen::Matrix<double, 6, 6>::Zero());
  }
  pending_.clear();
  initialised_ = true;
  while (imu_.size() > 2 && imu_[1].t <= t_) imu_.pop_front();
}

}  // namespace vmpp_examples
