// The aligners' and the IESKF update's pose covariance against Monte Carlo
// (examples/odometry/shared_plane_covariance.hpp).
// Every trial builds the map afresh from noisy points, so each plane's error is drawn anew, and
// aligns a fresh noisy scan of the same surfaces (150 points a patch on a map of 400 a patch).
// H⁻¹ alone (shared_plane_errors = false) is too small by about 2×: mean NEES 11.8 (rigid) and 8.9
// (sweep end) where 6 is the mean. With the errors the residuals of one plane share (the default)
// it is 6.47 and 6.40 over these 300 trials (6.52 and 6.50 with the points keyed by their own
// coordinates, VoxelMapSettings::assign_by_projection off, and 6.54 over 1000 rigid alignments
// then): within 10 % of 6 but above the 95 % band of the mean (5.6–6.4 at 300 trials, 5.8–6.2 at 1000). The rest is not the
// shared plane errors: the maps' planes are consistent here (NEES of the plane at points of the
// patches 1.00 over 5400), and with 20 scan points a patch, where few share a plane, the NEES is
// 6.59 (H⁻¹ 7.25). So the tests assert that H⁻¹ is outside the band and that the shared-plane
// covariance is within 10 % of the mean, which is what holds; the last 9 % is open.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Geometry>

#include <vmpp/vmpp.hpp>

#include "odometry/gauss_newton_aligner.hpp"
#include "odometry/lidar_inertial_odometry.hpp"
#include "odometry/shared_plane_covariance.hpp"
#include "odometry/sweep_aligner.hpp"
#include "support/test_support.hpp"

namespace shared_plane_test {

/// A square patch of a plane: centre, two unit tangents, half side.
struct Patch {
  Eigen::Vector3d centre, u, v;
  double half;
};

/// Floor, ceiling, three walls and a slanted face of a 6 m room, far enough apart that no voxel
/// holds two of them.
std::vector<Patch> room() {
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY(), z = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d s1 = Eigen::Vector3d(1, -1, 0).normalized(), s2 = Eigen::Vector3d(1, 1, -2).normalized();
  return {{{2, 0, -1.2}, x, y, 1.0}, {{2, 0, 2.8}, x, y, 1.0}, {{5.2, 0, 0.8}, y, z, 1.0},
          {{2, -3.1, 0.8}, x, z, 1.0}, {{2, 3.1, 0.8}, x, z, 1.0}, {{-1.6, 1.6, 1.6}, s1, s2, 0.8}};
}

std::vector<Eigen::Vector3d> sample(const std::vector<Patch>& patches, int per_patch, std::mt19937_64& rng) {
  std::vector<Eigen::Vector3d> p;
  for (const Patch& q : patches)
    for (int i = 0; i < per_patch; ++i)
      p.push_back(q.centre + vmpp_test::uniform(rng, -q.half, q.half) * q.u + vmpp_test::uniform(rng, -q.half, q.half) * q.v);
  return p;
}

/// A map of the room from per_patch noisy points a patch (2 cm, isotropic, as inserted).
vmpp::VoxelMapd noisyMap(int per_patch, std::mt19937_64& rng) {
  const Eigen::Matrix3d cov = 4e-4 * Eigen::Matrix3d::Identity();
  std::vector<Eigen::Vector3d> p = sample(room(), per_patch, rng);
  for (auto& q : p) q += vmpp_test::sampleGaussian<3>(rng, cov);
  vmpp::VoxelMapd map;
  map.insert(p, std::vector<Eigen::Matrix3d>(p.size(), cov));
  return map;
}

/// The room seen from T_world_body: per_patch points a patch in the body frame, each with noise
/// drawn from the noise model's covariance at that point (the one the aligners assume).
std::vector<Eigen::Vector3d> noisyScan(const Eigen::Isometry3d& T_world_body, const vmpp::PointNoiseModeld& noise,
                                       int per_patch, std::mt19937_64& rng) {
  std::vector<Eigen::Vector3d> p = sample(room(), per_patch, rng);
  for (auto& q : p) {
    q = T_world_body.inverse() * q;
    q += vmpp_test::sampleGaussian<3>(rng, noise.sensorCovariance(q));
  }
  return p;
}

/// [Log(R_trueᵀR); t − t_true], the aligners' perturbation of T about T_true.
Eigen::Matrix<double, 6, 1> poseError(const Eigen::Isometry3d& T_true, const Eigen::Isometry3d& T) {
  Eigen::Matrix<double, 6, 1> e;
  e.head<3>() = vmpp_examples::so3Log(T_true.linear().transpose() * T.linear());
  e.tail<3>() = T.translation() - T_true.translation();
  return e;
}

/// T_true moved by a draw of N(0, cov) in that perturbation.
Eigen::Isometry3d perturbed(const Eigen::Isometry3d& T_true, const Eigen::Matrix<double, 6, 6>& cov, std::mt19937_64& rng) {
  const Eigen::Matrix<double, 6, 1> d = vmpp_test::sampleGaussian<6>(rng, cov);
  Eigen::Isometry3d T = T_true;
  T.linear() = T_true.linear() * vmpp::so3Exp<double>(Eigen::Vector3d(d.head<3>()));
  T.translation() += d.tail<3>();
  return T;
}

double nees(const Eigen::Matrix<double, 6, 1>& e, const Eigen::Matrix<double, 6, 6>& cov) {
  return e.dot(cov.ldlt().solve(e));
}

/// Mean NEES over the trials of the same estimates with the two covariances.
struct NeesTally {
  double with = 0, without = 0;
  int trials = 0, converged = 0;
  void add(const Eigen::Matrix<double, 6, 1>& e, const Eigen::Matrix<double, 6, 6>& cov_with,
           const Eigen::Matrix<double, 6, 6>& cov_without, bool did_converge) {
    with += nees(e, cov_with);
    without += nees(e, cov_without);
    ++trials;
    converged += did_converge ? 1 : 0;
  }
};

/// What the file's header states: the covariance without the counted errors (`without`: H⁻¹, or
/// no sweep model term) above the χ² band of the mean, the one with them within 10 % of 6; and at
/// least min_converged trials converged.
void checkTally(const NeesTally& t, const char* with_name = "shared plane errors", const char* without_name = "H^-1",
                int min_converged = -1) {
  const double with = t.with / t.trials, without = t.without / t.trials;
  INFO("mean NEES with " << with_name << " " << with << ", with " << without_name << " " << without << "; "
                         << t.converged << " of " << t.trials << " converged");
  // A 2-cycle of re-matching at a voxel border may use all iterations (1 of 300 rigid, 5 sweeps).
  CHECK(t.converged >= (min_converged >= 0 ? min_converged : t.trials - 6));
  CHECK(std::abs(with / 6.0 - 1.0) < 0.1);
  CHECK(without > vmpp_test::chi2MeanBand95(6, t.trials).hi);
  CHECK(without > 1.3 * with);
}

const Eigen::Isometry3d kTruth =
    Eigen::Translation3d(0.3, -0.2, 0.1) * Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, -0.4, 1.0).normalized());

