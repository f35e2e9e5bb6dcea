// SPDX-License-Identifier: BSD-3-Clause
// vmpp — the 3-DOF plane of VoxelMap++ (paper eq. 4, DESIGN §3) with its 3x3 covariance.
#pragma once

#include <cmath>
#include <optional>

#include <Eigen/Core>

#include "vmpp/core/types.hpp"

namespace vmpp {

/// A plane in Hessian normal form: normalᵀ·p + distance = 0, ‖normal‖ = 1, p in world metres.
template <typename Scalar>
struct HessianPlane {
  Vec3<Scalar> normal = Vec3<Scalar>::UnitZ();
  Scalar distance = Scalar(0);
};

/// A plane written, for a main axis k with coordinates (u, v, w) (w along k, see uvwIndices), as
///   a·u′ + b·v′ + w′ + δ = 0,   p′ = p − anchor   (paper eq. 4, anchored; DESIGN §3),
/// with the 3x3 covariance of params = (a, b, δ).
///
/// The anchor is a world point near the data: far from it (a, b, δ) stay well conditioned, which a
/// plane anchored at the world origin is not (the reference code). Ω = (a, b, 1) in (u, v, w)
/// order is the unnormalised normal; `omega()` returns it in xyz order. A value type.
///
/// Besides the covariance of its parameters a plane carries its excess scatter σ_e² (m²): how far
/// the points it was fitted to scatter about it beyond what their noise explains (PlaneFit,
/// PlaneFitSettings::count_excess_scatter). The surface is then not this plane to within the
/// noise (two faces of an edge blended into one fit), and a new point of it departs from the plane
/// by about that much more: residuals add σ_e² to their variance (PointToPlaneResidual). It is 0
/// for a plane within its noise.
template <typename Scalar>
class Plane {
 public:
  using Vector3 = Vec3<Scalar>;
  using Vector4 = Vec4<Scalar>;
  using Matrix3 = Mat3<Scalar>;
  using Matrix4 = Mat4<Scalar>;

  /// The plane z = 0 through the origin with zero covariance.
  Plane() = default;
  Plane(Axis main_axis, const Vector3& anchor, const Vector3& params, const Matrix3& covariance,
        Scalar excess_scatter_variance = Scalar(0))
      : axis_(main_axis),
        anchor_(anchor),
        params_(params),
        cov_(covariance),
        excess_scatter_variance_(excess_scatter_variance) {
    const Vector3 n = omega();
    inv_norm_ = Scalar(1) / n.norm();
    unit_normal_ = n * inv_norm_;
  }

  Axis mainAxis() const noexcept { return axis_; }
  const Vector3& anchor() const noexcept { return anchor_; }
  /// (a, b, δ): slopes (dimensionless) and offset (metres) at the anchor.
  const Vector3& params() const noexcept { return params_; }
  /// Covariance of (a, b, δ).
  const Matrix3& covariance() const noexcept { return cov_; }
  /// σ_e², m²: the points' mean squared distance from the plane beyond their noise (see above);
  /// 0 for a plane within its noise. Not part of covariance(): it is not an error of (a, b, δ)
  /// but of the plane as a model of the surface, the same for every point of the surface.
  Scalar excessScatterVariance() const noexcept { return excess_scatter_variance_; }
  Scalar a() const noexcept { return params_(0); }
  Scalar b() const noexcept { return params_(1); }
  Scalar delta() const noexcept { return params_(2); }

  /// Ω = (a, b, 1) mapped to xyz: the unnormalised normal.
  Vector3 omega() const {
    const auto idx = uvwIndices(axis_);
    Vector3 n;
    n(idx[0]) = params_(0);
    n(idx[1]) = params_(1);
    n(idx[2]) = Scalar(1);
    return n;
  }

  /// Unit normal n̂ = Ω/‖Ω‖ in xyz; its main-axis component is positive. Computed once, when the
  /// plane is made (a plane is immutable), because every residual needs it.
  const Vector3& normal() const noexcept { return unit_normal_; }

  /// Signed distance h(p) = (Ωᵀ(p − anchor) + δ)/‖Ω‖, metres; positive on the side n̂ points to.
  /// Optionally, from the same Ω and ‖Ω‖, the unit normal and ∂h/∂(a, b, δ) (DESIGN §6):
  ///   ((u′ − h·a/‖Ω‖)/‖Ω‖, (v′ − h·b/‖Ω‖)/‖Ω‖, 1/‖Ω‖),  p′ = p − anchor in (u, v, w).
  /// (The paper and its code print x(1 − h/‖Ω‖²)/‖Ω‖, which is wrong unless h ≈ 0.)
  Scalar signedDistance(const Vector3& p_world, Eigen::Matrix<Scalar, 1, 3>* J_h_params = nullptr,
                        Vector3* unit_normal = nullptr) const {
    const Vector3 d = p_world - anchor_;
    const Scalar h = distanceAt(d);
    if (J_h_params) {
      Scalar j0, j1;
      paramsGradientAt(d, h, j0, j1);
      *J_h_params << j0, j1, inv_norm_;
    }
    if (unit_normal) *unit_normal = unit_normal_;
    return h;
  }

