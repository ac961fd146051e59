#include "safereflex/supervisor/input_monitor.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {

void InputMonitorConfig::validate() const {
  if (max_sample_gap < 1)
    throw std::invalid_argument("input.max_sample_gap = " + std::to_string(max_sample_gap) + ": expected >= 1 sample");
  if (!(max_speed_factor >= 1.0))
    throw std::invalid_argument("input.max_speed_factor = " + detail::number(max_speed_factor) + ": expected >= 1 (inf: off)");
  if (!(max_torque_factor >= 1.0))
    throw std::invalid_argument("input.max_torque_factor = " + detail::number(max_torque_factor) +
                                ": expected >= 1 (inf: off)");
  if (max_deadline_misses < 0)
    throw std::invalid_argument("input.max_deadline_misses = " + std::to_string(max_deadline_misses) +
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
  misses_in_row_ = deadline_missed ? misses_in_row_ + 1 : 0;
  return config_.max_deadline_misses > 0 && misses_in_row_ >= config_.max_deadline_misses ? Status::deadline_missed
                                                                                          : Status::ok;
}

Status InputMonitor::check(std::int64_t sequence, const double* q, const double* qd, const double* tau_measured,
                           double dt, std::int64_t ticks_since_accepted) noexcept {
  advance_ = 0;
  std::int64_t steps = ticks_since_accepted > 0 ? ticks_since_accepted : 1;
  if (has_last_ && sequence >= 0 && last_sequence_ >= 0) {
    advance_ = sequence - last_sequence_;
    if (advance_ <= 0) return Status::stale_input;
    if (advance_ > config_.max_sample_gap) return Status::sample_gap;
    steps = advance_;
  }
  if (tau_measured != nullptr)
    for (int j = 0; j < n_; ++j)
      if (std::abs(tau_measured[j]) > torque_limit_[j]) return Status::implausible_input;
  if (has_last_) {
    const double h = static_cast<double>(steps) * dt;
    for (int j = 0; j < n_; ++j) {
      const double measured = qd != nullptr ? 2.0 * std::max(std::abs(qd[j]), std::abs(qd_last_[j])) : 0.0;
      if (std::abs(q[j] - q_last_[j]) > (measured + step_limit_rate_[j]) * h) return Status::implausible_input;
    }
  }
  return Status::ok;
}

void InputMonitor::accept(std::int64_t sequence, const double* q, const double* qd) noexcept {
  last_sequence_ = sequence;
  for (int j = 0; j < n_; ++j) q_last_[j] = q[j], qd_last_[j] = qd != nullptr ? qd[j] : 0.0;
  has_last_ = true;
}

}  // namespace safereflex