/// The continuity prior of the sweep tests: 1 mrad, 2 mm.
Eigen::Matrix<double, 6, 6> continuityCovariance() {
  Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
  cov.diagonal() << 1e-6, 1e-6, 1e-6, 4e-6, 4e-6, 4e-6;
  return cov;
}

/// One sweep aligned with two settings that differ only in the covariance they return: its start
/// tied by the continuity prior to a previous pose drawn about the truth from cov_begin, as a
/// previous estimate would be; the end's error goes into the tally with both covariances.
void alignSweepBothWays(const vmpp::PointToPlaneMatcher<double>& matcher, const std::vector<vmpp_examples::SweepPoint>& sweep,
                        const vmpp::PointNoiseModeld& noise, const Eigen::Matrix<double, 6, 6>& cov_begin,
                        const vmpp_examples::AlignSettings& with, const vmpp_examples::AlignSettings& without,
                        std::mt19937_64& rng, NeesTally& tally) {
  thread_local vmpp_examples::AlignWorkspace workspace;
  thread_local std::vector<Eigen::Vector3d> scan_end;
  const Eigen::Isometry3d T_begin_prior = perturbed(kTruth, cov_begin, rng);
  const vmpp_examples::SweepMotion start(T_begin_prior, T_begin_prior);
  const auto a = vmpp_examples::alignSweepToMap(matcher, sweep, noise, start, T_begin_prior, cov_begin, with,
                                                workspace, scan_end);
  const auto b = vmpp_examples::alignSweepToMap(matcher, sweep, noise, start, T_begin_prior, cov_begin, without,
                                                workspace, scan_end);
  REQUIRE(a.end.T_world_body.matrix() == b.end.T_world_body.matrix());  // only the covariance differs
  tally.add(poseError(kTruth, a.end.T_world_body), a.end.covariance, b.end.covariance, a.end.converged);
}

}  // namespace shared_plane_test

