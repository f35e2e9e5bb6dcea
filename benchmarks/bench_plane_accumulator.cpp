// PlaneAccumulator: cost of add() per point and of fit() with the eq. 8 covariance, float and double.
// Baseline in the same process: the covariance as the per-point sum Σ Jᵢ Σᵢ Jᵢᵀ over stored points
// (what an implementation that keeps the points does), at the paper's 50 points per voxel.
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include <vmpp/core/plane_accumulator.hpp>

namespace {

template <typename S>
struct Data {
  std::vector<vmpp::Vec3<S>> p;
  std::vector<vmpp::Mat3<S>> cov;
};

template <typename S>
Data<S> makeData(std::size_t n, double side) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-0.5 * side, 0.5 * side);
  std::normal_distribution<double> g(0.0, 0.02);
  Data<S> d;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p(10.0 + u(rng), -3.0 + u(rng), 1.0 + 0.1 * u(rng) + g(rng));
    Eigen::Matrix3d c = 4e-4 * Eigen::Matrix3d::Identity();
    c(0, 1) = c(1, 0) = 1e-5 * double(i % 7);
    d.p.push_back(p.cast<S>());
    d.cov.push_back(c.cast<S>());
  }
  return d;
}

template <typename S>
void BM_Add(benchmark::State& state) {
  const auto d = makeData<S>(4096, 0.5);
  // A fresh accumulator every 4096 points: voxels and fathers hold thousands of points, not 10^8.
  vmpp::PlaneAccumulator<S> acc;
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(acc.add(d.p[i], d.cov[i]));
    if (++i == d.p.size()) {
      i = 0;
      acc.clear();
    }
  }
  benchmark::DoNotOptimize(acc);
  state.SetItemsProcessed(state.iterations());
}

template <typename S>
void BM_FitWithCovariance(benchmark::State& state) {
  const auto d = makeData<S>(50, 0.5);
  vmpp::PlaneAccumulator<S> acc;
  for (std::size_t i = 0; i < d.p.size(); ++i) acc.add(d.p[i], d.cov[i]);
  for (auto _ : state) {
    auto fit = acc.fit();
    benchmark::DoNotOptimize(fit);
  }
  state.SetItemsProcessed(state.iterations());
}

/// The same fit without the excess-scatter test (PlaneFitSettings::count_excess_scatter = false):
/// what the test adds to a fit.
template <typename S>
void BM_FitWithoutExcessScatter(benchmark::State& state) {
  const auto d = makeData<S>(50, 0.5);
  vmpp::PlaneAccumulator<S> acc;
  for (std::size_t i = 0; i < d.p.size(); ++i) acc.add(d.p[i], d.cov[i]);
  vmpp::PlaneFitSettings<S> settings;
  settings.count_excess_scatter = false;
  for (auto _ : state) {
    auto fit = acc.fit(settings);
    benchmark::DoNotOptimize(fit);
  }
  state.SetItemsProcessed(state.iterations());
}

/// Baseline: same fit, covariance as the explicit per-point sum over the 50 stored points.
template <typename S>
void BM_FitPerPointCovarianceBaseline(benchmark::State& state) {
  const auto d = makeData<S>(50, 0.5);
  vmpp::PlaneAccumulator<S> acc;
  for (std::size_t i = 0; i < d.p.size(); ++i) acc.add(d.p[i], d.cov[i]);
  for (auto _ : state) {
    auto fit = acc.fit();
    vmpp::Mat3<S> sum = vmpp::Mat3<S>::Zero();
    for (std::size_t i = 0; i < d.p.size(); ++i) {
      const vmpp::Mat3<S> J = vmpp::fitJacobianWrtPoint(*fit, d.p[i]);
      sum.noalias() += J * d.cov[i] * J.transpose();
    }
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(state.iterations());
}

template <typename S>
void BM_Merge(benchmark::State& state) {
  const auto d = makeData<S>(100, 0.5);
  vmpp::PlaneAccumulator<S> a, b(d.p[50] + vmpp::Vec3<S>(S(0.5), S(0), S(0)));
  for (std::size_t i = 0; i < 50; ++i) a.add(d.p[i], d.cov[i]);
  for (std::size_t i = 50; i < 100; ++i) b.add(d.p[i], d.cov[i]);
  for (auto _ : state) {
    auto c = a;
    benchmark::DoNotOptimize(c.merge(b));
    benchmark::DoNotOptimize(c);
  }
}

}  // namespace

BENCHMARK_TEMPLATE(BM_Add, float);
BENCHMARK_TEMPLATE(BM_Add, double);
BENCHMARK_TEMPLATE(BM_FitWithCovariance, float);
BENCHMARK_TEMPLATE(BM_FitWithCovariance, double);
BENCHMARK_TEMPLATE(BM_FitWithoutExcessScatter, float);
BENCHMARK_TEMPLATE(BM_FitWithoutExcessScatter, double);
BENCHMARK_TEMPLATE(BM_FitPerPointCovarianceBaseline, float);
BENCHMARK_TEMPLATE(BM_FitPerPointCovarianceBaseline, double);
BENCHMARK_TEMPLATE(BM_Merge, float);
BENCHMARK_TEMPLATE(BM_Merge, double);

BENCHMARK_MAIN();
