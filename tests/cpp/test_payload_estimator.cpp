// PayloadEstimator against the loaded model's own gravity (RobotModel::with_payload, whose M and
// g test_dynamics checks against KDL and a rigid body's closed forms; tests/python/test_payload.py
// checks both against Pinocchio): exact still poses give the payload exactly, noisy ones within
// their reported uncertainty, one pose is refused, and the per-sample calls allocate nothing.
#include "safereflex/dynamics/payload_estimator.hpp"

#include <gtest/gtest.h>

#include <random>

#include "alloc_guard.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::VectorXd;

std::shared_ptr<const RobotModel> panda() {
  return std::make_shared<const RobotModel>(
      RobotModel::from_urdf(testing::robot_urdf("panda"), "panda_link0", "panda_link8"));
}

VectorXd random_pose(const RobotModel& m, std::mt19937& rng) {
  VectorXd q = testing::random_vector(rng, m.dof(), 1.0);
  for (int i = 0; i < m.dof(); ++i) q[i] = 0.5 * (m.q_min()[i] + m.q_max()[i]) + 0.4 * q[i] * (m.q_max()[i] - m.q_min()[i]);
  return q;
}

// The still torques of the arm carrying the test payload at `poses` random poses.
struct StillLog {
  std::vector<VectorXd> q, tau;
};
StillLog still_log(const std::shared_ptr<const RobotModel>& bare, int poses, int per_pose, double torque_noise, unsigned seed) {
  const auto loaded = std::make_shared<const RobotModel>(testing::with_test_payload(*bare));
  Dynamics dyn(loaded);
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  StillLog log;
  for (int k = 0; k < poses; ++k) {
    const VectorXd q = random_pose(*bare, rng);
    VectorXd g(bare->dof());
    EXPECT_EQ(dyn.gravity(q, g), Status::ok);
    for (int s = 0; s < per_pose; ++s) {
      VectorXd tau = g;
      for (int j = 0; j < tau.size(); ++j) tau[j] += torque_noise * noise(rng);
      log.q.push_back(q);
      log.tau.push_back(tau);
    }
  }
  return log;
}

// Every sample of the log into est, then its estimate.
PayloadEstimate estimate_from(PayloadEstimator& est, const StillLog& log) {
  for (std::size_t k = 0; k < log.q.size(); ++k) EXPECT_EQ(est.add_still(log.q[k], log.tau[k]), Status::ok);
  PayloadEstimate out;
  EXPECT_EQ(est.estimate(out), Status::ok);
  return out;
}

TEST(PayloadEstimator, ExactStillPosesGiveThePayloadExactly) {
  for (const auto& bare : {panda(), testing::builtin("lwr3")}) {
    PayloadEstimator est(bare);
    const PayloadEstimate out = estimate_from(est, still_log(bare, 6, 1, 0.0, 1));
    ASSERT_TRUE(out.valid) << bare->name() << " condition " << out.condition;
    EXPECT_NEAR(out.mass, testing::kTestPayloadMass, 1e-9 * testing::kTestPayloadMass) << bare->name();
    EXPECT_LT((out.com - testing::test_payload_com()).norm(), 1e-9) << bare->name();
    EXPECT_LT(out.rms, 1e-6);  // |y|^2 - 2 theta.A'y + theta'A'A theta: cancellation leaves ~1e-7 N m
    EXPECT_EQ(out.samples, 6);
  }
}

TEST(PayloadEstimator, NoisyPosesLandWithinTheirReportedUncertainty) {
  // 20 poses held for 50 samples each, 0.05 N m of torque noise per joint and sample
  const auto bare = panda();
  PayloadEstimator est(bare);
  const PayloadEstimate out = estimate_from(est, still_log(bare, 20, 50, 0.05, 2));
  ASSERT_TRUE(out.valid);
  const double dm = out.mass - testing::kTestPayloadMass;
  const Eigen::Vector3d dc = out.com - testing::test_payload_com();
  std::printf("mass %.4f kg (error %.2e, std %.2e), com error %.2e m (std %.1e %.1e %.1e), rms %.3f N m\n", out.mass, dm,
              out.mass_std, dc.norm(), out.com_std[0], out.com_std[1], out.com_std[2], out.rms);
  EXPECT_LT(std::abs(dm), 0.02 * testing::kTestPayloadMass);  // issue 16: 2 % in mass
  EXPECT_LT(dc.norm(), 5e-3);                                   // and 5 mm in the centre of mass
  EXPECT_LT(std::abs(dm), 4.0 * out.mass_std);
  for (int a = 0; a < 3; ++a) EXPECT_LT(std::abs(dc[a]), 4.0 * out.com_std[a]) << a;
  EXPECT_NEAR(out.rms, 0.05, 0.005);  // what is left is the noise
}

TEST(PayloadEstimator, OnePoseDoesNotFixTheCentreOfMassAlongGravity) {
  const auto bare = panda();
  PayloadEstimator est(bare);
  PayloadEstimate out = estimate_from(est, still_log(bare, 1, 3, 0.0, 3));
  EXPECT_FALSE(out.valid);
  EXPECT_GT(out.condition, 1e10);
  EXPECT_EQ(out.samples, 3);
  est.reset();
  ASSERT_EQ(est.estimate(out), Status::ok);
  EXPECT_FALSE(out.valid);
  EXPECT_EQ(out.samples, 0);
}

TEST(PayloadEstimator, SamplesAndEstimatesAllocateNothingAndBadInputIsReported) {
  const auto bare = panda();
  PayloadEstimator est(bare);
  const StillLog log = still_log(bare, 5, 1, 0.0, 4);
  PayloadEstimate out;
  {
    testing::AllocationGuard guard;
    for (std::size_t k = 0; k < log.q.size(); ++k) ASSERT_EQ(est.add_still(log.q[k], log.tau[k]), Status::ok);
    ASSERT_EQ(est.estimate(out), Status::ok);
    est.reset();
    EXPECT_EQ(guard.count(), 0u);
  }
  EXPECT_EQ(est.add_still(VectorXd::Zero(6), VectorXd::Zero(7)), Status::wrong_size);
  VectorXd bad = log.q[0];
  bad[2] = NAN;
  EXPECT_EQ(est.add_still(bad, log.tau[0]), Status::not_finite);
  ASSERT_EQ(est.estimate(out), Status::ok);
  EXPECT_EQ(out.samples, 0);  // refused samples are not counted
}

}  // namespace
}  // namespace safereflex
