#include "safereflex/rt/tick_clock.hpp"

#include <string>

#include "safereflex/config_error.hpp"

namespace safereflex {

TickClock::TickClock(std::int64_t joint_rate_hz, int divider) : rate_(joint_rate_hz), divider_(divider) {
  if (joint_rate_hz < 1)
    throw ConfigError("joint_rate_hz", "joint_rate_hz = " + std::to_string(joint_rate_hz) + ": expected an integer rate >= 1 Hz");
  if (divider < 1) throw ConfigError("divider", "divider = " + std::to_string(divider) + ": expected >= 1");
}

}  // namespace safereflex
