// vmpp examples — PCD point cloud reader (DATA ascii, binary and binary_compressed): the x, y, z
// fields, any numeric type. binary_compressed is PCL's layout: uint32 compressed size, uint32
// uncompressed size, then an LZF stream whose decompressed bytes hold each field for all points in
// turn (column-major). Errors throw std::runtime_error("<path>: <problem>"); nothing is returned
// partially.
#pragma once

#include <cstdint>
#include <cstring>
#include <fstream>
#include <istream>
#include <iterator>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "datasets/stream_bytes.hpp"

namespace vmpp_examples {

// GCC 12 reports -Wstringop-overflow on the copy loop below once a caller's constant buffer sizes are
// propagated into the vectorised loop, although every copy is bounds-checked first (any rewrite of
// the loop, by index, pointer or memcpy, draws the same false report).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wstringop-overflow"
#endif
/// LZF decompression (the format of liblzf, used by PCL's binary_compressed) with bounds checks:
/// returns false on a corrupt stream or an output that does not come out exactly `out.size()`.
inline bool lzfDecompress(const unsigned char* in, std::size_t in_len, std::vector<unsigned char>& out) {
  std::size_t ip = 0, op = 0;
  while (ip < in_len) {
    const unsigned ctrl = in[ip++];
    if (ctrl < 32) {  // literal run of ctrl + 1 bytes
      const std::size_t len = ctrl + 1;
      if (ip + len > in_len || op + len > out.size()) return false;
      std::memcpy(out.data() + op, in + ip, len);
      ip += len;
      op += len;
    } else {  // back reference
      std::size_t len = ctrl >> 5;
      if (len == 7) {
        if (ip >= in_len) return false;
        len += in[ip++];
      }
      if (ip >= in_len) return false;
      const std::size_t back = ((ctrl & 0x1fu) << 8) + in[ip++] + 1;
      len += 2;
      if (back > op || op + len > out.size()) return false;
      // Byte by byte: the reference may overlap the output (a repeating pattern).
      const std::size_t from = op - back;
      for (std::size_t i = 0; i < len; ++i) out[op + i] = out[from + i];
      op += len;
    }
  }
  return op == out.size();
}
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

namespace detail {
inline double pcdDecode(char type, int size, const unsigned char* p) {
  auto as = [&](auto v) {
    std::memcpy(&v, p, sizeof(v));
    return static_cast<double>(v);
  };
  if (type == 'F') return size == 8 ? as(double{}) : as(float{});
  if (type == 'I')
    return size == 1 ? as(std::int8_t{}) : size == 2 ? as(std::int16_t{}) : size == 4 ? as(std::int32_t{}) : as(std::int64_t{});
  return size == 1 ? as(std::uint8_t{}) : size == 2 ? as(std::uint16_t{}) : size == 4 ? as(std::uint32_t{}) : as(std::uint64_t{});
}
}  // namespace detail

/// Reads the x, y, z fields of a PCD stream (any VERSION 0.7 style header); `name` (the file)
/// begins every error message.
inline std::vector<Eigen::Vector3f> readPcd(std::istream& in, const std::string& name) {
  auto fail = [&](const std::string& why) -> void { throw std::runtime_error(name + ": " + why); };
  std::vector<std::string> fields;
  std::vector<int> sizes, counts;
  std::vector<char> types;
  long long points = -1, width = -1, height = 1;
  std::string data, line;
  while (data.empty() && std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key == "FIELDS") {
      for (std::string f; ls >> f;) fields.push_back(f);
    } else if (key == "SIZE") {
      for (int v; ls >> v;) sizes.push_back(v);
    } else if (key == "TYPE") {
      for (std::string t; ls >> t;) types.push_back(t.empty() ? '?' : t[0]);
    } else if (key == "COUNT") {
      for (int v; ls >> v;) counts.push_back(v);
    } else if (key == "WIDTH") {
      ls >> width;
    } else if (key == "HEIGHT") {
      ls >> height;
    } else if (key == "POINTS") {
      ls >> points;
    } else if (key == "DATA") {
      ls >> data;
      if (data.empty()) fail("DATA line without a format");
    } else if (key != "VERSION" && key != "VIEWPOINT") {
      fail("unknown header line '" + line + "'");
    }
  }
  if (data.empty()) fail("header has no DATA line");
  if (fields.empty()) fail("header has no FIELDS");
  if (counts.empty()) counts.assign(fields.size(), 1);
  if (sizes.size() != fields.size() || types.size() != fields.size() || counts.size() != fields.size())
    fail("FIELDS, SIZE, TYPE and COUNT disagree in length");
  if (points < 0) {
    if (width < 0 || height < 0) fail("header gives neither POINTS nor WIDTH and HEIGHT >= 0");
    if (height != 0 && width > std::numeric_limits<long long>::max() / height)
      fail("WIDTH x HEIGHT is too large");
    points = width * height;
  }
  const auto n = static_cast<std::size_t>(points);
  // The body's size, to check what the header declares before anything is allocated for it.
  const std::size_t body_bytes = remainingBytes(in);
  int fx = -1, fy = -1, fz = -1;
  std::vector<std::size_t> offset(fields.size());
  std::size_t row = 0;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    if (types[i] != 'F' && types[i] != 'I' && types[i] != 'U') fail("unknown TYPE '" + std::string(1, types[i]) + "'");
    if (sizes[i] != 1 && sizes[i] != 2 && sizes[i] != 4 && sizes[i] != 8) fail("unsupported SIZE " + std::to_string(sizes[i]));
    if (types[i] == 'F' && sizes[i] != 4 && sizes[i] != 8)
      fail("field '" + fields[i] + "': TYPE F needs SIZE 4 or 8, not " + std::to_string(sizes[i]));
    if (counts[i] < 1) fail("COUNT must be >= 1");
    if (fields[i] == "x") fx = int(i);
    if (fields[i] == "y") fy = int(i);
    if (fields[i] == "z") fz = int(i);
    offset[i] = row;
    row += std::size_t(sizes[i]) * std::size_t(counts[i]);
  }
  if (fx < 0 || fy < 0 || fz < 0) fail("FIELDS lack x, y or z");
  std::vector<Eigen::Vector3f> pts;
  const int idx[3] = {fx, fy, fz};
  const auto truncated = [&](std::size_t bytes_needed_per_point) {
    fail("truncated body: " + std::to_string(body_bytes) + " bytes for " + std::to_string(n) + " points of " +
         std::to_string(bytes_needed_per_point) + (data == "ascii" ? " or more" : "") + " bytes");
  };

  if (data == "ascii") {
    // Values per line: the sum of the counts; x, y, z are the first element of their fields.
    std::vector<std::size_t> first(fields.size());
    std::size_t per_line = 0;
    for (std::size_t i = 0; i < fields.size(); ++i) {
      first[i] = per_line;
      per_line += std::size_t(counts[i]);
    }
    // A value takes a digit and a separator at the least.
    if (n > 0 && n - 1 > body_bytes / (2 * per_line)) truncated(2 * per_line);
    pts.reserve(n);
    for (std::size_t i = 0; i < n; ++i) {
      if (!std::getline(in, line)) fail("truncated body: " + std::to_string(i) + " of " + std::to_string(n) + " points");
      std::istringstream ls(line);
      std::vector<double> v;
      for (std::string tok; ls >> tok;) v.push_back(tok == "nan" ? std::nan("") : std::strtod(tok.c_str(), nullptr));
      if (v.size() < per_line) fail("point " + std::to_string(i) + " has " + std::to_string(v.size()) + " values, expected " + std::to_string(per_line));
      pts.emplace_back(float(v[first[std::size_t(fx)]]), float(v[first[std::size_t(fy)]]), float(v[first[std::size_t(fz)]]));
    }
    return pts;
  }
  if (data == "binary") {
    if (n > body_bytes / row) truncated(row);
    pts.reserve(n);
    std::vector<unsigned char> body(row * n);
    in.read(reinterpret_cast<char*>(body.data()), std::streamsize(body.size()));
    if (std::size_t(in.gcount()) != body.size())
      fail("truncated body: " + std::to_string(in.gcount()) + " of " + std::to_string(body.size()) + " bytes");
    for (std::size_t i = 0; i < n; ++i) {
      Eigen::Vector3f p;
      for (int a = 0; a < 3; ++a) {
        const auto f = std::size_t(idx[a]);
        p(a) = float(detail::pcdDecode(types[f], sizes[f], body.data() + i * row + offset[f]));
      }
      pts.push_back(p);
    }
    return pts;
  }
  if (data == "binary_compressed") {
    std::uint32_t sizes_hdr[2];
    in.read(reinterpret_cast<char*>(sizes_hdr), sizeof(sizes_hdr));
    if (in.gcount() != std::streamsize(sizeof(sizes_hdr))) fail("truncated body: no compressed-size header");
    const std::uint32_t compressed = sizes_hdr[0], uncompressed = sizes_hdr[1];
    if (n > std::numeric_limits<std::uint32_t>::max() / row || uncompressed != row * n)
      fail("compressed body decompresses to " + std::to_string(uncompressed) + " bytes, the header implies " +
           std::to_string(n) + " points of " + std::to_string(row) + " bytes");
    if (compressed > body_bytes - sizeof(sizes_hdr))
      fail("truncated body: " + std::to_string(body_bytes - sizeof(sizes_hdr)) + " of " + std::to_string(compressed) +
           " compressed bytes");
    // An LZF back reference of 3 bytes gives at most 264: no stream expands more than 88 times.
    if (uncompressed / 88 > compressed)
      fail("corrupt compressed body: " + std::to_string(compressed) + " bytes cannot decompress to " +
           std::to_string(uncompressed));
    pts.reserve(n);
    std::vector<unsigned char> packed(compressed);
    in.read(reinterpret_cast<char*>(packed.data()), std::streamsize(compressed));
    if (std::size_t(in.gcount()) != compressed)
      fail("truncated body: " + std::to_string(in.gcount()) + " of " + std::to_string(compressed) + " compressed bytes");
    std::vector<unsigned char> body(uncompressed);
    if (!lzfDecompress(packed.data(), packed.size(), body)) fail("corrupt compressed body (LZF stream)");
    // Column-major: field f occupies n·size·count bytes starting at n·(its row offset).
    for (std::size_t i = 0; i < n; ++i) {
      Eigen::Vector3f p;
      for (int a = 0; a < 3; ++a) {
        const auto f = std::size_t(idx[a]);
        const std::size_t stride = std::size_t(sizes[f]) * std::size_t(counts[f]);
        p(a) = float(detail::pcdDecode(types[f], sizes[f], body.data() + n * offset[f] + i * stride));
      }
      pts.push_back(p);
    }
    return pts;
  }
  fail("unsupported DATA '" + data + "'");
  return pts;
}

/// Reads the x, y, z fields of a PCD file (any VERSION 0.7 style header).
inline std::vector<Eigen::Vector3f> readPcd(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open file");
  return readPcd(in, path);
}

}  // namespace vmpp_examples
