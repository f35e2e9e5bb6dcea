// PCD reader: ascii, binary and binary_compressed give the same points; LZF back-references;
// malformed headers, truncated and corrupt bodies name the file and the problem.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "datasets/pcd_reader.hpp"
#include "examples/scratch.hpp"

namespace {
using vmpp_test::scratch;

/// A literal-only LZF stream: valid, if not small.
std::string lzfLiterals(const std::string& raw) {
  std::string out;
  for (std::size_t i = 0; i < raw.size(); i += 32) {
    const std::size_t len = std::min<std::size_t>(32, raw.size() - i);
    out.push_back(char(len - 1));
    out.append(raw, i, len);
  }
  return out;
}

template <typename T>
std::string bytesOf(T v) {
  return std::string(reinterpret_cast<const char*>(&v), sizeof(T));
}

const char* kHeader =
    "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb normal\nSIZE 4 4 8 4 4\n"
    "TYPE F F F U F\nCOUNT 1 1 1 1 3\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n";
const float kX[3] = {1.5f, -2.0f, 3.25f}, kY[3] = {0.0f, 4.0f, -1.0f};
const double kZ[3] = {10.0, 20.5, -30.0};
}  // namespace

TEST_CASE("PCD: ascii, binary and binary_compressed give the same points", "[pcd]") {
  std::string ascii = std::string(kHeader) + "DATA ascii\n";
  std::string rows, cols_x, cols_y, cols_z, cols_rgb, cols_n;
  for (int i = 0; i < 3; ++i) {
    ascii += std::to_string(kX[i]) + " " + std::to_string(kY[i]) + " " + std::to_string(kZ[i]) + " 7 0 0 1\n";
    rows += bytesOf(kX[i]) + bytesOf(kY[i]) + bytesOf(kZ[i]) + bytesOf(std::uint32_t(7)) + bytesOf(0.f) + bytesOf(0.f) + bytesOf(1.f);
    cols_x += bytesOf(kX[i]);
    cols_y += bytesOf(kY[i]);
    cols_z += bytesOf(kZ[i]);
    cols_rgb += bytesOf(std::uint32_t(7));
    cols_n += bytesOf(0.f) + bytesOf(0.f) + bytesOf(1.f);
  }
  const std::string cols = cols_x + cols_y + cols_z + cols_rgb + cols_n;
  const std::string packed = lzfLiterals(cols);
  std::ofstream(scratch("a.pcd"), std::ios::binary) << ascii;
  std::ofstream(scratch("b.pcd"), std::ios::binary) << std::string(kHeader) + "DATA binary\n" + rows;
  std::ofstream(scratch("c.pcd"), std::ios::binary)
      << std::string(kHeader) + "DATA binary_compressed\n" + bytesOf(std::uint32_t(packed.size())) +
             bytesOf(std::uint32_t(cols.size())) + packed;
  for (const char* f : {"a.pcd", "b.pcd", "c.pcd"}) {
    INFO(f);
    const auto pts = vmpp_examples::readPcd(scratch(f));
    REQUIRE(pts.size() == 3);
    for (int i = 0; i < 3; ++i) CHECK(pts[std::size_t(i)] == Eigen::Vector3f(kX[i], kY[i], float(kZ[i])));
  }
}

TEST_CASE("LZF back-references, including overlapping ones, and corrupt streams", "[pcd][lzf]") {
  // "AB" as a literal, then a back-reference of length 5 at distance 2: "ABABABA".
  const unsigned char stream[] = {0x01, 'A', 'B', (5 - 2) << 5, 0x01};
  std::vector<unsigned char> out(7);
  REQUIRE(vmpp_examples::lzfDecompress(stream, sizeof(stream), out));
  CHECK(std::string(out.begin(), out.end()) == "ABABABA");
  std::vector<unsigned char> wrong_size(8);
  CHECK_FALSE(vmpp_examples::lzfDecompress(stream, sizeof(stream), wrong_size));
  const unsigned char too_far[] = {0x00, 'A', (3 - 2) << 5, 0x05};  // distance 6 before any output
  std::vector<unsigned char> out2(4);
  CHECK_FALSE(vmpp_examples::lzfDecompress(too_far, sizeof(too_far), out2));
  const unsigned char short_literal[] = {0x05, 'A'};
  CHECK_FALSE(vmpp_examples::lzfDecompress(short_literal, sizeof(short_literal), out2));
}

