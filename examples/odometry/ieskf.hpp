// vmpp examples — iterated error-state Kalman filter for LiDAR-inertial odometry (DESIGN §7).
//
// State x = (R, p, v, b_g, b_a, g): R = R_world_body, p and v in the world frame, gyro and accel
// biases, gravity in the world frame. Error state δx (18) = [δθ δp δv δb_g δb_a δg] with
// R = R̂·Exp(δθ) (right, body frame — the residual API's convention, so ∂h/∂[δθ δt] is H's first six
// columns) and additive errors for the rest.
//
// Propagation with IMU sample (ω_m, a_m) over dt, ω = ω_m − b_g, a = a_m − b_a:
//   R⁺ = R·Exp(ω dt),  p⁺ = p + v dt + ½(R a + g) dt²,  v⁺ = v + (R a + g) dt,
//   δθ⁺ = Exp(−ω dt) δθ − J_r(ω dt) dt δb_g,
//   δp⁺ = δp + dt δv − ½ R[a]× dt² δθ − ½ R dt² δb_a + ½ dt² δg,
//   δv⁺ = δv − R[a]× dt δθ − R dt δb_a + dt δg,
// with continuous white-noise densities giving Q = diag(σ_g² dt, ·, σ_a² dt, σ_bg² dt, σ_ba² dt, 0).
//
// Update (iterated, re-linearised and re-matched at every iterate x_k, prior x̂, P̂): minimise
//   ‖x_k ⊞ δ ⊟ x̂‖²_P̂⁻¹ + Σ w_i (h_i + J_i δ)²
// i.e. δ = −(HᵀWH + P̂⁻¹)⁻¹ (HᵀW z + P̂⁻¹ (x_k ⊟ x̂)), the information form of the gain
// K = (HᵀR⁻¹H + P⁻¹)⁻¹HᵀR⁻¹; P⁺ = (HᵀWH + P̂⁻¹)⁻¹ at the last iterate, or, with the errors that
// the residuals of one plane share (LioSettings::shared_plane_errors, the default), A⁻¹ M A⁻¹ with
// A that matrix and M = P̂⁻¹ + Cov(HᵀWz) (ieskfUpdate in lidar_inertial_odometry.hpp). (The
// Jacobian of ⊟ at x_k is taken as identity: the iterates stay within a few mrad of the prior.)
#pragma once

#include <cmath>
#include <stdexcept>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include <vmpp/core/so3.hpp>
#include <vmpp/core/types.hpp>

namespace vmpp_examples {

using Matrix18d = Eigen::Matrix<double, 18, 18>;
using Vector18d = Eigen::Matrix<double, 18, 1>;

struct ImuNoise {
  double gyro_noise_density = 1.7e-4;  ///< rad/s/√Hz
  double acc_noise_density = 2.0e-3;   ///< m/s²/√Hz
  double gyro_bias_walk = 2.0e-5;      ///< rad/s²/√Hz
  double acc_bias_walk = 3.0e-4;       ///< m/s³/√Hz
  void validate() const {
    for (const double v : {gyro_noise_density, acc_noise_density, gyro_bias_walk, acc_bias_walk})
      if (!std::isfinite(v) || !(v > 0)) throw std::invalid_argument("ImuNoise: every density must be finite and > 0");
  }
};

struct NavState {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero(), v = Eigen::Vector3d::Zero();
  Eigen::Vector3d bg = Eigen::Vector3d::Zero(), ba = Eigen::Vector3d::Zero();
  Eigen::Vector3d g = Eigen::Vector3d(0, 0, -9.81);

  Eigen::Isometry3d pose() const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = R;
    T.translation() = p;
    return T;
  }
  /// x ⊞ δ
  NavState plus(const Vector18d& d) const {
    NavState x = *this;
    x.R = R * vmpp::so3Exp<double>(d.segment<3>(0));
    x.p += d.segment<3>(3);
    x.v += d.segment<3>(6);
    x.bg += d.segment<3>(9);
    x.ba += d.segment<3>(12);
    x.g += d.segment<3>(15);
    return x;
  }
  /// x ⊟ y (the δ with y ⊞ δ = x)
  Vector18d minus(const NavState& y) const {
    Vector18d d;
    const Eigen::AngleAxisd aa(y.R.transpose() * R);
    d.segment<3>(0) = aa.angle() * aa.axis();
    d.segment<3>(3) = p - y.p;
    d.segment<3>(6) = v - y.v;
    d.segment<3>(9) = bg - y.bg;
    d.segment<3>(12) = ba - y.ba;
    d.segment<3>(15) = g - y.g;
    return d;
  }
};

/// Nominal-state propagation over dt with the measurements (ω_m, a_m).
inline NavState propagateNominal(const NavState& x, const Eigen::Vector3d& gyro, const Eigen::Vector3d& acc, double dt) {
  NavState y = x;
  const Eigen::Vector3d w = gyro - x.bg, a = acc - x.ba;
  const Eigen::Vector3d a_w = x.R * a + x.g;
  y.R = x.R * vmpp::so3Exp<double>(w * dt);
  y.p = x.p + x.v * dt + 0.5 * a_w * dt * dt;
  y.v = x.v + a_w * dt;
  return y;
}

