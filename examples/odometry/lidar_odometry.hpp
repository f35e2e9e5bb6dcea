// vmpp examples — LiDAR-only odometry front end on vmpp maps: constant-velocity prediction, then
// coarse-to-fine alignment (coarse VoxelMaps of larger voxels first, then the fine map), and a
// re-initialisation when the track looks lost.
//
// Why coarse-to-fine: a point can only be associated with a plane of its own voxel (or a face
// neighbour), so a single-resolution Gauss–Newton converges only when the prediction is within about
// one voxel at the scan's range — at 6 m a 5° prediction error already moves points 0.5 m. Coarse maps
// (2 m, 1 m) give a basin several times wider, the fine map (0.5 m) the accuracy. Each level is an
// ordinary VoxelMap fed the same registered scans. Coarse voxels can also mislead where the scene is
// small against them (a 2 m voxel across a 3 m corridor blends wall, floor and ceiling), so the fine
// map judges the coarse result: the fine level starts from whichever of the prediction and the
// coarse result it explains more points at.
//
// Why a motion prior: the prediction enters every alignment as a Gaussian of the offset a body
// accelerating at a few m/s² and rad/s² reaches in one scan period (LidarOdometrySettings::
// prior_acceleration_mps2), so that a direction the map leaves weak or ambiguous keeps to the
// motion instead of following the noise, while a well-constrained pose is the map's.
//
// Why re-initialisation: when even the coarse basin is missed (a sudden turn after a slow scan) the
// alignment ends with a low inlier fraction or without converging. Then the scan is aligned again from
// two further seeds — no motion and doubled motion — with doubled prior uncertainty (the gate's, and
// the motion prior's, which stays at the prediction), and the result with most inliers is kept.
// The scan is reported as retried, and as unsure when the result is still poor (few inliers, no
// convergence, or a degenerate information matrix), when the pose leaves constant velocity by
// more than a body can accelerate in one scan period (a slip), or when in some direction the points
// tell less of the pose than the motion prior does (a view the map cannot fix, such as a wall
// ahead and nothing else: the pose there is the prediction).
//
// For sweeps whose points carry their times, alignSweep() then solves the sweep's start and end
// poses with its points (sweep_aligner.hpp), so that the de-skew follows the motion found, and
// insertSweep() can hold back, for a single-trace scanner (a rosette), the voxels that only one
// trace of the pattern has crossed: the plane of one curve is free to turn about it
// (LidarOdometrySettings::trace_admission).
//
// The registration and the map update are compiled once, in lidar_odometry.cpp (the vmpp_odometry
// library, with the aligners' sweep_aligner.cpp and gauss_newton_aligner.cpp): link that library,
// or compile those three files with your own, to use this class.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Geometry>

#include <vmpp/map/voxel_key.hpp>
#include <vmpp/map/voxel_map.hpp>
#include <vmpp/residual/point_to_plane.hpp>

#include "odometry/gauss_newton_aligner.hpp"
#include "odometry/sweep_aligner.hpp"

