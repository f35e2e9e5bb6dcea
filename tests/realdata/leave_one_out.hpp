// Real-data test helper: leave-one-out alignment of frames with reference poses. Each frame is
// aligned by Gauss–Newton on the residual API (alignToMap) to the map of all the other frames at
// their reference poses, from its reference pose displaced twice: by 20 cm and 2° along (1, 1, 0)
// and along (−1, 0, 1). The reference poses are themselves estimates, so the errors measure
// agreement.
#pragma once

#include <cstddef>
#include <vector>

#include <vmpp/vmpp.hpp>

#include "odometry/gauss_newton_aligner.hpp"

namespace vmpp_realdata {

struct LeaveOneOutRun {
  std::size_t frame = 0;
  vmpp_examples::AlignResult result;
  double error_m = 0, error_deg = 0;  ///< of the result against the frame's reference pose
};

/// Two runs per frame (one per displaced start), frame by frame.
inline std::vector<LeaveOneOutRun> alignLeaveOneOut(const std::vector<std::vector<Eigen::Vector3d>>& frames,
                                                    const std::vector<Eigen::Isometry3d>& T_world) {
  const vmpp::PointNoiseModeld noise;
  vmpp_examples::AlignSettings settings;
  settings.prior_translation_sigma_m = 0.1;
  settings.prior_rotation_sigma_rad = 0.02;
  std::vector<LeaveOneOutRun> runs;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    vmpp::VoxelMapd map;
    for (std::size_t j = 0; j < frames.size(); ++j)
      if (j != k) map.insert(frames[j], T_world[j], noise);
    const vmpp::PointToPlaneMatcher<double> matcher(map);
    for (const Eigen::Vector3d& d : {Eigen::Vector3d(1, 1, 0), Eigen::Vector3d(-1, 0, 1)}) {
      Eigen::Isometry3d T0 = T_world[k];
      T0.translation() += 0.2 * d.normalized();
      T0.linear() = T0.linear() * vmpp::so3Exp<double>(0.0349 * d.reverse().normalized());  // 2°
      LeaveOneOutRun run;
      run.frame = k;
      run.result = vmpp_examples::alignToMap(matcher, frames[k], noise, T0, settings);
      const Eigen::Isometry3d E = T_world[k].inverse() * run.result.T_world_body;
      run.error_m = E.translation().norm();
      run.error_deg = Eigen::AngleAxisd(E.linear()).angle() * 180.0 / 3.14159265358979323846;
      runs.push_back(run);
    }
  }
  return runs;
}

}  // namespace vmpp_realdata
