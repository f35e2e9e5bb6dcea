// vmpp examples — LiDAR-inertial odometry on the vmpp map with the IESKF of ieskf.hpp:
// initialisation from the first static interval, IMU forward propagation, per-point de-skew to the
// scan end through the propagated states, iterated update re-matching every iteration against the
// map, and map insert with the updated pose covariance. The scan update and the initialisation are
// compiled once, in lidar_inertial_odometry.cpp (the vmpp_odometry library).
#pragma once

#include <cmath>
#include <deque>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include <vmpp/map/voxel_map.hpp>
#include <vmpp/residual/point_to_plane.hpp>

#include "odometry/chunked_residuals.hpp"
#include "odometry/ieskf.hpp"
#include "odometry/voxel_grid.hpp"

namespace vmpp_examples {

/// The map settings LioSettings starts from: the library's defaults with change detection on
/// (VoxelMapSettings::change_hits = 5), as for LidarOdometry. With the down-sampler's face merge
/// (LioSettings::downsample_merge_m) it is what tracks the simulator's `dynamic` scene, whose panels
/// close in front of the walls during the first lap: ATE 0.0027–0.0040 m over three seeds, against
/// 0.013–0.019 m with the paper's map and plain centroids, and 0.10–0.16 m with the paper's map and
/// the merge (README, "Change detection and the face merge in vmpp_lio"). change_hits = 0 gives
/// the paper's map.
inline vmpp::VoxelMapSettings<double> lioMapSettings() {
  vmpp::VoxelMapSettings<double> s;
  s.change_hits = 5;
  return s;
}

struct LioSettings {
  vmpp::VoxelMapSettings<double> map = lioMapSettings();
  ImuNoise imu;
  /// The LiDAR's pose in the IMU (body) frame.
  Eigen::Isometry3d T_body_lidar = Eigen::Isometry3d::Identity();
  double downsample_leaf_m = 0.3;
  /// The down-sampler's face merge, m (voxelGridDownsample's face_merge_m; 0: off): two face
  /// neighbours whose centroids both lie this close to their common face become one, so that a
  /// surface on a face of the down-sampling grid is not split by its noise into two biased
  /// centroids. 6 cm is 3σ of a 2 cm range noise. With change detection (lioMapSettings), over
  /// three seeds of each simulated scene, it brings the ATE from 0.0039–0.0056 to 0.0028–0.0030 m
  /// on the spinning corridor and leaves the street where it was; on the rosette it helps the
  /// corridor and costs the street about a fifth (README, "Change detection and the face merge
  /// in vmpp_lio").
  double downsample_merge_m = 0.06;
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
  /// The updated covariance counts the error that the residuals on one plane share, as the
  /// LiDAR-only aligners do (AlignSettings::shared_plane_errors, shared_plane_covariance.hpp):
  /// A⁻¹ M A⁻¹ with A = P̂⁻¹ + HᵀWH and M = P̂⁻¹ + Cov of the residuals' gradient. False gives the
  /// information form's A⁻¹, which takes each residual's plane error as its own. Against Monte
  /// Carlo (ctest "ieskfUpdate"): mean pose NEES 6.29 with it, 11.1 without, where 6 is right. On
  /// the simulator the ATE is the same or lower on every scene over three seeds (README,
  /// "Simulator and LiDAR-inertial odometry").
  bool shared_plane_errors = true;
  /// Threads (1–64) that match the scan and form HᵀWH at every iterate, chunk by chunk
  /// (chunked_residuals.hpp; the threads are started once and kept). The state and covariance
  /// are bitwise the same for any count.
  unsigned threads = 1;
  /// With threads > 1: how long a helper polls for the next pass before it sleeps, µs
  /// (AlignSettings::thread_poll_us).
  unsigned thread_poll_us = WorkerPool::kDefaultSpinMicroseconds;

  void validate() const {
    map.validate();
    imu.validate();
    if (!(downsample_leaf_m > 0)) throw std::invalid_argument("LioSettings::downsample_leaf_m must be > 0");
    if (!(downsample_merge_m >= 0) || !std::isfinite(downsample_merge_m))
      throw std::invalid_argument("LioSettings::downsample_merge_m must be finite and >= 0");
    if (max_iterations < 1) throw std::invalid_argument("LioSettings::max_iterations must be >= 1");
    if (!(init_static_s > 0)) throw std::invalid_argument("LioSettings::init_static_s must be > 0");
    if (!T_body_lidar.matrix().allFinite()) throw std::invalid_argument("LioSettings::T_body_lidar must be finite");
    if (threads < 1 || threads > 64) throw std::invalid_argument("LioSettings::threads must be in [1, 64]");
    if (thread_poll_us > WorkerPool::kMaxSpinMicroseconds)
      throw std::invalid_argument("LioSettings::thread_poll_us must be in [0, " +
                                  std::to_string(WorkerPool::kMaxSpinMicroseconds) + "] µs");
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

/// The iterated update of one scan (ieskf.hpp's file comment): from the prior x̂, P̂, re-matching
/// `scan_body` at every iterate, at most s.max_iterations times. Returns the updated state and
/// covariance (LioSettings::shared_plane_errors chooses which), the residuals of the last
/// iterate and the iterations. `workspace` holds the match buffers and the threads
/// (LioSettings::threads; reused: pass the same one).
struct IeskfUpdateResult {
  NavState x;
  Matrix18d P = Matrix18d::Identity();
  std::size_t residuals = 0;
  int iterations = 0;
};
IeskfUpdateResult ieskfUpdate(const vmpp::PointToPlaneMatcher<double>& matcher, const std::vector<Eigen::Vector3d>& scan_body,
                              const vmpp::PointNoiseModeld& noise, const NavState& prior, const Matrix18d& P_prior,
                              const LioSettings& s, AlignWorkspace& workspace);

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
                            double t_start, double t_end);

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
    return voxelGridDownsample(pts, s_.downsample_leaf_m, s_.min_range_m, s_.max_range_m, s_.downsample_merge_m);
  }

  void initialise();

  LioSettings s_;
  vmpp::PointNoiseModeld noise_;
  std::unique_ptr<vmpp::VoxelMapd> map_;
  std::unique_ptr<vmpp::PointToPlaneMatcher<double>> matcher_;
  std::deque<ImuMeasurement> imu_;
  std::vector<Pending> pending_;
  std::vector<Sample> states_;
  std::vector<Eigen::Vector3d> deskewed_;
  AlignWorkspace workspace_;  ///< match buffers and threads of the iterated update
  NavState x_;
  Matrix18d P_ = Matrix18d::Identity();
  double t_ = 0;
  bool initialised_ = false;
};

}  // namespace vmpp_examples
