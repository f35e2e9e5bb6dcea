// VoxelMap: life cycle, merging scenes (floor, walls + 5 cm step, 45° roof), fusion-mode accuracy,
// settings validation and bad input.
#include <catch2/catch.hpp>

#include <algorithm>
#include <functional>
#include <map>
#include <set>
#include <thread>
#include <vector>

#include <vmpp/map/voxel_map.hpp>

#include "support/test_support.hpp"

using vmpp::VoxelMapd;

namespace {

constexpr double kSigma = 0.02;  // 2 cm isotropic point noise

struct Scene {
  std::vector<Eigen::Vector3d> p;
  std::vector<Eigen::Matrix3d> cov;
  std::vector<int> surface;  // which surface each point was drawn from
};

/// Adds `count` points uniformly on the parallelogram origin + s·e1 + t·e2 (s, t in [0, 1)) with
/// isotropic noise σ = 2 cm.
void addSurface(Scene& sc, std::mt19937_64& rng, int id, const Eigen::Vector3d& origin, const Eigen::Vector3d& e1,
                const Eigen::Vector3d& e2, int count) {
  for (int i = 0; i < count; ++i) {
    const Eigen::Vector3d p = origin + vmpp_test::uniform(rng, 0, 1) * e1 + vmpp_test::uniform(rng, 0, 1) * e2 +
                              kSigma * vmpp_test::gaussVec(rng);
    sc.p.push_back(p);
    sc.cov.push_back(kSigma * kSigma * Eigen::Matrix3d::Identity());
    sc.surface.push_back(id);
  }
}

/// Inserts the scene in shuffled batches of ~10k points, like consecutive scans; returns the sums.
vmpp::InsertResult insertInBatches(VoxelMapd& map, const Scene& sc, std::mt19937_64& rng) {
  vmpp::InsertResult total;
  std::vector<std::size_t> order(sc.p.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  for (std::size_t start = 0; start < order.size(); start += 10000) {
    std::vector<Eigen::Vector3d> p;
    std::vector<Eigen::Matrix3d> c;
    for (std::size_t i = start; i < std::min(order.size(), start + 10000); ++i) {
      p.push_back(sc.p[order[i]]);
      c.push_back(sc.cov[order[i]]);
    }
    const auto res = map.insert(p, c);
    REQUIRE(res.accepted == p.size());
    total.accepted += res.accepted;
    total.newly_converged += res.newly_converged;
    total.merges += res.merges;
    total.merge_rejected_angle += res.merge_rejected_angle;
    total.merge_rejected_offset += res.merge_rejected_offset;
    total.merge_rejected_chi2 += res.merge_rejected_chi2;
    total.merge_rejected_residual += res.merge_rejected_residual;
    total.merge_skipped_unreliable += res.merge_skipped_unreliable;
  }
  return total;
}

std::string rejections(const vmpp::InsertResult& r) {
  return "merges " + std::to_string(r.merges) + ", rejected by angle " + std::to_string(r.merge_rejected_angle) +
         ", by offset " + std::to_string(r.merge_rejected_offset) + ", by chi2 " + std::to_string(r.merge_rejected_chi2) +
         ", by residual " + std::to_string(r.merge_rejected_residual) + ", unreliable pairs skipped " +
         std::to_string(r.merge_skipped_unreliable);
}

/// The father with the most kids (nullptr for a map without fathers) and its kid count.
std::pair<const vmpp::Planed*, std::uint32_t> largestFather(const VoxelMapd& map) {
  const vmpp::Planed* best = nullptr;
  std::uint32_t best_kids = 0;
  map.forEachFather([&](std::uint32_t, const vmpp::Planed& p, std::uint32_t kids) {
    if (!best || kids > best_kids) {
      best = &p;
      best_kids = kids;
    }
  });
  return {best, best_kids};
}

/// Fathers of the converged voxels whose centre lies on surface `pred`.
std::set<std::uint32_t> fathersWhere(const VoxelMapd& map, const std::function<bool(const Eigen::Vector3d&)>& pred) {
  std::set<std::uint32_t> f;
  map.forEachConvergedVoxel([&](std::uint32_t, const vmpp::VoxelKey& key, std::uint32_t father) {
    if (pred(key.centre<double>(map.settings().voxel_size_m))) f.insert(father);
  });
  return f;
}

}  // namespace

TEST_CASE("a 20 m x 20 m floor ends as one father", "[voxel_map][scene]") {
  auto rng = vmpp_test::makeRng(71);
  Scene sc;
  // z = 0.1 m: 5σ from the voxel boundary at z = 0 (see the note in the README on boundary layers).
  addSurface(sc, rng, 0, Eigen::Vector3d(0, 0, 0.1), Eigen::Vector3d(20, 0, 0), Eigen::Vector3d(0, 20, 0), 160000);
  VoxelMapd map;
  const auto ins = insertInBatches(map, sc, rng);
  const auto st = map.stats();
  const std::uint32_t largest = largestFather(map).second + 1;
  INFO("voxels " << st.voxels << ", converged " << st.converged << ", fathers " << st.fathers << ", kids " << st.kids
                 << ", largest father " << largest << " voxels; " << rejections(ins));
  CHECK(st.converged > 1500);  // 1600 voxels of ~100 points each
  // Each voxel meets eq. 9 essentially once, at 99.9% confidence: ~0.1% of true coplanar voxels are
  // expected to stay apart (the message above gives how many and the rejection reasons).
  CHECK(largest >= 0.995 * double(st.converged));
  CHECK(st.fathers <= 1 + st.converged / 500);
}

TEST_CASE("floor, two walls and a 5 cm step stay apart", "[voxel_map][scene]") {
  auto rng = vmpp_test::makeRng(72);
  Scene sc;
  // Floor at z = 0.1 except a 4 m x 4 m platform 5 cm higher.
  addSurface(sc, rng, 0, Eigen::Vector3d(0, 0, 0.1), Eigen::Vector3d(12, 0, 0), Eigen::Vector3d(0, 16, 0), 77000);
  addSurface(sc, rng, 0, Eigen::Vector3d(12, 0, 0.1), Eigen::Vector3d(4, 0, 0), Eigen::Vector3d(0, 8, 0), 12800);
  addSurface(sc, rng, 0, Eigen::Vector3d(12, 12, 0.1), Eigen::Vector3d(4, 0, 0), Eigen::Vector3d(0, 4, 0), 6400);
  addSurface(sc, rng, 1, Eigen::Vector3d(12, 8, 0.15), Eigen::Vector3d(4, 0, 0), Eigen::Vector3d(0, 4, 0), 6400);
  // Walls x = -0.1 and y = -0.1 (5σ from the voxel boundary), 3 m high.
  addSurface(sc, rng, 2, Eigen::Vector3d(-0.1, 0, 0.3), Eigen::Vector3d(0, 16, 0), Eigen::Vector3d(0, 0, 3), 20000);
  addSurface(sc, rng, 3, Eigen::Vector3d(0, -0.1, 0.3), Eigen::Vector3d(16, 0, 0), Eigen::Vector3d(0, 0, 3), 20000);
  VoxelMapd map;
  const auto ins = insertInBatches(map, sc, rng);
  // Voxel centres well inside each surface (away from the step's edges and the corners).
  const auto floor = fathersWhere(map, [](const Eigen::Vector3d& c) {
    return c.z() < 0.5 && c.z() > 0 && c.x() > 1 && c.y() > 1 && !(c.x() > 11.5 && c.x() < 16.5 && c.y() > 7.5 && c.y() < 12.5);
  });
  const auto step = fathersWhere(map, [](const Eigen::Vector3d& c) {
    return c.z() < 0.5 && c.z() > 0 && c.x() > 12.5 && c.x() < 15.5 && c.y() > 8.5 && c.y() < 11.5;
  });
  const auto wall_x = fathersWhere(map, [](const Eigen::Vector3d& c) { return c.x() < 0 && c.z() > 0.5; });
  const auto wall_y = fathersWhere(map, [](const Eigen::Vector3d& c) { return c.y() < 0 && c.z() > 0.5; });
  // Share of the floor's voxels held by its largest father.
  std::map<std::uint32_t, int> floor_count;
  int floor_total = 0;
  map.forEachConvergedVoxel([&](std::uint32_t, const vmpp::VoxelKey& key, std::uint32_t father) {
    const Eigen::Vector3d c = key.centre<double>(map.settings().voxel_size_m);
    if (c.z() < 0.5 && c.z() > 0 && c.x() > 1 && c.y() > 1 &&
        !(c.x() > 11.5 && c.x() < 16.5 && c.y() > 7.5 && c.y() < 12.5)) {
      ++floor_count[father];
      ++floor_total;
    }
  });
  int floor_largest = 0;
  for (const auto& fc : floor_count) floor_largest = std::max(floor_largest, fc.second);
  INFO("floor voxels " << floor_total << ", in its largest father " << floor_largest);
  INFO("fathers: floor " << floor.size() << ", step " << step.size() << ", wall x " << wall_x.size() << ", wall y "
                         << wall_y.size() << "; map fathers " << map.stats().fathers << "; " << rejections(ins));
  REQUIRE_FALSE(floor.empty());
  REQUIRE_FALSE(step.empty());
  REQUIRE_FALSE(wall_x.empty());
  REQUIRE_FALSE(wall_y.empty());
  const auto disjoint = [](const std::set<std::uint32_t>& a, const std::set<std::uint32_t>& b) {
    for (auto x : a)
      if (b.count(x)) return false;
    return true;
  };
  CHECK(disjoint(floor, step));
  CHECK(disjoint(floor, wall_x));
  CHECK(disjoint(floor, wall_y));
  CHECK(disjoint(wall_x, wall_y));
  CHECK(floor_largest >= 0.995 * floor_total);  // the floor around the platform is one plane
  CHECK(floor.size() <= 2);
  CHECK(step.size() == 1);
  CHECK(wall_x.size() == 1);
  CHECK(wall_y.size() == 1);
}

TEST_CASE("a 45 deg roof on the main-axis boundary merges into one father, but for at most a sliver", "[voxel_map][scene]") {
  auto rng = vmpp_test::makeRng(73);
  Scene sc;
  // z = x + 0.1: the normal (−1, 0, 1)/√2 is exactly between the x and z axes, so voxels pick either.
  addSurface(sc, rng, 0, Eigen::Vector3d(0, 0, 0.1), Eigen::Vector3d(8, 0, 8), Eigen::Vector3d(0, 8, 0), 150000);
  VoxelMapd map;
  const auto ins = insertInBatches(map, sc, rng);
  int axis_x = 0, axis_z = 0;
  VoxelMapd nomerge([] {
    vmpp::VoxelMapSettings<double> s;
    s.merging = false;
    return s;
  }());
  insertInBatches(nomerge, sc, rng);
  nomerge.forEachFather([&](std::uint32_t, const vmpp::Planed& p, std::uint32_t) {
    (p.mainAxis() == vmpp::Axis::X ? axis_x : axis_z) += p.mainAxis() != vmpp::Axis::Y;
  });
  const auto st = map.stats();
  const std::uint32_t largest = largestFather(map).second + 1;
  INFO("voxel main axes without merging: x " << axis_x << ", z " << axis_z << "; converged " << st.converged
                                              << ", fathers " << st.fathers << ", largest " << largest << "; "
                                              << rejections(ins));
  CHECK(axis_x > 50);  // the scene really straddles the boundary
  CHECK(axis_z > 50);
  // One father holds every converged voxel but at most one: keyed by projection, a sliver voxel
  // (the roof clipping a voxel edge) whose points do not fit the father's plane stays apart in 7
  // of 8 seeds (1 of 8 keyed by the points; VoxelMapSettings::assign_by_projection).
  CHECK(st.fathers <= 2);
  CHECK(largest + 1 >= st.converged);
}

TEST_CASE("fusion modes on the floor: fathers beat kids by 3x, errors and NEES reported", "[voxel_map][accuracy]") {
  auto rng = vmpp_test::makeRng(74);
  Scene sc;
  const Eigen::Vector3d n_true(0, 0, 1);
  const double d_true = -0.1;
  addSurface(sc, rng, 0, Eigen::Vector3d(0, 0, 0.1), Eigen::Vector3d(10, 0, 0), Eigen::Vector3d(0, 10, 0), 40000);
  const auto errors = [&](const vmpp::Planed& p, double& ang, double& off, double& nees) {
    ang = std::acos(std::min(1.0, std::abs(p.normal().dot(n_true))));
    // Offset error at the plane's own anchor (where it was estimated).
    const auto t = vmpp::Planed::fromHessian(n_true, d_true, p.anchor(), nullptr, p.mainAxis());
    off = std::abs(p.delta() - t->delta()) / p.omega().norm();
    const Eigen::Vector3d e = p.params() - t->params();
    nees = e.dot(p.covariance().ldlt().solve(e));
  };
  // Kids: every voxel's own plane (merging off).
  vmpp::VoxelMapSettings<double> off_settings;
  off_settings.merging = false;
  VoxelMapd kids_map(off_settings);
  auto rng_kids = vmpp_test::makeRng(75);
  insertInBatches(kids_map, sc, rng_kids);
  std::vector<double> kid_ang, kid_off;
  kids_map.forEachFather([&](std::uint32_t, const vmpp::Planed& p, std::uint32_t) {
    double a, o, ne;
    errors(p, a, o, ne);
    kid_ang.push_back(a);
    kid_off.push_back(o);
  });
  REQUIRE(kid_ang.size() > 300);
  std::nth_element(kid_ang.begin(), kid_ang.begin() + long(kid_ang.size() / 2), kid_ang.end());
  std::nth_element(kid_off.begin(), kid_off.begin() + long(kid_off.size() / 2), kid_off.end());
  const double med_ang = kid_ang[kid_ang.size() / 2], med_off = kid_off[kid_off.size() / 2];

  for (const auto mode : {vmpp::FusionMode::kExact, vmpp::FusionMode::kInformation, vmpp::FusionMode::kTrace}) {
    vmpp::VoxelMapSettings<double> s;
    s.fusion = mode;
    VoxelMapd map(s);
    auto rng_mode = vmpp_test::makeRng(75);
    insertInBatches(map, sc, rng_mode);
    const auto [largest, largest_kids] = largestFather(map);
    REQUIRE(largest != nullptr);
    double a, o, ne;
    errors(*largest, a, o, ne);
    const char* name = mode == vmpp::FusionMode::kExact ? "exact" : mode == vmpp::FusionMode::kInformation ? "information" : "trace";
    WARN("fusion " << name << ": father of " << largest_kids + 1 << " voxels, angle error " << a * 1e3
                   << " mrad, offset error " << o * 1e3 << " mm, NEES " << ne << " (median kid: " << med_ang * 1e3
                   << " mrad, " << med_off * 1e3 << " mm)");
    CHECK(largest_kids + 1 > 300);
    if (mode != vmpp::FusionMode::kTrace) {
      CHECK(a * 3.0 <= med_ang);
      CHECK(o * 3.0 <= med_off);
    } else {
      // The paper's trace weighting is far less accurate (see the next test); its offset error
      // lands between 1/3 and 3/4 of the median kid's depending on the compiler's rounding
      // (GCC 12 -O3 vs clang 14 -O1 under ASan: 1.54 mm against 2.06 mm), so only "better than a
      // kid" is a claim that holds.
      CHECK(a * 3.0 <= med_ang);
      CHECK(o < med_off);
    }
  }
}

TEST_CASE("voxel life cycle: collect, fit, converge, freeze, and non-planar voxels hold no plane", "[voxel_map]") {
  VoxelMapd map;
  auto rng = vmpp_test::makeRng(76);
  const Eigen::Matrix3d cov = kSigma * kSigma * Eigen::Matrix3d::Identity();
  // A planar voxel: points on z = 0.25 inside voxel (0, 0, 0).
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 4; ++i) pts.emplace_back(vmpp_test::uniform(rng, 0.05, 0.45), vmpp_test::uniform(rng, 0.05, 0.45), 0.25);
  map.insert(pts, std::vector<Eigen::Matrix3d>(pts.size(), cov));
  CHECK_FALSE(map.lookup(Eigen::Vector3d(0.2, 0.2, 0.25)).has_value());  // 4 < points_to_first_fit
  pts.clear();
  for (int i = 0; i < 20; ++i) pts.emplace_back(vmpp_test::uniform(rng, 0.05, 0.45), vmpp_test::uniform(rng, 0.05, 0.45), 0.25);
  map.insert(pts, std::vector<Eigen::Matrix3d>(pts.size(), cov));
  auto m = map.lookup(Eigen::Vector3d(0.2, 0.2, 0.25));
  REQUIRE(m.has_value());
  CHECK_FALSE(m->converged);
  CHECK(map.stats().points_held == 24);
  pts.clear();
  for (int i = 0; i < 40; ++i) pts.emplace_back(vmpp_test::uniform(rng, 0.05, 0.45), vmpp_test::uniform(rng, 0.05, 0.45), 0.25);
  const auto res = map.insert(pts, std::vector<Eigen::Matrix3d>(pts.size(), cov));
  CHECK(res.newly_converged == 1);
  m = map.lookup(Eigen::Vector3d(0.2, 0.2, 0.25));
  REQUIRE(m.has_value());
  CHECK(m->converged);
  const Eigen::Vector3d frozen = m->plane->params();
  // Further points (even off-plane ones) leave a converged voxel unchanged.
  map.insert({Eigen::Vector3d(0.2, 0.2, 0.4)}, {cov});
  CHECK(map.lookup(Eigen::Vector3d(0.2, 0.2, 0.25))->plane->params() == frozen);

