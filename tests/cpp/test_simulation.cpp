// The closed-loop simulation (sim/simulation.hpp) on lwr3: free motion along the paper's balloon
// trajectory raises no alarm at 10 % tau_max thresholds with sensor noise on (slow and fast);
// a balloon in the way is detected, the recorded contact torque is J_v^T F and r_EJ follows it;
// a human arm is pushed away and a later scripted push moves the reacting arm; the same config
// gives a bitwise-identical trace; bad configs name the field; the cost per simulated second;
// SimulationProgress counts every tick of both simulators.
// The rigid loop (simulate_rigid): the balloon experiment detected at the tick the former Python
// loop gave and as the ideal low-pass of the contact torque predicts; a human arm touched,
// detected, isolated to its link, knocked away and back at rest; bitwise determinism; errors.
#include "safereflex/sim/simulation.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/trajectory/trapezoid.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::Vector3d;
using Eigen::VectorXd;
constexpr double kDeg = 3.14159265358979323846 / 180.0;

std::shared_ptr<const RobotModel> lwr3() {
  static const auto m = testing::builtin("lwr3");
  return m;
}

struct Timed {
  SimulationTrace trace;
  double wall = 0.0;  // [s]
};
Timed run(const SimulationConfig& c) {
  const auto t0 = std::chrono::steady_clock::now();
  Timed r{simulate(lwr3(), c), 0.0};
  r.wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("  %.2f s simulated in %.2f s wall: %.3f s wall per simulated s (%d sub-steps, %zu contacts)\n", c.duration,
              r.wall, r.wall / c.duration, r.trace.substeps, c.contacts.size());
  return r;
}

SimulationConfig config(int strategy, double speed_deg, double duration) {
  SimulationConfig c = SimulationConfig::defaults(*lwr3(), static_cast<Strategy>(strategy));
  c.cruise_speed = speed_deg * kDeg;
  c.duration = duration;
  c.sensors = SensorConfig::typical(*lwr3());
  return c;
}

// A balloon whose surface the flange (body 6, probe radius 5 cm) reaches at fraction s of the
// reference path, head-on: its centre R + r_p further along the flange's direction of motion.
ContactSpec balloon_at(const SimulationConfig& c, double s) {
  Dynamics dyn(lwr3());
  const auto flange = [&](double f) {
    Vector3d p;
    EXPECT_EQ(dyn.point_position(c.theta_in + f * (c.theta_fin - c.theta_in), 6, Vector3d::Zero(), p), Status::ok);
    return p;
  };
  const Vector3d p = flange(s), u = (flange(s + 1e-4) - flange(s - 1e-4)).normalized();
  return ContactSpec::balloon(p + (0.15 + 0.05) * u);
}

// When the reference reaches fraction s of its path (bisection on the longest-path joint).
double time_of(const SimulationConfig& c, double s) {
  const TrapezoidProfile prof(c.theta_in, c.theta_fin, c.cruise_speed, c.acceleration, c.t_start);
  Eigen::Index j;
  (c.theta_fin - c.theta_in).cwiseAbs().maxCoeff(&j);
  double lo = prof.t_start(), hi = prof.t_start() + prof.duration();
  VectorXd q(c.theta_in.size()), qd(q.size()), qdd(q.size());
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    prof.sample(mid, q, qd, qdd);
    ((q[j] - c.theta_in[j]) / (c.theta_fin[j] - c.theta_in[j]) < s ? lo : hi) = mid;
  }
  return lo;
}

// The paper's human-arm motion: joints 1, 2 and 4 swing the forearm through the workspace.
VectorXd swing_in() { return (VectorXd(7) << 90, 45, 0, 90, 0, 0, 0).finished() * kDeg; }
VectorXd swing_fin() { return (VectorXd(7) << 41.5, 84.5, 0, -10, 0, 0, 0).finished() * kDeg; }

// A human arm resting where the forearm (body 4, 10 cm past joint 5's axis, probe 5 cm) arrives at
// fraction s of the path from q_in to q_fin, head-on, just touching (R + r_p ahead of it).
ContactSpec human_arm_on_forearm(const VectorXd& q_in, const VectorXd& q_fin, double s) {
  Dynamics dyn(lwr3());
  const Vector3d point(0, 0, 0.1);
  const auto forearm = [&](double f) {
    Vector3d p;
    EXPECT_EQ(dyn.point_position(q_in + f * (q_fin - q_in), 4, point, p), Status::ok);
    return p;
  };
  const Vector3d p = forearm(s), u = (forearm(s + 1e-4) - forearm(s - 1e-4)).normalized();
  ContactSpec spec = ContactSpec::human_arm(p + (0.04 + 0.05) * u);
  spec.point = point;
  return spec;
}

