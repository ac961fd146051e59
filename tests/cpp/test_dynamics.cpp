// Dynamics against independent computations: KDL's solvers, finite differences of the
// energies and of M, the identities of (2), the planar 2R closed form, RNEA vs CRBA.
#include "safereflex/dynamics/dynamics.hpp"

#include <gtest/gtest.h>
#include <kdl/chaindynparam.hpp>
#include <kdl/chainidsolver_recursive_newton_euler.hpp>

#include "alloc_guard.hpp"
#include "safereflex/control/rigid_control.hpp"
#include "safereflex/sim/rigid_plant.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using testing::all_test_models;
using testing::random_vector;
using testing::rel_err;
using Eigen::MatrixXd;
using Eigen::VectorXd;

KDL::JntArray to_kdl(const VectorXd& v) {
  KDL::JntArray a(v.size());
  a.data = v;
  return a;
}

// Random states inside the joint limits (or +-pi for unbounded joints).
struct State {
  VectorXd q, qd, qdd;
};
std::vector<State> random_states(const RobotModel& m, int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<State> out;
  const int n = m.dof();
  for (int k = 0; k < count; ++k) {
    State s;
    s.q = random_vector(rng, n, 1.0);
    for (int i = 0; i < n; ++i) {
      const double lo = std::max(m.q_min()[i], -M_PI), hi = std::min(m.q_max()[i], M_PI);
      s.q[i] = lo + (s.q[i] + 1.0) / 2.0 * (hi - lo);
    }
    s.qd = random_vector(rng, n, 2.0);
    s.qdd = random_vector(rng, n, 5.0);
    out.push_back(s);
  }
  return out;
}

// Gradient of a scalar function of q by central differences, step 1e-6.
template <class F>
VectorXd central_gradient(const VectorXd& q, F f) {
  const double h = 1e-6;
  VectorXd grad(q.size());
  for (int i = 0; i < q.size(); ++i) {
    VectorXd qp = q, qm = q;
    qp[i] += h;
    qm[i] -= h;
    grad[i] = (f(qp) - f(qm)) / (2 * h);
  }
  return grad;
}

class EachModel : public ::testing::TestWithParam<testing::NamedModel> {};

TEST_P(EachModel, MatchesKdlChainDynParamAndRne) {
  const RobotModel& m = *GetParam().model;
  Dynamics dyn(GetParam().model);
  const int n = m.dof();
  const KDL::Vector grav(m.gravity().x(), m.gravity().y(), m.gravity().z());
  KDL::ChainDynParam kdl_dyn(m.kdl_chain(), grav);
  KDL::ChainIdSolver_RNE kdl_rne(m.kdl_chain(), grav);
  double worst = 0.0;
  for (const State& s : random_states(m, 20, 1)) {
    MatrixXd M(n, n);
    VectorXd g(n), c(n), tau(n);
    ASSERT_EQ(dyn.mass_matrix(s.q, M), Status::ok);
    ASSERT_EQ(dyn.gravity(s.q, g), Status::ok);
    ASSERT_EQ(dyn.coriolis(s.q, s.qd, c), Status::ok);
    ASSERT_EQ(dyn.inverse_dynamics(s.q, s.qd, s.qdd, tau), Status::ok);

    KDL::JntSpaceInertiaMatrix M_kdl(n);
    KDL::JntArray g_kdl(n), c_kdl(n), tau_kdl(n);
    ASSERT_GE(kdl_dyn.JntToMass(to_kdl(s.q), M_kdl), 0);
    ASSERT_GE(kdl_dyn.JntToGravity(to_kdl(s.q), g_kdl), 0);
    ASSERT_GE(kdl_dyn.JntToCoriolis(to_kdl(s.q), to_kdl(s.qd), c_kdl), 0);
    KDL::Wrenches no_wrench(m.kdl_chain().getNrOfSegments(), KDL::Wrench::Zero());
    ASSERT_GE(kdl_rne.CartToJnt(to_kdl(s.q), to_kdl(s.qd), to_kdl(s.qdd), no_wrench, tau_kdl), 0);

    worst = std::max({worst, rel_err(M, M_kdl.data), rel_err(g, g_kdl.data),
                      rel_err(c, c_kdl.data), rel_err(tau, tau_kdl.data)});
  }
  EXPECT_LT(worst, 1e-9) << GetParam().name;
}