  /// ∂h/∂(a, b, δ) of the signed distance at p_world (see signedDistance).
  Eigen::Matrix<Scalar, 1, 3> signedDistanceJacobian(const Vector3& p_world) const {
    Eigen::Matrix<Scalar, 1, 3> J;
    signedDistance(p_world, &J);
    return J;
  }

  /// Variance of h(p_world) from the plane's covariance (m²).
  Scalar signedDistanceVariance(const Vector3& p_world) const {
    Scalar variance;
    signedDistanceAndVariance(p_world, variance);
    return variance;
  }

  /// h(p_world) and its variance J Σ Jᵀ from the plane's covariance (J = ∂h/∂(a, b, δ), optionally
  /// returned), in scalar arithmetic: the hot path of every residual, which a mixed scalar/packet
  /// evaluation of the small products slows down (the stores and the wider loads do not forward).
  Scalar signedDistanceAndVariance(const Vector3& p_world, Scalar& variance,
                                   Eigen::Matrix<Scalar, 1, 3>* J_h_params = nullptr) const {
    const Vector3 d = p_world - anchor_;
    const Scalar h = distanceAt(d);
    Scalar j0, j1;
    paramsGradientAt(d, h, j0, j1);
    variance = quadraticForm(cov_, j0, j1, inv_norm_);
    if (J_h_params) *J_h_params << j0, j1, inv_norm_;
    return h;
  }

  /// The same plane at a new anchor: δ₂ = δ + a·Δu + b·Δv + Δw, Δ = new_anchor − anchor; linear and
  /// exact, Σ₂ = J Σ Jᵀ with J = [[1,0,0],[0,1,0],[Δu,Δv,1]] (optionally returned).
  Plane reanchored(const Vector3& new_anchor, Matrix3* J_new_old = nullptr) const {
    const auto idx = uvwIndices(axis_);
    const Vector3 d = new_anchor - anchor_;
    Matrix3 J = Matrix3::Identity();
    J(2, 0) = d(idx[0]);
    J(2, 1) = d(idx[1]);
    Vector3 p = params_;
    p(2) = params_(2) + params_(0) * d(idx[0]) + params_(1) * d(idx[1]) + d(idx[2]);
    if (J_new_old) *J_new_old = J;
    return Plane(axis_, new_anchor, p, J * cov_ * J.transpose(), excess_scatter_variance_);
  }

  /// The same plane (same anchor) written for main axis `new_axis`: divide Ω by its new_axis
  /// component s. Nonlinear; Σ₂ = J Σ Jᵀ with the exact first-order J (optionally returned).
  /// The unit normal (and so the sign of signedDistance) flips when s < 0: the main-axis component of
  /// a 3-DOF plane's normal is always positive.
  /// Empty when |s| < min_relative_component·‖Ω‖ (the form would be ill-conditioned or undefined).
  std::optional<Plane> withMainAxis(Axis new_axis, Matrix3* J_new_old = nullptr,
                                    Scalar min_relative_component = Scalar(0.1)) const {
    if (new_axis == axis_) {
      if (J_new_old) J_new_old->setIdentity();
      return *this;
    }
    const auto idx = uvwIndices(axis_);
    const auto idx2 = uvwIndices(new_axis);
    const Vector3 n = omega();
    const int k2 = static_cast<int>(new_axis);
    const Scalar s = n(k2);
    if (!(std::abs(s) >= min_relative_component * n.norm())) return std::nullopt;
    // ∂Ω_xyz/∂(a, b, δ): Ω[idx[0]] = a, Ω[idx[1]] = b, Ω[idx[2]] = 1.
    Matrix3 G = Matrix3::Zero();  // row j: gradient of Ω_xyz[j]
    G(idx[0], 0) = Scalar(1);
    G(idx[1], 1) = Scalar(1);
    Vector3 p2(n(idx2[0]) / s, n(idx2[1]) / s, params_(2) / s);
    Matrix3 J;
    J.row(0) = (G.row(idx2[0]) - p2(0) * G.row(k2)) / s;
    J.row(1) = (G.row(idx2[1]) - p2(1) * G.row(k2)) / s;
    J.row(2) = (Eigen::Matrix<Scalar, 1, 3>(Scalar(0), Scalar(0), Scalar(1)) - p2(2) * G.row(k2)) / s;
    if (J_new_old) *J_new_old = J;
    return Plane(new_axis, anchor_, p2, J * cov_ * J.transpose(), excess_scatter_variance_);
  }

