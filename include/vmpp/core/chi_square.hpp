// SPDX-License-Identifier: BSD-3-Clause
// vmpp — χ² quantiles for gates and coplanarity tests stated as a confidence: exact for 1–3
// degrees of freedom, Wilson–Hilferty above.
#pragma once

#include <cmath>
#include <stdexcept>

namespace vmpp {

/// P(X ≤ x) for X ~ χ²(dof), dof ∈ {1, 2, 3}, in closed form.
inline double chiSquareCdf(double x, int dof) {
  if (!(x > 0.0)) return 0.0;
  constexpr double kSqrt2OverPi = 0.79788456080286535588;  // √(2/π)
  switch (dof) {
    case 1:
      return std::erf(std::sqrt(0.5 * x));
    case 2:
      return 1.0 - std::exp(-0.5 * x);
    case 3:
      return std::erf(std::sqrt(0.5 * x)) - kSqrt2OverPi * std::sqrt(x) * std::exp(-0.5 * x);
    default:
      throw std::invalid_argument("vmpp::chiSquareCdf: dof must be 1, 2 or 3");
  }
}

/// Standard normal quantile Φ⁻¹(p), p in (0, 1), by bisection on erf to 1e-12.
inline double normalQuantile(double p) {
  if (!(p > 0.0 && p < 1.0)) throw std::invalid_argument("vmpp::normalQuantile: p must be in (0, 1)");
  double lo = -40.0, hi = 40.0;
  for (int i = 0; i < 200 && hi - lo > 1e-12; ++i) {
    const double mid = 0.5 * (lo + hi);
    (0.5 * (1.0 + std::erf(mid / std::sqrt(2.0))) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

/// x with P(X ≤ x) = confidence for X ~ χ²(dof), confidence in (0, 1). dof 1–3: bisection on the
/// closed-form CDF to 1e-12 relative (dof 3: 0.95 → 7.8147, 0.999 → 16.266; dof 1: 0.9973 → 9.0).
/// dof > 3: the Wilson–Hilferty approximation dof·(1 − 2/(9 dof) + z·√(2/(9 dof)))³, within 0.3%
/// of the exact quantile for dof ≥ 10 at the confidences used here (dof 50, 0.999 → 86.6).
inline double chiSquareQuantile(double confidence, int dof) {
  if (!(confidence > 0.0 && confidence < 1.0))
    throw std::invalid_argument("vmpp::chiSquareQuantile: confidence must be in (0, 1)");
  if (dof < 1) throw std::invalid_argument("vmpp::chiSquareQuantile: dof must be >= 1");
  if (dof > 3) {
    const double k = dof, z = normalQuantile(confidence), c = 2.0 / (9.0 * k);
    const double t = 1.0 - c + z * std::sqrt(c);
    return k * t * t * t;
  }
  double lo = 0.0, hi = 1.0;
  while (chiSquareCdf(hi, dof) < confidence) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-12 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (chiSquareCdf(mid, dof) < confidence ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace vmpp
