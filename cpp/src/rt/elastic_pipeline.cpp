#include "safereflex/rt/elastic_pipeline.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {

using detail::Bound;

// ---- configuration ---------------------------------------------------------------------------

ElasticPipelineConfig ElasticPipelineConfig::defaults(const RobotModel& model, Strategy strategy) {
  const int n = model.dof();
  ElasticPipelineConfig c;
  static_cast<SafetyFrameConfig&>(c) = SafetyFrameConfig::defaults(model);
  c.strategy = strategy;
  c.K_R = Eigen::VectorXd::Constant(n, defaults::reflex_gain(strategy));
  c.gains = ElasticGains::defaults(model);
  c.hold_gains = ElasticGains::defaults(model, 20.0);
  return c;
}

void ElasticPipelineConfig::validate(const RobotModel& model) const {
  const int n = model.dof();
  if (!model.has_drive())
    throw std::invalid_argument("model '" + model.name() + "' has no drive parameters: load a drive file (docs/drive-parameters.md)");
  if (!is_strategy(static_cast<int>(strategy)))
    throw ConfigError("strategy", "strategy = " + std::to_string(static_cast<int>(strategy)) + ": expected 0, 1, 2, 3 or 4");
  SafetyFrameConfig::validate(model);
  detail::check_vector("K_R", K_R, n, Bound::nonnegative, "");
  if (reaction_delay_ticks < 0 || reaction_delay_ticks > kMaxReactionDelay)
    throw ConfigError("reaction_delay_ticks", "reaction_delay_ticks = " + std::to_string(reaction_delay_ticks) +
                                                  ": expected 0.." + std::to_string(kMaxReactionDelay));
  detail::nested("gains", [&] { gains.validate(model); });
  detail::nested("hold_gains", [&] { hold_gains.validate(model); });
  if (input.max_sample_gap != 1)
    throw ConfigError("input.max_sample_gap", "input.max_sample_gap = " + std::to_string(input.max_sample_gap) +
                                                  ": expected 1 for elastic joints (the joint level differentiates over ticks)");
}

ElasticPipeline::ElasticPipeline(std::shared_ptr<const RobotModel> model, ElasticPipelineConfig config)
    : model_(std::move(model)),
      config_(detail::validated(config, *model_)),
      n_(model_->dof()),
      clock_(config_.joint_rate_hz, config_.divider),
      frame_(model_, config_, clock_.joint_dt()),
      residual_(model_, config_.K_I, config_.differentiator_window),
      controller_(model_),
      gravity_(model_, config_.gravity),
      gravity_d_(model_, config_.gravity),
      normal_(ElasticTorqueGains::from(*model_, config_.gains)),
      floating_(normal_.with_zero_stiffness()),
      hold_(ElasticTorqueGains::from(*model_, config_.hold_gains)) {
  for (Eigen::VectorXd* v : {&theta_prev_, &tau_J_prev_, &theta_dot_, &tau_J_dot_, &tau_J_d_, &tau_J_d_dot_,
                             &theta_d_, &theta_d_dot_, &q_bar_, &g_bar_, &tau_, &qd_link_, &theta_hold_, &r_acting_,
                             &tau_prev_, &q_task_, &qd_task_, &qdd_task_, &qddd_task_, &q_now_})
    v->setZero(n_);
  r_delay_.setZero(n_, config_.reaction_delay_ticks + 1);
  state_delay_.assign(config_.reaction_delay_ticks + 1, OperationState::normal);
}

Status ElasticPipeline::set_payload(const Payload& load) noexcept {
  return frame_.switch_payload(clock_.joint_ticks(), load, residual_, controller_, gravity_, gravity_d_);
}

// ---- the tick --------------------------------------------------------------------------------

void ElasticPipeline::derivatives(const ElasticInput& in) noexcept {
  // joint-rate rates for (25) and the safe command, from an accepted sample (sized, finite,
  // plausible): backward differences over the real elapsed ticks since the last accepted one,
  // or the measured theta_dot
  const std::int64_t now = clock_.joint_ticks();
  const Map theta(in.theta, n_), tau_J(in.tau_J, n_);
  theta_dot_fresh_ = in.has_theta_dot || accepted_tick_ >= 0;
  if (accepted_tick_ >= 0) {
    const double per_second = static_cast<double>(clock_.joint_rate_hz()) / static_cast<double>(now - accepted_tick_);
    if (!in.has_theta_dot) theta_dot_ = (theta - theta_prev_) * per_second;
    tau_J_dot_ = (tau_J - tau_J_prev_) * per_second;
  }
  if (in.has_theta_dot) theta_dot_ = Map(in.theta_dot, n_);
  theta_prev_ = theta;
  tau_J_prev_ = tau_J;
  accepted_tick_ = now;
}

