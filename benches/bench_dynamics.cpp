// The fused observer pass against Orocos KDL, per call, on three 7- and 6-DoF arms.
//
//   Fused/<robot>        Dynamics::observer_terms: {p, C^T qd, g, T, U} in one O(N) pass
//   KdlDynParam/<robot>  KDL::ChainDynParam JntToMass + JntToCoriolis + JntToGravity, then
//                        p = M qd: what a KDL user assembles for the observer. It is *not* the
//                        same bundle: KDL has no C^T qd at all (it gives C qd), so this
//                        baseline does less than Fused and still has no momentum-residual term.
//   KdlRne/<robot>       KDL::ChainIdSolver_RNE::CartToJnt, one RNEA: the yardstick
//   OurRnea/<robot>      Dynamics::inverse_dynamics (RNEA)
//   OurCrba/<robot>      Dynamics::mass_matrix (CRBA)
//
// Each benchmark cycles through the same 64 random but fixed states of its robot (q inside the
// joint limits, |qd| <= 2 rad/s, |qdd| <= 5 rad/s^2), so caches and branch predictors see a
// realistic variety. Everything is allocated before the timed loop; an untimed sweep over the
// 64 states counts heap allocations (label `allocs/call`). Before running, the results
// of our solvers and KDL's are compared (custom context `check/<robot>`).
//
// After the run a table gives each benchmark's real time per call (the median when repeated)
// and its ratio to KdlRne for the same robot: on stdout after the console output, on stderr
// with --benchmark_format=json|csv so stdout stays machine-readable. All the usual flags work
// (--benchmark_filter, --benchmark_repetitions, --benchmark_out, ...).
#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <iostream>
#include <kdl/chaindynparam.hpp>
#include <kdl/chainidsolver_recursive_newton_euler.hpp>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "alloc_guard.hpp"
#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/model/builtin_models.hpp"
#include "safereflex/model/robot_model.hpp"

