// LidarOdometry (examples/odometry/lidar_odometry.hpp) on simulated street and corridor scans:
// tracking against the ground truth, the fine map overruling a coarse level that misleads, a
// caller's prediction instead of constant velocity, align() leaving the maps and the trajectory
// alone, empty scans, invalid predictions, and the covariance of a failed alignment.
//
// The scans are de-skewed with the true trajectory, so that what is measured is the front end alone.
// Measured (street, spinning LiDAR, seed 1, scans 10–54: standing, then driving off; 0.3 m grid,
// first scan on a 0.1 m grid): largest error 1.1 cm / 0.05° with constant velocity, 1.5 cm / 0.03°
// from predictions 0.3 m and 2° off; the bounds are 3 cm and 0.08°. Started at 4 s instead, already
// at 4.5 m/s, constant velocity begins from no motion and the first scans slide 1.7 m along the
// street before the velocity is right: LiDAR-only, a wrong prediction along a weakly constrained
// direction stays wrong.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "odometry/deskew.hpp"
#include "odometry/lidar_odometry.hpp"
#include "odometry/voxel_grid.hpp"
#include "sim/simulator.hpp"

namespace {

struct Scans {
  std::vector<std::vector<Eigen::Vector3d>> sparse;  ///< 0.3 m grid: what is aligned
  std::vector<std::vector<Eigen::Vector3d>> dense;   ///< 0.1 m grid: the first scan's insert
  std::vector<Eigen::Isometry3d> T_world_lidar;      ///< truth at each scan's end
};

std::vector<Eigen::Vector3d> grid(const std::vector<Eigen::Vector3d>& pts, double leaf) {
  const auto d = vmpp_examples::voxelGridDownsample(pts, leaf, 0.5, 80.0);
  return {d.begin(), d.end()};
}

/// The first `count` of scans `first`, first + 1, … of a simulated scene (seed 1, spinning LiDAR),
/// each de-skewed into the LiDAR frame at its end with the true trajectory. Simulated once per
/// process, as far as a test needs them (every test case runs in its own process under ctest).
const Scans& simScans(const std::string& scene, std::size_t first, std::size_t count) {
  struct Cache {
    std::size_t first = 0;
    vmpp_sim::SimSettings ss;
    std::unique_ptr<vmpp_sim::Simulator> sim;
    Scans scans;
  };
  static std::map<std::string, Cache> caches;
  Cache& c = caches[scene];
  if (!c.sim) {
    c.ss.scene = scene;
    c.ss.seed = 1;
    c.sim = std::make_unique<vmpp_sim::Simulator>(c.ss);
    c.first = first;
  }
  if (first != c.first) throw std::logic_error("simScans: one first scan per scene and process");
  Scans& out = c.scans;
  for (std::size_t k = first + out.sparse.size(); k < first + count; ++k) {
    const vmpp_sim::SimulatedScan s = c.sim->scan(k);
    const auto truth = [&](double t) { return Eigen::Isometry3d(c.sim->trajectory().pose(t) * c.ss.T_body_lidar); };
    const Eigen::Isometry3d T_end = truth(s.t_end);
    const auto body = vmpp_examples::deskew(s.points_lidar, s.dt_s, s.t_start, truth, T_end);
    out.sparse.push_back(grid(body, 0.3));
    out.dense.push_back(grid(body, 0.1));
    out.T_world_lidar.push_back(T_end);
  }
  return out;
}

double angleDeg(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle() * 180.0 / 3.14159265358979323846; }

/// Scans 10, 11, … of the street: standing until 2.5 s, then driving off.
const Scans& streetScans(std::size_t count) { return simScans("street", 10, count); }

/// Tracks scans k = 1 … of `s` with process() (scan 0 starts the map on its finer grid) and returns
/// the largest translation (m) and rotation (deg) error against the truth; every scan must align and
/// be sure of itself.
std::pair<double, double> trackWorstError(const Scans& s, vmpp_examples::LidarOdometry& odom) {
  odom.insert(s.dense[0], odom.align(s.dense[0]));
  double worst_m = 0, worst_deg = 0;
  for (std::size_t k = 1; k < s.sparse.size(); ++k) {
    const auto r = odom.process(s.sparse[k]);
    const Eigen::Isometry3d truth = s.T_world_lidar[0].inverse() * s.T_world_lidar[k];
    const Eigen::Isometry3d E = truth.inverse() * r.T_world_body;
    const double deg = angleDeg(E.linear());
    worst_m = std::max(worst_m, E.translation().norm());
    worst_deg = std::max(worst_deg, deg);
    INFO("scan " << k << ": inliers " << r.inlier_fraction << ", error " << E.translation().norm() << " m, " << deg
                 << " deg");
    CHECK(r.aligned);
    CHECK_FALSE(r.unsure);
  }
  return {worst_m, worst_deg};
}

Eigen::Isometry3d perturbation(double metres, double degrees, int k) {
  const Eigen::Vector3d dir = Eigen::Vector3d(std::cos(1.3 * k), std::sin(1.3 * k), 0.3 * std::cos(0.7 * k)).normalized();
  Eigen::Isometry3d P = Eigen::Isometry3d::Identity();
  P.translation() = metres * dir;
  P.linear() = vmpp::so3Exp<double>(degrees * 3.14159265358979323846 / 180.0 * dir.reverse());
  return P;
}

}  // namespace

