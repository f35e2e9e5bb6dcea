// Point-to-plane residual API: every Jacobian against numeric differentiation, σ_h² against Monte
// Carlo, the two-sided gate, neighbour fallback, pose-covariance gating, batch and parallel forms.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>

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

TEST_CASE("a plane's excess scatter adds to the residual variance and nothing else", "[residual][excess]") {
  auto rng = vmpp_test::makeRng(103);
  for (int trial = 0; trial < 20; ++trial) {
    const vmpp::Axis k = static_cast<vmpp::Axis>(trial % 3);
    const Eigen::Vector3d anchor = 2.0 * vmpp_test::gaussVec(rng);
    const Eigen::Vector3d params(vmpp_test::uniform(rng, -0.7, 0.7), vmpp_test::uniform(rng, -0.7, 0.7), 0.2);
    const Eigen::Matrix3d cov = vmpp_test::randomSpd<3>(rng, 1e-7, 1e-4);
    const double excess = vmpp_test::uniform(rng, 1e-5, 1e-3);
    const Planed plain(k, anchor, params, cov), blended(k, anchor, params, cov, excess);
    CHECK(plain.excessScatterVariance() == 0.0);
    CHECK(blended.excessScatterVariance() == excess);
    // Carried through a change of anchor, of main axis and of scalar type.
    CHECK(blended.reanchored(anchor + Eigen::Vector3d(0.3, -0.2, 0.1)).excessScatterVariance() == excess);
    const auto other_axis = blended.withMainAxis(static_cast<vmpp::Axis>((trial + 1) % 3), nullptr, 0.0);
    if (other_axis) CHECK(other_axis->excessScatterVariance() == excess);
    CHECK(blended.cast<float>().excessScatterVariance() == static_cast<float>(excess));
    const Eigen::Isometry3d T = randomPose(rng);
    const Eigen::Vector3d p_body = 4.0 * vmpp_test::gaussVec(rng);
    const Eigen::Matrix3d cov_body = vmpp_test::randomSpd<3>(rng, 1e-5, 1e-3);
    const auto r0 = Matcher::evaluate(plain, p_body, T.linear(), T * p_body, cov_body);
    const auto r1 = Matcher::evaluate(blended, p_body, T.linear(), T * p_body, cov_body);
    CHECK(r1.variance == Approx(r0.variance + excess).epsilon(1e-12));
    CHECK(r1.h == r0.h);
    CHECK(r1.J_pose == r0.J_pose);
    CHECK(r1.J_plane == r0.J_plane);
    // The plane's own variance of h stays that of its parameters.
    CHECK(blended.signedDistanceVariance(T * p_body) == plain.signedDistanceVariance(T * p_body));
  }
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
  const Eigen::Vector3d p_near(4.2, 4.2, 0.1);
  // Each entry on its own, also those that meet a zero component of Rᵀn̂ (the floor's is (0, 0, 1)).
  for (const double bad : {std::nan(""), std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}) {
    for (int e = 0; e < 9; ++e) {
      Eigen::Matrix3d c = cov;
      c(e / 3, e % 3) = bad;
      INFO("entry " << e << " = " << bad);
      CHECK_FALSE(matcher.match(p_near, I, c).has_value());
    }
  }
  // Finite entries are valid input even near the type's limit, where a sum of their magnitudes
  // would overflow: a point known only along the floor's normal still matches with its exact variance,
  Eigen::Matrix3d flat = cov;
  flat(0, 0) = flat(1, 1) = 0.9e308;
  const auto along_normal = matcher.match(p_near, I, flat);
  REQUIRE(along_normal.has_value());
  CHECK(std::isfinite(along_normal->variance));
  // and where the variance itself overflows no plane gives a likelihood: no residual, and matchInto
  // leaves the caller's residual as it was.
  Eigen::Matrix3d huge = cov;
  huge(0, 1) = huge(1, 0) = 1e308;
  huge(0, 2) = huge(2, 0) = 1e308;
  Matcher::Residual untouched;
  untouched.h = 123.0;
  CHECK_FALSE(matcher.matchInto(p_near, I, huge, untouched));
  CHECK(untouched.h == 123.0);
  // A very uncertain but finite point still matches a plane it lies on.
  const auto wide = matcher.match(p_near, I, Eigen::Matrix3d(1e3 * Eigen::Matrix3d::Identity()));
  REQUIRE(wide.has_value());
  CHECK(wide->variance > 1e2);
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
  {
    // An empty buffer is reserved to the cloud's size on the first call, then reused.
    std::vector<vmpp::PointToPlaneResidual<double>> fresh;
    REQUIRE(matcher.matchAll(cloud, T, noise, fresh) == n);
    CHECK(fresh.capacity() >= cloud.size());
    const auto* fresh_data = fresh.data();
    Eigen::Isometry3d T2 = T;
    T2.translation().z() -= 0.01;
    matcher.matchAll(cloud, T2, noise, fresh);
    CHECK(fresh.data() == fresh_data);
  }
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
  // Parallel: the same residuals in the same order for any thread count, with the buffers kept
  // from call to call (two poses, so that a call follows one that matched other points).
  std::vector<vmpp::PointToPlaneResidual<double>> par;
  std::vector<std::vector<vmpp::PointToPlaneResidual<double>>> scratch;
  Eigen::Isometry3d T_other = T;
  T_other.translation() += Eigen::Vector3d(0.7, -0.4, 0.01);
  std::vector<vmpp::PointToPlaneResidual<double>> serial;
  for (const unsigned threads : {3u, 2u, 7u}) {
    for (const Eigen::Isometry3d& pose : {T, T_other}) {
      const std::size_t expected = matcher.matchAll(cloud, pose, noise, serial);
      REQUIRE(vmpp::matchAllParallel(matcher, cloud, pose, noise, par, scratch, threads) == expected);
      REQUIRE(par.size() == expected);
      for (std::size_t i = 0; i < expected; ++i) {
        CHECK(par[i].point_index == serial[i].point_index);
        CHECK(par[i].h == serial[i].h);
        CHECK(par[i].variance == serial[i].variance);
      }
    }
  }
  CHECK(serial.size() != n);  // the second pose matched a different set of points
  const auto* par_data = par.data();
  vmpp::matchAllParallel(matcher, cloud, T, noise, par, scratch, 7);
  CHECK(par.data() == par_data);  // reserved to the cloud's size: no reallocation
  vmpp::ResidualSettings<double> bad;
  bad.gate_sigma = 0;
  CHECK_THROWS_WITH(Matcher(map, bad), Catch::Contains("gate_sigma"));
}