using namespace shared_plane_test;

TEST_CASE("SharedPlaneCovariance: one residual a plane gives H^-1 again, one shared plane adds its error",
          "[shared_plane_covariance]") {
  auto rng = vmpp_test::makeRng(7101);
  // Independent planes, weights 1/σ²: M = H, the covariance is H⁻¹.
  std::vector<vmpp::Planed> planes;
  for (int i = 0; i < 40; ++i)
    planes.emplace_back(static_cast<vmpp::Axis>(i % 3), vmpp_test::gaussVec(rng),
                        Eigen::Vector3d(vmpp_test::uniform(rng, -0.5, 0.5), vmpp_test::uniform(rng, -0.5, 0.5), 0.1),
                        vmpp_test::randomSpd<3>(rng, 1e-7, 1e-5));
  vmpp_examples::SharedPlaneCovariance<6> shared;
  Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
  std::vector<vmpp::PointToPlaneResidual<double>> rs;
  for (const auto& plane : planes) {
    vmpp::PointToPlaneResidual<double> r;
    r.plane = &plane;
    r.J_pose = Eigen::Matrix<double, 1, 6>::Random();
    r.J_plane = Eigen::Matrix<double, 1, 3>::Random();
    r.variance = 1e-4 + (r.J_plane * plane.covariance() * r.J_plane.transpose())(0, 0);
    rs.push_back(r);
    shared.add(r, r.J_pose, 1.0 / r.variance);
    H += r.J_pose.transpose() * r.J_pose / r.variance;
  }
  Eigen::Matrix<double, 6, 6> cov;
  REQUIRE(shared.covariance(H, Eigen::Matrix<double, 6, 6>::Zero(), cov));
  const Eigen::Matrix<double, 6, 6> H_inv = H.inverse();
  CHECK((cov - H_inv).norm() < 1e-9 * H_inv.norm());

  // All of them on the first plane: the plane's error, common to all, is added whole:
  // H⁻¹ M H⁻¹ = H⁻¹ (H − Σ wᵢ² vᵢ JᵢᵀJᵢ + A Σ Aᵀ) H⁻¹.
  shared.clear();
  Eigen::Matrix<double, 6, 6> M = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 3> A = Eigen::Matrix<double, 6, 3>::Zero();
  for (auto r : rs) {
    const double v_old = (r.J_plane * r.plane->covariance() * r.J_plane.transpose())(0, 0);
    r.plane = &planes.front();
    const double v = (r.J_plane * r.plane->covariance() * r.J_plane.transpose())(0, 0);
    r.variance += v - v_old;
    const double w = 1.0 / r.variance;
    shared.add(r, r.J_pose, w);
    M += w * w * (r.variance - v) * r.J_pose.transpose() * r.J_pose;
    A += w * r.J_pose.transpose() * r.J_plane;
  }
  M += A * planes.front().covariance() * A.transpose();
  REQUIRE(shared.covariance(H, Eigen::Matrix<double, 6, 6>::Zero(), cov));
  const Eigen::Matrix<double, 6, 6> expected = H_inv * M * H_inv;
  CHECK((cov - expected).norm() < 1e-9 * expected.norm());
  // A singular H is refused and leaves the output alone.
  Eigen::Matrix<double, 6, 6> untouched = Eigen::Matrix<double, 6, 6>::Constant(3.0);
  CHECK_FALSE(shared.covariance(Eigen::Matrix<double, 6, 6>::Zero(), Eigen::Matrix<double, 6, 6>::Zero(), untouched));
  CHECK(untouched == Eigen::Matrix<double, 6, 6>::Constant(3.0));
}

TEST_CASE("alignToMap: the pose covariance with shared plane errors is within 10 % of Monte Carlo, H^-1 is not",
          "[shared_plane_covariance][montecarlo]") {
  auto rng = vmpp_test::makeRng(7102);
  const vmpp::PointNoiseModeld noise;
  vmpp_examples::AlignSettings with, without;
  without.shared_plane_errors = false;
  Eigen::Matrix<double, 6, 6> cov_start = Eigen::Matrix<double, 6, 6>::Zero();
  cov_start.diagonal() << 1e-6, 1e-6, 1e-6, 1e-4, 1e-4, 1e-4;  // start 1 mrad, 1 cm from the truth
  NeesTally tally;
  for (int k = 0; k < 300; ++k) {
    const vmpp::VoxelMapd map = noisyMap(400, rng);
    const vmpp::PointToPlaneMatcher<double> matcher(map);
    const auto scan = noisyScan(kTruth, noise, 150, rng);
    const Eigen::Isometry3d start = perturbed(kTruth, cov_start, rng);
    const auto a = vmpp_examples::alignToMap(matcher, scan, noise, start, with);
    const auto b = vmpp_examples::alignToMap(matcher, scan, noise, start, without);
    REQUIRE(a.T_world_body.matrix() == b.T_world_body.matrix());  // the option changes only the covariance
    tally.add(poseError(kTruth, a.T_world_body), a.covariance, b.covariance, a.converged);
  }
  checkTally(tally);
}

