// Detection and isolation logic: static, norm and dynamic thresholds, debouncing, hysteresis,
// isolation (15), and the real-time contract.
#include "safereflex/detection/collision_detector.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "alloc_guard.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::VectorXd;
constexpr double h = 1e-3;

struct Bench {
  CollisionDetector det;
  VectorXd zero = VectorXd::Zero(4);
  Detection d;
  explicit Bench(DetectionConfig c) : det(std::move(c), VectorXd::Constant(4, 25.0)) {}
  Detection& feed(const VectorXd& r) {
    EXPECT_EQ(det.update(h, r, zero, zero, zero, d), Status::ok);
    return d;
  }
};
DetectionConfig base() {
  DetectionConfig c;
  c.r_low = VectorXd::Constant(4, 1.0);
  return c;
}
VectorXd at(int j, double value) {
  VectorXd r = VectorXd::Zero(4);
  r[j] = value;
  return r;
}

TEST(CollisionDetector, DefaultThresholdsAreTenPercentOfTauMax) {
  auto model = testing::builtin("lwr3");
  const DetectionConfig c = DetectionConfig::from_torque_limits(*model);
  EXPECT_LT((c.r_low - 0.1 * model->tau_max()).norm(), 1e-12);
}

TEST(CollisionDetector, FlagRisesOnTheFirstSampleOverAndIsolatesTheLastJoint) {
  Bench b(base());
  EXPECT_FALSE(b.feed(at(2, 0.99)).over);
  VectorXd r = at(1, 3.0);
  r[2] = 1.5;  // joints 1 and 2 over: the contact is on link 2 (15); joint 1 is the most over
  const Detection& d = b.feed(r);
  EXPECT_TRUE(d.over && d.collision && d.rising);
  EXPECT_EQ(d.isolated_link, 2);
  EXPECT_EQ(d.joint, 1);
  EXPECT_DOUBLE_EQ(d.peak, 3.0);
  EXPECT_FALSE(b.feed(r).rising);  // rises once
}

TEST(CollisionDetector, MinSamplesRejectsASingleSampleSpike) {
  DetectionConfig c = base();
  c.min_samples = 3;
  Bench b(c);
  EXPECT_FALSE(b.feed(at(0, 50.0)).collision);  // a spike
  EXPECT_FALSE(b.feed(at(0, 0.0)).collision);
  EXPECT_FALSE(b.feed(at(0, 2.0)).collision);
  EXPECT_FALSE(b.feed(at(0, 2.0)).collision);
  EXPECT_TRUE(b.feed(at(0, 2.0)).rising);  // the third in a row
}

TEST(CollisionDetector, HysteresisKeepsTheFlagUntilEveryResidualIsLow) {
  Bench b(base());  // release at 0.5 of the threshold
  ASSERT_TRUE(b.feed(at(3, 2.0)).rising);
  EXPECT_TRUE(b.feed(at(3, 0.8)).collision);   // under the threshold, over the release level
  EXPECT_FALSE(b.d.over);
  EXPECT_TRUE(b.feed(at(0, 0.6)).collision);   // another joint still above 0.5
  EXPECT_EQ(b.d.isolated_link, 3);             // the episode's link is kept
  EXPECT_DOUBLE_EQ(b.d.peak, 2.0);             // and its peak
  EXPECT_FALSE(b.feed(at(0, 0.4)).collision);  // all below 0.5: released
  EXPECT_EQ(b.d.isolated_link, -1);
}

TEST(CollisionDetector, NormThreshold) {
  DetectionConfig c = base();
  c.r_norm_low = 1.2;
  Bench b(c);
  VectorXd r = VectorXd::Constant(4, 0.9);  // every joint under 1, norm 1.8
  EXPECT_TRUE(b.feed(r).over);
  EXPECT_EQ(b.d.isolated_link, -1);  // no single joint over: no isolation
  EXPECT_EQ(b.d.joint, 0);
}

// The dynamic part is the bound's low-pass through K/(s + K): after a torque step its value
// follows 1 - e^{-K t} exactly, and at steady state equals eps/(1-eps)|tau| + k_qd|qd| + k_qdd|qdd|.
TEST(CollisionDetector, DynamicThresholdIsTheLowPassedBound) {
  DetectionConfig c = base();
  c.model_uncertainty = 0.2;
  c.k_qd = VectorXd::Constant(4, 0.5);
  c.k_qdd = VectorXd::Constant(4, 0.1);
  CollisionDetector det(c, VectorXd::Constant(4, 25.0));
  const VectorXd tau = VectorXd::LinSpaced(4, -10, 10), qd = VectorXd::Constant(4, -2.0), qdd = VectorXd::Constant(4, 3.0);
  const VectorXd bound = 0.25 * tau.cwiseAbs() + 0.5 * qd.cwiseAbs() + 0.1 * qdd.cwiseAbs();
  Detection d;
  for (int k = 1; k <= 200; ++k) {
    ASSERT_EQ(det.update(h, VectorXd::Zero(4), qd, qdd, tau, d), Status::ok);
    const VectorXd expected = c.r_low + (1.0 - std::exp(-25.0 * h * k)) * bound;
    ASSERT_LT((det.threshold() - expected).norm(), 1e-12) << k;
  }
  det.reset();
  EXPECT_EQ(det.threshold(), c.r_low);
}

