// Plane (DESIGN §3): geometry, re-anchoring, main-axis change and Hessian form, with every Jacobian
// checked against central differences.
#include <catch2/catch.hpp>

#include <vmpp/core/plane.hpp>

#include "support/test_support.hpp"

using vmpp::Axis;
using vmpp::Planed;
using vmpp_test::numericJacobian;
using vmpp_test::relativeError;

namespace {

constexpr Axis kAxes[3] = {Axis::X, Axis::Y, Axis::Z};

/// A random plane for main axis k with moderate slopes, anchored near `centre`.
Planed randomPlane(std::mt19937_64& rng, Axis k, const Eigen::Vector3d& centre) {
  const Eigen::Vector3d params(vmpp_test::uniform(rng, -0.8, 0.8), vmpp_test::uniform(rng, -0.8, 0.8),
                               vmpp_test::uniform(rng, -0.3, 0.3));
  return Planed(k, centre + vmpp_test::gaussVec(rng), params, vmpp_test::randomSpd<3>(rng, 1e-6, 1e-3));
}

}  // namespace

TEST_CASE("plane geometry: normal, signed distance and Hessian form agree", "[plane]") {
  auto rng = vmpp_test::makeRng(21);
  for (Axis k : kAxes) {
    for (int trial = 0; trial < 50; ++trial) {
      const Planed pl = randomPlane(rng, k, Eigen::Vector3d(10, -20, 3));
      const Eigen::Vector3d n = pl.normal();
      CHECK(n.norm() == Approx(1.0).epsilon(1e-14));
      CHECK(n(static_cast<int>(k)) > 0.0);
      // The anchor-relative point p' = -δ/‖Ω‖·n̂ lies on the plane.
      const Eigen::Vector3d on = pl.anchor() - pl.delta() / pl.omega().norm() * n;
      CHECK(std::abs(pl.signedDistance(on)) < 1e-12);
      const Eigen::Vector3d q = on + 0.37 * n + 2.0 * n.unitOrthogonal();
      CHECK(pl.signedDistance(q) == Approx(0.37).epsilon(1e-12));
      const auto h = pl.toHessian();
      CHECK(h.normal.dot(q) + h.distance == Approx(0.37).epsilon(1e-11));
    }
  }
}

TEST_CASE("re-anchoring is exact and its Jacobian matches numeric differentiation", "[plane][jacobian]") {
  auto rng = vmpp_test::makeRng(22);
  for (Axis k : kAxes) {
    for (int trial = 0; trial < 20; ++trial) {
      const Planed pl = randomPlane(rng, k, Eigen::Vector3d(1, 2, 3));
      const Eigen::Vector3d c2 = pl.anchor() + 3.0 * vmpp_test::gaussVec(rng);
      Eigen::Matrix3d J;
      const Planed p2 = pl.reanchored(c2, &J);
      CHECK(p2.anchor() == c2);
      for (int i = 0; i < 5; ++i) {
        const Eigen::Vector3d q = c2 + 5.0 * vmpp_test::gaussVec(rng);
        CHECK(p2.signedDistance(q) == Approx(pl.signedDistance(q)).margin(1e-12));
      }
      const auto f = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
        return Planed(k, pl.anchor(), x, Eigen::Matrix3d::Zero()).reanchored(c2).params();
      };
      const Eigen::MatrixXd Jn = numericJacobian(f, pl.params());
      CHECK(relativeError(J, Jn) < 1e-6);
      CHECK(relativeError(p2.covariance(), J * pl.covariance() * J.transpose()) < 1e-14);
    }
  }
}

