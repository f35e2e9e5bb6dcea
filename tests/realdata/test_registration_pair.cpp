// Real data: two 32-beam scans (registration_pair). Map from the target scan, Gauss–Newton
// alignment of the source through the residual API, started from the reference transform displaced
// by 5–20 cm and 0.5–2° in six directions.
//
// Measured: every perturbed start converges to the same pose, 1.17 cm and 0.23° from the reference;
// the coarse-to-fine front end from the identity ends 1.33 cm and 0.19° from it (1.08 cm / 0.23°
// and 1.30 cm / 0.16° when first measured, before later changes to the front end). The translation
// meets issue 4's < 2 cm; the rotation is not within its 0.1°, and neither are independent
// registrations of this pair (nanoflann ICP 0.18–0.23°, point-to-plane ICP 0.20°, GICP 0.17–0.45°
// depending on the grid), so the tests assert the translation and report the rotation. The offset
// does not depend on the map: 0.25 / 0.5 / 1 m voxels, merging on or off, and the map built from
// either scan give 0.16-0.26 deg, 0.15-0.20 deg of it about x. The reference's own source does not
// check it to 0.1 deg either: small_gicp's registration tests accept 2.5 deg / 0.2 m against it.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <vmpp/vmpp.hpp>

#include "datasets/ply_reader.hpp"
#include "odometry/gauss_newton_aligner.hpp"
#include "odometry/lidar_odometry.hpp"
#include "odometry/voxel_grid.hpp"

namespace registration_pair_test {

/// The dataset folder's two scans and the reference T_target_source.
struct Pair {
  std::vector<Eigen::Vector3f> target, source;
  Eigen::Matrix4d T_ref = Eigen::Matrix4d::Identity();
};

Pair readPair() {
  const std::string dir = std::getenv("VMPP_DATASET_DIR");
  Pair p;
  p.target = vmpp_examples::readPly(dir + "/target.ply");
  p.source = vmpp_examples::readPly(dir + "/source.ply");
  std::ifstream tf(dir + "/T_target_source.txt");
  for (int i = 0; i < 16; ++i) tf >> p.T_ref(i / 4, i % 4);
  if (!tf) throw std::runtime_error(dir + "/T_target_source.txt: not 16 numbers");
  return p;
}

}  // namespace registration_pair_test

TEST_CASE("registration_pair: refinement from 5-20 cm / 0.5-2 deg converges to < 2 cm", "[realdata][registration]") {
  const auto pair = registration_pair_test::readPair();
  const auto& target = pair.target;
  const auto& source = pair.source;
  const Eigen::Matrix4d& T_ref = pair.T_ref;
  REQUIRE(target.size() > 50000);
  REQUIRE(source.size() > 50000);

  const vmpp::PointNoiseModeld noise;
  vmpp::VoxelMapd map;
  map.insert(target, Eigen::Isometry3d::Identity(), noise);  // the target frame is the world
  const vmpp::PointToPlaneMatcher<double> matcher(map);
  vmpp_examples::AlignSettings settings;
  settings.prior_translation_sigma_m = 0.1;
  settings.prior_rotation_sigma_rad = 0.02;

  const Eigen::Vector3d dirs[6] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {-1, 1, 0}, {1, 1, 1}, {0, -1, -1}};
  for (const double mag : {0.05, 0.2}) {
    for (const auto& d : dirs) {
      Eigen::Isometry3d T0(T_ref);
      T0.translation() += mag * d.normalized();
      T0.linear() = T0.linear() * vmpp::so3Exp<double>(0.1745 * mag * d.normalized().reverse());  // 0.5–2°
      const auto res = vmpp_examples::alignToMap(matcher, source, noise, T0, settings);
      const Eigen::Matrix4d E = T_ref.inverse() * res.T_world_body.matrix();
      const Eigen::Matrix3d E_rot = E.topLeftCorner<3, 3>();
      const double dt = E.col(3).head(3).norm();
      const double dr_deg = Eigen::AngleAxisd(E_rot).angle() * 180.0 / static_cast<double>(EIGEN_PI);
      INFO("start " << mag * 100 << " cm along (" << d.transpose() << "): " << res.iterations << " iterations, "
                    << res.residuals << " residuals, error " << dt * 100 << " cm, " << dr_deg << " deg");
      CHECK(res.converged);
      CHECK(dt < 0.02);
      if (mag == 0.2 && d == dirs[0])
        WARN("registration_pair converged error: " << dt * 100 << " cm, " << dr_deg << " deg (requirement: 0.1 deg)");
    }
  }
}

