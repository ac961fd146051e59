// The elastic-joint pipeline in closed loop with the elastic plant (lwr3, 3 kHz joint level,
// 1 kHz high level): r_EJ follows the exact low-pass of a known external torque one high-level
// sample late, with and without sensor noise; the strategies' defining properties; two rates
// that keep exact time; faults; determinism; no allocation.
#include "safereflex/rt/elastic_pipeline.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

#include "alloc_guard.hpp"
#include "safereflex/control/elastic_gravity.hpp"
#include "safereflex/sim/elastic_plant.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::VectorXd;

using testing::deg;

// A raised-cosine pulse of external joint torque on link 3 (joints 0..3), from t0 for `width` s.
struct Pulse {
  VectorXd direction = (VectorXd(7) << 6.0, -25.0, 5.0, 18.0, 0, 0, 0).finished();
  double t0 = 0.3, width = 0.2;
  double shape(double t) const {
    return t < t0 || t > t0 + width ? 0.0 : 0.5 * (1.0 - std::cos(2.0 * M_PI * (t - t0) / width));
  }
};

// Exact K/(s + K) of the pulse shape at times t_k = k dt (fine exponential steps in between).
std::vector<double> ideal_shape(const Pulse& p, double K, double dt, int samples) {
  std::vector<double> y(samples, 0.0);
  const double fine = 1e-6;
  double v = 0.0, t = 0.0;
  for (int k = 1; k < samples; ++k) {
    for (; t < k * dt - 0.5 * fine; t += fine) v += -std::expm1(-K * fine) * (0.5 * (p.shape(t) + p.shape(t + fine)) - v);
    y[k] = v;
  }
  return y;
}

struct Sensors {
  double encoder_counts = 0.0;  // per motor radian; 0 = ideal
  double torque_noise = 0.0;    // [N m] standard deviation
};

struct ElasticRun {
  std::vector<ElasticOutput> out;
  std::vector<Event> events;      // the state transitions and refusals
  std::vector<Event> classified;  // the contact classes decided (EventCause::classified)
  std::vector<VectorXd> q;
  std::size_t allocations = 0;
};

ElasticRun run(ElasticPipelineConfig config, const Pulse& pulse, double seconds, Sensors sensors = {}, int nan_at = -1,
        double pulse_scale = 1.0) {
  auto model = testing::builtin("lwr3");
  const int n = 7;
  ElasticPipeline pipe(model, config);
  const double dt = pipe.clock().joint_dt();
  ElasticPlant plant(model, ElasticPlant::substeps_for(*model, dt));
  const VectorXd q0 = deg({60, 31, -78, 23, 158, -15, -15});
  plant.set_static(q0);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 1.0);
  VectorXd tau = plant.tau_J();
  ElasticRun r;
  ElasticOutput out;
  const int ticks = static_cast<int>(std::lround(seconds / dt));
  for (int k = 0; k < ticks; ++k) {
    ElasticInput in;
    in.n = n;
    for (int j = 0; j < n; ++j) {
      const double ratio = model->drive().gear_ratio[j];
      double th = plant.theta()[j];
      if (sensors.encoder_counts > 0) th = std::round(th * ratio * sensors.encoder_counts) / (ratio * sensors.encoder_counts);
      in.theta[j] = th;
      in.tau_J[j] = plant.tau_J()[j] + sensors.torque_noise * noise(rng);
      in.q_d[j] = q0[j];
    }
    if (k == nan_at) in.tau_J[2] = NAN;
    {
      testing::AllocationGuard guard;
      pipe.tick(in, out);
      r.allocations += guard.count();
    }
    r.out.push_back(out);
    r.q.push_back(plant.q());
    Event e;
    while (pipe.events().pop(e)) (e.cause == EventCause::classified ? r.classified : r.events).push_back(e);
    tau = Eigen::Map<const VectorXd>(out.tau_cmd, n);
    const double t0 = plant.t();
    plant.step(dt, tau, [&](double t, const VectorXd&, const VectorXd&, VectorXd& tau_K) {
      tau_K = pulse_scale * pulse.shape(t) * pulse.direction;
      (void)t0;
    });
  }
  return r;
}