TEST(Simulation, FreeMotionAlongTheBalloonPathRaisesNoAlarm) {
  for (double speed : {10.0, 100.0}) {
    SimulationConfig c = config(3, speed, 0.0);
    c.duration = time_of(c, 1.0) + 0.3;
    std::printf("free motion at %.0f deg/s, noise 0.1 N m, 4096 counts/rev:\n", speed);
    const Timed r = run(c);
    const SimulationTrace& tr = r.trace;
    double worst = 0.0;
    int worst_joint = 0;
    for (int s = 0; s < tr.samples(); ++s)
      for (int j = 0; j < 7; ++j) {
        const double ratio = std::abs(tr.r(s, j)) / c.pipeline.detection.r_low[j];
        if (ratio > worst) worst = ratio, worst_joint = j;
      }
    const VectorXd theta_end = tr.theta.row(tr.samples() - 1).transpose();
    std::printf("  largest |r_j| / r_low,j = %.3f (joint %d); events %zu; |theta_end - theta_fin| = %.2e rad\n", worst,
                worst_joint + 1, tr.events.size(), (theta_end - c.theta_fin).norm());
    EXPECT_TRUE(tr.events.empty());
    for (int s = 0; s < tr.samples(); ++s) ASSERT_FALSE(tr.collision[s]) << "t = " << tr.t[s];
    EXPECT_LT(worst, 0.5);
    EXPECT_LT((theta_end - c.theta_fin).norm(), 1e-3);
  }
}

TEST(Simulation, BalloonInTheWayIsDetectedAndTauKIsJTransposeF) {
  // strategy 0 (no reaction) at 30 deg/s: the flange meets the balloon at 80 % of the path and
  // keeps pressing it until the reference ends; then it rests pressed against it
  SimulationConfig c = config(0, 30.0, 0.0);
  const double s_hit = 0.8;
  c.contacts = {balloon_at(c, s_hit)};
  const double t_hit = time_of(c, s_hit);
  c.duration = time_of(c, 1.0) + 1.0;
  std::printf("balloon at 30 deg/s, strategy 0, expected first touch near t = %.3f s:\n", t_hit);
  const Timed r = run(c);
  const SimulationTrace& tr = r.trace;
  const ContactTrace& ct = tr.contacts[0];
  int touch = -1;
  for (int s = 0; s < tr.samples() && touch < 0; ++s)
    if (ct.touching[s]) touch = s;
  ASSERT_GE(touch, 0) << "the flange never reached the balloon";
  ASSERT_FALSE(tr.events.empty());
  const Event& e = tr.events.front();
  EXPECT_EQ(e.cause, EventCause::collision);
  for (int s = 0; s < touch; ++s) ASSERT_FALSE(tr.collision[s]);
  // detection against the ideal detector: the exact low-pass K_I/(s + K_I) of the recorded
  // contact torque crossing r_low (what r_EJ would be without lag, noise or model error)
  const double K = c.pipeline.K_I[0], a = std::exp(-K * tr.joint_dt);
  VectorXd y = VectorXd::Zero(7);
  int ideal = -1;
  for (int s = 0; s < tr.samples() && ideal < 0; ++s) {
    y = a * y + (1.0 - a) * tr.tau_K.row(s).transpose();
    for (int j = 0; j < 7; ++j)
      if (std::abs(y[j]) > c.pipeline.detection.r_low[j]) ideal = s;
  }
  ASSERT_GE(ideal, 0);
  const double t_touch = tr.t[touch], t_ideal = tr.t[ideal], t_detect = e.tick * tr.joint_dt;
  std::printf("  first touch %.4f s; ideal low-pass crosses r_low at %.4f s; detected %.4f s (%.2f ms after the ideal), "
              "joint %d, isolated link %d\n",
              t_touch, t_ideal, t_detect, 1e3 * (t_detect - t_ideal), e.joint + 1, e.isolated_link + 1);
  EXPECT_GE(t_detect, t_ideal - 1e-3);
  EXPECT_LE(t_detect, t_ideal + 3e-3);  // one high-level sample of lag, plus up to two joint ticks of phase
  // the recorded contact torque is J_v(q)^T F: against the virtual work F . dp/dq_j by central
  // differences of the flange position at the recorded q (every 30th sample in contact)
  Dynamics dyn(lwr3());
  double worst = 0.0, peak_force = 0.0, max_pen = 0.0;
  for (int s = touch; s < tr.samples(); ++s) {
    const Vector3d F = ct.force.row(s).transpose();
    EXPECT_EQ((tr.tau_K.row(s) - ct.tau_K.row(s)).norm(), 0.0);
    peak_force = std::max(peak_force, F.norm());
    max_pen = std::max(max_pen, ct.penetration[s]);
    if ((s - touch) % 30 != 0) continue;
    const VectorXd q = tr.q.row(s).transpose();
    VectorXd fd(7);
    for (int j = 0; j < 7; ++j) {
      VectorXd qp = q, qm = q;
      qp[j] += 1e-6, qm[j] -= 1e-6;
      Vector3d pp, pm;
      ASSERT_EQ(dyn.point_position(qp, 6, Vector3d::Zero(), pp), Status::ok);
      ASSERT_EQ(dyn.point_position(qm, 6, Vector3d::Zero(), pm), Status::ok);
      fd[j] = F.dot(pp - pm) / 2e-6;
    }
    worst = std::max(worst, (ct.tau_K.row(s).transpose() - fd).norm() / std::max(1.0, fd.norm()));
  }
  // at rest pressing the balloon, the residual is the contact torque (identification r ~ tau_K)
  double id_err = 0.0;
  const int last = tr.samples() - 1, from = last - static_cast<int>(0.5 / tr.joint_dt);
  for (int s = from; s <= last; ++s) id_err = std::max(id_err, (tr.r.row(s) - tr.tau_K.row(s)).cwiseAbs().maxCoeff());
  std::printf("  |tau_K - virtual work of F| relative %.2e; peak force %.1f N, max penetration %.1f mm; final tau_K %s N m; "
              "max |r - tau_K| over the last 0.5 s %.3f N m\n",
              worst, peak_force, 1e3 * max_pen, [&] {
                static char buf[128];
                std::snprintf(buf, sizeof buf, "(%.1f %.1f %.1f %.1f)", tr.tau_K(last, 0), tr.tau_K(last, 1),
                              tr.tau_K(last, 2), tr.tau_K(last, 3));
                return buf;
              }(), id_err);
  EXPECT_LT(worst, 1e-8);
  EXPECT_GT(tr.tau_K.row(last).cwiseAbs().maxCoeff(), 20.0);
  EXPECT_LT(id_err, 1.5);
}