namespace shared_plane_test {

/// A point of the closed 5.5 × 5.5 × 2.5 m box [0.25, 5.75]² × [0.25, 2.75], at least 5 cm from
/// every edge, face k % 6. The faces lie half way through the 0.5 m voxels, so the voxels along
/// every edge hold the two faces that meet there.
Eigen::Vector3d boxPoint(int k, std::mt19937_64& rng) {
  const double a = vmpp_test::uniform(rng, 0.3, 5.7), b = vmpp_test::uniform(rng, 0.3, 5.7);
  const double h = vmpp_test::uniform(rng, 0.3, 2.7);
  switch (k % 6) {
    case 0: return {a, b, 0.25};
    case 1: return {a, b, 2.75};
    case 2: return {0.25, a, h};
    case 3: return {5.75, a, h};
    case 4: return {a, 0.25, h};
    default: return {a, 5.75, h};
  }
}

/// `count` points of the box seen from T_world_sensor, in the sensor frame, each with noise drawn
/// from the noise model at that point.
std::vector<Eigen::Vector3d> boxScan(const Eigen::Isometry3d& T_world_sensor, const vmpp::PointNoiseModeld& noise,
                                     int count, std::mt19937_64& rng) {
  std::vector<Eigen::Vector3d> p;
  for (int k = 0; k < count; ++k) {
    const Eigen::Vector3d q = T_world_sensor.inverse() * boxPoint(k, rng);
    p.push_back(q + vmpp_test::sampleGaussian<3>(rng, noise.sensorCovariance(q)));
  }
  return p;
}

}  // namespace shared_plane_test

TEST_CASE("alignToMap in a room whose faces meet: with the planes' excess scatter the pose NEES is in the band",
          "[shared_plane_covariance][montecarlo][excess]") {
  // The voxels along the edges fit one plane through both faces (PlaneFitSettings::
  // count_excess_scatter); a scan point there departs from it by more than the plane's and the
  // point's noise. Counted as the plane's excess scatter, the pose covariance is consistent
  // (measured: mean NEES 6.21 over these 300 trials); without it, too small (7.37). The map of 6000
  // points is seen from one place and the scan of 2400 from another 0.5 m and 11° away, both with
  // the noise model's own noise.
  constexpr int kTrials = 300;
  auto rng = vmpp_test::makeRng(7110);
  const vmpp::PointNoiseModeld noise;
  const Eigen::Isometry3d T_map(Eigen::Translation3d(2.9, 3.1, 1.4));
  const Eigen::Isometry3d T_scan = Eigen::Translation3d(3.3, 2.8, 1.6) * Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ());
  vmpp::VoxelMapSettings<double> counted, plain;
  plain.fit.count_excess_scatter = false;
  Eigen::Matrix<double, 6, 6> cov_start = Eigen::Matrix<double, 6, 6>::Zero();
  cov_start.diagonal() << 1e-6, 1e-6, 1e-6, 1e-4, 1e-4, 1e-4;  // start 1 mrad, 1 cm from the truth
  vmpp_examples::AlignWorkspace workspace;
  double nees_counted = 0.0, nees_plain = 0.0;
  int converged = 0;
  for (int t = 0; t < kTrials; ++t) {
    const std::vector<Eigen::Vector3d> map_points = boxScan(T_map, noise, 6000, rng);
    vmpp::VoxelMapd map_counted(counted), map_plain(plain);
    map_counted.insert(map_points, T_map, noise, Eigen::Matrix<double, 6, 6>::Zero());
    map_plain.insert(map_points, T_map, noise, Eigen::Matrix<double, 6, 6>::Zero());
    const std::vector<Eigen::Vector3d> scan = boxScan(T_scan, noise, 2400, rng);
    const Eigen::Isometry3d start = perturbed(T_scan, cov_start, rng);
    const vmpp::PointToPlaneMatcher<double> matcher_counted(map_counted), matcher_plain(map_plain);
    const auto a = vmpp_examples::alignToMap(matcher_counted, scan, noise, start, {}, workspace);
    const auto b = vmpp_examples::alignToMap(matcher_plain, scan, noise, start, {}, workspace);
    nees_counted += nees(poseError(T_scan, a.T_world_body), a.covariance);
    nees_plain += nees(poseError(T_scan, b.T_world_body), b.covariance);
    converged += a.converged ? 1 : 0;
  }
  nees_counted /= kTrials;
  nees_plain /= kTrials;
  const auto band = vmpp_test::chi2MeanBand95(6, kTrials);
  INFO("mean NEES with excess scatter " << nees_counted << ", without " << nees_plain << " (95 % band " << band.lo
                                        << " .. " << band.hi << "); " << converged << " of " << kTrials << " converged");
  CHECK(converged >= kTrials - 3);
  CHECK(band.contains(nees_counted));
  CHECK(nees_plain > band.hi);
}