namespace vmpp_examples {

/// The map settings LidarOdometry starts from: the library's defaults with change detection on
/// (VoxelMapSettings::change_hits = 5). LiDAR-only odometry has nothing but the map to tell it that a
/// mapped surface moved: on the simulator's `dynamic` scene it is lost without change detection
/// (ATE 2.2 m) and holds to 0.13 m with it; where nothing moves it changes the other simulated
/// scenes' ATE by −25 % to +10 % and `balm_dev`'s not at all (README, "vmpp_lo on the simulator").
/// change_hits = 0 gives the paper's map.
inline vmpp::VoxelMapSettings<double> lidarOdometryMapSettings() {
  vmpp::VoxelMapSettings<double> s;
  s.change_hits = 5;
  return s;
}

struct LidarOdometrySettings {
  /// The fine map (its voxel_size_m is the fine level); the coarse maps copy it with their own voxel size.
  vmpp::VoxelMapSettings<double> map = lidarOdometryMapSettings();
  AlignSettings align;                  ///< fine-level alignment; coarse levels derive from it
  /// Voxel sizes of the coarse maps, coarsest first; empty gives single-resolution alignment.
  std::vector<double> coarse_voxels_m{2.0, 1.0};
  /// Coarse levels use every n-th point of the scan.
  std::size_t coarse_stride = 4;
  /// Iteration limit at each coarse level.
  int coarse_iterations = 5;
  /// The prior sigma at coarse level l (of L) is the fine prior times 2^(L−l).
  /// The fine level after coarse levels starts from this fraction of the prior sigma.
  double fine_prior_scale = 0.5;
  /// Re-initialise when the inlier fraction is below this fraction of the median so far. A scan
  /// whose re-initialisation leaves it there is reported unsure: none of the three starts found a
  /// pose at which the map explains the scan as well as it explained the scans before.
  double retry_inlier_ratio = 0.8;
  /// A scan is also reported unsure below this inlier fraction or this relative minimum information.
  double unsure_inlier_fraction = 0.2;
  double unsure_relative_information = 1e-4;
  /// A scan is also reported unsure where, in some direction, the points tell less of the pose than
  /// this many times what the motion prior tells (AlignResult::points_over_prior_information; the
  /// count is ScanResult::prior_held_directions): the pose there is the constant-velocity prediction
  /// more than the map's, whatever the units. 1 flags a direction the prior holds at least as
  /// firmly as the points; 0 turns the test off; without the motion prior it does not apply.
  double unsure_points_over_prior_information = 1.0;
  /// Motion plausibility. An aligned pose that leaves the constant-velocity extrapolation
  /// (LidarOdometry::lastMotion: of the last two poses, or of the two before an implausible last
  /// one that followed a sure one) by more than a body accelerating at max_acceleration_mps2 (or
  /// max_angular_acceleration_radps2) for one scan_period_s can reach, 0.5·a·T² (0.5·α·T²), is
  /// reported unsure (ScanResult::implausible_motion): either this pose or the last one is off.
  /// Both bounds are physical, not fitted to a dataset: 40 m/s² (about 4 g) and 100 rad/s² are
  /// beyond what a car, a ground robot, a walking person or a multicopter sustains over a scan; at
  /// 10 Hz they allow 0.2 m and 29° off constant velocity, at 2 Hz 5 m and 716° (no test).
  /// scan_period_s is the time between consecutive scans; 0 for either bound turns that test off.
  /// The extrapolation assumes that period between every two scans: after a dropped scan the pose
  /// is a whole step off it (at 10 m/s and 10 Hz, 1 m) and is flagged, as the constant-velocity
  /// prediction is then that far off too. The test needs two earlier poses; it does not change any
  /// pose. Measured on the simulator before the motion prior (README, "vmpp_lo on the
  /// simulator"): the slips of `dynamic`
  /// end 0.23–2.8 m off constant velocity; a step right after a good one at most 0.095 m and 7.7°
  /// off in any scene, and the true paths themselves 0.027 m and 8.4° (the corridor's corners).
  double scan_period_s = 0.1;
  double max_acceleration_mps2 = 40.0;
  double max_angular_acceleration_radps2 = 100.0;
  /// Motion prior. Every alignment (coarse levels, fine level, and the sweep's end pose in
  /// alignSweep) minimises the point-to-plane residuals plus the deviation from the prediction, a
  /// Gaussian (PosePrior) with 1σ 0.5·a·T² in position and 0.5·α·T² in rotation, T = scan_period_s:
  /// the offset off constant velocity that a body accelerating at these rates for one period
  /// reaches. At 10 Hz the defaults give 2 cm and 1.1°, at 2 Hz 0.5 m and 29°. Where the map
  /// constrains the pose, the points' information outweighs it by orders of magnitude (a room's
  /// corner: the result moves by less than 0.1 mm and 0.001°, tests/examples/test_pose_prior.cpp);
  /// where the map leaves a direction weak, the pose keeps to the motion there instead of the
  /// noise. Without it, measured on the simulator (README, "vmpp_lo on the simulator"), the
  /// rosette's first aligned sweep in the square corridor turned 97° about the optical axis (the
  /// view nearly the same turned by 90°), and `dynamic` had 39 steps more than 5 cm or 1° off
  /// the truth, 20 with it. A retry (another start, as the prediction may be wrong) keeps the
  /// prior at the prediction with twice the sigmas. The first alignment's prediction is no motion
  /// (align(scan) has no velocity yet): the sensor is taken to start from rest; pass a prediction
  /// (align(scan, T)) when it does not. 0 for both turns the prior off (the map alone decides).
  double prior_acceleration_mps2 = 4.0;
  double prior_angular_acceleration_radps2 = 4.0;
  /// Trace admission (insertSweep), for a scanner that draws one trace across its field of view,
  /// such as a rosette (Livox). In one sweep such a trace crosses most fine voxels once, as a curve:
  /// the plane fitted to one curve (spread across it by nothing but range noise) is free to turn
  /// about the curve, and the next sweep's trace, the same pattern turned by a small angle, aligns
  /// against those planes by overlaying the curves (README: 1.8° of roll per sweep at standstill).
  /// With it on, the points of a fine voxel wait outside the maps until a second trace has crossed
  /// that voxel (a pass more than trace_gap of a sweep apart from the first, in the same sweep or a
  /// later one) or the voxel has a plane already; then all of them go in. Off by default: the
  /// beams of a multi-beam spinning LiDAR cross a voxel together, several traces at one time, and
  /// the rule would read them as one and hold the map back.
  bool trace_admission = false;
  /// Points of one voxel more than this fraction of the sweep apart in time belong to two traces.
  double trace_gap = 0.02;
  /// A voxel's waiting points are dropped after this many sweeps without a second trace.
  std::size_t trace_wait_sweeps = 10;
  /// alignSweep(): the continuity prior ties the sweep's start to the previous pose with that pose's
  /// covariance plus these (1σ). H⁻¹ of a converged alignment (micrometres) is far tighter than its
  /// real error against the map; these are of that error's size (about 1 mm and 0.02° on the
  /// simulated scenes with the spinning LiDAR). The pose covariance now counts the errors the
  /// points of one plane share (AlignSettings::shared_plane_errors), which is what widens the tie
  /// where the map is young and sparse (the rosette), not these. Measured on the simulator
  /// (README): looser ties (0.001 rad / 3 mm, 0.01 rad / 3 cm) let the start wander and lose
  /// accuracy on the street and the forest.
  double continuity_rotation_sigma_rad = 0.0003;
  double continuity_translation_sigma_m = 0.001;
  /// alignSweep(): the accelerations (1σ; rad/s², m/s²) the platform may have within one sweep,
  /// which the sweep's constant-rate interpolation does not follow: vibration, a bobbing gait, the
  /// onset of a turn. Their effect on the end pose is added to its covariance
  /// (AlignSettings::sweep_model_*, at mid-sweep α·T²/8 and a·T²/8 with T = scan_period_s); the
  /// pose is unchanged, but the covariance also goes into the map with the scan and into the next
  /// sweep's continuity prior. 0 (default) takes the interpolation as exact. Measured on the
  /// simulator (README, "How far to trust the pose covariance"): against an exact map the median
  /// pose NEES (5.35 for χ²₆) is 9–42 without, 2.2–4.7 with 1 rad/s² and 2 m/s² (9.0 on the rosette
  /// corridor); the ATE of the tracked runs moves by −17 % to +30 % scene by scene.
  double sweep_angular_acceleration_radps2 = 0.0;
  double sweep_acceleration_mps2 = 0.0;
  /// Threads (1–64): every alignment matches its points and forms its normal equations on this
  /// many, chunk by chunk (align.threads is set from it; chunked_residuals.hpp), and insert() fills
  /// the coarse maps on a second thread while the fine map takes the scan. The threads are started
  /// once and kept (WorkerPool). Poses, covariances and maps are bitwise the same for any count.
  unsigned threads = 1;
  /// With threads > 1: how long a helper polls for the next pass before it sleeps, µs
  /// (AlignSettings::thread_poll_us; align.thread_poll_us is set from it); 0 saves CPU time at
  /// about 20 µs of wake-up per pass. Results are the same for any value.
  unsigned thread_poll_us = WorkerPool::kDefaultSpinMicroseconds;

