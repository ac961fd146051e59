// A controller that embeds safereflex: it links the installed package (find_package(safereflex)),
// owns its own periodic loop, and calls RigidPipeline::tick once per period. Here the "robot" is
// the library's rigid plant (sim/rigid_plant.hpp) stepped inside the loop, so the program runs
// the pipeline against the simulator in real time and prints jitter and miss statistics.
//
//   embed_in_controller MODEL_DIR [SECONDS=5] [PERIOD_US=1000] [PUSH_AT_S=-1]
//
// MODEL_DIR: the installed models (<prefix>/share/safereflex/models). PUSH_AT_S >= 0 pushes
// link 4 for 0.2 s from then, so the run goes through a reflex. Exit code
//   0  the loop kept its period (at most 1 miss in 100 cycles, no release skipped) and the
//      pipeline never faulted;
//   3  this machine did not keep the period (a release skipped, or more than 1 miss in 100), and
//      the pipeline faulted only as it must on that: sample_gap (the drives' counter jumped) or
//      deadline_missed. Not a real-time result, but a correct pipeline: run it on an RT kernel;
//   1  the pipeline faulted for any other reason, or on a timing fault the runner did not see, or
//      a push ran without a reflex;
//   2  bad arguments.
//
// What belongs where (docs/realtime.md):
//   before the loop (may allocate, may throw): the model, the pipeline, the plant, runner.prepare()
//   in the loop (no allocation, no exception, no lock): tick(), the plant step, event draining
#include <safereflex/model/builtin_models.hpp>
#include <safereflex/rt/periodic_runner.hpp>
#include <safereflex/rt/rigid_pipeline.hpp>
#include <safereflex/sim/rigid_plant.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>

namespace sr = safereflex;

