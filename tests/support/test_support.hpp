// Shared helpers of the vmpp tests: seeded random geometry, numeric differentiation, χ² bands.
#pragma once

#include <cmath>
#include <functional>
#include <random>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace vmpp_test {

/// Every test draws from a fixed seed.
inline std::mt19937_64 makeRng(std::uint64_t seed) { return std::mt19937_64(seed); }

inline double gauss(std::mt19937_64& rng) { return std::normal_distribution<double>(0.0, 1.0)(rng); }
inline double uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}
inline Eigen::Vector3d gaussVec(std::mt19937_64& rng) { return {gauss(rng), gauss(rng), gauss(rng)}; }
inline Eigen::Vector3d unitVec(std::mt19937_64& rng) { return gaussVec(rng).normalized(); }

inline Eigen::Matrix3d randomRotation(std::mt19937_64& rng) {
  return Eigen::Quaterniond(gauss(rng), gauss(rng), gauss(rng), gauss(rng)).normalized().toRotationMatrix();
}

/// Random symmetric positive-definite matrix with eigenvalues in [lo, hi], random orientation.
/// The orientation is the Gram–Schmidt orthonormalisation of a Gaussian matrix: the Q of its QR
/// decomposition up to column signs, which Q·diag·Qᵀ does not see (and, unlike a call into
/// Eigen::HouseholderQR, costs the compiler nothing: that was 5 s of GCC 12 per size N).
template <int N>
Eigen::Matrix<double, N, N> randomSpd(std::mt19937_64& rng, double lo, double hi) {
  Eigen::Matrix<double, N, N> Q;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) Q(i, j) = gauss(rng);
  for (int j = 0; j < N; ++j) {
    for (int k = 0; k < j; ++k) Q.col(j) -= Q.col(k).dot(Q.col(j)) * Q.col(k);
    Q.col(j).normalize();
  }
  Eigen::Matrix<double, N, 1> ev;
  for (int i = 0; i < N; ++i) ev(i) = uniform(rng, lo, hi);
  return Q * ev.asDiagonal() * Q.transpose();
}

/// Sample of N(0, cov).
template <int N>
Eigen::Matrix<double, N, 1> sampleGaussian(std::mt19937_64& rng, const Eigen::Matrix<double, N, N>& cov) {
  const Eigen::Matrix<double, N, N> L = cov.llt().matrixL();
  Eigen::Matrix<double, N, 1> z;
  for (int i = 0; i < N; ++i) z(i) = gauss(rng);
  return L * z;
}

/// Central-difference Jacobian of f: R^n → R^m at x.
inline Eigen::MatrixXd numericJacobian(const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f,
                                       const Eigen::VectorXd& x, double step = 1e-6) {
  const Eigen::VectorXd f0 = f(x);
  Eigen::MatrixXd J(f0.size(), x.size());
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    Eigen::VectorXd xp = x, xm = x;
    const double h = step * std::max(1.0, std::abs(x(i)));
    xp(i) += h;
    xm(i) -= h;
    J.col(i) = (f(xp) - f(xm)) / (2.0 * h);
  }
  return J;
}

/// ‖A − B‖_F / max(‖B‖_F, floor).
template <typename DA, typename DB>
double relativeError(const Eigen::MatrixBase<DA>& a, const Eigen::MatrixBase<DB>& b, double floor = 1e-300) {
  return (a.template cast<double>() - b.template cast<double>()).norm() /
         std::max(b.template cast<double>().norm(), floor);
}

/// Two-sided 95% band of the mean of `trials` independent χ²(dof) values (normal approximation of
/// the sample mean: dof ± 1.96·sqrt(2·dof/trials)).
struct Band {
  double lo, hi;
  bool contains(double v) const { return v >= lo && v <= hi; }
};
inline Band chi2MeanBand95(int dof, int trials) {
  const double half = 1.959964 * std::sqrt(2.0 * dof / trials);
  return {dof - half, dof + half};
}

}  // namespace vmpp_test
