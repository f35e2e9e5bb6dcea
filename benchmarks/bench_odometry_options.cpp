// Cost of two of the odometry's options (examples/odometry/lidar_odometry.hpp), each against the
// same work without it, in one process:
//
// - trace admission (LidarOdometrySettings::trace_admission): building the maps from the same
//   sweeps at the same poses with insertSweep(), with the rule (a fine voxel's points wait until a
//   second trace crosses it) and without it (every point goes in at once);
// - the motion prior (prior_acceleration_mps2, prior_angular_acceleration_radps2): registering
//   one sweep as vmpp_lo does (align() and alignSweep()) on the same maps, with the defaults'
//   prior and with none (both sigmas 0).
//
// The sweeps are the simulated rosette forest's first ones (seed 1, the simulator's Livox-like
// pattern, for which vmpp_lo turns trace admission on), run through vmpp_lo's steps once with the
// defaults: prepared by prepareSweep() with the last motion, aligned, and their poses and
// covariances kept, so that every build below inserts exactly the same data.
#include <cstddef>
#include <memory>
#include <vector>

#include <benchmark/benchmark.h>

#include <Eigen/Geometry>

#include "odometry/lidar_odometry.hpp"
#include "odometry/sweep_aligner.hpp"
#include "sim/simulator.hpp"

namespace {

constexpr std::size_t kSweeps = 30;  // maps from sweeps 0–29; sweep 30 is registered

struct Recorded {
  std::vector<Eigen::Vector3d> scan;      // de-skewed by the last motion, as align() takes it
  std::vector<Eigen::Vector3d> scan_end;  // the sweep in its end frame, as insertSweep() takes it
  std::vector<vmpp_examples::SweepPoint> sweep;
  vmpp_examples::ScanResult aligned;  // what alignSweep() (or, for the first sweep, align()) gave
};

struct Fixture {
  vmpp_examples::LidarOdometrySettings settings;  // vmpp_lo's for the rosette: trace admission on
  std::vector<Recorded> sweeps;                   // kSweeps + 1
};

vmpp_examples::PreparedSweep prepare(const vmpp_sim::SimulatedScan& s, const Eigen::Isometry3d& motion, bool first) {
  // vmpp_lo's defaults: 0.1 m leaf for the first scan, 0.3 m after it, returns in 0.5–80 m.
  return vmpp_examples::prepareSweep(s.points_lidar, s.dt_s, s.t_end - s.t_start, motion, first ? 0.1 : 0.3, 0.5,
                                     80.0);
}

const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture x;
    vmpp_sim::SimSettings ss;
    ss.scene = "forest";
    ss.lidar = vmpp_sim::LidarType::kRosette;
    ss.seed = 1;
    vmpp_sim::Simulator sim(ss);
    x.settings.scan_period_s = ss.scan_period_s;
    x.settings.trace_admission = true;
    vmpp_examples::LidarOdometry odom(x.settings);
    for (std::size_t i = 0; i <= kSweeps; ++i) {
      auto prepared = prepare(sim.scan(i), odom.lastMotion(), i == 0);
      Recorded rec;
      rec.scan = std::move(prepared.scan);
      rec.sweep = std::move(prepared.sweep);
      rec.aligned = odom.align(rec.scan);
      if (rec.aligned.aligned) {
        rec.aligned = odom.alignSweep(rec.sweep, rec.aligned, rec.scan_end);
      } else {
        rec.scan_end = rec.scan;
      }
      if (i < kSweeps) odom.insertSweep(rec.scan_end, rec.sweep, rec.aligned);
      x.sweeps.push_back(std::move(rec));
    }
    return x;
  }();
  return f;
}

// Maps from the recorded sweeps 0…kSweeps−1, each inserted at its recorded pose and covariance;
// `admitted` counts the points that went into the maps (all of them without trace admission).
std::unique_ptr<vmpp_examples::LidarOdometry> build(const vmpp_examples::LidarOdometrySettings& settings,
                                                    std::size_t* admitted = nullptr) {
  const Fixture& f = fixture();
  auto odom = std::make_unique<vmpp_examples::LidarOdometry>(settings);
  std::size_t n = 0;
  for (std::size_t i = 0; i < kSweeps; ++i) {
    const auto r = odom->insertSweep(f.sweeps[i].scan_end, f.sweeps[i].sweep, f.sweeps[i].aligned);
    n += settings.trace_admission ? r.admitted_points : f.sweeps[i].sweep.size();
  }
  if (admitted) *admitted = n;
  return odom;
}

// Arg 1: trace admission on (the rosette's setting), 0: off.
void BM_BuildMaps(benchmark::State& state) {
  const Fixture& f = fixture();
  vmpp_examples::LidarOdometrySettings settings = f.settings;
  settings.trace_admission = state.range(0) != 0;
  std::size_t waiting = 0, points = 0, admitted = 0;
  vmpp::VoxelMapStats stats;
  for (auto _ : state) {
    const auto odom = build(settings, &admitted);
    waiting = odom->waitingPoints();
    stats = odom->map().stats();
    benchmark::DoNotOptimize(stats.voxels);
  }
  for (std::size_t i = 0; i < kSweeps; ++i) points += f.sweeps[i].sweep.size();
  state.counters["sweeps"] = double(kSweeps);
  state.counters["points"] = double(points);
  state.counters["admitted"] = double(admitted);
  state.counters["waiting_at_end"] = double(waiting);
  state.counters["fine_voxels"] = double(stats.voxels);
  state.counters["fine_planar"] = double(stats.planar_voxels);
}
BENCHMARK(BM_BuildMaps)->ArgName("trace_admission")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// Arg 1: the defaults' motion prior, 0: none. The maps are built once per setting, outside the
// timing; align() and alignSweep() leave them as they are, so every iteration does the same work.
void BM_RegisterSweep(benchmark::State& state) {
  const Fixture& f = fixture();
  vmpp_examples::LidarOdometrySettings settings = f.settings;
  if (state.range(0) == 0) {
    settings.prior_acceleration_mps2 = 0;
    settings.prior_angular_acceleration_radps2 = 0;
  }
  const auto odom = build(settings);
  const Recorded& next = f.sweeps[kSweeps];
  std::vector<Eigen::Vector3d> scan_end;
  vmpp_examples::ScanResult r;
  int rigid_iterations = 0;
  for (auto _ : state) {
    r = odom->align(next.scan);
    rigid_iterations = r.iterations;
    if (r.aligned) r = odom->alignSweep(next.sweep, r, scan_end);
    benchmark::DoNotOptimize(r.T_world_body);
  }
  state.counters["points"] = double(next.scan.size());
  state.counters["rigid_iterations"] = rigid_iterations;
  state.counters["sweep_iterations"] = r.iterations;
  state.counters["inliers"] = r.inlier_fraction;
}
BENCHMARK(BM_RegisterSweep)->ArgName("motion_prior")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