TEST_CASE("LidarOdometry: tracks a simulated street drive with constant velocity", "[lidar_odometry][sim]") {
  const Scans& s = streetScans(45);
  vmpp_examples::LidarOdometry odom;
  const auto [worst_m, worst_deg] = trackWorstError(s, odom);
  INFO("largest error " << worst_m * 100 << " cm, " << worst_deg << " deg");
  CHECK(worst_m < 0.03);
  CHECK(worst_deg < 0.08);
  CHECK(odom.poses().size() == s.sparse.size());
}

TEST_CASE("LidarOdometry: two threads give the poses, covariances and maps of one", "[lidar_odometry][sim]") {
  const Scans& s = streetScans(20);
  vmpp_examples::LidarOdometrySettings two;
  two.threads = 2;
  vmpp_examples::LidarOdometry serial, threaded(two);
  CHECK(threaded.settings().align.threads == 2);
  serial.insert(s.dense[0], serial.align(s.dense[0]));
  threaded.insert(s.dense[0], threaded.align(s.dense[0]));
  for (std::size_t k = 1; k < s.sparse.size(); ++k) {
    const auto a = serial.process(s.sparse[k]), b = threaded.process(s.sparse[k]);
    INFO("scan " << k);
    CHECK(a.T_world_body.matrix() == b.T_world_body.matrix());
    CHECK(a.covariance == b.covariance);
    CHECK(a.iterations == b.iterations);
    CHECK(a.inlier_fraction == b.inlier_fraction);
  }
  const auto sa = serial.map().stats(), sb = threaded.map().stats();
  CHECK(sa.voxels == sb.voxels);
  CHECK(sa.fathers == sb.fathers);
  CHECK(sa.planar_voxels == sb.planar_voxels);
  vmpp_examples::LidarOdometrySettings bad;
  bad.threads = 0;
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("threads"));
}

TEST_CASE("LidarOdometry: a coarse level that pulls a good start off is overruled by the fine map", "[lidar_odometry][sim]") {
  // The corridor's first 4.5 s: 3 m wide and high, so a 2 m voxel spans wall, floor and ceiling.
  // Passing the first pillar (scan 32), the 2 m level once moved a pose that was right to the
  // centimetre by 0.9 m and 8°; from there the fine level cannot come back. Measured with the
  // fine map as the judge of the coarse result: largest error 1.1 cm / 0.22° (without it, 12.7 m and
  // 24°).
  const Scans& s = simScans("corridor", 0, 45);
  vmpp_examples::LidarOdometry odom;
  const auto [worst_m, worst_deg] = trackWorstError(s, odom);
  INFO("largest error " << worst_m * 100 << " cm, " << worst_deg << " deg");
  CHECK(worst_m < 0.03);
  CHECK(worst_deg < 0.5);
}

