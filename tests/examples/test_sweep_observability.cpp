// The Fisher information of a simulated sweep's pose (sim/sweep_observability.hpp): against
// numeric derivatives of the simulator's ray caster, against Monte Carlo, and on scenes whose
// unobservable directions are known.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Dense>

#include <vmpp/core/so3.hpp>

#include "sim/scene.hpp"
#include "sim/simulator.hpp"
#include "sim/sweep_observability.hpp"

// A named namespace: the examples' tests are one unity translation unit, and other files' helpers
// (room(), perturbed()) have the names these would have had.
namespace observability_test {

using vmpp_sim::Box;
using vmpp_sim::Scene;
using vmpp_sim::Simulator;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

Box wallBox(double x0, double y0, double z0, double x1, double y1, double z1) {
  Box b;
  b.lo = Eigen::Vector3d(x0, y0, z0);
  b.hi = Eigen::Vector3d(x1, y1, z1);
  return b;
}

/// A wall 5 m ahead (x = 5), 100 m wide and high; nothing else unless asked.
Scene wallAhead(bool floor) {
  Scene sc;
  sc.ground.present = floor;  // z = 0
  sc.boxes.push_back(wallBox(5.0, -50, -50, 5.2, 50, 50));
  return sc;
}

/// A closed 8 x 6 x 3 m room: four walls, the floor at z = 0 and the ceiling at z = 3.
Scene roomScene() {
  Scene sc;
  sc.has_ceiling = true;
  sc.ceiling_z = 3.0;
  sc.boxes.push_back(wallBox(-4.2, -3.2, 0, -4, 3.2, 3));
  sc.boxes.push_back(wallBox(4, -3.2, 0, 4.2, 3.2, 3));
  sc.boxes.push_back(wallBox(-4.2, -3.2, 0, 4.2, -3, 3));
  sc.boxes.push_back(wallBox(-4.2, 3, 0, 4.2, 3.2, 3));
  return sc;
}

/// Every `stride`-th group of `group` consecutive rays of a pattern (the spinning LiDAR's 32 beams
/// of an azimuth are a group).
std::vector<Simulator::Ray> everyNth(const std::vector<Simulator::Ray>& all, int stride, int group) {
  std::vector<Simulator::Ray> rays;
  for (std::size_t i = 0; i < all.size(); ++i)
    if ((i / std::size_t(group)) % std::size_t(stride) == 0) rays.push_back(all[i]);
  return rays;
}

/// The rosette's rays over one 0.1 s sweep from absolute time t0, every `stride`-th.
std::vector<Simulator::Ray> rosetteRays(double t0, int stride = 1) {
  return everyNth(Simulator::firingPattern(vmpp_sim::LidarType::kRosette, t0, 0.1), stride, 1);
}

/// The spinning LiDAR's rays, every `stride`-th azimuth.
std::vector<Simulator::Ray> spinningRays(int stride = 1) {
  return everyNth(Simulator::firingPattern(vmpp_sim::LidarType::kSpinning, 0.0, 0.1), stride,
                  Simulator::kSpinningBeams);
}

Eigen::Isometry3d poseFromRpy(const Eigen::Vector3d& rpy_rad, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(rpy_rad.z(), Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(rpy_rad.y(), Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(rpy_rad.x(), Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = t;
  return T;
}

/// The pose perturbed as the residual API's convention: R·Exp(δθ), t + δt.
Eigen::Isometry3d perturbedRight(const Eigen::Isometry3d& T, const Vec6& x) {
  Eigen::Isometry3d P = T;
  P.linear() = T.linear() * vmpp::so3Exp<double>(Eigen::Vector3d(x.head<3>()));
  P.translation() += x.tail<3>();
  return P;
}

/// Relative size of the information along a unit direction v: vᵀIv over the largest eigenvalue.
double relativeInformation(const Mat6& I, const Vec6& v) {
  return v.dot(I * v) / Eigen::SelfAdjointEigenSolver<Mat6>(I, Eigen::EigenvaluesOnly).eigenvalues()(5);
}

Vec6 axis6(int i) { return Vec6::Unit(i); }

}  // namespace observability_test

using namespace observability_test;

TEST_CASE("observability: the information is the ray caster's range information (central differences)",
          "[observability]") {
  // Without bearing noise a return's point-to-plane information n̂ᵀ… / σ_n² equals (∂r/∂x)² / σ_r²,
  // r the range the ray caster returns from the perturbed pose: the point-to-plane Jacobian is
  // −(n̂·d)·∂r/∂x and σ_n = σ_r |n̂·d|. Checked ray by ray against central differences of
  // Scene::cast, on the room (boxes, floor, ceiling) and the street (cylinders too).
  const double sigma_r = 0.02, h = 1e-6;
  struct Case {
    Scene scene;
    Eigen::Isometry3d T;
    std::vector<Simulator::Ray> rays;
  };
  vmpp_sim::SimSettings street_settings;
  street_settings.scene = "street";
  const Simulator street(street_settings);
  std::vector<Case> cases;
  cases.push_back({roomScene(), poseFromRpy({0.05, -0.1, 0.7}, {0.5, -0.3, 1.3}), spinningRays(37)});
  cases.push_back({street.scene(), street.trajectory().pose(20.0) * street_settings.T_body_lidar, spinningRays(29)});
  std::size_t compared = 0;
  for (const Case& c : cases) {
    std::vector<int> boxes, cyls;
    c.scene.cull(c.T.translation(), 105, boxes, cyls);
    for (const Simulator::Ray& ray : c.rays) {
      const auto obs = vmpp_sim::observeReturns(c.scene, c.T, {ray}, 0.0, 0.5, 100.0, sigma_r, 0.0);
      if (obs.used == 0) continue;  // no hit, or an edge
      Eigen::Matrix<double, 1, 6> Jr;
      bool smooth = true;
      for (int i = 0; i < 6; ++i) {
        const Eigen::Isometry3d Tp = perturbedRight(c.T, h * axis6(i)), Tm = perturbedRight(c.T, -h * axis6(i));
        const double rp = c.scene.cast(Tp.translation(), Tp.linear() * ray.dir_lidar, 0.5, 100.0, 0.0, boxes, cyls);
        const double rm = c.scene.cast(Tm.translation(), Tm.linear() * ray.dir_lidar, 0.5, 100.0, 0.0, boxes, cyls);
        smooth = smooth && rp < 100.0 && rm < 100.0;
        Jr(i) = (rp - rm) / (2 * h);
      }
      REQUIRE(smooth);
      const Mat6 numeric = Jr.transpose() * Jr / (sigma_r * sigma_r);
      INFO("ray " << ray.dir_lidar.transpose());
      CHECK((obs.information - numeric).norm() <= 1e-5 * numeric.norm());
      ++compared;
    }
  }
  CHECK(compared > 500);
}

TEST_CASE("observability: the bound is what least squares reaches (Monte Carlo)", "[observability]") {
  // Returns drawn as the simulator draws them (range noise along the beam, bearing noise as two
  // small angles across it, the point placed along the noisy direction), then one Gauss–Newton
  // step of the point-to-plane least squares from the true pose against the true planes: for this
  // linear-Gaussian problem the estimate's covariance is I⁻¹, so the NEES xᵀIx averages 6. 400
  // trials: the sum is χ² with 2400 degrees of freedom, 99 % band 2400 ± 2.576·√4800.
  const double sigma_r = 0.02, sigma_b = 0.1 * 3.14159265358979 / 180;
  const Scene sc = roomScene();
  const Eigen::Isometry3d T = poseFromRpy({0.02, 0.03, 0.4}, {-0.7, 0.4, 1.2});
  const vmpp_sim::ObservabilitySettings settings;
  const auto rets = vmpp_sim::castReturns(sc, T, spinningRays(8), 0.0, 0.5, 100.0, settings);
  REQUIRE(rets.size() > 2000);
  const auto obs = vmpp_sim::observeReturns(sc, T, spinningRays(8), 0.0, 0.5, 100.0, sigma_r, sigma_b);
  REQUIRE(obs.unobservable == 0);
  const Eigen::LDLT<Mat6> I(obs.information);
  std::mt19937 rng(7);
  std::normal_distribution<double> nr(0, sigma_r), nb(0, sigma_b);
  const int trials = 400;
  double nees_sum = 0;
  for (int k = 0; k < trials; ++k) {
    Vec6 g = Vec6::Zero();
    for (const auto& ret : rets) {
      const Eigen::Vector3d e1 = ret.dir_lidar.unitOrthogonal(), e2 = ret.dir_lidar.cross(e1);
      const Eigen::Vector3d d = (ret.dir_lidar + nb(rng) * e1 + nb(rng) * e2).normalized();
      const Eigen::Vector3d p = (ret.range_m + nr(rng)) * d;
      const double resid = ret.n_lidar.dot(p - ret.p_lidar);  // the true plane, in the LiDAR frame
      g += vmpp_sim::returnJacobian(ret, T.linear()).transpose() * resid /
           vmpp_sim::normalVariance(ret, sigma_r, sigma_b);
    }
    const Vec6 x = -I.solve(g);
    nees_sum += x.dot(obs.information * x);
  }
  const double dof = 6.0 * trials, half = 2.576 * std::sqrt(2 * dof);
  INFO("mean NEES " << nees_sum / trials);
  CHECK(nees_sum > dof - half);
  CHECK(nees_sum < dof + half);
}

TEST_CASE("observability: one wall leaves three directions free, a wall and a floor one", "[observability]") {
  const auto rays = rosetteRays(3.0);
  SECTION("a wall alone: the translations along it and the rotation about its normal") {
    const auto obs = vmpp_sim::observeReturns(wallAhead(false), Eigen::Isometry3d::Identity(), rays, 0.0, 0.5, 100.0,
                                              0.02, 0.0017);
    REQUIRE(obs.used > 19000);
    CHECK(obs.unobservable == 3);
    for (int i : {0, 4, 5}) CHECK(relativeInformation(obs.information, axis6(i)) < 1e-12);  // roll, δt_y, δt_z
    for (int i : {1, 2, 3}) CHECK(relativeInformation(obs.information, axis6(i)) > 1e-4);   // pitch, yaw, δt_x
  }
  SECTION("a wall and the floor: only the translation along the line where they meet") {
    const Eigen::Isometry3d T = poseFromRpy({0, 0, 0}, {0, 0, 1.2});
    const auto obs = vmpp_sim::observeReturns(wallAhead(true), T, rays, 0.0, 0.5, 100.0, 0.02, 0.0017);
    CHECK(obs.unobservable == 1);
    CHECK(std::abs(obs.weakest_direction(4)) > 1 - 1e-9);  // δt_y
    CHECK(obs.translation_bound_m > 99);                   // the vague prior's 100 m
    CHECK(obs.rotation_bound_rad < 1e-3);                  // every rotation is still fixed
  }
  SECTION("inside a room every direction is observed") {
    const auto obs =
        vmpp_sim::observeReturns(roomScene(), poseFromRpy({0, 0, 0.3}, {0, 0, 1.2}), spinningRays(4), 0.0, 0.5, 100.0, 0.02, 0.0017);
    CHECK(obs.unobservable == 0);
    CHECK(obs.translation_bound_m < 1e-3);
    CHECK(obs.rotation_bound_rad < 1e-3);  // measured 3.7·10⁻⁴ m and 1.1·10⁻⁴ rad (8000 returns)
  }
  SECTION("edges are left out and a leaf keeps one return per cell") {
    const auto all = vmpp_sim::observeReturns(roomScene(), Eigen::Isometry3d::Identity() * Eigen::Translation3d(0, 0, 1.2),
                                              spinningRays(), 0.0, 0.5, 100.0, 0.02, 0.0017);
    vmpp_sim::ObservabilitySettings leaf;
    leaf.leaf_m = 0.3;
    const auto cells = vmpp_sim::observeReturns(roomScene(), Eigen::Isometry3d::Identity() * Eigen::Translation3d(0, 0, 1.2),
                                                spinningRays(), 0.0, 0.5, 100.0, 0.02, 0.0017, leaf);
    CHECK(all.on_edges > 0);
    CHECK(all.used + all.on_edges == all.returns);
    CHECK(cells.used < all.used / 4);
    CHECK(cells.on_edges == all.on_edges);
    // Fewer returns, less information: the bound grows.
    CHECK(cells.translation_bound_m > all.translation_bound_m);
  }
}

TEST_CASE("observability: the rosette corridor's corners leave the new leg's axis unobserved", "[observability]") {
  // The claim the README makes of vmpp_lo's rosette corridor: at the first corner (the turn begins
  // at 12.8 s), scans 129–132 see only the end wall and the floor, so no sweep fixes the position
  // along the new leg (world y); on the straight before, and with the spinning LiDAR, every
  // direction is observed.
  vmpp_sim::SimSettings s;
  s.scene = "corridor";
  s.lidar = vmpp_sim::LidarType::kRosette;
  const Simulator rosette(s);
  for (std::size_t k = 129; k <= 132; ++k) {
    const auto obs = vmpp_sim::observeSweep(rosette, k);
    INFO("rosette scan " << k);
    CHECK(obs.unobservable == 1);
    CHECK(std::abs(obs.weakest_direction(4)) > 0.999);
  }
  CHECK(vmpp_sim::observeSweep(rosette, 100).unobservable == 0);
  s.lidar = vmpp_sim::LidarType::kSpinning;
  const Simulator spinning(s);
  for (std::size_t k = 129; k <= 132; ++k) CHECK(vmpp_sim::observeSweep(spinning, k).unobservable == 0);
}

TEST_CASE("observability: bad settings and scans past the end throw", "[observability]") {
  const auto rays = rosetteRays(0.0, 100);
  vmpp_sim::ObservabilitySettings bad;
  bad.leaf_m = -1;
  CHECK_THROWS_WITH(vmpp_sim::observeReturns(roomScene(), Eigen::Isometry3d::Identity(), rays, 0, 0.5, 100, 0.02, 0, bad),
                    Catch::Contains("leaf_m"));
  bad = {};
  bad.probe_step_rad = std::nan("");
  CHECK_THROWS_WITH(vmpp_sim::observeReturns(roomScene(), Eigen::Isometry3d::Identity(), rays, 0, 0.5, 100, 0.02, 0, bad),
                    Catch::Contains("probe_step_rad"));
  CHECK_THROWS_WITH(vmpp_sim::observeReturns(roomScene(), Eigen::Isometry3d::Identity(), rays, 0, 0.5, 100, 0, 0),
                    Catch::Contains("noise"));
  vmpp_sim::SimSettings s;
  s.duration_s = 1.0;
  const Simulator sim(s);
  CHECK_THROWS_AS(vmpp_sim::observeSweep(sim, sim.scanCount()), std::out_of_range);
}
