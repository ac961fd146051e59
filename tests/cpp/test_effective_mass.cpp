// EffectiveMass against its definition computed another way (M^-1 explicitly, the point Jacobian
// by finite differences of point_position) and against the impulse response of the plant: an
// impulse u P at the point changes the point's speed along u by P / m_R; allocation-free.
#include "safereflex/safety/effective_mass.hpp"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include <cmath>
#include <limits>

#include "alloc_guard.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::Vector3d;
using Eigen::VectorXd;

TEST(EffectiveMass, IsTheInverseOfTheProjectedInverseMassMatrix) {
  for (const auto& [name, model] : testing::all_test_models()) {
    SCOPED_TRACE(name);
    const int n = model->dof();
    EffectiveMass em(model);
    Dynamics dyn(model);
    double worst = 0.0;
    for (int trial = 0; trial < 5; ++trial) {
      const VectorXd q = VectorXd::LinSpaced(n, 0.1 + 0.2 * trial, -0.4 + 0.1 * trial);
      const int body = n - 1 - trial % n;
      const Vector3d point(0.02 * trial, -0.03, 0.05), u = Vector3d(1.0, 0.3 * trial - 0.5, 0.7).normalized();
      double m_R = 0.0;
      {
        testing::AllocationGuard guard;
        ASSERT_EQ(em.compute(q, body, point, 3.0 * u, m_R), Status::ok);
        EXPECT_EQ(guard.count(), 0u);
      }
      // the other way: the Jacobian by central differences of the point's position, M^-1 explicit
      Eigen::MatrixXd M(n, n), Jp(3, n);
      ASSERT_EQ(dyn.mass_matrix(q, M), Status::ok);
      for (int j = 0; j < n; ++j) {
        VectorXd qp = q, qm = q;
        qp[j] += 1e-6, qm[j] -= 1e-6;
        Vector3d a, b;
        ASSERT_EQ(dyn.point_position(qp, body, point, a), Status::ok);
        ASSERT_EQ(dyn.point_position(qm, body, point, b), Status::ok);
        Jp.col(j) = (a - b) / 2e-6;
      }
      const VectorXd v = Jp.transpose() * u;
      const double expected = 1.0 / (v.transpose() * M.inverse() * v);
      worst = std::max(worst, std::abs(m_R - expected) / expected);
    }
    EXPECT_LT(worst, 1e-7);
  }
}

TEST(EffectiveMass, IsTheMassAnImpulseAtThePointFeels) {
  // M dqd = J_p^T u P: the point's speed along u changes by u^T J_p dqd = P / m_R
  const auto model = testing::builtin("lwr3");
  EffectiveMass em(model);
  Dynamics dyn(model);
  const VectorXd q = (VectorXd(7) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  const Vector3d point(0.0, 0.0, 0.1), u = Vector3d(0.2, -1.0, 0.4).normalized();
  double m_R = 0.0;
  ASSERT_EQ(em.compute(q, 4, point, u, m_R), Status::ok);
  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, 7);
  ASSERT_EQ(dyn.point_jacobian(q, 4, point, J), Status::ok);
  // an impulse of 1 N s: dqd = M^-1 J_p^T u (forward dynamics of that torque plus g, which holds gravity)
  VectorXd g(7), dqd(7);
  ASSERT_EQ(dyn.gravity(q, g), Status::ok);
  const VectorXd tau = J.bottomRows<3>().transpose() * u + g;
  ASSERT_EQ(dyn.forward_dynamics(q, VectorXd::Zero(7), tau, dqd), Status::ok);
  const double dv = u.dot(J.bottomRows<3>() * dqd);
  std::printf("lwr3 link 5: m_R %.4f kg, impulse response 1 / dv %.4f kg\n", m_R, 1.0 / dv);
  EXPECT_NEAR(1.0 / dv, m_R, 1e-9 * m_R);
}

TEST(EffectiveMass, ThePayloadAddsAndBadInputIsRefused) {
  const auto model = testing::builtin("lwr3");
  EffectiveMass em(model);
  const VectorXd q = VectorXd::Constant(7, 0.4);
  const Vector3d u(0.0, 0.0, -1.0);
  double bare = 0.0, loaded = 0.0, m = 0.0;
  ASSERT_EQ(em.compute(q, 6, Vector3d::Zero(), u, bare), Status::ok);
  ASSERT_EQ(em.set_payload({2.0, Vector3d(0.0, 0.0, 0.05), Eigen::Matrix3d::Zero()}), Status::ok);
  ASSERT_EQ(em.compute(q, 6, Vector3d::Zero(), u, loaded), Status::ok);
  EXPECT_GT(loaded, bare + 1.0);  // a 2 kg load near the flange
  EXPECT_EQ(em.compute(q, 6, Vector3d::Zero(), Vector3d::Zero(), m), Status::bad_value);
  EXPECT_EQ(em.compute(q, 7, Vector3d::Zero(), u, m), Status::wrong_size);
  EXPECT_EQ(em.compute(VectorXd::Constant(7, NAN), 6, Vector3d::Zero(), u, m), Status::not_finite);
  // a point on the first link along the first joint's axis cannot move: +inf
  ASSERT_EQ(em.compute(q, 0, Vector3d::Zero(), Vector3d(0.0, 0.0, 1.0), m), Status::ok);
  EXPECT_TRUE(std::isinf(m));
}

}  // namespace
}  // namespace safereflex
