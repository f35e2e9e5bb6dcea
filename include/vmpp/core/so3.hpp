// SPDX-License-Identifier: BSD-3-Clause
// vmpp — the SO(3) exponential and its right Jacobian, for applying the pose perturbation R·Exp(δθ)
// that the residual Jacobians use.
#pragma once

#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "vmpp/core/types.hpp"

namespace vmpp {

/// Exp(w) = rotation by |w| about w/|w| (Rodrigues); second order near 0.
template <typename Scalar>
Mat3<Scalar> so3Exp(const Vec3<Scalar>& w) {
  const Scalar a = w.norm();
  const Mat3<Scalar> W = skew<Scalar>(w);
  if (a < Scalar(1e-6)) return Mat3<Scalar>::Identity() + W + Scalar(0.5) * W * W;
  return Eigen::AngleAxis<Scalar>(a, w / a).toRotationMatrix();
}

/// Right Jacobian J_r(w): Exp(w + δ) ≈ Exp(w)·Exp(J_r(w)·δ).
template <typename Scalar>
Mat3<Scalar> so3RightJacobian(const Vec3<Scalar>& w) {
  const Scalar a = w.norm();
  const Mat3<Scalar> W = skew<Scalar>(w);
  if (a < Scalar(1e-6)) return Mat3<Scalar>::Identity() - Scalar(0.5) * W + W * W / Scalar(6);
  return Mat3<Scalar>::Identity() - (Scalar(1) - std::cos(a)) / (a * a) * W + (a - std::sin(a)) / (a * a * a) * W * W;
}

}  // namespace vmpp