// start(): the first sample of a record is judged against r_low (no time step, dynamic part
// zero), counts towards min_samples, and starts a fresh episode whatever came before.
TEST(CollisionDetector, StartJudgesTheFirstSampleAgainstTheStaticThresholds) {
  DetectionConfig c = base();
  c.model_uncertainty = 0.5;  // a large dynamic part once time passes: |tau| = 10 adds 10 N m
  c.min_samples = 2;
  CollisionDetector det(c, VectorXd::Constant(4, 25.0));
  Detection d;
  const VectorXd tau = VectorXd::Constant(4, 10.0), z = VectorXd::Zero(4);
  ASSERT_EQ(det.update(h, at(0, 0.5), z, z, tau, d), Status::ok);
  ASSERT_GT(det.threshold()[0], 1.0);
  ASSERT_EQ(det.start(at(2, 1.5), d), Status::ok);  // restarts: threshold back to r_low
  EXPECT_EQ(det.threshold(), c.r_low);
  EXPECT_TRUE(d.over && !d.collision);  // over r_low, one sample of the two min_samples
  EXPECT_EQ(d.isolated_link, 2);
  EXPECT_DOUBLE_EQ(d.peak, 1.5);
  ASSERT_EQ(det.update(h, at(2, 1.5), z, z, z, d), Status::ok);
  EXPECT_TRUE(d.rising);  // the start sample counted: the second in a row
  // min_samples = 1: a start sample over r_low raises the flag at once
  c.min_samples = 1;
  CollisionDetector once(c, VectorXd::Constant(4, 25.0));
  ASSERT_EQ(once.start(at(1, 2.0), d), Status::ok);
  EXPECT_TRUE(d.rising && d.joint == 1);
  ASSERT_EQ(once.start(at(1, 0.9), d), Status::ok);  // a new record: the old episode is gone
  EXPECT_FALSE(d.collision || d.over);
  EXPECT_EQ(once.start(VectorXd::Zero(3), d), Status::wrong_size);
  EXPECT_EQ(once.start(at(1, NAN), d), Status::not_finite);
}

TEST(CollisionDetector, UserThresholds) {
  Bench b(base());
  EXPECT_TRUE(b.feed(at(1, 1.5)).over);
  ASSERT_EQ(b.det.set_r_low(VectorXd::Constant(4, 2.0)), Status::ok);
  EXPECT_FALSE(b.feed(at(1, 1.5)).over);
  EXPECT_EQ(b.det.set_r_low(VectorXd::Constant(3, 2.0)), Status::wrong_size);
  EXPECT_EQ(b.det.set_r_low(VectorXd::Constant(4, -1.0)), Status::not_finite);
  // a rejected set is not half-applied: good entries before a bad one change nothing
  const VectorXd partly = (VectorXd(4) << 9.0, 9.0, 9.0, NAN).finished();
  EXPECT_EQ(b.det.set_r_low(partly), Status::not_finite);
  EXPECT_EQ(b.det.threshold(), VectorXd::Constant(4, 2.0));
  EXPECT_FALSE(b.feed(at(1, 1.5)).over);
  EXPECT_TRUE(b.feed(at(1, 2.5)).over);
}

TEST(CollisionDetector, BadInputIsReportedAndLeavesTheStateAlone) {
  Bench b(base());
  ASSERT_TRUE(b.feed(at(1, 2.0)).collision);
  Detection d;
  VectorXd nan = at(1, NAN), z = VectorXd::Zero(4);
  EXPECT_EQ(b.det.update(h, nan, z, z, z, d), Status::not_finite);
  EXPECT_EQ(b.det.update(h, VectorXd::Zero(3), z, z, z, d), Status::wrong_size);
  EXPECT_EQ(b.det.update(0.0, z, z, z, z, d), Status::bad_time);
  EXPECT_TRUE(b.feed(at(1, 0.8)).collision);  // still up: the bad samples changed nothing
}

TEST(CollisionDetector, ConfigErrorsNameTheField) {
  const auto message = [](DetectionConfig c) {
    try {
      CollisionDetector det(c, VectorXd::Constant(4, 25.0));
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  DetectionConfig c = base();
  c.r_low[2] = -1.0;
  EXPECT_EQ(message(c), "r_low[2] = -1: expected finite and > 0 [N m]");
  c = base();
  c.r_low.resize(3);
  EXPECT_EQ(message(c), "r_low: expected 4 values (one per joint), got 3");
  c = base();
  c.min_samples = 0;
  EXPECT_EQ(message(c), "min_samples = 0: expected >= 1");
  c = base();
  c.model_uncertainty = 1.0;
  EXPECT_EQ(message(c), "model_uncertainty = 1: expected in [0, 1)");
  c = base();
  c.k_qd = VectorXd::Constant(4, NAN);
  EXPECT_EQ(message(c), "k_qd[0] = nan: expected finite and >= 0 [N m s/rad]");
}

TEST(CollisionDetector, NoTorqueLimitNeedsExplicitThresholds) {
  auto model = std::make_shared<RobotModel>(RobotModel::from_kdl_chain(testing::builtin("planar_2r")->kdl_chain(), "nolimits"));
  try {
    (void)DetectionConfig::from_torque_limits(*model);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("has no torque limit"), std::string::npos) << e.what();
  }
}

TEST(CollisionDetector, UpdateAndStartAllocateNothing) {
  DetectionConfig c = base();
  c.model_uncertainty = 0.1;
  CollisionDetector det(c, VectorXd::Constant(4, 25.0));
  VectorXd r(4), z = VectorXd::Zero(4);
  Detection d;
  testing::AllocationGuard guard;
  for (int k = 0; k < 10000; ++k) {
    r.setConstant(std::sin(0.01 * k) * 3.0);
    if (det.update(h, r, z, z, r, d) != Status::ok) FAIL();
    if (k % 1000 == 0 && det.start(r, d) != Status::ok) FAIL();
  }
  EXPECT_EQ(guard.count(), 0u);
}

}  // namespace
}  // namespace safereflex
