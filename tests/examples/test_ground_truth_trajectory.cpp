// The simulator's ground-truth path: clothoid corners against circular arcs.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <vmpp/core/so3.hpp>

#include "examples/scratch.hpp"
#include "sim/ground_truth_trajectory.hpp"
#include "sim/scenes.hpp"
#include "sim/sequence_io.hpp"
#include "sim/simulator.hpp"

namespace {

struct PathExtremes {
  double yaw_rate = 0;          ///< largest |ω_z|, rad/s
  double yaw_acceleration = 0;  ///< largest |Δω_z| / Δt between samples, rad/s²
  double jerk_xy = 0;           ///< largest |Δa_xy| / Δt, m/s³
  double off_straight = 0;      ///< largest distance of a pose heading along an edge from that edge's line, m
  std::size_t on_straight = 0;  ///< poses that head along an edge
};

// Samples the path every 2 ms while it cruises (the speed ramps add jerk of their own). The scenes'
// paths are axis-aligned rectangles from (0, 0) to (X, Y), so a pose on a straight heads along ±x or
// ±y and lies on y ∈ {0, Y} or x ∈ {0, X}.
PathExtremes sample(const vmpp_sim::TrajectorySettings& s, const vmpp_sim::GroundTruthTrajectory& tr, double X,
                    double Y) {
  PathExtremes e;
  const double dt = 0.002;
  const double t_begin = s.static_s + s.ramp_s, t_end = tr.duration() - 1.0 - s.ramp_s;
  Eigen::Vector3d w_prev = tr.angularVelocityBody(t_begin), a_prev = tr.accelerationWorld(t_begin);
  for (double t = t_begin + dt; t < t_end; t += dt) {
    const Eigen::Vector3d w = tr.angularVelocityBody(t), a = tr.accelerationWorld(t);
    e.yaw_rate = std::max(e.yaw_rate, std::abs(w.z()));
    e.yaw_acceleration = std::max(e.yaw_acceleration, std::abs(w.z() - w_prev.z()) / dt);
    e.jerk_xy = std::max(e.jerk_xy, (a - a_prev).head<2>().norm() / dt);
    w_prev = w;
    a_prev = a;
    const Eigen::Isometry3d T = tr.pose(t);
    const Eigen::Vector3d fwd = T.linear().col(0);
    const double heading = std::atan2(fwd.y(), fwd.x());
    const double to_axis = std::remainder(heading, vmpp_sim::kPi / 2);
    if (std::abs(to_axis) > 1e-12) continue;
    ++e.on_straight;
    const Eigen::Vector3d p = T.translation();
    const bool along_x = std::abs(std::sin(heading)) < 0.5;
    const double off = along_x ? std::min(std::abs(p.y()), std::abs(p.y() - Y))
                               : std::min(std::abs(p.x()), std::abs(p.x() - X));
    e.off_straight = std::max(e.off_straight, off);
  }
  return e;
}

}  // namespace

TEST_CASE("GroundTruthTrajectory: clothoid corners ramp the yaw rate and keep the straights on their edges", "[sim][trajectory]") {
  struct Case {
    std::string scene;
    double X, Y, transition_m;
  };
  for (const Case& c : {Case{"corridor", 30, 16, 0.75}, Case{"street", 100, 50, 6.0}, Case{"forest", 30, 30, 1.5}}) {
    vmpp_sim::TrajectorySettings s = vmpp_sim::makeScene(c.scene, 1).path;
    const double v = s.speed_mps, r = s.corner_radius_m;
    s.bob_amplitude_m = 0;  // the bob and the sway add rates and accelerations of their own
    s.sway_amplitude_rad = 0;
    s.transition_m = c.transition_m;
    const vmpp_sim::GroundTruthTrajectory clothoid(s);
    s.transition_m = 0;
    const vmpp_sim::GroundTruthTrajectory arcs(s);
    const PathExtremes ec = sample(s, clothoid, c.X, c.Y), ea = sample(s, arcs, c.X, c.Y);
    INFO(c.scene << ": clothoid yaw rate " << ec.yaw_rate << " rad/s, yaw acceleration " << ec.yaw_acceleration
                 << " rad/s2, jerk " << ec.jerk_xy << " m/s3, off the edges " << ec.off_straight << " m; arcs "
                 << ea.yaw_rate << ", " << ea.yaw_acceleration << ", " << ea.jerk_xy << ", " << ea.off_straight);
    // Both reach the corner's yaw rate v / r.
    CHECK(ec.yaw_rate == Approx(v / r).epsilon(1e-6));
    CHECK(ea.yaw_rate == Approx(v / r).epsilon(1e-6));
    // The clothoid ramps it at v² / (r L); the arc steps it within one sample.
    CHECK(ec.yaw_acceleration < 1.001 * v * v / (r * c.transition_m));
    CHECK(ec.yaw_acceleration > 0.9 * v * v / (r * c.transition_m));
    CHECK(ea.yaw_acceleration > 0.4 * (v / r) / 0.002);
    // Lateral jerk on the clothoid: v³ √(κ'² + κ⁴) at its end, κ = 1/r, κ' = 1/(r L).
    const double jerk = v * v * v * std::sqrt(1 / (r * r * c.transition_m * c.transition_m) + 1 / (r * r * r * r));
    CHECK(ec.jerk_xy < 1.001 * jerk);
    CHECK(ea.jerk_xy > 20 * jerk);
    // Every straight lies on its edge, so each corner ends where the next straight begins.
    CHECK(ec.on_straight > 1000);
    CHECK(ec.off_straight < 1e-9);
    CHECK(ea.off_straight < 1e-9);
    // The lap closes in the plane (height and sway follow the distance travelled, so they need not):
    // the clothoid corners are longer than the arcs but begin further from their waypoints, and the
    // loop comes back to where it started, heading the same way.
    const Eigen::Isometry3d T_start = clothoid.pose(1.0), T_end = clothoid.pose(clothoid.duration() - 0.5);
    CHECK((T_end.translation() - T_start.translation()).head<2>().norm() < 1e-9);
    CHECK(std::abs(std::remainder(std::atan2(T_end.linear()(1, 0), T_end.linear()(0, 0)) -
                                      std::atan2(T_start.linear()(1, 0), T_start.linear()(0, 0)),
                                  2 * vmpp_sim::kPi)) < 1e-9);
    CHECK(clothoid.loopLength() < arcs.loopLength());
  }
}

