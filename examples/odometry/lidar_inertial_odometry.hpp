// vmpp examples — LiDAR-inertial odometry on the vmpp map with the IESKF of ieskf.hpp:
// initialisation from the first static interval, IMU forward propagation, per-point de-skew to the
// scan end through the propagated states, iterated update re-matching every iteration against the
// map, and map insert with the updated pose covariance.
#pragma once

#include <algorithm>
#include <cmath>
#include <deque>
#include <memory>
#include <stdexcept>
#include <vector>

#include <Eigen/Dense>

#include <vmpp/map/voxel_map.hpp>
#include <vmpp/residual/point_to_plane.hpp>

#include "odometry/deskew.hpp"
#include "odometry/gauss_newton_aligner.hpp"
#include "odometry/ieskf.hpp"
#include "odometry/voxel_grid.hpp"

namespace vmpp_examples {

struct LioSettings {
  vmpp::VoxelMapSettings<double> map;
  ImuNoise imu;
  /// The LiDAR's pose in the IMU (body) frame.
  Eigen::Isometry3d T_body_lidar = Eigen::Isometry3d::Identity();
  double downsample_leaf_m = 0.3;
  double min_range_m = 0.5, max_range_m = 100.0;
  int max_iterations = 5;
  double huber_k = 1.5;
  double converged_rotation_rad = 1e-5, converged_translation_m = 1e-4;
  /// Length of the static interval at the start used to initialise gravity and the gyro bias.
  double init_static_s = 1.0;
  double gravity_mps2 = 9.81;
  /// Initial standard deviations of the error state (roll/pitch, velocity, biases, gravity).
  double init_tilt_sigma_rad = 0.01, init_velocity_sigma_mps = 0.01, init_gyro_bias_sigma = 1e-3,
         init_acc_bias_sigma = 0.1, init_gravity_sigma = 1e-3;
  /// A scan is unsure when fewer than this fraction of its points has a residual.
  double unsure_inlier_fraction = 0.1;

  void validate() const {
    map.validate();
    imu.validate();
    if (!(downsample_leaf_m > 0)) throw std::invalid_argument("LioSettings::downsample_leaf_m must be > 0");
    if (max_iterations < 1) throw std::invalid_argument("LioSettings::max_iterations must be >= 1");
    if (!(init_static_s > 0)) throw std::invalid_argument("LioSettings::init_static_s must be > 0");
    if (!T_body_lidar.matrix().allFinite()) throw std::invalid_argument("LioSettings::T_body_lidar must be finite");
  }
};

struct LioScanResult {
  double t = 0;                 ///< the scan's end time: the pose is the body's at this time
  Eigen::Isometry3d T_world_body = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 6, 6> cov_pose = Eigen::Matrix<double, 6, 6>::Zero();
  std::size_t points = 0, residuals = 0;
  std::size_t reopened_voxels = 0;  ///< converged voxels re-opened by change detection in this insert
  std::size_t restarted_voxels = 0;  ///< voxels that, change detection on, collect afresh instead of freezing non-planar
  int iterations = 0;
  bool initialised = false;     ///< false while the static interval is still being collected
  bool unsure = false;
};

class LidarInertialOdometry {
 public:
  explicit LidarInertialOdometry(const LioSettings& s = {}) : s_(s) {
    s_.validate();
    map_ = std::make_unique<vmpp::VoxelMapd>(s_.map);
    matcher_ = std::make_unique<vmpp::PointToPlaneMatcher<double>>(*map_);
  }

  /// IMU samples must come in time order, and before the scans that end after them.
  void addImu(const ImuMeasurement& m) {
    if (!m.gyro.allFinite() || !m.acc.allFinite() || !std::isfinite(m.t))
      throw std::invalid_argument("IMU sample at t = " + std::to_string(m.t) + " is not finite");
    if (!imu_.empty() && m.t <= imu_.back().t)
      throw std::invalid_argument("IMU samples out of order at t = " + std::to_string(m.t));
    imu_.push_back(m);
  }

