// Point contacts (sim/contact.hpp): the Hunt-Crossley law is zero apart and never pulls; a 1-D
// drop on the balloon keeps its energy without damping (e = 1) and loses exactly the damping's
// work with it (e < 1, close to Hunt-Crossley's e^2 = 1 - 4/3 c v); tau_K = J_v^T F against
// finite differences of the point position (virtual work); the human arm is pushed away and comes
// back; ContactSet::rates is its own ODE and a pure function of (t, q, qd, y) (what a plant's RK4
// integrates); the push profile; errors; no allocation.
#include "safereflex/sim/contact.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "alloc_guard.hpp"
#include "safereflex/sim/rk4.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::Vector3d;
using Eigen::VectorXd;

const Eigen::VectorXd kNoState;

ContactReading eval(const PointContact& c, const Vector3d& p, const Vector3d& v, double t = 0.0) {
  ContactReading r;
  VectorXd ydot(c.state_size()), y(c.state_size());
  c.initial_state(y);
  c.evaluate(t, p, v, y, r, ydot);
  return r;
}

TEST(Contact, HuntCrossleyLaw) {
  const HuntCrossley law{1e4, 1.5, 0.5};
  EXPECT_EQ(law.force(-0.01, 1.0), 0.0);
  EXPECT_EQ(law.force(0.0, 1.0), 0.0);
  EXPECT_DOUBLE_EQ(law.force(0.04, 0.0), 1e4 * std::pow(0.04, 1.5));
  EXPECT_DOUBLE_EQ(law.force(0.04, 0.2), 1e4 * std::pow(0.04, 1.5) * 1.1);
  EXPECT_EQ(law.force(0.04, -3.0), 0.0);  // 1 + c delta_dot < 0: clamped, never pulls
  const HuntCrossley linear{4e4, 1.0, 0.2};
  EXPECT_DOUBLE_EQ(linear.force(0.01, 0.5), 4e4 * 0.01 * 1.1);
}

TEST(Contact, BalloonForceIsZeroApartAlongTheNormalAndNeverPulls) {
  const Vector3d c(0.1, -0.4, 0.5);
  const BalloonContact b(6, Vector3d::Zero(), 0.05, c, 0.15, HuntCrossley{1e4, 1.5, 5.0});
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int touching = 0, clamped = 0;
  for (int k = 0; k < 20000; ++k) {
    const Vector3d dir = Vector3d(u(rng), u(rng), u(rng)).normalized();
    const double dist = 0.12 + 0.1 * (u(rng) + 1.0);  // 0.12 .. 0.32 m from the centre; contact below 0.2
    const Vector3d p = c + dist * dir, v(3 * u(rng), 3 * u(rng), 3 * u(rng));
    const ContactReading r = eval(b, p, v);
    EXPECT_NEAR(r.penetration, 0.2 - dist, 1e-15);
    EXPECT_NEAR(r.penetration_rate, -dir.dot(v), 1e-14);
    if (dist >= 0.2) {
      EXPECT_FALSE(r.touching);
      EXPECT_EQ(r.force.norm(), 0.0);
      continue;
    }
    ++touching;
    EXPECT_TRUE(r.touching);
    EXPECT_GE(r.force.dot(dir), 0.0);                          // pushes the probe out, never pulls
    EXPECT_LT((r.force - r.force.dot(dir) * dir).norm(), 1e-9 * (1.0 + r.force.norm()));  // along n
    if (r.force.norm() == 0.0) ++clamped;
  }
  std::printf("balloon: %d touching samples, %d clamped to zero (fast separation)\n", touching, clamped);
  EXPECT_GT(touching, 5000);
  EXPECT_GT(clamped, 100);
}

