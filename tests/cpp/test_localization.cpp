// Contact localisation from exact data: a known force at a known surface point, r = J_p^T F.
// Where one sample determines the point (5 or more joints carry the contact) it is recovered
// to 1 mm; where it does not, the answer explains r and is flagged ambiguous, and a persistent
// contact seen from changing configurations (update) narrows it down. No allocation on the tick.
#include "safereflex/detection/localization.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

#include "alloc_guard.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

using testing::random_vector;

std::shared_ptr<const RobotModel> panda() {
  static const auto m = std::make_shared<const RobotModel>(
      RobotModel::from_urdf(testing::robot_urdf("panda"), "panda_link0", "panda_link8"));
  return m;
}

struct TrueContact {
  Eigen::Vector3d point, normal;  // link frame
};

// A point on the outer surface of body i, off the sampling grid: a candidate moved along its
// tangent plane by up to `spacing` and projected back onto its shape.
TrueContact surface_point(const RobotModel& m, int i, std::mt19937& rng) {
  const SurfaceSamples& s = m.surface(i);
  std::uniform_int_distribution<int> pick(0, s.size() - 1);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (;;) {
    const int c = pick(rng);
    const CollisionShape& shape = m.collision(i)[s.shape[c]];
    const Eigen::Vector3d off = m.surface_spacing() * Eigen::Vector3d(u(rng), u(rng), u(rng));
    TrueContact t;
    project_to_surface(shape, s.points.col(c) + off - off.dot(s.normals.col(c)) * s.normals.col(c), t.point, t.normal);
    bool covered = false;
    for (const CollisionShape& other : m.collision(i)) covered = covered || inside(other, t.point, 1e-6);
    if (!covered) return t;
  }
}

// r = J_p^T F for a force pushing into the surface, inside a friction cone of 0.3.
Eigen::VectorXd residual_of(Dynamics& dyn, const Eigen::VectorXd& q, int i, const TrueContact& t, std::mt19937& rng,
                            Eigen::Vector3d& F) {
  Eigen::Matrix3d R;
  Eigen::Vector3d o;
  EXPECT_EQ(dyn.link_pose(q, i, R, o), Status::ok);
  const Eigen::Vector3d n = R * t.normal;
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  Eigen::Vector3d tangential(u(rng), u(rng), u(rng));
  tangential -= tangential.dot(n) * n;
  F = 20.0 * (-n + tangential);
  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, dyn.dof());
  EXPECT_EQ(dyn.point_jacobian(q, i, t.point, J), Status::ok);
  return J.bottomRows<3>().transpose() * F;
}

Eigen::VectorXd random_q(const RobotModel& m, std::mt19937& rng) {
  Eigen::VectorXd q = random_vector(rng, m.dof(), 1.0);
  return q.cwiseMax(m.q_min() * 0.9).cwiseMin(m.q_max() * 0.9);
}

// A random posture, a contact on body i and its residual.
struct Case {
  Eigen::VectorXd q, r;
  TrueContact t;
  Eigen::Vector3d F;
};
Case random_case(Dynamics& dyn, int i, std::mt19937& rng) {
  Case c;
  c.q = random_q(dyn.model(), rng);
  c.t = surface_point(dyn.model(), i, rng);
  c.r = residual_of(dyn, c.q, i, c.t, rng, c.F);
  return c;
}

