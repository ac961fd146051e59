#include "safereflex/observers/residual_regressor.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "safereflex/model/inertial_parameters.hpp"

namespace safereflex {

ResidualRegressor::ResidualRegressor(std::shared_ptr<const RobotModel> model, const Eigen::VectorXd& K_I,
                                     TorqueMode mode, const Eigen::VectorXd& velocity_scale)
    : dyn_(std::move(model)), K_I_(K_I), scale_(velocity_scale), mode_(mode) {
  const int n = dyn_.dof(), p = parameters();
  auto check = [n](const Eigen::VectorXd& v, const char* what, const char* unit) {
    if (v.size() != n)
      throw std::invalid_argument(std::string(what) + ": expected " + std::to_string(n) + " values, got " +
                                  std::to_string(v.size()));
    for (int i = 0; i < n; ++i)
      if (!(v[i] > 0.0) || !std::isfinite(v[i]))
        throw std::invalid_argument(std::string(what) + "[" + std::to_string(i) + "] must be finite and > 0 " +
                                    unit + ", got " + std::to_string(v[i]));
  };
  check(K_I, "K_I", "[1/s]");
  check(velocity_scale, "velocity_scale", "[rad/s]");
  for (Eigen::MatrixXd* m : {&A_, &B_, &A_prev_, &B_prev_, &Phi_}) m->setZero(n, p);
  y_.setZero(n);
  tau_prev_.setZero(n);
}

Eigen::VectorXd ResidualRegressor::parameters_of(const RobotModel& model) {
  const int n = model.dof();
  const FrictionParameters& f = model.friction();
  Eigen::VectorXd theta(13 * n);
  theta << inertial_parameters(model), f.viscous, f.coulomb,
      f.offset.size() == n ? f.offset : Eigen::VectorXd::Zero(n);
  return theta;
}

Status ResidualRegressor::rows_at(In q, In qd) {
  const int n = dyn_.dof();
  if (Status s = dyn_.observer_regressor(q, qd, A_.leftCols(10 * n), B_.leftCols(10 * n)); s != Status::ok) return s;
  B_.leftCols(10 * n) *= -1.0;
  for (int i = 0; i < n; ++i) {
    B_(i, 10 * n + i) = qd[i];
    B_(i, 11 * n + i) = std::tanh(qd[i] / scale_[i]);
    B_(i, 12 * n + i) = 1.0;
  }
  return Status::ok;
}

Status ResidualRegressor::reset(In q, In qd, In tau) {
  if (tau.size() != dyn_.dof()) return Status::wrong_size;
  if (!tau.allFinite()) return Status::not_finite;
  if (Status s = rows_at(q, qd); s != Status::ok) return s;
  A_prev_ = A_;
  B_prev_ = B_;
  tau_prev_ = tau;
  Phi_.setZero();
  y_.setZero();
  started_ = true;
  return Status::ok;
}

Status ResidualRegressor::update(double h, In q, In qd, In tau) {
  if (!started_) return Status::not_started;
  if (!(std::isfinite(h) && h > 0.0)) return Status::bad_time;
  if (tau.size() != dyn_.dof()) return Status::wrong_size;
  if (!tau.allFinite()) return Status::not_finite;
  if (Status s = rows_at(q, qd); s != Status::ok) return s;
  // MomentumResidual::update, term by term: dz = dA theta + h/2 (B_k + B_k+1) theta - int tau
  for (int i = 0; i < dyn_.dof(); ++i) {
    const double one_minus_a = -std::expm1(-K_I_[i] * h);
    const double int_tau = mode_ == TorqueMode::held ? h * tau[i] : 0.5 * h * (tau_prev_[i] + tau[i]);
    Phi_.row(i) += one_minus_a * ((A_.row(i) - A_prev_.row(i) + 0.5 * h * (B_prev_.row(i) + B_.row(i))) / h -
                                  Phi_.row(i));
    y_[i] += one_minus_a * (int_tau / h - y_[i]);
  }
  A_prev_.swap(A_);
  B_prev_.swap(B_);
  tau_prev_ = tau;
  return Status::ok;
}

}  // namespace safereflex