TEST_CASE("GroundTruthTrajectory: corner transitions are validated", "[sim][trajectory]") {
  vmpp_sim::TrajectorySettings s;
  s.waypoints = {{0, 0}, {3, 0}, {3, 3}, {0, 3}};
  s.corner_radius_m = 1.0;
  CHECK_NOTHROW(vmpp_sim::GroundTruthTrajectory(s));  // arcs: each corner takes 1 m of a 3 m edge at either end
  s.transition_m = 0.5;
  CHECK_NOTHROW(vmpp_sim::GroundTruthTrajectory(s));
  // Two clothoids and no arc reach 1.6 m further along each edge, so two corners overlap on it.
  s.transition_m = 10.0;
  CHECK_THROWS_WITH(vmpp_sim::GroundTruthTrajectory(s), Catch::Contains("too long"));
  for (const double bad : {-0.1, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    s.transition_m = bad;
    CHECK_THROWS_WITH(vmpp_sim::GroundTruthTrajectory(s), Catch::Contains("transition_m"));
  }
  vmpp_sim::SimSettings sim;
  sim.corner_transition_s = -1;
  CHECK_THROWS_WITH(vmpp_sim::Simulator(sim), Catch::Contains("corner_transition_s"));
  sim.corner_transition_s = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(vmpp_sim::Simulator(sim), Catch::Contains("corner_transition_s"));
  // The simulator's setting is a time: the corridor's 1.5 m/s over 0.5 s is the 0.75 m clothoid above.
  sim.corner_transition_s = 0.5;
  vmpp_sim::TrajectorySettings path = vmpp_sim::makeScene("corridor", 1).path;
  path.transition_m = 0.75;
  CHECK(vmpp_sim::Simulator(sim).trajectory().loopLength() == vmpp_sim::GroundTruthTrajectory(path).loopLength());
  CHECK(vmpp_sim::Simulator(sim).trajectory().loopLength() <
        vmpp_sim::Simulator(vmpp_sim::SimSettings{}).trajectory().loopLength());
}

TEST_CASE("Simulator: a noise-free IMU integrated through ramped corners follows the path", "[sim][trajectory]") {
  // Strapdown of the simulator's own 200 Hz samples (noise and biases zero) from the true state at
  // 5 s through the corridor's first corner to 30 s: rates by the trapezoid rule, velocity and
  // position by the samples' accelerations in the world frame. Measured: 0.00054° and 2.3 mm at
  // worst with the 0.5 s ramp; 0.38° and 8.9 cm with the arcs, whose yaw-rate step falls between
  // two samples.
  const auto strapdown = [](double transition_s, double& worst_deg, double& worst_m) {
    vmpp_sim::SimSettings s;
    s.scene = "corridor";
    s.corner_transition_s = transition_s;
    s.gyro_noise_density = s.acc_noise_density = s.gyro_bias_walk = s.acc_bias_walk = 0;
    s.gyro_bias0.setZero();
    s.acc_bias0.setZero();
    s.duration_s = 30;
    vmpp_sim::Simulator sim(s);
    const std::vector<vmpp_sim::ImuSample> imu = sim.imu();
    const vmpp_sim::GroundTruthTrajectory& tr = sim.trajectory();
    std::size_t k = 0;
    while (imu[k].t < 5.0) ++k;
    Eigen::Matrix3d R = tr.pose(imu[k].t).linear();
    Eigen::Vector3d p = tr.pose(imu[k].t).translation(), v = tr.velocityWorld(imu[k].t);
    worst_deg = worst_m = 0;
    for (; k + 1 < imu.size(); ++k) {
      const double dt = imu[k + 1].t - imu[k].t;
      const Eigen::Vector3d w = 0.5 * (imu[k].gyro_radps + imu[k + 1].gyro_radps);
      const Eigen::Matrix3d R1 = R * vmpp::so3Exp(Eigen::Vector3d(w * dt));
      const Eigen::Vector3d a0 = R * imu[k].acc_mps2 + s.gravity_world, a1 = R1 * imu[k + 1].acc_mps2 + s.gravity_world;
      p += v * dt + (a0 / 3 + a1 / 6) * dt * dt;
      v += 0.5 * (a0 + a1) * dt;
      R = R1;
      const Eigen::Isometry3d T = tr.pose(imu[k + 1].t);
      worst_deg = std::max(worst_deg, Eigen::AngleAxisd(T.linear().transpose() * R).angle() * 180 / vmpp_sim::kPi);
      worst_m = std::max(worst_m, (T.translation() - p).norm());
    }
  };
  double ramp_deg, ramp_m, arcs_deg, arcs_m;
  strapdown(0.5, ramp_deg, ramp_m);
  strapdown(0.0, arcs_deg, arcs_m);
  INFO("ramp " << ramp_deg << " deg, " << ramp_m << " m; arcs " << arcs_deg << " deg, " << arcs_m << " m");
  CHECK(ramp_deg < 0.005);
  CHECK(ramp_m < 0.01);
  CHECK(arcs_deg > 10 * ramp_deg);
}

// A sequence written to disk (vmpp_sim --out) and read back (vmpp_lio --kitti): its ground truth,
// stored at the scan ends, is interpolated between them, so a time between two scan ends gets the
// path's pose there and not the nearer stored one (at 1.5 m/s, 7.5 cm off at the midpoint).
TEST_CASE("a sequence read from disk interpolates its ground truth between the stored poses", "[sim][io]") {
  vmpp_sim::SimSettings ss;
  ss.scene = "corridor";
  ss.duration_s = 6.0;
  vmpp_sim::Simulator sim(ss);
  const std::string dir = vmpp_test::scratch("sequence_ground_truth");
  std::filesystem::remove_all(dir);
  vmpp_sim::writeSequence(sim, dir);
  const vmpp_sim::Sequence seq = vmpp_sim::readSequence(dir);
  REQUIRE(seq.scanCount() == sim.scanCount());
  REQUIRE(seq.gt_times.size() == seq.t_end.size());
  const auto& path = sim.trajectory();
  double largest_m = 0, largest_rad = 0, largest_step_m = 0;
  for (std::size_t i = 0; i < seq.t_end.size(); ++i) {
    // At a stored time: the stored pose (printed with 12 digits).
    const Eigen::Isometry3d at = seq.groundTruth(seq.t_end[i]), truth = path.pose(seq.t_end[i]);
    CHECK((at.translation() - truth.translation()).norm() < 1e-8);
    CHECK(Eigen::AngleAxisd(at.linear().transpose() * truth.linear()).angle() < 1e-8);
    if (i == 0) continue;
    const double t = 0.5 * (seq.t_end[i - 1] + seq.t_end[i]);
    const Eigen::Isometry3d mid = seq.groundTruth(t), truth_mid = path.pose(t);
    largest_m = std::max(largest_m, (mid.translation() - truth_mid.translation()).norm());
    largest_rad = std::max(largest_rad, Eigen::AngleAxisd(mid.linear().transpose() * truth_mid.linear()).angle());
    largest_step_m = std::max(largest_step_m, (path.pose(seq.t_end[i]).translation() - truth_mid.translation()).norm());
  }
  // Between stored poses only the path's curvature and change of speed are lost: a·Δt²/8 for the
  // ~1 m/s² of the start's ramp over 0.1 s is about 1 mm.
  CHECK(largest_m < 2e-3);
  CHECK(largest_rad < 1e-3);
  CHECK(largest_step_m > 0.05);  // the nearest stored pose would have been this far off
  // Outside the stored times: the first and the last pose.
  CHECK(seq.groundTruth(seq.gt_times.front() - 1.0).isApprox(seq.gt_poses.front()));
  CHECK(seq.groundTruth(seq.gt_times.back() + 1.0).isApprox(seq.gt_poses.back()));
}
