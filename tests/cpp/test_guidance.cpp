// The reaction to an intended contact (control/guidance.hpp, the supervisor's GUIDED state) in
// closed loop, rigid (simulate_rigid) and elastic (simulate), lwr3 moving along the paper's
// balloon trajectory:
//  - a push, rising over 0.4 s and held, is guided (REFLEX only until the class is decided, then
//    GUIDED: the arm yields at a bounded speed), and when it is released the task resumes along
//    the rejoin (no jump of the command, the tracking error back to the free run's); no
//    DISSIPATION, no STOPPED, no resume needed;
//  - a balloon in the way during the same task is a collision: REFLEX, DISSIPATION, STOPPED,
//    never GUIDED;
//  - a push that grows past the collision level leaves GUIDED for the reflex (collision_level)
//    and ends STOPPED; so does a push on the flange whose force passes the Cartesian level at the
//    tool on its axis, when the low-passed push does;
// plus the Guidance law itself: the admittance's speed bound and the quintic rejoin's ends.
#include "safereflex/control/guidance.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "safereflex/defaults.hpp"
#include "safereflex/sim/simulation.hpp"
#include "test_helpers.hpp"
#include "trace_events.hpp"

namespace safereflex {
namespace {

using Eigen::Vector3d;
using Eigen::VectorXd;
using testing::print_events;
constexpr auto causes = testing::causes_without_classified;

std::shared_ptr<const RobotModel> lwr3() {
  static const auto m = testing::builtin("lwr3");
  return m;
}

const Event* find(const SimulationTrace& tr, EventCause cause) {
  for (const Event& e : tr.events)
    if (e.cause == cause) return &e;
  return nullptr;
}

int sample_of(const SimulationTrace& tr, std::int64_t tick) {
  for (int s = 0; s < tr.samples(); ++s)
    if (tr.tick[s] >= tick) return s;
  return tr.samples() - 1;
}

// The largest |r_j| / r_low,j over the trace.
double peak_level(const SimulationTrace& tr, const VectorXd& r_low) {
  double p = 0.0;
  for (int s = 0; s < tr.samples(); ++s) p = std::max(p, (tr.r.row(s).transpose().cwiseAbs().cwiseQuotient(r_low)).maxCoeff());
  return p;
}

// the push on the forearm's flange side: a hand pressing the arm sideways
ContactSpec hand_push(double force, double t0, double t1, double ramp = 0.4) {
  return ContactSpec::push(Vector3d(0, force, 0), t0, t1, ramp, 6);
}

// The task: the paper's balloon motion as a link trajectory, 6 s, with the stiffer PD gains of
// examples/configs/lwr3_rigid_push.toml (the defaults' mid-range gains leave the base joint soft).
RigidSimulationConfig rigid_task() {
  RigidSimulationConfig c = RigidSimulationConfig::defaults(*lwr3());
  c.duration = 6.0;
  c.pipeline.K_P = (VectorXd(7) << 400, 900, 200, 300, 30, 30, 10).finished();
  c.pipeline.K_D = (VectorXd(7) << 40, 60, 15, 20, 2, 2, 0.6).finished();
  c.pipeline.D_reflex = c.pipeline.K_D;
  return c;
}

// the balloon of the rigid balloon experiment (test_simulation.cpp): the wrist creeps into it at
// 10 deg/s, a slow collision
ContactSpec balloon() {
  return ContactSpec::balloon(Vector3d(0.12537243310710064, -0.5894024562962109, 0.6152646021341669), 0.15, 1.0e4, 1.5,
                              0.5, 5, Vector3d::Zero(), 0.06);
}

// The reflex before the decision set the arm moving: GUIDED's speed bound holds once that motion
// has died out (about 40 ms for the wrist, the lightest joint).
constexpr double kSettle = 0.05;  // [s]

// What a guided push did, from its trace.
struct GuidedPush {
  int flag = -1, guided = -1, released = -1;  // samples
  double reflex_ms = 0.0;                     // REFLEX before GUIDED [ms]
  double entry_speed = 0.0;                   // max |qd_j| in GUIDED's first kSettle (the reflex's) [rad/s]
  double speed = 0.0;                         // max |qd_j| in GUIDED after it [rad/s]
  double push_work = 0.0;                     // the push's work on the arm in GUIDED [J]
  double jump = 0.0, jump_without = 0.0;      // |delta tau_cmd| at the release; K_P |q - q_d| there [N m]
  double end_error = 0.0, end_error_free = 0.0;  // max |q - q_d| over the last 0.5 s, with and without the push
  int rejoin_samples = 0;
};

// K_P: the position gain of the law NORMAL tracks with (rigid (17); elastic (25), on the motor);
// the jump a return without the rejoin would give is K_P |x - q_d| at the release, x = q (rigid)
// or theta (elastic, a motor reference).
GuidedPush examine(const SimulationTrace& tr, const SimulationTrace& free_run, const VectorXd& K_P) {
  const RowMatrix& x = tr.elastic ? tr.theta : tr.q;
  GuidedPush g;
  g.flag = sample_of(tr, find(tr, EventCause::collision)->tick);
  g.guided = sample_of(tr, find(tr, EventCause::guided)->tick);
  g.released = sample_of(tr, find(tr, EventCause::released)->tick);
  g.reflex_ms = 1e3 * (tr.t[g.guided] - tr.t[g.flag]);
  for (int s = g.guided; s < g.released; ++s) {
    const double speed = tr.qd.row(s).cwiseAbs().maxCoeff();
    (tr.t[s] - tr.t[g.guided] < kSettle ? g.entry_speed : g.speed) = std::max(tr.t[s] - tr.t[g.guided] < kSettle ? g.entry_speed : g.speed, speed);
    g.push_work += tr.joint_dt * tr.qd.row(s).dot(tr.tau_K.row(s));
  }
  const int k = g.released;
  g.jump = (tr.tau_cmd.row(k) - tr.tau_cmd.row(k - 1)).cwiseAbs().maxCoeff();
  g.jump_without = (K_P.transpose().array() * (x.row(k) - tr.q_d.row(k)).array().abs()).maxCoeff();
  const int last = tr.samples() - static_cast<int>(std::lround(0.5 / tr.joint_dt));
  for (int s = last; s < tr.samples(); ++s) {
    g.end_error = std::max(g.end_error, (tr.q.row(s) - tr.q_d.row(s)).cwiseAbs().maxCoeff());
    g.end_error_free = std::max(g.end_error_free, (free_run.q.row(s) - free_run.q_d.row(s)).cwiseAbs().maxCoeff());
  }
  std::printf("  REFLEX %.0f ms before GUIDED; GUIDED %.2f s, max joint speed %.3f rad/s (%.3f in its first %.0f ms),\n"
              "  the push's work %.3f J;\n"
              "  at the release |delta tau_cmd| %.3g N m (without the rejoin K_P |q - q_d| = %.3g N m);\n"
              "  max |q - q_d| over the last 0.5 s %.3g rad (free run %.3g rad)\n",
              g.reflex_ms, tr.t[g.released] - tr.t[g.guided], g.speed, g.entry_speed, 1e3 * kSettle, g.push_work, g.jump, g.jump_without, g.end_error,
              g.end_error_free);
  return g;
}

void expect_guided_push(const SimulationTrace& tr, const GuidedPush& g, double speed_max, double window) {
  EXPECT_EQ(causes(tr), (std::vector<EventCause>{EventCause::collision, EventCause::guided, EventCause::released}));
  const Event* cls = find(tr, EventCause::classified);
  ASSERT_NE(cls, nullptr);
  EXPECT_EQ(cls->kind, ContactClass::intended);
  EXPECT_LE(g.reflex_ms, 1e3 * window) << "the decision came after the classifier's window";
  EXPECT_LE(g.speed, speed_max) << "the guided arm is faster than its bound";
  EXPECT_GT(g.push_work, 0.0) << "the arm did not yield to the push";
  EXPECT_LT(g.jump, 0.01 * g.jump_without) << "the command jumped at the release";
  EXPECT_LT(g.end_error, g.end_error_free + 1e-3) << "the task did not resume";
  for (int s = g.released; s < tr.samples(); ++s) ASSERT_EQ(tr.state[s], OperationState::normal) << s;
}

TEST(Guidance, RigidPushIsGuidedReleasedAndTheTaskResumes) {
  RigidSimulationConfig c = rigid_task();
  const SimulationTrace free_run = simulate_rigid(lwr3(), c);
  c.contacts = {hand_push(40.0, 1.0, 2.5)};
  const SimulationTrace tr = simulate_rigid(lwr3(), c);
  print_events("rigid push", tr);
  std::printf("  peak |r|/r_low %.2f\n", peak_level(tr, c.pipeline.detection.r_low));
  const GuidedPush g = examine(tr, free_run, c.pipeline.K_P);
  expect_guided_push(tr, g, defaults::kGuidedSpeed, c.pipeline.classification.window);
}

TEST(Guidance, RigidBalloonInTheSameTaskIsAReflexNeverGuided) {
  RigidSimulationConfig c = rigid_task();
  c.contacts = {balloon()};
  const SimulationTrace tr = simulate_rigid(lwr3(), c);
  print_events("rigid balloon", tr);
  const std::vector<EventCause> got = causes(tr);
  ASSERT_GE(got.size(), 3u);
  EXPECT_EQ(got[0], EventCause::collision);
  EXPECT_EQ(got[1], EventCause::residual_low);
  EXPECT_EQ(got[2], EventCause::motion_stopped);
  EXPECT_EQ(find(tr, EventCause::guided), nullptr);
  EXPECT_EQ(find(tr, EventCause::classified)->kind, ContactClass::collision);
  EXPECT_EQ(tr.state.back(), OperationState::stopped);
}

TEST(Guidance, RigidPushPastTheCollisionLevelBecomesAReflex) {
  RigidSimulationConfig c = rigid_task();
  c.contacts = {hand_push(160.0, 1.0, 3.0, 1.0)};
  const SimulationTrace tr = simulate_rigid(lwr3(), c);
  print_events("rigid push past the collision level", tr);
  std::printf("  peak |r|/r_low %.2f\n", peak_level(tr, c.pipeline.detection.r_low));
  const std::vector<EventCause> got = causes(tr);
  ASSERT_GE(got.size(), 3u);
  EXPECT_EQ(got[0], EventCause::collision);
  EXPECT_EQ(got[1], EventCause::guided);
  EXPECT_EQ(got[2], EventCause::collision_level);
  EXPECT_EQ(find(tr, EventCause::released), nullptr) << "a collision does not return to the task by itself";
  EXPECT_EQ(tr.state.back(), OperationState::stopped);
}

// The collision level at the tool, per Cartesian axis: a push on the flange rising over 1 s to
// 60 N is flagged near 32 N and guided (every residual stays below the joint level); with a level
// of 45 N on its axis (y) it escalates once the wrench estimate at the flange passes 45 N, which
// is when the push, low-passed as the residual sees it (rdot = K_I (tau_K - r)), does. A level on
// another axis (z) leaves the push guided and released.
TEST(Guidance, RigidToolForcePastItsCartesianLevelBecomesAReflex) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  RigidSimulationConfig c = rigid_task();
  c.contacts = {hand_push(60.0, 1.0, 3.0, 1.0)};
  c.pipeline.guidance.force_collision = (VectorXd(3) << inf, 45.0, inf).finished();
  const SimulationTrace tr = simulate_rigid(lwr3(), c);
  print_events("rigid push past a tool force level of 45 N along y", tr);
  const std::vector<EventCause> got = causes(tr);
  ASSERT_GE(got.size(), 3u);
  EXPECT_EQ(got[0], EventCause::collision);
  EXPECT_EQ(got[1], EventCause::guided);
  EXPECT_EQ(got[2], EventCause::collision_level);
  EXPECT_EQ(tr.state.back(), OperationState::stopped);
  const Event* level = find(tr, EventCause::collision_level);
  ASSERT_NE(level, nullptr);
  const int k = sample_of(tr, level->tick);
  const double a = 1.0 - std::exp(-c.pipeline.K_I[0] * tr.joint_dt);
  double seen = 0.0, seen_before = 0.0;  // the push low-passed like the residual, at k and k - 1
  for (int s = 0; s <= k; ++s) seen_before = seen, seen += a * (tr.contacts[0].force(s, 1) - seen);
  std::printf("  escalated at %.3f s: the push %.2f N, low-passed %.2f N (%.2f N a tick before); peak |r|/r_low %.2f\n",
              tr.t[k], tr.contacts[0].force(k, 1), seen, seen_before, peak_level(tr, c.pipeline.detection.r_low));
  EXPECT_NEAR(seen, 45.0, 0.5);
  EXPECT_LT(peak_level(tr, c.pipeline.detection.r_low), defaults::kCollisionLevelFactor) << "the joint level alone would not fire";

