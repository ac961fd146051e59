// A minimal rigid-arm plant for closed-loop tests, examples and the rigid simulator
// (sim/simulation.hpp): it integrates (1) with joint friction and an external joint torque,
//
//     M(q) qdd + C(q,qd) qd + g(q) = tau - tau_f(qd) + tau_ext(t, q, qd, y),
//
// by classical Runge-Kutta (RK4, sim/rk4.hpp) on `substeps` equal sub-steps of each control
// period, with the command tau held over the period (a zero-order hold, as a drive applies it).
// tau_f is the model's friction (dynamics/friction.hpp). tau_ext is asked for at every RK stage
// (sim/external_load.hpp): an optional callback tau_K(t, q, qd) plus the plant's contacts,
// whose own states y (a human arm's position and velocity) are integrated with the arm as one
// RK4 system, x = (q, qd, y), so a contact that depends on the state is integrated to 4th
// order too.
// Not real-time code (the external-torque callback is a std::function; step() throws).
#pragma once

#include <Eigen/Core>
#include <memory>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/sim/external_load.hpp"
#include "safereflex/sim/rk4.hpp"

namespace safereflex {

class RigidPlant {
 public:
  using ExternalTorque = safereflex::ExternalTorque;

  // contacts (optional): the contacts on this arm (a ContactSet of the same model's joints);
  // their states join the plant's. Throws std::invalid_argument for substeps < 1 or contacts
  // for another number of joints.
  explicit RigidPlant(std::shared_ptr<const RobotModel> model, int substeps = 8,
                      std::shared_ptr<ContactSet> contacts = nullptr);

  // Set the state (the contacts back at their initial states); throws std::invalid_argument for
  // a wrong size or a non-finite value.
  void set_state(const Eigen::VectorXd& q, const Eigen::VectorXd& qd, double t = 0.0);
  // Advance by h [s] with tau [N m] held; throws std::invalid_argument for a bad h or tau,
  // std::runtime_error if the state stops being finite.
  void step(double h, const Eigen::VectorXd& tau, const ExternalTorque& tau_K = {});

  const Eigen::VectorXd& q() const { return q_; }
  const Eigen::VectorXd& qd() const { return qd_; }
  // The contacts' states y (ContactSet::state_size() values; empty without contacts).
  const Eigen::VectorXd& contact_state() const { return y_; }
  ContactSet* contacts() const { return load_.contacts(); }
  double t() const { return t_; }
  int substeps() const { return substeps_; }
  Dynamics& dynamics() { return dyn_; }

 private:
  // xdot = (qd, qdd, ydot) at (t, x) under the held tau
  void derivative(double t, const Eigen::VectorXd& x, const Eigen::VectorXd& tau, const ExternalTorque& tau_K,
                  Eigen::VectorXd& xdot);
  void split_state();  // x_ -> q_, qd_, y_

  Dynamics dyn_;
  int substeps_;
  ExternalLoad load_;
  Rk4 rk4_;
  Eigen::VectorXd x_;                      // (q, qd, y), the integrated state
  Eigen::VectorXd q_, qd_, y_;             // its parts, for the accessors
  Eigen::VectorXd tau_net_, tau_ext_, tau_f_;
  double t_ = 0.0;
};

}  // namespace safereflex
