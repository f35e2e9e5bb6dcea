// PosePrior (examples/odometry/gauss_newton_aligner.hpp): its residual Jacobian and normal-equation
// terms against central differences, and alignToMap with a prior on a map that constrains only
// three of the six degrees of freedom (a floor): the map decides height, roll and pitch, the prior
// the rest, and the posterior covariance of the free directions is the prior's.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <vmpp/core/so3.hpp>

#include "examples/random_pose.hpp"
#include "odometry/gauss_newton_aligner.hpp"

namespace pose_prior_test {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

/// The aligners' perturbation: R·Exp(δθ), t + δt.
Eigen::Isometry3d perturbed(const Eigen::Isometry3d& T, const Vec6& d) {
  Eigen::Isometry3d out = T;
  out.linear() = T.linear() * vmpp::so3Exp<double>(d.head<3>());
  out.translation() += d.tail<3>();
  return out;
}

Vec6 priorResidual(const vmpp_examples::PosePrior& p, const Eigen::Isometry3d& T) {
  Vec6 r;
  r.head<3>() = vmpp_examples::so3Log(p.T_world_body.linear().transpose() * T.linear());
  r.tail<3>() = T.translation() - p.T_world_body.translation();
  return r;
}

using vmpp_test::randomPose;

/// A floor z = 0 sampled every 0.1 m over (2n × 0.1 m)² around the origin, seen from T_world_body.
std::vector<Eigen::Vector3d> floorSeenFrom(const Eigen::Isometry3d& T_world_body, int n) {
  std::vector<Eigen::Vector3d> out;
  for (int i = -n; i < n; ++i)
    for (int j = -n; j < n; ++j)
      out.push_back(T_world_body.inverse() * Eigen::Vector3d(0.1 * i + 0.05, 0.1 * j + 0.05, 0.0));
  return out;
}

}  // namespace pose_prior_test

TEST_CASE("PosePrior: residual Jacobian and normal-equation terms against central differences", "[pose_prior]") {
  using namespace pose_prior_test;
  std::mt19937 rng(5);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int trial = 0; trial < 30; ++trial) {
    // Deviations up to 2.5 rad, where J_r⁻¹ is far from the identity.
    vmpp_examples::PosePrior p;
    p.T_world_body = randomPose(rng, 3.0, 10.0);
    const Eigen::Isometry3d T = p.T_world_body * randomPose(rng, 2.5, 2.0);
    Mat6 A;
    for (int i = 0; i < 36; ++i) A(i / 6, i % 6) = n01(rng);
    p.information = A * A.transpose() + 0.1 * Mat6::Identity();

    Mat6 H = Mat6::Zero();
    Vec6 g = Vec6::Zero();
    p.addTo(T, H, g);

    // Numeric ∂r/∂δ, then H = JᵀΩJ and g = JᵀΩr; g is also the gradient of ½rᵀΩr.
    const double h = 1e-6;
    Mat6 J_num;
    Vec6 grad_num;
    const auto cost = [&](const Eigen::Isometry3d& X) {
      const Vec6 r = priorResidual(p, X);
      return 0.5 * r.dot(p.information * r);
    };
    for (int k = 0; k < 6; ++k) {
      Vec6 d = Vec6::Zero();
      d(k) = h;
      J_num.col(k) = (priorResidual(p, perturbed(T, d)) - priorResidual(p, perturbed(T, -d))) / (2 * h);
      grad_num(k) = (cost(perturbed(T, d)) - cost(perturbed(T, -d))) / (2 * h);
    }
    const Vec6 r = priorResidual(p, T);
    const Mat6 H_num = J_num.transpose() * p.information * J_num;
    INFO("trial " << trial << ", deviation " << r.head<3>().norm() << " rad");
    CHECK((H - H_num).cwiseAbs().maxCoeff() < 1e-6 * H_num.cwiseAbs().maxCoeff());
    CHECK((g - J_num.transpose() * p.information * r).norm() < 1e-6 * g.norm());
    CHECK((g - grad_num).norm() < 1e-5 * g.norm());
  }

  // fromSigmas: diagonal information; a zero sigma leaves its block out.
  const auto both = vmpp_examples::PosePrior::fromSigmas(Eigen::Isometry3d::Identity(), 0.02, 0.5);
  CHECK(both.information.diagonal().head<3>().isApproxToConstant(1.0 / (0.02 * 0.02)));
  CHECK(both.information.diagonal().tail<3>().isApproxToConstant(1.0 / (0.5 * 0.5)));
  CHECK((both.information - Mat6(both.information.diagonal().asDiagonal())).isZero());
  const auto rot_only = vmpp_examples::PosePrior::fromSigmas(Eigen::Isometry3d::Identity(), 0.02, 0.0);
  CHECK(rot_only.information.bottomRightCorner<3, 3>().isZero());
  CHECK(rot_only.information.topLeftCorner<3, 3>().diagonal().isApproxToConstant(2500.0));
}

