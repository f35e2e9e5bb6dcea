// Map life cycle: save/load round trip and damaged files, eviction consistent with merging
// (randomised operation sequences with invariant checks), one refit per insert against a refit per
// point, a memory-bounded soak over a 2.5 km simulated drive, and a bad-input sweep with the
// invariants checked after each case.
#include <catch2/catch.hpp>

#include <cstring>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <vmpp/map/binary_io.hpp>
#include <vmpp/map/voxel_map.hpp>
#include <vmpp/residual/point_to_plane.hpp>

#include "support/test_support.hpp"

namespace {

template <typename S>
struct Cloud {
  std::vector<vmpp::Vec3<S>> p;
  std::vector<vmpp::Mat3<S>> cov;
};

/// Floor, two walls, a 5 cm step and a tilted ramp around `origin`, 2 cm noise.
template <typename S>
Cloud<S> roomScene(std::mt19937_64& rng, const Eigen::Vector3d& origin, int per_surface) {
  Cloud<S> c;
  const double sigma = 0.02;
  const auto add = [&](const Eigen::Vector3d& o, const Eigen::Vector3d& e1, const Eigen::Vector3d& e2) {
    for (int i = 0; i < per_surface; ++i) {
      const Eigen::Vector3d p = origin + o + vmpp_test::uniform(rng, 0, 1) * e1 + vmpp_test::uniform(rng, 0, 1) * e2 +
                                sigma * vmpp_test::gaussVec(rng);
      c.p.push_back(p.cast<S>());
      c.cov.push_back((sigma * sigma * Eigen::Matrix3d::Identity()).cast<S>());
    }
  };
  add({0, 0, 0}, {8, 0, 0}, {0, 8, 0});
  add({0, 0, 0}, {8, 0, 0}, {0, 0, 3});
  add({0, 0, 0}, {0, 8, 0}, {0, 0, 3});
  add({4, 4, 0.05}, {2, 0, 0}, {0, 2, 0});
  add({1, 5, 0}, {2, 0, 1}, {0, 2, 0});
  return c;
}

/// n points of the 6 m × 3 m wall x = const (y in [0, 6], z in [0, 3]), 1 cm noise: the change
/// detection tests' surfaces.
template <typename S>
Cloud<S> wallAtX(std::mt19937_64& rng, double x, int n) {
  Cloud<S> c;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p = Eigen::Vector3d(x, vmpp_test::uniform(rng, 0, 6), vmpp_test::uniform(rng, 0, 3)) +
                              0.01 * vmpp_test::gaussVec(rng);
    c.p.push_back(p.cast<S>());
    c.cov.push_back((1e-4 * Eigen::Matrix3d::Identity()).cast<S>());
  }
  return c;
}

template <typename S>
vmpp::InsertResult insertCloud(vmpp::VoxelMap<S>& map, const Cloud<S>& c, std::size_t batch = 5000) {
  vmpp::InsertResult sum;
  for (std::size_t b = 0; b < c.p.size(); b += batch) {
    const std::size_t e = std::min(c.p.size(), b + batch);
    const auto r = map.insert(std::vector<vmpp::Vec3<S>>(c.p.begin() + long(b), c.p.begin() + long(e)),
                              std::vector<vmpp::Mat3<S>>(c.cov.begin() + long(b), c.cov.begin() + long(e)));
    sum.accepted += r.accepted;
    sum.routed += r.routed;
    sum.evicted_voxels += r.evicted_voxels;
  }
  return sum;
}

/// The counts of two maps that should hold the same voxels (a copy, or the same points inserted
/// another way).
void checkSameStats(const vmpp::VoxelMapStats& a, const vmpp::VoxelMapStats& b) {
  CHECK(a.voxels == b.voxels);
  CHECK(a.collecting == b.collecting);
  CHECK(a.planar_voxels == b.planar_voxels);
  CHECK(a.converged == b.converged);
  CHECK(a.fathers == b.fathers);
  CHECK(a.kids == b.kids);
  CHECK(a.points_held == b.points_held);
}

template <typename S>
std::string saved(const vmpp::VoxelMap<S>& map) {
  std::ostringstream out(std::ios::binary);
  map.save(out);
  return out.str();
}

template <typename S>
vmpp::VoxelMap<S> loaded(const std::string& bytes) {
  std::istringstream in(bytes, std::ios::binary);
  return vmpp::VoxelMap<S>::load(in);
}

}  // namespace

