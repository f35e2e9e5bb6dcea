// vmpp_sim — writes a simulated LiDAR + IMU sequence with ground truth to disk (layout in
// sequence_io.hpp), deterministic from the seed; and measures how well each sweep can fix its pose
// (sweep_observability.hpp).
//
//   vmpp_sim --scene corridor --lidar spinning --out DIR [--seed N] [--duration S]
//   vmpp_sim --scene corridor --lidar rosette --observability FILE.csv [--observability-leaf 0.3]
//            [--observability-plot FILE.png]
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "common/number_checks.hpp"

#include "odometry/app_support.hpp"
#include "sim/sequence_io.hpp"
#include "sim/sweep_observability.hpp"

namespace {

/// Writes observeSweep() of every scan to `path` (CSV) and prints which scans leave a direction
/// unobserved. Throws std::runtime_error when the file cannot be written.
void writeObservability(const vmpp_sim::Simulator& sim, const vmpp_sim::ObservabilitySettings& settings,
                        const std::string& path) {
  std::ofstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot write");
  f << "scan,t_s,rays,returns,on_edges,used,unobservable,rotation_bound_deg,translation_bound_m,"
       "weakest_dtheta_x,weakest_dtheta_y,weakest_dtheta_z,weakest_dt_x,weakest_dt_y,weakest_dt_z\n";
  std::vector<std::size_t> blind;  // scans with an unobservable direction
  const std::size_t n = sim.scanCount();
  for (std::size_t k = 0; k < n; ++k) {
    const vmpp_sim::SweepObservability o = vmpp_sim::observeSweep(sim, k, settings);
    char line[512];
    const auto& w = o.weakest_direction;
    std::snprintf(line, sizeof line, "%zu,%.3f,%zu,%zu,%zu,%zu,%d,%.6g,%.6g,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f\n", k, o.t_s,
                  o.rays, o.returns, o.on_edges, o.used, o.unobservable, o.rotation_bound_rad * 57.29577951308232,
                  o.translation_bound_m, w(0), w(1), w(2), w(3), w(4), w(5));
    f << line;
    if (o.unobservable > 0) blind.push_back(k);
    std::fprintf(stderr, "\r[vmpp_sim] observability: scan %zu/%zu", k + 1, n);
  }
  if (!f) throw std::runtime_error(path + ": cannot write");
  // The unobserved scans as runs "a-b".
  std::string runs;
  for (std::size_t i = 0; i < blind.size();) {
    std::size_t j = i;
    while (j + 1 < blind.size() && blind[j + 1] == blind[j] + 1) ++j;
    runs += (runs.empty() ? "" : ", ") + std::to_string(blind[i]) + (j > i ? "-" + std::to_string(blind[j]) : "");
    i = j + 1;
  }
  std::fprintf(stderr, "\n[vmpp_sim] wrote %s: %zu scans, %zu with a direction no sweep of returns fixes%s%s\n",
               path.c_str(), n, blind.size(), blind.empty() ? "" : ": ", runs.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vmpp_sim: simulated LiDAR + IMU sequences with exact ground truth"};
  vmpp_sim::SimSettings s;
  std::string lidar = "spinning", out;
  app.add_option("--scene", s.scene, "corridor, street, forest or dynamic")
      ->check(CLI::IsMember({"corridor", "street", "forest", "dynamic"}));
  app.add_option("--lidar", lidar, "spinning (32 beams, 10 Hz) or rosette (Livox-like)")
      ->check(CLI::IsMember({"spinning", "rosette"}));
  std::string observability;
  vmpp_sim::ObservabilitySettings obs_settings;
  app.add_option("--out", out, "output folder for the sequence");
  app.add_option("--observability", observability,
                 "CSV of how well each sweep fixes its pose from the exact scene: the Cramer-Rao bound of rotation "
                 "and position, and the directions it leaves unobserved");
  app.add_option("--observability-leaf", obs_settings.leaf_m,
                 "with --observability: one return per occupied cell of this edge, as a voxel-grid down-sampler "
                 "keeps (0: every return), m")
      ->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--seed", s.seed, "random seed");
  app.add_option("--duration", s.duration_s, "only the first seconds (0: the whole path)")->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--laps", s.laps, "times round the scene's loop (0: the scene's own: dynamic 2, others 1)")
      ->check(vmpp_examples::kNonNegativeFinite);
  app.add_option("--corner-transition", s.corner_transition_s, vmpp_sim::kCornerTransitionHelp)
      ->check(vmpp_examples::kNonNegativeFinite);
  std::string observability_plot;
  app.add_option("--observability-plot", observability_plot,
                 "with --observability: plot the bounds per sweep, the unobserved sweeps shaded "
                 "(examples/sim/plot_observability.py, /usr/bin/python3 with python3-matplotlib; the script also "
                 "sets an odometry's error against them)");
  app.add_option("--range-noise", s.range_stddev_m, "range noise sigma, m")->check(vmpp_examples::kNonNegativeFinite);
  CLI11_PARSE(app, argc, argv);
  if (!observability_plot.empty() && observability.empty()) {
    std::fprintf(stderr, "vmpp_sim: --observability-plot needs --observability FILE.csv\n");
    return 2;
  }
  if (out.empty() && observability.empty()) {
    std::fprintf(stderr, "vmpp_sim: give --out DIR (the sequence), --observability FILE.csv, or both\n");
    return 2;
  }
  try {
    s.lidar = vmpp_sim::lidarTypeFromName(lidar);
    vmpp_sim::Simulator sim(s);
    if (!out.empty()) {
      vmpp_sim::writeSequence(sim, out, [](std::size_t i, std::size_t n) {
        std::fprintf(stderr, "\r[vmpp_sim] scan %zu/%zu", i, n);
      });
      std::fprintf(stderr, "\n[vmpp_sim] wrote %s: %zu scans, %.1f s, route %.1f m\n", out.c_str(), sim.scanCount(),
                   sim.duration(), sim.trajectory().loopLength() * 1.0);
    }
    if (!observability.empty()) {
      writeObservability(sim, obs_settings, observability);
      if (!observability_plot.empty()) {
        std::string command;
        if (vmpp_examples::runPython(std::string(VMPP_EXAMPLES_DIR) + "/sim/plot_observability.py",
                                     {observability, observability_plot}, command) != 0) {
          std::fprintf(stderr, "vmpp_sim: the plot failed: %s\n", command.c_str());
          return 1;
        }
        std::fprintf(stderr, "[vmpp_sim] plot: %s\n", observability_plot.c_str());
      }
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vmpp_sim: %s\n", e.what());
    return 2;
  }
}
