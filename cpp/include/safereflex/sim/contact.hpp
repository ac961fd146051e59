// Point contacts on the arm for the simulator (paper (9), (10): tau_K = J_K^T(q) F_K).
//
// ---- The one interface ------------------------------------------------------------------------
// A contact acts at a probe: a sphere of radius r_p [m] whose centre is a point fixed on a link
// (body index b, 0-based as in model.bodies(), the body moved by joint b; point P in the URDF
// frame of that link [m]). The contact gives a world-frame force F [N] on the probe centre from its world
// position p = p_b(q) [m] and velocity v = J_v(q) qd [m/s], and the joint torque is
//
//     tau_K = J_v^T(q) F        (N,) [N m],   J_v rows 3-5 of Dynamics::point_jacobian.
//
// The force of a sphere-sphere contact lies along the normal through the probe centre, so
// applying it at the centre instead of the surface point gives the same tau_K (moving a point
// along the line of action leaves (p - o_j) x F unchanged), and the normal velocity of the
// surface point equals that of the centre (the offset r_p n is parallel to n).
//
// ---- Normal force law (balloon and human arm), Hunt & Crossley (1975) --------------------------
// With the two spheres' centres c (obstacle) and p (probe), d = |p - c|, n = (p - c)/d (from the
// obstacle to the probe), the penetration and its rate (positive while approaching)
//
//     delta = R + r_p - d  [m],        delta_dot = -n . (v - v_c)  [m/s],
//
//     F_n = max(0, k delta^p (1 + c delta_dot))  for delta > 0, else 0;        F = F_n n,
//
// k [N/m^p] the stiffness, p [-] >= 1 the exponent (1.5: Hertz-like, stiffening with depth),
// c [s/m] >= 0 the damping. The damping vanishes with delta, so F is continuous at first touch;
// the max(0, .) keeps a fast separation from pulling (unilateral). For small c v_in the energy
// lost in one impact at speed v_in is (4/3) c v_in times the kinetic energy, for every p, so the
// coefficient of restitution is e = sqrt(1 - 4/3 c v_in) ~ 1 - 2/3 c v_in (c = 0: e = 1).
//
// ---- Kinds ------------------------------------------------------------------------------------
//  balloon    a sphere fixed in space (centre [m], radius R [m]); unilateral Hunt-Crossley.
//             penetration = delta (negative: the gap), touching = delta > 0.
//  human_arm  a sphere of radius R and mass m [kg] (3-D point mass) held at its rest position
//             a ("centre" [m]) by a spring k_a [N/m] and a damper c_a [N s/m], hit by the probe
//             through the same Hunt-Crossley law with v_c its velocity:
//                 m xdd = -k_a (x - a) - c_a xd - F        (F the force it puts on the probe)
//             No gravity on it (the person holds the arm; a is where it rests). Its state
//             y = (x, xd) (6 values, starts at (a, 0)) is part of the plant's integrated state:
//             the plant's RK4 advances (arm state, contact states) as one system, asking
//             ContactSet::rates for tau_K and ydot at every stage (sim/external_load.hpp).
//  push       a scripted world force F(t) = F0 s(t) on the probe point over [t0, t1] with
//             raised-cosine ramps of `ramp` [s] at both ends:
//                 s = 0 (t < t0 or t > t1), (1 - cos(pi (t - t0)/ramp))/2 on the rise,
//                 1 in between, (1 - cos(pi (t1 - t)/ramp))/2 on the fall (C1 continuous).
//             penetration = 0, touching = s > 0. The probe radius is not used.
//
// Real-time: construction (ContactSpec::validate, make_contact, ContactSet) allocates and
// throws std::invalid_argument naming the field; PointContact::evaluate(), ContactSet::rates()
// and ContactSet::evaluate() allocate nothing and throw nothing.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/model/robot_model.hpp"

