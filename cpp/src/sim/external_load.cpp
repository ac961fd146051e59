#include "safereflex/sim/external_load.hpp"

#include <stdexcept>
#include <string>

namespace safereflex {

ExternalLoad::ExternalLoad(int dof, int arm_size, std::shared_ptr<ContactSet> contacts)
    : n_(dof), arm_(arm_size), contacts_(std::move(contacts)) {
  if (dof < 1 || arm_size < 2 * dof)
    throw std::invalid_argument("ExternalLoad: arm state of " + std::to_string(arm_size) + " values for " +
                                std::to_string(dof) + " joints: expected at least (q, qd)");
  if (contacts_ && contacts_->dof() != dof)
    throw std::invalid_argument("contacts: set up for a model of " + std::to_string(contacts_->dof()) +
                                " joints, the plant has " + std::to_string(dof));
  q_.setZero(n_);
  qd_.setZero(n_);
  tau_c_.setZero(n_);
}

void ExternalLoad::reset(Eigen::VectorXd& x) const noexcept {
  if (contacts_) x.tail(contacts_->state_size()) = contacts_->initial_state();
}

bool ExternalLoad::at(double t, const Eigen::VectorXd& x, const ExternalTorque& tau_K, Eigen::VectorXd& tau_ext,
                      Eigen::VectorXd& xdot) {
  q_ = x.head(n_);
  qd_ = x.segment(n_, n_);
  tau_ext.setZero();
  // a stateless external torque tau_K(t, q, qd)
  if (tau_K) tau_K(t, q_, qd_, tau_ext);
  // the contacts: sum_i J_v,i^T F_i(t, q, qd, y) and ydot
  if (contacts_ && contacts_->size() > 0) {
    const int m = contacts_->state_size();
    if (contacts_->rates(t, q_, qd_, x.tail(m), tau_c_, xdot.tail(m)) != Status::ok) return false;
    tau_ext += tau_c_;
  }
  return true;
}

}  // namespace safereflex
