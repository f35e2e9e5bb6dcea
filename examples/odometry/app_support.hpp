// vmpp examples — small helpers shared by the odometry apps: stage timing, percentiles, the call
// of the plot script, the thread options and the plane fit's excess-scatter options.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "common/number_checks.hpp"

#include <vmpp/core/plane_accumulator.hpp>

#include "odometry/worker_pool.hpp"

namespace vmpp_examples {

/// --threads (1–64, what they do said by `threads_help`) and --thread-poll-us (the WorkerPool's
/// polling time, 0 to WorkerPool::kMaxSpinMicroseconds) into the two settings.
inline void addThreadOptions(CLI::App& app, unsigned& threads, unsigned& poll_us, const std::string& threads_help) {
  app.add_option("--threads", threads, threads_help + " (the results are the same for any count)")
      ->check(CLI::Range(1u, 64u))
      ->capture_default_str();
  app.add_option("--thread-poll-us", poll_us,
                 "with --threads > 1: microseconds a helper thread polls for the next pass before it sleeps (0: "
                 "sleep at once, less CPU time; the results are the same)")
      ->check(CLI::Range(0u, WorkerPool::kMaxSpinMicroseconds))
      ->capture_default_str();
}

/// --excess-scatter and --excess-scatter-sigma into a map's fit settings
/// (PlaneFitSettings::count_excess_scatter, excess_scatter_sigma).
inline void addExcessScatterOptions(CLI::App& app, vmpp::PlaneFitSettings<double>& fit) {
  app.add_option("--excess-scatter", fit.count_excess_scatter,
                 "a plane whose points scatter about it beyond their noise (a voxel across an edge) adds that excess "
                 "to the variance of every residual against it (1), or not (0, VoxelMap++'s model)")
      ->capture_default_str();
  app.add_option("--excess-scatter-sigma", fit.excess_scatter_sigma,
                 "the excess is counted when the scatter is beyond the noise by this many standard deviations "
                 "(one-sided; 2.33: 99 %)")
      ->check(vmpp_examples::kNonNegativeFinite)
      ->capture_default_str();
}

using Clock = std::chrono::steady_clock;

inline double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/// The q-quantile (nearest rank) of v; 0 for an empty v.
inline double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * double(v.size() - 1) + 0.5))];
}

/// `word` as one shell word: single-quoted, each ' inside written as '\''.
inline std::string shellQuoted(const std::string& word) {
  std::string q = "'";
  for (const char c : word) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

/// Runs `script` with `args` under /usr/bin/python3 (Debian's, where python3-matplotlib is), each
/// argument quoted, and returns the shell's exit status (0: the plot was written). `command`
/// receives the command line, for the caller's message when it fails.
inline int runPython(const std::string& script, const std::vector<std::string>& args, std::string& command) {
  command = "/usr/bin/python3 " + shellQuoted(script);
  for (const std::string& a : args) command += " " + shellQuoted(a);
  return std::system(command.c_str());
}

}  // namespace vmpp_examples