  /// One sweep: points in the LiDAR frame, each with its time after t_start; the sweep ends at t_end.
  LioScanResult processScan(const std::vector<Eigen::Vector3f>& points_lidar, const std::vector<float>& dt_s,
                            double t_start, double t_end) {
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
    const NavState prior = x_;
    const Matrix18d I18 = Matrix18d::Identity();
    const Matrix18d P_inv = P_.ldlt().solve(I18);
    NavState xk = x_;
    Matrix18d A = P_inv;
    std::vector<vmpp::PointToPlaneResidual<double>>& res = residuals_;  // reused: no allocation per scan
    for (int it = 0; it < s_.max_iterations; ++it) {
      out.iterations = it + 1;
      const Eigen::Matrix<double, 6, 6> cov_gate = A.ldlt().solve(I18).topLeftCorner<6, 6>();
      matcher_->matchAll(scan, xk.pose(), noise_, res, &cov_gate);
      out.residuals = res.size();
      Eigen::Matrix<double, 6, 6> HtWH;
      Eigen::Matrix<double, 6, 1> HtWz;
      huberNormalEquations(res, cov_gate, s_.huber_k, HtWH, HtWz);
      A = P_inv;
      A.topLeftCorner<6, 6>() += HtWH;
      Vector18d b = P_inv * xk.minus(prior);
      b.head<6>() += HtWz;
      const Vector18d delta = -A.ldlt().solve(b);
      if (!delta.allFinite()) break;
      xk = xk.plus(delta);
      if (delta.head<3>().norm() < s_.converged_rotation_rad && delta.segment<3>(3).norm() < s_.converged_translation_m)
        break;
    }
    x_ = xk;
    P_ = A.ldlt().solve(I18);
    P_ = 0.5 * (P_ + P_.transpose());
    out.T_world_body = x_.pose();
    out.cov_pose = P_.topLeftCorner<6, 6>();
    out.unsure = double(out.residuals) < s_.unsure_inlier_fraction * double(std::max<std::size_t>(1, scan.size()));
    // 4. Map insert with the pose covariance.
    const vmpp::InsertResult ins = map_->insert(scan, out.T_world_body, noise_, out.cov_pose);
    out.reopened_voxels = ins.reopened;
    out.restarted_voxels = ins.restarted_nonplanar;
    return out;
  }

  const vmpp::VoxelMapd& map() const { return *map_; }
  const NavState& state() const { return x_; }
  const Matrix18d& covariance() const { return P_; }
  bool initialised() const { return initialised_; }

 private:
  struct Pending {
    std::vector<Eigen::Vector3f> points_lidar;
    double t_end;
  };
  struct Sample {
    double t;
    NavState x;
    Eigen::Vector3d gyro, acc;  ///< measurements used from t on
  };

  std::vector<Eigen::Vector3d> downsampleBody(const std::vector<Eigen::Vector3d>& pts) const {
    // Range limits apply in the LiDAR frame; the body-frame offset is small, use the body origin.
    return voxelGridDownsample(pts, s_.downsample_leaf_m, s_.min_range_m, s_.max_range_m);
  }

  void initialise() {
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

  LioSettings s_;
  vmpp::PointNoiseModeld noise_;
  std::unique_ptr<vmpp::VoxelMapd> map_;
  std::unique_ptr<vmpp::PointToPlaneMatcher<double>> matcher_;
  std::deque<ImuMeasurement> imu_;
  std::vector<Pending> pending_;
  std::vector<Sample> states_;
  std::vector<Eigen::Vector3d> deskewed_;
  std::vector<vmpp::PointToPlaneResidual<double>> residuals_;  ///< match buffer of the iterated update
  NavState x_;
  Matrix18d P_ = Matrix18d::Identity();
  double t_ = 0;
  bool initialised_ = false;
};

}  // namespace vmpp_examples