TEMPLATE_TEST_CASE("save/load round trip gives identical query and match results", "[voxel_map][io]", float, double) {
  using S = TestType;
  auto rng = vmpp_test::makeRng(101);
  vmpp::VoxelMapSettings<S> st;
  st.fusion = vmpp::FusionMode::kInformation;  // non-default settings must survive too
  st.face_margin_sigma = S(2.5);
  vmpp::VoxelMap<S> map(st);
  insertCloud(map, roomScene<S>(rng, {3, -2, 1}, 30000));
  REQUIRE(map.stats().fathers > 0);
  REQUIRE(map.stats().kids > 0);
  REQUIRE(map.stats().collecting > 0);
  const std::string bytes = saved(map);
  const auto copy = loaded<S>(bytes);
  CHECK(copy.checkInvariants().empty());
  CHECK(copy.settings().fusion == vmpp::FusionMode::kInformation);
  CHECK(copy.settings().face_margin_sigma == S(2.5));
  checkSameStats(map.stats(), copy.stats());

  // Localisation: match against the loaded map without inserting; identical to the original.
  const vmpp::PointToPlaneMatcher<S> m1(map), m2(copy);
  const vmpp::PointNoiseModel<S> noise;
  const auto queries = roomScene<S>(rng, {3, -2, 1}, 2000);
  const Eigen::Transform<S, 3, Eigen::Isometry> T = Eigen::Transform<S, 3, Eigen::Isometry>::Identity();
  std::vector<vmpp::PointToPlaneResidual<S>> r1, r2;
  m1.matchAll(queries.p, T, noise, r1);
  m2.matchAll(queries.p, T, noise, r2);
  REQUIRE(r1.size() == r2.size());
  REQUIRE(r1.size() > queries.p.size() / 2);
  std::size_t same = 0, with_excess = 0;
  for (const auto& r : r1) with_excess += r.plane->excessScatterVariance() > S(0);
  INFO(with_excess << " of " << r1.size() << " residuals against planes with excess scatter");
  // Fathers fused in information form pool their kids' excess scatter (some kid fitted beyond its
  // noise): the round trip carries σ_e² too.
  CHECK(with_excess > 0);
  for (std::size_t i = 0; i < r1.size(); ++i)
    same += (r1[i].h == r2[i].h && r1[i].variance == r2[i].variance && r1[i].J_pose == r2[i].J_pose &&
             r1[i].father_id == r2[i].father_id && r1[i].point_index == r2[i].point_index)
                ? 1
                : 0;
  CHECK(same == r1.size());
  // Saving the copy gives the same bytes: nothing was lost or reinterpreted.
  CHECK(saved(copy) == bytes);

  // The loaded map keeps working: inserting more converges and merges as usual.
  auto more = loaded<S>(bytes);
  insertCloud(more, roomScene<S>(rng, {3, -2, 1}, 5000));
  CHECK(more.checkInvariants().empty());
}

TEMPLATE_TEST_CASE("save/load with assign_by_projection: the loaded map keys later points as the saved one does",
                   "[voxel_map][io][assign_by_projection]", float, double) {
  // The collecting voxels' routing fits are part of the file: the original and its loaded copy,
  // given the same further points, end as the same bytes.
  using S = TestType;
  auto rng = vmpp_test::makeRng(102);
  vmpp::VoxelMapSettings<S> st;
  st.assign_by_projection = true;
  vmpp::VoxelMap<S> map(st);
  const auto first = insertCloud(map, roomScene<S>(rng, {3, -2, 1}, 20000));
  REQUIRE(first.routed > 0);
  REQUIRE(map.stats().collecting > 0);
  auto copy = loaded<S>(saved(map));
  CHECK(copy.settings().assign_by_projection);
  const auto more = roomScene<S>(rng, {3, -2, 1}, 8000);
  const auto r1 = insertCloud(map, more);
  const auto r2 = insertCloud(copy, more);
  CHECK(r1.routed > 0);
  CHECK(r1.routed == r2.routed);
  CHECK(copy.checkInvariants().empty());
  CHECK(saved(copy) == saved(map));
}

TEST_CASE("damaged map files give a clear error and no map", "[voxel_map][io][bad_input]") {
  auto rng = vmpp_test::makeRng(102);
  vmpp::VoxelMapd map;
  insertCloud(map, roomScene<double>(rng, {0, 0, 0}, 10000));
  const std::string good = saved(map);
  REQUIRE(good.size() > 1000);

  const auto fails = [](const std::string& bytes, const std::string& expect) {
    std::istringstream in(bytes, std::ios::binary);
    CHECK_THROWS_WITH(vmpp::VoxelMapd::load(in), Catch::Contains(expect));
  };
  fails("", "bad magic");
  fails("PLY\n garbage", "bad magic");
  for (const std::size_t n : {std::size_t{8}, std::size_t{12}, std::size_t{30}, good.size() / 2, good.size() - 1})
    fails(good.substr(0, n), n <= 20 ? "truncated" : "checksum mismatch");
  std::string flipped = good;
  flipped[good.size() / 3] = static_cast<char>(flipped[good.size() / 3] ^ 0x10);
  fails(flipped, "checksum mismatch");
  std::string version = good;
  version[8] = 7;  // u32 version right after the magic
  fails(version, "unsupported file version 7");
  vmpp::VoxelMapf fmap;
  fails(saved(fmap), "32-bit map, not 64-bit");
}