// A point mass m falling from height h0 above the balloon's top onto it (1-D, gravity -z),
// through BalloonContact, by fine RK4. Returns the coefficient of restitution v_out / v_in, the
// energy the damping dissipated (integral of its power) and the energy lost.
struct Drop {
  double e = 0.0, v_in = 0.0, dissipated = 0.0, lost = 0.0, rebound = 0.0, min_force = 0.0;
};
Drop drop(double c, double g, double v0, double h0) {
  const double m = 1.0, R = 0.15, k = 1e4, p = 1.5;
  const BalloonContact b(6, Vector3d::Zero(), 0.0, Vector3d::Zero(), R, HuntCrossley{k, p, c});
  const auto force = [&](const Eigen::VectorXd& x) {
    return eval(b, Vector3d(0, 0, x[0]), Vector3d(0, 0, x[1])).force.z();
  };
  const auto energy = [&](const Eigen::VectorXd& x) {
    const double delta = std::max(0.0, R - x[0]);
    return 0.5 * m * x[1] * x[1] + m * g * x[0] + k * std::pow(delta, p + 1) / (p + 1);
  };
  Rk4 rk4(2);
  VectorXd x(2);
  x << R + h0, -v0;
  const double E0 = energy(x), dt = 2e-6;
  Drop d;
  bool in = false;
  double t = 0.0;
  for (int i = 0; i < 5000000; ++i) {
    const VectorXd before = x;
    // x = (z, zd): m zdd = -m g + F_z
    rk4.step([&](double, const VectorXd& s, VectorXd& ds) { ds << s[1], -g + force(s) / m; }, t, dt, x);
    t += dt;
    // damping power: F_damp . v = k delta^p c delta_dot * (-delta_dot) ... as the difference of the
    // clamped force and its elastic part, times the velocity, by the trapezoid rule
    const auto damp_power = [&](const VectorXd& s) {
      const double delta = R - s[0];
      if (delta <= 0.0) return 0.0;
      return (force(s) - k * std::pow(delta, p)) * s[1];
    };
    d.dissipated -= 0.5 * dt * (damp_power(before) + damp_power(x));
    d.min_force = std::min(d.min_force, force(x));
    // speeds at the balloon's top z = R, from the samples just outside (gravity only there)
    const auto surface_speed = [&](const VectorXd& s) { return std::sqrt(s[1] * s[1] + 2.0 * g * (s[0] - R)); };
    if (!in && x[0] < R) in = true, d.v_in = surface_speed(before);
    if (in && x[0] >= R) {
      d.e = surface_speed(x) / d.v_in;
      // rebound height (gravity only): v^2 / 2g
      d.rebound = g > 0 ? x[1] * x[1] / (2 * g) : 0.0;
      d.lost = E0 - energy(x);
      return d;
    }
  }
  ADD_FAILURE() << "the mass never left the balloon";
  return d;
}

TEST(Contact, BalloonDropKeepsEnergyWithoutDampingAndLosesTheDampingWorkWithIt) {
  // undamped: e = 1 and the mass comes back to its drop height
  const Drop elastic = drop(0.0, 9.81, 0.0, 0.05);
  std::printf("drop, c = 0: v_in %.4f m/s, e = %.9f, rebound %.6f m of 0.05, energy lost %.2e J\n", elastic.v_in,
              elastic.e, elastic.rebound, elastic.lost);
  EXPECT_NEAR(elastic.e, 1.0, 1e-6);
  EXPECT_NEAR(elastic.rebound, 0.05, 1e-6);
  EXPECT_NEAR(elastic.lost, 0.0, 1e-7);
  // damped: e < 1, the energy lost is the damping's work (energy balance), force never negative
  const Drop damped = drop(0.5, 9.81, 0.0, 0.05);
  std::printf("drop, c = 0.5 s/m: v_in %.4f m/s, e = %.6f, rebound %.6f m, lost %.6f J, damping work %.6f J\n",
              damped.v_in, damped.e, damped.rebound, damped.lost, damped.dissipated);
  EXPECT_LT(damped.e, 0.95);
  EXPECT_GT(damped.e, 0.5);
  EXPECT_NEAR(damped.lost, damped.dissipated, 1e-6 * damped.lost);
  EXPECT_GE(damped.min_force, 0.0);
}