  // A volumetric voxel: uniform in the cube (λ_min ≈ 0.021 m² > 0.0025).
  pts.clear();
  for (int i = 0; i < 60; ++i)
    pts.emplace_back(vmpp_test::uniform(rng, 2.0, 2.5), vmpp_test::uniform(rng, 2.0, 2.5), vmpp_test::uniform(rng, 2.0, 2.5));
  map.insert(pts, std::vector<Eigen::Matrix3d>(pts.size(), cov));
  CHECK_FALSE(map.lookup(Eigen::Vector3d(2.2, 2.2, 2.2)).has_value());
  const auto st = map.stats();
  CHECK(st.voxels == 2);
  CHECK(st.converged == 1);
  CHECK(st.points_held == 50);  // froze at 50 (later points ignored); the non-planar voxel released its own
}

namespace {
/// Voxel planes of a noisy floor lying exactly on the voxel face z = 0, with and without the face
/// margin: the mean signed offset (in σ) of the planes of the voxels above (z key 0) and below
/// (key −1) the face, and the NEES of those offsets against the planes' own variances.
struct FaceFloor {
  double mean_above_sigma = 0, mean_below_sigma = 0, nees = 0, nees_centred = 0;
  int above = 0, below = 0;
};
template <typename Scalar>
FaceFloor floorOnFace(Scalar margin_sigma, std::uint64_t seed) {
  using V3 = Eigen::Matrix<Scalar, 3, 1>;
  using M3 = Eigen::Matrix<Scalar, 3, 3>;
  const double sigma = 0.02;
  auto rng = vmpp_test::makeRng(seed);
  std::uniform_real_distribution<double> u(0.0, 4.0);
  vmpp::VoxelMapSettings<Scalar> s;
  s.merging = false;  // look at each voxel's own plane
  s.face_margin_sigma = margin_sigma;
  vmpp::VoxelMap<Scalar> map(s);
  std::vector<V3> pts;
  std::vector<M3> covs;
  for (int i = 0; i < 40000; ++i) {
    pts.emplace_back(V3(Scalar(u(rng)), Scalar(u(rng)), Scalar(sigma * vmpp_test::gauss(rng))));
    covs.push_back(M3::Identity() * Scalar(sigma * sigma));
    if (pts.size() == 1000) {
      map.insert(pts, covs);
      pts.clear();
      covs.clear();
    }
  }
  FaceFloor out;
  struct Sample {
    bool above;
    double z, var;
  };
  std::vector<Sample> samples;
  map.forEachConvergedVoxel([&](std::uint32_t, const vmpp::VoxelKey& key, std::uint32_t) {
    if (key.z != 0 && key.z != -1) return;
    const auto m = map.lookup(key);
    REQUIRE(m);
    REQUIRE(m->plane);
    const V3 c = key.centre<Scalar>(s.voxel_size_m);
    const V3 q(c.x(), c.y(), Scalar(0));  // on the true floor, below/above the voxel centre
    const double h = double(m->plane->signedDistance(q)) * (m->plane->normal().z() > 0 ? 1.0 : -1.0);
    // h > 0: the plane lies below the true floor at q.
    const double z_plane = -h;
    samples.push_back({key.z == 0, z_plane, double(m->plane->signedDistanceVariance(q))});
    (key.z == 0 ? out.mean_above_sigma : out.mean_below_sigma) += z_plane / sigma;
    ++(key.z == 0 ? out.above : out.below);
  });
  if (out.above) out.mean_above_sigma /= out.above;
  if (out.below) out.mean_below_sigma /= out.below;
  // NEES of the offsets, and of the offsets about their side's mean (the variances' honesty about
  // the noise, apart from the remaining bias, which is checked on its own).
  for (const auto& smp : samples) {
    const double mean = (smp.above ? out.mean_above_sigma : out.mean_below_sigma) * sigma;
    out.nees += smp.z * smp.z / smp.var;
    out.nees_centred += (smp.z - mean) * (smp.z - mean) / smp.var;
  }
  if (!samples.empty()) {
    out.nees /= double(samples.size());
    out.nees_centred /= double(samples.size());
  }
  return out;
}
}  // namespace

