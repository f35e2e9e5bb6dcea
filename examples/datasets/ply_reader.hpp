// vmpp examples — PLY point cloud reader (ascii, binary_little_endian, binary_big_endian): the x, y,
// z properties of the vertex element, any scalar type. Errors throw std::runtime_error naming the
// file and the problem; nothing is returned partially.
#pragma once

#include <cstdint>
#include <cstring>
#include <fstream>
#include <istream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "datasets/stream_bytes.hpp"

namespace vmpp_examples {

namespace detail {

inline int plyTypeSize(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  return 0;
}

/// Decodes one binary scalar of PLY type `t` at `p` (host little-endian; `swap` for big-endian files).
inline double plyDecode(const std::string& t, const unsigned char* p, bool swap) {
  unsigned char b[8];
  const int n = plyTypeSize(t);
  for (int i = 0; i < n; ++i) b[i] = swap ? p[n - 1 - i] : p[i];
  auto as = [&](auto v) {
    std::memcpy(&v, b, sizeof(v));
    return static_cast<double>(v);
  };
  if (t == "char" || t == "int8") return as(std::int8_t{});
  if (t == "uchar" || t == "uint8") return as(std::uint8_t{});
  if (t == "short" || t == "int16") return as(std::int16_t{});
  if (t == "ushort" || t == "uint16") return as(std::uint16_t{});
  if (t == "int" || t == "int32") return as(std::int32_t{});
  if (t == "uint" || t == "uint32") return as(std::uint32_t{});
  if (t == "float" || t == "float32") return as(float{});
  return as(double{});
}

}  // namespace detail

/// Reads the vertex positions of a PLY stream. Throws std::runtime_error("<name>: <problem>") for a
/// malformed header, a vertex element without x/y/z, list properties in or before the vertex
/// element of a binary file, or a truncated body.
inline std::vector<Eigen::Vector3f> readPly(std::istream& in, const std::string& name) {
  auto fail = [&](const std::string& why) -> void { throw std::runtime_error(name + ": " + why); };
  std::string line;
  if (!std::getline(in, line) || line.substr(0, 3) != "ply") fail("not a PLY file (no 'ply' magic line)");
  std::string format;
  struct Property {
    std::string type, name;
    bool list = false;
  };
  struct Element {
    std::string name;
    std::size_t count = 0;
    std::vector<Property> props;
  };
  std::vector<Element> elements;
  bool header_done = false;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string word;
    ls >> word;
    if (word == "format") {
      ls >> format;
    } else if (word == "element") {
      Element e;
      long long count = -1;
      ls >> e.name >> count;
      if (!ls || count < 0) fail("malformed element line '" + line + "'");
      e.count = static_cast<std::size_t>(count);
      elements.push_back(e);
    } else if (word == "property") {
      if (elements.empty()) fail("property before any element");
      Property p;
      ls >> p.type;
      if (p.type == "list") {
        std::string count_type, item_type;
        ls >> count_type >> item_type >> p.name;
        p.list = true;
        p.type = item_type;
      } else {
        ls >> p.name;
        if (detail::plyTypeSize(p.type) == 0) fail("unknown property type '" + p.type + "'");
      }
      elements.back().props.push_back(p);
    } else if (word == "end_header") {
      header_done = true;
      break;
    }
  }
  if (!header_done) fail("header has no end_header");
  if (format != "ascii" && format != "binary_little_endian" && format != "binary_big_endian")
    fail("unsupported format '" + format + "'");
  std::size_t vi = elements.size();
  for (std::size_t i = 0; i < elements.size(); ++i)
    if (elements[i].name == "vertex") vi = i;
  if (vi == elements.size()) fail("no vertex element");
  const Element& ve = elements[vi];
  int ix = -1, iy = -1, iz = -1;
  for (std::size_t i = 0; i < ve.props.size(); ++i) {
    if (ve.props[i].name == "x") ix = int(i);
    if (ve.props[i].name == "y") iy = int(i);
    if (ve.props[i].name == "z") iz = int(i);
  }
  if (ix < 0 || iy < 0 || iz < 0) fail("vertex element lacks x, y or z");

