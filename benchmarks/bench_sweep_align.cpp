// Cost of the continuous-time sweep alignment (examples/odometry/sweep_aligner.hpp) against the rigid
// Gauss–Newton alignment (gauss_newton_aligner.hpp) of the same sweep, on the same map, in one
// process. The sweep is the simulated corridor's sweep 129 (spinning LiDAR, seed 1: the second sweep
// of the first corner), de-skewed by the last motion and down-sampled as vmpp_lo does it; the map
// holds every 2nd sweep before it at its true pose. Both alignments run a fixed number of iterations
// (convergence thresholds 0), so the ratio is the cost per iteration: re-matching, the residuals'
// Jacobians (1×6 for the rigid case, 1×12 with the rotation at each point's time for the sweep) and
// the normal equations.
#include <cmath>
#include <cstddef>
#include <memory>
#include <vector>

#include <benchmark/benchmark.h>

#include <Eigen/Geometry>

#include <vmpp/vmpp.hpp>

#include "odometry/deskew.hpp"
#include "odometry/gauss_newton_aligner.hpp"
#include "odometry/sweep_aligner.hpp"
#include "odometry/voxel_grid.hpp"
#include "sim/simulator.hpp"

namespace {

struct Fixture {
  std::unique_ptr<vmpp::VoxelMapd> map;
  std::unique_ptr<vmpp::PointToPlaneMatcher<double>> matcher;
  vmpp::PointNoiseModeld noise;
  vmpp_examples::PreparedSweep sweep;
  std::vector<Eigen::Vector3f> raw;  // the sweep as simulated, with its point times
  std::vector<float> dt_s;
  double period_s = 0.1;
  Eigen::Isometry3d last_motion = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_begin = Eigen::Isometry3d::Identity(), T_start_end = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 6, 6> cov_begin = Eigen::Matrix<double, 6, 6>::Zero();
  vmpp_examples::AlignSettings settings;
};

const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture x;
    vmpp_sim::SimSettings ss;
    ss.scene = "corridor";
    ss.seed = 1;
    vmpp_sim::Simulator sim(ss);
    const auto truth = [&](double t) { return Eigen::Isometry3d(sim.trajectory().pose(t) * ss.T_body_lidar); };
    x.map = std::make_unique<vmpp::VoxelMapd>();
    const Eigen::Matrix<double, 6, 6> zero = Eigen::Matrix<double, 6, 6>::Zero();
    const std::size_t corner = 129;
    for (std::size_t k = 0; k < corner; k += 2) {
      const vmpp_sim::SimulatedScan s = sim.scan(k);
      const Eigen::Isometry3d T_end = truth(s.t_end);
      x.map->insert(vmpp_examples::voxelGridDownsample(
                        vmpp_examples::deskew(s.points_lidar, s.dt_s, s.t_start, truth, T_end), 0.1, 0.5, 80.0),
                    T_end, x.noise, zero);
    }
    x.matcher = std::make_unique<vmpp::PointToPlaneMatcher<double>>(*x.map);
    const vmpp_sim::SimulatedScan s = sim.scan(corner);
    const double period = s.t_end - s.t_start;
    const Eigen::Isometry3d last_motion = truth(s.t_start - period).inverse() * truth(s.t_start);
    x.sweep = vmpp_examples::prepareSweep(s.points_lidar, s.dt_s, period, last_motion, 0.3, 0.5, 80.0);
    x.raw = s.points_lidar;
    x.dt_s = s.dt_s;
    x.period_s = period;
    x.last_motion = last_motion;
    x.T_begin = truth(s.t_start);
    // Both start from the true end pose moved by 3 cm and 0.5°, as after a rough prediction.
    x.T_start_end = truth(s.t_end) * Eigen::Translation3d(0.02, -0.02, 0.01) *
                    Eigen::AngleAxisd(0.5 * 3.14159265358979 / 180, Eigen::Vector3d(0.3, 0.2, 0.93).normalized());
    x.cov_begin.diagonal() << 9e-8, 9e-8, 9e-8, 1e-6, 1e-6, 1e-6;
    x.settings.max_iterations = 5;
    x.settings.converged_rotation_rad = 0;
    x.settings.converged_translation_m = 0;
    return x;
  }();
  return f;
}