TEMPLATE_TEST_CASE("the face margin removes the bias of a surface lying on a voxel face", "[voxel_map][face_margin]",
                   float, double) {
  const FaceFloor off = floorOnFace<TestType>(TestType(0), 81);
  const FaceFloor on = floorOnFace<TestType>(TestType(3), 81);
  INFO("margin 0: " << off.above << " voxels above, mean offset " << off.mean_above_sigma << " σ; " << off.below
                    << " below, " << off.mean_below_sigma << " σ; NEES " << off.nees);
  INFO("margin 3σ: " << on.above << " voxels above, mean offset " << on.mean_above_sigma << " σ; " << on.below
                     << " below, " << on.mean_below_sigma << " σ; NEES " << on.nees << ", about the means "
                     << on.nees_centred);
  REQUIRE(off.above >= 60);  // 64 voxels on each side of the face
  REQUIRE(off.below >= 60);
  REQUIRE(on.above >= 60);
  REQUIRE(on.below >= 60);
  // Without the margin each side sees a half-normal: the mean of |z| is σ·√(2/π) ≈ 0.80σ, and the
  // fit is pulled into its own voxel by about that (a cut that no plane covariance explains).
  CHECK(off.mean_above_sigma > 0.6);
  CHECK(off.mean_below_sigma < -0.6);
  CHECK(off.nees > 20);
  // With it, what is left is the few points each voxel takes before it has a plane to share by:
  // measured 0.055σ (GCC 12, float and double) and 0.043–0.067σ (clang 14 sanitizer build, where
  // rounding changes which early points are shared), against 0.80σ.
  CHECK(std::abs(on.mean_above_sigma) < 0.1);
  CHECK(std::abs(on.mean_below_sigma) < 0.1);
  // That remaining bias is about half a plane σ and differs from voxel to voxel, so the NEES is
  // above 1 and not asserted to lie in the χ² band: measured 1.11 raw / 0.96 about each side's mean
  // (GCC 12) and 1.43 / 1.28 (clang 14 sanitizer build), band 0.76–1.24. What is asserted is the
  // thirtyfold drop; consistency needs the early points shared too (open work).
  CHECK(on.nees < off.nees / 10);
  const auto band = vmpp_test::chi2MeanBand95(1, on.above + on.below);
  WARN("face margin: plane offset NEES " << on.nees << ", about the means " << on.nees_centred << " (95% band "
                                         << band.lo << "–" << band.hi << ")");
}

