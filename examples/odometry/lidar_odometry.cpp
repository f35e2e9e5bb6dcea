// vmpp examples — LidarOdometry's registration and map update (declared and documented in
// lidar_odometry.hpp), compiled once into the vmpp_odometry library.
#include "odometry/lidar_odometry.hpp"

#include <algorithm>
#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace vmpp_examples {

LidarOdometry::LidarOdometry(const LidarOdometrySettings& s) : s_(s) {
  s_.validate();
  s_.align.threads = s_.threads;
  s_.align.thread_poll_us = s_.thread_poll_us;
  fine_ = std::make_unique<vmpp::VoxelMapd>(s_.map);
  fine_matcher_ = std::make_unique<vmpp::PointToPlaneMatcher<double>>(*fine_);
  for (const double v : s_.coarse_voxels_m) {
    auto ms = s_.map;
    ms.voxel_size_m = v;
    coarse_.push_back(std::make_unique<vmpp::VoxelMapd>(ms));
    coarse_matchers_.push_back(std::make_unique<vmpp::PointToPlaneMatcher<double>>(*coarse_.back()));
  }
}

ScanResult LidarOdometry::align(const std::vector<Eigen::Vector3d>& scan_body) {
  if (poses_.empty()) return alignFrom(scan_body, Eigen::Isometry3d::Identity(), Eigen::Isometry3d::Identity());
  const Eigen::Isometry3d motion = lastMotion();
  return alignFrom(scan_body, rigid(poses_.back() * motion), motion);
}

ScanResult LidarOdometry::align(const std::vector<Eigen::Vector3d>& scan_body,
                                const Eigen::Isometry3d& T_world_body_predicted) {
  const Eigen::Matrix3d R = T_world_body_predicted.linear();
  if (!T_world_body_predicted.matrix().allFinite() ||
      !(R.transpose() * R).isApprox(Eigen::Matrix3d::Identity(), 1e-6) || !(R.determinant() > 0))
    throw std::invalid_argument("LidarOdometry: T_world_body_predicted is not a finite rigid transform");
  const Eigen::Isometry3d motion =
      poses_.empty() ? Eigen::Isometry3d::Identity() : Eigen::Isometry3d(poses_.back().inverse() * T_world_body_predicted);
  return alignFrom(scan_body, T_world_body_predicted, motion);
}

ScanResult LidarOdometry::alignSweep(const std::vector<SweepPoint>& sweep, const ScanResult& rigid,
                                     std::vector<Eigen::Vector3d>& scan_end) {
  if (poses_.empty() || sweep.empty() || !rigid.aligned) {
    scan_end.clear();
    for (const SweepPoint& sp : sweep) scan_end.push_back(sp.p_body);
    return rigid;
  }
  Eigen::Matrix<double, 6, 6> cov_begin = last_covariance_;
  cov_begin.topLeftCorner<3, 3>().diagonal().array() += s_.continuity_rotation_sigma_rad * s_.continuity_rotation_sigma_rad;
  cov_begin.bottomRightCorner<3, 3>().diagonal().array() +=
      s_.continuity_translation_sigma_m * s_.continuity_translation_sigma_m;
  // The end pose's prior is the one the rigid result had. It adds to the end's information, and so
  // to the relative minimum information the degeneracy flag reads: a direction only the prior holds
  // has 2500 per rad² or m² there at 10 Hz, against a largest information of 1·10⁵–3·10⁸ from the
  // points (the simulated scenes' first 20 s, both LiDARs), so it is flagged (below 10⁻⁴ of the
  // largest) only where the points give more than 2.5·10⁷.
  const PosePrior prior = motionPrior(prior_center_, prior_widen_);
  AlignSettings a = fineSettings(1.0);
  const double T2_8 = s_.scan_period_s * s_.scan_period_s / 8.0;  // 4s(1 − s)·u·T²/8 at s = ½
  a.sweep_model_rotation_sigma_rad = s_.sweep_angular_acceleration_radps2 * T2_8;
  a.sweep_model_translation_sigma_m = s_.sweep_acceleration_mps2 * T2_8;
  const SweepAlignResult res =
      alignSweepToMap(*fine_matcher_, sweep, noise_, SweepMotion(poses_.back(), rigid.T_world_body), poses_.back(),
                      cov_begin, a, workspace_, rotations_, scan_end,
                      hasMotionPrior() ? &prior : nullptr);
  ScanResult out = rigid;
  out.T_world_body = res.end.T_world_body;
  out.covariance = res.end.covariance;
  out.inlier_fraction = double(res.end.residuals) / double(sweep.size());
  out.iterations = res.end.iterations;
  setDoubtFlags(out, res.end);
  return out;
}