TEST(Simulation, HumanArmIsPushedAwayAndAScriptedPushMovesTheReactingArm) {
  // the paper's human-arm motion at 90 deg/s with strategy 3: the forearm (body 4, 10 cm past
  // joint 5's axis) meets a resting human arm at 30 % of the path and knocks it away; a second
  // later a person pushes the flange up with 60 N: the arm, still reactive, yields. Run once
  // without the push (the reference) and once with it.
  SimulationConfig c = config(3, 90.0, 0.0);
  c.theta_in = swing_in(), c.theta_fin = swing_fin();
  Dynamics dyn(lwr3());
  const double s_hit = 0.3;
  const ContactSpec arm_spec = human_arm_on_forearm(c.theta_in, c.theta_fin, s_hit);
  const Vector3d rest = arm_spec.centre;
  c.contacts = {arm_spec};
  c.duration = time_of(c, s_hit) + 2.0;
  std::printf("human arm at 90 deg/s, strategy 3, first touch expected near %.3f s:\n", time_of(c, s_hit));
  const SimulationTrace ref = run(c).trace;
  ASSERT_FALSE(ref.events.empty()) << "the impact on the human arm was not detected";
  const double t_detect = ref.events.front().tick * ref.joint_dt;
  const ContactTrace& arm = ref.contacts[0];
  double max_disp = 0.0, peak_force = 0.0;
  for (int s = 0; s < ref.samples(); ++s) {
    max_disp = std::max(max_disp, (arm.other.row(s).transpose() - rest).norm());
    peak_force = std::max(peak_force, arm.force.row(s).norm());
  }
  std::printf("  detected at %.4f s (joint %d); human arm pushed %.1f mm away, peak force %.1f N, back to %.1f mm from "
              "rest at the end; states after: %zu events\n",
              t_detect, ref.events.front().joint + 1, 1e3 * max_disp, peak_force,
              1e3 * (arm.other.row(ref.samples() - 1).transpose() - rest).norm(), ref.events.size());
  EXPECT_GT(max_disp, 0.01);
  EXPECT_GT(peak_force, 20.0);
  // the push, 1 s after the detection
  const double t0 = t_detect + 1.0, t1 = t0 + 0.6;
  c.contacts.push_back(ContactSpec::push(Vector3d(0, 0, 60), t0, t1, 0.1));
  const SimulationTrace pushed = run(c).trace;
  const int s_end = static_cast<int>(std::lround(t1 / pushed.joint_dt));
  Vector3d with, without;
  ASSERT_EQ(dyn.point_position(pushed.q.row(s_end).transpose(), 6, Vector3d::Zero(), with), Status::ok);
  ASSERT_EQ(dyn.point_position(ref.q.row(s_end).transpose(), 6, Vector3d::Zero(), without), Status::ok);
  const Vector3d moved = with - without;
  int during = 0;
  for (const Event& e : pushed.events)
    if (e.tick * pushed.joint_dt >= t0 && (e.cause == EventCause::collision || e.cause == EventCause::renewed_contact))
      ++during;
  std::printf("  push 60 N up over %.2f-%.2f s: state before it %s, %d collision/renewed-contact events during it; the "
              "flange moved (%.1f, %.1f, %.1f) mm against the run without the push\n",
              t0, t1, to_string(pushed.state[static_cast<int>(t0 / pushed.joint_dt)]), during, 1e3 * moved.x(),
              1e3 * moved.y(), 1e3 * moved.z());
  EXPECT_GE(during, 1);
  EXPECT_GT(moved.z(), 0.02);
}