TEST_P(EachModel, CoriolisTransposeIsGradientOfKineticEnergy) {
  // (C^T qd)_i = dT/dq_i at fixed qd, by central differences (pins the sign of (6)).
  Dynamics dyn(GetParam().model);
  const int n = dyn.dof();
  for (const State& s : random_states(dyn.model(), 10, 2)) {
    VectorXd ct(n);
    ASSERT_EQ(dyn.coriolis_transpose(s.q, s.qd, ct), Status::ok);
    const VectorXd fd = central_gradient(s.q, [&](const VectorXd& q) {
      double T = 0.0;
      EXPECT_EQ(dyn.kinetic_energy(q, s.qd, T), Status::ok);
      return T;
    });
    EXPECT_LT(rel_err(ct, fd, 1e-3), 1e-6) << GetParam().name << "\n" << ct.transpose() << "\n" << fd.transpose();
    EXPECT_NE(ct, fd);  // analytic and numeric are not the same computation
  }
}

TEST_P(EachModel, GravityIsGradientOfPotentialEnergy) {
  Dynamics dyn(GetParam().model);
  const int n = dyn.dof();
  for (const State& s : random_states(dyn.model(), 10, 3)) {
    VectorXd g(n);
    ASSERT_EQ(dyn.gravity(s.q, g), Status::ok);
    const VectorXd fd = central_gradient(s.q, [&](const VectorXd& q) {
      double U = 0.0;
      EXPECT_EQ(dyn.potential_energy(q, U), Status::ok);
      return U;
    });
    EXPECT_LT(rel_err(g, fd, 1e-3), 1e-6) << GetParam().name;
  }
}

TEST_P(EachModel, MassMatrixDerivativeIsCPlusCTranspose) {
  // Mdot qd = C qd + C^T qd (2), Mdot by central differences of CRBA along qd;
  // and the skew-symmetry identity qd^T (Mdot - 2C) qd = 0.
  Dynamics dyn(GetParam().model);
  const int n = dyn.dof();
  for (const State& s : random_states(dyn.model(), 10, 4)) {
    MatrixXd Mp(n, n), Mm(n, n);
    const double h = 1e-6;
    ASSERT_EQ(dyn.mass_matrix(s.q + h * s.qd, Mp), Status::ok);
    ASSERT_EQ(dyn.mass_matrix(s.q - h * s.qd, Mm), Status::ok);
    const MatrixXd Mdot = (Mp - Mm) / (2 * h);
    VectorXd c(n), ct(n);
    ASSERT_EQ(dyn.coriolis(s.q, s.qd, c), Status::ok);
    ASSERT_EQ(dyn.coriolis_transpose(s.q, s.qd, ct), Status::ok);
    EXPECT_LT(rel_err(Mdot * s.qd, c + ct, 1e-3), 1e-6) << GetParam().name;
    const double skew = s.qd.dot(Mdot * s.qd) - 2 * s.qd.dot(c);
    EXPECT_LT(std::abs(skew), 1e-6 * std::max(1.0, std::abs(s.qd.dot(Mdot * s.qd)))) << GetParam().name;
  }
}