TEST_CASE("a loaded bounded map reserves its bound at its first insert, not at load", "[voxel_map][io][eviction]") {
  // A bounded map reserves its tables for max_voxels; loading a file must not, or a file that
  // declares a huge bound (valid settings, valid checksum) would allocate gigabytes before any use.
  auto rng = vmpp_test::makeRng(112);
  vmpp::VoxelMapSettings<double> st;
  st.max_voxels = 0x12345;  // a value easy to find in the file
  vmpp::VoxelMapd map(st);
  insertCloud(map, roomScene<double>(rng, {0, 0, 0}, 3000));
  const std::size_t table_bytes = vmpp::VoxelHashTable::bytesToReserve(st.max_voxels);
  REQUIRE(map.stats().bytes_held > table_bytes);  // the fresh map holds its reservation
  const std::string bytes = saved(map);
  const auto at_save = map.stats();

  std::istringstream in(bytes, std::ios::binary);
  auto loaded = vmpp::VoxelMapd::load(in);
  CHECK(loaded.settings().max_voxels == st.max_voxels);
  CHECK(loaded.memoryBoundBytes() == map.memoryBoundBytes());
  INFO("file " << bytes.size() << " B, loaded map " << loaded.stats().bytes_held << " B, saved map "
               << map.stats().bytes_held << " B");
  CHECK(loaded.stats().bytes_held < table_bytes);
  // The first insert reserves the bound: from then on the two maps hold the same bytes.
  const Cloud<double> more = roomScene<double>(rng, {0, 0, 0}, 200);
  insertCloud(map, more);
  insertCloud(loaded, more);
  CHECK(loaded.stats().bytes_held == map.stats().bytes_held);
  CHECK(loaded.stats().bytes_held <= loaded.memoryBoundBytes());
  CHECK(saved(loaded) == saved(map));
  CHECK(loaded.checkInvariants().empty());

  // The same file declaring the largest bound the settings allow, its checksum made valid again.
  const std::uint64_t ours = st.max_voxels, huge = std::uint64_t{1} << 31;
  const std::string pattern(reinterpret_cast<const char*>(&ours), 8);
  const std::size_t at = bytes.find(pattern);
  REQUIRE(at != std::string::npos);
  REQUIRE(bytes.find(pattern, at + 1) == std::string::npos);
  std::string patched = bytes;
  std::memcpy(&patched[at], &huge, 8);
  const std::uint64_t sum = vmpp::detail::fnv1a64(patched.data() + 8, patched.size() - 16);
  std::memcpy(&patched[patched.size() - 8], &sum, 8);
  std::istringstream in_huge(patched, std::ios::binary);
  const auto declared = vmpp::VoxelMapd::load(in_huge);
  CHECK(declared.settings().max_voxels == huge);
  CHECK(declared.stats().bytes_held < table_bytes);
  CHECK(declared.memoryBoundBytes() > huge * 100);  // what inserting into it would hold
  CHECK(declared.stats().converged == at_save.converged);
  CHECK(declared.stats().fathers == at_save.fathers);
  CHECK(declared.checkInvariants().empty());
}

