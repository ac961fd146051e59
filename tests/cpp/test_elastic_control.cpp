// The DLR-III elastic-joint controller (23)-(25): the gain conversion against the direct
// substitution of (23)+(24), the shaped motor dynamics, the zero-stiffness mode, the passivity
// condition (D_theta^-1, the erratum) from the storage function, the gain checks and their
// messages, the defaults, the feedforward from q_d(t) against RNEA and finite differences, a
// closed loop on the planar 2R, and no allocation per call.
#include "safereflex/control/elastic_control.hpp"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include <cmath>
#include <cstdio>
#include <functional>
#include <sstream>

#include "alloc_guard.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::ArrayXd;
using Eigen::VectorXd;
using Dense = Eigen::MatrixXd;
constexpr double kPi = 3.14159265358979323846;

// Uniform random vector in [lo, hi]^n.
VectorXd uniform(std::mt19937& rng, int n, double lo, double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = u(rng);
  return v;
}

// Random admissible gains: B_theta in (0.1, 0.9) B, D_s inside the passivity band.
ElasticGains random_gains(std::mt19937& rng, const DriveParameters& drive) {
  const int n = static_cast<int>(drive.B.size());
  ElasticGains g;
  g.B_theta = drive.B.cwiseProduct(uniform(rng, n, 0.1, 0.9));
  g.K_theta = uniform(rng, n, 100.0, 5000.0);
  g.D_theta = uniform(rng, n, 5.0, 100.0);
  const ArrayXd band = 2.0 * (drive.D.array() * g.D_theta.array()).sqrt();
  g.D_s = (drive.D.array() + band * uniform(rng, n, -0.9, 0.9).array()).cwiseMax(1e-3).matrix();
  return g;
}

std::string number(double x) {
  std::ostringstream s;
  s.precision(10);
  s << x;
  return s.str();
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no exception)";
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

std::vector<testing::NamedModel> elastic_models() {
  std::vector<testing::NamedModel> out;
  for (const std::string& n : builtin_model_names()) out.push_back({n, testing::builtin(n)});
  return out;
}

// A copy of `model` with the joint damping D set to `D`.
std::shared_ptr<const RobotModel> with_damping(const RobotModel& model, const VectorXd& D) {
  DriveParameters drive = model.drive();
  drive.D = D;
  return std::make_shared<const RobotModel>(model.with_drive(drive));
}

// (25) from the gain conversion against (24) put into (23), written as in the paper with
// diagonal matrices, on random states, targets and gains: they agree to 1e-12.
TEST(ElasticControl, GainConversionMatchesDirectSubstitution) {
  std::mt19937 rng(7);
  for (const auto& [name, model] : elastic_models()) {
    SCOPED_TRACE(name);
    const int n = model->dof();
    const DriveParameters& dr = model->drive();
    double worst = 0.0;
    for (int trial = 0; trial < 200; ++trial) {
      const ElasticGains eg = random_gains(rng, dr);
      const ElasticTorqueGains tg = ElasticTorqueGains::from(*model, eg);
      const VectorXd theta = testing::random_vector(rng, n, 2.0), theta_dot = testing::random_vector(rng, n, 2.0);
      const VectorXd tau_J = testing::random_vector(rng, n, 100.0), tau_J_dot = testing::random_vector(rng, n, 2000.0);
      const VectorXd theta_d = testing::random_vector(rng, n, 2.0), tau_J_d = testing::random_vector(rng, n, 100.0);
      const VectorXd theta_d_dot = trial % 2 ? testing::random_vector(rng, n, 2.0) : VectorXd::Zero(n);
      // (24), then (23)
      const Dense B = dr.B.asDiagonal(), Bt = eg.B_theta.asDiagonal(), K = dr.K.asDiagonal(), D = dr.D.asDiagonal();
      const Dense Ds = eg.D_s.asDiagonal(), Kt = eg.K_theta.asDiagonal(), Dt = eg.D_theta.asDiagonal();
      const Dense BBt = B * Bt.inverse(), I = Dense::Identity(n, n);
      const VectorXd u = tau_J_d + Kt * (theta_d - theta) + Dt * (theta_d_dot - theta_dot);
      const VectorXd direct = BBt * u + (I - BBt) * tau_J + (D - BBt * Ds) * (K.inverse() * tau_J_dot);
      VectorXd tau(n);
      ASSERT_EQ(elastic_torque(tg, theta, theta_dot, tau_J, tau_J_dot, theta_d, theta_d_dot, tau_J_d, tau), Status::ok);
      worst = std::max(worst, testing::rel_err(tau, direct));
    }
    EXPECT_LT(worst, 1e-12);
    std::printf("[%s] (25) vs (23)+(24): worst relative difference %.2e over 200 random sets\n", name.c_str(), worst);
  }
}