  c.pipeline.guidance.force_collision = (VectorXd(3) << inf, inf, 45.0).finished();
  const SimulationTrace other = simulate_rigid(lwr3(), c);
  print_events("the same push, the level on z", other);
  EXPECT_NE(find(other, EventCause::released), nullptr);
  EXPECT_EQ(find(other, EventCause::collision_level), nullptr);
}

// The admittance: v = speed_max r / r_collision, clamped; q_ref integrates it from the start.
TEST(Guidance, AdmittanceIsBoundedAndStartsWhereTheArmIs) {
  GuidanceConfig c;
  c.r_collision = (VectorXd(2) << 30.0, 10.0).finished();
  c.speed_max = (VectorXd(2) << 0.5, 1.0).finished();
  Guidance g(c);
  const VectorXd q0 = (VectorXd(2) << 0.3, -0.2).finished();
  g.start(q0);
  EXPECT_EQ(g.q_ref(), q0);
  g.step(0.01, (VectorXd(2) << 15.0, -40.0).finished());  // half the level; four times it (clamped)
  EXPECT_DOUBLE_EQ(g.v_ref()[0], 0.25);
  EXPECT_DOUBLE_EQ(g.v_ref()[1], -1.0);
  EXPECT_NEAR(g.q_ref()[0], 0.3 + 0.0025, 1e-15);
  EXPECT_NEAR(g.q_ref()[1], -0.2 - 0.01, 1e-15);
}

// The rejoin: starts at the guided reference (position and velocity), ends on the task, and its
// velocity, acceleration and jerk are the derivatives of its position (central differences).
TEST(Guidance, RejoinStartsAtTheReferenceEndsOnTheTaskAndIsSmooth) {
  GuidanceConfig c;
  c.r_collision = VectorXd::Constant(1, 30.0);
  c.speed_max = VectorXd::Constant(1, 0.5);
  c.rejoin_time = 0.5;
  Guidance g(c);
  const double e0 = 0.3, v0 = 0.2, h = 1e-4;  // T = max(0.5, 1.875 * 0.3 / 0.5) = 1.125 s
  g.start_rejoin(VectorXd::Constant(1, e0), VectorXd::Constant(1, v0), VectorXd::Zero(1), VectorXd::Zero(1));
  std::vector<double> q, qd, qdd, qddd;
  while (g.rejoining()) {
    double x[4] = {0, 0, 0, 0};
    g.rejoin(h, &x[0], &x[1], &x[2], &x[3]);
    q.push_back(x[0]), qd.push_back(x[1]), qdd.push_back(x[2]), qddd.push_back(x[3]);
  }
  EXPECT_NEAR(q.size() * h, 1.125, 2 * h);
  EXPECT_DOUBLE_EQ(q.front(), e0);
  EXPECT_DOUBLE_EQ(qd.front(), v0);
  EXPECT_DOUBLE_EQ(qdd.front(), 0.0);
  EXPECT_NEAR(q.back(), 0.0, 1e-9);
  EXPECT_NEAR(qd.back(), 0.0, 1e-6);
  EXPECT_NEAR(qdd.back(), 0.0, 1e-3);
  double worst[3] = {0, 0, 0};
  for (std::size_t k = 1; k + 1 < q.size(); ++k) {
    worst[0] = std::max(worst[0], std::abs((q[k + 1] - q[k - 1]) / (2 * h) - qd[k]));
    worst[1] = std::max(worst[1], std::abs((qd[k + 1] - qd[k - 1]) / (2 * h) - qdd[k]));
    worst[2] = std::max(worst[2], std::abs((qdd[k + 1] - qdd[k - 1]) / (2 * h) - qddd[k]));
  }
  std::printf("rejoin over %.3f s: derivative errors %.2g, %.2g, %.2g\n", q.size() * h, worst[0], worst[1], worst[2]);
  EXPECT_LT(worst[0], 1e-6);
  EXPECT_LT(worst[1], 1e-5);
  EXPECT_LT(worst[2], 1e-4);
  // the position offset fades no faster than speed_max (plus what the rate offset adds)
  double peak = 0.0;
  for (double v : qd) peak = std::max(peak, std::abs(v));
  EXPECT_LE(peak, 0.5 + v0);
}

TEST(Guidance, ConfigErrorsNameTheField) {
  const VectorXd r_low = VectorXd::Constant(2, 10.0);
  GuidanceConfig c;
  c.r_collision = (VectorXd(2) << 30.0, 10.0).finished();  // joint 1 at the contact level
  try {
    c.validate(2, r_low);
    FAIL() << "accepted a collision level at the contact level";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "r_collision");
    EXPECT_NE(std::string(e.what()).find("r_collision[1] = 10"), std::string::npos) << e.what();
  }
  c = GuidanceConfig{};
  c.speed_max = (VectorXd(2) << 0.5, -1.0).finished();
  EXPECT_THROW(c.validate(2, r_low), ConfigError);
  c = GuidanceConfig{};
  c.rejoin_time = 0.0;
  EXPECT_THROW(c.validate(2, r_low), ConfigError);
  c = GuidanceConfig{};
  c.force_collision = (VectorXd(3) << 10.0, -1.0, 10.0).finished();
  try {
    c.validate(2, r_low);
    FAIL() << "accepted a negative force level";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "force_collision");
    EXPECT_NE(std::string(e.what()).find("force_collision[1] = -1"), std::string::npos) << e.what();
  }
  c = GuidanceConfig{};
  c.moment_collision = VectorXd::Constant(2, 5.0);  // three axes expected
  EXPECT_THROW(c.validate(2, r_low), ConfigError);
  // one Cartesian level given: the other's axes are off
  c = GuidanceConfig{};
  c.force_collision = VectorXd::Constant(3, 30.0);
  EXPECT_TRUE(c.cartesian());
  EXPECT_TRUE(c.resolved(r_low).moment_collision.array().isInf().all());
  EXPECT_FALSE(GuidanceConfig{}.cartesian());
  // the defaults resolve from r_low
  const GuidanceConfig d = GuidanceConfig{}.resolved(r_low);
  EXPECT_EQ(d.r_collision, 3.0 * r_low);
  EXPECT_EQ(d.speed_max, VectorXd::Constant(2, 0.5));
}

