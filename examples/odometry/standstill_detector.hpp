// SPDX-License-Identifier: BSD-3-Clause
// vmpp examples — standstill detection from the sweeps themselves: each sweep is compared with the
// sweeps taken so far at the start pose, bearing by bearing, in the sensor frame, before any
// alignment.
//
// Why: a map of one or a few sweeps of a sparse pattern (a rosette) biases the alignment of the
// next sweep against it by a degree or more (README, "A map of one rosette sweep biases the next"),
// so a sensor that stands still at the start drifts or turns while it does. Inserting those sweeps
// at the first pose, unaligned, builds the map the pattern needs (vmpp_lo --static-start), but the
// caller has to know how long the sensor stood. This detector tells it from the ranges, with no
// plane involved, so the bias above cannot fool it: standing still, a return along a bearing the
// reference saw comes back at the reference's range within the range noise, on every side; a
// translation u changes the range along the bearing ω to a plane of normal n by −(n·u)/(n·ω), which
// has one sign over the bearings facing the motion and the other behind; a rotation moves the
// bearings across the range image.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

namespace vmpp_examples {

/// Settings of StandstillDetector. validate() throws naming the field.
struct StandstillSettings {
  /// Side of a bearing cell (azimuth and elevation), rad. A return is compared with the reference
  /// returns of its cell; 0.3° is 5 cm at 10 m.
  double bearing_cell_rad = 0.3 * 3.14159265358979323846 / 180.0;
  /// Range noise of one return, m (σ_d of the point noise model).
  double range_stddev_m = 0.02;
  /// Still while, in every bearing sector with enough compared returns (12 azimuth sectors of 30°
  /// by 3 elevation bands split at ±15°), the median of the signed range difference is at most
  /// this many range σ. Standing still on the simulator (seed 1, corridor, street, forest) the
  /// largest stays within 0.0071 m (spinning) and 0.0146 m (rosette), and 1σ = 0.02 m is reached
  /// after 1.3–5 cm of motion, in a corridor after up to 10 cm (README, "Standstill at the start").
  double max_sector_shift_sigma = 1.0;
  /// A sector takes part with at least this many compared returns.
  std::size_t min_sector_returns = 100;
  /// Still only while the median of the absolute range difference over all compared returns is at
  /// most this many range σ (a change of the whole scene that leaves the sectors' medians near 0).
  double max_median_difference_sigma = 3.0;
  /// Fewest compared returns; below, the sweep is not judged still (nothing to compare).
  std::size_t min_compared = 200;
  /// Returns closer than this are not compared, m (the sensor's housing, the platform).
  double min_range_m = 0.5;

  void validate() const {
    const auto positive = [](double v) { return v > 0.0 && std::isfinite(v); };
    if (!(bearing_cell_rad > 0.0 && bearing_cell_rad < 0.1))
      throw std::invalid_argument("StandstillSettings::bearing_cell_rad must be in (0, 0.1) rad");
    if (!positive(range_stddev_m)) throw std::invalid_argument("StandstillSettings::range_stddev_m must be finite and > 0");
    if (!positive(max_sector_shift_sigma))
      throw std::invalid_argument("StandstillSettings::max_sector_shift_sigma must be finite and > 0");
    if (min_sector_returns < 1) throw std::invalid_argument("StandstillSettings::min_sector_returns must be >= 1");
    if (!positive(max_median_difference_sigma))
      throw std::invalid_argument("StandstillSettings::max_median_difference_sigma must be finite and > 0");
    if (min_compared < 1) throw std::invalid_argument("StandstillSettings::min_compared must be >= 1");
    if (!(min_range_m >= 0.0) || !std::isfinite(min_range_m))
      throw std::invalid_argument("StandstillSettings::min_range_m must be finite and >= 0");
  }
};

/// Result of StandstillDetector::compare.
struct StandstillTest {
  std::size_t compared = 0;          ///< returns whose bearing cell's reference describes their range
  std::size_t sectors = 0;           ///< bearing sectors with min_sector_returns of them
  double max_sector_shift_m = 0.0;   ///< largest |median of r − r_ref| over those sectors
  double median_difference_m = 0.0;  ///< median of |r − r_ref| over all compared returns
  /// compared ≥ min_compared, at least one sector, and both statistics within their bounds.
  bool still = false;
};

/// Compares sweeps with a reference built from sweeps taken at one pose, bearing by bearing
/// (sensor frame, raw points: standing still, a sweep has no skew). compare() is const and may run
/// on several threads at once; setReference() and addToReference() may not run beside it.
class StandstillDetector {
 public:
  static constexpr int kAzimuthSectors = 12;
  static constexpr int kElevationBands = 3;

  explicit StandstillDetector(const StandstillSettings& s = {})
      : s_((s.validate(), s)), n_az_(static_cast<std::int64_t>(std::ceil(2.0 * kPi / s_.bearing_cell_rad)) + 1) {}

  const StandstillSettings& settings() const noexcept { return s_; }
  /// Bearing cells the reference holds returns in.
  std::size_t referenceCells() const noexcept { return cells_.size(); }

  /// Starts the reference afresh with this sweep (sensor frame, m). Non-finite points and points
  /// closer than min_range_m are skipped.
  template <typename PointT>
  void setReference(const std::vector<PointT>& points_sensor) {
    cells_.clear();
    addToReference(points_sensor);
  }

