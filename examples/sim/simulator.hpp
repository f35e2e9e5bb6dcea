// vmpp examples — LiDAR and IMU simulation over a scene and a ground-truth trajectory.
//
// LiDARs (each point cast from the sensor pose at its own time, so motion during the sweep is real):
//   spinning: 32 beams from −25° to +15° (VLP-32C-like), 1024 azimuths per turn, 10 Hz;
//   rosette:  a forward-looking non-repetitive pattern (Livox-like) from two counter-rotating prisms,
//             70° circular field of view, 20 000 points per 0.1 s.
// Noise: range σ and bearing σ (defaults equal vmpp::PointNoiseSettings' defaults, 2 cm and 0.1°).
// IMU at 200 Hz: specific force f = R_wbᵀ(a_w − g) and body rate, plus white noise and bias random walk.
// Everything is deterministic from the seed.
#pragma once

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "sim/ground_truth_trajectory.hpp"
#include "sim/scene.hpp"
#include "sim/scenes.hpp"

namespace vmpp_sim {

enum class LidarType { kSpinning, kRosette };

inline LidarType lidarTypeFromName(const std::string& n) {
  if (n == "spinning") return LidarType::kSpinning;
  if (n == "rosette") return LidarType::kRosette;
  throw std::invalid_argument("unknown LiDAR '" + n + "' (spinning, rosette)");
}

struct ImuSample {
  double t = 0;
  Eigen::Vector3d gyro_radps = Eigen::Vector3d::Zero();  ///< body angular rate
  Eigen::Vector3d acc_mps2 = Eigen::Vector3d::Zero();    ///< specific force, body frame
};

struct SimulatedScan {
  double t_start = 0, t_end = 0;
  std::vector<Eigen::Vector3f> points_lidar;  ///< LiDAR frame at the point's own time
  std::vector<float> dt_s;                    ///< time of each point after t_start
};

struct SimSettings {
  std::string scene = "corridor";
  LidarType lidar = LidarType::kSpinning;
  unsigned seed = 1;
  double scan_period_s = 0.1;
  double range_stddev_m = 0.02;
  double bearing_stddev_rad = 0.1 * kPi / 180.0;
  double max_range_m = 100.0;
  double min_range_m = 0.5;
  double imu_rate_hz = 200.0;
  double gyro_noise_density = 1.7e-4;      ///< rad/s/√Hz
  double acc_noise_density = 2.0e-3;       ///< m/s²/√Hz
  double gyro_bias_walk = 2.0e-5;          ///< rad/s²/√Hz
  double acc_bias_walk = 3.0e-4;           ///< m/s³/√Hz
  Eigen::Vector3d gyro_bias0 = Eigen::Vector3d(0.002, -0.003, 0.0015);
  Eigen::Vector3d acc_bias0 = Eigen::Vector3d(0.05, -0.03, 0.04);
  Eigen::Vector3d gravity_world = Eigen::Vector3d(0, 0, -9.81);
  /// T_body_lidar: the LiDAR's pose in the IMU (body) frame.
  Eigen::Isometry3d T_body_lidar = Eigen::Translation3d(0.05, 0.0, 0.10) * Eigen::Isometry3d::Identity();
  double duration_s = 0;  ///< 0: the whole path
  double laps = 0;        ///< times round the scene's loop; 0: the scene's own (dynamic 2, the others 1)
  /// Time over which the yaw rate ramps to its value in a corner, s: a clothoid of speed × this at each
  /// end of every corner of the path (TrajectorySettings::transition_m). 0: circular arcs, whose yaw
  /// rate steps (the default, and the path every figure of the README was measured on unless it says
  /// otherwise).
  double corner_transition_s = 0;
};

/// The command-line help of SimSettings::corner_transition_s (--corner-transition in vmpp_sim,
/// vmpp_lo and vmpp_lio).
inline constexpr char kCornerTransitionHelp[] =
    "seconds over which the yaw rate ramps to its value in a corner, along a clothoid at each end (0: circular "
    "arcs, whose yaw rate steps)";

class Simulator {
 public:
  explicit Simulator(const SimSettings& s) : s_(s), spec_(sceneFor(s)), traj_(spec_.path), rng_(s.seed) {
    if (!(s.scan_period_s > 0) || !(s.imu_rate_hz > 0) || s.range_stddev_m < 0 || s.bearing_stddev_rad < 0)
      throw std::invalid_argument("SimSettings: periods and rates must be > 0 and noise >= 0");
    duration_ = s.duration_s > 0 ? std::min(s.duration_s, traj_.duration()) : traj_.duration();
  }

  const GroundTruthTrajectory& trajectory() const { return traj_; }
  const Scene& scene() const { return spec_.scene; }
  const SimSettings& settings() const { return s_; }
  double duration() const { return duration_; }
  std::size_t scanCount() const { return static_cast<std::size_t>(std::floor(duration_ / s_.scan_period_s + 1e-9)); }