TEST(ContactLocalizer, OneSampleFindsThePointToAMillimetreWhereFiveJointsOrMoreCarryIt) {
  for (const auto& model : {panda(), testing::builtin("lwr3")}) {
    Dynamics dyn(model);
    ContactLocalizer loc(model);
    std::mt19937 rng(11);
    for (int i = 4; i < model->dof(); ++i) {
      int within = 0, trials = 40, unflagged_misses = 0, square_misses = 0;
      const bool square = i + 1 == 5;
      double worst_force = 0.0;
      for (int k = 0; k < trials; ++k) {
        const auto [q, r, t, F] = random_case(dyn, i, rng);
        ContactLocation out;
        ASSERT_EQ(loc.localize(q, r, i, out), Status::ok);
        ASSERT_TRUE(out.found);
        const double err = (out.point - t.point).norm();
        if (err <= 1e-3) {
          ++within;
          worst_force = std::max(worst_force, (out.force - F).norm() / F.norm());
        } else if (square) {
          ++square_misses;  // with 5 joints the problem is square: another exact root can lie close by
        } else if (err > 5e-3 && !out.ambiguous && out.relative_residual < 1e-3) {
          // a wrong point that claims to explain r (a point near a crease between two shapes
          // converges slowly and may end 1-5 mm off: counted against `within` only)
          ++unflagged_misses;
          ADD_FAILURE() << model->name() << " link " << i << " trial " << k << ": error " << err
                        << " m, not flagged (second region " << out.second_residual << " at "
                        << out.second_distance << " m, fit " << out.fit_residual << "; truth " << t.point.transpose()
                        << " n " << t.normal.transpose() << ", found " << out.point.transpose() << " n "
                        << out.normal.transpose() << ")";
        }
        // the world point is the link point moved by the link's pose
        Eigen::Vector3d pw;
        ASSERT_EQ(dyn.point_position(q, i, out.point, pw), Status::ok);
        ASSERT_LT((pw - out.point_world).norm(), 1e-12);
      }
      // 5 joints: five equations for five unknowns, which may have several exact solutions a
      // centimetre apart (at a crease between two shapes), closer than the second-region test sees
      EXPECT_GE(within, trials * (square ? 90 : 95) / 100) << model->name() << " link " << i;
      EXPECT_EQ(unflagged_misses, 0);
      // with 5 joints the problem is square and F can be poorly conditioned; with 6 or more it is not
      EXPECT_LT(worst_force, i + 1 >= 6 ? 1e-6 : 0.1) << model->name() << " link " << i;
      std::printf("%s link %d (1-based): %d/%d within 1 mm (%d misses of the square problem), worst relative force "
                  "error %.2e\n", model->name().c_str(), i + 1, within, trials, square_misses, worst_force);
    }
  }
}

TEST(ContactLocalizer, OnTheProximalLinksOneSampleExplainsRAndIsFlaggedAmbiguous) {
  const auto model = panda();
  Dynamics dyn(model);
  ContactLocalizer loc(model);
  std::mt19937 rng(5);
  int explained = 0;
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 10; ++k) {
      const auto [q, r, t, F] = random_case(dyn, i, rng);
      ContactLocation out;
      ASSERT_EQ(loc.localize(q, r, i, out), Status::ok);
      EXPECT_TRUE(out.ambiguous) << "link " << i;
      EXPECT_LT(out.relative_residual, 0.05) << "link " << i << " trial " << k;
      explained += out.relative_residual < 1e-3;
      // whatever point it picks, its force pushes into the surface there
      Eigen::Matrix3d R;
      Eigen::Vector3d o;
      ASSERT_EQ(dyn.link_pose(q, i, R, o), Status::ok);
      EXPECT_LE(out.force.dot(R * out.normal), 1e-9);
    }
  EXPECT_GE(explained, 36) << "of 40 exactly (to 1e-3 of |r|) explained";
}

// A contact fixed on a proximal link of the Panda (3 or 4 joints: one sample cannot fix it),
// its force changing a little from tick to tick, seen from 30 configurations along a motion:
// the accumulated fit narrows the point down well below what one sample gives.
TEST(ContactLocalizer, APersistentContactSeenFromChangingConfigurationsNarrowsAProximalPointDown) {
  const auto model = std::make_shared<const RobotModel>(panda()->with_surface_spacing(0.01));
  Dynamics dyn(model);
  ContactLocalizer loc(model);
  std::mt19937 rng(7);
  for (int i : {2, 3}) {
    std::vector<double> single, temporal;
    for (int trial = 0; trial < 12; ++trial) {
      const TrueContact t = surface_point(*model, i, rng);
      const Eigen::VectorXd q0 = random_q(*model, rng), dq = random_vector(rng, model->dof(), 0.6);
      loc.reset();
      ContactLocation out, one;
      for (int k = 0; k < 30; ++k) {
        const Eigen::VectorXd q = q0 + dq * (k / 29.0);
        Eigen::Vector3d F;
        const Eigen::VectorXd r = residual_of(dyn, q, i, t, rng, F);
        ASSERT_EQ(loc.update(q, r, i, out), Status::ok);
        if (k == 0) {
          ContactLocalizer fresh(model);
          ASSERT_EQ(fresh.localize(q, r, i, one), Status::ok);
        }
      }
      EXPECT_EQ(out.samples, 30);
      single.push_back((one.point - t.point).norm());
      temporal.push_back((out.point - t.point).norm());
    }
    std::sort(single.begin(), single.end());
    std::sort(temporal.begin(), temporal.end());
    const double med1 = single[single.size() / 2], med = temporal[temporal.size() / 2];
    std::printf("Panda link %d (1-based, %d joints): one sample median %.1f mm; 30 samples median %.1f mm, worst %.1f mm\n", i + 1,
                i + 1, 1e3 * med1, 1e3 * med, 1e3 * temporal.back());
    EXPECT_LT(med, 0.5 * med1) << "link " << i;
    EXPECT_LT(med, 0.01) << "link " << i;  // with the window 3.4 and 0.3 mm (gcc -O3 and clang -O1 ASan alike;
                                           // the grid alone: 1.4 and 1.0 cm)
  }
}

