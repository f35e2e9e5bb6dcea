// vmpp examples — a LiDAR + IMU sequence, either simulated on demand or read from disk, and the
// on-disk layout vmpp_sim writes (KITTI-like, with per-point times):
//   velodyne/NNNNNN.bin   float32 x y z dt per point (LiDAR frame; dt = seconds after the scan start)
//   times.txt             scan start and end times, seconds, one scan a line
//   imu.csv               header line, then t,gx,gy,gz,ax,ay,az (s, rad/s, m/s², body frame)
//   ground_truth.tum      T_world_body at every scan end (TUM: t x y z qx qy qz qw)
//   calibration.txt       T_body_lidar, 3 rows of 4 numbers
#pragma once

#include <cmath>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <fstream>
#include <iomanip>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "datasets/kitti.hpp"
#include "sim/simulator.hpp"

namespace vmpp_sim {

struct Sequence {
  std::vector<ImuSample> imu;
  Eigen::Isometry3d T_body_lidar = Eigen::Isometry3d::Identity();
  std::shared_ptr<Simulator> sim;  ///< simulated on demand, or
  std::vector<std::string> scan_files;
  std::vector<double> t_start, t_end;
  std::vector<double> gt_times;
  std::vector<Eigen::Isometry3d> gt_poses;

  std::size_t scanCount() const { return sim ? sim->scanCount() : scan_files.size(); }
  bool hasGroundTruth() const { return sim || !gt_poses.empty(); }
  /// Ground-truth T_world_body at t (from disk: interpolated between the poses before and after t,
  /// linearly in position and by slerp in rotation; the nearest end pose outside them, which
  /// readSequence does not let happen at a scan's end).
  Eigen::Isometry3d groundTruth(double t) const {
    if (sim) return sim->trajectory().pose(t);
    if (gt_times.empty()) throw std::logic_error("Sequence::groundTruth: no ground truth");
    const auto hi = std::lower_bound(gt_times.begin(), gt_times.end(), t);
    if (hi == gt_times.begin()) return gt_poses.front();
    if (hi == gt_times.end()) return gt_poses.back();
    const std::size_t k = static_cast<std::size_t>(hi - gt_times.begin());
    const double u = (t - gt_times[k - 1]) / (gt_times[k] - gt_times[k - 1]);
    const Eigen::Quaterniond q0(gt_poses[k - 1].linear()), q1(gt_poses[k].linear());
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = q0.slerp(u, q1).toRotationMatrix();
    T.translation() = (1.0 - u) * gt_poses[k - 1].translation() + u * gt_poses[k].translation();
    return T;
  }
  SimulatedScan scan(std::size_t i) const;
};

inline Sequence simulateLazy(const SimSettings& s) {
  Sequence q;
  q.sim = std::make_shared<Simulator>(s);
  q.imu = q.sim->imu();
  q.T_body_lidar = s.T_body_lidar;
  return q;
}

inline SimulatedScan Sequence::scan(std::size_t i) const {
  if (sim) return sim->scan(i);
  SimulatedScan out;
  out.t_start = t_start.at(i);
  out.t_end = t_end.at(i);
  const std::vector<float> raw = vmpp_examples::readFloat32Records(scan_files.at(i), 4, "x y z dt float32");
  for (std::size_t k = 0; k + 3 < raw.size(); k += 4) {
    out.points_lidar.emplace_back(raw[k], raw[k + 1], raw[k + 2]);
    out.dt_s.push_back(raw[k + 3]);
  }
  return out;
}

inline void writeSequence(Simulator& sim, const std::string& dir, const std::function<void(std::size_t, std::size_t)>& progress = {}) {
  namespace fs = std::filesystem;
  fs::create_directories(fs::path(dir) / "velodyne");
  const std::size_t n = sim.scanCount();
  std::ofstream times(fs::path(dir) / "times.txt"), gt(fs::path(dir) / "ground_truth.tum");
  times << std::setprecision(12);
  gt << std::setprecision(12);
  for (std::size_t i = 0; i < n; ++i) {
    const SimulatedScan s = sim.scan(i);
    char name[32];
    std::snprintf(name, sizeof name, "%06zu.bin", i);
    std::ofstream b(fs::path(dir) / "velodyne" / name, std::ios::binary);
    for (std::size_t k = 0; k < s.points_lidar.size(); ++k) {
      const float rec[4] = {s.points_lidar[k].x(), s.points_lidar[k].y(), s.points_lidar[k].z(), s.dt_s[k]};
      b.write(reinterpret_cast<const char*>(rec), sizeof rec);
    }
    if (!b) throw std::runtime_error((fs::path(dir) / "velodyne" / name).string() + ": cannot write");
    times << s.t_start << ' ' << s.t_end << '\n';
    const Eigen::Isometry3d T = sim.trajectory().pose(s.t_end);
    const Eigen::Quaterniond q(T.linear());
    gt << s.t_end << ' ' << T.translation().x() << ' ' << T.translation().y() << ' ' << T.translation().z() << ' ' << q.x()
       << ' ' << q.y() << ' ' << q.z() << ' ' << q.w() << '\n';
    if (progress) progress(i + 1, n);
  }
  std::ofstream imu(fs::path(dir) / "imu.csv");
  imu << std::setprecision(12) << "t,gx,gy,gz,ax,ay,az\n";
  for (const auto& m : sim.imu())
    imu << m.t << ',' << m.gyro_radps.x() << ',' << m.gyro_radps.y() << ',' << m.gyro_radps.z() << ',' << m.acc_mps2.x()
        << ',' << m.acc_mps2.y() << ',' << m.acc_mps2.z() << '\n';
  std::ofstream cal(fs::path(dir) / "calibration.txt");
  cal << std::setprecision(12);
  const Eigen::Matrix4d M = sim.settings().T_body_lidar.matrix();
  for (int r = 0; r < 3; ++r) cal << M(r, 0) << ' ' << M(r, 1) << ' ' << M(r, 2) << ' ' << M(r, 3) << '\n';
  if (!times || !gt || !imu || !cal) throw std::runtime_error(dir + ": cannot write the sequence files");
}

/// Reads the layout above; every problem names the file (and line).
inline Sequence readSequence(const std::string& dir) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(dir)) throw std::runtime_error(dir + ": no such folder");
  Sequence q;
  const fs::path velo = fs::path(dir) / "velodyne";
  if (!fs::is_directory(velo)) throw std::runtime_error(velo.string() + ": no such folder (expected DIR/velodyne/*.bin)");
  for (const auto& e : fs::directory_iterator(velo))
    if (e.path().extension() == ".bin") q.scan_files.push_back(e.path().string());
  std::sort(q.scan_files.begin(), q.scan_files.end());
  if (q.scan_files.empty()) throw std::runtime_error(velo.string() + ": no .bin scans");
  const auto open = [&](const std::string& name) {
    std::ifstream f(fs::path(dir) / name);
    if (!f) throw std::runtime_error((fs::path(dir) / name).string() + ": cannot open file");
    return f;
  };
  {
    auto f = open("times.txt");
    const std::string name = (fs::path(dir) / "times.txt").string();
    std::string line;
    for (std::size_t n = 1; std::getline(f, line); ++n) {
      if (vmpp_examples::blankLine(line)) continue;
      double ab[2];
      if (!vmpp_examples::exactNumbers(line, ab, 2))
        throw std::runtime_error(name + ": line " + std::to_string(n) + " is not two numbers (start and end of a scan, s)");
      const double a = ab[0], b = ab[1];
      if (!(b >= a) || (!q.t_start.empty() && !(a > q.t_start.back())))
        throw std::runtime_error(name + ": line " + std::to_string(n) +
                                 ": a scan must not end before it starts, and must start after the scan before");
      q.t_start.push_back(a);
      q.t_end.push_back(b);
    }
    if (q.t_start.size() != q.scan_files.size())
      throw std::runtime_error(name + ": " + std::to_string(q.t_start.size()) +
                               " scan times for " + std::to_string(q.scan_files.size()) + " scans");
  }
  // The earliest and latest scan ends: the IMU and the ground truth must reach them.
  const double t_first = *std::min_element(q.t_end.begin(), q.t_end.end());
  const double t_last = *std::max_element(q.t_end.begin(), q.t_end.end());
  {
    auto f = open("imu.csv");
    std::string line;
    std::getline(f, line);  // header
    for (std::size_t n = 2; std::getline(f, line); ++n) {
      if (line.empty()) continue;
      for (char& c : line)
        if (c == ',') c = ' ';
      std::istringstream ls(line);
      ImuSample m;
      if (!(ls >> m.t >> m.gyro_radps.x() >> m.gyro_radps.y() >> m.gyro_radps.z() >> m.acc_mps2.x() >> m.acc_mps2.y() >>
            m.acc_mps2.z()))
        throw std::runtime_error((fs::path(dir) / "imu.csv").string() + ": line " + std::to_string(n) + " does not hold 7 numbers");
      if (!q.imu.empty() && !(m.t > q.imu.back().t))
        throw std::runtime_error((fs::path(dir) / "imu.csv").string() + ": line " + std::to_string(n) + ": time " +
                                 std::to_string(m.t) + " s is not after the previous sample's");
      q.imu.push_back(m);
    }
    if (q.imu.empty()) throw std::runtime_error((fs::path(dir) / "imu.csv").string() + ": no IMU samples");
    // Every scan is propagated to its end on the IMU (lidar_inertial_odometry.hpp).
    if (q.imu.back().t < t_last - 1e-9)
      throw std::runtime_error((fs::path(dir) / "imu.csv").string() + ": the samples end at " + std::to_string(q.imu.back().t) +
                               " s, before the last scan does (" + std::to_string(t_last) + " s)");
  }
  if (fs::exists(fs::path(dir) / "calibration.txt")) {
    auto f = open("calibration.txt");
    Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
    const std::string name = (fs::path(dir) / "calibration.txt").string();
    for (int i = 0; i < 12; ++i)
      if (!(f >> M(i / 4, i % 4))) throw std::runtime_error(name + ": fewer than 12 numbers");
    std::string why;
    const auto T = vmpp_examples::rigidFromPrinted(M, why);
    if (!T) throw std::runtime_error(name + ": T_body_lidar's first three columns are not a rotation");
    q.T_body_lidar = *T;
  }
  if (fs::exists(fs::path(dir) / "ground_truth.tum")) {
    auto f = open("ground_truth.tum");
    const std::string name = (fs::path(dir) / "ground_truth.tum").string();
    std::string line;
    for (std::size_t n = 1; std::getline(f, line); ++n) {
      if (vmpp_examples::blankLine(line) || line[line.find_first_not_of(" \t")] == '#') continue;
      std::istringstream ls(line);
      double t, x, y, z, qx, qy, qz, qw;
      const auto bad = [&](const std::string& why) { throw std::runtime_error(name + ": line " + std::to_string(n) + " " + why); };
      if (!(ls >> t >> x >> y >> z >> qx >> qy >> qz >> qw)) bad("does not hold 8 numbers (t x y z qx qy qz qw)");
      const Eigen::Quaterniond rot(qw, qx, qy, qz);
      if (!std::isfinite(t) || !Eigen::Vector3d(x, y, z).allFinite() || !rot.coeffs().allFinite()) bad("is not finite");
      // TUM writers print unit quaternions; a norm far from 1 is a corrupt line, not rounding.
      if (std::abs(rot.norm() - 1.0) > 1e-3) bad("has a quaternion of norm " + std::to_string(rot.norm()) + ", not 1");
      if (!q.gt_times.empty() && !(t > q.gt_times.back())) bad("is not later than the line before");
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = rot.normalized().toRotationMatrix();
      T.translation() = Eigen::Vector3d(x, y, z);
      q.gt_times.push_back(t);
      q.gt_poses.push_back(T);
    }
    // groundTruth() interpolates between the poses, and is asked at every scan's end.
    if (q.gt_times.empty() || q.gt_times.front() > t_first + 1e-9 || q.gt_times.back() < t_last - 1e-9)
      throw std::runtime_error(name + ": " +
                               (q.gt_times.empty() ? std::string("no poses")
                                                   : "the poses span " + std::to_string(q.gt_times.front()) + " to " +
                                                         std::to_string(q.gt_times.back()) + " s") +
                               ", but the scans end from " + std::to_string(t_first) + " to " + std::to_string(t_last) +
                               " s");
  }
  return q;
}

}  // namespace vmpp_sim