// (25) applied to the motor equation (21) gives B_theta thetadd + D_s K^-1 tau_J_dot + tau_J = u.
TEST(ElasticControl, InertiaShapingGivesTheDesiredMotorDynamics) {
  std::mt19937 rng(8);
  const auto model = testing::builtin("lwr3");
  const int n = model->dof();
  const DriveParameters& dr = model->drive();
  for (int trial = 0; trial < 100; ++trial) {
    const ElasticGains eg = random_gains(rng, dr);
    const ElasticTorqueGains tg = ElasticTorqueGains::from(*model, eg);
    const VectorXd theta = testing::random_vector(rng, n, 2.0), theta_dot = testing::random_vector(rng, n, 2.0);
    const VectorXd tau_J = testing::random_vector(rng, n, 100.0), tau_J_dot = testing::random_vector(rng, n, 2000.0);
    const VectorXd theta_d = testing::random_vector(rng, n, 2.0), theta_d_dot = testing::random_vector(rng, n, 2.0);
    const VectorXd tau_J_d = testing::random_vector(rng, n, 100.0);
    VectorXd tau(n);
    ASSERT_EQ(elastic_torque(tg, theta, theta_dot, tau_J, tau_J_dot, theta_d, theta_d_dot, tau_J_d, tau), Status::ok);
    // the plant's motor acceleration from (21): B thetadd = tau - D K^-1 tau_J_dot - tau_J
    const ArrayXd spring_rate = tau_J_dot.array() / dr.K.array();  // K^-1 tau_J_dot
    const ArrayXd thetadd = (tau.array() - dr.D.array() * spring_rate - tau_J.array()) / dr.B.array();
    const VectorXd lhs = (eg.B_theta.array() * thetadd + eg.D_s.array() * spring_rate + tau_J.array()).matrix();
    const VectorXd u = tau_J_d + eg.K_theta.cwiseProduct(theta_d - theta) + eg.D_theta.cwiseProduct(theta_d_dot - theta_dot);
    ASSERT_LT(testing::rel_err(lhs, u), 1e-12) << trial;
  }
}

// K_P = 0 (strategies 2, 3): theta_d has no effect at all; with K_P the same change does.
TEST(ElasticControl, ZeroStiffnessGivesNoPositionRestoringTorque) {
  std::mt19937 rng(9);
  const auto model = testing::builtin("lwr3");
  const int n = model->dof();
  const ElasticGains eg = ElasticGains::defaults(*model);
  const ElasticTorqueGains full = ElasticTorqueGains::from(*model, eg);
  const ElasticTorqueGains zero = full.with_zero_stiffness();
  const ElasticTorqueGains zero2 = ElasticTorqueGains::from(*model, eg.with_zero_stiffness());
  EXPECT_EQ(zero.K_P, VectorXd::Zero(n));
  EXPECT_EQ(zero2.K_P, VectorXd::Zero(n));
  EXPECT_EQ(zero2.K_D, full.K_D);
  EXPECT_EQ(zero2.K_Ptau, full.K_Ptau);
  EXPECT_EQ(zero2.K_Dtau, full.K_Dtau);
  for (int trial = 0; trial < 50; ++trial) {
    const VectorXd theta = testing::random_vector(rng, n, 2.0), theta_dot = testing::random_vector(rng, n, 2.0);
    const VectorXd tau_J = testing::random_vector(rng, n, 50.0), tau_J_dot = testing::random_vector(rng, n, 500.0);
    const VectorXd tau_J_d = testing::random_vector(rng, n, 50.0), zero_v = VectorXd::Zero(n);
    const VectorXd a = testing::random_vector(rng, n, 2.0), b = testing::random_vector(rng, n, 2.0);
    VectorXd ta(n), tb(n), fa(n), fb(n);
    ASSERT_EQ(elastic_torque(zero, theta, theta_dot, tau_J, tau_J_dot, a, zero_v, tau_J_d, ta), Status::ok);
    ASSERT_EQ(elastic_torque(zero, theta, theta_dot, tau_J, tau_J_dot, b, zero_v, tau_J_d, tb), Status::ok);
    EXPECT_EQ(ta, tb);  // bitwise: 0 * anything finite
    ASSERT_EQ(elastic_torque(full, theta, theta_dot, tau_J, tau_J_dot, a, zero_v, tau_J_d, fa), Status::ok);
    ASSERT_EQ(elastic_torque(full, theta, theta_dot, tau_J, tau_J_dot, b, zero_v, tau_J_d, fb), Status::ok);
    EXPECT_LT(testing::rel_err(fa - fb, full.K_P.cwiseProduct(a - b)), 1e-10);
  }
}

