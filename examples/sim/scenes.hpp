// vmpp examples — the simulator's named scenes with their paths.
//   corridor: a closed 30 m × 16 m loop of 3 m wide, 3 m high corridors (ceiling), plain walls with a
//             few pillars and doorframes: nearly degenerate along each corridor's axis.
//   street:   a 300 m loop (100 m × 50 m block) between buildings of 6–20 m, with poles.
//   forest:   a 30 m × 30 m loop among 300 trunks on undulating ground (±0.5 m).
//   dynamic:  the corridor driven twice; during the first lap, shutter-like panels close between the
//             pillars along every wall, 0.2 m in front of it, so the second lap meets new surfaces
//             inside converged voxels (VoxelMap++'s failure case: a door closing over converged voxels).
#pragma once

#include <algorithm>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "sim/ground_truth_trajectory.hpp"
#include "sim/scene.hpp"

namespace vmpp_sim {

struct SceneSpec {
  Scene scene;
  TrajectorySettings path;
};

namespace detail {
inline Box box(double x0, double y0, double z0, double x1, double y1, double z1) {
  Box b;
  b.lo = Eigen::Vector3d(std::min(x0, x1), std::min(y0, y1), std::min(z0, z1));
  b.hi = Eigen::Vector3d(std::max(x0, x1), std::max(y0, y1), std::max(z0, z1));
  return b;
}
inline void corridorLoop(Scene& sc, double X, double Y, double half_width, double height) {
  const double w = half_width, t = 0.2;
  // Inner block and outer walls.
  sc.boxes.push_back(box(w, w, 0, X - w, Y - w, height));
  sc.boxes.push_back(box(-w - t, -w - t, 0, X + w + t, -w, height));
  sc.boxes.push_back(box(-w - t, Y + w, 0, X + w + t, Y + w + t, height));
  sc.boxes.push_back(box(-w - t, -w - t, 0, -w, Y + w + t, height));
  sc.boxes.push_back(box(X + w, -w - t, 0, X + w + t, Y + w + t, height));
  // Pillars / doorframes, sparse: a few per corridor, alternating sides.
  const double p = 0.25;
  for (double x = 5; x < X - 3; x += 7.5) {
    sc.boxes.push_back(box(x, -w, 0, x + p, -w + p, height));
    sc.boxes.push_back(box(x + 3, Y + w - p, 0, x + 3 + p, Y + w, height));
  }
  for (double y = 4; y < Y - 3; y += 6) {
    sc.boxes.push_back(box(-w, y, 0, -w + p, y + p, height));
    sc.boxes.push_back(box(X + w - p, y + 2, 0, X + w, y + 2 + p, height));
  }
  // Clutter: cabinets along the walls.
  sc.boxes.push_back(box(8, Y - w, 0, 9.2, Y - w + 0.5, 1.2));
  sc.boxes.push_back(box(22, w - 0.5, 0, 23.5, w, 0.9));
  sc.boxes.push_back(box(X - w, 9, 0, X - w + 0.6, 10, 1.8));
  sc.has_ceiling = true;
  sc.ceiling_z = height;
}
/// The dynamic scene's change, like shutters coming down in an arcade: full-height panels, parked
/// inside the corridor walls, slide out within 0.1 s at 30 s (the sensor is then in the third
/// corridor of the first lap) and stand with their face 0.2 m in front of the wall — inside the
/// wall's converged 0.5 m voxels (the walls lie on voxel boundaries), far outside any plane's gate.
/// They stop 0.15 m short of the pillars, the corners and the cabinets, which stay as they were.
inline void slidingPartitions(Scene& sc, double X, double Y, double w, double height) {
  const double park = 0.05, face = 0.2, thick = 0.05, gap = 0.15;
  // Panels along the wall at coordinate `wall` of the axis across it, over [a, b] of the axis
  // along it, facing `dir` (+1: the corridor is on the wall's + side), leaving out the spans of
  // the boxes standing against that wall on the corridor's side (pillars, cabinets).
  const auto panels = [&](bool along_x, double wall, double dir, double a, double b) {
    const int across = along_x ? 1 : 0, along = along_x ? 0 : 1;
    std::vector<std::pair<double, double>> obstacles;
    for (const Box& o : sc.boxes) {
      const bool against = dir > 0 ? o.lo(across) == wall && o.hi(across) > wall : o.hi(across) == wall && o.lo(across) < wall;
      if (against && o.travel.isZero()) obstacles.emplace_back(o.lo(along), o.hi(along));
    }
    std::sort(obstacles.begin(), obstacles.end());
    obstacles.emplace_back(b + gap, b + gap);
    double from = a + gap;
    for (const auto& [lo, hi] : obstacles) {
      const double to = lo - gap;
      if (to - from > 0.5) {
        const double in = wall - dir * park, out = in - dir * thick;
        Box p = along_x ? box(from, in, 0, to, out, height) : box(in, from, 0, out, to, height);
        const double travel = dir * (face + park);
        p.travel = along_x ? Eigen::Vector3d(0, travel, 0) : Eigen::Vector3d(travel, 0, 0);
        p.move_start_s = 30.0;
        p.move_duration_s = 0.1;
        sc.boxes.push_back(p);
      }
      from = std::max(from, hi + gap);
    }
  };
  // The outer walls' ends meet the perpendicular walls' panels at face + gap.
  panels(true, -w, +1, -w + face, X + w - face);
  panels(true, +w, -1, w, X - w);
  panels(false, X - w, +1, w, Y - w);
  panels(false, X + w, -1, -w + face, Y + w - face);
  panels(true, Y - w, +1, w, X - w);
  panels(true, Y + w, -1, -w + face, X + w - face);
  panels(false, w, -1, w, Y - w);
  panels(false, -w, +1, -w + face, Y + w - face);
}
}  // namespace detail

/// The scene and path called `name` (corridor, street, forest, dynamic); throws for another name.
inline SceneSpec makeScene(const std::string& name, unsigned seed = 1) {
  SceneSpec s;
  std::mt19937 rng(seed);
  if (name == "corridor" || name == "dynamic") {
    const double X = 30, Y = 16;
    detail::corridorLoop(s.scene, X, Y, 1.5, 3.0);
    s.path.waypoints = {{0, 0}, {X, 0}, {X, Y}, {0, Y}};
    s.path.corner_radius_m = 1.0;
    s.path.speed_mps = 1.5;
    s.path.height_m = 1.2;
    if (name == "dynamic") {
      s.path.laps = 2.0;
      detail::slidingPartitions(s.scene, X, Y, 1.5, 3.0);
    }
  } else if (name == "street") {
    const double X = 100, Y = 50;
    s.path.waypoints = {{0, 0}, {X, 0}, {X, Y}, {0, Y}};
    s.path.corner_radius_m = 10.0;
    s.path.speed_mps = 6.0;
    s.path.height_m = 1.8;
    s.path.ramp_s = 5.0;
    s.path.bob_amplitude_m = 0.02;  // at 6 m/s a 3.7 m wavelength is 2 m/s² vertical
    s.path.sway_amplitude_rad = 0.01;
    std::uniform_real_distribution<double> len(12, 25), gap(3, 8), height(6, 20), depth(8, 15);
    // Buildings along the outside and inside of the block, set back 9 m from the centre line.
    auto row = [&](Eigen::Vector2d a, Eigen::Vector2d b, Eigen::Vector2d out) {
      const double L = (b - a).norm();
      const Eigen::Vector2d u = (b - a) / L;
      for (double x = -10; x < L + 10;) {
        const double l = len(rng), dpt = depth(rng), h = height(rng);
        const Eigen::Vector2d p0 = a + x * u + 9.0 * out, p1 = a + std::min(x + l, L + 10) * u + (9.0 + dpt) * out;
        s.scene.boxes.push_back(detail::box(p0.x(), p0.y(), 0, p1.x(), p1.y(), h));
        x += l + gap(rng);
      }
      for (double x = 4; x < L; x += 15) {
        for (const double side : {6.0, -6.0}) {
          const Eigen::Vector2d c = a + x * u + side * out;
          s.scene.cylinders.push_back(Cylinder{c, 0.15, 0, 6.0});
        }
      }
    };
    row({0, 0}, {X, 0}, {0, -1});
    row({X, 0}, {X, Y}, {1, 0});
    row({X, Y}, {0, Y}, {0, 1});
    row({0, Y}, {0, 0}, {-1, 0});
    s.scene.boxes.push_back(detail::box(14, 14, 0, X - 14, Y - 14, 12));  // the block's inner courtyard building
  } else if (name == "forest") {
    const double X = 30, Y = 30;
    s.path.waypoints = {{0, 0}, {X, 0}, {X, Y}, {0, Y}};
    s.path.corner_radius_m = 5.0;
    s.path.speed_mps = 1.5;
    s.path.height_m = 1.8;
    s.scene.ground.amplitude_m = 0.4;
    s.scene.ground.kx = 0.15;
    s.scene.ground.ky = 0.11;
    std::uniform_real_distribution<double> ux(-20, X + 20), uy(-20, Y + 20), ur(0.12, 0.4), uh(5, 15);
    const auto near_path = [&](double x, double y) {
      const double dx = std::min(std::abs(x), std::abs(x - X)), dy = std::min(std::abs(y), std::abs(y - Y));
      const bool on_x_edge = y > -3 && y < Y + 3 && dx < 2.0;
      const bool on_y_edge = x > -3 && x < X + 3 && dy < 2.0;
      return on_x_edge || on_y_edge;
    };
    while (s.scene.cylinders.size() < 300) {
      const double x = ux(rng), y = uy(rng);
      if (near_path(x, y)) continue;
      s.scene.cylinders.push_back(Cylinder{{x, y}, ur(rng), -1.0, uh(rng)});
    }
    // A few rocks.
    std::uniform_real_distribution<double> rs(0.5, 1.5);
    for (int i = 0; i < 30; ++i) {
      const double x = ux(rng), y = uy(rng), r = rs(rng);
      if (near_path(x, y)) continue;
      s.scene.boxes.push_back(detail::box(x - r, y - r, -1.0, x + r, y + r, 0.6 * r));
    }
  } else {
    throw std::invalid_argument("unknown scene '" + name + "' (corridor, street, forest, dynamic)");
  }
  return s;
}

}  // namespace vmpp_sim
