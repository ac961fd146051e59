// Contact identification (detection/identification.hpp) and the point Jacobian it rests on
// (Dynamics::point_jacobian): J_K against KDL's ChainJntToJacSolver and against finite
// differences of point positions; F_K recovered from r = J_K^T F_K, wrong links and points,
// singular configurations, bad inputs, no allocation.
#include "safereflex/detection/identification.hpp"

#include <gtest/gtest.h>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>

#include "alloc_guard.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using testing::all_test_models;
using testing::random_vector;
using testing::rel_err;
using Eigen::Vector3d;
using Eigen::VectorXd;
using Jacobian6 = Eigen::Matrix<double, 6, Eigen::Dynamic>;

// Random q inside the joint limits (or +-pi for unbounded joints).
VectorXd random_q(const RobotModel& m, std::mt19937& rng) {
  VectorXd q = random_vector(rng, m.dof(), 1.0);
  for (int i = 0; i < m.dof(); ++i) {
    const double lo = std::max(m.q_min()[i], -M_PI), hi = std::min(m.q_max()[i], M_PI);
    q[i] = lo + (q[i] + 1.0) / 2.0 * (hi - lo);
  }
  return q;
}

// KDL segment index of each moving joint (fixed segments skipped).
std::vector<int> moving_segments(const KDL::Chain& chain) {
  std::vector<int> out;
  for (unsigned s = 0; s < chain.getNrOfSegments(); ++s)
    if (chain.getSegment(s).getJoint().getType() != KDL::Joint::None) out.push_back(static_cast<int>(s));
  return out;
}

// The point Jacobian from KDL alone: the Jacobian of segment s's tip frame (the frame of the link
// the joint moves, in which points are given: robot_model.hpp, Body::R_link), its reference point
// moved to the point. Returned in our row order (angular; linear); p_world gets the point from
// KDL's FK.
Jacobian6 kdl_point_jacobian(const RobotModel& m, const VectorXd& q, int body, const Vector3d& point,
                             Vector3d& p_world) {
  const int s = moving_segments(m.kdl_chain())[body];
  KDL::JntArray qk(m.dof());
  qk.data = q;
  KDL::Frame tip;
  KDL::ChainFkSolverPos_recursive fk(m.kdl_chain());
  EXPECT_GE(fk.JntToCart(qk, tip, s + 1), 0);
  const KDL::Vector p = tip * KDL::Vector(point.x(), point.y(), point.z());
  p_world = {p.x(), p.y(), p.z()};
  KDL::Jacobian jac(m.dof());
  KDL::ChainJntToJacSolver solver(m.kdl_chain());
  EXPECT_GE(solver.JntToJac(qk, jac, s + 1), 0);
  jac.changeRefPoint(p - tip.p);
  Jacobian6 J(6, m.dof());
  J.topRows<3>() = jac.data.bottomRows<3>();  // KDL twists are (linear; angular)
  J.bottomRows<3>() = jac.data.topRows<3>();
  return J;
}

// The point Jacobian by central differences (step 1e-6) of point positions only: the linear
// rows from the point, the angular rows from the body axes R = [p(e_x) - p(0), ...] as
// w_j = vee(dR/dq_j R^T).
Jacobian6 fd_point_jacobian(Dynamics& dyn, const VectorXd& q, int body, const Vector3d& point) {
  const auto pos = [&](const VectorXd& qq, const Vector3d& x) {
    Vector3d p;
    EXPECT_EQ(dyn.point_position(qq, body, x, p), Status::ok);
    return p;
  };
  const auto axes = [&](const VectorXd& qq) {
    Eigen::Matrix3d R;
    for (int k = 0; k < 3; ++k) R.col(k) = pos(qq, Vector3d::Unit(k)) - pos(qq, Vector3d::Zero());
    return R;
  };
  const double h = 1e-6;
  Jacobian6 J(6, q.size());
  for (int j = 0; j < q.size(); ++j) {
    VectorXd qp = q, qm = q;
    qp[j] += h;
    qm[j] -= h;
    const Eigen::Matrix3d W = (axes(qp) - axes(qm)) / (2 * h) * axes(q).transpose();
    J.col(j).head<3>() = Vector3d(W(2, 1) - W(1, 2), W(0, 2) - W(2, 0), W(1, 0) - W(0, 1)) / 2;
    J.col(j).tail<3>() = (pos(qp, point) - pos(qm, point)) / (2 * h);
  }
  return J;
}

