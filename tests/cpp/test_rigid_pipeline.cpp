// The rigid per-cycle pipeline in closed loop with the RK4 plant: a known external torque
// pulse is seen by r as its exact low-pass, detected at the ideal instant, isolated, reacted to
// along Fig. 1 (REFLEX, DISSIPATION, STOPPED, resume); plus faults, determinism and the
// real-time contract (no allocation over 10^4 ticks).
#include "safereflex/rt/rigid_pipeline.hpp"

#include <gtest/gtest.h>

#include <limits>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "alloc_guard.hpp"
#include "safereflex/detection/identification.hpp"
#include "safereflex/sim/rigid_plant.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::VectorXd;
constexpr double kDt = 1e-3;

// A raised-cosine pulse of external joint torque: amplitude * direction over [t0, t0 + width].
struct Pulse {
  VectorXd direction;
  double t0 = 0.2, width = 0.15;
  double shape(double t) const {
    if (t < t0 || t > t0 + width) return 0.0;
    return 0.5 * (1.0 - std::cos(2.0 * M_PI * (t - t0) / width));
  }
  VectorXd at(double t) const { return shape(t) * direction; }
};

// The exact low-pass K/(s + K) of the pulse, by fine exponential steps (the reference).
VectorXd ideal_lowpass(const Pulse& p, double K, double t_end, double fine = 1e-6) {
  double shape_y = 0.0;
  for (double t = 0.0; t < t_end - 0.5 * fine; t += fine) {
    const double a = std::exp(-K * fine), u = 0.5 * (p.shape(t) + p.shape(t + fine));
    shape_y = a * shape_y + (1.0 - a) * u;
  }
  return shape_y * p.direction;
}

struct ScenarioRun {
  std::vector<RigidOutput> out;
  std::vector<VectorXd> qd, tau_K;  // the plant's velocity and external torque at each tick
  std::vector<Event> events;      // the state transitions and refusals
  std::vector<Event> classified;  // the contact classes decided (EventCause::classified)
  std::size_t allocations = 0;
};

RigidInput input_from(const RigidPlant& plant, const VectorXd& tau_applied, const VectorXd& q_d) {
  RigidInput in;
  in.n = static_cast<int>(q_d.size());
  for (int j = 0; j < in.n; ++j) {
    in.q[j] = plant.q()[j];
    in.qd[j] = plant.qd()[j];
    in.tau_applied[j] = tau_applied[j];
    in.q_d[j] = q_d[j];
  }
  return in;
}

