// Faults inside the loop (issue 8): stale and repeated samples, lost samples, encoder jumps,
// torque-sensor range and spikes, the torque-rate limit, and deadline misses, in closed loop
// with the plants. Each ends in a defined state: FAULT in the same tick with the safe command
// (gravity, damping, brake) and a reset to leave it, or, where the monitor lets a sample pass,
// a documented effect on the residual. docs/faults.md gives the table.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <thread>
#include <vector>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/rt/elastic_pipeline.hpp"
#include "safereflex/rt/periodic_runner.hpp"
#include "safereflex/rt/rigid_pipeline.hpp"
#include "safereflex/sim/elastic_plant.hpp"
#include "safereflex/sim/rigid_plant.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::VectorXd;
constexpr double kDt = 1e-3;
constexpr double kInf = std::numeric_limits<double>::infinity();

// The lwr3 on the rigid plant, tracking q0 + 0.3 sin(2 pi 0.5 t) on every joint, no contact.
// `edit` may change the input of tick k before it goes to the pipeline; `lose` makes tick k's
// measurement never arrive (the plant runs two periods on the same command before the next).
struct RigidLoop {
  std::shared_ptr<const RobotModel> model = testing::builtin("lwr3");
  RigidPipeline pipe;
  RigidPlant plant{model, 8};
  VectorXd q0 = (VectorXd(7) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  VectorXd tau = VectorXd::Zero(7);
  std::vector<RigidOutput> out;
  std::vector<RigidInput> in;
  std::int64_t sequence = 0;

  explicit RigidLoop(RigidPipelineConfig c) : pipe(model, std::move(c)) { plant.set_state(q0, VectorXd::Zero(7)); }
  static RigidPipelineConfig defaults() { return RigidPipelineConfig::defaults(*testing::builtin("lwr3")); }

  template <class Edit>
  void run(int ticks, Edit edit, int lose_at = -1, bool with_sequence = true) {
    for (int k = 0; k < ticks; ++k) {
      if (k == lose_at) {  // this period's measurement is lost: the plant runs on, the counter too
        plant.step(kDt, tau);
        ++sequence;
      }
      RigidInput i;
      i.n = 7;
      const double t = plant.t(), w = M_PI;
      for (int j = 0; j < 7; ++j) {
        i.q[j] = plant.q()[j];
        i.qd[j] = plant.qd()[j];
        i.tau_applied[j] = tau[j];
        i.q_d[j] = q0[j] + 0.3 * std::sin(w * t);
        i.qd_d[j] = 0.3 * w * std::cos(w * t);
        i.qdd_d[j] = -0.3 * w * w * std::sin(w * t);
      }
      i.sequence = with_sequence ? sequence : -1;
      edit(k, i);
      RigidOutput o;
      pipe.tick(i, o);
      in.push_back(i);
      out.push_back(o);
      tau = Eigen::Map<const VectorXd>(o.tau_cmd, 7);
      plant.step(kDt, tau);
      ++sequence;
    }
  }
  void run(int ticks) {
    run(ticks, [](int, RigidInput&) {});
  }
  double max_r(int from, int to) const {
    double m = 0.0;
    for (int k = from; k < to; ++k) m = std::max(m, Eigen::Map<const VectorXd>(out[k].r, 7).cwiseAbs().maxCoeff());
    return m;
  }
};

// The FAULT contract: brake, command = g(last good q) - D_fault qd within the limits.
void expect_safe_fault(const RigidLoop& L, int k, Status why) {
  const RigidOutput& o = L.out[k];
  EXPECT_EQ(o.status, why) << k;
  EXPECT_EQ(o.state, OperationState::fault) << k;
  EXPECT_TRUE(o.brake) << k;
  const VectorXd tau = Eigen::Map<const VectorXd>(o.tau_cmd, 7);
  EXPECT_TRUE(tau.allFinite());
  EXPECT_LE((tau.cwiseAbs() - L.model->tau_max()).maxCoeff(), 0.0);
}

TEST(Faults, RepeatedSampleFaultsInTheSameTickAndNeedsAReset) {
  RigidLoop L(RigidLoop::defaults());
  L.run(400, [](int k, RigidInput& i) {
    if (k == 200) i.sequence -= 1;            // the previous frame delivered again
    if (k == 300) i.request = Request::reset;  // leave FAULT
  });
  for (int k = 0; k < 200; ++k) ASSERT_EQ(L.out[k].state, OperationState::normal) << k;
  expect_safe_fault(L, 200, Status::stale_input);
  // later good samples do not leave FAULT by themselves
  for (int k = 201; k < 300; ++k) ASSERT_EQ(L.out[k].state, OperationState::fault) << k;
  for (int k = 300; k < 400; ++k) ASSERT_EQ(L.out[k].state, OperationState::normal) << k;
  // the supervisor logged the cause
  Event e;
  bool logged = false;
  while (L.pipe.events().pop(e)) logged |= e.cause == EventCause::fault && e.status == Status::stale_input && e.tick == 200;
  EXPECT_TRUE(logged);
}

TEST(Faults, LostSampleIsSpannedExactlyWithTheSequenceAndFaultsBeyondTheGap) {
  // A lost measurement (the counter jumps by 2): with max_sample_gap = 2 the observers integrate
  // over the real 2 ms and the free-motion residual stays at its floor; without a sequence
  // number the pipeline must assume 1 ms and the residual shows the lost period.
  RigidPipelineConfig c = RigidLoop::defaults();
  c.input.max_sample_gap = 2;
  RigidLoop exact(c), blind(c), strict(RigidLoop::defaults());
  const auto none = [](int, RigidInput&) {};
  exact.run(600, none, 300, true);
  blind.run(600, none, 300, false);
  strict.run(600, none, 300, true);
  const double floor = exact.max_r(0, 300), after = exact.max_r(300, 600), wrong = blind.max_r(300, 600);
  std::printf("lost sample at 300: max |r| before %.2e, after (sequence) %.2e, after (no sequence) %.2e N m\n", floor,
              after, wrong);
  for (int k = 0; k < 600; ++k) ASSERT_EQ(exact.out[k].status, Status::ok) << k;
  EXPECT_LT(after, 10 * floor + 1e-6);
  EXPECT_GT(wrong, 100 * after);
  expect_safe_fault(strict, 300, Status::sample_gap);
}

TEST(Faults, EncoderJumpFaultsWhileUncheckedItKicksTheCommand) {
  // One sample of joint 2 read 0.1 rad off (a glitch, then back). The residual hardly sees it
  // (q enters r only through M(q), C and g(q) over one period); the PD law does: a kick of
  // about K_P * 0.1 rad for one period. The check turns it into FAULT instead.
  const auto jump = [](int k, RigidInput& i) {
    if (k == 250) i.q[1] += 0.1;
  };
  RigidLoop checked(RigidLoop::defaults());
  checked.run(300, jump);
  expect_safe_fault(checked, 250, Status::implausible_input);
  RigidPipelineConfig off = RigidLoop::defaults();
  off.input.max_speed_factor = kInf;
  RigidLoop unchecked(off), clean(off);
  unchecked.run(300, jump);
  clean.run(300);
  const double kick = std::abs(unchecked.out[250].tau_cmd[1] - clean.out[250].tau_cmd[1]);
  const double expected = std::min(off.K_P[1] * 0.1, unchecked.model->tau_max()[1]);
  std::printf("encoder jump 0.1 rad unchecked: command kick %.1f N m (K_P * 0.1 rad = %.1f N m), max |r| %.2f N m "
              "against a threshold of %.1f N m\n",
              kick, off.K_P[1] * 0.1, unchecked.max_r(250, 300), unchecked.out[250].threshold[1]);
  EXPECT_GT(kick, 0.5 * expected);
  for (int k = 250; k < 300; ++k) EXPECT_FALSE(unchecked.out[k].collision) << k;
}

TEST(Faults, FiniteInputThatOverflowsTheLawFaults) {
  // Found by fuzzing (tests/fuzz/corpus/fuzz_rigid_tick): a desired velocity of 1e300 is finite,
  // but the feedforward overflows; the command was NaN with status ok. Now: FAULT, finite command.
  RigidLoop L(RigidLoop::defaults());
  L.run(60, [](int k, RigidInput& i) {
    if (k == 50) i.qd_d[2] = 1e300;
  });
  expect_safe_fault(L, 50, Status::not_finite);
}

TEST(Faults, TorqueRateLimitHoldsOnEveryTickThroughAFault) {
  RigidPipelineConfig c = RigidLoop::defaults();
  c.tau_rate_max = VectorXd::Constant(7, 500.0);  // [N m/s]: 0.5 N m per 1 ms tick
  RigidLoop L(c);
  L.run(500, [](int k, RigidInput& i) {
    if (k >= 100 && k < 110) i.q_d[1] += 0.5;  // a reference step: the PD asks for a torque jump
    if (k == 300) i.qd[3] = NAN;               // a fault: the safe command is rate-limited too
  });
  int limited = 0;
  for (int k = 0; k < 500; ++k) {
    const VectorXd step = Eigen::Map<const VectorXd>(L.out[k].tau_cmd, 7) - Eigen::Map<const VectorXd>(L.in[k].tau_applied, 7);
    ASSERT_LE(step.cwiseAbs().maxCoeff(), 0.5 + 1e-12) << k;
    limited += L.out[k].saturated;
  }
  EXPECT_EQ(L.out[300].state, OperationState::fault);
  EXPECT_GT(limited, 5);  // the limit did act
}

TEST(Faults, DeadlineMissesInARowFaultAtTheConfiguredCount) {
  RigidPipelineConfig c = RigidLoop::defaults();
  c.input.max_deadline_misses = 3;
  RigidLoop L(c);
  L.run(200, [](int k, RigidInput& i) {
    i.deadline_missed = (k >= 50 && k < 52) || (k >= 100 && k < 103);  // 2 in a row, then 3
    if (k == 150) i.request = Request::reset;
  });
  for (int k = 0; k < 102; ++k) ASSERT_EQ(L.out[k].state, OperationState::normal) << k;
  expect_safe_fault(L, 102, Status::deadline_missed);
  EXPECT_EQ(L.out[149].state, OperationState::fault);
  EXPECT_EQ(L.out[150].state, OperationState::normal);
}

// The lwr3 at rest (gravity held) ticked by a 5 ms PeriodicRunner; step k sleeps stall_ms(k) ms
// after its tick; the sequence number is the cycle index, or the release count (what a drive's
// counter shows, skipped releases included).
struct RestingLoop {
  RunnerReport report;
  std::vector<RigidOutput> out;
  std::vector<CycleInfo> info;
};
RestingLoop run_resting_loop(int cycles, int max_deadline_misses, const std::function<int(std::int64_t)>& stall_ms,
                             bool sequence_is_release) {
  auto model = testing::builtin("lwr3");
  RigidPipelineConfig c = RigidPipelineConfig::defaults(*model);
  c.dt = 5e-3;
  c.input.max_deadline_misses = max_deadline_misses;
  RigidPipeline pipe(model, c);
  RunnerOptions opt;
  opt.period = 5e-3;
  opt.realtime_priority = false;
  opt.lock_memory = false;
  PeriodicRunner runner(opt);
  RigidInput in;
  in.n = 7;
  const VectorXd q0 = (VectorXd(7) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  VectorXd g(7);
  EXPECT_EQ(Dynamics(model).gravity(q0, g), Status::ok);
  for (int j = 0; j < 7; ++j) in.q[j] = in.q_d[j] = q0[j], in.tau_applied[j] = g[j];  // at rest, gravity held
  RestingLoop r;
  r.out.reserve(cycles);
  r.info.reserve(cycles);
  r.report = runner.run(cycles, [&](const CycleInfo& info) {
    in.deadline_missed = info.previous_missed;
    in.sequence = sequence_is_release ? info.release : info.index;
    RigidOutput out;
    pipe.tick(in, out);
    r.out.push_back(out);
    r.info.push_back(info);
    if (const int ms = stall_ms(info.index); ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(ms));
    return true;
  });
  return r;
}

TEST(Faults, RunnerWithInjectedOverrunsSendsThePipelineToFault) {
  // A 5 ms loop whose steps 10, 11 and 12 take 12 ms: the runner flags the overruns, the
  // pipeline counts them and faults at the third flag, cycle 13.
  const RestingLoop r = run_resting_loop(20, 3, [](std::int64_t k) { return k >= 10 && k <= 12 ? 12 : 0; }, false);
  EXPECT_EQ(r.report.cycles, 20);
  EXPECT_GE(r.report.deadline_misses, 3);
  EXPECT_GE(r.report.max_misses_in_row, 3);
  EXPECT_GE(r.report.skipped_releases, 3);  // 12 ms overruns of a 5 ms period pass over releases
  EXPECT_GE(r.report.step.max_ns(), 12'000'000);
  ASSERT_EQ(r.out.size(), 20u);
  EXPECT_EQ(r.out[13].state, OperationState::fault);
  EXPECT_EQ(r.out[13].status, Status::deadline_missed);
  for (int k = 0; k < 11; ++k) EXPECT_EQ(r.out[k].state, OperationState::normal) << k;
}

TEST(Faults, LatencyHistogramQuantilesAreBinEdges) {
  LatencyHistogram h;
  for (int i = 1; i <= 1000; ++i) h.add(i * 1000 - 500);  // one sample in each 1 us bin, 0.5 .. 999.5 us
  h.add(5'000'000);                                       // one in the overflow bin
  EXPECT_EQ(h.count(), 1001);
  EXPECT_EQ(h.quantile_ns(0.5), 501'000);  // the 501st sample's bin ends at 501 us
  EXPECT_EQ(h.quantile_ns(0.07), 71'000);  // 0.07 * 1001 = 70.07: the 71st sample (no rounding slip)
  EXPECT_EQ(h.quantile_ns(1.0), 5'000'000);
  EXPECT_EQ(h.max_ns(), 5'000'000);
  EXPECT_EQ(h.bin(LatencyHistogram::kBins), 1);
}

// ---- elastic joints ----------------------------------------------------------------------------

struct ElasticLoop {
  std::shared_ptr<const RobotModel> model = testing::builtin("lwr3");
  ElasticPipeline pipe;
  ElasticPlant plant;
  VectorXd q0 = testing::deg({60, 31, -78, 23, 158, -15, -15});
  std::vector<ElasticOutput> out;

  explicit ElasticLoop(ElasticPipelineConfig c)
      : pipe(model, std::move(c)), plant(model, ElasticPlant::substeps_for(*model, 1.0 / 3000)) {
    plant.set_static(q0);
  }
  template <class Edit>
  void run(int ticks, Edit edit) {
    const double dt = pipe.clock().joint_dt();
    for (int k = 0; k < ticks; ++k) {
      ElasticInput in;
      in.n = 7;
      for (int j = 0; j < 7; ++j) {
        in.theta[j] = plant.theta()[j];
        in.tau_J[j] = plant.tau_J()[j];
        in.q_d[j] = q0[j];
      }
      in.sequence = k;
      edit(k, in);
      ElasticOutput o;
      pipe.tick(in, o);
      out.push_back(o);
      plant.step(dt, Eigen::Map<const VectorXd>(o.tau_cmd, 7));
    }
  }
  double max_r(int j) const {
    double m = 0.0;
    for (const ElasticOutput& o : out) m = std::max(m, std::abs(o.r[j]));
    return m;
  }
};

ElasticPipelineConfig elastic_defaults() { return ElasticPipelineConfig::defaults(*testing::builtin("lwr3"), Strategy::reflex_torque); }

TEST(Faults, ElasticTorqueBeyondTheSensorRangeAndRepeatedSamplesFault) {
  ElasticLoop range(elastic_defaults());
  const double tau_max = range.model->tau_max()[1];
  range.run(600, [&](int k, ElasticInput& in) {
    if (k == 300) in.tau_J[1] = 2.5 * tau_max;
  });
  EXPECT_EQ(range.out[299].state, OperationState::normal);
  EXPECT_EQ(range.out[300].status, Status::implausible_input);
  EXPECT_EQ(range.out[300].state, OperationState::fault);
  EXPECT_TRUE(range.out[300].brake);
  ElasticLoop stale(elastic_defaults());
  stale.run(600, [](int k, ElasticInput& in) {
    if (k == 301) in.sequence = 300;  // joint tick 301 is not a high-level tick: FAULT at once all the same
  });
  EXPECT_EQ(stale.out[301].status, Status::stale_input);
  EXPECT_EQ(stale.out[301].state, OperationState::fault);
  ElasticPipelineConfig gap = elastic_defaults();
  gap.input.max_sample_gap = 2;
  EXPECT_THROW(ElasticPipeline(testing::builtin("lwr3"), gap), std::invalid_argument);
}

TEST(Faults, ElasticTorqueSpikeInsideTheRangeEntersTheResidualLinearly) {
  // A one-sample spike of A on tau_J of joint 2 passes the range check. Its mark on r_EJ is
  // linear in A (the observer is linear in tau_J), which gives the smallest spike that fakes a
  // collision: threshold / (peak response per N m), about 8 N m on the lwr3's joint 2, since
  // the spike passes through q = theta - K^-1 tau_J and the differentiated link velocity.
  auto peak_for = [](double A, int min_samples = 1) {
    ElasticPipelineConfig c = elastic_defaults();
    c.detection.min_samples = min_samples;
    ElasticLoop L(c);
    L.run(900, [&](int k, ElasticInput& in) {
      if (k == 600) in.tau_J[1] += A;
    });
    bool collision = false;
    for (const ElasticOutput& o : L.out) collision |= o.collision;
    return std::make_pair(L.max_r(1), collision);
  };
  const auto [r0, c0] = peak_for(0.0);
  const auto [r1, c1] = peak_for(10.0);
  const auto [r2, c2] = peak_for(20.0);
  const double per_Nm = (r1 - r0) / 10.0, threshold = 0.1 * testing::builtin("lwr3")->tau_max()[1];
  std::printf("tau_J spike on joint 2: peak |r| %.3f / %.3f / %.3f N m for 0 / 10 / 20 N m; %.4f per N m; "
              "a spike fakes a collision from %.0f N m (threshold %.1f N m)\n",
              r0, r1, r2, per_Nm, threshold / per_Nm, threshold);
  EXPECT_FALSE(c0);
  EXPECT_NEAR((r2 - r0) / (r1 - r0), 2.0, 0.02);
  const auto [r_over, c_over] = peak_for(1.2 * threshold / per_Nm);
  EXPECT_TRUE(c_over);
  const auto [r_under, c_under] = peak_for(0.8 * threshold / per_Nm);
  EXPECT_FALSE(c_under);
  (void)c1, (void)c2, (void)r_over, (void)r_under;
  // the spike's mark is one high-level sample wide: a debounce of two samples ignores a spike
  // five times the smallest one that fakes a collision without it
  const auto [r_debounced, c_debounced] = peak_for(5 * threshold / per_Nm, 2);
  EXPECT_FALSE(c_debounced);
  (void)r_debounced;
}

// ---- found by review: each of these once let a bad sample through or kept good ones out -------

TEST(Faults, OneBadSampleDoesNotMakeTheNextGoodOneAGap) {
  RigidLoop L(RigidLoop::defaults());
  L.run(300, [](int k, RigidInput& i) {
    if (k == 100) i.q[2] = NAN;
    if (k == 200) i.request = Request::reset;
  });
  expect_safe_fault(L, 100, Status::not_finite);
  for (int k = 101; k < 200; ++k) {
    ASSERT_EQ(L.out[k].status, Status::ok) << k;  // not sample_gap: the NaN sample was received
    ASSERT_EQ(L.out[k].state, OperationState::fault) << k;
  }
  for (int k = 200; k < 300; ++k) ASSERT_EQ(L.out[k].state, OperationState::normal) << k;
}

TEST(Faults, AVelocityBeyondTheBoundCannotExcuseAJump) {
  // rigid: a finite but absurd measured velocity is itself implausible
  RigidLoop rigid(RigidLoop::defaults());
  rigid.run(60, [](int k, RigidInput& i) {
    if (k == 50) i.qd[0] = 1e6, i.q[0] += 5.0;
  });
  expect_safe_fault(rigid, 50, Status::implausible_input);
  // elastic without measured theta_dot: steps growing 1.9x per tick are refused at once (the
  // differentiated velocity does not widen the bound any more)
  ElasticLoop elastic(elastic_defaults());
  double step = 0.003;
  int first_bad = -1;
  elastic.run(400, [&](int k, ElasticInput& in) {
    if (k >= 300) {
      static double offset = 0.0;
      offset += step, step *= 1.9;
      in.theta[0] += offset;
    }
  });
  for (int k = 300; k < 400 && first_bad < 0; ++k)
    if (elastic.out[k].status == Status::implausible_input) first_bad = k;
  EXPECT_GE(first_bad, 300);
  EXPECT_LE(first_bad, 303);
  EXPECT_EQ(elastic.out[399].state, OperationState::fault);
}

TEST(Faults, AppliedTorqueBeyondTheRangeFaultsAndNoCommandLeavesTheLimits) {
  RigidPipelineConfig c = RigidLoop::defaults();
  c.tau_rate_max = VectorXd::Constant(7, 1000.0);
  RigidLoop L(c);
  L.run(60, [&](int k, RigidInput& i) {
    if (k == 50) i.tau_applied[1] = 3.0 * L.model->tau_max()[1];
  });
  expect_safe_fault(L, 50, Status::implausible_input);  // also checks |tau_cmd| <= tau_max
}

TEST(Faults, ARefusedResetKeepsTheReferenceSampleAndNegativeSequencesAreStale) {
  RigidLoop L(RigidLoop::defaults());
  L.run(120, [](int k, RigidInput& i) {
    if (k == 100) i.sequence -= 1;  // stale: FAULT
    if (k == 101) i.q[0] = NAN, i.request = Request::reset;  // refused: bad input
    if (k == 102) i.q[0] += 0.8;    // a jump right after the refused reset
    if (k == 110) i.sequence = -7;  // not a counter value
  });
  expect_safe_fault(L, 100, Status::stale_input);
  EXPECT_EQ(L.out[101].state, OperationState::fault);
  expect_safe_fault(L, 102, Status::implausible_input);
  expect_safe_fault(L, 110, Status::stale_input);
}

TEST(Faults, ALongStallIsASampleGapWhenTheSequenceFollowsTheReleases) {
  // One 40 ms stall of a 5 ms loop is a single overrun; the release count (what a drive's
  // counter shows) jumps by 9 over it, and the pipeline faults with sample_gap.
  const RestingLoop r = run_resting_loop(12, 3, [](std::int64_t k) { return k == 5 ? 40 : 0; }, true);
  EXPECT_GE(r.report.skipped_releases, 7);
  EXPECT_GE(r.info[6].skipped, 7);
  EXPECT_EQ(r.out[6].status, Status::sample_gap);
  for (int k = 0; k < 6; ++k) EXPECT_EQ(r.out[k].status, Status::ok) << k;
}


// Both pipelines admit their samples through the one SafetyFrame (rt/safety_frame.hpp): the same
// bad input at the same tick gives the same status and FAULT in both, including the order of
// the checks when two fail at once (the sample's plausibility is reported before the timing).
TEST(Faults, BothPipelinesJudgeTheSameBadInputAlike) {
  struct Case {
    const char* what;
    Status expected;
    int bad_tick;
    // edits sample k: (k, n, sequence, a position, a measured torque, its limit, deadline_missed)
    void (*edit)(int k, int& n, std::int64_t& sequence, double& q, double& tau, double tau_max, bool& missed);
  };
  const Case cases[] = {
      {"NaN position", Status::not_finite, 300,
       [](int k, int&, std::int64_t&, double& q, double&, double, bool&) {
         if (k == 300) q = std::nan("");
       }},
      {"wrong size", Status::wrong_size, 300,
       [](int k, int& n, std::int64_t&, double&, double&, double, bool&) {
         if (k == 300) n = 6;
       }},
      {"repeated sample", Status::stale_input, 301,
       [](int k, int&, std::int64_t& s, double&, double&, double, bool&) {
         if (k == 301) s = 300;
       }},
      {"torque beyond the range", Status::implausible_input, 300,
       [](int k, int&, std::int64_t&, double&, double& tau, double tau_max, bool&) {
         if (k == 300) tau = 2.5 * tau_max;
       }},
      {"three overruns in a row", Status::deadline_missed, 300,
       [](int k, int&, std::int64_t&, double&, double&, double, bool& missed) { missed = k >= 298 && k <= 300; }},
      {"overruns and an implausible torque at once", Status::implausible_input, 300,
       [](int k, int&, std::int64_t&, double&, double& tau, double tau_max, bool& missed) {
         missed = k >= 298 && k <= 300;
         if (k == 300) tau = 2.5 * tau_max;
       }},
  };
  for (const Case& c : cases) {
    RigidLoop rigid(RigidLoop::defaults());
    rigid.run(c.bad_tick + 5, [&](int k, RigidInput& in) {
      c.edit(k, in.n, in.sequence, in.q[2], in.tau_applied[1], rigid.model->tau_max()[1], in.deadline_missed);
    });
    ElasticLoop elastic(elastic_defaults());
    elastic.run(c.bad_tick + 5, [&](int k, ElasticInput& in) {
      c.edit(k, in.n, in.sequence, in.theta[2], in.tau_J[1], elastic.model->tau_max()[1], in.deadline_missed);
    });
    for (int k = 0; k < c.bad_tick; ++k) {
      ASSERT_EQ(rigid.out[k].status, Status::ok) << c.what << " rigid " << k;
      ASSERT_EQ(elastic.out[k].status, Status::ok) << c.what << " elastic " << k;
    }
    EXPECT_EQ(rigid.out[c.bad_tick].status, c.expected) << c.what;
    EXPECT_EQ(elastic.out[c.bad_tick].status, c.expected) << c.what;
    EXPECT_EQ(rigid.out[c.bad_tick].state, OperationState::fault) << c.what;
    EXPECT_EQ(elastic.out[c.bad_tick].state, OperationState::fault) << c.what;
    EXPECT_TRUE(rigid.out[c.bad_tick].brake && elastic.out[c.bad_tick].brake) << c.what;
    // FAULT holds until a reset, in both
    EXPECT_EQ(rigid.out[c.bad_tick + 4].state, OperationState::fault) << c.what;
    EXPECT_EQ(elastic.out[c.bad_tick + 4].state, OperationState::fault) << c.what;
  }
}

}  // namespace
}  // namespace safereflex
