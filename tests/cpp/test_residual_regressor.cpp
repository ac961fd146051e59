// The parameter-linear forms behind the model fit (safereflex.fit_model): Dynamics::observer_regressor
// against the fused observer pass on every test model, ResidualRegressor against MomentumResidual
// (the residual is Phi theta - y, both torque modes, irregular steps, friction with an offset),
// the inertial vector and its consistency test, with_inertial_parameters against KDL's mass matrix and gravity (the KDL chain carries the
// new inertias), and the per-sample calls allocate nothing. tests/python/test_fit.py checks the
// regressor against Pinocchio too.
#include "safereflex/observers/residual_regressor.hpp"

#include <gtest/gtest.h>
#include <kdl/chaindynparam.hpp>

#include <Eigen/Geometry>
#include <random>

#include "alloc_guard.hpp"
#include "safereflex/model/inertial_parameters.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

VectorXd inside_limits(const RobotModel& m, std::mt19937& rng) {
  VectorXd q = testing::random_vector(rng, m.dof(), 1.0);
  for (int i = 0; i < m.dof(); ++i)
    if (std::isfinite(m.q_min()[i]) && std::isfinite(m.q_max()[i]))
      q[i] = 0.5 * (m.q_min()[i] + m.q_max()[i]) + 0.45 * q[i] * (m.q_max()[i] - m.q_min()[i]);
  return q;
}

TEST(ObserverRegressor, TimesTheParametersIsTheFusedPassOnEveryModel) {
  std::mt19937 rng(3);
  for (const auto& [name, model] : testing::all_test_models()) {
    SCOPED_TRACE(name);
    Dynamics dyn(model);
    const int n = model->dof();
    const VectorXd pi = inertial_parameters(*model);
    MatrixXd Y_p(n, 10 * n), Y_h(n, 10 * n);
    ObserverTerms t(n);
    for (int k = 0; k < 5; ++k) {
      const VectorXd q = inside_limits(*model, rng), qd = testing::random_vector(rng, n, 2.0);
      ASSERT_EQ(dyn.observer_regressor(q, qd, Y_p, Y_h), Status::ok);
      ASSERT_EQ(dyn.observer_terms(q, qd, t), Status::ok);
      const double scale_p = 1.0 + t.p.cwiseAbs().maxCoeff(), scale_h = 1.0 + (t.ct_qd - t.g).cwiseAbs().maxCoeff();
      EXPECT_LT((Y_p * pi - t.p).cwiseAbs().maxCoeff(), 1e-12 * scale_p);
      EXPECT_LT((Y_h * pi - (t.ct_qd - t.g)).cwiseAbs().maxCoeff(), 1e-12 * scale_h);
      // row i ignores the bodies before it (joint i moves nothing of them)
      for (int i = 1; i < n; ++i) EXPECT_EQ(Y_p.row(i).head(10 * i).cwiseAbs().maxCoeff(), 0.0);
    }
    EXPECT_EQ(dyn.observer_regressor(VectorXd::Zero(n), VectorXd::Zero(n), Y_p.leftCols(10), Y_h), Status::wrong_size);
  }
}

FrictionParameters test_friction(int n) {
  FrictionParameters f{VectorXd::LinSpaced(n, 0.1, 0.4), VectorXd::LinSpaced(n, 0.5, 0.2),
                       VectorXd::LinSpaced(n, 0.02, 0.08), VectorXd::LinSpaced(n, -0.3, 0.2)};
  return f;
}