class IdentEachModel : public ::testing::TestWithParam<testing::NamedModel> {};

TEST_P(IdentEachModel, PointJacobianMatchesKdlAndFiniteDifferences) {
  const RobotModel& m = *GetParam().model;
  Dynamics dyn(GetParam().model);
  std::mt19937 rng(7);
  double worst_kdl = 0.0, worst_pos = 0.0, worst_fd = 0.0;
  for (int k = 0; k < 10; ++k) {
    const VectorXd q = random_q(m, rng);
    for (int body = 0; body < m.dof(); ++body) {
      const Vector3d point = random_vector(rng, 3, 0.3);
      Jacobian6 J(6, m.dof());
      Vector3d p, p_kdl;
      ASSERT_EQ(dyn.point_jacobian(q, body, point, J), Status::ok);
      ASSERT_EQ(dyn.point_position(q, body, point, p), Status::ok);
      const Jacobian6 J_kdl = kdl_point_jacobian(m, q, body, point, p_kdl);
      EXPECT_TRUE(J.rightCols(m.dof() - body - 1).isZero(0.0)) << "columns after the body are zero";
      worst_kdl = std::max(worst_kdl, rel_err(J, J_kdl));
      worst_pos = std::max(worst_pos, (p - p_kdl).norm());
      worst_fd = std::max(worst_fd, rel_err(fd_point_jacobian(dyn, q, body, point), J));
    }
  }
  std::printf("%s: point Jacobian vs KDL %.1e, position vs KDL %.1e m, vs finite differences %.1e\n",
              GetParam().name.c_str(), worst_kdl, worst_pos, worst_fd);
  EXPECT_LT(worst_kdl, 1e-12);
  EXPECT_LT(worst_pos, 1e-12);
  EXPECT_LT(worst_fd, 1e-8);
}

// r = J_v^T f with the right link and point gives f back on every model that has >= 3 joints
// up to the link (undamped: exact up to rounding; fit residual ~ 0).
TEST_P(IdentEachModel, IdentifiesForceOnLastLink) {
  const RobotModel& m = *GetParam().model;
  IdentificationOptions opt;
  opt.damping = 0.0;
  opt.max_condition = 1e4;
  ContactIdentifier id(GetParam().model, opt);
  Dynamics dyn(GetParam().model);
  const int i = m.dof() - 1;
  std::mt19937 rng(3);
  double worst = 0.0;
  int used = 0;
  for (int k = 0; k < 20; ++k) {
    const VectorXd q = random_q(m, rng);
    const Vector3d point = random_vector(rng, 3, 0.2), f = random_vector(rng, 3, 50.0);
    Jacobian6 J(6, m.dof());
    ASSERT_EQ(dyn.point_jacobian(q, i, point, J), Status::ok);
    const VectorXd r = J.bottomRows<3>().transpose() * f;
    ContactEstimate est;
    ASSERT_EQ(id.identify(q, r, i, point, ContactModel::force, est), Status::ok);
    EXPECT_TRUE(est.force.allFinite());
    EXPECT_LE(est.fit_residual, 1e-9 * r.norm() + 1e-12);
    if (m.dof() < 3) {
      EXPECT_TRUE(est.ill_conditioned);
      EXPECT_EQ(est.sigma_min, 0.0);
      continue;
    }
    if (est.ill_conditioned) continue;
    ++used;
    worst = std::max(worst, rel_err(est.force, f));
  }
  std::printf("%s: force on link %d, %d well-conditioned of 20, worst rel error %.1e\n",
              GetParam().name.c_str(), i, used, worst);
  if (m.dof() >= 3) EXPECT_GT(used, 5);
  EXPECT_LT(worst, 1e-9);
}

INSTANTIATE_TEST_SUITE_P(AllModels, IdentEachModel, ::testing::ValuesIn(all_test_models()),
                         [](const auto& info) { return info.param.name; });

// --- on the LWR-III -------------------------------------------------------------------------

