// Latency of the full per-cycle tick, RigidPipeline::tick and ElasticPipeline::tick: median,
// p99, p99.9 and max over >= 10^6 ticks, allocations per tick; plus the same statistics for
// the parts of a tick (a timing breakdown) and for Pinocchio's rnea, the yardstick.
//
//   safereflex_bench_tick [--ticks=N] [--calls=N] [--json=<file>] [--filter=<substring>[,...]] [--fifo]
//
// How (not Google Benchmark: every tick is timed on its own):
//  1. Recording, untimed: the pipeline runs in closed loop with the plant (sim/rigid_plant.hpp,
//     sim/elastic_plant.hpp: RK4, exact model) for a warm-up, then a segment of L ticks whose
//     inputs and outputs are stored; a copy of the pipeline is taken right before the segment.
//  2. Replay, timed: the copy is restored (copy assignment, outside the timed region and outside
//     the allocation count) and the L stored inputs are fed again, each tick timed alone with
//     clock_gettime(CLOCK_MONOTONIC) just around tick(); repeated until >= --ticks ticks. The
//     pipeline is deterministic, so every replay is the recorded closed loop again, bitwise:
//     each output's tau_cmd is compared with the recording (`replay mismatches`, must be 0). The
//     plant's cost is thus excluded entirely, and every replay starts from the same warmed state.
//  3. Allocations: the test suite's malloc interposer (tests/cpp/alloc_guard.cpp) counts heap
//     allocations over the timed ticks (restores excluded).
//
// Scenarios (lwr3 unless named):
//   rigid/normal/<arm>    NORMAL, tracking q_d = q0 + a (1 - cos w t) (per joint w), arms lwr3,
//                         panda, ur5: one fused observer pass, one RNEA and one gravity pass at q_d
//   rigid/reaction        a push on link 3 (the test suite's pulse): NORMAL -> REFLEX ->
//                         DISSIPATION -> STOPPED inside the segment, statistics per state
//   elastic/normal        3 kHz joint ticks, high level every 3rd; link reference with the
//                         flexible-joint feedforward (3 RNEA per joint tick); the observer pass
//                         on high-level ticks. Statistics for joint-only and high-level ticks too
//   elastic/motor-ref     NORMAL with reference = motor (the paper's balloon runs): g_bar(theta_d)
//                         by the fixed point on gravity passes, warm-started, every joint tick
//   elastic/reacting      strategy 3 after a detected push: REFLEX/DISSIPATION/STOPPED all hold
//                         g_bar(theta) by 5-6 gravity passes per joint tick
// Yardstick and breakdown: per-call timing, same clock, over 64 fixed random states
// (bench_common.hpp): pinocchio::rnea, its gravity and the two Pinocchio routes to the observer
// bundle (with SAFEREFLEX_HAVE_PINOCCHIO), our Dynamics calls, the controllers' laws, the
// observers' updates, ContactClassifier::update, DeclaredContacts::match, ElasticGravity::solve.
//
//   floor/spin            not a tick: a chain of multiply-adds as long as the rigid tick, timed
//                         the same way; its tail is the machine's (interrupts, hypervisor, other
//                         processes), the floor under every tick's p99.9 and max
//
// The timer itself costs about as much as two back-to-back clock_gettime calls (printed as
// `timer`); it is included in every number (not subtracted). --fifo asks for SCHED_FIFO 80 and
// mlockall (says whether they were granted); by default the run is SCHED_OTHER, unlocked.
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "alloc_guard.hpp"
#include "bench_common.hpp"
#include "safereflex/control/elastic_control.hpp"
#include "safereflex/control/elastic_gravity.hpp"
#include "safereflex/control/rigid_control.hpp"
#include "safereflex/detection/contact_classifier.hpp"
#include "safereflex/detection/declared_contact.hpp"
#include "safereflex/detection/identification.hpp"
#include "safereflex/detection/localization.hpp"
#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/observers/momentum_residual.hpp"
#include "safereflex/rt/elastic_pipeline.hpp"
#include "safereflex/rt/rigid_pipeline.hpp"
#include "safereflex/sim/elastic_plant.hpp"
#include "safereflex/sim/rigid_plant.hpp"

#ifdef SAFEREFLEX_HAVE_PINOCCHIO
#include "pinocchio/algorithm/rnea.hpp"
#endif

namespace {

using namespace safereflex;
using Eigen::VectorXd;
using safereflex::testing::AllocationGuard;

// a failed call in a timed part would time an early return: count them, report, fail the run
int g_failures = 0;
inline void check(Status s) { g_failures += s != Status::ok; }

inline std::int64_t now_ns() {
  timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<std::int64_t>(t.tv_sec) * 1000000000 + t.tv_nsec;
}

// ---- statistics ---------------------------------------------------------------------------------

struct Stats {
  std::size_t count = 0;
  double median = 0, p99 = 0, p999 = 0, max = 0, mean = 0;
};

// Order statistics of v (reordered in place): the sample at rank ceil(p * count) - 1.
Stats stats_of(std::vector<std::int64_t>& v) {
  Stats s;
  s.count = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  auto at = [&](double p) {
    const std::size_t k = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size())));
    return static_cast<double>(v[std::min(v.size() - 1, k > 0 ? k - 1 : 0)]);
  };
  s.median = v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  s.p99 = at(0.99);
  s.p999 = at(0.999);
  s.max = static_cast<double>(v.back());
  double sum = 0;
  for (std::int64_t x : v) sum += static_cast<double>(x);
  s.mean = sum / static_cast<double>(v.size());
  return s;
}

