// A deterministic periodic loop for the 1 ms (rigid) or 333 us (elastic joint level) cycle.
//
//   PeriodicRunner runner(options);           // not real-time: allocates nothing later
//   RunnerSetup setup = runner.prepare();     // on the loop's thread: SCHED_FIFO, mlockall, CPU pin
//   RunnerReport report = runner.run(cycles, [&](const CycleInfo& c) {
//     input.deadline_missed = c.previous_missed;   // hand overruns to the supervisor
//     pipeline.tick(input, output);
//     return true;                                 // false ends the loop
//   });
//
// Timing: the k-th cycle is released at start + k * period, by clock_nanosleep on
// CLOCK_MONOTONIC with an absolute wake time (no drift from relative sleeps). A cycle misses its
// deadline when its step ends after the next release. A late cycle is not made up for by a
// burst: when a step overruns by whole periods, the releases it covered are counted as
// skipped and the loop goes on at the next release in the future. The pipelines count
// misses in a row (input.deadline_missed) and go to FAULT, a safe stop with the brake, after
// InputMonitorConfig::max_deadline_misses of them. One long stall is one miss: what catches
// it is the drives' sample counter in input.sequence, which advanced during the stall
// (sample_gap); CycleInfo::release is the count a drive clocked by the releases would show.
//
// prepare() asks for what a real-time loop wants and reports what it got, never failing:
// SCHED_FIFO at the given priority (needs root or CAP_SYS_NICE, and a kernel that grants RT
// time to the cgroup), mlockall(MCL_CURRENT | MCL_FUTURE) (needs RLIMIT_MEMLOCK or
// CAP_IPC_LOCK), and pinning to one CPU. Each refusal is reported with the errno text.
//
// run() is real-time safe when step is: it does no allocation, takes no lock, reads only
// CLOCK_MONOTONIC and fills two fixed-size histograms (1 us bins up to 2 ms, then an overflow
// bin that keeps the maximum exactly).
#pragma once

#include <time.h>

#include <algorithm>
#include <array>
#include <cstdint>

namespace safereflex {

// Fixed-bin latency histogram [ns]: bins of 1 us from 0 to kBins us, one overflow bin.
class LatencyHistogram {
 public:
  static constexpr int kBins = 2000;
  static constexpr std::int64_t kBinNs = 1000;

  void add(std::int64_t ns) noexcept {
    ns = std::max<std::int64_t>(ns, 0);
    const std::int64_t bin = std::min<std::int64_t>(ns / kBinNs, kBins);
    ++counts_[static_cast<std::size_t>(bin)];
    ++count_;
    sum_ += static_cast<double>(ns);
    max_ = std::max(max_, ns);
  }
  std::int64_t count() const noexcept { return count_; }
  std::int64_t max_ns() const noexcept { return max_; }
  double mean_ns() const noexcept { return count_ ? sum_ / static_cast<double>(count_) : 0.0; }
  // Upper edge of the bin holding the p-quantile (0 < p <= 1) [ns]; the maximum if it is in
  // the overflow bin.
  std::int64_t quantile_ns(double p) const noexcept;
  // Count of bin b (0..kBins; kBins is the overflow bin).
  std::int64_t bin(int b) const noexcept { return counts_[static_cast<std::size_t>(b)]; }

 private:
  std::array<std::int64_t, kBins + 1> counts_{};
  std::int64_t count_ = 0, max_ = 0;
  double sum_ = 0.0;
};

struct RunnerOptions {
  double period = 1e-3;           // [s], > 0 and <= 1
  bool realtime_priority = true;  // ask for SCHED_FIFO
  int fifo_priority = 80;         // 1..99
  bool lock_memory = true;        // mlockall(MCL_CURRENT | MCL_FUTURE)
  int cpu = -1;                   // pin the calling thread to this CPU (-1: no pinning)
};

// What prepare() obtained; each note is empty when granted, else why not (errno text).
struct RunnerSetup {
  bool fifo = false, memory_locked = false, pinned = false;
  char fifo_note[160] = {}, memory_note[160] = {}, pin_note[160] = {};
};

struct CycleInfo {
  std::int64_t index = 0;          // cycle count from 0
  std::int64_t release = 0;        // release count from 0, skipped releases included
  std::int64_t skipped = 0;        // releases skipped right before this cycle (after an overrun)
  bool previous_missed = false;    // the previous cycle's step ended after this cycle's release
  std::int64_t wakeup_latency_ns = 0;  // now - release at the start of this step
};

struct RunnerReport {
  std::int64_t cycles = 0;             // steps run
  std::int64_t deadline_misses = 0;    // steps that ended after the next release
  std::int64_t skipped_releases = 0;   // releases passed over after an overrun of whole periods
  std::int64_t max_misses_in_row = 0;
  LatencyHistogram wakeup;             // release -> step start [ns]
  LatencyHistogram step;               // step duration [ns]
};

class PeriodicRunner {
 public:
  // Throws std::invalid_argument for a period outside (0, 1] s or a priority outside 1..99.
  explicit PeriodicRunner(const RunnerOptions& options);

  // Call on the thread that will run the loop, before run(). Not real-time.
  RunnerSetup prepare() const noexcept;

  // Runs up to `cycles` steps (step(const CycleInfo&) -> bool; false stops early).
  template <class Step>
  RunnerReport run(std::int64_t cycles, Step&& step) noexcept;

  const RunnerOptions& options() const noexcept { return options_; }

 private:
  static std::int64_t now_ns() noexcept;
  static void sleep_until_ns(std::int64_t t) noexcept;

  RunnerOptions options_;
  std::int64_t period_ns_;
};

template <class Step>
RunnerReport PeriodicRunner::run(std::int64_t cycles, Step&& step) noexcept {
  RunnerReport report;
  std::int64_t release = now_ns() + period_ns_;  // first release one period from now
  bool missed = false;
  std::int64_t in_row = 0, releases = 0, behind = 0;
  for (std::int64_t k = 0; k < cycles; ++k) {
    sleep_until_ns(release);
    const std::int64_t start = now_ns();
    CycleInfo info{k, releases, behind, missed, start - release};
    report.wakeup.add(info.wakeup_latency_ns);
    const bool go_on = step(static_cast<const CycleInfo&>(info));
    const std::int64_t end = now_ns();
    report.step.add(end - start);
    ++report.cycles;
    release += period_ns_;
    ++releases;
    missed = end > release;
    behind = 0;
    if (missed) {
      ++report.deadline_misses;
      report.max_misses_in_row = std::max(report.max_misses_in_row, ++in_row);
      // releases wholly covered by the overrun are skipped, not made up for in a burst
      behind = (end - release) / period_ns_;
      report.skipped_releases += behind;
      release += behind * period_ns_;
      releases += behind;
    } else {
      in_row = 0;
    }
    if (!go_on) break;
  }
  return report;
}

}  // namespace safereflex