int main(int argc, char** argv) {
  if (argc < 2 || argc > 5) {
    std::fprintf(stderr, "usage: embed_in_controller MODEL_DIR [SECONDS=5] [PERIOD_US=1000] [PUSH_AT_S=-1]\n");
    return 2;
  }
  const double seconds = argc > 2 ? std::atof(argv[2]) : 5.0;
  const double period = (argc > 3 ? std::atof(argv[3]) : 1000.0) * 1e-6;
  const double push_at = argc > 4 ? std::atof(argv[4]) : -1.0;
  if (!(seconds > 0 && seconds <= 3600) || !(period >= 1e-4 && period <= 1e-1)) {
    std::fprintf(stderr, "embed_in_controller: SECONDS = %g must be in (0, 3600], PERIOD_US = %g in [100, 100000]\n",
                 seconds, period * 1e6);
    return 2;
  }
  // ---- set-up: allocates, may throw --------------------------------------------------------
  std::shared_ptr<const sr::RobotModel> model;
  try {
    model = std::make_shared<const sr::RobotModel>(sr::builtin_model("lwr3", argv[1]));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "embed_in_controller: %s\n", e.what());
    return 2;
  }
  const int n = model->dof();
  sr::RigidPipelineConfig config = sr::RigidPipelineConfig::defaults(*model);
  config.dt = period;
  // config.D_reflex is K_D by default: the damped reflex (a light joint does not whip while the arm yields)
  sr::RigidPipeline pipeline(model, config);
  sr::RigidPlant plant(model, 4);
  Eigen::VectorXd q0(n), tau = Eigen::VectorXd::Zero(n), push = Eigen::VectorXd::Zero(n);
  q0 << 0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3;
  push << 5.0, -22.0, 4.0, 18.0, 0.0, 0.0, 0.0;  // a push on link 4 (joints 1-4), [N m]
  plant.set_state(q0, Eigen::VectorXd::Zero(n));
  sr::RigidInput in;
  sr::RigidOutput out;
  in.n = n;
  sr::RunnerOptions options;
  options.period = period;
  sr::PeriodicRunner runner(options);
  const sr::RunnerSetup setup = runner.prepare();
  std::printf("embed_in_controller: lwr3, %.0f us period, %.1f s; SCHED_FIFO %s%s; mlockall %s%s\n", period * 1e6,
              seconds, setup.fifo ? "yes" : "no: ", setup.fifo_note, setup.memory_locked ? "yes" : "no: ",
              setup.memory_note);
  std::int64_t faults = 0, reflexes = 0;
  sr::Status fault_cause = sr::Status::ok;
  sr::OperationState last = sr::OperationState::normal;
  // ---- the loop: real-time safe ----------------------------------------------------------------
  const auto cycles = static_cast<std::int64_t>(std::llround(seconds / period));
  const sr::RunnerReport report = runner.run(cycles, [&](const sr::CycleInfo& c) {
    for (int j = 0; j < n; ++j) {
      in.q[j] = plant.q()[j];
      in.qd[j] = plant.qd()[j];
      in.tau_applied[j] = tau[j];
      in.q_d[j] = q0[j];
    }
    in.sequence = c.release;  // what the drives' counter would show: a long stall is a sample_gap
    in.deadline_missed = c.previous_missed;
    pipeline.tick(in, out);
    if (out.state != last) {
      if (out.state == sr::OperationState::fault && faults++ == 0) fault_cause = out.status;
      reflexes += out.state == sr::OperationState::reflex;
      last = out.state;
    }
    if (out.state == sr::OperationState::stopped) in.request = sr::Request::resume;  // retreat done: resume
    else in.request = sr::Request::none;
    for (int j = 0; j < n; ++j) tau[j] = out.tau_cmd[j];
    const double t = static_cast<double>(c.index) * period;
    const bool pushing = push_at >= 0 && t >= push_at && t < push_at + 0.2;
    plant.step(period, tau, [&](double, const Eigen::VectorXd&, const Eigen::VectorXd&, Eigen::VectorXd& tau_K) {
      if (pushing) tau_K = push;
      else tau_K.setZero();
    });
    sr::Event e;
    while (pipeline.events().pop(e)) {  // a real controller would hand these to a logger thread
    }
    return true;
  });
  // ---- report -------------------------------------------------------------------------------
  auto us = [](std::int64_t ns) { return static_cast<double>(ns) * 1e-3; };
  std::printf("cycles %lld, deadline misses %lld (max %lld in a row), skipped releases %lld\n",
              static_cast<long long>(report.cycles), static_cast<long long>(report.deadline_misses),
              static_cast<long long>(report.max_misses_in_row), static_cast<long long>(report.skipped_releases));
  std::printf("%-26s %9s %9s %9s %9s %9s\n", "[us]", "mean", "p50", "p99", "p99.9", "max");
  for (const auto& [name, h] : {std::pair<const char*, const sr::LatencyHistogram*>{"wake-up latency", &report.wakeup},
                                {"step (tick + plant)", &report.step}})
    std::printf("%-26s %9.1f %9.1f %9.1f %9.1f %9.1f\n", name, h->mean_ns() * 1e-3, us(h->quantile_ns(0.5)),
                us(h->quantile_ns(0.99)), us(h->quantile_ns(0.999)), us(h->max_ns()));
  std::printf("pipeline: %lld reflex episode(s), %lld fault(s)%s%s, final state %s\n", static_cast<long long>(reflexes),
              static_cast<long long>(faults), faults ? ", the first: " : "", faults ? sr::to_string(fault_cause) : "",
              sr::to_string(out.state));
  if (push_at >= 0 && push_at + 0.2 <= seconds && faults == 0 && reflexes == 0) {
    std::printf("the push on link 4 at %.2f s was not detected: no reflex\n", push_at);
    return 1;
  }
  const bool kept_period = report.skipped_releases == 0 && report.deadline_misses * 100 <= report.cycles;
  if (faults == 0 && kept_period) return 0;
  const bool timing_fault = fault_cause == sr::Status::sample_gap || fault_cause == sr::Status::deadline_missed;
  const bool runner_saw_it = fault_cause == sr::Status::sample_gap ? report.skipped_releases > 0
                                                                   : report.max_misses_in_row > 0;
  if (faults == 0 || (timing_fault && runner_saw_it)) {
    std::printf("this machine did not keep the %.0f us period; the pipeline reacted as it must (exit 3: not a "
                "real-time result; docs/realtime.md says how to get one)\n",
                period * 1e6);
    return 3;
  }
  return 1;
}
