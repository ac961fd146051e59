// The momentum residual (momentum_residual.hpp) as a linear function of the model's parameters:
// what a model fitted to a no-contact log minimises (safereflex.fit_model, ../shared/PIPELINE.md §3).
//
//   theta = [ pi (10 N, inertial_parameters.hpp: per body m, m c, I about the body origin, body
//             frame) ; viscous (N) ; coulomb (N) ; offset (N) ]
// with the friction law of friction.hpp, tau_f = viscous qd + coulomb tanh(qd / s) + offset, for a
// fixed velocity_scale s. Every term of the discrete residual is linear in theta (Y_p, Y_h:
// Dynamics::observer_regressor; F = [diag(qd), diag(tanh(qd / s)), 1]):
//     dz = (Y_p,k+1 - Y_p,k) pi - h/2 (Y_h,k + Y_h,k+1) pi + h/2 (F_k + F_k+1) (viscous, coulomb, offset)
//          - int tau,
//     r_k+1 = e^{-K h} r_k + (1 - e^{-K h}) dz / h,
// so r_k = Phi_k theta - y_k, with Phi (N x 13 N) and y (N) run through the same recursion
// (y from int tau alone). For a model with parameters theta and this velocity_scale, r is
// MomentumResidual's r (same K_I, torque mode and steps) to rounding. No acceleration and no
// filter of the data appear: the fit sees the data as the observer does, and minimising
// sum_k |Phi_k theta - y_k|^2 minimises the residual the thresholds are set against.
//
// The constructor allocates (std::invalid_argument for a bad gain or scale); reset() and
// update() allocate nothing and throw nothing (O(N^2) regressor work plus O(N^2) for the
// recursion of Phi; Status wrong_size / not_finite / bad_time / not_started as the observer).
#pragma once

#include <Eigen/Core>
#include <memory>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/observers/momentum_residual.hpp"

namespace safereflex {

class ResidualRegressor {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;
  // K_I (N,) > 0 [1/s]; velocity_scale (N,) > 0 [rad/s], the tanh smoothing of the Coulomb column.
  ResidualRegressor(std::shared_ptr<const RobotModel> model, const Eigen::VectorXd& K_I, TorqueMode mode,
                    const Eigen::VectorXd& velocity_scale);

  int dof() const { return dyn_.dof(); }
  TorqueMode mode() const { return mode_; }
  int parameters() const { return 13 * dyn_.dof(); }
  // theta of a model: its inertial parameters and its friction's viscous, Coulomb and offset
  // (the model's own velocity_scale is not part of theta). Not real-time.
  static Eigen::VectorXd parameters_of(const RobotModel& model);

  Status reset(In q, In qd, In tau);  // Phi = 0, y = 0 (the observer's r = 0)
  Status update(double h, In q, In qd, In tau);
  const Eigen::MatrixXd& Phi() const { return Phi_; }  // N x parameters()
  const Eigen::VectorXd& y() const { return y_; }      // N [N m]

 private:
  Status rows_at(In q, In qd);  // A_ = [Y_p 0], B_ = [-Y_h F] at this sample, written in place

  Dynamics dyn_;
  Eigen::VectorXd K_I_, scale_;
  TorqueMode mode_;
  Eigen::MatrixXd A_, B_, A_prev_, B_prev_, Phi_;
  Eigen::VectorXd y_, tau_prev_;
  bool started_ = false;
};

}  // namespace safereflex
