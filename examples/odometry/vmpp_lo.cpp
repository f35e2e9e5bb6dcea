// vmpp_lo — LiDAR-only odometry on the vmpp map: voxel-grid down-sampling, constant-velocity
// prediction, iterated Gauss–Newton on the residual API with re-matching, map insert of the scan
// with its pose covariance. Reads the KITTI odometry layout, or simulates a scene in memory (with
// per-point times, so each sweep is de-skewed by its motion); prints a progress line while it runs
// and, as its last line, a one-line JSON summary.
//
//   vmpp_lo --kitti DIR [--poses FILE] [--out TRAJ.tum] [--summary FILE.json] [--plot FILE.png] [settings…]
//   vmpp_lo --scene corridor|street|forest|dynamic [--lidar spinning|rosette] [--seed N] [settings…]
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <unordered_map>
#include <vector>

#include <CLI/CLI.hpp>

#include "common/number_checks.hpp"

#include <vmpp/vmpp.hpp>

#include "datasets/kitti.hpp"
#include "datasets/trajectory.hpp"
#include "odometry/app_support.hpp"
#include "odometry/deskew.hpp"
#include "odometry/lidar_odometry.hpp"
#include "odometry/standstill_detector.hpp"
#include "odometry/voxel_grid.hpp"
#include "sim/simulator.hpp"

using vmpp_examples::Clock;
using vmpp_examples::msSince;
using vmpp_examples::percentile;

