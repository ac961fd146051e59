// The payload switch of both pipelines (RigidPipeline / ElasticPipeline::set_payload, forwarded by
// SafetyFrame::switch_payload) and of the closed-loop simulators (SimulationConfig::payloads):
//  - set before the first tick, a pipeline on the bare model runs bit for bit as one on
//    model.with_payload, through detection and every reaction, and allocates nothing;
//  - set while the arm moves, the observers are re-based: from the switch on the two residuals
//    differ only by the old difference decaying as e^{-K h} per tick (no step at the switch);
//  - a grasp during motion that the pipeline is told of raises nothing; the same grasp untold is
//    a false collision (why the switch exists).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <set>
#include <vector>

#include "alloc_guard.hpp"
#include "safereflex/rt/elastic_pipeline.hpp"
#include "safereflex/rt/rigid_pipeline.hpp"
#include "safereflex/sim/rigid_plant.hpp"
#include "safereflex/sim/simulation.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::Vector3d;
using Eigen::VectorXd;
constexpr double kDt = 1e-3;

std::shared_ptr<const RobotModel> lwr3() {
  static const auto m = testing::builtin("lwr3");
  return m;
}
Payload test_payload() {
  return {testing::kTestPayloadMass, testing::test_payload_com(), testing::test_payload_inertia()};
}
std::shared_ptr<const RobotModel> loaded_lwr3() {
  static const auto m = std::make_shared<const RobotModel>(testing::with_test_payload(*lwr3()));
  return m;
}

bool same(const double* a, const double* b, int n) { return std::memcmp(a, b, sizeof(double) * n) == 0; }
bool same(const RowMatrix& x, const RowMatrix& y) {
  return x.rows() == y.rows() && x.cols() == y.cols() && std::memcmp(x.data(), y.data(), sizeof(double) * x.size()) == 0;
}

std::vector<Event> drain(EventLog& log) {
  std::vector<Event> out;
  Event e;
  while (log.pop(e)) out.push_back(e);
  return out;
}

