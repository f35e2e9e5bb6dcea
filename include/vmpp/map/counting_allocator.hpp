// SPDX-License-Identifier: BSD-3-Clause
// vmpp — an allocator that counts the bytes a container holds, so that memory figures are measured
// from the containers rather than estimated from their layout.
#pragma once

#include <cstddef>
#include <memory>
#include <type_traits>

namespace vmpp::detail {

/// std::allocator plus a running count of the bytes currently allocated, kept in a counter the
/// owner provides (it must outlive the container; all rebinds share it).
template <typename T>
class CountingAllocator {
 public:
  using value_type = T;
  // The counter belongs to the container's owner: it travels with the container.
  using propagate_on_container_move_assignment = std::true_type;
  using propagate_on_container_swap = std::true_type;

  explicit CountingAllocator(std::size_t* counter) noexcept : counter_(counter) {}
  template <typename U>
  CountingAllocator(const CountingAllocator<U>& other) noexcept : counter_(other.counter()) {}

  T* allocate(std::size_t n) {
    T* p = std::allocator<T>().allocate(n);
    *counter_ += n * sizeof(T);
    return p;
  }
  void deallocate(T* p, std::size_t n) noexcept {
    std::allocator<T>().deallocate(p, n);
    *counter_ -= n * sizeof(T);
  }

  std::size_t* counter() const noexcept { return counter_; }

  template <typename U>
  friend bool operator==(const CountingAllocator& a, const CountingAllocator<U>& b) noexcept {
    return a.counter() == b.counter();
  }
  template <typename U>
  friend bool operator!=(const CountingAllocator& a, const CountingAllocator<U>& b) noexcept {
    return !(a == b);
  }

 private:
  std::size_t* counter_;
};

}  // namespace vmpp::detail
