// The soak (issue 8): 10^7 ticks (2.8 h of 1 kHz control) of simulated free motion of the lwr3,
// the rigid pipeline in closed loop with the RK4 plant, noisy encoders and tachometers, the
// drives' sample counter advancing, no overrun. It must end as it began:
//   - no residual drift: the per-window maximum of |r_j| / threshold stays at the noise floor
//     (the last window's maximum within 1.25x the first ten windows' maximum), far below 1;
//   - never any state but NORMAL: no false collision, no input check (sequence, jump, deadline
//     counter) triggered spuriously over 10^7 samples;
//   - memory flat: zero allocations in the loop (allocation guard) and the anonymous resident memory
//     at the end equal to the one after the first ten windows, when every code path of the loop
//     has run once (within 64 KiB).
// Not part of ctest (it takes ~2 minutes in a Release build): scripts/quickstart.sh test runs it
// as its own step. Usage: safereflex_soak [TICKS=10000000]; exit code 0 when every check holds.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <random>
#include <vector>

#include "alloc_guard.hpp"
#include "safereflex/rt/rigid_pipeline.hpp"
#include "safereflex/sim/rigid_plant.hpp"
#include "test_helpers.hpp"

namespace {

// Anonymous resident memory (heap, stack, anonymous maps) [KiB], from /proc/self/status: what a
// leak would grow. File-backed pages (library code first run late, e.g. libm's slow paths for
// large arguments) are not memory the program holds.
long anonymous_kib() {
  std::ifstream f("/proc/self/status");
  std::string key;
  long value = -1;
  while (f >> key) {
    if (key == "RssAnon:") {
      f >> value;
      break;
    }
    f.ignore(1 << 12, '\n');
  }
  return value;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace safereflex;
  using Eigen::VectorXd;
  const long long ticks = argc > 1 ? std::atoll(argv[1]) : 10'000'000LL;
  constexpr long long kWindow = 100'000;
  if (ticks < 20 * kWindow) {
    std::fprintf(stderr, "safereflex_soak: TICKS = %lld: expected at least %lld\n", ticks, 20 * kWindow);
    return 2;
  }
  auto model = testing::builtin("lwr3");
  const int n = model->dof();
  const double dt = 1e-3;
  RigidPipeline pipe(model, RigidPipelineConfig::defaults(*model));
  RigidPlant plant(model, 1);
  const VectorXd q0 = (VectorXd(n) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();
  // free motion: each joint on its own sinusoid (0.07-0.31 Hz, 0.25 rad), incommensurate periods
  VectorXd amp = VectorXd::Constant(n, 0.25), omega(n);
  for (int j = 0; j < n; ++j) omega[j] = 2.0 * M_PI * (0.07 + 0.04 * j) * (1.0 + 0.1 * std::sqrt(2.0) * j);
  plant.set_state(q0, amp.cwiseProduct(omega));
  std::mt19937_64 rng(2026);
  std::normal_distribution<double> noise(0.0, 1.0);
  const double q_noise = 1e-5, qd_noise = 1e-3;  // [rad], [rad/s]
  VectorXd tau = VectorXd::Zero(n), tau_K = VectorXd::Zero(n);
  RigidInput in;
  RigidOutput out;
  in.n = n;
  std::vector<double> window_max;  // max_j |r_j| / threshold_j per window
  long long not_normal = 0, first_bad = -1;
  Status first_status = Status::ok;
  long rss_first = 0;
  double w_max = 0.0, r_abs_max = 0.0;
  int r_abs_joint = -1;
  std::size_t allocations = 0;
  for (long long k = 0; k < ticks; ++k) {
    testing::AllocationGuard guard;
    const double t = static_cast<double>(k) * dt;
    for (int j = 0; j < n; ++j) {
      in.q[j] = plant.q()[j] + q_noise * noise(rng);
      in.qd[j] = plant.qd()[j] + qd_noise * noise(rng);
      in.tau_applied[j] = tau[j];
      const double s = std::sin(omega[j] * t), c = std::cos(omega[j] * t);
      in.q_d[j] = q0[j] + amp[j] * s;
      in.qd_d[j] = amp[j] * omega[j] * c;
      in.qdd_d[j] = -amp[j] * omega[j] * omega[j] * s;
    }
    in.sequence = k;
    in.deadline_missed = false;
    pipe.tick(in, out);
    if (out.state != OperationState::normal || out.status != Status::ok) {
      if (first_bad < 0) first_bad = k, first_status = out.status;
      ++not_normal;
    }
    for (int j = 0; j < n; ++j) {
      tau[j] = out.tau_cmd[j];
      w_max = std::max(w_max, std::abs(out.r[j]) / out.threshold[j]);
      if (std::abs(out.r[j]) > r_abs_max) r_abs_max = std::abs(out.r[j]), r_abs_joint = j;
    }
    plant.step(dt, tau);
    Event e;
    while (pipe.events().pop(e)) {
    }
    allocations += guard.count();
    if ((k + 1) % kWindow == 0) {
      window_max.push_back(w_max);
      w_max = 0.0;
      if (window_max.size() % 10 == 0)
        std::fprintf(stderr, "\rsafereflex_soak: %lld / %lld ticks", k + 1, ticks);
      // after every code path of the loop (the progress line included) has run once
      if (window_max.size() == 10) rss_first = anonymous_kib();
    }
  }
  std::fprintf(stderr, "\n");
  const long rss_end = anonymous_kib();
  double early = 0.0, overall = 0.0;
  for (std::size_t w = 0; w < window_max.size(); ++w) {
    if (w < 10) early = std::max(early, window_max[w]);
    overall = std::max(overall, window_max[w]);
  }
  const double last = window_max.back();
  std::printf("safereflex_soak: %lld ticks (%.0f s of 1 kHz control) of noisy free motion, lwr3\n", ticks,
              static_cast<double>(ticks) * dt);
  std::printf("  max |r_j| / threshold_j: first 10 windows %.4f, last window %.4f, whole run %.4f (windows of %lld)\n",
              early, last, overall, kWindow);
  std::printf("  largest free-motion residual: %.4f N m on joint %d\n", r_abs_max, r_abs_joint + 1);
  std::printf("  ticks not NORMAL or not ok: %lld%s%s\n", not_normal, first_bad >= 0 ? ", first status " : "",
              first_bad >= 0 ? to_string(first_status) : "");
  std::printf("  allocations in the loop: %zu; anonymous resident memory %ld KiB after 10 windows, %ld KiB at the end\n",
              allocations, rss_first, rss_end);
  bool ok = true;
  auto expect = [&](bool c, const char* what) {
    if (!c) std::printf("  FAILED: %s\n", what), ok = false;
  };
  expect(not_normal == 0, "every tick NORMAL with status ok");
  expect(last <= 1.25 * early, "no drift: last window's max within 1.25x the first ten windows'");
  expect(overall < 0.5, "the residual stays far below the thresholds");
  expect(!testing::AllocationGuard::counting() || allocations == 0, "no allocation in the loop");
  expect(rss_end - rss_first <= 64, "anonymous resident memory flat within 64 KiB");
  std::printf("safereflex_soak: %s\n", ok ? "all checks hold" : "FAILED");
  return ok ? 0 : 1;
}
