// Continuous-time sweep alignment (examples/odometry/sweep_aligner.hpp): the interpolated pose, its
// rotation Jacobians and the 1×12 residual Jacobian against central differences, the alignment of a
// simulated corridor sweep at a corner, and LidarOdometry::alignSweep on a simulated street drive.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "odometry/deskew.hpp"
#include "examples/random_pose.hpp"
#include "odometry/gauss_newton_aligner.hpp"
#include "odometry/lidar_odometry.hpp"
#include "odometry/sweep_aligner.hpp"
#include "odometry/voxel_grid.hpp"
#include "sim/simulator.hpp"

namespace sweep_test {

constexpr double kPi = 3.14159265358979323846;

using vmpp_test::randomPose;

double angleDeg(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle() * 180.0 / kPi; }

}  // namespace sweep_test

TEST_CASE("so3ExpAndRightJacobian equals vmpp::so3Exp and vmpp::so3RightJacobian", "[sweep_aligner]") {
  // Angles from 0 (the series branch) through 1e-7, 1e-6 (the branch boundary) and 1e-3 to 3 rad.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const double angle : {0.0, 1e-7, 9.99e-7, 1.01e-6, 1e-3, 0.1, 1.0, 3.0}) {
    for (int trial = 0; trial < 5; ++trial) {
      const Eigen::Vector3d w = angle * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
      Eigen::Matrix3d E, Jr;
      vmpp_examples::so3ExpAndRightJacobian(w, E, Jr);
      INFO("angle " << angle);
      CHECK((E - vmpp::so3Exp<double>(w)).cwiseAbs().maxCoeff() < 1e-14);
      CHECK((Jr - vmpp::so3RightJacobian<double>(w)).cwiseAbs().maxCoeff() < 1e-14);
    }
  }
}


TEST_CASE("SweepMotion: the ends, and rotation Jacobians against central differences", "[sweep_aligner]") {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Isometry3d Tb = sweep_test::randomPose(rng, sweep_test::kPi, 10.0);
    // Sweeps turn up to 30° here (a sweep turns ~10° at the corridor's corners).
    const Eigen::Isometry3d Te = Tb * sweep_test::randomPose(rng, 30.0 * sweep_test::kPi / 180.0, 1.0);
    const vmpp_examples::SweepMotion m(Tb, Te);
    CHECK(m.at(0.0).matrix().isApprox(Tb.matrix(), 1e-12));
    CHECK(m.at(1.0).matrix().isApprox(Te.matrix(), 1e-9));
    for (const double s : {0.0, 0.25, 0.6, 1.0}) {
      Eigen::Matrix3d A_b, A_e;
      m.rotationJacobians(s, A_b, A_e);
      const double eps = 1e-6;
      for (int k = 0; k < 3; ++k) {
        Eigen::Matrix<double, 12, 1> d = Eigen::Matrix<double, 12, 1>::Zero();
        d(k) = eps;
        const Eigen::Vector3d num_b = (vmpp_examples::so3Log(m.at(s).linear().transpose() * m.updated(d).at(s).linear()) -
                                       vmpp_examples::so3Log(m.at(s).linear().transpose() * m.updated(-d).at(s).linear())) /
                                      (2 * eps);
        d.setZero();
        d(6 + k) = eps;
        const Eigen::Vector3d num_e = (vmpp_examples::so3Log(m.at(s).linear().transpose() * m.updated(d).at(s).linear()) -
                                       vmpp_examples::so3Log(m.at(s).linear().transpose() * m.updated(-d).at(s).linear())) /
                                      (2 * eps);
        INFO("trial " << trial << ", s " << s << ", axis " << k);
        CHECK((A_b.col(k) - num_b).norm() < 1e-6);
        CHECK((A_e.col(k) - num_e).norm() < 1e-6);
      }
    }
  }
}