Status ElasticPipeline::high_level(const ElasticInput& in, bool restart, Detection& d) noexcept {
  const Map theta(in.theta, n_), tau_J(in.tau_J, n_), theta_dot(in.theta_dot, n_), qdd_d(in.qdd_d, n_);
  Status s;
  if (restart) {
    s = in.has_theta_dot ? residual_.reset(theta, tau_J, theta_dot) : residual_.reset(theta, tau_J);
    frame_.reset_detector();
    gravity_.reset();
    gravity_d_.reset();
    frozen_ = false;
    started_ = true;
    d = Detection{};
    // the joint level starts from the new state at once, whatever the delay line held
    std::fill(state_delay_.begin(), state_delay_.end(), OperationState::normal);
    r_delay_.setZero();
  } else {
    // h spans any bad samples since the last good high-level one
    const double h = static_cast<double>(clock_.joint_ticks() - last_good_high_tick_) / static_cast<double>(clock_.joint_rate_hz());
    s = in.has_theta_dot ? residual_.update(h, theta, tau_J, theta_dot) : residual_.update(h, theta, tau_J);
    if (s == Status::ok) {
      // the residual steps at its centre samples, by their own interval
      if (residual_.stepped()) frame_.judge(residual_.step(), residual_.q(), residual_.qd(), residual_.r());
      s = frame_.detect(clock_.joint_ticks(), h, residual_.q(), frame_.residual(), residual_.qd(), qdd_d, tau_J, d);
    }
    if (s == Status::ok) frame_.adopt_payload_estimate(clock_.joint_ticks(), residual_, controller_, gravity_, gravity_d_);
  }
  if (s == Status::ok) last_good_high_tick_ = clock_.joint_ticks();
  return s;
}

void ElasticPipeline::tick(const ElasticInput& in, ElasticOutput& out) noexcept {
  out.tick = clock_.joint_ticks();
  out.high_level = false;
  out.gravity_iterations = 0;
  Detection d = detection_;
  if (in.request != Request::none) pending_ = in.request;  // a request waits for the next high-level tick
  const bool restart = !started_ || (state() == OperationState::fault && pending_ == Request::reset);
  // only a measured velocity may explain a step (a differentiated one would let a growing jump
  // excuse itself); on a reset tick the position is not compared (the arm may have moved)
  const double* theta_dot = in.has_theta_dot ? in.theta_dot : nullptr;
  const SafetyFrame::Sample sample{in.sequence, in.theta, theta_dot, in.tau_J, clock_.joint_ticks() - accepted_tick_,
                                   !restart};
  Status s = frame_.admit(
      frame_.check_shape(in.n, {in.theta, in.tau_J, in.q_d, in.qd_d, in.qdd_d, in.qddd_d, theta_dot}), sample,
      in.deadline_missed);
  // a stale, jumped or out-of-range sample is not used at all, not even by the joint level
  if (frame_.usable()) {
    frame_.accept(sample);
    derivatives(in);
  } else {
    theta_dot_fresh_ = false;
  }
  if (s == Status::ok && (restart || clock_.high_level_due())) {
    s = high_level(in, restart, d);
    out.high_level = true;
  }
  // the supervisor steps at high-level ticks, and at once on bad input (which also answers, and
  // so clears, a waiting request: a reset asked during bad input is refused, not granted later)
  OperationState state = frame_.state();
  if (s != Status::ok || out.high_level) {
    state = frame_.step(out.tick, s, d, residual_.qd().cwiseAbs().maxCoeff(), pending_);
    pending_ = Request::none;
    detection_ = d;
  }
  // what the joint level acts on: the high level's state and r_EJ, reaction_delay_ticks old
  const int slots = static_cast<int>(state_delay_.size());
  state_delay_[delay_head_] = state;
  r_delay_.col(delay_head_) = frame_.residual();
  const int oldest = (delay_head_ + 1) % slots;
  const OperationState acting = state == OperationState::fault ? state : state_delay_[oldest];
  r_acting_ = r_delay_.col(oldest);
  delay_head_ = oldest;
  // command of the state and strategy; a g_bar that does not converge is a fault too
  state = frame_.act(
      out.tick, state, acting, d, s, [&](OperationState a) { return command(a, in, out); },
      [&] { safe_command(in, out); });
  // the torque-rate limit around the previous command (none before the first)
  out.saturated = frame_.limit(has_previous_command_ ? tau_prev_.data() : nullptr, tau_);
  tau_prev_ = tau_;
  has_previous_command_ = true;
  previous_state_ = state == OperationState::fault ? state : acting;
  // the brake goes with the hold the joint level is doing (strategy 0 never holds), or a fault
  const bool brake = state == OperationState::fault ||
                     (acting == OperationState::stopped && config_.strategy != Strategy::none);
  frame_.report(s, state, d, brake, frame_.residual(), tau_, out);
  out.trajectory_stopped = frozen_;
  for (int j = 0; j < n_; ++j) {
    out.theta_d[j] = theta_d_[j];
    out.tau_J_d[j] = tau_J_d_[j];
  }
  clock_.advance();
}

