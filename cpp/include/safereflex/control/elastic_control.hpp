// The DLR-III torque-feedback controller for elastic joints (paper Sect. IV-A, (23)-(25)).
//
// Model (SPEC §2), theta the motor position through the gear, q the link position, all link side,
// B, K, D diagonal (model.drive()):
//   link (20):   M(q) qdd + C(q,qd) qd + g(q) = tau_J + D K^-1 tau_J_dot + tau_K
//   motor (21):  B thetadd + D K^-1 tau_J_dot + tau_J = tau,         tau_J = K (theta - q)  (8)
//
// ---- (23) -> (25), derivation ---------------------------------------------------------------
// Motor-inertia shaping (23), B_theta the desired motor inertia (0 < B_theta < B), D_s the desired
// torque damping:
//   tau = B B_theta^-1 u + (I - B B_theta^-1) tau_J + (D - B B_theta^-1 D_s) K^-1 tau_J_dot     (23)
// Put in (21): B thetadd = B B_theta^-1 (u - tau_J - D_s K^-1 tau_J_dot); multiply by B_theta B^-1
// (all diagonal, so they commute):
//   B_theta thetadd + D_s K^-1 tau_J_dot + tau_J = u.
// The passivity-based command (24), with the damping on the velocity error (see "theta_d_dot"):
//   u = tau_J,d + K_theta (theta_d - theta) + D_theta (theta_d_dot - theta_dot)                  (24)
// Put in (23) and write B B_theta^-1 tau_J,d = tau_J,d + (B B_theta^-1 - I) tau_J,d:
//   tau = B B_theta^-1 K_theta (theta_d - theta) + B B_theta^-1 D_theta (theta_d_dot - theta_dot)
//       + (B B_theta^-1 - I)(tau_J,d - tau_J) - (B B_theta^-1 D_s - D) K^-1 tau_J_dot + tau_J,d
// which is (25):
//   tau = K_P (theta_d - theta) + K_D (theta_d_dot - theta_dot) + K_Ptau (tau_J,d - tau_J)
//       - K_Dtau tau_J_dot + tau_J,d                                                             (25)
//   K_P = B B_theta^-1 K_theta,  K_D = B B_theta^-1 D_theta,  K_Ptau = B B_theta^-1 - I,
//   K_Dtau = (B B_theta^-1 D_s - D) K^-1        (all diagonal; K_Dtau in s).
// tau_J,d enters (25) only as B B_theta^-1 tau_J,d, i.e. as part of u: any extra motor-side
// feedforward (e.g. B_theta thetadd_d + D_s K^-1 tau_J_dot_d for exact tracking) may be added
// to tau_J_d by the caller.
//
// ---- theta_d_dot -----------------------------------------------------------------------------
// The paper's (24) damps -D_theta theta_dot, a regulation law; with theta_d moving (the
// trajectory, or strategy 4 integrating theta_d_dot = K_R r_EJ) it would leave a lag
// D_theta theta_d_dot / K_theta behind a reference moving at constant speed. As the rigid (17) has
// K_D qd_d in its feedforward, we damp the velocity error, D_theta (theta_d_dot - theta_dot).
// theta_d_dot = 0 gives the paper's (24) exactly. In the K_P = 0 modes (strategies 2, 3) pass
// theta_d_dot = 0: the floating arm is then damped towards rest on the motor side.
//
// ---- Passivity (the erratum) -------------------------------------------------------------------
// Regulation (theta_d, tau_J,d constant; gravity left out: it adds a potential and changes nothing
// below), closed loop: link (20) and B_theta thetadd + D_s K^-1 tau_J_dot + tau_J = u with (24).
// Storage  S = 1/2 qd^T M qd + 1/2 theta_dot^T B_theta theta_dot + 1/2 (theta - q)^T K (theta - q)
//            + 1/2 (theta_d - theta)^T K_theta (theta_d - theta)      (tau_J,d = 0; constant ones
//              add - tau_J,d^T theta, which cancels its term likewise).
// With e = theta_dot - qd (so K^-1 tau_J_dot = e, D K^-1 tau_J_dot = D e) and Mdot = C + C^T:
//   Sdot = qd^T (tau_J + D e + tau_K) + theta_dot^T (-D_s e - tau_J - D_theta theta_dot)
//        + e^T tau_J                 (the K_theta terms cancel)
//        = qd^T tau_K - [ e^T D e - theta_dot^T (D - D_s) e + theta_dot^T D_theta theta_dot ]
// (qd^T D e = theta_dot^T D e - e^T D e). Per joint the bracket is the quadratic form of
//   [ D_theta        -(D - D_s)/2 ]
//   [ -(D - D_s)/2        D       ]   in (theta_dot_i, e_i),
// positive semi-definite iff D_theta >= 0, D >= 0 and D D_theta >= 1/4 (D_s - D)^2, i.e.
//   D >= 1/4 (D_s - D) D_theta^-1 (D_s - D)      <=>     |D_s - D| <= 2 sqrt(D D_theta),
// and then Sdot <= qd^T tau_K: passive from tau_K to qd. This is SPEC's reading with D_theta^-1;
// the extracted text's D_theta (no inverse) has units (N m s/rad)^3 against D's N m s/rad and is
// neither necessary nor sufficient (D = 1, D_theta = 0.5, D_s = 3 satisfies it, but then
// theta_dot = -e gives Sdot - qd^T tau_K = +0.5 e^2 > 0; test PassivityConditionUsesDthetaInverse).
// A joint with D = 0 forces D_s = D = 0, which D_s > 0 excludes: such a model is refused.
//
// ---- Feedforward from q_d(t) (Spong 1987; De Luca, flexible-joint inversion) -------------------
// On the desired motion the link equation (20) (tau_K = 0) asks for
//   tau_J,d + D K^-1 tau_J_dot_d = tau_ID(t) := M(q_d) qdd_d + C(q_d,qd_d) qd_d + g(q_d)  (RNEA),
// a stable first-order filter in tau_J,d (time constant D_i / K_i: 0.05-0.67 ms on the lwr3),
// not an algebraic relation. Expanding (I + D K^-1 s)^-1 = I - D K^-1 s + O((D K^-1 s)^2):
//   tau_J,d     = tau_ID - D K^-1 tau_ID_dot          (error (D K^-1)^2 tau_ID_ddot)
//   tau_J_dot_d = tau_ID_dot                          (error D K^-1 tau_ID_ddot)
// so that tau_J,d + D K^-1 tau_J_dot_d = tau_ID holds exactly, and
//   theta_d = q_d + K^-1 tau_J,d,    theta_d_dot = qd_d + K^-1 tau_J_dot_d          (8)
// tau_ID needs q_d, qd_d, qdd_d; its rate tau_ID_dot = dID/dq qd_d + dID/dqd qdd_d + dID/dqdd
// qddd_d needs qddd_d. It is taken as the central difference of RNEA along the cubic Taylor
// extrapolation of the trajectory, q(s) = q_d + s qd_d + s^2/2 qdd_d + s^3/6 qddd_d (with its own
// derivatives), s = +-h_ff, h_ff = 1e-4 s: truncation h_ff^2/6 d^3 tau_ID/ds^3, rounding
// ~1e-16 |tau_ID| / h_ff. Without a third derivative pass qddd_d = 0: tau_ID_dot then misses
// M(q_d) qddd_d (the jerk term), which a trapezoidal velocity profile has only as impulses at its
// corners anyway. The D term changes tau_J,d by D K^-1 tau_ID_dot (<= 1e-3 of tau_ID_dot [N m/s]
// in N m on the lwr3): drop it by using a model with D = 0 if wanted.
//
// Sizes and units: every vector has N = model.dof() entries; theta [rad], theta_dot [rad/s],
// tau, tau_J [N m], tau_J_dot [N m/s]; B, B_theta [kg m^2]; K, K_theta, K_P [N m/rad];
// D, D_s, D_theta, K_D [N m s/rad]; K_Ptau [-]; K_Dtau [s].
// Real-time: the gain structs and the controller's constructor allocate and throw (not
// real-time); elastic_torque(), ElasticController::torque() and ::feedforward() allocate
// nothing, throw nothing and return a Status.
#pragma once

