#include "safereflex/status.hpp"

namespace safereflex {

const char* to_string(Status s) noexcept {
  switch (s) {
    case Status::ok: return "ok";
    case Status::wrong_size: return "wrong_size";
    case Status::not_finite: return "not_finite";
    case Status::singular: return "singular";
    case Status::bad_time: return "bad_time";
    case Status::not_started: return "not_started";
    case Status::not_converged: return "not_converged";
    case Status::stale_input: return "stale_input";
    case Status::sample_gap: return "sample_gap";
    case Status::implausible_input: return "implausible_input";
    case Status::deadline_missed: return "deadline_missed";
    case Status::bad_value: return "bad_value";
  }
  return "unknown";
}

}  // namespace safereflex