// A floor constrains height, roll and pitch; x, y and the turn about the vertical are free. With a
// prior whose centre fits the floor, that centre is the minimum of the whole cost (every residual
// and the prior are zero there), so from one start two priors whose centres differ only in the free
// directions must each be reached exactly: the map has set the constrained directions, the prior the
// free ones. Without a prior the free directions have no information: the step solves a singular H.
TEST_CASE("alignToMap with a PosePrior: the map sets what it constrains, the prior the rest", "[pose_prior]") {
  using namespace pose_prior_test;
  const vmpp::PointNoiseModeld noise;
  vmpp::VoxelMapd map;
  map.insert(floorSeenFrom(Eigen::Isometry3d::Identity(), 40), Eigen::Isometry3d::Identity(), noise);  // 8 m
  const vmpp::PointToPlaneMatcher<double> matcher(map);

  Eigen::Isometry3d T_true = Eigen::Isometry3d::Identity();
  T_true.linear() = vmpp::so3Exp<double>(Eigen::Vector3d(0.05, -0.03, 0.4));
  T_true.translation() = Eigen::Vector3d(0.3, -0.2, 1.5);
  const std::vector<Eigen::Vector3d> scan = floorSeenFrom(T_true, 25);  // 5 m: inside the map at every pose here

  // A move in the free directions: about the world vertical and along the floor.
  const auto freeMove = [](double yaw, double dx, double dy) {
    Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
    M.linear() = vmpp::so3Exp<double>(Eigen::Vector3d(0, 0, yaw));
    M.translation() = Eigen::Vector3d(dx, dy, 0);
    return M;
  };
  // The start: off in every direction (2° and 5 cm in the constrained ones).
  Eigen::Isometry3d T_start = freeMove(0.02, 0.05, -0.03) * T_true;
  T_start.linear() = T_start.linear() * vmpp::so3Exp<double>(Eigen::Vector3d(0.03, -0.02, 0.0));
  T_start.translation().z() += 0.05;

  vmpp_examples::AlignSettings s;
  const Eigen::Isometry3d moves[] = {freeMove(0.0, 0.0, 0.0), freeMove(0.05, 0.2, -0.1), freeMove(-0.03, -0.15, 0.25)};
  for (const Eigen::Isometry3d& M : moves) {
    const Eigen::Isometry3d T_center = M * T_true;  // on the floor: zero residuals there
    const auto prior = vmpp_examples::PosePrior::fromSigmas(T_center, 0.05, 0.1);
    vmpp_examples::AlignWorkspace workspace;
    const auto res = vmpp_examples::alignToMap(matcher, scan, noise, T_start, s, workspace, &prior);
    INFO("centre moved " << M.translation().transpose() << " m");
    CHECK(res.converged);
    CHECK(res.residuals == scan.size());
    CHECK((res.T_world_body.translation() - T_center.translation()).norm() < 1e-6);
    CHECK(Eigen::AngleAxisd(res.T_world_body.linear().transpose() * T_center.linear()).angle() < 1e-6);
    // The posterior: along the floor the information is the prior's alone (the translation rows
    // of H are zero there), so those variances are the prior's; the height is the map's, far tighter.
    CHECK(res.covariance(3, 3) == Approx(0.01).epsilon(1e-9));
    CHECK(res.covariance(4, 4) == Approx(0.01).epsilon(1e-9));
    CHECK(res.covariance(5, 5) < 1e-4 * 0.01);
    // relative_min_information is the map's: a floor leaves three directions without any.
    CHECK(res.relative_min_information < 1e-12);
    // Measured in the prior's information: three directions with none from the points (the
    // prior holds them), three where 2500 floor points outweigh it by far.
    const Vec6 ratio = res.points_over_prior_information;
    INFO("points / prior information " << ratio.transpose());
    CHECK(ratio.head<3>().cwiseAbs().maxCoeff() < 1e-9);
    CHECK(ratio(3) > 100.0);
  }
}