TEST(Simulation, CommunicationDelayPassesThroughToThePipeline) {
  // pipeline.reaction_delay_ticks (the paper's 4-6 ms between high level and joints): the
  // reaction of strategy 3 to a balloon starts exactly that many joint ticks later, and the
  // detection itself does not move
  SimulationConfig c = config(3, 100.0, 0.0);
  c.contacts = {balloon_at(c, 0.5)};
  c.duration = time_of(c, 0.5) + 0.1;
  const auto first_difference = [](const SimulationTrace& a, const SimulationTrace& b) {
    for (int s = 0; s < a.samples(); ++s)
      if ((a.tau_cmd.row(s) - b.tau_cmd.row(s)).norm() != 0.0) return s;
    return -1;
  };
  SimulationConfig none = c;
  none.pipeline.strategy = Strategy::none;
  const SimulationTrace base = simulate(lwr3(), none), react = simulate(lwr3(), c);
  c.pipeline.reaction_delay_ticks = 15;  // 5 ms
  const SimulationTrace late = simulate(lwr3(), c);
  const int k0 = first_difference(base, react), k1 = first_difference(base, late);
  std::printf("strategy 3 departs from strategy 0 at tick %d; with a 15-tick reaction delay at tick %d\n", k0, k1);
  ASSERT_GT(k0, 0);
  EXPECT_EQ(k1 - k0, 15);
  EXPECT_EQ(react.events.front().tick, late.events.front().tick);  // detection itself is not delayed
}

TEST(Simulation, SameConfigGivesABitwiseIdenticalTrace) {
  SimulationConfig c = config(3, 100.0, 0.6);
  c.contacts = {balloon_at(c, 0.3), ContactSpec::human_arm(Vector3d(0.3, -0.3, 0.9)),
                ContactSpec::push(Vector3d(5, 0, 0), 0.2, 0.4)};
  c.sensors.delay_ticks = 2;
  c.record_every = 2;
  const SimulationTrace a = simulate(lwr3(), c), b = simulate(lwr3(), c);
  const auto same = [](const RowMatrix& x, const RowMatrix& y) {
    return x.rows() == y.rows() && x.cols() == y.cols() && std::memcmp(x.data(), y.data(), sizeof(double) * x.size()) == 0;
  };
  ASSERT_EQ(a.samples(), 900);
  for (auto m : {&SimulationTrace::q, &SimulationTrace::qd, &SimulationTrace::theta, &SimulationTrace::theta_dot,
                 &SimulationTrace::tau_J, &SimulationTrace::tau_cmd, &SimulationTrace::r, &SimulationTrace::theta_d,
                 &SimulationTrace::tau_J_d, &SimulationTrace::tau_K})
    EXPECT_TRUE(same(a.*m, b.*m));
  EXPECT_EQ(a.state, b.state);
  EXPECT_EQ(a.collision, b.collision);
  ASSERT_EQ(a.events.size(), b.events.size());
  for (std::size_t i = 0; i < a.events.size(); ++i) {
    EXPECT_EQ(a.events[i].tick, b.events[i].tick);
    EXPECT_EQ(a.events[i].peak_residual, b.events[i].peak_residual);
  }
  for (std::size_t i = 0; i < a.contacts.size(); ++i) {
    EXPECT_TRUE(same(a.contacts[i].force, b.contacts[i].force));
    EXPECT_TRUE(same(a.contacts[i].tau_K, b.contacts[i].tau_K));
    EXPECT_EQ(a.contacts[i].touching, b.contacts[i].touching);
  }
  EXPECT_EQ(a.tick[1], 2);
  // the noise matters: another seed gives another trace
  c.sensors.seed = 99;
  const SimulationTrace other = simulate(lwr3(), c);
  EXPECT_FALSE(same(a.r, other.r));
}

TEST(Simulation, APlantModelApartFromThePipelinesIsTheModelError) {
  // The same model as plant_model changes nothing, bitwise. A plant with gravity 5 % stronger (all
  // masses 5 % heavier, statically) standing still: the residual reads exactly the gravity the
  // pipeline's model misses, g_model(q) - g_plant(q), at the plant's final q.
  SimulationConfig c = config(3, 10.0, 0.8);
  c.theta_fin = c.theta_in;  // hold still
  c.sensors = SensorConfig{};
  const SimulationTrace a = simulate(lwr3(), c), same = simulate(lwr3(), c, lwr3());
  EXPECT_EQ(std::memcmp(a.r.data(), same.r.data(), sizeof(double) * a.r.size()), 0);
  auto heavy = std::make_shared<const RobotModel>(lwr3()->with_gravity(1.05 * lwr3()->gravity()));
  const SimulationTrace tr = simulate(lwr3(), c, heavy);
  const int last = tr.samples() - 1;
  const Eigen::VectorXd q = tr.q.row(last).transpose(), r = tr.r.row(last).transpose();
  Eigen::VectorXd g_model(7), g_plant(7);
  ASSERT_EQ(Dynamics(lwr3()).gravity(q, g_model), Status::ok);
  ASSERT_EQ(Dynamics(heavy).gravity(q, g_plant), Status::ok);
  const Eigen::VectorXd expected = g_model - g_plant;
  std::printf("plant 5 %% heavier: max |r - (g_model - g_plant)| = %.2e N m of %.2f N m\n",
              (r - expected).cwiseAbs().maxCoeff(), expected.cwiseAbs().maxCoeff());
  EXPECT_LT((r - expected).cwiseAbs().maxCoeff(), 0.01 * expected.cwiseAbs().maxCoeff());
  auto two = testing::builtin("planar_2r");
  EXPECT_THROW((void)simulate(lwr3(), c, two), std::invalid_argument);
}

