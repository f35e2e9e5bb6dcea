// IESKF pieces of vmpp_lio (examples/odometry/ieskf.hpp, deskew.hpp) and the simulator's
// consistency with them: the propagation Jacobian against numeric differentiation, the propagated
// covariance against Monte Carlo, a static IMU keeping the state still, perfect IMU data
// reproducing the ground truth, and de-skew with the true trajectory putting every point back on
// the scene.
#include <limits>
#include <catch2/catch.hpp>

#include <cmath>

#include "odometry/deskew.hpp"
#include "odometry/ieskf.hpp"
#include "odometry/lidar_inertial_odometry.hpp"
#include "sim/simulator.hpp"
#include "support/test_support.hpp"

using vmpp_examples::NavState;
using vmpp_examples::Vector18d;

namespace {
NavState randomState(std::mt19937_64& rng) {
  NavState x;
  x.R = vmpp_test::randomRotation(rng);
  x.p = 10 * vmpp_test::gaussVec(rng);
  x.v = 2 * vmpp_test::gaussVec(rng);
  x.bg = 0.01 * vmpp_test::gaussVec(rng);
  x.ba = 0.1 * vmpp_test::gaussVec(rng);
  x.g = Eigen::Vector3d(0, 0, -9.81) + 0.05 * vmpp_test::gaussVec(rng);
  return x;
}

vmpp_sim::SimSettings perfectSensors(const std::string& scene) {
  vmpp_sim::SimSettings s;
  s.scene = scene;
  s.gyro_noise_density = s.acc_noise_density = s.gyro_bias_walk = s.acc_bias_walk = 0;
  s.gyro_bias0.setZero();
  s.acc_bias0.setZero();
  s.range_stddev_m = s.bearing_stddev_rad = 0;
  return s;
}
}  // namespace

TEST_CASE("IESKF: boxplus and boxminus are inverse", "[ieskf]") {
  auto rng = vmpp_test::makeRng(11);
  for (int k = 0; k < 100; ++k) {
    const NavState x = randomState(rng);
    Vector18d d;
    for (int i = 0; i < 18; ++i) d(i) = 0.3 * vmpp_test::gauss(rng);
    CHECK((x.plus(d).minus(x) - d).norm() < 1e-9);
  }
}

TEST_CASE("IESKF: propagation Jacobian matches numeric differentiation", "[ieskf]") {
  auto rng = vmpp_test::makeRng(12);
  for (const double dt : {0.005, 0.1}) {
    for (int k = 0; k < 20; ++k) {
      const NavState x = randomState(rng);
      const Eigen::Vector3d gyro = vmpp_test::gaussVec(rng), acc = 5 * vmpp_test::gaussVec(rng);
      const NavState y = vmpp_examples::propagateNominal(x, gyro, acc, dt);
      const auto f = [&](const Eigen::VectorXd& d) -> Eigen::VectorXd {
        return vmpp_examples::propagateNominal(x.plus(d), gyro, acc, dt).minus(y);
      };
      const Eigen::MatrixXd J = vmpp_test::numericJacobian(f, Eigen::VectorXd::Zero(18), 1e-6);
      const vmpp_examples::Matrix18d F = vmpp_examples::propagationJacobian(x, gyro, acc, dt);
      INFO("dt " << dt << ", max |F - numeric| " << (F - J).cwiseAbs().maxCoeff());
      CHECK((F - J).cwiseAbs().maxCoeff() < 1e-7);
    }
  }
}

