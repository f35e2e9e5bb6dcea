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