  /// Scan k covers [k·T, (k+1)·T).
  SimulatedScan scan(std::size_t k) {
    SimulatedScan out;
    out.t_start = double(k) * s_.scan_period_s;
    out.t_end = out.t_start + s_.scan_period_s;
    std::mt19937 rng(s_.seed * 7919u + static_cast<unsigned>(k));  // per-scan stream: scans are independent
    std::normal_distribution<double> nr(0, s_.range_stddev_m), nb(0, s_.bearing_stddev_rad);
    std::vector<int> boxes, cyls;
    spec_.scene.cull(traj_.pose(out.t_start).translation(), s_.max_range_m + 5, boxes, cyls);
    // The LiDAR's pose at a firing time (the spinning LiDAR's beams of one azimuth share it).
    const auto poseAt = [&](double dt) -> Eigen::Isometry3d { return traj_.pose(out.t_start + dt) * s_.T_body_lidar; };
    const auto shoot = [&](double dt, const Eigen::Isometry3d& T_wl, const Eigen::Vector3d& dir_lidar,
                           const std::vector<int>& ray_cyls) {
      const double t = out.t_start + dt;
      const double r = spec_.scene.cast(T_wl.translation(), T_wl.linear() * dir_lidar, s_.min_range_m, s_.max_range_m,
                                        t, boxes, ray_cyls);
      if (!(r < s_.max_range_m)) return;
      // Noise: range along the beam, bearing as a small rotation of the beam direction.
      Eigen::Vector3d e1 = dir_lidar.unitOrthogonal(), e2 = dir_lidar.cross(e1);
      const Eigen::Vector3d d = (dir_lidar + nb(rng) * e1 + nb(rng) * e2).normalized();
      out.points_lidar.push_back(((r + nr(rng)) * d).cast<float>());
      out.dt_s.push_back(static_cast<float>(dt));
    };
    if (s_.lidar == LidarType::kSpinning) {
      constexpr int beams = kSpinningBeams, azimuths = kSpinningAzimuths;
      double cos_el[beams], sin_el[beams];
      for (int b = 0; b < beams; ++b) {
        const double el = spinningElevation(b);
        cos_el[b] = std::cos(el);
        sin_el[b] = std::sin(el);
      }
      std::vector<int> fan_cyls;
      for (int a = 0; a < azimuths; ++a) {
        const double dt = spinningFiringTime(a, s_.scan_period_s);
        const double az = spinningAzimuth(a), cos_az = std::cos(az), sin_az = std::sin(az);
        const Eigen::Isometry3d T_wl = poseAt(dt);
        // The 32 beams of an azimuth fan out in a nearly vertical plane: test each cylinder once
        // against the fan's horizontal directions (Scene::cullFan), not once per beam. A fan wider
        // than 90° (the sensor tipped over) keeps every cylinder.
        Eigen::Vector3d dir_lidar[beams];
        for (int b = 0; b < beams; ++b) dir_lidar[b] = Eigen::Vector3d(cos_el[b] * cos_az, cos_el[b] * sin_az, sin_el[b]);
        const Eigen::Matrix3d& R = T_wl.linear();
        Eigen::Vector2d u0 = (R * dir_lidar[0]).head<2>();
        double sin_delta = 0;
        bool fan_ok = u0.norm() > 1e-6;
        if (fan_ok) u0.normalize();
        for (int b = 1; b < beams && fan_ok; ++b) {
          const Eigen::Vector2d u = (R * dir_lidar[b]).head<2>();
          const double n = u.norm();
          if (!(n > 1e-6) || !(u0.dot(u) > 0)) fan_ok = false;
          else sin_delta = std::max(sin_delta, std::abs(u0.x() * u.y() - u0.y() * u.x()) / n);
        }
        if (fan_ok) spec_.scene.cullFan(T_wl.translation(), u0, sin_delta, cyls, fan_cyls);
        const std::vector<int>& beam_cyls = fan_ok ? fan_cyls : cyls;
        for (int b = 0; b < beams; ++b) shoot(dt, T_wl, dir_lidar[b], beam_cyls);
      }
    } else {
      for (int i = 0; i < kRosettePoints; ++i) {
        const double dt = rosetteFiringTime(i, s_.scan_period_s);
        shoot(dt, poseAt(dt), rosetteDirection(out.t_start + dt), cyls);
      }
    }
    return out;
  }