TEST_CASE("tilted floors: keying by projection and the face margin lower the father's NEES",
          "[voxel_map][face_margin][assign_by_projection][accuracy][heavy]") {
  // 10 m x 10 m floors of 40k points, 2 cm isotropic noise, tilted about y; the NEES (3 dof) of the
  // largest father's (a, b, δ) against the true plane, mean over 10 floors per case (χ²₃ mean 3).
  // Measured (GCC 12), keyed by the points without / with the margin, then by projection without /
  // with it (the defaults): level 3.38 / 3.38 / 3.39 / 3.39, 5° 4.07 / 5.25 / 4.80 / 4.76, 10°
  // 10.1 / 5.42 / 8.50 / 5.88, 17° 13.2 / 6.09 / 7.24 / 6.05, and 17° with face_margin_shares
  // 4.23 (30 floors of another seed, a scratch run: 3.42, against 6.17). A tilted plane crosses voxel faces
  // it is not parallel to; keyed by their noisy coordinates, the points there are split by their
  // noise. The projection halves that excess at 17°, the margin (whose copies reach both sides)
  // repairs about as much, and the two together no more than the margin alone: the fathers stay
  // optimistic where the margin's copies are counted twice (known limit, README), unless
  // face_margin_shares splits them.
  const auto meanNees = [](double tilt_rad, double margin, bool by_projection, bool shares = false) {
    double sum = 0;
    for (int seed = 1; seed <= 10; ++seed) {
      auto rng = vmpp_test::makeRng(900 + std::uint64_t(seed));
      std::uniform_real_distribution<double> u(-5.0, 5.0);
      const Eigen::Vector3d n(std::sin(tilt_rad), 0, std::cos(tilt_rad)), c(5, 5, 0.13);
      const Eigen::Vector3d e1(std::cos(tilt_rad), 0, -std::sin(tilt_rad)), e2(0, 1, 0);
      vmpp::VoxelMapSettings<double> s;
      s.face_margin_sigma = margin;
      s.assign_by_projection = by_projection;
      s.face_margin_shares = shares;
      VoxelMapd map(s);
      std::vector<Eigen::Vector3d> pts;
      std::vector<Eigen::Matrix3d> covs;
      for (int i = 0; i < 40000; ++i) {
        pts.push_back(c + u(rng) * e1 + u(rng) * e2 + 0.02 * vmpp_test::gaussVec(rng));
        covs.push_back(4e-4 * Eigen::Matrix3d::Identity());
        if (pts.size() == 1000) {
          map.insert(pts, covs);
          pts.clear();
          covs.clear();
        }
      }
      const auto [father, kids] = largestFather(map);
      REQUIRE(father != nullptr);
      REQUIRE(kids > 150);  // a father covering a good part of the floor (measured 232 at 17°)
      const auto truth = vmpp::Planed::fromHessian(n, -n.dot(c), father->anchor(), nullptr, father->mainAxis());
      REQUIRE(truth);
      const Eigen::Vector3d e = father->params() - truth->params();
      sum += e.dot(father->covariance().ldlt().solve(e));
    }
    return sum / 10.0;
  };
  for (const double deg : {0.0, 5.0, 10.0}) {
    const double t = deg * 3.14159265358979323846 / 180.0;
    WARN(deg << "° floors: father NEES " << meanNees(t, 0.0, false) << " / " << meanNees(t, 3.0, false)
              << " keyed by the points without / with the face margin, " << meanNees(t, 0.0, true) << " / "
              << meanNees(t, 3.0, true) << " keyed by projection (3 expected)");
  }
  const double t17 = 17.0 * 3.14159265358979323846 / 180.0;
  const double bare = meanNees(t17, 0.0, false), margin = meanNees(t17, 3.0, false);
  const double projected = meanNees(t17, 0.0, true), both = meanNees(t17, 3.0, true);
  WARN("17° floors: father NEES " << bare << " / " << margin << " keyed by the points without / with the face margin, "
                                  << projected << " / " << both << " keyed by projection (3 expected)");
  CHECK(projected < 0.75 * bare);
  CHECK(margin < 0.75 * bare);
  CHECK(both < 0.75 * bare);
  // With face_margin_shares each shared point counts once in the father: within the χ²₃ band of a
  // mean of 10.
  const double shared = meanNees(t17, 3.0, true, true);
  const auto band10 = vmpp_test::chi2MeanBand95(3, 10);
  WARN("17° floors with face_margin_shares: father NEES " << shared << " (band " << band10.lo << "–" << band10.hi << ")");
  CHECK(band10.contains(shared));
}

