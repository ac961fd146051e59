// Status codes returned by every per-cycle (real-time) call in safereflex.
//
// Real-time calls never throw: they report bad input through a Status that the caller cannot
// silently drop ([[nodiscard]] on the type). Construction-time calls (model loading, workspace
// creation) throw std::invalid_argument / std::runtime_error with a message instead.
#pragma once

namespace safereflex {

enum class [[nodiscard]] Status {
  ok = 0,
  wrong_size,    // an input or output vector/matrix does not have the model's size
  not_finite,    // an input holds NaN or Inf
  singular,      // a matrix that must be positive definite was not (e.g. M(q) in forward dynamics)
  bad_time,      // a time step that is not finite and > 0
  not_started,   // an update before the first reset
  not_converged, // a bounded iteration stopped before its tolerance (e.g. the elastic gravity g_bar(theta))
  stale_input,   // a sample whose sequence number did not advance: repeated (a dropped frame) or out of order
  sample_gap,    // the sequence number jumped by more than the samples a tick may span
  implausible_input,  // an encoder jump (faster than the joint can move) or a torque beyond the sensor's range
  deadline_missed,    // the loop overran its period too many times in a row
  bad_value,          // a parameter outside its range, refused by a real-time setter (a declared contact's cone, bound, window)
};

// Human-readable name of a status, e.g. "wrong_size". Real-time safe (returns a literal).
const char* to_string(Status s) noexcept;

}  // namespace safereflex
