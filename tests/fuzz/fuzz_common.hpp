// Shared pieces of the libFuzzer targets (docs/fuzzing.md):
//  - Bytes: reads the fuzzer's input as a stream of small decisions (a byte that is 0 once the
//    input is used up, so every input is a valid program) and of doubles biased towards the
//    values that break numerical code (NaN, +-Inf, +-DBL_MAX, denormals, 1e300, ...);
//  - the invariants every tick must keep, checked with require(), which prints what failed and
//    aborts, so that libFuzzer saves the input as a crash;
//  - guarded(): runs a construction-time call and lets only the exceptions its contract names
//    (std::invalid_argument, std::runtime_error) through as "refused"; anything else is a finding;
//  - set_sequence / set_deadline_missed / relax_input_checks / set_max_sample_gap: fill the
//    fields of the input monitor (tick structs, configs) when the library's headers have them,
//    and do nothing otherwise (the harnesses compile either way).
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <typeinfo>

#include "safereflex/model/builtin_models.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/rt/elastic_pipeline.hpp"
#include "safereflex/rt/rigid_pipeline.hpp"

namespace safereflex::fuzz {

// Print and abort: libFuzzer reports a deadly signal and writes the input to crash-<sha1>.
[[noreturn]] inline void fail(const char* what, long tick, int joint, double value) {
  std::fprintf(stderr, "\nINVARIANT VIOLATED at tick %ld, joint %d (value %.17g): %s\n", tick, joint, value, what);
  std::abort();
}
inline void require(bool ok, const char* what, long tick = -1, int joint = -1, double value = 0.0) {
  if (!ok) fail(what, tick, joint, value);
}

// Runs f(); returns true if it returned, false if it threw one of the exceptions its contract
// allows. Any other exception type aborts with its type name and message.
template <class F>
bool guarded(F&& f) {
  try {
    f();
    return true;
  } catch (const std::invalid_argument&) {
    return false;
  } catch (const std::runtime_error&) {
    return false;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "\nUNEXPECTED EXCEPTION %s: %s\n", typeid(e).name(), e.what());
    std::abort();
  } catch (...) {
    std::fprintf(stderr, "\nUNEXPECTED EXCEPTION of a type not derived from std::exception\n");
    std::abort();
  }
}

class Bytes {
 public:
  Bytes(const std::uint8_t* data, std::size_t size) : p_(data), end_(data + size) {}
  bool empty() const { return p_ == end_; }
  std::uint8_t u8() { return p_ == end_ ? 0 : *p_++; }
  std::int8_t i8() { return static_cast<std::int8_t>(u8()); }
  std::int16_t i16() { return static_cast<std::int16_t>(u8() | (u8() << 8)); }

  // One double: special values first (each one selector byte), then raw IEEE bits, then a
  // 16-bit mantissa times a power of ten in 1e-7 .. 1e2 (the physically plausible range).
  double value() {
    constexpr double inf = std::numeric_limits<double>::infinity();
    constexpr double dmax = std::numeric_limits<double>::max();
    const std::uint8_t sel = u8();
    switch (sel) {
      case 0: return 0.0;
      case 1: return std::numeric_limits<double>::quiet_NaN();
      case 2: return inf;
      case 3: return -inf;
      case 4: return dmax;
      case 5: return -dmax;
      case 6: return std::numeric_limits<double>::denorm_min();
      case 7: return -std::numeric_limits<double>::denorm_min();
      case 8: return 1e300;
      case 9: return -1e300;
      case 10: return 1e15;
      case 11: return -1e15;
      case 12: {
        std::uint64_t bits = 0;
        for (int i = 0; i < 8; ++i) bits |= static_cast<std::uint64_t>(u8()) << (8 * i);
        double x;
        std::memcpy(&x, &bits, sizeof x);
        return x;
      }
      case 13: return -std::numeric_limits<double>::quiet_NaN();
      case 14: return std::numeric_limits<double>::signaling_NaN();
      case 15: return std::numeric_limits<double>::min();
      default: {
        static constexpr double scale[10] = {1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0};
        return static_cast<double>(i16()) * scale[(sel - 16) % 10];
      }
    }
  }

 private:
  const std::uint8_t* p_;
  const std::uint8_t* end_;
};

// --- optional tick-struct fields (present in newer headers) ---------------------------------
template <class T>
auto set_sequence(T& in, std::int64_t s, int) -> decltype(in.sequence = s, void()) {
  in.sequence = s;
}
template <class T>
void set_sequence(T&, std::int64_t, long) {}
template <class T>
auto set_deadline_missed(T& in, bool m, int) -> decltype(in.deadline_missed = m, void()) {
  in.deadline_missed = m;
}
template <class T>
void set_deadline_missed(T&, bool, long) {}