TEST_CASE("main-axis change keeps the plane and its Jacobian matches numeric differentiation", "[plane][jacobian]") {
  auto rng = vmpp_test::makeRng(23);
  for (Axis k : kAxes) {
    for (Axis k2 : kAxes) {
      for (int trial = 0; trial < 20; ++trial) {
        Planed pl = randomPlane(rng, k, Eigen::Vector3d(-4, 0, 7));
        Eigen::Matrix3d J;
        const auto p2 = pl.withMainAxis(k2, &J);
        const double comp = std::abs(pl.normal()(static_cast<int>(k2)));
        if (comp < 0.1) {
          CHECK_FALSE(p2.has_value());
          continue;
        }
        REQUIRE(p2.has_value());
        CHECK(p2->mainAxis() == k2);
        // Same plane; the normal flips when its new main-axis component was negative (the 3-DOF
        // form always has a positive main-axis component).
        const double sign = pl.normal()(static_cast<int>(k2)) < 0.0 ? -1.0 : 1.0;
        CHECK(relativeError(p2->normal(), sign * pl.normal()) < 1e-14);
        for (int i = 0; i < 5; ++i) {
          const Eigen::Vector3d q = pl.anchor() + 3.0 * vmpp_test::gaussVec(rng);
          CHECK(p2->signedDistance(q) == Approx(sign * pl.signedDistance(q)).margin(1e-12));
        }
        const auto f = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
          return Planed(k, pl.anchor(), x, Eigen::Matrix3d::Zero()).withMainAxis(k2)->params();
        };
        const Eigen::MatrixXd Jn = numericJacobian(f, pl.params());
        CHECK(relativeError(J, Jn) < 1e-6);
        CHECK(relativeError(p2->covariance(), J * pl.covariance() * J.transpose()) < 1e-14);
        // And back again.
        const auto back = p2->withMainAxis(k);
        REQUIRE(back.has_value());
        CHECK(relativeError(back->params(), pl.params()) < 1e-12);
        CHECK(relativeError(back->covariance(), pl.covariance()) < 1e-10);
      }
    }
  }
  // A plane whose normal lies in the xy-plane cannot be written for main axis z.
  const Planed wall(Axis::X, Eigen::Vector3d::Zero(), Eigen::Vector3d(0.5, 0.0, 0.0), Eigen::Matrix3d::Identity());
  CHECK_FALSE(wall.withMainAxis(Axis::Z).has_value());
}

TEST_CASE("Hessian form round trip and Jacobians match numeric differentiation", "[plane][jacobian]") {
  auto rng = vmpp_test::makeRng(24);
  for (Axis k : kAxes) {
    for (int trial = 0; trial < 20; ++trial) {
      const Planed pl = randomPlane(rng, k, Eigen::Vector3d(50, 60, -70));
      Eigen::Matrix<double, 4, 3> J;
      Eigen::Matrix4d cov_h;
      const auto h = pl.toHessian(&J, &cov_h);
      const auto f = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
        const auto hh = Planed(k, pl.anchor(), x, Eigen::Matrix3d::Zero()).toHessian();
        Eigen::VectorXd out(4);
        out << hh.normal, hh.distance;
        return out;
      };
      CHECK(relativeError(J, numericJacobian(f, pl.params())) < 1e-6);
      CHECK(relativeError(cov_h, J * pl.covariance() * J.transpose()) < 1e-14);

      // fromHessian at the same anchor and axis gives the plane back, covariance included.
      const auto back = Planed::fromHessian(h.normal, h.distance, pl.anchor(), &cov_h, k);
      REQUIRE(back.has_value());
      CHECK(relativeError(back->params(), pl.params()) < 1e-10);
      CHECK(relativeError(back->covariance(), pl.covariance()) < 1e-8);

      // fromHessian's own Jacobian, over unnormalised (n, d), against numeric differentiation.
      const Eigen::Vector3d c2 = pl.anchor() + vmpp_test::gaussVec(rng);
      Eigen::Vector4d x0;
      x0 << 1.7 * h.normal, 1.7 * h.distance;
      const auto g = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
        return Planed::fromHessian(x.head<3>(), x(3), c2, nullptr, k)->params();
      };
      const Eigen::MatrixXd Jg = numericJacobian(g, x0);
      const Eigen::Matrix4d C = vmpp_test::randomSpd<4>(rng, 1e-6, 1e-4);
      const Eigen::Matrix4d Cs = C;
      const auto moved = Planed::fromHessian(x0.head<3>(), x0(3), c2, &Cs, k);
      REQUIRE(moved.has_value());
      CHECK(relativeError(moved->covariance(), Jg * C * Jg.transpose()) < 1e-6);
    }
  }
  CHECK_FALSE(Planed::fromHessian(Eigen::Vector3d(std::nan(""), 0, 1), 0.0, Eigen::Vector3d::Zero()).has_value());
  CHECK_FALSE(Planed::fromHessian(Eigen::Vector3d::Zero(), 1.0, Eigen::Vector3d::Zero()).has_value());
}

