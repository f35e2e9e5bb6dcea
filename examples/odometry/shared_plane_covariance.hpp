// vmpp examples — the covariance of a Gauss–Newton estimate whose point-to-plane residuals share
// the errors of the planes they matched.
//
// Each residual's variance σᵢ² = J_plane,i Σ_p J_plane,iᵀ + (point part) (vmpp's eq. 14) counts its
// plane's uncertainty as if it were the residual's own. H⁻¹ of the normal equations H = Σ wᵢJᵢᵀJᵢ
// then treats the plane errors of all the residuals on one plane as independent, while they are
// one error: Cov(hᵢ, hₖ) = J_plane,i Σ_p J_plane,kᵀ for two points on plane p. With many points on
// few planes, as a sparse scan on a young map has, H⁻¹ is too small by up to the number of points
// per plane. The weighted least-squares estimate δ = −H⁻¹g has, exactly to first order,
//
//   Cov(δ) = H⁻¹ M H⁻¹,  M = Cov(g) = Σᵢ wᵢ² (σᵢ² − vᵢ) JᵢᵀJᵢ + Σ_p A_p Σ_p A_pᵀ + Ω,
//   A_p = Σ_{i on p} wᵢ Jᵢᵀ J_plane,i,  vᵢ = J_plane,i Σ_p J_plane,iᵀ,
//
// with Ω the information of the priors in H (a prior's term is its own information in both). With
// wᵢ = 1/σᵢ² and one point per plane M = H, and the covariance is H⁻¹ again.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include <Eigen/Dense>

#include <vmpp/core/plane.hpp>
#include <vmpp/residual/point_to_plane.hpp>

namespace vmpp_examples {

/// Collects a solve's residuals (add), then gives H⁻¹ M H⁻¹ (covariance). Keep one object and
/// clear() it for each solve: its buffer keeps its capacity, so steady use allocates nothing.
template <int N>
class SharedPlaneCovariance {
 public:
  using RowN = Eigen::Matrix<double, 1, N>;
  using MatN = Eigen::Matrix<double, N, N>;

  void clear() { entries_.clear(); }

  /// One residual of the solve, with its Jacobian J (1×N) with respect to the solved parameters
  /// and the weight w it had in H (1/σ² times a robust kernel's factor). Residuals without a plane
  /// carry no shared error.
  void add(const vmpp::PointToPlaneResidual<double>& r, const RowN& J, double w) {
    Entry e;
    e.plane = r.plane;
    e.father_id = r.father_id;
    e.index = entries_.size();
    e.wJ = w * J;
    e.J_plane = r.J_plane;
    const double v_plane = r.plane ? (r.J_plane * r.plane->covariance() * r.J_plane.transpose())(0, 0) : 0.0;
    e.v_point = std::max(0.0, r.variance - v_plane);
    entries_.push_back(e);
  }

  /// H⁻¹ M H⁻¹ for the normal matrix H the solve used (priors included) and the priors'
  /// information prior_information (zero without priors). Returns false, leaving `cov` alone,
  /// when H is not positive definite or the result is not finite.
  bool covariance(const MatN& H, const MatN& prior_information, MatN& cov) {
    const MatN M = gradientCovariance(prior_information);
    const Eigen::LLT<MatN> llt(H);
    if (llt.info() != Eigen::Success) return false;
    const MatN H_inv = llt.solve(MatN::Identity());
    const MatN out = H_inv * M * H_inv;
    if (!out.allFinite()) return false;
    cov = 0.5 * (out + out.transpose());
    return true;
  }

  /// M = Cov(g) of the header, the priors' information prior_information included: for a solve
  /// whose normal matrix holds more parameters than the residuals touch (a filter's state), embed
  /// it and form A⁻¹ M A⁻¹ there.
  MatN gradientCovariance(const MatN& prior_information) {
    MatN M = prior_information;
    for (const Entry& e : entries_) M.noalias() += e.v_point * e.wJ.transpose() * e.wJ;
    // Grouped by the plane's voxel id first, its address only where two planes have one id: the
    // order of the sums, and so the last bits of the result, are then the same for two maps built
    // alike (two odometry objects).
    std::sort(entries_.begin(), entries_.end(), [](const Entry& a, const Entry& b) {
      if (a.father_id != b.father_id) return a.father_id < b.father_id;
      if (a.plane != b.plane) return std::less<const vmpp::Plane<double>*>()(a.plane, b.plane);
      return a.index < b.index;
    });
    for (std::size_t i = 0; i < entries_.size();) {
      const vmpp::Plane<double>* plane = entries_[i].plane;
      Eigen::Matrix<double, N, 3> A = Eigen::Matrix<double, N, 3>::Zero();
      for (; i < entries_.size() && entries_[i].plane == plane; ++i)
        A.noalias() += entries_[i].wJ.transpose() * entries_[i].J_plane;
      if (plane) M.noalias() += A * plane->covariance() * A.transpose();
    }
    return M;
  }

 private:
  struct Entry {
    const vmpp::Plane<double>* plane;
    std::uint32_t father_id;
    std::size_t index;  // order of add(), to break ties
    RowN wJ;
    Eigen::Matrix<double, 1, 3> J_plane;
    double v_point;  // σ² − v: the residual's own variance, without its plane's
  };
  std::vector<Entry> entries_;
};

}  // namespace vmpp_examples