TEST_CASE("SweepMotion: the 1x12 point-to-plane Jacobian against central differences", "[sweep_aligner]") {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0), us(0.0, 1.0);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Isometry3d Tb = sweep_test::randomPose(rng, sweep_test::kPi, 20.0);
    const Eigen::Isometry3d Te = Tb * sweep_test::randomPose(rng, 15.0 * sweep_test::kPi / 180.0, 1.5);
    const vmpp_examples::SweepMotion m(Tb, Te);
    const Eigen::Vector3d n = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const Eigen::Vector3d c = 5.0 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    const Eigen::Vector3d p = 30.0 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    const double s = us(rng);
    const auto h = [&](const vmpp_examples::SweepMotion& mo) { return n.dot(mo.at(s) * p - c); };
    const Eigen::Matrix<double, 1, 12> J = m.residualJacobian(n, p, s);
    Eigen::Matrix<double, 1, 12> num;
    const double eps = 1e-6;
    for (int k = 0; k < 12; ++k) {
      Eigen::Matrix<double, 12, 1> d = Eigen::Matrix<double, 12, 1>::Zero();
      d(k) = eps;
      num(k) = (h(m.updated(d)) - h(m.updated(-d))) / (2 * eps);
    }
    INFO("trial " << trial << ", s " << s << "\nanalytic " << J << "\nnumeric  " << num);
    // Lever arms up to ~50 m: 1e-6 relative to the Jacobian's size.
    CHECK((J - num).norm() < 1e-6 * (1.0 + J.norm()));
  }
}

// endInformation: the end's information with the start marginalised (its prior included) is the
// inverse of the end block of the joint covariance.
TEST_CASE("endInformation: the inverse of the end block of (H + diag(prior, 0))^-1", "[sweep_aligner]") {
  std::mt19937 rng(23);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    Eigen::Matrix<double, 12, 12> A;
    for (int i = 0; i < 144; ++i) A(i / 12, i % 12) = n01(rng);
    const Eigen::Matrix<double, 12, 12> H = A * A.transpose() + 0.1 * Eigen::Matrix<double, 12, 12>::Identity();
    Eigen::Matrix<double, 6, 6> B;
    for (int i = 0; i < 36; ++i) B(i / 6, i % 6) = n01(rng);
    const Eigen::Matrix<double, 6, 6> Omega_b = 1e3 * (B * B.transpose()) + Eigen::Matrix<double, 6, 6>::Identity();
    Eigen::Matrix<double, 12, 12> joint = H;
    joint.topLeftCorner<6, 6>() += Omega_b;
    const Eigen::Matrix<double, 6, 6> expected = Eigen::Matrix<double, 6, 6>(joint.inverse().bottomRightCorner<6, 6>()).inverse();
    const Eigen::Matrix<double, 6, 6> got = vmpp_examples::endInformation(H, Omega_b);
    CHECK((got - expected).norm() < 1e-8 * expected.norm());
    CHECK((got - got.transpose()).norm() == 0.0);
  }
}