Status ElasticPipeline::command(OperationState state, const ElasticInput& in, ElasticOutput& out) noexcept {
  using S = OperationState;
  const Map theta(in.theta, n_), tau_J(in.tau_J, n_);
  const Strategy strategy = config_.strategy;
  const bool reacting = strategy != Strategy::none && state != S::normal;
  Guidance& guidance = frame_.guidance();
  if (state != S::normal) guidance.cancel_rejoin();
  out.gravity_iterations = 0;
  const ElasticTorqueGains* gains = &normal_;
  if (!reacting) {
    // NORMAL (or strategy 0): the flexible-joint feedforward of the desired link trajectory;
    // after a guided contact the task's sample shifted so that it starts where GUIDED left it
    frozen_ = false;
    q_task_ = Map(in.q_d, n_), qd_task_ = Map(in.qd_d, n_), qdd_task_ = Map(in.qdd_d, n_), qddd_task_ = Map(in.qddd_d, n_);
    if (previous_state_ == S::guided && strategy != Strategy::none) {
      // where GUIDED's motor reference left the arm, in the reference's terms: the motor position,
      // or the link's q = theta - K^-1 tau_J (the command goes on without a jump)
      q_now_ = guidance.q_ref();
      if (config_.reference == ReferenceKind::link) q_now_.array() -= tau_J.array() / gravity_.K().array();
      guidance.start_rejoin(q_now_, guidance.v_ref(), q_task_, qd_task_);
    }
    guidance.rejoin(clock_.joint_dt(), q_task_.data(), qd_task_.data(), qdd_task_.data(), qddd_task_.data());
    if (config_.reference == ReferenceKind::motor) {
      // the motor reference itself, gravity held by g_bar(theta_d)
      theta_d_ = q_task_;
      theta_d_dot_ = qd_task_;
      const Status g = gravity_d_.solve(theta_d_, q_bar_, tau_J_d_);
      out.gravity_iterations = gravity_d_.iterations();
      if (g != Status::ok) return g;
    } else if (Status s = controller_.feedforward(q_task_, qd_task_, qdd_task_, qddd_task_, tau_J_d_, tau_J_d_dot_,
                                                  theta_d_, theta_d_dot_);
               s != Status::ok) {
      return s;
    }
  } else {
    // every reaction holds gravity with g_bar(theta)
    const Status g = gravity_.solve(theta, q_bar_, g_bar_);
    out.gravity_iterations = gravity_.iterations();
    if (g != Status::ok) return g;
    if (!frozen_) theta_hold_ = theta_d_, frozen_ = true;  // the trajectory stops here
    if (state == S::stopped && previous_state_ != S::stopped) theta_hold_ = theta;  // hold where it stopped
    // strategy 4 re-entering REFLEX after floating: integrate from where the arm is, no step
    if (strategy == Strategy::admittance && state == S::reflex && previous_state_ != S::reflex && previous_state_ != S::normal)
      theta_hold_ = theta;
    theta_d_dot_.setZero();
    tau_J_d_ = g_bar_;
    if (state == S::guided) {
      // an intended contact: the admittance reference from where the motors were, tracked by (25)
      if (previous_state_ != S::guided) guidance.start(theta);
      guidance.step(clock_.joint_dt(), r_acting_);
      theta_d_ = guidance.q_ref();
      theta_d_dot_ = guidance.v_ref();
      theta_hold_ = theta_d_;  // an escalation to strategy 1's hold holds here
    } else if (state == S::stopped || strategy == Strategy::hold) {
      theta_d_ = theta_hold_;  // strategy 1 and STOPPED: high-gain position hold
      gains = &hold_;
    } else if (state == S::reflex && strategy == Strategy::reflex_torque) {
      tau_J_d_ += config_.K_R.cwiseProduct(r_acting_);  // reflex torque
      gains = &floating_;
    } else if (state == S::reflex && strategy == Strategy::admittance) {
      // admittance: theta_d_dot = K_R r_EJ, integrated at the joint rate
      theta_d_dot_ = config_.K_R.cwiseProduct(r_acting_);
      theta_hold_ += theta_d_dot_ * clock_.joint_dt();
      theta_d_ = theta_hold_;
    } else {
      gains = &floating_;  // strategy 2, and DISSIPATION for 2-4: float, damped on the motor side
    }
    if (gains == &floating_) theta_d_ = theta;
  }
  // (25), clamped to the torque limits
  if (Status s = elastic_torque(*gains, theta, theta_dot_, tau_J, tau_J_dot_, theta_d_, theta_d_dot_, tau_J_d_, tau_);
      s != Status::ok)
    return s;
  return tau_.allFinite() ? Status::ok : Status::not_finite;  // finite inputs can overflow the law
}

void ElasticPipeline::safe_command(const ElasticInput& in, ElasticOutput& out) noexcept {
  // hold gravity at the last finite theta, g_bar(theta) (the last iterate if it does not
  // converge), damped on the motor side only with a velocity from this tick's data
  (void)in;
  tau_.setZero();
  if (accepted_tick_ >= 0) {
    (void)gravity_.solve(theta_prev_, q_bar_, g_bar_);
    if (g_bar_.allFinite()) tau_ = g_bar_;
    out.gravity_iterations = gravity_.iterations();
  }
  if (theta_dot_fresh_) tau_.noalias() -= normal_.K_D.cwiseProduct(theta_dot_);
  if (!tau_.allFinite()) tau_.setZero();  // an overflowing term: no torque (and the brake)
}

}  // namespace safereflex