TEST_CASE("load options: the caller's memory bound replaces the file's", "[voxel_map][io][eviction]") {
  // A program that loads a map it did not write keeps it within its own budget: the bound it gives
  // is the loaded map's, whatever the file declares (here unbounded), and a file holding more voxels
  // than that is refused.
  auto rng = vmpp_test::makeRng(113);
  vmpp::VoxelMapd map;  // unbounded
  insertCloud(map, roomScene<double>(rng, {0, 0, 0}, 3000));
  const std::size_t n = map.stats().voxels;
  REQUIRE(n > 40);
  const std::string bytes = saved(map);

  vmpp::VoxelMapLoadOptions opt;
  opt.max_voxels = n + 20;
  std::istringstream in(bytes, std::ios::binary);
  auto bounded = vmpp::VoxelMapd::load(in, opt);
  CHECK(bounded.settings().max_voxels == n + 20);
  vmpp::VoxelMapSettings<double> same = map.settings();
  same.max_voxels = n + 20;
  CHECK(bounded.memoryBoundBytes() == vmpp::VoxelMapd(same).memoryBoundBytes());
  CHECK(bounded.stats().voxels == n);
  CHECK(bounded.checkInvariants().empty());
  // It answers as the saved map does.
  for (const auto& p : roomScene<double>(rng, {0, 0, 0}, 50).p) {
    const auto a = map.lookup(p), b = bounded.lookup(p);
    REQUIRE(a.has_value() == b.has_value());
    if (a) {
      CHECK(a->father_id == b->father_id);
      CHECK(a->plane->params() == b->plane->params());
    }
  }
  // Inserting a second room keeps it within the caller's bound, where the file's map grows on.
  const Cloud<double> elsewhere = roomScene<double>(rng, {20, 0, 0}, 3000);
  const auto res = insertCloud(bounded, elsewhere);
  insertCloud(map, elsewhere);
  CHECK(res.evicted_voxels > 0);
  CHECK(bounded.stats().voxels <= n + 20);
  CHECK(map.stats().voxels > n + 20);
  CHECK(bounded.stats().bytes_held <= bounded.memoryBoundBytes());
  CHECK(bounded.checkInvariants().empty());

  // 0 keeps the file's bound; a bound below the file's voxels is refused; an invalid one is the caller's error.
  std::istringstream in_zero(bytes, std::ios::binary);
  CHECK(vmpp::VoxelMapd::load(in_zero, vmpp::VoxelMapLoadOptions{}).settings().max_voxels == 0);
  opt.max_voxels = n - 1;
  std::istringstream in_small(bytes, std::ios::binary);
  CHECK_THROWS_WITH(vmpp::VoxelMapd::load(in_small, opt),
                    Catch::Contains("the file holds " + std::to_string(n) +
                                    " voxels, more than VoxelMapLoadOptions::max_voxels (" + std::to_string(n - 1) + ")"));
  opt.max_voxels = 5;
  std::istringstream in_invalid(bytes, std::ios::binary);
  CHECK_THROWS_AS(vmpp::VoxelMapd::load(in_invalid, opt), std::invalid_argument);

  // The caller's bound does not hide a file whose own bound is invalid (5, below the 16 allowed).
  vmpp::VoxelMapSettings<double> st;
  st.max_voxels = 0x12345;  // a value easy to find in the file
  vmpp::VoxelMapd small(st);
  insertCloud(small, roomScene<double>(rng, {0, 0, 0}, 500));
  std::string patched = saved(small);
  const std::uint64_t ours = st.max_voxels, invalid = 5;
  const std::size_t at = patched.find(std::string(reinterpret_cast<const char*>(&ours), 8));
  REQUIRE(at != std::string::npos);
  std::memcpy(&patched[at], &invalid, 8);
  const std::uint64_t sum = vmpp::detail::fnv1a64(patched.data() + 8, patched.size() - 16);
  std::memcpy(&patched[patched.size() - 8], &sum, 8);
  opt.max_voxels = 100000;
  std::istringstream in_patched(patched, std::ios::binary);
  CHECK_THROWS_WITH(vmpp::VoxelMapd::load(in_patched, opt), Catch::Contains("invalid settings in the file"));
}

TEST_CASE("evicting a father's root voxel keeps the father plane for its remaining kids", "[voxel_map][eviction]") {
  auto rng = vmpp_test::makeRng(103);
  vmpp::VoxelMapd map;
  insertCloud(map, roomScene<double>(rng, {0, 0, 0}, 40000));
  // The father with most kids and the plane its kids see.
  std::uint32_t best = 0, best_kids = 0;
  map.forEachFather([&](std::uint32_t id, const vmpp::Planed&, std::uint32_t kids) {
    if (kids > best_kids) {
      best = id;
      best_kids = kids;
    }
  });
  REQUIRE(best_kids > 20);
  vmpp::VoxelKey root_key{}, kid_key{};
  map.forEachConvergedVoxel([&](std::uint32_t v, const vmpp::VoxelKey& k, std::uint32_t father) {
    if (v == best) root_key = k;
    else if (father == best) kid_key = k;
  });
  const auto before = map.lookup(kid_key);
  REQUIRE(before);
  const Eigen::Vector3d params = before->plane->params();
  const Eigen::Matrix3d cov = before->plane->covariance();
  const auto res = map.evictIf([&](const vmpp::VoxelKey& k) { return k == root_key; });
  CHECK(res.evicted_voxels == 1);
  CHECK(res.fathers_rehomed == 1);
  CHECK(res.fathers_removed == 0);
  CHECK(map.checkInvariants().empty());
  CHECK_FALSE(map.lookup(root_key));
  const auto after = map.lookup(kid_key);
  REQUIRE(after);
  CHECK(after->plane->params() == params);
  CHECK(after->plane->covariance() == cov);
  std::uint32_t kids_now = 0;
  map.forEachFather([&](std::uint32_t id, const vmpp::Planed&, std::uint32_t kids) {
    if (id == after->father_id) kids_now = kids;
  });
  CHECK(kids_now == best_kids - 1);  // the heir became the root
}

