// Real data: three raw sweeps of a moving 128-beam LiDAR (Newer College) with per-point times, and a
// reference de-skewed version of each that is also in another frame (rotated ~180° in yaw).
//
// The data has no IMU or trajectory, so the sweep's motion is estimated here: a constant twist
// (body angular rate ω, velocity v) over the sweep together with the rigid frame difference, fitted by
// Gauss–Newton on a subsample of point pairs. What the test checks is that vmpp_examples::deskew with
// that motion model and the per-point time convention (seconds after the sweep start, float32)
// reproduces the reference: median distance < 5 cm over every point (issue 5), where removing only
// the rigid difference leaves 0.22–0.68 m.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "odometry/deskew.hpp"

namespace {
std::vector<float> readFloats(const std::string& path) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) FAIL(path << ": cannot open");
  const auto n = static_cast<std::size_t>(f.tellg()) / 4;
  std::vector<float> v(n);
  f.seekg(0);
  f.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(4 * n));
  return v;
}
std::vector<Eigen::Vector3f> asPoints(const std::vector<float>& v) {
  std::vector<Eigen::Vector3f> p;
  for (std::size_t i = 0; i + 2 < v.size(); i += 3) p.emplace_back(v[i], v[i + 1], v[i + 2]);
  return p;
}
using Vec12 = Eigen::Matrix<double, 12, 1>;
// Parameters: [rigid rotation vector, rigid translation, ω, v]; the rigid part maps the de-skewed
// sweep (start frame) into the reference frame.
Eigen::Isometry3d rigidOf(const Eigen::Isometry3d& T0, const Vec12& x) {
  Eigen::Isometry3d T = T0;
  T.linear() = T0.linear() * vmpp::so3Exp<double>(x.segment<3>(0));
  T.translation() += x.segment<3>(3);
  return T;
}
}  // namespace

TEST_CASE("deskew_newer06: constant-twist de-skew reproduces the reference to < 5 cm median", "[realdata][deskew]") {
  const std::string dir = std::getenv("VMPP_DATASET_DIR");
  for (int s = 0; s < 3; ++s) {
    char tag[8];
    std::snprintf(tag, sizeof tag, "%02d", s);
    const auto raw = asPoints(readFloats(dir + "/raw_" + tag + ".bin"));
    const auto ref = asPoints(readFloats(dir + "/deskewed_" + tag + ".bin"));
    const auto times = readFloats(dir + "/times_" + tag + ".bin");
    REQUIRE(raw.size() == ref.size());
    REQUIRE(raw.size() == times.size());
    REQUIRE(raw.size() > 10000);

    // Rigid start: Umeyama on all pairs.
    Eigen::Matrix3Xd A(3, raw.size()), B(3, raw.size());
    for (std::size_t i = 0; i < raw.size(); ++i) {
      A.col(static_cast<Eigen::Index>(i)) = raw[i].cast<double>();
      B.col(static_cast<Eigen::Index>(i)) = ref[i].cast<double>();
    }
    const Eigen::Isometry3d T0(Eigen::Matrix4d(Eigen::umeyama(A, B, false)));

    const auto model = [&](const Vec12& x, std::size_t i) {
      const auto pose_at = [&](double t) {
        return vmpp_examples::constantTwistPose(Eigen::Isometry3d::Identity(), x.segment<3>(6), x.segment<3>(9), t);
      };
      const std::vector<Eigen::Vector3f> one{raw[i]};
      const std::vector<float> dt{times[i]};
      return Eigen::Vector3d(rigidOf(T0, x) * vmpp_examples::deskew(one, dt, 0.0, pose_at, Eigen::Isometry3d::Identity())[0]);
    };
    const auto distances = [&](const Vec12& x) {
      std::vector<double> d(raw.size());
      for (std::size_t i = 0; i < raw.size(); ++i) d[i] = (model(x, i) - ref[i].cast<double>()).norm();
      std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
      return d[d.size() / 2];
    };

    Vec12 x = Vec12::Zero();
    const double median_rigid = distances(x);
    for (int it = 0; it < 10; ++it) {
      Eigen::Matrix<double, 12, 12> H = Eigen::Matrix<double, 12, 12>::Zero();
      Vec12 g = Vec12::Zero();
      for (std::size_t i = 0; i < raw.size(); i += 10) {
        const Eigen::Vector3d r = model(x, i) - ref[i].cast<double>();
        if (r.norm() > 2.0) continue;  // pairs the reference dropped or moved (outliers)
        Eigen::Matrix<double, 3, 12> J;
        for (int k = 0; k < 12; ++k) {
          Vec12 xp = x, xm = x;
          xp(k) += 1e-6;
          xm(k) -= 1e-6;
          J.col(k) = (model(xp, i) - model(xm, i)) / 2e-6;
        }
        H += J.transpose() * J;
        g += J.transpose() * r;
      }
      x -= H.ldlt().solve(g);
    }
    const double median_deskewed = distances(x);
    WARN("sweep " << s << ": median distance rigid only " << median_rigid << " m, de-skewed " << median_deskewed
                  << " m; fitted omega " << x.segment<3>(6).transpose() << " rad/s, v " << x.segment<3>(9).transpose()
                  << " m/s");
    CHECK(median_deskewed < 0.05);
    CHECK(median_rigid > 0.1);  // the sweep is skewed: the comparison can fail
  }
}
