// The contacts' states in the plant's integrated state (sim/external_load.hpp): the unpowered
// lwr3 falls onto a human arm resting where its flange falls and presses it (the contact holds
// throughout), both integrated by the plant's one RK4 system. Halving the
// sub-step shrinks the error of the whole state (arm and human arm) 16-fold (4th order) in both
// plants, RigidPlant and ElasticPlant; the human arm's state moves; set_state puts it back at
// rest; contacts for another arm are refused; a plant step with contacts allocates nothing.
#include "safereflex/sim/external_load.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "alloc_guard.hpp"
#include "safereflex/sim/elastic_plant.hpp"
#include "safereflex/sim/rigid_plant.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::Vector3d;
using Eigen::VectorXd;

const VectorXd& posture() {
  static const VectorXd q = (VectorXd(7) << 0.3, 0.5, -0.2, 0.8, 0.1, -0.4, 0.2).finished();
  return q;
}

// A human arm resting where the unpowered flange falls (along its initial acceleration J_v qdd,
// qdd from forward dynamics with tau = 0), 0.5 mm into its probe (R + r_p = 0.09 m, centres
// 0.0895 m apart): the falling arm keeps pressing it.
std::shared_ptr<ContactSet> arm_on_flange(const std::shared_ptr<const RobotModel>& model) {
  Dynamics dyn(model);
  Vector3d p;
  VectorXd qdd(7);
  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, 7);
  EXPECT_EQ(dyn.point_position(posture(), 6, Vector3d::Zero(), p), Status::ok);
  EXPECT_EQ(dyn.point_jacobian(posture(), 6, Vector3d::Zero(), J), Status::ok);
  EXPECT_EQ(dyn.forward_dynamics(posture(), VectorXd::Zero(7), VectorXd::Zero(7), qdd), Status::ok);
  const Vector3d fall = (J.bottomRows<3>() * qdd).normalized();
  ContactSpec spec = ContactSpec::human_arm(p + 0.0895 * fall);
  spec.body = 6;
  return std::make_shared<ContactSet>(model, std::vector<ContactSpec>{spec});
}

// The whole state (q, qd, y) of a plant after `steps` steps of h with tau held.
template <class Plant>
VectorXd run(Plant& plant, const VectorXd& tau, double h, int steps) {
  for (int k = 0; k < steps; ++k) plant.step(h, tau);
  VectorXd x(plant.q().size() * 2 + plant.contact_state().size());
  x << plant.q(), plant.qd(), plant.contact_state();
  return x;
}

// e(dt) / e(dt / 2) from three runs at substeps s, 2 s, 4 s (differences of successive runs).
template <class Make>
double order_ratio(Make make, int s, const char* what) {
  const VectorXd a = make(s), b = make(2 * s), c = make(4 * s);
  const double e1 = (a - b).norm(), e2 = (b - c).norm();
  std::printf("%s: |x(dt) - x(dt/2)| = %.3e, |x(dt/2) - x(dt/4)| = %.3e, ratio %.2f (4th order: 16)\n", what, e1, e2,
              e1 / e2);
  return e1 / e2;
}

TEST(ExternalLoad, RigidPlantAndHumanArmConvergeAtFourthOrder) {
  const auto model = testing::builtin("lwr3");
  VectorXd g(7);
  ASSERT_EQ(Dynamics(model).gravity(posture(), g), Status::ok);
  const auto make = [&](int substeps) {
    RigidPlant plant(model, substeps, arm_on_flange(model));
    plant.set_state(posture(), VectorXd::Zero(7));
    const VectorXd x = run(plant, VectorXd::Zero(7), 1e-3, 5);  // unpowered: it falls
    // still in contact at the end (no kink of the force law inside the interval)
    VectorXd tau_K(7);
    EXPECT_EQ(plant.contacts()->evaluate(plant.t(), plant.q(), plant.qd(), plant.contact_state(), tau_K), Status::ok);
    EXPECT_TRUE(plant.contacts()->reading(0).touching);
    return x;
  };
  const double ratio = order_ratio(make, 4, "rigid plant + human arm, 5 ms");
  EXPECT_GT(ratio, 12.0);
  EXPECT_LT(ratio, 20.0);
  // the human arm was pushed off its rest position; the arm moved
  RigidPlant plant(model, 4, arm_on_flange(model));
  plant.set_state(posture(), VectorXd::Zero(7));
  const VectorXd y0 = plant.contact_state();
  (void)run(plant, VectorXd::Zero(7), 1e-3, 5);
  EXPECT_GT((plant.contact_state().head<3>() - y0.head<3>()).norm(), 1e-4);
  EXPECT_GT(plant.qd().norm(), 1e-3);
  // set_state puts the contacts back at their initial states
  plant.set_state(posture(), VectorXd::Zero(7));
  EXPECT_EQ(plant.contact_state(), y0);
}

TEST(ExternalLoad, ElasticPlantAndHumanArmConvergeAtFourthOrder) {
  const auto model = testing::builtin("lwr3");
  const auto make = [&](int substeps) {
    ElasticPlant plant(model, substeps, arm_on_flange(model));
    plant.set_static(posture());
    const VectorXd tau = VectorXd::Zero(7);  // unpowered: it falls
    VectorXd x(4 * 7 + 6);
    (void)run(plant, tau, 1e-3, 5);
    x << plant.q(), plant.qd(), plant.theta(), plant.theta_dot(), plant.contact_state();
    return x;
  };
  const double ratio = order_ratio(make, 48, "elastic plant + human arm, 5 ms");
  EXPECT_GT(ratio, 12.0);
  EXPECT_LT(ratio, 20.0);
}

TEST(ExternalLoad, RefusesContactsOfAnotherArm) {
  const auto lwr3 = testing::builtin("lwr3"), two = testing::builtin("planar_2r");
  auto contacts = std::make_shared<ContactSet>(two, std::vector<ContactSpec>{ContactSpec::push(Vector3d(1, 0, 0), 0, 1, 0.1, 1)});
  EXPECT_THROW(RigidPlant(lwr3, 4, contacts), std::invalid_argument);
  EXPECT_THROW(ElasticPlant(lwr3, 4, contacts), std::invalid_argument);
}

TEST(ExternalLoad, APlantStepWithContactsAllocatesNothing) {
  const auto model = testing::builtin("lwr3");
  RigidPlant plant(model, 8, arm_on_flange(model));
  plant.set_state(posture(), VectorXd::Zero(7));
  VectorXd g(7);
  ASSERT_EQ(Dynamics(model).gravity(posture(), g), Status::ok);
  plant.step(1e-3, g);
  testing::AllocationGuard guard;
  for (int k = 0; k < 50; ++k) plant.step(1e-3, g);
  EXPECT_EQ(guard.count(), 0u);
}

}  // namespace
}  // namespace safereflex