TEST_CASE("float planes agree with double planes", "[plane][float]") {
  auto rng = vmpp_test::makeRng(25);
  for (Axis k : kAxes) {
    const Planed pd = randomPlane(rng, k, Eigen::Vector3d(3, 4, 5));
    const vmpp::Planef pf = pd.cast<float>();
    const Eigen::Vector3d q = pd.anchor() + vmpp_test::gaussVec(rng);
    CHECK(pf.signedDistance(q.cast<float>()) == Approx(pd.signedDistance(q)).margin(1e-5));
    const auto pf2 = pf.reanchored(Eigen::Vector3f(1, 1, 1));
    const auto pd2 = pd.reanchored(Eigen::Vector3d(1, 1, 1));
    CHECK(relativeError(pf2.params(), pd2.params()) < 1e-5);
    const auto pf3 = pf.withMainAxis(Axis::Z);
    const auto pd3 = pd.withMainAxis(Axis::Z);
    REQUIRE(pf3.has_value() == pd3.has_value());
    if (pd3) CHECK(relativeError(pf3->params(), pd3->params()) < 1e-5);
  }
}

TEST_CASE("signed-distance Jacobian matches numeric differentiation (not the paper's form)", "[plane][jacobian]") {
  auto rng = vmpp_test::makeRng(26);
  int eligible = 0, paper_wrong = 0;
  for (Axis k : kAxes) {
    for (int trial = 0; trial < 30; ++trial) {
      const Planed pl = randomPlane(rng, k, Eigen::Vector3d(3, -2, 1));
      const Eigen::Vector3d q = pl.anchor() + 0.8 * vmpp_test::gaussVec(rng);  // h far from 0
      const auto f = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
        Eigen::VectorXd out(1);
        out(0) = Planed(k, pl.anchor(), x, Eigen::Matrix3d::Zero()).signedDistance(q);
        return out;
      };
      const Eigen::MatrixXd Jn = numericJacobian(f, pl.params());
      const Eigen::Matrix<double, 1, 3> J = pl.signedDistanceJacobian(q);
      CHECK(relativeError(J, Jn) < 1e-6);
      CHECK(pl.signedDistanceVariance(q) == Approx((J * pl.covariance() * J.transpose())(0, 0)).epsilon(1e-12));
      // The paper's printed form x(1 − h/‖Ω‖²)/‖Ω‖ differs once h is not small.
      const auto idx = vmpp::uvwIndices(k);
      const double norm = pl.omega().norm(), h = pl.signedDistance(q);
      const Eigen::Vector3d d = q - pl.anchor();
      const double paper_a = d(idx[0]) * (1.0 - h / (norm * norm)) / norm;
      if (std::abs(h) > 0.3) {
        ++eligible;
        paper_wrong += std::abs(paper_a - Jn(0, 0)) > 1e-3 * std::abs(Jn(0, 0));
      }
    }
  }
  INFO(paper_wrong << " of " << eligible << " points with |h| > 0.3 m expose the paper's form");
  CHECK(eligible > 20);
  CHECK(paper_wrong > eligible * 3 / 4);
}