class LwrIdentification : public ::testing::Test {
 protected:
  std::shared_ptr<const RobotModel> model = testing::builtin("lwr3");
  Dynamics dyn{model};
  int n = model->dof();

  Jacobian6 jacobian(const VectorXd& q, int link, const Vector3d& point) {
    Jacobian6 J(6, n);
    EXPECT_EQ(dyn.point_jacobian(q, link, point, J), Status::ok);
    return J;
  }
};

// Default damping (1e-6 s_max): exact to 1e-9 where the condition number is <= 30, since the
// bias is about (1e-6 condition)^2; the undamped solve is exact wherever not ill-conditioned.
TEST_F(LwrIdentification, RecoversForceExactly) {
  ContactIdentifier damped(model), undamped(model, {0.0, 1e-6, 100.0});
  std::mt19937 rng(11);
  double worst_damped = 0.0, worst_undamped = 0.0;
  int used = 0;
  for (int k = 0; k < 50; ++k) {
    const VectorXd q = random_q(*model, rng);
    const int link = 2 + k % (n - 2);
    const Vector3d point = random_vector(rng, 3, 0.15), f = random_vector(rng, 3, 40.0);
    const VectorXd r = jacobian(q, link, point).bottomRows<3>().transpose() * f;
    ContactEstimate a, b;
    ASSERT_EQ(damped.identify(q, r, link, point, ContactModel::force, a), Status::ok);
    ASSERT_EQ(undamped.identify(q, r, link, point, ContactModel::force, b), Status::ok);
    EXPECT_EQ(a.condition, b.condition);
    EXPECT_DOUBLE_EQ(a.damping, 1e-6 * a.sigma_max);
    EXPECT_EQ(b.damping, 0.0);
    EXPECT_EQ(a.moment, Vector3d::Zero());
    if (!b.ill_conditioned) worst_undamped = std::max(worst_undamped, rel_err(b.force, f));
    if (a.condition <= 30.0) {
      ++used;
      worst_damped = std::max(worst_damped, rel_err(a.force, f));
    }
  }
  std::printf("force: damped worst %.1e (%d cases, condition <= 30), undamped worst %.1e\n",
              worst_damped, used, worst_undamped);
  EXPECT_GT(used, 10);
  EXPECT_LT(worst_damped, 1e-9);
  EXPECT_LT(worst_undamped, 1e-9);
}

// The 6-D wrench (n, f) on the last link: 7 equations, 6 unknowns.
TEST_F(LwrIdentification, RecoversWrenchExactly) {
  ContactIdentifier id(model, {0.0, 1e-6, 1e4});
  std::mt19937 rng(12);
  double worst = 0.0;
  int used = 0;
  for (int k = 0; k < 30; ++k) {
    const VectorXd q = random_q(*model, rng);
    const Vector3d point = random_vector(rng, 3, 0.1);
    Eigen::Matrix<double, 6, 1> F;
    F << random_vector(rng, 3, 5.0), random_vector(rng, 3, 40.0);  // (n [N m], f [N])
    const VectorXd r = jacobian(q, n - 1, point).transpose() * F;
    ContactEstimate est;
    ASSERT_EQ(id.identify(q, r, n - 1, point, ContactModel::wrench, est), Status::ok);
    EXPECT_LE(est.fit_residual, 1e-9 * r.norm());
    if (est.ill_conditioned) continue;
    ++used;
    Eigen::Matrix<double, 6, 1> F_hat;
    F_hat << est.moment, est.force;
    worst = std::max(worst, rel_err(F_hat, F));
  }
  std::printf("wrench: %d of 30 with condition <= 1e4, worst rel error %.1e\n", used, worst);
  EXPECT_GT(used, 10);
  EXPECT_LT(worst, 1e-9);
}