TEST_CASE("the face margin never creates a voxel and skips faces across the surface", "[voxel_map][face_margin]") {
  VoxelMapd map;
  const Eigen::Matrix3d cov = 4e-4 * Eigen::Matrix3d::Identity();
  // A point 1 cm from the face z = 0 with no voxel below: nothing is created there.
  auto res = map.insert({Eigen::Vector3d(0.25, 0.25, 0.01)}, {cov});
  CHECK(res.margin_shared == 0);
  CHECK(map.stats().voxels == 1);
  // A floor (z = 0.25) in voxel (0, 0, 0) and its neighbour across x = 0.5: points near that face
  // are not shared, since the face is perpendicular to the floor.
  std::vector<Eigen::Vector3d> pts;
  std::vector<Eigen::Matrix3d> covs;
  auto rng = vmpp_test::makeRng(82);
  std::uniform_real_distribution<double> ux(0.0, 1.0), uy(0.0, 0.5);
  for (int i = 0; i < 80; ++i) {
    pts.emplace_back(ux(rng), uy(rng), 0.25 + 0.002 * vmpp_test::gauss(rng));
    covs.push_back(4e-6 * Eigen::Matrix3d::Identity());
  }
  res = map.insert(pts, covs);
  CHECK(res.margin_shared == 0);
  CHECK(map.stats().voxels == 2);
  // The same floor moved onto the face z = 0.5 shares across that face, once both voxels exist.
  pts.clear();
  covs.clear();
  for (int i = 0; i < 40; ++i) {
    pts.emplace_back(0.25 + 0.1 * vmpp_test::gauss(rng), 0.25, 0.5 + 0.02 * vmpp_test::gauss(rng));
    covs.push_back(4e-4 * Eigen::Matrix3d::Identity());
  }
  res = map.insert(pts, covs);
  CHECK(res.margin_shared > 0);
  CHECK(map.checkInvariants().empty());
}

TEMPLATE_TEST_CASE("the face margin's shares and keying by projection keep every invariant", "[voxel_map][face_margin]"
                   "[assign_by_projection]", float, double) {
  // One map of each surface the two Monte Carlo cases above build 300 times ([heavy]): a patch
  // tilted 17° across voxel faces, keyed by projection, and a level patch 1σ above a face, both
  // with face_margin_shares. The points go in in batches, so that later batches meet planes and
  // routes. Each must route or share points, keep the invariants, and end with planes that explain
  // the surface.
  using V3 = Eigen::Matrix<TestType, 3, 1>;
  using M3 = Eigen::Matrix<TestType, 3, 3>;
  auto rng = vmpp_test::makeRng(1777);
  const double tilt = 17.0 * 3.14159265358979 / 180.0;
  const Eigen::Vector3d e1(std::cos(tilt), 0, -std::sin(tilt)), e2(0, 1, 0);
  struct Patch {
    Eigen::Vector3d centre, u, v;
  };
  for (const Patch& patch : {Patch{Eigen::Vector3d(2.0, 0.0, -1.2), e1, e2},
                             Patch{Eigen::Vector3d(2.0, 0.0, 0.02), Eigen::Vector3d::UnitX(), e2}}) {
    vmpp::VoxelMapSettings<TestType> s;
    s.assign_by_projection = true;
    s.face_margin_shares = true;
    vmpp::VoxelMap<TestType> map(s);
    vmpp::InsertResult sum;
    for (int batch = 0; batch < 4; ++batch) {
      std::vector<V3> pts;
      for (int i = 0; i < 1000; ++i)
        pts.push_back((patch.centre + vmpp_test::uniform(rng, -1, 1) * patch.u + vmpp_test::uniform(rng, -1, 1) * patch.v +
                       0.02 * vmpp_test::gaussVec(rng))
                          .template cast<TestType>());
      const auto res = map.insert(pts, std::vector<M3>(pts.size(), M3::Identity() * TestType(4e-4)));
      sum.routed += res.routed;
      sum.margin_shared += res.margin_shared;
      REQUIRE(map.checkInvariants().empty());
    }
    CHECK(sum.routed + sum.margin_shared > 0);
    const Eigen::Vector3d n = patch.u.cross(patch.v).normalized();
    int matched = 0;
    for (int q = 0; q < 50; ++q) {
      const Eigen::Vector3d p = patch.centre + vmpp_test::uniform(rng, -0.9, 0.9) * patch.u + vmpp_test::uniform(rng, -0.9, 0.9) * patch.v;
      const auto m = map.lookup(V3(p.cast<TestType>()));
      if (!m || !m->plane) continue;
      ++matched;
      // The plane through the true surface: within 1 cm of it and 5° of its normal.
      CHECK(std::abs(double(m->plane->signedDistance(p.cast<TestType>()))) < 0.01);
      CHECK(std::abs(m->plane->normal().template cast<double>().dot(n)) > std::cos(5.0 * 3.14159265358979 / 180.0));
    }
    CHECK(matched >= 45);
  }
}

TEST_CASE("voxel map settings are validated and bad points are counted, not stored", "[voxel_map][bad_input]") {
  vmpp::VoxelMapSettings<double> s;
  s.voxel_size_m = 0;
  CHECK_THROWS_WITH(VoxelMapd(s), Catch::Contains("voxel_size_m"));
  s = {};
  s.points_to_converge = 2;
  CHECK_THROWS_WITH(VoxelMapd(s), Catch::Contains("points_to_converge"));
  s = {};
  s.merge_neighbourhood = 7;
  CHECK_THROWS_WITH(VoxelMapd(s), Catch::Contains("merge_neighbourhood"));
  s = {};
  s.coplanarity_confidence = 1.0;
  CHECK_THROWS_WITH(VoxelMapd(s), Catch::Contains("coplanarity_confidence"));
  s.coplanarity_confidence = std::nan("");
  CHECK_THROWS_WITH(VoxelMapd(s), Catch::Contains("coplanarity_confidence"));
  s = {};
  s.fit.min_points = 1;
  CHECK_THROWS_WITH(VoxelMapd(s), Catch::Contains("min_points"));
  s = {};
  s.face_margin_sigma = -1;
  CHECK_THROWS_WITH(VoxelMapd(s), Catch::Contains("face_margin_sigma"));
  s.face_margin_sigma = std::nan("");
  CHECK_THROWS_WITH(VoxelMapd(s), Catch::Contains("face_margin_sigma"));

  VoxelMapd map;
  const Eigen::Matrix3d cov = 1e-4 * Eigen::Matrix3d::Identity();
  Eigen::Matrix3d neg = cov;
  neg(2, 2) = -1;
  const auto res = map.insert({Eigen::Vector3d(std::nan(""), 0, 0), Eigen::Vector3d(1e12, 0, 0), Eigen::Vector3d(1, 1, 1),
                               Eigen::Vector3d(2, 2, 2)},
                              {cov, cov, cov, neg});
  CHECK(res.accepted == 1);
  CHECK(res.rejected_invalid == 2);
  CHECK(res.rejected_range == 1);
  CHECK(map.stats().voxels == 1);  // the rejected points created no voxel
  CHECK_THROWS_WITH(map.insert({Eigen::Vector3d(1, 1, 1)}, {}), Catch::Contains("covariances"));
}