// The window refinement: on the default 2 cm grid the accumulated answer is a grid point; refined
// over the stored samples the point is continuous, so a persistent contact on a proximal link seen
// from changing configurations is found well inside a grid spacing. Window 0 is the grid answer.
TEST(ContactLocalizer, TheWindowRefinesAProximalPointBetweenTheGridPoints) {
  const auto model = panda();  // default spacing
  Dynamics dyn(model);
  LocalizationOptions grid_only;
  grid_only.window = 0;
  ContactLocalizer windowed(model), grid(model, grid_only);
  std::mt19937 rng(11);
  for (int i : {2, 3}) {
    std::vector<double> with, without, force;
    for (int trial = 0; trial < 12; ++trial) {
      const TrueContact t = surface_point(*model, i, rng);
      const Eigen::VectorXd q0 = random_q(*model, rng), dq = random_vector(rng, model->dof(), 0.6);
      windowed.reset();
      grid.reset();
      ContactLocation a, b;
      Eigen::Vector3d F;
      for (int k = 0; k < 100; ++k) {  // more samples than the window holds: it thins itself out
        const Eigen::VectorXd q = q0 + dq * (k / 99.0);
        const Eigen::VectorXd r = residual_of(dyn, q, i, t, rng, F);
        ASSERT_EQ(windowed.update(q, r, i, a), Status::ok);
        ASSERT_EQ(grid.update(q, r, i, b), Status::ok);
      }
      with.push_back((a.point - t.point).norm());
      without.push_back((b.point - t.point).norm());
      if (with.back() < 1e-3) force.push_back((a.force - F).norm() / F.norm());  // the force where the point is found
    }
    std::sort(with.begin(), with.end());
    std::sort(without.begin(), without.end());
    std::sort(force.begin(), force.end());
    ASSERT_FALSE(force.empty()) << "link " << i << ": no point of 12 found to 1 mm";
    const double med = with[with.size() / 2], med0 = without[without.size() / 2], medF = force[force.size() / 2];
    std::printf("Panda link %d (%d joints), 2 cm grid, 100 samples: grid answer median %.1f mm; window median %.2f mm, worst %.1f mm; "
                "force error median %.2g over the %zu points found to 1 mm\n",
                i + 1, i + 1, 1e3 * med0, 1e3 * med, 1e3 * with.back(), medF, force.size());
    // Exact data leave ties that rounding breaks: the medians move between compilers (gcc -O3:
    // 0.54 and 0.41 mm; clang -O1 with ASan: 0.62 and 7.4 mm, its grid answers 29 and 48 mm)
    EXPECT_LT(med, 0.25 * med0) << "link " << i;
    EXPECT_LT(med, 0.01) << "link " << i;
    // the force where the point is found to 1 mm: to 5 % with 4 joints; with 3, A(p) is square and
    // a fraction of a millimetre moves F by tens of per cent, so only a bound there
    EXPECT_LT(medF, i + 1 >= 4 ? 0.05 : 1.0) << "link " << i;
  }
}