#include <Eigen/Core>
#include <memory>

#include "safereflex/config_error.hpp"
#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

// The physical gains of (23)-(24), one entry per joint. Not real-time.
struct ElasticGains {
  Eigen::VectorXd B_theta;  // desired motor inertia, 0 < B_theta < B        [kg m^2]
  Eigen::VectorXd D_s;      // desired torque damping, > 0, passivity below  [N m s/rad]
  Eigen::VectorXd K_theta;  // motor-side stiffness, >= 0                     [N m/rad]
  Eigen::VectorXd D_theta;  // motor-side damping, > 0                        [N m s/rad]

  // Defaults from the model's drive (docs/elastic-control.md has the lwr3 numbers):
  //  * B_theta = inertia_ratio B (K_Ptau = 1/ratio - 1);
  //  * the rigid (slow) mode of each joint, (B_theta + M_max) s^2 + D_theta s + k, at w = 2 pi
  //    bandwidth_hz with damping ratio zeta: k = w^2 (B_theta + M_max), D_theta = 2 zeta w
  //    (B_theta + M_max), and K_theta = k K / (K - k) so that K_theta in series with the spring K
  //    gives k. M_max = max_link_inertia(model): the heaviest posture, so lighter postures are
  //    faster and better damped. Where k would exceed K / 2 (the bandwidth too close to the
  //    spring's own mode) that joint's w is lowered to sqrt(K / (2 (B_theta + M_max))), K_theta = K;
  //  * D_s = D + 2 sqrt(D D_theta / passivity_margin), so that D = margin (D_s - D)^2 / (4 D_theta):
  //    passive with that margin, above D (more damping of the spring from the motor side).
  // inertia_ratio in (0, 1), bandwidth_hz > 0, zeta > 0, passivity_margin >= 1. Throws
  // std::invalid_argument (bad arguments, no drive, a joint with D = 0).
  static ElasticGains defaults(const RobotModel& model, double bandwidth_hz = 5.0, double inertia_ratio = 0.3,
                               double zeta = 0.7, double passivity_margin = 4.0);
  // A copy with K_theta = 0 (so K_P = 0): strategies 2 and 3.
  ElasticGains with_zero_stiffness() const;
  // Throws ConfigError (field "B_theta", "D_s", ..., index the joint) naming the joint (model
  // joint name) and the values unless: sizes
  // N, all finite, 0 < B_theta < B, K_theta >= 0, D_theta > 0, D_s > 0, and per joint
  // D >= (D_s - D)^2 / (4 D_theta). Also throws if the model has no drive parameters.
  void validate(const RobotModel& model) const;
};

