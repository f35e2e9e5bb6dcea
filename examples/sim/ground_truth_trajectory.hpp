// vmpp examples — smooth ground-truth trajectory for the simulator: a closed path of straight
// segments joined by circular arcs (corners rounded with radius r), travelled at a speed that ramps up
// smoothly after a static interval, with a small vertical bob and roll/pitch sway so that all six
// degrees of freedom and the IMU are excited. Body velocity, angular rate and acceleration come from
// central differences of the analytic pose (step 1 ms: error ~1e-7 of the value, far below sensor
// noise).
#pragma once

#include <cmath>
#include <stdexcept>
#include <vector>

#include <Eigen/Geometry>

namespace vmpp_sim {

inline constexpr double kPi = 3.14159265358979323846;

struct TrajectorySettings {
  std::vector<Eigen::Vector2d> waypoints;  ///< corners of the closed path (x, y), m; ≥ 3
  double corner_radius_m = 2.0;
  double height_m = 1.0;                   ///< sensor height above z = 0
  double speed_mps = 1.5;
  double static_s = 2.0;                   ///< standing still at the start (IMU initialisation)
  double ramp_s = 3.0;                     ///< speed ramp after the static interval
  double bob_amplitude_m = 0.05;           ///< vertical oscillation
  double sway_amplitude_rad = 0.03;        ///< roll and pitch oscillation
  double laps = 1.0;
};

class GroundTruthTrajectory {
 public:
  explicit GroundTruthTrajectory(const TrajectorySettings& s) : s_(s) {
    const std::size_t n = s.waypoints.size();
    if (n < 3) throw std::invalid_argument("TrajectorySettings::waypoints needs at least 3 corners");
    if (!(s.speed_mps > 0) || !(s.corner_radius_m > 0) || !(s.laps > 0))
      throw std::invalid_argument("TrajectorySettings: speed, corner radius and laps must be > 0");
    // Each corner i: tangent points on the incoming and outgoing edges at distance d from the corner.
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d prev = s.waypoints[(i + n - 1) % n], c = s.waypoints[i], next = s.waypoints[(i + 1) % n];
      const Eigen::Vector2d u_in = (c - prev).normalized(), u_out = (next - c).normalized();
      const double turn = std::atan2(u_in.x() * u_out.y() - u_in.y() * u_out.x(), u_in.dot(u_out));
      const double d = s.corner_radius_m * std::tan(std::abs(turn) / 2);
      Corner k;
      k.start = c - d * u_in;
      k.end = c + d * u_out;
      k.turn = turn;
      k.heading_in = std::atan2(u_in.y(), u_in.x());
      const Eigen::Vector2d left(-u_in.y(), u_in.x());
      k.centre = k.start + (turn > 0 ? 1.0 : -1.0) * s.corner_radius_m * left;
      corners_.push_back(k);
    }
    // Segments: arc of corner i, then the straight from corner i's end to corner i+1's start.
    for (std::size_t i = 0; i < n; ++i) {
      const Corner& k = corners_[i];
      const Corner& nk = corners_[(i + 1) % n];
      Segment arc{true, i, length_, s.corner_radius_m * std::abs(k.turn)};
      length_ += arc.length;
      segs_.push_back(arc);
      Segment line{false, i, length_, (nk.start - k.end).norm()};
      if (line.length < 0) throw std::invalid_argument("TrajectorySettings: corner radius too large for the path");
      length_ += line.length;
      segs_.push_back(line);
    }
    start_offset_ = segs_[1].begin + segs_[1].length / 2;  // start halfway along the first straight
    duration_ = s.static_s + s.ramp_s / 2 + s.laps * length_ / s.speed_mps + s.ramp_s / 2 + 1.0;
  }

  double loopLength() const { return length_; }
  /// Time at which the path ends (after slowing down and a 1 s stop).
  double duration() const { return duration_; }

