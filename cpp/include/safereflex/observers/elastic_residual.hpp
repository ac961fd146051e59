// The momentum residual of an arm with elastic joints (paper Sect. IV, (22)), from what the
// DLR-III measures: motor positions theta (through the gear, link side) and joint torques tau_J.
//
//   link side (20):  M(q) qdd + C(q,qd) qd + g(q) = tau_J + D K^-1 tau_J_dot + tau_K
//   r_EJ (22):       r = K_I [ p - p(0) - int (tau_J + D K^-1 tau_J_dot + C^T qd - g + r) ds ]
//                    rdot = -K_I r + K_I tau_K
//
// ---- Measurement ----------------------------------------------------------------------------
// q = theta - K^-1 tau_J (8), sampled. qd comes from the centred differentiator
// (centred_derivative.hpp) of q, or, when theta_dot is measured, qd = theta_dot - K^-1 tau_J_dot
// with tau_J_dot from the same differentiator. The differentiator's value is m = (w - 1)/2
// samples old, so the residual runs on the centre sample: every quantity (p, C^T qd, g, tau_J)
// is taken at that same instant, which keeps the discrete balance consistent, and the output
// lags the input by m samples (w = 3: one sample, as the paper's 1 ms detection delay).
// tau_J_dot itself is never needed inside the integral: int D K^-1 tau_J_dot ds = D K^-1
// (tau_J(t) - tau_J(0)), exactly, from the measured torques.
//
// ---- Discrete time --------------------------------------------------------------------------
// As for the rigid residual (momentum_residual.hpp): per interval h between centre samples,
//   dz = p_c - p_c' - h/2 (tau_J,c + tau_J,c') - D K^-1 (tau_J,c - tau_J,c') - h/2 (b_c + b_c'),
//   b = C^T qd - g,    r <- e^{-K h} r + (1 - e^{-K h}) dz / h
// (c' the previous centre sample): the measured torque by the trapezoid, the spring's damping
// term exactly, the exact first-order step. The error left is the differentiator's O(h^2) on qd.
//
// Real-time: the constructor allocates (and throws std::invalid_argument for a model without
// drive parameters or bad gains); reset() and update() allocate nothing, throw nothing, do O(N)
// work, and return a Status (wrong_size, not_finite, bad_time, not_started).
#pragma once

#include <Eigen/Core>
#include <memory>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/observers/centred_derivative.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

class ElasticResidual {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;

  // K_I: (N,) gains [1/s]; window: the differentiator's (odd, 3..15).
  ElasticResidual(std::shared_ptr<const RobotModel> model, const Eigen::VectorXd& K_I, int window = 3);

  // Start at a measured sample: theta [rad], tau_J [N m]; r = 0 until the window has filled.
  Status reset(In theta, In tau_J);
  Status reset(In theta, In tau_J, In theta_dot);
  // One sample, h [s] after the previous one; with theta_dot [rad/s] exactly when reset had it
  // (wrong_size otherwise).
  Status update(double h, In theta, In tau_J);
  Status update(double h, In theta, In tau_J, In theta_dot);

  const Eigen::VectorXd& r() const { return r_; }            // estimate of tau_K, lag() old [N m]
  double lag() const { return lag_; }                         // age of r() at the last sample [s]
  const Eigen::VectorXd& q() const { return q_c_; }           // link position at the centre sample [rad]
  const Eigen::VectorXd& qd() const { return qd_c_; }         // link velocity at the centre sample [rad/s]
  const Eigen::VectorXd& tau_J_dot() const { return tau_J_dot_c_; }  // [N m/s] at the centre
  const ObserverTerms& terms() const { return terms_; }       // {p, C^T qd, g, T, U} at the centre
  const Eigen::VectorXd& K_I() const { return K_I_; }
  int window() const { return diff_.window(); }
  // The load on the tip link from the next sample on (Dynamics::set_payload; real-time safe). The
  // load is taken to move with the tip from here: the last sample's momentum (at the centre sample) is re-evaluated
  // with it, so the switch itself puts no step into r (an impulse that set the load moving, a
  // grasp of a still object by a moving hand, is a real external torque and shows before it).
  Status set_payload(const Payload& load) noexcept;
  const Payload& payload() const { return dyn_.payload(); }
  Status shift(In dr) noexcept;  // add dr to r (MomentumResidual::shift)
  bool stepped() const { return stepped_; }  // r stepped at the last sample (a centre sample after the first)
  double step() const { return step_; }      // that step's interval between centre samples [s]

 private:
  Status start(In theta, In tau_J, const In* theta_dot);
  Status sample(double t, In theta, In tau_J, const In* theta_dot);  // push, and step at each centre
  Status step_at_centre();

  Dynamics dyn_;
  Eigen::VectorXd K_I_, K_inv_, D_;
  CentredDerivative diff_;        // channels: theta (n), tau_J (n)
  Eigen::VectorXd x_, x_c_, xdot_c_, theta_dot_buf_;
  CentredDerivative theta_dot_delay_;  // delays a measured theta_dot to the centre sample
  Eigen::VectorXd q_c_, qd_c_, tau_J_c_, tau_J_dot_c_;
  ObserverTerms terms_;
  Eigen::VectorXd r_, b_prev_, p_prev_, tau_J_prev_, dz_;
  double t_ = 0.0, t_c_prev_ = 0.0, lag_ = 0.0, step_ = 0.0;
  bool started_ = false, have_centre_ = false, with_theta_dot_ = false, stepped_ = false;
};

}  // namespace safereflex
