// Python bindings of observers/: the streaming MomentumResidual and EnergySignal, and the batch
// functions momentum_residual() / energy_signal() for logs (loops in C++, GIL released).
#include <pybind11/stl.h>

#include <cstdio>

#include "bind_common.hpp"
#include "safereflex/defaults.hpp"
#include "safereflex/dynamics/payload_estimator.hpp"
#include "safereflex/observers/elastic_residual.hpp"
#include "safereflex/observers/momentum_residual.hpp"
#include "safereflex/observers/residual_payload.hpp"
#include "safereflex/observers/residual_regressor.hpp"
#include "safereflex/progress.hpp"

namespace safereflex::python {
namespace {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

TorqueMode torque_mode_arg(const std::string& s) {
  if (s == "held") return TorqueMode::held;
  if (s == "sampled") return TorqueMode::sampled;
  throw py::value_error("torque: expected \"held\" or \"sampled\", got \"" + s + "\"");
}

struct Trajectory {
  RowMatrix q, qd, tau;
  Eigen::VectorXd h;
};
Trajectory trajectory_arg(const RobotModel& m, const py::object& q, const py::object& qd, const py::object& tau,
                          const py::object& dt, const py::object& t) {
  Trajectory tr;
  tr.q = matrix_arg(q, "q", -1, m.dof());
  tr.qd = matrix_arg(qd, "qd", tr.q.rows(), m.dof());
  tr.tau = matrix_arg(tau, "tau", tr.q.rows(), m.dof());
  if (tr.q.rows() < 1) throw py::value_error("q: need at least one sample, got shape (0, " + std::to_string(m.dof()) + ")");
  tr.h = intervals_arg(dt, t, tr.q.rows());
  return tr;
}

// Run a streaming observer over a trajectory; store(k) stores its output after sample k, and
// progress (optional) counts the samples done.
template <class Observer, class Store>
void run_batch(Observer& obs, const Trajectory& tr, SimulationProgress* progress, Store store) {
  py::gil_scoped_release release;
  if (progress) progress->start(tr.q.rows());
  const auto row = [&](const RowMatrix& M, Eigen::Index k) { return Eigen::VectorXd(M.row(k).transpose()); };
  throw_on_error(obs.reset(row(tr.q, 0), row(tr.qd, 0), row(tr.tau, 0)), "reset");
  store(0);
  if (progress) progress->step_done(0);
  Eigen::VectorXd q(tr.q.cols()), qd(tr.q.cols()), tau(tr.q.cols());
  for (Eigen::Index k = 1; k < tr.q.rows(); ++k) {
    q = tr.q.row(k).transpose();
    qd = tr.qd.row(k).transpose();
    // held: tau[k-1] acted over [t_k-1, t_k); sampled: tau[k] was measured at t_k
    tau = tr.tau.row(obs.mode() == TorqueMode::held ? k - 1 : k).transpose();
    throw_on_error(obs.update(tr.h[k - 1], q, qd, tau), "update");
    store(k);
    if (progress) progress->step_done(k);
  }
}

// estimate_payload(method="motion"): MomentumResidual and ResidualPayloadEstimator over the log.
py::dict estimate_payload_in_motion(const ModelPtr& model, const Trajectory& tr, TorqueMode mode, double K_I) {
  if (!(std::isfinite(K_I) && K_I > 0.0)) throw py::value_error("K_I: expected a finite gain > 0 [1/s], got " + std::to_string(K_I));
  const int n = model->dof();
  const Eigen::VectorXd K = Eigen::VectorXd::Constant(n, K_I);
  MomentumResidual observer(model, K, mode);
  ResidualPayloadEstimator est(model, K);
  PayloadEstimate out;
  const Eigen::Index N = tr.q.rows();
  if (N < 3) throw py::value_error("the log has " + std::to_string(N) + " samples: expected at least 3");
  {
    py::gil_scoped_release release;
    const bool held = mode == TorqueMode::held;
    const Eigen::VectorXd q0 = tr.q.row(0).transpose(), qd0 = tr.qd.row(0).transpose(), tau0 = tr.tau.row(0).transpose();
    throw_on_error(observer.reset(q0, qd0, tau0), "reset");
    throw_on_error(est.start(q0, qd0, observer.r()), "start");
    Eigen::VectorXd qk(n), qdk(n), tauk(n);
    for (Eigen::Index k = 1; k < N; ++k) {
      qk = tr.q.row(k).transpose(), qdk = tr.qd.row(k).transpose(), tauk = tr.tau.row(held ? k - 1 : k).transpose();
      throw_on_error(observer.update(tr.h[k - 1], qk, qdk, tauk), "update");
      throw_on_error(est.add(tr.h[k - 1], qk, qdk, observer.r()), "add");
    }
    throw_on_error(est.estimate(out), "estimate");
  }
  if (!out.valid)
    throw py::value_error("the log does not fix the mass and the centre of mass (normal matrix condition " +
                          std::to_string(out.condition) + "): move the tip link through other tilts to gravity");
  py::dict d;
  d["mass"] = out.mass;
  d["com"] = Eigen::VectorXd(out.com);
  d["inertia"] = out.has_inertia ? py::object(py::cast(Eigen::MatrixXd(out.inertia))) : py::object(py::none());
  d["mass_std"] = out.mass_std;
  d["com_std"] = Eigen::VectorXd(out.com_std);
  d["inertia_std"] = out.has_inertia ? py::object(py::cast(Eigen::MatrixXd(out.inertia_std))) : py::object(py::none());
  d["poses"] = py::none();
  d["samples"] = out.samples;
  d["rms"] = out.rms;
  d["condition"] = out.condition;
  return d;
}

}  // namespace

void bind_observers(py::module_& m) {
  m.def("elastic_residual",
        [](const ModelArg& model_, const py::object& theta, const py::object& tau_J, const py::object& dt,
           const py::object& t, const py::object& K_I, const py::object& theta_dot,
           const Arg<SimulationProgress*>& progress_) {
          const ModelPtr model = model_arg(model_);
          SimulationProgress* progress = object_or_none(progress_, "progress");
          if (!model->has_drive())
            throw py::value_error("model '" + model->name() +
                                  "' has no drive parameters (K, D): load them with drive_file=... (docs/drive-parameters.md)");
          const int n = model->dof();
          const RowMatrix th = matrix_arg(theta, "theta", -1, n);
          const RowMatrix tj = matrix_arg(tau_J, "tau_J", th.rows(), n);
          if (th.rows() < 1) throw py::value_error("theta: need at least one sample, got shape (0, " + std::to_string(n) + ")");
          const RowMatrix thd = theta_dot.is_none() ? RowMatrix() : RowMatrix(matrix_arg(theta_dot, "theta_dot", th.rows(), n));
          const Eigen::VectorXd h = intervals_arg(dt, t, th.rows());
          ElasticResidual obs(model, gains_arg(K_I, "K_I", n));
          RowMatrix r(th.rows(), n);
          {
            py::gil_scoped_release release;
            Eigen::VectorXd a(n), b(n), c(n);
            if (progress) progress->start(th.rows());
            for (Eigen::Index k = 0; k < th.rows(); ++k) {
              a = th.row(k).transpose();
              b = tj.row(k).transpose();
              Status s;
              if (thd.size()) {
                c = thd.row(k).transpose();
                s = k == 0 ? obs.reset(a, b, c) : obs.update(h[k - 1], a, b, c);
              } else {
                s = k == 0 ? obs.reset(a, b) : obs.update(h[k - 1], a, b);
              }
              throw_on_error(s, "elastic residual");
              r.row(k) = obs.r().transpose();
              if (progress) progress->step_done(k);
            }
          }
          return r;
        },
        py::arg("model"), py::arg("theta"), py::arg("tau_J"), py::kw_only(), py::arg("dt") = py::none(),
        py::arg("t") = py::none(), py::arg("K_I") = 25.0, py::arg("theta_dot") = py::none(), py::arg("progress") = py::none(),
        R"doc(Elastic-joint momentum residual r_EJ (22) from motor positions and joint torques.

theta: (N, n) motor positions through the gear [rad]; tau_J: (N, n) joint torques [N m], both
measured at t_k; theta_dot: optional (N, n) [rad/s]. Give dt [s] or t (N,) [s]. K_I: scalar or (n,).
The model needs drive parameters (model.K, model.D). q = theta - K^-1 tau_J and qd from a centred
3-point differentiator, so r[k] is the residual at t_{k-1} (one sample of lag), started at t_1:
r[0] = r[1] = r[2] = 0. progress: a SimulationProgress that another thread may read while this one
runs (samples done of N, its fraction), or None.
Returns r of shape (N, n) [N m] ~ K_I/(s + K_I) tau_K (observers/elastic_residual.hpp).)doc");

  m.def("residual_regression",
        [](const ModelArg& model_, const py::object& q, const py::object& qd, const py::object& tau,
           const py::object& dt, const py::object& t, const py::object& K_I, const Arg<std::string>& torque,
           const py::object& velocity_scale, const Arg<SimulationProgress*>& progress) {
          const ModelPtr model = model_arg(model_);
          const int n = model->dof();
          const Trajectory tr = trajectory_arg(*model, q, qd, tau, dt, t);
          const Eigen::VectorXd scale = velocity_scale.is_none() ? Eigen::VectorXd(model->friction().velocity_scale)
                                                                 : gains_arg(velocity_scale, "velocity_scale", n);
          ResidualRegressor reg(model, gains_arg(K_I, "K_I", n), torque_mode_arg(object_arg(torque, "torque")), scale);
          const py::ssize_t T = tr.q.rows(), P = reg.parameters();
          py::array_t<double> Phi({T, py::ssize_t(n), P});
          RowMatrix y(T, n);
          double* out = Phi.mutable_data();
          run_batch(reg, tr, object_or_none(progress, "progress"), [&](Eigen::Index k) {
            Eigen::Map<RowMatrix>(out + k * n * P, n, P) = reg.Phi();
            y.row(k) = reg.y().transpose();
          });
          return py::make_tuple(Phi, y);
        },
        py::arg("model"), py::arg("q"), py::arg("qd"), py::arg("tau"), py::kw_only(), py::arg("dt") = py::none(),
        py::arg("t") = py::none(), py::arg("K_I") = 25.0, py::arg("torque") = "sampled",
        py::arg("velocity_scale") = py::none(), py::arg("progress") = py::none(),
        R"doc(The momentum residual as a linear function of the model's parameters: r[k] = Phi[k] @ theta - y[k].

theta = [inertial parameters (10 per body, inertial_parameters(model)), friction viscous (n),
Coulomb (n), offset (n)], the Coulomb column tanh(qd / velocity_scale) (default: the model's
friction_velocity_scale). Arguments as momentum_residual. Returns Phi (N, n, 13 n) and y (N, n)
[N m]: for a model whose parameters are theta (residual_parameters(model)) and this velocity_scale,
Phi @ theta - y is momentum_residual(model, ...) to rounding (observers/residual_regressor.hpp).
What fit_model minimises; no acceleration is formed.)doc");

  py::enum_<TorqueMode>(m, "TorqueMode", "How a logged torque relates to its sample time (the torque= argument takes the names)")
      .value("held", TorqueMode::held, "tau with sample k+1 was applied over [t_k, t_k+1)")
      .value("sampled", TorqueMode::sampled, "tau with sample k+1 was measured at t_k+1");

  m.def("momentum_residual",
        [](const ModelArg& model_, const py::object& q, const py::object& qd, const py::object& tau,
           const py::object& dt, const py::object& t, const py::object& K_I, const Arg<std::string>& torque,
           const Arg<SimulationProgress*>& progress) {
          const ModelPtr model = model_arg(model_);
          const Trajectory tr = trajectory_arg(*model, q, qd, tau, dt, t);
          MomentumResidual obs(model, gains_arg(K_I, "K_I", model->dof()), torque_mode_arg(object_arg(torque, "torque")));
          RowMatrix r(tr.q.rows(), model->dof());
          run_batch(obs, tr, object_or_none(progress, "progress"), [&](Eigen::Index k) { r.row(k) = obs.r().transpose(); });
          return r;
        },
        py::arg("model"), py::arg("q"), py::arg("qd"), py::arg("tau"), py::kw_only(), py::arg("dt") = py::none(),
        py::arg("t") = py::none(), py::arg("K_I") = 25.0, py::arg("torque") = "sampled", py::arg("progress") = py::none(),
        R"doc(Momentum residual r (13) over a trajectory: r ~ K_I/(s + K_I) tau_K.

q, qd, tau: (N, n) [rad, rad/s, N m]; give dt [s] (uniform) or t (N,) [s] (strictly increasing).
K_I: scalar or (n,) gains [1/s]. torque="sampled" (the default, as in `safereflex replay`): tau[k]
was measured at t_k (a torque sensor, a motor current: what a log records at its stamps);
"held": tau[k] is a command applied over [t_k, t_k+1). Returns r of shape (N, n) [N m], r[0] = 0.
The discretisation is exact for a piecewise-constant tau_K (observers/momentum_residual.hpp).
progress: a SimulationProgress that another thread may read while this one runs (samples done of N,
its fraction), or None.)doc");

  m.def("estimate_payload",
        [](const ModelArg& model_, const py::object& q, const py::object& qd, const py::object& tau,
           const py::object& dt, const py::object& t, const Arg<std::string>& torque, const Real& still_, const Real& settle_,
           const Arg<std::string>& method_, const Real& K_I_) {
          const ModelPtr model = model_arg(model_);
          const Trajectory tr = trajectory_arg(*model, q, qd, tau, dt, t);
          const TorqueMode mode = torque_mode_arg(object_arg(torque, "torque"));
          const bool held = mode == TorqueMode::held;
          const std::string method = object_arg(method_, "method");
          if (method != "still" && method != "motion")
            throw py::value_error("method: expected \"still\" or \"motion\", got \"" + method + "\"");
          const auto g3 = [](double x) {  // a number as %.3g
            char buf[32];
            std::snprintf(buf, sizeof buf, "%.3g", x);
            return std::string(buf);
          };
          const double K_I = real_arg(K_I_, "K_I");
          if (method == "motion") return estimate_payload_in_motion(model, tr, mode, K_I);
          const double still = real_arg(still_, "still_speed"), settle = real_arg(settle_, "settle");
          if (!(still > 0.0) || !std::isfinite(still))
            throw py::value_error("still_speed: expected a finite speed > 0 [rad/s], got " + std::to_string(still));
          if (!(settle >= 0.0) || !std::isfinite(settle))
            throw py::value_error("settle: expected a finite time >= 0 [s], got " + std::to_string(settle));
          const int n = model->dof();
          PayloadEstimator est(model);
          PayloadEstimate out;
          int poses = 0, used = 0;
          {
            py::gil_scoped_release release;
            // Still segments: runs of samples with every |qd_j| <= still_speed (held: the sample
            // before too, whose torque acted up to this one), each used from `settle` after it
            // began (a reversal of a moving arm is still for an instant only) and averaged into
            // one pose, so that the uncertainty comes from the spread between poses.
            Eigen::VectorXd q_sum = Eigen::VectorXd::Zero(n), tau_sum = Eigen::VectorXd::Zero(n);
            int count = 0;
            double time = 0.0, since = -1.0;
            const auto flush = [&] {
              if (count > 0) {
                throw_on_error(est.add_still(q_sum / count, tau_sum / count), "add_still");
                ++poses;
                used += count;
              }
              q_sum.setZero();
              tau_sum.setZero();
              count = 0;
              since = -1.0;
            };
            const auto slow = [&](Eigen::Index k) { return tr.qd.row(k).cwiseAbs().maxCoeff() <= still; };
            for (Eigen::Index k = 0; k < tr.q.rows(); ++k) {
              if (k > 0) time += tr.h[k - 1];
              // q jumping between two samples (poses recorded apart and joined) starts another pose
              if (k > 0 && (tr.q.row(k) - tr.q.row(k - 1)).cwiseAbs().maxCoeff() > still * tr.h[k - 1] + 1e-4) flush();
              if (!slow(k) || (held && (k == 0 || !slow(k - 1)))) {
                flush();
                continue;
              }
              if (since < 0.0) since = time;
              if (time - since < settle - 1e-9) continue;  // the 1e-9 s: time is a sum of steps
              // held: tau[k-1] acted over [t_k-1, t_k); sampled: tau[k] was measured at t_k
              q_sum += tr.q.row(k).transpose();
              tau_sum += tr.tau.row(held ? k - 1 : k).transpose();
              ++count;
            }
            flush();
            throw_on_error(est.estimate(out), "estimate");
          }
          if (poses == 0)
            throw py::value_error("no still pose: no run of samples with every |qd_j| <= still_speed = " + g3(still) +
                                  " rad/s lasts longer than settle = " + g3(settle) +
                                  " s; the estimate needs the arm held still in a few poses");
          if (!out.valid)
            throw py::value_error("the " + std::to_string(poses) +
                                  " still pose(s) do not fix the mass and the centre of mass (normal matrix condition " +
                                  g3(out.condition) +
                                  "): hold poses that tilt the tip link to gravity at different angles");
          py::dict d;
          d["mass"] = out.mass;
          d["com"] = Eigen::VectorXd(out.com);
          d["inertia"] = py::none();
          d["mass_std"] = out.mass_std;
          d["com_std"] = Eigen::VectorXd(out.com_std);
          d["inertia_std"] = py::none();
          d["poses"] = poses;
          d["samples"] = used;
          d["rms"] = out.rms;
          d["condition"] = out.condition;
          return d;
        },
        py::arg("model"), py::arg("q"), py::arg("qd"), py::arg("tau"), py::arg("dt") = py::none(),
        py::arg("t") = py::none(), py::arg("torque") = "sampled", py::kw_only(), py::arg("still_speed") = 0.01,
        py::arg("settle") = 0.05, py::arg("method") = "still", py::arg("K_I") = defaults::kResidualGain,
        R"doc(The payload fixed to the tip link that the model lacks, from the poses where the arm is still
(method "still") or from the whole log's momentum residual, moving or still (method "motion").

q, qd, tau: (N, n) [rad, rad/s, N m], the measured joint torques of a log in which the arm holds
a few poses with the load (dynamics/payload_estimator.hpp: at rest tau - g(q) is the load's
gravity torque, linear in the mass m and m c). dt [s] or t (N,) [s] (give one) and torque
("sampled": tau[k] measured at t_k; "held": tau[k] applied over [t_k, t_k+1)), as for
momentum_residual. A still pose is a run of samples with every |qd_j| <= still_speed [rad/s]
(a jump of q by more than still_speed x the step + 1e-4 rad between two samples starts another),
used from settle [s] after it began (a reversal is still only for an instant) and averaged; the
poses are fitted by least squares. model: the arm without the load.
Returns a dict: "mass" [kg], "com" (3,) [m] in the tip link's URDF frame (NaN when the mass is <= 0:
no load, within the noise), "inertia" None (it needs motion: not estimated yet), their standard
deviations "mass_std", "com_std" (3,) (from the spread of the poses about the fit),
"inertia_std" None, and "poses", "samples" (still samples used), "rms" (the poses' torque left
unexplained [N m]), "condition" (of the normal equations). ValueError when no pose is still, or
when the poses do not fix the mass and the centre of mass (the component of c along gravity shows
only when the tip link meets gravity at another angle). The result goes to
model.with_payload(mass, com).

method "motion" (observers/residual_payload.hpp): the residual of the model (gains K_I [1/s], the
torque mode as given) is linear in the load's 10 inertial parameters, so they are fitted by least
squares over every sample, with no acceleration: a log of the arm moving with the load (a still
log works too). "inertia" (3, 3) [kg m^2] about the com in the tip link frame, with
"inertia_std" (3, 3), when the motion identifies it, else None (a point mass is fitted). "poses"
is None; "samples" every sample after the first. The log must be a real motion (q, qd, tau
consistent): the residual sees any mismatch as the load.)doc");