// The storage function of the closed loop (link + spring + shaped motor + K_theta spring) on
// decoupled link masses, with tau from elastic_torque() and the plant's (20)-(21):
//   Sdot = -[e^T D e - theta_dot^T (D - D_s) e + theta_dot^T D_theta theta_dot],  e = theta_dot - qd.
// Sdot <= 0 for all states iff D >= (D_s - D)^2 / (4 D_theta) (the D_theta^-1 reading). The
// extracted text's D >= 1/4 (D_s - D)^2 D_theta is neither sufficient nor necessary.
TEST(ElasticControl, PassivityConditionUsesDthetaInverse) {
  std::mt19937 rng(10);
  const int n = 3;
  DriveParameters dr;
  dr.gear_ratio = VectorXd::Constant(n, 100.0);
  dr.B = VectorXd::Constant(n, 2.0);
  dr.K = VectorXd::Constant(n, 1000.0);
  dr.D = VectorXd::Constant(n, 1.0);
  const VectorXd m = (VectorXd(n) << 0.5, 1.0, 3.0).finished();  // link inertias
  auto max_Sdot = [&](const VectorXd& D_theta, const VectorXd& D_s, double& analytic_err) {
    ElasticGains eg{0.4 * dr.B, D_s, VectorXd::Constant(n, 300.0), D_theta};
    const ElasticTorqueGains tg = ElasticTorqueGains::from_unchecked(dr, eg);
    const VectorXd theta_d = VectorXd::Constant(n, 0.3), zero_v = VectorXd::Zero(n);
    double worst = -INFINITY;
    analytic_err = 0.0;
    for (int k = 0; k < 2000; ++k) {
      const VectorXd q = testing::random_vector(rng, n, 1.0), theta = q + testing::random_vector(rng, n, 0.01);
      const VectorXd qd = testing::random_vector(rng, n, 1.0), theta_dot = testing::random_vector(rng, n, 1.0);
      const VectorXd tau_J = dr.K.cwiseProduct(theta - q), e = theta_dot - qd, tau_J_dot = dr.K.cwiseProduct(e);
      VectorXd tau(n);
      EXPECT_EQ(elastic_torque(tg, theta, theta_dot, tau_J, tau_J_dot, theta_d, zero_v, zero_v, tau), Status::ok);
      // plant: m qdd = tau_J + D e (20, no gravity, tau_K = 0); B thetadd = tau - D e - tau_J (21)
      const ArrayXd qdd = (tau_J + dr.D.cwiseProduct(e)).array() / m.array();
      const ArrayXd thetadd = (tau - dr.D.cwiseProduct(e) - tau_J).array() / dr.B.array();
      // Sdot = qd m qdd + theta_dot B_theta thetadd + e K (theta - q) + (theta - theta_d) K_theta theta_dot
      const double Sdot = (qd.array() * m.array() * qdd).sum() +
                          (theta_dot.array() * eg.B_theta.array() * thetadd).sum() + e.dot(tau_J) +
                          (theta - theta_d).cwiseProduct(eg.K_theta).dot(theta_dot);
      const double form = (e.array() * dr.D.array() * e.array() - theta_dot.array() * (dr.D - D_s).array() * e.array() +
                           theta_dot.array() * D_theta.array() * theta_dot.array()).sum();
      const double scale = tau.cwiseAbs().sum() * theta_dot.cwiseAbs().sum() + tau_J.cwiseAbs().sum() * e.cwiseAbs().sum();
      analytic_err = std::max(analytic_err, std::abs(Sdot + form) / scale);
      worst = std::max(worst, Sdot / (theta_dot.squaredNorm() + e.squaredNorm()));
    }
    return worst;
  };
  double err = 0.0;
  // (a) text's condition holds (1/4 * 2^2 * 0.5 = 0.5 <= 1), the inverse one fails (2 > 1): energy is made
  const VectorXd Dt_a = VectorXd::Constant(n, 0.5), Ds_a = VectorXd::Constant(n, 3.0);
  const double Sdot_a = max_Sdot(Dt_a, Ds_a, err);
  EXPECT_LT(err, 1e-12);
  EXPECT_GT(Sdot_a, 0.05);
  // (b) text's condition fails (1/4 * 3^2 * 4 = 9 > 1), the inverse one holds (9/16 <= 1): passive
  const VectorXd Dt_b = VectorXd::Constant(n, 4.0), Ds_b = VectorXd::Constant(n, 4.0);
  const double Sdot_b = max_Sdot(Dt_b, Ds_b, err);
  EXPECT_LT(err, 1e-12);
  EXPECT_LE(Sdot_b, 1e-9);
  // (c) on the boundary, D = (D_s - D)^2 / (4 D_theta) (D_s = 1 + 2 sqrt(4) = 5): semi-definite, still passive
  const double Sdot_c = max_Sdot(Dt_b, VectorXd::Constant(n, 5.0), err);
  EXPECT_LE(Sdot_c, 1e-9);
  std::printf("max Sdot / (|theta_dot|^2 + |e|^2): text-only %.3f, inverse-only %.3e, boundary %.3e\n", Sdot_a, Sdot_b,
              Sdot_c);
}

// A gain set just outside the passivity bound is refused with the joint's name and values; just
// inside passes; the bound is exactly |D_s - D| <= 2 sqrt(D D_theta).
TEST(ElasticControl, RefusesNonPassiveGainsNamingJointAndValues) {
  const auto model = testing::builtin("lwr3");
  const DriveParameters& dr = model->drive();
  const ElasticGains base = ElasticGains::defaults(*model);
  const int j = 3;  // lwr3_joint_4, D = 5
  const double band = 2.0 * std::sqrt(dr.D[j] * base.D_theta[j]);
  for (const double side : {1.0, -1.0}) {
    ElasticGains out = base, in = base;
    out.D_s[j] = dr.D[j] + side * band * (1.0 + 1e-6);
    in.D_s[j] = dr.D[j] + side * band * (1.0 - 1e-9);
    if (out.D_s[j] <= 0.0) continue;  // below: D_s > 0 is the binding check (tested below)
    const std::string msg = message_of([&] { (void)ElasticTorqueGains::from(*model, out); });
    EXPECT_TRUE(contains(msg, "joint 'lwr3_joint_4' (index 3)")) << msg;
    EXPECT_TRUE(contains(msg, "passivity needs D >= (D_s - D)^2 / (4 D_theta)")) << msg;
    EXPECT_TRUE(contains(msg, "D = 5, D_s = " + number(out.D_s[j]) + ", D_theta = " + number(base.D_theta[j]))) << msg;
    EXPECT_NO_THROW((void)ElasticTorqueGains::from(*model, in));
    std::printf("refused: %s\n", msg.c_str());
  }
  // below the band too: D = 5, D_theta = 1 -> D_s in [0.528, 9.47]; D_s = 0.5 is refused
  ElasticGains low = base;
  low.D_theta[j] = 1.0;
  low.D_s[j] = 0.5;
  EXPECT_TRUE(contains(message_of([&] { low.validate(*model); }), "D_s in [0.527864045, 9.472135955]"));
  low.D_s[j] = 0.53;
  EXPECT_NO_THROW(low.validate(*model));
}