namespace safereflex {

enum class ContactKind : std::uint8_t { balloon, human_arm, push };
const char* to_string(ContactKind k) noexcept;

// The normal force law above: F_n(delta [m], delta_dot [m/s]) [N], >= 0.
struct HuntCrossley {
  double k = 0.0;  // stiffness [N/m^p], > 0
  double p = 1.0;  // exponent [-], >= 1
  double c = 0.0;  // damping [s/m], >= 0
  double force(double delta, double delta_dot) const noexcept;
};

// The description of one contact (all kinds in one flat struct; each kind reads its fields).
// Start from balloon(), human_arm() or push().
struct ContactSpec {
  ContactKind kind = ContactKind::balloon;
  std::string label;                                   // name in traces and messages
  // the probe (every kind)
  int body = 6;                                        // body index, 0 .. dof-1
  Eigen::Vector3d point = Eigen::Vector3d::Zero();     // probe centre in the link's frame (URDF) [m]
  double probe_radius = 0.0;                           // r_p [m], >= 0 (balloon, human_arm)
  // the obstacle sphere (balloon, human_arm)
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();    // balloon centre / human arm rest position, world [m]
  double radius = 0.15;                                // R [m], > 0
  double stiffness = 1.0e4;                            // k [N/m^p], > 0
  double exponent = 1.5;                               // p [-], >= 1
  double damping = 0.5;                                // c [s/m], >= 0
  // the human arm's body (human_arm)
  double mass = 2.0;                                   // m [kg], > 0
  double anchor_stiffness = 300.0;                     // k_a [N/m], >= 0
  double anchor_damping = 30.0;                        // c_a [N s/m], >= 0
  // the scripted push (push)
  Eigen::Vector3d force = Eigen::Vector3d::Zero();     // F0, world [N]
  double t0 = 0.0, t1 = 0.0;                           // [s], t0 < t1
  double ramp = 0.05;                                  // [s], 0 <= ramp <= (t1 - t0)/2

  // A clamped balloon. Defaults: R = 0.15 m; k = 1e4 N/m^1.5 (100 N at 4.6 cm), p = 1.5,
  // c = 0.5 s/m (e ~ 0.82 at 0.5 m/s); a probe of 5 cm radius at the flange origin (body 6).
  static ContactSpec balloon(const Eigen::Vector3d& centre, double radius = 0.15, double stiffness = 1.0e4,
                             double exponent = 1.5, double damping = 0.5, int body = 6,
                             const Eigen::Vector3d& point = Eigen::Vector3d::Zero(), double probe_radius = 0.05);
  // A human (lower) arm resting at `centre`. Defaults after ISO/TS 15066 (lower arm: effective
  // mass 2 kg, 40 N/mm): R = 0.04 m, m = 2 kg, k_a = 300 N/m, c_a = 30 N s/m (zeta 0.6,
  // 1.9 Hz), contact k = 4e4 N/m, p = 1, c = 0.2 s/m; probe of 5 cm radius on body 4 (moved by
  // the fifth joint: the forearm past the elbow; set point to move it along the link).
  static ContactSpec human_arm(const Eigen::Vector3d& centre, double radius = 0.04, double mass = 2.0,
                               double anchor_stiffness = 300.0, double anchor_damping = 30.0,
                               double stiffness = 4.0e4, double exponent = 1.0, double damping = 0.2, int body = 4,
                               const Eigen::Vector3d& point = Eigen::Vector3d::Zero(), double probe_radius = 0.05);
  // A scripted push F0 over [t0, t1] on the point of `body`.
  static ContactSpec push(const Eigen::Vector3d& force, double t0, double t1, double ramp = 0.05, int body = 6,
                          const Eigen::Vector3d& point = Eigen::Vector3d::Zero());

