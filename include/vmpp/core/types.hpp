// SPDX-License-Identifier: BSD-3-Clause
// vmpp — scalar aliases, the main-axis type, small geometric helpers and the VMPP_ALWAYS_INLINE
// attribute, shared by every header.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>

#include <Eigen/Core>

/// Forces inlining of a small hot function where the compiler's heuristics would call it and the
/// call itself is the cost (e.g. a small struct returned through the stack). Plain `inline` on
/// compilers without the attribute.
#if defined(__GNUC__) || defined(__clang__)
#define VMPP_ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define VMPP_ALWAYS_INLINE inline
#endif

namespace vmpp {

template <typename Scalar>
using Vec3 = Eigen::Matrix<Scalar, 3, 1>;
template <typename Scalar>
using Vec4 = Eigen::Matrix<Scalar, 4, 1>;
template <typename Scalar>
using Mat3 = Eigen::Matrix<Scalar, 3, 3>;
template <typename Scalar>
using Mat4 = Eigen::Matrix<Scalar, 4, 4>;
template <typename Scalar>
using Mat6 = Eigen::Matrix<Scalar, 6, 6>;

/// Main axis of a 3-DOF plane (DESIGN §3): the world axis along which the plane is written as a
/// height field, w = -(a·u + b·v + δ).
enum class Axis : std::uint8_t { X = 0, Y = 1, Z = 2 };

/// Indices of the plane coordinates (u, v, w) in xyz for a main axis k:
/// z → (x, y, z), y → (x, z, y), x → (y, z, x). w is always the main axis.
constexpr std::array<int, 3> uvwIndices(Axis k) noexcept {
  switch (k) {
    case Axis::X:
      return {1, 2, 0};
    case Axis::Y:
      return {0, 2, 1};
    case Axis::Z:
    default:
      return {0, 1, 2};
  }
}

/// Axis of the largest-magnitude component of v (ties go to the later axis, so z wins a tie).
template <typename Derived>
Axis dominantAxis(const Eigen::MatrixBase<Derived>& v) {
  const auto ax = std::abs(v(0));
  const auto ay = std::abs(v(1));
  const auto az = std::abs(v(2));
  if (az >= ax && az >= ay) return Axis::Z;
  if (ay >= ax) return Axis::Y;
  return Axis::X;
}

/// The 3x3 permutation matrix P with (u, v, w) = P·(x, y, z) for main axis k.
template <typename Scalar>
Mat3<Scalar> uvwPermutation(Axis k) {
  const auto idx = uvwIndices(k);
  Mat3<Scalar> P = Mat3<Scalar>::Zero();
  for (int r = 0; r < 3; ++r) P(r, idx[static_cast<std::size_t>(r)]) = Scalar(1);
  return P;
}

/// [v]×, the cross-product matrix: skew(v)·x = v × x.
template <typename Scalar>
Mat3<Scalar> skew(const Vec3<Scalar>& v) {
  Mat3<Scalar> S;
  S << Scalar(0), -v.z(), v.y(), v.z(), Scalar(0), -v.x(), -v.y(), v.x(), Scalar(0);
  return S;
}

/// aᵀ C a for a 3x3 C (symmetric or not) and a = (a0, a1, a2), in scalar arithmetic: on the hot
/// paths (residual variances) this beats Eigen's mixed scalar/packet evaluation of a 1x3·3x3·3x1
/// product, whose stores and wider loads do not forward.
template <typename Scalar>
Scalar quadraticForm(const Mat3<Scalar>& C, Scalar a0, Scalar a1, Scalar a2) {
  return a0 * a0 * C(0, 0) + a1 * a1 * C(1, 1) + a2 * a2 * C(2, 2) + a0 * a1 * (C(0, 1) + C(1, 0)) +
         a0 * a2 * (C(0, 2) + C(2, 0)) + a1 * a2 * (C(1, 2) + C(2, 1));
}

namespace detail {

/// Starts loading the cache line at p (a hint; no effect on results). A no-op on compilers
/// without the builtin.
inline void prefetchRead(const void* p) noexcept {
#if defined(__GNUC__) || defined(__clang__)
  __builtin_prefetch(p);
#else
  (void)p;
#endif
}

/// Largest magnitude accepted for a coordinate relative to an accumulator anchor and for a
/// covariance entry: max^(1/4), so that products p²·Σ stay far from overflow even summed over
/// billions of points (float: 1.4e9, double: 1.3e77).
template <typename Scalar>
Scalar maxMagnitude() {
  return std::sqrt(std::sqrt(std::numeric_limits<Scalar>::max()));
}

}  // namespace detail
}  // namespace vmpp
