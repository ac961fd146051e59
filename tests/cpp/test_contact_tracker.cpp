// The contact tracker (detection/contact_tracker.hpp) and the pipelines running it: it localises
// on the tick after the flag's rise (never on the rise: that tick sends the reaction) and every
// `every`-th flagged tick, holds the estimate in between and after the flag drops, and starts
// over at the next rise; in closed loop (the rigid pipeline with its
// plant, the elastic simulator) a push at a known surface point is found where it acts, every
// tick allocation-free.
#include "safereflex/detection/contact_tracker.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "alloc_guard.hpp"
#include "safereflex/rt/rigid_pipeline.hpp"
#include "safereflex/sim/rigid_plant.hpp"
#include "safereflex/sim/simulation.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using Eigen::Vector3d;
using Eigen::VectorXd;

const VectorXd& q0() {
  static const VectorXd q = (VectorXd(7) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  return q;
}

// A candidate point of body i's surface (link frame) and its outward normal.
struct SurfacePoint {
  Vector3d point, normal;
};
SurfacePoint surface_point(const RobotModel& m, int i, int which) {
  const SurfaceSamples& s = m.surface(i);
  const int c = which % s.size();
  return {s.points.col(c), s.normals.col(c)};
}

// The world force -f n (into the surface) at the link point, and its joint torque J_p^T F.
VectorXd push_torque(Dynamics& dyn, const VectorXd& q, int i, const SurfacePoint& p, double f, Vector3d* F_out = nullptr,
                     Vector3d* x_out = nullptr) {
  Eigen::Matrix3d R;
  Vector3d o;
  (void)dyn.link_pose(q, i, R, o);
  const Vector3d F = -f * (R * p.normal);
  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, dyn.dof());
  (void)dyn.point_jacobian(q, i, p.point, J);
  if (F_out) *F_out = F;
  if (x_out) *x_out = R * p.point + o;
  return J.bottomRows<3>().transpose() * F;
}

Detection flagged(int link, bool rising) {
  Detection d;
  d.over = d.collision = true;
  d.rising = rising;
  d.isolated_link = link;
  return d;
}

TEST(ContactTracker, LocalisesAfterTheRiseAndEveryMthTickThenHolds) {
  const auto model = testing::builtin("lwr3");
  Dynamics dyn(model);
  TrackingConfig c;
  c.enabled = true;
  c.every = 4;
  ContactTracker tracker(model, c);
  const SurfacePoint p = surface_point(*model, 6, 7);
  Vector3d F, x;
  const VectorXd r = push_torque(dyn, q0(), 6, p, 15.0, &F, &x);
  std::vector<std::int64_t> localised;
  for (int k = 0; k < 13; ++k) {
    if (tracker.update(100 + k, q0(), r, flagged(6, k == 0))) localised.push_back(100 + k);
    if (k == 0) {
      EXPECT_FALSE(tracker.report().found) << "the rise tick localises nothing: it sends the reaction";
      continue;
    }
    ASSERT_TRUE(tracker.report().found);
    EXPECT_EQ(tracker.report().tick, localised.back()) << "the estimate between localisations is the last one";
  }
  EXPECT_EQ(localised, (std::vector<std::int64_t>{101, 105, 109}));
  const ContactReport& rep = tracker.report();
  EXPECT_EQ(rep.link, 6);
  EXPECT_EQ(rep.samples, 3);  // update_from accumulated the three
  EXPECT_LT((Eigen::Map<const Vector3d>(rep.point) - p.point).norm(), 1e-3);
  EXPECT_LT((Eigen::Map<const Vector3d>(rep.point_world) - x).norm(), 1e-3);
  EXPECT_LT((Eigen::Map<const Vector3d>(rep.force) - F).norm(), 1e-2 * F.norm());
  // the flag drops: nothing new, the last estimate is held
  EXPECT_FALSE(tracker.update(113, q0(), r, Detection{}));
  EXPECT_TRUE(tracker.report().found);
  EXPECT_EQ(tracker.report().tick, 109);
  // the next rise starts over: the old estimate is gone; a new contact elsewhere, localised on
  // the next tick, alone
  const SurfacePoint p2 = surface_point(*model, 5, 3);
  const VectorXd r2 = push_torque(dyn, q0(), 5, p2, 10.0);
  EXPECT_FALSE(tracker.update(200, q0(), r2, flagged(5, true)));
  EXPECT_FALSE(tracker.report().found);
  ASSERT_TRUE(tracker.update(201, q0(), r2, flagged(5, false)));
  EXPECT_EQ(tracker.report().tick, 201);
  EXPECT_EQ(tracker.report().samples, 1);
  EXPECT_EQ(tracker.report().link, 5);
  tracker.reset();
  EXPECT_FALSE(tracker.report().found);
  EXPECT_EQ(tracker.report().tick, -1);
}