  // Throws ConfigError with the field `where`.field (e.g. "contacts[1].radius") and a message naming it and the value.
  void validate(const RobotModel& model, const std::string& where = "contact") const;
};

// What a contact reports at one instant.
struct ContactReading {
  Eigen::Vector3d force = Eigen::Vector3d::Zero();  // world force on the probe [N]
  Eigen::Vector3d probe = Eigen::Vector3d::Zero();  // probe centre p, world [m]
  Eigen::Vector3d other = Eigen::Vector3d::Zero();  // balloon centre / human arm centre x / push: p [m]
  double penetration = 0.0;                         // delta [m] (< 0: the gap); push: 0
  double penetration_rate = 0.0;                    // delta_dot [m/s]; push: 0
  bool touching = false;                            // delta > 0; push: s(t) > 0
};

// The point-contact interface. Subclass it for other contacts; ContactSet does the kinematics.
class PointContact {
 public:
  PointContact(int body, const Eigen::Vector3d& point, double probe_radius)
      : body_(body), point_(point), probe_radius_(probe_radius) {}
  virtual ~PointContact() = default;

  int body() const noexcept { return body_; }
  const Eigen::Vector3d& point() const noexcept { return point_; }  // in the link's frame (URDF) [m]
  double probe_radius() const noexcept { return probe_radius_; }    // [m]

  // Size of the contact's own state (human arm: 6, x [m] then xd [m/s]), and its initial value.
  virtual int state_size() const noexcept { return 0; }
  virtual void initial_state(Eigen::Ref<Eigen::VectorXd> /*y*/) const noexcept {}

  // The force on the probe centre at world position p [m] moving at v [m/s], at time t [s],
  // with own state y (state_size() values): fills `out` (force, penetration, touching ...) and,
  // for a contact with state, ydot. Real-time safe. Contract: when out.touching is false, the
  // force is zero and ydot does not depend on v (ContactSet then skips the probe's Jacobian).
  virtual void evaluate(double t, const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                        const Eigen::Ref<const Eigen::VectorXd>& y, ContactReading& out,
                        Eigen::Ref<Eigen::VectorXd> ydot) const noexcept = 0;

 private:
  int body_;
  Eigen::Vector3d point_;
  double probe_radius_;
};

class BalloonContact final : public PointContact {
 public:
  BalloonContact(int body, const Eigen::Vector3d& point, double probe_radius, const Eigen::Vector3d& centre,
                 double radius, const HuntCrossley& law);
  void evaluate(double t, const Eigen::Vector3d& p, const Eigen::Vector3d& v, const Eigen::Ref<const Eigen::VectorXd>& y,
                ContactReading& out, Eigen::Ref<Eigen::VectorXd> ydot) const noexcept override;

 private:
  Eigen::Vector3d centre_;
  double radius_;
  HuntCrossley law_;
};

class HumanArmContact final : public PointContact {
 public:
  HumanArmContact(int body, const Eigen::Vector3d& point, double probe_radius, const Eigen::Vector3d& rest,
                  double radius, double mass, double anchor_stiffness, double anchor_damping, const HuntCrossley& law);
  int state_size() const noexcept override { return 6; }
  void initial_state(Eigen::Ref<Eigen::VectorXd> y) const noexcept override;
  void evaluate(double t, const Eigen::Vector3d& p, const Eigen::Vector3d& v, const Eigen::Ref<const Eigen::VectorXd>& y,
                ContactReading& out, Eigen::Ref<Eigen::VectorXd> ydot) const noexcept override;

 private:
  Eigen::Vector3d rest_;
  double radius_, mass_, k_a_, c_a_;
  HuntCrossley law_;
};

class PushContact final : public PointContact {
 public:
  PushContact(int body, const Eigen::Vector3d& point, const Eigen::Vector3d& force, double t0, double t1, double ramp);
  double shape(double t) const noexcept;  // s(t) in [0, 1]
  void evaluate(double t, const Eigen::Vector3d& p, const Eigen::Vector3d& v, const Eigen::Ref<const Eigen::VectorXd>& y,
                ContactReading& out, Eigen::Ref<Eigen::VectorXd> ydot) const noexcept override;

