// Real data: five down-sampled keyframes of KITTI sequence 07 (64-beam Velodyne, ~20k points each,
// 3–12 m and up to 50° apart) with poses from a pose graph (kitti07_keyframes, graph.txt:
// T_world_frame). Leave one out: the map is built from the other four at their graph poses, and
// the fifth is aligned to it by Gauss–Newton on the residual API from its graph pose displaced by
// 20 cm and 2°. The graph poses are themselves estimates, so this measures agreement, not error.
//
// Measured (every start converges to the same pose): keyframes 0–3 within 1.5–2.3 cm and
// 0.04–0.10° of the graph, keyframe 4 (the last, which overlaps only keyframe 3, 12 m back)
// 5.5 cm and 0.21°. Bounds: every keyframe within 8 cm and 0.4°, the median within 3 cm and 0.15°.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include <vmpp/vmpp.hpp>

#include "datasets/kitti.hpp"
#include "realdata/leave_one_out.hpp"

TEST_CASE("kitti07_keyframes: each keyframe aligned to the map of the other four agrees with the graph",
          "[realdata][kitti07]") {
  const std::string dir = std::getenv("VMPP_DATASET_DIR");
  std::vector<Eigen::Isometry3d> T_world;
  {
    std::ifstream g(dir + "/graph.txt");
    REQUIRE(g);
    std::string name;
    double x, y, z, qx, qy, qz, qw;
    while (g >> name >> x >> y >> z >> qx >> qy >> qz >> qw) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
      T.translation() = Eigen::Vector3d(x, y, z);
      T_world.push_back(T);
    }
  }
  REQUIRE(T_world.size() == 5);
  std::vector<std::vector<Eigen::Vector3d>> frames;
  for (std::size_t k = 0; k < T_world.size(); ++k) {
    char sub[48];
    std::snprintf(sub, sizeof sub, "/%06zu/points.bin", k);
    const std::vector<float> raw = vmpp_examples::readFloat32Records(dir + sub, 3, "x y z float32");
    std::vector<Eigen::Vector3d> pts;
    for (std::size_t i = 0; i + 2 < raw.size(); i += 3) pts.emplace_back(raw[i], raw[i + 1], raw[i + 2]);
    REQUIRE(pts.size() > 15000);
    frames.push_back(std::move(pts));
  }

  std::vector<double> err_m(frames.size(), 0.0), err_deg(frames.size(), 0.0);  // worst of each keyframe's runs
  for (const auto& run : vmpp_realdata::alignLeaveOneOut(frames, T_world)) {
    INFO("keyframe " << run.frame << ": " << run.result.iterations << " iterations, " << run.result.residuals
                     << " residuals, " << run.error_m * 100 << " cm, " << run.error_deg << " deg");
    CHECK(run.result.converged);
    CHECK(run.error_m < 0.08);
    CHECK(run.error_deg < 0.4);
    err_m[run.frame] = std::max(err_m[run.frame], run.error_m);
    err_deg[run.frame] = std::max(err_deg[run.frame], run.error_deg);
  }
  std::sort(err_m.begin(), err_m.end());
  std::sort(err_deg.begin(), err_deg.end());
  WARN("kitti07 keyframes against the graph: median " << err_m[2] * 100 << " cm, " << err_deg[2] << " deg; worst "
                                                      << err_m.back() * 100 << " cm, " << err_deg.back() << " deg");
  CHECK(err_m[2] < 0.03);
  CHECK(err_deg[2] < 0.15);
}