int main(int argc, char** argv) {
  CLI::App app{"vmpp_lo: LiDAR-only odometry on the vmpp mergeable voxel map"};
  std::string kitti_dir, poses_path, out_path, reference_out_path, plot_path, summary_path, fusion = "exact", scene, lidar = "spinning";
  unsigned seed = 1;
  double duration_s = 0, static_start_s = 0, corner_transition_s = 0;
  int deskew_passes = 2;
  std::string deskew_mode = "continuous";
  double leaf_m = 0.3, first_leaf_m = 0.1, min_range_m = 0.5, max_range_m = 80.0, merge_m = -1.0;
  vmpp_examples::LidarOdometrySettings lo;
  auto& map_settings = lo.map;
  auto& align = lo.align;
  bool no_merging = false, verbose = false, single_resolution = false, map_at_reference = false;
  auto* kitti_opt = app.add_option("--kitti", kitti_dir, "folder with velodyne/*.bin (and optionally poses.txt, times.txt)");
  app.add_option("--poses", poses_path, "reference poses (KITTI format) for ATE/RPE; default DIR/poses.txt if present")
      ->needs(kitti_opt);
  auto* scene_opt = app.add_option("--scene", scene, "simulate this scene in memory instead (ground truth for ATE/RPE)")
                        ->check(CLI::IsMember({"corridor", "street", "forest", "dynamic"}))
                        ->excludes(kitti_opt);
  app.add_option("--lidar", lidar, "simulated LiDAR: spinning or rosette")
      ->check(CLI::IsMember({"spinning", "rosette"}))
      ->needs(scene_opt);
  app.add_option("--seed", seed, "simulation seed")->needs(scene_opt);
  app.add_option("--duration", duration_s, "simulate only the first seconds (0: the whole path)")
      ->check(vmpp_examples::kNonNegativeFinite)
      ->needs(scene_opt);
  app.add_option("--corner-transition", corner_transition_s, vmpp_sim::kCornerTransitionHelp)
      ->check(vmpp_examples::kNonNegativeFinite)
      ->needs(scene_opt);
  app.add_option("--deskew-passes", deskew_passes,
                 "with per-point times (--scene): align each sweep this often, de-skewed first by the last motion, "
                 "then by the motion the previous pass found")
      ->check(CLI::Range(1, 10));
  app.add_option("--deskew", deskew_mode,
                 "with per-point times: 'continuous' solves each sweep's start and end poses with its points "
                 "(after a rigid alignment of the sweep de-skewed by the last motion); 'passes' aligns rigidly "
                 "--deskew-passes times, de-skewing by the motion the previous pass found")
      ->check(CLI::IsMember({"continuous", "passes"}));
  app.add_option("--continuity-rotation", lo.continuity_rotation_sigma_rad,
                 "continuous de-skew: sigma of the sweep start's rotation about the previous pose, rad")
      ->check(vmpp_examples::kPositiveFinite);
  app.add_option("--continuity-translation", lo.continuity_translation_sigma_m,
                 "continuous de-skew: sigma of the sweep start's position about the previous pose, m")
      ->check(vmpp_examples::kPositiveFinite);
  app.add_option("--shared-plane-errors", lo.align.shared_plane_errors,
                 "pose covariance counts the error the points on one plane share (1, default) or is H^-1 (0)");
  app.add_option("--unsure-points-over-prior", lo.unsure_points_over_prior_information,
                 "a scan is unsure where in some direction the points tell less of the pose than this many times the "
                 "motion prior does (0: off)")
      ->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--retry-inlier-ratio", lo.retry_inlier_ratio,
                 "re-initialise a scan from two further starts when its inlier fraction is below this fraction of the "
                 "median so far (0: never)")
      ->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--static-start", static_start_s,
                 "the sensor stands still for this many seconds from the first scan: those scans go into the map at "
                 "the first pose, unaligned (needs scan times: --scene, or DIR/times.txt); overrides --standstill")
      ->check(vmpp_examples::kNonNegativeFinite);
  std::string standstill = "auto";
  app.add_option("--standstill", standstill,
                 "auto: while each scan's ranges match, bearing by bearing and within the range noise, those of the "
                 "scans before it at the first pose (StandstillDetector), the sensor is taken to stand still and the "
                 "scan goes into the map at the first pose, unaligned; the first scan that does not match ends it; "
                 "off: every scan is aligned")
      ->check(CLI::IsMember({"auto", "off"}))
      ->capture_default_str();
  app.add_option("--out", out_path, "write the estimated trajectory (TUM format)");
  app.add_option("--reference-out", reference_out_path,
                 "write the reference poses at the scans (TUM format): --poses, DIR/poses.txt or the simulator's");
  app.add_option("--plot", plot_path,
                 "PNG: the trajectory against the reference from above and the error per scan (needs reference "
                 "poses and /usr/bin/python3 with python3-matplotlib; writes --out and --reference-out beside it "
                 "when they are not given)");
  app.add_option("--summary", summary_path, "also write the JSON summary to this file");
  app.add_option("--downsample", leaf_m, "voxel-grid leaf for each scan, m")->check(vmpp_examples::kPositiveFinite);
  app.add_option("--first-scan-downsample", first_leaf_m,
                 "voxel-grid leaf for the first scan, m: it starts the map alone, so it is inserted finer than "
                 "--downsample for the second scan to find planes")
      ->check(vmpp_examples::kPositiveFinite);
  app.add_option("--downsample-merge", merge_m,
                 "down-sampling: two face-neighbour cells whose centroids both lie this close to their common face "
                 "become one (a surface near a face is split by its noise; 0: off), m; default 0.06 (3 sigma of the "
                 "2 cm range noise), 0 with trace admission")
      ->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--min-range", min_range_m, "drop returns closer than this, m")->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--max-range", max_range_m, "drop returns farther than this, m")->check(vmpp_examples::kPositiveFinite);
  app.add_option("--voxel-size", map_settings.voxel_size_m, "map voxel size, m")->check(vmpp_examples::kPositiveFinite);
  app.add_option("--iterations", align.max_iterations, "Gauss-Newton iterations per scan")->check(vmpp_examples::kPositiveFinite);
  app.add_option("--prior-rotation", align.prior_rotation_sigma_rad, "prediction uncertainty (rotation), rad")
      ->check(vmpp_examples::kPositiveFinite);
  app.add_option("--prior-translation", align.prior_translation_sigma_m, "prediction uncertainty (translation), m")
      ->check(vmpp_examples::kPositiveFinite);
  app.add_option("--coarse-voxels", lo.coarse_voxels_m,
                 "voxel sizes of the coarse maps aligned against first, coarsest first (empty: single resolution)");
  app.add_flag("--single-resolution", single_resolution, "align against the fine map only (no coarse levels)");
  app.add_option("--coarse-stride", lo.coarse_stride, "coarse levels use every n-th point")->check(vmpp_examples::kPositiveFinite);
  app.add_option("--coarse-iterations", lo.coarse_iterations, "iteration limit at each coarse level")->check(vmpp_examples::kPositiveFinite);
  app.add_option("--points-to-first-fit", map_settings.points_to_first_fit,
                 "points a voxel collects before its first plane fit (VoxelMapSettings::points_to_first_fit)")
      ->check(CLI::Range(3u, 1000u))
      ->capture_default_str();
  app.add_option("--planarity-ratio", map_settings.fit.planarity_min_mid_to_min_ratio,
                 "a voxel's points are planar only when lambda_mid >= this times lambda_min (0: off)")
      ->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--max-slope-variance", map_settings.fit.max_slope_variance,
                 "a plane fit whose slope variance exceeds this is rejected")
      ->check(vmpp_examples::kPositiveFinite);
  vmpp_examples::addExcessScatterOptions(app, map_settings.fit);
  app.add_flag("--no-merging", no_merging, "keep every voxel's plane (no fathers)");
  app.add_option("--assign-by-projection", map_settings.assign_by_projection,
                 "key each point by its most likely point on the local plane, not by its own coordinates "
                 "(VoxelMapSettings::assign_by_projection)")
      ->capture_default_str();
  app.add_option("--change-detection", map_settings.change_hits,
                 "re-open converged voxels contradicted by this many points from one side (0: off, the paper's map)")
      ->capture_default_str();
  app.add_option("--fusion", fusion, "father fusion: exact, information or trace")
      ->check(CLI::IsMember({"exact", "information", "trace"}));
  vmpp_examples::addThreadOptions(app, lo.threads, lo.thread_poll_us,
                   "threads for matching and the normal equations, and for filling the coarse maps beside the fine one");
  double scan_period_s = 0;
  app.add_option("--scan-period", scan_period_s,
                 "time between scans for the motion plausibility test, s (default: the median step of DIR/times.txt, "
                 "the simulator's sweep, or 0.1)")
      ->check(vmpp_examples::kPositiveFinite);
  app.add_option("--max-acceleration", lo.max_acceleration_mps2,
                 "a pose further off constant velocity than this acceleration reaches in one scan period is unsure, "
                 "m/s^2 (0: no test)")
      ->check(vmpp_examples::kNonNegativeFinite)
      ->capture_default_str();
  app.add_option("--max-angular-acceleration", lo.max_angular_acceleration_radps2,
                 "the same for the rotation, rad/s^2 (0: no test)")
      ->check(vmpp_examples::kNonNegativeFinite)
      ->capture_default_str();
  app.add_option("--prior-acceleration", lo.prior_acceleration_mps2,
                 "motion prior: each alignment is tied to the constant-velocity prediction with 1 sigma = what this "
                 "acceleration reaches in one scan period, m/s^2 (0 for both: no prior)")
      ->check(vmpp_examples::kNonNegativeFinite)
      ->capture_default_str();
  app.add_option("--prior-angular-acceleration", lo.prior_angular_acceleration_radps2,
                 "the same for the rotation, rad/s^2")
      ->check(vmpp_examples::kNonNegativeFinite)
      ->capture_default_str();
  std::string trace_admission = "auto";
  app.add_option("--trace-admission", trace_admission,
                 "with per-point times and the continuous de-skew: a voxel's points wait outside the map until a "
                 "second trace of the scan pattern crosses it (for single-trace scanners such as a rosette); "
                 "auto: on for the simulator's rosette, off otherwise")
      ->check(CLI::IsMember({"auto", "on", "off"}))
      ->capture_default_str();
  app.add_option("--sweep-angular-acceleration", lo.sweep_angular_acceleration_radps2,
                 "continuous de-skew: angular acceleration within a sweep (1 sigma, rad/s^2) that the sweep's "
                 "constant-rate motion does not follow; its effect is added to the pose covariance (0: off)")
      ->check(vmpp_examples::kNonNegativeFinite)
      ->capture_default_str();
  app.add_option("--sweep-acceleration", lo.sweep_acceleration_mps2,
                 "the same for the linear acceleration, m/s^2 (0: off)")
      ->check(vmpp_examples::kNonNegativeFinite)
      ->capture_default_str();
  app.add_flag("--map-at-reference", map_at_reference,
               "localisation against a map of the reference: each scan is aligned as usual from the constant-velocity "
               "prediction, then inserted at its reference pose (de-skewed by the reference motion), so that every "
               "error is one scan's against an exact map; reports the scan errors (needs reference poses)");
  app.add_flag("--verbose", verbose, "one diagnostic line per scan on stderr");
  CLI11_PARSE(app, argc, argv);
  if (kitti_dir.empty() && scene.empty()) {
    std::fprintf(stderr, "vmpp_lo: give --kitti DIR or --scene NAME (see --help)\n");
    return 2;
  }
  if (!(min_range_m < max_range_m)) {
    std::fprintf(stderr, "vmpp_lo: --min-range (%g m) must be below --max-range (%g m): no return would be kept\n",
                 min_range_m, max_range_m);
    return 2;
  }

  try {
    map_settings.merging = !no_merging;
    map_settings.fusion = fusion == "exact" ? vmpp::FusionMode::kExact
                          : fusion == "information" ? vmpp::FusionMode::kInformation
                                                    : vmpp::FusionMode::kTrace;
    // The scans: KITTI bins from disk, or sweeps simulated on demand with per-point times.
    vmpp_examples::KittiSequence seq;
    std::unique_ptr<vmpp_sim::Simulator> sim;
    vmpp_sim::SimSettings ss;
    if (!kitti_dir.empty()) {
      seq = vmpp_examples::openKittiSequence(kitti_dir, poses_path);
    } else {
      ss.scene = scene;
      ss.lidar = vmpp_sim::lidarTypeFromName(lidar);
      ss.seed = seed;
      ss.duration_s = duration_s;
      ss.corner_transition_s = corner_transition_s;
      sim = std::make_unique<vmpp_sim::Simulator>(ss);
    }
    const std::size_t n = sim ? sim->scanCount() : seq.scan_files.size();
    if (static_start_s > 0 && !sim && seq.times.empty())
      throw std::invalid_argument("--static-start needs scan times: " + kitti_dir + "/times.txt not found");
    if (!sim && seq.poses.empty() && (!plot_path.empty() || !reference_out_path.empty()))
      throw std::invalid_argument(std::string(plot_path.empty() ? "--reference-out" : "--plot") +
                                  " needs reference poses: give --poses, or put poses.txt in " + kitti_dir);
    if (!sim && seq.poses.empty() && map_at_reference)
      throw std::invalid_argument("--map-at-reference needs reference poses: give --poses, or put poses.txt in " + kitti_dir);
    if (single_resolution) lo.coarse_voxels_m.clear();
    // The scan pattern: a single trace (the rosette) needs a second trace through a voxel before
    // the voxel's points define a plane (LidarOdometrySettings::trace_admission).
    lo.trace_admission =
        trace_admission == "on" || (trace_admission == "auto" && sim && ss.lidar == vmpp_sim::LidarType::kRosette);
    // The down-sampler's face merge (voxelGridDownsample): on by default, but for a single-trace
    // pattern, whose cells hold a point or two (measured worse on the rosette forest; README).
    if (merge_m < 0) merge_m = lo.trace_admission ? 0.0 : 0.06;
    // The scan period of the motion plausibility test: given, or what the data says.
    if (scan_period_s > 0) {
      lo.scan_period_s = scan_period_s;
    } else if (sim) {
      lo.scan_period_s = ss.scan_period_s;
    } else if (seq.times.size() >= 2) {
      std::vector<double> steps;
      for (std::size_t i = 1; i < seq.times.size(); ++i) steps.push_back(seq.times[i] - seq.times[i - 1]);
      lo.scan_period_s = percentile(steps, 0.5);  // > 0: openKittiSequence refuses times that do not increase
    }
    vmpp_examples::LidarOdometry odom(lo);
    std::vector<Eigen::Isometry3d> est, ref = seq.poses;
    std::vector<double> times = seq.times, ms_scan, ms_load, ms_down, ms_register, ms_align, ms_insert;
    std::size_t unsure = 0, retried = 0, implausible = 0, prior_held = 0, static_scans = 0, reopened = 0, restarted = 0;
    // --map-at-reference: each scan's error against the reference (translation m, rotation deg).
    std::vector<double> scan_error_m, scan_error_deg, scan_nees;
    std::size_t bad_scans = 0, bad_scans_unsure = 0, bad_scans_consistent = 0;
    const double kChi2Pose99 = vmpp::chiSquareQuantile(0.99, 6);
    Eigen::Isometry3d T_first_lidar = Eigen::Isometry3d::Identity();  // simulated: the world is the first sweep's end
    // Error of the estimate T of scan i against the reference, both taken relative to their first pose.
    const auto errorAgainstReference = [&](std::size_t i, const Eigen::Isometry3d& T) -> Eigen::Isometry3d {
      return (ref.front().inverse() * ref[i]).inverse() * (est.front().inverse() * T);
    };
    // Standstill at the start (--standstill auto): each scan, before alignment, against the raw
    // scans taken at the first pose so far (the first, and every later one judged still).
    vmpp_examples::StandstillSettings still_settings;
    still_settings.range_stddev_m = odom.noise().settings().range_stddev_m;
    vmpp_examples::StandstillDetector still_detector(still_settings);
    bool detecting_standstill = standstill == "auto" && !(static_start_s > 0);
    for (std::size_t i = 0; i < n; ++i) {
      const auto t_scan = Clock::now();
      auto t0 = Clock::now();
      std::vector<Eigen::Vector3f> raw;
      std::vector<float> dt_s;
      double period_s = 0;
      if (sim) {
        vmpp_sim::SimulatedScan sweep = sim->scan(i);
        raw = std::move(sweep.points_lidar);
        dt_s = std::move(sweep.dt_s);
        period_s = sweep.t_end - sweep.t_start;
        const Eigen::Isometry3d T_world_lidar = sim->trajectory().pose(sweep.t_end) * ss.T_body_lidar;
        if (i == 0) T_first_lidar = T_world_lidar;
        ref.push_back(T_first_lidar.inverse() * T_world_lidar);
        times.push_back(sweep.t_end);
      } else {
        raw = vmpp_examples::readKittiBin(seq.scan_files[i]);
      }
      ms_load.push_back(msSince(t0));
      vmpp_examples::StandstillTest still_test;
      if (detecting_standstill) {
        if (i == 0) {
          still_detector.setReference(raw);
        } else {
          still_test = still_detector.compare(raw);
          if (still_test.still) {
            still_detector.addToReference(raw);
          } else {  // the first scan that moved ends the start, and the reference's memory goes
            detecting_standstill = false;
            still_detector = vmpp_examples::StandstillDetector(still_settings);
          }
        }
      }
      // The first scan is the whole map the second is aligned to: on the coarser grid most of its
      // 0.5 m voxels hold fewer than the 5 points a plane needs.
      const double leaf = i == 0 ? first_leaf_m : leaf_m;
      const auto prepare = [&](const Eigen::Isometry3d* motion) {
        const auto t_prep = Clock::now();
        const auto pts = motion ? vmpp_examples::voxelGridDownsample(
                                      vmpp_examples::deskewConstantMotion(raw, dt_s, period_s, *motion), leaf,
                                      min_range_m, max_range_m, merge_m)
                                : vmpp_examples::voxelGridDownsample(raw, leaf, min_range_m, max_range_m, merge_m);
        ms_down.back() += msSince(t_prep);
        return std::vector<Eigen::Vector3d>(pts.begin(), pts.end());
      };
      ms_down.push_back(0.0);
      // De-skew (per-point times only): first by the constant-velocity motion (LidarOdometry::
      // lastMotion); then either the sweep's start and end are solved with its points (continuous),
      // or it is de-skewed again by the motion each pass of alignment gives (passes).
      const bool deskew = !dt_s.empty() && period_s > 0;
      const bool continuous = deskew && deskew_mode == "continuous";
      const auto& poses = odom.poses();
      Eigen::Isometry3d motion = odom.lastMotion();
      std::vector<Eigen::Vector3d> scan;
      std::vector<vmpp_examples::SweepPoint> sweep;
      // The scan de-skewed by motion m (with per-point times), into scan (and sweep).
      const auto prepareBy = [&](const Eigen::Isometry3d& m) {
        if (continuous) {
          // Down-sampled on the de-skewed sweep, each cell with its mean time and its body point at
          // that time.
          const auto t_prep = Clock::now();
          auto prepared = vmpp_examples::prepareSweep(raw, dt_s, period_s, m, leaf, min_range_m, max_range_m, merge_m);
          scan = std::move(prepared.scan);
          sweep = std::move(prepared.sweep);
          ms_down.back() += msSince(t_prep);
        } else {
          scan = prepare(deskew ? &m : nullptr);
        }
      };
      prepareBy(motion);

      t0 = Clock::now();
      double ms_prepare_in_register = 0;
      // Standing still (--static-start, or --standstill auto's test): the scan goes in at the first
      // pose with its exact covariance, as the first scan does. A map of several sweeps is what a
      // sparse pattern (the rosette) needs before alignment against it is unbiased; see README.
      const bool standing =
          i > 0 && ((static_start_s > 0 && times[i] - times[0] < static_start_s) || still_test.still);
      vmpp_examples::ScanResult r;
      if (standing) {
        r.T_world_body = poses.front();
        ++static_scans;
      } else {
        r = odom.align(scan);
      }
      if (continuous && r.aligned) {
        std::vector<Eigen::Vector3d> scan_end;
        r = odom.alignSweep(sweep, r, scan_end);
        scan = std::move(scan_end);
      }
      // Only a motion the alignment found is worth de-skewing by (a low inlier fraction alone, as a
      // skewed sweep has before its passes, does not stop them).
      for (int pass = 1; deskew && !continuous && r.aligned && !r.alignment_failed && pass < deskew_passes; ++pass) {
        motion = poses.back().inverse() * r.T_world_body;
        const double before = ms_down.back();
        scan = prepare(&motion);
        ms_prepare_in_register += ms_down.back() - before;
        r = odom.align(scan, r.T_world_body);
      }
      double r_nees = -1.0;  // map_at_reference: the scan's pose NEES (-1: none)
      if (map_at_reference) {
        // The scan goes in at its reference pose (in the estimate's world, the first scan's frame),
        // exactly known, de-skewed by the reference motion; the estimate is only measured.
        const Eigen::Isometry3d T_ref = ref.front().inverse() * ref[i];
        if (i > 0) {
          const Eigen::Isometry3d E = errorAgainstReference(i, r.T_world_body);
          scan_error_m.push_back(E.translation().norm());
          scan_error_deg.push_back(Eigen::AngleAxisd(E.linear()).angle() * 57.29577951308232);
          // The pose NEES: the error in the aligners' convention (R·Exp(δθ), t + δt in the map's
          // world) against the covariance the scan reports; χ²₆ if that covariance is right.
          Eigen::Matrix<double, 6, 1> e;
          e << vmpp_examples::so3Log(E.linear()), est.front().linear() * T_ref.linear() * E.translation();
          const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(r.covariance);
          if (ldlt.info() == Eigen::Success && ldlt.isPositive() && r.covariance.allFinite()) {
            r_nees = e.dot(ldlt.solve(e));
            scan_nees.push_back(r_nees);
          }
          const bool bad = scan_error_m.back() > 0.05 || scan_error_deg.back() > 1.0;
          bad_scans += bad ? 1 : 0;
          bad_scans_unsure += bad && r.unsure ? 1 : 0;
          bad_scans_consistent += bad && r_nees >= 0 && r_nees <= kChi2Pose99 ? 1 : 0;
        }
        if (deskew && i > 0) prepareBy(ref[i - 1].inverse() * ref[i]);
        vmpp_examples::ScanResult exact = r;  // the inlier fraction stays the alignment's (retry rule)
        exact.T_world_body = T_ref;
        exact.covariance.setZero();
        exact.implausible_motion = exact.unsure_fit = exact.unsure = false;  // lastMotion: the reference's
        const vmpp_examples::ScanResult inserted =
            continuous ? odom.insertSweep(scan, sweep, exact) : odom.insert(scan, exact);
        r.ms_insert = inserted.ms_insert;
        r.reopened_voxels = inserted.reopened_voxels;
        r.restarted_voxels = inserted.restarted_voxels;
        r.admitted_points = inserted.admitted_points;
        r.admitted_waiting_points = inserted.admitted_waiting_points;
        r.waiting_points = inserted.waiting_points;
      } else {
        // With the continuous de-skew, scan[j] is sweep[j] in the end frame (prepareSweep's scan, or
        // alignSweep's scan_end): the sweep's times can decide which voxels a second trace has crossed.
        r = continuous ? odom.insertSweep(scan, sweep, r) : odom.insert(scan, r);
      }
      ms_register.push_back(msSince(t0) - ms_prepare_in_register);
      ms_insert.push_back(r.ms_insert);
      ms_align.push_back(ms_register.back() - r.ms_insert);
      unsure += r.unsure ? 1 : 0;
      retried += r.retried ? 1 : 0;
      implausible += r.implausible_motion ? 1 : 0;
      prior_held += r.prior_held_directions > 0 ? 1 : 0;
      reopened += r.reopened_voxels;
      restarted += r.restarted_voxels;
      const Eigen::Isometry3d& T = r.T_world_body;
      if (verbose) {
        std::fprintf(stderr, "\nscan %zu: %zu points, inliers %.3f, %d iterations%s%s%s", i, scan.size(),
                     r.inlier_fraction, r.iterations, r.retried ? ", retried" : "", r.unsure ? ", UNSURE" : "",
                     r.implausible_motion ? ", implausible motion" : "");
        if (r.prior_held_directions > 0)
          std::fprintf(stderr, ", %d direction%s held by the prior (points/prior information %.2f)",
                       r.prior_held_directions, r.prior_held_directions > 1 ? "s" : "", r.min_points_over_prior_information);
        // Largest standard deviation of the pose, and with a reference the error so far.
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> cov_t(r.covariance.bottomRightCorner<3, 3>());
        std::fprintf(stderr, ", sigma_t_max %.3f m", std::sqrt(std::max(0.0, cov_t.eigenvalues()(2))));
        if (i > 0 && still_test.compared > 0)
          std::fprintf(stderr, ", standstill test: %zu compared, %zu sectors, largest shift %.4f m, median %.4f m%s",
                       still_test.compared, still_test.sectors, still_test.max_sector_shift_m,
                       still_test.median_difference_m, standing ? ", standing" : "");
        if (lo.trace_admission)
          std::fprintf(stderr, ", admitted %zu (%zu had waited), waiting %zu", r.admitted_points, r.admitted_waiting_points,
                       r.waiting_points);
        if (i < ref.size() && !est.empty()) {
          const Eigen::Isometry3d E = errorAgainstReference(i, T);
          std::fprintf(stderr, ", error %.3f m %.2f deg", E.translation().norm(),
                       Eigen::AngleAxisd(E.linear()).angle() * 57.29577951308232);
          if (r_nees >= 0) std::fprintf(stderr, ", NEES %.1f", r_nees);
        }
        std::fprintf(stderr, "\n");
      }
      est.push_back(T);
      ms_scan.push_back(msSince(t_scan));
      std::fprintf(stderr, "\r[vmpp_lo] scan %zu/%zu  %.1f ms  fathers %zu  unsure %zu   ", i + 1, n, ms_scan.back(),
                   odom.map().stats().fathers, unsure);
    }
    std::fprintf(stderr, "\n");

    if (!plot_path.empty()) {  // reference poses are there: checked before the run
      const std::string stem = plot_path.size() > 4 && plot_path.compare(plot_path.size() - 4, 4, ".png") == 0
                                   ? plot_path.substr(0, plot_path.size() - 4)
                                   : plot_path;
      if (out_path.empty()) out_path = stem + "_trajectory.tum";
      if (reference_out_path.empty()) reference_out_path = stem + "_reference.tum";
    }
    if (times.empty())
      for (std::size_t i = 0; i < n; ++i) times.push_back(double(i));
    if (!out_path.empty()) vmpp_examples::writeTum(out_path, times, est);
    if (!reference_out_path.empty()) vmpp_examples::writeTum(reference_out_path, times, ref);
    rusage ru{};
    getrusage(RUSAGE_SELF, &ru);
    const auto st = odom.map().stats();
    std::ostringstream js;
    js.setf(std::ios::fixed);
    js.precision(4);
    js << "{\"scans\": " << n;
    if (!ref.empty() && n >= 3) {
      // Rotation: the ATE's alignment takes out one rotation of the whole trajectory, so a frame that
      // turned early (the rosette's first sweeps rolling at standstill) hides there; the errors
      // against the reference from the first pose on do not.
      const vmpp_examples::RpeResult rpe = vmpp_examples::computeRpe(est, ref);
      double max_rotation_error_deg = 0;
      for (std::size_t k = 0; k < n; ++k)
        max_rotation_error_deg = std::max(
            max_rotation_error_deg, Eigen::AngleAxisd(errorAgainstReference(k, est[k]).linear()).angle() * 57.29577951308232);
      const Eigen::Isometry3d E_end = errorAgainstReference(n - 1, est.back());
      js << ", \"ate_rmse_m\": " << vmpp_examples::computeAte(est, ref).rmse_m;
      js << ", \"rpe_rmse_m\": " << rpe.translation_rmse_m << ", \"rpe_rmse_deg\": " << rpe.rotation_rmse_deg;
      js << ", \"end_error_m\": " << E_end.translation().norm()
         << ", \"end_error_deg\": " << Eigen::AngleAxisd(E_end.linear()).angle() * 57.29577951308232
         << ", \"max_rotation_error_deg\": " << max_rotation_error_deg;
    }
    js << ", \"ms_per_scan_median\": " << percentile(ms_scan, 0.5) << ", \"ms_per_scan_p95\": " << percentile(ms_scan, 0.95)
       << ", \"ms_load_median\": " << percentile(ms_load, 0.5) << ", \"ms_downsample_median\": " << percentile(ms_down, 0.5)
       << ", \"ms_register_median\": " << percentile(ms_register, 0.5)
       << ", \"ms_align_median\": " << percentile(ms_align, 0.5)
       << ", \"ms_map_insert_median\": " << percentile(ms_insert, 0.5)
       << ", \"peak_rss_mb\": " << double(ru.ru_maxrss) / 1024.0 << ", \"fathers\": " << st.fathers
       << ", \"planar_voxels\": " << st.planar_voxels << ", \"unsure_scans\": " << unsure << ", \"retried_scans\": " << retried
       << ", \"implausible_motion_scans\": " << implausible << ", \"prior_held_scans\": " << prior_held << ", \"scan_period_s\": " << lo.scan_period_s
       << ", \"prior_acceleration_mps2\": " << lo.prior_acceleration_mps2
       << ", \"prior_angular_acceleration_radps2\": " << lo.prior_angular_acceleration_radps2
       << ", \"shared_plane_errors\": " << (lo.align.shared_plane_errors ? "true" : "false")
       << ", \"excess_scatter\": " << (map_settings.fit.count_excess_scatter ? "true" : "false")
       << ", \"excess_scatter_sigma\": " << map_settings.fit.excess_scatter_sigma
       << ", \"sweep_angular_acceleration_radps2\": " << lo.sweep_angular_acceleration_radps2
       << ", \"sweep_acceleration_mps2\": " << lo.sweep_acceleration_mps2
       << ", \"trace_admission\": " << (lo.trace_admission ? "true" : "false") << ", \"waiting_points\": " << odom.waitingPoints()
       << ", \"downsample_merge_m\": " << merge_m
       << ", \"static_scans\": " << static_scans
       << ", \"standstill\": \"" << (static_start_s > 0 ? "static-start" : standstill) << "\""
       << ", \"threads\": " << lo.threads << ", \"thread_poll_us\": " << lo.thread_poll_us << ", \"change_detection\": " << map_settings.change_hits
       << ", \"reopened_voxels\": " << reopened << ", \"restarted_voxels\": " << restarted << ", \"merging\": " << (no_merging ? "false" : "true") << ", \"assign_by_projection\": " << (map_settings.assign_by_projection ? "true" : "false") << ", \"fusion\": \"" << fusion << "\"";
    if (map_at_reference && !scan_error_m.empty())
      js << ", \"map_at_reference\": true, \"scan_error_m_median\": " << percentile(scan_error_m, 0.5)
         << ", \"scan_error_m_p95\": " << percentile(scan_error_m, 0.95)
         << ", \"scan_error_m_max\": " << *std::max_element(scan_error_m.begin(), scan_error_m.end())
         << ", \"scan_error_deg_median\": " << percentile(scan_error_deg, 0.5)
         << ", \"scan_error_deg_p95\": " << percentile(scan_error_deg, 0.95)
         << ", \"scan_error_deg_max\": " << *std::max_element(scan_error_deg.begin(), scan_error_deg.end())
         << ", \"bad_scans\": " << bad_scans << ", \"bad_scans_unsure\": " << bad_scans_unsure
         << ", \"bad_scans_consistent\": " << bad_scans_consistent
         << ", \"pose_nees_median\": " << percentile(scan_nees, 0.5) << ", \"pose_nees_p95\": " << percentile(scan_nees, 0.95)
         << ", \"pose_nees_over_chi2_99\": " << std::count_if(scan_nees.begin(), scan_nees.end(), [&](double x) { return x > kChi2Pose99; });
    if (sim) js << ", \"scene\": \"" << scene << "\", \"lidar\": \"" << lidar << "\", \"deskew\": \"" << deskew_mode << "\", \"deskew_passes\": " << deskew_passes;
    js << "}";
    if (!summary_path.empty()) {
      std::ofstream sf(summary_path);
      sf << js.str() << '\n';
      if (!sf) throw std::runtime_error(summary_path + ": cannot write the summary");
    }
    if (!plot_path.empty()) {
      std::string cmd;
      if (vmpp_examples::runPython(std::string(VMPP_EXAMPLES_DIR) + "/odometry/plot_odometry.py",
                                   {"--label", "vmpp_lo", "--reference-label", sim ? "ground truth" : "reference",
                                    "--trajectory", out_path, "--ground-truth", reference_out_path, "--out", plot_path},
                                   cmd) != 0) {
        std::fprintf(stderr, "vmpp_lo: the plot failed (needs /usr/bin/python3 with python3-matplotlib): %s\n", cmd.c_str());
        std::cout << js.str() << std::endl;
        return 3;
      }
      std::fprintf(stderr, "vmpp_lo: wrote %s (%s against %s)\n", plot_path.c_str(), out_path.c_str(),
                   reference_out_path.c_str());
    }
    std::cout << js.str() << std::endl;
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vmpp_lo: %s\n", e.what());
    return 2;
  }
}
