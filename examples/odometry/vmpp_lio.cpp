// vmpp_lio — LiDAR-inertial odometry (IESKF) on the vmpp map.
//
//   vmpp_lio                                   simulated corridor, spinning LiDAR, demo outputs
//   vmpp_lio --scene street --lidar rosette    another simulated scene / sensor, in memory
//   vmpp_lio --kitti DIR                       a sequence written by vmpp_sim (or the same layout)
//
// Prints a progress line while it runs and, as its last line, a one-line JSON summary (ATE, end
// drift, time per scan, peak RSS, fathers). Writes the trajectory (TUM), the ground truth, the map's
// converged voxels, and — with --plot, on by default without arguments — a PNG made by
// plot_odometry.py (python3-matplotlib).
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "common/number_checks.hpp"

#include <vmpp/vmpp.hpp>

#include "datasets/trajectory.hpp"
#include "odometry/app_support.hpp"
#include "odometry/lidar_inertial_odometry.hpp"
#include "sim/sequence_io.hpp"
#include "sim/simulator.hpp"

using vmpp_examples::Clock;
using vmpp_examples::msSince;
using vmpp_examples::percentile;

int main(int argc, char** argv) {
  CLI::App app{"vmpp_lio: LiDAR-inertial odometry (IESKF) on the vmpp mergeable voxel map"};
  std::string scene = "corridor", lidar = "spinning", kitti_dir, out_path = "vmpp_lio_trajectory.tum", summary_path,
              plot_path, fusion = "exact", map_csv = "vmpp_lio_map.csv", gt_path = "vmpp_lio_ground_truth.tum";
  unsigned seed = 1;
  double duration_s = 0, laps = 0, corner_transition_s = 0;
  bool no_merging = false, no_plot = false;
  vmpp_examples::LioSettings lio;
  app.add_option("--scene", scene, "simulated scene: corridor, street, forest, dynamic")
      ->check(CLI::IsMember({"corridor", "street", "forest", "dynamic"}));
  app.add_option("--lidar", lidar, "simulated LiDAR: spinning, rosette")->check(CLI::IsMember({"spinning", "rosette"}));
  app.add_option("--seed", seed, "simulation seed");
  app.add_option("--duration", duration_s, "simulate only the first seconds (0: whole path)")->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--laps", laps, "times round the scene's loop (0: the scene's own: dynamic 2, others 1)")
      ->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--corner-transition", corner_transition_s, vmpp_sim::kCornerTransitionHelp)
      ->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--kitti", kitti_dir, "read a sequence written by vmpp_sim instead of simulating");
  app.add_option("--out", out_path, "estimated trajectory (TUM)");
  app.add_option("--ground-truth-out", gt_path, "ground truth at the scan ends (TUM)");
  app.add_option("--map-out", map_csv, "converged voxels: centre, father id, the father's normal and the centre's distance from it (CSV)");
  app.add_option("--summary", summary_path, "also write the JSON summary to this file");
  app.add_option("--plot", plot_path, "PNG: trajectory against ground truth and a top view of the fathers");
  app.add_flag("--no-plot", no_plot, "do not make the PNG");
  app.add_option("--voxel-size", lio.map.voxel_size_m, "map voxel size, m")->check(vmpp_examples::kPositiveFinite);
  app.add_option("--downsample", lio.downsample_leaf_m, "voxel-grid leaf for each scan, m")->check(vmpp_examples::kPositiveFinite);
  app.add_option("--downsample-merge", lio.downsample_merge_m,
                 "down-sampling: two face-neighbour cells whose centroids both lie this close to their common face "
                 "become one (a surface near a face is split by its noise; 0: off), m; 0.06 is 3 sigma of the 2 cm "
                 "range noise")
      ->check(vmpp_examples::kNonNegativeFinite)
      ->capture_default_str();
  app.add_option("--iterations", lio.max_iterations, "IESKF iterations per scan")->check(vmpp_examples::kPositiveFinite);
  vmpp_examples::addExcessScatterOptions(app, lio.map.fit);
  app.add_flag("--no-merging", no_merging, "keep every voxel's plane (no fathers)");
  app.add_option("--assign-by-projection", lio.map.assign_by_projection,
                 "key each point by its most likely point on the local plane, not by its own coordinates "
                 "(VoxelMapSettings::assign_by_projection)")
      ->capture_default_str();
  app.add_option("--change-detection", lio.map.change_hits,
                 "re-open converged voxels contradicted by this many points from one side (0: off, the paper's map)")
      ->capture_default_str();
  app.add_option("--shared-plane-errors", lio.shared_plane_errors,
                 "the updated covariance counts the error the points on one plane share (1) or is the information "
                 "form's (P^-1 + H^T W H)^-1 (0)")
      ->capture_default_str();
  vmpp_examples::addThreadOptions(app, lio.threads, lio.thread_poll_us, "threads for matching and the normal equations at every iterate");
  app.add_option("--max-voxels", lio.map.max_voxels, "memory bound: most voxels the map keeps (0: unbounded)");
  app.add_option("--fusion", fusion, "father fusion: exact, information or trace")
      ->check(CLI::IsMember({"exact", "information", "trace"}));
  CLI11_PARSE(app, argc, argv);
  if (argc == 1) plot_path = "vmpp_lio_demo.png";
  if (no_plot) plot_path.clear();

  try {
    lio.map.merging = !no_merging;
    lio.map.fusion = fusion == "exact" ? vmpp::FusionMode::kExact
                     : fusion == "information" ? vmpp::FusionMode::kInformation
                                               : vmpp::FusionMode::kTrace;
    vmpp_sim::Sequence seq;
    if (!kitti_dir.empty()) {
      seq = vmpp_sim::readSequence(kitti_dir);
    } else {
      vmpp_sim::SimSettings ss;
      ss.scene = scene;
      ss.lidar = vmpp_sim::lidarTypeFromName(lidar);
      ss.seed = seed;
      ss.duration_s = duration_s;
      ss.laps = laps;
      ss.corner_transition_s = corner_transition_s;
      seq = vmpp_sim::simulateLazy(ss);
    }
    lio.T_body_lidar = seq.T_body_lidar;
    vmpp_examples::LidarInertialOdometry odom(lio);

    std::vector<double> times, ms_scan, ms_sim;
    std::vector<Eigen::Isometry3d> est, gt;
    std::size_t unsure = 0, imu_next = 0, reopened = 0, restarted = 0;
    const std::size_t n = seq.scanCount();
    for (std::size_t i = 0; i < n; ++i) {
      auto t0 = Clock::now();
      const vmpp_sim::SimulatedScan scan = seq.scan(i);
      ms_sim.push_back(msSince(t0));
      t0 = Clock::now();
      while (imu_next < seq.imu.size() && seq.imu[imu_next].t <= scan.t_end + 1e-9) {
        const auto& m = seq.imu[imu_next++];
        odom.addImu({m.t, m.gyro_radps, m.acc_mps2});
      }
      const auto r = odom.processScan(scan.points_lidar, scan.dt_s, scan.t_start, scan.t_end);
      ms_scan.push_back(msSince(t0));
      if (!r.initialised) continue;
      unsure += r.unsure ? 1 : 0;
      reopened += r.reopened_voxels;
      restarted += r.restarted_voxels;
      times.push_back(r.t);
      est.push_back(r.T_world_body);
      if (seq.hasGroundTruth()) gt.push_back(seq.groundTruth(r.t));
      std::fprintf(stderr, "\r[vmpp_lio] scan %zu/%zu  %.1f ms  fathers %zu  unsure %zu   ", i + 1, n, ms_scan.back(),
                   odom.map().stats().fathers, unsure);
    }
    std::fprintf(stderr, "\n");
    if (est.size() < 3) throw std::runtime_error("fewer than 3 scans after the IMU initialisation");

    if (!out_path.empty()) vmpp_examples::writeTum(out_path, times, est);
    if (!gt.empty() && !gt_path.empty()) vmpp_examples::writeTum(gt_path, times, gt);
    if (!map_csv.empty()) {
      std::ofstream mf(map_csv);
      // Each converged voxel: its centre, its father and the father's plane (unit normal, and the
      // signed distance of the voxel centre from it), in the map frame.
      mf << "x,y,z,father,normal_z,normal_x,normal_y,centre_distance_m\n";
      const double vs = odom.map().settings().voxel_size_m;
      odom.map().forEachConvergedVoxel([&](std::uint32_t, const vmpp::VoxelKey& k, std::uint32_t father) {
        const Eigen::Vector3d c = k.centre<double>(vs);
        const auto m = odom.map().lookup(k);
        if (!m || !m->plane) return;
        const Eigen::Vector3d nrm = m->plane->normal();
        mf << c.x() << ',' << c.y() << ',' << c.z() << ',' << father << ',' << nrm.z() << ',' << nrm.x() << ',' << nrm.y()
           << ',' << m->plane->signedDistance(c) << '\n';
      });
      if (!mf) throw std::runtime_error(map_csv + ": cannot write");
    }

    rusage ru{};
    getrusage(RUSAGE_SELF, &ru);
    const auto st = odom.map().stats();
    std::ostringstream js;
    js.setf(std::ios::fixed);
    js.precision(4);
    js << "{\"scans\": " << est.size();
    if (!gt.empty()) {
      double route = 0;
      for (std::size_t k = 1; k < gt.size(); ++k) route += (gt[k].translation() - gt[k - 1].translation()).norm();
      // Errors of the pose relative to the first one (translation and rotation), as vmpp_lo reports them.
      const auto relativeError = [&](std::size_t k) {
        return (gt.front().inverse() * gt[k]).inverse() * (est.front().inverse() * est[k]);
      };
      const Eigen::Isometry3d E_end = relativeError(gt.size() - 1);
      const double end_err = E_end.translation().norm();
      double max_rotation_error_deg = 0;
      for (std::size_t k = 0; k < gt.size(); ++k)
        max_rotation_error_deg =
            std::max(max_rotation_error_deg, Eigen::AngleAxisd(relativeError(k).linear()).angle() * 57.29577951308232);
      const vmpp_examples::RpeResult rpe = vmpp_examples::computeRpe(est, gt);
      js << ", \"ate_rmse_m\": " << vmpp_examples::computeAte(est, gt).rmse_m
         << ", \"rpe_rmse_m\": " << rpe.translation_rmse_m << ", \"rpe_rmse_deg\": " << rpe.rotation_rmse_deg
         << ", \"end_drift_pct\": " << 100.0 * end_err / std::max(route, 1e-9) << ", \"route_m\": " << route
         << ", \"end_error_deg\": " << Eigen::AngleAxisd(E_end.linear()).angle() * 57.29577951308232
         << ", \"max_rotation_error_deg\": " << max_rotation_error_deg;
    }
    js << ", \"ms_per_scan_median\": " << percentile(ms_scan, 0.5) << ", \"ms_per_scan_p95\": " << percentile(ms_scan, 0.95)
       << ", \"ms_simulate_median\": " << percentile(ms_sim, 0.5) << ", \"peak_rss_mb\": " << double(ru.ru_maxrss) / 1024.0
       << ", \"fathers\": " << st.fathers << ", \"planar_voxels\": " << st.planar_voxels << ", \"unsure_scans\": " << unsure << ", \"reopened_voxels\": " << reopened << ", \"restarted_voxels\": " << restarted
       << ", \"scene\": \"" << (kitti_dir.empty() ? scene : std::string("kitti")) << "\", \"lidar\": \""
       << (kitti_dir.empty() ? lidar : std::string("unknown"))
       << "\", \"change_detection\": " << lio.map.change_hits << ", \"downsample_merge_m\": " << lio.downsample_merge_m
       << ", \"shared_plane_errors\": " << (lio.shared_plane_errors ? "true" : "false")
       << ", \"excess_scatter\": " << (lio.map.fit.count_excess_scatter ? "true" : "false")
       << ", \"excess_scatter_sigma\": " << lio.map.fit.excess_scatter_sigma << ", \"threads\": " << lio.threads << ", \"thread_poll_us\": " << lio.thread_poll_us
       << ", \"merging\": " << (no_merging ? "false" : "true") << ", \"assign_by_projection\": " << (lio.map.assign_by_projection ? "true" : "false") << ", \"fusion\": \"" << fusion << "\"}";
    if (!summary_path.empty()) {
      std::ofstream sf(summary_path);
      sf << js.str() << '\n';
      if (!sf) throw std::runtime_error(summary_path + ": cannot write the summary");
    }
    if (!plot_path.empty()) {
      std::string cmd;
      if (vmpp_examples::runPython(std::string(VMPP_EXAMPLES_DIR) + "/odometry/plot_odometry.py",
                                   {"--trajectory", out_path, "--ground-truth", gt_path, "--map", map_csv, "--out", plot_path},
                                   cmd) != 0)
        std::fprintf(stderr, "vmpp_lio: the plot failed (needs /usr/bin/python3 with python3-matplotlib): %s\n", cmd.c_str());
      else
        std::fprintf(stderr, "vmpp_lio: wrote %s, %s and %s\n", plot_path.c_str(), out_path.c_str(), map_csv.c_str());
    }
    std::cout << js.str() << std::endl;
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vmpp_lio: %s\n", e.what());
    return 2;
  }
}
