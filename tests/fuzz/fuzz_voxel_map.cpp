// libFuzzer target over VoxelMap operations. The input is a little program: each operation byte is
// followed by its arguments, taken from the input as raw floats (so NaN, Inf, 1e38 and denormals
// all occur). Operations: insert a batch of world points with covariances, insert body points with a
// pose, match, evict by radius, evict least recently hit, save→load round trip (must reproduce the
// bytes), and load: either of the remaining input (with a valid checksum appended, so that the
// parser behind it is exercised) or of the map's own file with up to 16 bytes changed and the
// checksum made valid again (so that every field of a well-formed file meets a wrong value). After every operation the map's invariants must hold; any violation or
// round-trip difference aborts, which libFuzzer reports as a crash. The seed change_reopen re-opens
// a converged voxel (change detection) between merges.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

#include <vmpp/core/so3.hpp>
#include <vmpp/map/voxel_map.hpp>
#include <vmpp/residual/point_to_plane.hpp>

namespace {

struct Input {
  const std::uint8_t* p;
  std::size_t n;
  bool empty() const { return n == 0; }
  std::uint8_t byte() {
    if (n == 0) return 0;
    --n;
    return *p++;
  }
  float real() {
    float f = 0;
    if (n >= 4) {
      std::memcpy(&f, p, 4);
      p += 4;
      n -= 4;
    } else {
      n = 0;
    }
    return f;
  }
  /// A coordinate: mostly small (so voxels fill and converge), sometimes the raw float.
  float coord() {
    const std::uint8_t mode = byte();
    if (mode < 200) return float(int(mode) - 100) * 0.05f + float(byte()) * 0.0005f;
    return real();
  }
};

[[noreturn]] void fail(const std::string& what) {
  std::fprintf(stderr, "fuzz_voxel_map: %s\n", what.c_str());
  std::abort();
}

void check(const vmpp::VoxelMapd& map, const char* after) {
  const std::string bad = map.checkInvariants();
  if (!bad.empty()) fail(std::string("invariant broken after ") + after + ": " + bad);
}

/// Loads a map file: a clear rejection (std::runtime_error) is the expected outcome for most
/// inputs; a map that loads must hold every invariant. One that loads is loaded again under the
/// tightest bound the load options allow for it (VoxelMapLoadOptions::max_voxels), and a wall of
/// points inserted into it must leave it within that bound.
void loadOrReject(const std::string& bytes, const char* what) {
  std::size_t voxels = 0;
  try {
    std::istringstream is(bytes, std::ios::binary);
    const auto map = vmpp::VoxelMapd::load(is);
    check(map, what);
    voxels = map.stats().voxels;
  } catch (const std::runtime_error&) {
    return;
  }
  if (voxels > (std::size_t{1} << 31)) return;
  vmpp::VoxelMapLoadOptions options;
  options.max_voxels = std::max<std::size_t>(16, voxels);
  std::istringstream is(bytes, std::ios::binary);
  auto bounded = vmpp::VoxelMapd::load(is, options);  // the same file: it must load again
  check(bounded, "load under a caller's bound");
  std::vector<Eigen::Vector3d> wall;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) wall.emplace_back(3.0, -2.0 + 0.1 * i, -2.0 + 0.1 * j);
  bounded.insert(wall, std::vector<Eigen::Matrix3d>(wall.size(), 1e-4 * Eigen::Matrix3d::Identity()));
  check(bounded, "insert into a map loaded under a caller's bound");
  if (bounded.stats().voxels > options.max_voxels) fail("a map loaded under a caller's bound grew past it");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Input in{data, size};
  vmpp::VoxelMapSettings<double> st;
  const std::uint8_t cfg = in.byte();
  st.points_to_first_fit = 3 + (cfg & 3);
  st.points_to_converge = st.points_to_first_fit + 4 + ((cfg >> 2) & 15);
  st.merging = (cfg & 64) == 0;
  st.fusion = static_cast<vmpp::FusionMode>((cfg >> 4) % 3);
  st.max_voxels = (cfg & 128) ? 64 : 0;
  // Change detection from the input's last byte (read in place, so the program is not shifted):
  // 0 off, else re-open after 1–3 contradicting points, which the off-plane points of most inputs
  // give, so that trees are split and fathers hand over their record between the operations.
  st.change_hits = size > 1 ? data[size - 1] % 4 : 0;
  st.assign_by_projection = size > 1 && (data[size - 1] & 4) != 0;
  st.face_margin_shares = size > 1 && (data[size - 1] & 8) != 0;
  vmpp::VoxelMapd map(st);
  const vmpp::PointNoiseModeld noise;
  int ops = 0;
  while (!in.empty() && ops++ < 64) {
    switch (in.byte() % 7) {
      case 0: {  // world points with covariances
        const int n = 1 + in.byte() % 64;
        std::vector<Eigen::Vector3d> p;
        std::vector<Eigen::Matrix3d> c;
        for (int i = 0; i < n; ++i) {
          p.emplace_back(in.coord(), in.coord(), in.coord() * 0.02f);
          const double s = (in.byte() < 250) ? 1e-4 : double(in.real());
          c.push_back(s * Eigen::Matrix3d::Identity());
        }
        map.insert(p, c);
        check(map, "insert");
        break;
      }
      case 1: {  // body points with a pose
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.translation() = Eigen::Vector3d(in.coord(), in.coord(), in.coord());
        const Eigen::Vector3d w(in.coord(), in.coord(), in.coord());
        if (w.allFinite() && w.norm() < 100) T.linear() = vmpp::so3Exp<double>(w * 0.1);
        std::vector<Eigen::Vector3d> p;
        const int n = 1 + in.byte() % 64;
        for (int i = 0; i < n; ++i) p.emplace_back(in.coord(), in.coord(), in.coord() * 0.02f);
        map.insert(p, T, noise);
        check(map, "body insert");
        break;
      }
      case 2: {  // match
        const vmpp::PointToPlaneMatcher<double> m(map);
        Eigen::Matrix<double, 6, 6> cov_pose = 1e-4 * Eigen::Matrix<double, 6, 6>::Identity();
        const Eigen::Vector3d q(in.coord(), in.coord(), in.coord());
        const auto r = m.match(q, Eigen::Isometry3d::Identity(), noise.sensorCovariance(q), in.byte() & 1 ? &cov_pose : nullptr);
        if (r && !(r->variance > 0 && std::isfinite(r->h) && r->J_pose.allFinite())) fail("match returned a bad residual");
        break;
      }
      case 3: {
        const Eigen::Vector3d c(in.coord(), in.coord(), in.coord());
        const double radius = std::abs(double(in.coord())) * 3;
        if (c.allFinite() && std::isfinite(radius)) map.evictOutside(c, radius);
        check(map, "evictOutside");
        break;
      }
      case 4:
        map.evictLeastRecentlyHit(in.byte());
        check(map, "evictLeastRecentlyHit");
        break;
      case 5: {  // save → load must give the same bytes
        std::ostringstream a(std::ios::binary);
        map.save(a);
        std::istringstream ia(a.str(), std::ios::binary);
        const auto copy = vmpp::VoxelMapd::load(ia);
        std::ostringstream b(std::ios::binary);
        copy.save(b);
        if (a.str() != b.str()) fail("save/load round trip changed the bytes");
        break;
      }
      case 6: {
        const std::uint8_t how = in.byte();
        if (how & 1) {  // load this map's file with bytes changed, behind a checksum made valid again
          std::ostringstream os(std::ios::binary);
          map.save(os);
          std::string bytes = os.str();
          const std::size_t body = bytes.size() - 16;  // between the magic and the checksum
          for (int k = 0, edits = 1 + (how >> 1) % 16; k < edits && !in.empty(); ++k) {
            std::uint32_t at = 0;
            for (int b = 0; b < 4; ++b) at = (at << 8) | in.byte();
            const std::uint8_t value = in.byte();
            char& c = bytes[8 + at % body];
            c = (how & 2) ? static_cast<char>(value) : static_cast<char>(c ^ value);
          }
          const std::uint64_t sum = vmpp::detail::fnv1a64(bytes.data() + 8, body);
          std::memcpy(&bytes[bytes.size() - 8], &sum, 8);
          loadOrReject(bytes, "load of a changed file");
          break;
        }
        // load arbitrary bytes behind a valid header and checksum
        std::string bytes("VMPPMAP\0", 8);
        // The current version: any other is refused before the payload is parsed.
        const std::uint32_t head[3] = {vmpp::VoxelMapd::fileVersion(), 8u, 0x01020304u};
        bytes.append(reinterpret_cast<const char*>(head), sizeof head);
        bytes.append(reinterpret_cast<const char*>(in.p), in.n);
        const std::uint64_t sum = vmpp::detail::fnv1a64(bytes.data() + 8, bytes.size() - 8);
        bytes.append(reinterpret_cast<const char*>(&sum), 8);
        in.n = 0;
        loadOrReject(bytes, "load");
        break;
      }
    }
  }
  return 0;
}