TEST_CASE("IESKF: the propagated covariance matches Monte Carlo (NEES of 1 s of noisy IMU in the chi-square band)",
          "[ieskf][montecarlo]") {
  // Every trial: a true state that moves with known rates and specific force while its biases walk,
  // the IMU measuring it with white noise and those biases (ten times ImuNoise's defaults, so
  // that the errors are far from the linearisation's floor), and a filter started from a draw of
  // N(0, P₀) about the truth that propagates state and covariance (P ← F P Fᵀ + Q, as vmpp_lio
  // does) through 200 samples at 200 Hz. The error x ⊟ x̂ of (R, p, v, b_g, b_a) against P's
  // 15×15 block is χ²₁₅ if P is right: its mean over the trials must lie in the 95 % band of 15.
  // Measured: 14.88 (band 14.46–15.54); with Q halved or doubled 17.6 or 12.6, outside it.
  auto rng = vmpp_test::makeRng(1301);
  vmpp_examples::ImuNoise n;
  n.gyro_noise_density *= 10;
  n.acc_noise_density *= 10;
  n.gyro_bias_walk *= 10;
  n.acc_bias_walk *= 10;
  const double dt = 0.005;
  const int steps = 200, trials = 400;
  vmpp_examples::Matrix18d P0 = vmpp_examples::Matrix18d::Zero();
  P0.diagonal().segment<3>(0).setConstant(1e-4);   // 10 mrad
  P0.diagonal().segment<3>(3).setConstant(1e-4);   // 1 cm
  P0.diagonal().segment<3>(6).setConstant(1e-4);   // 1 cm/s
  P0.diagonal().segment<3>(9).setConstant(1e-6);   // 1 mrad/s
  P0.diagonal().segment<3>(12).setConstant(1e-4);  // 1 cm/s²
  const Eigen::Matrix<double, 15, 15> P0_15 = P0.topLeftCorner<15, 15>();
  double sum = 0;
  for (int k = 0; k < trials; ++k) {
    NavState truth;
    truth.R = vmpp_test::randomRotation(rng);
    truth.v = Eigen::Vector3d(1.0, 0.5, -0.2);
    truth.bg = 0.01 * vmpp_test::gaussVec(rng);
    truth.ba = 0.1 * vmpp_test::gaussVec(rng);
    const Eigen::Matrix<double, 15, 1> d0 = vmpp_test::sampleGaussian<15>(rng, P0_15);
    Vector18d d0_18 = Vector18d::Zero();
    d0_18.head<15>() = d0;
    NavState est = truth.plus(d0_18);
    vmpp_examples::Matrix18d P = P0;
    for (int i = 0; i < steps; ++i) {
      const double t = i * dt;
      // The truth's own rates and specific force (world acceleration R a + g).
      const Eigen::Vector3d w_true(0.6 * std::sin(3 * t), 0.4, -0.8 * std::cos(2 * t));
      const Eigen::Vector3d a_true = truth.R.transpose() * Eigen::Vector3d(0.8 * std::cos(t), 0.5, 9.81 + std::sin(4 * t));
      const Eigen::Vector3d gyro = w_true + truth.bg + n.gyro_noise_density / std::sqrt(dt) * vmpp_test::gaussVec(rng);
      const Eigen::Vector3d acc = a_true + truth.ba + n.acc_noise_density / std::sqrt(dt) * vmpp_test::gaussVec(rng);
      const vmpp_examples::Matrix18d F = vmpp_examples::propagationJacobian(est, gyro, acc, dt);
      P = F * P * F.transpose() + vmpp_examples::processNoise(n, dt);
      est = vmpp_examples::propagateNominal(est, gyro, acc, dt);
      truth = vmpp_examples::propagateNominal(truth, w_true + truth.bg, a_true + truth.ba, dt);
      truth.bg += n.gyro_bias_walk * std::sqrt(dt) * vmpp_test::gaussVec(rng);
      truth.ba += n.acc_bias_walk * std::sqrt(dt) * vmpp_test::gaussVec(rng);
    }
    const Eigen::Matrix<double, 15, 1> e = truth.minus(est).head<15>();
    sum += e.dot(P.topLeftCorner<15, 15>().ldlt().solve(e));
  }
  const double mean = sum / trials;
  const auto band = vmpp_test::chi2MeanBand95(15, trials);
  INFO("mean NEES " << mean << ", band " << band.lo << " - " << band.hi);
  CHECK(mean > band.lo);
  CHECK(mean < band.hi);
}

TEST_CASE("IESKF: a static IMU keeps the state still", "[ieskf]") {
  auto rng = vmpp_test::makeRng(13);
  NavState x = randomState(rng);
  x.v.setZero();
  const NavState x0 = x;
  // What a static IMU measures: its biases plus the specific force opposing gravity.
  const Eigen::Vector3d gyro = x.bg, acc = x.ba - x.R.transpose() * x.g;
  for (int k = 0; k < 2000; ++k) x = vmpp_examples::propagateNominal(x, gyro, acc, 0.005);  // 10 s
  CHECK((x.p - x0.p).norm() < 1e-9);
  CHECK(x.v.norm() < 1e-9);
  CHECK(Eigen::AngleAxisd(x0.R.transpose() * x.R).angle() < 1e-12);
}