ScanResult LidarOdometry::insert(const std::vector<Eigen::Vector3d>& scan_body, ScanResult aligned) {
  if (aligned.aligned) fractions_.push_back(aligned.inlier_fraction);
  const auto t_insert = std::chrono::steady_clock::now();
  const auto insertCoarse = [&] {
    for (auto& m : coarse_) m->insert(scan_body, aligned.T_world_body, noise_, aligned.covariance);
  };
  vmpp::InsertResult fine;
  if (s_.threads > 1 && !coarse_.empty()) {
    // The maps are independent: the fine map on one worker, the coarse ones on another.
    workspace_.pool(s_.threads, s_.thread_poll_us)->run(2, [&](std::size_t k) {
      if (k == 0) {
        fine = fine_->insert(scan_body, aligned.T_world_body, noise_, aligned.covariance);
      } else {
        insertCoarse();
      }
    });
  } else {
    fine = fine_->insert(scan_body, aligned.T_world_body, noise_, aligned.covariance);
    insertCoarse();
  }
  aligned.reopened_voxels = fine.reopened;
  aligned.restarted_voxels = fine.restarted_nonplanar;
  aligned.ms_insert = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t_insert).count();
  poses_.push_back(aligned.T_world_body);
  implausible_.push_back(aligned.implausible_motion);
  unsure_fit_.push_back(aligned.unsure_fit);
  last_covariance_ = aligned.covariance;
  return aligned;
}

ScanResult LidarOdometry::insertSweep(const std::vector<Eigen::Vector3d>& scan_end, const std::vector<SweepPoint>& sweep,
                                      ScanResult aligned) {
  if (scan_end.size() != sweep.size())
    throw std::invalid_argument("LidarOdometry::insertSweep: " + std::to_string(scan_end.size()) + " points but " +
                                std::to_string(sweep.size()) + " sweep points");
  if (!s_.trace_admission) return insert(scan_end, aligned);
  const Eigen::Isometry3d& T = aligned.T_world_body;
  const Eigen::Isometry3d T_body_world = T.inverse();
  const double size = s_.map.voxel_size_m;
  std::vector<Eigen::Vector3d> admitted;
  admitted.reserve(scan_end.size());
  for (auto& kv : sweep_voxels_) kv.second.clear();
  for (std::size_t j = 0; j < scan_end.size(); ++j) {
    const auto key = vmpp::voxelKeyOf<double>(T * scan_end[j], size);
    if (key) sweep_voxels_[*key].push_back(j);
    else admitted.push_back(scan_end[j]);  // non-finite or beyond the key range: the map's insert judges it
  }
  std::size_t from_waiting = 0;
  for (auto& [key, idx] : sweep_voxels_) {
    if (idx.empty()) continue;
    std::sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) { return sweep[a].s < sweep[b].s; });
    bool two_traces = false;
    for (std::size_t q = 1; q < idx.size() && !two_traces; ++q)
      two_traces = sweep[idx[q]].s - sweep[idx[q - 1]].s > s_.trace_gap;
    const auto w = waiting_.find(key);
    // Waiting points are a trace of an earlier sweep; a plane in the voxel needs no second trace.
    if (two_traces || w != waiting_.end() || fine_->lookup(T * scan_end[idx.front()])) {
      for (const std::size_t q : idx) admitted.push_back(scan_end[q]);
      if (w != waiting_.end()) {
        for (const Eigen::Vector3d& p : w->second.p_world) admitted.push_back(T_body_world * p);
        from_waiting += w->second.p_world.size();
        waiting_points_ -= w->second.p_world.size();
        waiting_.erase(w);
      }
    } else {
      WaitingVoxel& nw = waiting_[key];
      nw.first_sweep = sweeps_inserted_;
      for (const std::size_t q : idx) nw.p_world.push_back(T * scan_end[q]);
      waiting_points_ += idx.size();
    }
  }
  // Voxels a second trace has not crossed in time: their points go.
  for (auto it = waiting_.begin(); it != waiting_.end();) {
    if (sweeps_inserted_ - it->second.first_sweep >= s_.trace_wait_sweeps) {
      waiting_points_ -= it->second.p_world.size();
      it = waiting_.erase(it);
    } else {
      ++it;
    }
  }
  // Keep the per-sweep voxel lists from growing without bound over a long run.
  if (sweep_voxels_.size() > 4 * scan_end.size() + 1024) sweep_voxels_.clear();
  ++sweeps_inserted_;
  ScanResult out = insert(admitted, aligned);
  out.admitted_points = admitted.size();
  out.admitted_waiting_points = from_waiting;
  out.waiting_points = waiting_points_;
  return out;
}