// Isolation names the last joint over threshold; a contact on a distal link whose distal joints
// stay under theirs must still be found there, and a proximal contact must not move distally.
// (A wrong link must be flagged link_ambiguous, with the right one among candidate_links.)
TEST(ContactLocalizer, FromTheIsolatedLinkOnTheContactsOwnLinkIsChosen) {
  const auto model = panda();
  Dynamics dyn(model);
  ContactLocalizer loc(model);
  std::mt19937 rng(9);
  int right = 0, total = 0, isolated_right = 0, distal = 0, close = 0;
  for (int i = 1; i < model->dof(); ++i)
    for (int k = 0; k < 8; ++k) {
      const auto [q, r, t, F] = random_case(dyn, i, rng);
      ContactLocation out;
      int first = 0;  // isolation (15) at 3 % of tau_max: the last joint over it
      for (int j = 0; j < model->dof(); ++j)
        if (std::abs(r[j]) > 0.03 * model->tau_max()[j]) first = j;
      ASSERT_EQ(loc.localize_from(q, r, first, out), Status::ok);
      isolated_right += first == i;
      right += out.link == i;
      ++total;
      if (out.link != i) {
        ContactLocation own;
        ASSERT_EQ(loc.localize(q, r, i, own), Status::ok);
        std::printf("  contact on %d chosen %d: relative residual there %.2e, on %d %.2e\n", i, out.link,
                    out.relative_residual, i, own.relative_residual);
        // a wrong link is one the residual cannot tell from the right one: it says so, and names it
        EXPECT_TRUE(out.link_ambiguous) << "contact on " << i << " taken for " << out.link << " without a flag";
        EXPECT_TRUE(out.candidate_links >> i & 1u) << "the right link " << i << " is not among the candidates";
      }
      if (i + 1 >= 6) {
        ++distal;
        close += out.link == i && (out.point - t.point).norm() < 5e-3;
      }
    }
  std::printf("link: isolation alone %d/%d right, localize_from %d/%d\n", isolated_right, total, right, total);
  EXPECT_GE(close, distal * 9 / 10) << "links 6-7: right link and within 5 mm";
  EXPECT_GE(right, total * 9 / 10);
}

// Weighing the joints by 1 / sigma changes nothing when every sigma is the same (the scores
// scale, the point does not), and the reported residual stays in N m.
TEST(ContactLocalizer, EqualNoiseWeightsGiveTheUnweightedAnswer) {
  const auto model = panda();
  Dynamics dyn(model);
  LocalizationOptions weighted;
  weighted.residual_noise = Eigen::VectorXd::Constant(7, 0.05);
  weighted.residual_floor = 0.02 / 0.05;
  ContactLocalizer plain(model), white(model, weighted);
  std::mt19937 rng(4);
  for (int k = 0; k < 10; ++k) {
    const Eigen::VectorXd q = random_q(*model, rng);
    const TrueContact t = surface_point(*model, 5, rng);
    Eigen::Vector3d F;
    Eigen::VectorXd r = residual_of(dyn, q, 5, t, rng, F);
    r += random_vector(rng, 7, 0.01);  // not exact: the residual is not zero
    ContactLocation a, b;
    ASSERT_EQ(plain.localize_from(q, r, 2, a), Status::ok);
    ASSERT_EQ(white.localize_from(q, r, 2, b), Status::ok);
    EXPECT_EQ(a.link, b.link);
    EXPECT_LT((a.point - b.point).norm(), 1e-9);
    EXPECT_NEAR(a.fit_residual, b.fit_residual, 1e-9);
    EXPECT_NEAR(b.weighted_residual, b.fit_residual / 0.05, 1e-7);
  }
}

// A joint known to be noisy is trusted less: a wrist contact whose joint-6 residual is off by
// 1 N m is found where the equations of the other joints put it once that joint's sigma is large,
// and missed without the weights.
TEST(ContactLocalizer, AJointWithALargeSigmaIsTrustedLess) {
  const auto model = panda();
  Dynamics dyn(model);
  LocalizationOptions weighted;
  weighted.residual_noise = Eigen::VectorXd::Constant(7, 0.01);
  weighted.residual_noise[5] = 100.0;
  ContactLocalizer plain(model), white(model, weighted);
  std::mt19937 rng(8);
  int better = 0, within = 0;
  for (int k = 0; k < 10; ++k) {
    auto [q, r, t, F] = random_case(dyn, 6, rng);
    r[5] += 1.0;
    ContactLocation a, b;
    ASSERT_EQ(plain.localize(q, r, 6, a), Status::ok);
    ASSERT_EQ(white.localize(q, r, 6, b), Status::ok);
    better += (b.point - t.point).norm() < (a.point - t.point).norm();
    within += (b.point - t.point).norm() < 2e-3;
  }
  EXPECT_GE(better, 8);
  EXPECT_GE(within, 8);
}

