// vmpp Ceres example: register a scan to the map with Ceres Solver, the residual wrapped as a cost
// function with the analytic Jacobian (point_to_plane_cost.hpp).
//
// A simulated corridor (floor, ceiling, two walls, pillars) is mapped from one scan; a second scan
// taken 30 cm and 4° away is registered from the identity. Each outer iteration re-matches the
// points at the current pose and solves with Ceres (Huber loss); exits non-zero unless the pose is
// recovered to 1 cm / 0.05°.
#include <cstdio>
#include <random>
#include <vector>

#include "point_to_plane_cost.hpp"

namespace {

/// Points of a 30 m x 4 m x 3 m corridor with pillars every 3 m, 2 cm noise.
std::vector<Eigen::Vector3d> corridor(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> g(0.0, 0.02);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < n; ++i) {
    const double x = 30.0 * u(rng) - 15.0, s = u(rng);
    Eigen::Vector3d p;
    const int k = i % 6;
    if (k == 0) p = {x, 4.0 * s - 2.0, -1.2};                                  // floor
    else if (k == 1) p = {x, 4.0 * s - 2.0, 1.8};                              // ceiling
    else if (k == 2) p = {x, -2.0, 3.0 * s - 1.2};                             // walls
    else if (k == 3) p = {x, 2.0, 3.0 * s - 1.2};
    else p = {3.0 * std::round(x / 3.0) + (k == 4 ? -0.2 : 0.2), 1.0 * s - 1.5, 3.0 * u(rng) - 1.2};  // pillar faces
    pts.push_back(p + Eigen::Vector3d(g(rng), g(rng), g(rng)));
  }
  return pts;
}

}  // namespace

int main() {
  std::mt19937 rng(11);
  const vmpp::PointNoiseModeld noise;
  vmpp::VoxelMapd map;
  map.insert(corridor(rng, 150000), Eigen::Isometry3d::Identity(), noise);

  Eigen::Isometry3d T_true = Eigen::Isometry3d::Identity();
  T_true.linear() = vmpp::so3Exp<double>(Eigen::Vector3d(0.02, 0.03, -0.06));  // ~4°
  T_true.translation() = Eigen::Vector3d(0.25, 0.12, -0.1);                     // ~30 cm
  std::vector<Eigen::Vector3d> scan;
  for (const auto& p : corridor(rng, 20000)) scan.push_back(T_true.inverse() * p);

  const vmpp::PointToPlaneMatcher<double> matcher(map);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 6, 6> cov_gate = Eigen::Matrix<double, 6, 6>::Zero();
  cov_gate.diagonal() << 0.005, 0.005, 0.005, 0.09, 0.09, 0.09;  // 4°, 30 cm: widens the first matches
  std::vector<vmpp::PointToPlaneResidual<double>> matches;
  for (int outer = 0; outer < 15; ++outer) {
    matcher.matchAll(scan, T, noise, matches, &cov_gate);
    double xi[6] = {0, 0, 0, 0, 0, 0};
    ceres::Problem problem;
    for (const auto& m : matches) {
      const Eigen::Vector3d& p = scan[m.point_index];
      problem.AddResidualBlock(
          new vmpp_examples::PointToPlaneCost(*m.plane, p, noise.sensorCovariance(p), T, std::sqrt(m.variance)),
          new ceres::HuberLoss(1.5), xi);
    }
    ceres::Solver::Options options;
    options.linear_solver_type = ceres::DENSE_QR;
    options.max_num_iterations = 10;
    ceres::Solver::Summary summary;
    ceres::Solve(options, &problem, &summary);
    const Eigen::Map<const Eigen::Matrix<double, 6, 1>> d(xi);
    T.linear() = T.linear() * vmpp::so3Exp<double>(d.head<3>());
    T.translation() += d.tail<3>();
    cov_gate *= 0.25;
    const Eigen::Isometry3d E = T_true.inverse() * T;
    std::printf("outer %2d: %5d residual blocks, %2d Ceres iterations, error %.2f cm, %.3f deg\n", outer + 1,
                problem.NumResidualBlocks(), int(summary.iterations.size()), 100.0 * E.translation().norm(),
                Eigen::AngleAxisd(E.linear()).angle() * 180.0 / 3.14159265358979323846);
    if (d.norm() < 1e-6) break;
  }
  const Eigen::Isometry3d E = T_true.inverse() * T;
  const bool ok = E.translation().norm() < 0.01 && Eigen::AngleAxisd(E.linear()).angle() < 0.05 * 3.14159265358979323846 / 180.0;
  std::printf("%s\n", ok ? "recovered the pose" : "did NOT recover the pose");
  return ok ? 0 : 1;
}
