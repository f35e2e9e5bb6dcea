// The examples' voxel-grid down-sampler against a brute-force reference: an ordered map from
// floor(p / leaf) to the sum and count of the cell's points, in input order.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <tuple>
#include <vector>

#include "odometry/voxel_grid.hpp"
#include "support/test_support.hpp"

namespace {
template <typename PointT>
std::vector<Eigen::Vector3d> referenceDownsample(const std::vector<PointT>& pts, double leaf, double min_r,
                                                 double max_r) {
  std::map<std::tuple<double, double, double>, std::pair<Eigen::Vector3d, int>> cells;
  for (const auto& pf : pts) {
    const Eigen::Vector3d p = pf.template cast<double>();
    if (!p.allFinite() || p.norm() < min_r || p.norm() > max_r) continue;
    auto& c = cells[{std::floor(p.x() / leaf), std::floor(p.y() / leaf), std::floor(p.z() / leaf)}];
    if (c.second == 0) c.first.setZero();
    c.first += p;
    ++c.second;
  }
  std::vector<Eigen::Vector3d> out;
  for (const auto& kv : cells) out.push_back(kv.second.first / kv.second.second);
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    return std::tie(a.x(), a.y(), a.z()) < std::tie(b.x(), b.y(), b.z());
  });
  return out;
}
}  // namespace

TEMPLATE_TEST_CASE("voxel-grid down-sampling equals a brute-force grid, in float and double input",
                   "[examples][voxel_grid]", float, double) {
  using P = Eigen::Matrix<TestType, 3, 1>;
  auto rng = vmpp_test::makeRng(2024);
  const double leaf = 0.5, min_r = 0.4, max_r = 4.5;
  std::vector<P> pts;
  for (int i = 0; i < 20000; ++i) {
    const Eigen::Vector3d p(vmpp_test::uniform(rng, -4, 4), vmpp_test::uniform(rng, -4, 4), vmpp_test::uniform(rng, -2, 2));
    pts.push_back(p.cast<TestType>());
  }
  // Points on cell faces of both signs (floor, not truncation), inside min range, beyond max range.
  for (int i = -6; i <= 6; ++i) {
    pts.push_back(P(TestType(0.5 * i), TestType(-1.0), TestType(0.25)));
    pts.push_back(P(TestType(0.5 * i), TestType(1.0), TestType(-0.5)));
  }
  pts.push_back(P(TestType(0.1), TestType(0.1), TestType(0.1)));
  pts.push_back(P(TestType(4.0), TestType(3.0), TestType(1.0)));
  // Non-finite points are dropped.
  const TestType nan = std::numeric_limits<TestType>::quiet_NaN(), inf = std::numeric_limits<TestType>::infinity();
  pts.push_back(P(nan, TestType(1), TestType(1)));
  pts.push_back(P(TestType(1), -inf, TestType(1)));
  pts.push_back(P(TestType(1), TestType(1), inf));

  const auto out = vmpp_examples::voxelGridDownsample(pts, leaf, min_r, max_r);
  const auto ref = referenceDownsample(pts, leaf, min_r, max_r);
  REQUIRE(ref.size() > 1000);
  REQUIRE(out.size() == ref.size());
  std::size_t differing = 0;
  for (std::size_t i = 0; i < out.size(); ++i) differing += out[i] == ref[i] ? 0 : 1;
  CHECK(differing == 0);  // same cells, same summation order: bit-identical centroids
  for (const auto& c : out) {
    CHECK(c.allFinite());
    CHECK(c.norm() <= max_r);
  }

  CHECK(vmpp_examples::voxelGridDownsample(std::vector<P>{}, leaf, min_r, max_r).empty());
  CHECK(vmpp_examples::voxelGridDownsample(std::vector<P>{P(nan, nan, nan)}, leaf, min_r, max_r).empty());
}

TEST_CASE("voxel-grid down-sampling with times: the same cells, each with its points' mean time", "[examples][voxel_grid]") {
  auto rng = vmpp_test::makeRng(77);
  const double leaf = 0.5, min_r = 0.4, max_r = 4.5;
  std::vector<Eigen::Vector3f> pts;
  std::vector<float> times;
  // Brute force: cell → (sum of points, sum of times, count), in input order.
  std::map<std::tuple<double, double, double>, std::tuple<Eigen::Vector3d, double, int>> cells;
  for (int i = 0; i < 5000; ++i) {
    const Eigen::Vector3d p(vmpp_test::uniform(rng, -4, 4), vmpp_test::uniform(rng, -4, 4), vmpp_test::uniform(rng, -2, 2));
    pts.push_back(p.cast<float>());
    times.push_back(static_cast<float>(vmpp_test::uniform(rng, 0.0, 0.1)));
    const Eigen::Vector3d q = pts.back().cast<double>();
    if (q.norm() < min_r || q.norm() > max_r) continue;
    auto& c = cells[{std::floor(q.x() / leaf), std::floor(q.y() / leaf), std::floor(q.z() / leaf)}];
    if (std::get<2>(c) == 0) std::get<0>(c).setZero();
    std::get<0>(c) += q;
    std::get<1>(c) += double(times.back());
    ++std::get<2>(c);
  }
  pts.emplace_back(std::numeric_limits<float>::quiet_NaN(), 1.f, 1.f);  // dropped with its time
  times.push_back(1000.f);
  const auto timed = vmpp_examples::voxelGridDownsampleTimed(pts, times, leaf, min_r, max_r);
  const auto plain = vmpp_examples::voxelGridDownsample(pts, leaf, min_r, max_r);
  REQUIRE(timed.size() == cells.size());
  REQUIRE(plain.size() == timed.size());
  std::size_t wrong_time = 0, wrong_point = 0;
  for (std::size_t i = 0; i < timed.size(); ++i) {
    wrong_point += timed[i].p == plain[i] ? 0 : 1;
    const Eigen::Vector3d& p = timed[i].p;
    const auto& c = cells.at({std::floor(p.x() / leaf), std::floor(p.y() / leaf), std::floor(p.z() / leaf)});
    wrong_time += std::abs(timed[i].t_s - std::get<1>(c) / std::get<2>(c)) < 1e-12 ? 0 : 1;
  }
  CHECK(wrong_point == 0);
  CHECK(wrong_time == 0);
  times.pop_back();
  CHECK_THROWS_WITH(vmpp_examples::voxelGridDownsampleTimed(pts, times, leaf, min_r, max_r),
                    Catch::Contains("point times"));
}
