#include "safereflex/observers/momentum_residual.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "safereflex/dynamics/friction.hpp"

namespace safereflex {
namespace {

Status check_vector(const Eigen::Ref<const Eigen::VectorXd>& v, int n) {
  if (v.size() != n) return Status::wrong_size;
  if (!v.allFinite()) return Status::not_finite;
  return Status::ok;
}

bool good_step(double h) { return std::isfinite(h) && h > 0.0; }

}  // namespace

// ---- MomentumResidual ------------------------------------------------------------------------

MomentumResidual::MomentumResidual(std::shared_ptr<const RobotModel> model, const Eigen::VectorXd& K_I,
                                   TorqueMode mode)
    : dyn_(std::move(model)), K_I_(K_I), mode_(mode), terms_(dyn_.dof()) {
  const int n = dyn_.dof();
  if (K_I.size() != n)
    throw std::invalid_argument("K_I: expected " + std::to_string(n) + " gains, got " + std::to_string(K_I.size()));
  for (int i = 0; i < n; ++i)
    if (!(K_I[i] > 0.0) || !std::isfinite(K_I[i]))
      throw std::invalid_argument("K_I[" + std::to_string(i) + "] must be finite and > 0 [1/s], got " + std::to_string(K_I[i]));
  for (Eigen::VectorXd* v : {&r_, &b_, &b_prev_, &p_prev_, &q_prev_, &qd_prev_, &tau_prev_, &tau_f_, &dz_}) v->setZero(n);
}

Status MomentumResidual::terms_at(In q, In qd) {
  if (Status s = dyn_.observer_terms(q, qd, terms_); s != Status::ok) return s;
  // b = C^T qd - g - tau_f: the state-dependent part of pdot besides tau
  friction_torque(dyn_.model().friction(), qd, tau_f_);
  b_ = terms_.ct_qd - terms_.g - tau_f_;
  return Status::ok;
}

Status MomentumResidual::reset(In q, In qd, In tau) {
  if (Status s = check_vector(tau, dyn_.dof()); s != Status::ok) return s;
  if (Status s = terms_at(q, qd); s != Status::ok) return s;
  p_prev_ = terms_.p;
  b_prev_ = b_;
  q_prev_ = q, qd_prev_ = qd;
  tau_prev_ = tau;
  r_.setZero();
  started_ = true;
  return Status::ok;
}

Status MomentumResidual::update(double h, In q, In qd, In tau) {
  if (!started_) return Status::not_started;
  if (!good_step(h)) return Status::bad_time;
  if (Status s = check_vector(tau, dyn_.dof()); s != Status::ok) return s;
  if (Status s = terms_at(q, qd); s != Status::ok) return s;
  // dz = p_k+1 - p_k - int tau - int b, b by the trapezoid, tau held or by the trapezoid
  dz_ = terms_.p - p_prev_ - 0.5 * h * (b_prev_ + b_);
  if (mode_ == TorqueMode::held)
    dz_ -= h * tau;
  else
    dz_ -= 0.5 * h * (tau_prev_ + tau);
  // exact first-order step: r = e^{-K h} r + (1 - e^{-K h}) dz / h
  for (int i = 0; i < r_.size(); ++i) {
    const double one_minus_a = -std::expm1(-K_I_[i] * h);
    r_[i] += one_minus_a * (dz_[i] / h - r_[i]);
  }
  p_prev_ = terms_.p;
  b_prev_ = b_;
  q_prev_ = q, qd_prev_ = qd;
  tau_prev_ = tau;
  return Status::ok;
}

Status MomentumResidual::shift(In dr) noexcept {
  if (Status s = check_vector(dr, dyn_.dof()); s != Status::ok) return s;
  r_ += dr;
  return Status::ok;
}

Status MomentumResidual::set_payload(const Payload& load) noexcept {
  if (Status s = dyn_.set_payload(load); s != Status::ok) return s;
  if (!started_) return Status::ok;
  // the last sample's momentum and bias in the loaded model (a state that passed before: ok)
  if (Status s = terms_at(q_prev_, qd_prev_); s != Status::ok) return s;
  p_prev_ = terms_.p;
  b_prev_ = b_;
  return Status::ok;
}

// ---- EnergySignal ----------------------------------------------------------------------------

EnergySignal::EnergySignal(std::shared_ptr<const RobotModel> model, double k_D, TorqueMode mode)
    : dyn_(std::move(model)), k_D_(k_D), mode_(mode), terms_(dyn_.dof()) {
  if (!(k_D > 0.0) || !std::isfinite(k_D))
    throw std::invalid_argument("k_D must be finite and > 0 [1/s], got " + std::to_string(k_D));
  for (Eigen::VectorXd* v : {&q_prev_, &qd_prev_, &tau_prev_, &tau_f_}) v->setZero(dyn_.dof());
}

void EnergySignal::energy_of(const ObserverTerms& terms, In qd, double& E, double& friction_power) {
  friction_torque(dyn_.model().friction(), qd, tau_f_);
  E = terms.T + terms.U;
  friction_power = qd.dot(tau_f_);
}

Status EnergySignal::reset(In q, In qd, In tau) {
  if (Status s = dyn_.observer_terms(q, qd, terms_); s != Status::ok) return s;
  return reset(q, qd, tau, terms_);
}

Status EnergySignal::update(double h, In q, In qd, In tau) {
  if (Status s = dyn_.observer_terms(q, qd, terms_); s != Status::ok) return s;
  return update(h, q, qd, tau, terms_);
}

Status EnergySignal::reset(In q, In qd, In tau, const ObserverTerms& terms) {
  if (Status s = check_vector(tau, dyn_.dof()); s != Status::ok) return s;
  if (Status s = check_vector(q, dyn_.dof()); s != Status::ok) return s;
  if (Status s = check_vector(qd, dyn_.dof()); s != Status::ok) return s;
  energy_of(terms, qd, E_prev_, friction_power_prev_);
  q_prev_ = q, qd_prev_ = qd;
  tau_prev_ = tau;
  sigma_ = 0.0;
  started_ = true;
  return Status::ok;
}

Status EnergySignal::update(double h, In q, In qd, In tau, const ObserverTerms& terms) {
  if (!started_) return Status::not_started;
  if (!good_step(h)) return Status::bad_time;
  if (Status s = check_vector(tau, dyn_.dof()); s != Status::ok) return s;
  if (Status s = check_vector(q, dyn_.dof()); s != Status::ok) return s;
  if (Status s = check_vector(qd, dyn_.dof()); s != Status::ok) return s;
  double E = 0.0, friction_power = 0.0;
  energy_of(terms, qd, E, friction_power);
  // work of tau over the step: held, exactly tau_k . (q_k+1 - q_k); sampled, the trapezoid
  const double work = mode_ == TorqueMode::held ? tau.dot(q - q_prev_) : 0.5 * (tau_prev_ + tau).dot(q - q_prev_);
  // dz = E_k+1 - E_k - work + friction energy (trapezoid)
  const double dz = E - E_prev_ - work + 0.5 * h * (friction_power_prev_ + friction_power);
  sigma_ += -std::expm1(-k_D_ * h) * (dz / h - sigma_);
  E_prev_ = E;
  friction_power_prev_ = friction_power;
  q_prev_ = q, qd_prev_ = qd;
  tau_prev_ = tau;
  return Status::ok;
}

Status EnergySignal::set_payload(const Payload& load) noexcept {
  if (Status s = dyn_.set_payload(load); s != Status::ok) return s;
  if (!started_) return Status::ok;
  // the last sample's energy T + U in the loaded model (its friction power does not change)
  if (Status s = dyn_.observer_terms(q_prev_, qd_prev_, terms_); s != Status::ok) return s;
  E_prev_ = terms_.T + terms_.U;
  return Status::ok;
}

}  // namespace safereflex
