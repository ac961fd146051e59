#include "safereflex/rt/rigid_pipeline.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"
#include "safereflex/defaults.hpp"

namespace safereflex {

using detail::Bound;

// ---- configuration ---------------------------------------------------------------------------

RigidPipelineConfig RigidPipelineConfig::defaults(const RobotModel& model) {
  const int n = model.dof();
  RigidPipelineConfig c;
  static_cast<SafetyFrameConfig&>(c) = SafetyFrameConfig::defaults(model);
  c.k_D = defaults::kEnergyGain;
  c.K_R = Eigen::VectorXd::Ones(n);
  c.tau_dissipation = model.tau_max();
  c.eps_dissipation = Eigen::VectorXd::Constant(n, defaults::kDissipationLinearZone);
  // PD: K_P = omega^2 M_jj, K_D = 2 omega M_jj at the middle of the joint range (0 if unlimited)
  const Eigen::VectorXd q_mid = (model.q_min().array().isFinite() && model.q_max().array().isFinite())
                                    .select(0.5 * (model.q_min() + model.q_max()), 0.0);
  Eigen::MatrixXd M(n, n);
  Dynamics dyn(std::make_shared<RobotModel>(model));
  if (dyn.mass_matrix(q_mid, M) != Status::ok) throw std::invalid_argument("default gains: M(q) failed at mid-range");
  const double omega = 30.0;
  c.K_P = omega * omega * M.diagonal();
  c.K_D = 2.0 * omega * M.diagonal();
  c.D_reflex = c.K_D;  // the safe reflex: (18) damped like the tracking law
  c.K_P_hold = c.K_P;
  c.K_D_hold = c.K_D;
  c.D_fault = c.K_D;
  return c;
}

void RigidPipelineConfig::validate(const RobotModel& model) const {
  const int n = model.dof();
  SafetyFrameConfig::validate(model);
  detail::check_scalar("dt", dt, Bound::positive, "[s]");
  detail::check_scalar("k_D", k_D, Bound::positive, "[1/s]");
  detail::check_vector("K_P", K_P, n, Bound::nonnegative, "[N m/rad]");
  detail::check_vector("K_D", K_D, n, Bound::nonnegative, "[N m s/rad]");
  detail::check_vector("K_R", K_R, n, Bound::nonnegative, "[-]");
  detail::check_vector("D_reflex", D_reflex, n, Bound::nonnegative, "[N m s/rad]");
  detail::check_vector("tau_dissipation", tau_dissipation, n, Bound::positive, "[N m]");
  for (int j = 0; j < n; ++j)
    if (tau_dissipation[j] > model.tau_max()[j])
      throw ConfigError("tau_dissipation", j, "tau_dissipation[" + std::to_string(j) + "] = " + detail::number(tau_dissipation[j]) +
                                                   ": expected <= tau_max = " + detail::number(model.tau_max()[j]) + " [N m]");
  detail::check_vector("eps_dissipation", eps_dissipation, n, Bound::positive, "[rad/s]");
  detail::check_vector("K_P_hold", K_P_hold, n, Bound::nonnegative, "[N m/rad]");
  detail::check_vector("K_D_hold", K_D_hold, n, Bound::nonnegative, "[N m s/rad]");
  detail::check_vector("D_fault", D_fault, n, Bound::nonnegative, "[N m s/rad]");
}

RigidPipeline::RigidPipeline(std::shared_ptr<const RobotModel> model, RigidPipelineConfig config)
    : model_(std::move(model)),
      config_(detail::validated(config, *model_)),
      n_(model_->dof()),
      frame_(model_, config_, config_.dt),
      residual_(model_, config_.K_I, TorqueMode::held),
      energy_(model_, config_.k_D, TorqueMode::held),
      controller_(model_) {
  for (Eigen::VectorXd* v : {&tau_, &tau_prime_, &g_safe_, &q_hold_, &q_d_, &qd_d_, &qdd_d_}) v->setZero(n_);
}

Status RigidPipeline::set_payload(const Payload& load) noexcept {
  return frame_.switch_payload(tick_, load, residual_, energy_, controller_);
}

// ---- the tick --------------------------------------------------------------------------------

Status RigidPipeline::start_observers(Map q, Map qd, Map tau) noexcept {
  if (Status s = residual_.reset(q, qd, tau); s != Status::ok) return s;
  if (Status s = energy_.reset(q, qd, tau, residual_.terms()); s != Status::ok) return s;
  frame_.reset_detector();
  started_ = true;
  return Status::ok;
}

Status RigidPipeline::observe(Map q, Map qd, Map tau, Map qdd_d, Detection& d) noexcept {
  // h spans any bad samples skipped since the last good one: by sequence number when given
  const std::int64_t steps = frame_.sequence_advance() > 0 ? frame_.sequence_advance() : tick_ - last_good_tick_;
  const double h = static_cast<double>(steps) * config_.dt;
  if (Status s = residual_.update(h, q, qd, tau); s != Status::ok) return s;
  if (Status s = energy_.update(h, q, qd, tau, residual_.terms()); s != Status::ok) return s;
  frame_.judge(h, q, qd, residual_.r());
  return frame_.detect(tick_, h, q, frame_.residual(), qd, qdd_d, tau, d);
}

void RigidPipeline::tick(const RigidInput& in, RigidOutput& out) noexcept {
  out.tick = tick_;
  Detection d;
  const bool restart = !started_ || (state() == OperationState::fault && in.request == Request::reset);
  // tau_applied is checked against the torque range too; on a reset tick the position is not
  // compared with the last accepted one (the arm may have moved in FAULT)
  const SafetyFrame::Sample sample{in.sequence, in.q, in.qd, in.tau_applied, tick_ - last_good_tick_, !restart};
  Status s = frame_.admit(frame_.check_shape(in.n, {in.q, in.qd, in.tau_applied, in.q_d, in.qd_d, in.qdd_d}), sample,
                          in.deadline_missed);
  if (s == Status::ok) {
    const Map q(in.q, n_), qd(in.qd, n_), tau(in.tau_applied, n_), qdd_d(in.qdd_d, n_);
    s = restart ? start_observers(q, qd, tau) : observe(q, qd, tau, qdd_d, d);
    if (s == Status::ok) frame_.accept(sample), frame_.adopt_payload_estimate(tick_, residual_, energy_, controller_);
  }
  const double qd_abs_max = s == Status::ok ? Map(in.qd, n_).cwiseAbs().maxCoeff() : 0.0;
  const OperationState state = frame_.step(tick_, s, d, qd_abs_max, in.request);
  if (s == Status::ok) {
    last_good_tick_ = tick_;
    g_safe_ = residual_.terms().g;
  }
  const OperationState acting = frame_.act(
      tick_, state, state, d, s, [&](OperationState a) { return command(a, in); }, [&] { safe_command(in); });
  // the torque-rate limit around what the drives executed last, when that is known
  const bool applied_known = in.n == n_ && Map(in.tau_applied, n_).allFinite();
  out.saturated = frame_.limit(applied_known ? in.tau_applied : nullptr, tau_);
  previous_state_ = acting;
  const bool brake = acting == OperationState::stopped || acting == OperationState::fault;
  frame_.report(s, acting, d, brake, frame_.residual(), tau_, out);
  out.sigma = energy_.sigma();
  ++tick_;
}

Status RigidPipeline::command(OperationState state, const RigidInput& in) noexcept {
  const Map q(in.q, n_), qd(in.qd, n_);
  const Eigen::VectorXd& g = residual_.terms().g;  // g(q) of this sample, from the observer pass
  Guidance& guidance = frame_.guidance();
  if (state != OperationState::normal) guidance.cancel_rejoin();
  switch (state) {
    case OperationState::normal: {
      // the task's sample; after a guided contact shifted so that it starts where GUIDED left the arm
      q_d_ = Map(in.q_d, n_), qd_d_ = Map(in.qd_d, n_), qdd_d_ = Map(in.qdd_d, n_);
      // (from the guided reference, not the arm: the command goes on without a jump)
      if (previous_state_ == OperationState::guided) guidance.start_rejoin(guidance.q_ref(), guidance.v_ref(), q_d_, qd_d_);
      guidance.rejoin(config_.dt, q_d_.data(), qd_d_.data(), qdd_d_.data(), nullptr);
      if (Status s = controller_.pd_feedforward(q, qd, q_d_, qd_d_, qdd_d_, config_.K_P, config_.K_D, tau_prime_);
          s != Status::ok)
        return s;
      break;
    }
    case OperationState::reflex:
      reflex_torque(config_.K_R, frame_.residual(), tau_prime_);
      tau_prime_.noalias() -= config_.D_reflex.cwiseProduct(qd);
      break;
    case OperationState::guided:
      // the admittance reference from where the arm was when GUIDED began, tracked by (17)
      if (previous_state_ != OperationState::guided) guidance.start(q);
      guidance.step(config_.dt, frame_.residual());
      qdd_d_.setZero();
      if (Status s = controller_.pd_feedforward(q, qd, guidance.q_ref(), guidance.v_ref(), qdd_d_, config_.K_P,
                                                config_.K_D, tau_prime_);
          s != Status::ok)
        return s;
      break;
    case OperationState::dissipation:
      if (Status s = controller_.dissipation(q, qd, g, config_.tau_dissipation, config_.eps_dissipation, config_.dt,
                                             tau_prime_);
          s != Status::ok)
        return s;
      break;
    case OperationState::stopped:
      if (previous_state_ != OperationState::stopped) q_hold_ = q;  // hold where motion stopped
      hold_torque(q, qd, q_hold_, config_.K_P_hold, config_.K_D_hold, tau_prime_);
      break;
    case OperationState::fault: break;  // handled by safe_command()
  }
  tau_ = g + tau_prime_;
  // finite inputs can still overflow a law (a desired velocity of 1e300): that is a fault too
  return tau_.allFinite() ? Status::ok : Status::not_finite;
}

void RigidPipeline::safe_command(const RigidInput& in) noexcept {
  // gravity at the last good q, damped with qd when this sample's velocities are usable
  tau_ = g_safe_;
  if (in.n == n_) {
    const Map qd(in.qd, n_);
    if (qd.allFinite()) tau_.noalias() -= config_.D_fault.cwiseProduct(qd);
  }
  if (!tau_.allFinite()) tau_ = g_safe_;  // an overflowing damping term: gravity alone (and the brake)
}

}  // namespace safereflex