// Contact on link 5 at a point: assuming link 2 (r_3.. unexplained), link 6, or a point 0.2 m
// off, leaves a fit residual of a sizeable fraction of ||r||; the right guess leaves ~0.
TEST_F(LwrIdentification, WrongLinkOrPointGivesLargeFitResidual) {
  ContactIdentifier id(model);
  std::mt19937 rng(13);
  double right = 0.0, wrong_link = 1.0, wrong_later = 1.0, wrong_point = 1.0;
  for (int k = 0; k < 20; ++k) {
    const VectorXd q = random_q(*model, rng);
    const Vector3d point(0.0, 0.05, 0.1), f = random_vector(rng, 3, 40.0);
    const VectorXd r = jacobian(q, 5, point).bottomRows<3>().transpose() * f;
    const auto fit = [&](int link, const Vector3d& p) {
      ContactEstimate est;
      EXPECT_EQ(id.identify(q, r, link, p, ContactModel::force, est), Status::ok);
      return est.fit_residual / r.norm();
    };
    right = std::max(right, fit(5, point));
    wrong_link = std::min(wrong_link, fit(2, point));
    wrong_later = std::min(wrong_later, fit(6, point));
    wrong_point = std::min(wrong_point, fit(5, point + Vector3d(0.0, 0.0, 0.2)));
  }
  std::printf("fit residual / |r|: right %.1e; smallest for link 2 %.2f, link 6 %.2f, point +0.2 m %.2f\n",
              right, wrong_link, wrong_later, wrong_point);
  EXPECT_LT(right, 1e-8);
  EXPECT_GT(wrong_link, 0.05);
  EXPECT_GT(wrong_later, 1e-3);
  EXPECT_GT(wrong_point, 0.02);
}

// Stretched arm, q = 0, point on the arm axis: only joints 2, 4, 6 move the point, all along
// the same horizontal line, so J_v has rank 1. A force along the arm axis gives r = 0.
TEST_F(LwrIdentification, SingularStretchedArmIsFlaggedAndFinite) {
  const VectorXd q = VectorXd::Zero(n);
  const Vector3d point(0.0, 0.0, 0.05);
  const Eigen::Matrix<double, 3, Eigen::Dynamic> Jv = jacobian(q, n - 1, point).bottomRows<3>();
  for (const std::optional<double> lambda : {std::optional<double>(), std::optional<double>(0.0)}) {
    ContactIdentifier id(model, {lambda, 1e-6, 100.0});
    for (const Vector3d& f : {Vector3d(0, 0, 30), Vector3d(10, 5, 30)}) {
      const VectorXd r = Jv.transpose() * f;
      ContactEstimate est;
      ASSERT_EQ(id.identify(q, r, n - 1, point, ContactModel::force, est), Status::ok);
      EXPECT_TRUE(est.ill_conditioned);
      EXPECT_TRUE(est.force.allFinite());
      EXPECT_LT(est.sigma_min, 1e-12 * est.sigma_max);
      EXPECT_GT(est.condition, 1e10);
      // the minimum-norm solution: the part of f the joints can feel, along the moving direction
      const Vector3d u = Jv.col(1).normalized();
      EXPECT_LT((est.force - u * u.dot(f)).norm(), 1e-9 * f.norm());
      EXPECT_LT(est.fit_residual, 1e-9 * f.norm());
    }
  }
}

// Fewer than 3 joints up to the link: always ill-conditioned (s_min = 0, condition inf), F
// finite and the fit exact (underdetermined). A point on joint 1's axis gives J_v = 0, F = 0.
TEST_F(LwrIdentification, FewJointsBeforeLinkIsFlagged) {
  ContactIdentifier id(model);
  std::mt19937 rng(14);
  const VectorXd q = random_q(*model, rng);
  const Vector3d point(0.1, -0.05, 0.1), f(10, -20, 5);
  for (const int link : {0, 1}) {
    const VectorXd r = jacobian(q, link, point).bottomRows<3>().transpose() * f;
    for (const ContactModel c : {ContactModel::force, ContactModel::wrench}) {
      ContactEstimate est;
      ASSERT_EQ(id.identify(q, r, link, point, c, est), Status::ok);
      EXPECT_TRUE(est.ill_conditioned);
      EXPECT_EQ(est.sigma_min, 0.0);
      EXPECT_EQ(est.condition, std::numeric_limits<double>::infinity());
      EXPECT_TRUE(est.force.allFinite() && est.moment.allFinite());
      EXPECT_LT(est.fit_residual, 1e-9 * r.norm());
    }
  }
  ContactEstimate est;
  ASSERT_EQ(id.identify(q, VectorXd::Ones(n), 0, Vector3d(0, 0, 0.3), ContactModel::force, est), Status::ok);
  EXPECT_EQ(est.sigma_max, 0.0);
  EXPECT_EQ(est.force, Vector3d::Zero());
  EXPECT_DOUBLE_EQ(est.fit_residual, std::sqrt(double(n)));
}

