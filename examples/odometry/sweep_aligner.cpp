// vmpp examples — the continuous-time sweep alignment (declared and documented in sweep_aligner.hpp),
// compiled once into the vmpp_odometry library.
#include "odometry/sweep_aligner.hpp"

#include "odometry/shared_plane_covariance.hpp"

namespace vmpp_examples {

SweepAlignResult alignSweepToMap(const vmpp::PointToPlaneMatcher<double>& matcher,
                                 const std::vector<SweepPoint>& sweep, const vmpp::PointNoiseModeld& noise,
                                 const SweepMotion& start, const Eigen::Isometry3d& T_world_begin_prior,
                                 const Eigen::Matrix<double, 6, 6>& cov_begin_prior, const AlignSettings& a,
                                 AlignWorkspace& workspace, std::vector<SweepPointRotation>& rotations,
                                 std::vector<Eigen::Vector3d>& scan_end, const PosePrior* end_prior) {
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  using Mat12 = Eigen::Matrix<double, 12, 12>;
  using Vec12 = Eigen::Matrix<double, 12, 1>;
  const Eigen::LDLT<Mat6> prior_ldlt(cov_begin_prior);
  if (prior_ldlt.info() != Eigen::Success || !cov_begin_prior.allFinite())
    throw std::invalid_argument("alignSweepToMap: cov_begin_prior is not a finite positive definite covariance");
  if (!(a.sweep_model_rotation_sigma_rad >= 0.0) || !std::isfinite(a.sweep_model_rotation_sigma_rad) ||
      !(a.sweep_model_translation_sigma_m >= 0.0) || !std::isfinite(a.sweep_model_translation_sigma_m))
    throw std::invalid_argument("alignSweepToMap: AlignSettings::sweep_model_* must be finite and >= 0 (0: off)");
  PosePrior continuity;
  continuity.T_world_body = T_world_begin_prior;
  continuity.information = prior_ldlt.solve(Mat6::Identity());

  SweepMotion m = start;
  const std::size_t n = sweep.size();
  ChunkedResiduals& residuals = workspace.residuals;
  std::vector<NormalEquations<12>>& parts = workspace.sweep_parts;
  if (parts.size() < ChunkedResiduals::chunksFor(n)) parts.resize(ChunkedResiduals::chunksFor(n));
  WorkerPool* pool = workspace.pool(a.threads, a.thread_poll_us);
  // Each point's Exp(sφ) and J_r(sφ), computed once per iteration where the point is placed and
  // used again by its residual's Jacobian.
  rotations.resize(n);
  scan_end.resize(n);
  const auto placeInEnd = [&](const SweepMotion& mo, std::size_t begin, std::size_t end) {
    const Eigen::Matrix3d R_b = mo.begin().linear(), R_eT = mo.end().linear().transpose();
    const Eigen::Vector3d t_b = mo.begin().translation(), t_e = mo.end().translation();
    for (std::size_t j = begin; j < end; ++j) {
      const double sj = sweep[j].s;
      so3ExpAndRightJacobian(sj * mo.phi(), rotations[j].E, rotations[j].Jr);
      const Eigen::Vector3d p_world = R_b * (rotations[j].E * sweep[j].p_body) + (1.0 - sj) * t_b + sj * t_e;
      scan_end[j] = R_eT * (p_world - t_e);
    }
  };
  SweepAlignResult res;
  res.end.T_world_body = m.end();
  res.T_world_begin = m.begin();
  Mat6 prior = Mat6::Zero();
  prior.topLeftCorner<3, 3>().diagonal().setConstant(a.prior_rotation_sigma_rad * a.prior_rotation_sigma_rad);
  prior.bottomRightCorner<3, 3>().diagonal().setConstant(a.prior_translation_sigma_m * a.prior_translation_sigma_m);
  Mat6 cov_gate = prior;
  res.end.covariance = prior;
  Vec12 last_delta = Vec12::Zero();
  for (int it = 0; it < a.max_iterations; ++it) {
    res.end.iterations = it + 1;
    // Each chunk placed by the current motion, matched, and its part of the normal equations
    // formed on one thread; the parts added in order.
    residuals.match(
        matcher, scan_end, n, m.end(), noise, &cov_gate, pool,
        [&](std::size_t, std::size_t begin, std::size_t end) { placeInEnd(m, begin, end); },
        [&](std::size_t k, const std::vector<vmpp::PointToPlaneResidual<double>>& chunk) {
          Mat12 Hk = Mat12::Zero();  // in locals, stored once (as alignToMap's parts)
          Vec12 gk = Vec12::Zero();
          for (const auto& r : chunk) {
            const SweepPoint& sp = sweep[r.point_index];
            const double w = huberWeight(r, cov_gate, a.huber_k);
            const SweepPointRotation& at = rotations[r.point_index];
            const Eigen::Matrix<double, 1, 12> J = m.residualJacobian(r.normal_world, sp.p_body, sp.s, at.E, at.Jr);
            // Lower half of H += w·JᵀJ (78 of its 144 products; Eigen's rankUpdate for this fixed
            // size goes through its general product path).
            for (int i = 0; i < 12; ++i) {
              const double wJi = w * J(i);
              for (int c = 0; c <= i; ++c) Hk(i, c) += wJi * J(c);
            }
            gk.noalias() += w * J.transpose() * r.h;
          }
          parts[k].H = Hk;
          parts[k].g = gk;
        });
    res.end.residuals = residuals.size();
    if (residuals.size() < 6) {
      if (end_prior) res.end.points_over_prior_information.setZero();
      return res;
    }
    Mat12 H;
    Vec12 g;
    sumInOrder(parts, residuals.chunks(), H, g);
    const Mat12 H_full = H.selfadjointView<Eigen::Lower>();  // the updates filled the lower half
    H = H_full;
    // Continuity: the start's Gaussian about T_world_begin_prior; and the end's prior if given.
    // Kept apart: the shared-plane covariance needs their information alone.
    Mat12 prior_information = Mat12::Zero();
    Vec12 prior_g = Vec12::Zero();
    continuity.addTo(m.begin(), prior_information.topLeftCorner<6, 6>(), prior_g.head<6>());
    if (end_prior) {
      end_prior->addTo(m.end(), prior_information.bottomRightCorner<6, 6>(), prior_g.tail<6>());
      res.end.points_over_prior_information =
          informationOverPrior(endInformation(H, prior_information.topLeftCorner<6, 6>()),
                               prior_information.bottomRightCorner<6, 6>());
    }
    H += prior_information;
    g += prior_g;
    const Eigen::LDLT<Mat12> ldlt(H);
    Vec12 delta = -ldlt.solve(g);
    if (!delta.allFinite()) return res;
    // A 2-cycle of re-matching ends halfway (smallStepUndoesLast, on the end pose's step).
    // Measured on the simulated corridor: a 2-cycle of 2·10⁻⁵ rad steps.
    const bool cycle =
        smallStepUndoesLast<12>(delta, last_delta, it == 0, delta.segment<3>(6), delta.segment<3>(9), a);
    if (cycle) delta *= 0.5;
    last_delta = delta;
    const SweepMotion m_used = m;  // the motion H, the residuals and rotations[] were computed at
    m = m.updated(delta);
    res.end.T_world_body = m.end();
    res.T_world_begin = m.begin();
    const Mat12 cov = ldlt.solve(Mat12::Identity());
    const bool below = delta.segment<3>(6).norm() < a.converged_rotation_rad &&
                       delta.segment<3>(9).norm() < a.converged_translation_m &&
                       delta.segment<3>(0).norm() < a.converged_rotation_rad &&
                       delta.segment<3>(3).norm() < a.converged_translation_m;
    const bool last = below || cycle || it + 1 == a.max_iterations;
    // The returned covariance, at the last iteration: with the errors the residuals of one plane
    // share (shared_plane_covariance.hpp); the gate of the iterations keeps H⁻¹.
    res.end.covariance = cov.bottomRightCorner<6, 6>();
    // Both from this iteration's residuals, each one's Jacobian and weight computed once.
    const bool model_error = a.sweep_model_rotation_sigma_rad > 0 || a.sweep_model_translation_sigma_m > 0;
    if (last && (a.shared_plane_errors || model_error)) {
      thread_local SharedPlaneCovariance<12> shared;
      shared.clear();
      // The sweep's own motion model error (AlignSettings::sweep_model_*): how the solution moves
      // with an acceleration through the sweep that the interpolation does not have, δx = −H⁻¹ B u
      // (B = Σ wᵢ Jᵢᵀ Gᵢ, the columns of Gᵢ scaled to u's σ), so its covariance is H⁻¹ B Bᵀ H⁻¹.
      Eigen::Matrix<double, 12, 6> B = Eigen::Matrix<double, 12, 6>::Zero();
      const Eigen::Matrix3d R_b = m_used.begin().linear();
      residuals.forEach([&](const vmpp::PointToPlaneResidual<double>& r) {
        const SweepPoint& sp = sweep[r.point_index];
        const SweepPointRotation& at = rotations[r.point_index];
        const double w = huberWeight(r, cov_gate, a.huber_k);
        const Eigen::Matrix<double, 1, 12> J = m_used.residualJacobian(r.normal_world, sp.p_body, sp.s, at.E, at.Jr);
        if (a.shared_plane_errors) shared.add(r, J, w);
        if (model_error) {
          const double c = 4.0 * sp.s * (1.0 - sp.s);
          Eigen::Matrix<double, 1, 6> G;
          G << -c * a.sweep_model_rotation_sigma_rad * (r.normal_world.transpose() * R_b * at.E) *
                   vmpp::skew<double>(sp.p_body),
              c * a.sweep_model_translation_sigma_m * r.normal_world.transpose();
          B.noalias() += w * J.transpose() * G;
        }
      });
      Mat12 shared_cov;
      if (a.shared_plane_errors && shared.covariance(H, prior_information, shared_cov))
        res.end.covariance = shared_cov.bottomRightCorner<6, 6>();
      if (model_error) {
        const Eigen::Matrix<double, 12, 6> K = cov * B;
        res.end.covariance += (K * K.transpose()).bottomRightCorner<6, 6>();
      }
    }
    // The end's information is the inverse of its marginal covariance (H⁻¹'s: what the points
    // and priors constrain, whatever the shared plane errors).
    const Eigen::SelfAdjointEigenSolver<Mat6> es(cov.bottomRightCorner<6, 6>(), Eigen::EigenvaluesOnly);
    res.end.relative_min_information = es.eigenvalues()(0) / es.eigenvalues()(5);
    prior *= 0.25;  // σ halves
    cov_gate = prior + res.end.covariance;
    if (below || cycle) {
      res.end.converged = true;
      break;
    }
  }
  placeInEnd(m, 0, n);
  return res;
}

SweepAlignResult alignSweepToMap(const vmpp::PointToPlaneMatcher<double>& matcher,
                                 const std::vector<SweepPoint>& sweep, const vmpp::PointNoiseModeld& noise,
                                 const SweepMotion& start, const Eigen::Isometry3d& T_world_begin_prior,
                                 const Eigen::Matrix<double, 6, 6>& cov_begin_prior, const AlignSettings& a,
                                 AlignWorkspace& workspace, std::vector<Eigen::Vector3d>& scan_end,
                                 const PosePrior* end_prior) {
  std::vector<SweepPointRotation> rotations;
  return alignSweepToMap(matcher, sweep, noise, start, T_world_begin_prior, cov_begin_prior, a, workspace, rotations,
                         scan_end, end_prior);
}

}  // namespace vmpp_examples