  void validate() const {
    map.validate();
    if (threads < 1 || threads > 64) throw std::invalid_argument("LidarOdometrySettings::threads must be in [1, 64]");
    if (thread_poll_us > WorkerPool::kMaxSpinMicroseconds)
      throw std::invalid_argument("LidarOdometrySettings::thread_poll_us must be in [0, " +
                                  std::to_string(WorkerPool::kMaxSpinMicroseconds) + "] µs");
    for (const double v : coarse_voxels_m)
      if (!(v > map.voxel_size_m))
        throw std::invalid_argument("LidarOdometrySettings::coarse_voxels_m must all exceed the fine voxel size");
    if (!std::is_sorted(coarse_voxels_m.rbegin(), coarse_voxels_m.rend()))
      throw std::invalid_argument("LidarOdometrySettings::coarse_voxels_m must be ordered coarsest first");
    if (!(unsure_points_over_prior_information >= 0.0) || !std::isfinite(unsure_points_over_prior_information))
      throw std::invalid_argument("LidarOdometrySettings::unsure_points_over_prior_information must be finite and >= 0");
    if (coarse_stride == 0) throw std::invalid_argument("LidarOdometrySettings::coarse_stride must be >= 1");
    if (coarse_iterations < 1) throw std::invalid_argument("LidarOdometrySettings::coarse_iterations must be >= 1");
    if (!(fine_prior_scale > 0.0)) throw std::invalid_argument("LidarOdometrySettings::fine_prior_scale must be > 0");
    if (!(scan_period_s > 0.0) || !std::isfinite(scan_period_s))
      throw std::invalid_argument("LidarOdometrySettings::scan_period_s must be finite and > 0");
    if (!(max_acceleration_mps2 >= 0.0) || !std::isfinite(max_acceleration_mps2))
      throw std::invalid_argument("LidarOdometrySettings::max_acceleration_mps2 must be finite and >= 0 (0: no test)");
    if (!(max_angular_acceleration_radps2 >= 0.0) || !std::isfinite(max_angular_acceleration_radps2))
      throw std::invalid_argument(
          "LidarOdometrySettings::max_angular_acceleration_radps2 must be finite and >= 0 (0: no test)");
    if (!(prior_acceleration_mps2 >= 0.0) || !std::isfinite(prior_acceleration_mps2))
      throw std::invalid_argument("LidarOdometrySettings::prior_acceleration_mps2 must be finite and >= 0 (0: no prior)");
    if (!(prior_angular_acceleration_radps2 >= 0.0) || !std::isfinite(prior_angular_acceleration_radps2))
      throw std::invalid_argument(
          "LidarOdometrySettings::prior_angular_acceleration_radps2 must be finite and >= 0 (0: no prior)");
    if (!(trace_gap > 0.0 && trace_gap < 1.0))
      throw std::invalid_argument("LidarOdometrySettings::trace_gap must be in (0, 1), a fraction of the sweep");
    if (trace_wait_sweeps < 1) throw std::invalid_argument("LidarOdometrySettings::trace_wait_sweeps must be >= 1");
    if (!(sweep_angular_acceleration_radps2 >= 0.0) || !std::isfinite(sweep_angular_acceleration_radps2))
      throw std::invalid_argument("LidarOdometrySettings::sweep_angular_acceleration_radps2 must be finite and >= 0 (0: off)");
    if (!(sweep_acceleration_mps2 >= 0.0) || !std::isfinite(sweep_acceleration_mps2))
      throw std::invalid_argument("LidarOdometrySettings::sweep_acceleration_mps2 must be finite and >= 0 (0: off)");
    if (!(continuity_rotation_sigma_rad > 0.0) || !std::isfinite(continuity_rotation_sigma_rad))
      throw std::invalid_argument("LidarOdometrySettings::continuity_rotation_sigma_rad must be finite and > 0");
    if (!(continuity_translation_sigma_m > 0.0) || !std::isfinite(continuity_translation_sigma_m))
      throw std::invalid_argument("LidarOdometrySettings::continuity_translation_sigma_m must be finite and > 0");
  }
};

struct ScanResult {
  Eigen::Isometry3d T_world_body = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();  ///< [δθ δt]
  double inlier_fraction = 1.0;  ///< residuals kept at the last fine iteration / points
  int iterations = 0;            ///< fine-level iterations of the kept result
  bool retried = false;
  /// The alignment is doubtful: alignment_failed, implausible_motion, prior_held_directions > 0,
  /// or the scan was retried and its inlier fraction is still below retry_inlier_ratio × the
  /// median so far.
  bool unsure = false;
  /// The pose is further from the constant-velocity extrapolation (LidarOdometry::lastMotion) than
  /// the settings' accelerations allow in one scan period (LidarOdometrySettings::max_acceleration_mps2).
  bool implausible_motion = false;
  /// Directions (of six) in which the points told less of the pose than
  /// LidarOdometrySettings::unsure_points_over_prior_information times the motion prior did, and
  /// the smallest such ratio (AlignResult::points_over_prior_information; +∞ without the prior).
  /// A direction held by the prior is one the map cannot see (a wall ahead and nothing else): the
  /// pose is the prediction there, and the scan is unsure.
  int prior_held_directions = 0;
  double min_points_over_prior_information = std::numeric_limits<double>::infinity();
  /// Unsure for a reason other than prior_held_directions. lastMotion's rule after an implausible
  /// pose reads this: the rule was measured without the prior-held test, and with it the rosette
  /// `dynamic` (seed 1) went from 0.43 to 2.3 m ATE, every other simulated scene and `balm_dev`
  /// unchanged; so the test reports and does not steer.
  bool unsure_fit = false;
  /// The alignment itself failed: no convergence, an inlier fraction under unsure_inlier_fraction,
  /// or a degenerate information matrix (or an empty scan). A motion found without it is worth
  /// de-skewing by even when the scan's support is low, as vmpp_lo's de-skew passes do.
  bool alignment_failed = false;
  bool aligned = false;  ///< the pose comes from alignment (not the first scan's, not an empty scan's prediction)
  double ms_insert = 0.0;  ///< wall time of inserting the scan into the maps (fine and coarse)
  /// Change detection in the fine map at this scan's insert (VoxelMapSettings::change_hits):
  /// converged voxels re-opened, and non-planar voxels that collect afresh.
  std::size_t reopened_voxels = 0, restarted_voxels = 0;
  /// insertSweep() with trace_admission: points of this sweep that went into the maps, of them those
  /// that had waited for a second trace, and the points still waiting after the insert.
  std::size_t admitted_points = 0, admitted_waiting_points = 0, waiting_points = 0;
};

class LidarOdometry {
 public:
  explicit LidarOdometry(const LidarOdometrySettings& s = {});

