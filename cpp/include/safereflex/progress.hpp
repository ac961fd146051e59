// How far a long offline C++ loop is, for another thread to read (a progress display): the
// simulators (sim/simulation.hpp, in joint ticks) and the batch functions of the Python bindings
// over a log (detect, momentum_residual, energy_signal, elastic_residual, in samples). The loop
// sets `total` before its first step and stores `done` after each (relaxed atomic stores, no
// allocation); a reader takes done / total as the fraction done. Not real-time code.
#pragma once

#include <atomic>
#include <cstdint>

namespace safereflex {

struct SimulationProgress {
  std::atomic<std::int64_t> done{0};
  std::atomic<std::int64_t> total{0};

  // Before a run of `steps` steps: nothing done yet.
  void start(std::int64_t steps) noexcept {
    done.store(0, std::memory_order_relaxed);
    total.store(steps, std::memory_order_relaxed);
  }
  // After step k (0-based) of the run.
  void step_done(std::int64_t k) noexcept { done.store(k + 1, std::memory_order_relaxed); }
};

}  // namespace safereflex
