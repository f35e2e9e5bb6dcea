// vmpp examples — how many bytes a seekable stream has left, so that a reader can check the sizes a
// header declares against the body before it allocates for them.
#pragma once

#include <cstddef>
#include <istream>
#include <limits>

namespace vmpp_examples {

/// Bytes from the read position to the end of `in`, which is left where it was: 0 once a read has
/// met the end (tellg() fails then), the largest std::size_t when the stream cannot seek (the
/// caller's reads then find a short body).
inline std::size_t remainingBytes(std::istream& in) {
  if (in.eof()) return 0;
  const std::streampos here = in.tellg();
  if (here == std::streampos(-1)) return std::numeric_limits<std::size_t>::max();
  in.seekg(0, std::ios::end);
  const std::streampos end = in.tellg();
  in.seekg(here);
  if (end == std::streampos(-1) || end < here) return std::numeric_limits<std::size_t>::max();
  return static_cast<std::size_t>(end - here);
}

}  // namespace vmpp_examples