struct Result {
  std::string name;
  Stats all;
  double allocs_per_tick = 0;
  std::size_t mismatches = 0;     // replayed outputs that differ from the recording
  std::size_t segment = 0;        // L
  std::vector<std::pair<std::string, Stats>> groups;  // per state / tick kind
  std::string note;
};

struct Options {
  long ticks = 1000000;  // per scenario
  long calls = 200000;   // per breakdown entry
  bool fifo = false;     // SCHED_FIFO + mlockall, if permitted
  std::string json, filter;
};

// ---- the machine's own noise floor ----------------------------------------------------------------

// A fixed amount of arithmetic (a dependent chain of multiply-adds, no memory traffic), timed
// exactly like a tick: what the median and the tail of a ~2.5 us piece of work look like on
// this machine with nothing of ours in it. Interrupts, the hypervisor and other processes show
// up here as they do in the ticks.
__attribute__((noinline, noipa)) double spin(long n, double x) {
  for (long i = 0; i < n; ++i) x = x * 0.999999999 + 1e-9;
  return x;
}
inline void keep(double& x) { asm volatile("" : "+x"(x)); }  // the result is used: no dead call

// `count` timings of spin(n), each taken like a tick's; x carries the chain's value along.
std::vector<std::int64_t> time_spins(long n, std::size_t count, double& x) {
  std::vector<std::int64_t> lat(count);
  for (auto& t : lat) {
    const std::int64_t t0 = now_ns();
    x = spin(n, x);
    keep(x);
    t = now_ns() - t0;
  }
  return lat;
}

Result noise_floor(double target_ns, long samples) {
  // calibrate the chain length to ~target_ns
  long n = 1000;
  double x = 1.0;
  for (int k = 0; k < 20; ++k) {
    x = 1.0;
    std::vector<std::int64_t> v = time_spins(n, 2001, x);
    const double med = stats_of(v).median;
    if (std::abs(med - target_ns) < 0.02 * target_ns) break;
    n = std::max(1L, static_cast<long>(n * target_ns / std::max(1.0, med)));
  }
  x = 1.0;
  std::vector<std::int64_t> lat = time_spins(n, static_cast<std::size_t>(samples), x);
  Result r;
  r.name = "floor/spin";
  r.all = stats_of(lat);
  char note[96];
  std::snprintf(note, sizeof note, "%ld dependent multiply-adds, calibrated to ~%.0f ns (x = %.3f)", n, target_ns, x);
  r.note = note;
  return r;
}

// ---- closed-loop recording and timed replay ------------------------------------------------------

// One recorded segment: the pipeline right before it, its inputs and outputs, and a label per
// tick for the grouped statistics.
template <class Pipeline, class Input, class Output>
struct Segment {
  std::optional<Pipeline> start;
  std::vector<Input> in;
  std::vector<Output> out;
  std::vector<std::string> group;
};

template <class Pipeline, class Input, class Output>
Result replay(const std::string& name, Segment<Pipeline, Input, Output>& seg, int n, const Options& opt) {
  const std::size_t L = seg.in.size();
  const std::size_t reps = (static_cast<std::size_t>(opt.ticks) + L - 1) / L;
  std::vector<std::int64_t> lat(reps * L);
  Pipeline pipe = *seg.start;  // allocates once here; the restores below copy into the same sizes
  Output out;
  std::size_t allocs = 0, mismatches = 0;
  for (std::size_t r = 0; r < reps; ++r) {
    pipe = *seg.start;  // restore, untimed
    AllocationGuard guard;
    for (std::size_t k = 0; k < L; ++k) {
      const std::int64_t t0 = now_ns();
      pipe.tick(seg.in[k], out);
      const std::int64_t t1 = now_ns();
      lat[r * L + k] = t1 - t0;
      mismatches += std::memcmp(out.tau_cmd, seg.out[k].tau_cmd, sizeof(double) * n) != 0;
    }
    allocs += guard.count();
  }
  Result res;
  res.name = name;
  res.segment = L;
  res.allocs_per_tick = static_cast<double>(allocs) / static_cast<double>(lat.size());
  res.mismatches = mismatches;
  // grouped statistics, in order of first appearance
  std::vector<std::string> names;
  for (const std::string& g : seg.group)
    if (std::find(names.begin(), names.end(), g) == names.end()) names.push_back(g);
  if (names.size() > 1)
    for (const std::string& g : names) {
      std::vector<std::int64_t> v;
      for (std::size_t i = 0; i < lat.size(); ++i)
        if (seg.group[i % L] == g) v.push_back(lat[i]);
      res.groups.emplace_back(g, stats_of(v));
    }
  res.all = stats_of(lat);
  return res;
}