  /// Distance travelled along the path at time t (speed ramps up and down with a raised cosine).
  double distance(double t) const {
    const double v = s_.speed_mps, Tr = s_.ramp_s;
    const double total = s_.laps * length_;
    const double t1 = s_.static_s, t2 = t1 + Tr, cruise = (total - v * Tr) / v;
    auto rampDist = [&](double tau) { return v * Tr * (tau - std::sin(kPi * tau) / kPi) / 2; };
    if (t <= t1) return 0.0;
    if (t <= t2) return rampDist((t - t1) / Tr);
    if (t <= t2 + cruise) return v * Tr / 2 + v * (t - t2);
    const double t3 = t2 + cruise;
    if (t <= t3 + Tr) {
      const double tau = (t - t3) / Tr;
      return v * Tr / 2 + v * cruise + v * Tr * (tau + std::sin(kPi * tau) / kPi) / 2;
    }
    return total;
  }

  /// T_world_body at time t (body x forward along the path, z up).
  Eigen::Isometry3d pose(double t) const {
    const double s = distance(t);
    double u = std::fmod(s + start_offset_, length_);
    if (u < 0) u += length_;
    std::size_t j = 0;
    while (j + 1 < segs_.size() && u >= segs_[j + 1].begin) ++j;
    const Segment& g = segs_[j];
    const Corner& k = corners_[g.corner];
    const double w = u - g.begin;
    Eigen::Vector2d xy;
    double heading;
    if (g.arc) {
      const double sign = k.turn > 0 ? 1.0 : -1.0;
      const double phi = sign * w / s_.corner_radius_m;
      heading = k.heading_in + phi;
      const Eigen::Vector2d r0 = k.start - k.centre;
      xy = k.centre + Eigen::Rotation2Dd(phi) * r0;
    } else {
      const Corner& nk = corners_[(g.corner + 1) % corners_.size()];
      const Eigen::Vector2d dir = (nk.start - k.end).normalized();
      heading = std::atan2(dir.y(), dir.x());
      xy = k.end + w * dir;
    }
    const double moving = s > 0 ? 1.0 : 0.0;
    const double z = s_.height_m + moving * s_.bob_amplitude_m * std::sin(2 * kPi * s / 3.7);
    const double roll = moving * s_.sway_amplitude_rad * std::sin(2 * kPi * s / 5.3);
    const double pitch = moving * s_.sway_amplitude_rad * std::sin(2 * kPi * s / 4.1);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = (Eigen::AngleAxisd(heading, Eigen::Vector3d::UnitZ()) *
                  Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                     .toRotationMatrix();
    T.translation() = Eigen::Vector3d(xy.x(), xy.y(), z);
    return T;
  }

  /// Angular rate in the body frame, rad/s.
  Eigen::Vector3d angularVelocityBody(double t) const {
    const double h = 1e-3;
    const Eigen::AngleAxisd aa(pose(t - h).linear().transpose() * pose(t + h).linear());
    return aa.axis() * aa.angle() / (2 * h);
  }
  /// Acceleration in the world frame, m/s².
  Eigen::Vector3d accelerationWorld(double t) const {
    const double h = 1e-3;
    return (pose(t + h).translation() - 2 * pose(t).translation() + pose(t - h).translation()) / (h * h);
  }
  Eigen::Vector3d velocityWorld(double t) const {
    const double h = 1e-3;
    return (pose(t + h).translation() - pose(t - h).translation()) / (2 * h);
  }

 private:
  struct Corner {
    Eigen::Vector2d start, end, centre;
    double turn = 0, heading_in = 0;
  };
  struct Segment {
    bool arc;
    std::size_t corner;
    double begin, length;
  };
  TrajectorySettings s_;
  std::vector<Corner> corners_;
  std::vector<Segment> segs_;
  double length_ = 0, duration_ = 0, start_offset_ = 0;
};

}  // namespace vmpp_sim