namespace {

/// The selection rule of PointToPlaneMatcher::match written out plainly from lookup() and
/// evaluate(): own voxel first; if nothing passes, the nearer face neighbour on each axis; among
/// the planes inside the two-sided gate the one of smallest z² + log σ².
template <typename Scalar>
std::optional<vmpp::PointToPlaneResidual<Scalar>> referenceMatch(const vmpp::VoxelMap<Scalar>& map,
                                                                   const vmpp::Vec3<Scalar>& p_body,
                                                                   const Eigen::Transform<Scalar, 3, Eigen::Isometry>& T,
                                                                   const vmpp::Mat3<Scalar>& cov_body,
                                                                   const vmpp::Mat6<Scalar>* cov_pose, Scalar gate_sigma) {
  using M = PointToPlaneMatcher<Scalar>;
  const vmpp::Vec3<Scalar> p_world = T * p_body;
  const Scalar size = map.settings().voxel_size_m;
  const auto key = vmpp::voxelKeyOf<Scalar>(p_world, size);
  if (!key) return std::nullopt;
  std::optional<vmpp::PointToPlaneResidual<Scalar>> best;
  Scalar best_score = 0;
  const auto consider = [&](const vmpp::VoxelKey& k) {
    const auto m = map.lookup(k);
    if (!m) return;
    auto r = M::evaluate(*m->plane, p_body, T.linear(), p_world, cov_body);
    Scalar var = r.variance;
    if (!(var > 0) || !std::isfinite(var)) return;
    if (cov_pose) var += (r.J_pose * (*cov_pose) * r.J_pose.transpose())(0, 0);
    const Scalar z2 = r.h * r.h / var;
    if (!(z2 < gate_sigma * gate_sigma)) return;
    const Scalar score = z2 + std::log(var);
    if (best && !(score < best_score)) return;
    r.father_id = m->father_id;
    r.converged_plane = m->converged;
    r.plane = m->plane;
    best = r;
    best_score = score;
  };
  consider(*key);
  if (!best) {
    const vmpp::Vec3<Scalar> c = key->template centre<Scalar>(size);
    consider(key->offset(p_world.x() >= c.x() ? 1 : -1, 0, 0));
    consider(key->offset(0, p_world.y() >= c.y() ? 1 : -1, 0));
    consider(key->offset(0, 0, p_world.z() >= c.z() ? 1 : -1));
  }
  return best;
}

/// A converged room corner (floor, two walls) with 2 cm noise, in Scalar.
template <typename Scalar>
vmpp::VoxelMap<Scalar> cornerMap(std::uint64_t seed) {
  auto rng = vmpp_test::makeRng(seed);
  std::vector<vmpp::Vec3<Scalar>> p;
  for (int i = 0; i < 60000; ++i) {
    const double a = vmpp_test::uniform(rng, 0, 4), b = vmpp_test::uniform(rng, 0, 2.5), e = 0.02 * vmpp_test::gauss(rng);
    Eigen::Vector3d q;
    switch (i % 3) {
      case 0: q = {a, vmpp_test::uniform(rng, 0, 4), 0.1 + e}; break;
      case 1: q = {0.13 + e, a, b}; break;
      default: q = {a, 3.77 + e, b}; break;
    }
    p.push_back(q.cast<Scalar>());
  }
  vmpp::VoxelMap<Scalar> map;
  map.insert(p, std::vector<vmpp::Mat3<Scalar>>(p.size(), Scalar(4e-4) * vmpp::Mat3<Scalar>::Identity()));
  return map;
}

template <typename Scalar>
void checkAgainstReference() {
  const auto map = cornerMap<Scalar>(111);
  REQUIRE(map.checkInvariants().empty());
  const PointToPlaneMatcher<Scalar> matcher(map);
  auto rng = vmpp_test::makeRng(112);
  int matched = 0, indefinite = 0, with_pose = 0;
  for (int i = 0; i < 4000; ++i) {
    Eigen::Transform<Scalar, 3, Eigen::Isometry> T = Eigen::Transform<Scalar, 3, Eigen::Isometry>::Identity();
    T.linear() = vmpp::so3Exp<double>(0.3 * vmpp_test::gaussVec(rng)).template cast<Scalar>();
    T.translation() = (Eigen::Vector3d(2, 2, 1) + 0.5 * vmpp_test::gaussVec(rng)).template cast<Scalar>();
    // Body points that land on or near the surfaces (and some well off them).
    const int which = i % 3;
    Eigen::Vector3d w(vmpp_test::uniform(rng, -0.2, 4.2), vmpp_test::uniform(rng, -0.2, 4.2), vmpp_test::uniform(rng, -0.2, 2.6));
    const double off = (i % 7 == 0 ? 0.3 : 0.03) * vmpp_test::gauss(rng);
    if (which == 0) w.z() = 0.1 + off;
    if (which == 1) w.x() = 0.13 + off;
    if (which == 2) w.y() = 3.77 + off;
    const vmpp::Vec3<Scalar> p_body = T.inverse() * w.cast<Scalar>();
    // Covariances: positive definite of varied size, and some indefinite ones (bad input, which must
    // give what the reference evaluation gives).
    Eigen::Matrix3d C = vmpp_test::randomSpd<3>(rng, 1e-6, 4e-2);
    if (i % 5 == 0) {
      C(0, 0) = -C(0, 0);
      ++indefinite;
    }
    const vmpp::Mat3<Scalar> cov = C.cast<Scalar>();
    vmpp::Mat6<Scalar> cov_pose = vmpp::Mat6<Scalar>::Zero();
    cov_pose.diagonal() << Scalar(1e-4), Scalar(1e-4), Scalar(1e-4), Scalar(4e-4), Scalar(4e-4), Scalar(4e-4);
    const vmpp::Mat6<Scalar>* pose = i % 4 == 0 ? &cov_pose : nullptr;
    with_pose += pose != nullptr;
    const auto ref = referenceMatch<Scalar>(map, p_body, T, cov, pose, Scalar(3));
    const auto got = matcher.match(p_body, T, cov, pose);
    INFO("point " << i);
    REQUIRE(got.has_value() == ref.has_value());
    if (!got) continue;
    ++matched;
    const Scalar tol = std::is_same<Scalar, float>::value ? Scalar(2e-5) : Scalar(1e-12);
    CHECK(got->father_id == ref->father_id);
    CHECK(got->plane == ref->plane);
    CHECK(got->converged_plane == ref->converged_plane);
    CHECK(std::abs(got->h - ref->h) <= tol * (1 + std::abs(ref->h)));
    CHECK(std::abs(got->variance - ref->variance) <= tol * std::abs(ref->variance));
    CHECK(relativeError(got->J_pose.template cast<double>(), ref->J_pose.template cast<double>()) < 10 * tol);
    CHECK(relativeError(got->J_plane.template cast<double>(), ref->J_plane.template cast<double>()) < 10 * tol);
    CHECK((got->normal_world - ref->normal_world).norm() <= tol);
    CHECK((got->p_world - ref->p_world).norm() <= tol * 10);
    // matchInto into a zeroed buffer gives the same, every field bit for bit: match() builds its
    // residual unset, so a field that matchInto did not write would differ here.
    vmpp::PointToPlaneResidual<Scalar> into;
    REQUIRE(matcher.matchInto(p_body, T, cov, into, pose));
    CHECK(into.h == got->h);
    CHECK(into.variance == got->variance);
    CHECK(into.normal_world == got->normal_world);
    CHECK(into.p_world == got->p_world);
    CHECK(into.J_pose == got->J_pose);
    CHECK(into.J_point_world == got->J_point_world);
    CHECK(into.J_plane == got->J_plane);
    CHECK(into.plane == got->plane);
    CHECK(into.father_id == got->father_id);
    CHECK(got->point_index == 0);
    CHECK(into.converged_plane == got->converged_plane);
  }
  INFO(matched << " matched, " << indefinite << " indefinite covariances, " << with_pose << " with pose covariance");
  CHECK(matched > 1500);
  CHECK(matched < 3800);  // some points are off every plane
  vmpp::PointToPlaneResidual<Scalar> untouched;
  untouched.h = Scalar(42);
  CHECK_FALSE(matcher.matchInto(vmpp::Vec3<Scalar>(Scalar(2), Scalar(2), Scalar(1.2)), Eigen::Transform<Scalar, 3, Eigen::Isometry>::Identity(),
                                Scalar(4e-4) * vmpp::Mat3<Scalar>::Identity(), untouched));
  CHECK(untouched.h == Scalar(42));
}

}  // namespace