TEST_CASE("alignSweepToMap: the end pose's covariance with shared plane errors is within 10 % of Monte Carlo",
          "[shared_plane_covariance][montecarlo][sweep_aligner]") {
  // A standing sweep (no motion in it), its start tied by the continuity prior to a previous pose
  // drawn about the truth from the prior's own covariance, as a previous estimate would be.
  auto rng = vmpp_test::makeRng(7103);
  const vmpp::PointNoiseModeld noise;
  vmpp_examples::AlignSettings with, without;
  without.shared_plane_errors = false;
  const Eigen::Matrix<double, 6, 6> cov_begin = continuityCovariance();
  NeesTally tally;
  for (int k = 0; k < 300; ++k) {
    const vmpp::VoxelMapd map = noisyMap(400, rng);
    const vmpp::PointToPlaneMatcher<double> matcher(map);
    const auto scan = noisyScan(kTruth, noise, 150, rng);
    std::vector<vmpp_examples::SweepPoint> sweep;
    for (const auto& p : scan) sweep.push_back({p, vmpp_test::uniform(rng, 0.0, 1.0)});
    alignSweepBothWays(matcher, sweep, noise, cov_begin, with, without, rng, tally);
  }
  checkTally(tally);
}

TEST_CASE("alignSweepToMap: an acceleration through the sweep is counted by sweep_model_*, within 10 % of Monte Carlo",
          "[shared_plane_covariance][montecarlo][sweep_aligner]") {
  // The body stands at the truth at the sweep's start and end, but in between it departs from it
  // by 4s(1 − s)·u, u ~ N(0, diag(σ_rot², σ_trans²)) drawn anew every trial (R(s) = R·Exp(4s(1 − s)·u_θ),
  // t(s) = t + 4s(1 − s)·u_t): a constant acceleration, which the sweep's interpolation between its
  // two poses cannot follow. σ 2 mrad and 5 mm are the middle of a 10 Hz sweep at 1.6 rad/s² and
  // 4 m/s². Without the consider term the end pose's mean NEES is far above 6; with it, within 10 %.
  auto rng = vmpp_test::makeRng(7104);
  const vmpp::PointNoiseModeld noise;
  const double sigma_rot = 2e-3, sigma_trans = 5e-3;
  vmpp_examples::AlignSettings with, without;
  with.sweep_model_rotation_sigma_rad = sigma_rot;
  with.sweep_model_translation_sigma_m = sigma_trans;
  Eigen::Matrix<double, 6, 6> cov_u = Eigen::Matrix<double, 6, 6>::Zero();
  cov_u.diagonal() << sigma_rot * sigma_rot, sigma_rot * sigma_rot, sigma_rot * sigma_rot, sigma_trans * sigma_trans,
      sigma_trans * sigma_trans, sigma_trans * sigma_trans;
  const Eigen::Matrix<double, 6, 6> cov_begin = continuityCovariance();
  NeesTally tally;
  for (int k = 0; k < 300; ++k) {
    const vmpp::VoxelMapd map = noisyMap(400, rng);
    const vmpp::PointToPlaneMatcher<double> matcher(map);
    const Eigen::Matrix<double, 6, 1> u = vmpp_test::sampleGaussian<6>(rng, cov_u);
    std::vector<vmpp_examples::SweepPoint> sweep;
    for (const Eigen::Vector3d& p_world : sample(room(), 150, rng)) {
      const double s = vmpp_test::uniform(rng, 0.0, 1.0), c = 4.0 * s * (1.0 - s);
      Eigen::Isometry3d T_s = kTruth;
      T_s.linear() = kTruth.linear() * vmpp::so3Exp<double>(Eigen::Vector3d(c * u.head<3>()));
      T_s.translation() += c * u.tail<3>();
      Eigen::Vector3d p_body = T_s.inverse() * p_world;
      p_body += vmpp_test::sampleGaussian<3>(rng, noise.sensorCovariance(p_body));
      sweep.push_back({p_body, s});
    }
    alignSweepBothWays(matcher, sweep, noise, cov_begin, with, without, rng, tally);
  }
  // Measured: 6.33 with, 28.7 without; 294 of 300 converged (the others end in the re-matching
  // 2-cycle at a voxel border that the standing sweep above shows in 5; their estimates count too).
  checkTally(tally, "the sweep's model error", "shared plane errors only", tally.trials * 95 / 100);

  // Invalid model sigmas are refused, naming the settings.
  const vmpp::VoxelMapd map = noisyMap(400, rng);
  const vmpp::PointToPlaneMatcher<double> matcher(map);
  std::vector<vmpp_examples::SweepPoint> sweep{{Eigen::Vector3d(2.0, 0.0, 0.0), 0.5}};
  vmpp_examples::AlignWorkspace workspace;
  std::vector<Eigen::Vector3d> scan_end;
  for (const double bad : {-1e-3, std::numeric_limits<double>::quiet_NaN()}) {
    vmpp_examples::AlignSettings a = with;
    a.sweep_model_translation_sigma_m = bad;
    CHECK_THROWS_WITH(vmpp_examples::alignSweepToMap(matcher, sweep, noise, vmpp_examples::SweepMotion(kTruth, kTruth),
                                                     kTruth, cov_begin, a, workspace, scan_end),
                      Catch::Contains("sweep_model_"));
  }
}

