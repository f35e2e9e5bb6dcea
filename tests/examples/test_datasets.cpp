// Dataset readers and trajectory evaluation: round trips, ATE/RPE against known answers, and bad
// input that must name the file and the problem.
#include <catch2/catch.hpp>

#include <filesystem>
#include <cmath>
#include <fstream>
#include <sstream>

#include "datasets/kitti.hpp"
#include "datasets/trajectory.hpp"
#include "support/test_support.hpp"

namespace fs = std::filesystem;

namespace {
std::string scratchDir(const std::string& name) {
  const fs::path p = fs::path(VMPP_TEST_SCRATCH_DIR) / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

std::vector<Eigen::Isometry3d> randomTrajectory(std::mt19937_64& rng, int n) {
  std::vector<Eigen::Isometry3d> poses;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < n; ++i) {
    Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
    step.linear() = Eigen::AngleAxisd(0.05 * vmpp_test::gauss(rng), vmpp_test::unitVec(rng)).toRotationMatrix();
    step.translation() = Eigen::Vector3d(1.0, 0.1 * vmpp_test::gauss(rng), 0.05 * vmpp_test::gauss(rng));
    T = T * step;
    poses.push_back(T);
  }
  return poses;
}
}  // namespace

TEST_CASE("ATE is zero for a rigidly moved trajectory and equals the noise it is given", "[trajectory]") {
  auto rng = vmpp_test::makeRng(111);
  const auto ref = randomTrajectory(rng, 200);
  Eigen::Isometry3d G = Eigen::Isometry3d::Identity();
  G.linear() = vmpp_test::randomRotation(rng);
  G.translation() = Eigen::Vector3d(10, -5, 3);
  std::vector<Eigen::Isometry3d> moved, noisy;
  for (const auto& T : ref) {
    moved.push_back(G * T);
    Eigen::Isometry3d N = G * T;
    N.translation() += 0.05 * vmpp_test::gaussVec(rng);
    noisy.push_back(N);
  }
  const auto a = vmpp_examples::computeAte(moved, ref);
  CHECK(a.rmse_m < 1e-9);
  CHECK((a.T_ref_est.matrix() * G.matrix() - Eigen::Matrix4d::Identity()).norm() < 1e-9);  // umeyama found G⁻¹
  const auto r = vmpp_examples::computeRpe(moved, ref);
  CHECK(r.translation_rmse_m < 1e-9);
  CHECK(r.rotation_rmse_deg < 1e-6);
  // 5 cm isotropic noise per axis: the 3-D RMSE is 5·√3 cm (within sampling error over 200 poses).
  const auto b = vmpp_examples::computeAte(noisy, ref);
  CHECK(b.rmse_m == Approx(0.05 * std::sqrt(3.0)).epsilon(0.1));
  CHECK(b.median_m <= b.max_m);
  CHECK_THROWS_AS(vmpp_examples::computeAte(noisy, std::vector<Eigen::Isometry3d>(2)), std::invalid_argument);
}

TEST_CASE("KITTI poses and TUM trajectories round-trip through files", "[trajectory][kitti]") {
  auto rng = vmpp_test::makeRng(112);
  const auto poses = randomTrajectory(rng, 20);
  const std::string dir = scratchDir("roundtrip");
  vmpp_examples::writeKittiPoses(dir + "/poses.txt", poses);
  const auto back = vmpp_examples::readKittiPoses(dir + "/poses.txt");
  REQUIRE(back.size() == poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i) CHECK((back[i].matrix() - poses[i].matrix()).norm() < 1e-6);
  std::vector<double> times(poses.size());
  for (std::size_t i = 0; i < times.size(); ++i) times[i] = 0.1 * double(i);
  vmpp_examples::writeTum(dir + "/traj.tum", times, poses);
  std::ifstream in(dir + "/traj.tum");
  double t, x, y, z, qx, qy, qz, qw;
  REQUIRE(in >> t >> x >> y >> z >> qx >> qy >> qz >> qw);
  CHECK(Eigen::Vector3d(x, y, z).isApprox(poses[0].translation(), 1e-6));
  CHECK(std::abs(Eigen::Quaterniond(qw, qx, qy, qz).angularDistance(Eigen::Quaterniond(poses[0].linear()))) < 1e-6);
}