  /// Hessian normal form (n̂, d) with n̂ᵀp + d = 0: n̂ = Ω/‖Ω‖, d = δ/‖Ω‖ − n̂ᵀ·anchor.
  /// Optionally the 4x3 Jacobian ∂(n̂, d)/∂(a, b, δ) and the (rank-3) 4x4 covariance J Σ Jᵀ.
  HessianPlane<Scalar> toHessian(Eigen::Matrix<Scalar, 4, 3>* J_hessian_params = nullptr,
                                 Matrix4* cov_hessian = nullptr) const {
    const auto idx = uvwIndices(axis_);
    const Vector3 n = omega();
    const Scalar norm = n.norm();
    const Vector3 nh = n / norm;
    HessianPlane<Scalar> h{nh, params_(2) / norm - nh.dot(anchor_)};
    if (J_hessian_params || cov_hessian) {
      Eigen::Matrix<Scalar, 3, 3> G = Eigen::Matrix<Scalar, 3, 3>::Zero();  // ∂Ω_xyz/∂(a,b,δ)
      G(idx[0], 0) = Scalar(1);
      G(idx[1], 1) = Scalar(1);
      const Matrix3 dnh_dn = (Matrix3::Identity() - nh * nh.transpose()) / norm;
      Eigen::Matrix<Scalar, 4, 3> J;
      J.template topRows<3>() = dnh_dn * G;
      // d = δ/‖Ω‖ − n̂ᵀc:  ∂/∂Ω (δ/‖Ω‖) = −δ Ωᵀ/‖Ω‖³.
      J.template bottomRows<1>() = (-params_(2) / (norm * norm * norm)) * n.transpose() * G -
                                   anchor_.transpose() * J.template topRows<3>();
      J(3, 2) += Scalar(1) / norm;
      if (J_hessian_params) *J_hessian_params = J;
      if (cov_hessian) *cov_hessian = J * cov_ * J.transpose();
    }
    return h;
  }

  /// The plane nᵀp + d = 0 (n need not be unit) written at `anchor` for `main_axis` (default: the
  /// dominant component of n): a = n_u/n_k, b = n_v/n_k, δ = (nᵀ·anchor + d)/n_k. With
  /// cov_hessian (4x4 over (n, d)) the covariance is propagated by the exact 3x4 Jacobian,
  /// otherwise it is zero. Empty when |n_k| < min_relative_component·‖n‖ or on non-finite input.
  static std::optional<Plane> fromHessian(const Vector3& n, Scalar d, const Vector3& anchor,
                                          const Matrix4* cov_hessian = nullptr,
                                          std::optional<Axis> main_axis = std::nullopt,
                                          Scalar min_relative_component = Scalar(0.1)) {
    if (!n.allFinite() || !std::isfinite(d) || !anchor.allFinite()) return std::nullopt;
    const Axis k = main_axis ? *main_axis : dominantAxis(n);
    const auto idx = uvwIndices(k);
    const Scalar s = n(idx[2]);
    if (!(std::abs(s) >= min_relative_component * n.norm()) || s == Scalar(0)) return std::nullopt;
    const Vector3 p(n(idx[0]) / s, n(idx[1]) / s, (n.dot(anchor) + d) / s);
    Matrix3 cov = Matrix3::Zero();
    if (cov_hessian) {
      Eigen::Matrix<Scalar, 3, 4> J = Eigen::Matrix<Scalar, 3, 4>::Zero();
      J(0, idx[0]) = Scalar(1) / s;
      J(0, idx[2]) = -p(0) / s;
      J(1, idx[1]) = Scalar(1) / s;
      J(1, idx[2]) = -p(1) / s;
      J.template block<1, 3>(2, 0) = anchor.transpose() / s;
      J(2, idx[2]) -= p(2) / s;
      J(2, 3) = Scalar(1) / s;
      cov = J * (*cov_hessian) * J.transpose();
    }
    return Plane(k, anchor, p, cov);
  }

  template <typename NewScalar>
  Plane<NewScalar> cast() const {
    return Plane<NewScalar>(axis_, anchor_.template cast<NewScalar>(), params_.template cast<NewScalar>(),
                            cov_.template cast<NewScalar>(), static_cast<NewScalar>(excess_scatter_variance_));
  }

 private:
  /// h at d = p − anchor: (Ωᵀd + δ)/‖Ω‖.
  Scalar distanceAt(const Vector3& d) const { return unit_normal_.dot(d) + params_(2) * inv_norm_; }
  /// ∂h/∂a and ∂h/∂b at d = p − anchor where the distance is h (∂h/∂δ is 1/‖Ω‖; DESIGN §6).
  void paramsGradientAt(const Vector3& d, Scalar h, Scalar& j_a, Scalar& j_b) const {
    const auto idx = uvwIndices(axis_);
    j_a = (d(idx[0]) - h * params_(0) * inv_norm_) * inv_norm_;
    j_b = (d(idx[1]) - h * params_(1) * inv_norm_) * inv_norm_;
  }

  Axis axis_ = Axis::Z;
  Vector3 anchor_ = Vector3::Zero();
  Vector3 params_ = Vector3::Zero();
  Matrix3 cov_ = Matrix3::Zero();
  Vector3 unit_normal_ = Vector3::UnitZ();  // Ω/‖Ω‖, derived from axis_ and params_
  Scalar inv_norm_ = Scalar(1);              // 1/‖Ω‖
  Scalar excess_scatter_variance_ = Scalar(0);  // σ_e², m²
};

using Planef = Plane<float>;
using Planed = Plane<double>;

}  // namespace vmpp