 private:
  Eigen::Vector3d force_;
  double t0_, t1_, ramp_;
};

// Build the contact a spec describes (validates it first; throws std::invalid_argument).
std::unique_ptr<PointContact> make_contact(const ContactSpec& spec, const RobotModel& model,
                                           const std::string& where = "contact");

// A set of contacts on one arm: their kinematics and the total tau_K. The set holds no state of
// its own: the contacts' states y (the concatenation of every contact's, state_size() values,
// contact i's at state_offset(i)) live in the plant's integrated state, so that the plant's RK4
// advances (arm, contacts) as one system. Everything here is a function of (t, q, qd, y).
//
//  - rates(t, q, qd, y, tau_K, ydot): tau_K = sum_i J_v,i^T F_i and the state derivative ydot,
//    for one RK4 stage of the plant (sim/external_load.hpp). A contact apart costs one
//    point-position pass (its force is zero whatever v); touching, one more for the Jacobian.
//  - evaluate(t, q, qd, y, tau_K): the same instant for recording: fills reading(i) and tau_K(i)
//    too. The overload without y takes the contacts' initial states.
// Real-time: constructors allocate and throw; rates() and evaluate() allocate nothing, throw
// nothing, and return Status::wrong_size / not_finite (q, qd, y, t) leaving the outputs untouched.
class ContactSet {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;
  using Out = Eigen::Ref<Eigen::VectorXd>;

  // Specs are validated (messages name "contacts[i].field").
  ContactSet(std::shared_ptr<const RobotModel> model, const std::vector<ContactSpec>& specs);
  ContactSet(std::shared_ptr<const RobotModel> model, std::vector<std::unique_ptr<PointContact>> contacts);

  int size() const noexcept { return static_cast<int>(contacts_.size()); }
  int dof() const noexcept { return model_->dof(); }
  const PointContact& contact(int i) const { return *contacts_[i]; }

  // The contacts' state: its size, where contact i's starts, and its initial value (every
  // contact's initial_state()).
  int state_size() const noexcept { return static_cast<int>(y0_.size()); }
  int state_offset(int i) const { return offset_[i]; }
  const Eigen::VectorXd& initial_state() const noexcept { return y0_; }

  // tau_K (N,) [N m] and ydot (state_size()) at (t [s], q [rad], qd [rad/s], y).
  Status rates(double t, In q, In qd, In y, Out tau_K, Out ydot) noexcept;
  // All contacts at (t, q, qd) with states y (or the initial states); tau_K (N,) [N m] the sum.
  Status evaluate(double t, In q, In qd, In y, Out tau_K) noexcept;
  Status evaluate(double t, In q, In qd, Out tau_K) noexcept { return evaluate(t, q, qd, y0_, tau_K); }
  const ContactReading& reading(int i) const { return readings_[i]; }
  const Eigen::VectorXd& tau_K(int i) const { return tau_K_i_[i]; }  // contact i's J_v^T F [N m]

 private:
  void init();
  Status check(double t, In q, In qd, In y, const Out& tau_K) const noexcept;
  // tau_K of every contact at (t, q, qd, y); readings and state derivatives into `readings` and
  // ydot; keep: every contact's Jacobian and torque (into tau_K_i_), else only the touching ones'.
  void forces(double t, In q, In qd, In y, std::vector<ContactReading>& readings, Out ydot, Out tau_K,
              bool keep) noexcept;

  std::shared_ptr<const RobotModel> model_;
  std::vector<std::unique_ptr<PointContact>> contacts_;
  std::vector<int> offset_;  // start of contact i's state in y
  Dynamics dyn_;
  Eigen::Matrix<double, 6, Eigen::Dynamic> J_;
  std::vector<ContactReading> readings_, stage_readings_;
  std::vector<Eigen::VectorXd> tau_K_i_;
  Eigen::VectorXd y0_, ydot_;  // initial states; scratch derivative of evaluate()
};

}  // namespace safereflex