TEST(ResidualRegressor, PhiThetaMinusYIsTheMomentumResidual) {
  for (TorqueMode mode : {TorqueMode::sampled, TorqueMode::held}) {
    const auto bare = testing::builtin("lwr3");
    const int n = bare->dof();
    const auto model = std::make_shared<const RobotModel>(bare->with_friction(test_friction(n)));
    const VectorXd K = VectorXd::Constant(n, 40.0);
    MomentumResidual obs(model, K, mode);
    ResidualRegressor reg(model, K, mode, model->friction().velocity_scale);
    const VectorXd theta = ResidualRegressor::parameters_of(*model);
    ASSERT_EQ(theta.size(), reg.parameters());
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> step(0.5e-3, 4e-3);
    auto state = [&](double t, VectorXd& q, VectorXd& qd, VectorXd& tau) {
      for (int i = 0; i < n; ++i) {
        const double w = 0.7 + 0.3 * i;
        q[i] = 0.6 * std::sin(w * t + i);
        qd[i] = 0.6 * w * std::cos(w * t + i);
        tau[i] = 5.0 * std::sin(1.3 * w * t) + 0.5 * i;  // any torque: r then holds a large tau_K
      }
    };
    VectorXd q(n), qd(n), tau(n);
    double t = 0.0;
    state(t, q, qd, tau);
    ASSERT_EQ(obs.reset(q, qd, tau), Status::ok);
    ASSERT_EQ(reg.reset(q, qd, tau), Status::ok);
    double worst = 0.0, largest = 0.0;
    for (int k = 0; k < 600; ++k) {
      const double h = step(rng);
      t += h;
      state(t, q, qd, tau);
      ASSERT_EQ(obs.update(h, q, qd, tau), Status::ok);
      testing::AllocationGuard guard;
      ASSERT_EQ(reg.update(h, q, qd, tau), Status::ok);
      ASSERT_EQ(guard.count(), 0u);
      worst = std::max(worst, (reg.Phi() * theta - reg.y() - obs.r()).cwiseAbs().maxCoeff());
      largest = std::max(largest, obs.r().cwiseAbs().maxCoeff());
    }
    EXPECT_GT(largest, 1.0);
    EXPECT_LT(worst, 1e-10 * largest);
  }
}

TEST(ResidualRegressor, RefusesBadInput) {
  const auto model = testing::builtin("lwr3");
  const int n = model->dof();
  EXPECT_THROW(ResidualRegressor(model, VectorXd::Constant(n, 0.0), TorqueMode::sampled, VectorXd::Ones(n)),
               std::invalid_argument);
  EXPECT_THROW(ResidualRegressor(model, VectorXd::Ones(n), TorqueMode::sampled, VectorXd::Ones(n - 1)),
               std::invalid_argument);
  ResidualRegressor reg(model, VectorXd::Ones(n), TorqueMode::sampled, VectorXd::Ones(n));
  EXPECT_EQ(reg.update(1e-3, VectorXd::Zero(n), VectorXd::Zero(n), VectorXd::Zero(n)), Status::not_started);
  ASSERT_EQ(reg.reset(VectorXd::Zero(n), VectorXd::Zero(n), VectorXd::Zero(n)), Status::ok);
  EXPECT_EQ(reg.update(0.0, VectorXd::Zero(n), VectorXd::Zero(n), VectorXd::Zero(n)), Status::bad_time);
  EXPECT_EQ(reg.update(1e-3, VectorXd::Zero(n), VectorXd::Zero(n), VectorXd::Zero(n - 1)), Status::wrong_size);
  VectorXd bad = VectorXd::Zero(n);
  bad[1] = NAN;
  EXPECT_EQ(reg.update(1e-3, bad, VectorXd::Zero(n), VectorXd::Zero(n)), Status::not_finite);
}

// A random real body: a box's inertia (any positive sides satisfy the triangle inequalities),
// turned, with its centre of mass off the origin.
InertialVector random_body(std::mt19937& rng) {
  const VectorXd u = testing::random_vector(rng, 7, 1.0);
  const double m = 1.0 + u[0], a = 0.2 + 0.1 * u[1], b = 0.2 + 0.1 * u[2], c = 0.2 + 0.1 * u[3];
  const Eigen::Matrix3d box = (m / 12.0 * Eigen::Vector3d(b * b + c * c, a * a + c * c, a * a + b * b)).asDiagonal();
  const Eigen::Matrix3d R = Eigen::AngleAxisd(u[4] * M_PI, Eigen::Vector3d(u[5], u[6], 1.0).normalized()).toRotationMatrix();
  return inertial_parameters(m, 0.1 * u.segment<3>(4), R * box * R.transpose());
}