TEST(ElasticControl, RefusesBadGainsWithMessages) {
  const auto model = testing::builtin("lwr3");
  const ElasticGains base = ElasticGains::defaults(*model);
  auto msg_with = [&](const std::function<void(ElasticGains&)>& edit) {
    ElasticGains g = base;
    edit(g);
    return message_of([&] { g.validate(*model); });
  };
  std::string m = msg_with([](ElasticGains& g) { g.B_theta[0] = 3.1; });  // = B: no shaping is not 0 < B_theta < B
  EXPECT_TRUE(contains(m, "joint 'lwr3_joint_1' (index 0): B_theta = 3.1 kg m^2 must be below the motor inertia B = 3.1"))
      << m;
  m = msg_with([](ElasticGains& g) { g.B_theta[6] = -0.1; });
  EXPECT_TRUE(contains(m, "ElasticGains.B_theta of joint 'lwr3_joint_7' (index 6) = -0.1: expected finite and > 0")) << m;
  m = msg_with([](ElasticGains& g) { g.K_theta[2] = -1.0; });
  EXPECT_TRUE(contains(m, "ElasticGains.K_theta of joint 'lwr3_joint_3' (index 2) = -1: expected finite and >= 0")) << m;
  m = msg_with([](ElasticGains& g) { g.D_theta[1] = NAN; });
  EXPECT_TRUE(contains(m, "ElasticGains.D_theta of joint 'lwr3_joint_2' (index 1) = nan")) << m;
  m = msg_with([](ElasticGains& g) { g.D_s[4] = 0.0; });
  EXPECT_TRUE(contains(m, "ElasticGains.D_s of joint 'lwr3_joint_5' (index 4) = 0: expected finite and > 0")) << m;
  m = msg_with([](ElasticGains& g) { g.D_s = VectorXd::Constant(6, 1.0); });
  EXPECT_TRUE(contains(m, "ElasticGains.D_s: expected 7 values (one per joint), got 6")) << m;
  EXPECT_NO_THROW(base.with_zero_stiffness().validate(*model));  // K_theta = 0 is allowed
  // a joint without viscosity admits no D_s > 0
  VectorXd D = model->drive().D;
  D[5] = 0.0;
  m = message_of([&] { (void)ElasticGains::defaults(*with_damping(*model, D)); });
  EXPECT_TRUE(contains(m, "joint 'lwr3_joint_6' (index 5)") && contains(m, "D = 0") &&
              contains(m, "a joint with D = 0 admits only D_s = 0")) << m;
  // no drive parameters at all
  const RobotModel ur5 = RobotModel::from_urdf(testing::robot_urdf("ur5"), "base_link", "tool0");
  m = message_of([&] { (void)ElasticGains::defaults(ur5); });
  EXPECT_TRUE(contains(m, "has no drive parameters")) << m;
  EXPECT_THROW(ElasticController(std::make_shared<const RobotModel>(ur5)), std::invalid_argument);
  EXPECT_THROW(ElasticController(nullptr), std::invalid_argument);
  // defaults' own arguments
  EXPECT_THROW((void)ElasticGains::defaults(*model, 10.0, 1.0), std::invalid_argument);
  EXPECT_THROW((void)ElasticGains::defaults(*model, 0.0), std::invalid_argument);
  EXPECT_THROW((void)ElasticGains::defaults(*model, 10.0, 0.3, 0.7, 0.5), std::invalid_argument);
}