namespace {

using safereflex::Dynamics;
using safereflex::ObserverTerms;
using safereflex::RobotModel;
using safereflex::Status;
using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr int kStates = 64;  // a power of two: the state index wraps with a mask
constexpr unsigned kSeed = 2006;

struct Robot {
  std::string name;
  std::shared_ptr<const RobotModel> model;
};

std::vector<Robot> load_robots() {
  const std::string data = std::string(SAFEREFLEX_TEST_DATA_DIR) + "/robots/";
  auto urdf = [&](const char* name, const char* base, const char* tip) {
    return Robot{name, std::make_shared<const RobotModel>(
                           RobotModel::from_urdf(data + name + ".urdf", base, tip))};
  };
  return {Robot{"lwr3", std::make_shared<const RobotModel>(
                            safereflex::builtin_model("lwr3", SAFEREFLEX_MODEL_SOURCE_DIR))},
          urdf("panda", "panda_link0", "panda_link8"), urdf("ur5", "base_link", "tool0")};
}

// The fixed states of one robot, as Eigen vectors (ours) and KDL joint arrays (KDL's).
struct States {
  std::vector<VectorXd> q, qd, qdd;
  std::vector<KDL::JntArray> kq, kqd, kqdd;
};

KDL::JntArray to_kdl(const VectorXd& v) {
  KDL::JntArray a(static_cast<unsigned>(v.size()));
  a.data = v;
  return a;
}

States make_states(const RobotModel& m) {
  std::mt19937 rng(kSeed);  // same seed for every benchmark: same states per robot
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int n = m.dof();
  States s;
  for (int k = 0; k < kStates; ++k) {
    VectorXd q(n), qd(n), qdd(n);
    for (int i = 0; i < n; ++i) {
      const double lo = std::max(m.q_min()[i], -M_PI), hi = std::min(m.q_max()[i], M_PI);
      q[i] = lo + (u(rng) + 1.0) / 2.0 * (hi - lo);
      qd[i] = 2.0 * u(rng);
      qdd[i] = 5.0 * u(rng);
    }
    s.q.push_back(q);
    s.qd.push_back(qd);
    s.qdd.push_back(qdd);
    s.kq.push_back(to_kdl(q));
    s.kqd.push_back(to_kdl(qd));
    s.kqdd.push_back(to_kdl(qdd));
  }
  return s;
}

KDL::Vector kdl_gravity(const RobotModel& m) {
  return KDL::Vector(m.gravity().x(), m.gravity().y(), m.gravity().z());
}

// The timed loop shared by all benchmarks. call(i) does one call on state i and returns
// whether it succeeded. First an untimed sweep over all states checks success and counts heap
// allocations (it also warms the caches); then the timed loop cycles through the states.
template <class Call>
void cycle(benchmark::State& st, Call&& call) {
  bool ok = true;
  std::size_t allocs = 0;
  {
    safereflex::testing::AllocationGuard guard;
    for (int i = 0; i < kStates; ++i) ok = call(i) && ok;
    allocs = guard.count();
  }
  if (!ok) {
    st.SkipWithError("a call failed on one of the benchmark states");
    return;
  }
  int i = 0;
  for (auto _ : st) {
    benchmark::DoNotOptimize(call(i));
    benchmark::ClobberMemory();
    i = (i + 1) & (kStates - 1);
  }
  // a label, not a counter: the statistics of a counter that is always 0 print as nan
  char label[48];
  std::snprintf(label, sizeof label, "allocs/call=%g", static_cast<double>(allocs) / kStates);
  st.SetLabel(label);
}

void bm_fused(benchmark::State& st, std::shared_ptr<const RobotModel> model) {
  Dynamics dyn(model);
  ObserverTerms out(dyn.dof());
  const States s = make_states(*model);
  cycle(st, [&](int i) {
    const bool ok = dyn.observer_terms(s.q[i], s.qd[i], out) == Status::ok;
    benchmark::DoNotOptimize(out);
    return ok;
  });
}

void bm_kdl_dynparam(benchmark::State& st, std::shared_ptr<const RobotModel> model) {
  const int n = model->dof();
  KDL::ChainDynParam dp(model->kdl_chain(), kdl_gravity(*model));
  KDL::JntSpaceInertiaMatrix M(n);
  KDL::JntArray c(n), g(n);
  VectorXd p(n);
  const States s = make_states(*model);
  cycle(st, [&](int i) {
    const bool ok = (dp.JntToMass(s.kq[i], M) >= 0) & (dp.JntToCoriolis(s.kq[i], s.kqd[i], c) >= 0) &
                    (dp.JntToGravity(s.kq[i], g) >= 0);
    p.noalias() = M.data * s.kqd[i].data;
    benchmark::DoNotOptimize(p.data());
    benchmark::DoNotOptimize(c.data.data());
    benchmark::DoNotOptimize(g.data.data());
    return ok;
  });
}

void bm_kdl_rne(benchmark::State& st, std::shared_ptr<const RobotModel> model) {
  const int n = model->dof();
  KDL::ChainIdSolver_RNE rne(model->kdl_chain(), kdl_gravity(*model));
  const KDL::Wrenches f_ext(model->kdl_chain().getNrOfSegments(), KDL::Wrench::Zero());
  KDL::JntArray tau(n);
  const States s = make_states(*model);
  cycle(st, [&](int i) {
    const bool ok = rne.CartToJnt(s.kq[i], s.kqd[i], s.kqdd[i], f_ext, tau) >= 0;
    benchmark::DoNotOptimize(tau.data.data());
    return ok;
  });
}

void bm_our_rnea(benchmark::State& st, std::shared_ptr<const RobotModel> model) {
  Dynamics dyn(model);
  VectorXd tau(dyn.dof());
  const States s = make_states(*model);
  cycle(st, [&](int i) {
    const bool ok = dyn.inverse_dynamics(s.q[i], s.qd[i], s.qdd[i], tau) == Status::ok;
    benchmark::DoNotOptimize(tau.data());
    return ok;
  });
}

void bm_our_crba(benchmark::State& st, std::shared_ptr<const RobotModel> model) {
  Dynamics dyn(model);
  MatrixXd M(dyn.dof(), dyn.dof());
  const States s = make_states(*model);
  cycle(st, [&](int i) {
    const bool ok = dyn.mass_matrix(s.q[i], M) == Status::ok;
    benchmark::DoNotOptimize(M.data());
    return ok;
  });
}

using BenchFn = void (*)(benchmark::State&, std::shared_ptr<const RobotModel>);
const std::vector<std::pair<std::string, BenchFn>>& kinds() {
  static const std::vector<std::pair<std::string, BenchFn>> k = {{"Fused", bm_fused},
                                                                 {"KdlDynParam", bm_kdl_dynparam},
                                                                 {"KdlRne", bm_kdl_rne},
                                                                 {"OurRnea", bm_our_rnea},
                                                                 {"OurCrba", bm_our_crba}};
  return k;
}

double rel_err(const MatrixXd& a, const MatrixXd& b) {
  return (a - b).norm() / std::max(b.norm(), 1e-9);
}

// Untimed check that the compared computations agree, reported in the benchmark context.
std::string check_against_kdl(const RobotModel& m) {
  const int n = m.dof();
  Dynamics dyn(std::make_shared<const RobotModel>(m));
  ObserverTerms terms(n);
  MatrixXd M(n, n);
  VectorXd tau(n);
  KDL::ChainDynParam dp(m.kdl_chain(), kdl_gravity(m));
  KDL::ChainIdSolver_RNE rne(m.kdl_chain(), kdl_gravity(m));
  const KDL::Wrenches f_ext(m.kdl_chain().getNrOfSegments(), KDL::Wrench::Zero());
  KDL::JntSpaceInertiaMatrix kM(n);
  KDL::JntArray kg(n), ktau(n);
  const States s = make_states(m);
  double e_p = 0, e_g = 0, e_tau = 0, e_M = 0;
  for (int i = 0; i < kStates; ++i) {
    if (dyn.observer_terms(s.q[i], s.qd[i], terms) != Status::ok ||
        dyn.inverse_dynamics(s.q[i], s.qd[i], s.qdd[i], tau) != Status::ok ||
        dyn.mass_matrix(s.q[i], M) != Status::ok || dp.JntToMass(s.kq[i], kM) < 0 ||
        dp.JntToGravity(s.kq[i], kg) < 0 || rne.CartToJnt(s.kq[i], s.kqd[i], s.kqdd[i], f_ext, ktau) < 0)
      return "FAILED: a call returned an error";
    e_p = std::max(e_p, rel_err(terms.p, kM.data * s.qd[i]));
    e_g = std::max(e_g, rel_err(terms.g, kg.data));
    e_tau = std::max(e_tau, rel_err(tau, ktau.data));
    e_M = std::max(e_M, rel_err(M, kM.data));
  }
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "dof %d, %u KDL segments; max rel. error vs KDL: p %.1e, g %.1e, tau %.1e, M %.1e",
                n, m.kdl_chain().getNrOfSegments(), e_p, e_g, e_tau, e_M);
  return buf;
}