// The paper's strategies: the scripted pulse is an active source, classified intended, so the
// reaction of an intended contact (GUIDED) is off here (tests/cpp/test_guidance.cpp tests it).
ElasticPipelineConfig config_for(int strategy) {
  ElasticPipelineConfig c = ElasticPipelineConfig::defaults(*testing::builtin("lwr3"), static_cast<Strategy>(strategy));
  c.guidance.enabled = false;
  return c;
}

// r_EJ against the ideal low-pass, at the high-level ticks, one high-level sample late.
double tracking_error(const ElasticRun& r, const Pulse& p, double K, int until_tick) {
  const double dt_high = 1e-3;
  const int samples = until_tick / 3 + 2;
  const std::vector<double> y = ideal_shape(p, K, dt_high, samples);
  double worst = 0.0;
  for (int k = 0; k < until_tick; k += 3) {
    const int m = k / 3;  // high-level index; r at this tick is the residual at t_{m-1}
    if (m < 2) continue;
    const VectorXd r_k = Eigen::Map<const VectorXd>(r.out[k].r, 7);
    worst = std::max(worst, (r_k - (y[m - 1] - y[1]) * p.direction).cwiseAbs().maxCoeff());
  }
  return worst;
}

TEST(ElasticPipeline, ResidualFollowsTheLowPassOneSampleLate) {
  const Pulse pulse;
  const double peak = pulse.direction.cwiseAbs().maxCoeff();
  // strategy 0: the arm keeps holding its posture, so the whole pulse is seen
  const ElasticRun ideal = run(config_for(0), pulse, 0.8);
  const double err = tracking_error(ideal, pulse, 25.0, static_cast<int>(ideal.out.size()));
  const ElasticRun noisy = run(config_for(0), pulse, 0.8, Sensors{std::pow(2.0, 20) / (2 * M_PI), 0.05});
  const double err_noisy = tracking_error(noisy, pulse, 25.0, static_cast<int>(noisy.out.size()));
  double leak = 0.0;
  for (const ElasticOutput& o : ideal.out) leak = std::max(leak, Eigen::Map<const VectorXd>(o.r, 7).tail(3).cwiseAbs().maxCoeff());
  std::printf("lwr3 elastic, closed loop: max |r_EJ - ideal (1 ms late)| = %.3g %% of peak; with 20-bit motor encoders and"
              " 0.05 N m torque noise %.3g %%; isolation leak %.2g %%\n",
              100 * err / peak, 100 * err_noisy / peak, 100 * leak / peak);
  EXPECT_LT(err, 0.01 * peak);
  EXPECT_LT(err_noisy, 0.05 * peak);
  EXPECT_LT(leak, 0.005 * peak);
  EXPECT_EQ(ideal.allocations, 0u);
  // detected, and on link 3
  ASSERT_FALSE(ideal.events.empty());
  EXPECT_EQ(ideal.events[0].cause, EventCause::collision);
  EXPECT_EQ(ideal.events[0].isolated_link, 3);
}

TEST(ElasticPipeline, StrategyThreeWithZeroGainIsStrategyTwoToTheBit) {
  const Pulse pulse;
  ElasticPipelineConfig three = config_for(3);
  three.K_R.setZero();
  const ElasticRun a = run(config_for(2), pulse, 0.9), b = run(three, pulse, 0.9);
  ASSERT_EQ(a.out.size(), b.out.size());
  bool reacted = false;
  for (std::size_t k = 0; k < a.out.size(); ++k) {
    ASSERT_EQ(std::memcmp(a.out[k].tau_cmd, b.out[k].tau_cmd, sizeof a.out[k].tau_cmd), 0) << k;
    reacted |= a.out[k].state == OperationState::reflex;
  }
  EXPECT_TRUE(reacted);
}