// The largest diagonal M_ii(q) of the link inertia over the zero posture and `samples` postures
// drawn (fixed seed) uniformly within the joint limits (+-pi where unlimited) [kg m^2]: the
// inertia each joint's motor must move at worst. Not real-time.
Eigen::VectorXd max_link_inertia(const RobotModel& model, int samples = 256);

// The implementable gains of (25), diagonal, one entry per joint. Build one per mode (e.g.
// tracking, zero stiffness) before the loop, and switch between them per tick. Not real-time.
struct ElasticTorqueGains {
  Eigen::VectorXd K_P;     // B B_theta^-1 K_theta                 [N m/rad]
  Eigen::VectorXd K_D;     // B B_theta^-1 D_theta                 [N m s/rad]
  Eigen::VectorXd K_Ptau;  // B B_theta^-1 - I                     [-]
  Eigen::VectorXd K_Dtau;  // (B B_theta^-1 D_s - D) K^-1           [s]

  // gains.validate(model), then the conversion. Throws std::invalid_argument.
  static ElasticTorqueGains from(const RobotModel& model, const ElasticGains& gains);
  // The conversion alone, without the checks (sizes must agree, else std::invalid_argument): for
  // tests and studies of gains that the check refuses.
  static ElasticTorqueGains from_unchecked(const DriveParameters& drive, const ElasticGains& gains);
  // A copy with K_P = 0: no position-restoring torque (strategies 2, 3).
  ElasticTorqueGains with_zero_stiffness() const;
  int dof() const { return static_cast<int>(K_P.size()); }
};

using ElasticIn = Eigen::Ref<const Eigen::VectorXd>;
using ElasticOut = Eigen::Ref<Eigen::VectorXd>;

// (25): tau = K_P (theta_d - theta) + K_D (theta_d_dot - theta_dot) + K_Ptau (tau_J_d - tau_J)
//             - K_Dtau tau_J_dot + tau_J_d.
// Status wrong_size (any vector not of gains.dof() entries), not_finite (NaN/Inf in an input);
// tau untouched unless ok. Real-time safe.
Status elastic_torque(const ElasticTorqueGains& gains, ElasticIn theta, ElasticIn theta_dot, ElasticIn tau_J,
                      ElasticIn tau_J_dot, ElasticIn theta_d, ElasticIn theta_d_dot, ElasticIn tau_J_d,
                      ElasticOut tau) noexcept;

// The feedforward from q_d(t) and (25) with a dynamics workspace. One per thread.
class ElasticController {
 public:
  // Central-difference step along the trajectory for tau_ID_dot [s].
  static constexpr double kFeedforwardStep = 1e-4;

  // Not real-time: allocates. Throws std::invalid_argument for a null model or one without
  // drive parameters.
  explicit ElasticController(std::shared_ptr<const RobotModel> model);

  const RobotModel& model() const { return dyn_.model(); }
  int dof() const { return dyn_.dof(); }
  Status set_payload(const Payload& load) noexcept { return dyn_.set_payload(load); }  // Dynamics::set_payload

  // From q_d [rad], qd_d [rad/s], qdd_d [rad/s^2], qddd_d [rad/s^3] (zeros if unknown): tau_J_d
  // [N m], tau_J_d_dot [N m/s], theta_d [rad], theta_d_dot [rad/s] as derived above. Status
  // wrong_size / not_finite; outputs untouched unless ok. Real-time safe.
  Status feedforward(ElasticIn q_d, ElasticIn qd_d, ElasticIn qdd_d, ElasticIn qddd_d, ElasticOut tau_J_d,
                     ElasticOut tau_J_d_dot, ElasticOut theta_d, ElasticOut theta_d_dot);

  // elastic_torque() with gains of this model's size. Real-time safe.
  Status torque(const ElasticTorqueGains& gains, ElasticIn theta, ElasticIn theta_dot, ElasticIn tau_J,
                ElasticIn tau_J_dot, ElasticIn theta_d, ElasticIn theta_d_dot, ElasticIn tau_J_d,
                ElasticOut tau) const noexcept;

 private:
  Dynamics dyn_;
  Eigen::VectorXd K_, D_;
  Eigen::VectorXd q_s_, qd_s_, qdd_s_, id_0_, id_p_, id_m_, id_dot_;
};

}  // namespace safereflex
