// Gravity compensation for elastic joints (paper Sect. IV, SPEC §2): g_bar(theta).
//
// With elastic joints the motor position theta (through the gear, link side) does not fix the
// link position q. At rest the spring carries gravity, tau_J = K (theta - q) = g(q), so the
// static link position for a motor position theta is the q_bar that solves
//
//     K (theta - q_bar) = g(q_bar),        g_bar(theta) = g(q_bar) = K (theta - q_bar),
//
// the joint torque that holds the arm still at motor position theta; strategies 2-4 use it as
// tau_J,d. K is the diagonal joint stiffness of the model's drive parameters (model.drive().K).
//
// ---- Method: the fixed point on the spring deflection -----------------------------------------
// Write delta = theta - q_bar (the spring deflection). Then delta solves delta = F(delta) with
//
//     F(delta) = K^-1 g(theta - delta),      dF/ddelta = -K^-1 G(q),   G = dg/dq (symmetric).
//
// F is a contraction, and the iteration converges from any start to the unique solution, when
//
//     rho = sup_q || K^-1 G(q) || < 1        (e.g. max_i sum_j |G_ij| / K_i, or, sharper,
//                                             the spectral radius of K^-1/2 G K^-1/2),
//
// i.e. when the springs are stiffer than gravity's torque gradient. Error and residual then
// shrink by about rho per iteration; the residual r = K delta - g obeys r_k+1 ~ -G K^-1 r_k, so it
// shrinks by ||G K^-1||_inf = max_i sum_j |G_ij| / K_j. For the built-in lwr3 (K = 15e3 / 10e3
// N m/rad) that is at most 4.1e-3 over its workspace (spectral radius 3.4e-3; measured in
// tests/cpp/test_elastic_gravity.cpp), so 5-6 passes take the residual from ~50 N m to 1e-12
// relative. A soft spring (rho >= 1) makes the iteration wander or cycle instead of converging.
// Iterating on delta rather than on q_bar keeps the residual K delta - g exact to rounding in
// g (floor measured on the built-ins: 1.4e-14 N m, 4e-16 relative), whereas K (theta - q_bar)
// loses ~K ulp(theta) ~ 5e-12 N m (|theta| ~ 3 rad) to the subtraction, more than a 1e-12 test
// allows. So K (theta - q_bar) - g(q_bar) recomputed from the outputs can exceed residual() by
// ~3e-12 N m (measured).
//
// Per iteration k (one gravity pass each):
//     q_k = theta - delta_k;   g_k = g(q_k);   r_k = K delta_k - g_k
//     stop (ok) if ||r_k||_inf <= tolerance * max(1 N m, ||g_k||_inf);  else delta_k+1 = K^-1 g_k.
// The tolerance is thus relative to the largest gravity torque, and absolute (tolerance * 1 N m)
// where gravity is below 1 N m (an arm pointing up: a purely relative test could never pass
// there). The default 1e-12 sits two decades or more above the rounding floor.
//
// Start: delta_0 = 0 (q_0 = theta), or with warm_start the deflection of the previous converged
// solve. Between ticks theta moves by dtheta, so the warm start's residual is ~ G dtheta instead
// of ~ g: on the lwr3 at 1 kHz near full speed that is ~0.1 N m instead of ~50 N m, about one
// pass saved. Measured there (test WarmStartAlongATrajectory): 5.2 passes per tick warm against
// 6.0 cold at the default tolerance, 4.0 / 5.0 at 1e-9, 2.9 / 4.0 at 1e-6; the same theta again
// costs one confirming pass. The per-tick cost is set mostly by the tolerance, not the start.
// A warm start makes the result depend (to within the tolerance) on the previous call; call
// reset() to forget it. A solve that does not converge drops it; one rejected for bad input
// keeps it.
//
// Bounded work: at most options.max_iterations gravity passes. If the tolerance is not met
// within them, solve() returns Status::not_converged and the outputs hold the last iterate,
// q_bar = q_k, g_bar = g(q_k) (a consistent pair, finite since g is bounded for finite theta), with
// residual() = ||r_k||_inf telling the caller how far it is from equilibrium; a controller may
// still use it for one tick, but should treat a persistent not_converged as a fault (a spring
// too soft for the model: rho >= 1).
//
// Sizes and units: theta, q_bar [rad or m], g_bar [N m or N], each model.dof() entries.
// Real-time: the constructor allocates and may throw; solve() and the accessors allocate
// nothing, throw nothing, take no lock, and do at most max_iterations O(N) gravity passes.
#pragma once

#include <Eigen/Core>
#include <memory>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

struct ElasticGravityOptions {
  // Most gravity passes per solve, >= 1. Worst cold start over the workspace (measured, at the
  // default tolerance): lwr3 6, planar_2r 7, elbow_3r 6; 16 leaves more than 2x, enough for a
  // contraction ratio up to ~0.15 from a cold start.
  int max_iterations = 16;
  // Convergence: ||K (theta - q_bar) - g(q_bar)||_inf <= tolerance * max(1 N m, ||g(q_bar)||_inf).
  // Finite and > 0 [-].
  double tolerance = 1e-12;
  // Start from the previous converged deflection instead of q_bar = theta.
  bool warm_start = true;
};

class ElasticGravity {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;
  using Out = Eigen::Ref<Eigen::VectorXd>;
  using Options = ElasticGravityOptions;

  // Not real-time: allocates. Throws std::invalid_argument for a null model, a model without
  // drive parameters (load them with a drive file: RobotModel::with_drive_file), or bad options,
  // naming the value.
  explicit ElasticGravity(std::shared_ptr<const RobotModel> model, const Options& options = {});

  // q_bar and g_bar = g(q_bar) for motor position theta (see above). Real-time safe.
  // Status: ok; not_converged (outputs = last iterate); wrong_size (theta, q_bar or g_bar not of
  // size dof()) or not_finite (theta): outputs and warm start untouched.
  Status solve(In theta, Out q_bar, Out g_bar);
  // Forget the warm start: the next solve starts at q_bar = theta. Real-time safe.
  void reset();

  // --- accessors (real-time safe) ---
  // Gravity passes of the last solve; 0 after wrong_size / not_finite.
  int iterations() const { return iterations_; }
  // ||K (theta - q_bar) - g(q_bar)||_inf of the last solve's output [N m]; NaN after bad input.
  double residual() const { return residual_; }
  const Options& options() const { return options_; }
  const Eigen::VectorXd& K() const { return K_; }  // joint stiffness [N m/rad]
  const RobotModel& model() const { return dyn_.model(); }
  int dof() const { return dyn_.dof(); }
  Status set_payload(const Payload& load) noexcept { return dyn_.set_payload(load); }  // Dynamics::set_payload

 private:
  Dynamics dyn_;
  Options options_;
  Eigen::VectorXd K_, delta_, q_, g_, r_;
  bool warm_ = false;  // delta_ holds a converged deflection
  int iterations_ = 0;
  double residual_ = 0.0;  // before any solve
};

}  // namespace safereflex