// Where the map constrains every direction, the prior hardly moves the result: three walls at
// right angles (a room's corner), the prior's centre 2 cm and 1° off the truth with 1σ 2 cm and
// 1.1° (LidarOdometry's default at 10 Hz): the pose ends within 0.1 mm and 0.001° of the truth.
TEST_CASE("alignToMap with a PosePrior: a map that constrains everything outweighs the prior", "[pose_prior]") {
  using namespace pose_prior_test;
  const vmpp::PointNoiseModeld noise;
  std::vector<Eigen::Vector3d> corner;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) {
      const double a = 0.1 * i + 0.05, b = 0.1 * j + 0.05;
      corner.emplace_back(a, b, 0.0);
      corner.emplace_back(a, 0.0, b);
      corner.emplace_back(0.0, a, b);
    }
  vmpp::VoxelMapd map;
  map.insert(corner, Eigen::Isometry3d::Identity(), noise);
  const vmpp::PointToPlaneMatcher<double> matcher(map);
  Eigen::Isometry3d T_true = Eigen::Isometry3d::Identity();
  T_true.linear() = vmpp::so3Exp<double>(Eigen::Vector3d(0.02, 0.01, -0.3));
  T_true.translation() = Eigen::Vector3d(1.5, 1.2, 1.0);
  std::vector<Eigen::Vector3d> scan;
  for (const Eigen::Vector3d& p : corner) scan.push_back(T_true.inverse() * p);

  Eigen::Isometry3d T_center = T_true;
  T_center.linear() = T_true.linear() * vmpp::so3Exp<double>(Eigen::Vector3d(0.0, 0.0175, 0.0));
  T_center.translation() += Eigen::Vector3d(0.02, 0.0, 0.0);
  const auto prior = vmpp_examples::PosePrior::fromSigmas(T_center, 0.02, 0.02);
  vmpp_examples::AlignSettings s;
  vmpp_examples::AlignWorkspace workspace;
  const auto res = vmpp_examples::alignToMap(matcher, scan, noise, T_center, s, workspace, &prior);
  CHECK(res.converged);
  CHECK((res.T_world_body.translation() - T_true.translation()).norm() < 1e-4);
  CHECK(Eigen::AngleAxisd(res.T_world_body.linear().transpose() * T_true.linear()).angle() < 1e-3 * 3.14159265358979 / 180);
  CHECK(res.relative_min_information > 1e-4);
  INFO("points / prior information " << res.points_over_prior_information.transpose());
  CHECK(res.points_over_prior_information(0) > 100.0);
  // Without a prior there is nothing to measure against.
  const auto no_prior = vmpp_examples::alignToMap(matcher, scan, noise, T_center, s, workspace);
  CHECK(std::isinf(no_prior.points_over_prior_information(0)));
}

// informationOverPrior: the generalised eigenvalues of (H, Ω), which do not depend on the units or
// the frame the pose perturbation is written in.
TEST_CASE("informationOverPrior: generalised eigenvalues, invariant under a change of coordinates", "[pose_prior]") {
  using namespace pose_prior_test;
  // Diagonal: the ratios of the diagonals, ascending.
  Vec6 h, o;
  h << 4.0, 1e6, 30.0, 0.0, 5e4, 2.0;
  o << 2.0, 1e4, 3.0, 1e3, 5e4, 4.0;
  Vec6 expected;
  expected << 0.0, 0.5, 1.0, 2.0, 10.0, 100.0;
  CHECK((vmpp_examples::informationOverPrior(Mat6(h.asDiagonal()), Mat6(o.asDiagonal())) - expected).norm() < 1e-9);

  std::mt19937 rng(11);
  std::normal_distribution<double> n01(0.0, 1.0);
  const auto randomMatrix = [&] {
    Mat6 A;
    for (int i = 0; i < 36; ++i) A(i / 6, i % 6) = n01(rng);
    return A;
  };
  for (int trial = 0; trial < 20; ++trial) {
    const Mat6 A = randomMatrix(), B = randomMatrix();
    const Mat6 H = A * A.transpose();                        // points: any positive semi-definite
    const Mat6 Omega = B * B.transpose() + 0.5 * Mat6::Identity();
    const Vec6 lambda = vmpp_examples::informationOverPrior(H, Omega);
    // Each λ makes H − λΩ singular: the eigenvalues of Ω⁻¹H, computed the general way.
    Eigen::EigenSolver<Mat6> general(Omega.inverse() * H, false);
    std::vector<double> ev;
    for (int i = 0; i < 6; ++i) ev.push_back(general.eigenvalues()(i).real());
    std::sort(ev.begin(), ev.end());
    for (int i = 0; i < 6; ++i) CHECK(lambda(i) == Approx(ev[i]).margin(1e-9 * (1.0 + ev[5])));
    // Radians against metres, or body against world: (SᵀHS, SᵀΩS) has the same λ.
    Mat6 S = randomMatrix() + 3.0 * Mat6::Identity();
    S.topRows<3>() *= 1e3;
    const Vec6 moved = vmpp_examples::informationOverPrior(S.transpose() * H * S, S.transpose() * Omega * S);
    CHECK((moved - lambda).norm() < 1e-7 * (1.0 + lambda.norm()));
  }
  // A prior that leaves a direction free (or one not finite) measures nothing.
  Mat6 rot_only = Mat6::Zero();
  rot_only.topLeftCorner<3, 3>() = 2500.0 * Eigen::Matrix3d::Identity();
  CHECK(std::isinf(vmpp_examples::informationOverPrior(Mat6::Identity(), rot_only)(0)));
  Mat6 bad = Mat6::Identity();
  bad(2, 2) = std::numeric_limits<double>::quiet_NaN();
  CHECK(std::isinf(vmpp_examples::informationOverPrior(bad, Mat6::Identity())(0)));
}