namespace {
/// A PCL-like point type (no PCL involved).
struct PointXYZI {
  float x, y, z, intensity;
};
/// A user's own cloud container, reached through a PointCloudTraits specialisation.
struct MyCloud {
  std::vector<double> xyz;  // packed x y z x y z …
};
}  // namespace

template <>
struct vmpp::PointCloudTraits<MyCloud> {
  static std::size_t size(const MyCloud& c) { return c.xyz.size() / 3; }
  template <typename Scalar>
  static vmpp::Vec3<Scalar> point(const MyCloud& c, std::size_t i) {
    return vmpp::Vec3<Scalar>(Scalar(c.xyz[3 * i]), Scalar(c.xyz[3 * i + 1]), Scalar(c.xyz[3 * i + 2]));
  }
};

namespace {
/// A planar voxel's worth of points on z = 0.25, as the reference every container must reproduce.
std::vector<Eigen::Vector3d> floorPoints(int n, std::uint64_t seed) {
  auto rng = vmpp_test::makeRng(seed);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < n; ++i)
    pts.emplace_back(vmpp_test::uniform(rng, 0, 2), vmpp_test::uniform(rng, 0, 2), 0.25 + 0.01 * vmpp_test::gauss(rng));
  return pts;
}

template <typename Map>
std::vector<Eigen::Vector3d> planeParams(const Map& map) {
  std::vector<Eigen::Vector3d> out;
  map.forEachFather([&](std::uint32_t, const auto& p, std::uint32_t) { out.push_back(p.params().template cast<double>()); });
  return out;
}
}  // namespace

TEMPLATE_TEST_CASE("every point container gives the same map", "[voxel_map][traits]", float, double) {
  using S = TestType;
  const auto ref = floorPoints(2000, 81);
  const std::vector<Eigen::Matrix<S, 3, 3>> cov(ref.size(), S(1e-4) * Eigen::Matrix<S, 3, 3>::Identity());
  vmpp::VoxelMap<S> a, b, c, d, e;
  std::vector<vmpp::Vec3<S>> as_vec;
  Eigen::Matrix<S, 3, Eigen::Dynamic> as_mat(3, static_cast<Eigen::Index>(ref.size()));
  std::vector<PointXYZI> as_pcl;
  MyCloud mine;
  std::vector<Eigen::Vector3f> as_float_vec;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    as_vec.push_back(ref[i].cast<S>());
    as_mat.col(static_cast<Eigen::Index>(i)) = ref[i].cast<S>();
    as_pcl.push_back({float(ref[i].x()), float(ref[i].y()), float(ref[i].z()), 1.0f});
    mine.xyz.insert(mine.xyz.end(), {ref[i].x(), ref[i].y(), ref[i].z()});
    as_float_vec.push_back(ref[i].cast<float>());
  }
  const auto ra = a.insert(as_vec, cov);
  b.insert(as_mat, cov);
  c.insert(mine, cov);
  const std::vector<Eigen::Matrix3d> cov_d(ref.size(), 1e-4 * Eigen::Matrix3d::Identity());
  d.insert(as_pcl, cov_d);  // float points, double covariances
  e.insert(as_float_vec, cov_d);
  CHECK(ra.accepted == ref.size());
  REQUIRE(a.stats().converged > 0);
  const auto pa = planeParams(a);
  CHECK(planeParams(b) == pa);
  CHECK(planeParams(c) == pa);
  // Through float points the maps agree to float precision.
  const auto pd = planeParams(d), pe = planeParams(e);
  REQUIRE(pd.size() == pa.size());
  REQUIRE(pe.size() == pa.size());
  for (std::size_t i = 0; i < pa.size(); ++i) {
    CHECK((pd[i] - pa[i]).norm() < 1e-3);
    CHECK((pe[i] - pa[i]).norm() < 1e-3);
  }
}

TEST_CASE("inserting body points with a pose equals inserting the transformed world points", "[voxel_map]") {
  auto rng = vmpp_test::makeRng(82);
  Eigen::Isometry3d T_world_body = Eigen::Isometry3d::Identity();
  T_world_body.linear() = vmpp_test::randomRotation(rng);
  T_world_body.translation() = Eigen::Vector3d(3, -4, 1);
  const vmpp::PointNoiseModeld noise;
  const Eigen::Matrix<double, 6, 6> cov_pose = vmpp_test::randomSpd<6>(rng, 1e-8, 1e-6);
  std::vector<Eigen::Vector3d> body, world;
  std::vector<Eigen::Matrix3d> cov_world;
  for (const auto& p : floorPoints(3000, 83)) {
    const Eigen::Vector3d pb = T_world_body.inverse() * p;
    body.push_back(pb);
    world.push_back(T_world_body * pb);
    cov_world.push_back(noise.worldCovariance(T_world_body.linear(), pb, cov_pose));
  }
  VoxelMapd via_body, via_world;
  const auto rb = via_body.insert(body, T_world_body, noise, cov_pose);
  via_world.insert(world, cov_world);
  CHECK(rb.accepted == body.size());
  // T·(T⁻¹p) and the map's R·p + t round differently: equal to 1e-9.
  const auto pb = planeParams(via_body), pw = planeParams(via_world);
  REQUIRE(pb.size() == pw.size());
  REQUIRE_FALSE(pb.empty());
  for (std::size_t i = 0; i < pb.size(); ++i) CHECK((pb[i] - pw[i]).norm() < 1e-9);
  CHECK(via_body.stats().converged == via_world.stats().converged);
}

TEST_CASE("memory: kids hold no plane record, merging holds fewer bytes per converged voxel", "[voxel_map][memory]") {
  auto rng = vmpp_test::makeRng(84);
  Scene sc;
  addSurface(sc, rng, 0, Eigen::Vector3d(0, 0, 0.1), Eigen::Vector3d(10, 0, 0), Eigen::Vector3d(0, 10, 0), 40000);
  vmpp::VoxelMapSettings<double> off;
  off.merging = false;
  VoxelMapd merged, unmerged(off);
  auto r1 = vmpp_test::makeRng(85), r2 = vmpp_test::makeRng(85);
  insertInBatches(merged, sc, r1);
  insertInBatches(unmerged, sc, r2);
  const auto sm = merged.stats(), su = unmerged.stats();
  const double per_m = double(sm.bytes_held) / double(sm.converged), per_u = double(su.bytes_held) / double(su.converged);
  WARN("floor 10 m x 10 m, 40k points: merging on " << sm.bytes_held << " B (" << per_m << " B per converged voxel, "
                                                    << sm.plane_records << " plane records), off " << su.bytes_held
                                                    << " B (" << per_u << " B per converged voxel, " << su.plane_records
                                                    << " plane records)");
  // Only fathers and still-collecting voxels hold a record; every kid released its own.
  CHECK(sm.plane_records == sm.fathers + sm.collecting);
  CHECK(sm.plane_records < su.plane_records);
  CHECK(su.plane_records >= su.converged);
  CHECK(sm.kids > 0);
  CHECK(per_m < 0.5 * per_u);

  // Moving a map keeps its contents and its byte count.
  const auto params = planeParams(merged);
  VoxelMapd moved(std::move(merged));
  CHECK(planeParams(moved) == params);
  CHECK(moved.stats().bytes_held == sm.bytes_held);
  VoxelMapd assigned;
  assigned = std::move(moved);
  CHECK(planeParams(assigned) == params);
  CHECK(assigned.stats().bytes_held == sm.bytes_held);
}

