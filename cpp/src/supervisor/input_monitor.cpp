#include "safereflex/supervisor/input_monitor.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {

void InputMonitorConfig::validate() const {
  // field paths relative to this struct: a pipeline's validate() puts "input." in front
  if (max_sample_gap < 1)
    throw ConfigError("max_sample_gap", "max_sample_gap = " + std::to_string(max_sample_gap) + ": expected >= 1 sample");
  if (!(max_speed_factor >= 1.0))
    throw ConfigError("max_speed_factor", "max_speed_factor = " + detail::number(max_speed_factor) + ": expected >= 1 (inf: off)");
  if (!(max_torque_factor >= 1.0))
    throw ConfigError("max_torque_factor", "max_torque_factor = " + detail::number(max_torque_factor) +
                                               ": expected >= 1 (inf: off)");
  if (max_deadline_misses < 0)
    throw ConfigError("max_deadline_misses", "max_deadline_misses = " + std::to_string(max_deadline_misses) +
                                                 ": expected >= 0 (0: never)");
}

InputMonitor::InputMonitor(const InputMonitorConfig& config, const RobotModel& model)
    : config_(config), n_(model.dof()) {
  config_.validate();
  // inf * anything stays inf (off); a joint without a limit has no check either
  step_limit_rate_ = (model.qd_max().array() * config_.max_speed_factor).matrix();
  torque_limit_ = (model.tau_max().array() * config_.max_torque_factor).matrix();
  q_last_.setZero(n_);
  qd_last_.setZero(n_);
}

Status InputMonitor::timing(bool deadline_missed) noexcept {
  if (!deadline_missed) misses_in_row_ = 0;
  else if (misses_in_row_ < (1 << 30)) ++misses_in_row_;  // saturates: no overflow however long it lasts
  return config_.max_deadline_misses > 0 && misses_in_row_ >= config_.max_deadline_misses ? Status::deadline_missed
                                                                                          : Status::ok;
}

Status InputMonitor::check(std::int64_t sequence, const double* q, const double* qd, const double* tau_measured,
                           double dt, std::int64_t ticks_since_accepted, bool compare_position) noexcept {
  advance_ = 0;
  if (sequence < -1) return Status::stale_input;  // not a counter value (-1: none)
  // stale and lost samples: against the last sample received, accepted or not
  if (sequence >= 0) {
    if (last_seen_ >= 0) {
      const std::int64_t d = sequence - last_seen_;
      if (d <= 0) return Status::stale_input;
      last_seen_ = sequence;
      if (d > config_.max_sample_gap) return Status::sample_gap;
    }
    last_seen_ = sequence;
    if (accepted_sequence_ >= 0) advance_ = sequence - accepted_sequence_;
  }
  if (qd != nullptr)  // a velocity beyond the bound is itself implausible (and would excuse any jump)
    for (int j = 0; j < n_; ++j)
      if (std::abs(qd[j]) > step_limit_rate_[j]) return Status::implausible_input;
  if (tau_measured != nullptr)
    for (int j = 0; j < n_; ++j)
      if (std::abs(tau_measured[j]) > torque_limit_[j]) return Status::implausible_input;
  if (has_last_ && compare_position) {
    const std::int64_t steps = advance_ > 0 ? advance_ : std::max<std::int64_t>(ticks_since_accepted, 1);
    const double h = static_cast<double>(steps) * dt;
    for (int j = 0; j < n_; ++j) {
      const double measured = qd != nullptr ? 2.0 * std::max(std::abs(qd[j]), std::abs(qd_last_[j])) : 0.0;
      if (std::abs(q[j] - q_last_[j]) > (measured + step_limit_rate_[j]) * h) return Status::implausible_input;
    }
  }
  return Status::ok;
}

void InputMonitor::accept(std::int64_t sequence, const double* q, const double* qd) noexcept {
  accepted_sequence_ = sequence;
  for (int j = 0; j < n_; ++j) q_last_[j] = q[j], qd_last_[j] = qd != nullptr ? qd[j] : 0.0;
  has_last_ = true;
}

}  // namespace safereflex