// Both alignments' arguments: shared_plane_errors 0 and 1, each on one and two threads.
void alignArgs(benchmark::internal::Benchmark* b) {
  b->ArgNames({"shared_plane_errors", "threads"});
  for (const int shared : {0, 1})
    for (const int threads : {1, 2}) b->Args({shared, threads});
}

// Args: AlignSettings::shared_plane_errors (1, the default: the covariance of the last iteration
// counts the errors the residuals of one plane share; 0: H⁻¹) and AlignSettings::threads (the
// workspace keeps them from call to call, as the odometry does; the result is the same for any
// count).
void BM_RigidAlign(benchmark::State& state) {
  const Fixture& f = fixture();
  vmpp_examples::AlignSettings settings = f.settings;
  settings.shared_plane_errors = state.range(0) != 0;
  settings.threads = static_cast<unsigned>(state.range(1));
  vmpp_examples::AlignWorkspace workspace;
  vmpp_examples::AlignResult r;
  for (auto _ : state) {
    r = vmpp_examples::alignToMap(*f.matcher, f.sweep.scan, f.noise, f.T_start_end, settings, workspace);
    benchmark::DoNotOptimize(r.T_world_body);
  }
  state.counters["points"] = double(f.sweep.scan.size());
  state.counters["residuals"] = double(r.residuals);
  state.counters["iterations"] = r.iterations;
}
BENCHMARK(BM_RigidAlign)->Apply(alignArgs)->Unit(benchmark::kMillisecond);

// One matching pass over the sweep in ChunkedResiduals' chunks (the part of every iteration that
// the threads share), Arg: threads; against the serial matchAll of the same points.
void BM_ChunkedMatch(benchmark::State& state) {
  const Fixture& f = fixture();
  vmpp_examples::AlignWorkspace workspace;
  vmpp_examples::WorkerPool* pool = workspace.pool(static_cast<unsigned>(state.range(0)));
  std::size_t n = 0;
  for (auto _ : state) {
    n = workspace.residuals.match(*f.matcher, f.sweep.scan, f.sweep.scan.size(), f.T_start_end, f.noise, nullptr, pool);
    benchmark::DoNotOptimize(n);
  }
  state.counters["residuals"] = double(n);
}
BENCHMARK(BM_ChunkedMatch)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond);

