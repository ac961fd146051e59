// The elastic-joint arm plant (paper Sect. IV, (7), (8), (20), (21)) for closed-loop tests and
// examples. Link positions q, motor positions theta (through the gear, link-side units), K, B, D
// diagonal from model.drive():
//
//     M(q) qdd + C(q,qd) qd + g(q) = tau_J + D K^-1 tau_J_dot + tau_K(t, q, qd)     (7), (20)
//     B thetadd + tau_J + D K^-1 tau_J_dot = tau - tau_f(thetad)                     (7), (21)
//     tau_J = K (theta - q),   D K^-1 tau_J_dot = D (thetad - qd)                      (8)
//
// tau_f is the model's friction (dynamics/friction.hpp) acting on the motor velocity thetad:
// drive friction, as identified from motor torques (lwr3.drive.toml). State x = (q, qd,
// theta, thetad, y), integrated by classical RK4 (sim/rk4.hpp) on `substeps` equal sub-steps of
// each step, with the motor torque tau held over the step; tau_K is asked for at every stage
// (sim/external_load.hpp: an optional callback plus the plant's contacts, whose own states y
// are integrated with the arm as one RK4 system).
//
// Energy and its balance (what the tests check):
//     E = T(q,qd) + U(q) + 1/2 (theta-q)^T K (theta-q) + 1/2 thetad^T B thetad         [J]
//     dE/dt = -(thetad-qd)^T D (thetad-qd) - thetad^T tau_f + thetad^T tau + qd^T tau_K  [W]
//
// Sub-step rule. The joint springs make the system stiff: lwr3's fastest two-mass mode (joint 7,
// K = 1e4 N m/rad, B = 0.399 kg m^2, M_77 = 5e-4 kg m^2) is near 700 Hz. RK4 is stable for
// w dt < 2.8 but accurate only well below; choose dt = h / substeps <= 0.2 / w_max, which
// substeps_for() does. w_max(q) is the highest natural frequency of the undamped chain
// linearised at posture q, from the generalised eigenproblem
//     [K -K; -K K] v = w^2 diag(M(q), B) v
// (gravity's stiffness dg/dq and the velocity terms are left out: they are orders of magnitude
// softer than K). substeps_for() takes the largest w_max over q = 0 and 32 fixed postures
// spread over the joint limits (each joint in [-pi, pi] where unlimited), since M(q), hence
// w_max, changes with posture. lwr3: w_max runs from 4.38e3 rad/s (697 Hz, joint 7's two-mass
// mode) to 4.64e3 rad/s (739 Hz) at q = 0, where the axes of joints 5 and 7 line up; no posture
// of 2000 random ones exceeded q = 0's. That gives 8 sub-steps at h = 333 us and 24 at 1 ms.
//
// Not real-time code (the external-torque callback is a std::function; step() throws).
#pragma once

#include <Eigen/Core>
#include <memory>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/sim/external_load.hpp"
#include "safereflex/sim/rk4.hpp"

namespace safereflex {

class ElasticPlant {
 public:
  // tau_K(t [s], q, qd, tau_K out (N,) [N m]) on the link side; empty means no external torque.
  using ExternalTorque = safereflex::ExternalTorque;

  // contacts (optional): the contacts on this arm (a ContactSet of the same model's joints);
  // their states join the plant's. Throws std::invalid_argument for substeps < 1, contacts for
  // another number of joints, or a model without drive parameters (load them from a drive
  // file: RobotModel::with_drive_file, or from_urdf(..., drive_file)).
  ElasticPlant(std::shared_ptr<const RobotModel> model, int substeps, std::shared_ptr<ContactSet> contacts = nullptr);

  // Highest natural frequency [rad/s] of the linearised undamped chain at posture q (N,)
  // (see the header comment); throws std::invalid_argument for a model without drive
  // parameters or a q of the wrong size or not finite.
  static double omega_max(const RobotModel& model, const Eigen::VectorXd& q);
  // The sub-steps that make h / substeps <= omega_dt / w_max, w_max the largest omega_max over
  // q = 0 and fixed postures over the joint limits. Throws std::invalid_argument for h or
  // omega_dt not finite and > 0, or a model without drive parameters.
  static int substeps_for(const RobotModel& model, double h, double omega_dt = 0.2);

  // Set the state: link q [rad], qd [rad/s], motor theta [rad], theta_dot [rad/s] (link side),
  // time t [s]; the contacts back at their initial states. Throws std::invalid_argument for a wrong size or a non-finite value.
  void set_state(const Eigen::VectorXd& q, const Eigen::VectorXd& qd, const Eigen::VectorXd& theta,
                 const Eigen::VectorXd& theta_dot, double t = 0.0);
  // At rest at link position q: qd = thetad = 0 and theta = q + K^-1 g(q), so tau_J = g(q).
  // Nothing moves while the motor torque tau = tau_J() = g(q) is applied (and tau_K = 0).
  void set_static(const Eigen::VectorXd& q, double t = 0.0);
  // Advance by h [s] with the motor torque tau [N m] held. Throws std::invalid_argument for h
  // not finite and > 0 or tau of the wrong size or not finite, std::runtime_error if the
  // state stops being finite.
  void step(double h, const Eigen::VectorXd& tau, const ExternalTorque& tau_K = {});

  const Eigen::VectorXd& q() const { return q_; }                  // link position [rad]
  const Eigen::VectorXd& qd() const { return qd_; }                // link velocity [rad/s]
  const Eigen::VectorXd& theta() const { return theta_; }          // motor position [rad]
  const Eigen::VectorXd& theta_dot() const { return theta_dot_; }  // motor velocity [rad/s]
  const Eigen::VectorXd& tau_J() const { return tau_J_; }          // K (theta - q) [N m]
  // The contacts' states y (ContactSet::state_size() values; empty without contacts).
  const Eigen::VectorXd& contact_state() const { return y_; }
  ContactSet* contacts() const { return load_.contacts(); }
  double t() const { return t_; }                                  // [s]
  int substeps() const { return substeps_; }
  // E = T + U + 1/2 (theta-q)^T K (theta-q) + 1/2 thetad^T B thetad [J]
  double energy();
  Dynamics& dynamics() { return dyn_; }

 private:
  // xdot = (qd, qdd, thetad, thetadd, ydot) at (t, x) under the held tau
  void derivative(double t, const Eigen::VectorXd& x, const Eigen::VectorXd& tau, const ExternalTorque& tau_K,
                  Eigen::VectorXd& xdot);
  void split_state();  // x_ -> q_, qd_, theta_, theta_dot_, tau_J_, y_
  const DriveParameters& drive() const { return dyn_.model().drive(); }

  Dynamics dyn_;
  int substeps_;
  ExternalLoad load_;
  Rk4 rk4_;
  Eigen::VectorXd x_;                                       // (q, qd, theta, thetad, y)
  Eigen::VectorXd q_, qd_, theta_, theta_dot_, tau_J_, y_;  // its parts, for the accessors
  Eigen::VectorXd tau_spring_, tau_link_, tau_ext_, tau_f_;  // stage torques [N m]
  double t_ = 0.0;
};

}  // namespace safereflex
