// SPDX-License-Identifier: BSD-3-Clause
// vmpp — how the map reads a point container: a traits hook, so any cloud type can be inserted
// without copying it into vmpp's own type (STYLE §4, as small_gicp's traits::Traits).
#pragma once

#include <cstddef>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "vmpp/core/types.hpp"

namespace vmpp {

/// Specialise for your own container type:
///
///   template <> struct vmpp::PointCloudTraits<MyCloud> {
///     static std::size_t size(const MyCloud& c);
///     template <typename Scalar> static vmpp::Vec3<Scalar> point(const MyCloud& c, std::size_t i);
///   };
///
/// Provided: std::vector of Eigen 3-vectors (float or double), Eigen 3×N matrices, and std::vector
/// of any struct with public x, y, z members (a PCL-like `struct { float x, y, z, intensity; }`).
template <typename Cloud, typename Enable = void>
struct PointCloudTraits;

namespace detail {
template <typename P, typename = void>
struct HasXyzMembers : std::false_type {};
template <typename P>
struct HasXyzMembers<P, std::void_t<decltype(std::declval<const P&>().x + std::declval<const P&>().y +
                                             std::declval<const P&>().z)>>
    : std::is_arithmetic<std::decay_t<decltype(std::declval<const P&>().x)>> {};
}  // namespace detail

template <typename S, int Options, typename Alloc>
struct PointCloudTraits<std::vector<Eigen::Matrix<S, 3, 1, Options, 3, 1>, Alloc>> {
  using Cloud = std::vector<Eigen::Matrix<S, 3, 1, Options, 3, 1>, Alloc>;
  static std::size_t size(const Cloud& c) { return c.size(); }
  template <typename Scalar>
  static Vec3<Scalar> point(const Cloud& c, std::size_t i) {
    return c[i].template cast<Scalar>();
  }
};

template <typename S, int Options, int MaxCols>
struct PointCloudTraits<Eigen::Matrix<S, 3, Eigen::Dynamic, Options, 3, MaxCols>> {
  using Cloud = Eigen::Matrix<S, 3, Eigen::Dynamic, Options, 3, MaxCols>;
  static std::size_t size(const Cloud& c) { return static_cast<std::size_t>(c.cols()); }
  template <typename Scalar>
  static Vec3<Scalar> point(const Cloud& c, std::size_t i) {
    return c.col(static_cast<Eigen::Index>(i)).template cast<Scalar>();
  }
};

template <typename P, typename Alloc>
struct PointCloudTraits<std::vector<P, Alloc>, std::enable_if_t<detail::HasXyzMembers<P>::value>> {
  using Cloud = std::vector<P, Alloc>;
  static std::size_t size(const Cloud& c) { return c.size(); }
  template <typename Scalar>
  static Vec3<Scalar> point(const Cloud& c, std::size_t i) {
    return Vec3<Scalar>(static_cast<Scalar>(c[i].x), static_cast<Scalar>(c[i].y), static_cast<Scalar>(c[i].z));
  }
};

}  // namespace vmpp
