// vmpp examples — the vmpp point-to-plane residual as a Ceres cost function with its analytic
// Jacobian: proof that an optimiser, not only a Kalman filter, can use the map.
//
// Parameter block: ξ = (θ, t) ∈ R⁶, the pose T(ξ) = (R₀·Exp(θ), t₀ + t) around a linearisation pose
// T₀. Residual: h(T(ξ)·p_b)/σ_h, with the plane and σ_h of the match fixed during the solve.
// Jacobian: ∂h/∂θ = (∂h/∂δθ)·J_r(θ) with the SO(3) right Jacobian, ∂h/∂t = n̂ᵀ.
#pragma once

#include <cmath>

#include <ceres/ceres.h>
#include <Eigen/Geometry>

#include <vmpp/core/so3.hpp>
#include <vmpp/residual/point_to_plane.hpp>

namespace vmpp_examples {

class PointToPlaneCost final : public ceres::SizedCostFunction<1, 6> {
 public:
  PointToPlaneCost(const vmpp::Planed& plane, const Eigen::Vector3d& p_body, const Eigen::Matrix3d& cov_body,
                   const Eigen::Isometry3d& T0, double sigma)
      : plane_(plane), p_body_(p_body), cov_body_(cov_body), T0_(T0), inv_sigma_(1.0 / sigma) {}

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::Matrix<double, 6, 1>> xi(parameters[0]);
    const Eigen::Matrix3d R = T0_.linear() * vmpp::so3Exp<double>(xi.head<3>());
    const Eigen::Vector3d p_world = R * p_body_ + T0_.translation() + xi.tail<3>();
    const auto r = vmpp::PointToPlaneMatcher<double>::evaluate(plane_, p_body_, R, p_world, cov_body_);
    residuals[0] = r.h * inv_sigma_;
    if (jacobians && jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, 1, 6>> J(jacobians[0]);
      J.head<3>() = r.J_pose.head<3>() * vmpp::so3RightJacobian<double>(xi.head<3>()) * inv_sigma_;
      J.tail<3>() = r.J_pose.tail<3>() * inv_sigma_;
    }
    return true;
  }

 private:
  vmpp::Planed plane_;
  Eigen::Vector3d p_body_;
  Eigen::Matrix3d cov_body_;
  Eigen::Isometry3d T0_;
  double inv_sigma_;
};

}  // namespace vmpp_examples