TEST_CASE("PCD: bad files name the file and the problem", "[pcd][bad_input]") {
  const auto write = [](const std::string& name, const std::string& bytes) {
    std::ofstream(scratch(name), std::ios::binary) << bytes;
    return scratch(name);
  };
  CHECK_THROWS_WITH(vmpp_examples::readPcd(scratch("none.pcd")), Catch::Contains("none.pcd") && Catch::Contains("cannot open"));
  CHECK_THROWS_WITH(vmpp_examples::readPcd(write("nodata.pcd", "VERSION 0.7\nFIELDS x y z\n")), Catch::Contains("DATA"));
  CHECK_THROWS_WITH(vmpp_examples::readPcd(write("noz.pcd", "FIELDS x y\nSIZE 4 4\nTYPE F F\nPOINTS 1\nDATA ascii\n1 2\n")),
                    Catch::Contains("x, y or z"));
  CHECK_THROWS_WITH(vmpp_examples::readPcd(write("len.pcd", "FIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n")),
                    Catch::Contains("disagree"));
  CHECK_THROWS_WITH(vmpp_examples::readPcd(write("junk.pcd", "FIELDS x y z\nBOGUS 1\n")), Catch::Contains("unknown header line"));
  CHECK_THROWS_WITH(vmpp_examples::readPcd(write("fmt.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 0\nDATA zip\n")),
                    Catch::Contains("unsupported DATA"));
  const std::string hdr = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 2\n";
  CHECK_THROWS_WITH(vmpp_examples::readPcd(write("tb.pcd", hdr + "DATA binary\n" + std::string(13, '\0'))),
                    Catch::Contains("tb.pcd") && Catch::Contains("truncated"));
  CHECK_THROWS_WITH(vmpp_examples::readPcd(write("ta.pcd", hdr + "DATA ascii\n1 2 3\n")), Catch::Contains("truncated"));
  const std::string bad_lzf = std::string("\x00\x41\x3f\x05", 4);
  CHECK_THROWS_WITH(vmpp_examples::readPcd(write("corrupt.pcd", hdr + "DATA binary_compressed\n" + bytesOf(std::uint32_t(4)) +
                                                                    bytesOf(std::uint32_t(24)) + bad_lzf)),
                    Catch::Contains("corrupt compressed body"));
  CHECK_THROWS_WITH(vmpp_examples::readPcd(write("usize.pcd", hdr + "DATA binary_compressed\n" + bytesOf(std::uint32_t(4)) +
                                                                  bytesOf(std::uint32_t(99)) + bad_lzf)),
                    Catch::Contains("decompresses to 99 bytes"));
}

TEST_CASE("PCD: sizes a header declares are checked against the body before anything is allocated",
          "[pcd][bad_input]") {
  // Found by tests/fuzz/fuzz_readers.cpp: each of these allocated what the header said (up to
  // exabytes) or read past the body before the checks below.
  const auto fails = [](const std::string& bytes, const std::string& expect) {
    std::istringstream in(bytes, std::ios::binary);
    CHECK_THROWS_WITH(vmpp_examples::readPcd(in, "mem.pcd"), Catch::Contains("mem.pcd") && Catch::Contains(expect));
  };
  const std::string hdr = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n";
  // A compressed size beyond the file (it was allocated before the read found the body short).
  fails(hdr + "POINTS 2\nDATA binary_compressed\n" + bytesOf(std::uint32_t(3355508018u)) + bytesOf(std::uint32_t(24)) +
            lzfLiterals(std::string(24, '\0')),
        "truncated body: 25 of 3355508018 compressed bytes");
  // A stream that would have to expand more than LZF can.
  fails(hdr + "POINTS 100\nDATA binary_compressed\n" + bytesOf(std::uint32_t(2)) + bytesOf(std::uint32_t(1200)) + "ab",
        "cannot decompress to 1200");
  fails(hdr + "POINTS 1000000000000000\nDATA binary\n" + std::string(24, '\0'), "truncated body: 24 bytes");
  fails(hdr + "POINTS 1000000000000000\nDATA ascii\n1 2 3\n", "truncated body");
  fails(hdr + "WIDTH 4000000000000\nHEIGHT 4000000000000\nDATA ascii\n", "too large");
  // TYPE F of one byte was decoded as a 4-byte float, reading past the end of the body.
  fails("FIELDS x y z\nSIZE 4 4 1\nTYPE F F F\nPOINTS 1\nDATA binary\n" + std::string(9, '\0'), "TYPE F needs SIZE 4 or 8, not 1");
}

TEST_CASE("PCD: a stream reads as the file does", "[pcd]") {
  std::string body;
  for (int i = 0; i < 3; ++i) body += bytesOf(kX[i]) + bytesOf(kY[i]) + bytesOf(float(kZ[i]));
  const std::string bytes = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 3\nDATA binary\n" + body;
  std::ofstream(scratch("stream.pcd"), std::ios::binary) << bytes;
  std::istringstream in(bytes, std::ios::binary);
  const auto from_stream = vmpp_examples::readPcd(in, "mem.pcd");
  const auto from_file = vmpp_examples::readPcd(scratch("stream.pcd"));
  REQUIRE(from_stream.size() == 3);
  CHECK(from_stream == from_file);
  CHECK(from_stream[2] == Eigen::Vector3f(kX[2], kY[2], float(kZ[2])));
}
