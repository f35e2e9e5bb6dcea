// so3Exp and so3RightJacobian against Eigen's AngleAxis and numeric differentiation.
#include <catch2/catch.hpp>

#include <vmpp/core/so3.hpp>

#include "support/test_support.hpp"

TEST_CASE("so3Exp is Rodrigues and the right Jacobian matches numeric differentiation", "[so3][jacobian]") {
  auto rng = vmpp_test::makeRng(131);
  for (int trial = 0; trial < 50; ++trial) {
    const double scale = trial < 5 ? 1e-8 : 1.0;  // also the small-angle branch
    const Eigen::Vector3d w = scale * vmpp_test::uniform(rng, 0.0, 2.5) * vmpp_test::unitVec(rng);
    const Eigen::Matrix3d R = vmpp::so3Exp<double>(w);
    CHECK((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-12);
    if (w.norm() > 1e-6) CHECK((R - Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix()).norm() < 1e-12);
    // Log(Exp(w)ᵀ Exp(w + δ)) ≈ J_r(w) δ.
    const auto f = [&](const Eigen::VectorXd& d) -> Eigen::VectorXd {
      const Eigen::AngleAxisd aa(R.transpose() * vmpp::so3Exp<double>(Eigen::Vector3d(w + d)));
      return aa.angle() * aa.axis();
    };
    const Eigen::MatrixXd Jn = vmpp_test::numericJacobian(f, Eigen::VectorXd::Zero(3), 1e-7);
    CHECK(vmpp_test::relativeError(vmpp::so3RightJacobian<double>(w), Jn) < 1e-6);
  }
  CHECK(vmpp::so3Exp<float>(Eigen::Vector3f(0.1f, 0.2f, 0.3f)).isApprox(
      vmpp::so3Exp<double>(Eigen::Vector3d(0.1, 0.2, 0.3)).cast<float>(), 1e-6f));
}