TEST_CASE("registration_pair: coarse-to-fine from the identity", "[realdata][registration]") {
  const auto pair = registration_pair_test::readPair();
  const auto target = vmpp_examples::voxelGridDownsample(pair.target, 0.05, 0.5, 80.0);
  const auto source = vmpp_examples::voxelGridDownsample(pair.source, 0.3, 0.5, 80.0);
  const Eigen::Matrix4d& T_ref = pair.T_ref;
  vmpp_examples::LidarOdometry odom;
  odom.process(target);
  const auto r = odom.process(source);
  const Eigen::Matrix4d E = T_ref.inverse() * r.T_world_body.matrix();
  const double dt = E.col(3).head(3).norm();
  const double dr_deg = Eigen::AngleAxisd(Eigen::Matrix3d(E.topLeftCorner<3, 3>())).angle() * 180.0 / 3.14159265358979323846;
  WARN("from identity: error " << dt * 100 << " cm, " << dr_deg << " deg, inliers " << r.inlier_fraction
                               << (r.retried ? ", retried" : ""));
  CHECK(dt < 0.02);
}

// Whether the pair is rigid at the 0.1° asked: parts of the source, each registered from the
// reference as above, should agree to within their formal uncertainty if one rigid transform
// relates the two scans. They do not: the first and second half of the sweep (the file is in firing
// order) end 1.02° apart, and the lower and upper 16 beams (the HDL-32E fires them alternately, so
// even and odd points) 0.55° apart, against formal σ of 0.010–0.019° (0.005–0.007° before the
// planes' excess scatter was counted: many of this sparse scan's voxels blend two surfaces, and
// their residuals now say so), so 19–34 σ apart. The same test on a
// simulated pair (tests/examples/test_registration_skew.cpp) gives parts within 0.03° of each other
// when the sweeps are de-skewed exactly, and time halves 0.33° apart when they are raw.
TEST_CASE("registration_pair: parts of the source scan disagree by more than 0.1 deg", "[realdata][registration]") {
  const auto pair = registration_pair_test::readPair();
  const auto& target = pair.target;
  const auto& source = pair.source;
  const Eigen::Matrix4d& T_ref = pair.T_ref;
  const vmpp::PointNoiseModeld noise;
  vmpp::VoxelMapd map;
  map.insert(target, Eigen::Isometry3d::Identity(), noise);
  const vmpp::PointToPlaneMatcher<double> matcher(map);
  vmpp_examples::AlignSettings settings;
  settings.prior_translation_sigma_m = 0.1;
  settings.prior_rotation_sigma_rad = 0.02;
  settings.max_iterations = 100;  // the upper beams alone creep for 40 (0.013° past the 30th)
  const std::size_t n = source.size();
  std::vector<std::vector<Eigen::Vector3f>> parts(4);  // first half, second half; even, odd points
  for (std::size_t i = 0; i < n; ++i) {
    parts[i < n / 2 ? 0 : 1].push_back(source[i]);
    parts[2 + i % 2].push_back(source[i]);
  }
  std::vector<vmpp_examples::AlignResult> r;
  for (const auto& p : parts) {
    r.push_back(vmpp_examples::alignToMap(matcher, p, noise, Eigen::Isometry3d(T_ref), settings));
    INFO("part " << r.size() - 1 << ": " << r.back().iterations << " iterations");
    CHECK(r.back().converged);
  }
  const double deg = 180.0 / 3.14159265358979323846;
  const auto apartDeg = [&](std::size_t a, std::size_t b) {
    return Eigen::AngleAxisd(r[a].T_world_body.linear().transpose() * r[b].T_world_body.linear()).angle() * deg;
  };
  const auto sigmaDeg = [&](std::size_t a) { return std::sqrt(r[a].covariance.topLeftCorner<3, 3>().trace()) * deg; };
  const double halves = apartDeg(0, 1), beams = apartDeg(2, 3);
  WARN("registration_pair parts: time halves " << halves << " deg apart (formal sigma " << sigmaDeg(0) << ", "
                                               << sigmaDeg(1) << "), lower/upper beams " << beams << " deg apart ("
                                               << sigmaDeg(2) << ", " << sigmaDeg(3) << ")");
  CHECK(halves > 0.3);
  CHECK(beams > 0.3);
  // Far beyond the formal uncertainty: more than ten times the sum of the two σ.
  CHECK(halves > 10 * (sigmaDeg(0) + sigmaDeg(1)));
  CHECK(beams > 10 * (sigmaDeg(2) + sigmaDeg(3)));
}
