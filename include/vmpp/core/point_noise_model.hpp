// SPDX-License-Identifier: BSD-3-Clause
// vmpp — LiDAR point noise model (VoxelMap++ eq. 1–3, DESIGN §2).
#pragma once

#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Core>

#include "vmpp/core/types.hpp"

namespace vmpp {

/// Range/bearing noise of a LiDAR return.
///
/// Defaults follow the values peers use for spinning and solid-state LiDARs (VoxelMap,
/// VoxelMap++: 2 cm range, 0.05°–0.1° bearing); 0.1° is the conservative end.
template <typename Scalar>
struct PointNoiseSettings {
  /// Standard deviation of the measured range, metres (σ_d). Default 0.02 m.
  Scalar range_stddev_m = Scalar(0.02);
  /// Standard deviation of the bearing, radians, isotropic in the plane orthogonal to the ray (σ_θ).
  /// Default 0.1° = 1.745e-3 rad.
  Scalar bearing_stddev_rad = Scalar(0.1 * 3.14159265358979323846 / 180.0);
  /// Below this range, metres, the bearing is undefined; the covariance is then the isotropic
  /// σ_d²·I, which bounds σ_d²·ωωᵀ for every bearing. Default 1 mm.
  Scalar min_range_m = Scalar(1e-3);

  /// Throws std::invalid_argument naming the first field that is negative, zero where it must be
  /// positive, or not finite.
  void validate() const {
    auto check = [](Scalar v, const char* name, bool allow_zero) {
      if (!std::isfinite(v) || v < Scalar(0) || (!allow_zero && v == Scalar(0))) {
        throw std::invalid_argument(std::string("vmpp::PointNoiseSettings::") + name +
                                    " must be finite and " + (allow_zero ? "non-negative" : "positive") +
                                    ", got " + std::to_string(static_cast<double>(v)));
      }
    };
    check(range_stddev_m, "range_stddev_m", false);
    check(bearing_stddev_rad, "bearing_stddev_rad", true);
    check(min_range_m, "min_range_m", false);
  }
};

/// Covariance of LiDAR points in the sensor frame, and its propagation to the world frame.
///
/// Stateless apart from its settings; safe to share between threads.
template <typename Scalar>
class PointNoiseModel {
 public:
  using Vector3 = Vec3<Scalar>;
  using Matrix3 = Mat3<Scalar>;
  using Matrix6 = Mat6<Scalar>;

  PointNoiseModel() = default;
  /// Throws std::invalid_argument if the settings are invalid.
  explicit PointNoiseModel(const PointNoiseSettings<Scalar>& settings) : settings_(settings) {
    settings_.validate();
  }

  const PointNoiseSettings<Scalar>& settings() const noexcept { return settings_; }

  /// Covariance of p_sensor = d·ω (paper eq. 1–2), in m²:
  ///   Σ_p = σ_d² ωωᵀ + (d σ_θ)² (I − ωωᵀ),
  /// equal to A·diag(σ_d², σ_θ² I₂)·Aᵀ with A = [ω, d·N(ω)] for any orthonormal tangent basis N(ω).
  /// Written with ppᵀ/d² so that no coordinate is ever a divisor (the reference code divides by ω_z).
  Matrix3 sensorCovariance(const Vector3& p_sensor) const {
    const Scalar d2 = p_sensor.squaredNorm();
    const Scalar sd2 = settings_.range_stddev_m * settings_.range_stddev_m;
    if (!(d2 >= settings_.min_range_m * settings_.min_range_m)) {
      // Also taken for NaN input: the result stays a valid covariance.
      return sd2 * Matrix3::Identity();
    }
    // = k·ppᵀ + (d²σ_θ²)·I with k = (σ_d² − d²σ_θ²)/d², element by element: one division, and the
    // caller (every residual) reads the entries as scalars, which a packet evaluation would store
    // in a form those loads cannot forward from.
    const Scalar tangential = d2 * settings_.bearing_stddev_rad * settings_.bearing_stddev_rad;
    const Scalar k = (sd2 - tangential) / d2;
    const Scalar x = p_sensor.x(), y = p_sensor.y(), z = p_sensor.z();
    const Scalar xy = k * x * y, xz = k * x * z, yz = k * y * z;
    Matrix3 cov;
    cov(0, 0) = k * x * x + tangential;
    cov(1, 1) = k * y * y + tangential;
    cov(2, 2) = k * z * z + tangential;
    cov(0, 1) = xy;
    cov(1, 0) = xy;
    cov(0, 2) = xz;
    cov(2, 0) = xz;
    cov(1, 2) = yz;
    cov(2, 1) = yz;
    return cov;
  }

  /// World covariance of p_world = R·p_body + t (paper eq. 3, corrected), in m²:
  ///   Σ_pw = R Σ_p Rᵀ + J Σ_pose Jᵀ,  J = ∂p_world/∂(δθ, δt) = [−R[p_body]×, I],
  /// for the pose perturbation R·Exp(δθ) (right, body frame) and t + δt (world frame), with
  /// cov_pose ordered [δθx δθy δθz δtx δty δtz]. The rotation block reduces to
  /// R[p]×Σ_θ[p]×ᵀRᵀ — the reference implementation omits the outer R.
  static Matrix3 worldCovariance(const Matrix3& R_world_body, const Vector3& p_body,
                                 const Matrix3& cov_body, const Matrix6& cov_pose) {
    Eigen::Matrix<Scalar, 3, 6> J;
    J.template leftCols<3>() = -R_world_body * skew<Scalar>(p_body);
    J.template rightCols<3>().setIdentity();
    Matrix3 cov = R_world_body * cov_body * R_world_body.transpose() + J * cov_pose * J.transpose();
    return Scalar(0.5) * (cov + cov.transpose());
  }

  /// Same with independent rotation and translation uncertainty.
  static Matrix3 worldCovariance(const Matrix3& R_world_body, const Vector3& p_body,
                                 const Matrix3& cov_body, const Matrix3& cov_rotation,
                                 const Matrix3& cov_translation) {
    const Matrix3 Rs = R_world_body * skew<Scalar>(p_body);
    Matrix3 cov = R_world_body * cov_body * R_world_body.transpose() + Rs * cov_rotation * Rs.transpose() +
                  cov_translation;
    return Scalar(0.5) * (cov + cov.transpose());
  }

  /// Sensor covariance of p_body propagated to the world with pose uncertainty (the common case
  /// where the LiDAR frame is the body frame; apply the extrinsic first otherwise).
  Matrix3 worldCovariance(const Matrix3& R_world_body, const Vector3& p_body, const Matrix6& cov_pose) const {
    return worldCovariance(R_world_body, p_body, sensorCovariance(p_body), cov_pose);
  }

 private:
  PointNoiseSettings<Scalar> settings_{};
};

using PointNoiseModelf = PointNoiseModel<float>;
using PointNoiseModeld = PointNoiseModel<double>;

}  // namespace vmpp
