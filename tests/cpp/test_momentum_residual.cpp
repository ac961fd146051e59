// Streaming observers: the real-time contract (no allocation, statuses) and the discrete
// filter's exact first-order response (closed-loop accuracy is tested in Python against a
// continuous reference simulation: tests/python/test_observers.py).
#include "safereflex/observers/momentum_residual.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "alloc_guard.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::VectorXd;

// An arm at rest (qd = 0) while the applied torque is g(q) + d: since pdot = 0 = tau + tau_K - g,
// the contact must be supplying tau_K = -d, and r must follow -d through K/(s + K) exactly.
TEST(MomentumResidual, ExactFirstOrderResponseAtRest) {
  auto model = testing::builtin("lwr3");
  const double K = 40.0, h = 1e-3;
  MomentumResidual obs(model, VectorXd::Constant(7, K));
  VectorXd q = VectorXd::LinSpaced(7, -0.5, 0.7), qd = VectorXd::Zero(7), g(7);
  ASSERT_EQ(obs.dynamics().gravity(q, g), Status::ok);
  const VectorXd d = VectorXd::LinSpaced(7, -2.0, 3.0);
  ASSERT_EQ(obs.reset(q, qd, g), Status::ok);
  for (int k = 1; k <= 100; ++k) {
    ASSERT_EQ(obs.update(h, q, qd, VectorXd(g + d)), Status::ok);
    const double expected = 1.0 - std::exp(-K * h * k);  // exact step response of K/(s+K)
    EXPECT_LT((obs.r() + expected * d).norm(), 1e-12 * d.norm()) << k;
  }
}

TEST(EnergySignal, ZeroAtRestWhateverTheTorque) {
  // qd = 0: the signal cannot see anything (blind spot of sigma)
  auto model = testing::builtin("lwr3");
  EnergySignal sig(model, 25.0);
  VectorXd q = VectorXd::LinSpaced(7, -0.5, 0.7), qd = VectorXd::Zero(7), tau = VectorXd::Constant(7, 5.0);
  ASSERT_EQ(sig.reset(q, qd, tau), Status::ok);
  for (int k = 0; k < 50; ++k) ASSERT_EQ(sig.update(1e-3, q, qd, tau), Status::ok);
  EXPECT_EQ(sig.sigma(), 0.0);
}

TEST(MomentumResidual, BadInputIsReportedAndStateKept) {
  auto model = testing::builtin("planar_2r");
  MomentumResidual obs(model, VectorXd::Constant(2, 25.0));
  VectorXd q = VectorXd::Zero(2), qd = VectorXd::Zero(2), tau = VectorXd::Zero(2);
  EXPECT_EQ(obs.update(1e-3, q, qd, tau), Status::not_started);
  ASSERT_EQ(obs.reset(q, qd, tau), Status::ok);
  EXPECT_EQ(obs.update(0.0, q, qd, tau), Status::bad_time);
  EXPECT_EQ(obs.update(-1e-3, q, qd, tau), Status::bad_time);
  EXPECT_EQ(obs.update(std::nan(""), q, qd, tau), Status::bad_time);
  VectorXd bad = tau;
  bad[1] = std::nan("");
  EXPECT_EQ(obs.update(1e-3, q, qd, bad), Status::not_finite);
  EXPECT_EQ(obs.update(1e-3, q, qd, VectorXd::Zero(3)), Status::wrong_size);
  EXPECT_EQ(obs.r(), VectorXd::Zero(2));
  EXPECT_THROW(MomentumResidual(model, VectorXd::Constant(2, -1.0)), std::invalid_argument);
  EXPECT_THROW(MomentumResidual(model, VectorXd::Constant(3, 1.0)), std::invalid_argument);
  EXPECT_THROW(EnergySignal(model, 0.0), std::invalid_argument);
}

TEST(MomentumResidual, UpdatesDoNotAllocate) {
  for (const auto& [name, model] : testing::all_test_models()) {
    const int n = model->dof();
    MomentumResidual obs(model, VectorXd::Constant(n, 25.0), TorqueMode::sampled);
    EnergySignal sig(model, 25.0);
    std::mt19937 rng(3);
    VectorXd q = testing::random_vector(rng, n, 1.0), qd = testing::random_vector(rng, n, 1.0);
    VectorXd tau = testing::random_vector(rng, n, 5.0);
    ASSERT_EQ(obs.reset(q, qd, tau), Status::ok);
    ASSERT_EQ(sig.reset(q, qd, tau), Status::ok);
    testing::AllocationGuard guard;
    for (int k = 0; k < 10000; ++k) {
      q += 1e-3 * qd;
      (void)obs.update(1e-3, q, qd, tau);
      (void)sig.update(1e-3, q, qd, tau);
    }
    EXPECT_EQ(guard.count(), 0u) << name;
    EXPECT_TRUE(obs.r().allFinite());
  }
}

}  // namespace
}  // namespace safereflex
