// PLY reader: ascii, binary little/big endian, mixed types, and bad files that must name the file
// and the problem.
#include <catch2/catch.hpp>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "datasets/ply_reader.hpp"
#include "examples/scratch.hpp"

namespace {
using vmpp_test::scratch;

void writeFile(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

template <typename T>
std::string raw(T v, bool big) {
  std::string s(sizeof(T), '\0');
  std::memcpy(&s[0], &v, sizeof(T));
  if (big) std::reverse(s.begin(), s.end());
  return s;
}
}  // namespace

TEST_CASE("PLY: ascii and binary files give the same points", "[ply]") {
  const std::string header_tail = "element vertex 2\nproperty float x\nproperty double y\nproperty uchar flag\n"
                                  "property float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n";
  writeFile(scratch("a.ply"), "ply\nformat ascii 1.0\ncomment test\n" + header_tail + "1 2 7 3\n-4.5 5 0 6.25\n");
  for (const bool big : {false, true}) {
    std::string body;
    body += raw(1.0f, big) + raw(2.0, big) + std::string(1, '\x07') + raw(3.0f, big);
    body += raw(-4.5f, big) + raw(5.0, big) + std::string(1, '\x00') + raw(6.25f, big);
    writeFile(scratch(big ? "be.ply" : "le.ply"),
              std::string("ply\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") + " 1.0\n" +
                  header_tail + body);
  }
  for (const char* f : {"a.ply", "le.ply", "be.ply"}) {
    INFO(f);
    const auto pts = vmpp_examples::readPly(scratch(f));
    REQUIRE(pts.size() == 2);
    CHECK(pts[0] == Eigen::Vector3f(1, 2, 3));
    CHECK(pts[1] == Eigen::Vector3f(-4.5f, 5, 6.25f));
  }
}

TEST_CASE("PLY: bad files give an error naming the file and the problem", "[ply][bad_input]") {
  CHECK_THROWS_WITH(vmpp_examples::readPly(scratch("missing.ply")), Catch::Contains("missing.ply") && Catch::Contains("cannot open"));
  writeFile(scratch("nomagic.ply"), "plx\nformat ascii 1.0\nend_header\n");
  CHECK_THROWS_WITH(vmpp_examples::readPly(scratch("nomagic.ply")), Catch::Contains("nomagic.ply") && Catch::Contains("magic"));
  writeFile(scratch("noend.ply"), "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n");
  CHECK_THROWS_WITH(vmpp_examples::readPly(scratch("noend.ply")), Catch::Contains("end_header"));
  writeFile(scratch("noz.ply"), "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n");
  CHECK_THROWS_WITH(vmpp_examples::readPly(scratch("noz.ply")), Catch::Contains("x, y or z"));
  writeFile(scratch("type.ply"), "ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n");
  CHECK_THROWS_WITH(vmpp_examples::readPly(scratch("type.ply")), Catch::Contains("float128"));
  writeFile(scratch("trunc.ply"), "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                                  "property float y\nproperty float z\nend_header\n" + std::string(20, '\0'));
  CHECK_THROWS_WITH(vmpp_examples::readPly(scratch("trunc.ply")), Catch::Contains("trunc.ply") && Catch::Contains("truncated"));
  writeFile(scratch("fmt.ply"), "ply\nformat binary_middle_endian 1.0\nelement vertex 0\nend_header\n");
  CHECK_THROWS_WITH(vmpp_examples::readPly(scratch("fmt.ply")), Catch::Contains("unsupported format"));
}

TEST_CASE("PLY: element counts are checked against the body before anything is allocated", "[ply][bad_input]") {
  // Found by tests/fuzz/fuzz_readers.cpp: a count of 4·10¹⁶ vertices was reserved at once.
  const auto fails = [](const std::string& bytes, const std::string& expect) {
    std::istringstream in(bytes, std::ios::binary);
    CHECK_THROWS_WITH(vmpp_examples::readPly(in, "mem.ply"), Catch::Contains("mem.ply") && Catch::Contains(expect));
  };
  const std::string xyz = "property float x\nproperty float y\nproperty float z\n";
  for (const char* format : {"binary_little_endian", "ascii"}) {
    INFO(format);
    const std::string head = std::string("ply\nformat ") + format + " 1.0\nelement vertex 41333333333333333\n" + xyz;
    fails(head + "end_header", "truncated body: 0 bytes");  // nothing after the header, not even its newline
    fails(head + "end_header\n" + std::string(24, '\0'), "truncated body: 24 bytes");
  }
  // An element before the vertices that the body cannot hold.
  fails("ply\nformat binary_little_endian 1.0\nelement camera 1000000000000\nproperty double k\nelement vertex 1\n" + xyz +
            "end_header\n" + std::string(12, '\0'),
        "element 'camera' needs more than");
}

TEST_CASE("PLY: a stream reads as the file does", "[ply]") {
  const std::string bytes = "ply\nformat binary_little_endian 1.0\nelement vertex 2\n"
                            "property float x\nproperty float y\nproperty float z\nend_header\n" +
                            raw(1.5f, false) + raw(-2.0f, false) + raw(3.0f, false) + raw(4.0f, false) +
                            raw(5.0f, false) + raw(6.25f, false);
  writeFile(scratch("stream.ply"), bytes);
  std::istringstream in(bytes, std::ios::binary);
  const auto from_stream = vmpp_examples::readPly(in, "mem.ply");
  REQUIRE(from_stream.size() == 2);
  CHECK(from_stream == vmpp_examples::readPly(scratch("stream.ply")));
  CHECK(from_stream[1] == Eigen::Vector3f(4, 5, 6.25f));
}