  /// Adds a sweep taken at the reference's pose (one that compare() judged still), so that the
  /// reference covers more bearings with more returns each: a rosette covers a part of its field
  /// in one sweep, a different part each time.
  template <typename PointT>
  void addToReference(const std::vector<PointT>& points_sensor) {
    cells_.reserve(cells_.size() + points_sensor.size());
    for (const auto& p : points_sensor) {
      Bearing b;
      if (!bearingOf(p, b)) continue;
      const Eigen::Vector3d& ray = b.ray;
      const double r = b.range;
      Cell& c = cells_[b.key];
      c.ray_sum += ray;
      c.min = c.n ? std::min(c.min, r) : r;
      c.max = c.n ? std::max(c.max, r) : r;
      c.sum += r;
      ++c.n;
    }
  }

  /// The sweep (sensor frame, m) against the reference. Without a reference nothing is compared,
  /// and the sweep is not still.
  template <typename PointT>
  StandstillTest compare(const std::vector<PointT>& points_sensor) const {
    StandstillTest out;
    std::array<std::vector<double>, kAzimuthSectors * kElevationBands> by_sector;
    std::vector<double> abs_diffs;
    abs_diffs.reserve(points_sensor.size());
    for (const auto& p : points_sensor) {
      Bearing b;
      if (!bearingOf(p, b)) continue;
      const auto it = cells_.find(b.key);
      if (it == cells_.end()) continue;
      const Cell& c = it->second;
      if (!comparable(c, b.ray)) continue;
      const double d = b.range - c.sum / static_cast<double>(c.n);
      abs_diffs.push_back(std::abs(d));
      by_sector[static_cast<std::size_t>(b.sector)].push_back(d);
    }
    out.compared = abs_diffs.size();
    if (abs_diffs.empty()) return out;
    out.median_difference_m = median(abs_diffs);
    for (auto& v : by_sector) {
      if (v.size() < s_.min_sector_returns) continue;
      ++out.sectors;
      out.max_sector_shift_m = std::max(out.max_sector_shift_m, std::abs(median(v)));
    }
    out.still = out.compared >= s_.min_compared && out.sectors > 0 &&
                out.max_sector_shift_m <= s_.max_sector_shift_sigma * s_.range_stddev_m &&
                out.median_difference_m <= s_.max_median_difference_sigma * s_.range_stddev_m;
    return out;
  }

 private:
  static constexpr double kPi = 3.14159265358979323846;

  struct Cell {
    Eigen::Vector3d ray_sum = Eigen::Vector3d::Zero();
    double sum = 0, min = 0, max = 0;
    std::size_t n = 0;
  };

  /// A cell's reference describes the range at `ray` when its returns agree (within 4 range σ)
  /// and lie close to the ray in bearing: within half a cell for two or more returns, within a
  /// quarter of one for a single return. A spinning LiDAR fires at the same bearings every sweep;
  /// a rosette crosses a cell at a new place each time, and one return elsewhere in the cell says
  /// nothing of how fast the range changes across it (a surface at grazing incidence, an edge):
  /// compared with single returns up to half a cell away, the rosette street standing still shows
  /// sector shifts of up to 0.055 m.
  bool comparable(const Cell& c, const Eigen::Vector3d& ray) const {
    if (c.max - c.min > 4.0 * s_.range_stddev_m) return false;
    const double offset = (ray - c.ray_sum.normalized()).norm();  // chord ≈ angle, rad
    return offset <= (c.n >= 2 ? 0.5 : 0.25) * s_.bearing_cell_rad;
  }

  static double median(std::vector<double>& v) {
    const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
    std::nth_element(v.begin(), mid, v.end());
    return *mid;
  }

  /// A point's unit ray and range, its bearing cell, and its sector (12 azimuth sectors of 30°,
  /// 3 elevation bands split at ±15°).
  struct Bearing {
    Eigen::Vector3d ray;
    double range = 0;
    std::int64_t key = 0;
    int sector = 0;
  };

  /// False for non-finite points and points closer than min_range_m.
  template <typename PointT>
  bool bearingOf(const PointT& p, Bearing& b) const {
    const Eigen::Vector3d q(static_cast<double>(p.x()), static_cast<double>(p.y()), static_cast<double>(p.z()));
    if (!q.allFinite()) return false;
    b.range = q.norm();
    if (!(b.range >= s_.min_range_m) || !(b.range > 0.0)) return false;
    b.ray = q / b.range;
    const double az = std::atan2(b.ray.y(), b.ray.x()) + kPi;  // [0, 2π]
    const double el = std::asin(std::clamp(b.ray.z(), -1.0, 1.0));  // [−π/2, π/2]
    b.key = static_cast<std::int64_t>((el + 0.5 * kPi) / s_.bearing_cell_rad) * n_az_ +
            static_cast<std::int64_t>(az / s_.bearing_cell_rad);
    constexpr double kBand = 15.0 * kPi / 180.0;
    const int a = std::max(0, std::min(kAzimuthSectors - 1, static_cast<int>(az / (2.0 * kPi) * kAzimuthSectors)));
    b.sector = (el < -kBand ? 0 : (el > kBand ? 2 : 1)) * kAzimuthSectors + a;
    return true;
  }

  StandstillSettings s_;
  std::int64_t n_az_;  ///< bearing cells around the azimuth
  std::unordered_map<std::int64_t, Cell> cells_;  ///< bearing cell → its reference ranges, m
};

}  // namespace vmpp_examples