TEST(ElasticPipeline, StrategyTwoDoesNotPullBackStrategyOneDoes) {
  // after the push, strategy 2 floats: the arm stays where it was pushed; strategy 1 holds the
  // frozen reference: the arm returns towards it
  const Pulse pulse;
  const VectorXd q0 = deg({60, 31, -78, 23, 158, -15, -15});
  const ElasticRun floating = run(config_for(2), pulse, 1.5), holding = run(config_for(1), pulse, 1.5);
  const double away_2 = (floating.q.back() - q0).norm(), away_1 = (holding.q.back() - q0).norm();
  std::printf("0.7 s after the push: strategy 2 rests %.4f rad from the start posture, strategy 1 %.4f rad\n", away_2,
              away_1);
  EXPECT_GT(away_2, 10.0 * away_1);
  EXPECT_TRUE(floating.out.back().trajectory_stopped);
}

TEST(ElasticPipeline, StrategyFourIntegratesKrTimesTheResidual) {
  const Pulse pulse;
  const ElasticPipelineConfig c = config_for(4);
  const ElasticRun r = run(c, pulse, 0.6);
  int checked = 0;
  for (std::size_t k = 1; k < r.out.size(); ++k) {
    if (r.out[k].state != OperationState::reflex || r.out[k - 1].state != OperationState::reflex) continue;
    const VectorXd dtheta = (Eigen::Map<const VectorXd>(r.out[k].theta_d, 7) - Eigen::Map<const VectorXd>(r.out[k - 1].theta_d, 7)) * 3000.0;
    const VectorXd expected = c.K_R.cwiseProduct(Eigen::Map<const VectorXd>(r.out[k].r, 7));
    ASSERT_LT((dtheta - expected).norm(), 1e-9 * std::max(1.0, expected.norm())) << k;
    ++checked;
  }
  EXPECT_GT(checked, 100);
}

TEST(ElasticPipeline, HighLevelEveryThirdTickAndExactTime) {
  const ElasticRun r = run(config_for(3), Pulse{}, 0.1);
  for (std::size_t k = 0; k < r.out.size(); ++k) ASSERT_EQ(r.out[k].high_level, k % 3 == 0) << k;
  TickClock clock(3000, 3);
  for (int k = 0; k < 3000000; ++k) clock.advance();
  EXPECT_EQ(clock.time(), 1000.0);  // exactly
  EXPECT_EQ(clock.high_level_ticks(), 1000000);
  EXPECT_EQ(clock.high_level_dt(), 1e-3);
}

TEST(ElasticPipeline, BadInputFaultsAndRunsAreBitwiseRepeatable) {
  const Pulse pulse;
  const ElasticRun a = run(config_for(3), pulse, 0.7, Sensors{}, 1000), b = run(config_for(3), pulse, 0.7, Sensors{}, 1000);
  EXPECT_EQ(a.out[1000].state, OperationState::fault);
  EXPECT_EQ(a.out[1000].status, Status::not_finite);
  EXPECT_TRUE(a.out[1000].brake);
  EXPECT_EQ(a.out[1000].tick, 1000);  // a non-high-level tick: faults at once all the same
  for (std::size_t k = 0; k < a.out.size(); ++k)
    ASSERT_EQ(std::memcmp(a.out[k].tau_cmd, b.out[k].tau_cmd, sizeof a.out[k].tau_cmd), 0) << k;
  EXPECT_EQ(a.allocations, 0u);
}

TEST(ElasticPipeline, NoAllocationOver10kTicksThroughTheReaction) {
  // strategy 3: NORMAL, REFLEX (g_bar iterations), DISSIPATION, STOPPED; 10^4 joint ticks
  const ElasticRun r = run(config_for(3), Pulse{}, 3.4);
  ASSERT_GE(r.out.size(), 10000u);
  std::vector<EventCause> causes;
  for (const Event& e : r.events) causes.push_back(e.cause);
  std::printf("strategy 3 over 3.4 s: %zu events, final state %s, %zu allocations\n", r.events.size(),
              to_string(r.out.back().state), r.allocations);
  EXPECT_EQ(r.allocations, 0u);
  ASSERT_GE(causes.size(), 3u);
  EXPECT_EQ(causes[0], EventCause::collision);
  EXPECT_EQ(causes[1], EventCause::residual_low);
  EXPECT_EQ(causes[2], EventCause::motion_stopped);
  EXPECT_EQ(r.out.back().state, OperationState::stopped);
  // the scripted pulse, an active source, is classified intended once, during the reflex
  ASSERT_EQ(r.classified.size(), 1u);
  EXPECT_EQ(r.classified[0].kind, ContactClass::intended);
  EXPECT_GE(r.classified[0].tick, r.events[0].tick);
  EXPECT_LE(r.classified[0].tick, r.events[1].tick);
}