TEST(Contact, BalloonRestitutionMatchesHuntCrossley) {
  // no gravity, impact at v_in: e^2 = 1 - 4/3 c v_in to first order in c v_in, for any exponent
  // (the error left is second order: measured 0.65 (c v)^2)
  for (double cv : {0.01, 0.03, 0.1}) {
    const double v = 1.0, c = cv / v;
    const Drop d = drop(c, 0.0, v, 0.001);
    const double predicted = std::sqrt(1.0 - 4.0 / 3.0 * c * v);
    std::printf("impact c v = %.2f: e = %.6f, Hunt-Crossley %.6f, lost %.6f J = damping work %.6f J\n", cv, d.e,
                predicted, d.lost, d.dissipated);
    EXPECT_NEAR(d.e, predicted, 1.0 * cv * cv);
    EXPECT_NEAR(d.lost, d.dissipated, 1e-6 * d.lost);
  }
}

TEST(Contact, TauKIsTheVirtualWorkOfTheForce) {
  // tau_K,j = F . dp/dq_j, by central differences of the point position (independent of the
  // Jacobian code), for constant pushes on every body of lwr3 at random postures
  auto model = testing::builtin("lwr3");
  Dynamics dyn(model);
  std::mt19937 rng(11);
  double worst = 0.0;
  for (int body = 0; body < 7; ++body) {
    for (int trial = 0; trial < 5; ++trial) {
      const VectorXd q = testing::random_vector(rng, 7, 2.0), qd = testing::random_vector(rng, 7, 1.0);
      const Vector3d point = testing::random_vector(rng, 3, 0.1), F = testing::random_vector(rng, 3, 50.0);
      ContactSet set(model, {ContactSpec::push(F, -1.0, 1.0, 0.0, body, point)});
      VectorXd tau_K(7);
      ASSERT_EQ(set.evaluate(0.0, q, qd, tau_K), Status::ok);
      VectorXd fd(7);
      const double h = 1e-6;
      for (int j = 0; j < 7; ++j) {
        VectorXd qp = q, qm = q;
        qp[j] += h, qm[j] -= h;
        Vector3d pp, pm;
        ASSERT_EQ(dyn.point_position(qp, body, point, pp), Status::ok);
        ASSERT_EQ(dyn.point_position(qm, body, point, pm), Status::ok);
        fd[j] = F.dot(pp - pm) / (2 * h);
      }
      worst = std::max(worst, testing::rel_err(tau_K, fd, 1e-3));
      EXPECT_EQ((tau_K - set.tau_K(0)).norm(), 0.0);
      for (int j = body + 1; j < 7; ++j) EXPECT_EQ(tau_K[j], 0.0);  // joints beyond the body feel nothing
    }
  }
  std::printf("tau_K = J_v^T F against virtual work by finite differences: worst relative error %.2e\n", worst);
  EXPECT_LT(worst, 1e-8);
}

TEST(Contact, HumanArmIsPushedAwayAndComesBack) {
  // the probe moves into the resting arm at 0.5 m/s for 0.1 s, then back; the arm's state by
  // a plain RK4 of its ODE
  const HumanArmContact arm(4, Vector3d::Zero(), 0.05, Vector3d(0.3, 0, 0), 0.04, 2.0, 300.0, 30.0,
                            HuntCrossley{4e4, 1.0, 0.2});
  const auto probe = [](double t, Vector3d& p, Vector3d& v) {
    const double speed = t < 0.15 ? 0.5 : -0.5;
    p = Vector3d(0.2 + 0.5 * std::min(t, 0.15) - 0.5 * std::max(t - 0.15, 0.0), 0, 0);  // touches at 0.21 m
    v = Vector3d(speed, 0, 0);
  };
  VectorXd y(6), ydot(6);
  arm.initial_state(y);
  Rk4 rk4(6);
  ContactReading r;
  double max_push = 0.0, min_force = 0.0, t = 0.0;
  const double dt = 1e-5;
  for (int i = 0; i < 300000; ++i) {  // 3 s
    rk4.step([&](double s, const VectorXd& x, VectorXd& dx) {
               Vector3d p, v;
               probe(s, p, v);
               arm.evaluate(s, p, v, x, r, dx);
             }, t, dt, y);
    t += dt;
    max_push = std::max(max_push, y[0] - 0.3);
    Vector3d p, v;
    probe(t, p, v);
    arm.evaluate(t, p, v, y, r, ydot);
    min_force = std::min(min_force, -r.force.x());  // the probe is pushed toward -x, never pulled
  }
  std::printf("human arm: pushed %.4f m away, back to %.2e m from rest after 3 s\n", max_push, (y.head<3>() - Vector3d(0.3, 0, 0)).norm());
  EXPECT_GT(max_push, 0.01);
  EXPECT_LT((y.head<3>() - Vector3d(0.3, 0, 0)).norm(), 1e-3);
  EXPECT_LT(y.tail<3>().norm(), 1e-2);
  EXPECT_GE(min_force, 0.0);
}

