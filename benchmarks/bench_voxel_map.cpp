// VoxelMap: insert per point in steady state, lookup-to-root per query, and merge cost per newly
// converged voxel, at maps of 10^4 … 10^7 points (the cost must stay flat with map size); the
// cost of the face margin and of change detection on a map built from scratch.
//
// Scene: a square floor with a grid of 3 m walls every 5 m (many planes, many merges), 2 cm noise,
// ~400 points per m². The map side grows with the number of points.
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include <vmpp/map/voxel_map.hpp>

namespace {

struct Cloud {
  std::vector<Eigen::Vector3d> p;
  std::vector<Eigen::Matrix3d> cov;
};

/// `n` points of the floor-and-walls scene whose floor has side `side_m` (covariances only when
/// with_cov: 72 bytes a point).
Cloud makeScene(std::size_t n, double side_m, std::uint64_t seed, bool with_cov = true) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> g(0.0, 0.02);
  const int walls = std::max(1, int(side_m / 5.0));
  const double floor_area = side_m * side_m, wall_area = 2.0 * walls * side_m * 3.0;
  const double p_floor = floor_area / (floor_area + wall_area);
  Cloud c;
  c.p.reserve(n);
  if (with_cov) c.cov.assign(n, 4e-4 * Eigen::Matrix3d::Identity());
  for (std::size_t i = 0; i < n; ++i) {
    Eigen::Vector3d p;
    if (u(rng) < p_floor) {
      p = Eigen::Vector3d(side_m * u(rng), side_m * u(rng), 0.1);
    } else {
      const double along = side_m * u(rng), z = 0.3 + 3.0 * u(rng);
      const double at = 5.0 * std::floor(u(rng) * walls) + 2.6;
      p = u(rng) < 0.5 ? Eigen::Vector3d(at, along, z) : Eigen::Vector3d(along, at, z);
    }
    c.p.push_back(p + Eigen::Vector3d(g(rng), g(rng), g(rng)));
  }
  return c;
}

double sideFor(std::size_t n) { return std::sqrt(double(n) / 400.0) * 0.85; }

/// A scan of the known scene: `n` fresh points within `radius_m` of the map centre, as a LiDAR at
/// the centre would see them (the working set of an odometry), or anywhere (radius 0: scattered,
/// the cache-hostile worst case).
Cloud makeScan(std::size_t n, double side, double radius_m, std::uint64_t seed) {
  Cloud all = makeScene(radius_m > 0 ? 40 * n : n, side, seed);
  if (radius_m <= 0) return all;
  Cloud c;
  const Eigen::Vector3d centre(side / 2, side / 2, 0);
  for (std::size_t i = 0; i < all.p.size() && c.p.size() < n; ++i)
    if ((all.p[i] - centre).head<2>().norm() < radius_m) c.p.push_back(all.p[i]);
  c.cov.assign(c.p.size(), 4e-4 * Eigen::Matrix3d::Identity());
  return c;
}

/// Reorders the points as a robot driving the map in a serpentine over 10 m tiles would see them,
/// so that a region's voxel records are allocated together, as in an odometry run.
Cloud trajectoryOrder(Cloud c, double side) {
  const int tiles = std::max(1, int(std::ceil(side / 10.0)));
  auto tile = [&](const Eigen::Vector3d& p) {
    const int tx = std::clamp(int(p.x() / 10.0), 0, tiles - 1), ty = std::clamp(int(p.y() / 10.0), 0, tiles - 1);
    return ty * tiles + (ty % 2 ? tiles - 1 - tx : tx);
  };
  std::stable_sort(c.p.begin(), c.p.end(), [&](const auto& a, const auto& b) { return tile(a) < tile(b); });
  return c;
}

void insertAll(vmpp::VoxelMapd& map, const Cloud& c) {
  for (std::size_t s = 0; s < c.p.size(); s += 50000) {
    const std::size_t e = std::min(c.p.size(), s + 50000);
    map.insert(std::vector<Eigen::Vector3d>(c.p.begin() + long(s), c.p.begin() + long(e)),
               std::vector<Eigen::Matrix3d>(c.cov.begin() + long(s), c.cov.begin() + long(e)));
  }
}

