// Matching cost per point: vmpp's voxel lookup + residual with Jacobians against the FAST-LIO way —
// a nanoflann k-d tree over the same map points, k-NN(5), least-squares plane through the five
// neighbours (A·n = −1 by QR, as FAST-LIO's esti_plane), planarity check, residual and pose
// Jacobian. Same map points, same queries, one process.
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>
#include <nanoflann.hpp>

#include <Eigen/Dense>

#include <vmpp/vmpp.hpp>

namespace {

/// A 20 m x 16 m x 3 m hall with pillars: floor, ceiling, walls, 2 cm noise.
std::vector<Eigen::Vector3d> hall(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> g(0.0, 0.02);
  std::vector<Eigen::Vector3d> pts;
  pts.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double a = u(rng), b = u(rng);
    Eigen::Vector3d p;
    switch (i % 8) {
      case 0: case 1: p = {20 * a - 10, 16 * b - 8, -1.5}; break;
      case 2: p = {20 * a - 10, 16 * b - 8, 1.5}; break;
      case 3: p = {-10, 16 * a - 8, 3 * b - 1.5}; break;
      case 4: p = {10, 16 * a - 8, 3 * b - 1.5}; break;
      case 5: p = {20 * a - 10, -8, 3 * b - 1.5}; break;
      case 6: p = {20 * a - 10, 8, 3 * b - 1.5}; break;
      default: p = {5.0 * std::floor(4 * a) - 7.5 + 0.3 * (b - 0.5), 0.3 * (u(rng) - 0.5), 3 * u(rng) - 1.5}; break;
    }
    pts.push_back(p + Eigen::Vector3d(g(rng), g(rng), g(rng)));
  }
  return pts;
}

struct Cloud {
  std::vector<Eigen::Vector3f> pts;
  std::size_t kdtree_get_point_count() const { return pts.size(); }
  float kdtree_get_pt(std::size_t i, std::size_t d) const { return pts[i](long(d)); }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const { return false; }
};
using KdTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Cloud>, Cloud, 3>;

/// The queries in the order a spinning LiDAR at the hall centre delivers them (by azimuth), or in
/// random order (arg 0): both methods get the same points in the same order.
std::vector<Eigen::Vector3d> scanOrder(std::vector<Eigen::Vector3d> q) {
  std::sort(q.begin(), q.end(), [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return std::atan2(a.y(), a.x()) < std::atan2(b.y(), b.x());
  });
  return q;
}