TEST_CASE("LidarOdometry: a caller's prediction replaces constant velocity and places the world", "[lidar_odometry][sim]") {
  const Scans& s = streetScans(45);
  // The world frame of this run: the first scan's prediction, e.g. a GNSS fix.
  Eigen::Isometry3d T_world_first = Eigen::Isometry3d::Identity();
  T_world_first.translation() = Eigen::Vector3d(100, -20, 3);
  T_world_first.linear() = vmpp::so3Exp<double>(Eigen::Vector3d(0.0, 0.0, 0.8));
  vmpp_examples::LidarOdometry odom;
  const auto r0 = odom.insert(s.dense[0], odom.align(s.dense[0], T_world_first));
  CHECK(r0.T_world_body.isApprox(T_world_first));
  CHECK_FALSE(r0.aligned);
  CHECK(r0.covariance.isZero());  // the first pose defines the map
  double worst_m = 0, worst_deg = 0;
  for (std::size_t k = 1; k < s.sparse.size(); ++k) {
    // Odometry of the caller's: the true motion since the last scan, 0.3 m and 2° off each time.
    const Eigen::Isometry3d true_motion = s.T_world_lidar[k - 1].inverse() * s.T_world_lidar[k];
    const Eigen::Isometry3d predicted = odom.poses().back() * true_motion * perturbation(0.3, 2.0, int(k));
    const auto r = odom.process(s.sparse[k], predicted);
    const Eigen::Isometry3d truth = T_world_first * s.T_world_lidar[0].inverse() * s.T_world_lidar[k];
    const Eigen::Isometry3d E = truth.inverse() * r.T_world_body;
    worst_m = std::max(worst_m, E.translation().norm());
    worst_deg = std::max(worst_deg, angleDeg(E.linear()));
    INFO("scan " << k << ": inliers " << r.inlier_fraction << ", error " << E.translation().norm() << " m");
    CHECK_FALSE(r.unsure);
  }
  INFO("largest error " << worst_m * 100 << " cm, " << worst_deg << " deg");
  CHECK(worst_m < 0.03);
  CHECK(worst_deg < 0.08);

  // A prediction that is not a rigid transform is refused, and nothing changes.
  const std::size_t poses = odom.poses().size(), voxels = odom.map().stats().voxels;
  Eigen::Isometry3d nan_pose = odom.poses().back();
  nan_pose.translation().x() = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(odom.process(s.sparse[1], nan_pose), Catch::Contains("T_world_body_predicted"));
  Eigen::Isometry3d scaled = odom.poses().back();
  scaled.linear() *= 1.01;
  CHECK_THROWS_WITH(odom.align(s.sparse[1], scaled), Catch::Contains("not a finite rigid transform"));
  CHECK(odom.poses().size() == poses);
  CHECK(odom.map().stats().voxels == voxels);
}

TEST_CASE("LidarOdometry: align() leaves the maps and the trajectory alone, insert() keeps the scan", "[lidar_odometry][sim]") {
  const Scans& s = streetScans(4);
  vmpp_examples::LidarOdometry odom;
  odom.insert(s.dense[0], odom.align(s.dense[0]));
  odom.process(s.sparse[1]);
  const auto before = odom.map().stats();
  const auto a = odom.align(s.sparse[2]);
  const auto b = odom.align(s.sparse[2]);
  CHECK(a.aligned);
  CHECK(a.T_world_body.isApprox(b.T_world_body, 0.0));  // bit for bit: nothing it reads has changed
  CHECK(a.covariance == b.covariance);
  CHECK(odom.poses().size() == 2);
  CHECK(odom.map().stats().voxels == before.voxels);
  CHECK(odom.map().stats().planar_voxels == before.planar_voxels);
  CHECK(odom.map().stats().points_held == before.points_held);
  const auto kept = odom.insert(s.sparse[2], a);
  CHECK(odom.poses().size() == 3);
  CHECK(odom.poses().back().isApprox(a.T_world_body, 0.0));
  CHECK(kept.ms_insert >= 0.0);
  CHECK(odom.map().stats().voxels > before.voxels);
  // process() is align() then insert(): a second odometry fed the same scans ends on the same pose.
  vmpp_examples::LidarOdometry twin;
  twin.insert(s.dense[0], twin.align(s.dense[0]));
  twin.process(s.sparse[1]);
  const auto p = twin.process(s.sparse[2]);
  CHECK(p.T_world_body.isApprox(a.T_world_body, 0.0));
}

TEST_CASE("LidarOdometry: an empty scan keeps the prediction and is flagged", "[lidar_odometry][sim]") {
  const Scans& s = streetScans(4);
  vmpp_examples::LidarOdometry odom;
  odom.insert(s.dense[0], odom.align(s.dense[0]));
  odom.process(s.sparse[1]);
  odom.process(s.sparse[2]);
  const std::size_t voxels = odom.map().stats().voxels;
  const Eigen::Isometry3d expected = odom.poses()[2] * (odom.poses()[1].inverse() * odom.poses()[2]);
  const auto r = odom.process({});
  CHECK(r.unsure);
  CHECK(r.alignment_failed);
  CHECK_FALSE(r.aligned);
  CHECK(r.inlier_fraction == 0.0);
  CHECK(r.T_world_body.isApprox(expected, 1e-12));
  CHECK(odom.map().stats().voxels == voxels);
  CHECK(odom.poses().size() == 4);
}

