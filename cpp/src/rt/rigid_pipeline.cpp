#include "safereflex/rt/rigid_pipeline.hpp"

#include <cmath>
#include <limits>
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
  c.K_I = Eigen::VectorXd::Constant(n, defaults::kResidualGain);
  c.k_D = defaults::kEnergyGain;
  c.detection = DetectionConfig::from_torque_limits(model, defaults::kThresholdFraction);
  c.supervisor.r_stop = defaults::r_stop(c.detection.r_low);
  c.K_R = Eigen::VectorXd::Ones(n);
  c.tau_dissipation = model.tau_max();
  c.eps_dissipation = Eigen::VectorXd::Constant(n, 0.05);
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
  c.tau_rate_max = Eigen::VectorXd::Constant(n, std::numeric_limits<double>::infinity());
  return c;
}

void RigidPipelineConfig::validate(const RobotModel& model) const {
  const int n = model.dof();
  if (n > kMaxDof)
    throw std::invalid_argument("model " + model.name() + " has " + std::to_string(n) + " joints; the tick structs hold at most " +
                                std::to_string(kMaxDof));
  detail::check_scalar("dt", dt, Bound::positive, "[s]");
  detail::check_vector("K_I", K_I, n, Bound::positive, "[1/s]");
  detail::check_scalar("k_D", k_D, Bound::positive, "[1/s]");
  detail::nested("detection", [&] { detection.validate(n); });
  detail::nested("supervisor", [&] { supervisor.validate(detection.r_low, detection.r_norm_low); });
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
  detail::check_vector("tau_rate_max", tau_rate_max, n, Bound::positive_or_inf, "[N m/s]");
  detail::nested("input", [&] { input.validate(); });
}

namespace {
const RigidPipelineConfig& validated(const RigidPipelineConfig& c, const RobotModel& m) {
  c.validate(m);
  return c;
}
}  // namespace

RigidPipeline::RigidPipeline(std::shared_ptr<const RobotModel> model, RigidPipelineConfig config)
    : model_(std::move(model)),
      config_(validated(config, *model_)),
      n_(model_->dof()),
      residual_(model_, config_.K_I, TorqueMode::held),
      energy_(model_, config_.k_D, TorqueMode::held),
      detector_(config_.detection, config_.K_I),
      supervisor_(config_.supervisor, config_.detection.r_low, config_.detection.r_norm_low),
      monitor_(config_.input, *model_),
      controller_(model_) {
  for (Eigen::VectorXd* v : {&tau_, &tau_prime_, &g_safe_, &q_hold_, &zero_}) v->setZero(n_);
  rate_step_ = config_.tau_rate_max * config_.dt;
}

// ---- the tick --------------------------------------------------------------------------------

Status RigidPipeline::check(const RigidInput& in) const noexcept {
  if (in.n != n_) return Status::wrong_size;
  for (const double* v : {in.q, in.qd, in.tau_applied, in.q_d, in.qd_d, in.qdd_d})
    for (int j = 0; j < n_; ++j)
      if (!std::isfinite(v[j])) return Status::not_finite;
  return Status::ok;
}

Status RigidPipeline::start_observers(Map q, Map qd, Map tau) noexcept {
  if (Status s = residual_.reset(q, qd, tau); s != Status::ok) return s;
  if (Status s = energy_.reset(q, qd, tau, residual_.terms()); s != Status::ok) return s;
  detector_.reset();
  started_ = true;
  return Status::ok;
}

Status RigidPipeline::observe(Map q, Map qd, Map tau, Map qdd_d, Detection& d) noexcept {
  // h spans any bad samples skipped since the last good one: by sequence number when given
  const std::int64_t steps = monitor_.advance() > 0 ? monitor_.advance() : tick_ - last_good_tick_;
  const double h = static_cast<double>(steps) * config_.dt;
  if (Status s = residual_.update(h, q, qd, tau); s != Status::ok) return s;
  if (Status s = energy_.update(h, q, qd, tau, residual_.terms()); s != Status::ok) return s;
  return detector_.update(h, residual_.r(), qd, qdd_d, tau, d);
}

