// The collision observers of the paper (Sect. III), streaming: one update per sample.
//
//   MomentumResidual r (13):  r(t) = K_I [ p(t) - p(0) - int_0^t (tau - tau_f + C^T qd - g + r) ds ]
//                              rdot = -K_I r + K_I tau_K                                     (14)
//   EnergySignal sigma (11):  sigma(t) = k_D [ E(t) - E(0) - int_0^t (qd^T (tau - tau_f) + sigma) ds ]
//                              sigmadot = -k_D sigma + k_D qd^T tau_K                         (12)
// tau_f is the model's joint friction (zero unless given), tau_K the unknown external torque.
//
// ---- Discrete time (both observers, per joint for r) ----------------------------------------
// Write z(t) = p(t) - p(0) - int (tau - tau_f + C^T qd - g) ds. Along the true motion
// zdot = tau_K exactly (6), and (13) is r = K (z - int r), i.e. r is the first-order low-pass
// K/(s + K) of zdot. Over one sample interval [t_k, t_k+1] of length h, with zdot taken constant
// at its interval mean dz/h (dz = z_k+1 - z_k), the exact solution of rdot = -K r + K zdot is
//
//     r_k+1 = e^{-K h} r_k + (1 - e^{-K h}) dz / h.
//
// The pole e^{-K h} is the exact image of s = -K: unit DC gain, time constant exactly 1/K, and
// stable for every K h > 0 (the textbook Euler form r += h K (dz/h - r) needs K h < 2 and is
// off by several per cent of the peak at K = 100, h = 1 ms). The only approximation left is in
// dz, and it is made as small as the data allow:
//  - p_k+1 - p_k: exact (sampled momenta).
//  - int tau: torque "held" (a controller's command, tau_k applied over [t_k, t_k+1)): exactly
//    tau_k h. Torque "sampled" (a measurement at t_k): trapezoid (tau_k + tau_k+1) h / 2.
//  - int (C^T qd - g - tau_f): smooth functions of the state, trapezoid, O(h^3) per step.
//  - energy: int qd^T tau with held torque is exactly tau_k^T (q_k+1 - q_k); sampled, the
//    trapezoid (tau_k + tau_k+1)^T (q_k+1 - q_k) / 2; friction power by the trapezoid.
// When tau_K is constant over each interval the discrete r equals the continuous r sampled,
// up to those trapezoids. Irregular intervals are fine: h is per step.
//
// Real-time: the constructor allocates; reset() and update() allocate nothing, throw nothing,
// do O(N) work and return a Status (wrong_size, not_finite, bad_time for h <= 0 or non-finite).
#pragma once

#include <Eigen/Core>
#include <memory>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

// How the torque argument of update() relates to the sample interval.
enum class TorqueMode {
  held,     // tau passed with sample k+1 is the command applied over [t_k, t_k+1)
  sampled,  // tau passed with sample k+1 was measured at t_k+1
};

class MomentumResidual {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;
  // K_I: (N,) positive gains [1/s]. Throws std::invalid_argument for a bad gain (not real-time).
  MomentumResidual(std::shared_ptr<const RobotModel> model, const Eigen::VectorXd& K_I,
                   TorqueMode mode = TorqueMode::held);

  // Start at a measured state: r = 0. tau: the torque at t_0 (used in sampled mode only; any
  // finite vector of size N in held mode).
  Status reset(In q, In qd, In tau);
  // One sample: h [s] since the previous one, the new state, and tau as set by the mode.
  Status update(double h, In q, In qd, In tau);

  const Eigen::VectorXd& r() const { return r_; }  // residual, estimate of tau_K [N m]
  const Eigen::VectorXd& K_I() const { return K_I_; }
  TorqueMode mode() const { return mode_; }
  // The load on the tip link from the next sample on (Dynamics::set_payload; real-time safe). The
  // load is taken to move with the tip from here: the last sample's momentum is re-evaluated
  // with it, so the switch itself puts no step into r (an impulse that set the load moving, a
  // grasp of a still object by a moving hand, is a real external torque and shows before it).
  Status set_payload(const Payload& load) noexcept;
  const Payload& payload() const { return dyn_.payload(); }
  // Add dr to r: the residual another model would have had (e.g. with a load Phi pi added:
  // residual_payload.hpp), before switching to it. Real-time safe; wrong_size / not_finite.
  Status shift(In dr) noexcept;
  Dynamics& dynamics() { return dyn_; }  // the workspace, e.g. to read the last observer terms
  const ObserverTerms& terms() const { return terms_; }  // at the last sample

 private:
  Status terms_at(In q, In qd);  // fills terms_ and b_ = C^T qd - g - tau_f

  Dynamics dyn_;
  Eigen::VectorXd K_I_;
  TorqueMode mode_;
  ObserverTerms terms_;
  Eigen::VectorXd r_, b_, b_prev_, p_prev_, q_prev_, qd_prev_, tau_prev_, tau_f_, dz_;
  bool started_ = false;
};

class EnergySignal {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;
  // k_D > 0 [1/s]. Throws std::invalid_argument otherwise (not real-time).
  EnergySignal(std::shared_ptr<const RobotModel> model, double k_D, TorqueMode mode = TorqueMode::held);

  Status reset(In q, In qd, In tau);
  Status update(double h, In q, In qd, In tau);
  // The same with the observer terms at (q, qd) already computed (e.g. MomentumResidual::terms()
  // of the same sample), which saves the dynamics pass. Real-time safe.
  Status reset(In q, In qd, In tau, const ObserverTerms& terms);
  Status update(double h, In q, In qd, In tau, const ObserverTerms& terms);

  double sigma() const { return sigma_; }  // [W], estimate of qd^T tau_K
  double k_D() const { return k_D_; }
  TorqueMode mode() const { return mode_; }
  // The load on the tip link from the next sample on (Dynamics::set_payload; real-time safe). The
  // load is taken to move with the tip from here: the last sample's energy is re-evaluated
  // with it, so the switch itself puts no step into sigma (an impulse that set the load moving, a
  // grasp of a still object by a moving hand, is a real external torque and shows before it).
  Status set_payload(const Payload& load) noexcept;

 private:
  void energy_of(const ObserverTerms& terms, In qd, double& E, double& friction_power);  // E = T + U, qd . tau_f

  Dynamics dyn_;
  double k_D_;
  TorqueMode mode_;
  ObserverTerms terms_;
  Eigen::VectorXd q_prev_, qd_prev_, tau_prev_, tau_f_;
  double E_prev_ = 0.0, friction_power_prev_ = 0.0, sigma_ = 0.0;
  bool started_ = false;
};

}  // namespace safereflex