TEST_P(EachModel, FusedPassAgreesWithCrbaAndRnea) {
  // p = M qd and T = 1/2 qd^T M qd (CRBA vs the fused pass); RNEA = M qdd + C qd + g;
  // forward dynamics inverts RNEA.
  Dynamics dyn(GetParam().model);
  const int n = dyn.dof();
  ObserverTerms terms(n);
  for (const State& s : random_states(dyn.model(), 10, 5)) {
    MatrixXd M(n, n);
    VectorXd c(n), g(n), tau(n), qdd(n);
    ASSERT_EQ(dyn.observer_terms(s.q, s.qd, terms), Status::ok);
    ASSERT_EQ(dyn.mass_matrix(s.q, M), Status::ok);
    ASSERT_EQ(dyn.coriolis(s.q, s.qd, c), Status::ok);
    ASSERT_EQ(dyn.gravity(s.q, g), Status::ok);
    EXPECT_LT(rel_err(terms.p, M * s.qd), 1e-12) << GetParam().name;
    EXPECT_NEAR(terms.T, 0.5 * s.qd.dot(M * s.qd), 1e-12 * std::max(1.0, terms.T));
    EXPECT_LT(rel_err(terms.g, g), 1e-12);
    ASSERT_EQ(dyn.inverse_dynamics(s.q, s.qd, s.qdd, tau), Status::ok);
    EXPECT_LT(rel_err(tau, M * s.qdd + c + g), 1e-11) << GetParam().name;
    VectorXd tau_no_g(n);
    ASSERT_EQ(dyn.inverse_dynamics_without_gravity(s.q, s.qd, s.qdd, tau_no_g), Status::ok);
    EXPECT_LT(rel_err(tau_no_g, M * s.qdd + c), 1e-11) << GetParam().name;
    ASSERT_EQ(dyn.forward_dynamics(s.q, s.qd, tau, qdd), Status::ok);
    EXPECT_LT(rel_err(qdd, s.qdd), 1e-8) << GetParam().name;
  }
}

TEST_P(EachModel, PerCycleCallsDoNotAllocate) {
  Dynamics dyn(GetParam().model);
  const int n = dyn.dof();
  ObserverTerms terms(n);
  MatrixXd M(n, n);
  VectorXd out(n);
  double e;
  const auto states = random_states(dyn.model(), 4, 6);
  testing::AllocationGuard guard;
  for (int k = 0; k < 10000; ++k) {
    const State& s = states[k % states.size()];
    (void)dyn.observer_terms(s.q, s.qd, terms);
    (void)dyn.mass_matrix(s.q, M);
    (void)dyn.gravity(s.q, out);
    (void)dyn.coriolis(s.q, s.qd, out);
    (void)dyn.coriolis_transpose(s.q, s.qd, out);
    (void)dyn.momentum(s.q, s.qd, out);
    (void)dyn.kinetic_energy(s.q, s.qd, e);
    (void)dyn.potential_energy(s.q, e);
    (void)dyn.inverse_dynamics(s.q, s.qd, s.qdd, out);
    (void)dyn.inverse_dynamics_without_gravity(s.q, s.qd, s.qdd, out);
    (void)dyn.forward_dynamics(s.q, s.qd, s.qdd, out);
  }
  EXPECT_EQ(guard.count(), 0u);
}

INSTANTIATE_TEST_SUITE_P(Models, EachModel, ::testing::ValuesIn(all_test_models()),
                         [](const auto& info) { return info.param.name; });

