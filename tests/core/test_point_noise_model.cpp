// Point noise model (eq. 1–3): closed form against the paper's A·diag·Aᵀ form and Monte Carlo;
// world propagation against Monte Carlo over the pose perturbation.
#include <catch2/catch.hpp>

#include <Eigen/Geometry>

#include <vmpp/core/point_noise_model.hpp>

#include "support/test_support.hpp"

using vmpp_test::chi2MeanBand95;
using vmpp_test::relativeError;

TEMPLATE_TEST_CASE("sensor covariance equals A diag(sd^2, st^2 I) A^T for any tangent basis", "[noise]", float,
                   double) {
  using S = TestType;
  auto rng = vmpp_test::makeRng(11);
  vmpp::PointNoiseSettings<S> set;
  set.range_stddev_m = S(0.03);
  set.bearing_stddev_rad = S(0.002);
  const vmpp::PointNoiseModel<S> model(set);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Vector3d w = vmpp_test::unitVec(rng);
    const double d = vmpp_test::uniform(rng, 0.5, 80.0);
    // Arbitrary orthonormal tangent basis N(ω), rotated by a random angle.
    const Eigen::Vector3d t1 = w.unitOrthogonal();
    const double phi = vmpp_test::uniform(rng, 0.0, 6.28);
    const Eigen::Vector3d n1 = std::cos(phi) * t1 + std::sin(phi) * w.cross(t1), n2 = w.cross(n1);
    Eigen::Matrix3d A;
    A << w, d * n1, d * n2;
    const Eigen::Matrix3d ref =
        A * Eigen::Vector3d(0.03 * 0.03, 0.002 * 0.002, 0.002 * 0.002).asDiagonal() * A.transpose();
    const vmpp::Mat3<S> cov = model.sensorCovariance((d * w).cast<S>());
    CHECK(relativeError(cov, ref) < (std::is_same<S, float>::value ? 1e-5 : 1e-12));
  }
}

TEST_CASE("sensor covariance never divides by a coordinate and guards d -> 0", "[noise]") {
  const vmpp::PointNoiseModeld model;
  const double sd2 = model.settings().range_stddev_m * model.settings().range_stddev_m;
  // Rays in the z = 0 plane and along each axis (the reference divides by ω_z).
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(5, 0, 0), Eigen::Vector3d(0, 5, 0), Eigen::Vector3d(3, 4, 0),
                                  Eigen::Vector3d(0, 0, -7)}) {
    const Eigen::Matrix3d cov = model.sensorCovariance(p);
    REQUIRE(cov.allFinite());
    const Eigen::Vector3d w = p.normalized();
    CHECK(w.dot(cov * w) == Approx(sd2).epsilon(1e-12));  // range variance along the ray
    const Eigen::Vector3d t = w.unitOrthogonal();
    const double st = model.settings().bearing_stddev_rad * p.norm();
    CHECK(t.dot(cov * t) == Approx(st * st).epsilon(1e-12));
  }
  for (const Eigen::Vector3d& p :
       {Eigen::Vector3d::Zero().eval(), Eigen::Vector3d(1e-9, 0, 0), Eigen::Vector3d(std::nan(""), 0, 0)}) {
    const Eigen::Matrix3d cov = model.sensorCovariance(p);
    CHECK(cov.isApprox(sd2 * Eigen::Matrix3d::Identity()));
  }
}

TEST_CASE("sensor covariance matches Monte Carlo of range and bearing noise", "[noise][montecarlo]") {
  auto rng = vmpp_test::makeRng(12);
  const vmpp::PointNoiseModeld model;
  const double sd = model.settings().range_stddev_m, st = model.settings().bearing_stddev_rad;
  const Eigen::Vector3d p(12.0, -5.0, 2.0);
  const Eigen::Matrix3d cov = model.sensorCovariance(p);
  const Eigen::Matrix3d info = cov.inverse();
  const Eigen::Vector3d w = p.normalized(), b1 = w.unitOrthogonal(), b2 = w.cross(b1);
  const int trials = 20000;
  double nees = 0.0;
  for (int i = 0; i < trials; ++i) {
    const Eigen::Vector3d ray = (w + st * vmpp_test::gauss(rng) * b1 + st * vmpp_test::gauss(rng) * b2).normalized();
    const Eigen::Vector3d e = (p.norm() + sd * vmpp_test::gauss(rng)) * ray - p;
    nees += e.dot(info * e);
  }
  nees /= trials;
  INFO("mean NEES " << nees);
  CHECK(chi2MeanBand95(3, trials).contains(nees));
}