VectorXd mid_range(const RobotModel& m) {
  VectorXd q(m.dof());
  for (int i = 0; i < m.dof(); ++i) {
    const double lo = std::max(m.q_min()[i], -M_PI), hi = std::min(m.q_max()[i], M_PI);
    q[i] = 0.5 * (lo + hi) + 0.15 * (hi - lo) * std::sin(1.0 + i);  // away from the middle a little
  }
  return q;
}

// q_d = q0 + a (1 - cos w t) per joint, starting at rest at q0, and its derivatives.
struct Trajectory {
  VectorXd q0, a, w;
  void at(double t, double* q, double* qd, double* qdd, double* qddd) const {
    for (int j = 0; j < q0.size(); ++j) {
      const double c = std::cos(w[j] * t), s = std::sin(w[j] * t);
      q[j] = q0[j] + a[j] * (1.0 - c);
      qd[j] = a[j] * w[j] * s;
      qdd[j] = a[j] * w[j] * w[j] * c;
      if (qddd) qddd[j] = -a[j] * w[j] * w[j] * w[j] * s;
    }
  }
};

Trajectory trajectory_for(const RobotModel& m, double amplitude) {
  Trajectory tr;
  const int n = m.dof();
  tr.q0 = mid_range(m);
  tr.a = VectorXd::Constant(n, amplitude);
  tr.w.resize(n);
  for (int j = 0; j < n; ++j) tr.w[j] = 2.0 * M_PI * (0.3 + 0.07 * j);
  return tr;
}

// a raised-cosine pulse of external joint torque (as in the tests)
struct Pulse {
  VectorXd direction;
  double t0 = 1e9, width = 0.15;
  double shape(double t) const {
    return t < t0 || t > t0 + width ? 0.0 : 0.5 * (1.0 - std::cos(2.0 * M_PI * (t - t0) / width));
  }
};

using RigidSegment = Segment<RigidPipeline, RigidInput, RigidOutput>;
using ElasticSegment = Segment<ElasticPipeline, ElasticInput, ElasticOutput>;

// Rigid closed loop: warm-up ticks, then `length` recorded ticks. q_d follows the trajectory
// (hold: amplitude 0) and the pulse acts on the plant.
RigidSegment record_rigid(std::shared_ptr<const RobotModel> model, const Trajectory& tr, const Pulse& pulse, int warm,
                          int length, const RigidPipelineConfig* config = nullptr) {
  const int n = model->dof();
  const double dt = 1e-3;
  RigidPipeline pipe(model, config ? *config : RigidPipelineConfig::defaults(*model));
  RigidPlant plant(model, 8);
  plant.set_state(tr.q0, VectorXd::Zero(n));
  VectorXd tau = VectorXd::Zero(n);
  RigidSegment seg;
  RigidOutput out;
  for (int k = 0; k < warm + length; ++k) {
    RigidInput in;
    in.n = n;
    for (int j = 0; j < n; ++j) {
      in.q[j] = plant.q()[j];
      in.qd[j] = plant.qd()[j];
      in.tau_applied[j] = tau[j];
    }
    tr.at(k * dt, in.q_d, in.qd_d, in.qdd_d, nullptr);
    if (k == warm) seg.start.emplace(pipe);
    pipe.tick(in, out);
    if (k >= warm) {
      seg.in.push_back(in);
      seg.out.push_back(out);
      seg.group.push_back(to_string(out.state));
    }
    Event e;
    while (pipe.events().pop(e)) {
    }
    tau = Eigen::Map<const VectorXd>(out.tau_cmd, n);
    plant.step(dt, tau, [&](double t, const VectorXd&, const VectorXd&, VectorXd& tau_K) {
      tau_K = pulse.shape(t) * pulse.direction;
    });
  }
  return seg;
}