// The lwr3 defaults: B_theta = 0.3 B, the rigid mode (B_theta + M_max) at 5 Hz with zeta = 0.7,
// K_theta in series with K giving its stiffness, passivity margin 4.
TEST(ElasticControl, DefaultsForLwr3) {
  const auto model = testing::builtin("lwr3");
  const DriveParameters& dr = model->drive();
  const ElasticGains g = ElasticGains::defaults(*model);
  const ElasticTorqueGains t = ElasticTorqueGains::from(*model, g);
  const VectorXd M_max = max_link_inertia(*model);
  const double w = 2.0 * kPi * 5.0;
  for (int i = 0; i < model->dof(); ++i) {
    SCOPED_TRACE(i);
    const double J = g.B_theta[i] + M_max[i], k = g.K_theta[i] * dr.K[i] / (g.K_theta[i] + dr.K[i]);
    EXPECT_NEAR(g.B_theta[i], 0.3 * dr.B[i], 1e-15);
    EXPECT_NEAR(std::sqrt(k / J), w, 1e-9 * w);                      // rigid mode at 5 Hz
    EXPECT_NEAR(g.D_theta[i] / (2.0 * std::sqrt(k * J)), 0.7, 1e-9);  // zeta
    const double margin = 4.0 * dr.D[i] * g.D_theta[i] / std::pow(g.D_s[i] - dr.D[i], 2);
    EXPECT_NEAR(margin, 4.0, 1e-9);
    EXPECT_NEAR(t.K_Ptau[i], 1.0 / 0.3 - 1.0, 1e-12);
    std::printf("%s: B %.3f K %.0f D %.1f M_max %.4f | B_theta %.4f K_theta %.1f D_theta %.2f D_s %.2f | K_P %.0f "
                "K_D %.1f K_Ptau %.4f K_Dtau %.3e\n",
                model->joint_names()[i].c_str(), dr.B[i], dr.K[i], dr.D[i], M_max[i], g.B_theta[i], g.K_theta[i],
                g.D_theta[i], g.D_s[i], t.K_P[i], t.K_D[i], t.K_Ptau[i], t.K_Dtau[i]);
  }
  // a bandwidth too close to a spring's mode is lowered on that joint to k = K / 2 (K_theta = K)
  const ElasticGains fast = ElasticGains::defaults(*model, 40.0);
  for (int i = 0; i < model->dof(); ++i) {
    const double J = fast.B_theta[i] + M_max[i], k = fast.K_theta[i] * dr.K[i] / (fast.K_theta[i] + dr.K[i]);
    const double w_i = std::min(2.0 * kPi * 40.0, std::sqrt(dr.K[i] / (2.0 * J)));
    EXPECT_NEAR(std::sqrt(k / J), w_i, 1e-9 * w_i) << i;
    EXPECT_LE(fast.K_theta[i], dr.K[i] * (1 + 1e-12)) << i;
  }
}

// The planar 2R's heaviest posture is the stretched arm (q_2 = 0), which the sampling includes.
TEST(ElasticControl, MaxLinkInertiaOfThePlanar2rIsTheStretchedArm) {
  const auto model = testing::builtin("planar_2r");
  Dynamics dyn(model);
  Eigen::MatrixXd M0(2, 2), M(2, 2);
  ASSERT_EQ(dyn.mass_matrix(VectorXd::Zero(2), M0), Status::ok);
  const VectorXd M_max = max_link_inertia(*model);
  EXPECT_LT(testing::rel_err(M_max, M0.diagonal()), 1e-14);
  std::mt19937 rng(15);
  for (int k = 0; k < 100; ++k) {
    ASSERT_EQ(dyn.mass_matrix(testing::random_vector(rng, 2, 3.0), M), Status::ok);
    EXPECT_LE(M(0, 0), M_max[0] * (1 + 1e-14));
  }
}

// Static desired posture: tau_J,d = g(q_d), theta_d = q_d + K^-1 g(q_d), rates zero.
TEST(ElasticControl, FeedforwardOnAStaticPostureIsGravity) {
  std::mt19937 rng(12);
  for (const auto& [name, model] : elastic_models()) {
    SCOPED_TRACE(name);
    const int n = model->dof();
    ElasticController ctl(model);
    Dynamics dyn(model);
    const VectorXd K = model->drive().K, zero_v = VectorXd::Zero(n);
    for (int trial = 0; trial < 20; ++trial) {
      const VectorXd q_d = testing::random_vector(rng, n, 2.0);
      VectorXd tJ(n), tJd(n), th(n), thd(n), g(n);
      ASSERT_EQ(ctl.feedforward(q_d, zero_v, zero_v, zero_v, tJ, tJd, th, thd), Status::ok);
      ASSERT_EQ(dyn.gravity(q_d, g), Status::ok);
      EXPECT_LT(testing::rel_err(tJ, g, 1e-6), 1e-12);
      EXPECT_LT((th - (q_d + g.cwiseQuotient(K))).cwiseAbs().maxCoeff(), 1e-14);
      EXPECT_EQ(tJd, zero_v);
      EXPECT_EQ(thd, zero_v);
    }
  }
}

// A smooth desired motion q_d(t) = a + b sin(w t + phi), derivatives in closed form.
struct Sine {
  VectorXd a, b, w, phi;
  VectorXd d(int k, double t) const {  // k-th time derivative
    VectorXd v(a.size());
    for (Eigen::Index i = 0; i < a.size(); ++i)
      v[i] = (k == 0 ? a[i] : 0.0) + b[i] * std::pow(w[i], k) * std::sin(w[i] * t + phi[i] + k * kPi / 2);
    return v;
  }
};