TEST_CASE("IESKF: static initialisation finds gravity and the gyro bias, refuses motion", "[ieskf]") {
  auto rng = vmpp_test::makeRng(14);
  const Eigen::Matrix3d R_true = Eigen::AngleAxisd(0.2, Eigen::Vector3d(1, 2, 0).normalized()).toRotationMatrix();
  const Eigen::Vector3d bg(0.003, -0.002, 0.001);
  std::vector<vmpp_examples::ImuMeasurement> still;
  for (int k = 0; k < 200; ++k)
    still.push_back({k * 0.005, bg + 2e-3 * vmpp_test::gaussVec(rng),
                     R_true.transpose() * Eigen::Vector3d(0, 0, 9.81) + 0.02 * vmpp_test::gaussVec(rng)});
  const NavState x = vmpp_examples::initialiseFromStatic(still);
  // Roll and pitch: the world z axis seen in the body frame must match.
  const double tilt_err = std::acos(std::min(1.0, (x.R.transpose() * Eigen::Vector3d::UnitZ()).dot(R_true.transpose() * Eigen::Vector3d::UnitZ())));
  CHECK(tilt_err < 1e-3);
  CHECK((x.bg - bg).norm() < 1e-3);
  auto moving = still;
  for (std::size_t k = 0; k < moving.size(); ++k) moving[k].gyro.x() += 0.5 * std::sin(0.1 * double(k));
  CHECK_THROWS_WITH(vmpp_examples::initialiseFromStatic(moving), Catch::Contains("not static"));
  CHECK_THROWS_WITH(vmpp_examples::initialiseFromStatic({}), Catch::Contains("fewer than 10"));
  const std::vector<vmpp_examples::ImuMeasurement> falling(50);  // zero specific force: nothing to level on
  CHECK_THROWS_WITH(vmpp_examples::initialiseFromStatic(falling), Catch::Contains("specific force is zero"));
}