TEST(Simulation, StartsAtRestAtThetaIn) {
  // no motion before t_start: theta = theta_in, q = q_bar(theta_in), everything still
  SimulationConfig c = config(3, 10.0, 0.1);
  c.sensors = SensorConfig{};
  c.t_start = 1.0;
  const SimulationTrace tr = simulate(lwr3(), c);
  double drift = 0.0, speed = 0.0;
  for (int s = 0; s < tr.samples(); ++s) {
    drift = std::max(drift, (tr.theta.row(s).transpose() - c.theta_in).cwiseAbs().maxCoeff());
    speed = std::max(speed, tr.qd.row(s).cwiseAbs().maxCoeff());
  }
  const VectorXd deflection = (tr.theta.row(0) - tr.q.row(0)).transpose();
  std::printf("at rest: max |theta - theta_in| %.2e rad, max |qd| %.2e rad/s, spring deflection up to %.2e rad\n", drift,
              speed, deflection.cwiseAbs().maxCoeff());
  EXPECT_LT(drift, 1e-9);
  EXPECT_LT(speed, 1e-9);
  EXPECT_GT(deflection.cwiseAbs().maxCoeff(), 1e-4);  // the links hang on the springs
}

TEST(Simulation, ProgressCountsEveryTickOfBothSimulators) {
  // SimulationProgress: total set before the first tick, done after each, whatever record_every
  SimulationConfig c = config(0, 10.0, 0.05);
  c.record_every = 4;
  SimulationProgress p;
  const SimulationTrace tr = simulate(lwr3(), c, nullptr, &p);
  const std::int64_t ticks = std::llround(c.duration * c.pipeline.joint_rate_hz);
  EXPECT_EQ(p.total.load(), ticks);
  EXPECT_EQ(p.done.load(), ticks);
  EXPECT_EQ(tr.samples(), (ticks + 3) / 4);
  RigidSimulationConfig r = RigidSimulationConfig::defaults(*lwr3());
  r.duration = 0.05;
  SimulationProgress q;
  (void)simulate_rigid(lwr3(), r, nullptr, &q);
  EXPECT_EQ(q.total.load(), std::llround(r.duration / r.pipeline.dt));
  EXPECT_EQ(q.done.load(), q.total.load());
}