TEST(Contact, ContactSetRatesAreTheHumanArmsOwnOde) {
  // the probe (flange) held still inside the arm's sphere: the arm is pushed off and oscillates
  // on its anchor spring. An RK4 on ContactSet::rates' ydot (as a plant's RK4 integrates it,
  // sim/external_load.hpp) against a plain RK4 of the arm's own ODE; and rates() is a pure
  // function: the same arguments give the same answer whatever was asked before, in any order.
  auto model = testing::builtin("lwr3");
  Dynamics dyn(model);
  const VectorXd q = (VectorXd(7) << 0.3, 0.5, -0.2, 0.8, 0.1, -0.4, 0.2).finished(), qd = VectorXd::Zero(7);
  Vector3d p;
  ASSERT_EQ(dyn.point_position(q, 6, Vector3d::Zero(), p), Status::ok);
  const Vector3d rest = p + Vector3d(0.06, 0.0, 0.0);  // 3 cm overlap with R + r_p = 0.09
  ContactSpec spec = ContactSpec::human_arm(rest);
  spec.body = 6;
  ContactSet set(model, {spec});
  ASSERT_EQ(set.state_size(), 6);
  const auto arm = make_contact(spec, *model);
  VectorXd y(6), y_set = set.initial_state(), tau_K(7);
  arm->initial_state(y);
  EXPECT_EQ(y, y_set);
  Rk4 rk4(6), rk4_set(6);
  const double dt = 1e-4;
  double t = 0.0;
  for (int i = 0; i < 2000; ++i) {
    rk4_set.step([&](double s, const VectorXd& x, VectorXd& dx) { ASSERT_EQ(set.rates(s, q, qd, x, tau_K, dx), Status::ok); },
                 t, dt, y_set);
    ContactReading r;
    rk4.step([&](double s, const VectorXd& x, VectorXd& dx) { arm->evaluate(s, p, Vector3d::Zero(), x, r, dx); }, t, dt, y);
    t += dt;
  }
  std::printf("RK4 on ContactSet::rates vs plain RK4 after 0.2 s: |dy| = %.2e, arm moved %.4f m\n", (y_set - y).norm(),
              (y.head<3>() - rest).norm());
  EXPECT_LT((y_set - y).norm(), 1e-12);
  EXPECT_GT((y.head<3>() - rest).norm(), 1e-3);
  // pure: the same (t, q, qd, y) twice, with another state asked in between, at any time
  VectorXd a(7), b(7), ya(6), yb(6), scratch(7), yscratch(6);
  ASSERT_EQ(set.rates(t, q, qd, y, a, ya), Status::ok);
  ASSERT_EQ(set.rates(t + 0.3 * dt, q, qd, set.initial_state(), scratch, yscratch), Status::ok);
  ASSERT_EQ(set.rates(t, q, qd, y, b, yb), Status::ok);
  EXPECT_EQ(a, b);
  EXPECT_EQ(ya, yb);
  EXPECT_NE(ya, yscratch);
  // a state of the wrong size is refused, the outputs untouched
  VectorXd short_y(5);
  EXPECT_EQ(set.rates(t, q, qd, short_y, b, yb), Status::wrong_size);
  EXPECT_EQ(b, a);
}