// A scan of which the map can explain only part, wherever it is placed (here every other point moved
// 200 m off, into no voxel): its inlier fraction falls below retry_inlier_ratio of the median, the two
// re-initialisation seeds do not raise it, and the scan is reported unsure, although each flag of its
// own (convergence, inlier fraction above unsure_inlier_fraction, information) is fine. The pose of
// the points that do match is still right; the flag says the evidence is weak, not that it is wrong.
TEST_CASE("LidarOdometry: a scan whose re-initialisation leaves its inlier fraction low is unsure", "[lidar_odometry][sim]") {
  const Scans& s = streetScans(6);
  vmpp_examples::LidarOdometrySettings settings;
  vmpp_examples::LidarOdometry odom(settings);
  odom.insert(s.dense[0], odom.align(s.dense[0]));
  double fraction_sum = 0;
  for (std::size_t k = 1; k < 5; ++k) {
    const auto r = odom.process(s.sparse[k]);
    CHECK_FALSE(r.unsure);
    CHECK_FALSE(r.retried);
    fraction_sum += r.inlier_fraction;
  }
  std::vector<Eigen::Vector3d> half = s.sparse[5];
  for (std::size_t j = 0; j < half.size(); j += 2) half[j].x() += 200.0;
  const auto r = odom.align(half);
  INFO("inlier fraction " << r.inlier_fraction << ", mean of the scans before " << fraction_sum / 4);
  CHECK(r.aligned);
  CHECK(r.retried);
  CHECK(r.unsure);
  CHECK_FALSE(r.alignment_failed);
  CHECK(r.inlier_fraction > settings.unsure_inlier_fraction);
  CHECK(r.inlier_fraction < settings.retry_inlier_ratio * fraction_sum / 4);
  const Eigen::Isometry3d E = (s.T_world_lidar[0].inverse() * s.T_world_lidar[5]).inverse() * r.T_world_body;
  CHECK(E.translation().norm() < 0.03);
  CHECK(angleDeg(E.linear()) < 0.08);
  // The whole scan: no retry, nothing unsure.
  const auto whole = odom.align(s.sparse[5]);
  CHECK_FALSE(whole.retried);
  CHECK_FALSE(whole.unsure);
  // Without the retry (a ratio low enough not to trigger it) the same half scan is not flagged.
  vmpp_examples::LidarOdometrySettings no_retry = settings;
  no_retry.retry_inlier_ratio = 0.3;
  vmpp_examples::LidarOdometry lenient(no_retry);
  lenient.insert(s.dense[0], lenient.align(s.dense[0]));
  for (std::size_t k = 1; k < 5; ++k) lenient.process(s.sparse[k]);
  const auto l = lenient.align(half);
  CHECK_FALSE(l.retried);
  CHECK_FALSE(l.unsure);
}