  /// The firing pattern scan() casts, without its noise: each ray's time after the sweep's start and
  /// its direction in the LiDAR frame, in firing order (the spinning LiDAR's 32 beams of an azimuth
  /// share a time).
  struct Ray {
    double dt_s;
    Eigen::Vector3d dir_lidar;
  };
  std::vector<Ray> rays(std::size_t k) const {
    return firingPattern(s_.lidar, double(k) * s_.scan_period_s, s_.scan_period_s);
  }
  /// The same for any LiDAR type and a sweep starting at t_start_s (the rosette's pattern depends on
  /// the absolute time).
  static std::vector<Ray> firingPattern(LidarType lidar, double t_start, double period_s) {
    std::vector<Ray> out;
    if (lidar == LidarType::kSpinning) {
      out.reserve(std::size_t(kSpinningBeams) * kSpinningAzimuths);
      for (int a = 0; a < kSpinningAzimuths; ++a) {
        const double az = spinningAzimuth(a), cos_az = std::cos(az), sin_az = std::sin(az);
        for (int b = 0; b < kSpinningBeams; ++b) {
          const double el = spinningElevation(b), cos_el = std::cos(el);
          out.push_back({spinningFiringTime(a, period_s), Eigen::Vector3d(cos_el * cos_az, cos_el * sin_az, std::sin(el))});
        }
      }
    } else {
      out.reserve(kRosettePoints);
      for (int i = 0; i < kRosettePoints; ++i) {
        const double dt = rosetteFiringTime(i, period_s);
        out.push_back({dt, rosetteDirection(t_start + dt)});
      }
    }
    return out;
  }

  /// The spinning LiDAR: beams from −25° to +15°, azimuth a of kSpinningAzimuths fired at a/azimuths
  /// of the period.
  static constexpr int kSpinningBeams = 32, kSpinningAzimuths = 1024;
  static double spinningElevation(int beam) { return (-25.0 + 40.0 * beam / (kSpinningBeams - 1)) * kPi / 180.0; }
  static double spinningAzimuth(int a) { return 2 * kPi * a / kSpinningAzimuths; }
  static double spinningFiringTime(int a, double period_s) { return period_s * a / kSpinningAzimuths; }
  /// The rosette: kRosettePoints per sweep at even times; the direction at absolute time t from two
  /// counter-rotating prisms (61.3 and −43.7 turns per second) within a 70° circular field.
  static constexpr int kRosettePoints = 20000;
  static double rosetteFiringTime(int i, double period_s) { return period_s * i / kRosettePoints; }
  static Eigen::Vector3d rosetteDirection(double t) {
    const double half_fov = 35.0 * kPi / 180.0, w1 = 2 * kPi * 61.3, w2 = -2 * kPi * 43.7;
    const double ay = half_fov * 0.5 * (std::cos(w1 * t) + std::cos(w2 * t));
    const double az = half_fov * 0.5 * (std::sin(w1 * t) + std::sin(w2 * t));
    return Eigen::Vector3d(1.0, std::tan(ay), std::tan(az)).normalized();
  }

  /// All IMU samples over [0, duration], bias random walk included.
  std::vector<ImuSample> imu() {
    std::vector<ImuSample> out;
    const double dt = 1.0 / s_.imu_rate_hz;
    std::normal_distribution<double> n01(0, 1);
    Eigen::Vector3d bg = s_.gyro_bias0, ba = s_.acc_bias0;
    const double sg = s_.gyro_noise_density / std::sqrt(dt), sa = s_.acc_noise_density / std::sqrt(dt);
    const double wg = s_.gyro_bias_walk * std::sqrt(dt), wa = s_.acc_bias_walk * std::sqrt(dt);
    for (std::size_t k = 0; double(k) * dt <= duration_ + 1e-9; ++k) {
      const double t = double(k) * dt;
      ImuSample m;
      m.t = t;
      const Eigen::Matrix3d R = traj_.pose(t).linear();
      m.gyro_radps = traj_.angularVelocityBody(t) + bg + sg * Eigen::Vector3d(n01(rng_), n01(rng_), n01(rng_));
      m.acc_mps2 = R.transpose() * (traj_.accelerationWorld(t) - s_.gravity_world) + ba +
                   sa * Eigen::Vector3d(n01(rng_), n01(rng_), n01(rng_));
      out.push_back(m);
      bg += wg * Eigen::Vector3d(n01(rng_), n01(rng_), n01(rng_));
      ba += wa * Eigen::Vector3d(n01(rng_), n01(rng_), n01(rng_));
    }
    return out;
  }

 private:
  static SceneSpec sceneFor(const SimSettings& s) {
    if (!(s.laps >= 0)) throw std::invalid_argument("SimSettings: laps must be >= 0 (0: the scene's own)");
    if (!(s.corner_transition_s >= 0) || !std::isfinite(s.corner_transition_s))
      throw std::invalid_argument("SimSettings: corner_transition_s must be finite and >= 0");
    SceneSpec spec = makeScene(s.scene, s.seed);
    if (s.laps > 0) spec.path.laps = s.laps;
    spec.path.transition_m = s.corner_transition_s * spec.path.speed_mps;
    return spec;
  }

  SimSettings s_;
  SceneSpec spec_;
  GroundTruthTrajectory traj_;
  std::mt19937 rng_;
  double duration_ = 0;
};

}  // namespace vmpp_sim