void BM_SerialMatchAll(benchmark::State& state) {
  const Fixture& f = fixture();
  std::vector<vmpp::PointToPlaneResidual<double>> out;
  for (auto _ : state) {
    f.matcher->matchAll(f.sweep.scan, f.T_start_end, f.noise, out);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["residuals"] = double(out.size());
}
BENCHMARK(BM_SerialMatchAll)->Unit(benchmark::kMicrosecond);

// As the odometry calls it: the residual and per-point buffers kept from call to call. Args as above.
void BM_SweepAlign(benchmark::State& state) {
  const Fixture& f = fixture();
  vmpp_examples::AlignSettings settings = f.settings;
  settings.shared_plane_errors = state.range(0) != 0;
  settings.threads = static_cast<unsigned>(state.range(1));
  vmpp_examples::AlignWorkspace workspace;
  std::vector<vmpp_examples::SweepPointRotation> rotations;
  std::vector<Eigen::Vector3d> scan_end;
  vmpp_examples::SweepAlignResult r;
  const vmpp_examples::SweepMotion start(f.T_begin, f.T_start_end);
  for (auto _ : state) {
    r = vmpp_examples::alignSweepToMap(*f.matcher, f.sweep.sweep, f.noise, start, f.T_begin, f.cov_begin, settings,
                                       workspace, rotations, scan_end);
    benchmark::DoNotOptimize(r.end.T_world_body);
  }
  state.counters["points"] = double(f.sweep.sweep.size());
  state.counters["residuals"] = double(r.end.residuals);
  state.counters["iterations"] = r.end.iterations;
}
BENCHMARK(BM_SweepAlign)->Apply(alignArgs)->Unit(benchmark::kMillisecond);

// The overload without the per-point buffer, which allocates it (144 bytes a point) on every call.
void BM_SweepAlignOwnBuffer(benchmark::State& state) {
  const Fixture& f = fixture();
  vmpp_examples::AlignWorkspace workspace;
  std::vector<Eigen::Vector3d> scan_end;
  vmpp_examples::SweepAlignResult r;
  const vmpp_examples::SweepMotion start(f.T_begin, f.T_start_end);
  for (auto _ : state) {
    r = vmpp_examples::alignSweepToMap(*f.matcher, f.sweep.sweep, f.noise, start, f.T_begin, f.cov_begin, f.settings,
                                       workspace, scan_end);
    benchmark::DoNotOptimize(r.end.T_world_body);
  }
  state.counters["points"] = double(f.sweep.sweep.size());
}
BENCHMARK(BM_SweepAlignOwnBuffer)->Unit(benchmark::kMillisecond);

// What the prior-held test (LidarOdometrySettings::unsure_points_over_prior_information) adds to
// every iteration that has a motion prior: for the sweep, the end's information with the start
// marginalised and its generalised eigenvalues against the end prior (Arg 1); for a rigid
// alignment the eigenvalues alone (Arg 0). Against BM_SweepAlign's time per iteration (5 a call).
void BM_PriorHeldTest(benchmark::State& state) {
  Eigen::Matrix<double, 12, 12> A;
  for (int i = 0; i < 144; ++i) A(i / 12, i % 12) = std::sin(1.0 + i);  // fixed, full rank
  const Eigen::Matrix<double, 12, 12> H = 1e4 * (A * A.transpose()) + Eigen::Matrix<double, 12, 12>::Identity();
  Eigen::Matrix<double, 6, 6> Omega_b = Eigen::Matrix<double, 6, 6>::Zero(), Omega_e = Omega_b;
  Omega_b.diagonal() << 1.1e7, 1.1e7, 1.1e7, 1e6, 1e6, 1e6;
  Omega_e.diagonal() << 2500, 2500, 2500, 2500, 2500, 2500;
  const bool sweep = state.range(0) != 0;
  for (auto _ : state) {
    const Eigen::Matrix<double, 6, 1> l =
        sweep ? vmpp_examples::informationOverPrior(vmpp_examples::endInformation(H, Omega_b), Omega_e)
              : vmpp_examples::informationOverPrior(H.topLeftCorner<6, 6>(), Omega_e);
    benchmark::DoNotOptimize(l);
  }
}
BENCHMARK(BM_PriorHeldTest)->ArgName("sweep")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// Preparing the sweep as vmpp_lo does (de-skew by the last motion, 0.3 m voxel grid with mean
// times), without (Arg 0) and with the down-sampler's face merge at 60 mm (Arg 60, vmpp_lo's
// default for a spinning LiDAR): the merge's pass over the cells against the whole preparation.
void BM_PrepareSweep(benchmark::State& state) {
  const Fixture& f = fixture();
  const double merge_m = double(state.range(0)) / 1000.0;
  std::size_t points = 0;
  for (auto _ : state) {
    const auto prepared = vmpp_examples::prepareSweep(f.raw, f.dt_s, f.period_s, f.last_motion, 0.3, 0.5, 80.0, merge_m);
    points = prepared.scan.size();
    benchmark::DoNotOptimize(prepared.scan.data());
  }
  state.counters["points_out"] = double(points);
}
BENCHMARK(BM_PrepareSweep)->ArgName("merge_mm")->Arg(0)->Arg(60)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
