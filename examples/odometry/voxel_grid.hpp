// vmpp examples — voxel-grid down-sampling of a scan (one centroid per occupied cell).
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include <vmpp/map/voxel_hash_table.hpp>
#include <vmpp/map/voxel_key.hpp>

namespace vmpp_examples {

/// Centroid of the finite points in each cell of a grid with edge `leaf_m`; points closer than
/// min_range_m or farther than max_range_m from the sensor origin are dropped. The output order is
/// deterministic (sorted by x), so runs are repeatable.
template <typename PointT>
std::vector<Eigen::Vector3d> voxelGridDownsample(const std::vector<PointT>& pts, double leaf_m, double min_range_m,
                                                 double max_range_m) {
  struct Cell {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int n = 0;
  };
  // The map's own open-addressing table (key → cell index): one slot array and one cell vector,
  // where a node-based std::unordered_map allocates once per occupied cell.
  vmpp::VoxelHashTable index;
  index.reserve(pts.size() / 4 + 1);
  std::vector<Cell> cells;
  cells.reserve(pts.size() / 4 + 1);
  for (const auto& pf : pts) {
    const Eigen::Vector3d p = pf.template head<3>().template cast<double>();
    if (!p.allFinite()) continue;
    const double r = p.norm();
    if (r < min_range_m || r > max_range_m) continue;
    const auto k = vmpp::voxelKeyOf<double>(p, leaf_m);
    if (!k) continue;
    const auto [i, inserted] = index.insert(*k, static_cast<std::uint32_t>(cells.size()));
    if (inserted) cells.emplace_back();
    Cell& c = cells[i];
    c.sum += p;
    ++c.n;
  }
  std::vector<Eigen::Vector3d> out;
  out.reserve(cells.size());
  for (const Cell& c : cells) out.push_back(c.sum / c.n);
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    return a.x() != b.x() ? a.x() < b.x() : (a.y() != b.y() ? a.y() < b.y() : a.z() < b.z());
  });
  return out;
}

}  // namespace vmpp_examples
