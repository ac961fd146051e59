#include "safereflex/defaults.hpp"

namespace safereflex {

const char* to_string(Strategy s) noexcept {
  switch (s) {
    case Strategy::none: return "none";
    case Strategy::hold: return "hold";
    case Strategy::floating: return "floating";
    case Strategy::reflex_torque: return "reflex_torque";
    case Strategy::admittance: return "admittance";
  }
  return "unknown";
}

}  // namespace safereflex