// With a motor reference the arm settles where theta = theta_d: the link rests at the static
// deflection q = theta_d - K^-1 g(q), i.e. theta_d's q_bar.
// With guidance on (the default), the pulse (an active source) is guided and released, back to
// NORMAL by itself; no tick of the way, the return to the task included, allocates.
TEST(ElasticPipeline, NoAllocationThroughGuidedAndBack) {
  ElasticPipelineConfig c = config_for(3);
  c.guidance.enabled = true;
  // a Cartesian level at the tool far above the pulse: its wrench estimate runs on every flagged tick
  c.guidance.force_collision = Eigen::VectorXd::Constant(3, 1e4);
  c.guidance.moment_collision = Eigen::VectorXd::Constant(3, 1e4);
  const ElasticRun r = run(c, Pulse{}, 3.4);
  std::vector<EventCause> causes;
  for (const Event& e : r.events) causes.push_back(e.cause);
  EXPECT_EQ(causes, (std::vector<EventCause>{EventCause::collision, EventCause::guided, EventCause::released}));
  int rejoining = 0;
  for (const ElasticOutput& o : r.out) rejoining += o.rejoining;
  EXPECT_GT(rejoining, 0) << "the return to the task never ran";
  EXPECT_EQ(r.out.back().state, OperationState::normal);
  EXPECT_EQ(r.allocations, 0u);
}

TEST(ElasticPipeline, MotorReferenceHoldsThetaD) {
  auto model = testing::builtin("lwr3");
  ElasticPipelineConfig c = config_for(0);
  c.reference = ReferenceKind::motor;
  ElasticPipeline pipe(model, c);
  ElasticPlant plant(model, ElasticPlant::substeps_for(*model, pipe.clock().joint_dt()));
  const VectorXd q0 = deg({60, 31, -78, 23, 158, -15, -15}), theta_d = q0 + deg({0, 1, 0, 1, 0, 0, 0});
  plant.set_static(q0);
  ElasticOutput out;
  for (int k = 0; k < 6000; ++k) {
    ElasticInput in;
    in.n = 7;
    for (int j = 0; j < 7; ++j) in.theta[j] = plant.theta()[j], in.tau_J[j] = plant.tau_J()[j], in.q_d[j] = theta_d[j];
    pipe.tick(in, out);
    plant.step(pipe.clock().joint_dt(), Eigen::Map<const VectorXd>(out.tau_cmd, 7));
  }
  ElasticGravity grav(model);
  VectorXd q_bar(7), g_bar(7);
  ASSERT_EQ(grav.solve(theta_d, q_bar, g_bar), Status::ok);
  std::printf("motor reference after 2 s: |theta - theta_d| = %.2g rad, |q - q_bar(theta_d)| = %.2g rad\n",
              (plant.theta() - theta_d).norm(), (plant.q() - q_bar).norm());
  EXPECT_LT((plant.theta() - theta_d).norm(), 1e-6);
  EXPECT_LT((plant.q() - q_bar).norm(), 1e-6);
}

// The high level's verdict reaches the joint level reaction_delay_ticks later: the reaction
// starts exactly that many joint ticks after the detection, which itself is not delayed.
TEST(ElasticPipeline, ReactionDelayShiftsTheReactionByExactlyTheDelay) {
  const auto first = [](const ElasticRun& r, bool reacting) {
    for (std::size_t k = 0; k < r.out.size(); ++k)
      if (reacting ? r.out[k].trajectory_stopped : r.out[k].state == OperationState::reflex) return static_cast<int>(k);
    return -1;
  };
  ElasticPipelineConfig delayed = config_for(3);
  delayed.reaction_delay_ticks = 15;  // 5 ms at 3 kHz
  const ElasticRun now = run(config_for(3), Pulse{}, 0.5), late = run(delayed, Pulse{}, 0.5);
  ASSERT_GT(first(now, false), 0);
  EXPECT_EQ(first(now, false), first(late, false));
  EXPECT_EQ(first(now, true), first(now, false));
  EXPECT_EQ(first(late, true), first(late, false) + 15);
  EXPECT_EQ(late.allocations, 0u);
}

