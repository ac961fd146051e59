// The event log of a closed-loop SimulationTrace (sim/simulation.hpp) as the reaction tests read
// it (test_guidance.cpp, test_declared_contact.cpp): the state changes without the `classified`
// events, and one printed line of every event with its time.
#pragma once

#include <cstdio>
#include <vector>

#include "safereflex/sim/simulation.hpp"

namespace safereflex::testing {

inline std::vector<EventCause> causes_without_classified(const SimulationTrace& tr) {
  std::vector<EventCause> c;
  for (const Event& e : tr.events)
    if (e.cause != EventCause::classified) c.push_back(e.cause);
  return c;
}

inline void print_events(const char* what, const SimulationTrace& tr) {
  std::printf("%s:", what);
  for (const Event& e : tr.events)
    std::printf(" %s@%.3f%s%s", to_string(e.cause), e.tick * tr.joint_dt, e.cause == EventCause::classified ? "=" : "",
                e.cause == EventCause::classified ? to_string(e.kind) : "");
  std::printf("; final %s\n", to_string(tr.state.back()));
}

}  // namespace safereflex::testing
