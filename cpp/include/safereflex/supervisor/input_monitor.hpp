// Plausibility of each tick's measurement, beyond sizes and NaN/Inf, and of the loop's timing.
// Both pipelines run it every tick; a status other than ok puts the supervisor in FAULT in the
// same tick (gravity held, damped, brake requested), and leaving FAULT takes a reset.
//
//   what                      seen as                                         status
//   repeated sample           sequence number equal to (or below) the last     stale_input
//                             accepted one: a dropped frame re-delivered,
//                             a frozen bus, samples out of order
//   lost samples              sequence advanced by more than max_sample_gap    sample_gap
//                             (up to it, the rigid observers integrate over
//                             the real interval: gap * dt)
//   encoder jump              a step |q_j - q_j,last| over the time h since    implausible_input
//                             the last accepted sample that neither the
//                             measured velocity nor the rated speed explains:
//                             > h (2 max(|qd_j|, |qd_j,last|)
//                                  + max_speed_factor qd_max,j)
//   velocity out of range     |qd_j| > max_speed_factor * qd_max,j (measured   implausible_input
//                             velocities only: a differentiated one would let
//                             a growing jump excuse itself)
//   torque range              |tau_j| > max_torque_factor * tau_max,j          implausible_input
//                             (elastic: the measured tau_J; rigid: tau_applied)
//   overruns                  max_deadline_misses ticks in a row flagged       deadline_missed
//                             deadline_missed by the runner
//
// The sequence number is the drives' sample counter (or any count that advances by one per
// measurement); -1 means the caller has none, and the first two checks are off. Without it a
// frozen bus cannot be told from an arm at rest. A torque spike inside the sensor's range is not
// caught here: it enters the residual (docs/faults.md says what it does there).
//
// Real-time: the constructor validates and allocates; timing(), check() and accept() do not
// allocate and never throw.
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "safereflex/config_error.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

struct InputMonitorConfig {
  int max_sample_gap = 1;          // sequence advance a tick may span, >= 1 (elastic pipeline: 1)
  double max_speed_factor = 10.0;  // encoder jump: see the table above [-], >= 1 (inf: off)
  double max_torque_factor = 2.0;  // measured torque above factor * tau_max [-], >= 1 (inf: off)
  int max_deadline_misses = 3;     // overruns in a row that fault, >= 0 (0: never)

  // Throws ConfigError naming the field ("max_sample_gap": relative to this struct; a pipeline's
  // validate() reports it as "input.max_sample_gap") and the value.
  void validate() const;
};

class InputMonitor {
 public:
  InputMonitor(const InputMonitorConfig& config, const RobotModel& model);  // validates, allocates

  // Every tick: the runner's flag that the previous cycle overran. deadline_missed once
  // max_deadline_misses flags in a row are counted, else ok.
  Status timing(bool deadline_missed) noexcept;
  // A sample of the right size and finite: sequence (-1: none; below -1 is stale_input),
  // positions q, measured velocities qd and torques tau_measured (n entries; qd and tau_measured
  // may be nullptr; a |qd_j| above max_speed_factor * qd_max is implausible), the period dt [s],
  // the ticks since the accepted sample (the interval when there is no sequence), and whether
  // to compare positions with the accepted sample (false on a reset tick: the arm may have moved
  // during the fault). Stale and lost samples are judged against the last sample received,
  // accepted or not (so one bad sample does not make the next good one a gap), and a reset
  // does not forget it. The first check that fails, or ok.
  Status check(std::int64_t sequence, const double* q, const double* qd, const double* tau_measured, double dt,
               std::int64_t ticks_since_accepted, bool compare_position = true) noexcept;
  // A sample too broken to check (wrong size, NaN/Inf) was still received: its sequence number
  // counts for the stale and lost-sample checks of the next one.
  void note_sequence(std::int64_t sequence) noexcept {
    if (sequence > last_seen_) last_seen_ = sequence;
  }
  // The sample checked last was used: it becomes the reference of the next position check.
  void accept(std::int64_t sequence, const double* q, const double* qd) noexcept;

  // Samples since the accepted one, by sequence number (0 when the sequence is not given).
  std::int64_t advance() const noexcept { return advance_; }
  int misses_in_row() const noexcept { return misses_in_row_; }
  const InputMonitorConfig& config() const noexcept { return config_; }

 private:
  InputMonitorConfig config_;
  int n_;
  Eigen::VectorXd step_limit_rate_, torque_limit_, q_last_, qd_last_;  // [rad/s], [N m], [rad], [rad/s]
  std::int64_t last_seen_ = -1, accepted_sequence_ = -1, advance_ = 0;
  bool has_last_ = false;
  int misses_in_row_ = 0;
};

}  // namespace safereflex
