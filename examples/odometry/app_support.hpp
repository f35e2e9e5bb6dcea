// vmpp examples — small helpers shared by the odometry apps: stage timing and percentiles.
#pragma once

#include <algorithm>
#include <chrono>
#include <vector>

namespace vmpp_examples {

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

}  // namespace vmpp_examples