TEST_CASE("IESKF: the levelling rotation takes the mean specific force to +z by the smallest angle", "[ieskf]") {
  auto rng = vmpp_test::makeRng(61);
  std::vector<Eigen::Vector3d> dirs = {{0, 0, 1}, {0, 0, -1}, {0, 0, -5}, {1e-17, 0, -1}, {1e-9, 0, -1},
                                       {1e-9, -1e-9, 1}, {1, 0, 0}, {0, -2, 0}, {0.3, -0.2, 9.8}};
  for (int i = 0; i < 2000; ++i) dirs.push_back(vmpp_test::uniform(rng, 0.1, 20) * vmpp_test::gaussVec(rng).normalized());
  for (const Eigen::Vector3d& a : dirs) {
    INFO("direction " << a.transpose());
    const Eigen::Matrix3d R = vmpp_examples::rotationToZUp(a);
    CHECK((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-12);
    CHECK(R.determinant() == Approx(1.0).epsilon(1e-12));
    CHECK((R * a.normalized() - Eigen::Vector3d::UnitZ()).norm() < 1e-12);
    // The smallest such rotation turns by the angle between a and z (between 0 and π).
    const double angle_between = std::atan2(a.normalized().cross(Eigen::Vector3d::UnitZ()).norm(), a.normalized().z());
    CHECK(std::abs(Eigen::AngleAxisd(R).angle() - angle_between) < 1e-9);
  }
}

TEST_CASE("IESKF: perfect simulated IMU data reproduces the ground truth", "[ieskf][sim]") {
  vmpp_sim::Simulator sim(perfectSensors("street"));
  const auto imu = sim.imu();
  const auto& gt = sim.trajectory();
  // From the ground-truth state at 1 s through the static end, the speed ramp to 6 m/s and the sway
  // along the first straight (the first corner starts at ~10.8 s). Corners are left out: the path's
  // curvature steps there, which instantaneous IMU samples cannot represent (see
  // ground_truth_trajectory.hpp).
  std::size_t k = 200;
  NavState x;
  x.R = gt.pose(imu[k].t).linear();
  x.p = gt.pose(imu[k].t).translation();
  x.v = gt.velocityWorld(imu[k].t);
  double max_p = 0, max_r = 0;
  for (; k + 1 < imu.size() && imu[k].t < 10.5; ++k) {
    x = vmpp_examples::propagateNominal(x, 0.5 * (imu[k].gyro_radps + imu[k + 1].gyro_radps),
                                        0.5 * (imu[k].acc_mps2 + imu[k + 1].acc_mps2), imu[k + 1].t - imu[k].t);
    const Eigen::Isometry3d T = gt.pose(imu[k + 1].t);
    max_p = std::max(max_p, (x.p - T.translation()).norm());
    max_r = std::max(max_r, Eigen::AngleAxisd(T.linear().transpose() * x.R).angle());
  }
  WARN("9.5 s of perfect IMU: max position error " << max_p * 1000 << " mm, rotation " << max_r * 1e6 << " urad");
  CHECK(max_p < 1e-3);
  CHECK(max_r < 1e-5);
}

TEST_CASE("Simulator: deterministic from the seed", "[sim]") {
  vmpp_sim::SimSettings s;
  vmpp_sim::Simulator a(s), b(s);
  const auto sa = a.scan(30), sb = b.scan(30);
  REQUIRE(sa.points_lidar.size() == sb.points_lidar.size());
  REQUIRE(sa.points_lidar.size() > 20000);
  bool same = true;
  for (std::size_t i = 0; i < sa.points_lidar.size(); ++i) same = same && sa.points_lidar[i] == sb.points_lidar[i];
  CHECK(same);
  s.seed = 2;
  vmpp_sim::Simulator c(s);
  const auto sc = c.scan(30);
  CHECK((sc.points_lidar[100] - sa.points_lidar[100]).norm() > 0);
  CHECK(a.imu()[500].acc_mps2 == b.imu()[500].acc_mps2);
  CHECK_THROWS_WITH(vmpp_sim::makeScene("moon"), Catch::Contains("unknown scene 'moon'"));
}

TEST_CASE("Simulator: the fan cull of cylinders leaves every cast unchanged", "[sim]") {
  // Forest: 300 trunks. Random origins among them, random fans (half-angle up to 60°), rays at any
  // angle within the fan and any elevation: the cast over the culled list equals the full cast.
  const vmpp_sim::SceneSpec spec = vmpp_sim::makeScene("forest");
  const vmpp_sim::Scene& scene = spec.scene;
  REQUIRE(scene.cylinders.size() == 300);
  auto rng = vmpp_test::makeRng(211);
  std::vector<int> boxes, all, fan;
  std::size_t rays = 0, trunk_hits = 0, differ = 0, kept = 0, total = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Vector3d o(vmpp_test::uniform(rng, -20, 60), vmpp_test::uniform(rng, -20, 40), vmpp_test::uniform(rng, 0.5, 2));
    scene.cull(o, 100, boxes, all);
    const double phi0 = vmpp_test::uniform(rng, -M_PI, M_PI);
    const double delta = trial % 4 == 0 ? 0.0 : vmpp_test::uniform(rng, 0, M_PI / 3);
    const Eigen::Vector2d u0(std::cos(phi0), std::sin(phi0));
    scene.cullFan(o, u0, std::sin(delta), all, fan);
    kept += fan.size();
    total += all.size();
    for (int k = 0; k < 200; ++k) {
      const double psi = k == 0 ? delta : k == 1 ? -delta : vmpp_test::uniform(rng, -delta, delta);  // edges too
      const double el = vmpp_test::uniform(rng, -0.5, 0.3);
      const Eigen::Vector3d d(std::cos(el) * std::cos(phi0 + psi), std::cos(el) * std::sin(phi0 + psi), std::sin(el));
      const double full = scene.cast(o, d, 0.3, 100, 0, boxes, all);
      const double culled = scene.cast(o, d, 0.3, 100, 0, boxes, fan);
      ++rays;
      if (full != culled) ++differ;
      if (full < scene.cast(o, d, 0.3, 100, 0, boxes, {})) ++trunk_hits;
    }
  }
  INFO(rays << " rays, " << trunk_hits << " end on a trunk; the cull keeps " << kept << " of " << total << " trunks");
  CHECK(differ == 0);
  CHECK(trunk_hits > rays / 10);  // the rays do meet trunks, so the comparison means something
  CHECK(kept * 5 < total);        // and the cull drops most of them
}