// lwr3 holding q0 (NORMAL, PD + gravity), hit by the pulse; `requests` maps tick -> request.
ScenarioRun run_scenario(const Pulse& pulse, int ticks, std::vector<std::pair<int, Request>> requests = {},
                 int nan_at = -1, const RigidPipelineConfig* config = nullptr) {
  auto model = testing::builtin("lwr3");
  const int n = model->dof();
  RigidPipelineConfig c = config ? *config : RigidPipelineConfig::defaults(*model);
  // the 30 N m pulse and the undamped reflex drive the plant (which has no drive limits) past
  // 10 qd_max on joint 3 (22 rad/s; 58 rad/s at the peak): no real lwr3 can, so the input
  // monitor's velocity and encoder-jump checks are off in these scenarios
  c.input.max_speed_factor = std::numeric_limits<double>::infinity();
  // the scripted pulse is an active source, classified intended: these scenarios test the paper's
  // Fig. 1 machine, so the reaction of an intended contact (GUIDED) is off unless a config says
  // otherwise (GUIDED in closed loop: tests/cpp/test_guidance.cpp)
  if (!config) c.guidance.enabled = false;
  RigidPipeline pipe(model, c);
  RigidPlant plant(model, 8);
  const VectorXd q0 = (VectorXd(n) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  plant.set_state(q0, VectorXd::Zero(n));
  VectorXd tau = VectorXd::Zero(n);
  ScenarioRun run;
  RigidOutput out;
  for (int k = 0; k < ticks; ++k) {
    RigidInput in = input_from(plant, tau, q0);
    run.qd.push_back(plant.qd());
    run.tau_K.push_back(pulse.at(k * kDt));
    for (const auto& [at, req] : requests)
      if (at == k) in.request = req;
    if (k == nan_at) in.q[2] = NAN;
    {
      testing::AllocationGuard guard;
      pipe.tick(in, out);
      run.allocations += guard.count();
    }
    run.out.push_back(out);
    Event e;
    while (pipe.events().pop(e)) (e.cause == EventCause::classified ? run.classified : run.events).push_back(e);
    tau = Eigen::Map<const VectorXd>(out.tau_cmd, n);
    plant.step(kDt, tau, [&](double t, const VectorXd&, const VectorXd&, VectorXd& tau_K) { tau_K = pulse.at(t); });
  }
  return run;
}

Pulse link3_pulse() {
  // a push on link 3 (0-based: the body moved by joint 3) reaches joints 0..3 only
  Pulse p;
  p.direction = (VectorXd(7) << 8.0, -30.0, 6.0, 25.0, 0.0, 0.0, 0.0).finished();
  return p;
}

TEST(RigidPipeline, ResidualIsTheExactLowPassAndDetectionIsOnTime) {
  const Pulse pulse = link3_pulse();
  const double K = 25.0, peak = pulse.direction.cwiseAbs().maxCoeff();
  // the pulse alone, without reaction: the residual must follow it through K/(s + K)
  ScenarioRun run = run_scenario(pulse, 400);
  double worst = 0.0, leak = 0.0;
  for (int k = 0; k < 400; ++k) {
    const VectorXd r = Eigen::Map<const VectorXd>(run.out[k].r, 7);
    if (run.out[k].state != OperationState::normal) break;  // before the reaction changes the motion
    worst = std::max(worst, (r - ideal_lowpass(pulse, K, k * kDt)).cwiseAbs().maxCoeff());
    leak = std::max(leak, r.tail(3).cwiseAbs().maxCoeff());
  }
  // detection: the first tick where the ideal low-pass crosses a threshold, plus at most one
  const VectorXd r_low = 0.1 * testing::builtin("lwr3")->tau_max();
  int ideal_tick = -1, detected_tick = -1;
  for (int k = 0; k < 400 && ideal_tick < 0; ++k)
    if ((ideal_lowpass(pulse, K, k * kDt).cwiseAbs() - r_low).maxCoeff() > 0) ideal_tick = k;
  for (int k = 0; k < 400 && detected_tick < 0; ++k)
    if (run.out[k].collision) detected_tick = k;
  std::printf("pulse on link 3: max |r - ideal| = %.3g N m = %.3g %% of peak; leak to joints 4-6 %.2g %%;"
              " detected at tick %d, ideal %d\n",
              worst, 100 * worst / peak, 100 * leak / peak, detected_tick, ideal_tick);
  EXPECT_LT(worst, 0.01 * peak);
  EXPECT_LT(leak, 0.002 * peak);
  ASSERT_GE(ideal_tick, 0);
  EXPECT_GE(detected_tick, ideal_tick - 1);
  EXPECT_LE(detected_tick, ideal_tick + 1);
  EXPECT_EQ(run.out[detected_tick].isolated_link, 3);
  EXPECT_EQ(run.allocations, 0u);
}

TEST(RigidPipeline, ReactsAlongFigureOneAndResumesOnlyOnRequest) {
  const Pulse pulse = link3_pulse();
  // 10^4 ticks through every state, each tick under the allocation guard
  ScenarioRun run = run_scenario(pulse, 10000, {{2500, Request::resume}});
  // the states visited, in order
  std::vector<EventCause> causes;
  for (const Event& e : run.events) causes.push_back(e.cause);
  ASSERT_GE(causes.size(), 4u);
  EXPECT_EQ(causes[0], EventCause::collision);
  EXPECT_EQ(run.events[0].isolated_link, 3);
  EXPECT_EQ(run.events[0].from, OperationState::normal);
  EXPECT_EQ(causes[1], EventCause::residual_low);
  EXPECT_EQ(causes[2], EventCause::motion_stopped);
  EXPECT_EQ(causes[3], EventCause::resume);
  EXPECT_EQ(run.events[3].tick, 2500);
  // the pulse is a scripted torque, an active source: the contact is classified intended, once,
  // after the flag rose and before the reflex ended (detection/contact_classifier.hpp)
  ASSERT_EQ(run.classified.size(), 1u);
  EXPECT_EQ(run.classified[0].kind, ContactClass::intended);
  EXPECT_GE(run.classified[0].tick, run.events[0].tick);
  EXPECT_LE(run.classified[0].tick, run.events[1].tick);
  EXPECT_EQ(run.out[run.classified[0].tick].decided_tick, run.classified[0].tick);
  EXPECT_EQ(run.out[run.classified[0].tick].kind, ContactClass::intended);
  std::printf("classified %s at tick %lld (%s), %lld ticks after the flag\n", to_string(run.classified[0].kind),
              (long long)run.classified[0].tick, to_string(run.out[run.classified[0].tick].kind_rule),
              (long long)(run.classified[0].tick - run.events[0].tick));
  // during the reflex the arm yields: it moves along the contact torque (sigma = qd^T tau_K > 0)
  const int hit = static_cast<int>(run.events[0].tick), low = static_cast<int>(run.events[1].tick);
  double max_sigma = 0.0;
  for (int k = hit; k < low; ++k) max_sigma = std::max(max_sigma, run.out[k].sigma);
  EXPECT_GT(max_sigma, 0.0);
  // STOPPED: brake raised, stays until the request (no automatic restart), then NORMAL
  const int stop = static_cast<int>(run.events[2].tick);
  for (int k = stop; k < 2500; ++k) {
    ASSERT_EQ(run.out[k].state, OperationState::stopped) << k;
    ASSERT_TRUE(run.out[k].brake);
  }
  EXPECT_EQ(run.out[2500].state, OperationState::normal);
  EXPECT_FALSE(run.out[2500].brake);
  // every command within the limits
  const VectorXd tau_max = testing::builtin("lwr3")->tau_max();
  for (const RigidOutput& o : run.out)
    ASSERT_LE((Eigen::Map<const VectorXd>(o.tau_cmd, 7).cwiseAbs() - tau_max).maxCoeff(), 0.0);
  EXPECT_EQ(run.allocations, 0u);
  std::printf("events at ticks: collision %lld, residual_low %lld, motion_stopped %lld, resume %lld\n",
              (long long)run.events[0].tick, (long long)run.events[1].tick, (long long)run.events[2].tick,
              (long long)run.events[3].tick);
}

// With guidance on (the default), the same pulse (a scripted torque: an active source) is guided
// and released, and the pipeline returns to NORMAL by itself; every tick of the way, the return to
// the task included, allocates nothing.
TEST(RigidPipeline, NoAllocationThroughGuidedAndBack) {
  RigidPipelineConfig guided = RigidPipelineConfig::defaults(*testing::builtin("lwr3"));
  ASSERT_TRUE(guided.guidance.enabled);
  // a Cartesian level at the tool far above the pulse: its wrench estimate runs on every flagged tick
  guided.guidance.force_collision = Eigen::VectorXd::Constant(3, 1e4);
  guided.guidance.moment_collision = Eigen::VectorXd::Constant(3, 1e4);
  const ScenarioRun run = run_scenario(link3_pulse(), 3000, {}, -1, &guided);
  std::vector<EventCause> causes;
  for (const Event& e : run.events) causes.push_back(e.cause);
  EXPECT_EQ(causes, (std::vector<EventCause>{EventCause::collision, EventCause::guided, EventCause::released}));
  int rejoining = 0;
  for (const RigidOutput& o : run.out) rejoining += o.rejoining;
  EXPECT_GT(rejoining, 0) << "the return to the task never ran";
  EXPECT_EQ(run.out.back().state, OperationState::normal);
  EXPECT_EQ(run.allocations, 0u);
}

// The paper's reflex (18) has no damping: the joints the contact does not load can whip while the
// arm yields. D_reflex adds damping; the arm must still yield along the contact (sigma > 0).
TEST(RigidPipeline, ReflexDampingLimitsTheWhipAndStillYields) {
  auto peak_speed = [](const ScenarioRun& run) {
    const int hit = static_cast<int>(run.events[0].tick), low = static_cast<int>(run.events[1].tick);
    double qd = 0.0, sigma = 0.0;
    for (int k = hit; k < low; ++k) qd = std::max(qd, run.qd[k].cwiseAbs().maxCoeff()), sigma = std::max(sigma, run.out[k].sigma);
    return std::make_pair(qd, sigma);
  };
  RigidPipelineConfig damped = RigidPipelineConfig::defaults(*testing::builtin("lwr3"));  // D_reflex = K_D
  damped.guidance.enabled = false;  // the reflex is what is compared
  RigidPipelineConfig law18 = damped;
  law18.D_reflex.setZero();  // the paper's (18)
  const ScenarioRun paper = run_scenario(link3_pulse(), 700, {}, -1, &law18);
  const ScenarioRun with = run_scenario(link3_pulse(), 700, {}, -1, &damped);
  EXPECT_EQ(damped.D_reflex, damped.K_D) << "the default reflex is the damped one";
  const auto [qd_paper, sigma_paper] = peak_speed(paper);
  const auto [qd_damped, sigma_damped] = peak_speed(with);
  std::printf("peak joint speed in REFLEX: %.1f rad/s with (18), %.1f rad/s with D_reflex = K_D\n", qd_paper, qd_damped);
  EXPECT_LT(qd_damped, 0.5 * qd_paper);
  EXPECT_GT(sigma_damped, 0.0);
  EXPECT_EQ(with.events[0].isolated_link, 3);
}

// sigma (12) is the low-pass k_D/(s + k_D) of the contact power qd^T tau_K: compared with the exact
// filter of the sampled power (trapezoid per period) over the whole reaction, where the arm
// yields and the power is large.
TEST(RigidPipeline, EnergySignalFollowsTheContactPower) {
  ScenarioRun run = run_scenario(link3_pulse(), 700);
  const double k_D = 25.0;
  double ideal = 0.0, worst = 0.0, peak = 0.0;
  for (std::size_t k = 1; k < run.out.size(); ++k) {
    const double p0 = run.qd[k - 1].dot(run.tau_K[k - 1]), p1 = run.qd[k].dot(run.tau_K[k]);
    ideal += -std::expm1(-k_D * kDt) * (0.5 * (p0 + p1) - ideal);
    worst = std::max(worst, std::abs(run.out[k].sigma - ideal));
    peak = std::max(peak, std::abs(p1));
  }
  std::printf("sigma vs low-passed contact power: max error %.3g W = %.3g %% of the peak power %.3g W\n", worst,
              100 * worst / peak, peak);
  EXPECT_GT(peak, 1.0);  // the arm did yield under the contact
  EXPECT_LT(worst, 0.02 * peak);
}

// A constant force at a point on link 3 while the arm holds position (detection switched off):
// r settles to J_K^T F, and identification at the right link and point returns F.
TEST(RigidPipeline, IdentificationReturnsTheAppliedForce) {
  auto model = testing::builtin("lwr3");
  RigidPipelineConfig c = RigidPipelineConfig::defaults(*model);
  c.detection.r_low = 1e3 * model->tau_max();  // never detects: the arm stays in NORMAL
  c.supervisor.r_stop = 1.0;
  Dynamics dyn(model);
  const VectorXd q0 = (VectorXd(7) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  // stiff PD gains for this posture (omega = 60 rad/s, critically damped on the joint inertia)
  Eigen::MatrixXd M(7, 7);
  ASSERT_EQ(dyn.mass_matrix(q0, M), Status::ok);
  c.K_P = 3600.0 * M.diagonal();
  c.K_D = 120.0 * M.diagonal();
  RigidPipeline pipe(model, c);
  RigidPlant plant(model, 8);
  const Eigen::Vector3d F(12.0, -20.0, 8.0), point(0.02, 0.03, 0.12);
  const int link = 3;
  plant.set_state(q0, VectorXd::Zero(7));
  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, 7);
  const auto push = [&](double t, const VectorXd& q, const VectorXd&, VectorXd& tau_K) {
    if (dyn.point_jacobian(q, link, point, J) != Status::ok) throw std::runtime_error("jacobian");
    tau_K = std::min(1.0, t / 0.1) * J.bottomRows(3).transpose() * F;  // ramp to F in 0.1 s, then hold
  };
  VectorXd tau = VectorXd::Zero(7);
  RigidOutput out;
  for (int k = 0; k < 1000; ++k) {
    pipe.tick(input_from(plant, tau, q0), out);
    tau = Eigen::Map<const VectorXd>(out.tau_cmd, 7);
    plant.step(kDt, tau, push);
  }
  pipe.tick(input_from(plant, tau, q0), out);
  ASSERT_EQ(out.state, OperationState::normal);
  const VectorXd r = Eigen::Map<const VectorXd>(out.r, 7);
  VectorXd tau_K(7);
  push(1.0, plant.q(), plant.qd(), tau_K);
  ContactIdentifier ident(model);
  ContactEstimate right, wrong;
  ASSERT_EQ(ident.identify(plant.q(), r, link, point, ContactModel::force, right), Status::ok);
  ASSERT_EQ(ident.identify(plant.q(), r, link, Eigen::Vector3d(0.02, 0.03, -0.10), ContactModel::force, wrong), Status::ok);
  std::printf("|qd| = %.2g rad/s at the end; ", plant.qd().norm());
  std::printf("held force on link 3: |r - J^T F| / |J^T F| = %.2g, |F_hat - F| / |F| = %.2g (condition %.1f), fit residual "
              "%.2g (right point) vs %.2g N m (wrong point)\n",
              (r - tau_K).norm() / tau_K.norm(), (right.force - F).norm() / F.norm(), right.condition, right.fit_residual,
              wrong.fit_residual);
  EXPECT_LT((r - tau_K).norm(), 1e-8 * tau_K.norm());
  EXPECT_FALSE(right.ill_conditioned);
  EXPECT_LT((right.force - F).norm(), 1e-8 * F.norm());
  EXPECT_GT(wrong.fit_residual, 10.0 * right.fit_residual);
}

TEST(RigidPipeline, SameInputsGiveBitwiseIdenticalOutputs) {
  const Pulse pulse = link3_pulse();
  const ScenarioRun a = run_scenario(pulse, 1500, {{1200, Request::resume}}, 900);
  const ScenarioRun b = run_scenario(pulse, 1500, {{1200, Request::resume}}, 900);
  ASSERT_EQ(a.out.size(), b.out.size());
  for (std::size_t k = 0; k < a.out.size(); ++k) {
    const RigidOutput &x = a.out[k], &y = b.out[k];
    ASSERT_EQ(std::memcmp(x.tau_cmd, y.tau_cmd, sizeof x.tau_cmd), 0) << k;
    ASSERT_EQ(std::memcmp(x.r, y.r, sizeof x.r), 0) << k;
    ASSERT_EQ(std::memcmp(&x.sigma, &y.sigma, sizeof x.sigma), 0) << k;
    ASSERT_EQ(x.state, y.state) << k;
  }
  ASSERT_EQ(a.events.size(), b.events.size());
}

TEST(RigidPipeline, BadInputFaultsInTheSameTickWithASafeCommand) {
  auto model = testing::builtin("lwr3");
  RigidPipeline pipe(model, RigidPipelineConfig::defaults(*model));
  RigidPlant plant(model);
  const VectorXd q0 = VectorXd::LinSpaced(7, -0.4, 0.4);
  plant.set_state(q0, VectorXd::Constant(7, 0.1));
  RigidOutput out;
  RigidInput in = input_from(plant, VectorXd::Zero(7), q0);
  pipe.tick(in, out);
  ASSERT_EQ(out.state, OperationState::normal);
  VectorXd g(7);
  ASSERT_EQ(Dynamics(model).gravity(q0, g), Status::ok);
  // NaN in q: FAULT now, command = g(last good q) - D_fault qd, brake raised
  RigidInput bad = in;
  bad.q[4] = NAN;
  pipe.tick(bad, out);
  EXPECT_EQ(out.state, OperationState::fault);
  EXPECT_EQ(out.status, Status::not_finite);
  EXPECT_TRUE(out.brake);
  const VectorXd expected = g - pipe.config().D_fault.cwiseProduct(VectorXd::Constant(7, 0.1));
  EXPECT_LT((Eigen::Map<const VectorXd>(out.tau_cmd, 7) - expected).norm(), 1e-12);
  // wrong size: FAULT, gravity only (qd unusable)
  RigidInput wrong = in;
  wrong.n = 6;
  pipe.tick(wrong, out);
  EXPECT_EQ(out.status, Status::wrong_size);
  EXPECT_LT((Eigen::Map<const VectorXd>(out.tau_cmd, 7) - g).norm(), 1e-12);
  // good input again: stays in FAULT; a reset with bad input is refused, with good input granted
  pipe.tick(in, out);
  EXPECT_EQ(out.state, OperationState::fault);
  bad.request = Request::reset;
  pipe.tick(bad, out);
  EXPECT_EQ(out.state, OperationState::fault);
  in.request = Request::reset;
  pipe.tick(in, out);
  EXPECT_EQ(out.state, OperationState::normal);
  EXPECT_EQ(Eigen::Map<const VectorXd>(out.r, 7).norm(), 0.0);  // observers restarted here
  std::vector<EventCause> causes;
  Event e;
  while (pipe.events().pop(e)) causes.push_back(e.cause);
  EXPECT_EQ(causes, (std::vector<EventCause>{EventCause::fault, EventCause::reset_refused, EventCause::reset}));
}

TEST(RigidPipeline, ConfigErrorsNameTheField) {
  auto model = testing::builtin("lwr3");
  RigidPipelineConfig c = RigidPipelineConfig::defaults(*model);
  c.tau_dissipation[5] = 1e4;
  try {
    RigidPipeline pipe(model, c);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("tau_dissipation[5] = 10000: expected <= tau_max"), std::string::npos) << e.what();
  }
  c = RigidPipelineConfig::defaults(*model);
  c.supervisor.r_stop = 100.0;
  EXPECT_THROW(RigidPipeline(model, c), std::invalid_argument);
  c = RigidPipelineConfig::defaults(*model);
  c.K_R.resize(3);
  EXPECT_THROW(RigidPipeline(model, c), std::invalid_argument);
}

}  // namespace
}  // namespace safereflex