// Moving: with D = 0, tau_J,d is RNEA exactly and tau_J_dot_d its time derivative (central
// difference on the exact trajectory); the qddd term is M(q_d) qddd_d; with the model's D,
// tau_J,d - RNEA = -D K^-1 dRNEA/dt, and theta_d_dot differs from d(theta_d)/dt by the stated
// O((D K^-1)) amount only.
TEST(ElasticControl, FeedforwardOnAMotionIsInverseDynamicsPlusTheDampingTerm) {
  std::mt19937 rng(13);
  for (const auto& [name, model] : elastic_models()) {
    SCOPED_TRACE(name);
    const int n = model->dof();
    const Sine traj{testing::random_vector(rng, n, 1.0), uniform(rng, n, 0.2, 0.8), uniform(rng, n, 1.0, 3.0),
                    testing::random_vector(rng, n, 3.0)};
    const auto model0 = with_damping(*model, VectorXd::Zero(n));
    ElasticController ctl(model), ctl0(model0);
    Dynamics dyn(model);
    const VectorXd K = model->drive().K, D = model->drive().D;
    auto rnea = [&](double t) {
      VectorXd id(n);
      EXPECT_EQ(dyn.inverse_dynamics(traj.d(0, t), traj.d(1, t), traj.d(2, t), id), Status::ok);
      return id;
    };
    auto ff = [&](ElasticController& c, double t, bool jerk, VectorXd& tJ, VectorXd& tJd, VectorXd& th, VectorXd& thd) {
      tJ.resize(n), tJd.resize(n), th.resize(n), thd.resize(n);
      const VectorXd qddd = jerk ? traj.d(3, t) : VectorXd::Zero(n);
      ASSERT_EQ(c.feedforward(traj.d(0, t), traj.d(1, t), traj.d(2, t), qddd, tJ, tJd, th, thd), Status::ok);
    };
    for (const double t : {0.0, 0.37, 1.9}) {
      const double h = 1e-5;  // finite differences on the exact trajectory
      const VectorXd id = rnea(t), id_dot = (rnea(t + h) - rnea(t - h)) / (2 * h);
      const VectorXd id_ddot = (rnea(t + 1e-3) - 2 * id + rnea(t - 1e-3)) / 1e-6;
      VectorXd tJ, tJd, th, thd, tJ0, tJd0, th0, thd0, tJn, tJdn, thn, thdn;
      // D = 0: exact inverse dynamics
      ff(ctl0, t, true, tJ0, tJd0, th0, thd0);
      EXPECT_LT(testing::rel_err(tJ0, id), 1e-12);
      EXPECT_LT(testing::rel_err(tJd0, id_dot), 1e-7);
      EXPECT_LT((th0 - traj.d(0, t) - tJ0.cwiseQuotient(K)).cwiseAbs().maxCoeff(), 1e-15);
      EXPECT_LT((thd0 - traj.d(1, t) - tJd0.cwiseQuotient(K)).cwiseAbs().maxCoeff(), 1e-15);
      // without qddd the rate misses exactly M(q_d) qddd_d
      ff(ctl0, t, false, tJn, tJdn, thn, thdn);
      Eigen::MatrixXd M(n, n);
      ASSERT_EQ(dyn.mass_matrix(traj.d(0, t), M), Status::ok);
      EXPECT_LT(testing::rel_err(tJd0 - tJdn, M * traj.d(3, t)), 1e-7);
      // the model's D: tau_J,d = RNEA - D K^-1 dRNEA/dt, and the link equation (20) holds exactly
      ff(ctl, t, true, tJ, tJd, th, thd);
      const VectorXd d_term = -D.cwiseProduct(id_dot).cwiseQuotient(K);
      EXPECT_LT(testing::rel_err(tJ - id, d_term), 1e-6);
      EXPECT_LT(testing::rel_err(tJ + D.cwiseProduct(tJd).cwiseQuotient(K), id), 1e-12);
      // theta_d_dot against d(theta_d)/dt: they differ by K^-1 D K^-1 tau_ID_ddot, as stated
      VectorXd a1, a2, a3, thp, thm;
      ff(ctl, t + 1e-5, true, a1, a2, thp, a3);
      ff(ctl, t - 1e-5, true, a1, a2, thm, a3);
      const VectorXd th_rate = (thp - thm) / 2e-5;
      const VectorXd predicted = D.cwiseProduct(id_ddot).cwiseQuotient(K).cwiseQuotient(K);
      EXPECT_LT((thd - th_rate - predicted).cwiseAbs().maxCoeff(), 1e-2 * predicted.cwiseAbs().maxCoeff() + 1e-9);
      if (t == 0.37)
        std::printf("[%s] |D term| %.3e N m of |tau_ID| %.3e; |theta_d_dot - d theta_d/dt| %.3e rad/s\n", name.c_str(),
                    d_term.cwiseAbs().maxCoeff(), id.cwiseAbs().maxCoeff(), (thd - th_rate).cwiseAbs().maxCoeff());
    }
  }
}

