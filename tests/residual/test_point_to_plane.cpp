// Point-to-plane residual API: every Jacobian against numeric differentiation, σ_h² against Monte
// Carlo, the two-sided gate, neighbour fallback, pose-covariance gating, batch and parallel forms.
#include <catch2/catch.hpp>

#include <Eigen/Geometry>

#include <vmpp/core/so3.hpp>
#include <vmpp/residual/point_to_plane.hpp>
#include <vmpp/residual/point_to_plane_parallel.hpp>

#include "support/test_support.hpp"

using vmpp::Planed;
using vmpp::PointToPlaneMatcher;
using Matcher = PointToPlaneMatcher<double>;
using vmpp_test::numericJacobian;
using vmpp_test::relativeError;

namespace {

Eigen::Isometry3d randomPose(std::mt19937_64& rng) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = vmpp_test::randomRotation(rng);
  T.translation() = 3.0 * vmpp_test::gaussVec(rng);
  return T;
}

/// A map of a converged 8 m x 8 m floor at z = 0.1 (2 cm noise).
vmpp::VoxelMapd floorMap(std::uint64_t seed) {
  auto rng = vmpp_test::makeRng(seed);
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < 40000; ++i)
    p.emplace_back(vmpp_test::uniform(rng, 0, 8), vmpp_test::uniform(rng, 0, 8), 0.1 + 0.02 * vmpp_test::gauss(rng));
  vmpp::VoxelMapd map;
  map.insert(p, std::vector<Eigen::Matrix3d>(p.size(), 4e-4 * Eigen::Matrix3d::Identity()));
  return map;
}

}  // namespace

TEST_CASE("residual Jacobians match numeric differentiation", "[residual][jacobian]") {
  auto rng = vmpp_test::makeRng(101);
  for (int trial = 0; trial < 60; ++trial) {
    const vmpp::Axis k = static_cast<vmpp::Axis>(trial % 3);
    const Planed plane(k, 2.0 * vmpp_test::gaussVec(rng),
                       Eigen::Vector3d(vmpp_test::uniform(rng, -0.7, 0.7), vmpp_test::uniform(rng, -0.7, 0.7), 0.2),
                       vmpp_test::randomSpd<3>(rng, 1e-7, 1e-4));
    const Eigen::Isometry3d T = randomPose(rng);
    const Eigen::Vector3d p_body = 4.0 * vmpp_test::gaussVec(rng);
    const Eigen::Matrix3d cov_body = vmpp_test::randomSpd<3>(rng, 1e-5, 1e-3);
    const Eigen::Vector3d p_world = T * p_body;
    const auto r = Matcher::evaluate(plane, p_body, T.linear(), p_world, cov_body);
    CHECK(relativeError(r.J_plane, plane.signedDistanceJacobian(p_world)) < 1e-12);

    // Pose: R·Exp(δθ), t + δt.
    const auto h_pose = [&](const Eigen::VectorXd& xi) -> Eigen::VectorXd {
      const Eigen::Vector3d pw = T.linear() * vmpp::so3Exp<double>(xi.head<3>()) * p_body + T.translation() + xi.tail<3>();
      return Eigen::VectorXd::Constant(1, plane.signedDistance(pw));
    };
    CHECK(relativeError(r.J_pose, numericJacobian(h_pose, Eigen::VectorXd::Zero(6))) < 1e-6);
    // World point.
    const auto h_point = [&](const Eigen::VectorXd& pw) -> Eigen::VectorXd {
      return Eigen::VectorXd::Constant(1, plane.signedDistance(pw));
    };
    CHECK(relativeError(r.J_point_world, numericJacobian(h_point, p_world)) < 1e-6);
    // Plane parameters (a, b, δ).
    const auto h_plane = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
      return Eigen::VectorXd::Constant(1, Planed(k, plane.anchor(), x, Eigen::Matrix3d::Zero()).signedDistance(p_world));
    };
    CHECK(relativeError(r.J_plane, numericJacobian(h_plane, plane.params())) < 1e-6);
    CHECK(r.h == Approx(plane.signedDistance(p_world)));
  }
}

TEST_CASE("residual variance matches Monte Carlo of plane and point noise", "[residual][montecarlo]") {
  auto rng = vmpp_test::makeRng(102);
  const Planed plane(vmpp::Axis::Z, Eigen::Vector3d(1, 2, 0), Eigen::Vector3d(0.1, -0.2, 0.05),
                     vmpp_test::randomSpd<3>(rng, 1e-6, 1e-4));
  const Eigen::Isometry3d T = randomPose(rng);
  const Eigen::Vector3d p_body = T.inverse() * Eigen::Vector3d(1.6, 2.3, 0.3);  // 0.3 m off the plane
  const Eigen::Matrix3d cov_body = vmpp_test::randomSpd<3>(rng, 1e-5, 4e-4);
  const Eigen::Matrix3d R = T.linear();
  const auto r = Matcher::evaluate(plane, p_body, R, T * p_body, cov_body);
  const int trials = 20000;
  double nees = 0.0;
  for (int i = 0; i < trials; ++i) {
    const Planed noisy(plane.mainAxis(), plane.anchor(), plane.params() + vmpp_test::sampleGaussian<3>(rng, plane.covariance()),
                       Eigen::Matrix3d::Zero());
    const Eigen::Vector3d pw = T * (p_body + vmpp_test::sampleGaussian<3>(rng, cov_body));
    const double e = noisy.signedDistance(pw) - r.h;
    nees += e * e / r.variance;
  }
  nees /= trials;
  INFO("mean NEES " << nees);
  CHECK(vmpp_test::chi2MeanBand95(1, trials).contains(nees));
}

