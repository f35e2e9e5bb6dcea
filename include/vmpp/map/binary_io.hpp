// SPDX-License-Identifier: BSD-3-Clause
// vmpp — little helpers for the map's binary file format: a byte writer, a bounds-checked reader
// and the FNV-1a 64-bit checksum. Values are written in the machine's byte order, which the file
// header records (VoxelMap::save).
#pragma once

#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace vmpp {
namespace detail {

inline std::uint64_t fnv1a64(const char* data, std::size_t n) noexcept {
  std::uint64_t h = 1469598103934665603ull;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

class ByteWriter {
 public:
  template <typename T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable<T>::value, "plain values only");
    const char* p = reinterpret_cast<const char*>(&v);
    buf_.append(p, sizeof(T));
  }
  void putBytes(const char* p, std::size_t n) { buf_.append(p, n); }
  const std::string& bytes() const noexcept { return buf_; }
  std::string& bytes() noexcept { return buf_; }

 private:
  std::string buf_;
};

/// Reads from [data, data + size); every read past the end throws std::runtime_error with `what`.
class ByteReader {
 public:
  ByteReader(const char* data, std::size_t size, std::string what) : p_(data), end_(data + size), what_(std::move(what)) {}
  template <typename T>
  T get() {
    static_assert(std::is_trivially_copyable<T>::value, "plain values only");
    if (static_cast<std::size_t>(end_ - p_) < sizeof(T)) throw std::runtime_error(what_ + ": file is truncated");
    T v;
    std::memcpy(&v, p_, sizeof(T));
    p_ += sizeof(T);
    return v;
  }
  std::size_t remaining() const noexcept { return static_cast<std::size_t>(end_ - p_); }

 private:
  const char* p_;
  const char* end_;
  std::string what_;
};

}  // namespace detail
}  // namespace vmpp