TEST_CASE("const queries from several threads equal serial queries", "[voxel_map][threads]") {
  auto rng = vmpp_test::makeRng(86);
  Scene sc;
  addSurface(sc, rng, 0, Eigen::Vector3d(0, 0, 0.1), Eigen::Vector3d(6, 0, 0), Eigen::Vector3d(0, 6, 0), 20000);
  VoxelMapd map;
  insertInBatches(map, sc, rng);
  std::vector<Eigen::Vector3d> queries;
  for (int i = 0; i < 20000; ++i) queries.emplace_back(vmpp_test::uniform(rng, -1, 7), vmpp_test::uniform(rng, -1, 7), 0.1);
  std::vector<std::int64_t> serial(queries.size()), parallel(queries.size());
  for (std::size_t i = 0; i < queries.size(); ++i) {
    const auto f = map.fatherOf(queries[i]);
    serial[i] = f ? std::int64_t(*f) : -1;
  }
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      for (std::size_t i = std::size_t(t); i < queries.size(); i += 4) {
        const auto f = map.fatherOf(queries[i]);
        parallel[i] = f ? std::int64_t(*f) : -1;
      }
    });
  for (auto& th : threads) th.join();
  CHECK(parallel == serial);
  CHECK(std::count(serial.begin(), serial.end(), -1) < std::int64_t(queries.size() / 2));
}

TEST_CASE("the default fusion mode is the most accurate over several floors", "[voxel_map][accuracy][heavy]") {
  // RMS over 5 floors (10 m x 10 m, 40k points, level and 5° tilted) of the largest father's normal
  // angle and offset errors. The default (exact) must be at least as good as information form within
  // 5%, and far better than the paper's trace weighting.
  const vmpp::FusionMode modes[3] = {vmpp::FusionMode::kExact, vmpp::FusionMode::kInformation, vmpp::FusionMode::kTrace};
  REQUIRE(vmpp::VoxelMapSettings<double>().fusion == vmpp::FusionMode::kExact);
  double sq_ang[3] = {0, 0, 0}, sq_off[3] = {0, 0, 0};
  for (int seed = 0; seed < 5; ++seed) {
    for (const double tilt : {0.0, 0.087}) {
      auto rng = vmpp_test::makeRng(200 + std::uint64_t(seed));
      const Eigen::Vector3d n(std::sin(tilt), 0, std::cos(tilt)), c(5, 5, 0.1);
      const Eigen::Vector3d t1 = n.unitOrthogonal(), t2 = n.cross(t1);
      Scene sc;
      addSurface(sc, rng, 0, c - 5 * t1 - 5 * t2, 10 * t1, 10 * t2, 40000);
      for (int m = 0; m < 3; ++m) {
        vmpp::VoxelMapSettings<double> s;
        s.fusion = modes[m];
        VoxelMapd map(s);
        auto r = vmpp_test::makeRng(300 + std::uint64_t(seed));
        insertInBatches(map, sc, r);
        const vmpp::Planed* best = largestFather(map).first;
        REQUIRE(best != nullptr);
        const auto truth = vmpp::Planed::fromHessian(n, -n.dot(c), best->anchor(), nullptr, best->mainAxis());
        const double ang = std::acos(std::min(1.0, std::abs(best->normal().dot(n))));
        const double off = std::abs(best->delta() - truth->delta()) / best->omega().norm();
        sq_ang[m] += ang * ang;
        sq_off[m] += off * off;
      }
    }
  }
  const char* names[3] = {"exact", "information", "trace"};
  for (int m = 0; m < 3; ++m)
    WARN(names[m] << ": rms angle " << std::sqrt(sq_ang[m] / 10) * 1e3 << " mrad, rms offset "
                  << std::sqrt(sq_off[m] / 10) * 1e3 << " mm");
  CHECK(sq_ang[0] <= 1.05 * 1.05 * sq_ang[1]);
  CHECK(sq_off[0] <= 1.05 * 1.05 * sq_off[1]);
  CHECK(sq_ang[0] * 25 < sq_ang[2]);  // trace weighting: > 5x the angle error
  CHECK(sq_off[0] * 25 < sq_off[2]);
}

namespace {
/// Mean NEES (1 dof) of the signed distance, at one random point of the patch per trial, of the
/// plane the map matches there: a 2 m x 2 m patch centred at (2, 0, −1.2) and tilted about y by
/// tilt_rad (it crosses the faces x = 1.5, 2, 2.5 and, from 12°, z = −1), 4000 points with 2 cm
/// isotropic noise in one insert, merging on (the voxels converge at 50 points and merge into
/// fathers of up to ~20 kids).
template <typename Scalar>
double tiltedPatchNees(double tilt_rad, bool by_projection, Scalar margin_sigma, int trials, std::uint64_t seed,
                       std::size_t* routed = nullptr, bool shares = false) {
  using V3 = Eigen::Matrix<Scalar, 3, 1>;
  using M3 = Eigen::Matrix<Scalar, 3, 3>;
  auto rng = vmpp_test::makeRng(seed);
  const Eigen::Vector3d e1(std::cos(tilt_rad), 0, -std::sin(tilt_rad)), e2(0, 1, 0), c(2.0, 0.0, -1.2);
  double sum = 0;
  int used = 0;
  for (int t = 0; t < trials; ++t) {
    vmpp::VoxelMapSettings<Scalar> s;
    s.assign_by_projection = by_projection;
    s.face_margin_sigma = margin_sigma;
    s.face_margin_shares = shares;
    vmpp::VoxelMap<Scalar> map(s);
    std::vector<V3> pts;
    for (int i = 0; i < 4000; ++i)
      pts.push_back((c + vmpp_test::uniform(rng, -1, 1) * e1 + vmpp_test::uniform(rng, -1, 1) * e2 +
                     0.02 * vmpp_test::gaussVec(rng))
                        .template cast<Scalar>());
    const auto res = map.insert(pts, std::vector<M3>(pts.size(), M3::Identity() * Scalar(4e-4)));
    if (routed) *routed += res.routed;
    const Eigen::Vector3d q = c + vmpp_test::uniform(rng, -0.95, 0.95) * e1 + vmpp_test::uniform(rng, -0.95, 0.95) * e2;
    const auto m = map.lookup(V3(q.cast<Scalar>()));
    if (!m || !m->plane) continue;
    const double h = double(m->plane->signedDistance(q.cast<Scalar>()));
    sum += h * h / double(m->plane->signedDistanceVariance(q.cast<Scalar>()));
    ++used;
  }
  REQUIRE(used >= trials * 9 / 10);
  return sum / used;
}
}  // namespace