// A loop whose every input can be edited per tick, for the fault, request and delay cases.
struct Harness {
  std::shared_ptr<const RobotModel> model = testing::builtin("lwr3");
  ElasticPipeline pipe;
  ElasticPlant plant;
  VectorXd q0 = deg({60, 31, -78, 23, 158, -15, -15});
  ElasticOutput out;
  std::vector<Event> events;
  explicit Harness(ElasticPipelineConfig c)
      : pipe(model, c), plant(model, ElasticPlant::substeps_for(*model, pipe.clock().joint_dt())) {
    plant.set_static(q0);
  }
  template <class Edit>
  const ElasticOutput& tick(Edit edit, const VectorXd& tau_K = VectorXd::Zero(7)) {
    ElasticInput in;
    in.n = 7;
    for (int j = 0; j < 7; ++j) in.theta[j] = plant.theta()[j], in.tau_J[j] = plant.tau_J()[j], in.q_d[j] = q0[j];
    edit(in);
    pipe.tick(in, out);
    Event e;
    while (pipe.events().pop(e)) events.push_back(e);
    plant.step(pipe.clock().joint_dt(), Eigen::Map<const VectorXd>(out.tau_cmd, 7),
               [&](double, const VectorXd&, const VectorXd&, VectorXd& t) { t = tau_K; });
    return out;
  }
  const ElasticOutput& tick() { return tick([](ElasticInput&) {}); }
};

TEST(ElasticPipeline, ResetAskedDuringBadInputIsRefusedNotGrantedLater) {
  Harness h(config_for(3));
  for (int k = 0; k < 30; ++k) h.tick();
  const auto nan = [](ElasticInput& in) { in.tau_J[3] = NAN; };
  EXPECT_EQ(h.tick(nan).state, OperationState::fault);
  h.tick([&](ElasticInput& in) { nan(in), in.request = Request::reset; });
  for (int k = 0; k < 50; ++k) h.tick(nan);
  for (int k = 0; k < 30; ++k) EXPECT_EQ(h.tick().state, OperationState::fault) << k;  // good input, no request
  ASSERT_FALSE(h.events.empty());
  EXPECT_EQ(h.events.back().cause, EventCause::reset_refused);
  h.tick([](ElasticInput& in) { in.request = Request::reset; });  // asked with good input: granted
  EXPECT_EQ(h.out.state, OperationState::normal);
}

TEST(ElasticPipeline, AfterAResetTheDelayedJointLevelCommandsAtOnce) {
  ElasticPipelineConfig c = config_for(3);
  c.reaction_delay_ticks = 15;
  Harness h(c);
  for (int k = 0; k < 30; ++k) h.tick();
  h.tick([](ElasticInput& in) { in.theta[0] = NAN; });
  for (int k = 0; k < 5; ++k) h.tick();
  const VectorXd fault_cmd = Eigen::Map<const VectorXd>(h.out.tau_cmd, 7);
  h.tick([](ElasticInput& in) { in.request = Request::reset; });
  ASSERT_EQ(h.out.state, OperationState::normal);
  EXPECT_FALSE(h.out.brake);
  // the first command after the reset is the tracking law's, not the fault command held over
  EXPECT_GT((Eigen::Map<const VectorXd>(h.out.tau_cmd, 7) - fault_cmd).norm(), 0.0);
  EXPECT_TRUE(Eigen::Map<const VectorXd>(h.out.tau_cmd, 7).allFinite());
  EXPECT_TRUE(Eigen::Map<const VectorXd>(h.out.tau_J_d, 7).allFinite());
}