TEST_F(LwrIdentification, BadInputsGiveStatus) {
  ContactIdentifier id(model);
  const VectorXd q = VectorXd::Zero(n), r = VectorXd::Ones(n);
  const Vector3d p(0, 0, 0.1);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  ContactEstimate est;
  est.fit_residual = -1.0;  // untouched unless ok
  const auto run = [&](const VectorXd& qq, const VectorXd& rr, int link, const Vector3d& pp) {
    return id.identify(qq, rr, link, pp, ContactModel::force, est);
  };
  VectorXd q_nan = q, r_nan = r;
  q_nan[3] = nan;
  r_nan[2] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(run(VectorXd::Zero(n - 1), r, 3, p), Status::wrong_size);
  EXPECT_EQ(run(q, VectorXd::Zero(n + 1), 3, p), Status::wrong_size);
  EXPECT_EQ(run(q, r, -1, p), Status::wrong_size);
  EXPECT_EQ(run(q, r, n, p), Status::wrong_size);
  EXPECT_EQ(run(q_nan, r, 3, p), Status::not_finite);
  EXPECT_EQ(run(q, r_nan, 3, p), Status::not_finite);
  EXPECT_EQ(run(q, r, 3, Vector3d(0, nan, 0)), Status::not_finite);
  EXPECT_EQ(est.fit_residual, -1.0);

  Jacobian6 J(6, n), J_small(6, n - 1);
  Vector3d pw;
  EXPECT_EQ(dyn.point_jacobian(q, n, p, J), Status::wrong_size);
  EXPECT_EQ(dyn.point_jacobian(q, -1, p, J), Status::wrong_size);
  EXPECT_EQ(dyn.point_jacobian(q, 2, p, J_small), Status::wrong_size);
  EXPECT_EQ(dyn.point_jacobian(VectorXd::Zero(n + 1), 2, p, J), Status::wrong_size);
  EXPECT_EQ(dyn.point_jacobian(q_nan, 2, p, J), Status::not_finite);
  EXPECT_EQ(dyn.point_position(q, 2, Vector3d(nan, 0, 0), pw), Status::not_finite);
  EXPECT_EQ(dyn.point_position(q, 7, p, pw), Status::wrong_size);

  EXPECT_THROW((void)ContactIdentifier(model, {-1.0, 1e-6, 100.0}), std::invalid_argument);
  EXPECT_THROW((void)ContactIdentifier(model, {nan, 1e-6, 100.0}), std::invalid_argument);
  EXPECT_THROW((void)ContactIdentifier(model, {std::nullopt, -1.0, 100.0}), std::invalid_argument);
  EXPECT_THROW((void)ContactIdentifier(model, {std::nullopt, 1e-6, 0.5}), std::invalid_argument);
  EXPECT_THROW((void)ContactIdentifier(model, {std::nullopt, 1e-6, nan}), std::invalid_argument);
}

TEST_F(LwrIdentification, NoAllocationOver10kCalls) {
  ContactIdentifier id(model);
  std::mt19937 rng(15);
  std::vector<VectorXd> qs, rs;
  for (int k = 0; k < 10; ++k) {
    qs.push_back(random_q(*model, rng));
    rs.push_back(random_vector(rng, n, 20.0));
  }
  Jacobian6 J(6, n);
  Vector3d pw;
  ContactEstimate est;
  const Vector3d point(0.02, 0.05, 0.1);
  int ok = 0;
  testing::AllocationGuard guard;
  for (int k = 0; k < 10000; ++k) {
    const VectorXd& q = qs[k % qs.size()];
    const ContactModel c = k % 2 ? ContactModel::force : ContactModel::wrench;
    ok += id.identify(q, rs[k % rs.size()], k % n, point, c, est) == Status::ok;
    ok += dyn.point_jacobian(q, k % n, point, J) == Status::ok;
    ok += dyn.point_position(q, k % n, point, pw) == Status::ok;
  }
  EXPECT_EQ(guard.count(), 0u);
  EXPECT_EQ(ok, 30000);
}

}  // namespace
}  // namespace safereflex
