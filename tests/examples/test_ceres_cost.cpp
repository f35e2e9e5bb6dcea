// The Ceres cost function's analytic Jacobian against Ceres' own numeric GradientChecker.
//
// Ceres includes glog, whose CHECK macro replaces Catch's: this file asserts with REQUIRE only.
#include <catch2/catch.hpp>

#include "ceres/point_to_plane_cost.hpp"
#include "support/test_support.hpp"

TEST_CASE("Ceres point-to-plane cost: analytic Jacobian passes ceres::GradientChecker", "[ceres][jacobian]") {
  auto rng = vmpp_test::makeRng(121);
  for (int trial = 0; trial < 30; ++trial) {
    const vmpp::Planed plane(static_cast<vmpp::Axis>(trial % 3), vmpp_test::gaussVec(rng),
                             Eigen::Vector3d(vmpp_test::uniform(rng, -0.6, 0.6), vmpp_test::uniform(rng, -0.6, 0.6), 0.1),
                             vmpp_test::randomSpd<3>(rng, 1e-7, 1e-5));
    Eigen::Isometry3d T0 = Eigen::Isometry3d::Identity();
    T0.linear() = vmpp_test::randomRotation(rng);
    T0.translation() = vmpp_test::gaussVec(rng);
    const Eigen::Vector3d p_body = 5.0 * vmpp_test::gaussVec(rng);
    vmpp_examples::PointToPlaneCost cost(plane, p_body, 4e-4 * Eigen::Matrix3d::Identity(), T0, 0.03);
    ceres::NumericDiffOptions numeric;
    const std::vector<const ceres::Manifold*>* no_manifolds = nullptr;
    ceres::GradientChecker checker(&cost, no_manifolds, numeric);
    ceres::GradientChecker::ProbeResults results;
    // Away from ξ = 0 too, where the SO(3) right Jacobian matters.
    double xi[6];
    for (double& v : xi) v = 0.2 * vmpp_test::gauss(rng);
    const double* params[1] = {xi};
    const bool ok = checker.Probe(params, 1e-6, &results);
    INFO(results.error_log);
    REQUIRE(ok);
    REQUIRE(results.maximum_relative_error < 1e-6);
  }
}
