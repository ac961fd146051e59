// The limits every torque command passes through before it leaves a pipeline (rt/safety_frame.hpp
// applies them): the torque-rate limit, then the torque limits. Real-time: no allocation.
#pragma once

#include "safereflex/common.hpp"

namespace safereflex {

// Clamp each tau_i to [-tau_max,i, tau_max,i] (+inf: no limit); returns true if any was clamped.
bool saturate(ConstVec tau_max, OutVec tau);
// Torque-rate limit: clamp each tau_i to [tau_prev,i - max_step,i, tau_prev,i + max_step,i]
// (max_step = rate limit * period; +inf: no limit); returns true if any was clamped. With
// tau_prev within the torque limits, a saturated tau stays within them.
bool limit_rate(ConstVec tau_prev, ConstVec max_step, OutVec tau);

}  // namespace safereflex