ScanResult LidarOdometry::alignFrom(const std::vector<Eigen::Vector3d>& scan_body,
                                    const Eigen::Isometry3d& T_world_body_predicted, const Eigen::Isometry3d& motion) {
  ScanResult out;
  if (poses_.empty()) {
    // The first scan's pose is exact: it defines the map (zero covariance).
    out.T_world_body = T_world_body_predicted;
  } else if (!scan_body.empty()) {
    const Eigen::Isometry3d last = poses_.back();
    sparse_.clear();
    for (std::size_t k = 0; k < scan_body.size(); k += s_.coarse_stride) sparse_.push_back(scan_body[k]);

    prior_center_ = T_world_body_predicted;
    prior_widen_ = 1.0;
    AlignResult res = coarseToFine(scan_body, T_world_body_predicted, 1.0);
    double frac = double(res.residuals) / double(scan_body.size());
    if (!res.converged || lowInlierFraction(frac)) {
      out.retried = true;
      for (const Eigen::Isometry3d& seed : {last, rigid(last * motion * motion)}) {
        AlignResult r = coarseToFine(scan_body, seed, 2.0, 2.0);
        if (r.converged && r.residuals > res.residuals) {
          res = r;
          prior_widen_ = 2.0;
        }
      }
      frac = double(res.residuals) / double(scan_body.size());
    }
    out.aligned = true;
    out.T_world_body = res.T_world_body;
    out.covariance = res.covariance;
    out.inlier_fraction = frac;
    out.iterations = res.iterations;
    setDoubtFlags(out, res);
  } else {  // empty scan: keep the prediction, flag it
    out.T_world_body = T_world_body_predicted;
    out.unsure = out.unsure_fit = out.alignment_failed = true;
    out.inlier_fraction = 0.0;
  }
  return out;
}

AlignResult LidarOdometry::coarseToFine(const std::vector<Eigen::Vector3d>& scan, const Eigen::Isometry3d& T_start,
                                        double widen, double prior_widen) {
  Eigen::Isometry3d T = T_start;
  AlignSettings a = s_.align;
  a.max_iterations = std::min(s_.align.max_iterations, s_.coarse_iterations);
  a.converged_rotation_rad = 100 * s_.align.converged_rotation_rad;
  a.converged_translation_m = 100 * s_.align.converged_translation_m;
  const std::size_t L = coarse_matchers_.size();
  const PosePrior prior = motionPrior(prior_center_, prior_widen);
  const PosePrior* prior_ptr = hasMotionPrior() ? &prior : nullptr;
  for (std::size_t l = 0; l < L; ++l) {
    const double f = widen * double(std::size_t{1} << (L - l));
    a.prior_rotation_sigma_rad = s_.align.prior_rotation_sigma_rad * f;
    a.prior_translation_sigma_m = s_.align.prior_translation_sigma_m * f;
    // A level whose last normal equations were degenerate moved the pose on nothing (a coarse
    // voxel can hold two surfaces where a fine one holds one, and then hardly any coarse voxel
    // has a plane): keep the pose it started from. The test is the one that flags a scan unsure.
    const AlignResult level = alignToMap(*coarse_matchers_[l], sparse_, noise_, T, a, workspace_, prior_ptr);
    if (level.residuals >= 6 && level.relative_min_information >= s_.unsure_relative_information)
      T = level.T_world_body;
  }
  // Coarse voxels can also pull a good start off: in a 3 m wide corridor a 2 m voxel spans wall,
  // floor and ceiling, its plane is a blend, and the 2 m level moved a pose that was right to the
  // centimetre by 0.9 m and 8°. The fine map is the judge: if it explains fewer points at the
  // coarse result than at the start, the fine level starts from the start.
  if (L > 0 && fineSupport(T) < fineSupport(T_start)) T = T_start;
  return alignToMap(*fine_matcher_, scan, noise_, T, fineSettings(widen), workspace_, prior_ptr);
}

}  // namespace vmpp_examples