TEST(PlanarTwoR, MatchesClosedForm) {
  // Parameters from the header of planar_2r.urdf.
  const double m2 = 1.5, l1 = 1.0, lc1 = 0.5, lc2 = 0.4, I1 = 1.0 / 6.0, I2 = 0.08, m1 = 2.0, g0 = 9.81;
  Dynamics dyn(testing::builtin("planar_2r"));
  std::mt19937 rng(7);
  for (int k = 0; k < 20; ++k) {
    const VectorXd q = random_vector(rng, 2, 3.0), qd = random_vector(rng, 2, 2.0);
    const double c2 = std::cos(q[1]), h = m2 * l1 * lc2 * std::sin(q[1]);
    MatrixXd M_ref(2, 2);
    M_ref(0, 0) = I1 + m1 * lc1 * lc1 + I2 + m2 * (l1 * l1 + lc2 * lc2 + 2 * l1 * lc2 * c2);
    M_ref(0, 1) = M_ref(1, 0) = I2 + m2 * (lc2 * lc2 + l1 * lc2 * c2);
    M_ref(1, 1) = I2 + m2 * lc2 * lc2;
    const VectorXd c_ref = (VectorXd(2) << -h * (2 * qd[0] * qd[1] + qd[1] * qd[1]), h * qd[0] * qd[0]).finished();
    const double s1 = std::sin(q[0]), s12 = std::sin(q[0] + q[1]);
    const VectorXd g_ref = (VectorXd(2) << -g0 * ((m1 * lc1 + m2 * l1) * s1 + m2 * lc2 * s12), -g0 * m2 * lc2 * s12).finished();
    // C^T qd = dT/dq: only q2 enters M, dM/dq2 = -h [[2, 1], [1, 0]]
    const VectorXd ct_ref = (VectorXd(2) << 0.0, -h * (qd[0] * qd[0] + qd[0] * qd[1])).finished();
    MatrixXd M(2, 2);
    VectorXd c(2), g(2), ct(2);
    ASSERT_EQ(dyn.mass_matrix(q, M), Status::ok);
    ASSERT_EQ(dyn.coriolis(q, qd, c), Status::ok);
    ASSERT_EQ(dyn.gravity(q, g), Status::ok);
    ASSERT_EQ(dyn.coriolis_transpose(q, qd, ct), Status::ok);
    EXPECT_LT(rel_err(M, M_ref), 1e-10);
    EXPECT_LT(rel_err(c, c_ref, 1e-6), 1e-10);
    EXPECT_LT(rel_err(g, g_ref), 1e-10);
    EXPECT_LT(rel_err(ct, ct_ref, 1e-6), 1e-10);
  }
}

TEST(DynamicsInput, WrongSizeAndNonFiniteAreReportedAndOutputUntouched) {
  Dynamics dyn(testing::builtin("lwr3"));
  VectorXd q = VectorXd::Zero(7), qd = VectorXd::Zero(7), out = VectorXd::Constant(7, 42.0);
  VectorXd short_q = VectorXd::Zero(6);
  EXPECT_EQ(dyn.gravity(short_q, out), Status::wrong_size);
  VectorXd short_out(6);
  EXPECT_EQ(dyn.gravity(q, short_out), Status::wrong_size);
  qd[3] = std::nan("");
  EXPECT_EQ(dyn.coriolis(q, qd, out), Status::not_finite);
  qd[3] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(dyn.inverse_dynamics(q, qd, q, out), Status::not_finite);
  EXPECT_EQ(out, VectorXd::Constant(7, 42.0));
  EXPECT_STREQ(to_string(Status::not_finite), "not_finite");
}

// tests/data/aligning_massless.urdf: loads (M is positive definite over j2's range [0.1, 1] rad),
// but M(q) is singular at q2 = 0, where j3 lines up with j1 and only the tip link has mass.
std::shared_ptr<const RobotModel> aligning_model() {
  return std::make_shared<const RobotModel>(
      RobotModel::from_urdf(std::string(SAFEREFLEX_TEST_DATA_DIR) + "/aligning_massless.urdf", "base", "c"));
}

