// A random rigid transform for the example tests: a rotation of up to max_angle_rad about a random
// axis and a translation of up to max_m along each axis, drawn from `rng` (fixed seeds in the tests).
#pragma once

#include <cmath>
#include <random>

#include <Eigen/Geometry>

#include <vmpp/core/so3.hpp>

namespace vmpp_test {

inline Eigen::Isometry3d randomPose(std::mt19937& rng, double max_angle_rad, double max_m) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
  T.linear() = vmpp::so3Exp<double>(max_angle_rad * std::abs(u(rng)) * axis);
  T.translation() = max_m * Eigen::Vector3d(u(rng), u(rng), u(rng));
  return T;
}

}  // namespace vmpp_test