void RigidPipeline::tick(const RigidInput& in, RigidOutput& out) noexcept {
  out.tick = tick_;
  out.saturated = false;
  Detection d;
  const bool restart = !started_ || (state() == OperationState::fault && in.request == Request::reset);
  Status s = check(in);
  if (s != Status::ok) monitor_.note_sequence(in.sequence);
  const Status timing = monitor_.timing(in.deadline_missed);  // counted on every tick
  if (s == Status::ok) s = timing;
  // plausibility: tau_applied is checked against the torque range too; on a reset tick the
  // position is not compared with the last accepted one (the arm may have moved in FAULT)
  if (s == Status::ok)
    s = monitor_.check(in.sequence, in.q, in.qd, in.tau_applied, config_.dt, tick_ - last_good_tick_, !restart);
  if (s == Status::ok) {
    const Map q(in.q, n_), qd(in.qd, n_), tau(in.tau_applied, n_), qdd_d(in.qdd_d, n_);
    s = restart ? start_observers(q, qd, tau) : observe(q, qd, tau, qdd_d, d);
    if (s == Status::ok) monitor_.accept(in.sequence, in.q, in.qd);
  }
  const double qd_abs_max = s == Status::ok ? Map(in.qd, n_).cwiseAbs().maxCoeff() : 0.0;
  const OperationState state = supervisor_.step(tick_, s, d, qd_abs_max, in.request);
  if (s == Status::ok) {
    last_good_tick_ = tick_;
    g_safe_ = residual_.terms().g;
  }
  // command of the state, clamped to the torque limits; a law that fails is a fault too
  OperationState acting = state;
  if (acting != OperationState::fault) {
    const Status c = command(acting, in);
    if (c != Status::ok) acting = supervisor_.step(tick_, c, d, 0.0, Request::none), s = c;
  }
  if (acting == OperationState::fault) safe_command(in);
  // every command: the torque-rate limit around what the drives executed last (when that is
  // known), then the torque limits (one clamp, whatever tau_applied was)
  if (in.n == n_ && Map(in.tau_applied, n_).allFinite())
    out.saturated |= limit_rate(Map(in.tau_applied, n_), rate_step_, tau_);
  out.saturated |= saturate(model_->tau_max(), tau_);
  previous_state_ = acting;
  // report
  out.status = s;
  out.state = acting;
  out.collision = d.collision;
  out.over = d.over;
  out.brake = acting == OperationState::stopped || acting == OperationState::fault;
  out.joint = d.joint;
  out.isolated_link = d.isolated_link;
  out.peak = d.peak;
  out.r_norm = residual_.r().norm();
  out.sigma = energy_.sigma();
  for (int j = 0; j < n_; ++j) {
    out.tau_cmd[j] = tau_[j];
    out.r[j] = residual_.r()[j];
    out.threshold[j] = detector_.threshold()[j];
  }
  ++tick_;
}

Status RigidPipeline::command(OperationState state, const RigidInput& in) noexcept {
  const Map q(in.q, n_), qd(in.qd, n_);
  const Eigen::VectorXd& g = residual_.terms().g;  // g(q) of this sample, from the observer pass
  switch (state) {
    case OperationState::normal:
      if (Status s = controller_.pd_feedforward(q, qd, Map(in.q_d, n_), Map(in.qd_d, n_), Map(in.qdd_d, n_), config_.K_P,
                                                config_.K_D, tau_prime_);
          s != Status::ok)
        return s;
      break;
    case OperationState::reflex:
      reflex_torque(config_.K_R, residual_.r(), tau_prime_);
      tau_prime_.noalias() -= config_.D_reflex.cwiseProduct(qd);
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