TEST(SingularMassMatrix, ForwardDynamicsReportsItInsteadOfHugeAccelerations) {
  Dynamics dyn(aligning_model());
  VectorXd qd = VectorXd::Zero(3), tau = VectorXd::Constant(3, 1.0), qdd = VectorXd::Constant(3, 42.0);
  VectorXd q(3);
  q << 0.2, 0.5, -0.3;
  ASSERT_EQ(dyn.forward_dynamics(q, qd, tau, qdd), Status::ok);
  EXPECT_LT(qdd.cwiseAbs().maxCoeff(), 1e3);
  // exactly aligned, and aligned to rounding (M's smallest eigenvalue ~ q2^2, here ~1e-18 relative)
  for (double q2 : {0.0, 1e-9}) {
    q[1] = q2;
    qdd.setConstant(42.0);
    EXPECT_EQ(dyn.forward_dynamics(q, qd, tau, qdd), Status::singular) << "q2 = " << q2;
    EXPECT_EQ(qdd, VectorXd::Constant(3, 42.0)) << "output untouched";
  }
  // the floor itself: a diagonal M one decade above and below it
  Eigen::LLT<MatrixXd> llt(2);
  EXPECT_EQ(factor_mass_matrix(Eigen::Vector2d(1.0, 10 * kMassMatrixFloor).asDiagonal().toDenseMatrix(), llt), Status::ok);
  EXPECT_EQ(factor_mass_matrix(Eigen::Vector2d(1.0, 0.1 * kMassMatrixFloor).asDiagonal().toDenseMatrix(), llt),
            Status::singular);
  EXPECT_EQ(factor_mass_matrix(Eigen::Vector2d(1.0, std::nan("")).asDiagonal().toDenseMatrix(), llt), Status::singular);
}

TEST(SingularMassMatrix, ThePlantThrowsAndTheBrakingLawFaultsWithoutNaN) {
  auto model = aligning_model();
  VectorXd q = VectorXd::Zero(3), qd = VectorXd::Constant(3, 0.1);
  RigidPlant plant(model);
  plant.set_state(q, qd);
  try {
    plant.step(1e-3, VectorXd::Constant(3, 1.0));
    ADD_FAILURE() << "the plant integrated through a singular M(q)";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("M(q) is singular"), std::string::npos) << e.what();
  }
  // real-time side: the braking law (it needs M^-1) returns singular, its output untouched
  RigidController ctl(model);
  VectorXd tau = VectorXd::Constant(3, 7.0);
  const VectorXd g = VectorXd::Zero(3), tau_max = VectorXd::Constant(3, 10.0), eps = VectorXd::Constant(3, 0.1);
  EXPECT_EQ(ctl.dissipation(q, qd, g, tau_max, eps, 1e-3, tau), Status::singular);
  EXPECT_EQ(tau, VectorXd::Constant(3, 7.0));
}

// A payload (RobotModel::with_payload) is a rigid body fixed to the tip link: M and g change by
// its closed forms, m J_v^T J_v + J_w^T I_world J_w and -m J_v^T gravity, with J the point
// Jacobian of the unloaded model at the payload's centre of mass (test_helpers' payload is off
// the tip link's axes, its inertia's principal axes too). The loaded Panda also runs every
// EachModel test above (KDL's solvers on its chain, the energy identities).
TEST(Payload, ChangesMAndGByARigidBodysClosedForms) {
  const std::shared_ptr<const RobotModel> models[] = {
      std::make_shared<const RobotModel>(RobotModel::from_urdf(testing::robot_urdf("panda"), "panda_link0", "panda_link8")),
      testing::builtin("lwr3")};
  const double m = testing::kTestPayloadMass;
  const Eigen::Matrix3d I = testing::test_payload_inertia();
  for (const auto& base : models) {
    const auto loaded = std::make_shared<const RobotModel>(testing::with_test_payload(*base));
    Dynamics d0(base), d1(loaded);
    const int n = base->dof(), last = n - 1;
    const Body& b = base->bodies().back();
    // the payload's centre of mass in the last body's link frame, as point_jacobian takes it
    const Eigen::Vector3d c_body = base->tip_rotation() * testing::test_payload_com() + base->tip_translation();
    const Eigen::Vector3d c_link = b.R_link.transpose() * (c_body - b.p_link);
    double worst_M = 0.0, worst_g = 0.0;
    for (const State& s : random_states(*base, 10, 5)) {
      MatrixXd M0(n, n), M1(n, n);
      VectorXd g0(n), g1(n);
      Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, n);
      Eigen::Matrix3d R;
      Eigen::Vector3d o;
      ASSERT_EQ(d0.mass_matrix(s.q, M0), Status::ok);
      ASSERT_EQ(d1.mass_matrix(s.q, M1), Status::ok);
      ASSERT_EQ(d0.gravity(s.q, g0), Status::ok);
      ASSERT_EQ(d1.gravity(s.q, g1), Status::ok);
      ASSERT_EQ(d0.point_jacobian(s.q, last, c_link, J), Status::ok);
      ASSERT_EQ(d0.link_pose(s.q, last, R, o), Status::ok);
      const Eigen::Matrix3d R_tip = R * b.R_link.transpose() * base->tip_rotation();  // tip link in the world
      const Eigen::Matrix3d I_world = R_tip * I * R_tip.transpose();
      const MatrixXd Jv = J.bottomRows(3), Jw = J.topRows(3);
      const MatrixXd dM = m * Jv.transpose() * Jv + Jw.transpose() * I_world * Jw;
      const VectorXd dg = -m * Jv.transpose() * base->gravity();
      worst_M = std::max(worst_M, rel_err(M1 - M0, dM));
      worst_g = std::max(worst_g, rel_err(g1 - g0, dg));
    }
    EXPECT_LT(worst_M, 1e-10) << base->name();
    EXPECT_LT(worst_g, 1e-10) << base->name();
  }
}

