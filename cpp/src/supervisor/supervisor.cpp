#include "safereflex/supervisor/supervisor.hpp"

#include <stdexcept>

#include "../config_checks.hpp"

namespace safereflex {

const char* to_string(OperationState s) noexcept {
  switch (s) {
    case OperationState::normal: return "normal";
    case OperationState::reflex: return "reflex";
    case OperationState::dissipation: return "dissipation";
    case OperationState::stopped: return "stopped";
    case OperationState::fault: return "fault";
    case OperationState::guided: return "guided";
  }
  return "unknown";
}

const char* to_string(EventCause c) noexcept {
  switch (c) {
    case EventCause::collision: return "collision";
    case EventCause::residual_low: return "residual_low";
    case EventCause::motion_stopped: return "motion_stopped";
    case EventCause::renewed_contact: return "renewed_contact";
    case EventCause::resume: return "resume";
    case EventCause::resume_refused: return "resume_refused";
    case EventCause::fault: return "fault";
    case EventCause::reset: return "reset";
    case EventCause::reset_refused: return "reset_refused";
    case EventCause::classified: return "classified";
    case EventCause::guided: return "guided";
    case EventCause::collision_level: return "collision_level";
    case EventCause::escalated: return "escalated";
    case EventCause::released: return "released";
    case EventCause::declared_contact: return "declared_contact";
    case EventCause::payload: return "payload";
    case EventCause::payload_estimation: return "payload_estimation";
  }
  return "unknown";
}

// ---- EventLog --------------------------------------------------------------------------------

EventLog::EventLog(std::size_t capacity) : buffer_(capacity) {
  if (capacity == 0) throw std::invalid_argument("event_capacity = 0: expected at least 1 event");
}

void EventLog::push(const Event& e) noexcept {
  if (size_ == buffer_.size()) {
    ++dropped_;
    return;
  }
  buffer_[(head_ + size_) % buffer_.size()] = e;
  ++size_;
}

bool EventLog::pop(Event& e) noexcept {
  if (size_ == 0) return false;
  e = buffer_[head_];
  head_ = (head_ + 1) % buffer_.size();
  --size_;
  return true;
}

// ---- Supervisor ------------------------------------------------------------------------------

void SupervisorConfig::validate(const Eigen::VectorXd& r_low, double r_norm_low) const {
  detail::check_scalar("r_stop", r_stop, detail::Bound::positive, "[N m]");
  detail::check_scalar("qd_stop", qd_stop, detail::Bound::positive, "[rad/s]");
  if (event_capacity == 0) throw ConfigError("event_capacity", "event_capacity = 0: expected at least 1 event");
  // ||r|| <= r_stop must mean every |r_j| is under its threshold, or the reflex could end mid-contact
  if (r_low.size() > 0 && !(r_stop < r_low.minCoeff()))
    throw ConfigError("r_stop", "r_stop = " + detail::number(r_stop) +
                                    ": expected below the smallest detection threshold r_low = " +
                                    detail::number(r_low.minCoeff()) + " [N m]");
  if (!(r_stop < r_norm_low))
    throw ConfigError("r_stop", "r_stop = " + detail::number(r_stop) + ": expected below the norm threshold r_norm_low = " +
                                    detail::number(r_norm_low) + " [N m]");
}

namespace {
const SupervisorConfig& validated(const SupervisorConfig& c, const Eigen::VectorXd& r_low, double r_norm_low) {
  c.validate(r_low, r_norm_low);
  return c;
}
}  // namespace

Supervisor::Supervisor(const SupervisorConfig& config, const Eigen::VectorXd& r_low, double r_norm_low, bool guide)
    : config_(validated(config, r_low, r_norm_low)), guide_(guide), log_(config.event_capacity) {}

void Supervisor::go(std::int64_t tick, OperationState to, EventCause cause, const Detection& d, Status s) noexcept {
  log_.push(Event{tick, state_, to, cause, s, d.joint, d.isolated_link, d.peak});
  state_ = to;
}

OperationState Supervisor::step(std::int64_t tick, Status input, const Detection& d, double qd_abs_max,
                                Request request, const ContactVerdict& contact) noexcept {
  using S = OperationState;
  // bad input: FAULT at once, from any state (one event on entry)
  if (input != Status::ok) {
    guidable_ = false;
    if (state_ != S::fault) go(tick, S::fault, EventCause::fault, Detection{}, input);
    if (request == Request::reset) go(tick, S::fault, EventCause::reset_refused, Detection{}, input);
    if (request == Request::resume) go(tick, S::fault, EventCause::resume_refused, Detection{}, input);
    return state_;
  }
  // requests that do not fit the state are refused and logged
  if (request == Request::reset && state_ != S::fault) go(tick, state_, EventCause::reset_refused, d);
  if (request == Request::resume && state_ != S::stopped) go(tick, state_, EventCause::resume_refused, d);
  const bool renewed = d.collision && d.over;
  // the contact that left NORMAL stays guidable until it is a collision or its episode is over
  if (contact.kind == ContactClass::collision || (contact.kind == ContactClass::none && last_kind_ != ContactClass::none))
    if (state_ != S::guided) guidable_ = false;
  last_kind_ = contact.kind;
  const bool guide = guide_ && guidable_ && contact.kind == ContactClass::intended && !contact.over_collision_level;
  switch (state_) {
    case S::normal:
      if (d.collision && contact.declared && !contact.over_collision_level) {
        if (d.rising) go(tick, S::normal, EventCause::declared_contact, d);  // expected: the task goes on
      } else if (d.collision) {
        // a declared contact past the collision level: the level is what fired; never guided
        const bool level = contact.declared && contact.over_collision_level;
        go(tick, S::reflex, level ? EventCause::collision_level : EventCause::collision, d);
        guidable_ = !contact.over_collision_level;
      }
      break;
    case S::reflex:
      if (d.rising) go(tick, S::reflex, EventCause::collision, d);
      else if (guide) go(tick, S::guided, EventCause::guided, d);
      else if (d.r_norm <= config_.r_stop) go(tick, S::dissipation, EventCause::residual_low, d);
      break;
    case S::dissipation:
      if (guide) go(tick, S::guided, EventCause::guided, d);
      else if (renewed) go(tick, S::reflex, EventCause::renewed_contact, d);
      else if (qd_abs_max <= config_.qd_stop) go(tick, S::stopped, EventCause::motion_stopped, d);
      break;
    case S::guided:
      // escalation first: a guided contact that stops looking intended gets the reflex now
      if (contact.over_collision_level) go(tick, S::reflex, EventCause::collision_level, d);
      else if (contact.impact || (contact.kind != ContactClass::intended && contact.kind != ContactClass::none))
        go(tick, S::reflex, EventCause::escalated, d);
      else if (contact.kind == ContactClass::none && !d.collision && !d.over) go(tick, S::normal, EventCause::released, d);
      if (state_ != S::guided) guidable_ = false;
      break;
    case S::stopped:
      if (renewed) {
        if (request == Request::resume) go(tick, S::stopped, EventCause::resume_refused, d);
        go(tick, S::reflex, EventCause::renewed_contact, d);
      } else if (request == Request::resume)
        go(tick, d.collision || d.over ? S::stopped : S::normal,
           d.collision || d.over ? EventCause::resume_refused : EventCause::resume, d);
      break;
    case S::fault:
      if (request == Request::reset) go(tick, S::normal, EventCause::reset, d);
      break;
  }
  return state_;
}

}  // namespace safereflex