TEST(ContactLocalizer, ATickAllocatesNothing) {
  const auto model = panda();
  Dynamics dyn(model);
  ContactLocalizer loc(model);
  std::mt19937 rng(2);
  const Eigen::VectorXd q = random_q(*model, rng);
  const TrueContact t = surface_point(*model, 5, rng);
  Eigen::Vector3d F;
  const Eigen::VectorXd r = residual_of(dyn, q, 5, t, rng, F);
  ContactLocation out;
  std::vector<Eigen::VectorXd> motion(3 * kMaxWindow);
  for (size_t k = 0; k < motion.size(); ++k) motion[k] = q + 0.01 * static_cast<double>(k) * Eigen::VectorXd::Ones(7);
  LocalizationOptions widest;
  widest.window = kMaxWindow;
  ContactLocalizer wide(model, widest);
  testing::AllocationGuard guard;
  for (int k = 0; k < 3; ++k) {
    ASSERT_EQ(loc.localize(q, r, 5, out), Status::ok);
    ASSERT_EQ(loc.update(q, r, 5, out), Status::ok);
    ASSERT_EQ(loc.update(q, r, 2, out), Status::ok);
    ASSERT_EQ(loc.localize_from(q, r, 2, out), Status::ok);
    ASSERT_EQ(loc.update_from(q, r, 2, out), Status::ok);
    loc.reset();
  }
  for (const Eigen::VectorXd& qk : motion) {  // the windows fill, thin out, refine (3 and 4 joints)
    ASSERT_EQ(loc.update(qk, r, 2, out), Status::ok);
    ASSERT_EQ(wide.update(qk, r, 3, out), Status::ok);
  }
  EXPECT_EQ(guard.count(), 0u);
}

TEST(ContactLocalizer, RefusesBadInputAndOptions) {
  const auto model = panda();
  ContactLocalizer loc(model);
  ContactLocation out;
  const Eigen::VectorXd q = Eigen::VectorXd::Zero(7), r = Eigen::VectorXd::Ones(7);
  EXPECT_EQ(loc.localize(q, r, 7, out), Status::wrong_size);
  EXPECT_EQ(loc.localize(q.head(6), r, 3, out), Status::wrong_size);
  Eigen::VectorXd bad = r;
  bad[2] = std::nan("");
  EXPECT_EQ(loc.localize(q, bad, 3, out), Status::not_finite);
  ASSERT_EQ(loc.localize(q, Eigen::VectorXd::Zero(7), 3, out), Status::ok);
  EXPECT_FALSE(out.found);
  LocalizationOptions o;
  o.residual_noise = Eigen::VectorXd::Ones(6);
  EXPECT_THROW(ContactLocalizer(model, o), std::invalid_argument);
  o.residual_noise = Eigen::VectorXd::Zero(7);
  EXPECT_THROW(ContactLocalizer(model, o), std::invalid_argument);
  o = {};
  o.forgetting = 0.0;
  EXPECT_THROW(ContactLocalizer(model, o), std::invalid_argument);
  o = {};
  o.region_radius = -1.0;
  EXPECT_THROW(ContactLocalizer(model, o), std::invalid_argument);
  for (int w : {1, -1, kMaxWindow + 1}) {
    o = {};
    o.window = w;
    EXPECT_THROW(ContactLocalizer(model, o), std::invalid_argument) << "window " << w;
  }
  o = {};
  o.window = 0;
  EXPECT_NO_THROW(ContactLocalizer(model, o));
}

}  // namespace
}  // namespace safereflex

namespace safereflex {
namespace {
// link_pose's Jacobian comes from its own kinematics pass: the same as point_jacobian of the
// link frame's origin, and the pose maps a link point to point_position's world point.
TEST(ContactLocalizer, LinkPoseAndItsJacobianAgreeWithThePointFunctions) {
  const auto model = panda();
  Dynamics dyn(model);
  std::mt19937 rng(12);
  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, 7), J0(6, 7);
  for (int i = 0; i < 7; ++i) {
    const Eigen::VectorXd q = random_q(*model, rng);
    Eigen::Matrix3d R;
    Eigen::Vector3d o, x;
    ASSERT_EQ(dyn.link_pose(q, i, R, o, J), Status::ok);
    ASSERT_EQ(dyn.point_jacobian(q, i, Eigen::Vector3d::Zero(), J0), Status::ok);
    EXPECT_LT((J - J0).norm(), 1e-14);
    const Eigen::Vector3d p(0.03, -0.02, 0.05);
    ASSERT_EQ(dyn.point_position(q, i, p, x), Status::ok);
    EXPECT_LT((R * p + o - x).norm(), 1e-14);
  }
}
}  // namespace
}  // namespace safereflex