// A payload switched at run time in the workspace gives every term of the model that carries
// it (RobotModel::with_payload, checked against Pinocchio in tests/python/test_payload.py), on
// every test model; switching allocates nothing, clearing restores the bare model, and a load
// no rigid body is is refused with the previous one left in force.
TEST(Payload, SwitchedAtRunTimeIsTheLoadedModel) {
  const Eigen::Vector3d c = testing::test_payload_com();
  const Eigen::Matrix3d I = testing::test_payload_inertia();
  for (const auto& [name, model] : testing::all_test_models()) {
    SCOPED_TRACE(name);
    const int n = model->dof();
    Dynamics loaded(std::make_shared<const RobotModel>(model->with_payload(testing::kTestPayloadMass, c, I)));
    Dynamics bare(model), switched(model);
    {
      testing::AllocationGuard guard;
      ASSERT_EQ(switched.set_payload({testing::kTestPayloadMass, c, I}), Status::ok);
      EXPECT_EQ(guard.count(), 0u);
    }
    EXPECT_EQ(switched.payload_mass(), testing::kTestPayloadMass);
    for (const State& s : random_states(*model, 3, 8)) {
      MatrixXd Ma(n, n), Mb(n, n);
      VectorXd a(n), b(n);
      ASSERT_EQ(loaded.mass_matrix(s.q, Ma), Status::ok);
      ASSERT_EQ(switched.mass_matrix(s.q, Mb), Status::ok);
      EXPECT_LT(rel_err(Mb, Ma), 1e-12);
      ASSERT_EQ(loaded.inverse_dynamics(s.q, s.qd, s.qdd, a), Status::ok);
      ASSERT_EQ(switched.inverse_dynamics(s.q, s.qd, s.qdd, b), Status::ok);
      EXPECT_LT(rel_err(b, a), 1e-12);
      ObserverTerms ta(n), tb(n);
      ASSERT_EQ(loaded.observer_terms(s.q, s.qd, ta), Status::ok);
      ASSERT_EQ(switched.observer_terms(s.q, s.qd, tb), Status::ok);
      EXPECT_LT(rel_err(tb.p, ta.p), 1e-12);
      EXPECT_LT(rel_err(tb.ct_qd, ta.ct_qd), 1e-12);
      EXPECT_LT(rel_err(tb.g, ta.g), 1e-12);
      EXPECT_NEAR(tb.T, ta.T, 1e-12 * (1.0 + std::abs(ta.T)));
      EXPECT_NEAR(tb.U, ta.U, 1e-12 * (1.0 + std::abs(ta.U)));
    }
    // a bad load leaves the good one in force; clearing gives the bare model back
    EXPECT_EQ(switched.set_payload({-1.0, c, I}), Status::bad_value);
    EXPECT_EQ(switched.set_payload({1.0, c, Eigen::Vector3d(1.0, 0.1, 0.1).asDiagonal()}), Status::bad_value);
    EXPECT_EQ(switched.set_payload({1.0, Eigen::Vector3d(0.0, NAN, 0.0), I}), Status::not_finite);
    EXPECT_EQ(switched.payload_mass(), testing::kTestPayloadMass);
    switched.clear_payload();
    const VectorXd q = VectorXd::Constant(n, 0.3);
    VectorXd g0(n), g1(n);
    ASSERT_EQ(bare.gravity(q, g0), Status::ok);
    ASSERT_EQ(switched.gravity(q, g1), Status::ok);
    EXPECT_EQ(g0, g1);
    EXPECT_EQ(switched.set_payload({1.0, c, Eigen::Matrix3d::Zero()}), Status::ok);  // a point mass
  }
}

