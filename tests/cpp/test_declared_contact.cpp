// Declared contacts (detection/declared_contact.hpp) in closed loop on the rigid lwr3, moving
// along the paper's balloon trajectory, with a contact declared on the flange (force +y on the
// arm within 30 deg, at most 80 N, from 0.5 s to 4 s):
//  - a 40 N push on the flange along +y is inside the declaration: class intended (declared) at
//    the flag, one declared_contact event, the arm never leaves NORMAL;
//  - the same push on the forearm, or on the flange along -y, is outside it: a collision, the
//    reflex, the stop;
//  - a press that grows past the declared bound (50 N) becomes a collision the moment it does,
//    and stays one;
//  - the elastic pipeline does the same for the declared push;
// plus the real-time setter's refusals, its allocation-free use and the configuration errors.
#include "safereflex/detection/declared_contact.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "alloc_guard.hpp"
#include "safereflex/sim/simulation.hpp"
#include "test_helpers.hpp"
#include "trace_events.hpp"

namespace safereflex {
namespace {

using Eigen::Vector3d;
using Eigen::VectorXd;
using testing::print_events;
constexpr auto causes = testing::causes_without_classified;

std::shared_ptr<const RobotModel> lwr3() {
  static const auto m = testing::builtin("lwr3");
  return m;
}

DeclaredContact flange_press(double force_max = 80.0) {
  DeclaredContact c;
  c.link = 6;
  c.point = Vector3d::Zero();
  c.direction = Vector3d::UnitY();
  c.cone = 30.0 * M_PI / 180.0;
  c.force_max = force_max;
  c.t_begin = 0.5;
  c.t_end = 4.0;
  return c;
}

RigidSimulationConfig rigid_task(const DeclaredContact& declared, const ContactSpec& push) {
  RigidSimulationConfig c = RigidSimulationConfig::defaults(*lwr3());
  c.duration = 4.0;
  c.pipeline.K_P = (VectorXd(7) << 400, 900, 200, 300, 30, 30, 10).finished();
  c.pipeline.K_D = (VectorXd(7) << 40, 60, 15, 20, 2, 2, 0.6).finished();
  c.pipeline.D_reflex = c.pipeline.K_D;
  c.pipeline.declared = {declared};
  c.contacts = {push};
  return c;
}

std::vector<const Event*> classes(const SimulationTrace& tr) {
  std::vector<const Event*> c;
  for (const Event& e : tr.events)
    if (e.cause == EventCause::classified) c.push_back(&e);
  return c;
}

bool always_normal(const SimulationTrace& tr) {
  for (OperationState s : tr.state)
    if (s != OperationState::normal) return false;
  return true;
}

TEST(DeclaredContact, ADeclaredPressKeepsTheTaskGoing) {
  const SimulationTrace tr = simulate_rigid(lwr3(), rigid_task(flange_press(), ContactSpec::push(Vector3d(0, 40, 0), 1.0, 2.5, 0.4, 6)));
  print_events("declared press on the flange", tr);
  EXPECT_EQ(causes(tr), std::vector<EventCause>{EventCause::declared_contact});
  const auto cls = classes(tr);
  ASSERT_EQ(cls.size(), 1u);
  EXPECT_EQ(cls[0]->kind, ContactClass::intended);
  EXPECT_EQ(cls[0]->tick, tr.events[0].tick) << "decided at the flag";
  EXPECT_TRUE(always_normal(tr));
}

TEST(DeclaredContact, AContactOutsideTheDeclarationIsACollision) {
  for (const auto& [what, push] : {std::make_pair("forearm", ContactSpec::push(Vector3d(0, 80, 0), 1.0, 1.6, 0.2, 4)),
                                   std::make_pair("flange, -y", ContactSpec::push(Vector3d(0, -40, 0), 1.0, 2.5, 0.4, 6))}) {
    const SimulationTrace tr = simulate_rigid(lwr3(), rigid_task(flange_press(), push));
    print_events(what, tr);
    const std::vector<EventCause> got = causes(tr);
    ASSERT_GE(got.size(), 1u) << what;
    EXPECT_EQ(got[0], EventCause::collision) << what;
    const auto cls = classes(tr);
    ASSERT_GE(cls.size(), 1u) << what;
    EXPECT_EQ(cls[0]->kind, ContactClass::collision) << what;
    EXPECT_EQ(cls[0]->tick, tr.events[0].tick) << what << ": decided at the flag";
    for (const Event& e : tr.events) EXPECT_NE(e.cause, EventCause::guided) << what;
    EXPECT_EQ(tr.state.back(), OperationState::stopped) << what;
  }
}

TEST(DeclaredContact, APressPastItsBoundBecomesACollision) {
  const SimulationTrace tr =
      simulate_rigid(lwr3(), rigid_task(flange_press(50.0), ContactSpec::push(Vector3d(0, 100, 0), 1.0, 3.0, 1.0, 6)));
  print_events("declared press past 50 N", tr);
  const std::vector<EventCause> got = causes(tr);
  ASSERT_GE(got.size(), 2u);
  EXPECT_EQ(got[0], EventCause::declared_contact);
  EXPECT_EQ(got[1], EventCause::collision);
  const auto cls = classes(tr);
  ASSERT_GE(cls.size(), 2u);
  EXPECT_EQ(cls[0]->kind, ContactClass::intended);
  EXPECT_EQ(cls[1]->kind, ContactClass::collision);
  EXPECT_EQ(tr.state.back(), OperationState::stopped);
  // the force at the escalation: the low-passed push, about the bound
  const int k = static_cast<int>(cls[1]->tick);
  std::printf("  escalated at %.3f s, the push then %.1f N\n", tr.t[k], tr.contacts[0].force.row(k).norm());
}

TEST(DeclaredContact, ElasticDeclaredPressKeepsTheTaskGoing) {
  SimulationConfig c = SimulationConfig::defaults(*lwr3(), Strategy::reflex_torque);
  c.duration = 3.0;
  c.pipeline.declared = {flange_press()};
  c.contacts = {ContactSpec::push(Vector3d(0, 40, 0), 1.0, 2.5, 0.4, 6)};
  const SimulationTrace tr = simulate(lwr3(), c);
  print_events("elastic declared press", tr);
  EXPECT_EQ(causes(tr), std::vector<EventCause>{EventCause::declared_contact});
  EXPECT_TRUE(always_normal(tr));
  c.contacts = {ContactSpec::push(Vector3d(0, 80, 0), 1.0, 2.5, 0.4, 4)};
  const SimulationTrace other = simulate(lwr3(), c);
  print_events("elastic press on the forearm", other);
  ASSERT_FALSE(causes(other).empty());
  EXPECT_EQ(causes(other)[0], EventCause::collision);
}

TEST(DeclaredContact, SetterRefusesBadValuesAndAllocatesNothing) {
  DeclaredContacts d(lwr3(), {});
  DeclaredContact c = flange_press();
  // a force along +y at the flange, explained exactly
  const VectorXd q = (VectorXd(7) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  Dynamics dyn(lwr3());
  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, 7);
  ASSERT_EQ(dyn.point_jacobian(q, 6, Vector3d::Zero(), J), Status::ok);
  const VectorXd r = J.bottomRows<3>().transpose() * Vector3d(0, 30, 0), minus_r = -r;
  {
    testing::AllocationGuard guard;
    EXPECT_EQ(d.set(0, c), Status::ok);
    EXPECT_EQ(d.set(kMaxDeclaredContacts, c), Status::wrong_size);
    DeclaredContact bad = c;
    bad.link = 7;
    EXPECT_EQ(d.set(1, bad), Status::wrong_size);
    bad = c, bad.cone = 0.0;
    EXPECT_EQ(d.set(1, bad), Status::bad_value);
    bad = c, bad.t_end = bad.t_begin;
    EXPECT_EQ(d.set(1, bad), Status::bad_value);
    bad = c, bad.direction.setZero();
    EXPECT_EQ(d.set(1, bad), Status::bad_value);
    bad = c, bad.point[1] = NAN;
    EXPECT_EQ(d.set(1, bad), Status::not_finite);
    EXPECT_EQ(d.at(1).link, -1) << "a refused declaration leaves the slot as it was";
    EXPECT_TRUE(d.active(1.0));
    EXPECT_FALSE(d.active(0.2));
    DeclaredMatch m = d.match(1.0, q, r, 6);
    EXPECT_EQ(m.slot, 0);
    EXPECT_NEAR(m.force, 30.0, 1e-6);
    EXPECT_NEAR(m.angle, 0.0, 1e-6);
    EXPECT_LT(m.fit, 1e-9);
    m = d.match(1.0, q, minus_r, 6);  // the opposite direction
    EXPECT_EQ(m.slot, -1);
    EXPECT_TRUE(m.any_active);
    EXPECT_NEAR(m.angle, M_PI, 1e-6);
    m = d.match(5.0, q, r, 6);  // outside the window
    EXPECT_FALSE(m.any_active);
    d.clear(0);
    EXPECT_FALSE(d.active(1.0));
    EXPECT_EQ(guard.count(), 0u);
  }
}

TEST(DeclaredContact, ConfigErrorsNameTheDeclarationAndField) {
  RigidPipelineConfig c = RigidPipelineConfig::defaults(*lwr3());
  DeclaredContact bad = flange_press();
  bad.cone = 4.0;
  c.declared = {flange_press(), bad};
  try {
    RigidPipeline pipe(lwr3(), c);
    FAIL() << "accepted a cone of 4 rad";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "declared[1].cone");
    EXPECT_NE(std::string(e.what()).find("cone = 4"), std::string::npos) << e.what();
  }
  c.declared.assign(kMaxDeclaredContacts + 1, flange_press());
  EXPECT_THROW(RigidPipeline(lwr3(), c), ConfigError);
}

}  // namespace
}  // namespace safereflex
