// SPDX-License-Identifier: BSD-3-Clause
// vmpp — optional multi-threaded batch matching (std::thread; include only if you want threads).
#pragma once

#include <algorithm>
#include <cstddef>
#include <thread>
#include <vector>

#include "vmpp/residual/point_to_plane.hpp"

namespace vmpp {

/// matchAll split over `num_threads` threads (≥ 1) in contiguous chunks; `out` holds the same
/// residuals in the same order as the serial matchAll. `scratch` keeps one buffer per helper
/// thread between calls (the calling thread matches straight into `out`), so steady-state calls
/// allocate only the threads themselves.
///
/// It starts the threads on every call and copies the helpers' residuals into `out` after them,
/// and on a 2-core machine both together cost about what the second thread saves (README,
/// "LiDAR-only odometry"). An estimator that only reduces the residuals (normal equations, a
/// cost) gains more by calling matchRange on threads it keeps and reducing each range on the
/// thread that matched it, as examples/odometry/chunked_residuals.hpp does.
template <typename Scalar, typename Cloud>
std::size_t matchAllParallel(const PointToPlaneMatcher<Scalar>& matcher, const Cloud& cloud_body,
                             const Eigen::Transform<Scalar, 3, Eigen::Isometry>& T_world_body,
                             const PointNoiseModel<Scalar>& noise, std::vector<PointToPlaneResidual<Scalar>>& out,
                             std::vector<std::vector<PointToPlaneResidual<Scalar>>>& scratch, unsigned num_threads,
                             const Mat6<Scalar>* cov_pose = nullptr) {
  const std::size_t n = PointCloudTraits<Cloud>::size(cloud_body);
  const std::size_t threads = std::max<std::size_t>(1, std::min<std::size_t>(num_threads, n / 256 + 1));
  if (scratch.size() < threads - 1) scratch.resize(threads - 1);  // helper t writes scratch[t - 1]
  const std::size_t chunk = (n + threads - 1) / threads;
  std::vector<std::thread> pool;
  pool.reserve(threads - 1);
  for (std::size_t t = 1; t < threads; ++t)
    pool.emplace_back([&, t] {
      matcher.matchRange(cloud_body, std::min(n, t * chunk), std::min(n, (t + 1) * chunk), T_world_body, noise,
                         scratch[t - 1], cov_pose);
    });
  // The calling thread's chunk is the first: it goes straight into `out`, and only the others are
  // copied after it.
  out.reserve(n);
  matcher.matchRange(cloud_body, 0, std::min(n, chunk), T_world_body, noise, out, cov_pose);
  for (auto& th : pool) th.join();
  for (std::size_t t = 0; t + 1 < threads; ++t) out.insert(out.end(), scratch[t].begin(), scratch[t].end());
  return out.size();
}

}  // namespace vmpp
