// Real data: three consecutive frames of an Ouster OS-1-128 (1024x10, ~107k returns each, outdoor,
// moving at about 2.5 m/s) with per-point times and reference poses (ouster_os1_128: float32 x y z
// reflectivity reltime per point; the poses KITTI 3x4, one per frame, taken here as the pose at the
// frame's start). Each frame is de-skewed into its start with the constant motion the reference
// poses give, put on a 0.3 m grid, and aligned leave-one-out: the map is built from the other two
// frames at their reference poses, and the frame is aligned by Gauss–Newton on the residual API from
// its reference pose displaced by 20 cm and 2°. The reference poses are themselves estimates, so this
// measures agreement, not error.
//
// Measured (both starts converge to the same pose): 1.5–2.0 cm and 0.05–0.11° from the reference.
// Taking the poses at the frames' ends instead gives 1.3–2.3 cm and 0.03–0.07°, and without the
// de-skew 1.3–2.0 cm and 0.03–0.09°: at this speed and with hardly any rotation the three frames are
// smeared alike. Bounds: every frame within 4 cm and 0.25°, each with more than 10 000 residuals.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <vmpp/vmpp.hpp>

#include "datasets/kitti.hpp"
#include "odometry/deskew.hpp"
#include "odometry/voxel_grid.hpp"
#include "realdata/leave_one_out.hpp"

TEST_CASE("ouster_os1_128: each frame aligned to the map of the other two agrees with the reference",
          "[realdata][ouster]") {
  const std::string dir = std::getenv("VMPP_DATASET_DIR");
  const std::vector<Eigen::Isometry3d> T_world =
      vmpp_examples::readKittiPoses(dir + "/OS-1-128_v2.3.0_1024x10_lb_n3_poses_kitti.txt");
  REQUIRE(T_world.size() == 3);
  const double period_s = 0.1;  // 1024x10: ten frames a second

  std::vector<std::vector<Eigen::Vector3d>> frames;
  for (std::size_t k = 0; k < T_world.size(); ++k) {
    char name[64];
    std::snprintf(name, sizeof name, "/scan_%02zu_xyz_refl_reltime_f32x5.bin", k);
    const std::vector<float> raw = vmpp_examples::readFloat32Records(dir + name, 5, "x y z reflectivity reltime float32");
    std::vector<Eigen::Vector3f> points;
    std::vector<float> dt_s;
    for (std::size_t i = 0; i + 4 < raw.size(); i += 5) {
      const Eigen::Vector3f p(raw[i], raw[i + 1], raw[i + 2]);
      if (!p.allFinite() || p.norm() < 1.0f) continue;  // no return (zeros) and the sensor's own housing
      points.push_back(p);
      dt_s.push_back(raw[i + 4]);
    }
    REQUIRE(points.size() > 100000);
    const auto [dt_min, dt_max] = std::minmax_element(dt_s.begin(), dt_s.end());
    REQUIRE(*dt_min >= 0.0f);
    REQUIRE(*dt_max <= float(period_s));
    // The motion through frame k: to the next frame's start (the last frame: as the one before).
    const std::size_t a = k + 1 < T_world.size() ? k : k - 1;
    const Eigen::Isometry3d motion = T_world[a].inverse() * T_world[a + 1];
    // deskewConstantMotion gives the frame at its end; `motion` takes it back to the start.
    std::vector<Eigen::Vector3d> in_start = vmpp_examples::deskewConstantMotion(points, dt_s, period_s, motion);
    for (Eigen::Vector3d& p : in_start) p = motion * p;
    const auto grid = vmpp_examples::voxelGridDownsample(in_start, 0.3, 1.0, 100.0);
    frames.emplace_back(grid.begin(), grid.end());
  }

  double worst_m = 0, worst_deg = 0;
  for (const auto& run : vmpp_realdata::alignLeaveOneOut(frames, T_world)) {
    INFO("frame " << run.frame << ": " << run.result.iterations << " iterations, " << run.result.residuals
                  << " residuals, " << run.error_m * 100 << " cm, " << run.error_deg << " deg");
    CHECK(run.result.converged);
    CHECK(run.result.residuals > 10000);
    CHECK(run.error_m < 0.04);
    CHECK(run.error_deg < 0.25);
    worst_m = std::max(worst_m, run.error_m);
    worst_deg = std::max(worst_deg, run.error_deg);
  }
  WARN("ouster_os1_128 frames against the reference: worst " << worst_m * 100 << " cm, " << worst_deg << " deg");
}