// Elastic closed loop on the lwr3 at 3 kHz: the segment is the ticks [start, start + length).
// With `detected`, also the first tick with the collision flag (or -1); the loop stops there if
// that is before `start` (to find the detection tick first).
ElasticSegment record_elastic(std::shared_ptr<const RobotModel> model, ElasticPipelineConfig cfg, const Trajectory& tr,
                              const Pulse& pulse, int start, int length, int* detected = nullptr) {
  const int n = model->dof();
  ElasticPipeline pipe(model, cfg);
  const double dt = pipe.clock().joint_dt();
  ElasticPlant plant(model, ElasticPlant::substeps_for(*model, dt));
  if (cfg.reference == ReferenceKind::motor) {
    // at rest with the motors at theta_d(0) = q0: links at q_bar(q0)
    ElasticGravity gb(model);
    VectorXd q_bar(n), g_bar(n);
    check(gb.solve(tr.q0, q_bar, g_bar));
    plant.set_static(q_bar);
  } else {
    plant.set_static(tr.q0);
  }
  ElasticSegment seg;
  ElasticOutput out;
  if (detected) *detected = -1;
  for (int k = 0; k < start + length; ++k) {
    ElasticInput in;
    in.n = n;
    for (int j = 0; j < n; ++j) {
      in.theta[j] = plant.theta()[j];
      in.tau_J[j] = plant.tau_J()[j];
    }
    tr.at(k * dt, in.q_d, in.qd_d, in.qdd_d, in.qddd_d);
    if (k == start) seg.start.emplace(pipe);
    pipe.tick(in, out);
    if (detected && *detected < 0 && out.collision) {
      *detected = k;
      if (k < start) break;  // only looking for the detection tick
    }
    if (k >= start) {
      seg.in.push_back(in);
      seg.out.push_back(out);
      seg.group.push_back(std::string(to_string(out.state)) + (out.high_level ? "/high-level" : "/joint-only"));
    }
    Event e;
    while (pipe.events().pop(e)) {
    }
    const VectorXd tau = Eigen::Map<const VectorXd>(out.tau_cmd, n);
    plant.step(dt, tau, [&](double t, const VectorXd&, const VectorXd&, VectorXd& tau_K) {
      tau_K = pulse.shape(t) * pulse.direction;
    });
  }
  return seg;
}

// ---- per-call timing of the parts ---------------------------------------------------------------

Result time_calls(const std::string& name, long calls, const std::function<void(int)>& call, int states) {
  for (int i = 0; i < states; ++i) call(i);  // warm
  std::vector<std::int64_t> lat(static_cast<std::size_t>(calls));
  std::size_t allocs = 0;
  {
    AllocationGuard guard;
    for (long c = 0; c < calls; ++c) {
      const int i = static_cast<int>(c % states);
      const std::int64_t t0 = now_ns();
      call(i);
      const std::int64_t t1 = now_ns();
      lat[static_cast<std::size_t>(c)] = t1 - t0;
    }
    allocs = guard.count();
  }
  Result r;
  r.name = name;
  r.allocs_per_tick = static_cast<double>(allocs) / static_cast<double>(calls);
  r.all = stats_of(lat);
  return r;
}

// ---- output -------------------------------------------------------------------------------------

void print_header() {
  std::printf("%-42s %9s %9s %9s %9s %9s %8s %10s\n", "", "median", "p99", "p99.9", "max", "mean", "allocs", "ticks");
}
void print_stats(const std::string& name, const Stats& s, double allocs, bool with_allocs) {
  std::printf("%-42s %9.0f %9.0f %9.0f %9.0f %9.0f", name.c_str(), s.median, s.p99, s.p999, s.max, s.mean);
  if (with_allocs)
    std::printf(" %8.3g %10zu\n", allocs, s.count);
  else
    std::printf(" %8s %10zu\n", "", s.count);
}