// A floor and a wall ahead of it leave the motion along the wall unobserved (the wall's normal and
// the floor's fix four directions): the motion prior holds that direction, and the scan says so.
// A third, perpendicular wall fixes it, and the same scan is sure. On 10 800 points the relative
// test (unsure_relative_information) flags the same scan, since its largest information is large;
// it is turned off here so that the prior-held test is seen alone. (Where they differ, on a
// simulated rosette corridor facing its end wall with 117 points, only the prior-held test flagged
// the scans that slipped: README, "vmpp_lo on the simulator".)
TEST_CASE("LidarOdometry: a direction only the motion prior holds makes the scan unsure", "[lidar_odometry]") {
  const auto scene = [](bool side_wall) {
    std::vector<Eigen::Vector3d> pts;
    for (int i = 0; i < 60; ++i)
      for (int j = 0; j < 60; ++j) {
        pts.emplace_back(0.05 * i, -1.5 + 0.05 * j, -1.2);  // floor
        pts.emplace_back(3.0, -1.5 + 0.05 * j, -1.2 + 0.05 * i);  // wall ahead, normal x
        if (side_wall) pts.emplace_back(0.05 * i, 1.5, -1.2 + 0.05 * j);  // wall to the left, normal y
      }
    return pts;
  };
  for (const bool side_wall : {false, true}) {
    vmpp_examples::LidarOdometrySettings settings;
    settings.unsure_relative_information = 0.0;
    vmpp_examples::LidarOdometry odom(settings);
    const std::vector<Eigen::Vector3d> pts = scene(side_wall);
    odom.process(pts);
    const auto r = odom.process(pts);  // standing still: the same scan again
    INFO((side_wall ? "with" : "without") << " the side wall; iterations " << r.iterations << ", inliers "
                                          << r.inlier_fraction << ", retried " << r.retried
                                          << "; points / prior information " << r.min_points_over_prior_information);
    CHECK(r.aligned);
    // Stays where it stood (blends of floor and wall in the voxels along their edges move it by 2 mm).
    CHECK(r.T_world_body.translation().norm() < 0.01);
    if (side_wall) {
      CHECK_FALSE(r.alignment_failed);
      CHECK_FALSE(r.unsure_fit);
      CHECK(r.prior_held_directions == 0);
      CHECK(r.min_points_over_prior_information > 10.0);
      CHECK_FALSE(r.unsure);
    } else {
      // Along y the points tell a hundredth of what the prior does (the edge voxels' blends). (The
      // iterations also end at their limit here, re-matching those blends: alignment_failed.)
      CHECK(r.prior_held_directions >= 1);
      CHECK(r.min_points_over_prior_information < 0.1);
      CHECK(r.unsure);
    }
  }
  // 0 turns the test off; a negative ratio is refused.
  vmpp_examples::LidarOdometrySettings off;
  off.unsure_relative_information = 0.0;
  off.unsure_points_over_prior_information = 0.0;
  vmpp_examples::LidarOdometry odom(off);
  odom.process(scene(false));
  const auto r = odom.process(scene(false));
  CHECK(r.prior_held_directions == 0);
  CHECK(r.min_points_over_prior_information < 0.1);  // still reported
  vmpp_examples::LidarOdometrySettings bad;
  bad.unsure_points_over_prior_information = -1.0;
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("unsure_points_over_prior_information"));
}