// Plausibility checks of the input monitor (supervisor/input_monitor.hpp) off: lets the fuzzer
// reach the numerics with huge but finite values. Does nothing where the config has no `input`.
template <class C>
auto relax_input_checks(C& c, int)
    -> decltype(c.input.max_speed_factor = 0.0, c.input.max_torque_factor = 0.0, void()) {
  c.input.max_speed_factor = std::numeric_limits<double>::infinity();
  c.input.max_torque_factor = std::numeric_limits<double>::infinity();
}
template <class C>
void relax_input_checks(C&, long) {}
template <class C>
auto set_max_sample_gap(C& c, int gap, int) -> decltype(c.input.max_sample_gap = gap, void()) {
  c.input.max_sample_gap = gap;
}
template <class C>
void set_max_sample_gap(C&, int, long) {}

// --- invariants -------------------------------------------------------------------------------
// every enumerator named, so that a new state is a -Wswitch warning here, not a false invariant
inline bool valid_state(OperationState s) {
  switch (s) {
    case OperationState::normal:
    case OperationState::reflex:
    case OperationState::dissipation:
    case OperationState::stopped:
    case OperationState::fault:
    case OperationState::guided: return true;
  }
  return false;
}

// What every tick of either pipeline must give (rt/*.hpp contracts, docs/fuzzing.md):
//  bad input (wrong n, NaN/Inf)   -> status != ok
//  status != ok                   -> state FAULT
//  FAULT                          -> brake requested
//  always                         -> a known state, the same as the pipeline's, and a finite
//                                    command within +-tau_max on every joint
template <class Out>
void check_tick(const RobotModel& model, const Out& out, OperationState pipeline_state, std::int64_t expected_tick,
                bool bad_input) {
  const long t = static_cast<long>(expected_tick);
  const auto require = [&](bool ok, const char* what, long tick, int joint = -1, double value = 0.0) {
    if (ok) return;
    std::fprintf(stderr, "\noutput of tick %ld: status %s, state %s, brake %d, bad input %d; pipeline state %s\n", tick,
                 to_string(out.status), valid_state(out.state) ? to_string(out.state) : "?", out.brake ? 1 : 0,
                 bad_input ? 1 : 0, valid_state(pipeline_state) ? to_string(pipeline_state) : "?");
    fail(what, tick, joint, value);
  };
  require(out.tick == expected_tick, "output tick index is not the number of ticks done", t);
  require(valid_state(out.state), "output state is not a known OperationState", t, -1, static_cast<int>(out.state));
  require(out.state == pipeline_state, "output state differs from the pipeline's state()", t);
  if (bad_input) require(out.status != Status::ok, "bad input (wrong size or NaN/Inf) reported status ok", t);
  if (out.status != Status::ok) require(out.state == OperationState::fault, "non-ok status without state FAULT", t);
  if (out.state == OperationState::fault) require(out.brake, "FAULT without a brake request", t);
  if (out.state == OperationState::guided) require(!out.brake, "GUIDED with a brake request", t);
  const Eigen::VectorXd& tau_max = model.tau_max();
  for (int j = 0; j < model.dof(); ++j) {
    require(std::isfinite(out.tau_cmd[j]), "torque command not finite", t, j, out.tau_cmd[j]);
    require(std::abs(out.tau_cmd[j]) <= tau_max[j], "torque command outside +-tau_max", t, j, out.tau_cmd[j]);
  }
}

// Every event the log holds names known states; drains it. (Causes are not checked: the enum may
// grow.) With SAFEREFLEX_FUZZ_TRACE set, prints each event: to see what a seed reaches.
inline void drain_events(EventLog& log) {
  static const bool trace = std::getenv("SAFEREFLEX_FUZZ_TRACE") != nullptr;
  Event e;
  while (log.pop(e)) {
    require(valid_state(e.from) && valid_state(e.to), "event with an unknown state", static_cast<long>(e.tick));
    if (trace)
      std::fprintf(stderr, "  tick %ld: %s -> %s (%s, status %s)\n", static_cast<long>(e.tick), to_string(e.from),
                   to_string(e.to), to_string(e.cause), to_string(e.status));
  }
}

// The built-in lwr3 (7 joints, with drive parameters), loaded once per process.
inline std::shared_ptr<const RobotModel> lwr3() {
  static const std::shared_ptr<const RobotModel> model =
      std::make_shared<const RobotModel>(builtin_model("lwr3", SAFEREFLEX_FUZZ_MODEL_DIR));
  return model;
}

inline Request request_of(std::uint8_t b) {
  switch (b & 3) {
    case 1: return Request::resume;
    case 2: return Request::reset;
    default: return Request::none;
  }
}

}  // namespace safereflex::fuzz