/// Error-state transition F of propagateNominal (see the file comment).
inline Matrix18d propagationJacobian(const NavState& x, const Eigen::Vector3d& gyro, const Eigen::Vector3d& acc,
                                     double dt) {
  const Eigen::Vector3d w = gyro - x.bg, a = acc - x.ba;
  Matrix18d F = Matrix18d::Identity();
  const Eigen::Matrix3d Ra = x.R * vmpp::skew(a);
  F.block<3, 3>(0, 0) = vmpp::so3Exp<double>(-w * dt);
  F.block<3, 3>(0, 9) = -vmpp::so3RightJacobian<double>(w * dt) * dt;
  F.block<3, 3>(3, 0) = -0.5 * Ra * dt * dt;
  F.block<3, 3>(3, 6) = Eigen::Matrix3d::Identity() * dt;
  F.block<3, 3>(3, 12) = -0.5 * x.R * dt * dt;
  F.block<3, 3>(3, 15) = 0.5 * Eigen::Matrix3d::Identity() * dt * dt;
  F.block<3, 3>(6, 0) = -Ra * dt;
  F.block<3, 3>(6, 12) = -x.R * dt;
  F.block<3, 3>(6, 15) = Eigen::Matrix3d::Identity() * dt;
  return F;
}

inline Matrix18d processNoise(const ImuNoise& n, double dt) {
  Matrix18d Q = Matrix18d::Zero();
  Q.block<3, 3>(0, 0).diagonal().setConstant(n.gyro_noise_density * n.gyro_noise_density * dt);
  Q.block<3, 3>(6, 6).diagonal().setConstant(n.acc_noise_density * n.acc_noise_density * dt);
  Q.block<3, 3>(3, 3).diagonal().setConstant(0.25 * n.acc_noise_density * n.acc_noise_density * dt * dt * dt);
  Q.block<3, 3>(9, 9).diagonal().setConstant(n.gyro_bias_walk * n.gyro_bias_walk * dt);
  Q.block<3, 3>(12, 12).diagonal().setConstant(n.acc_bias_walk * n.acc_bias_walk * dt);
  return Q;
}

struct ImuMeasurement {
  double t = 0;
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero(), acc = Eigen::Vector3d::Zero();
};

/// Rotation R_world_body that takes the body-frame direction `up_body` (any length > 0) to world +z by
/// the smallest angle: θ = atan2(‖u × z‖, u·z) about u × z; a half turn about x when u points
/// straight down. (Eigen's Quaternion::FromTwoVectors gives the same rotation, but its SVD for the
/// opposite case costs GCC 12 about 7 s of compile time in every file that includes it.)
inline Eigen::Matrix3d rotationToZUp(const Eigen::Vector3d& up_body) {
  const Eigen::Vector3d u = up_body.normalized();
  const Eigen::Vector3d axis = u.cross(Eigen::Vector3d::UnitZ());
  const double s = axis.norm(), c = u.z();
  if (s < 1e-15) return c > 0 ? Eigen::Matrix3d::Identity() : Eigen::Vector3d(1, -1, -1).asDiagonal().toDenseMatrix();
  return vmpp::so3Exp<double>(axis * (std::atan2(s, c) / s));
}

/// Initial state from a static interval: gravity from the mean specific force (its direction
/// defines world z-up, its magnitude is replaced by `gravity_mps2`), the gyro bias from the mean
/// rate, yaw zero. Throws when the interval is empty or not static (rate or specific-force spread too
/// large), naming the quantity.
inline NavState initialiseFromStatic(const std::vector<ImuMeasurement>& samples, double gravity_mps2 = 9.81,
                                     double max_gyro_std = 0.02, double max_acc_std = 0.3) {
  if (samples.size() < 10) throw std::invalid_argument("IMU initialisation: fewer than 10 samples in the static interval");
  Eigen::Vector3d mg = Eigen::Vector3d::Zero(), ma = Eigen::Vector3d::Zero();
  for (const auto& s : samples) {
    mg += s.gyro;
    ma += s.acc;
  }
  mg /= double(samples.size());
  ma /= double(samples.size());
  double vg = 0, va = 0;
  for (const auto& s : samples) {
    vg += (s.gyro - mg).squaredNorm();
    va += (s.acc - ma).squaredNorm();
  }
  vg = std::sqrt(vg / double(samples.size()));
  va = std::sqrt(va / double(samples.size()));
  if (vg > max_gyro_std)
    throw std::runtime_error("IMU initialisation: the platform is not static (gyro spread " + std::to_string(vg) + " rad/s)");
  if (va > max_acc_std)
    throw std::runtime_error("IMU initialisation: the platform is not static (accelerometer spread " +
                             std::to_string(va) + " m/s²)");
  if (!(ma.norm() > 1e-6))
    throw std::runtime_error("IMU initialisation: the mean specific force is zero or not finite (no gravity to level on)");
  NavState x;
  x.R = rotationToZUp(ma);
  x.bg = mg;
  x.g = Eigen::Vector3d(0, 0, -gravity_mps2);
  return x;
}

}  // namespace vmpp_examples