/// Map and queries in scalar type S: vmpp's map and matcher in S; the baseline's k-d tree is float
/// (as FAST-LIO's PCL points) and its plane fit in S.
template <class S>
struct Fixture {
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  std::vector<Eigen::Vector3d> map_points = hall(200000, 1);
  std::vector<Vec3> random_queries = cast(hall(1 << 16, 2));
  std::vector<Vec3> scan_queries = cast(scanOrder(hall(1 << 16, 2)));
  vmpp::PointNoiseModel<S> noise;
  vmpp::VoxelMap<S> map;
  Cloud cloud;
  std::unique_ptr<KdTree> tree;
  Fixture() {
    map.insert(cast(map_points), Eigen::Transform<S, 3, Eigen::Isometry>::Identity(), noise);
    for (const auto& p : map_points) cloud.pts.push_back(p.cast<float>());
    tree = std::make_unique<KdTree>(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  }
  static std::vector<Vec3> cast(const std::vector<Eigen::Vector3d>& in) {
    std::vector<Vec3> out;
    out.reserve(in.size());
    for (const auto& p : in) out.push_back(p.template cast<S>());
    return out;
  }
};

template <class S>
Fixture<S>& fixture() {
  static Fixture<S> f;
  return f;
}

/// Point by point with match(), with the pose covariance cov_pose in the gate when given.
template <class S>
void matchPointByPoint(benchmark::State& state, const vmpp::Mat6<S>* cov_pose) {
  Fixture<S>& f = fixture<S>();
  const auto& queries = state.range(0) ? f.scan_queries : f.random_queries;
  const vmpp::PointToPlaneMatcher<S> matcher(f.map);
  const Eigen::Transform<S, 3, Eigen::Isometry> T = Eigen::Transform<S, 3, Eigen::Isometry>::Identity();
  std::size_t i = 0, hits = 0, n = 0;
  for (auto _ : state) {
    const auto& p = queries[i];
    const auto r = matcher.match(p, T, f.noise.sensorCovariance(p), cov_pose);
    hits += r.has_value();
    ++n;
    benchmark::DoNotOptimize(r);
    if (++i == queries.size()) i = 0;
  }
  state.counters["match_rate"] = double(hits) / double(n);
  state.SetItemsProcessed(std::int64_t(n));
}

template <class S>
void BM_MatchVmpp(benchmark::State& state) {
  matchPointByPoint<S>(state, nullptr);
}

/// The same with a pose covariance in the gate (how the odometries call it: the gate widens with
/// the prediction's uncertainty): σ_θ = 0.5°, σ_t = 2 cm, an iteration after the first.
template <class S>
void BM_MatchVmppPoseCov(benchmark::State& state) {
  vmpp::Mat6<S> cov_pose = vmpp::Mat6<S>::Zero();
  cov_pose.diagonal() << S(7.6e-5), S(7.6e-5), S(7.6e-5), S(4e-4), S(4e-4), S(4e-4);
  matchPointByPoint<S>(state, &cov_pose);
}

/// The batch form the odometries use (matchAll into a reused buffer, sensor covariances from the
/// noise model) over a whole 65k-point scan per iteration; items are points.
template <class S>
void BM_MatchAllVmpp(benchmark::State& state) {
  Fixture<S>& f = fixture<S>();
  const auto& queries = state.range(0) ? f.scan_queries : f.random_queries;
  const vmpp::PointToPlaneMatcher<S> matcher(f.map);
  const Eigen::Transform<S, 3, Eigen::Isometry> T = Eigen::Transform<S, 3, Eigen::Isometry>::Identity();
  std::vector<vmpp::PointToPlaneResidual<S>> out;
  out.reserve(queries.size());
  std::size_t hits = 0, n = 0;
  for (auto _ : state) {
    hits += matcher.matchAll(queries, T, f.noise, out);
    n += queries.size();
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["match_rate"] = double(hits) / double(n);
  state.SetItemsProcessed(std::int64_t(n));
}

template <class S>
void BM_MatchKnn5PlaneBaseline(benchmark::State& state) {
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  Fixture<S>& f = fixture<S>();
  const auto& queries = state.range(0) ? f.scan_queries : f.random_queries;
  const Eigen::Matrix<S, 3, 3> R = Eigen::Matrix<S, 3, 3>::Identity();
  std::size_t i = 0, hits = 0, n = 0;
  std::uint32_t idx[5];
  float d2[5];
  for (auto _ : state) {
    const Eigen::Vector3f q = queries[i].template cast<float>();
    ++n;
    if (f.tree->knnSearch(q.data(), 5, idx, d2) == 5 && d2[4] < 1.0f) {
      Eigen::Matrix<S, 5, 3> A;
      for (int k = 0; k < 5; ++k) A.row(k) = f.cloud.pts[idx[k]].template cast<S>().transpose();
      const Vec3 nrm_raw = A.colPivHouseholderQr().solve(-Eigen::Matrix<S, 5, 1>::Ones());
      const S inv = S(1) / nrm_raw.norm();
      const Vec3 nrm = nrm_raw * inv;
      bool planar = true;
      for (int k = 0; k < 5; ++k) planar = planar && std::abs(nrm.dot(A.row(k).transpose()) + inv) < S(0.1);
      if (planar) {
        const Vec3& p = queries[i];
        const S h = nrm.dot(p) + inv;
        Eigen::Matrix<S, 1, 6> J;
        const Vec3 j_rot = -(vmpp::skew<S>(p).transpose() * (R.transpose() * nrm));  // (−nᵀR[p]×)ᵀ
        J << j_rot(0), j_rot(1), j_rot(2), nrm(0), nrm(1), nrm(2);
        benchmark::DoNotOptimize(h);
        benchmark::DoNotOptimize(J);
        ++hits;
      }
    }
    if (++i == queries.size()) i = 0;
  }
  state.counters["match_rate"] = double(hits) / double(n);
  state.SetItemsProcessed(std::int64_t(n));
}

}  // namespace

// Arg 1: scan order, arg 0: random order.
BENCHMARK_TEMPLATE(BM_MatchVmpp, double)->Arg(1)->Arg(0);
BENCHMARK_TEMPLATE(BM_MatchVmppPoseCov, double)->Arg(1)->Arg(0);
BENCHMARK_TEMPLATE(BM_MatchAllVmpp, double)->Arg(1)->Arg(0);
BENCHMARK_TEMPLATE(BM_MatchKnn5PlaneBaseline, double)->Arg(1)->Arg(0);
BENCHMARK_TEMPLATE(BM_MatchVmpp, float)->Arg(1)->Arg(0);
BENCHMARK_TEMPLATE(BM_MatchAllVmpp, float)->Arg(1)->Arg(0);
BENCHMARK_TEMPLATE(BM_MatchKnn5PlaneBaseline, float)->Arg(1)->Arg(0);

namespace {
/// Lookup alone (point → father plane), the part of a match that touches the map.
void BM_LookupOnly(benchmark::State& state) {
  Fixture<double>& f = fixture<double>();
  const auto& queries = state.range(0) ? f.scan_queries : f.random_queries;
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(f.map.lookup(queries[i]));
    if (++i == queries.size()) i = 0;
  }
}
/// The sensor covariance of the point, which a match needs for σ_h².
void BM_SensorCovariance(benchmark::State& state) {
  Fixture<double>& f = fixture<double>();
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(f.noise.sensorCovariance(f.scan_queries[i]));
    if (++i == f.scan_queries.size()) i = 0;
  }
}
}  // namespace
BENCHMARK(BM_LookupOnly)->Arg(1)->Arg(0);
BENCHMARK(BM_SensorCovariance);

BENCHMARK_MAIN();