TEST_CASE("randomised inserts and evictions keep every invariant", "[voxel_map][eviction][invariants]") {
  // Without and with change detection: rooms at random places overlap, so with it converged voxels
  // are re-opened (their trees split, fathers hand over their record) between merges and evictions.
  for (const std::uint32_t hits : {0u, 3u}) {
    auto rng = vmpp_test::makeRng(104);
    vmpp::VoxelMapSettings<double> st;
    st.max_voxels = 3000;
    st.change_hits = hits;
    vmpp::VoxelMapd map(st);
    std::size_t reopened = 0, merges = 0, evicted = 0;
    for (int op = 0; op < 120; ++op) {
      const int kind = static_cast<int>(vmpp_test::uniform(rng, 0, 10));
      if (kind < 7) {
        // Dense enough that voxels converge within a few rooms, close enough that rooms overlap.
        const Eigen::Vector3d o(vmpp_test::uniform(rng, -8, 8), vmpp_test::uniform(rng, -8, 8), 0);
        const auto c = roomScene<double>(rng, o, 1200);
        const auto r = map.insert(c.p, c.cov);
        reopened += r.reopened;
        merges += r.merges;
        evicted += r.evicted_voxels;
      } else if (kind < 9) {
        const Eigen::Vector3d c(vmpp_test::uniform(rng, -30, 30), vmpp_test::uniform(rng, -30, 30), 0);
        evicted += map.evictOutside(c, vmpp_test::uniform(rng, 5, 40)).evicted_voxels;
      } else {
        evicted += map.evictLeastRecentlyHit(static_cast<std::size_t>(vmpp_test::uniform(rng, 0, 500))).evicted_voxels;
      }
      const std::string bad = map.checkInvariants();
      INFO("change_hits " << hits << ", operation " << op << " kind " << kind);
      REQUIRE(bad.empty());
      REQUIRE(map.stats().voxels <= st.max_voxels);
    }
    INFO("change_hits " << hits << ": " << merges << " merges, " << reopened << " re-opened, " << evicted << " evicted");
    CHECK(merges > 1000);
    CHECK(evicted > 10000);
    if (hits == 0) CHECK(reopened == 0);
    else CHECK(reopened > 50);
    CHECK_THROWS_WITH(map.evictOutside(Eigen::Vector3d(0, 0, std::nan("")), 1.0), Catch::Contains("finite"));
  }
}

TEMPLATE_TEST_CASE("an insert leaves the map that a refit after every point gives", "[voxel_map][lifecycle]", float,
                   double) {
  // VoxelMap refits a collecting voxel once per insert (and where the face margin reads a plane
  // mid-insert), not after every point. The same points, one insert each, refit after every
  // point: both maps must hold the same voxels, states and planes, bit for bit. Merging is off
  // (it runs at the end of each insert, so the batching would change the merge order), and the
  // map has no voxel bound (eviction order follows the insert count). The face margin shares
  // points across the room's walls, which lie on voxel faces, change detection re-opens and
  // restarts voxels when the ramp and a wall move, and points are keyed by their projection onto
  // the planes (assign_by_projection), collecting voxels' by the fit they had at 5, 10, 20 and 40
  // points.
  using S = TestType;
  auto rng = vmpp_test::makeRng(131);
  vmpp::VoxelMapSettings<S> st;
  st.merging = false;
  st.change_hits = 3;
  vmpp::VoxelMap<S> batched(st), single(st);
  Cloud<S> all = roomScene<S>(rng, Eigen::Vector3d::Zero(), 3000);
  Cloud<S> moved = roomScene<S>(rng, Eigen::Vector3d(0.2, 0, 0.1), 1500);
  all.p.insert(all.p.end(), moved.p.begin(), moved.p.end());
  all.cov.insert(all.cov.end(), moved.cov.begin(), moved.cov.end());
  vmpp::InsertResult sum_b, sum_s;
  const auto add = [](vmpp::InsertResult& a, const vmpp::InsertResult& r) {
    a.accepted += r.accepted;
    a.newly_converged += r.newly_converged;
    a.margin_shared += r.margin_shared;
    a.reopened += r.reopened;
    a.restarted_nonplanar += r.restarted_nonplanar;
    a.routed += r.routed;
  };
  const std::size_t batch = 2500;
  for (std::size_t b = 0; b < all.p.size(); b += batch) {
    const std::size_t e = std::min(all.p.size(), b + batch);
    add(sum_b, batched.insert(std::vector<vmpp::Vec3<S>>(all.p.begin() + long(b), all.p.begin() + long(e)),
                              std::vector<vmpp::Mat3<S>>(all.cov.begin() + long(b), all.cov.begin() + long(e))));
    REQUIRE(batched.checkInvariants().empty());
  }
  for (std::size_t i = 0; i < all.p.size(); ++i)
    add(sum_s, single.insert(std::vector<vmpp::Vec3<S>>{all.p[i]}, std::vector<vmpp::Mat3<S>>{all.cov[i]}));
  REQUIRE(single.checkInvariants().empty());
  INFO(sum_b.margin_shared << " shared across faces, " << sum_b.newly_converged << " converged, " << sum_b.reopened
                           << " re-opened, " << sum_b.restarted_nonplanar << " restarted, " << sum_b.routed
                           << " routed");
  CHECK(sum_b.margin_shared > 1000);  // the cases the deferral must get right are there
  CHECK(sum_b.reopened > 10);
  CHECK(sum_b.restarted_nonplanar > 10);
  CHECK(sum_b.routed > 100);
  CHECK(sum_b.accepted == sum_s.accepted);
  CHECK(sum_b.routed == sum_s.routed);
  CHECK(sum_b.newly_converged == sum_s.newly_converged);
  CHECK(sum_b.margin_shared == sum_s.margin_shared);
  CHECK(sum_b.reopened == sum_s.reopened);
  CHECK(sum_b.restarted_nonplanar == sum_s.restarted_nonplanar);
  const auto sb = batched.stats();
  checkSameStats(sb, single.stats());
  REQUIRE(sb.voxels == single.stats().voxels);
  std::size_t differ = 0, planes = 0;
  for (std::uint32_t v = 0; v < sb.voxels; ++v) {
    const auto mb = batched.lookupVoxel(v), ms = single.lookupVoxel(v);
    if (bool(mb) != bool(ms)) {
      ++differ;
      continue;
    }
    if (!mb) continue;
    ++planes;
    if (mb->converged != ms->converged || mb->father_id != ms->father_id ||
        mb->plane->params() != ms->plane->params() || mb->plane->covariance() != ms->plane->covariance() ||
        mb->plane->excessScatterVariance() != ms->plane->excessScatterVariance())
      ++differ;
  }
  INFO(planes << " planes compared");
  CHECK(planes > 500);
  CHECK(differ == 0);
}

