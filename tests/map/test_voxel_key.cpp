// VoxelKey: floor semantics against brute force, exact negative multiples, range checks, hashing.
#include <catch2/catch.hpp>

#include <unordered_set>

#include <vmpp/map/voxel_key.hpp>

#include "support/test_support.hpp"

using vmpp::VoxelKey;
using vmpp::voxelKeyOf;

TEMPLATE_TEST_CASE("voxel keys follow floor(p / size) against brute force", "[voxel_key]", float, double) {
  using S = TestType;
  auto rng = vmpp_test::makeRng(51);
  for (const double size : {0.1, 0.25, 0.5, 1.0, 3.0}) {
    for (int i = 0; i < 5000; ++i) {
      const double scale = std::pow(10.0, vmpp_test::uniform(rng, -2, 4));
      const vmpp::Vec3<S> p = (scale * vmpp_test::gaussVec(rng)).cast<S>();
      const auto key = voxelKeyOf<S>(p, S(size));
      REQUIRE(key.has_value());
      const std::int32_t k[3] = {key->x, key->y, key->z};
      for (int a = 0; a < 3; ++a) {
        // Brute force: the unique integer k with k·size <= p < (k + 1)·size, up to one rounding of p/size.
        const long double pa = static_cast<long double>(p(a)), sz = static_cast<long double>(S(size));
        const long double tol = 4e-16L * std::max(1.0L, std::abs(pa / sz));
        CHECK(static_cast<long double>(k[a]) <= pa / sz + tol);
        CHECK(pa / sz < static_cast<long double>(k[a]) + 1.0L + tol);
      }
      // The voxel centre maps back to the same key.
      CHECK(voxelKeyOf<S>(key->template centre<S>(S(size)), S(size)) == key);
    }
  }
}

TEMPLATE_TEST_CASE("voxel keys equal std::floor of the quotient on and next to every face", "[voxel_key]", float,
                   double) {
  // voxelKeyOf floors by truncation; this holds it to std::floor(p / size) in double, bit for bit,
  // where the two could differ: quotients at, just below and just above integers of either sign,
  // signed zeros, and the range limits.
  using S = TestType;
  auto rng = vmpp_test::makeRng(52);
  const auto reference = [](S p, S size) {
    return static_cast<std::int32_t>(std::floor(static_cast<double>(p) / static_cast<double>(size)));
  };
  int compared = 0;
  for (const double size : {0.1, 0.25, 0.5, 1.0, 3.0}) {
    const S sz = S(size);
    for (int i = 0; i < 4000; ++i) {
      const double k = std::round(vmpp_test::uniform(rng, -1e6, 1e6) * (i % 2 ? 1.0 : 1e-4));
      S p = S(k * size);
      for (int step = 0; step < 3; ++step) p = std::nextafter(p, -std::numeric_limits<S>::infinity());
      for (int step = 0; step < 7; ++step, p = std::nextafter(p, std::numeric_limits<S>::infinity())) {
        const auto key = voxelKeyOf<S>(vmpp::Vec3<S>(p, -p, p), sz);
        REQUIRE(key.has_value());
        CHECK(key->x == reference(p, sz));
        CHECK(key->y == reference(-p, sz));
        CHECK(key->z == reference(p, sz));
        ++compared;
      }
    }
  }
  CHECK(compared == 5 * 4000 * 7);
  for (const S z : {S(0), -S(0), std::numeric_limits<S>::denorm_min(), -std::numeric_limits<S>::denorm_min()}) {
    const auto key = voxelKeyOf<S>(vmpp::Vec3<S>(z, z, z), S(0.5));
    REQUIRE(key.has_value());
    CHECK(key->x == reference(z, S(0.5)));
  }
}

TEST_CASE("voxel keys are exact at negative multiples of the voxel size", "[voxel_key]") {
  // The reference code truncates and then subtracts one for negatives, which is off by one here.
  for (int m = 1; m <= 1000; ++m) {
    const double p = -0.5 * m;  // exactly representable
    const auto key = voxelKeyOf<double>(Eigen::Vector3d(p, p, -p), 0.5);
    REQUIRE(key.has_value());
    CHECK(key->x == -m);
    CHECK(key->y == -m);
    CHECK(key->z == m);
  }
  CHECK(voxelKeyOf<double>(Eigen::Vector3d(-0.0, 0.0, -1e-300), 0.5) == VoxelKey{0, 0, -1});
}

TEST_CASE("voxel keys reject non-finite and out-of-range coordinates", "[voxel_key][bad_input]") {
  const double inf = std::numeric_limits<double>::infinity();
  CHECK_FALSE(voxelKeyOf<double>(Eigen::Vector3d(std::nan(""), 0, 0), 0.5).has_value());
  CHECK_FALSE(voxelKeyOf<double>(Eigen::Vector3d(0, inf, 0), 0.5).has_value());
  CHECK_FALSE(voxelKeyOf<double>(Eigen::Vector3d(0, 0, -inf), 0.5).has_value());
  CHECK_FALSE(voxelKeyOf<double>(Eigen::Vector3d(1.2e9, 0, 0), 0.5).has_value());  // 2.4e9 > int32 range
  CHECK(voxelKeyOf<double>(Eigen::Vector3d(1.0e9, 0, 0), 0.5).has_value());         // 2.0e9 fits
  CHECK_FALSE(voxelKeyOf<float>(Eigen::Vector3f(0, 0, 1e30f), 0.5f).has_value());
  // The limits themselves: floor(p / size) within ±kMaxVoxelKeyComponent, on both sides.
  const double lim = vmpp::kMaxVoxelKeyComponent;
  const auto x = [](double v) { return voxelKeyOf<double>(Eigen::Vector3d(v, 0, 0), 1.0); };
  REQUIRE(x(lim + 0.5).has_value());
  CHECK(x(lim + 0.5)->x == vmpp::kMaxVoxelKeyComponent);
  CHECK_FALSE(x(lim + 1.0).has_value());
  REQUIRE(x(-lim).has_value());
  CHECK(x(-lim)->x == -vmpp::kMaxVoxelKeyComponent);
  CHECK_FALSE(x(-lim - 0.5).has_value());
}

TEST_CASE("VoxelKeyHash spreads a dense block of keys without collisions", "[voxel_key]") {
  std::unordered_set<std::size_t> hashes;
  const vmpp::VoxelKeyHash h;
  int n = 0;
  for (int x = -20; x < 20; ++x)
    for (int y = -20; y < 20; ++y)
      for (int z = -20; z < 20; ++z, ++n) hashes.insert(h(VoxelKey{x, y, z}));
  CHECK(hashes.size() == static_cast<std::size_t>(n));  // 64000 keys, 64-bit hashes: no collision
  // Low bits (what a power-of-two bucket table uses) are spread too: 4096 buckets, ~15.6 keys each.
  std::vector<int> buckets(4096, 0);
  for (std::size_t v : hashes) ++buckets[v & 4095u];
  CHECK(*std::max_element(buckets.begin(), buckets.end()) < 40);
}
