// The examples' standstill detector on sweeps ray-cast in a box room (10 m x 8 m x 4 m, 2 cm range
// noise, fixed seeds): a spinning pattern that fires at the same bearings every sweep, and a
// rosette-like one that fires at random bearings in a 70° cone each sweep.
#include <catch2/catch.hpp>

#include <cmath>
#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "odometry/standstill_detector.hpp"
#include "support/test_support.hpp"

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kNoise = 0.02;

/// Range from o along the unit ray w (world frame) to the walls of the box [-4, 6] x [-3, 5] x [-1, 3].
double rangeInBox(const Eigen::Vector3d& o, const Eigen::Vector3d& w) {
  const Eigen::Vector3d lo(-4, -3, -1), hi(6, 5, 3);
  double t = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    if (w(k) > 1e-12) t = std::min(t, (hi(k) - o(k)) / w(k));
    if (w(k) < -1e-12) t = std::min(t, (lo(k) - o(k)) / w(k));
  }
  return t;
}

/// Bearings (sensor frame) of a 16-beam spinning LiDAR: ±15° elevation, 0.4° azimuth steps.
std::vector<Eigen::Vector3d> spinningBearings() {
  std::vector<Eigen::Vector3d> out;
  for (int b = 0; b < 16; ++b) {
    const double el = (-15.0 + 2.0 * b) * kPi / 180.0;
    for (int a = 0; a < 900; ++a) {
      const double az = a * 0.4 * kPi / 180.0;
      out.emplace_back(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    }
  }
  return out;
}

/// Random bearings in a 70° cone about the sensor's x axis (a new pattern every sweep).
std::vector<Eigen::Vector3d> coneBearings(std::mt19937_64& rng, int n) {
  std::vector<Eigen::Vector3d> out;
  const double cos_max = std::cos(35.0 * kPi / 180.0);
  while (static_cast<int>(out.size()) < n) {
    const Eigen::Vector3d w = vmpp_test::unitVec(rng);
    if (w.x() >= cos_max) out.push_back(w);
  }
  return out;
}

/// One sweep in the sensor frame from pose T_world_sensor, with range noise.
std::vector<Eigen::Vector3f> sweep(std::mt19937_64& rng, const std::vector<Eigen::Vector3d>& bearings,
                                   const Eigen::Isometry3d& T_world_sensor) {
  std::vector<Eigen::Vector3f> out;
  out.reserve(bearings.size());
  for (const Eigen::Vector3d& w : bearings) {
    const double r = rangeInBox(T_world_sensor.translation(), T_world_sensor.linear() * w) + kNoise * vmpp_test::gauss(rng);
    out.push_back((r * w).cast<float>());
  }
  return out;
}

Eigen::Isometry3d poseAt(const Eigen::Vector3d& t, double yaw_rad = 0.0) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = t;
  return T;
}
}  // namespace

TEST_CASE("standstill detector: still sweeps are still and a translation or a turn is not", "[examples][standstill]") {
  auto rng = vmpp_test::makeRng(515);
  const Eigen::Isometry3d T0 = poseAt({0.3, 0.2, 0.1}, 0.2);
  const bool rosette = GENERATE(false, true);
  CAPTURE(rosette);
  const auto bearings = [&] { return rosette ? coneBearings(rng, 20000) : spinningBearings(); };
  vmpp_examples::StandstillSettings settings;
  settings.range_stddev_m = kNoise;
  vmpp_examples::StandstillDetector detector(settings);
  detector.setReference(sweep(rng, bearings(), T0));
  REQUIRE(detector.referenceCells() > 1000);

  // Standing still for 20 sweeps, each added to the reference as the odometry does.
  double largest_shift = 0;
  for (int k = 0; k < 20; ++k) {
    const auto s = sweep(rng, bearings(), T0);
    const vmpp_examples::StandstillTest t = detector.compare(s);
    CAPTURE(k, t.compared, t.sectors, t.max_sector_shift_m, t.median_difference_m);
    REQUIRE(t.still);
    REQUIRE(t.compared >= settings.min_compared);
    // Two returns of one surface differ by σ√2; the median of that absolute value is 0.95σ.
    CHECK(t.median_difference_m < 1.3 * kNoise);
    largest_shift = std::max(largest_shift, t.max_sector_shift_m);
    detector.addToReference(s);
  }
  // Thousands of returns per sector: their signed median stays within a few millimetres of 0.
  CHECK(largest_shift < 0.25 * kNoise);

  // Moved: 3 cm along the sensor's forward axis, 3 cm sideways, or turned by 1° in place.
  const Eigen::Vector3d forward = T0.linear() * Eigen::Vector3d::UnitX();
  const Eigen::Vector3d left = T0.linear() * Eigen::Vector3d::UnitY();
  for (const Eigen::Isometry3d& T : {poseAt(T0.translation() + 0.03 * forward, 0.2),
                                     poseAt(T0.translation() + 0.03 * left, 0.2),
                                     poseAt(T0.translation(), 0.2 + kPi / 180.0)}) {
    const vmpp_examples::StandstillTest t = detector.compare(sweep(rng, bearings(), T));
    CAPTURE((T.translation() - T0.translation()).transpose(), t.compared, t.sectors, t.max_sector_shift_m);
    CHECK(t.compared >= settings.min_compared);
    CHECK_FALSE(t.still);
  }
}