TEST_CASE("alignSweepToMap: a corner sweep de-skewed by the wrong turn rate", "[sweep_aligner][sim]") {
  // The simulated corridor (seed 1, spinning LiDAR): scans 0–127 (every 2nd) go into the map at
  // their true poses, de-skewed with the true trajectory. At sweep 128 the turn rate steps from 0 to
  // 86°/s; sweep 129 is the second of the corner, turning 8.6°, and the last motion (sweep 128's,
  // true) turned 5.7°: de-skewed by it, the sweep is bent by 2.9° from end to start. Measured: the
  // rigid alignment of that sweep (alignToMap, from the true end pose) ends 0.039 m and 1.57° off;
  // the continuous-time alignment from the rigid result, its start tied to the true previous end
  // (0.0003 rad, 1 mm), ends 0.009 m and 0.0085° off. Bounds: 2 cm, 0.1° and 10× better in rotation.
  // (Sweep 128 itself, where the rate steps inside the sweep, is beyond the constant-rate model:
  // 4.4° rigid, 2.6° continuous; see README.)
  vmpp_sim::SimSettings ss;
  ss.scene = "corridor";
  ss.seed = 1;
  vmpp_sim::Simulator sim(ss);
  const auto truth = [&](double t) { return Eigen::Isometry3d(sim.trajectory().pose(t) * ss.T_body_lidar); };
  vmpp::VoxelMapd map;
  const vmpp::PointNoiseModeld noise;
  const Eigen::Matrix<double, 6, 6> zero = Eigen::Matrix<double, 6, 6>::Zero();
  const std::size_t corner = 129;
  for (std::size_t k = 0; k < corner; k += 2) {
    const vmpp_sim::SimulatedScan s = sim.scan(k);
    const Eigen::Isometry3d T_end = truth(s.t_end);
    const auto body = vmpp_examples::voxelGridDownsample(
        vmpp_examples::deskew(s.points_lidar, s.dt_s, s.t_start, truth, T_end), 0.1, 0.5, 80.0);
    map.insert(body, T_end, noise, zero);
  }
  const vmpp::PointToPlaneMatcher<double> matcher(map);
  const vmpp_sim::SimulatedScan s = sim.scan(corner);
  const Eigen::Isometry3d T_begin = truth(s.t_start), T_end = truth(s.t_end);
  const double period = s.t_end - s.t_start;
  // The sweep as the odometry sees it before it knows the turn: de-skewed by the last sweep's
  // motion (straight on), down-sampled with the cells' mean times, each cell's body point at its time
  // recovered by the same motion (prepareSweep, as vmpp_lo does).
  const Eigen::Isometry3d last_motion = truth(s.t_start - period).inverse() * truth(s.t_start);
  const auto [rigid_scan, sweep] = vmpp_examples::prepareSweep(s.points_lidar, s.dt_s, period, last_motion, 0.3, 0.5, 80.0);
  REQUIRE(sweep.size() > 1000);
  vmpp_examples::AlignSettings a;
  a.prior_rotation_sigma_rad *= 0.5;
  a.prior_translation_sigma_m *= 0.5;
  const vmpp_examples::AlignResult rigid = vmpp_examples::alignToMap(matcher, rigid_scan, noise, T_end, a);
  const Eigen::Isometry3d E_rigid = T_end.inverse() * rigid.T_world_body;

  Eigen::Matrix<double, 6, 6> cov_begin = Eigen::Matrix<double, 6, 6>::Zero();
  cov_begin.diagonal() << 3e-4 * 3e-4, 3e-4 * 3e-4, 3e-4 * 3e-4, 1e-3 * 1e-3, 1e-3 * 1e-3, 1e-3 * 1e-3;
  vmpp_examples::AlignWorkspace workspace;
  std::vector<Eigen::Vector3d> scan_end;
  const vmpp_examples::SweepAlignResult ct = vmpp_examples::alignSweepToMap(
      matcher, sweep, noise, vmpp_examples::SweepMotion(T_begin, rigid.T_world_body), T_begin, cov_begin, a, workspace,
      scan_end);
  const Eigen::Isometry3d E_ct = T_end.inverse() * ct.end.T_world_body;
  INFO("rigid: " << E_rigid.translation().norm() << " m, " << sweep_test::angleDeg(E_rigid.linear())
                 << " deg; continuous: " << E_ct.translation().norm() << " m, " << sweep_test::angleDeg(E_ct.linear())
                 << " deg, " << ct.end.iterations << " iterations, " << ct.end.residuals << " residuals");
  CHECK(E_ct.translation().norm() < 0.02);
  CHECK(E_ct.translation().norm() < E_rigid.translation().norm());
  CHECK(sweep_test::angleDeg(E_ct.linear()) < 0.1);
  CHECK(sweep_test::angleDeg(E_ct.linear()) * 10 < sweep_test::angleDeg(E_rigid.linear()));
  // The de-skewed sweep it returns is in the end frame of its own solution.
  REQUIRE(scan_end.size() == sweep.size());
  const vmpp_examples::SweepMotion solved(ct.T_world_begin, ct.end.T_world_body);
  for (std::size_t j = 0; j < sweep.size(); j += 97)
    CHECK((ct.end.T_world_body * scan_end[j] - solved.at(sweep[j].s) * sweep[j].p_body).norm() < 1e-9);

  // A caller's buffers, left by a longer call with other contents, give the same result bit for bit.
  std::vector<vmpp_examples::SweepPointRotation> rotations(2 * sweep.size() + 7);
  for (auto& rot : rotations) {
    rot.E.setConstant(std::numeric_limits<double>::quiet_NaN());
    rot.Jr = rot.E;
  }
  std::vector<Eigen::Vector3d> scan_end_reused(3 * sweep.size(), Eigen::Vector3d::Constant(1e9));
  const vmpp_examples::SweepAlignResult reused = vmpp_examples::alignSweepToMap(
      matcher, sweep, noise, vmpp_examples::SweepMotion(T_begin, rigid.T_world_body), T_begin, cov_begin, a, workspace,
      rotations, scan_end_reused);
  CHECK(reused.end.T_world_body.matrix() == ct.end.T_world_body.matrix());
  CHECK(reused.T_world_begin.matrix() == ct.T_world_begin.matrix());
  CHECK(reused.end.covariance == ct.end.covariance);
  CHECK(reused.end.iterations == ct.end.iterations);
  CHECK(reused.end.residuals == ct.end.residuals);
  REQUIRE(scan_end_reused.size() == sweep.size());
  CHECK(scan_end_reused == scan_end);
  CHECK(rotations.size() == sweep.size());

  // Matching on three threads gives the same residuals in the same order, so the same result.
  vmpp_examples::AlignSettings threaded = a;
  threaded.threads = 3;
  const vmpp_examples::SweepAlignResult par = vmpp_examples::alignSweepToMap(
      matcher, sweep, noise, vmpp_examples::SweepMotion(T_begin, rigid.T_world_body), T_begin, cov_begin, threaded,
      workspace, rotations, scan_end_reused);
  CHECK(par.end.T_world_body.matrix() == ct.end.T_world_body.matrix());
  CHECK(par.end.covariance == ct.end.covariance);
  CHECK(par.end.iterations == ct.end.iterations);
  CHECK(vmpp_examples::alignToMap(matcher, rigid_scan, noise, T_end, threaded).T_world_body.matrix() ==
        rigid.T_world_body.matrix());
}