  /// Registers one body-frame scan (already down-sampled) and inserts it into the maps, predicting
  /// its pose by constant velocity (the motion between the last two scans). The first scan defines
  /// the world frame: T_world_body = identity. The same as insert(scan_body, align(scan_body)).
  ScanResult process(const std::vector<Eigen::Vector3d>& scan_body) { return insert(scan_body, align(scan_body)); }

  /// Same, from a prediction of the caller's (wheel odometry, an IMU, GNSS, a pose-graph guess):
  /// T_world_body_predicted replaces the constant-velocity prediction. The re-initialisation seeds
  /// follow it: no motion since the last scan, and twice the predicted motion. For the first scan the
  /// prediction is taken as its pose, which places the world frame (e.g. on a GNSS fix).
  /// Throws std::invalid_argument for a non-finite or non-rigid prediction.
  ScanResult process(const std::vector<Eigen::Vector3d>& scan_body, const Eigen::Isometry3d& T_world_body_predicted) {
    return insert(scan_body, align(scan_body, T_world_body_predicted));
  }

  /// The registration half of process(): the pose, covariance and flags process() would give, with
  /// the maps and the trajectory left as they are. Call it again on a corrected scan (e.g. de-skewed
  /// with the motion it gave, as vmpp_lo does with per-point times), then insert() the scan to keep.
  ScanResult align(const std::vector<Eigen::Vector3d>& scan_body);