TEST(ElasticPipeline, FaultDampsWithTheCurrentVelocityAndGapsUseTheElapsedTime) {
  Harness h(config_for(2));
  for (int k = 0; k < 30; ++k) h.tick();
  // tau_J goes bad while theta looks good and the arm is pushed: nothing of a bad sample is used
  // (its theta is not plausibility-checked, and an encoder jump hidden there must not drive the
  // damping), so the safe command holds g_bar at the last good theta, undamped, with the brake
  const VectorXd push = (VectorXd(7) << 0, 15.0, 0, 10.0, 0, 0, 0).finished();
  const auto bad_tau = [](ElasticInput& in) { in.tau_J[3] = NAN; };
  VectorXd first(7);
  for (int k = 0; k < 600; ++k) {
    const ElasticOutput& o = h.tick(bad_tau, push);
    ASSERT_EQ(o.state, OperationState::fault);
    ASSERT_TRUE(o.brake);
    const VectorXd tau = Eigen::Map<const VectorXd>(o.tau_cmd, 7);
    if (k == 0) first = tau;
    ASSERT_EQ(tau, first) << k;
  }
  {
    // an encoder jump on the same tick as the bad torque changes nothing either
    const ElasticOutput& o = h.tick([](ElasticInput& in) { in.tau_J[3] = NAN, in.theta[0] += 1.0; }, push);
    EXPECT_EQ(Eigen::Map<const VectorXd>(o.tau_cmd, 7), first);
  }
  // theta missing for 30 ticks: the next velocity is the mean over the 31-tick gap (not 31
  // times it), and the safe command is g_bar(theta) - K_D theta_dot with it
  Harness g(config_for(0));
  VectorXd theta_29(7), theta_60(7);
  for (int k = 0; k < 30; ++k) g.tick([&](ElasticInput& in) { theta_29 = Eigen::Map<const VectorXd>(in.theta, 7); });
  for (int k = 0; k < 30; ++k) g.tick([](ElasticInput& in) { in.theta[1] = NAN; }, push);
  g.tick([&](ElasticInput& in) { theta_60 = Eigen::Map<const VectorXd>(in.theta, 7); }, push);
  ASSERT_EQ(g.out.state, OperationState::fault);
  const VectorXd theta_dot = (theta_60 - theta_29) * (3000.0 / 31.0);
  ElasticGravity grav(g.model);
  VectorXd q_bar(7), g_bar(7);
  ASSERT_EQ(grav.solve(theta_60, q_bar, g_bar), Status::ok);
  const VectorXd K_D = ElasticTorqueGains::from(*g.model, config_for(0).gains).K_D;
  const VectorXd expected = g_bar - K_D.cwiseProduct(theta_dot);
  EXPECT_LT((Eigen::Map<const VectorXd>(g.out.tau_cmd, 7) - expected).norm(), 1e-6 * expected.norm());
}

TEST(ElasticPipeline, StrategyZeroNeverRequestsTheBrake) {
  // strategy 0 keeps tracking; the supervisor may pass through STOPPED, but nothing holds
  const ElasticRun r = run(config_for(0), Pulse{}, 3.0);
  bool stopped = false;
  for (const ElasticOutput& o : r.out) {
    ASSERT_FALSE(o.brake);
    stopped |= o.state == OperationState::stopped;
  }
  std::printf("strategy 0 passed through STOPPED: %s\n", stopped ? "yes" : "no");
}

TEST(ElasticPipeline, ConfigErrors) {
  auto model = testing::builtin("lwr3");
  ElasticPipelineConfig c = config_for(3);
  c.strategy = static_cast<Strategy>(5);
  EXPECT_THROW(ElasticPipeline(model, c), std::invalid_argument);
  c = config_for(3);
  c.reaction_delay_ticks = -1;
  EXPECT_THROW(ElasticPipeline(model, c), std::invalid_argument);
  c = config_for(3);
  c.gains.B_theta = 2.0 * model->drive().B;  // B_theta must be below B
  EXPECT_THROW(ElasticPipeline(model, c), std::invalid_argument);
  auto rigid = std::make_shared<const RobotModel>(RobotModel::from_kdl_chain(model->kdl_chain(), "rigid"));
  EXPECT_THROW(ElasticPipeline(rigid, c), std::invalid_argument);
}

}  // namespace
}  // namespace safereflex
