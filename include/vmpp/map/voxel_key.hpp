// SPDX-License-Identifier: BSD-3-Clause
// vmpp — integer voxel coordinates of a point, and a named hasher for them (no std::hash
// specialisation: STYLE §10).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>

#include <Eigen/Core>

#include "vmpp/core/types.hpp"

namespace vmpp {

/// Integer coordinates of a cubic voxel: the voxel spans [key·size, (key + 1)·size) on each axis.
struct VoxelKey {
  std::int32_t x = 0;
  std::int32_t y = 0;
  std::int32_t z = 0;

  friend bool operator==(const VoxelKey& a, const VoxelKey& b) noexcept {
    return a.x == b.x && a.y == b.y && a.z == b.z;
  }
  friend bool operator!=(const VoxelKey& a, const VoxelKey& b) noexcept { return !(a == b); }

  /// Neighbour at integer offset (dx, dy, dz). The caller keeps offsets within range.
  VoxelKey offset(std::int32_t dx, std::int32_t dy, std::int32_t dz) const noexcept { return {x + dx, y + dy, z + dz}; }

  /// Centre of the voxel in world metres.
  template <typename Scalar>
  Vec3<Scalar> centre(Scalar voxel_size_m) const {
    return Vec3<Scalar>((static_cast<Scalar>(x) + Scalar(0.5)) * voxel_size_m,
                        (static_cast<Scalar>(y) + Scalar(0.5)) * voxel_size_m,
                        (static_cast<Scalar>(z) + Scalar(0.5)) * voxel_size_m);
  }
};

/// Largest |key component| produced by voxelKeyOf: one below the int32 limit, so that the offsets
/// of a 26-neighbourhood never overflow.
inline constexpr std::int32_t kMaxVoxelKeyComponent = 2147483646;

/// Key of the voxel holding p_world: floor(p / size) per axis. Exact at negative multiples of the
/// size (−1.0 m with 0.5 m voxels is key −2; the reference code's truncate-then-decrement gives −3).
/// Empty for non-finite coordinates or keys beyond ±kMaxVoxelKeyComponent.
template <typename Scalar>
VMPP_ALWAYS_INLINE std::optional<VoxelKey> voxelKeyOf(const Vec3<Scalar>& p_world, Scalar voxel_size_m) {
  // Plain scalars, no array of pointers into the key: the key stays in registers (an indexed
  // write-through forces it to memory and costs a store-forwarding stall on every query). Always
  // inlined for the same reason: returned from a call, the optional goes through the stack as three
  // 4-byte stores read back as two 8-byte loads, a store-forwarding stall in every caller (GCC 12:
  // 11 % of vmpp_lo's time on balm_dev was that return).
  const double size = static_cast<double>(voxel_size_m);
  const double qx = static_cast<double>(p_world.x()) / size;
  const double qy = static_cast<double>(p_world.y()) / size;
  const double qz = static_cast<double>(p_world.z()) / size;
  // floor(q) ∈ [−lim, lim] ⟺ −lim ≤ q < lim + 1; false for NaN. Tested before any conversion, so
  // every conversion below is in range; one test of all three (no short-circuit), so that the three
  // divisions overlap instead of waiting for each other's comparison.
  constexpr double lo = -static_cast<double>(kMaxVoxelKeyComponent);
  constexpr double hi = static_cast<double>(kMaxVoxelKeyComponent) + 1.0;
  const bool in_range = (qx >= lo) & (qx < hi) & (qy >= lo) & (qy < hi) & (qz >= lo) & (qz < hi);
  if (!in_range) return std::nullopt;
  // floor as truncation minus one below a negative non-integer: equal to std::floor for every q in
  // range, and a few instructions where std::floor without SSE4.1 (no -march) is a long sequence.
  const auto floorToKey = [](double q) {
    const auto t = static_cast<std::int32_t>(q);
    return static_cast<std::int32_t>(t - static_cast<std::int32_t>(q < static_cast<double>(t)));
  };
  return VoxelKey{floorToKey(qx), floorToKey(qy), floorToKey(qz)};
}

/// Hasher for VoxelKey, for std::unordered_map<VoxelKey, T, VoxelKeyHash> and similar tables.
/// Multiplies each component by a large odd constant and applies the splitmix64 finaliser, so that
/// neighbouring keys spread over all buckets (a plain xor of prime products clusters on grids).
struct VoxelKeyHash {
  std::size_t operator()(const VoxelKey& k) const noexcept {
    std::uint64_t h = static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.x)) * 0x9E3779B97F4A7C15ull;
    h ^= static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.y)) * 0xC2B2AE3D27D4EB4Full;
    h ^= static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.z)) * 0x165667B19E3779F9ull;
    h ^= h >> 30;
    h *= 0xBF58476D1CE4E5B9ull;
    h ^= h >> 27;
    h *= 0x94D049BB133111EBull;
    h ^= h >> 31;
    return static_cast<std::size_t>(h);
  }
};

}  // namespace vmpp