TEST_CASE("soak: 1e7 points over a 2.5 km drive stay under the memory bound", "[voxel_map][eviction][soak]") {
  // A simulated street drive: every metre a scan of 4000 points on the road and on two building
  // fronts within 30 m of the sensor, 2 cm noise; 2500 scans = 1e7 points, 2.5 km.
  vmpp::VoxelMapSettings<double> st;
  st.max_voxels = 60000;
  vmpp::VoxelMapd map(st);
  const std::size_t bound = map.memoryBoundBytes();
  REQUIRE(bound > 0);
  auto rng = vmpp_test::makeRng(105);
  const double sigma = 0.02;
  std::vector<Eigen::Vector3d> p(4000);
  std::vector<Eigen::Matrix3d> c(4000, sigma * sigma * Eigen::Matrix3d::Identity());
  std::size_t points = 0, peak_after_1km = 0, peak = 0, evicted = 0;
  for (int scan = 0; scan < 2500; ++scan) {
    const double x0 = scan;  // metres along the street
    for (std::size_t i = 0; i < p.size(); ++i) {
      const double x = x0 + vmpp_test::uniform(rng, -30, 30);
      const int surf = static_cast<int>(i % 3);
      const double y = surf == 0 ? vmpp_test::uniform(rng, -8, 8) : (surf == 1 ? -8.0 : 8.0);
      const double z = surf == 0 ? 0.0 : vmpp_test::uniform(rng, 0, 10);
      p[i] = Eigen::Vector3d(x, y, z) + sigma * vmpp_test::gaussVec(rng);
    }
    evicted += map.insert(p, c).evicted_voxels;
    points += p.size();
    if (scan % 25 == 0 || scan == 2499) {
      const auto s = map.stats();
      peak = std::max(peak, s.bytes_held);
      if (x0 >= 1000) peak_after_1km = std::max(peak_after_1km, s.bytes_held);
      REQUIRE(s.voxels <= st.max_voxels);
      REQUIRE(s.bytes_held <= bound);
    }
    if (scan % 500 == 0) REQUIRE(map.checkInvariants().empty());
  }
  WARN("soak: " << points << " points over 2.5 km, peak bytes " << peak << " (after 1 km " << peak_after_1km
                << "), bound " << bound << ", evicted " << evicted << " voxels");
  CHECK(points >= 10000000);
  CHECK(peak_after_1km <= bound);
  CHECK(evicted > 0);
  // The map still serves the current neighbourhood.
  CHECK(map.lookup(Eigen::Vector3d(2499, 0, 0)).has_value());
}