TEST_CASE("standstill detector: nothing to compare is not still and bad points are skipped", "[examples][standstill]") {
  auto rng = vmpp_test::makeRng(516);
  vmpp_examples::StandstillDetector detector;
  const auto bearings = spinningBearings();
  const Eigen::Isometry3d T0 = poseAt({0, 0, 0});
  std::vector<Eigen::Vector3f> s = sweep(rng, bearings, T0);

  // No reference yet.
  vmpp_examples::StandstillTest t = detector.compare(s);
  CHECK(t.compared == 0);
  CHECK_FALSE(t.still);

  // Non-finite points, points at the origin and too close to it neither enter the reference nor
  // take part in the comparison; an empty sweep is not still.
  std::vector<Eigen::Vector3f> dirty = s;
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  for (std::size_t i = 0; i < dirty.size(); i += 7) dirty[i] = Eigen::Vector3f(nan, 0, 0);
  for (std::size_t i = 3; i < dirty.size(); i += 11) dirty[i] = Eigen::Vector3f(inf, -inf, 1);
  for (std::size_t i = 5; i < dirty.size(); i += 13) dirty[i] = Eigen::Vector3f::Zero();
  for (std::size_t i = 6; i < dirty.size(); i += 17) dirty[i] = Eigen::Vector3f(0.1f, 0.0f, 0.0f);
  detector.setReference(dirty);
  vmpp_examples::StandstillDetector clean;
  std::vector<Eigen::Vector3f> kept;
  for (const auto& p : dirty)
    if (p.allFinite() && p.norm() >= 0.5f) kept.push_back(p);
  clean.setReference(kept);
  CHECK(detector.referenceCells() == clean.referenceCells());

  const auto s2 = sweep(rng, bearings, T0);
  t = detector.compare(s2);
  CHECK(t.still);
  const vmpp_examples::StandstillTest t_clean = clean.compare(s2);
  CHECK(t.compared == t_clean.compared);
  CHECK(t.max_sector_shift_m == t_clean.max_sector_shift_m);

  CHECK_FALSE(detector.compare(std::vector<Eigen::Vector3f>{}).still);
  CHECK(detector.compare(std::vector<Eigen::Vector3f>(100, Eigen::Vector3f(nan, nan, nan))).compared == 0);
}

TEST_CASE("standstill detector: invalid settings name the field", "[examples][standstill]") {
  using Settings = vmpp_examples::StandstillSettings;
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const std::vector<std::pair<std::string, std::function<void(Settings&)>>> cases = {
      {"bearing_cell_rad", [](Settings& s) { s.bearing_cell_rad = 0; }},
      {"range_stddev_m", [&](Settings& s) { s.range_stddev_m = nan; }},
      {"max_sector_shift_sigma", [](Settings& s) { s.max_sector_shift_sigma = -1; }},
      {"min_sector_returns", [](Settings& s) { s.min_sector_returns = 0; }},
      {"max_median_difference_sigma", [&](Settings& s) { s.max_median_difference_sigma = inf; }},
      {"min_compared", [](Settings& s) { s.min_compared = 0; }},
      {"min_range_m", [](Settings& s) { s.min_range_m = -0.1; }},
  };
  for (const auto& [field, spoil] : cases) {
    CAPTURE(field);
    Settings s;
    spoil(s);
    std::string message;
    try {
      vmpp_examples::StandstillDetector d(s);
    } catch (const std::invalid_argument& e) {
      message = e.what();
    }
    CHECK(message.find("StandstillSettings::" + field) != std::string::npos);
  }
}