TEST_CASE("Simulator: laps override the scene's own and are validated", "[sim]") {
  vmpp_sim::SimSettings s;
  s.scene = "corridor";
  const vmpp_sim::Simulator one(s);
  s.laps = 2;
  const vmpp_sim::Simulator two(s);
  // A second lap adds one loop's time (the start and end pauses stay as they are).
  const double lap_s = one.trajectory().loopLength() / 1.5;  // the corridor is driven at 1.5 m/s
  REQUIRE(lap_s > 50);
  CHECK(two.trajectory().duration() - one.trajectory().duration() == Approx(lap_s).epsilon(1e-9));
  // The dynamic scene drives two laps of its own; laps = 1 makes it one.
  s.scene = "dynamic";
  s.laps = 0;
  const double dyn2 = vmpp_sim::Simulator(s).trajectory().duration();
  s.laps = 1;
  CHECK(dyn2 - vmpp_sim::Simulator(s).trajectory().duration() == Approx(lap_s).epsilon(1e-9));
  s.laps = -1;
  CHECK_THROWS_WITH(vmpp_sim::Simulator(s), Catch::Contains("laps"));
  s.laps = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(vmpp_sim::Simulator(s), Catch::Contains("laps"));
}

TEST_CASE("De-skew with the true trajectory puts a moving sweep back on the scene", "[sim][deskew]") {
  // Street at 6 m/s: a sweep is 0.6 m of motion. The end wall of the first straight is not in view,
  // so measure against the ground plane z = 0 and the building fronts at |y| = 9 m.
  auto s = perfectSensors("street");
  vmpp_sim::Simulator sim(s);
  const auto scan = sim.scan(150);  // 15 s: cruising along the first straight
  const auto& gt = sim.trajectory();
  const Eigen::Isometry3d T_end = gt.pose(scan.t_end);
  const auto pose_at = [&](double t) { return gt.pose(t) * s.T_body_lidar; };
  const auto fixed = vmpp_examples::deskew(scan.points_lidar, scan.dt_s, scan.t_start, pose_at, T_end);
  const auto rigid = vmpp_examples::deskew(scan.points_lidar, scan.dt_s, scan.t_start,
                                           [&](double) { return T_end * s.T_body_lidar; }, T_end);
  REQUIRE(fixed.size() == scan.points_lidar.size());
  double worst_fixed = 0, worst_rigid = 0;
  std::size_t ground = 0;
  for (std::size_t i = 0; i < fixed.size(); ++i) {
    // Exact ground hits (perfect sensors): the true world point lies on z = 0.
    const Eigen::Vector3d p_true = pose_at(scan.t_start + double(scan.dt_s[i])) * scan.points_lidar[i].cast<double>();
    if (std::abs(p_true.z()) > 1e-5) continue;
    ++ground;
    worst_fixed = std::max(worst_fixed, std::abs((T_end * fixed[i]).z()));
    worst_rigid = std::max(worst_rigid, std::abs((T_end * rigid[i]).z()));
  }
  REQUIRE(ground > 3000);
  WARN("ground points: de-skewed max |z| " << worst_fixed << " m, without de-skew " << worst_rigid << " m");
  CHECK(worst_fixed < 2e-5);  // float32 points
  CHECK(worst_rigid > 0.05);
}