void json_stats(std::ofstream& f, const Stats& s) {
  f << "{\"count\": " << s.count << ", \"median_ns\": " << s.median << ", \"p99_ns\": " << s.p99
    << ", \"p999_ns\": " << s.p999 << ", \"max_ns\": " << s.max << ", \"mean_ns\": " << s.mean << "}";
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--ticks=", 0) == 0)
      opt.ticks = std::atol(a.c_str() + 8);
    else if (a.rfind("--calls=", 0) == 0)
      opt.calls = std::atol(a.c_str() + 8);
    else if (a.rfind("--json=", 0) == 0)
      opt.json = a.substr(7);
    else if (a.rfind("--filter=", 0) == 0)
      opt.filter = a.substr(9);
    else if (a == "--fifo")
      opt.fifo = true;
    else {
      std::fprintf(stderr, "usage: %s [--ticks=N] [--calls=N] [--json=<file>] [--filter=<substring>[,...]] [--fifo]\n", argv[0]);
      return 2;
    }
  }
  if (opt.ticks < 1 || opt.calls < 1) return 2;
  // --filter: comma-separated substrings, a name runs if it contains one of them
  std::vector<std::string> filters;
  for (std::size_t a = 0; a <= opt.filter.size();) {
    const std::size_t b = std::min(opt.filter.find(',', a), opt.filter.size());
    if (b > a) filters.push_back(opt.filter.substr(a, b - a));
    a = b + 1;
  }
  auto wanted = [&](const std::string& name) {
    return filters.empty() ||
           std::any_of(filters.begin(), filters.end(), [&](const std::string& f) { return name.find(f) != std::string::npos; });
  };

  std::vector<Result> ticks, parts;
  double timer_ns = 0;
  {
    std::vector<std::int64_t> v(1000000);
    for (auto& x : v) {
      const std::int64_t t0 = now_ns();
      x = now_ns() - t0;
    }
    timer_ns = stats_of(v).median;
  }
  std::string sched = "SCHED_OTHER";
  if (opt.fifo) {
    sched_param sp{};
    sp.sched_priority = 80;
    const bool fifo = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
    const bool locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
    sched = std::string(fifo ? "SCHED_FIFO 80" : "SCHED_FIFO refused, SCHED_OTHER") + (locked ? ", mlockall" : ", no mlockall");
  }
  std::printf("safereflex_bench_tick: >= %ld ticks per scenario, %ld calls per part; clock_gettime(CLOCK_MONOTONIC), "
              "timer %.0f ns (included); %s; times in ns\n\n",
              opt.ticks, opt.calls, timer_ns, sched.c_str());
  try {
    auto lwr3 = bench::load_arm("lwr3");
    const int n7 = lwr3->dof();
    // ---- rigid ----
    for (const bench::Arm& arm : bench::arms()) {
      const std::string name = std::string("rigid/normal/") + arm.name;
      if (!wanted(name)) continue;
      auto model = bench::load_arm(arm.name);
      RigidSegment seg = record_rigid(model, trajectory_for(*model, 0.3), Pulse{VectorXd::Zero(model->dof())}, 500, 1000);
      ticks.push_back(replay(name, seg, model->dof(), opt));
    }
    for (const bool localizing : {false, true}) {
      const std::string name = localizing ? "rigid/localizing" : "rigid/reaction";
      if (!wanted(name)) continue;
      Pulse push;
      push.direction = (VectorXd(7) << 8.0, -30.0, 6.0, 25.0, 0.0, 0.0, 0.0).finished();
      push.t0 = 0.6;  // 100 ticks into the segment
      Trajectory hold = trajectory_for(*lwr3, 0.0);
      hold.q0 = (VectorXd(7) << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3).finished();  // the tests' posture
      // the same contact with the pipeline localising it (detection/contact_tracker.hpp): at the
      // rise and every 10th flagged tick, the temporal update from the isolated link (link 4)
      RigidPipelineConfig cfg = RigidPipelineConfig::defaults(*lwr3);
      cfg.localization.enabled = localizing;
      RigidSegment seg = record_rigid(lwr3, hold, push, 500, 1500, &cfg);
      ticks.push_back(replay(name, seg, n7, opt));
      if (localizing) {
        long made = 0;
        for (std::size_t k = 0; k < seg.out.size(); ++k)
          made += seg.out[k].contact.tick == seg.out[k].tick && seg.out[k].contact.found;
        char note[160];
        std::snprintf(note, sizeof note, "rigid/reaction with localization every %d flagged ticks: %ld of %zu ticks localise",
                      cfg.localization.every, made, seg.out.size());
        ticks.back().note = note;
      }
    }
    // ---- the noise floor: a piece of pure arithmetic as long as a rigid tick ----
    if (wanted("floor/spin")) {
      double target = 2400.0;
      for (const Result& r : ticks)
        if (r.name == "rigid/normal/lwr3") target = r.all.median;
      ticks.push_back(noise_floor(target, opt.ticks));
    }
    // ---- elastic (lwr3, 3 kHz, high level every 3rd tick) ----
    const Trajectory track = trajectory_for(*lwr3, 0.3);
    if (wanted("elastic/normal")) {
      ElasticSegment seg = record_elastic(lwr3, ElasticPipelineConfig::defaults(*lwr3, Strategy::reflex_torque), track, Pulse{VectorXd::Zero(n7)},
                                          1500, 3000);
      ticks.push_back(replay("elastic/normal", seg, n7, opt));
      ticks.back().note = "link reference, feedforward (3 RNEA) every joint tick";
    }
    if (wanted("elastic/motor-ref")) {
      ElasticPipelineConfig cfg = ElasticPipelineConfig::defaults(*lwr3, Strategy::reflex_torque);
      cfg.reference = ReferenceKind::motor;
      ElasticSegment seg = record_elastic(lwr3, cfg, track, Pulse{VectorXd::Zero(n7)}, 1500, 3000);
      long passes = 0;
      for (const ElasticOutput& o : seg.out) passes += o.gravity_iterations;
      ticks.push_back(replay("elastic/motor-ref", seg, n7, opt));
      char note[96];
      std::snprintf(note, sizeof note, "g_bar(theta_d) every joint tick: %.2f gravity passes per tick",
                    static_cast<double>(passes) / static_cast<double>(seg.out.size()));
      ticks.back().note = note;
    }
    if (wanted("elastic/reacting")) {
      Pulse push;
      push.direction = (VectorXd(7) << 6.0, -25.0, 5.0, 18.0, 0.0, 0.0, 0.0).finished();
      push.t0 = 0.6;
      push.width = 0.2;
      Trajectory hold = trajectory_for(*lwr3, 0.0);
      hold.q0 = (VectorXd(7) << 60, 31, -78, 23, 158, -15, -15).finished() * (M_PI / 180.0);  // the balloon posture
      const ElasticPipelineConfig cfg = ElasticPipelineConfig::defaults(*lwr3, Strategy::reflex_torque);
      int detected = -1;
      record_elastic(lwr3, cfg, hold, push, 30000, 0, &detected);  // find the detection tick (within 10 s)
      if (detected < 0) throw std::runtime_error("elastic/reacting: the push was not detected");
      ElasticSegment seg = record_elastic(lwr3, cfg, hold, push, detected + 1, 3000);
      long passes = 0, reacting = 0;
      for (const ElasticOutput& o : seg.out) passes += o.gravity_iterations, reacting += o.gravity_iterations > 0;
      ticks.push_back(replay("elastic/reacting", seg, n7, opt));
      char note[128];
      std::snprintf(note, sizeof note, "strategy 3 from detection (tick %d): %.2f gravity passes per reacting tick",
                    detected, static_cast<double>(passes) / static_cast<double>(std::max(1L, reacting)));
      ticks.back().note = note;
    }

    // ---- the parts, on the lwr3 ----
    const int S = 64;
    const bench::States st = bench::make_states(*lwr3, S);
    auto part = [&](const std::string& name, const std::function<void(int)>& call, const std::string& note = "") {
      if (!wanted(name)) return false;
      parts.push_back(time_calls(name, opt.calls, call, S));
      parts.back().note = note;
      return true;
    };
    Dynamics dyn(lwr3);
    ObserverTerms terms(n7);
    VectorXd tau(n7), g(n7), zero = VectorXd::Zero(n7);
    part("part/observer_terms (fused)", [&](int i) { check(dyn.observer_terms(st.q[i], st.qd[i], terms)); });
    part("part/inverse_dynamics (RNEA)",
         [&](int i) { check(dyn.inverse_dynamics(st.q[i], st.qd[i], st.qdd[i], tau)); });
    part("part/gravity", [&](int i) { check(dyn.gravity(st.q[i], g)); });
    RigidController ctrl(lwr3);
    const RigidPipelineConfig rc = RigidPipelineConfig::defaults(*lwr3);
    part("part/rigid pd_feedforward (RNEA without gravity at q_d)", [&](int i) {
      check(ctrl.pd_feedforward(st.q[i], st.qd[i], st.q[(i + 1) % S], st.qd[(i + 1) % S], st.qdd[i], rc.K_P, rc.K_D, tau));
    });
    part("part/inverse_dynamics_without_gravity (M qdd + C qd)",
         [&](int i) { check(dyn.inverse_dynamics_without_gravity(st.q[i], st.qd[i], st.qdd[i], tau)); });
    MomentumResidual res(lwr3, rc.K_I);
    check(res.reset(st.q[0], st.qd[0], zero));
    part("part/MomentumResidual::update", [&](int i) { check(res.update(1e-3, st.q[i], st.qd[i], st.qdd[i])); });
    // the classifier every tick runs after the detector: a contact episode every S samples (the
    // flag up for the second half), so the onset, deciding and decided branches all run
    ContactClassifier classifier(rc.classification, rc.K_I);
    Classification cls;
    const VectorXd r_th = rc.detection.r_low;
    part("part/ContactClassifier::update", [&](int i) {
      Detection det;
      det.collision = det.over = i % S >= S / 2;
      classifier.update(i, 1e-3, det.collision ? st.qdd[i] : zero, st.qd[i], det, r_th, cls);
    });
    // a flagged contact while a declaration is active (detection/declared_contact.hpp): the extra
    // work of such a tick, one least-squares force estimate at the declared point
    DeclaredContact flange;
    flange.link = 6;
    flange.direction = Eigen::Vector3d::UnitY();
    DeclaredContacts declared(lwr3, {flange});
    part("part/DeclaredContacts::match (one declaration, flag up)", [&](int i) {
      const DeclaredMatch m = declared.match(0.0, st.q[i], st.qdd[i], 6);
      if (m.force < 0.0) ++g_failures;  // keeps the call
    });
    // the Cartesian collision level at the tool (control/guidance.hpp): on a flagged tick, the
    // wrench the residual implies at the flange, least squares over every joint
    ContactIdentifier tool(lwr3);
    ContactEstimate wrench;
    part("part/tool wrench level (ContactIdentifier::identify, wrench, flag up)", [&](int i) {
      check(tool.identify(st.q[i], st.qdd[i], 6, Eigen::Vector3d::Zero(), ContactModel::wrench, wrench));
    });
    // contact localisation (detection/localization.hpp) on a flagged tick: a 20 N push at a
    // point of a link's collision surface, r = J_p^T F on every state; one sample on link 7, the
    // temporal update over links 4..7 for that contact (what a pipeline runs on a localising
    // tick), and the same for a push on link 3 (3 joints: the window refinement runs)
    ContactLocalizer localizer(lwr3);
    const auto pushes_on = [&](int link) {
      std::vector<VectorXd> r(S);
      Dynamics kin(lwr3);
      Eigen::Matrix<double, 6, Eigen::Dynamic> Jp(6, n7);
      const SurfaceSamples& surface = lwr3->surface(link);
      const Eigen::Vector3d p = surface.points.col(surface.size() / 3), nrm = surface.normals.col(surface.size() / 3);
      for (int i = 0; i < S; ++i) {
        Eigen::Matrix3d R;
        Eigen::Vector3d o;
        check(kin.link_pose(st.q[i], link, R, o));
        check(kin.point_jacobian(st.q[i], link, p, Jp));
        r[i] = Jp.bottomRows<3>().transpose() * (-20.0 * (R * nrm));
      }
      return r;
    };
    const std::vector<VectorXd> r_contact = pushes_on(6), r_proximal = pushes_on(2);
    ContactLocation where;
    part("part/ContactLocalizer::localize (lwr3 link 7, one sample)", [&](int i) {
      check(localizer.localize(st.q[i], r_contact[i], 6, where));
    });
    part("part/ContactLocalizer::update_from (lwr3, links 4-7)", [&](int i) {
      if (i % S == 0) localizer.reset();
      check(localizer.update_from(st.q[i], r_contact[i], 3, where));
    });
    part("part/ContactLocalizer::update_from (lwr3 link 3, links 3-7, window)", [&](int i) {
      if (i % S == 0) localizer.reset();
      check(localizer.update_from(st.q[i], r_proximal[i], 2, where));
    });
    ElasticController ectrl(lwr3);
    VectorXd a(n7), b(n7), c(n7), d(n7);
    part("part/elastic feedforward (3 RNEA)", [&](int i) {
      check(ectrl.feedforward(st.q[i], st.qd[i], st.qdd[i], st.qd[(i + 1) % S], a, b, c, d));
    });
    // g_bar: cold (no warm start) on the random states, and warm along a motion sampled at 3 kHz
    ElasticGravityOptions cold;
    cold.warm_start = false;
    ElasticGravity gb_cold(lwr3, cold), gb_warm(lwr3);
    VectorXd q_bar(n7), g_bar(n7);
    long passes = 0;
    char note[64];
    if (part("part/ElasticGravity::solve cold", [&](int i) {
          check(gb_cold.solve(st.q[i], q_bar, g_bar));
          passes += gb_cold.iterations();
        })) {
      std::snprintf(note, sizeof note, "%.2f gravity passes per solve", static_cast<double>(passes) / (opt.calls + S));
      parts.back().note = note;
    }
    std::vector<VectorXd> path(S);
    for (int i = 0; i < S; ++i) path[i] = st.q[0] + st.qd[0] * (i * (1.0 / 3000.0));  // one 3 kHz tick apart
    passes = 0;
    if (part("part/ElasticGravity::solve warm", [&](int i) {
          check(gb_warm.solve(path[i], q_bar, g_bar));
          passes += gb_warm.iterations();
        })) {
      std::snprintf(note, sizeof note, "%.2f gravity passes per solve", static_cast<double>(passes) / (opt.calls + S));
      parts.back().note = note;
    }
#ifdef SAFEREFLEX_HAVE_PINOCCHIO
    // the yardstick per robot (always, when ticks ran: their ratios refer to it), and on the lwr3
    // Pinocchio's gravity and its two routes to the observer bundle
    for (const bench::Arm& arm : bench::arms()) {
      const std::string rnea = std::string("yardstick/pinocchio rnea/") + arm.name;
      const std::string routes = "yardstick/pinocchio routes: ";
      const bool lwr3_routes = arm.name == std::string("lwr3") &&
                               (wanted(routes + "gravity/lwr3") || wanted(routes + "expert/lwr3") || wanted(routes + "stock/lwr3"));
      if (!wanted(rnea) && ticks.empty() && !lwr3_routes) continue;
      auto model = bench::load_arm(arm.name);
      auto pin = bench::pin_from_urdf(arm.name, *model);
      pinocchio::Data data(*pin);
      const bench::States s = bench::make_states(*model, S);
      if (wanted(rnea) || !ticks.empty())
        parts.push_back(time_calls(rnea, opt.calls, [&](int i) { pinocchio::rnea(*pin, data, s.q[i], s.qd[i], s.qdd[i]); }, S));
      if (arm.name != std::string("lwr3")) continue;
      bench::PinTerms pt(model->dof());
      part(routes + "gravity/lwr3", [&](int i) { pinocchio::computeGeneralizedGravity(*pin, data, s.q[i]); });
      part(routes + "expert/lwr3", [&](int i) { bench::pin_expert(*pin, data, s.q[i], s.qd[i], pt); });
      part(routes + "stock/lwr3", [&](int i) { bench::pin_stock(*pin, data, s.q[i], s.qd[i], pt); });
    }
#endif
  } catch (const std::exception& e) {
    std::fprintf(stderr, "safereflex_bench_tick: %s\n", e.what());
    return 1;
  }

  // ---- report ----
  print_header();
  for (const Result& r : ticks) {
    print_stats(r.name, r.all, r.allocs_per_tick, true);
    for (const auto& [g, s] : r.groups) print_stats("  " + g, s, 0, false);
    if (r.segment)
      std::printf("  segment %zu ticks, replay mismatches %zu%s%s\n", r.segment, r.mismatches, r.note.empty() ? "" : "; ",
                  r.note.c_str());
    else
      std::printf("  %s\n", r.note.c_str());
  }
  std::printf("\n");
  print_header();
  for (const Result& r : parts) {
    print_stats(r.name, r.all, r.allocs_per_tick, true);
    if (!r.note.empty()) std::printf("  %s\n", r.note.c_str());
  }
  // ratios to the yardstick of the same robot
  auto find = [&](const std::string& name) -> const Result* {
    for (const Result& r : parts)
      if (r.name == name) return &r;
    return nullptr;
  };
  bool any_ratio = false;
  for (const Result& r : ticks) {
    if (r.name.rfind("floor/", 0) == 0) continue;
    std::string robot = r.name.substr(r.name.rfind('/') + 1);
    if (robot != "lwr3" && robot != "panda" && robot != "ur5") robot = "lwr3";
    const Result* y = find("yardstick/pinocchio rnea/" + robot);
    if (!y) continue;
    if (!any_ratio) std::printf("\nTick median / Pinocchio rnea median of the same robot (same clock):\n");
    any_ratio = true;
    std::printf("  %-22s %6.2fx  (p99.9 %.0f ns, max %.0f ns)\n", r.name.c_str(), r.all.median / y->all.median,
                r.all.p999, r.all.max);
  }
  // the classifier runs in every rigid and every high-level elastic tick (SafetyFrame::detect);
  // its part is timed on the lwr3
  const Result* cls = find("part/ContactClassifier::update");
  if (const Result* y = find("yardstick/pinocchio rnea/lwr3"); cls && y) {
    std::printf("\nContactClassifier::update median / Pinocchio rnea median of the lwr3 (same clock):\n");
    std::printf("  %-22s %6.2fx  (p99 %.0f ns", "lwr3", cls->all.median / y->all.median, cls->all.p99);
    for (const Result& r : ticks)
      if (r.name == "rigid/normal/lwr3")
        std::printf(", %.1f %% of the rigid/normal/lwr3 median", 100.0 * cls->all.median / r.all.median);
    std::printf(")\n");
  }
  const Result* dec = find("part/DeclaredContacts::match (one declaration, flag up)");
  if (const Result* y = find("yardstick/pinocchio rnea/lwr3"); dec && y)
    std::printf("DeclaredContacts::match median / Pinocchio rnea median of the lwr3: %.2fx (p99 %.0f ns)\n",
                dec->all.median / y->all.median, dec->all.p99);
  const Result* tw = find("part/tool wrench level (ContactIdentifier::identify, wrench, flag up)");
  if (const Result* y = find("yardstick/pinocchio rnea/lwr3"); tw && y)
    std::printf("tool wrench level median / Pinocchio rnea median of the lwr3: %.2fx (p99 %.0f ns)\n",
                tw->all.median / y->all.median, tw->all.p99);
  for (const char* name : {"part/ContactLocalizer::localize (lwr3 link 7, one sample)",
                           "part/ContactLocalizer::update_from (lwr3, links 4-7)",
                           "part/ContactLocalizer::update_from (lwr3 link 3, links 3-7, window)"})
    if (const Result* lr = find(name); lr)
      if (const Result* y = find("yardstick/pinocchio rnea/lwr3"); y)
        std::printf("%s median / Pinocchio rnea median of the lwr3: %.2fx (%.1f us, p99 %.1f us)\n", name + 5,
                    lr->all.median / y->all.median, 1e-3 * lr->all.median, 1e-3 * lr->all.p99);
  bool bad = false;
  for (const Result& r : ticks) bad |= r.mismatches != 0;
  if (bad) std::printf("\nWARNING: some replays did not reproduce the recording bitwise\n");
  if (g_failures) std::printf("\nWARNING: %d timed part calls returned an error status\n", g_failures);
  bad |= g_failures != 0;

  if (!opt.json.empty()) {
    std::ofstream f(opt.json);
    f << "{\n  \"timer_ns\": " << timer_ns << ",\n  \"scheduling\": \"" << sched << "\",\n  \"ticks\": [";
    for (std::size_t i = 0; i < ticks.size(); ++i) {
      const Result& r = ticks[i];
      f << (i ? ",\n" : "\n") << "    {\"name\": \"" << r.name << "\", \"all\": ";
      json_stats(f, r.all);
      f << ", \"allocs_per_tick\": " << r.allocs_per_tick << ", \"replay_mismatches\": " << r.mismatches
        << ", \"segment\": " << r.segment << ", \"note\": \"" << r.note << "\", \"groups\": {";
      for (std::size_t k = 0; k < r.groups.size(); ++k) {
        f << (k ? ", " : "") << "\"" << r.groups[k].first << "\": ";
        json_stats(f, r.groups[k].second);
      }
      f << "}}";
    }
    f << "\n  ],\n  \"parts\": [";
    for (std::size_t i = 0; i < parts.size(); ++i) {
      const Result& r = parts[i];
      f << (i ? ",\n" : "\n") << "    {\"name\": \"" << r.name << "\", \"all\": ";
      json_stats(f, r.all);
      f << ", \"allocs_per_call\": " << r.allocs_per_tick << ", \"note\": \"" << r.note << "\"}";
    }
    f << "\n  ]\n}\n";
  }
  return bad ? 1 : 0;
}