  /// align() from the caller's prediction (see process()).
  ScanResult align(const std::vector<Eigen::Vector3d>& scan_body, const Eigen::Isometry3d& T_world_body_predicted);

  /// Continuous-time alignment of a sweep whose points carry their times (sweep_aligner.hpp), from
  /// `rigid` = align() of the same sweep de-skewed by some motion: the sweep's start and end are
  /// solved together at the fine level, each point placed by the pose at its own time, the start
  /// tied to the previous pose (continuity prior: its covariance plus the settings' continuity
  /// sigmas). Returns the end pose with align()'s flags (retried carried over from `rigid`) and
  /// fills scan_end with the sweep in the end frame: insert() that scan with the result. The first
  /// scan, an empty sweep and a `rigid` that is not an alignment are returned as they are, with
  /// scan_end the sweep's points as given (the caller's de-skew is then all there is).
  ScanResult alignSweep(const std::vector<SweepPoint>& sweep, const ScanResult& rigid,
                        std::vector<Eigen::Vector3d>& scan_end);

  /// The map half of process(): inserts scan_body at aligned.T_world_body with aligned.covariance
  /// and appends the pose to the trajectory; `aligned` comes from align() for this scan (or from the
  /// caller's own estimate). Returns it with ms_insert set.
  ScanResult insert(const std::vector<Eigen::Vector3d>& scan_body, ScanResult aligned);