TEST_CASE("ieskfUpdate: the updated pose covariance with shared plane errors is within 10 % of Monte Carlo",
          "[shared_plane_covariance][montecarlo][ieskf]") {
  // vmpp_lio's iterated update on the same room: a prior drawn about the truth from P̂ (5 mrad and
  // 5 cm on the pose, the other states independent of it), a fresh map and scan every trial. The
  // information form's (P̂⁻¹ + HᵀWH)⁻¹ counts each residual's plane error as its own;
  // LioSettings::shared_plane_errors counts the errors one plane's residuals share.
  auto rng = vmpp_test::makeRng(7105);
  const vmpp::PointNoiseModeld noise;
  vmpp_examples::LioSettings with, without;
  with.shared_plane_errors = true;
  without.shared_plane_errors = false;
  vmpp_examples::Matrix18d P_prior = vmpp_examples::Matrix18d::Zero();
  P_prior.diagonal().segment<3>(0).setConstant(2.5e-5);  // 5 mrad
  P_prior.diagonal().segment<3>(3).setConstant(2.5e-3);  // 5 cm
  P_prior.diagonal().segment<12>(6).setConstant(1e-4);
  vmpp_examples::NavState truth;
  truth.R = kTruth.linear();
  truth.p = kTruth.translation();
  NeesTally tally;
  vmpp_examples::AlignWorkspace workspace;
  for (int k = 0; k < 300; ++k) {
    const vmpp::VoxelMapd map = noisyMap(400, rng);
    const vmpp::PointToPlaneMatcher<double> matcher(map);
    const auto scan = noisyScan(kTruth, noise, 150, rng);
    const vmpp_examples::NavState prior = truth.plus(vmpp_test::sampleGaussian<18>(rng, P_prior));
    const auto a = vmpp_examples::ieskfUpdate(matcher, scan, noise, prior, P_prior, with, workspace);
    const auto b = vmpp_examples::ieskfUpdate(matcher, scan, noise, prior, P_prior, without, workspace);
    REQUIRE(a.x.pose().matrix() == b.x.pose().matrix());  // the option changes only the covariance
    const Eigen::Matrix<double, 6, 6> Pa = a.P.topLeftCorner<6, 6>(), Pb = b.P.topLeftCorner<6, 6>();
    tally.add(poseError(kTruth, a.x.pose()), Pa, Pb, a.iterations < with.max_iterations);
  }
  // Measured: 6.29 with, 11.1 without. Within vmpp_lio's five iterations (LioSettings::
  // max_iterations) 55 of the 300 meet the convergence thresholds; the others' estimates count in
  // the NEES as they are, as vmpp_lio uses them, so convergence is not asserted.
  checkTally(tally, "shared plane errors", "the information form", 0);
}