TEST(ContactTracker, DisabledDoesNothingAndBadConfigsNameTheField) {
  const auto model = testing::builtin("lwr3");
  ContactTracker off(model, TrackingConfig{});
  EXPECT_FALSE(off.enabled());
  EXPECT_FALSE(off.update(0, q0(), VectorXd::Ones(7), flagged(6, true)));
  EXPECT_FALSE(off.report().found);
  TrackingConfig c;
  c.every = 0;
  try {
    ContactTracker t(model, c);
    FAIL() << "every = 0 accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "every");
  }
  c = {};
  c.options.forgetting = 2.0;
  try {
    ContactTracker t(model, c);
    FAIL() << "forgetting = 2 accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "options.forgetting");
  }
  // a model without collision geometry has nothing to localise on
  const auto bare = std::make_shared<const RobotModel>(model->with_collision(std::vector<std::vector<CollisionShape>>(7)));
  c = {};
  c.enabled = true;
  try {
    ContactTracker t(bare, c);
    FAIL() << "enabled without geometry accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "enabled");
  }
  // and the pipeline's configuration says where
  RigidPipelineConfig rc = RigidPipelineConfig::defaults(*bare);
  rc.localization.enabled = true;
  try {
    rc.validate(*bare);
    FAIL() << "the pipeline accepted localisation without geometry";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "localization.enabled");
  }
}