  /// insert() for a sweep whose points carry their times: scan_end[j] is sweep[j] in the end frame
  /// (as alignSweep() fills it, or the sweep de-skewed some other way). With
  /// LidarOdometrySettings::trace_admission, only the points of fine voxels that a second trace has
  /// crossed, or that have a plane, go in, with the waiting points of those voxels (expressed in
  /// this sweep's frame, so their noise is modelled from this pose); the others wait. Without it,
  /// the same as insert(scan_end, aligned). Throws std::invalid_argument when the sizes differ.
  ScanResult insertSweep(const std::vector<Eigen::Vector3d>& scan_end, const std::vector<SweepPoint>& sweep,
                         ScanResult aligned);

  /// Points waiting for a second trace (trace_admission), over all voxels.
  std::size_t waitingPoints() const { return waiting_points_; }

  /// What constant velocity predicts for the next scan: the motion between the last two poses,
  /// T_world_prev⁻¹·T_world_last (identity before the second scan) — unless the last pose was
  /// implausible (ScanResult::implausible_motion) and the one before it was sure
  /// (ScanResult::unsure_fit), when it is the step before. A pose that leaves constant velocity further than the platform can accelerate is
  /// a jump of the estimate, a slip or its correction, not a velocity: taken as one, the motion
  /// prior (prior_acceleration_mps2) carries it on, scan after scan, where the map leaves the
  /// direction weak. Measured on the simulator: the rosette street, seed 3, corrected a 0.5 m slide
  /// in its second second, carried the correction on as 3.5 m/s and ended 4.4 m off (ATE 0.95 m);
  /// with the step before, 0.70 m (ATE 0.080 m). When the pose before the jump was itself unsure,
  /// the step into it is likely the slip that the jump corrects, and the last step is kept: taking
  /// the step before there too lost the street with --deskew passes (449 m against 0.053 m). The
  /// motion test (implausibleMotion) uses the same prediction.
  Eigen::Isometry3d lastMotion() const {
    const std::size_t n = poses_.size();
    if (n >= 3 && implausible_.back() && !unsure_fit_[n - 2]) return poses_[n - 3].inverse() * poses_[n - 2];
    return n >= 2 ? poses_[n - 2].inverse() * poses_.back() : Eigen::Isometry3d::Identity();
  }

