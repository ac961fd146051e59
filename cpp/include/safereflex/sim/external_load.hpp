// What acts on a simulated arm from outside its drives, for both plants (sim/rigid_plant.hpp,
// sim/elastic_plant.hpp), and how the contacts' own states join the plant's integrated state.
//
// A plant integrates one RK4 system (sim/rk4.hpp) whose state is
//
//     x = (arm state, y),   arm state = (q, qd, ...)  (rigid: (q, qd); elastic: (q, qd, theta, thetad))
//
// y the states of the plant's contacts (ContactSet::state_size() values: a human arm's position
// and velocity, nothing for a balloon or a push), starting at ContactSet::initial_state(). At
// every RK4 stage the plant asks ExternalLoad::at for the external joint torque on the links
//
//     tau_ext(t, x) = tau_K(t, q, qd)                (an optional stateless callback: scripted pushes)
//                   + sum_i J_v,i(q)^T F_i(t, q, qd, y)   (the contacts, sim/contact.hpp)
//
// and the contacts' rates ydot, which it writes into xdot's tail. Nothing counts stages: the
// contact forces and ydot are pure functions of the stage's (t, x), so the RK4 that advances the
// arm advances the contacts with it, to the same order.
//
// Not real-time code (the callback is a std::function); at() allocates nothing.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <memory>

#include "safereflex/sim/contact.hpp"

namespace safereflex {

// tau_K(t [s], q, qd, tau_K out (N,) [N m]) on the link side, filled in (it starts at zero); an
// empty function means none.
using ExternalTorque =
    std::function<void(double t, const Eigen::VectorXd& q, const Eigen::VectorXd& qd, Eigen::VectorXd& tau_K)>;

class ExternalLoad {
 public:
  // arm_size: the plant's own state size (its first 2 dof entries are q, qd). contacts may be
  // null (no contacts); else it must be for a model of dof joints. Throws std::invalid_argument.
  ExternalLoad(int dof, int arm_size, std::shared_ptr<ContactSet> contacts);

  int arm_size() const noexcept { return arm_; }
  int contact_state_size() const noexcept { return contacts_ ? contacts_->state_size() : 0; }
  int size() const noexcept { return arm_ + contact_state_size(); }  // of the whole x
  ContactSet* contacts() const noexcept { return contacts_.get(); }
  // Put the contacts' initial states into the tail of x (size()).
  void reset(Eigen::VectorXd& x) const noexcept;

  // At the stage (t, x): tau_ext (N,) [N m] as above, and the contacts' rates into xdot's tail.
  // Returns false when the contacts cannot be evaluated (a state that is not finite).
  [[nodiscard]] bool at(double t, const Eigen::VectorXd& x, const ExternalTorque& tau_K, Eigen::VectorXd& tau_ext,
                        Eigen::VectorXd& xdot);

 private:
  int n_, arm_;
  std::shared_ptr<ContactSet> contacts_;
  Eigen::VectorXd q_, qd_, tau_c_;  // the stage's q, qd as the callback takes them; contacts' tau_K
};

}  // namespace safereflex