TEST_CASE("bad input sweep: every case gives a status or a named error, and the map stays consistent",
          "[voxel_map][bad_input][invariants]") {
  auto rng = vmpp_test::makeRng(106);
  vmpp::VoxelMapd map;
  insertCloud(map, roomScene<double>(rng, {0, 0, 0}, 5000));
  const auto before = map.stats();
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const Eigen::Matrix3d good_cov = 4e-4 * Eigen::Matrix3d::Identity();
  const auto one = [&](const Eigen::Vector3d& p, const Eigen::Matrix3d& c) {
    return map.insert(std::vector<Eigen::Vector3d>{p}, std::vector<Eigen::Matrix3d>{c});
  };
  // Each case: the status says why, nothing is stored, invariants hold.
  CHECK(one({nan, 0, 0}, good_cov).rejected_invalid == 1);
  CHECK(one({0, inf, 0}, good_cov).rejected_invalid == 1);
  // 1e9 m is inside the key range of 0.5 m voxels (±1.07e9 m): accepted, a voxel of its own far away.
  CHECK(one({1e9, 0, 0}, good_cov).accepted == 1);
  CHECK_FALSE(map.lookup(Eigen::Vector3d(1e9, 0, 0)));  // one point: no plane
  CHECK(one({2e9, 0, 0}, good_cov).rejected_range == 1);
  CHECK(one({-1e9, 3e9, 1e9}, good_cov).rejected_range == 1);
  CHECK(one({1e300, 0, 0}, good_cov).rejected_range == 1);
  // A zero covariance is a valid (noise-free) point: accepted.
  CHECK(one({1, 1, 1}, Eigen::Matrix3d::Zero()).accepted == 1);
  CHECK(one({1, 1, 1}, -good_cov).rejected_invalid == 1);
  Eigen::Matrix3d nan_cov = good_cov;
  nan_cov(1, 2) = nan;
  CHECK(one({1, 1, 1}, nan_cov).rejected_invalid == 1);
  const auto empty = map.insert(std::vector<Eigen::Vector3d>{}, std::vector<Eigen::Matrix3d>{});
  CHECK(empty.accepted == 0);
  CHECK_THROWS_WITH(map.insert(std::vector<Eigen::Vector3d>(2), std::vector<Eigen::Matrix3d>(1)),
                    Catch::Contains("2 points but 1 covariances"));
  // Body-frame insert with a NaN pose or a NaN pose covariance: every point rejected, none stored.
  Eigen::Isometry3d bad_pose = Eigen::Isometry3d::Identity();
  bad_pose.translation().x() = nan;
  const vmpp::PointNoiseModeld noise;
  CHECK(map.insert(std::vector<Eigen::Vector3d>(10, Eigen::Vector3d(1, 2, 3)), bad_pose, noise).rejected_invalid == 10);
  vmpp::Mat6<double> bad_cov_pose = vmpp::Mat6<double>::Identity();
  bad_cov_pose(0, 0) = nan;
  CHECK(map.insert(std::vector<Eigen::Vector3d>(10, Eigen::Vector3d(1, 2, 3)), Eigen::Isometry3d::Identity(), noise,
                   bad_cov_pose)
            .rejected_invalid == 10);
  CHECK(map.checkInvariants().empty());
  const auto after = map.stats();
  CHECK(after.fathers == before.fathers);
  CHECK(after.points_held == before.points_held + 2);  // the 1e9 m point and the zero-covariance point
  CHECK(after.voxels <= before.voxels + 2);
  // Queries with bad input answer "nothing".
  CHECK_FALSE(map.lookup(Eigen::Vector3d(nan, 0, 0)));
  CHECK_FALSE(map.lookup(Eigen::Vector3d(1e12, 0, 0)));
  const vmpp::PointToPlaneMatcher<double> matcher(map);
  CHECK_FALSE(matcher.match(Eigen::Vector3d(nan, 0, 0), Eigen::Isometry3d::Identity(), good_cov));
  CHECK_FALSE(matcher.match(Eigen::Vector3d(1, 1, 0), bad_pose, good_cov));
  CHECK_FALSE(matcher.match(Eigen::Vector3d(1, 1, 0), Eigen::Isometry3d::Identity(), nan_cov));
  // Invalid settings name the field.
  vmpp::VoxelMapSettings<double> st;
  st.max_voxels = 5;
  CHECK_THROWS_WITH(vmpp::VoxelMapd(st), Catch::Contains("max_voxels"));
  st = {};
  st.eviction_fraction = 0;
  CHECK_THROWS_WITH(vmpp::VoxelMapd(st), Catch::Contains("eviction_fraction"));
  st = {};
  st.voxel_size_m = nan;
  CHECK_THROWS_WITH(vmpp::VoxelMapd(st), Catch::Contains("voxel_size_m"));
  vmpp::ResidualSettings<double> rs;
  rs.gate_sigma = -1;
  CHECK_THROWS_WITH(vmpp::PointToPlaneMatcher<double>(map, rs), Catch::Contains("gate_sigma"));
}