TEST(Contact, PushRampsSmoothly) {
  const PushContact push(6, Vector3d::Zero(), Vector3d(0, 0, -40), 1.0, 2.0, 0.1);
  EXPECT_EQ(push.shape(0.999), 0.0);
  EXPECT_EQ(push.shape(1.0), 0.0);
  EXPECT_NEAR(push.shape(1.05), 0.5, 1e-12);
  EXPECT_EQ(push.shape(1.5), 1.0);
  EXPECT_NEAR(push.shape(1.95), 0.5, 1e-12);
  EXPECT_EQ(push.shape(2.001), 0.0);
  // C1: no jump in s, and in its slope, anywhere
  double worst_jump = 0.0, prev_slope = 0.0;
  const double h = 1e-5;
  for (double t = 0.9; t < 2.1; t += h) {
    worst_jump = std::max(worst_jump, std::abs(push.shape(t + h) - push.shape(t)));
    const double slope = (push.shape(t + h) - push.shape(t)) / h;
    EXPECT_LT(std::abs(slope - prev_slope), 1e-2) << t;
    prev_slope = slope;
  }
  EXPECT_LT(worst_jump, 1e-3);
  const ContactReading r = eval(push, Vector3d(1, 2, 3), Vector3d::Zero(), 1.5);
  EXPECT_EQ(r.force, Vector3d(0, 0, -40));
  EXPECT_TRUE(r.touching);
}

TEST(Contact, EvaluateAllocatesNothing) {
  auto model = testing::builtin("lwr3");
  ContactSet set(model, {ContactSpec::balloon(Vector3d(0, -0.5, 0.7)), ContactSpec::human_arm(Vector3d(0.1, -0.3, 0.8)),
                         ContactSpec::push(Vector3d(1, 2, 3), 0.0, 1.0)});
  const VectorXd q = VectorXd::Constant(7, 0.3), qd = VectorXd::Constant(7, 0.1);
  VectorXd tau_K(7), y = set.initial_state(), ydot(set.state_size());
  testing::AllocationGuard guard;
  for (int i = 0; i < 100; ++i) {
    (void)set.evaluate(0.5, q, qd, tau_K);
    (void)set.evaluate(0.5, q, qd, y, tau_K);
    for (double s : {0.0, 0.5e-4, 0.5e-4, 1e-4}) (void)set.rates(s, q, qd, y, tau_K, ydot);
  }
  EXPECT_EQ(guard.count(), 0u);
}

TEST(Contact, ErrorsNameTheField) {
  auto model = testing::builtin("lwr3");
  const auto message = [&](ContactSpec s) {
    try {
      ContactSet set(model, {ContactSpec::push(Vector3d(1, 0, 0), 0, 1), s});
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  ContactSpec s = ContactSpec::balloon(Vector3d::Zero());
  s.radius = -1;
  EXPECT_NE(message(s).find("contacts[1].radius"), std::string::npos) << message(s);
  s = ContactSpec::balloon(Vector3d::Zero());
  s.body = 7;
  EXPECT_NE(message(s).find("contacts[1].body = 7"), std::string::npos) << message(s);
  s = ContactSpec::human_arm(Vector3d::Zero());
  s.mass = 0;
  EXPECT_NE(message(s).find("contacts[1].mass"), std::string::npos) << message(s);
  s = ContactSpec::balloon(Vector3d(NAN, 0, 0));
  EXPECT_NE(message(s).find("contacts[1].centre"), std::string::npos) << message(s);
  s = ContactSpec::push(Vector3d(1, 0, 0), 1.0, 1.1, 0.2);
  EXPECT_NE(message(s).find("contacts[1].ramp"), std::string::npos) << message(s);
  s = ContactSpec::balloon(Vector3d::Zero());
  s.exponent = 0.5;
  EXPECT_NE(message(s).find("contacts[1].exponent"), std::string::npos) << message(s);
}

}  // namespace
}  // namespace safereflex