  const vmpp::VoxelMapd& map() const { return *fine_; }
  const std::vector<Eigen::Isometry3d>& poses() const { return poses_; }
  const LidarOdometrySettings& settings() const { return s_; }
  const vmpp::PointNoiseModeld& noise() const { return noise_; }

 private:
  /// align() from a predicted pose and the motion since the last pose it implies.
  ScanResult alignFrom(const std::vector<Eigen::Vector3d>& scan_body, const Eigen::Isometry3d& T_world_body_predicted,
                       const Eigen::Isometry3d& motion);

  /// T with its rotation made orthonormal again. Products of poses drift from SO(3) by rounding,
  /// and while scans fail to align (nothing re-orthonormalises them) the constant-velocity
  /// prediction compounds that drift scan after scan: 2e-6 after 30 failed scans of a simulated
  /// corridor, when align(scan, T) refused the pose.
  static Eigen::Isometry3d rigid(const Eigen::Isometry3d& T) {
    Eigen::Isometry3d out = T;
    out.linear() = Eigen::Quaterniond(T.linear()).normalized().toRotationMatrix();
    return out;
  }

  static double median(std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  }

  /// Below retry_inlier_ratio · the median inlier fraction so far: what triggers a retry, and, for a
  /// scan that was retried, what leaves it unsure.
  bool lowInlierFraction(double fraction) const {
    return !fractions_.empty() && fraction < s_.retry_inlier_ratio * median(fractions_);
  }

  /// alignment_failed, implausible_motion and unsure of an alignment result whose T_world_body,
  /// inlier_fraction and retried are set, from the alignment's result.
  void setDoubtFlags(ScanResult& out, const AlignResult& res) const {
    out.alignment_failed = !res.converged || out.inlier_fraction < s_.unsure_inlier_fraction ||
                           res.relative_min_information < s_.unsure_relative_information;
    out.implausible_motion = implausibleMotion(out.T_world_body);
    out.min_points_over_prior_information = res.points_over_prior_information(0);
    out.prior_held_directions = 0;
    for (int i = 0; i < 6; ++i)
      out.prior_held_directions += res.points_over_prior_information(i) < s_.unsure_points_over_prior_information ? 1 : 0;
    out.unsure_fit = out.alignment_failed || out.implausible_motion || (out.retried && lowInlierFraction(out.inlier_fraction));
    out.unsure = out.unsure_fit || out.prior_held_directions > 0;
  }

  /// T_world_body leaves the constant-velocity extrapolation (lastMotion) by more than 0.5·a·T² in
  /// position or 0.5·α·T² in rotation (the settings' bounds; see scan_period_s).
  bool implausibleMotion(const Eigen::Isometry3d& T_world_body) const {
    if (poses_.size() < 2) return false;
    const Eigen::Isometry3d off = rigid(poses_.back() * lastMotion()).inverse() * T_world_body;
    const double half_T2 = 0.5 * s_.scan_period_s * s_.scan_period_s;
    return (s_.max_acceleration_mps2 > 0 && off.translation().norm() > s_.max_acceleration_mps2 * half_T2) ||
           (s_.max_angular_acceleration_radps2 > 0 &&
            Eigen::AngleAxisd(off.linear()).angle() > s_.max_angular_acceleration_radps2 * half_T2);
  }

