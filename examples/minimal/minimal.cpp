// vmpp minimal example: embed the map in a 6-DOF Gauss–Newton registration.
//
// A simulated 10 m x 8 m x 3 m room with a box is scanned twice: once from the origin (inserted into
// the map) and once from a pose 25 cm and 3° away. Gauss–Newton on the point-to-plane residuals,
// re-matching every iteration, recovers that pose. This is the whole interface an estimator needs:
// h, σ_h² and ∂h/∂[δθ δt] per point. Exits non-zero if the pose is not recovered to 1 cm / 0.05°.
//
// Build: part of the vmpp build (target vmpp_minimal), or by hand:
//   c++ -std=c++17 -O2 -I include -I /usr/include/eigen3 examples/minimal/minimal.cpp
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include <vmpp/vmpp.hpp>

namespace {

constexpr double kPi = 3.14159265358979323846;

/// Points on the room's surfaces (world frame) with 2 cm noise.
std::vector<Eigen::Vector3d> scanRoom(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.02);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < n; ++i) {
    const double a = u(rng), b = u(rng);
    Eigen::Vector3d p;
    switch (i % 7) {
      case 0: p = {10 * a - 5, 8 * b - 4, -1.5}; break;               // floor
      case 1: p = {10 * a - 5, 8 * b - 4, 1.5}; break;                // ceiling
      case 2: p = {-5, 8 * a - 4, 3 * b - 1.5}; break;                // walls
      case 3: p = {5, 8 * a - 4, 3 * b - 1.5}; break;
      case 4: p = {10 * a - 5, -4, 3 * b - 1.5}; break;
      case 5: p = {10 * a - 5, 4, 3 * b - 1.5}; break;
      default: p = {1.0 + 1.2 * a, 0.3, -1.5 + 1.0 * b}; break;       // a box face
    }
    pts.push_back(p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
  }
  return pts;
}

}  // namespace

int main() {
  std::mt19937 rng(7);
  const vmpp::PointNoiseModeld noise;

  // 1. Map from the first scan (sensor at the world origin).
  vmpp::VoxelMapd map;
  map.insert(scanRoom(rng, 120000), Eigen::Isometry3d::Identity(), noise);
  std::printf("map: %zu voxels, %zu fathers\n", map.stats().voxels, map.stats().fathers);

  // 2. A second scan, taken from T_true, in its body frame.
  Eigen::Isometry3d T_true = Eigen::Isometry3d::Identity();
  T_true.linear() = vmpp::so3Exp<double>(Eigen::Vector3d(0.01, -0.02, 0.045));  // ~3°
  T_true.translation() = Eigen::Vector3d(0.20, -0.12, 0.08);      // ~25 cm
  std::vector<Eigen::Vector3d> scan_body;
  for (const auto& p : scanRoom(rng, 30000)) scan_body.push_back(T_true.inverse() * p);

  // 3. Gauss–Newton from the identity: minimise Σ h²/σ_h² over the pose (right perturbation).
  const vmpp::PointToPlaneMatcher<double> matcher(map);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 6, 6> cov_pose = Eigen::Matrix<double, 6, 6>::Zero();  // widens the gate
  cov_pose.diagonal() << 0.003, 0.003, 0.003, 0.04, 0.04, 0.04;                // 3°, 20 cm
  std::vector<vmpp::PointToPlaneResidual<double>> residuals;
  for (int it = 0; it < 20; ++it) {
    matcher.matchAll(scan_body, T, noise, residuals, &cov_pose);
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    for (const auto& r : residuals) {
      H += r.J_pose.transpose() * r.J_pose / r.variance;
      g += r.J_pose.transpose() * r.h / r.variance;
    }
    const Eigen::Matrix<double, 6, 1> delta = -H.ldlt().solve(g);
    T.linear() = T.linear() * vmpp::so3Exp<double>(delta.head<3>());
    T.translation() += delta.tail<3>();
    cov_pose = H.inverse() + 0.25 * cov_pose;  // the gate narrows as the pose firms up
    const Eigen::Isometry3d E = T_true.inverse() * T;
    std::printf("iteration %2d: %5zu residuals, error %.2f cm, %.3f deg\n", it + 1, residuals.size(),
                100.0 * E.translation().norm(), Eigen::AngleAxisd(E.linear()).angle() * 180.0 / kPi);
    if (delta.norm() < 1e-5) break;  // below 10 µm / 10 µrad
  }
  const Eigen::Isometry3d E = T_true.inverse() * T;
  const bool ok = E.translation().norm() < 0.01 && Eigen::AngleAxisd(E.linear()).angle() < 0.05 * kPi / 180.0;
  std::printf("%s\n", ok ? "recovered the pose" : "did NOT recover the pose");
  return ok ? 0 : 1;
}
