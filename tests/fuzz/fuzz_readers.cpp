// libFuzzer target over the examples' dataset readers: the PCD reader (ascii, binary and
// binary_compressed with its LZF decoder), the PLY reader (ascii and both binary byte orders), the
// KITTI pose reader and the LZF decoder on its own. The first byte picks the reader, the rest is the file. A reader may
// return points or throw std::runtime_error naming the problem; any other exception, a crash, a
// sanitizer report or an allocation beyond libFuzzer's limit (a header that asks for gigabytes
// before the body is read) is a failure.
#include <cstdint>
#include <cstdio>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "datasets/kitti.hpp"
#include "datasets/pcd_reader.hpp"
#include "datasets/ply_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::uint8_t which = data[0] % 4;
  const std::string file(reinterpret_cast<const char*>(data + 1), size - 1);
  try {
    if (which == 0) {
      std::istringstream in(file, std::ios::binary);
      (void)vmpp_examples::readPcd(in, "fuzz.pcd");
    } else if (which == 1) {
      std::istringstream in(file, std::ios::binary);
      (void)vmpp_examples::readPly(in, "fuzz.ply");
    } else if (which == 2) {
      std::istringstream in(file);
      for (const auto& T : vmpp_examples::readKittiPoses(in, "fuzz.txt"))
        if (!T.matrix().allFinite() || std::abs(T.linear().determinant() - 1.0) > 1e-6) {
          std::fprintf(stderr, "fuzz_readers: a pose that is not a rotation and a translation\n");
          std::abort();
        }
    } else if (file.size() >= 2) {
      // The output size from the first two bytes, the stream after them.
      std::vector<unsigned char> out(std::size_t(std::uint8_t(file[0])) << 8 | std::uint8_t(file[1]));
      (void)vmpp_examples::lzfDecompress(reinterpret_cast<const unsigned char*>(file.data()) + 2, file.size() - 2, out);
    }
  } catch (const std::runtime_error&) {
    // a clear rejection, naming the file
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz_readers: not a std::runtime_error: %s\n", e.what());
    std::abort();
  }
  return 0;
}
