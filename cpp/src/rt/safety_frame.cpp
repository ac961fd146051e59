#include "safereflex/rt/safety_frame.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"
#include "safereflex/control/limits.hpp"
#include "safereflex/defaults.hpp"

namespace safereflex {

using detail::Bound;

SafetyFrameConfig SafetyFrameConfig::defaults(const RobotModel& model) {
  const int n = model.dof();
  SafetyFrameConfig c;
  c.K_I = Eigen::VectorXd::Constant(n, defaults::kResidualGain);
  c.detection = DetectionConfig::from_torque_limits(model, defaults::kThresholdFraction);
  c.supervisor.r_stop = defaults::r_stop(c.detection.r_low);
  c.tau_rate_max = Eigen::VectorXd::Constant(n, std::numeric_limits<double>::infinity());
  return c;
}

void SafetyFrameConfig::validate(const RobotModel& model) const {
  const int n = model.dof();
  if (n > kMaxDof)
    throw std::invalid_argument("model " + model.name() + " has " + std::to_string(n) +
                                " joints; the tick structs hold at most " + std::to_string(kMaxDof));
  detail::check_vector("K_I", K_I, n, Bound::positive, "[1/s]");
  detail::nested("detection", [&] { detection.validate(n); });
  detail::nested("supervisor", [&] { supervisor.validate(detection.r_low, detection.r_norm_low); });
  detail::check_vector("tau_rate_max", tau_rate_max, n, Bound::positive_or_inf, "[N m/s]");
  detail::nested("input", [&] { input.validate(); });
  detail::nested("classification", [&] { classification.validate(); });
  detail::nested("guidance", [&] { guidance.validate(n, detection.r_low); });
  validate_declared(declared, n);
  detail::nested("localization", [&] { localization.validate(model); });
}

SafetyFrame::SafetyFrame(std::shared_ptr<const RobotModel> model_ptr, const SafetyFrameConfig& config, double dt)
    : SafetyFrame(*model_ptr, model_ptr, config, dt) {}

SafetyFrame::SafetyFrame(const RobotModel& model, std::shared_ptr<const RobotModel> model_ptr,
                         const SafetyFrameConfig& config, double dt)
    : n_(model.dof()),
      dt_(dt),
      monitor_(detail::validated(config, model).input, model),
      detector_(config.detection, config.K_I),
      supervisor_(config.supervisor, config.detection.r_low, config.detection.r_norm_low, config.guidance.enabled),
      classifier_(config.classification, config.K_I),
      guidance_(config.guidance.resolved(config.detection.r_low)),
      declared_(model_ptr, config.declared),
      tracker_(model_ptr, config.localization),
      r_low_(config.detection.r_low),
      payload_(model_ptr, config.K_I),
      r_judged_(Eigen::VectorXd::Zero(model.dof())),
      shift_(Eigen::VectorXd::Zero(model.dof())),
      tau_max_(model.tau_max()),
      rate_step_(config.tau_rate_max * dt) {
  if (config.guidance.cartesian()) tool_.emplace(std::move(model_ptr));
}

Status SafetyFrame::check_shape(int given, std::initializer_list<const double*> arrays) const noexcept {
  if (given != n_) return Status::wrong_size;
  for (const double* v : arrays)
    if (v != nullptr)
      for (int j = 0; j < n_; ++j)
        if (!std::isfinite(v[j])) return Status::not_finite;
  return Status::ok;
}

Status SafetyFrame::admit(Status shape, const Sample& x, bool deadline_missed) noexcept {
  if (shape != Status::ok) monitor_.note_sequence(x.sequence);  // its sequence number still counts
  const Status timing = monitor_.timing(deadline_missed);      // counted on every tick
  const Status plausible = shape == Status::ok
                               ? monitor_.check(x.sequence, x.q, x.qd, x.tau, dt_, x.ticks_since_accepted, x.compare_position)
                               : shape;
  usable_ = plausible == Status::ok;
  return plausible != Status::ok ? plausible : timing;
}

void SafetyFrame::reset_detector() noexcept {
  detector_.reset();
  classifier_.reset();
  class_ = Classification{};
  class_event_ = false;
  over_level_ = false;
  match_ = DeclaredMatch{};
  declared_tick_ = -1;
  declared_kind_ = ContactClass::none;
  tracker_.reset();
  // the observers start again at r = 0: a running payload estimate has lost its data (one not
  // begun yet begins with the new observers)
  if (estimate_phase_ != EstimatePhase::pending) cancel_payload_estimate(last_tick_);
  r_judged_.setZero();
}

void SafetyFrame::log_estimate_end(std::int64_t tick, Status why, double mass) noexcept {
  Event e{tick, state(), state(), EventCause::payload_estimation, why};
  e.payload_mass = mass;
  supervisor_.events().push(e);
}

void SafetyFrame::cancel_payload_estimate(std::int64_t tick) noexcept {
  if (estimate_phase_ == EstimatePhase::off) return;
  estimate_phase_ = EstimatePhase::off;
  log_estimate_end(tick, Status::not_converged, 0.0);
}

Status SafetyFrame::start_payload_estimate(std::int64_t tick, double duration, double mass_max) noexcept {
  if (!(std::isfinite(duration) && duration > 0.0) || !(std::isfinite(mass_max) && mass_max > 0.0))
    return Status::bad_value;
  estimate_window_ = duration, mass_max_ = mass_max, estimate_elapsed_ = 0.0;
  estimate_phase_ = EstimatePhase::pending;
  estimate_pi_.setZero();
  supervisor_.events().push(Event{tick, state(), state(), EventCause::payload_estimation});
  return Status::ok;
}

void SafetyFrame::judge(double h, ConstVec q, ConstVec qd, ConstVec r) noexcept {
  r_judged_ = r;
  estimating_ = false;
  if (estimate_phase_ == EstimatePhase::off || estimate_phase_ == EstimatePhase::done) return;
  const Status s = estimate_phase_ == EstimatePhase::pending ? payload_.start(q, qd, r) : payload_.add(h, q, qd, r);
  if (s != Status::ok) return cancel_payload_estimate(last_tick_);
  if (estimate_phase_ == EstimatePhase::running) estimate_elapsed_ += h;
  estimate_phase_ = estimate_elapsed_ >= estimate_window_ - 1e-9 * estimate_window_ ? EstimatePhase::done
                                                                                      : EstimatePhase::running;
  payload_.current(estimate_pi_);
  if (std::abs(estimate_pi_[0]) <= mass_max_) {
    payload_.corrected(estimate_pi_, r_judged_);
    estimating_ = true;
  }
}

bool SafetyFrame::payload_estimated(std::int64_t tick, const Payload& current, Payload& next) noexcept {
  if (estimate_phase_ != EstimatePhase::done) return false;
  estimate_phase_ = EstimatePhase::off;
  PayloadEstimate est;
  InertialVector added;
  const bool fitted = payload_.estimate(est, &added) == Status::ok && est.valid && added.allFinite();
  // the load after it: the current one plus the estimate, in inertial-parameter space (a negative
  // estimate takes mass off: a put-down). A total within the estimate's noise of no mass (3
  // standard deviations, or 1 % of the estimate) is none; a total that is no real body (what a
  // put-down of part of a load leaves of the inertia) is taken as a point mass at its centre.
  const InertialVector total = inertial_parameters(current.mass, current.com, current.I_com) + added;
  const bool none = total[0] <= std::max({3.0 * est.mass_std, 0.01 * std::abs(est.mass), 1e-6});
  if (!fitted || std::abs(est.mass) > mass_max_ || (total[0] < 0.0 && !none)) {
    log_estimate_end(tick, Status::bad_value, est.mass);
    return false;
  }
  if (none) {
    next = Payload{};
  } else if (consistency_margin(total) > 0.0) {
    const RigidBodyInertia b = rigid_body_inertia(total);
    next = Payload{b.mass, b.com, 0.5 * (b.I_com + b.I_com.transpose())};
  } else {
    next = Payload{total[0], total.segment<3>(1) / total[0], Eigen::Matrix3d::Zero()};
  }
  shift_.noalias() = payload_.Phi() * added;  // the observer's residual becomes that of the loaded model
  return true;
}

Status SafetyFrame::detect(std::int64_t tick, double h, ConstVec q, ConstVec r, ConstVec qd, ConstVec qdd_d,
                           ConstVec tau, Detection& d) noexcept {
  last_tick_ = tick;
  const Status s = detector_.update(h, r, qd, qdd_d, tau, d);
  if (s != Status::ok) return s;
  const std::int64_t decided_before = class_.decided_tick;
  const Eigen::VectorXd& th = detector_.threshold();
  classifier_.update(tick, h, r, qd, d, th, class_);
  // the collision level moves with the contact level's dynamic part
  const Eigen::VectorXd& level = guidance_.config().r_collision;
  over_level_ = false;
  for (int j = 0; j < n_; ++j) over_level_ |= std::abs(r[j]) > level[j] + (th[j] - r_low_[j]);
  if (tool_ && d.collision) over_level_ |= over_tool_level(q, r);
  // while a declaration is active it decides the class of a flagged contact, sample by sample
  match_ = DeclaredMatch{};
  if (d.collision) match_ = declared_.match(static_cast<double>(tick) * dt_, q, r, d.isolated_link);
  if (match_.any_active && d.collision) {
    // once outside (beyond its bound, or past the collision level) the contact stays a collision
    // for the episode
    const bool inside = match_.slot >= 0 && !over_level_ && declared_kind_ != ContactClass::collision;
    const ContactClass kind = inside ? ContactClass::intended : ContactClass::collision;
    if (declared_tick_ < 0 || kind != declared_kind_) declared_tick_ = tick, declared_kind_ = kind;
    class_.kind = kind;
    class_.rule = inside ? ClassRule::declared : ClassRule::undeclared;
    class_.decided_tick = declared_tick_;
  } else if (class_.kind == ContactClass::none) {
    declared_tick_ = -1, declared_kind_ = ContactClass::none;
  } else if (declared_tick_ >= 0) {  // the flag dropped within the episode: the declared class stays
    class_.kind = declared_kind_;
    class_.rule = declared_kind_ == ContactClass::intended ? ClassRule::declared : ClassRule::undeclared;
    class_.decided_tick = declared_tick_;
  }
  if (class_.decided_tick >= 0 && class_.decided_tick != decided_before) class_event_ = true;
  tracker_.update(tick, q, r, d);
  return s;
}

bool SafetyFrame::over_tool_level(ConstVec q, ConstVec r) noexcept {
  const GuidanceConfig& g = guidance_.config();
  ContactEstimate w;
  if (tool_->identify(q, r, n_ - 1, g.tool_point, ContactModel::wrench, w) != Status::ok) return false;
  for (int i = 0; i < 3; ++i)
    if (std::abs(w.force[i]) > g.force_collision[i] || std::abs(w.moment[i]) > g.moment_collision[i]) return true;
  return false;
}

OperationState SafetyFrame::step(std::int64_t tick, Status input, const Detection& d, double qd_abs_max,
                                 Request request) noexcept {
  // the `classified` event comes after the transition that began the contact (NORMAL -> REFLEX at
  // the flag, when the class is decided at the flag) and before the one the class causes (GUIDED)
  auto log_class = [&] {
    const OperationState now = supervisor_.state();
    Event e{tick, now, now, EventCause::classified, Status::ok, d.joint, d.isolated_link, d.peak};
    e.kind = class_.kind;
    supervisor_.events().push(e);
    class_event_ = false;
  };
  if (class_event_ && supervisor_.state() != OperationState::normal) log_class();
  const ClassifierConfig& c = classifier_.config();
  const ContactVerdict verdict{class_.kind, over_level_, class_.jump >= c.impact_level - c.onset_fraction,
                               class_.rule == ClassRule::declared};
  const OperationState state = supervisor_.step(tick, input, d, qd_abs_max, request, verdict);
  if (class_event_) log_class();
  return state;
}

void SafetyFrame::log_payload(std::int64_t tick, const Payload& load) noexcept {
  Event e{tick, state(), state(), EventCause::payload};
  e.payload_mass = load.mass;
  supervisor_.events().push(e);
}

bool SafetyFrame::limit(const double* rate_reference, OutVec tau) const noexcept {
  bool clamped = false;
  if (rate_reference != nullptr) clamped |= limit_rate(ConstVectorMap(rate_reference, n_), rate_step_, tau);
  clamped |= saturate(tau_max_, tau);
  return clamped;
}

void SafetyFrame::report(Status status, OperationState state, const Detection& d, bool brake, ConstVec r, ConstVec tau,
                         TickReport& out) const noexcept {
  out.status = status;
  out.state = state;
  out.collision = d.collision;
  out.over = d.over;
  out.brake = brake;
  out.joint = d.joint;
  out.isolated_link = d.isolated_link;
  out.peak = d.peak;
  out.r_norm = r.norm();
  out.kind = class_.kind;
  out.kind_rule = class_.rule;
  out.decided_tick = class_.decided_tick;
  out.over_collision_level = over_level_;
  out.rejoining = guidance_.rejoining();
  out.declared_slot = class_.rule == ClassRule::declared ? match_.slot : -1;
  out.estimating_payload = estimating_;
  out.contact = tracker_.report();
  const Eigen::VectorXd& th = detector_.threshold();
  for (int j = 0; j < n_; ++j) {
    out.tau_cmd[j] = tau[j];
    out.r[j] = r[j];
    out.threshold[j] = th[j];
  }
}

}  // namespace safereflex