// Closed loop on the planar 2R with elastic joints (the plant integrated here: (20) by forward
// dynamics, (21) with the motor torque from (25)): from 0.1 rad off, it settles on q_d with
// tau_J,d = g(q_d), theta_d = q_d + K^-1 g(q_d) from feedforward().
TEST(ElasticControl, RegulatesThePlanar2rOntoTheFeedforwardPosture) {
  const auto model = testing::builtin("planar_2r");
  const int n = model->dof();
  const DriveParameters& dr = model->drive();
  ElasticController ctl(model);
  Dynamics dyn(model);
  const ElasticTorqueGains gains = ElasticTorqueGains::from(*model, ElasticGains::defaults(*model));
  const VectorXd q_d = (VectorXd(n) << 0.7, -0.4).finished(), zero_v = VectorXd::Zero(n);
  VectorXd tJd(n), tJd_dot(n), th_d(n), th_d_dot(n);
  ASSERT_EQ(ctl.feedforward(q_d, zero_v, zero_v, zero_v, tJd, tJd_dot, th_d, th_d_dot), Status::ok);
  VectorXd q = q_d + VectorXd::Constant(n, 0.1), qd = zero_v, theta = th_d + VectorXd::Constant(n, 0.1),
           theta_dot = zero_v, tau(n), qdd(n);
  const double h = 1e-5;
  for (int k = 0; k < 300000; ++k) {  // 3 s, semi-implicit Euler
    const VectorXd tau_J = dr.K.cwiseProduct(theta - q), tau_J_dot = dr.K.cwiseProduct(theta_dot - qd);
    ASSERT_EQ(ctl.torque(gains, theta, theta_dot, tau_J, tau_J_dot, th_d, th_d_dot, tJd, tau), Status::ok);
    const VectorXd link = tau_J + dr.D.cwiseProduct(tau_J_dot).cwiseQuotient(dr.K);
    ASSERT_EQ(dyn.forward_dynamics(q, qd, link, qdd), Status::ok);
    theta_dot += h * (tau - link).cwiseQuotient(dr.B);
    qd += h * qdd;
    theta += h * theta_dot;
    q += h * qd;
  }
  EXPECT_LT((q - q_d).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((theta - th_d).cwiseAbs().maxCoeff(), 1e-6);
  std::printf("planar_2r after 3 s: |q - q_d| %.2e rad, |theta - theta_d| %.2e rad\n", (q - q_d).cwiseAbs().maxCoeff(),
              (theta - th_d).cwiseAbs().maxCoeff());
}

// The lwr3 at the balloon experiment's end posture theta_fin with gravity, the defaults, and the
// torque held over the DLR joint-control period of 1/3 ms (plant integrated at 1/150000 s): from
// 0.05 rad off on every joint it settles on q_d with tau_J,d = g(q_d), theta_d = q_d + K^-1 g.
TEST(ElasticControl, Lwr3SettlesAtThetaFinWithTheTorqueHeldOverAThirdOfAMillisecond) {
  const auto model = testing::builtin("lwr3");
  const int n = model->dof();
  const DriveParameters& dr = model->drive();
  ElasticController ctl(model);
  Dynamics dyn(model);
  const ElasticTorqueGains gains = ElasticTorqueGains::from(*model, ElasticGains::defaults(*model));
  const VectorXd q_d = (VectorXd(n) << 60, 65, -78, 53, 158, -15, -15).finished() * (kPi / 180.0), zero_v = VectorXd::Zero(n);
  VectorXd tJd(n), tJd_dot(n), th_d(n), th_d_dot(n);
  ASSERT_EQ(ctl.feedforward(q_d, zero_v, zero_v, zero_v, tJd, tJd_dot, th_d, th_d_dot), Status::ok);
  VectorXd q = q_d + VectorXd::Constant(n, 0.05), qd = zero_v, theta = th_d + VectorXd::Constant(n, 0.05),
           theta_dot = zero_v, tau(n), qdd(n), tau_J(n), link(n);
  const int sub = 50;
  const double h = 1.0 / 150000.0;
  double peak = 0.0;
  for (int k = 0; k < 3000 * 2 * sub; ++k) {  // 2 s
    tau_J = dr.K.cwiseProduct(theta - q);
    const VectorXd tau_J_dot = dr.K.cwiseProduct(theta_dot - qd);
    if (k % sub == 0) {  // the joint controller samples and holds
      ASSERT_EQ(ctl.torque(gains, theta, theta_dot, tau_J, tau_J_dot, th_d, th_d_dot, tJd, tau), Status::ok);
      peak = std::max(peak, tau.cwiseAbs().maxCoeff());
    }
    link = tau_J + dr.D.cwiseProduct(tau_J_dot).cwiseQuotient(dr.K);
    ASSERT_EQ(dyn.forward_dynamics(q, qd, link, qdd), Status::ok);
    theta_dot += h * (tau - link).cwiseQuotient(dr.B);
    qd += h * qdd;
    theta += h * theta_dot;
    q += h * qd;
  }
  EXPECT_LT((q - q_d).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((theta - th_d).cwiseAbs().maxCoeff(), 1e-6);
  std::printf("lwr3 at theta_fin after 2 s: |q - q_d| %.2e rad, |theta - theta_d| %.2e rad, peak |tau| %.1f N m\n",
              (q - q_d).cwiseAbs().maxCoeff(), (theta - th_d).cwiseAbs().maxCoeff(), peak);
}

TEST(ElasticControl, BadInputsGiveAStatusAndLeaveOutputsUntouched) {
  const auto model = testing::builtin("lwr3");
  const int n = model->dof();
  ElasticController ctl(model);
  const ElasticTorqueGains g = ElasticTorqueGains::from(*model, ElasticGains::defaults(*model));
  const VectorXd x = VectorXd::Constant(n, 0.1), short_v = VectorXd::Zero(n - 1);
  VectorXd nan_v = x;
  nan_v[2] = NAN;
  VectorXd tau = VectorXd::Constant(n, 42.0), short_out(n - 1);
  EXPECT_EQ(elastic_torque(g, x, x, x, x, short_v, x, x, tau), Status::wrong_size);
  EXPECT_EQ(elastic_torque(g, x, x, x, x, x, x, x, short_out), Status::wrong_size);
  EXPECT_EQ(elastic_torque(g, x, x, nan_v, x, x, x, x, tau), Status::not_finite);
  EXPECT_EQ(elastic_torque(g, x, x, x, x, x, nan_v, short_v, tau), Status::wrong_size);  // size first
  EXPECT_EQ(tau, VectorXd::Constant(n, 42.0));
  const ElasticTorqueGains g2 = ElasticTorqueGains::from(*testing::builtin("planar_2r"),
                                                         ElasticGains::defaults(*testing::builtin("planar_2r")));
  EXPECT_EQ(ctl.torque(g2, x, x, x, x, x, x, x, tau), Status::wrong_size);
  VectorXd a = VectorXd::Constant(n, 7.0), b = a, c = a, d = a;
  EXPECT_EQ(ctl.feedforward(x, x, x, short_v, a, b, c, d), Status::wrong_size);
  EXPECT_EQ(ctl.feedforward(x, x, x, x, a, b, short_out, d), Status::wrong_size);
  EXPECT_EQ(ctl.feedforward(x, nan_v, x, x, a, b, c, d), Status::not_finite);
  EXPECT_EQ(ctl.feedforward(x, x, x, nan_v, a, b, c, d), Status::not_finite);
  for (const VectorXd* v : {&a, &b, &c, &d}) EXPECT_EQ(*v, VectorXd::Constant(n, 7.0));
}

TEST(ElasticControl, NoAllocationOver10kCalls) {
  const auto model = testing::builtin("lwr3");
  const int n = model->dof();
  ElasticController ctl(model);
  const ElasticGains eg = ElasticGains::defaults(*model);
  const ElasticTorqueGains full = ElasticTorqueGains::from(*model, eg), zero = full.with_zero_stiffness();
  std::mt19937 rng(14);
  const VectorXd theta = testing::random_vector(rng, n, 1.0), theta_dot = testing::random_vector(rng, n, 1.0);
  const VectorXd tau_J = testing::random_vector(rng, n, 30.0), tau_J_dot = testing::random_vector(rng, n, 300.0);
  VectorXd q_d = testing::random_vector(rng, n, 1.0);
  const VectorXd qd_d = testing::random_vector(rng, n, 1.0), qdd_d = testing::random_vector(rng, n, 1.0),
                 qddd_d = testing::random_vector(rng, n, 1.0);
  VectorXd tJd(n), tJd_dot(n), th_d(n), th_d_dot(n), tau(n);
  double sum = 0.0;
  testing::AllocationGuard guard;
  for (int k = 0; k < 10000; ++k) {
    q_d[0] = 1e-4 * k;
    if (ctl.feedforward(q_d, qd_d, qdd_d, qddd_d, tJd, tJd_dot, th_d, th_d_dot) != Status::ok) break;
    if (ctl.torque(k % 2 ? full : zero, theta, theta_dot, tau_J, tau_J_dot, th_d, th_d_dot, tJd, tau) != Status::ok) break;
    if (elastic_torque(full, theta, theta_dot, tau_J, tau_J_dot, th_d, th_d_dot, tJd, tau) != Status::ok) break;
    sum += tau[3];
  }
  EXPECT_EQ(guard.count(), 0u);
  EXPECT_TRUE(std::isfinite(sum));
}

// The rigid limit: as K -> infinity the elastic feedforward becomes the rigid one, theta_d -> q_d
// and tau_J,d -> inverse dynamics (17)'s M qdd_d + C qd_d + g, both with an error O(1/K).
TEST(ElasticControl, FeedforwardConvergesToTheRigidOneAsTheJointsStiffen) {
  auto base = testing::builtin("lwr3");
  const int n = base->dof();
  const Eigen::VectorXd q_d = Eigen::VectorXd::LinSpaced(n, -0.6, 0.8), qd_d = Eigen::VectorXd::LinSpaced(n, 0.5, -0.7),
                        qdd_d = Eigen::VectorXd::LinSpaced(n, -2.0, 1.5), qddd_d = Eigen::VectorXd::LinSpaced(n, 3.0, -4.0);
  Eigen::VectorXd rnea(n);
  ASSERT_EQ(Dynamics(base).inverse_dynamics(q_d, qd_d, qdd_d, rnea), Status::ok);
  double prev_theta = 0.0, prev_tau = 0.0;
  for (double scale : {1.0, 10.0, 100.0, 1000.0}) {
    DriveParameters drive = base->drive();
    drive.K *= scale;
    auto model = std::make_shared<const RobotModel>(base->with_drive(drive));
    ElasticController ctl(model);
    Eigen::VectorXd tau_J_d(n), tau_J_d_dot(n), theta_d(n), theta_d_dot(n);
    ASSERT_EQ(ctl.feedforward(q_d, qd_d, qdd_d, qddd_d, tau_J_d, tau_J_d_dot, theta_d, theta_d_dot), Status::ok);
    const double e_theta = (theta_d - q_d).norm(), e_tau = (tau_J_d - rnea).norm();
    std::printf("K x %-5g |theta_d - q_d| = %.3g rad, |tau_J,d - RNEA| = %.3g N m\n", scale, e_theta, e_tau);
    if (scale > 1.0) {
      EXPECT_NEAR(prev_theta / e_theta, 10.0, 0.1);  // O(1/K)
      EXPECT_NEAR(prev_tau / e_tau, 10.0, 0.1);
    }
    prev_theta = e_theta, prev_tau = e_tau;
  }
}

}  // namespace
}  // namespace safereflex