// Wraps the display reporter chosen by --benchmark_format and, at the end, prints the time per
// call of every benchmark and its ratio to KdlRne of the same robot.
class RatioReporter : public benchmark::BenchmarkReporter {
 public:
  RatioReporter(benchmark::BenchmarkReporter* inner, std::vector<std::string> robots)
      : inner_(inner), robots_(std::move(robots)) {}

  bool ReportContext(const Context& context) override { return inner_->ReportContext(context); }

  void ReportRuns(const std::vector<Run>& runs) override {
    inner_->ReportRuns(runs);
    for (const Run& r : runs) {
      if (r.error_occurred) continue;
      const double ns = r.GetAdjustedRealTime() * 1e9 / benchmark::GetTimeUnitMultiplier(r.time_unit);
      Entry& e = entries_[r.run_name.function_name];
      e.repetitions = std::max<int>(e.repetitions, static_cast<int>(r.repetitions));
      if (r.run_type == Run::RT_Iteration) {
        e.samples.push_back(ns);
      } else if (r.aggregate_name == "median") {
        e.median = ns;
      }
    }
  }

  void Finalize() override {
    inner_->Finalize();
    const bool console = dynamic_cast<benchmark::ConsoleReporter*>(inner_) != nullptr;
    print_table(console ? GetOutputStream() : GetErrorStream());
  }

