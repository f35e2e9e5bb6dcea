// vmpp minimal example: fit a plane with its covariance from simulated LiDAR returns.
//
// A sensor at the origin sees a wall 8 m away, tilted 30° about z. Each return gets range and
// bearing noise as the point noise model describes; the accumulator fits the plane incrementally
// (no points stored) and gives its 3x3 covariance. The program prints the fit, its 1σ bounds and
// the error against the true wall, and exits non-zero if the fit fails.
//
// Build: part of the vmpp build (target vmpp_minimal), or by hand:
//   c++ -std=c++17 -O2 -I include -I /usr/include/eigen3 examples/minimal/minimal.cpp
#include <cmath>
#include <cstdio>
#include <random>

#include <Eigen/Geometry>

#include <vmpp/vmpp.hpp>

int main() {
  using vmpp::PlaneAccumulatord;
  using vmpp::PointNoiseModeld;

  const PointNoiseModeld noise;  // σ_d = 2 cm, σ_θ = 0.1°
  const double kPi = static_cast<double>(EIGEN_PI);
  const double yaw = 30.0 * kPi / 180.0;
  const Eigen::Vector3d n_true(std::cos(yaw), std::sin(yaw), 0.0);  // wall normal
  const double d_true = -8.0;                                        // n·p + d = 0

  std::mt19937 rng(42);
  std::uniform_real_distribution<double> uni(-0.25, 0.25);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const Eigen::Vector3d t1 = n_true.unitOrthogonal(), t2 = n_true.cross(t1);

  PlaneAccumulatord acc;
  for (int i = 0; i < 200; ++i) {
    // A point of a 0.5 m patch of the wall, seen along its ray with range and bearing noise.
    const Eigen::Vector3d p = -d_true * n_true + uni(rng) * t1 + uni(rng) * t2;
    const double range = p.norm();
    const Eigen::Vector3d ray = p / range;
    const Eigen::Vector3d b1 = ray.unitOrthogonal(), b2 = ray.cross(b1);
    const double sd = noise.settings().range_stddev_m, st = noise.settings().bearing_stddev_rad;
    const Eigen::Vector3d bearing =
        (ray + st * gauss(rng) * b1 + st * gauss(rng) * b2).normalized();
    const Eigen::Vector3d measured = (range + sd * gauss(rng)) * bearing;
    acc.add(measured, noise.sensorCovariance(measured));
  }

  const auto fit = acc.fit();
  if (!fit) {
    std::fprintf(stderr, "plane fit failed\n");
    return 1;
  }
  const vmpp::Planed& plane = fit->plane;
  const Eigen::Vector3d n = plane.normal();
  const vmpp::HessianPlane<double> h = plane.toHessian();
  const double angle_deg = std::acos(std::min(1.0, std::abs(n.dot(n_true)))) * 180.0 / kPi;
  std::printf("points            %llu (planar: %s, lambda_min %.2e m^2)\n",
              static_cast<unsigned long long>(fit->num_points), fit->planar ? "yes" : "no", fit->eigenvalues(0));
  std::printf("normal            %+.4f %+.4f %+.4f (true %+.4f %+.4f %+.4f), error %.3f deg\n", n.x(), n.y(), n.z(),
              n_true.x(), n_true.y(), n_true.z(), angle_deg);
  std::printf("offset d          %+.4f m (true %+.4f m)\n", h.distance, d_true);
  std::printf("1-sigma (a,b,delta) %.2e %.2e %.2e\n", std::sqrt(plane.covariance()(0, 0)),
              std::sqrt(plane.covariance()(1, 1)), std::sqrt(plane.covariance()(2, 2)));
  return 0;
}