TEST_CASE("change detection re-opens voxels of a moved wall and they converge to where it is now",
          "[voxel_map][change]") {
  // A 6 m × 3 m wall at x = 0.2 converges (merged); then it is at x = 0.35 (same voxel column).
  for (const std::uint32_t hits : {0u, 20u}) {
    auto rng = vmpp_test::makeRng(107);
    vmpp::VoxelMapSettings<double> st;
    st.change_hits = hits;
    vmpp::VoxelMapd map(st);
    insertCloud(map, wallAtX<double>(rng, 0.2, 20000));
    REQUIRE(map.stats().fathers >= 1);
    const auto before = map.lookup(Eigen::Vector3d(0.2, 3, 1.5));
    REQUIRE(before);
    CHECK(std::abs(before->plane->signedDistance(Eigen::Vector3d(0.2, 3, 1.5))) < 0.01);
    std::size_t reopened = 0;
    const auto moved = wallAtX<double>(rng, 0.35, 40000);
    for (std::size_t b = 0; b < moved.p.size(); b += 2000) {
      const auto r = map.insert(std::vector<Eigen::Vector3d>(moved.p.begin() + long(b), moved.p.begin() + long(b + 2000)),
                                std::vector<Eigen::Matrix3d>(moved.cov.begin() + long(b), moved.cov.begin() + long(b + 2000)));
      reopened += r.reopened;
      REQUIRE(map.checkInvariants().empty());
    }
    // Fraction of query points on the moved wall whose plane is the new one (|h| < 2 cm).
    int on_new = 0, total = 0;
    for (double y = 0.25; y < 6; y += 0.5)
      for (double z = 0.25; z < 3; z += 0.5) {
        const Eigen::Vector3d q(0.35, y, z);
        const auto m = map.lookup(q);
        ++total;
        if (m && std::abs(m->plane->signedDistance(q)) < 0.02) ++on_new;
      }
    INFO("change_hits " << hits << ": re-opened " << reopened << ", " << on_new << " of " << total
                        << " cells see the moved wall");
    if (hits == 0) {
      CHECK(reopened == 0);
      CHECK(on_new == 0);  // without change detection the map keeps the old wall
    } else {
      CHECK(reopened > 0);
      CHECK(on_new >= total * 9 / 10);
    }
  }
}

TEMPLATE_TEST_CASE("change detection: a voxel that was still collecting when its surface changed maps the new one",
                   "[voxel_map][change]", float, double) {
  using S = TestType;
  using V3 = vmpp::Vec3<S>;
  using M3 = vmpp::Mat3<S>;
  // A 6 m × 3 m wall at x = 0.2 seen for about 25 points per 0.5 m voxel (half of what converges),
  // then a panel at x = 0.4 in front of it, in the same voxel column, hiding it. Each voxel then
  // holds both surfaces and fails the planarity test at 50 points.
  for (const std::uint32_t hits : {0u, 5u}) {
    auto rng = vmpp_test::makeRng(211);
    vmpp::VoxelMapSettings<S> st;
    st.change_hits = hits;
    vmpp::VoxelMap<S> map(st);
    insertCloud(map, wallAtX<S>(rng, 0.2, 72 * 25));
    REQUIRE(map.stats().converged == 0);
    const auto panel = wallAtX<S>(rng, 0.4, 72 * 150);
    std::size_t restarted = 0;
    for (std::size_t b = 0; b < panel.p.size(); b += 1200) {
      const auto r = map.insert(std::vector<V3>(panel.p.begin() + long(b), panel.p.begin() + long(b + 1200)),
                                std::vector<M3>(panel.cov.begin() + long(b), panel.cov.begin() + long(b + 1200)));
      restarted += r.restarted_nonplanar;
      REQUIRE(map.checkInvariants().empty());
    }
    int on_panel = 0, total = 0;
    for (double y = 0.25; y < 6; y += 0.5)
      for (double z = 0.25; z < 3; z += 0.5) {
        const V3 q = Eigen::Vector3d(0.4, y, z).cast<S>();
        const auto m = map.lookup(q);
        ++total;
        if (m && std::abs(double(m->plane->signedDistance(q))) < 0.02) ++on_panel;
      }
    INFO("change_hits " << hits << ": " << restarted << " restarts, " << on_panel << " of " << total
                        << " cells see the panel, " << map.stats().converged << " converged");
    if (hits == 0) {
      CHECK(restarted == 0);
      CHECK(on_panel <= total / 10);  // frozen as non-planar: the panel is never mapped there
    } else {
      CHECK(restarted >= std::size_t(total) * 9 / 10);
      CHECK(on_panel >= total * 9 / 10);
    }
  }
}