// The lwr3 holding q0 on the loaded plant, a raised-cosine torque pulse on link 3 at 0.2 s
// (REFLEX, DISSIPATION, STOPPED), a resume at 1.2 s; `a` drives the plant, `b` reads the same
// inputs. Every tick of both under an allocation guard.
struct Pair {
  std::vector<RigidOutput> a, b;
  std::vector<Event> events_a, events_b;
  std::size_t allocations = 0;
};
Pair run_pair(RigidPipeline& a, RigidPipeline& b, int ticks, int switch_at = -1) {
  const int n = 7;
  RigidPlant plant(loaded_lwr3(), 8);
  const VectorXd q0 = (VectorXd(n) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  const VectorXd dir = (VectorXd(n) << 8.0, -30.0, 6.0, 25.0, 0.0, 0.0, 0.0).finished();
  const auto pulse = [&](double t) { return t < 0.2 || t > 0.35 ? 0.0 : 0.5 * (1.0 - std::cos(2.0 * M_PI * (t - 0.2) / 0.15)); };
  // a slow swing of joints 0 and 1 (the motion the load's inertia shows in)
  const auto q_d = [&](double t, VectorXd& q, VectorXd& qd, VectorXd& qdd) {
    const double w = 2.0 * M_PI * 0.5;
    q = q0, qd.setZero(), qdd.setZero();
    for (int j : {0, 1}) q[j] += 0.3 * std::sin(w * t), qd[j] = 0.3 * w * std::cos(w * t), qdd[j] = -0.3 * w * w * std::sin(w * t);
  };
  plant.set_state(q0, VectorXd::Zero(n));
  VectorXd qr(n), qdr(n), qddr(n), tau(n);
  EXPECT_EQ(Dynamics(loaded_lwr3()).gravity(q0, tau), Status::ok);
  Pair run;
  RigidOutput oa, ob;
  for (int k = 0; k < ticks; ++k) {
    const double t = k * kDt;
    q_d(t, qr, qdr, qddr);
    RigidInput in;
    in.n = n;
    for (int j = 0; j < n; ++j)
      in.q[j] = plant.q()[j], in.qd[j] = plant.qd()[j], in.tau_applied[j] = tau[j], in.q_d[j] = qr[j],
      in.qd_d[j] = qdr[j], in.qdd_d[j] = qddr[j];
    if (k == 1200) in.request = Request::resume;
    {
      testing::AllocationGuard guard;
      if (k == switch_at) EXPECT_EQ(b.set_payload(test_payload()), Status::ok);
      a.tick(in, oa);
      b.tick(in, ob);
      run.allocations += guard.count();
    }
    run.a.push_back(oa), run.b.push_back(ob);
    tau = Eigen::Map<const VectorXd>(oa.tau_cmd, n);
    plant.step(kDt, tau, [&](double s, const VectorXd&, const VectorXd&, VectorXd& tau_K) { tau_K = pulse(s) * dir; });
  }
  run.events_a = drain(a.events()), run.events_b = drain(b.events());
  return run;
}

RigidPipelineConfig scenario_config(const RobotModel& model) {
  RigidPipelineConfig c = RigidPipelineConfig::defaults(model);
  c.input.max_speed_factor = std::numeric_limits<double>::infinity();  // the scripted pulse whips joint 3
  c.guidance.enabled = false;  // the scripted pulse reads as intended: Fig. 1's machine here
  return c;
}

TEST(PayloadSwitch, RigidPipelineSwitchedBeforeItsFirstTickIsTheLoadedOneBitForBit) {
  // both pipelines take the loaded model's default gains (the bare model's would differ)
  const RigidPipelineConfig c = scenario_config(*loaded_lwr3());
  RigidPipeline loaded(loaded_lwr3(), c), switched(lwr3(), c);
  const Pair run = run_pair(loaded, switched, 1600, /*switch_at=*/0);
  EXPECT_EQ(run.allocations, 0u);
  std::set<OperationState> visited;
  for (std::size_t k = 0; k < run.a.size(); ++k) {
    const RigidOutput &x = run.a[k], &y = run.b[k];
    ASSERT_TRUE(same(x.tau_cmd, y.tau_cmd, 7)) << k;
    ASSERT_TRUE(same(x.r, y.r, 7)) << k;
    ASSERT_EQ(std::memcmp(&x.sigma, &y.sigma, sizeof x.sigma), 0) << k;
    ASSERT_EQ(x.state, y.state) << k;
    visited.insert(x.state);
  }
  // the reactions ran on the load too: every state of Fig. 1 was visited
  for (OperationState s : {OperationState::normal, OperationState::reflex, OperationState::dissipation, OperationState::stopped})
    EXPECT_TRUE(visited.count(s)) << to_string(s);
  // the same events, and the switch logged at tick 0 with its mass
  ASSERT_EQ(run.events_b.size(), run.events_a.size() + 1);
  EXPECT_EQ(run.events_b[0].cause, EventCause::payload);
  EXPECT_EQ(run.events_b[0].tick, 0);
  EXPECT_EQ(run.events_b[0].payload_mass, testing::kTestPayloadMass);
  EXPECT_EQ(run.events_b[0].from, run.events_b[0].to);
  for (std::size_t i = 0; i < run.events_a.size(); ++i) {
    EXPECT_EQ(run.events_b[i + 1].cause, run.events_a[i].cause);
    EXPECT_EQ(run.events_b[i + 1].tick, run.events_a[i].tick);
  }
  EXPECT_EQ(switched.payload().mass, testing::kTestPayloadMass);
}

TEST(PayloadSwitch, SwitchedWhileMovingTheObserversCarryOnWithoutAStep) {
  // b runs on the bare model until tick 500 while the loaded arm swings: its residual reads the
  // missing load. From the switch on, both see the same samples with the same model, so the
  // difference of the residuals can only decay, exactly by e^{-K_I h} per tick (sigma: e^{-k_D h});
  // a switch that did not re-base the momentum would step r by about K_I (M_load - M) qd.
  const RigidPipelineConfig c = scenario_config(*loaded_lwr3());
  RigidPipeline loaded(loaded_lwr3(), c), switched(lwr3(), c);
  const int k0 = 150;  // before the pulse, while the joints swing
  const Pair run = run_pair(loaded, switched, 400, k0);
  EXPECT_EQ(run.allocations, 0u);
  const double a = std::exp(-c.K_I[0] * kDt), a_E = std::exp(-c.k_D * kDt);
  const auto diff = [&](int k) {
    return (Eigen::Map<const VectorXd>(run.b[k].r, 7) - Eigen::Map<const VectorXd>(run.a[k].r, 7)).eval();
  };
  const VectorXd before = diff(k0 - 1);
  std::printf("residual difference before the switch: %.3f N m (the load unknown to b)\n", before.cwiseAbs().maxCoeff());
  EXPECT_GT(before.cwiseAbs().maxCoeff(), 0.1);  // the load matters
  double worst = 0.0, worst_E = 0.0;
  for (int k = k0; k < 400; ++k) {
    const double scale = 1.0 + Eigen::Map<const VectorXd>(run.a[k].r, 7).cwiseAbs().maxCoeff();
    worst = std::max(worst, (diff(k) - a * diff(k - 1)).cwiseAbs().maxCoeff() / scale);
    const double dE = run.b[k].sigma - run.a[k].sigma, dE_prev = run.b[k - 1].sigma - run.a[k - 1].sigma;
    worst_E = std::max(worst_E, std::abs(dE - a_E * dE_prev) / (1.0 + std::abs(run.a[k].sigma)));
  }
  std::printf("after it: max |d_k - e^{-K h} d_k-1| = %.1e (r, relative), %.1e (sigma)\n", worst, worst_E);
  EXPECT_LT(worst, 1e-12);
  EXPECT_LT(worst_E, 1e-12);
}

TEST(PayloadSwitch, BadLoadIsRefusedAndTheOldOneStays) {
  RigidPipeline pipe(lwr3(), RigidPipelineConfig::defaults(*lwr3()));
  ASSERT_EQ(pipe.set_payload(test_payload()), Status::ok);
  EXPECT_EQ(pipe.set_payload({-1.0, Vector3d::Zero(), Eigen::Matrix3d::Zero()}), Status::bad_value);
  EXPECT_EQ(pipe.set_payload({1.0, Vector3d(NAN, 0, 0), Eigen::Matrix3d::Zero()}), Status::not_finite);
  EXPECT_EQ(pipe.payload().mass, testing::kTestPayloadMass);
  const std::vector<Event> events = drain(pipe.events());
  ASSERT_EQ(events.size(), 1u);  // refused switches log nothing
  ASSERT_EQ(pipe.set_payload(Payload{}), Status::ok);  // put down
  EXPECT_EQ(pipe.payload().mass, 0.0);
  EXPECT_EQ(drain(pipe.events()).at(0).payload_mass, 0.0);
}

// ---- the simulators, both pipelines ---------------------------------------------------------

// The balloon experiment (strategy 3) with a balloon in the way at 30 % of the path, fast.
SimulationConfig balloon_config(const RobotModel& model) {
  SimulationConfig c = SimulationConfig::defaults(model, Strategy::reflex_torque);
  c.cruise_speed = 100.0 * M_PI / 180.0;
  c.duration = 0.8;
  Dynamics dyn(lwr3());
  const auto flange = [&](double f) {
    Vector3d p;
    EXPECT_EQ(dyn.point_position(c.theta_in + f * (c.theta_fin - c.theta_in), 6, Vector3d::Zero(), p), Status::ok);
    return p;
  };
  const Vector3d p = flange(0.3), u = (flange(0.3 + 1e-4) - flange(0.3 - 1e-4)).normalized();
  c.contacts = {ContactSpec::balloon(p + 0.2 * u)};
  return c;
}

TEST(PayloadSwitch, ElasticSimulationSwitchedAtTheStartIsTheLoadedOneBitForBit) {
  SimulationConfig c = balloon_config(*loaded_lwr3());
  c.substeps = 8;  // (the automatic count reads the plant model's inertia)
  SimulationConfig switched = c;
  switched.payloads = {PayloadSwitch{0.0, test_payload(), true}};
  const SimulationTrace a = simulate(loaded_lwr3(), c, loaded_lwr3());
  const SimulationTrace b = simulate(lwr3(), switched);  // the plant takes the load from the switch
  for (auto m : {&SimulationTrace::q, &SimulationTrace::theta, &SimulationTrace::tau_J, &SimulationTrace::tau_cmd,
                 &SimulationTrace::r, &SimulationTrace::theta_d, &SimulationTrace::tau_J_d})
    EXPECT_TRUE(same(a.*m, b.*m));
  EXPECT_EQ(a.state, b.state);
  ASSERT_FALSE(a.events.empty());
  EXPECT_EQ(a.events[0].cause, EventCause::collision);  // the balloon was hit and reacted to
  ASSERT_EQ(b.events.size(), a.events.size() + 1);
  EXPECT_EQ(b.events[0].cause, EventCause::payload);
  for (std::size_t i = 0; i < a.events.size(); ++i) EXPECT_EQ(b.events[i + 1].tick, a.events[i].tick);
  // untold, the same load shows in the residual from the start
  SimulationConfig untold = switched;
  untold.payloads[0].announced = false;
  EXPECT_FALSE(same(simulate(lwr3(), untold).r, a.r));
}

TEST(PayloadSwitch, ElasticPipelineSwitchesWithoutAllocating) {
  const SimulationConfig c = balloon_config(*lwr3());
  ElasticPipeline pipe(lwr3(), c.pipeline);
  ElasticInput in;
  in.n = 7;
  ElasticOutput out;
  Dynamics dyn(lwr3());
  VectorXd g(7);
  ASSERT_EQ(dyn.gravity(c.theta_in, g), Status::ok);
  for (int j = 0; j < 7; ++j) in.theta[j] = in.q_d[j] = c.theta_in[j], in.tau_J[j] = g[j];
  testing::AllocationGuard guard;
  for (int k = 0; k < 300; ++k) {
    if (k == 100) EXPECT_EQ(pipe.set_payload(test_payload()), Status::ok);
    if (k == 200) EXPECT_EQ(pipe.set_payload(Payload{}), Status::ok);
    pipe.tick(in, out);
  }
  EXPECT_EQ(guard.count(), 0u);
  EXPECT_EQ(pipe.payload().mass, 0.0);
}

TEST(PayloadSwitch, RigidSimulationSwitchedAtTheStartIsTheLoadedOneBitForBit) {
  RigidSimulationConfig c = RigidSimulationConfig::defaults(*loaded_lwr3());
  c.cruise_speed = 60.0 * M_PI / 180.0;
  c.duration = 0.8;
  c.contacts = {ContactSpec::push(Vector3d(0, 0, 60), 0.3, 0.4)};
  RigidSimulationConfig switched = c;
  switched.payloads = {PayloadSwitch{0.0, test_payload(), true}};
  const SimulationTrace a = simulate_rigid(loaded_lwr3(), c, loaded_lwr3());
  const SimulationTrace b = simulate_rigid(lwr3(), switched);  // the plant takes the load from the switch
  for (auto m : {&SimulationTrace::q, &SimulationTrace::qd, &SimulationTrace::tau_cmd, &SimulationTrace::r})
    EXPECT_TRUE(same(a.*m, b.*m));
  EXPECT_EQ(a.state, b.state);
  ASSERT_EQ(b.events.size(), a.events.size() + 1);
  ASSERT_FALSE(a.events.empty());  // the push was seen
}

// A grasp in the middle of the motion: the arm, moving, takes on a 4 kg load (a pick from a
// conveyor: the load already moves with the hand). Told of it in the same tick, the pipeline
// raises nothing and its residual stays at the floor of an exact model; untold, the load's weight
// is a false collision.
TEST(PayloadSwitch, AGraspDuringMotionToldIsNoCollisionUntoldIsOne) {
  RigidSimulationConfig c = RigidSimulationConfig::defaults(*lwr3());
  c.cruise_speed = 30.0 * M_PI / 180.0;
  c.duration = 2.0;
  const Payload load{4.0, Vector3d(0.0, 0.0, 0.06), Vector3d(0.01, 0.01, 0.006).asDiagonal()};
  const double t_grasp = 0.6;
  c.payloads = {PayloadSwitch{t_grasp, load, true}};
  const SimulationTrace told = simulate_rigid(lwr3(), c);
  c.payloads[0].announced = false;
  const SimulationTrace untold = simulate_rigid(lwr3(), c);
  const auto count = [](const SimulationTrace& tr, EventCause cause) {
    int k = 0;
    for (const Event& e : tr.events) k += e.cause == cause;
    return k;
  };
  const int grasp = static_cast<int>(std::lround(t_grasp / c.pipeline.dt));
  double r_told = 0.0, r_untold = 0.0, qd_at_grasp = told.qd.row(grasp).cwiseAbs().maxCoeff();
  for (int s = grasp; s < told.samples(); ++s) {
    r_told = std::max(r_told, (told.r.row(s).cwiseAbs().transpose().array() / told.threshold.row(s).transpose().array()).maxCoeff());
    r_untold = std::max(r_untold, (untold.r.row(s).cwiseAbs().transpose().array() / untold.threshold.row(s).transpose().array()).maxCoeff());
  }
  std::printf("grasp of 4 kg at %.1f s, max |qd| %.2f rad/s: max |r|/threshold after it %.1e told, %.2f untold\n", t_grasp,
              qd_at_grasp, r_told, r_untold);
  EXPECT_GT(qd_at_grasp, 0.2);  // during motion
  EXPECT_EQ(count(told, EventCause::payload), 1);
  EXPECT_EQ(count(told, EventCause::collision), 0);
  EXPECT_LT(r_told, 1e-3);
  EXPECT_EQ(count(untold, EventCause::payload), 0);
  EXPECT_GE(count(untold, EventCause::collision), 1);
  EXPECT_GT(r_untold, 1.0);
}

// The same grasp of a load the pipeline is NOT told the mass of, estimated online over 0.4 s
// (estimate_payload): the residual it judges is that of the model with the estimate so far, so
// the grasp raises nothing; the estimate becomes its payload, and a push after it is detected on
// the loaded model as without the load. With the noise of the MuJoCo tests too.
TEST(PayloadSwitch, AGraspDuringMotionEstimatedOnlineIsAbsorbed) {
  for (const double noise : {0.0, 1.0}) {
    RigidSimulationConfig c = RigidSimulationConfig::defaults(*lwr3());
    c.cruise_speed = 30.0 * M_PI / 180.0;
    c.duration = 2.0;
    c.position_noise = VectorXd::Constant(7, 1e-5 * noise);
    c.velocity_noise = VectorXd::Constant(7, 1e-3 * noise);
    const Payload load{4.0, Vector3d(0.0, 0.0, 0.06), Vector3d(0.01, 0.01, 0.006).asDiagonal()};
    PayloadSwitch grasp{0.6, load, false};
    grasp.estimate_window = 0.4;
    c.payloads = {grasp};
    c.contacts = {ContactSpec::push(Vector3d(0, 0, -60), 1.4, 1.6, 0.02, 3, Vector3d(0, 0, 0.2))};
    const SimulationTrace tr = simulate_rigid(lwr3(), c);
    // the same push on the arm without any load: when it is detected there
    RigidSimulationConfig bare = c;
    bare.payloads.clear();
    double t_bare = -1.0;
    for (const Event& e : simulate_rigid(lwr3(), bare).events)
      if (e.cause == EventCause::collision && t_bare < 0.0) t_bare = e.tick * c.pipeline.dt;
    std::vector<EventCause> causes;
    double estimated = 0.0, t_estimated = 0.0, t_detected = -1.0;
    for (const Event& e : tr.events) {
      causes.push_back(e.cause);
      if (e.cause == EventCause::payload) estimated = e.payload_mass, t_estimated = e.tick * c.pipeline.dt;
      if (e.cause == EventCause::collision && t_detected < 0.0) t_detected = e.tick * c.pipeline.dt;
    }
    double before_push = 0.0;  // max |r| / threshold from the grasp to the push
    for (int k = static_cast<int>(0.6 / c.pipeline.dt); k < static_cast<int>(1.4 / c.pipeline.dt); ++k)
      before_push = std::max(before_push, (tr.r.row(k).cwiseAbs().array() / tr.threshold.row(k).array()).maxCoeff());
    std::printf("grasp of 4 kg estimated online (noise x%.0f): %.4f kg at %.3f s, max |r|/threshold from the grasp to "
                "the push %.3f, the push detected at %.3f s (%.3f s without the load)\n", noise, estimated, t_estimated,
                before_push, t_detected, t_bare);
    ASSERT_GE(causes.size(), 3u);
    EXPECT_EQ(causes[0], EventCause::payload_estimation);
    EXPECT_EQ(causes[1], EventCause::payload);
    EXPECT_EQ(causes[2], EventCause::collision);
    EXPECT_NEAR(estimated, 4.0, 0.02 * 4.0);
    EXPECT_NEAR(t_estimated, 1.0, 2e-3);
    EXPECT_LT(before_push, 0.5);
    EXPECT_GT(t_detected, 1.4);
    EXPECT_NEAR(t_detected, t_bare, 0.01);  // (the load moves the arm a little: another posture)
  }
}

TEST(PayloadSwitch, TheOnlineEstimateAllocatesNothing) {
  // the loaded arm swinging, a pipeline on the bare model told at tick 100 to estimate: every tick
  // of the window and the switch at its end under the guard
  const RigidPipelineConfig c = scenario_config(*loaded_lwr3());
  RigidPipeline driver(loaded_lwr3(), c), estimating(lwr3(), c);
  RigidPlant plant(loaded_lwr3(), 8);
  const VectorXd q0 = (VectorXd(7) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  plant.set_state(q0, VectorXd::Zero(7));
  VectorXd tau(7);
  ASSERT_EQ(Dynamics(loaded_lwr3()).gravity(q0, tau), Status::ok);
  RigidOutput oa, ob;
  std::size_t allocations = 0;
  bool judged_with_estimate = false;
  for (int k = 0; k < 500; ++k) {
    RigidInput in;
    in.n = 7;
    const double t = k * kDt, w = 2.0 * M_PI;
    for (int j = 0; j < 7; ++j)
      in.q[j] = plant.q()[j], in.qd[j] = plant.qd()[j], in.tau_applied[j] = tau[j], in.q_d[j] = q0[j] + 0.2 * std::sin(w * t),
      in.qd_d[j] = 0.2 * w * std::cos(w * t);
    testing::AllocationGuard guard;
    if (k == 100) EXPECT_EQ(estimating.estimate_payload(0.25, 10.0), Status::ok);
    driver.tick(in, oa);
    estimating.tick(in, ob);
    allocations += guard.count();
    judged_with_estimate |= ob.estimating_payload;
    tau = Eigen::Map<const VectorXd>(oa.tau_cmd, 7);
    plant.step(kDt, tau);
  }
  std::printf("online estimate in the pipeline: %.4f kg (of %.1f), %zu allocations\n", estimating.payload().mass,
              testing::kTestPayloadMass, allocations);
  EXPECT_EQ(allocations, 0u);
  EXPECT_TRUE(judged_with_estimate);
  EXPECT_FALSE(estimating.estimating_payload());
  EXPECT_NEAR(estimating.payload().mass, testing::kTestPayloadMass, 0.01 * testing::kTestPayloadMass);
  EXPECT_EQ(estimating.estimate_payload(0.0, 10.0), Status::bad_value);
  EXPECT_EQ(estimating.estimate_payload(0.2, NAN), Status::bad_value);
}

// The estimate adds to the payload the pipeline has: a second load on top of a known one, a
// put-down (a negative estimate), one from the start; a switch or a restart cuts one short.
TEST(PayloadSwitch, TheOnlineEstimateAddsToThePayloadAndIsCutShortByASwitch) {
  RigidSimulationConfig c = RigidSimulationConfig::defaults(*lwr3());
  c.cruise_speed = 30.0 * M_PI / 180.0;
  c.duration = 1.6;
  const Payload first{1.5, Vector3d(0.0, 0.0, 0.05), Eigen::Matrix3d::Zero()};
  const Payload both{4.0, Vector3d(0.0, 0.01, 0.07), Eigen::Matrix3d::Zero()};  // the plant's load after a second grasp
  const auto events = [&](std::vector<PayloadSwitch> payloads) {
    c.payloads = std::move(payloads);
    return simulate_rigid(lwr3(), c).events;
  };
  const auto last_payload = [](const std::vector<Event>& ev) {
    double m = -1.0;
    for (const Event& e : ev)
      if (e.cause == EventCause::payload) m = e.payload_mass;
    return m;
  };
  const auto collisions = [](const std::vector<Event>& ev) {
    int k = 0;
    for (const Event& e : ev) k += e.cause == EventCause::collision;
    return k;
  };
  PayloadSwitch second{0.8, both, false};
  second.estimate_window = 0.4;
  // 1.5 kg told at 0.3 s, then 2.5 kg more, estimated: the pipeline ends at 4 kg
  const std::vector<Event> more = events({PayloadSwitch{0.3, first, true}, second});
  std::printf("on top of 1.5 kg: %.4f kg (the plant: 4 kg), %d collision(s)\n", last_payload(more), collisions(more));
  EXPECT_NEAR(last_payload(more), 4.0, 0.02 * 4.0);
  EXPECT_EQ(collisions(more), 0);
  // a put-down not told, estimated: the load goes (a negative estimate)
  PayloadSwitch down{0.8, Payload{}, false};
  down.estimate_window = 0.4;
  const std::vector<Event> put = events({PayloadSwitch{0.3, first, true}, down});
  std::printf("put-down estimated: %.4f kg left, %d collision(s)\n", last_payload(put), collisions(put));
  EXPECT_LT(std::abs(last_payload(put)), 0.03);
  EXPECT_EQ(collisions(put), 0);
  // from the start: estimated from the first observer step
  PayloadSwitch start{0.0, both, false};
  start.estimate_window = 0.3;
  const std::vector<Event> from0 = events({start});
  std::printf("from the start: %.4f kg, %d collision(s)\n", last_payload(from0), collisions(from0));
  EXPECT_NEAR(last_payload(from0), 4.0, 0.02 * 4.0);
  EXPECT_EQ(collisions(from0), 0);
  // a told switch during the window cuts the estimate short, logged
  PayloadSwitch told{1.0, both, true};
  const std::vector<Event> cut = events({PayloadSwitch{0.8, both, false, 0.4, 10.0}, told});
  int cut_short = 0;
  for (const Event& e : cut) cut_short += e.cause == EventCause::payload_estimation && e.status == Status::not_converged;
  EXPECT_EQ(cut_short, 1);
  EXPECT_EQ(last_payload(cut), 4.0);  // the told load, exactly
}

TEST(PayloadSwitch, TheElasticPipelineEstimatesAGraspOnlineToo) {
  SimulationConfig c = SimulationConfig::defaults(*lwr3(), Strategy::reflex_torque);
  c.duration = 1.6;
  const Payload load{3.0, Vector3d(0.0, 0.0, 0.06), Eigen::Matrix3d::Zero()};
  PayloadSwitch grasp{0.4, load, false};
  grasp.estimate_window = 0.5;
  c.payloads = {grasp};
  const SimulationTrace tr = simulate(lwr3(), c);
  double estimated = 0.0, worst = 0.0;
  int collisions = 0;
  for (const Event& e : tr.events) {
    if (e.cause == EventCause::payload) estimated = e.payload_mass;
    collisions += e.cause == EventCause::collision;
  }
  for (int k = 0; k < tr.samples(); ++k)
    worst = std::max(worst, (tr.r.row(k).cwiseAbs().array() / tr.threshold.row(k).array()).maxCoeff());
  std::printf("elastic: grasp of 3 kg estimated %.4f kg, max |r|/threshold %.3f, %d collision(s)\n", estimated, worst,
              collisions);
  EXPECT_EQ(collisions, 0);
  EXPECT_NEAR(estimated, 3.0, 0.02 * 3.0);
  EXPECT_LT(worst, 0.5);
  // untold and not estimated, the same load is what the residual reads
  c.payloads[0].estimate_window = 0.0;
  const SimulationTrace untold = simulate(lwr3(), c);
  double worst_untold = 0.0;
  for (int k = 0; k < untold.samples(); ++k)
    worst_untold = std::max(worst_untold, (untold.r.row(k).cwiseAbs().array() / untold.threshold.row(k).array()).maxCoeff());
  std::printf("  untold: max |r|/threshold %.3f\n", worst_untold);
  EXPECT_GT(worst_untold, 20.0 * worst);
}

TEST(PayloadSwitch, BadScheduleNamesTheSwitch) {
  RigidSimulationConfig c = RigidSimulationConfig::defaults(*lwr3());
  c.payloads = {PayloadSwitch{0.5, test_payload(), true}, PayloadSwitch{0.2, Payload{}, true}};
  try {
    c.validate(*lwr3());
    ADD_FAILURE() << "out of order";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "payloads[1].t");
  }
  c.payloads = {PayloadSwitch{0.5, Payload{-2.0, Vector3d::Zero(), Eigen::Matrix3d::Zero()}, true}};
  try {
    c.validate(*lwr3());
    ADD_FAILURE() << "negative mass";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "payloads[0].load");
    EXPECT_NE(std::string(e.what()).find("-2"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace safereflex