TEST_CASE("LidarOdometry: a scan that matches nothing reports the prior, not an information it lacks", "[lidar_odometry]") {
  // The map: a floor patch; the scan: points 200 m away, in no voxel of the map.
  std::vector<Eigen::Vector3d> floor, far;
  for (int i = 0; i < 60; ++i)
    for (int j = 0; j < 60; ++j) {
      floor.emplace_back(0.05 * i, 0.05 * j, -1.5);
      far.emplace_back(200.0 + 0.05 * i, 0.05 * j, 3.0);
    }
  vmpp_examples::LidarOdometrySettings settings;
  vmpp_examples::LidarOdometry odom(settings);
  odom.process(floor);
  const auto r = odom.align(far);
  CHECK(r.unsure);
  CHECK(r.aligned);
  CHECK(r.prior_held_directions == 6);  // no points matched: only the motion prior holds the pose
  // The fine level's prior: AlignSettings' sigmas scaled by fine_prior_scale (no H was solved).
  const double sr = settings.align.prior_rotation_sigma_rad * settings.fine_prior_scale;
  const double st = settings.align.prior_translation_sigma_m * settings.fine_prior_scale;
  Eigen::Matrix<double, 6, 1> expected;
  expected << sr * sr, sr * sr, sr * sr, st * st, st * st, st * st;
  CHECK(r.covariance.diagonal().isApprox(expected));
  CHECK((r.covariance - Eigen::Matrix<double, 6, 6>(r.covariance.diagonal().asDiagonal())).isZero());

  // Scan after scan that matches nothing: the constant-velocity prediction (a turn of 0.1 rad and
  // 0.5 m per scan, set by a second scan placed by the caller) composes poses with no alignment to
  // re-orthonormalise them; the poses stay rigid. (Without LidarOdometry::rigid the rounding drift
  // compounds: 2e-6 after 30 such scans of a simulated corridor, and the pose was refused.)
  Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
  step.linear() = vmpp::so3Exp<double>(Eigen::Vector3d(0.02, -0.03, 0.1));
  step.translation() = Eigen::Vector3d(0.5, 0.1, 0.0);
  odom.process(far, odom.poses().back() * step);
  for (int k = 0; k < 60; ++k) {
    const auto lost = odom.process(far);
    CHECK(lost.unsure);
  }
  const Eigen::Matrix3d R = odom.poses().back().linear();
  CHECK((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-12);
  CHECK_NOTHROW(odom.align(far, odom.poses().back()));
}

namespace {

/// Scan k of `s` as a LiDAR displaced by `jump` (in its own frame) from the true pose would see it:
/// the same world points, expressed in the frame T_true · jump.
std::vector<Eigen::Vector3d> seenAfterJump(const Scans& s, std::size_t k, const Eigen::Isometry3d& jump) {
  std::vector<Eigen::Vector3d> out;
  for (const Eigen::Vector3d& p : s.sparse[k]) out.push_back(jump.inverse() * p);
  return out;
}

Eigen::Isometry3d jumpBy(const Eigen::Vector3d& t_m, double yaw_deg) {
  Eigen::Isometry3d J = Eigen::Isometry3d::Identity();
  J.translation() = t_m;
  J.linear() = vmpp::so3Exp<double>(Eigen::Vector3d(0, 0, yaw_deg * 3.14159265358979323846 / 180.0));
  return J;
}

}  // namespace

// A slip: the alignment converges with most points matched, but at a pose the platform cannot have
// reached. At 10 Hz the default bounds (40 m/s², 100 rad/s²) allow 0.2 m and 28.6° off constant
// velocity. Here the LiDAR appears to jump sideways within one scan: 0.5 m is reported unsure
// (implausible_motion), 0.1 m is not; the same 0.5 m at a 0.5 s scan period (5 m allowed) is not,
// nor with the test off. The rotation bound likewise, at 20 rad/s² (5.7° at 10 Hz): a 10° yaw jump
// is flagged, 3° is not. The poses themselves are the alignment's, right to the jump, with the
// motion prior on (2 cm and 1.1° at 10 Hz): the map outweighs it. Once the jumped pose is in,
// constant velocity takes the step before it (LidarOdometry::lastMotion), unless the pose before
// the jump was unsure.
TEST_CASE("LidarOdometry: a pose off constant velocity by more than the platform can accelerate is unsure", "[lidar_odometry][sim]") {
  const Scans& s = streetScans(10);
  vmpp_examples::LidarOdometrySettings slow_scans, no_test, tight_rotation;
  slow_scans.scan_period_s = 0.5;
  no_test.max_acceleration_mps2 = 0.0;
  no_test.max_angular_acceleration_radps2 = 0.0;
  tight_rotation.max_angular_acceleration_radps2 = 20.0;
  vmpp_examples::LidarOdometry odom, slow(slow_scans), off(no_test), tight(tight_rotation);
  for (vmpp_examples::LidarOdometry* o : {&odom, &slow, &off, &tight}) {
    o->insert(s.dense[0], o->align(s.dense[0]));
    for (std::size_t k = 1; k < 8; ++k) {
      const auto r = o->process(s.sparse[k]);
      INFO("scan " << k);
      CHECK_FALSE(r.implausible_motion);
      CHECK_FALSE(r.unsure);
    }
  }
  const Eigen::Isometry3d truth = s.T_world_lidar[0].inverse() * s.T_world_lidar[8];
  const auto alignedAfter = [&](vmpp_examples::LidarOdometry& o, const Eigen::Isometry3d& J) {
    const auto r = o.align(seenAfterJump(s, 8, J));
    const Eigen::Isometry3d E = (truth * J).inverse() * r.T_world_body;
    INFO("error against the jumped pose " << E.translation().norm() << " m, " << angleDeg(E.linear()) << " deg");
    CHECK(r.aligned);
    CHECK_FALSE(r.alignment_failed);
    CHECK(E.translation().norm() < 0.03);
    CHECK(angleDeg(E.linear()) < 0.1);
    return r;
  };
  const Eigen::Isometry3d far = jumpBy({0.0, 0.5, 0.0}, 0.0), near = jumpBy({0.0, 0.1, 0.0}, 0.0);
  const auto r_far = alignedAfter(odom, far);
  CHECK(r_far.implausible_motion);
  CHECK(r_far.unsure);
  const auto r_near = alignedAfter(odom, near);
  CHECK_FALSE(r_near.implausible_motion);
  CHECK_FALSE(r_near.unsure);
  CHECK_FALSE(alignedAfter(slow, far).implausible_motion);
  CHECK_FALSE(alignedAfter(off, far).implausible_motion);
  CHECK(alignedAfter(tight, jumpBy(Eigen::Vector3d::Zero(), 10.0)).implausible_motion);
  CHECK_FALSE(alignedAfter(tight, jumpBy(Eigen::Vector3d::Zero(), 3.0)).implausible_motion);
  CHECK_FALSE(alignedAfter(odom, jumpBy(Eigen::Vector3d::Zero(), 10.0)).implausible_motion);

  // Invalid bounds are refused by name.
  vmpp_examples::LidarOdometrySettings bad;
  bad.scan_period_s = 0.0;
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("scan_period_s"));
  bad = {};
  bad.max_acceleration_mps2 = -1.0;
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("max_acceleration_mps2"));
  bad = {};
  bad.max_angular_acceleration_radps2 = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("max_angular_acceleration_radps2"));
  bad = {};
  bad.prior_acceleration_mps2 = -1.0;
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("prior_acceleration_mps2"));
  bad = {};
  bad.prior_angular_acceleration_radps2 = std::numeric_limits<double>::infinity();
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("prior_angular_acceleration_radps2"));

  // An implausible pose is a jump, not a velocity: once it is in, constant velocity predicts the
  // step before it; once a plausible pose follows, the last step again.
  const Eigen::Isometry3d step_before = odom.lastMotion();
  CHECK(odom.insert(seenAfterJump(s, 8, far), r_far).implausible_motion);
  const auto& P = odom.poses();
  const Eigen::Isometry3d jump_step = P[P.size() - 2].inverse() * P.back();
  CHECK((jump_step.translation() - step_before.translation()).norm() > 0.4);
  CHECK(odom.lastMotion().isApprox(step_before, 1e-12));
  const auto r9 = odom.process(seenAfterJump(s, 9, far));  // the LiDAR carries on from the jumped pose
  CHECK_FALSE(r9.implausible_motion);
  CHECK(odom.lastMotion().isApprox(P[P.size() - 2].inverse() * P.back(), 1e-12));

  // When the pose before the jump was itself unsure, the step into it is the likely slip that the
  // jump corrects: the last step stays the prediction.
  // The rule reads unsure_fit: a pose unsure only because the motion prior held a direction of it
  // (prior_held_directions) counts as sure there, as the rule was measured before that test.
  for (const bool fit_doubted : {true, false}) {
    vmpp_examples::LidarOdometry doubted;
    doubted.insert(s.dense[0], doubted.align(s.dense[0]));
    for (std::size_t k = 1; k < 8; ++k) doubted.process(s.sparse[k]);
    vmpp_examples::ScanResult r8 = doubted.align(s.sparse[8]);
    r8.unsure = true;  // as if the alignment had doubted it
    r8.unsure_fit = fit_doubted;
    if (!fit_doubted) r8.prior_held_directions = 1;
    doubted.insert(s.sparse[8], r8);
    const auto r9_far = doubted.align(seenAfterJump(s, 9, far));
    CHECK(r9_far.implausible_motion);
    doubted.insert(seenAfterJump(s, 9, far), r9_far);
    const auto& Q = doubted.poses();
    const std::size_t n = Q.size();
    INFO("the pose before the jump doubted by the fit: " << fit_doubted);
    if (fit_doubted) CHECK(doubted.lastMotion().isApprox(Q[n - 2].inverse() * Q[n - 1], 1e-12));
    else CHECK(doubted.lastMotion().isApprox(Q[n - 3].inverse() * Q[n - 2], 1e-12));
  }
}