// The rigid pipeline against its plant: a push of 15 N into the surface of link 7 that follows the
// link (always along its normal there) while the arm gives way slowly (a reflex of damping only,
// K_R = 0: a sustained push on the paper's reflex would fling the arm at several rad/s, and the
// residual's lag 1/K_I then costs millimetres: docs/localization.md). The pipeline reports
// the point within 5 mm of where the force acts, from 100 ms after the rise on, and every tick
// (localising or not) allocates nothing.
TEST(ContactTracker, RigidPipelineFindsAPushWhileTheArmReacts) {
  const auto model = testing::builtin("lwr3");
  Dynamics dyn(model);
  RigidPipelineConfig c = RigidPipelineConfig::defaults(*model);
  c.guidance.enabled = false;
  c.K_R.setZero();
  c.D_reflex = 5.0 * c.K_D;
  c.localization.enabled = true;
  c.localization.every = 5;
  c.detection.r_low = VectorXd::Constant(7, 1.0);  // [N m]: a 15 N push on the wrist is felt
  c.supervisor.r_stop = 0.25;
  RigidPipeline pipe(model, c);
  RigidPlant plant(model, 8);
  plant.set_state(q0(), VectorXd::Zero(7));
  const SurfacePoint p = surface_point(*model, 6, 11);
  const auto force = [](double t) {  // [N], a raised-cosine rise over 50 ms from t = 0.1 s
    return t < 0.1 ? 0.0 : t < 0.15 ? 7.5 * (1.0 - std::cos(M_PI * (t - 0.1) / 0.05)) : 15.0;
  };
  const double dt = c.dt;
  VectorXd tau = VectorXd::Zero(7);
  RigidOutput out;
  std::size_t allocations = 0;
  int checked = 0, localising = 0, rise = -1;
  double worst = 0.0;
  for (int k = 0; k < 500; ++k) {
    RigidInput in;
    in.n = 7;
    for (int j = 0; j < 7; ++j) in.q[j] = plant.q()[j], in.qd[j] = plant.qd()[j], in.tau_applied[j] = tau[j], in.q_d[j] = q0()[j];
    const std::int64_t before = out.contact.tick;
    {
      testing::AllocationGuard guard;
      pipe.tick(in, out);
      allocations += guard.count();
    }
    localising += out.contact.tick != before && out.contact.tick == k;
    if (rise < 0 && out.collision) rise = k;
    if (rise >= 0 && k - rise >= 100) {
      Vector3d x;
      push_torque(dyn, plant.q(), 6, p, 1.0, nullptr, &x);
      ASSERT_TRUE(out.contact.found) << "tick " << k;
      EXPECT_EQ(out.contact.link, 6);
      const double err = (Eigen::Map<const Vector3d>(out.contact.point_world) - x).norm();
      worst = std::max(worst, err);
      ++checked;
    }
    Event e;
    while (pipe.events().pop(e)) {
    }
    tau = Eigen::Map<const VectorXd>(out.tau_cmd, 7);
    plant.step(dt, tau, [&](double t, const VectorXd& q, const VectorXd&, VectorXd& tau_K) {
      tau_K = push_torque(dyn, q, 6, p, force(t));
    });
  }
  ASSERT_GT(rise, 0) << "the push was not detected";
  EXPECT_GT(checked, 200);
  EXPECT_LT(worst, 5e-3) << "worst point error over the contact [m]";
  EXPECT_GT(localising, 50);
  EXPECT_EQ(allocations, 0u);
  std::printf("rigid: flagged at tick %d, %d localisations, worst point error %.2f mm over %d ticks\n", rise, localising,
              1e3 * worst, checked);
}

// The elastic pipeline in the closed-loop simulator (strategy 0: the arm keeps its posture): a
// scripted push into link 6's surface is in the trace's contact estimate, near the push point.
TEST(ContactTracker, ElasticSimulationReportsThePushPoint) {
  const auto model = testing::builtin("lwr3");
  Dynamics dyn(model);
  SimulationConfig c = SimulationConfig::defaults(*model, Strategy::none);
  c.theta_in = c.theta_fin = q0();
  c.pipeline.localization.enabled = true;
  c.pipeline.detection.r_low = VectorXd::Constant(7, 1.0);  // [N m]: the 20 N push is felt
  c.pipeline.supervisor.r_stop = 0.25;
  c.duration = 0.8;
  c.record_every = 3;
  const SurfacePoint p = surface_point(*model, 5, 5);
  Eigen::Matrix3d R;
  Vector3d o;
  ASSERT_EQ(dyn.link_pose(q0(), 5, R, o), Status::ok);
  c.contacts = {ContactSpec::push(-20.0 * (R * p.normal), 0.2, 0.7, 0.05, 5, p.point)};
  const SimulationTrace tr = simulate(model, c);
  int checked = 0;
  double worst = 0.0;
  for (int s = 0; s < tr.samples(); ++s) {
    if (tr.t[s] < 0.45 || tr.t[s] > 0.65) continue;
    ASSERT_EQ(tr.contact_link[s], 5) << "t = " << tr.t[s];
    worst = std::max(worst, (tr.contact_point.row(s).transpose() - tr.contacts[0].other.row(s).transpose()).norm());
    EXPECT_LT((tr.contact_force.row(s) - tr.contacts[0].force.row(s)).norm(), 0.1 * 20.0) << "t = " << tr.t[s];
    ++checked;
  }
  EXPECT_GT(checked, 100);
  EXPECT_LT(worst, 1e-2) << "worst point error [m]";
  std::printf("elastic: worst point error %.2f mm over %d samples\n", 1e3 * worst, checked);
}

}  // namespace
}  // namespace safereflex