  std::vector<Eigen::Vector3f> pts;
  // The body's size, to check the element counts against it before anything is allocated for them.
  const std::size_t body_bytes = remainingBytes(in);
  if (format == "ascii") {
    // A vertex line holds a value (a digit and a separator at the least) for each property.
    if (ve.count > 0 && ve.count - 1 > body_bytes / (2 * ve.props.size()))
      fail("truncated body: " + std::to_string(body_bytes) + " bytes for " + std::to_string(ve.count) + " vertices");
    pts.reserve(ve.count);
    // Skip the lines of elements before the vertex element.
    std::size_t skip = 0;
    for (std::size_t i = 0; i < vi; ++i) skip += elements[i].count;
    for (std::size_t i = 0; i < skip; ++i)
      if (!std::getline(in, line)) fail("truncated body (before the vertices)");
    for (std::size_t i = 0; i < ve.count; ++i) {
      if (!std::getline(in, line)) fail("truncated body: " + std::to_string(i) + " of " + std::to_string(ve.count) + " vertices");
      std::istringstream ls(line);
      std::vector<double> v;
      double x;
      while (ls >> x) v.push_back(x);
      if (v.size() < ve.props.size()) fail("vertex " + std::to_string(i) + " has too few values");
      pts.emplace_back(float(v[std::size_t(ix)]), float(v[std::size_t(iy)]), float(v[std::size_t(iz)]));
    }
    return pts;
  }
  const bool swap = format == "binary_big_endian";
  for (std::size_t i = 0; i <= vi; ++i)
    for (const auto& p : elements[i].props)
      if (p.list) fail("list property '" + p.name + "' in or before the vertex element is not supported in binary files");
  std::size_t left = body_bytes;  // bytes after the elements skipped so far
  for (std::size_t i = 0; i < vi; ++i) {
    std::size_t row = 0;
    for (const auto& p : elements[i].props) row += std::size_t(detail::plyTypeSize(p.type));
    if (row > 0 && elements[i].count > left / row)
      fail("truncated body: element '" + elements[i].name + "' needs more than the file's " + std::to_string(body_bytes) + " bytes");
    left -= row * elements[i].count;
    in.seekg(static_cast<std::streamoff>(row * elements[i].count), std::ios::cur);
  }
  std::vector<std::size_t> offset(ve.props.size());
  std::size_t row = 0;
  for (std::size_t i = 0; i < ve.props.size(); ++i) {
    offset[i] = row;
    row += std::size_t(detail::plyTypeSize(ve.props[i].type));
  }
  if (ve.count > left / row)
    fail("truncated body: " + std::to_string(left) + " bytes for " + std::to_string(ve.count) + " vertices of " +
         std::to_string(row) + " bytes");
  pts.reserve(ve.count);
  std::vector<unsigned char> body(row * ve.count);
  in.read(reinterpret_cast<char*>(body.data()), static_cast<std::streamsize>(body.size()));
  if (static_cast<std::size_t>(in.gcount()) != body.size())
    fail("truncated body: " + std::to_string(in.gcount()) + " of " + std::to_string(body.size()) + " bytes");
  for (std::size_t i = 0; i < ve.count; ++i) {
    const unsigned char* r = body.data() + i * row;
    pts.emplace_back(float(detail::plyDecode(ve.props[std::size_t(ix)].type, r + offset[std::size_t(ix)], swap)),
                     float(detail::plyDecode(ve.props[std::size_t(iy)].type, r + offset[std::size_t(iy)], swap)),
                     float(detail::plyDecode(ve.props[std::size_t(iz)].type, r + offset[std::size_t(iz)], swap)));
  }
  return pts;
}

/// Reads the vertex positions of a PLY file; as readPly(stream), and "cannot open file" for a
/// missing one.
inline std::vector<Eigen::Vector3f> readPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open file");
  return readPly(in, path);
}

}  // namespace vmpp_examples