TEST_CASE("the gate is two-sided: points far in front of and behind the plane are rejected", "[residual][gate]") {
  const auto map = floorMap(103);
  const Matcher matcher(map);
  const Eigen::Isometry3d I = Eigen::Isometry3d::Identity();
  const Eigen::Matrix3d cov = 4e-4 * Eigen::Matrix3d::Identity();
  const auto near = matcher.match(Eigen::Vector3d(4.2, 4.2, 0.1), I, cov);
  REQUIRE(near.has_value());
  CHECK(near->converged_plane);
  const double sigma = std::sqrt(near->variance);
  for (const double s : {-4.0, 4.0}) {
    INFO("offset " << s << " sigma");
    CHECK_FALSE(matcher.match(Eigen::Vector3d(4.2, 4.2, 0.1 + s * sigma), I, cov).has_value());
  }
  for (const double s : {-2.0, 2.0}) {
    const auto r = matcher.match(Eigen::Vector3d(4.2, 4.2, 0.1 + s * sigma), I, cov);
    REQUIRE(r.has_value());
    CHECK(r->h == Approx(s * sigma).margin(0.003));
  }
  // A pose covariance widens the gate for the same point.
  Eigen::Matrix<double, 6, 6> cov_pose = Eigen::Matrix<double, 6, 6>::Zero();
  cov_pose.bottomRightCorner<3, 3>() = 0.01 * Eigen::Matrix3d::Identity();  // 10 cm
  CHECK(matcher.match(Eigen::Vector3d(4.2, 4.2, 0.1 + 4 * sigma), I, cov, &cov_pose).has_value());
  // Non-finite input gives no residual.
  CHECK_FALSE(matcher.match(Eigen::Vector3d(std::nan(""), 1, 1), I, cov).has_value());
}

TEST_CASE("a point across a voxel face falls back to the neighbouring voxel's plane", "[residual]") {
  const auto map = floorMap(104);
  const Matcher matcher(map);
  const Eigen::Matrix3d cov = 4e-4 * Eigen::Matrix3d::Identity();
  // z = 0.51 lies in the empty voxel above the floor layer [0, 0.5); the floor plane is 41 cm away —
  // rejected by the gate; z = 0.501 with a point covariance of 30 cm is within reach of the neighbour.
  const Eigen::Vector3d p(4.2, 4.2, 0.501);
  CHECK_FALSE(map.lookup(p).has_value());
  CHECK_FALSE(matcher.match(p, Eigen::Isometry3d::Identity(), cov).has_value());
  const auto r = matcher.match(p, Eigen::Isometry3d::Identity(), 0.09 * Eigen::Matrix3d::Identity());
  REQUIRE(r.has_value());
  CHECK(r->h == Approx(0.401).margin(0.005));
  vmpp::ResidualSettings<double> no_search;
  no_search.search_neighbours = false;
  CHECK_FALSE(Matcher(map, no_search).match(p, Eigen::Isometry3d::Identity(), 0.09 * Eigen::Matrix3d::Identity()).has_value());
}

TEST_CASE("batch and parallel matching equal per-point matching and reuse the buffer", "[residual][batch]") {
  const auto map = floorMap(105);
  const Matcher matcher(map);
  auto rng = vmpp_test::makeRng(106);
  std::vector<Eigen::Vector3d> cloud;
  for (int i = 0; i < 5000; ++i)
    cloud.emplace_back(vmpp_test::uniform(rng, -1, 9), vmpp_test::uniform(rng, -1, 9), 0.1 + 0.05 * vmpp_test::gauss(rng));
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.01, -0.02, 0.005);
  const vmpp::PointNoiseModeld noise;
  std::vector<vmpp::PointToPlaneResidual<double>> batch;
  batch.reserve(cloud.size());
  const auto* data = batch.data();
  const std::size_t n = matcher.matchAll(cloud, T, noise, batch);
  CHECK(batch.data() == data);  // no reallocation within capacity
  REQUIRE(n > 1000);
  std::size_t j = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const auto r = matcher.match(cloud[i], T, noise.sensorCovariance(cloud[i]));
    if (!r) continue;
    REQUIRE(j < batch.size());
    CHECK(batch[j].point_index == i);
    CHECK(batch[j].h == r->h);
    ++j;
  }
  CHECK(j == batch.size());
  std::vector<vmpp::PointToPlaneResidual<double>> par;
  std::vector<std::vector<vmpp::PointToPlaneResidual<double>>> scratch;
  REQUIRE(vmpp::matchAllParallel(matcher, cloud, T, noise, par, scratch, 3) == n);
  for (std::size_t i = 0; i < n; ++i) {
    CHECK(par[i].point_index == batch[i].point_index);
    CHECK(par[i].h == batch[i].h);
  }
  vmpp::ResidualSettings<double> bad;
  bad.gate_sigma = 0;
  CHECK_THROWS_WITH(Matcher(map, bad), Catch::Contains("gate_sigma"));
}
