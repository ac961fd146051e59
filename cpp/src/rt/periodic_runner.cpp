#include "safereflex/rt/periodic_runner.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "../config_checks.hpp"

namespace safereflex {

std::int64_t LatencyHistogram::quantile_ns(double p) const noexcept {
  if (count_ == 0) return 0;
  // the rank of the p-quantile, robust to p * count landing a rounding error above an integer
  const double target = std::ceil(std::clamp(p, 0.0, 1.0) * static_cast<double>(count_) - 1e-9);
  std::int64_t seen = 0;
  for (int b = 0; b < kBins; ++b) {
    seen += counts_[static_cast<std::size_t>(b)];
    if (static_cast<double>(seen) >= target) return std::min<std::int64_t>((b + 1) * kBinNs, max_);
  }
  return max_;
}

PeriodicRunner::PeriodicRunner(const RunnerOptions& options) : options_(options) {
  if (!(options.period > 0.0 && options.period <= 1.0))
    throw std::invalid_argument("period = " + detail::number(options.period) + ": expected in (0, 1] [s]");
  if (options.fifo_priority < 1 || options.fifo_priority > 99)
    throw std::invalid_argument("fifo_priority = " + std::to_string(options.fifo_priority) + ": expected 1..99");
  period_ns_ = static_cast<std::int64_t>(std::llround(options.period * 1e9));
}

RunnerSetup PeriodicRunner::prepare() const noexcept {
  RunnerSetup s;
  auto note = [](char* dst, std::size_t size, const char* what, int err) {
    std::snprintf(dst, size, "%s refused: %s", what, std::strerror(err));
  };
  if (options_.lock_memory) {
    if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) s.memory_locked = true;
    else note(s.memory_note, sizeof s.memory_note, "mlockall (needs CAP_IPC_LOCK or RLIMIT_MEMLOCK)", errno);
  } else {
    std::snprintf(s.memory_note, sizeof s.memory_note, "not asked");
  }
  if (options_.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(options_.cpu, &set);
    const int err = pthread_setaffinity_np(pthread_self(), sizeof set, &set);
    if (err == 0) s.pinned = true;
    else note(s.pin_note, sizeof s.pin_note, "CPU pinning", err);
  } else {
    std::snprintf(s.pin_note, sizeof s.pin_note, "not asked");
  }
  if (options_.realtime_priority) {
    sched_param p{};
    p.sched_priority = options_.fifo_priority;
    const int err = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p);
    if (err == 0) s.fifo = true;
    else note(s.fifo_note, sizeof s.fifo_note, "SCHED_FIFO (needs root or CAP_SYS_NICE and RT time for the cgroup)", err);
  } else {
    std::snprintf(s.fifo_note, sizeof s.fifo_note, "not asked");
  }
  return s;
}

std::int64_t PeriodicRunner::now_ns() noexcept {
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<std::int64_t>(t.tv_sec) * 1000000000 + t.tv_nsec;
}

void PeriodicRunner::sleep_until_ns(std::int64_t t) noexcept {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(t / 1000000000);
  ts.tv_nsec = static_cast<long>(t % 1000000000);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

}  // namespace safereflex
