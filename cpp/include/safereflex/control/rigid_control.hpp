// Control laws of the rigid arm (paper Sect. III-C, III-D), all on top of gravity compensation
// (16): tau = g(q) + tau'. Each law writes tau' [N m]; add g(q) and saturate (saturate()).
//
//   PD with feedforward (17):  tau' = tau'_d + K_P (q_d - q) - K_D qd,
//                              tau'_d = M(q_d) qdd_d + C(q_d, qd_d) qd_d + K_D qd_d
//   Reflex (18):               tau' = K_R r   (r ~ tau_K: the arm yields along the contact torque;
//                              seen from the contact its inertia is scaled by (I + K_R)^-1 (19))
//   Energy dissipation (III-D): each joint brakes with the largest torque the bound |tau_i| <=
//                              tau_max,i allows, against its velocity, linear within |qd_i| < eps_i:
//        tau'_m,i = -(tau_max,i + g_i) < 0,   tau'_M,i = tau_max,i - g_i > 0
//        qd_i >= eps_i        ->  tau'_i = tau'_m,i
//        0 <= qd_i < eps_i    ->  tau'_i = tau'_m,i qd_i / eps_i
//        -eps_i < qd_i < 0    ->  tau'_i = tau'_M,i (-qd_i / eps_i)
//        qd_i <= -eps_i       ->  tau'_i = tau'_M,i
//     so tau = tau' + g stays in [-tau_max, tau_max] and qd_i tau'_i <= 0 for every joint: with
//     gravity compensated, Tdot = qd^T tau' falls as fast as the bounds allow.
//     Sampled at period h with tau' held, the linear zone is the feedback tau' = -S qd with S =
//     diag(slope_i), and qd_k+1 ~ (I - h M^-1 S) qd_k: it overshoots, and the arm chatters
//     instead of stopping, once h lambda_max(M^-1 S) > 1. On the lwr3 the paper's eps = 0.05 rad/s
//     gives h lambda_max ~ 10 (light wrist, strong coupling). So each slope is also capped at
//         slope_max,i = M_ii / (2 h tr(M^-1 D)),   D = diag(M_11 ... M_NN),
//     and since lambda_max(M^-1 D) <= tr(M^-1 D) and lowering any slope only lowers lambda_max,
//     h lambda_max(M^-1 S) <= 1/2: each mode of the linear zone is multiplied per period by a
//     factor in [1/2, 1), so none overshoots or grows. The effect is a wider linear zone (eps_i grows) on light or coupled joints;
//     slope_max = inf gives the paper's continuous-time law unchanged.
//     The wide linear zone makes the last part of the stop slow (lwr3, 1 ms: 0.66 s from 1.5 rad/s,
//     against 18 ms at a 20 us period). So RigidController::dissipation() also considers the
//     momentum dead-beat torque, scaled into the bounds:
//         tau'_B = -alpha M qd / h,   alpha in [0, 1] the largest with every tau'_B,i + g_i in
//                                      [-tau_max,i, tau_max,i],
//     which over one period (M held) takes qd to (1 - alpha) qd and T to (1 - alpha)^2 T, and
//     whose power qd^T tau'_B = -2 alpha T / h is never positive (per joint it may act along a
//     coupled joint's velocity; the total always brakes). It keeps whichever of the two predicts
//     the lower kinetic energy after the period, T+ = T + h qd^T tau' + h^2/2 tau'^T M^-1 tau':
//     the paper's saturated law while the arm is fast, the dead-beat once the bounds allow it.
//     Erratum fixed: the paper's text has tau'_M,i qd_i / eps_i in the third line, which would
//     push the joint along its velocity. Where |g_i| > tau_max,i (the arm cannot hold itself) the
//     braking side is clamped to 0 rather than change sign.
//   Hold (a stop): tau' = K_P (q_hold - q) - K_D qd, with the brake request raised by the caller.
//
// Sizes: every vector has the model's N entries. Real-time: RigidController's constructor
// allocates; everything else allocates nothing and never throws. Sizes and finiteness are the
// caller's to check (the pipeline does), except where a Status is returned.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <memory>

#include "safereflex/common.hpp"
#include "safereflex/control/limits.hpp"  // saturate()
#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

// (17): the feedforward needs the model at the desired state, hence a dynamics workspace.
class RigidController {
 public:
  explicit RigidController(std::shared_ptr<const RobotModel> model);  // allocates
  // tau' of (17). Status from the dynamics (wrong_size, not_finite), out untouched unless ok.
  Status pd_feedforward(ConstVec q, ConstVec qd, ConstVec q_d, ConstVec qd_d, ConstVec qdd_d, ConstVec K_P,
                        ConstVec K_D, OutVec tau_prime);
  // Dissipation (III-D) for a loop of period h [s], slope_max from M(q) as above.
  Status dissipation(ConstVec q, ConstVec qd, ConstVec g, ConstVec tau_max, ConstVec eps, double h, OutVec tau_prime);
  Status set_payload(const Payload& load) noexcept { return dyn_.set_payload(load); }  // Dynamics::set_payload

 private:
  Dynamics dyn_;
  Eigen::VectorXd id_, slope_max_, p_, tau_B_, work_;
  Eigen::MatrixXd M_, M_inv_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
};

// (18): tau' = K_R r.
void reflex_torque(ConstVec K_R, ConstVec r, OutVec tau_prime);
// Sect. III-D with the erratum fixed; g = g(q), tau_max finite > 0, eps > 0 [rad/s], slope_max > 0
// [N m s/rad] (+inf: the paper's continuous-time law).
void dissipation_torque(ConstVec qd, ConstVec g, ConstVec tau_max, ConstVec eps, ConstVec slope_max, OutVec tau_prime);
// Hold at q_hold: tau' = K_P (q_hold - q) - K_D qd.
void hold_torque(ConstVec q, ConstVec qd, ConstVec q_hold, ConstVec K_P, ConstVec K_D, OutVec tau_prime);

}  // namespace safereflex
