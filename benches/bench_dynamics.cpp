// The fused observer terms against Pinocchio and Orocos KDL, per call, in one process and run.
//
//   Fused/<robot>        Dynamics::observer_terms: {p, C^T qd, g, T, U} in one O(N) pass
//   PinStock/<robot>     Pinocchio's stock route to the same bundle: crba (M, upper triangle,
//                        mirrored), p = M qd, computeCoriolisMatrix then C^T qd,
//                        computeGeneralizedGravity, T = 1/2 qd.p
//   PinExpert/<robot>    what an expert writes on Pinocchio: computeJointJacobians (poses, world
//                        motion subspaces S_i) and one O(N) loop over its data: world velocities,
//                        body momenta oY_i ov_i, subtree momenta H_i, p_i = S_i.H_i,
//                        (C^T qd)_i = (ov_i x S_i).H_i, g_i from subtree mass and first moment, T
//   PinRnea/<robot>      pinocchio::rnea: the yardstick of every ratio
//   KdlDynParam/<robot>  KDL::ChainDynParam JntToMass + JntToCoriolis + JntToGravity, then
//                        p = M qd. *Not* the same bundle: KDL has no C^T qd (it gives C qd)
//   KdlEstimator/<robot> KDL::ChainExternalWrenchEstimator::JntToExtWrench, one sample of KDL's
//                        own momentum observer (M, C qd, g, M's finite-difference rate, the
//                        residual, and the wrench by an SVD of the tip Jacobian)
//   KdlRne/<robot>       KDL::ChainIdSolver_RNE::CartToJnt (RNEA)
//   OurRnea/<robot>      Dynamics::inverse_dynamics (RNEA)
//   OurCrba/<robot>      Dynamics::mass_matrix (CRBA)
//
// Robots: lwr3 (built in), panda and ur5 (tests/data/robots), and synthetic serial chains
// chain2, chain7, chain14, chain28 (RobotModel::from_kdl_chain) for the scaling in DoF. The
// Pinocchio models of the three arms come from the same URDFs through pinocchio::urdf::buildModel
// (converted at build time by safereflex_pin_urdf_model, see pin_urdf_model.cpp); those of the
// synthetic chains are built with Model::addJoint from our bodies. Gravity is set to ours.
// Without SAFEREFLEX_HAVE_PINOCCHIO (CMake option SAFEREFLEX_BENCH_PINOCCHIO) the Pin* rows are
// absent and the ratios refer to KdlRne.
//
// Each benchmark cycles through the same 64 random but fixed states of its robot (q inside the
// joint limits, |qd| <= 2 rad/s, |qdd| <= 5 rad/s^2). Everything is allocated before the timed
// loop; an untimed sweep over the 64 states counts heap allocations (label `allocs/call`).
// Before running, every route's results are compared with ours (custom context `check/<robot>`).
//
// After the run: tables of the time per call (the median when repeated) and its ratio to the
// yardstick, the targets of issue 6 and the scaling per DoF; on stdout after the console output,
// on stderr with --benchmark_format=json|csv. The tables use the CPU time per call by default
// (--table_time=real for the wall time): on a shared machine the wall time also counts the
// intervals in which the thread was preempted by other processes. --summary_json=<file> also
// writes the tables as JSON. All Google Benchmark flags work (--benchmark_filter,
// --benchmark_repetitions, --benchmark_out=<file> --benchmark_out_format=json, ...).
#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <fstream>
#include <iostream>
#include <kdl/chaindynparam.hpp>
#include <kdl/chainexternalwrenchestimator.hpp>
#include <kdl/chainidsolver_recursive_newton_euler.hpp>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "alloc_guard.hpp"
#include "bench_common.hpp"
#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/model/builtin_models.hpp"
#include "safereflex/model/robot_model.hpp"

#ifdef SAFEREFLEX_HAVE_PINOCCHIO
#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/rnea.hpp"
#endif

