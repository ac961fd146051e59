// The contact classifier (detection/contact_classifier.hpp) on one joint in closed loop: a 1 kg m^2
// link tracked by a PD law (omega 30 rad/s) until the flag, then the damped reflex of the rigid
// pipeline (tau = r - K_D qd); the residual is the exact discrete low pass of the contact torque.
// Passive contacts (a stiff stop hit at 0.3 rad/s, a stiff and a soft stop crept into at 0.03 rad/s)
// are collisions; active ones (a push rising over 0.5 s on a holding joint, and one against the
// joint's own motion) are intended. The filter inversion recovers a step of tau_K; bad
// configurations name the field; the update allocates nothing.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <string>

#include "alloc_guard.hpp"
#include "safereflex/detection/collision_detector.hpp"
#include "safereflex/detection/contact_classifier.hpp"

namespace safereflex {
namespace {

using Eigen::VectorXd;

struct OneJoint {
  double v = 0.0;           // commanded speed [rad/s]
  std::function<double(double t, double q, double qd)> tau_K;  // the contact [N m]
  double duration = 2.0;
};

struct Outcome {
  ContactClass kind = ContactClass::none;
  ClassRule rule = ClassRule::none;
  double flag_t = -1.0, decided_t = -1.0;  // [s]
};

Outcome run(const OneJoint& s, const ClassifierConfig& cc = ClassifierConfig{}) {
  constexpr double dt = 1e-3, I = 1.0, Kp = 900.0, Kd = 60.0, K_I = 25.0;
  constexpr int sub = 20;
  DetectionConfig dc;
  dc.r_low = VectorXd::Constant(1, 5.0);
  const VectorXd gains = VectorXd::Constant(1, K_I);
  CollisionDetector det(dc, gains);
  ContactClassifier cls(cc, gains);
  double q = 0.0, qd = 0.0, r = 0.0;
  bool reflex = false;
  Outcome o;
  VectorXd rv(1), qdv(1), zero = VectorXd::Zero(1);
  Detection d;
  Classification c;
  for (int k = 0; k * dt <= s.duration; ++k) {
    const double t = k * dt;
    rv[0] = r, qdv[0] = qd;
    const Status st = k == 0 ? det.start(rv, d) : det.update(dt, rv, qdv, zero, zero, d);
    EXPECT_EQ(st, Status::ok);
    if (k > 0) cls.update(k, dt, rv, qdv, d, det.threshold(), c);
    if (d.collision && !reflex) reflex = true, o.flag_t = t;
    if (c.decided_tick >= 0 && o.decided_t < 0) o.kind = c.kind, o.rule = c.rule, o.decided_t = c.decided_tick * dt;
    const double tau = reflex ? r - Kd * qd : Kp * (s.v * t - q) + Kd * (s.v - qd);
    const double h = dt / sub, a = 1.0 - std::exp(-K_I * h);
    for (int i = 0; i < sub; ++i) {  // semi-implicit Euler; the residual the exact low pass of tau_K
      const double tk = s.tau_K(t + i * h, q, qd);
      qd += h * (tau + tk) / I;
      q += h * qd;
      r += a * (tk - r);
    }
  }
  std::printf("  flag at %.3f s, decided %s (%s) at %.3f s, %.1f ms after the flag\n", o.flag_t, to_string(o.kind),
              to_string(o.rule), o.decided_t, 1e3 * (o.decided_t - o.flag_t));
  return o;
}

// A one-sided spring-damper stop at q_c: k [N m/rad], c [N m s/rad] (it only pushes).
std::function<double(double, double, double)> stop(double q_c, double k, double c) {
  return [=](double, double q, double qd) { return q > q_c ? std::min(0.0, -k * (q - q_c) - c * qd) : 0.0; };
}
// A push rising as a raised cosine over `rise` seconds from t0 to F [N m], then held.
std::function<double(double, double, double)> push(double t0, double rise, double F) {
  return [=](double t, double, double) {
    if (t < t0) return 0.0;
    const double x = std::min((t - t0) / rise, 1.0);
    return F * 0.5 * (1.0 - std::cos(M_PI * x));
  };
}

TEST(ContactClassifier, AStiffStopHitAtSpeedIsACollision) {
  const Outcome o = run({0.3, stop(0.15, 2e4, 20.0), 1.5});
  ASSERT_GE(o.flag_t, 0.0);
  EXPECT_EQ(o.kind, ContactClass::collision);
  EXPECT_EQ(o.rule, ClassRule::impact);
  EXPECT_LE(o.decided_t - o.flag_t, 0.002);
  // without the rise-time rule the physics decides alike: the force fell as the arm retreated
  ClassifierConfig no_rise;
  no_rise.impact_rise = 0.0;
  const Outcome p = run({0.3, stop(0.15, 2e4, 20.0), 1.5}, no_rise);
  EXPECT_EQ(p.kind, ContactClass::collision);
  EXPECT_EQ(p.rule, ClassRule::passive_drop);
  EXPECT_LE(p.decided_t - p.flag_t, 0.02);
}

TEST(ContactClassifier, CreepingIntoASoftStopIsACollisionAlthoughItsForceRisesSlowly) {
  // 0.03 rad/s into 200 N m/rad: the torque reaches the 5 N m threshold after 0.8 s of contact
  const Outcome o = run({0.03, stop(0.03, 200.0, 2.0), 3.0});
  ASSERT_GE(o.flag_t, 0.0);
  EXPECT_EQ(o.kind, ContactClass::collision);
  EXPECT_NE(o.rule, ClassRule::impact) << "a slow rise must not pass for an impact";
  EXPECT_LE(o.decided_t - o.flag_t, ClassifierConfig{}.window + 1e-9);
}

TEST(ContactClassifier, CreepingIntoAStiffStopIsACollisionOnceTheArmStopsPressing) {
  // 0.03 rad/s into 2e4 N m/rad: the torque rises at 600 N m/s, from the onset to twice the
  // threshold in 14 ms, too slow for an impact. At the flag the reflex stops pressing, and a
  // passive stop's torque goes with it long before the arm has backed off measurably (the stop
  // lets go first); a hand's would not.
  const Outcome o = run({0.03, stop(0.03, 2e4, 20.0), 2.0});
  ASSERT_GE(o.flag_t, 0.0);
  EXPECT_EQ(o.kind, ContactClass::collision);
  EXPECT_EQ(o.rule, ClassRule::force_fell);
  EXPECT_LE(o.decided_t - o.flag_t, 0.02);
  // with fall_fraction 1 (only a fall to zero) the same contact waits for its retreat
  ClassifierConfig no_fall;
  no_fall.fall_fraction = 1.0;
  const Outcome p = run({0.03, stop(0.03, 2e4, 20.0), 2.0}, no_fall);
  EXPECT_EQ(p.kind, ContactClass::collision);
  EXPECT_GT(p.decided_t - p.flag_t, o.decided_t - o.flag_t);
}

TEST(ContactClassifier, APushOnAHoldingJointIsIntended) {
  const Outcome o = run({0.0, push(0.2, 0.5, 12.0), 1.5});
  ASSERT_GE(o.flag_t, 0.0);
  EXPECT_EQ(o.kind, ContactClass::intended);
  EXPECT_LE(o.decided_t - o.flag_t, ClassifierConfig{}.window + 1e-9);
}

TEST(ContactClassifier, APushAgainstTheJointsOwnMotionIsIntended) {
  // the joint moves at 0.2 rad/s; the hand pushes back (negative torque) while it advances: the
  // joint did work on the hand before the flag, as it would on an obstacle
  const Outcome o = run({0.2, push(0.2, 0.5, -12.0), 1.5});
  ASSERT_GE(o.flag_t, 0.0);
  EXPECT_EQ(o.kind, ContactClass::intended);
  EXPECT_LE(o.decided_t - o.flag_t, ClassifierConfig{}.window + 1e-9);
}

TEST(ContactClassifier, TheFilterInversionRecoversAStepOfTheExternalTorque) {
  // r the exact low pass of a step tau_K = F at t = 0: r_k = F (1 - e^{-a k}), a = K_I h. The
  // backward difference over m samples gives tau_hat = r_k + (r_k - r_{k-m}) / (a m), so
  //     tau_hat - F = (F - r_k) ((e^{a m} - 1) / (a m) - 1)        (exactly; 1 % of F - r_k at m = 4)
  const double F = 10.0, K = 25.0, dt = 1e-3, a = K * dt;
  const VectorXd gains = VectorXd::Constant(1, K);
  ClassifierConfig cc;
  const int m = cc.derivative_samples;
  ContactClassifier cls(cc, gains);
  DetectionConfig dc;
  dc.r_low = VectorXd::Constant(1, 50.0);
  CollisionDetector det(dc, gains);
  VectorXd r(1), z = VectorXd::Zero(1);
  Detection d;
  Classification c;
  for (int k = 0; k < 40; ++k) {
    r[0] = F * (1.0 - std::exp(-a * k));
    ASSERT_EQ(k == 0 ? det.start(r, d) : det.update(dt, r, z, z, z, d), Status::ok);
    cls.update(k, dt, r, z, d, det.threshold(), c);
    if (k >= m) {
      const double expected = F + (F - r[0]) * (std::expm1(a * m) / (a * m) - 1.0);
      EXPECT_NEAR(c.tau_ext_norm, expected, 1e-12 * F) << "sample " << k;
    }
  }
}

TEST(ContactClassifier, BadConfigurationsNameTheField) {
  const auto message = [](ClassifierConfig c) {
    try {
      c.validate();
    } catch (const ConfigError& e) {
      return std::string(e.field()) + ": " + e.what();
    }
    return std::string("accepted");
  };
  ClassifierConfig c;
  c.onset_fraction = 1.0;
  EXPECT_EQ(message(c), "onset_fraction: onset_fraction = 1: expected in (0, 1)");
  c = ClassifierConfig{};
  c.window = 0.0;
  EXPECT_NE(message(c).find("window: window = 0"), std::string::npos) << message(c);
  c = ClassifierConfig{};
  c.derivative_samples = 0;
  EXPECT_EQ(message(c), "derivative_samples: derivative_samples = 0: expected an integer in [1, 64]");
  c = ClassifierConfig{};
  c.passive_fraction = 1.5;
  EXPECT_EQ(message(c), "passive_fraction: passive_fraction = 1.5: expected in (0, 1]");
  c = ClassifierConfig{};
  c.fall_fraction = 0.0;
  EXPECT_EQ(message(c), "fall_fraction: fall_fraction = 0: expected in (0, 1]");
}

TEST(ContactClassifier, UpdateDoesNotAllocate) {
  const VectorXd gains = VectorXd::Constant(7, 25.0);
  ContactClassifier cls(ClassifierConfig{}, gains);
  VectorXd r = VectorXd::Zero(7), qd = VectorXd::Constant(7, 0.1), th = VectorXd::Constant(7, 5.0);
  Detection d;
  Classification c;
  testing::AllocationGuard guard;
  for (int k = 0; k < 2000; ++k) {
    r.setConstant(k < 1000 ? 0.01 * k : 0.0);
    d.collision = d.over = r[0] > 5.0;
    cls.update(k, 1e-3, r, qd, d, th, c);
  }
  EXPECT_EQ(guard.count(), 0u);
}

}  // namespace
}  // namespace safereflex
