// vmpp examples — how well one sweep of a simulated LiDAR can fix its pose, from the exact scene:
// the Fisher information of the pose carried by the sweep's returns, and its Cramér–Rao bound.
//
// Every ray of the sweep is cast noise-free from one pose (the sweep taken as rigid at its middle),
// and the surface it hits gives the return's normal n̂ (from two probe rays beside it). With the
// simulator's noise — range σ_r along the beam d, bearing σ_b as two small angles across it — the
// return lies off its surface by a Gaussian of variance
//     σ_n² = σ_r² (n̂·d)² + r² σ_b² (1 − (n̂·d)²),
// and its point-to-plane residual h = n̂ᵀ(R p + t − c) moves with the pose as the residual API's
// (point_to_plane.hpp): ∂h/∂δθ = (p × Rᵀn̂)ᵀ, ∂h/∂δt = n̂ᵀ, for R·Exp(δθ) (LiDAR frame) and t + δt
// (world). The information is I = Σ JᵀJ / σ_n², and no unbiased estimate of the pose from these
// returns alone has a covariance below I⁻¹. A direction with no information — translation along a
// corridor seen only end-on, along the line where the only two surfaces in view meet — is one no
// LiDAR-only method can recover from this sweep: it has to come from a motion model.
//
// Returns that fall on an edge (a third probe off the plane of the first two) are left out: they
// belong to no one surface. With a leaf, one return per occupied cell of the LiDAR frame is kept,
// the first in firing order, as a voxel-grid down-sampler hands one point per cell to an aligner.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <unordered_set>
#include <vector>

#include <Eigen/Dense>

#include "sim/scene.hpp"
#include "sim/simulator.hpp"

namespace vmpp_sim {

/// Settings of the observability measurement.
struct ObservabilitySettings {
  /// One return per occupied cell of this edge in the LiDAR frame, m; 0 keeps every return.
  double leaf_m = 0.0;
  /// Angle between a ray and each of the probe rays that find its surface's normal, rad.
  double probe_step_rad = 2e-4;
  /// A third probe further off the plane of the ray and the first two probes than this fraction
  /// of the range marks an edge; the return is then left out. Strict on purpose: a return whose
  /// probes straddle an edge gets a tilted normal, and a tilted normal puts information into the
  /// very directions this measures (a tolerance of a tenth of the probes' spacing found 15 of the
  /// rosette corridor's 18 unobserved sweeps). On a curved surface of radius ρ the third probe
  /// leaves the plane by about (r·probe_step)²/(2ρ), so poles and trunks count as edges beyond
  /// 2ρ·tolerance/probe_step² (a 0.2 m trunk beyond 10 m): there the bound errs on the side of
  /// less information.
  double edge_tolerance = 1e-6;
  /// A direction whose information is below this fraction of the largest counts as unobservable.
  double unobservable_fraction = 1e-10;
  /// The bounds are read from (I + Ω₀)⁻¹ with a vague prior Ω₀ of this σ on every component (rad
  /// and m), so that a direction the returns leave free reads about this instead of infinity, and
  /// the other directions' bounds are those with it unknown.
  double vague_prior_sigma = 100.0;

