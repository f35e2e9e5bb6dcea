// vmpp examples — smooth ground-truth trajectory for the simulator: a closed path of straight
// segments joined by corners of radius r, travelled at a speed that ramps up smoothly after a static
// interval, with a small vertical bob and roll/pitch sway so that all six degrees of freedom and the
// IMU are excited. A corner is a circular arc (transition_m = 0, the default), whose yaw rate steps
// from 0 to v/r at once, an infinite angular acceleration that no vehicle or walker makes; or it is
// entered and left along a clothoid (Euler spiral) over which the curvature ramps linearly between 0
// and 1/r, which keeps the yaw rate and the lateral acceleration continuous. Body velocity, angular
// rate and acceleration come from central differences of the analytic pose (step 1 ms: error ~1e-7
// of the value, far below sensor noise).
#pragma once

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include <Eigen/Geometry>

namespace vmpp_sim {

inline constexpr double kPi = 3.14159265358979323846;

struct TrajectorySettings {
  std::vector<Eigen::Vector2d> waypoints;  ///< corners of the closed path (x, y), m; ≥ 3
  double corner_radius_m = 2.0;            ///< radius of the corner's middle (and tightest) part
  /// Length of the clothoid at each end of a corner, m: the curvature ramps from 0 to 1/r over it, so
  /// the yaw rate ramps to v/r in transition_m / v seconds. 0: circular arcs. At most r times the
  /// corner's turn (then the corner is two clothoids and no arc).
  double transition_m = 0.0;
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
    if (!(s.transition_m >= 0) || !std::isfinite(s.transition_m))
      throw std::invalid_argument("TrajectorySettings: transition_m must be finite and >= 0");
    // Each corner i: tangent points on the incoming and outgoing edges at distance d from the corner.
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d prev = s.waypoints[(i + n - 1) % n], c = s.waypoints[i], next = s.waypoints[(i + 1) % n];
      const Eigen::Vector2d u_in = (c - prev).normalized(), u_out = (next - c).normalized();
      const double turn = std::atan2(u_in.x() * u_out.y() - u_in.y() * u_out.x(), u_in.dot(u_out));
      Corner k;
      k.theta = std::abs(turn);
      k.r = s.corner_radius_m;
      k.L = std::min(s.transition_m, k.r * k.theta);
      k.Lc = k.r * k.theta - k.L;
      k.length = k.L > 0 ? 2 * k.L + k.Lc : k.r * k.theta;
      if (k.L > 0) k.tabulate();
      // The corner is symmetric about the bisector, so its end lies at d (1 + cos θ, sin θ) from its
      // start in the frame of the incoming edge, d being the distance of both ends from the waypoint.
      const double d = k.L > 0 ? k.localPosition(k.length).x() / (1 + std::cos(k.theta))
                               : s.corner_radius_m * std::tan(k.theta / 2);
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
      Segment arc{true, i, length_, k.length};
      length_ += arc.length;
      segs_.push_back(arc);
      // The corners' ends overlap where the straight between them would run backwards.
      const Eigen::Vector2d edge = s.waypoints[(i + 1) % n] - s.waypoints[i];
      Segment line{false, i, length_, (nk.start - k.end).norm()};
      if ((nk.start - k.end).dot(edge) < 0)
        throw std::invalid_argument("TrajectorySettings: corner radius or transition too long for the path");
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
    if (g.arc && k.L > 0) {
      const double sign = k.turn > 0 ? 1.0 : -1.0;
      heading = k.heading_in + sign * k.heading(w);
      const Eigen::Vector2d q = k.localPosition(w);
      xy = k.start + Eigen::Rotation2Dd(k.heading_in) * Eigen::Vector2d(q.x(), sign * q.y());
    } else if (g.arc) {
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
    double theta = 0, r = 1, L = 0, Lc = 0, length = 0;  ///< |turn|, radius, clothoid and arc lengths
    /// Heading change ψ(w) after w metres into the corner (turning left): the curvature w / (r L) on
    /// the entry clothoid, 1/r on the arc, and the mirror image on the exit.
    double heading(double w) const {
      if (w <= L) return w * w / (2 * r * L);
      if (w <= L + Lc) return L / (2 * r) + (w - L) / r;
      const double v = length - w;
      return theta - v * v / (2 * r * L);
    }
    /// Position after w metres, in the frame of the corner's start (x along the incoming edge, y to
    /// the inside of the turn): ∫₀ʷ (cos ψ, sin ψ) ds, from the tabulated node below w plus a 5-point
    /// Gauss–Legendre rule on the rest (error ~1e-15 m, so that central differences of the pose give
    /// the IMU its acceleration as they do on straights and arcs).
    Eigen::Vector2d localPosition(double w) const {
      w = std::clamp(w, 0.0, length);
      const std::size_t j = std::min(nodes.size() - 1, static_cast<std::size_t>(w / kNodeStep));
      return nodes[j] + integral(static_cast<double>(j) * kNodeStep, w);
    }
    void tabulate() {
      nodes.assign(1, Eigen::Vector2d::Zero());
      for (std::size_t j = 0; static_cast<double>(j + 1) * kNodeStep <= length; ++j) {
        const double a = static_cast<double>(j) * kNodeStep, b = static_cast<double>(j + 1) * kNodeStep;
        nodes.push_back(nodes.back() + integral(a, b));
      }
    }
    /// ∫ₐᵇ (cos ψ, sin ψ) ds for b − a ≤ kNodeStep, split where the curvature has a kink.
    Eigen::Vector2d integral(double a, double b) const {
      static constexpr double kX[5] = {-0.9061798459386640, -0.5384693101056831, 0.0, 0.5384693101056831,
                                       0.9061798459386640};
      static constexpr double kW[5] = {0.2369268850561891, 0.4786286704993665, 0.5688888888888889,
                                       0.4786286704993665, 0.2369268850561891};
      Eigen::Vector2d p = Eigen::Vector2d::Zero();
      const double cuts[3] = {L, L + Lc, b};
      for (const double c : cuts) {
        const double e = std::min(c, b);
        if (e <= a) continue;
        const double h = e - a;
        for (int q = 0; q < 5; ++q) {
          const double psi = heading(a + 0.5 * h * (1 + kX[q]));
          p += 0.5 * h * kW[q] * Eigen::Vector2d(std::cos(psi), std::sin(psi));
        }
        a = e;
      }
      return p;
    }
    static constexpr double kNodeStep = 0.05;
    std::vector<Eigen::Vector2d> nodes;  ///< localPosition at multiples of kNodeStep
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