// Payloads add up, a zero payload changes nothing, and a bad one is refused naming the value.
TEST(Payload, AddsUpAndRefusesWhatNoRigidBodyIs) {
  const auto base = testing::builtin("lwr3");
  const int n = base->dof();
  const Eigen::Vector3d c = testing::test_payload_com();
  const Eigen::Matrix3d I = testing::test_payload_inertia();
  // two halves at the same centre of mass are the whole payload
  const auto whole = std::make_shared<const RobotModel>(base->with_payload(1.5, c, I));
  const auto halves = std::make_shared<const RobotModel>(base->with_payload(0.75, c, 0.5 * I).with_payload(0.75, c, 0.5 * I));
  const auto none = std::make_shared<const RobotModel>(base->with_payload(0.0, c));
  Dynamics dw(whole), dh(halves), dn(none), d0(base);
  for (const State& s : random_states(*base, 5, 6)) {
    MatrixXd Mw(n, n), Mh(n, n), Mn(n, n), M0(n, n);
    ASSERT_EQ(dw.mass_matrix(s.q, Mw), Status::ok);
    ASSERT_EQ(dh.mass_matrix(s.q, Mh), Status::ok);
    ASSERT_EQ(dn.mass_matrix(s.q, Mn), Status::ok);
    ASSERT_EQ(d0.mass_matrix(s.q, M0), Status::ok);
    EXPECT_LT(rel_err(Mh, Mw), 1e-12);
    EXPECT_EQ(Mn, M0);
    EXPECT_GT((Mw - M0).norm(), 1e-3);
  }
  const auto refusal = [&](double mass, const Eigen::Vector3d& com, const Eigen::Matrix3d& inertia) {
    try {
      (void)base->with_payload(mass, com, inertia);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const std::string tip = base->kdl_chain().getSegment(base->kdl_chain().getNrOfSegments() - 1).getName();
  std::string msg = refusal(-1.0, c, I);
  EXPECT_NE(msg.find("payload on link '" + tip + "': mass must be finite and >= 0 kg, got -1"), std::string::npos) << msg;
  msg = refusal(1.0, Eigen::Vector3d(0.0, NAN, 0.0), I);
  EXPECT_NE(msg.find("centre of mass and inertia must be finite"), std::string::npos) << msg;
  msg = refusal(1.0, c, Eigen::Vector3d(1.0, 0.1, 0.1).asDiagonal());  // 0.1 + 0.1 < 1
  EXPECT_NE(msg.find("triangle inequality"), std::string::npos) << msg;
  msg = refusal(1.0, c, -I);
  EXPECT_NE(msg.find("not positive definite"), std::string::npos) << msg;
  EXPECT_EQ(refusal(1.0, c, Eigen::Matrix3d::Zero()), "");  // a point mass
}

}  // namespace
}  // namespace safereflex
