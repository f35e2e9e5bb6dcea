// Real data: vmpp_lo, with its defaults, on balm_dev (40 hand-held scans at 2 Hz, turning 10°–30°
// between scans from scan 22 on).
//
// Measured (2-core EPYC VM, Release): ATE RMSE 0.0114 m, RPE 0.0040 m, no scan retried or unsure.
// Before the first scan went into the map on the finer grid (--first-scan-downsample), the second
// scan, aligned to a map of one 0.3 m-grid scan, was unsure (inliers 0.09, now 0.67) and scan 32
// (a 22.9° turn after a 7.6° step) needed the re-initialisation. Single-resolution alignment
// (--single-resolution) loses track from scan 25: ATE 0.88 m.
// The bound below, 0.02 m, is the stretch target and 1.7× the measurement; a run that loses
// track at any turn is ≥ 0.1 m.
#include <catch2/catch.hpp>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

namespace {
double jsonNumber(const std::string& json, const std::string& key) {
  const std::regex re("\"" + key + "\": ([-0-9.eE+]+)");
  std::smatch m;
  if (!std::regex_search(json, m, re)) FAIL("summary has no " << key << ": " << json);
  return std::stod(m[1]);
}
}  // namespace

TEST_CASE("vmpp_lo on balm_dev: ATE RMSE <= 0.02 m with the default settings", "[realdata][odometry]") {
  const std::string dir = std::getenv("VMPP_DATASET_DIR");
  const std::string summary = "vmpp_lo_balm_summary.json";
  std::remove(summary.c_str());
  const std::string cmd = std::string(VMPP_LO_EXE) + " --kitti " + dir + " --summary " + summary + " > /dev/null 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  std::ifstream in(summary);
  REQUIRE(in);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string json = ss.str();
  INFO(json);
  CHECK(jsonNumber(json, "scans") == 40);
  const double ate = jsonNumber(json, "ate_rmse_m");
  WARN("balm_dev ATE RMSE " << ate << " m, median " << jsonNumber(json, "ms_per_scan_median") << " ms/scan");
  CHECK(ate <= 0.02);
  CHECK(jsonNumber(json, "rpe_rmse_m") <= 0.01);  // measured 0.0040
  CHECK(jsonNumber(json, "fathers") > 0);
  CHECK(jsonNumber(json, "unsure_scans") <= 1);   // measured 0 (1 with the first scan on the 0.3 m grid)
}