  /// Points of sparse_ that the fine map explains at T within the residual gate of their own noise
  /// (no pose uncertainty): how well a candidate start pose fits, before any step is taken.
  std::size_t fineSupport(const Eigen::Isometry3d& T) {
    return workspace_.residuals.match(*fine_matcher_, sparse_, sparse_.size(), T, noise_, nullptr,
                                      workspace_.pool(s_.threads, s_.thread_poll_us));
  }

  /// The fine level's settings: after coarse levels its prior starts at fine_prior_scale · widen of
  /// AlignSettings' sigmas.
  AlignSettings fineSettings(double widen) const {
    AlignSettings fine = s_.align;
    if (!s_.coarse_voxels_m.empty()) {
      fine.prior_rotation_sigma_rad *= s_.fine_prior_scale * widen;
      fine.prior_translation_sigma_m *= s_.fine_prior_scale * widen;
    }
    return fine;
  }

  AlignResult coarseToFine(const std::vector<Eigen::Vector3d>& scan, const Eigen::Isometry3d& T_start, double widen,
                           double prior_widen = 1.0);

  /// The motion prior about T_center (the prediction), its sigmas times widen; use it only when
  /// hasMotionPrior().
  PosePrior motionPrior(const Eigen::Isometry3d& T_center, double widen) const {
    const double half_T2 = 0.5 * s_.scan_period_s * s_.scan_period_s * widen;
    return PosePrior::fromSigmas(T_center, s_.prior_angular_acceleration_radps2 * half_T2,
                                 s_.prior_acceleration_mps2 * half_T2);
  }
  /// Whether motionPrior adds anything.
  bool hasMotionPrior() const { return s_.prior_acceleration_mps2 > 0 || s_.prior_angular_acceleration_radps2 > 0; }

  LidarOdometrySettings s_;
  vmpp::PointNoiseModeld noise_;
  std::unique_ptr<vmpp::VoxelMapd> fine_;
  std::unique_ptr<vmpp::PointToPlaneMatcher<double>> fine_matcher_;
  std::vector<std::unique_ptr<vmpp::VoxelMapd>> coarse_;
  std::vector<std::unique_ptr<vmpp::PointToPlaneMatcher<double>>> coarse_matchers_;
  std::vector<Eigen::Isometry3d> poses_;
  std::vector<bool> implausible_, unsure_fit_;  ///< ScanResult::implausible_motion and unsure_fit of each of poses_
  Eigen::Matrix<double, 6, 6> last_covariance_ = Eigen::Matrix<double, 6, 6>::Zero();  ///< of poses_.back()
  /// The motion prior's centre (the last alignFrom's prediction) and the widening its kept result
  /// had (2 after a retry), for alignSweep.
  Eigen::Isometry3d prior_center_ = Eigen::Isometry3d::Identity();
  double prior_widen_ = 1.0;
  std::vector<double> fractions_;
  std::vector<Eigen::Vector3d> sparse_;
  AlignWorkspace workspace_;  ///< match buffers and worker threads, reused by every alignment
  std::vector<SweepPointRotation> rotations_;  ///< alignSweepToMap's per-point buffer, reused likewise
  /// trace_admission: a fine voxel's points (world frame) waiting for a second trace, with the sweep
  /// count at their first trace.
  struct WaitingVoxel {
    std::vector<Eigen::Vector3d> p_world;
    std::size_t first_sweep = 0;
  };
  std::unordered_map<vmpp::VoxelKey, WaitingVoxel, vmpp::VoxelKeyHash> waiting_;
  std::size_t waiting_points_ = 0, sweeps_inserted_ = 0;
  std::unordered_map<vmpp::VoxelKey, std::vector<std::size_t>, vmpp::VoxelKeyHash> sweep_voxels_;  ///< reused
};

}  // namespace vmpp_examples
