// vmpp examples — voxel-grid down-sampling of a scan (one centroid per occupied cell, optionally
// with the mean time of the cell's points, and optionally with the cells that split a surface at a
// face merged).
#pragma once

#include <algorithm>
#include <cmath>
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
                                       double min_range_m, double max_range_m, double face_merge_m) {
  if (!std::isfinite(face_merge_m) || face_merge_m < 0)
    throw std::invalid_argument("voxelGridDownsample: face_merge_m must be finite and >= 0, got " +
                                std::to_string(face_merge_m));
  struct Cell {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double t_sum = 0.0;
    int n = 0;
    vmpp::VoxelKey key{};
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
    if (inserted) {
      cells.emplace_back();
      cells.back().key = *k;
    }
    Cell& c = cells[i];
    c.sum += p;
    if (times) c.t_sum += double((*times)[j]);
    ++c.n;
  }
  face_merge_m = std::min(face_merge_m, leaf_m / 4);  // a cell keeps an inside that is near no face
  if (face_merge_m > 0) {
    // A surface near a cell face is split by its noise: the cell across the face holds the few
    // points pushed over, whose centroid lies beyond the face, and an aligner weighs that centroid
    // as much as the centroid of the many (voxelGridDownsample's face_merge_m). Two face
    // neighbours whose centroids both lie within face_merge_m of their common face become one
    // centroid: the smaller joins the larger, if that holds at least kMergeMinPoints points (ties:
    // the earlier cell), decided on the cells as collected, so that chains end at a cell that joins
    // none. A centroid of one or two points says nothing of a surface near the face: in a sparse
    // scan two such cells are as likely parts of different surfaces.
    constexpr int kMergeMinPoints = 3;
    const std::size_t m = cells.size();
    std::vector<std::uint32_t> into(m);
    for (std::size_t i = 0; i < m; ++i) into[i] = static_cast<std::uint32_t>(i);
    const auto larger = [&](std::size_t j, std::size_t i) {
      return cells[j].n >= kMergeMinPoints && (cells[j].n > cells[i].n || (cells[j].n == cells[i].n && j < i));
    };
    for (std::size_t i = 0; i < m; ++i) {
      const Eigen::Vector3d ci = cells[i].sum / cells[i].n;
      double best = face_merge_m;
      const vmpp::VoxelKey& k = cells[i].key;
      const std::int32_t key[3] = {k.x, k.y, k.z};
      for (int a = 0; a < 3; ++a) {
        const double lower = double(key[a]) * leaf_m;
        for (const int side : {-1, 1}) {
          const double face = side < 0 ? lower : lower + leaf_m;
          const double di = std::abs(ci(a) - face);
          if (!(di < best)) continue;
          const std::uint32_t j = index.find(k.offset(a == 0 ? side : 0, a == 1 ? side : 0, a == 2 ? side : 0));
          if (j == vmpp::VoxelHashTable::kEmpty || !larger(j, i)) continue;
          const Eigen::Vector3d cj = cells[j].sum / cells[j].n;
          if (!(std::abs(cj(a) - face) < face_merge_m)) continue;
          best = di;
          into[i] = j;
        }
      }
    }
    for (std::size_t i = 0; i < m; ++i) {
      std::size_t r = i;
      while (into[r] != r) r = into[r];
      if (r == i) continue;
      cells[r].sum += cells[i].sum;
      cells[r].t_sum += cells[i].t_sum;
      cells[r].n += cells[i].n;
      cells[i].n = 0;
    }
  }
  std::vector<TimedPoint> out;
  out.reserve(cells.size());
  for (const Cell& c : cells)
    if (c.n > 0) out.push_back({c.sum / c.n, c.t_sum / c.n});
  std::sort(out.begin(), out.end(), [](const TimedPoint& a, const TimedPoint& b) {
    return a.p.x() != b.p.x() ? a.p.x() < b.p.x() : (a.p.y() != b.p.y() ? a.p.y() < b.p.y() : a.p.z() < b.p.z());
  });
  return out;
}
}  // namespace detail

/// Centroid of the finite points in each cell of a grid with edge `leaf_m`; points closer than
/// min_range_m or farther than max_range_m from the sensor origin are dropped. The output order is
/// deterministic (sorted by x), so runs are repeatable.
///
/// face_merge_m (0: off; at most leaf_m/4 is used; negative or non-finite throws
/// std::invalid_argument): a surface lying near a cell face is split by its noise between the two
/// cells, and the cell on the far side keeps only the points its noise pushed across. Its
/// centroid lies beyond the face, about as far from the surface as the noise reaches, and an
/// aligner gives it the weight of the other cell's centroid: the pair is biased towards the far
/// side. For a plane of 2 cm noise 0.5 / 1 / 2σ from a face of 0.3 m cells, the centroids' mean
/// distance from it is −0.31 / −0.62 / −0.86σ (tests/examples/test_voxel_grid.cpp). Simulated
/// corridors, whose walls lie on cell faces, make this a roll error of ±0.2° that follows the
/// sign of the sensor's roll (README, "The down-sampler's face bias"). With face_merge_m, two face
/// neighbours whose centroids both lie within it of their common face become one centroid, the
/// smaller cell joining the larger one when that holds at least 3 points: −0.13 / 0.00 / 0.00σ
/// with 6 cm (3σ). A few points' centroid tells nothing of a surface near the face, so in sparse
/// scans cells of one or two points stay as they are.
template <typename PointT>
std::vector<Eigen::Vector3d> voxelGridDownsample(const std::vector<PointT>& pts, double leaf_m, double min_range_m,
                                                 double max_range_m, double face_merge_m = 0.0) {
  const auto cells = detail::voxelGridCells(pts, nullptr, leaf_m, min_range_m, max_range_m, face_merge_m);
  std::vector<Eigen::Vector3d> out;
  out.reserve(cells.size());
  for (const TimedPoint& c : cells) out.push_back(c.p);
  return out;
}

/// The same cells, each with the mean time of its points (times_s[i] is the time of pts[i]; throws
/// std::invalid_argument when the sizes differ): what continuous-time alignment needs of a sweep.
template <typename PointT>
std::vector<TimedPoint> voxelGridDownsampleTimed(const std::vector<PointT>& pts, const std::vector<float>& times_s,
                                                 double leaf_m, double min_range_m, double max_range_m,
                                                 double face_merge_m = 0.0) {
  if (times_s.size() != pts.size())
    throw std::invalid_argument("voxelGridDownsampleTimed: " + std::to_string(pts.size()) + " points but " +
                                std::to_string(times_s.size()) + " point times");
  return detail::voxelGridCells(pts, &times_s, leaf_m, min_range_m, max_range_m, face_merge_m);
}

}  // namespace vmpp_examples
