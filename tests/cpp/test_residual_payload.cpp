// ResidualPayloadEstimator: a load on the tip link from the momentum residual of the model that
// lacks it. The regression is checked against an independent computation (the residual of a
// MomentumResidual on model.with_payload is r + Phi pi - e, to rounding), then the estimate on a
// simulated arm carrying the test payload: exact data give mass, centre of mass and inertia, the
// sensor noise of the MuJoCo tests keeps them to 2 % and 5 mm, a slow motion that cannot show the
// inertia gives a point mass; nothing allocates.
#include "safereflex/observers/residual_payload.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "alloc_guard.hpp"
#include "safereflex/observers/momentum_residual.hpp"
#include "safereflex/sim/rigid_plant.hpp"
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

// The loaded lwr3 tracking q0 + a sum of sines per joint (amplitude `amp` [rad], periods 1.1 to
// 3.7 s times period_scale, eased in) by computed torque on the loaded model (its inverse dynamics at the reference
// plus a PD of 20 rad/s bandwidth), sampled every tick: what the arm's sensors give.
struct Log {
  std::vector<VectorXd> q, qd, tau;  // tau[k]: the command held over [t_k, t_k+1)
};
Log record(double seconds, double amp, double q_noise = 0.0, double qd_noise = 0.0, double period_scale = 1.0) {
  const auto loaded = std::make_shared<const RobotModel>(testing::with_test_payload(*lwr3()));
  const int n = 7;
  RigidPlant plant(loaded, 8);
  Dynamics dyn(loaded);
  const VectorXd q0 = (VectorXd(n) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  plant.set_state(q0, VectorXd::Zero(n));
  Eigen::MatrixXd M(n, n);
  (void)dyn.mass_matrix(q0, M);
  const double omega = 20.0;
  const VectorXd K_P = omega * omega * M.diagonal(), K_D = 2.0 * omega * M.diagonal();
  std::mt19937 rng(7);
  std::normal_distribution<double> w(0.0, 1.0);
  Log log;
  VectorXd ff(n), qr(n), qdr(n), qddr(n), tau(n);
  for (int k = 0; k < static_cast<int>(seconds / kDt); ++k) {
    const double t = k * kDt;
    for (int j = 0; j < n; ++j) {  // amp sin(om t) (1 - e^{-2t}) and its derivatives
      const double om = 2.0 * M_PI / (period_scale * (1.1 + 0.43 * j)), s = std::sin(om * t), c = std::cos(om * t);
      const double u = 1.0 - std::exp(-2.0 * t), du = 2.0 * std::exp(-2.0 * t), ddu = -4.0 * std::exp(-2.0 * t);
      qr[j] = q0[j] + amp * s * u;
      qdr[j] = amp * (om * c * u + s * du);
      qddr[j] = amp * (-om * om * s * u + 2.0 * om * c * du + s * ddu);
    }
    (void)dyn.inverse_dynamics(qr, qdr, qddr, ff);
    tau = ff + K_P.cwiseProduct(qr - plant.q()) + K_D.cwiseProduct(qdr - plant.qd());
    VectorXd qm = plant.q(), qdm = plant.qd();
    for (int j = 0; j < n; ++j) qm[j] += q_noise * w(rng), qdm[j] += qd_noise * w(rng);
    log.q.push_back(qm), log.qd.push_back(qdm), log.tau.push_back(tau);
    plant.step(kDt, tau);
  }
  double qd_max = 0.0, tau_max = 0.0;
  for (std::size_t k = 0; k < log.q.size(); ++k)
    qd_max = std::max(qd_max, log.qd[k].cwiseAbs().maxCoeff()), tau_max = std::max(tau_max, log.tau[k].cwiseAbs().maxCoeff());
  std::printf("  log: %.1f s, max |qd| %.2f rad/s, max |tau| %.1f N m\n", seconds, qd_max, tau_max);
  return log;
}

// The bare model's residual over the log and the estimator on it, from sample `from`.
PayloadEstimate run(const Log& log, int from = 1, std::size_t* allocations = nullptr, VectorXd* r_last = nullptr,
                    ResidualPayloadEstimator* est_out = nullptr) {
  const VectorXd K = VectorXd::Constant(7, 25.0);
  MomentumResidual bare(lwr3(), K, TorqueMode::held);
  ResidualPayloadEstimator local(lwr3(), K);
  ResidualPayloadEstimator& est = est_out ? *est_out : local;
  EXPECT_EQ(bare.reset(log.q[0], log.qd[0], log.tau[0]), Status::ok);
  PayloadEstimate out;
  testing::AllocationGuard guard;
  for (std::size_t k = 1; k < log.q.size(); ++k) {
    (void)bare.update(kDt, log.q[k], log.qd[k], log.tau[k - 1]);
    if (static_cast<int>(k) == from) (void)est.start(log.q[k], log.qd[k], bare.r());
    if (static_cast<int>(k) > from) (void)est.add(kDt, log.q[k], log.qd[k], bare.r());
  }
  (void)est.estimate(out);
  InertialVector pi;
  est.current(pi);
  if (allocations) *allocations = guard.count();
  if (r_last) *r_last = bare.r();
  return out;
}

TEST(ResidualPayload, ThePhiColumnsAreTheLoadedModelsResidual) {
  // the loaded model's observer, started at sample s: r_L = r + Phi pi - e (e: r_s decaying)
  const Log log = record(1.5, 0.2);
  const int s = 400;
  const VectorXd K = VectorXd::Constant(7, 25.0);
  MomentumResidual bare(lwr3(), K, TorqueMode::held);
  MomentumResidual loaded(std::make_shared<const RobotModel>(testing::with_test_payload(*lwr3())), K, TorqueMode::held);
  ResidualPayloadEstimator est(lwr3(), K);
  ASSERT_EQ(bare.reset(log.q[0], log.qd[0], log.tau[0]), Status::ok);
  const InertialVector pi = inertial_parameters(testing::kTestPayloadMass, testing::test_payload_com(),
                                                testing::test_payload_inertia());  // tip frame
  VectorXd e(7), r_c(7);
  double worst = 0.0, scale = 0.0;
  for (std::size_t k = 1; k < log.q.size(); ++k) {
    ASSERT_EQ(bare.update(kDt, log.q[k], log.qd[k], log.tau[k - 1]), Status::ok);
    if (static_cast<int>(k) == s) {
      ASSERT_EQ(loaded.reset(log.q[k], log.qd[k], log.tau[k]), Status::ok);
      ASSERT_EQ(est.start(log.q[k], log.qd[k], bare.r()), Status::ok);
      e = bare.r();
    } else if (static_cast<int>(k) > s) {
      ASSERT_EQ(loaded.update(kDt, log.q[k], log.qd[k], log.tau[k - 1]), Status::ok);
      ASSERT_EQ(est.add(kDt, log.q[k], log.qd[k], bare.r()), Status::ok);
      e *= std::exp(-25.0 * kDt);
      est.corrected(pi, r_c);
      worst = std::max(worst, (r_c - e - loaded.r()).cwiseAbs().maxCoeff());
      scale = std::max(scale, bare.r().cwiseAbs().maxCoeff());
    }
  }
  std::printf("r + Phi pi - e against the loaded model's observer: max %.2e N m (the load shows %.2f N m)\n", worst, scale);
  EXPECT_GT(scale, 1.0);
  EXPECT_LT(worst, 1e-10 * (1.0 + scale));
}

TEST(ResidualPayload, ExactDataGiveMassCentreAndInertia) {
  std::size_t allocations = 99;
  const PayloadEstimate est = run(record(6.0, 0.2), 1, &allocations);
  const Eigen::Matrix3d I = testing::test_payload_inertia();
  std::printf("exact data: mass %.6f (of %.3f) kg, com error %.2e m, inertia error %.2e kg m^2 (largest entry %.4f), "
              "std %.1e kg / %.1e m\n", est.mass, testing::kTestPayloadMass, (est.com - testing::test_payload_com()).norm(),
              (est.inertia - I).cwiseAbs().maxCoeff(), I.cwiseAbs().maxCoeff(), est.mass_std, est.com_std.maxCoeff());
  EXPECT_EQ(allocations, 0u);
  ASSERT_TRUE(est.valid);
  ASSERT_TRUE(est.has_inertia);
  EXPECT_NEAR(est.mass, testing::kTestPayloadMass, 1e-4 * testing::kTestPayloadMass);
  EXPECT_LT((est.com - testing::test_payload_com()).norm(), 1e-5);
  EXPECT_LT((est.inertia - I).cwiseAbs().maxCoeff(), 1e-3 * I.cwiseAbs().maxCoeff());
}

TEST(ResidualPayload, SensorNoiseKeepsMassAndCentreWithinTwoPercentAndFiveMillimetres) {
  // the noise of the MuJoCo tests: 1e-5 rad, 1e-3 rad/s, on a 4 s motion
  const PayloadEstimate est = run(record(4.0, 0.2, 1e-5, 1e-3));
  const double dm = est.mass - testing::kTestPayloadMass;
  const Vector3d dc = est.com - testing::test_payload_com();
  std::printf("noisy data: mass %.4f kg (error %.2f %%, std %.4f), com error %.2f mm (std %.2f mm per axis at most), "
              "inertia %s\n", est.mass, 100.0 * dm / testing::kTestPayloadMass, est.mass_std, 1e3 * dc.norm(),
              1e3 * est.com_std.maxCoeff(), est.has_inertia ? "estimated" : "not identified");
  ASSERT_TRUE(est.valid);
  EXPECT_LT(std::abs(dm), 0.02 * testing::kTestPayloadMass);
  EXPECT_LT(dc.norm(), 5e-3);
  EXPECT_LT(std::abs(dm), 5.0 * est.mass_std + 1e-9);  // the uncertainty covers the error
  EXPECT_LT(dc.cwiseAbs().maxCoeff(), 5.0 * est.com_std.maxCoeff() + 1e-9);
}

TEST(ResidualPayload, AMotionTooSlowForTheInertiaGivesAPointMass) {
  // 20 times slower (|qd| about 0.05 rad/s): gravity at the changing tilt of the flange shows mass
  // and centre, the inertia is not seen; a near-still arm at one pose shows the centre of mass
  // only across gravity, and the uncertainty says so
  const PayloadEstimate est = run(record(8.0, 0.3, 1e-5, 1e-3, 20.0));
  std::printf("slow motion: mass %.4f kg, com error %.2f mm (std %.2f mm at most), inertia %s\n", est.mass,
              1e3 * (est.com - testing::test_payload_com()).norm(), 1e3 * est.com_std.maxCoeff(),
              est.has_inertia ? "estimated" : "not identified");
  ASSERT_TRUE(est.valid);
  EXPECT_FALSE(est.has_inertia);
  EXPECT_NEAR(est.mass, testing::kTestPayloadMass, 0.02 * testing::kTestPayloadMass);
  EXPECT_LT((est.com - testing::test_payload_com()).norm(), 5e-3);
  const PayloadEstimate one_pose = run(record(3.0, 0.005, 1e-5, 1e-3));
  const Vector3d err = (one_pose.com - testing::test_payload_com()).cwiseAbs();
  std::printf("one pose: com error per axis [%.2f %.2f %.2f] mm, std [%.2f %.2f %.2f] mm\n", 1e3 * err[0], 1e3 * err[1],
              1e3 * err[2], 1e3 * one_pose.com_std[0], 1e3 * one_pose.com_std[1], 1e3 * one_pose.com_std[2]);
  EXPECT_NEAR(one_pose.mass, testing::kTestPayloadMass, 0.02 * testing::kTestPayloadMass);
  for (int a = 0; a < 3; ++a) EXPECT_LT(err[a], 5.0 * one_pose.com_std[a] + 1e-3) << a;
}

TEST(ResidualPayload, BadInputIsRefused) {
  ResidualPayloadEstimator est(lwr3(), VectorXd::Constant(7, 25.0));
  const VectorXd z = VectorXd::Zero(7);
  EXPECT_EQ(est.add(kDt, z, z, z), Status::not_started);
  EXPECT_EQ(est.start(z, z, VectorXd::Zero(6)), Status::wrong_size);
  ASSERT_EQ(est.start(z, z, z), Status::ok);
  EXPECT_EQ(est.add(0.0, z, z, z), Status::bad_time);
  EXPECT_EQ(est.add(kDt, z, z, VectorXd::Constant(7, NAN)), Status::not_finite);
  PayloadEstimate out;
  ASSERT_EQ(est.estimate(out), Status::ok);
  EXPECT_FALSE(out.valid);  // no sample yet
  EXPECT_THROW(ResidualPayloadEstimator(lwr3(), VectorXd::Constant(7, -1.0)), std::invalid_argument);
}

}  // namespace
}  // namespace safereflex
