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

namespace {
/// Mean signed distance, in units of the noise, of the down-sampled centroids from a level plane of
/// 2 cm noise lying d_sigma above a face of 0.3 m cells (50 planes of 4000 points, fixed seeds).
double meanOffsetSigma(double d_sigma, double face_merge_m) {
  const double leaf = 0.3, sigma = 0.02, z0 = 3 * leaf + d_sigma * sigma;
  double sum = 0;
  std::size_t n = 0;
  for (int trial = 0; trial < 50; ++trial) {
    auto rng = vmpp_test::makeRng(1000 + trial);
    std::normal_distribution<double> noise(0.0, sigma);
    std::vector<Eigen::Vector3d> pts;
    for (int i = 0; i < 4000; ++i)
      pts.emplace_back(vmpp_test::uniform(rng, -1.5, 1.5), vmpp_test::uniform(rng, -1.5, 1.5), z0 + noise(rng));
    for (const auto& c : vmpp_examples::voxelGridDownsample(pts, leaf, 0.0, 100.0, face_merge_m)) {
      sum += c.z() - z0;
      ++n;
    }
  }
  return sum / double(n) / sigma;
}
}  // namespace

TEST_CASE("voxel-grid face merge: a surface near a cell face is no longer biased towards the far cell",
          "[examples][voxel_grid]") {
  // Without the merge the centroids of the few points pushed across the face pull the set: the
  // mean offsets are -0.31, -0.62 and -0.86 sigma at 0.5, 1 and 2 sigma (measured), where one
  // centroid of ~40 points has a standard error of 0.16 sigma and the mean of 5000-10000 of them
  // ~0.002 sigma.
  for (const double d : {1.0, 2.0}) {
    INFO("plane " << d << " sigma above the face");
    CHECK(meanOffsetSigma(d, 0.0) < -0.5);
    CHECK(std::abs(meanOffsetSigma(d, 0.06)) < 0.02);
  }
  // At 0.5 sigma the split is nearly even (69 / 31 %): the few cells on the far side hold under
  // half of their neighbours' points less often, and not all merge; what is left is measured -0.13.
  const double near_even = meanOffsetSigma(0.5, 0.0);
  CHECK(near_even < -0.25);
  CHECK(std::abs(meanOffsetSigma(0.5, 0.06)) < 0.5 * std::abs(near_even));
  // On the face itself the two halves are symmetric: unbiased either way.
  CHECK(std::abs(meanOffsetSigma(0.0, 0.0)) < 0.02);
  CHECK(std::abs(meanOffsetSigma(0.0, 0.06)) < 0.02);
}

TEST_CASE("voxel-grid face merge: which cells merge, and what a merged cell holds", "[examples][voxel_grid]") {
  using V = Eigen::Vector3d;
  const double leaf = 0.3, margin = 0.06;
  std::vector<V> pts;
  // Cell (0,0,0) holds 6 points 2 cm below its top face at z = 0.3, cell (0,0,1) 2 points 1 cm
  // above it: one surface split by the face. They merge into the centroid of all 8.
  for (int i = 0; i < 6; ++i) pts.emplace_back(0.05 + 0.02 * i, 0.15, 0.28);
  pts.emplace_back(0.10, 0.12, 0.31);
  pts.emplace_back(0.20, 0.18, 0.31);
  // Cells (2,0,0) (6 points mid-cell) and (2,0,1) (2 points near the face): the larger centroid
  // is not near the face, so they stay apart.
  for (int i = 0; i < 6; ++i) pts.emplace_back(0.65 + 0.02 * i, 0.15, 0.15);
  pts.emplace_back(0.70, 0.15, 0.31);
  pts.emplace_back(0.75, 0.15, 0.31);
  // Cells (4,0,0) and (4,0,1), one point each near their common face: too few to tell a surface,
  // they stay apart.
  pts.emplace_back(1.35, 0.15, 0.29);
  pts.emplace_back(1.35, 0.15, 0.31);
  std::vector<float> times(pts.size());
  for (std::size_t i = 0; i < times.size(); ++i) times[i] = 0.01f * float(i);

  const auto plain = vmpp_examples::voxelGridDownsample(pts, leaf, 0.0, 100.0);
  CHECK(plain.size() == 6);
  // 0 is the plain down-sampler, bit for bit.
  CHECK(vmpp_examples::voxelGridDownsample(pts, leaf, 0.0, 100.0, 0.0) == plain);

  const auto merged = vmpp_examples::voxelGridDownsampleTimed(pts, times, leaf, 0.0, 100.0, margin);
  REQUIRE(merged.size() == 5);
  V sum = V::Zero();
  double t_sum = 0;
  for (int i = 0; i < 8; ++i) sum += pts[std::size_t(i)], t_sum += double(times[std::size_t(i)]);
  const auto first = std::find_if(merged.begin(), merged.end(), [](const auto& c) { return c.p.x() < 0.3; });
  REQUIRE(first != merged.end());
  CHECK((first->p - sum / 8).norm() < 1e-12);
  CHECK(std::abs(first->t_s - t_sum / 8) < 1e-7);
  for (const auto& c : merged)
    if (c.p.x() > 0.3) CHECK(std::find(plain.begin(), plain.end(), c.p) != plain.end());  // the others as they were

  // A margin above a quarter of the leaf is used as a quarter: a 0.1 m grid with 6 cm asked
  // merges what 2.5 cm merges.
  CHECK(vmpp_examples::voxelGridDownsample(pts, 0.1, 0.0, 100.0, 0.06) ==
        vmpp_examples::voxelGridDownsample(pts, 0.1, 0.0, 100.0, 0.025));
  CHECK_THROWS_WITH(vmpp_examples::voxelGridDownsample(pts, leaf, 0.0, 100.0, -0.01), Catch::Contains("face_merge_m"));
  CHECK_THROWS_WITH(vmpp_examples::voxelGridDownsample(pts, leaf, 0.0, 100.0, std::nan("")),
                    Catch::Contains("face_merge_m"));
}
