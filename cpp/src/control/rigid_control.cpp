#include "safereflex/control/rigid_control.hpp"

#include <algorithm>

namespace safereflex {

RigidController::RigidController(std::shared_ptr<const RobotModel> model)
    : dyn_(std::move(model)), id_(dyn_.dof()), slope_max_(dyn_.dof()),
      p_(dyn_.dof()),
      tau_B_(dyn_.dof()),
      work_(dyn_.dof()),
      M_(dyn_.dof(), dyn_.dof()),
      M_inv_(dyn_.dof(), dyn_.dof()),
      llt_(dyn_.dof()) {}

Status RigidController::pd_feedforward(ConstVec q, ConstVec qd, ConstVec q_d, ConstVec qd_d, ConstVec qdd_d,
                                       ConstVec K_P, ConstVec K_D, OutVec tau_prime) {
  // M(q_d) qdd_d + C(q_d, qd_d) qd_d: RNEA without gravity
  if (Status s = dyn_.inverse_dynamics_without_gravity(q_d, qd_d, qdd_d, id_); s != Status::ok) return s;
  if (q.size() != id_.size() || qd.size() != id_.size() || K_P.size() != id_.size() || K_D.size() != id_.size() ||
      tau_prime.size() != id_.size())
    return Status::wrong_size;
  // tau' = tau'_d + K_P (q_d - q) - K_D qd, with tau'_d = M qdd_d + C qd_d + K_D qd_d
  tau_prime = id_ + K_P.cwiseProduct(q_d - q) + K_D.cwiseProduct(qd_d - qd);
  return Status::ok;
}

Status RigidController::dissipation(ConstVec q, ConstVec qd, ConstVec g, ConstVec tau_max, ConstVec eps, double h,
                                    OutVec tau_prime) {
  if (Status s = dyn_.mass_matrix(q, M_); s != Status::ok) return s;
  if (Status s = factor_mass_matrix(M_, llt_); s != Status::ok) return s;
  M_inv_.setIdentity();
  llt_.solveInPlace(M_inv_);
  // slope cap M_ii / (2 h tr(M^-1 D)): no mode of the sampled linear zone overshoots
  const double trace = M_inv_.diagonal().dot(M_.diagonal());
  slope_max_ = M_.diagonal() / (2.0 * h * trace);
  dissipation_torque(qd, g, tau_max, eps, slope_max_, tau_prime);
  // dead-beat candidate tau'_B = -alpha M qd / h, alpha the largest in [0, 1] within the bounds
  p_.noalias() = M_ * qd;
  tau_B_ = -p_ / h;
  double alpha = 1.0;
  for (Eigen::Index i = 0; i < qd.size(); ++i) {
    const double down = std::min(0.0, -(tau_max[i] + g[i])), up = std::max(0.0, tau_max[i] - g[i]);
    if (tau_B_[i] < down) alpha = std::min(alpha, down / tau_B_[i]);
    if (tau_B_[i] > up) alpha = std::min(alpha, up / tau_B_[i]);
  }
  // keep the candidate with the lower predicted T+ = T + h qd^T tau' + h^2/2 tau'^T M^-1 tau'
  const double T = 0.5 * qd.dot(p_);
  work_.noalias() = M_inv_ * tau_prime;
  const double T_A = T + h * qd.dot(tau_prime) + 0.5 * h * h * tau_prime.dot(work_);
  const double T_B = (1.0 - alpha) * (1.0 - alpha) * T;
  if (T_B < T_A) tau_prime = alpha * tau_B_;
  return Status::ok;
}

void reflex_torque(ConstVec K_R, ConstVec r, OutVec tau_prime) { tau_prime = K_R.cwiseProduct(r); }

void dissipation_torque(ConstVec qd, ConstVec g, ConstVec tau_max, ConstVec eps, ConstVec slope_max, OutVec tau_prime) {
  for (Eigen::Index i = 0; i < qd.size(); ++i) {
    // the braking torques that keep tau = tau' + g within +-tau_max, never of the wrong sign
    const double down = std::min(0.0, -(tau_max[i] + g[i]));  // tau'_m,i, for qd_i > 0
    const double up = std::max(0.0, tau_max[i] - g[i]);       // tau'_M,i, for qd_i < 0
    // linear within |qd_i| < eps_i (slope capped for the sampled loop), saturated beyond
    if (qd[i] >= 0.0)
      tau_prime[i] = std::max(down, -std::min(-down / eps[i], slope_max[i]) * qd[i]);
    else
      tau_prime[i] = std::min(up, -std::min(up / eps[i], slope_max[i]) * qd[i]);
  }
}

void hold_torque(ConstVec q, ConstVec qd, ConstVec q_hold, ConstVec K_P, ConstVec K_D, OutVec tau_prime) {
  tau_prime = K_P.cwiseProduct(q_hold - q) - K_D.cwiseProduct(qd);
}

}  // namespace safereflex