namespace {

using safereflex::Dynamics;
using safereflex::ObserverTerms;
using safereflex::RobotModel;
using safereflex::Status;
using Eigen::MatrixXd;
using Eigen::VectorXd;
namespace bench = safereflex::bench;
using bench::States;

constexpr int kStates = 64;  // a power of two: the state index wraps with a mask
constexpr unsigned kSeed = 2006;
constexpr int kChainDofs[] = {2, 7, 14, 28};

#ifdef SAFEREFLEX_HAVE_PINOCCHIO
constexpr bool kPinocchio = true;
const char* const kYardstick = "PinRnea";
#else
constexpr bool kPinocchio = false;
const char* const kYardstick = "KdlRne";
#endif

struct Robot {
  Robot(std::string n, std::shared_ptr<const RobotModel> m, bool s = false)
      : name(std::move(n)), model(std::move(m)), synthetic(s) {}
  std::string name;
  std::shared_ptr<const RobotModel> model;
  bool synthetic = false;
#ifdef SAFEREFLEX_HAVE_PINOCCHIO
  std::shared_ptr<const pinocchio::Model> pin;
#endif
};

std::vector<Robot> load_robots() {
  std::vector<Robot> robots;
  for (const bench::Arm& a : bench::arms()) robots.push_back(Robot{a.name, bench::load_arm(a.name)});
  for (int n : kChainDofs) robots.push_back(Robot{"chain" + std::to_string(n), bench::synthetic_model(n), true});
#ifdef SAFEREFLEX_HAVE_PINOCCHIO
  for (Robot& r : robots)
    r.pin = r.synthetic ? bench::pin_from_bodies(*r.model) : bench::pin_from_urdf(r.name, *r.model);
#endif
  return robots;
}

States make_states(const RobotModel& m) { return bench::make_states(m, kStates, kSeed); }

KDL::Vector kdl_gravity(const RobotModel& m) { return KDL::Vector(m.gravity().x(), m.gravity().y(), m.gravity().z()); }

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

// ---- the routes ---------------------------------------------------------------------------------

void bm_fused(benchmark::State& st, const Robot& r) {
  Dynamics dyn(r.model);
  ObserverTerms out(dyn.dof());
  const States s = make_states(*r.model);
  cycle(st, [&](int i) {
    const bool ok = dyn.observer_terms(s.q[i], s.qd[i], out) == Status::ok;
    benchmark::DoNotOptimize(out);
    return ok;
  });
}

#ifdef SAFEREFLEX_HAVE_PINOCCHIO
using bench::PinTerms;
using bench::pin_expert;
using bench::pin_stock;

void bm_pin_stock(benchmark::State& st, const Robot& r) {
  pinocchio::Data data(*r.pin);
  PinTerms out(r.model->dof());
  const States s = make_states(*r.model);
  cycle(st, [&](int i) {
    pin_stock(*r.pin, data, s.q[i], s.qd[i], out);
    benchmark::DoNotOptimize(out);
    return true;
  });
}

void bm_pin_expert(benchmark::State& st, const Robot& r) {
  pinocchio::Data data(*r.pin);
  PinTerms out(r.model->dof());
  const States s = make_states(*r.model);
  cycle(st, [&](int i) {
    pin_expert(*r.pin, data, s.q[i], s.qd[i], out);
    benchmark::DoNotOptimize(out);
    return true;
  });
}

void bm_pin_rnea(benchmark::State& st, const Robot& r) {
  pinocchio::Data data(*r.pin);
  const States s = make_states(*r.model);
  cycle(st, [&](int i) {
    pinocchio::rnea(*r.pin, data, s.q[i], s.qd[i], s.qdd[i]);
    benchmark::DoNotOptimize(data.tau.data());
    return true;
  });
}
#endif

void bm_kdl_dynparam(benchmark::State& st, const Robot& r) {
  const int n = r.model->dof();
  KDL::ChainDynParam dp(r.model->kdl_chain(), kdl_gravity(*r.model));
  KDL::JntSpaceInertiaMatrix M(n);
  KDL::JntArray c(n), g(n);
  VectorXd p(n);
  const States s = make_states(*r.model);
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

// KDL's momentum observer, one sample per call (1 kHz, gain 25 /s like ours, filter 0.5).
void bm_kdl_estimator(benchmark::State& st, const Robot& r) {
  KDL::ChainExternalWrenchEstimator est(r.model->kdl_chain(), kdl_gravity(*r.model), 1000.0, 25.0, 0.5);
  const States s = make_states(*r.model);
  if (est.setInitialMomentum(s.kq[0], s.kqd[0]) < 0) {
    st.SkipWithError("setInitialMomentum failed");
    return;
  }
  KDL::Wrench w;
  cycle(st, [&](int i) {
    // joint torques: the benchmark's accelerations reused as a torque sample
    const bool ok = est.JntToExtWrench(s.kq[i], s.kqd[i], s.kqdd[i], w) >= 0;
    benchmark::DoNotOptimize(w);
    return ok;
  });
}

void bm_kdl_rne(benchmark::State& st, const Robot& r) {
  const int n = r.model->dof();
  KDL::ChainIdSolver_RNE rne(r.model->kdl_chain(), kdl_gravity(*r.model));
  const KDL::Wrenches f_ext(r.model->kdl_chain().getNrOfSegments(), KDL::Wrench::Zero());
  KDL::JntArray tau(n);
  const States s = make_states(*r.model);
  cycle(st, [&](int i) {
    const bool ok = rne.CartToJnt(s.kq[i], s.kqd[i], s.kqdd[i], f_ext, tau) >= 0;
    benchmark::DoNotOptimize(tau.data.data());
    return ok;
  });
}

void bm_our_rnea(benchmark::State& st, const Robot& r) {
  Dynamics dyn(r.model);
  VectorXd tau(dyn.dof());
  const States s = make_states(*r.model);
  cycle(st, [&](int i) {
    const bool ok = dyn.inverse_dynamics(s.q[i], s.qd[i], s.qdd[i], tau) == Status::ok;
    benchmark::DoNotOptimize(tau.data());
    return ok;
  });
}

void bm_our_crba(benchmark::State& st, const Robot& r) {
  Dynamics dyn(r.model);
  MatrixXd M(dyn.dof(), dyn.dof());
  const States s = make_states(*r.model);
  cycle(st, [&](int i) {
    const bool ok = dyn.mass_matrix(s.q[i], M) == Status::ok;
    benchmark::DoNotOptimize(M.data());
    return ok;
  });
}

using BenchFn = void (*)(benchmark::State&, const Robot&);
struct Kind {
  std::string name;
  BenchFn fn;
};
const std::vector<Kind>& kinds() {
  static const std::vector<Kind> k = {
    {"Fused", bm_fused},
#ifdef SAFEREFLEX_HAVE_PINOCCHIO
    {"PinStock", bm_pin_stock},
    {"PinExpert", bm_pin_expert},
    {"PinRnea", bm_pin_rnea},
#endif
    {"KdlDynParam", bm_kdl_dynparam},
    {"KdlEstimator", bm_kdl_estimator},
    {"KdlRne", bm_kdl_rne},
    {"OurRnea", bm_our_rnea},
    {"OurCrba", bm_our_crba},
  };
  return k;
}

// ---- the untimed check that every route computes the same ---------------------------------------

double rel_err(const MatrixXd& a, const MatrixXd& b) { return (a - b).norm() / std::max(b.norm(), 1e-9); }

std::string check_routes(const Robot& r) {
  const RobotModel& m = *r.model;
  const int n = m.dof();
  Dynamics dyn(r.model);
  ObserverTerms terms(n);
  MatrixXd M(n, n);
  VectorXd tau(n);
  KDL::ChainDynParam dp(m.kdl_chain(), kdl_gravity(m));
  KDL::ChainIdSolver_RNE rne(m.kdl_chain(), kdl_gravity(m));
  const KDL::Wrenches f_ext(m.kdl_chain().getNrOfSegments(), KDL::Wrench::Zero());
  KDL::JntSpaceInertiaMatrix kM(n);
  KDL::JntArray kg(n), ktau(n);
  const States s = make_states(m);
  double e_kdl = 0;    // KDL vs ours: p, g, tau, M
#ifdef SAFEREFLEX_HAVE_PINOCCHIO
  pinocchio::Data data(*r.pin);
  PinTerms stock(n), expert(n);
  double e_stock = 0, e_expert = 0, e_rnea = 0;
#endif
  for (int i = 0; i < kStates; ++i) {
    if (dyn.observer_terms(s.q[i], s.qd[i], terms) != Status::ok ||
        dyn.inverse_dynamics(s.q[i], s.qd[i], s.qdd[i], tau) != Status::ok || dyn.mass_matrix(s.q[i], M) != Status::ok ||
        dp.JntToMass(s.kq[i], kM) < 0 || dp.JntToGravity(s.kq[i], kg) < 0 ||
        rne.CartToJnt(s.kq[i], s.kqd[i], s.kqdd[i], f_ext, ktau) < 0)
      return "FAILED: a call returned an error";
    e_kdl = std::max({e_kdl, rel_err(terms.p, kM.data * s.qd[i]), rel_err(terms.g, kg.data), rel_err(tau, ktau.data),
                      rel_err(M, kM.data)});
#ifdef SAFEREFLEX_HAVE_PINOCCHIO
    auto err = [&](const PinTerms& t) {
      return std::max({rel_err(t.p, terms.p), rel_err(t.ct_qd, terms.ct_qd), rel_err(t.g, terms.g),
                       std::abs(t.T - terms.T) / std::max(std::abs(terms.T), 1e-9)});
    };
    pin_stock(*r.pin, data, s.q[i], s.qd[i], stock);
    e_stock = std::max(e_stock, err(stock));
    pin_expert(*r.pin, data, s.q[i], s.qd[i], expert);
    e_expert = std::max(e_expert, err(expert));
    pinocchio::rnea(*r.pin, data, s.q[i], s.qd[i], s.qdd[i]);
    e_rnea = std::max(e_rnea, rel_err(data.tau, tau));
#endif
  }
  char buf[400];
  int len = std::snprintf(buf, sizeof buf,
                          "dof %d, %u KDL segments; max rel. error vs ours: KDL (p, g, tau, M) %.1e", n,
                          m.kdl_chain().getNrOfSegments(), e_kdl);
#ifdef SAFEREFLEX_HAVE_PINOCCHIO
  std::snprintf(buf + len, sizeof buf - len,
                "; Pinocchio (%s, nv %d) stock (p, C^T qd, g, T) %.1e, expert %.1e, rnea %.1e",
                r.synthetic ? "Model::addJoint" : "urdf::buildModel", r.pin->nv, e_stock, e_expert, e_rnea);
#else
  (void)len;
#endif
  return buf;
}

// ---- the report ---------------------------------------------------------------------------------

// Wraps the display reporter chosen by --benchmark_format and, at the end, prints the tables.
class RatioReporter : public benchmark::BenchmarkReporter {
 public:
  RatioReporter(benchmark::BenchmarkReporter* inner, std::vector<std::string> robots, std::string summary_json,
                bool cpu_time)
      : inner_(inner), robots_(std::move(robots)), summary_json_(std::move(summary_json)), cpu_time_(cpu_time) {}

  bool ReportContext(const Context& context) override { return inner_->ReportContext(context); }

  void ReportRuns(const std::vector<Run>& runs) override {
    inner_->ReportRuns(runs);
    for (const Run& r : runs) {
      if (r.error_occurred) continue;
      const double t = cpu_time_ ? r.GetAdjustedCPUTime() : r.GetAdjustedRealTime();
      const double ns = t * 1e9 / benchmark::GetTimeUnitMultiplier(r.time_unit);
      Entry& e = entries_[r.run_name.function_name];
      e.repetitions = std::max<int>(e.repetitions, static_cast<int>(r.repetitions));
      if (r.run_type == Run::RT_Iteration) {
        e.samples.push_back(ns);
      } else if (r.aggregate_name == "median") {
        e.median = ns;
      } else if (r.aggregate_name == "cv") {
        e.cv_aggregate = t / benchmark::GetTimeUnitMultiplier(r.time_unit);  // a fraction
      }
    }
  }

  void Finalize() override {
    inner_->Finalize();
    const bool console = dynamic_cast<benchmark::ConsoleReporter*>(inner_) != nullptr;
    std::ostream& os = console ? GetOutputStream() : GetErrorStream();
    print_tables(os);
    if (!summary_json_.empty()) write_json();
  }

 private:
  struct Entry {
    std::vector<double> samples;  // per repetition
    double median = -1.0;         // the library's median aggregate, when repeated
    int repetitions = 0;
    double cv_aggregate = -1.0;   // the library's cv aggregate, when repeated
    double cv() const {  // coefficient of variation of the repetitions, -1 if fewer than 2
      if (cv_aggregate >= 0.0) return cv_aggregate;
      if (samples.size() < 2) return -1.0;
      double mean = 0.0, var = 0.0;
      for (double x : samples) mean += x / samples.size();
      for (double x : samples) var += (x - mean) * (x - mean) / (samples.size() - 1);
      return std::sqrt(var) / mean;
    }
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
  double ratio(const std::string& a, const std::string& b, const std::string& robot) const {
    const double x = ns(a, robot), y = ns(b, robot);
    return x > 0 && y > 0 ? x / y : -1.0;
  }
  bool has(const std::string& kind, const std::string& robot) const { return ns(kind, robot) >= 0; }
  static bool is_chain(const std::string& robot) { return robot.rfind("chain", 0) == 0; }
  static int chain_dof(const std::string& robot) { return std::atoi(robot.c_str() + 5); }

  void print_table(std::ostream& os, const std::vector<std::string>& robots, const char* title) const {
    std::vector<std::string> rows;
    for (const Kind& k : kinds())
      if (std::any_of(robots.begin(), robots.end(), [&](const std::string& r) { return has(k.name, r); }))
        rows.push_back(k.name);
    if (rows.empty()) return;
    os << "\n" << title << "\n";
    char buf[64];
    std::snprintf(buf, sizeof buf, "%-13s", "");
    os << buf;
    for (const std::string& r : robots) {
      std::snprintf(buf, sizeof buf, " %20s", r.c_str());
      os << buf;
    }
    os << "\n";
    for (const std::string& kind : rows) {
      std::snprintf(buf, sizeof buf, "%-13s", kind.c_str());
      os << buf;
      for (const std::string& r : robots) {
        const double t = ns(kind, r), q = ratio(kind, kYardstick, r);
        if (t < 0)
          std::snprintf(buf, sizeof buf, " %20s", "-");
        else if (q > 0)
          std::snprintf(buf, sizeof buf, " %10.0f  (%5.2fx)", t, q);
        else
          std::snprintf(buf, sizeof buf, " %10.0f  (    -)", t);
        os << buf;
      }
      os << "\n";
    }
  }

  void print_tables(std::ostream& os) const {
    std::vector<std::string> arms, chains;
    for (const std::string& r : robots_)
      if (std::any_of(kinds().begin(), kinds().end(), [&](const Kind& k) { return has(k.name, r); }))
        (is_chain(r) ? chains : arms).push_back(r);
    int reps = 0;
    for (const auto& [name, e] : entries_) reps = std::max(reps, e.repetitions);
    const std::string how = std::string(cpu_time_ ? "CPU" : "Real") + " time per call [ns]" +
                            (reps > 1 ? " (median of " + std::to_string(reps) + " repetitions)" : std::string()) +
                            " and ratio to " + kYardstick + " of the same robot";
    print_table(os, arms, (how + ": arms").c_str());
    print_table(os, chains, (how + ": synthetic chains").c_str());
    // the targets of issue 6 on the arms
    char buf[200];
    if (!arms.empty()) {
      os << "\nTargets (issue 6), per arm:\n";
      struct Target {
        const char* what;
        const char* a;
        const char* b;
        double bound;
        bool at_most;
      };
      const Target targets[] = {{"Fused / PinRnea", "Fused", "PinRnea", 0.45, true},
                                {"PinExpert / Fused", "PinExpert", "Fused", 2.0, false},
                                {"PinStock / Fused", "PinStock", "Fused", 4.0, false},
                                {"KdlEstimator / Fused", "KdlEstimator", "Fused", 20.0, false}};
      auto print_targets = [&](const std::string& fused) {
        for (const Target& t : targets) {
          const std::string a = t.a == std::string("Fused") ? fused : t.a, b = t.b == std::string("Fused") ? fused : t.b;
          std::string what = t.what;
          if (fused != "Fused") what.replace(what.find("Fused"), 5, fused);
          std::snprintf(buf, sizeof buf, "  %-27s %s %5.2f:", what.c_str(), t.at_most ? "<=" : ">=", t.bound);
          os << buf;
          for (const std::string& r : arms) {
            const double q = ratio(a, b, r);
            if (q < 0)
              std::snprintf(buf, sizeof buf, "  %s -", r.c_str());
            else
              std::snprintf(buf, sizeof buf, "  %s %.2f (%s)", r.c_str(), q,
                            (t.at_most ? q <= t.bound : q >= t.bound) ? "met" : "MISSED");
            os << buf;
          }
          os << "\n";
        }
      };
      print_targets("Fused");
    }
    // scaling in DoF
    if (!chains.empty() && has("Fused", "chain7")) {
      os << "\nScaling (synthetic chains): Fused time, per DoF, and relative to the 7-DoF chain "
            "(target: 28 DoF <= 4.5x 7 DoF)\n";
      for (const std::string& r : chains) {
        const double t = ns("Fused", r), t7 = ns("Fused", "chain7");
        if (t < 0) continue;
        const int n = chain_dof(r);
        std::snprintf(buf, sizeof buf, "  %-8s %8.0f ns  %6.1f ns/DoF  %5.2fx 7-DoF", r.c_str(), t, t / n, t / t7);
        os << buf;
        if (has("OurRnea", r) && has("OurRnea", "chain7")) {
          std::snprintf(buf, sizeof buf, "   (OurRnea %5.2fx)", ns("OurRnea", r) / ns("OurRnea", "chain7"));
          os << buf;
        }
        const double rn = ns(kYardstick, r);
        if (rn > 0) {
          std::snprintf(buf, sizeof buf, "   (%s %6.0f ns, %5.2fx its 7-DoF; Fused/%s %.2f)", kYardstick, rn,
                        rn / ns(kYardstick, "chain7"), kYardstick, t / rn);
          os << buf;
        }
        os << "\n";
      }
    }
    {
      std::vector<std::pair<double, std::string>> cvs;
      for (const auto& [name, e] : entries_)
        if (e.cv() >= 0) cvs.emplace_back(e.cv(), name);
      if (!cvs.empty()) {
        std::sort(cvs.begin(), cvs.end());
        std::snprintf(buf, sizeof buf, "\nRepetitions: coefficient of variation median %.1f %%, max %.1f %% (%s)\n",
                      100 * cvs[cvs.size() / 2].first, 100 * cvs.back().first, cvs.back().second.c_str());
        os << buf;
      }
    }
    os << "Fused = {p, C^T qd, g, T, U}; PinStock/PinExpert = {p, C^T qd, g, T}; KdlDynParam = M, C qd, g and\n"
          "p = M qd (KDL has no C^T qd); KdlEstimator = one sample of KDL's momentum observer and wrench.\n";
  }

  void write_json() const {
    std::ofstream f(summary_json_);
    f << "{\n  \"yardstick\": \"" << kYardstick << "\",\n  \"pinocchio\": " << (kPinocchio ? "true" : "false")
      << ",\n  \"time\": \"" << (cpu_time_ ? "cpu" : "real") << "\",\n  \"ns\": {";
    bool first = true;
    for (const auto& [name, e] : entries_) {
      f << (first ? "\n" : ",\n") << "    \"" << name << "\": {\"ns\": " << e.value()
        << ", \"repetitions\": " << e.repetitions;
      if (e.cv() >= 0) f << ", \"cv\": " << e.cv();
      const std::string robot = name.substr(name.find('/') + 1), kind = name.substr(0, name.find('/'));
      const double q = ratio(kind, kYardstick, robot);
      if (q > 0) f << ", \"ratio_to_yardstick\": " << q;
      f << "}";
      first = false;
    }
    f << "\n  }\n}\n";
  }

  benchmark::BenchmarkReporter* inner_;  // owned by the benchmark library
  std::vector<std::string> robots_;
  std::string summary_json_;
  bool cpu_time_;
  std::map<std::string, Entry> entries_;
};

}  // namespace

int main(int argc, char** argv) {
  // our own flag, taken out before Google Benchmark parses the rest
  std::string summary_json;
  bool cpu_time = true;
  int kept = 1;
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--summary_json=", 15) == 0) {
      summary_json = argv[i] + 15;
    } else if (std::strcmp(argv[i], "--table_time=real") == 0 || std::strcmp(argv[i], "--table_time=cpu") == 0) {
      cpu_time = std::strcmp(argv[i], "--table_time=cpu") == 0;
    } else if (std::strncmp(argv[i], "--table_time=", 13) == 0) {
      std::cerr << "safereflex_bench_dynamics: --table_time=cpu|real\n";
      return 1;
    } else {
      argv[kept++] = argv[i];
    }
  }
  argc = kept;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;

  static std::vector<Robot> robots;  // outlive the registered benchmarks
  try {
    robots = load_robots();
  } catch (const std::exception& e) {
    std::cerr << "safereflex_bench_dynamics: cannot load the robot models: " << e.what() << "\n";
    return 1;
  }
  std::vector<std::string> names;
  for (const Robot& r : robots) {
    names.push_back(r.name);
    benchmark::AddCustomContext("check/" + r.name, check_routes(r));
    for (const Kind& k : kinds())
      benchmark::RegisterBenchmark((k.name + "/" + r.name).c_str(), k.fn, std::cref(r))->Unit(benchmark::kNanosecond);
  }
#ifdef SAFEREFLEX_HAVE_PINOCCHIO
#ifdef SAFEREFLEX_PIN_INLINE
  benchmark::AddCustomContext("pinocchio", std::string(PINOCCHIO_VERSION) + ", algorithms instantiated in this binary");
#else
  benchmark::AddCustomContext("pinocchio", std::string(PINOCCHIO_VERSION) + ", the wheel's compiled libpinocchio_default");
#endif
#endif
  benchmark::AddCustomContext("yardstick", kYardstick);

  RatioReporter reporter(benchmark::CreateDefaultDisplayReporter(), names, summary_json, cpu_time);
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
