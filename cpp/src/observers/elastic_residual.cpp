#include "safereflex/observers/elastic_residual.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {
namespace {

Status check(const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::Index n) {
  if (v.size() != n) return Status::wrong_size;
  if (!v.allFinite()) return Status::not_finite;
  return Status::ok;
}

const RobotModel& with_drive(const std::shared_ptr<const RobotModel>& m) {
  if (!m->has_drive())
    throw std::invalid_argument("model '" + m->name() +
                                "' has no drive parameters (K, D): the elastic residual needs them; load a drive file "
                                "(RobotModel::with_drive_file, docs/drive-parameters.md)");
  return *m;
}

}  // namespace

ElasticResidual::ElasticResidual(std::shared_ptr<const RobotModel> model, const Eigen::VectorXd& K_I, int window)
    : dyn_(model),
      K_I_(K_I),
      K_inv_(with_drive(model).drive().K.cwiseInverse()),
      D_(model->drive().D),
      diff_(2 * model->dof(), window),
      theta_dot_delay_(model->dof(), window),
      terms_(model->dof()) {
  const int n = dyn_.dof();
  detail::check_vector("K_I", K_I, n, detail::Bound::positive, "[1/s]");
  x_.setZero(2 * n);
  x_c_.setZero(2 * n);
  xdot_c_.setZero(2 * n);
  theta_dot_buf_.setZero(n);
  for (Eigen::VectorXd* v : {&q_c_, &qd_c_, &tau_J_c_, &tau_J_dot_c_, &r_, &b_prev_, &p_prev_, &tau_J_prev_, &dz_})
    v->setZero(n);
}

Status ElasticResidual::start(In theta, In tau_J, const In* theta_dot) {
  const Eigen::Index n = K_inv_.size();
  if (Status s = check(theta, n); s != Status::ok) return s;
  if (Status s = check(tau_J, n); s != Status::ok) return s;
  if (theta_dot)
    if (Status s = check(*theta_dot, n); s != Status::ok) return s;
  diff_.reset();
  theta_dot_delay_.reset();
  r_.setZero();
  started_ = true;
  have_centre_ = false;
  with_theta_dot_ = theta_dot != nullptr;
  return sample(0.0, theta, tau_J, theta_dot);
}

Status ElasticResidual::reset(In theta, In tau_J) { return start(theta, tau_J, nullptr); }
Status ElasticResidual::reset(In theta, In tau_J, In theta_dot) { return start(theta, tau_J, &theta_dot); }

Status ElasticResidual::update(double h, In theta, In tau_J) {
  if (!started_) return Status::not_started;
  if (!(std::isfinite(h) && h > 0.0)) return Status::bad_time;
  if (with_theta_dot_) return Status::wrong_size;  // started with theta_dot: give it every sample
  return sample(t_ + h, theta, tau_J, nullptr);
}

Status ElasticResidual::update(double h, In theta, In tau_J, In theta_dot) {
  if (!started_) return Status::not_started;
  if (!(std::isfinite(h) && h > 0.0)) return Status::bad_time;
  if (!with_theta_dot_) return Status::wrong_size;  // started without theta_dot
  return sample(t_ + h, theta, tau_J, &theta_dot);
}

Status ElasticResidual::sample(double t, In theta, In tau_J, const In* theta_dot) {
  const Eigen::Index n = K_inv_.size();
  if (Status s = check(theta, n); s != Status::ok) return s;
  if (Status s = check(tau_J, n); s != Status::ok) return s;
  if (theta_dot)
    if (Status s = check(*theta_dot, n); s != Status::ok) return s;
  t_ = t;
  stepped_ = false;
  x_.head(n) = theta;
  x_.tail(n) = tau_J;
  bool full = diff_.push(t, x_);
  if (theta_dot) full = theta_dot_delay_.push(t, *theta_dot) && full;
  lag_ = t - diff_.centre_time();
  return full ? step_at_centre() : Status::ok;
}

Status ElasticResidual::step_at_centre() {
  const Eigen::Index n = K_inv_.size();
  diff_.centre(x_c_, xdot_c_);
  // measurement at the centre: q = theta - K^-1 tau_J, qd = d/dt of it (or theta_dot - K^-1 tau_J_dot)
  tau_J_c_ = x_c_.tail(n);
  tau_J_dot_c_ = xdot_c_.tail(n);
  q_c_ = x_c_.head(n) - K_inv_.cwiseProduct(tau_J_c_);
  if (with_theta_dot_) {
    theta_dot_delay_.centre(theta_dot_buf_, dz_);  // dz_ as scratch for the unused slope
    qd_c_ = theta_dot_buf_ - K_inv_.cwiseProduct(tau_J_dot_c_);
  } else {
    qd_c_ = xdot_c_.head(n) - K_inv_.cwiseProduct(tau_J_dot_c_);
  }
  if (Status s = dyn_.observer_terms(q_c_, qd_c_, terms_); s != Status::ok) return s;
  const double t_c = diff_.centre_time();
  if (have_centre_) {
    const double h = t_c - t_c_prev_;
    // dz = dp - int tau_J (trapezoid) - D K^-1 d tau_J (exact) - int (C^T qd - g) (trapezoid)
    dz_ = terms_.p - p_prev_ - 0.5 * h * (tau_J_c_ + tau_J_prev_) - D_.cwiseProduct(K_inv_).cwiseProduct(tau_J_c_ - tau_J_prev_) -
          0.5 * h * (terms_.ct_qd - terms_.g + b_prev_);
    // exact first-order step: r = e^{-K h} r + (1 - e^{-K h}) dz / h
    for (Eigen::Index i = 0; i < n; ++i) r_[i] += -std::expm1(-K_I_[i] * h) * (dz_[i] / h - r_[i]);
    stepped_ = true, step_ = h;
  }
  p_prev_ = terms_.p;
  b_prev_ = terms_.ct_qd - terms_.g;
  tau_J_prev_ = tau_J_c_;
  t_c_prev_ = t_c;
  have_centre_ = true;
  return Status::ok;
}

Status ElasticResidual::shift(In dr) noexcept {
  if (Status s = check(dr, r_.size()); s != Status::ok) return s;
  r_ += dr;
  return Status::ok;
}

Status ElasticResidual::set_payload(const Payload& load) noexcept {
  if (Status s = dyn_.set_payload(load); s != Status::ok) return s;
  if (!have_centre_) return Status::ok;
  // the last centre sample's momentum and bias in the loaded model
  if (Status s = dyn_.observer_terms(q_c_, qd_c_, terms_); s != Status::ok) return s;
  p_prev_ = terms_.p;
  b_prev_ = terms_.ct_qd - terms_.g;
  return Status::ok;
}

}  // namespace safereflex