// The elastic arm (strategy 3, the paper's balloon motion on the motor reference): the same push
// and the same escalation.
SimulationConfig elastic_task() {
  SimulationConfig c = SimulationConfig::defaults(*lwr3(), Strategy::reflex_torque);
  c.duration = 6.0;
  return c;
}

TEST(Guidance, ElasticPushIsGuidedReleasedAndTheTaskResumes) {
  SimulationConfig c = elastic_task();
  const SimulationTrace free_run = simulate(lwr3(), c);
  c.contacts = {hand_push(40.0, 1.0, 2.5)};
  const SimulationTrace tr = simulate(lwr3(), c);
  print_events("elastic push", tr);
  std::printf("  peak |r|/r_low %.2f\n", peak_level(tr, c.pipeline.detection.r_low));
  const GuidedPush g = examine(tr, free_run, ElasticTorqueGains::from(*lwr3(), c.pipeline.gains).K_P);
  expect_guided_push(tr, g, defaults::kGuidedSpeed, c.pipeline.classification.window);
}

TEST(Guidance, ElasticPushPastTheCollisionLevelBecomesAReflex) {
  SimulationConfig c = elastic_task();
  c.contacts = {hand_push(160.0, 1.0, 3.0, 1.0)};
  const SimulationTrace tr = simulate(lwr3(), c);
  print_events("elastic push past the collision level", tr);
  const std::vector<EventCause> got = causes(tr);
  ASSERT_GE(got.size(), 3u);
  EXPECT_EQ(got[0], EventCause::collision);
  EXPECT_EQ(got[1], EventCause::guided);
  EXPECT_EQ(got[2], EventCause::collision_level);
  EXPECT_EQ(find(tr, EventCause::released), nullptr);
  EXPECT_EQ(tr.state.back(), OperationState::stopped);
}

}  // namespace
}  // namespace safereflex
