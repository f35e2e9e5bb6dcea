// vmpp examples — KITTI odometry layout: DIR/velodyne/NNNNNN.bin (float32 x y z intensity),
// optional DIR/times.txt (seconds) and a poses file (one 3x4 row-major T_world_scan per line).
// Errors throw std::runtime_error("<path>: <problem>").
#pragma once

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace vmpp_examples {

/// Reads a file of little-endian float32 records of `floats_per_record` values each (`layout` names
/// them for the error message). Throws naming the file when it cannot be read or is truncated.
inline std::vector<float> readFloat32Records(const std::string& path, std::size_t floats_per_record,
                                             const std::string& layout) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw std::runtime_error(path + ": cannot open file");
  const std::streamsize bytes = in.tellg();
  const auto record = static_cast<std::streamsize>(4 * floats_per_record);
  if (bytes % record != 0)
    throw std::runtime_error(path + ": truncated scan (" + std::to_string(bytes) + " bytes is not a multiple of " +
                             std::to_string(record) + ", the size of " + layout + ")");
  std::vector<float> raw(static_cast<std::size_t>(bytes / 4));
  in.seekg(0);
  in.read(reinterpret_cast<char*>(raw.data()), bytes);
  if (in.gcount() != bytes) throw std::runtime_error(path + ": read failed");
  return raw;
}

/// Reads a KITTI velodyne .bin scan: x y z (metres, sensor frame) of each float32 quadruple.
inline std::vector<Eigen::Vector3f> readKittiBin(const std::string& path) {
  const std::vector<float> raw = readFloat32Records(path, 4, "x y z intensity float32");
  std::vector<Eigen::Vector3f> pts;
  pts.reserve(raw.size() / 4);
  for (std::size_t i = 0; i + 3 < raw.size(); i += 4) pts.emplace_back(raw[i], raw[i + 1], raw[i + 2]);
  return pts;
}

/// The rigid transform of a printed [R | t] (the first three rows of M), R re-orthonormalised (printed
/// digits); empty, with `why` set ("is not finite", "is not a rotation", "is a reflection, not a
/// rotation (determinant -1)"), when it is not one.
inline std::optional<Eigen::Isometry3d> rigidFromPrinted(const Eigen::Matrix4d& M, std::string& why) {
  if (!M.allFinite()) {
    why = "is not finite";
    return std::nullopt;
  }
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-3) {
    why = "is not a rotation";
    return std::nullopt;
  }
  if (R.determinant() < 0) {
    why = "is a reflection, not a rotation (determinant -1)";
    return std::nullopt;
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  T.linear() = svd.matrixU() * svd.matrixV().transpose();
  T.translation() = M.topRightCorner<3, 1>();
  return T;
}

/// Whether a text line holds nothing but blanks (spaces, tabs, a carriage return).
inline bool blankLine(const std::string& line) { return line.find_first_not_of(" \t\r") == std::string::npos; }

/// Reads exactly `count` numbers of a text line into `out`; false when it holds fewer, more, or
/// anything that is not a number.
inline bool exactNumbers(const std::string& line, double* out, std::size_t count) {
  std::istringstream ls(line);
  for (std::size_t i = 0; i < count; ++i)
    if (!(ls >> out[i])) return false;
  std::string rest;
  return !(ls >> rest);
}

/// Reads KITTI poses from a stream: 12 numbers a line, the first three rows of T_world_scan; `path`
/// (the file) begins every error message.
inline std::vector<Eigen::Isometry3d> readKittiPoses(std::istream& in, const std::string& path) {
  std::vector<Eigen::Isometry3d> poses;
  std::string line;
  for (std::size_t n = 1; std::getline(in, line); ++n) {
    if (blankLine(line)) continue;
    std::istringstream ls(line);
    Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
    for (int i = 0; i < 12; ++i)
      if (!(ls >> M(i / 4, i % 4))) throw std::runtime_error(path + ": line " + std::to_string(n) + " has fewer than 12 numbers");
    std::string why;
    const auto T = rigidFromPrinted(M, why);
    if (!T) throw std::runtime_error(path + ": line " + std::to_string(n) + " " + why);
    poses.push_back(*T);
  }
  return poses;
}

/// Reads a KITTI pose file (readKittiPoses(stream)), "cannot open file" for a missing one.
inline std::vector<Eigen::Isometry3d> readKittiPoses(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open file");
  return readKittiPoses(in, path);
}

/// A KITTI-layout sequence: scan files in order, times (when times.txt exists) and reference poses
/// (when a poses file is given or DIR/poses.txt exists). Counts must agree.
struct KittiSequence {
  std::vector<std::string> scan_files;
  std::vector<double> times;
  std::vector<Eigen::Isometry3d> poses;
};

inline KittiSequence openKittiSequence(const std::string& dir, const std::string& poses_path = "") {
  namespace fs = std::filesystem;
  const fs::path velo = fs::path(dir) / "velodyne";
  if (!fs::is_directory(dir)) throw std::runtime_error(dir + ": no such folder");
  if (!fs::is_directory(velo)) throw std::runtime_error(velo.string() + ": no such folder (expected DIR/velodyne/*.bin)");
  KittiSequence seq;
  for (const auto& e : fs::directory_iterator(velo))
    if (e.is_regular_file() && e.path().extension() == ".bin") seq.scan_files.push_back(e.path().string());
  std::sort(seq.scan_files.begin(), seq.scan_files.end());
  if (seq.scan_files.empty()) throw std::runtime_error(velo.string() + ": no .bin scans");
  const fs::path times = fs::path(dir) / "times.txt";
  if (fs::exists(times)) {
    std::ifstream in(times);
    if (!in) throw std::runtime_error(times.string() + ": cannot open file");
    std::string line;
    for (std::size_t n = 1; std::getline(in, line); ++n) {
      if (blankLine(line)) continue;
      double t;
      if (!exactNumbers(line, &t, 1))
        throw std::runtime_error(times.string() + ": line " + std::to_string(n) + " is not one number (a scan's time, s)");
      if (!seq.times.empty() && !(t > seq.times.back()))
        throw std::runtime_error(times.string() + ": time " + std::to_string(seq.times.size() + 1) + " (" + std::to_string(t) +
                                 " s) is not later than the one before");
      seq.times.push_back(t);
    }
    if (seq.times.size() != seq.scan_files.size())
      throw std::runtime_error(times.string() + ": " + std::to_string(seq.times.size()) + " times for " +
                               std::to_string(seq.scan_files.size()) + " scans");
  }
  const std::string pp = !poses_path.empty() ? poses_path : ((fs::path(dir) / "poses.txt").string());
  if (!poses_path.empty() || fs::exists(pp)) {
    seq.poses = readKittiPoses(pp);
    if (seq.poses.size() != seq.scan_files.size())
      throw std::runtime_error(pp + ": " + std::to_string(seq.poses.size()) + " poses for " +
                               std::to_string(seq.scan_files.size()) + " scans");
  }
  return seq;
}

}  // namespace vmpp_examples
