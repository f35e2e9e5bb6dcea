// What motion within a sweep does to a rigid registration: a simulated 32-beam pair, 0.6 m and
// 3.5° apart (the street at 6 m/s), registered with alignToMap (the map from the first sweep, the
// second aligned from its true pose). Exactly de-skewed by the ground truth, the pair is rigid:
// the whole sweep and each part of it (first and second half in time, lower and upper 16 beams)
// register to its true transform. Raw, each sweep is smeared by its own motion, and no rigid
// transform fits it: the registration moves off the true one and the parts disagree. This is the
// control for the registration_pair measurement (tests/realdata/test_registration_pair.cpp, README).
#include <catch2/catch.hpp>

#include <cmath>
#include <cstddef>
#include <vector>

#include <Eigen/Geometry>

#include <vmpp/vmpp.hpp>

#include "odometry/gauss_newton_aligner.hpp"
#include "sim/simulator.hpp"

namespace registration_skew_test {

double angleDeg(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle() * 180.0 / vmpp_sim::kPi; }

struct Pair {
  std::vector<Eigen::Vector3d> target, source;  ///< each in the LiDAR frame at its sweep's end
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
};

Pair simulatePair(bool deskew) {
  vmpp_sim::SimSettings ss;
  ss.scene = "street";
  ss.duration_s = 20.3;
  vmpp_sim::Simulator sim(ss);
  const auto sweep = [&](std::size_t k, Eigen::Isometry3d& T_world_end) {
    const vmpp_sim::SimulatedScan sc = sim.scan(k);
    T_world_end = sim.trajectory().pose(sc.t_end) * ss.T_body_lidar;
    std::vector<Eigen::Vector3d> pts;
    pts.reserve(sc.points_lidar.size());
    for (std::size_t i = 0; i < sc.points_lidar.size(); ++i) {
      Eigen::Vector3d p = sc.points_lidar[i].cast<double>();
      if (deskew) p = T_world_end.inverse() * (sim.trajectory().pose(sc.t_start + sc.dt_s[i]) * ss.T_body_lidar) * p;
      pts.push_back(p);
    }
    return pts;
  };
  Pair pair;
  Eigen::Isometry3d T_world_target, T_world_source;
  pair.target = sweep(200, T_world_target);
  pair.source = sweep(201, T_world_source);
  pair.T_target_source = T_world_target.inverse() * T_world_source;
  return pair;
}

struct Registrations {
  vmpp_examples::AlignResult whole;
  std::vector<vmpp_examples::AlignResult> parts;  ///< first half, second half in time; lower, upper beams
};

Registrations registerParts(const Pair& pair) {
  const vmpp::PointNoiseModeld noise;
  vmpp::VoxelMapd map;
  map.insert(pair.target, Eigen::Isometry3d::Identity(), noise);
  const vmpp::PointToPlaneMatcher<double> matcher(map);
  vmpp_examples::AlignSettings s;
  s.prior_translation_sigma_m = 0.1;
  s.prior_rotation_sigma_rad = 0.02;
  Registrations out;
  out.whole = vmpp_examples::alignToMap(matcher, pair.source, noise, pair.T_target_source, s);
  const std::size_t n = pair.source.size();
  std::vector<std::vector<Eigen::Vector3d>> parts(4);
  for (std::size_t i = 0; i < n; ++i) {
    parts[i < n / 2 ? 0 : 1].push_back(pair.source[i]);
    parts[i % 32 < 16 ? 2 : 3].push_back(pair.source[i]);  // the simulator fires the 32 beams of an azimuth in order
  }
  for (const auto& p : parts) out.parts.push_back(vmpp_examples::alignToMap(matcher, p, noise, pair.T_target_source, s));
  return out;
}

}  // namespace registration_skew_test

TEST_CASE("alignToMap: a moving pair de-skewed exactly is rigid, the raw pair is not", "[registration][sim]") {
  namespace rs = registration_skew_test;
  const rs::Pair exact = rs::simulatePair(true);
  REQUIRE(exact.source.size() > 20000);
  REQUIRE(exact.T_target_source.translation().norm() > 0.5);
  REQUIRE(rs::angleDeg(exact.T_target_source.linear()) > 3.0);

  const rs::Registrations rx = rs::registerParts(exact);
  const auto errorDeg = [&](const vmpp_examples::AlignResult& r, const rs::Pair& p) {
    return rs::angleDeg(p.T_target_source.linear().transpose() * r.T_world_body.linear());
  };
  const auto errorM = [&](const vmpp_examples::AlignResult& r, const rs::Pair& p) {
    return (p.T_target_source.inverse() * r.T_world_body).translation().norm();
  };
  // Measured: whole 0.008° / 1.1 mm; parts within 0.018° / 4.7 mm (the first half sees less).
  CHECK(rx.whole.converged);
  CHECK(errorDeg(rx.whole, exact) < 0.03);
  CHECK(errorM(rx.whole, exact) < 0.01);
  double spread_exact = 0;
  for (const auto& part : rx.parts) {
    CHECK(part.converged);
    CHECK(errorDeg(part, exact) < 0.05);
    CHECK(errorM(part, exact) < 0.01);
    for (const auto& other : rx.parts)
      spread_exact = std::max(spread_exact, rs::angleDeg(part.T_world_body.linear().transpose() * other.T_world_body.linear()));
  }

  const rs::Pair raw = rs::simulatePair(false);
  const rs::Registrations rr = rs::registerParts(raw);
  // Measured: whole 0.15°; the time halves 0.40° and 0.11° from the truth, 0.33° apart.
  CHECK(rr.whole.converged);
  CHECK(errorDeg(rr.whole, raw) > 0.1);
  const double halves_raw = rs::angleDeg(rr.parts[0].T_world_body.linear().transpose() * rr.parts[1].T_world_body.linear());
  CHECK(halves_raw > 0.2);
  CHECK(halves_raw > 5 * spread_exact);
  WARN("moving pair (0.6 m, 3.5 deg): de-skewed whole " << errorDeg(rx.whole, exact) << " deg, parts within "
                                                        << spread_exact << " deg of each other; raw whole "
                                                        << errorDeg(rr.whole, raw) << " deg, time halves " << halves_raw
                                                        << " deg apart");
}
