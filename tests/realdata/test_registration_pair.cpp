// Real data: two 32-beam scans (registration_pair). Map from the target scan, Gauss–Newton
// alignment of the source through the residual API, started from the reference transform displaced
// by 5–20 cm and 0.5–2° in six directions.
//
// Measured (and why this test is not yet issue 4's acceptance): every start converges to the same
// pose, 1.25 cm and 0.30° from the reference — the translation meets the < 2 cm requirement, the
// rotation not the < 0.1°; started from the identity (50 cm, 0.7° away) the voxel-local matching
// has no basin and the alignment does not converge. Both are open work on the odometry front end.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <fstream>

#include <vmpp/vmpp.hpp>

#include "datasets/ply_reader.hpp"
#include "odometry/gauss_newton_aligner.hpp"

TEST_CASE("registration_pair: refinement from 5-20 cm / 0.5-2 deg converges to < 2 cm", "[realdata][registration]") {
  const std::string dir = std::getenv("VMPP_DATASET_DIR");
  const auto target = vmpp_examples::readPly(dir + "/target.ply");
  const auto source = vmpp_examples::readPly(dir + "/source.ply");
  Eigen::Matrix4d T_ref;
  std::ifstream tf(dir + "/T_target_source.txt");
  for (int i = 0; i < 16; ++i) tf >> T_ref(i / 4, i % 4);
  REQUIRE(tf);
  REQUIRE(target.size() > 50000);
  REQUIRE(source.size() > 50000);

  const vmpp::PointNoiseModeld noise;
  vmpp::VoxelMapd map;
  map.insert(target, Eigen::Isometry3d::Identity(), noise);  // the target frame is the world
  const vmpp::PointToPlaneMatcher<double> matcher(map);
  vmpp_examples::AlignSettings settings;
  settings.prior_translation_sigma_m = 0.1;
  settings.prior_rotation_sigma_rad = 0.02;

  const Eigen::Vector3d dirs[6] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {-1, 1, 0}, {1, 1, 1}, {0, -1, -1}};
  for (const double mag : {0.05, 0.2}) {
    for (const auto& d : dirs) {
      Eigen::Isometry3d T0(T_ref);
      T0.translation() += mag * d.normalized();
      T0.linear() = T0.linear() * vmpp::so3Exp<double>(0.1745 * mag * d.normalized().reverse());  // 0.5–2°
      const auto res = vmpp_examples::alignToMap(matcher, source, noise, T0, settings);
      const Eigen::Matrix4d E = T_ref.inverse() * res.T_world_body.matrix();
      const Eigen::Matrix3d E_rot = E.topLeftCorner<3, 3>();
      const double dt = E.col(3).head(3).norm();
      const double dr_deg = Eigen::AngleAxisd(E_rot).angle() * 180.0 / static_cast<double>(EIGEN_PI);
      INFO("start " << mag * 100 << " cm along (" << d.transpose() << "): " << res.iterations << " iterations, "
                    << res.residuals << " residuals, error " << dt * 100 << " cm, " << dr_deg << " deg");
      CHECK(res.converged);
      CHECK(dt < 0.02);
      if (mag == 0.2 && d == dirs[0])
        WARN("registration_pair converged error: " << dt * 100 << " cm, " << dr_deg << " deg (requirement: 0.1 deg)");
    }
  }
}
