#include "safereflex/sim/rigid_plant.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "safereflex/dynamics/friction.hpp"
#include "safereflex/dynamics/singular.hpp"

namespace safereflex {

RigidPlant::RigidPlant(std::shared_ptr<const RobotModel> model, int substeps, std::shared_ptr<ContactSet> contacts)
    : dyn_(std::move(model)), substeps_(substeps), load_(dyn_.dof(), 2 * dyn_.dof(), std::move(contacts)),
      rk4_(load_.size()) {
  if (substeps < 1) throw std::invalid_argument("substeps = " + std::to_string(substeps) + ": expected >= 1");
  x_.setZero(load_.size());
  load_.reset(x_);
  for (Eigen::VectorXd* v : {&q_, &qd_, &tau_net_, &tau_ext_, &tau_f_}) v->setZero(dyn_.dof());
  split_state();
}

void RigidPlant::set_state(const Eigen::VectorXd& q, const Eigen::VectorXd& qd, double t) {
  const int n = dyn_.dof();
  if (q.size() != n || qd.size() != n)
    throw std::invalid_argument("set_state: expected q and qd of " + std::to_string(n) + " values, got " +
                                std::to_string(q.size()) + " and " + std::to_string(qd.size()));
  if (!q.allFinite() || !qd.allFinite()) throw std::invalid_argument("set_state: q and qd must be finite");
  x_.head(n) = q;
  x_.segment(n, n) = qd;
  load_.reset(x_);
  t_ = t;
  split_state();
}

void RigidPlant::derivative(double t, const Eigen::VectorXd& x, const Eigen::VectorXd& tau,
                            const ExternalTorque& tau_K, Eigen::VectorXd& xdot) {
  const int n = dyn_.dof();
  const auto q = x.head(n), qd = x.segment(n, n);
  // tau_ext(t, q, qd, y), and the contacts' ydot into xdot's tail
  if (!load_.at(t, x, tau_K, tau_ext_, xdot))
    throw std::runtime_error("RigidPlant: the contacts failed at t = " + std::to_string(t) + " s (state not finite?)");
  // tau_net = tau - tau_f(qd) + tau_ext
  friction_torque(dyn_.model().friction(), qd, tau_f_);
  tau_net_ = tau - tau_f_ + tau_ext_;
  if (const Status s = dyn_.forward_dynamics(q, qd, tau_net_, xdot.segment(n, n)); s != Status::ok)
    throw std::runtime_error("RigidPlant: forward dynamics failed at t = " + std::to_string(t) + " s: " +
                             (s == Status::singular ? kSingularMassMatrix : "state not finite"));
  xdot.head(n) = qd;
}

void RigidPlant::step(double h, const Eigen::VectorXd& tau, const ExternalTorque& tau_K) {
  const int n = dyn_.dof();
  if (!(std::isfinite(h) && h > 0.0))
    throw std::invalid_argument("step: h = " + std::to_string(h) + " s: expected finite and > 0");
  if (tau.size() != n) throw std::invalid_argument("step: tau has " + std::to_string(tau.size()) + " values");
  const auto xdot = [&](double t, const Eigen::VectorXd& x, Eigen::VectorXd& dx) { derivative(t, x, tau, tau_K, dx); };
  t_ = rk4_.steps(xdot, t_, h, substeps_, x_);
  if (!x_.allFinite())
    throw std::runtime_error("RigidPlant: the state stopped being finite at t = " + std::to_string(t_) + " s");
  split_state();
}

void RigidPlant::split_state() {
  const int n = dyn_.dof();
  q_ = x_.head(n);
  qd_ = x_.segment(n, n);
  y_ = x_.tail(x_.size() - 2 * n);
}

}  // namespace safereflex