TEST_CASE("world covariance matches Monte Carlo over pose uncertainty (right perturbation)", "[noise][montecarlo]") {
  auto rng = vmpp_test::makeRng(13);
  const vmpp::PointNoiseModeld model;
  const Eigen::Matrix3d R = vmpp_test::randomRotation(rng);
  const Eigen::Vector3d t(3.0, -2.0, 1.0);
  const Eigen::Vector3d p_body(8.0, 3.0, -1.0);
  const Eigen::Matrix3d cov_body = model.sensorCovariance(p_body);
  // Rotation uncertainty of ~1° makes the lever-arm term dominate the sensor noise.
  const Eigen::Matrix<double, 6, 6> cov_pose = [&] {
    Eigen::Matrix<double, 6, 6> C = vmpp_test::randomSpd<6>(rng, 1e-5, 4e-4);
    return C;
  }();
  const Eigen::Matrix3d cov_world = vmpp::PointNoiseModeld::worldCovariance(R, p_body, cov_body, cov_pose);
  const Eigen::Matrix3d info = cov_world.inverse();
  // The reference implementation's form, without R around the rotation term.
  const Eigen::Matrix3d sk = vmpp::skew<double>(p_body);
  const Eigen::Matrix3d cov_ref_bug = R * cov_body * R.transpose() +
                                      sk * cov_pose.topLeftCorner<3, 3>() * sk.transpose() +
                                      cov_pose.bottomRightCorner<3, 3>();
  const Eigen::Matrix3d info_bug = cov_ref_bug.inverse();

  const int trials = 20000;
  double nees = 0.0, nees_bug = 0.0;
  const Eigen::Vector3d mean = R * p_body + t;
  for (int i = 0; i < trials; ++i) {
    const Eigen::Matrix<double, 6, 1> xi = vmpp_test::sampleGaussian<6>(rng, cov_pose);
    const Eigen::Vector3d dtheta = xi.head<3>();
    const Eigen::Matrix3d Rp = R * Eigen::AngleAxisd(dtheta.norm(), dtheta.normalized()).toRotationMatrix();
    const Eigen::Vector3d pb = p_body + vmpp_test::sampleGaussian<3>(rng, cov_body);
    const Eigen::Vector3d e = Rp * pb + t + xi.tail<3>() - mean;
    nees += e.dot(info * e);
    nees_bug += e.dot(info_bug * e);
  }
  nees /= trials;
  nees_bug /= trials;
  INFO("mean NEES " << nees << ", without the outer R " << nees_bug);
  const auto band = chi2MeanBand95(3, trials);
  CHECK(band.contains(nees));
  CHECK_FALSE(band.contains(nees_bug));  // the test can tell the reference code's error apart

  // The two-block overload is the same formula with independent rotation and translation.
  Eigen::Matrix<double, 6, 6> block = cov_pose;
  block.topRightCorner<3, 3>().setZero();
  block.bottomLeftCorner<3, 3>().setZero();
  const Eigen::Matrix3d c2 = vmpp::PointNoiseModeld::worldCovariance(
      R, p_body, cov_body, Eigen::Matrix3d(block.topLeftCorner<3, 3>()), Eigen::Matrix3d(block.bottomRightCorner<3, 3>()));
  CHECK(relativeError(c2, vmpp::PointNoiseModeld::worldCovariance(R, p_body, cov_body, block)) < 1e-14);
}

TEST_CASE("invalid noise settings throw naming the field", "[noise][settings]") {
  vmpp::PointNoiseSettings<double> s;
  s.range_stddev_m = -1.0;
  CHECK_THROWS_WITH(vmpp::PointNoiseModeld(s), Catch::Contains("range_stddev_m"));
  s = {};
  s.bearing_stddev_rad = std::nan("");
  CHECK_THROWS_WITH(vmpp::PointNoiseModeld(s), Catch::Contains("bearing_stddev_rad"));
  s = {};
  s.min_range_m = 0.0;
  CHECK_THROWS_WITH(vmpp::PointNoiseModeld(s), Catch::Contains("min_range_m"));
  s = {};
  CHECK_NOTHROW(vmpp::PointNoiseModeld(s));
}