  void validate() const {
    const auto bad = [](double v) { return !std::isfinite(v); };
    if (bad(leaf_m) || leaf_m < 0) throw std::invalid_argument("ObservabilitySettings::leaf_m must be finite and >= 0");
    if (bad(probe_step_rad) || !(probe_step_rad > 0) || probe_step_rad > 0.01)
      throw std::invalid_argument("ObservabilitySettings::probe_step_rad must be in (0, 0.01]");
    if (bad(edge_tolerance) || !(edge_tolerance > 0))
      throw std::invalid_argument("ObservabilitySettings::edge_tolerance must be finite and > 0");
    if (bad(unobservable_fraction) || !(unobservable_fraction > 0) || !(unobservable_fraction < 1))
      throw std::invalid_argument("ObservabilitySettings::unobservable_fraction must be in (0, 1)");
    if (bad(vague_prior_sigma) || !(vague_prior_sigma > 0))
      throw std::invalid_argument("ObservabilitySettings::vague_prior_sigma must be finite and > 0");
  }
};

/// What one sweep tells of its pose T_world_lidar, [δθ (LiDAR frame, rad) δt (world, m)].
struct SweepObservability {
  double t_s = 0;  ///< the time of the pose (the sweep's middle)
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();
  std::size_t rays = 0;      ///< rays fired
  std::size_t returns = 0;   ///< rays that hit a surface in range
  std::size_t on_edges = 0;  ///< returns left out on an edge
  std::size_t used = 0;      ///< returns in the information (after the leaf)
  /// Directions with information below unobservable_fraction of the largest.
  int unobservable = 0;
  /// Unit eigenvector of the least information.
  Eigen::Matrix<double, 6, 1> weakest_direction = Eigen::Matrix<double, 6, 1>::Zero();
  /// Cramér–Rao bound of the least certain rotation and position: √λ_max of the rotation and of
  /// the translation block of (I + Ω₀)⁻¹ (rad, m). A free direction reads about vague_prior_sigma.
  double rotation_bound_rad = 0;
  double translation_bound_m = 0;
};

/// One noise-free return on a surface, in the LiDAR frame.
struct SurfaceReturn {
  Eigen::Vector3d p_lidar;  ///< the hit point
  Eigen::Vector3d n_lidar;  ///< unit normal of the surface hit
  Eigen::Vector3d dir_lidar;
  double range_m = 0;
};

/// The returns of `rays` cast noise-free from T_world_lidar into `scene` at time t_s, each with its
/// surface's normal; a return on an edge is counted in *on_edges and left out, and with a leaf
/// only the first return of each occupied cell is kept. *returns counts the rays that hit.
inline std::vector<SurfaceReturn> castReturns(const Scene& scene, const Eigen::Isometry3d& T_world_lidar,
                                              const std::vector<Simulator::Ray>& rays, double t_s, double min_range_m,
                                              double max_range_m, const ObservabilitySettings& s,
                                              std::size_t* returns = nullptr, std::size_t* on_edges = nullptr) {
  s.validate();
  std::vector<int> boxes, cyls;
  scene.cull(T_world_lidar.translation(), max_range_m + 5, boxes, cyls);
  const auto cast = [&](const Eigen::Vector3d& d_lidar) {
    return scene.cast(T_world_lidar.translation(), T_world_lidar.linear() * d_lidar, min_range_m, max_range_m, t_s,
                      boxes, cyls);
  };
  std::unordered_set<std::int64_t> cells;
  const auto cellOf = [&](const Eigen::Vector3d& p) {  // 21 bits per axis: ±2²⁰ cells about the LiDAR
    const auto c = [&](double v) { return (static_cast<std::int64_t>(std::floor(v / s.leaf_m)) + (1 << 20)) & 0x1fffff; };
    return (c(p.x()) << 42) | (c(p.y()) << 21) | c(p.z());
  };
  const double eps = s.probe_step_rad;
  std::size_t hits = 0, edges = 0;
  std::vector<SurfaceReturn> out;
  for (const Simulator::Ray& ray : rays) {
    const Eigen::Vector3d d = ray.dir_lidar.normalized();
    const double r = cast(d);
    if (!(r < max_range_m)) continue;
    ++hits;
    const Eigen::Vector3d e1 = d.unitOrthogonal(), e2 = d.cross(e1);
    const Eigen::Vector3d d1 = (d + eps * e1).normalized(), d2 = (d + eps * e2).normalized();
    const Eigen::Vector3d d3 = (d - eps * e1 - eps * e2).normalized();
    const double r1 = cast(d1), r2 = cast(d2), r3 = cast(d3);
    const Eigen::Vector3d p = r * d;
    const Eigen::Vector3d chord_normal = (r1 * d1 - p).cross(r2 * d2 - p);
    const Eigen::Vector3d n = chord_normal.normalized();  // zero when the chords are parallel
    if (!(r1 < max_range_m) || !(r2 < max_range_m) || !(r3 < max_range_m) || !(chord_normal.norm() > 0) ||
        std::abs(n.dot(r3 * d3 - p)) > s.edge_tolerance * r) {
      ++edges;
      continue;
    }
    if (s.leaf_m > 0 && !cells.insert(cellOf(p)).second) continue;
    out.push_back({p, n, d, r});
  }
  if (returns) *returns = hits;
  if (on_edges) *on_edges = edges;
  return out;
}

/// Variance of a return's offset from its surface along the normal under range noise σ_r and
/// bearing noise σ_b (the header's σ_n²).
inline double normalVariance(const SurfaceReturn& ret, double range_sigma_m, double bearing_sigma_rad) {
  const double c = ret.n_lidar.dot(ret.dir_lidar);
  return range_sigma_m * range_sigma_m * c * c +
         ret.range_m * ret.range_m * bearing_sigma_rad * bearing_sigma_rad * (1 - c * c);
}

/// ∂h/∂[δθ δt] of a return's point-to-plane residual at T_world_lidar (rotation R).
inline Eigen::Matrix<double, 1, 6> returnJacobian(const SurfaceReturn& ret, const Eigen::Matrix3d& R_world_lidar) {
  Eigen::Matrix<double, 1, 6> J;
  J.head<3>() = ret.p_lidar.cross(ret.n_lidar).transpose();
  J.tail<3>() = (R_world_lidar * ret.n_lidar).transpose();
  return J;
}

/// The pose's information from the returns of `rays` cast from T_world_lidar into `scene` at time
/// t_s (see the header), with range and bearing noise σ_r, σ_b. Throws std::invalid_argument for
/// invalid settings or when both noises are 0.
inline SweepObservability observeReturns(const Scene& scene, const Eigen::Isometry3d& T_world_lidar,
                                         const std::vector<Simulator::Ray>& rays, double t_s, double min_range_m,
                                         double max_range_m, double range_sigma_m, double bearing_sigma_rad,
                                         const ObservabilitySettings& s = {}) {
  if (!(range_sigma_m >= 0) || !(bearing_sigma_rad >= 0) || !std::isfinite(range_sigma_m) ||
      !std::isfinite(bearing_sigma_rad) || !(range_sigma_m > 0 || bearing_sigma_rad > 0))
    throw std::invalid_argument(
        "observeReturns: the range and bearing noise must be finite and >= 0, and one of them > 0 (noise-free "
        "returns fix the pose exactly)");
  SweepObservability out;
  out.t_s = t_s;
  out.rays = rays.size();
  const std::vector<SurfaceReturn> rets =
      castReturns(scene, T_world_lidar, rays, t_s, min_range_m, max_range_m, s, &out.returns, &out.on_edges);
  for (const SurfaceReturn& ret : rets) {
    const Eigen::Matrix<double, 1, 6> J = returnJacobian(ret, T_world_lidar.linear());
    out.information.noalias() += J.transpose() * J / normalVariance(ret, range_sigma_m, bearing_sigma_rad);
  }
  out.used = rets.size();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(out.information);
  const double largest = es.eigenvalues()(5);
  for (int i = 0; i < 6; ++i) out.unobservable += es.eigenvalues()(i) <= s.unobservable_fraction * largest ? 1 : 0;
  out.weakest_direction = es.eigenvectors().col(0);
  Eigen::Matrix<double, 6, 6> H = out.information;
  H.diagonal().array() += 1.0 / (s.vague_prior_sigma * s.vague_prior_sigma);
  const Eigen::Matrix<double, 6, 6> C = H.ldlt().solve(Eigen::Matrix<double, 6, 6>::Identity());
  const auto largestSigma = [](const Eigen::Matrix3d& block) {
    return std::sqrt(std::max(
        0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(block, Eigen::EigenvaluesOnly).eigenvalues()(2)));
  };
  out.rotation_bound_rad = largestSigma(C.topLeftCorner<3, 3>());
  out.translation_bound_m = largestSigma(C.bottomRightCorner<3, 3>());
  return out;
}

/// observeReturns for scan k of a simulator: its rays from the true LiDAR pose at the sweep's
/// middle, with the simulator's range limits and noise. Throws std::out_of_range past the last scan.
inline SweepObservability observeSweep(const Simulator& sim, std::size_t k, const ObservabilitySettings& s = {}) {
  if (k >= sim.scanCount())
    throw std::out_of_range("observeSweep: scan " + std::to_string(k) + " of " + std::to_string(sim.scanCount()));
  const SimSettings& ss = sim.settings();
  const double t_mid = (double(k) + 0.5) * ss.scan_period_s;
  return observeReturns(sim.scene(), sim.trajectory().pose(t_mid) * ss.T_body_lidar, sim.rays(k), t_mid, ss.min_range_m,
                        ss.max_range_m, ss.range_stddev_m, ss.bearing_stddev_rad, s);
}

}  // namespace vmpp_sim