 private:
  struct Entry {
    std::vector<double> samples;  // per repetition
    double median = -1.0;         // the library's median aggregate, when repeated
    int repetitions = 0;
    double value() const {
      if (median >= 0.0 || samples.empty()) return median;
      std::vector<double> v = samples;
      std::sort(v.begin(), v.end());
      const size_t k = v.size() / 2;
      return v.size() % 2 ? v[k] : 0.5 * (v[k - 1] + v[k]);
    }
  };

  double ns(const std::string& kind, const std::string& robot) const {
    const auto it = entries_.find(kind + "/" + robot);
    return it == entries_.end() ? -1.0 : it->second.value();
  }

  bool has(const std::string& kind, const std::string& robot) const { return ns(kind, robot) >= 0; }

  void print_table(std::ostream& os) const {
    std::vector<std::string> robots, rows;  // only those that ran (--benchmark_filter)
    for (const std::string& r : robots_)
      if (std::any_of(kinds().begin(), kinds().end(), [&](const auto& k) { return has(k.first, r); }))
        robots.push_back(r);
    for (const auto& k : kinds())
      if (std::any_of(robots.begin(), robots.end(), [&](const std::string& r) { return has(k.first, r); }))
        rows.push_back(k.first);
    if (rows.empty()) return;
    int reps = 0;
    for (const auto& [name, e] : entries_) reps = std::max(reps, e.repetitions);
    os << "\nReal time per call [ns]" << (reps > 1 ? " (median of " + std::to_string(reps) + " repetitions)" : "")
       << " and ratio to KdlRne of the same robot\n";
    char buf[64];
    std::snprintf(buf, sizeof buf, "%-12s", "");
    os << buf;
    for (const std::string& r : robots) {
      std::snprintf(buf, sizeof buf, " %20s", r.c_str());
      os << buf;
    }
    os << "\n";
    for (const std::string& kind : rows) {
      std::snprintf(buf, sizeof buf, "%-12s", kind.c_str());
      os << buf;
      for (const std::string& r : robots) {
        const double t = ns(kind, r), ref = ns("KdlRne", r);
        if (t < 0) {
          std::snprintf(buf, sizeof buf, " %20s", "-");
        } else if (ref > 0) {
          std::snprintf(buf, sizeof buf, " %10.0f  (%5.2fx)", t, t / ref);
        } else {
          std::snprintf(buf, sizeof buf, " %10.0f  (    -)", t);
        }
        os << buf;
      }
      os << "\n";
    }
    os << "Fused = {p, C^T qd, g, T, U}; KdlDynParam = M, C qd, g and p = M qd (KDL has no C^T qd,\n"
          "so that bundle lacks the momentum-observer term Fused also computes).\n";
  }

  benchmark::BenchmarkReporter* inner_;  // owned by the benchmark library
  std::vector<std::string> robots_;
  std::map<std::string, Entry> entries_;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;

  std::vector<Robot> robots;
  try {
    robots = load_robots();
  } catch (const std::exception& e) {
    std::cerr << "safereflex_bench_dynamics: cannot load the robot models: " << e.what() << "\n";
    return 1;
  }
  std::vector<std::string> names;
  for (const Robot& r : robots) {
    names.push_back(r.name);
    benchmark::AddCustomContext("check/" + r.name, check_against_kdl(*r.model));
    for (const auto& [kind, fn] : kinds())
      benchmark::RegisterBenchmark((kind + "/" + r.name).c_str(), fn, r.model)->Unit(benchmark::kNanosecond);
  }
  benchmark::AddCustomContext("note", "KDL has no C^T qd: KdlDynParam (M, C qd, g, p = M qd) lacks it, Fused has it");

  RatioReporter reporter(benchmark::CreateDefaultDisplayReporter(), names);
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