TEST_CASE("match equals a plain reference of the selection rule (float and double)", "[residual][reference]") {
  SECTION("double") { checkAgainstReference<double>(); }
  SECTION("float") { checkAgainstReference<float>(); }
}

namespace {
/// matchAll / matchRange (which find, prefetch and match each point at different times) against
/// match() point by point, on a map holding converged, still-collecting and non-planar voxels.
template <typename Scalar>
void checkBatchPipeline() {
  using Vec3 = vmpp::Vec3<Scalar>;
  auto map = cornerMap<Scalar>(121);
  auto rng = vmpp_test::makeRng(122);
  std::vector<Vec3> extra;
  // A sparse patch (a few points per voxel: planes still collecting) and a random blob (no plane).
  for (int i = 0; i < 600; ++i)
    extra.emplace_back(Vec3(Scalar(vmpp_test::uniform(rng, 5, 7)), Scalar(vmpp_test::uniform(rng, 0, 2)),
                            Scalar(0.1 + 0.01 * vmpp_test::gauss(rng))));
  for (int i = 0; i < 400; ++i)
    extra.emplace_back(Vec3(Scalar(vmpp_test::uniform(rng, 5, 6)), Scalar(vmpp_test::uniform(rng, 3, 4)),
                            Scalar(vmpp_test::uniform(rng, 1, 2))));
  map.insert(extra, std::vector<vmpp::Mat3<Scalar>>(extra.size(), Scalar(4e-4) * vmpp::Mat3<Scalar>::Identity()));
  REQUIRE(map.checkInvariants().empty());
  // One probe in each kind of voxel the batch may meet, found by id as the batch finds them.
  const auto voxels = static_cast<std::uint32_t>(map.stats().voxels);
  int converged = 0, collecting = 0, none = 0;
  for (const Vec3& p : {Vec3(Scalar(2), Scalar(2), Scalar(0.1)), Vec3(Scalar(6.1), Scalar(1.1), Scalar(0.1)),
                        Vec3(Scalar(5.6), Scalar(3.6), Scalar(1.6))}) {
    const auto key = vmpp::voxelKeyOf<Scalar>(p, map.settings().voxel_size_m);
    REQUIRE(key);
    const std::uint32_t id = map.findVoxel(*key);
    REQUIRE(id < voxels);  // every probe lies in a voxel of the map
    const auto m = map.lookupVoxel(id);
    converged += m && m->converged;
    collecting += m && !m->converged;
    none += !m;
  }
  REQUIRE(converged == 1);
  REQUIRE(collecting == 1);
  REQUIRE(none == 1);
  // Ids the map does not hold: no voxel, no plane, and the hints accept them.
  CHECK(map.findVoxel(vmpp::VoxelKey{1000, 1000, 1000}) == vmpp::VoxelMap<Scalar>::kNoVoxel);
  CHECK_FALSE(map.lookupVoxel(vmpp::VoxelMap<Scalar>::kNoVoxel).has_value());
  CHECK_FALSE(map.lookupVoxel(voxels).has_value());
  for (const std::uint32_t id : {vmpp::VoxelMap<Scalar>::kNoVoxel, voxels + 7}) {
    map.prefetchVoxel(id);
    map.prefetchPlane(id);
  }

  const PointToPlaneMatcher<Scalar> matcher(map);
  const vmpp::PointNoiseModel<Scalar> noise;
  Eigen::Transform<Scalar, 3, Eigen::Isometry> T = Eigen::Transform<Scalar, 3, Eigen::Isometry>::Identity();
  T.linear() = vmpp::so3Exp<double>(Eigen::Vector3d(0.01, -0.02, 0.03)).template cast<Scalar>();
  T.translation() = Vec3(Scalar(0.02), Scalar(-0.01), Scalar(0.01));
  std::vector<Vec3> cloud;
  for (int i = 0; i < 3000; ++i) {
    Eigen::Vector3d w;
    switch (i % 6) {
      case 0: w = {vmpp_test::uniform(rng, 0, 4), vmpp_test::uniform(rng, 0, 4), 0.1}; break;
      case 1: w = {0.13, vmpp_test::uniform(rng, 0, 4), vmpp_test::uniform(rng, 0, 2.5)}; break;
      case 2: w = {vmpp_test::uniform(rng, 5, 7), vmpp_test::uniform(rng, 0, 2), 0.1}; break;
      case 3: w = {vmpp_test::uniform(rng, 5, 6), vmpp_test::uniform(rng, 3, 4), vmpp_test::uniform(rng, 1, 2)}; break;
      case 4: w = {vmpp_test::uniform(rng, -1, 8), vmpp_test::uniform(rng, -1, 5), vmpp_test::uniform(rng, -1, 3)}; break;
      default: w = {vmpp_test::uniform(rng, 0, 4), 3.77, vmpp_test::uniform(rng, 0, 2.5)}; break;
    }
    w += 0.02 * vmpp_test::gaussVec(rng);
    Vec3 p = T.inverse() * w.cast<Scalar>();
    if (i % 13 == 5) p.x() = std::numeric_limits<Scalar>::quiet_NaN();
    if (i % 17 == 3) p.y() = std::numeric_limits<Scalar>::infinity();
    cloud.push_back(p);
  }
  std::vector<std::optional<vmpp::PointToPlaneResidual<Scalar>>> single;
  int single_converged = 0, single_collecting = 0;
  for (const Vec3& p : cloud) {
    single.push_back(matcher.match(p, T, noise.sensorCovariance(p)));
    if (single.back()) (single.back()->converged_plane ? single_converged : single_collecting)++;
  }
  CHECK(single_converged > 500);
  CHECK(single_collecting > 50);
  std::vector<vmpp::PointToPlaneResidual<Scalar>> batch;
  // Every start and length around the pipeline's depth (8), and the whole cloud.
  for (const std::size_t begin : {std::size_t(0), std::size_t(3)}) {
    for (const std::size_t len : {0u, 1u, 2u, 3u, 4u, 5u, 7u, 8u, 9u, 16u, 17u, 3000u - 3u}) {
      const std::size_t end = begin + len;
      matcher.matchRange(cloud, begin, end, T, noise, batch);
      std::size_t j = 0;
      for (std::size_t i = begin; i < end; ++i) {
        if (!single[i]) continue;
        INFO("range [" << begin << ", " << end << "), point " << i);
        REQUIRE(j < batch.size());
        const auto& b = batch[j++];
        const auto& s = *single[i];
        CHECK(b.point_index == i);
        CHECK(b.h == s.h);
        CHECK(b.variance == s.variance);
        CHECK(b.plane == s.plane);
        CHECK(b.father_id == s.father_id);
        CHECK(b.converged_plane == s.converged_plane);
        CHECK(b.J_pose == s.J_pose);
        CHECK(b.J_plane == s.J_plane);
        CHECK(b.p_world == s.p_world);
      }
      CHECK(j == batch.size());
    }
  }
}
}  // namespace

TEST_CASE("batch matching equals match() point by point on any range (float and double)", "[residual][batch]") {
  SECTION("double") { checkBatchPipeline<double>(); }
  SECTION("float") { checkBatchPipeline<float>(); }
}