TEST(InertialParameters, ARealBodyHasAPositiveMarginAndComesBack) {
  std::mt19937 rng(11);
  for (int k = 0; k < 100; ++k) {
    const InertialVector pi = random_body(rng);
    EXPECT_GT(consistency_margin(pi), 0.0);
    const RigidBodyInertia b = rigid_body_inertia(pi);
    EXPECT_LT((inertial_parameters(b.mass, b.com, b.I_com) - pi).cwiseAbs().maxCoeff(), 1e-14);
    EXPECT_NO_THROW(check_inertia("random", b.mass, b.com, b.I_com));
    // the pseudo-inertia is the mass's second moment: a point mass at c has J = m [c; 1][c; 1]^T
    const Eigen::Vector4d c1(b.com[0], b.com[1], b.com[2], 1.0);
    const InertialVector point = inertial_parameters(b.mass, b.com, Eigen::Matrix3d::Zero());
    EXPECT_LT((pseudo_inertia(point) - b.mass * c1 * c1.transpose()).cwiseAbs().maxCoeff(), 1e-14);
  }
  // a rod with more inertia about its axis than across it breaks the triangle inequality
  const InertialVector bad = inertial_parameters(1.0, Eigen::Vector3d::Zero(), Eigen::Vector3d(0.1, 0.1, 0.3).asDiagonal());
  EXPECT_LT(consistency_margin(bad), 0.0);
}

TEST(WithInertialParameters, TheKdlChainCarriesTheNewInertias) {
  std::mt19937 rng(17);
  for (const auto& [name, model] : testing::all_test_models()) {
    SCOPED_TRACE(name);
    const int n = model->dof();
    // other real bodies
    VectorXd pi(10 * n);
    for (int k = 0; k < n; ++k) pi.segment<10>(10 * k) = random_body(rng);
    const RobotModel other = model->with_inertial_parameters(pi);
    EXPECT_LT((inertial_parameters(other) - pi).cwiseAbs().maxCoeff(), 1e-12 * (1.0 + pi.cwiseAbs().maxCoeff()));
    Dynamics dyn(std::make_shared<const RobotModel>(other));
    KDL::ChainDynParam kdl(other.kdl_chain(), KDL::Vector(other.gravity()[0], other.gravity()[1], other.gravity()[2]));
    for (int s = 0; s < 3; ++s) {
      const VectorXd q = inside_limits(other, rng);
      KDL::JntArray qk(n);
      qk.data = q;
      KDL::JntSpaceInertiaMatrix M_kdl(n);
      KDL::JntArray g_kdl(n);
      ASSERT_GE(kdl.JntToMass(qk, M_kdl), 0);
      ASSERT_GE(kdl.JntToGravity(qk, g_kdl), 0);
      MatrixXd M(n, n);
      VectorXd g(n);
      ASSERT_EQ(dyn.mass_matrix(q, M), Status::ok);
      ASSERT_EQ(dyn.gravity(q, g), Status::ok);
      EXPECT_LT((M - M_kdl.data).cwiseAbs().maxCoeff(), 1e-9 * M.cwiseAbs().maxCoeff());
      EXPECT_LT((g - g_kdl.data).cwiseAbs().maxCoeff(), 1e-9 * (1.0 + g.cwiseAbs().maxCoeff()));
    }
  }
  const auto lwr3 = testing::builtin("lwr3");
  VectorXd pi = inertial_parameters(*lwr3);
  pi[4] = -1.0;  // body 0: a negative I_xx
  EXPECT_THROW(lwr3->with_inertial_parameters(pi), std::invalid_argument);
  EXPECT_THROW(lwr3->with_inertial_parameters(pi.head(10)), std::invalid_argument);
}

}  // namespace
}  // namespace safereflex