TEST(Simulation, BadConfigNamesTheField) {
  const auto message = [](const SimulationConfig& c) {
    try {
      (void)simulate(lwr3(), c);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const SimulationConfig good = config(3, 10.0, 0.01);
  SimulationConfig c = good;
  c.cruise_speed = 0;
  EXPECT_NE(message(c).find("cruise_speed"), std::string::npos) << message(c);
  c = good;
  c.theta_fin = VectorXd::Zero(6);
  EXPECT_NE(message(c).find("theta_fin"), std::string::npos) << message(c);
  c = good;
  c.duration = -1;
  EXPECT_NE(message(c).find("duration"), std::string::npos) << message(c);
  c = good;
  c.record_every = 0;
  EXPECT_NE(message(c).find("record_every"), std::string::npos) << message(c);
  c = good;
  c.acceleration = NAN;
  EXPECT_NE(message(c).find("acceleration"), std::string::npos) << message(c);
  c = good;
  c.sensors.delay_ticks = -1;
  EXPECT_NE(message(c).find("sensors.delay_ticks"), std::string::npos) << message(c);
  c = good;
  c.contacts = {ContactSpec::balloon(Vector3d::Zero(), -0.1)};
  EXPECT_NE(message(c).find("contacts[0].radius"), std::string::npos) << message(c);
  c = good;
  c.pipeline.strategy = static_cast<Strategy>(7);
  EXPECT_NE(message(c).find("strategy"), std::string::npos) << message(c);
  EXPECT_THROW((void)simulate(nullptr, good), std::invalid_argument);
}

// ---- the rigid loop ----------------------------------------------------------------------------

struct RigidRun {
  SimulationTrace trace;
  int touch = -1;   // first sample in contact
  int ideal = -1;   // first sample at which the exact low-pass K_I/(s + K_I) of tau_K crosses r_low
};

RigidRun run_rigid(const RigidSimulationConfig& c) {
  const auto t0 = std::chrono::steady_clock::now();
  RigidRun r{simulate_rigid(lwr3(), c)};
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("  rigid: %.2f s simulated in %.2f s wall (%d sub-steps, %zu contacts)\n", c.duration, wall,
              r.trace.substeps, c.contacts.size());
  const SimulationTrace& tr = r.trace;
  const double a = std::exp(-c.pipeline.K_I[0] * tr.joint_dt);
  VectorXd y = VectorXd::Zero(7);
  for (int s = 0; s < tr.samples(); ++s) {
    if (r.touch < 0 && !tr.contacts.empty() && tr.contacts[0].touching[s]) r.touch = s;
    y = a * y + (1.0 - a) * tr.tau_K.row(s).transpose();
    for (int j = 0; j < 7 && r.ideal < 0; ++j)
      if (std::abs(y[j]) > c.pipeline.detection.r_low[j]) r.ideal = s;
  }
  return r;
}

const Event* first_collision(const SimulationTrace& tr) {
  for (const Event& e : tr.events)
    if (e.cause == EventCause::collision) return &e;
  return nullptr;
}

// The first decided contact class (detection/contact_classifier.hpp), or nullptr.
const Event* first_class(const SimulationTrace& tr) {
  for (const Event& e : tr.events)
    if (e.cause == EventCause::classified) return &e;
  return nullptr;
}

TEST(RigidSimulation, BalloonExperimentDetectsWhereThePythonLoopDid) {
  // The balloon experiment run rigid: lwr3, the paper's slow motion as a link trajectory
  // (RigidSimulationConfig::defaults: SimulationConfig::defaults' profile, 4 s to let the arm
  // press the balloon long enough), RigidPipelineConfig::defaults but for the PD gains of
  // examples/configs/lwr3_rigid_push.toml (the defaults' mid-range gains let the balloon push the
  // soft base joint aside, 6 deg, and no joint reaches its threshold), and the balloon of
  // safereflex.reproduce (BALLOON.contact(lwr3): its centre below, radius 0.15 m, on body 5 with a
  // 0.06 m probe, k 1e4, p 1.5, c 0.5).
  // Where the figure comes from: the former Python loop (simulate_rigid in
  // python/safereflex/simulate.py at 2ae9be8, verbatim but for the force: this balloon's
  // Hunt-Crossley force from the period's start state, held over the period, as it held a push)
  // detected the collision at tick 2983 (first touch at tick 2450; the same tick with 4, 8 and 16
  // RK4 sub-steps). This loop evaluates the contact at every RK4 stage and must agree within one
  // tick. Independently: the detection follows the ideal detector (the exact low-pass K_I/(s + K_I)
  // of the recorded tau_K crossing r_low) within one tick of observer lag, plus one.
  constexpr std::int64_t kPythonTick = 2983;
  RigidSimulationConfig c = RigidSimulationConfig::defaults(*lwr3());
  c.duration = 4.0;
  c.pipeline.K_P = (VectorXd(7) << 400, 900, 200, 300, 30, 30, 10).finished();
  c.pipeline.K_D = (VectorXd(7) << 40, 60, 15, 20, 2, 2, 0.6).finished();
  c.pipeline.D_reflex = c.pipeline.K_D;
  const Vector3d centre(0.12537243310710064, -0.5894024562962109, 0.6152646021341669);
  c.contacts = {ContactSpec::balloon(centre, 0.15, 1.0e4, 1.5, 0.5, 5, Vector3d::Zero(), 0.06)};
  std::printf("rigid balloon experiment:\n");
  const RigidRun r = run_rigid(c);
  const SimulationTrace& tr = r.trace;
  ASSERT_GE(r.touch, 0) << "the wrist never reached the balloon";
  const Event* e = first_collision(tr);
  ASSERT_NE(e, nullptr);
  ASSERT_GE(r.ideal, 0);
  std::printf("  first touch tick %lld, ideal low-pass crosses r_low at tick %lld, detected at tick %lld (the Python "
              "loop: %lld), joint %d, isolated link %d\n",
              static_cast<long long>(tr.tick[r.touch]), static_cast<long long>(tr.tick[r.ideal]),
              static_cast<long long>(e->tick), static_cast<long long>(kPythonTick), e->joint + 1, e->isolated_link + 1);
  EXPECT_LE(std::abs(e->tick - kPythonTick), 1);
  EXPECT_GT(e->tick, tr.tick[r.touch]);
  EXPECT_GE(e->tick, tr.tick[r.ideal] - 1);
  EXPECT_LE(e->tick, tr.tick[r.ideal] + 2);
  for (int s = 0; s < r.touch; ++s) ASSERT_FALSE(tr.collision[s]);
  // the arm pressing the clamped balloon at 10 deg/s is a slow collision: a passive body the
  // arm advanced into, whose force falls when the reflex backs the arm off
  const Event* k = first_class(tr);
  ASSERT_NE(k, nullptr);
  std::printf("  classified %s %lld ticks after the flag\n", to_string(k->kind), static_cast<long long>(k->tick - e->tick));
  EXPECT_EQ(k->kind, ContactClass::collision);
  EXPECT_GE(k->tick, e->tick);
}

TEST(RigidSimulation, HumanArmIsTouchedDetectedIsolatedAndComesBack) {
  // the forearm (body 4, 10 cm past joint 5's axis) of the rigid lwr3 swinging at 60 deg/s meets a
  // resting human arm at 30 % of the path: the contact is detected after the first touch,
  // isolated to the last joint its own J_v^T F loads above r_low (never past body 4), the
  // reflex (K_R = 2) lets the arm yield, and the human arm, knocked away, comes back to rest.
  // (With K_R = 1 the arm stops 6 mm into the human arm's rest position, pressing it a little.)
  RigidSimulationConfig c = RigidSimulationConfig::defaults(*lwr3());
  c.pipeline.K_R = VectorXd::Constant(7, 2.0);
  c.q_in = swing_in(), c.q_fin = swing_fin();
  c.cruise_speed = 60.0 * kDeg;
  const ContactSpec arm_spec = human_arm_on_forearm(c.q_in, c.q_fin, 0.3);
  const Vector3d rest = arm_spec.centre;
  c.contacts = {arm_spec};
  c.duration = 3.0;
  std::printf("rigid arm into a human arm at 60 deg/s:\n");
  const RigidRun r = run_rigid(c);
  const SimulationTrace& tr = r.trace;
  const ContactTrace& arm = tr.contacts[0];
  ASSERT_GE(r.touch, 0) << "the forearm never reached the human arm";
  const Event* e = first_collision(tr);
  ASSERT_NE(e, nullptr) << "the impact on the human arm was not detected";
  // the joints the contact itself loads above r_low while touching
  int loaded = -1;
  double max_disp = 0.0;
  for (int s = 0; s < tr.samples(); ++s) {
    max_disp = std::max(max_disp, (arm.other.row(s).transpose() - rest).norm());
    if (!arm.touching[s]) continue;
    for (int j = 0; j < 7; ++j)
      if (std::abs(arm.tau_K(s, j)) > c.pipeline.detection.r_low[j]) loaded = std::max(loaded, j);
  }
  int episode = -1;
  for (int s = 0; s < tr.samples(); ++s) episode = std::max(episode, tr.isolated_link[s]);
  const int last = tr.samples() - 1;
  const double back = (arm.other.row(last).transpose() - rest).norm();
  std::printf("  first touch %.3f s, detected %.3f s (joint %d), isolated link %d at detection, %d over the run; joints "
              "loaded above r_low up to %d; human arm pushed %.1f mm away, %.2f mm from rest at the end; final state %s\n",
              tr.t[r.touch], e->tick * tr.joint_dt, e->joint + 1, e->isolated_link + 1, episode + 1, loaded + 1,
              1e3 * max_disp, 1e3 * back, to_string(tr.state[last]));
  EXPECT_GT(e->tick, tr.tick[r.touch]);
  EXPECT_LT((e->tick - tr.tick[r.touch]) * tr.joint_dt, 0.05);
  // an impact on a passive (spring-held) human arm at 60 deg/s: a collision
  const Event* k = first_class(tr);
  ASSERT_NE(k, nullptr);
  std::printf("  classified %s %lld ticks after the flag\n", to_string(k->kind), static_cast<long long>(k->tick - e->tick));
  EXPECT_EQ(k->kind, ContactClass::collision);
  ASSERT_GE(loaded, 0);
  EXPECT_LE(loaded, 4);
  EXPECT_EQ(episode, loaded);
  EXPECT_LE(e->isolated_link, loaded);
  EXPECT_GT(max_disp, 5e-3);
  EXPECT_FALSE(arm.touching[last]);
  EXPECT_LT(back, 1e-3);
  EXPECT_NE(tr.state[last], OperationState::normal);
}

TEST(RigidSimulation, SameConfigGivesABitwiseIdenticalTrace) {
  RigidSimulationConfig c = RigidSimulationConfig::defaults(*lwr3());
  c.cruise_speed = 100.0 * kDeg;
  c.duration = 0.6;
  c.contacts = {ContactSpec::human_arm(Vector3d(0.3, -0.3, 0.9)), ContactSpec::push(Vector3d(5, 0, 0), 0.2, 0.4)};
  c.position_noise = VectorXd::Constant(7, 1e-5);
  c.velocity_noise = VectorXd::Constant(7, 1e-3);
  c.friction.viscous = VectorXd::Constant(7, 0.5);
  c.friction.coulomb = VectorXd::Constant(7, 0.2);
  c.friction.velocity_scale = VectorXd::Constant(7, 0.01);
  c.record_every = 2;
  const SimulationTrace a = simulate_rigid(lwr3(), c), b = simulate_rigid(lwr3(), c);
  const auto same = [](const RowMatrix& x, const RowMatrix& y) {
    return x.rows() == y.rows() && x.cols() == y.cols() && std::memcmp(x.data(), y.data(), sizeof(double) * x.size()) == 0;
  };
  ASSERT_EQ(a.samples(), 300);
  EXPECT_FALSE(a.elastic);
  for (auto m : {&SimulationTrace::q, &SimulationTrace::qd, &SimulationTrace::q_d, &SimulationTrace::tau_cmd,
                 &SimulationTrace::r, &SimulationTrace::threshold, &SimulationTrace::tau_K})
    EXPECT_TRUE(same(a.*m, b.*m));
  for (auto m : {&SimulationTrace::theta, &SimulationTrace::theta_dot, &SimulationTrace::tau_J, &SimulationTrace::theta_d,
                 &SimulationTrace::tau_J_d})
    EXPECT_EQ((a.*m).rows(), 0);  // elastic only
  EXPECT_EQ(a.state, b.state);
  EXPECT_EQ(a.collision, b.collision);
  EXPECT_EQ(a.isolated_link, b.isolated_link);
  ASSERT_EQ(a.events.size(), b.events.size());
  for (std::size_t i = 0; i < a.contacts.size(); ++i) {
    EXPECT_TRUE(same(a.contacts[i].force, b.contacts[i].force));
    EXPECT_TRUE(same(a.contacts[i].other, b.contacts[i].other));
  }
  EXPECT_EQ(a.tick[1], 2);
  // the noise and the friction matter: another seed, or no friction, gives another trace
  RigidSimulationConfig other = c;
  other.seed = 99;
  EXPECT_FALSE(same(a.r, simulate_rigid(lwr3(), other).r));
  other = c;
  other.friction = FrictionParameters{};
  EXPECT_FALSE(same(a.r, simulate_rigid(lwr3(), other).r));
}

TEST(RigidSimulation, StartsAtRestAndTheUnmodelledFrictionIsWhatTheResidualReads) {
  // no contact, no motion before t_start: the arm stays at q_in; in motion, the plant's
  // unmodelled viscous friction is what the residual reports: r ~ -viscous qd at cruise
  RigidSimulationConfig c = RigidSimulationConfig::defaults(*lwr3());
  c.t_start = 0.2;
  c.duration = 1.5;
  c.friction.viscous = VectorXd::Constant(7, 2.0);
  const SimulationTrace tr = simulate_rigid(lwr3(), c);
  double still = 0.0;
  for (int s = 0; tr.t[s] < c.t_start; ++s) still = std::max(still, (tr.q.row(s).transpose() - c.q_in).cwiseAbs().maxCoeff());
  const int s = tr.samples() - 1;  // cruising at 10 deg/s
  const VectorXd r = tr.r.row(s).transpose(), expected = -2.0 * tr.qd.row(s).transpose();
  std::printf("rigid at rest: max |q - q_in| %.2e rad; at cruise r = %s vs -viscous qd, max diff %.3f N m\n", still,
              [&] {
                static char buf[96];
                std::snprintf(buf, sizeof buf, "(%.3f %.3f .. %.3f)", r[0], r[1], r[3]);
                return buf;
              }(),
              (r - expected).cwiseAbs().maxCoeff());
  EXPECT_LT(still, 1e-9);
  EXPECT_GT(expected.cwiseAbs().maxCoeff(), 0.3);
  EXPECT_LT((r - expected).cwiseAbs().maxCoeff(), 0.1 * expected.cwiseAbs().maxCoeff());
}

TEST(RigidSimulation, BadConfigNamesTheField) {
  const auto message = [](const RigidSimulationConfig& c) {
    try {
      (void)simulate_rigid(lwr3(), c);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  RigidSimulationConfig good = RigidSimulationConfig::defaults(*lwr3());
  good.duration = 0.01;
  RigidSimulationConfig c = good;
  c.q_fin = VectorXd::Zero(6);
  EXPECT_NE(message(c).find("q_fin"), std::string::npos) << message(c);
  c = good;
  c.cruise_speed = -1;
  EXPECT_NE(message(c).find("cruise_speed"), std::string::npos) << message(c);
  c = good;
  c.position_noise = VectorXd::Constant(7, -1.0);
  EXPECT_NE(message(c).find("position_noise[0]"), std::string::npos) << message(c);
  c = good;
  c.friction.coulomb = VectorXd::Constant(7, 1.0);
  EXPECT_NE(message(c).find("friction.velocity_scale"), std::string::npos) << message(c);
  c = good;
  c.substeps = -1;
  EXPECT_NE(message(c).find("substeps"), std::string::npos) << message(c);
  c = good;
  c.contacts = {ContactSpec::human_arm(Vector3d::Zero(), 0.04, 0.0)};
  EXPECT_NE(message(c).find("contacts[0].mass"), std::string::npos) << message(c);
  c = good;
  c.pipeline.dt = 0.0;
  EXPECT_NE(message(c).find("dt"), std::string::npos) << message(c);
  EXPECT_THROW((void)simulate_rigid(nullptr, good), std::invalid_argument);
  EXPECT_THROW((void)simulate_rigid(lwr3(), good, testing::builtin("planar_2r")), std::invalid_argument);
}

}  // namespace
}  // namespace safereflex
