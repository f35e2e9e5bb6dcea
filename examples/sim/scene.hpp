// vmpp examples — simulated scenes made of analytic primitives, and ray casting against them.
// Primitives: axis-aligned boxes (walls, buildings, clutter, and a door that can move), vertical
// cylinders (poles, trunks) and a ground height field z = A·sin(kx x)·sin(ky y) (flat when A = 0).
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace vmpp_sim {

struct Box {
  Eigen::Vector3d lo, hi;
  /// A moving box (the dynamic scene's door): offset(t) = clamp((t − t_start)/duration, 0, 1)·travel.
  Eigen::Vector3d travel = Eigen::Vector3d::Zero();
  double move_start_s = 0, move_duration_s = 1;
  Eigen::Vector3d offset(double t) const {
    if (travel.isZero()) return Eigen::Vector3d::Zero();
    return std::clamp((t - move_start_s) / move_duration_s, 0.0, 1.0) * travel;
  }
};

struct Cylinder {
  Eigen::Vector2d centre;
  double radius = 0.2, z_lo = 0, z_hi = 3;
};

struct Ground {
  bool present = true;
  double amplitude_m = 0, kx = 0.1, ky = 0.13;
  double height(double x, double y) const { return amplitude_m * std::sin(kx * x) * std::sin(ky * y); }
};

struct Scene {
  std::vector<Box> boxes;
  std::vector<Cylinder> cylinders;
  Ground ground;
  bool has_ceiling = false;
  double ceiling_z = 3.0;

  /// Distance along the unit ray o + t·d to the first surface within (t_min, t_max), or +∞.
  /// `candidates_*` restrict the search to primitives near the sensor (see cull()).
  double cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double t_max, double time_s,
              const std::vector<int>& box_ids, const std::vector<int>& cyl_ids) const {
    double best = t_max;
    for (const int i : box_ids) {
      const Box& b = boxes[static_cast<std::size_t>(i)];
      const Eigen::Vector3d off = b.offset(time_s);
      double t0 = t_min, t1 = best;
      bool hit = true;
      for (int a = 0; a < 3 && hit; ++a) {
        const double lo = b.lo(a) + off(a), hi = b.hi(a) + off(a);
        if (std::abs(d(a)) < 1e-12) {
          if (o(a) < lo || o(a) > hi) hit = false;
          continue;
        }
        double ta = (lo - o(a)) / d(a), tb = (hi - o(a)) / d(a);
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        if (t0 > t1) hit = false;
      }
      if (hit && t0 > t_min && t0 < best) best = t0;
    }
    for (const int i : cyl_ids) {
      const Cylinder& c = cylinders[static_cast<std::size_t>(i)];
      const double ox = o.x() - c.centre.x(), oy = o.y() - c.centre.y();
      const double A = d.x() * d.x() + d.y() * d.y();
      if (A < 1e-12) continue;
      const double B = 2 * (ox * d.x() + oy * d.y()), C = ox * ox + oy * oy - c.radius * c.radius;
      const double disc = B * B - 4 * A * C;
      if (disc < 0) continue;
      const double t = (-B - std::sqrt(disc)) / (2 * A);
      if (t <= t_min || t >= best) continue;
      const double z = o.z() + t * d.z();
      if (z >= c.z_lo && z <= c.z_hi) best = t;
    }
    if (has_ceiling && d.z() > 1e-9) {
      const double t = (ceiling_z - o.z()) / d.z();
      if (t > t_min && t < best) best = t;
    }
    if (ground.present && d.z() < 0) best = std::min(best, castGround(o, d, t_min, best));
    return best;
  }

  /// Indices of the primitives that can be hit within `range_m` of `o` (horizontal distance).
  void cull(const Eigen::Vector3d& o, double range_m, std::vector<int>& box_ids, std::vector<int>& cyl_ids) const {
    box_ids.clear();
    cyl_ids.clear();
    for (std::size_t i = 0; i < boxes.size(); ++i) {
      const Box& b = boxes[i];
      const Eigen::Vector3d lo = b.lo + b.travel.cwiseMin(Eigen::Vector3d::Zero()),
                            hi = b.hi + b.travel.cwiseMax(Eigen::Vector3d::Zero());
      const double dx = std::max({lo.x() - o.x(), 0.0, o.x() - hi.x()});
      const double dy = std::max({lo.y() - o.y(), 0.0, o.y() - hi.y()});
      if (dx * dx + dy * dy < range_m * range_m) box_ids.push_back(static_cast<int>(i));
    }
    for (std::size_t i = 0; i < cylinders.size(); ++i)
      if ((cylinders[i].centre - o.head<2>()).norm() < range_m + cylinders[i].radius) cyl_ids.push_back(static_cast<int>(i));
  }

  /// Of the cylinders `in`, those a ray from o can enter when its horizontal direction lies within
  /// the fan of unit horizontal directions around u0 whose half-angle δ has sin δ = sin_delta
  /// (δ ≤ 90°), in the same order. Conservative, so cast() over `out` returns what it returns over
  /// `in` for every such ray: with v = c − o, a ray at angle ψ from u0 (|ψ| ≤ δ) passes within r of
  /// c only if |u0 × v| ≤ r + |v| sin δ (|sin θ| ≤ |sin(θ − ψ)| + |sin ψ|), and from outside it
  /// enters ahead only if u·v > 0, so u0·v > −|v| sin δ. Origins within r keep the cylinder.
  void cullFan(const Eigen::Vector3d& o, const Eigen::Vector2d& u0, double sin_delta, const std::vector<int>& in,
               std::vector<int>& out) const {
    out.clear();
    constexpr double kSlack = 1e-6;  // m, far above the rounding of these few operations
    for (const int i : in) {
      const Cylinder& c = cylinders[static_cast<std::size_t>(i)];
      const double vx = c.centre.x() - o.x(), vy = c.centre.y() - o.y();
      const double dist = std::sqrt(vx * vx + vy * vy), spread = dist * sin_delta + kSlack;
      const bool inside = dist <= c.radius + kSlack;
      const bool near_line = std::abs(u0.x() * vy - u0.y() * vx) <= c.radius + spread;
      const bool ahead = u0.x() * vx + u0.y() * vy > -spread;
      if (inside || (near_line && ahead)) out.push_back(i);
    }
  }

 private:
  double castGround(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double t_max) const {
    const auto f = [&](double t) {
      const Eigen::Vector3d p = o + t * d;
      return p.z() - ground.height(p.x(), p.y());
    };
    if (ground.amplitude_m == 0) {
      const double t = -o.z() / d.z();
      return t > t_min && t < t_max ? t : t_max;
    }
    // March in steps bounded by the height field's slope, then bisect. The ray (d.z < 0) is above
    // every ground point (|height| ≤ A) until t_above, so the march starts at its last step before
    // that: the same steps from there on, without evaluating the ones above the ground (most rays
    // of a scan never come down to it within range).
    const double step = 0.25;
    const double t_above = (o.z() - std::abs(ground.amplitude_m)) / -d.z();
    if (t_above >= t_max) return t_max;
    const double skipped = t_above > t_min ? std::floor((t_above - t_min) / step) : 0.0;
    double ta = t_min + skipped * step, fa = f(ta);
    if (fa <= 0) return ta == t_min ? t_max : ta;
    for (double tb = ta + step; ta < t_max; tb += step) {
      tb = std::min(tb, t_max);
      const double fb = f(tb);
      if (fb <= 0) {
        while (tb - ta > 1e-6) {  // to a micrometre, far below any LiDAR's noise
          const double tm = (ta + tb) / 2;
          (f(tm) > 0 ? ta : tb) = tm;
        }
        return (ta + tb) / 2;
      }
      ta = tb;
      fa = fb;
      if (tb >= t_max) break;
    }
    return t_max;
  }
};

}  // namespace vmpp_sim
