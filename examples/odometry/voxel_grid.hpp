// vmpp examples — voxel-grid down-sampling of a scan (one centroid per occupied cell, optionally
// with the mean time of the cell's points).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <vmpp/map/voxel_hash_table.hpp>
#include <vmpp/map/voxel_key.hpp>

namespace vmpp_examples {

/// A down-sampled point with the mean of its cell's point times (seconds after the sweep's start).
struct TimedPoint {
  Eigen::Vector3d p;
  double t_s;
};

namespace detail {
/// One centroid per occupied cell of edge leaf_m, with the mean of the cell's `times` when given
/// (times[i] belongs to pts[i]); see voxelGridDownsample.
template <typename PointT>
std::vector<TimedPoint> voxelGridCells(const std::vector<PointT>& pts, const std::vector<float>* times, double leaf_m,
                                       double min_range_m, double max_range_m) {
  struct Cell {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double t_sum = 0.0;
    int n = 0;
  };
  // The map's own open-addressing table (key → cell index): one slot array and one cell vector,
  // where a node-based std::unordered_map allocates once per occupied cell.
  vmpp::VoxelHashTable index;
  index.reserve(pts.size() / 4 + 1);
  std::vector<Cell> cells;
  cells.reserve(pts.size() / 4 + 1);
  for (std::size_t j = 0; j < pts.size(); ++j) {
    const Eigen::Vector3d p = pts[j].template head<3>().template cast<double>();
    if (!p.allFinite()) continue;
    const double r = p.norm();
    if (r < min_range_m || r > max_range_m) continue;
    const auto k = vmpp::voxelKeyOf<double>(p, leaf_m);
    if (!k) continue;
    const auto [i, inserted] = index.insert(*k, static_cast<std::uint32_t>(cells.size()));
    if (inserted) cells.emplace_back();
    Cell& c = cells[i];
    c.sum += p;
    if (times) c.t_sum += double((*times)[j]);
    ++c.n;
  }
  std::vector<TimedPoint> out;
  out.reserve(cells.size());
  for (const Cell& c : cells) out.push_back({c.sum / c.n, c.t_sum / c.n});
  std::sort(out.begin(), out.end(), [](const TimedPoint& a, const TimedPoint& b) {
    return a.p.x() != b.p.x() ? a.p.x() < b.p.x() : (a.p.y() != b.p.y() ? a.p.y() < b.p.y() : a.p.z() < b.p.z());
  });
  return out;
}
}  // namespace detail

/// Centroid of the finite points in each cell of a grid with edge `leaf_m`; points closer than
/// min_range_m or farther than max_range_m from the sensor origin are dropped. The output order is
/// deterministic (sorted by x), so runs are repeatable.
template <typename PointT>
std::vector<Eigen::Vector3d> voxelGridDownsample(const std::vector<PointT>& pts, double leaf_m, double min_range_m,
                                                 double max_range_m) {
  const auto cells = detail::voxelGridCells(pts, nullptr, leaf_m, min_range_m, max_range_m);
  std::vector<Eigen::Vector3d> out;
  out.reserve(cells.size());
  for (const TimedPoint& c : cells) out.push_back(c.p);
  return out;
}

/// The same cells, each with the mean time of its points (times_s[i] is the time of pts[i]; throws
/// std::invalid_argument when the sizes differ): what continuous-time alignment needs of a sweep.
template <typename PointT>
std::vector<TimedPoint> voxelGridDownsampleTimed(const std::vector<PointT>& pts, const std::vector<float>& times_s,
                                                 double leaf_m, double min_range_m, double max_range_m) {
  if (times_s.size() != pts.size())
    throw std::invalid_argument("voxelGridDownsampleTimed: " + std::to_string(pts.size()) + " points but " +
                                std::to_string(times_s.size()) + " point times");
  return detail::voxelGridCells(pts, &times_s, leaf_m, min_range_m, max_range_m);
}

}  // namespace vmpp_examples