namespace {

/// A trace of a scan pattern across the floor z = −1.25: n points along x from x0, at y, with times
/// s0 + (s1 − s0)·k/(n − 1) (fractions of the sweep). In the body frame of the identity pose. The
/// floor is mid-voxel: the points carry no noise but the noise model's covariance, so the noise
/// compensation tilts a voxel's fit of them a little, and on a voxel face that tilt alone would
/// decide on which side of it the map keys the next points (VoxelMapSettings::assign_by_projection).
void addTrace(std::vector<Eigen::Vector3d>& scan, std::vector<vmpp_examples::SweepPoint>& sweep, double x0, double y,
              int n, double s0, double s1) {
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d p(x0 + 0.05 * k, y, -1.25);
    scan.push_back(p);
    sweep.push_back({p, s0 + (s1 - s0) * k / double(n - 1)});
  }
}

/// A result to insert at the identity pose: the first scan's, or one aligned there.
vmpp_examples::ScanResult atIdentity(bool first) {
  vmpp_examples::ScanResult r;
  r.aligned = !first;
  if (!first) r.covariance = 1e-8 * Eigen::Matrix<double, 6, 6>::Identity();
  return r;
}

}  // namespace

// Trace admission: one trace through a voxel waits outside the maps; a second trace, in a later
// sweep or in the same sweep more than trace_gap later, lets both in; a voxel with a plane takes a
// single trace at once; waiting points that no second trace meets are dropped after
// trace_wait_sweeps; off, insertSweep() is insert().
TEST_CASE("LidarOdometry: with trace admission a voxel's points wait for a second trace", "[lidar_odometry]") {
  vmpp_examples::LidarOdometrySettings s;
  s.trace_admission = true;
  s.trace_wait_sweeps = 3;
  vmpp_examples::LidarOdometry odom(s);
  // Sweep 0: one trace along x ∈ [0, 4.95) at y = 0.2 (10 voxels of 0.5 m, 10 points each), its
  // times 0.01 of a sweep apart: one pass per voxel.
  std::vector<Eigen::Vector3d> scan;
  std::vector<vmpp_examples::SweepPoint> sweep;
  addTrace(scan, sweep, 0.0, 0.2, 100, 0.0, 0.99);
  auto r = odom.insertSweep(scan, sweep, atIdentity(true));
  CHECK(r.admitted_points == 0);
  CHECK(r.waiting_points == 100);
  CHECK(odom.waitingPoints() == 100);
  CHECK(odom.map().stats().points_held == 0);
  CHECK(odom.poses().size() == 1);

  // Sweep 1: a second trace through the same voxels (y = 0.3, reversed in time): both go in.
  scan.clear();
  sweep.clear();
  addTrace(scan, sweep, 0.0, 0.3, 100, 0.99, 0.0);
  r = odom.insertSweep(scan, sweep, atIdentity(false));
  CHECK(r.admitted_points == 200);
  CHECK(r.admitted_waiting_points == 100);
  CHECK(r.waiting_points == 0);
  CHECK(odom.map().stats().points_held == 200);
  CHECK(odom.map().stats().planar_voxels == 10);
  CHECK(odom.map().checkInvariants().empty());

  // Sweep 2: one trace through those voxels, which now hold planes (admitted at once), and two
  // passes of one sweep through new voxels (x ∈ [10, 12.5), times 0.0–0.2 and 0.5–0.7: admitted);
  // one pass through further new voxels (x ∈ [20, 22.5): waits).
  scan.clear();
  sweep.clear();
  addTrace(scan, sweep, 0.0, 0.25, 100, 0.0, 0.3);
  addTrace(scan, sweep, 10.0, 0.1, 50, 0.0, 0.2);
  addTrace(scan, sweep, 10.0, 0.4, 50, 0.5, 0.7);
  addTrace(scan, sweep, 20.0, 0.2, 50, 0.8, 0.99);
  r = odom.insertSweep(scan, sweep, atIdentity(false));
  CHECK(r.admitted_points == 200);
  CHECK(r.admitted_waiting_points == 0);
  CHECK(r.waiting_points == 50);
  CHECK(odom.map().stats().points_held == 400);

  // Sweeps 3 and 4 cross other voxels only: the trace at x ≥ 20 waited its three sweeps and is
  // dropped at sweep 5.
  for (int k = 3; k <= 5; ++k) {
    scan.clear();
    sweep.clear();
    addTrace(scan, sweep, 0.0, 0.35, 10, 0.0, 0.05);  // the first voxel: has a plane
    r = odom.insertSweep(scan, sweep, atIdentity(false));
    INFO("sweep " << k);
    CHECK(r.admitted_points == 10);
    CHECK(r.waiting_points == (k < 5 ? 50u : 0u));
  }
  CHECK(odom.map().checkInvariants().empty());

  // Sizes must agree.
  sweep.pop_back();
  CHECK_THROWS_WITH(odom.insertSweep(scan, sweep, atIdentity(false)), Catch::Contains("insertSweep"));

  // Off (the default): insertSweep is insert.
  vmpp_examples::LidarOdometry plain;
  scan.clear();
  sweep.clear();
  addTrace(scan, sweep, 0.0, 0.2, 100, 0.0, 0.99);
  r = plain.insertSweep(scan, sweep, atIdentity(true));
  CHECK(plain.map().stats().points_held == 100);
  CHECK(plain.waitingPoints() == 0);

  // Invalid settings are refused by name.
  vmpp_examples::LidarOdometrySettings bad;
  bad.trace_gap = 1.0;
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("trace_gap"));
  bad = {};
  bad.trace_wait_sweeps = 0;
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad), Catch::Contains("trace_wait_sweeps"));
}