// [heavy]: 300 maps per row; under the sanitizers (which leave [heavy] to the normal build) the two
// Monte Carlo cases below took 181 of the unit tests' 220 s. "the face margin's shares and keying by
// projection keep every invariant" runs the same code paths there.
TEMPLATE_TEST_CASE("assign_by_projection: fathers of surfaces that cross voxel faces keep their variances",
                   "[voxel_map][assign_by_projection][montecarlo][heavy]", float, double) {
  // Keyed by their noisy coordinates, the points near a face that a surface crosses at an angle are
  // split by their noise along the face normal, which is mostly noise along the surface normal:
  // each kid is biased, and the father fused from them keeps the bias at a fraction of the
  // variance. Keyed by their most likely point on the local plane, they are not.
  // Measured (GCC 12, float and double), keyed by the points / by projection: 45° 1.48 / 1.07;
  // 17° without the face margin 3.72 / 1.85, with it (3σ, the default) 3.62 / 3.70: its whole
  // copies, counted by both kids of a father and chosen by the points' noise, dominate there; with
  // face_margin_shares (each shared point split between the voxels, its distance to a face that
  // of its projection) 0.99 / 0.91.
  const int trials = 300;
  const auto band = vmpp_test::chi2MeanBand95(1, trials);
  const double deg = 3.14159265358979323846 / 180.0;
  std::size_t routed = 0;
  // 45°: the face margin copies nothing (the surface is not within 30° of any face).
  const double on45 = tiltedPatchNees<TestType>(45 * deg, true, TestType(3), trials, 1401, &routed);
  const double off45 = tiltedPatchNees<TestType>(45 * deg, false, TestType(3), trials, 1401);
  const double on17 = tiltedPatchNees<TestType>(17 * deg, true, TestType(0), trials, 1402);
  const double off17 = tiltedPatchNees<TestType>(17 * deg, false, TestType(0), trials, 1402);
  const double on17m = tiltedPatchNees<TestType>(17 * deg, true, TestType(3), trials, 1403);
  const double off17m = tiltedPatchNees<TestType>(17 * deg, false, TestType(3), trials, 1403);
  const double on17s = tiltedPatchNees<TestType>(17 * deg, true, TestType(3), trials, 1403, nullptr, true);
  const double off17s = tiltedPatchNees<TestType>(17 * deg, false, TestType(3), trials, 1403, nullptr, true);
  WARN("tilted patch, mean NEES of the matched plane's distance (1 expected, band "
       << band.lo << "–" << band.hi << "), keyed by the points / by projection: 45° " << off45 << " / " << on45
       << ", 17° without the face margin " << off17 << " / " << on17 << ", 17° with it " << off17m << " / " << on17m
       << ", with its shares " << off17s << " / " << on17s << "; " << routed << " points routed at 45°");
  CHECK(routed > 0);
  CHECK(off45 > band.hi);
  CHECK(band.contains(on45));
  CHECK(off17 > 2.0);
  CHECK(on17 < 0.6 * off17);
  CHECK(band.contains(off17s));
  CHECK(band.contains(on17s));
}

namespace {
/// Mean NEES (1 dof) of the signed distance, at one random point of the patch per trial, of the
/// plane the map matches there: a level 2 m x 2 m patch at height z0 over the voxel face z = 0,
/// 4000 points with 2 cm isotropic noise in one insert, the default settings (merging, face margin,
/// keying by projection). Also the mean signed distance of the true surface from the matched plane.
template <typename Scalar>
std::pair<double, double> levelPatchNees(double z0, bool shares, int trials, std::uint64_t seed) {
  using V3 = Eigen::Matrix<Scalar, 3, 1>;
  using M3 = Eigen::Matrix<Scalar, 3, 3>;
  auto rng = vmpp_test::makeRng(seed);
  double sum = 0, bias = 0;
  int used = 0;
  for (int t = 0; t < trials; ++t) {
    vmpp::VoxelMapSettings<Scalar> s;
    s.face_margin_shares = shares;
    vmpp::VoxelMap<Scalar> map(s);
    std::vector<V3> pts;
    for (int i = 0; i < 4000; ++i)
      pts.push_back((Eigen::Vector3d(vmpp_test::uniform(rng, 1, 3), vmpp_test::uniform(rng, -1, 1), z0) +
                     0.02 * vmpp_test::gaussVec(rng))
                        .template cast<Scalar>());
    map.insert(pts, std::vector<M3>(pts.size(), M3::Identity() * Scalar(4e-4)));
    const Eigen::Vector3d q(vmpp_test::uniform(rng, 1.05, 2.95), vmpp_test::uniform(rng, -0.95, 0.95), z0);
    const auto m = map.lookup(V3(q.cast<Scalar>()));
    if (!m || !m->plane) continue;
    const double h = double(m->plane->signedDistance(q.cast<Scalar>()));
    sum += h * h / double(m->plane->signedDistanceVariance(q.cast<Scalar>()));
    bias += m->plane->normal().z() > 0 ? h : -h;
    ++used;
  }
  REQUIRE(used >= trials * 9 / 10);
  return {sum / used, bias / used};
}
}  // namespace

TEMPLATE_TEST_CASE("face margin: a merged surface near a voxel face keeps its variance",
                   "[voxel_map][face_margin][montecarlo][heavy]", float, double) {
  // A level surface 0–3σ above a face. The default's whole copies are counted by both kids of a
  // father, and which points are copied depends on their noise: measured (GCC 12, float and
  // double) NEES 2.05 / 2.14 / 18.2 / 4.19, mean offset −0.10 / 0.58 / 3.19 / 0.88 mm, not
  // asserted (README, "Face margin"). With face_margin_shares each shared point is split between
  // the voxels with weights summing to 1, and its distance to a face is that of its projection
  // onto its voxel's plane, so that every point of a surface near a face is shared: 1.07 / 0.93 /
  // 0.97 / 1.12, within 0.3 mm.
  const int trials = 300;
  const auto band = vmpp_test::chi2MeanBand95(1, trials);
  for (const bool shares : {false, true}) {
    std::uint64_t seed = 1501;
    for (const double k : {0.0, 1.0, 2.0, 3.0}) {
      const auto [nees, bias] = levelPatchNees<TestType>(0.02 * k, shares, trials, seed++);
      WARN("level patch " << k << "σ above a face, " << (shares ? "shares" : "whole copies") << ": NEES " << nees
                          << " (band " << band.lo << "–" << band.hi << "), mean offset " << bias * 1e3 << " mm");
      if (shares) {
        CHECK(std::abs(bias) < 0.001);  // 0.05σ
        CHECK(band.contains(nees));
      }
    }
  }
}