  m.def("energy_signal",
        [](const ModelArg& model_, const py::object& q, const py::object& qd, const py::object& tau,
           const py::object& dt, const py::object& t, const Real& k_D_, const Arg<std::string>& torque,
           const Arg<SimulationProgress*>& progress) {
          const ModelPtr model = model_arg(model_);
          const double k_D = real_arg(k_D_, "k_D");
          const Trajectory tr = trajectory_arg(*model, q, qd, tau, dt, t);
          if (!(k_D > 0.0)) throw py::value_error("k_D: expected a gain > 0 [1/s], got " + std::to_string(k_D));
          EnergySignal obs(model, k_D, torque_mode_arg(object_arg(torque, "torque")));
          Eigen::VectorXd sigma(tr.q.rows());
          run_batch(obs, tr, object_or_none(progress, "progress"), [&](Eigen::Index k) { sigma[k] = obs.sigma(); });
          return sigma;
        },
        py::arg("model"), py::arg("q"), py::arg("qd"), py::arg("tau"), py::kw_only(), py::arg("dt") = py::none(),
        py::arg("t") = py::none(), py::arg("k_D") = 25.0, py::arg("torque") = "sampled", py::arg("progress") = py::none(),
        R"doc(Energy-based detection signal sigma (11) over a trajectory: sigma ~ k_D/(s + k_D) qd^T tau_K.

Arguments as momentum_residual (progress too); returns sigma of shape (N,) [W], sigma[0] = 0.
Blind spots: sigma sees nothing when qd = 0 or when the contact velocity is orthogonal to the force.)doc");
}

}  // namespace safereflex::python