TEST_CASE("KITTI sequence reading and its bad input", "[kitti][bad_input]") {
  const std::string dir = scratchDir("kitti_seq");
  CHECK_THROWS_WITH(vmpp_examples::openKittiSequence(dir + "/nope"), Catch::Contains("nope") && Catch::Contains("no such folder"));
  CHECK_THROWS_WITH(vmpp_examples::openKittiSequence(dir), Catch::Contains("velodyne"));
  fs::create_directories(dir + "/velodyne");
  CHECK_THROWS_WITH(vmpp_examples::openKittiSequence(dir), Catch::Contains("no .bin scans"));
  const float scan[8] = {1, 2, 3, 0.5f, 4, 5, 6, 0.25f};
  for (const char* name : {"000000.bin", "000001.bin"}) {
    std::ofstream(dir + "/velodyne/" + name, std::ios::binary).write(reinterpret_cast<const char*>(scan), sizeof(scan));
  }
  std::ofstream(dir + "/times.txt") << "0.0\n0.1\n";
  auto seq = vmpp_examples::openKittiSequence(dir);
  REQUIRE(seq.scan_files.size() == 2);
  CHECK(seq.times == std::vector<double>{0.0, 0.1});
  CHECK(seq.poses.empty());
  const auto pts = vmpp_examples::readKittiBin(seq.scan_files[1]);
  REQUIRE(pts.size() == 2);
  CHECK(pts[1] == Eigen::Vector3f(4, 5, 6));
  // Truncated scan.
  std::ofstream(dir + "/velodyne/000001.bin", std::ios::binary).write(reinterpret_cast<const char*>(scan), 20);
  CHECK_THROWS_WITH(vmpp_examples::readKittiBin(dir + "/velodyne/000001.bin"),
                    Catch::Contains("000001.bin") && Catch::Contains("truncated"));
  // Poses count mismatch and malformed lines.
  std::ofstream(dir + "/poses.txt") << "1 0 0 0 0 1 0 0 0 0 1 0\n";
  CHECK_THROWS_WITH(vmpp_examples::openKittiSequence(dir), Catch::Contains("poses.txt") && Catch::Contains("1 poses for 2 scans"));
  std::ofstream(dir + "/poses.txt") << "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0\n";
  CHECK_THROWS_WITH(vmpp_examples::openKittiSequence(dir), Catch::Contains("line 2"));
  std::ofstream(dir + "/poses.txt") << "1 0 0 0 0 1 0 0 0 0 1 0\n2 0 0 0 0 1 0 0 0 0 1 0\n";
  CHECK_THROWS_WITH(vmpp_examples::openKittiSequence(dir), Catch::Contains("not a rotation"));
  std::ofstream(dir + "/times.txt") << "0.0\n";
  CHECK_THROWS_WITH(vmpp_examples::openKittiSequence(dir), Catch::Contains("1 times for 2 scans"));
  // Scan times that do not increase (vmpp_lo takes scan periods and the standstill window from them).
  std::ofstream(dir + "/times.txt") << "0.5\n0.5\n";
  CHECK_THROWS_WITH(vmpp_examples::openKittiSequence(dir),
                    Catch::Contains("times.txt") && Catch::Contains("time 2 (0.500000 s) is not later than the one before"));
}

TEST_CASE("KITTI poses: a reflection is refused, and a stream reads as the file does", "[kitti][bad_input]") {
  // R orthonormal with determinant -1 passed the orthonormality check and became an improper
  // "rotation" after re-orthonormalisation.
  std::istringstream mirrored("1 0 0 0 0 1 0 0 0 0 -1 0\n");
  CHECK_THROWS_WITH(vmpp_examples::readKittiPoses(mirrored, "mirror.txt"),
                    Catch::Contains("mirror.txt") && Catch::Contains("line 1 is a reflection"));
  const std::string text = "1 0 0 1.5 0 1 0 -2 0 0 1 0.25\n\n0 -1 0 3 1 0 0 4 0 0 1 5\n";
  std::istringstream in(text);
  const auto poses = vmpp_examples::readKittiPoses(in, "mem.txt");
  REQUIRE(poses.size() == 2);
  CHECK(poses[0].translation().isApprox(Eigen::Vector3d(1.5, -2, 0.25)));
  CHECK(poses[1].linear().isApprox(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix(), 1e-12));
  CHECK(poses[1].translation().isApprox(Eigen::Vector3d(3, 4, 5)));
}
