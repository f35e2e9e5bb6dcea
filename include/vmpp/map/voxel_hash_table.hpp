// SPDX-License-Identifier: BSD-3-Clause
// vmpp — open-addressing hash table from VoxelKey to a 32-bit index: one cache line per lookup
// instead of std::unordered_map's bucket array plus a separately allocated node.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <utility>
#include <vector>

#include "vmpp/map/voxel_key.hpp"

namespace vmpp {

/// VoxelKey → std::uint32_t with linear probing in a power-of-two slot array of 16-byte slots,
/// load factor at most 1/2, and backward-shift deletion (no tombstones, so lookups stay short after
/// erasures). Values must not be kEmpty. const members may run concurrently; writes may not.
class VoxelHashTable {
 public:
  static constexpr std::uint32_t kEmpty = std::numeric_limits<std::uint32_t>::max();

  VoxelHashTable() = default;

  std::size_t size() const noexcept { return size_; }
  bool empty() const noexcept { return size_ == 0; }
  std::size_t capacity() const noexcept { return slots_.size(); }
  std::size_t bytesHeld() const noexcept { return slots_.capacity() * sizeof(Slot); }

  /// The value stored for key, or kEmpty.
  std::uint32_t find(const VoxelKey& key) const noexcept {
    if (slots_.empty()) return kEmpty;
    for (std::size_t i = home(key);; i = (i + 1) & mask_) {
      const Slot& s = slots_[i];
      if (s.value == kEmpty) return kEmpty;
      if (s.key == key) return s.value;
    }
  }

  /// Hint that find(key) follows soon: starts loading the key's home slot. No effect on results.
  void prefetch(const VoxelKey& key) const noexcept {
    if (!slots_.empty()) detail::prefetchRead(&slots_[home(key)]);
  }

  /// Inserts key → value if key is absent; returns the stored value and whether it was inserted.
  std::pair<std::uint32_t, bool> insert(const VoxelKey& key, std::uint32_t value) {
    if (value == kEmpty) throw std::invalid_argument("vmpp::VoxelHashTable: value kEmpty is reserved");
    if (2 * (size_ + 1) > slots_.size()) grow();
    for (std::size_t i = home(key);; i = (i + 1) & mask_) {
      Slot& s = slots_[i];
      if (s.value == kEmpty) {
        s.key = key;
        s.value = value;
        ++size_;
        return {value, true};
      }
      if (s.key == key) return {s.value, false};
    }
  }

  /// Removes key; returns whether it was present. Later entries of the probe run shift back.
  bool erase(const VoxelKey& key) noexcept {
    if (slots_.empty()) return false;
    std::size_t i = home(key);
    for (;; i = (i + 1) & mask_) {
      if (slots_[i].value == kEmpty) return false;
      if (slots_[i].key == key) break;
    }
    // Backward shift: move each following entry into the hole if its home does not lie
    // cyclically in (hole, j].
    std::size_t hole = i;
    for (std::size_t j = (i + 1) & mask_; slots_[j].value != kEmpty; j = (j + 1) & mask_) {
      const std::size_t h = home(slots_[j].key);
      const bool home_in_range = hole <= j ? (hole < h && h <= j) : (hole < h || h <= j);
      if (!home_in_range) {
        slots_[hole] = slots_[j];
        hole = j;
      }
    }
    slots_[hole].value = kEmpty;
    --size_;
    return true;
  }

  /// Calls f(key, value) for every entry, in slot order.
  template <typename F>
  void forEach(F&& f) const {
    for (const Slot& s : slots_)
      if (s.value != kEmpty) f(s.key, s.value);
  }

  /// Makes room for n entries without growing (capacity: the power of two ≥ 2n).
  void reserve(std::size_t n) {
    const std::size_t cap = slotsFor(n);
    if (cap <= slots_.size()) return;
    std::vector<Slot> old;
    old.swap(slots_);
    slots_.assign(cap, Slot{});
    mask_ = cap - 1;
    size_ = 0;
    for (const Slot& s : old)
      if (s.value != kEmpty) insert(s.key, s.value);
  }

  /// The bytes reserve(n) holds: what bytesHeld() reports after it, for a table not larger before.
  static std::size_t bytesToReserve(std::size_t n) noexcept { return slotsFor(n) * sizeof(Slot); }

  /// Removes every entry, keeping the capacity.
  void reset() noexcept {
    for (Slot& s : slots_) s = Slot{};
    size_ = 0;
  }

  void clear() {
    slots_.clear();
    slots_.shrink_to_fit();
    size_ = 0;
    mask_ = 0;
  }

 private:
  static std::size_t slotsFor(std::size_t n) noexcept {
    std::size_t cap = 16;
    while (cap < 2 * n) cap *= 2;
    return cap;
  }
  struct Slot {
    VoxelKey key;
    std::uint32_t value = kEmpty;
  };
  static_assert(sizeof(Slot) == 16, "a slot is four 32-bit words");

  std::size_t home(const VoxelKey& key) const noexcept { return VoxelKeyHash()(key) & mask_; }

  void grow() {
    std::vector<Slot> old;
    old.swap(slots_);
    const std::size_t cap = old.empty() ? 16 : 2 * old.size();
    slots_.assign(cap, Slot{});
    mask_ = cap - 1;
    size_ = 0;
    for (const Slot& s : old)
      if (s.value != kEmpty) insert(s.key, s.value);
  }

  std::vector<Slot> slots_;
  std::size_t size_ = 0;
  std::size_t mask_ = 0;
};

}  // namespace vmpp