TEST_CASE("LidarOdometry::alignSweep: pass-through cases, settings, and a sweep solved on a street map", "[sweep_aligner][sim]") {
  vmpp_examples::LidarOdometrySettings bad;
  bad.continuity_rotation_sigma_rad = 0.0;
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("continuity_rotation_sigma_rad"));
  bad = {};
  bad.continuity_translation_sigma_m = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("continuity_translation_sigma_m"));
  bad = {};
  bad.sweep_angular_acceleration_radps2 = -1.0;
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("sweep_angular_acceleration_radps2"));
  bad = {};
  bad.sweep_acceleration_mps2 = std::numeric_limits<double>::infinity();
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("sweep_acceleration_mps2"));

  // The simulated street (seed 1), driving at 4 s: the first sweep starts the map, de-skewed with
  // the truth; the next sweeps are de-skewed by the last motion, aligned (align) and solved
  // (alignSweep) as vmpp_lo does.
  vmpp_sim::SimSettings ss;
  ss.scene = "street";
  vmpp_sim::Simulator sim(ss);
  const auto truth = [&](double t) { return Eigen::Isometry3d(sim.trajectory().pose(t) * ss.T_body_lidar); };
  vmpp_examples::LidarOdometry odom;
  // The same odometry, but counting an acceleration through each sweep in the end pose's
  // covariance: the first sweep it solves must give the same pose and a wider covariance.
  vmpp_examples::LidarOdometrySettings wide_settings;
  wide_settings.sweep_angular_acceleration_radps2 = 1.0;
  wide_settings.sweep_acceleration_mps2 = 2.0;
  vmpp_examples::LidarOdometry odom_wide(wide_settings);
  const std::size_t first = 40;
  const vmpp_sim::SimulatedScan s0 = sim.scan(first);
  const Eigen::Isometry3d T0 = truth(s0.t_end);
  const auto map0 = vmpp_examples::voxelGridDownsample(
      vmpp_examples::deskew(s0.points_lidar, s0.dt_s, s0.t_start, truth, T0), 0.1, 0.5, 80.0);
  std::vector<vmpp_examples::SweepPoint> sweep0;
  for (const auto& p : map0) sweep0.push_back({p, 1.0});
  std::vector<Eigen::Vector3d> out;
  // Before the first scan there is no previous pose to tie a start to: returned as given.
  const vmpp_examples::ScanResult r0 = odom.align(map0, T0);
  const vmpp_examples::ScanResult p0 = odom.alignSweep(sweep0, r0, out);
  CHECK(p0.T_world_body.isApprox(r0.T_world_body));
  CHECK(out.size() == map0.size());
  odom.insert(map0, r0);
  odom_wide.insert(map0, odom_wide.align(map0, T0));
  // The second sweep placed by the caller at its true pose, so that constant velocity holds.
  const vmpp_sim::SimulatedScan s1 = sim.scan(first + 1);
  const auto map1 = vmpp_examples::voxelGridDownsample(
      vmpp_examples::deskew(s1.points_lidar, s1.dt_s, s1.t_start, truth, truth(s1.t_end)), 0.3, 0.5, 80.0);
  odom.insert(map1, odom.align(map1, truth(s1.t_end)));
  odom_wide.insert(map1, odom_wide.align(map1, truth(s1.t_end)));
  double worst_m = 0, worst_deg = 0;
  for (std::size_t k = first + 2; k < first + 12; ++k) {
    const vmpp_sim::SimulatedScan s = sim.scan(k);
    const double period = s.t_end - s.t_start;
    const Eigen::Isometry3d motion = odom.lastMotion();
    const auto [scan, sweep] = vmpp_examples::prepareSweep(s.points_lidar, s.dt_s, period, motion, 0.3, 0.5, 80.0);
    const vmpp_examples::ScanResult rigid = odom.align(scan);
    // A result that is not an alignment is returned as it is, the sweep's points passed through.
    vmpp_examples::ScanResult not_aligned = rigid;
    not_aligned.aligned = false;
    const vmpp_examples::ScanResult same = odom.alignSweep(sweep, not_aligned, out);
    CHECK(same.T_world_body.isApprox(not_aligned.T_world_body));
    REQUIRE(out.size() == sweep.size());
    CHECK(out.front() == sweep.front().p_body);
    const vmpp_examples::ScanResult r = odom.alignSweep(sweep, rigid, out);
    if (k == first + 2) {
      std::vector<Eigen::Vector3d> out_wide;
      const vmpp_examples::ScanResult rw = odom_wide.alignSweep(sweep, odom_wide.align(scan), out_wide);
      CHECK(rw.T_world_body.matrix() == r.T_world_body.matrix());
      const Eigen::Matrix<double, 6, 6> added = rw.covariance - r.covariance;
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(added);
      INFO("added covariance's eigenvalues " << es.eigenvalues().transpose());
      CHECK(es.eigenvalues()(0) > -1e-12 * r.covariance.norm());  // positive semi-definite
      CHECK(added.trace() > 0.1 * r.covariance.trace());
    }
    CHECK(r.aligned);
    CHECK_FALSE(r.unsure);
    CHECK(r.retried == rigid.retried);
    CHECK(out.size() == sweep.size());
    odom.insert(out, r);
    const Eigen::Isometry3d E = truth(s.t_end).inverse() * r.T_world_body;
    worst_m = std::max(worst_m, E.translation().norm());
    worst_deg = std::max(worst_deg, sweep_test::angleDeg(E.linear()));
  }
  INFO("largest error " << worst_m << " m, " << worst_deg << " deg");
  // Measured: 8.7 mm and 0.102° (sweeps 42–51, on the speed ramp, where constant velocity lags);
  // bounds 3 cm and 0.2°.
  CHECK(worst_m < 0.03);
  CHECK(worst_deg < 0.2);
}
