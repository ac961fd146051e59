// The reaction to an intended contact (PIPELINE.md §2): the arm is guided by the hand that pushes
// it, with bounded speed and force, and returns to its task, without a jump, when it lets go.
// Both pipelines use it in the supervisor's GUIDED state (supervisor/supervisor.hpp) and on the
// way back to the task (rt/rigid_pipeline.hpp, rt/elastic_pipeline.hpp).
//
// ---- Two levels ----------------------------------------------------------------------------------
// The detection thresholds r_th (collision_detector.hpp) are the *contact level*: the flag, the
// class (contact_classifier.hpp), a reaction by class. r_collision is the *collision level*: a
// residual above r_collision,j + (r_th,j - r_low,j) (the same dynamic part as the contact level)
// fires the reflex whatever the class: a push that grows past it is a collision.
// The collision level at the tool, per Cartesian axis: while a contact is flagged, the wrench the
// residual implies at tool_point on the last link (identification.hpp, ContactModel::wrench:
// r = J_K^T (n, f), least squares over every joint) is checked axis by axis of the base frame,
// |f_i| > force_collision,i or |n_i| > moment_collision,i, and fires the reflex the same way. Like
// a vendor's end-effector wrench, the estimate assumes the contact is at the tool: for a contact
// elsewhere it is the tool wrench with the same joint torques, and the level may fire on it too
// (the safe side). No isolation condition: a force through the flange origin moves no torque onto
// the last joint, so (15) names an earlier link for a contact on the tool itself. It has no dynamic
// part (the model-error margin lives in the joint levels), and it uses the estimate whatever its
// conditioning: near a wrist singularity the damped least squares can inflate it and fire the
// level (the safe side). Off by default (empty vectors); inf turns one axis off. Cost: one wrench estimate per flagged tick (benches/bench_tick.cpp).
//
// ---- GUIDED: an admittance with bounded speed ---------------------------------------------------
// The reference moves with the external torque the residual estimates:
//     v_j = clamp(speed_max,j r_j / r_collision,j, -speed_max,j, speed_max,j)     [rad/s]
//     q_ref <- q_ref + v h          (starting where the arm is: no jump on entry)
// and the pipeline tracks (q_ref, v) with its NORMAL law (rigid: g + PD with feedforward (17);
// elastic: (25) on the motor reference, gravity by g_bar). A push of a fraction f of the collision
// level moves the joint at f speed_max,j: the speed is bounded by speed_max, and the force by the
// collision level (beyond it the supervisor escalates to the reflex). The arm is the damper
// D_j = r_collision,j / speed_max,j [N m s/rad] the hand pushes against; what it does to the hand is
// passive.
//
// ---- The return to the task ---------------------------------------------------------------------
// When the contact is released GUIDED's reference is at (q_ref, v) (the arm tracks it), the
// task's sample at (q_task, qd_task): the offsets e0 = q_ref - q_task and e1 = v - qd_task fade out
//     q_d' = q_d + e0 f(t/T) + e1 T g(t/T),   f(x) = 1 - (10 x^3 - 15 x^4 + 6 x^5),
//                                             g(x) = x - 6 x^3 + 8 x^4 - 3 x^5
// (and qd_d', qdd_d', qddd_d' its derivatives): f(0) = 1 and g'(0) = 1, every other value and
// derivative up to the second 0 at both ends, so the reference's position and velocity start where
// GUIDED left them (the command goes on without a jump) and end on the task with its own
// acceleration. T = max(rejoin_time, 1.875 max_j |e0_j| / speed_max,j) (1.875 / T is f's peak
// rate: the position offset never fades faster than speed_max). The task itself went on while the
// arm was guided: it is rejoined where it is now, not where it was left.
//
// Real-time: the constructor allocates; every other member allocates nothing, throws nothing and
// does O(N) work.
#pragma once

#include <Eigen/Core>

#include "safereflex/common.hpp"

namespace safereflex {

struct GuidanceConfig {
  bool enabled = true;          // false: every contact gets the reflex, as in the paper
  Eigen::VectorXd r_collision;  // (N,) [N m] the collision level, > r_low,j; empty: 3 r_low (defaults.hpp)
  Eigen::VectorXd speed_max;    // (N,) [rad/s] > 0, the guided joint speed at the collision level; empty: 0.5
  double rejoin_time = 0.5;     // [s] > 0: the shortest return to the task after the release
  // the collision level at the tool (above): base-frame axes, empty: off (both empty: no check)
  Eigen::VectorXd force_collision;   // (3,) [N] > 0 or inf: |f_x|, |f_y|, |f_z| at the tool
  Eigen::VectorXd moment_collision;  // (3,) [N m] > 0 or inf: the moment about tool_point
  Eigen::Vector3d tool_point = Eigen::Vector3d::Zero();  // [m] on the last link, in its frame (URDF, as identify_contact)

  // true when a Cartesian level is set
  bool cartesian() const noexcept { return force_collision.size() > 0 || moment_collision.size() > 0; }
  // The levels filled in: an empty r_collision from r_low, an empty speed_max from the default;
  // with one Cartesian level given, the other's axes inf.
  GuidanceConfig resolved(const Eigen::VectorXd& r_low) const;
  // Throws ConfigError naming the field, the joint and the value (r_collision against r_low).
  void validate(int n, const Eigen::VectorXd& r_low) const;
};

class Guidance {
 public:
  // config: resolved (every vector (N,)). Allocates.
  explicit Guidance(const GuidanceConfig& config);

  // GUIDED starts: the reference is where the arm is.
  void start(ConstVec q) noexcept;
  // One step of h [s] of the admittance on the external-torque estimate r.
  void step(double h, ConstVec r) noexcept;
  const Eigen::VectorXd& q_ref() const noexcept { return q_ref_; }  // [rad]
  const Eigen::VectorXd& v_ref() const noexcept { return v_; }      // [rad/s]

  // The contact was released with the reference at (q, qd) (q_ref(), v_ref(), in the task's
  // coordinates) and the task's sample at (q_task, qd_task): the return starts.
  void start_rejoin(ConstVec q, ConstVec qd, ConstVec q_task, ConstVec qd_task) noexcept;
  void cancel_rejoin() noexcept { rejoin_left_ = 0.0; }
  bool rejoining() const noexcept { return rejoin_left_ > 0.0; }
  // The task's sample shifted by the fading offset (in place; qddd_d may be nullptr), then the
  // return's clock advanced by h [s]. Outside a return it leaves the sample as it is.
  void rejoin(double h, double* q_d, double* qd_d, double* qdd_d, double* qddd_d) noexcept;

  const GuidanceConfig& config() const noexcept { return config_; }

 private:
  GuidanceConfig config_;
  int n_;
  Eigen::VectorXd q_ref_, v_, offset_, offset_rate_;
  double rejoin_T_ = 0.0, rejoin_left_ = 0.0;
};

}  // namespace safereflex