TEST_CASE("De-skew by constant motion: exact under its model, and better than none on the simulated street", "[sim][deskew]") {
  // 1. Under the model: the body moves from the previous end frame at a constant rate w and a
  //    velocity u constant in that frame, X_prev(t) = (Exp(w t), u t); the points are generated
  //    from that, in the previous end's frame, and must come back in the end frame.
  auto rng = vmpp_test::makeRng(31);
  const double period = 0.1;
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Vector3d w = 0.5 * vmpp_test::gaussVec(rng), u = 5.0 * vmpp_test::gaussVec(rng);
    const auto X_prev = [&](double t) {
      Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
      X.linear() = vmpp::so3Exp<double>(w * t);
      X.translation() = u * t;
      return X;
    };
    const Eigen::Isometry3d motion = X_prev(period);
    std::vector<Eigen::Vector3d> body, expected;
    std::vector<float> dt;
    for (int i = 0; i < 200; ++i) {
      const float t = static_cast<float>(vmpp_test::uniform(rng, 0.0, period));
      const Eigen::Vector3d q_prev = 20.0 * vmpp_test::gaussVec(rng);  // a scene point, previous end frame
      body.push_back(X_prev(double(t)).inverse() * q_prev);
      expected.push_back(motion.inverse() * q_prev);
      dt.push_back(t);
    }
    const auto fixed = vmpp_examples::deskewConstantMotion(body, dt, period, motion);
    REQUIRE(fixed.size() == body.size());
    double worst = 0;
    for (std::size_t i = 0; i < fixed.size(); ++i) worst = std::max(worst, (fixed[i] - expected[i]).norm());
    INFO("trial " << trial);
    CHECK(worst < 1e-9);
  }
  // 2. The simulated street at 6 m/s on a straight, the motion taken from the true poses of the two
  //    sweep ends. The simulated car pitches and rolls (0.08–0.12 rad/s within this sweep), so a
  //    constant rate is not exact there: the ground must come back far flatter than without
  //    de-skew, not perfectly flat (measured: 2.8 cm against 0.48 m).
  auto s = perfectSensors("street");
  vmpp_sim::Simulator sim(s);
  const auto scan = sim.scan(150);
  const auto& gt = sim.trajectory();
  const Eigen::Isometry3d T_end = gt.pose(scan.t_end) * s.T_body_lidar;
  const Eigen::Isometry3d motion = (gt.pose(scan.t_start) * s.T_body_lidar).inverse() * T_end;
  const auto fixed = vmpp_examples::deskewConstantMotion(scan.points_lidar, scan.dt_s, scan.t_end - scan.t_start, motion);
  REQUIRE(fixed.size() == scan.points_lidar.size());
  double worst = 0, worst_rigid = 0;
  std::size_t ground = 0;
  for (std::size_t i = 0; i < fixed.size(); ++i) {
    const Eigen::Vector3d p_true =
        gt.pose(scan.t_start + double(scan.dt_s[i])) * s.T_body_lidar * scan.points_lidar[i].cast<double>();
    if (std::abs(p_true.z()) > 1e-5) continue;
    ++ground;
    worst = std::max(worst, std::abs((T_end * fixed[i]).z()));
    worst_rigid = std::max(worst_rigid, std::abs((T_end * scan.points_lidar[i].cast<double>()).z()));
  }
  REQUIRE(ground > 3000);
  WARN("constant-motion de-skew: ground max |z| " << worst << " m, without de-skew " << worst_rigid << " m");
  CHECK(worst < 0.25 * worst_rigid);
}

TEST_CASE("vmpp_lio pipeline: perfect data along a straight is tracked exactly", "[ieskf][sim][lio]") {
  // Street, first straight (static, ramp to 6 m/s, cruise; no corner before ~10.8 s), perfect sensors.
  const auto s = perfectSensors("street");
  vmpp_sim::Simulator sim(s);
  const auto imu = sim.imu();
  vmpp_examples::LioSettings ls;
  ls.T_body_lidar = s.T_body_lidar;
  vmpp_examples::LidarInertialOdometry lio(ls);
  std::size_t next = 0;
  Eigen::Isometry3d T_gt0 = Eigen::Isometry3d::Identity(), T_est0 = T_gt0;
  bool have0 = false;
  double worst_p = 0, worst_r = 0;
  for (std::size_t i = 0; i < 100; ++i) {
    const auto scan = sim.scan(i);
    while (next < imu.size() && imu[next].t <= scan.t_end + 1e-9) {
      lio.addImu({imu[next].t, imu[next].gyro_radps, imu[next].acc_mps2});
      ++next;
    }
    const auto r = lio.processScan(scan.points_lidar, scan.dt_s, scan.t_start, scan.t_end);
    if (!r.initialised) continue;
    CHECK_FALSE(r.unsure);
    const Eigen::Isometry3d T_gt = sim.trajectory().pose(r.t);
    if (!have0) {
      T_gt0 = T_gt;
      T_est0 = r.T_world_body;
      have0 = true;
    }
    const Eigen::Isometry3d E = (T_gt0.inverse() * T_gt).inverse() * (T_est0.inverse() * r.T_world_body);
    worst_p = std::max(worst_p, E.translation().norm());
    worst_r = std::max(worst_r, Eigen::AngleAxisd(E.linear()).angle());
  }
  REQUIRE(have0);
  WARN("perfect data, 10 s / 39 m: worst position error " << worst_p * 1000 << " mm, rotation " << worst_r * 1e3 << " mrad");
  CHECK(worst_p < 0.01);
  CHECK(worst_r < 1e-3);
}
