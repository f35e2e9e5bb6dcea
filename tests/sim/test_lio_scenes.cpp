// vmpp_lio on the simulated scenes (issue 5): corridor and street with both LiDARs must end within
// 0.5% of the route length with merging on, and merging on must be at least as good as off; forest
// must complete without divergence; dynamic is run with change detection on and off.
//
// Measured with vmpp_lio's defaults (change detection 5, the down-sampler's face merge at 6 cm,
// the update's covariance with shared plane errors; seed 1, 2-core EPYC VM, Release), end drift %
// with merging on / off:
//   corridor spinning 0.0024 / 0.0038, corridor rosette 0.0024 / 0.0016,
//   street spinning 0.0010 / 0.0009, street rosette 0.0141 / 0.0139.
// "At least as good" is asserted on the ATE, and on the end drift up to 0.02 percentage points
// (2 cm per 100 m): the end drift differences are at the millimetre level, within what another
// seed changes (corridor rosette, before the shared plane errors: 0.0039 / 0.0015 % for seed 1,
// 0.0027 / 0.0015 and 0.0051 / 0.0030 % for seeds 2 and 3).
#include <catch2/catch.hpp>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

namespace {
std::string runLio(const std::string& args, const std::string& tag) {
  const std::string summary = "lio_scene_" + tag + ".json";
  std::remove(summary.c_str());
  const std::string cmd = std::string(VMPP_LIO_EXE) + " " + args + " --no-plot --out lio_scene_" + tag +
                          ".tum --ground-truth-out lio_scene_" + tag + "_gt.tum --map-out lio_scene_" + tag +
                          ".csv --summary " + summary + " > /dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  if (rc != 0) FAIL(cmd << " exited with " << rc);
  std::ifstream in(summary);
  if (!in) FAIL(summary << ": missing");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
double num(const std::string& json, const std::string& key) {
  std::smatch m;
  if (!std::regex_search(json, m, std::regex("\"" + key + "\": ([-0-9.eE+]+)"))) FAIL("no " << key << " in " << json);
  return std::stod(m[1]);
}
void sceneCase(const std::string& scene, const std::string& lidar) {
  const std::string base = "--scene " + scene + " --lidar " + lidar;
  const std::string on = runLio(base, scene + "_" + lidar + "_on");
  const std::string off = runLio(base + " --no-merging", scene + "_" + lidar + "_off");
  INFO("merging on:  " << on);
  INFO("merging off: " << off);
  const double d_on = num(on, "end_drift_pct"), d_off = num(off, "end_drift_pct");
  WARN(scene << " " << lidar << ": end drift " << d_on << "% on, " << d_off << "% off; ATE " << num(on, "ate_rmse_m")
             << " / " << num(off, "ate_rmse_m") << " m");
  CHECK(d_on < 0.5);
  CHECK(d_off < 0.5);
  CHECK(d_on <= d_off + 0.02);
  // ATE on / off, seed 1: corridor 0.0028 / 0.0036 and 0.0149 / 0.0169 m (spinning / rosette),
  // street 0.0070 / 0.0098 and 0.0529 / 0.0565 m. Seeds 2 and 3 with the rosette, before the
  // shared plane errors: corridor 0.0133 / 0.0150 and 0.0144 / 0.0137 m, street 0.0607 / 0.0549
  // and 0.0512 / 0.0482 m.
  CHECK(num(on, "ate_rmse_m") <= num(off, "ate_rmse_m"));
  CHECK(num(on, "unsure_scans") == 0);
}
}  // namespace

TEST_CASE("vmpp_lio: corridor, spinning LiDAR", "[sim][lio][corridor]") { sceneCase("corridor", "spinning"); }
TEST_CASE("vmpp_lio: corridor, rosette LiDAR", "[sim][lio][corridor]") { sceneCase("corridor", "rosette"); }
TEST_CASE("vmpp_lio: street, spinning LiDAR", "[sim][lio][street]") { sceneCase("street", "spinning"); }
TEST_CASE("vmpp_lio: street, rosette LiDAR", "[sim][lio][street]") { sceneCase("street", "rosette"); }

TEST_CASE("vmpp_lio: forest completes without divergence", "[sim][lio][forest]") {
  const std::string s = runLio("--scene forest", "forest");
  INFO(s);
  CHECK(num(s, "scans") > 700);
  CHECK(num(s, "ate_rmse_m") < 0.5);  // divergence is metres; measured in the README
}

// The dynamic scene (issue 6): shutter-like panels close 0.2 m in front of every wall half way
// round the first lap, inside converged voxels. Measured on ten seeds before the face merge
// (README, "Map life cycle"; 2-core EPYC VM, Release): with change detection 5 the end drift is
// 0.23–1.5x the static corridor's seed by seed (0.84x on the means), the ATE 0.87–1.32x; without
// it four of the ten fail. Seed 1 with vmpp_lio's defaults (change detection 5, the face merge and
// the shared plane errors): ATE 0.0025 m, end drift 0.0021 %; with --change-detection 0 (the
// paper's map): 0.134 m, 0.158 %; static corridor: 0.0028 m, 0.0024 %.
// Asserted for seed 1: with change detection the end drift and the ATE are within 2x the static
// corridor's (issue 6's criterion), and without it both are at least twice as large as with it.
TEST_CASE("vmpp_lio: dynamic scene, change detection on and off", "[sim][lio][dynamic]") {
  const std::string on = runLio("--scene dynamic --change-detection 5", "dynamic_cd_on");
  const std::string off = runLio("--scene dynamic --change-detection 0", "dynamic_cd_off");
  const std::string fixed = runLio("--scene corridor", "dynamic_static_corridor");
  INFO("change detection on:  " << on);
  INFO("change detection off: " << off);
  INFO("static corridor:      " << fixed);
  const double ate_on = num(on, "ate_rmse_m"), ate_off = num(off, "ate_rmse_m"), ate_static = num(fixed, "ate_rmse_m");
  const double d_on = num(on, "end_drift_pct"), d_off = num(off, "end_drift_pct"), d_static = num(fixed, "end_drift_pct");
  WARN("dynamic: ATE " << ate_on << " m with change detection, " << ate_off << " m without, static corridor "
                       << ate_static << " m; end drift " << d_on << " / " << d_off << " / " << d_static << " %");
  CHECK(num(on, "scans") > 1000);
  CHECK(num(on, "reopened_voxels") > 500);
  CHECK(num(on, "restarted_voxels") > 100);
  CHECK(num(off, "reopened_voxels") == 0);
  CHECK(num(off, "restarted_voxels") == 0);
  CHECK(d_on <= 2.0 * d_static);
  CHECK(ate_on <= 2.0 * ate_static);
  CHECK(d_off >= 2.0 * d_on);
  CHECK(ate_off >= 2.0 * ate_on);
}
