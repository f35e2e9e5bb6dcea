// vmpp examples — trajectory files (TUM, KITTI) and their evaluation: ATE after SE(3) alignment with
// Eigen::umeyama, and RPE over a fixed frame distance.
#pragma once

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/Geometry>

namespace vmpp_examples {

/// TUM format: "t x y z qx qy qz qw" per line.
inline void writeTum(const std::string& path, const std::vector<double>& times, const std::vector<Eigen::Isometry3d>& poses) {
  if (times.size() != poses.size())
    throw std::invalid_argument(path + ": " + std::to_string(times.size()) + " times for " + std::to_string(poses.size()) + " poses");
  std::ofstream out(path);
  if (!out) throw std::runtime_error(path + ": cannot write file");
  out << std::setprecision(9);
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const Eigen::Quaterniond q(poses[i].linear());
    const Eigen::Vector3d t = poses[i].translation();
    out << times[i] << ' ' << t.x() << ' ' << t.y() << ' ' << t.z() << ' ' << q.x() << ' ' << q.y() << ' ' << q.z()
        << ' ' << q.w() << '\n';
  }
  if (!out) throw std::runtime_error(path + ": write failed");
}

/// KITTI format: the first three rows of each pose, row-major, per line.
inline void writeKittiPoses(const std::string& path, const std::vector<Eigen::Isometry3d>& poses) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error(path + ": cannot write file");
  out << std::setprecision(9);
  for (const auto& T : poses) {
    const Eigen::Matrix4d M = T.matrix();
    for (int i = 0; i < 12; ++i) out << M(i / 4, i % 4) << (i == 11 ? '\n' : ' ');
  }
  if (!out) throw std::runtime_error(path + ": write failed");
}

struct AteResult {
  double rmse_m = 0, mean_m = 0, median_m = 0, max_m = 0;
  Eigen::Isometry3d T_ref_est = Eigen::Isometry3d::Identity();  ///< the aligning transform
};

/// Absolute trajectory error of the positions after the least-squares SE(3) alignment of est onto
/// ref (Eigen::umeyama without scale). Throws std::invalid_argument for mismatched or short inputs.
inline AteResult computeAte(const std::vector<Eigen::Isometry3d>& est, const std::vector<Eigen::Isometry3d>& ref) {
  if (est.size() != ref.size() || est.size() < 3)
    throw std::invalid_argument("computeAte: need two trajectories of equal length >= 3, got " +
                                std::to_string(est.size()) + " and " + std::to_string(ref.size()));
  Eigen::Matrix3Xd E(3, long(est.size())), R(3, long(ref.size()));
  for (std::size_t i = 0; i < est.size(); ++i) {
    E.col(long(i)) = est[i].translation();
    R.col(long(i)) = ref[i].translation();
  }
  AteResult res;
  res.T_ref_est.matrix() = Eigen::umeyama(E, R, false);
  std::vector<double> err(est.size());
  double sq = 0;
  for (std::size_t i = 0; i < est.size(); ++i) {
    err[i] = (res.T_ref_est * est[i].translation() - ref[i].translation()).norm();
    sq += err[i] * err[i];
    res.mean_m += err[i];
    res.max_m = std::max(res.max_m, err[i]);
  }
  res.rmse_m = std::sqrt(sq / double(err.size()));
  res.mean_m /= double(err.size());
  std::nth_element(err.begin(), err.begin() + long(err.size() / 2), err.end());
  res.median_m = err[err.size() / 2];
  return res;
}

struct RpeResult {
  double translation_rmse_m = 0;
  double rotation_rmse_deg = 0;
};

/// Relative pose error between frames i and i + delta: (ref_i⁻¹ ref_{i+δ})⁻¹ (est_i⁻¹ est_{i+δ}).
inline RpeResult computeRpe(const std::vector<Eigen::Isometry3d>& est, const std::vector<Eigen::Isometry3d>& ref,
                            std::size_t delta = 1) {
  if (est.size() != ref.size() || delta == 0 || est.size() <= delta)
    throw std::invalid_argument("computeRpe: need two trajectories of equal length > delta");
  double st = 0, sr = 0;
  const std::size_t n = est.size() - delta;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Isometry3d d = (ref[i].inverse() * ref[i + delta]).inverse() * (est[i].inverse() * est[i + delta]);
    st += d.translation().squaredNorm();
    const double a = Eigen::AngleAxisd(d.linear()).angle() * 180.0 / 3.14159265358979323846;
    sr += a * a;
  }
  return {std::sqrt(st / double(n)), std::sqrt(sr / double(n))};
}

}  // namespace vmpp_examples
