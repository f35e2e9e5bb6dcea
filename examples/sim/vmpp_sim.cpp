// vmpp_sim — writes a simulated LiDAR + IMU sequence with ground truth to disk (layout in
// sequence_io.hpp), deterministic from the seed.
//
//   vmpp_sim --scene corridor --lidar spinning --out DIR [--seed N] [--duration S]
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "sim/sequence_io.hpp"

int main(int argc, char** argv) {
  CLI::App app{"vmpp_sim: simulated LiDAR + IMU sequences with exact ground truth"};
  vmpp_sim::SimSettings s;
  std::string lidar = "spinning", out;
  app.add_option("--scene", s.scene, "corridor, street, forest or dynamic")
      ->check(CLI::IsMember({"corridor", "street", "forest", "dynamic"}));
  app.add_option("--lidar", lidar, "spinning (32 beams, 10 Hz) or rosette (Livox-like)")
      ->check(CLI::IsMember({"spinning", "rosette"}));
  app.add_option("--out", out, "output folder")->required();
  app.add_option("--seed", s.seed, "random seed");
  app.add_option("--duration", s.duration_s, "only the first seconds (0: the whole path)")->check(CLI::NonNegativeNumber);
  app.add_option("--laps", s.laps, "times round the scene's loop (0: the scene's own: dynamic 2, others 1)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--corner-transition", s.corner_transition_s, vmpp_sim::kCornerTransitionHelp)
      ->check(CLI::NonNegativeNumber);
  app.add_option("--range-noise", s.range_stddev_m, "range noise sigma, m")->check(CLI::NonNegativeNumber);
  CLI11_PARSE(app, argc, argv);
  try {
    s.lidar = vmpp_sim::lidarTypeFromName(lidar);
    vmpp_sim::Simulator sim(s);
    vmpp_sim::writeSequence(sim, out, [](std::size_t i, std::size_t n) {
      std::fprintf(stderr, "\r[vmpp_sim] scan %zu/%zu", i, n);
    });
    std::fprintf(stderr, "\n[vmpp_sim] wrote %s: %zu scans, %.1f s, route %.1f m\n", out.c_str(), sim.scanCount(),
                 sim.duration(), sim.trajectory().loopLength() * 1.0);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vmpp_sim: %s\n", e.what());
    return 2;
  }
}