/// Insert a fresh 10k-point scan of the known scene into a map already built from n points.
/// arg 1: scan radius in metres (0 = scattered over the whole map); arg 2: map built along a
/// trajectory (1) or in random order (0, the cache-hostile worst case).
void BM_InsertSteadyState(benchmark::State& state) {
  const auto n = std::size_t(state.range(0));
  const double side = sideFor(n);
  vmpp::VoxelMapd map;
  insertAll(map, state.range(2) ? trajectoryOrder(makeScene(n, side, 1), side) : makeScene(n, side, 1));
  const Cloud scan = makeScan(10000, side, double(state.range(1)), 2);
  for (auto _ : state) {
    auto res = map.insert(scan.p, scan.cov);
    benchmark::DoNotOptimize(res);
  }
  state.SetItemsProcessed(state.iterations() * std::int64_t(scan.p.size()));
  const auto st = map.stats();
  state.counters["voxels"] = double(st.voxels);
  state.counters["fathers"] = double(st.fathers);
  state.counters["bytes_per_converged_voxel"] = double(st.bytes_held) / double(st.converged);
  state.counters["ns_per_point"] = benchmark::Counter(double(state.iterations()) * double(scan.p.size()),
                                                      benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

/// Point → voxel → father plane for points of the scene.
void BM_LookupToRoot(benchmark::State& state) {
  const auto n = std::size_t(state.range(0));
  const double side = sideFor(n);
  vmpp::VoxelMapd map;
  insertAll(map, state.range(2) ? trajectoryOrder(makeScene(n, side, 1), side) : makeScene(n, side, 1));
  const Cloud q = makeScan(1 << 16, side, double(state.range(1)), 3);
  std::size_t i = 0, hits = 0;
  for (auto _ : state) {
    const auto m = map.lookup(q.p[i]);
    hits += m.has_value();
    benchmark::DoNotOptimize(m);
    if (++i == q.p.size()) i = 0;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["hit_rate"] = double(hits) / double(state.iterations());
  state.counters["voxels"] = double(map.stats().voxels);
}

/// Every voxel of a map of n points holds 49 points; one more point each makes them all converge
/// in a single insert, which then runs Algorithm 1. Time per newly converged voxel, merging on
/// (arg 1 = 1) or off (= 0): the difference is the merge cost.
void BM_ConvergeAndMerge(benchmark::State& state) {
  const auto n = std::size_t(state.range(0));
  const bool merging = state.range(1) != 0;
  const double side = sideFor(n);
  const Cloud scene = trajectoryOrder(makeScene(4 * n, side, 4, false), side);
  std::size_t converged = 0;
  for (auto _ : state) {
    state.PauseTiming();
    vmpp::VoxelMapSettings<double> s;
    s.merging = merging;
    vmpp::VoxelMapd map(s);
    // Fill voxels to 49 points, keeping one extra point per voxel for the timed insert.
    std::unordered_map<vmpp::VoxelKey, int, vmpp::VoxelKeyHash> count;
    std::vector<Eigen::Vector3d> fill, last;
    for (const auto& p : scene.p) {
      const auto k = *vmpp::voxelKeyOf<double>(p, 0.5);
      int& c = count[k];
      if (c < 49) fill.push_back(p);
      else if (c == 49) last.push_back(p);
      ++c;
    }
    for (std::size_t b = 0; b < fill.size(); b += 1000000) {
      const std::vector<Eigen::Vector3d> part(fill.begin() + long(b), fill.begin() + long(std::min(fill.size(), b + 1000000)));
      map.insert(part, std::vector<Eigen::Matrix3d>(part.size(), 4e-4 * Eigen::Matrix3d::Identity()));
    }
    const std::vector<Eigen::Matrix3d> last_cov(last.size(), 4e-4 * Eigen::Matrix3d::Identity());
    state.ResumeTiming();
    const auto res = map.insert(last, last_cov);
    converged += res.newly_converged;
    benchmark::DoNotOptimize(res);
  }
  state.counters["per_converged_voxel"] =
      benchmark::Counter(double(converged), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

/// Build a map from scratch out of n scene points (every voxel collects, fits and converges), with
/// the face margin off (arg 1 = 0) or at its default 3σ (= 3): the ratio is the margin's cost.
void BM_BuildFaceMargin(benchmark::State& state) {
  const auto n = std::size_t(state.range(0));
  const double side = sideFor(n);
  const Cloud scene = trajectoryOrder(makeScene(n, side, 1), side);
  std::size_t shared = 0;
  for (auto _ : state) {
    vmpp::VoxelMapSettings<double> s;
    s.face_margin_sigma = double(state.range(1));
    vmpp::VoxelMapd map(s);
    const auto res = map.insert(scene.p, scene.cov);
    shared = res.margin_shared;
    benchmark::DoNotOptimize(res);
  }
  state.SetItemsProcessed(state.iterations() * std::int64_t(n));
  state.counters["shared_per_point"] = double(shared) / double(n);
}

/// Build a map from scratch out of n scene points with the points keyed by their own coordinates
/// (arg 1 = 0) or by their projection onto the local plane (= 1, the default): the ratio is what
/// VoxelMapSettings::assign_by_projection costs (a projection per point that lands in a voxel with
/// a plane, a refit at 10, 20 and 40 points, the plane records of the routing fits).
void BM_BuildAssignByProjection(benchmark::State& state) {
  const auto n = std::size_t(state.range(0));
  const double side = sideFor(n);
  const Cloud scene = trajectoryOrder(makeScene(n, side, 1), side);
  std::size_t routed = 0, bytes = 0;
  for (auto _ : state) {
    vmpp::VoxelMapSettings<double> s;
    s.assign_by_projection = state.range(1) != 0;
    vmpp::VoxelMapd map(s);
    const auto res = map.insert(scene.p, scene.cov);
    routed = res.routed;
    bytes = map.stats().bytes_held;
    benchmark::DoNotOptimize(res);
  }
  state.SetItemsProcessed(state.iterations() * std::int64_t(n));
  state.counters["routed_per_point"] = double(routed) / double(n);
  state.counters["bytes_held"] = double(bytes);
}

/// Build a map from scratch out of n scene points with change detection off (arg 1 = 0) or on
/// (change_hits = 5): the ratio is what change detection costs where nothing changes — the score
/// of every point that lands in a converged voxel, and the voxels that fail the planarity test
/// (where floor and walls meet) collecting again instead of freezing.
void BM_BuildChangeDetection(benchmark::State& state) {
  const auto n = std::size_t(state.range(0));
  const double side = sideFor(n);
  const Cloud scene = trajectoryOrder(makeScene(n, side, 1), side);
  std::size_t restarted = 0, collecting = 0, voxels = 0, bytes = 0;
  for (auto _ : state) {
    vmpp::VoxelMapSettings<double> s;
    s.change_hits = std::uint32_t(state.range(1));
    vmpp::VoxelMapd map(s);
    const auto res = map.insert(scene.p, scene.cov);
    restarted = res.restarted_nonplanar;
    const auto st = map.stats();
    collecting = st.collecting;
    voxels = st.voxels;
    bytes = st.bytes_held;
    benchmark::DoNotOptimize(res);
  }
  state.SetItemsProcessed(state.iterations() * std::int64_t(n));
  state.counters["restarts_per_point"] = double(restarted) / double(n);
  state.counters["collecting_share"] = double(collecting) / double(voxels);
  state.counters["bytes_held"] = double(bytes);
}

}  // namespace

BENCHMARK(BM_InsertSteadyState)
    ->ArgsProduct({{10000, 100000, 1000000, 10000000}, {20}, {1}})
    ->ArgsProduct({{10000, 10000000}, {0}, {0}})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_LookupToRoot)->ArgsProduct({{10000, 100000, 1000000, 10000000}, {20}, {1}})->ArgsProduct({{10000, 10000000}, {0}, {0}});
BENCHMARK(BM_ConvergeAndMerge)
    ->ArgsProduct({{10000, 100000, 1000000, 10000000}, {0, 1}})
    ->Iterations(2)
    ->Unit(benchmark::kMillisecond);

BENCHMARK(BM_BuildFaceMargin)->ArgsProduct({{100000, 1000000}, {0, 3}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BuildChangeDetection)->ArgsProduct({{100000, 1000000}, {0, 5}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BuildAssignByProjection)->ArgsProduct({{100000, 1000000}, {0, 1}})->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
