// Python bindings of sim/: the RK4 plants for closed-loop experiments, RigidPlant (rigid arm,
// sim/rigid_plant.hpp) and ElasticPlant (elastic joints, sim/elastic_plant.hpp), and the
// reference they are driven along, TrapezoidProfile (trajectory/trapezoid.hpp). Inputs are
// checked here (ValueError naming the argument); tau_K is a joint torque held over the step.
#include <cmath>

#include "bind_common.hpp"
#include "safereflex/sim/elastic_plant.hpp"
#include "safereflex/sim/rigid_plant.hpp"
#include "safereflex/trajectory/trapezoid.hpp"

namespace safereflex::python {
namespace {


void check_step(double h) {
  if (!(h > 0.0) || !std::isfinite(h)) throw py::value_error("h: expected a step > 0 s, got " + std::to_string(h));
}

// plant.step(h, tau) with an optional external joint torque tau_K held over the step
template <class Plant>
void step_held(Plant& p, const Real& h_, const py::object& tau, const py::object& tau_K) {
  const double h = real_arg(h_, "h");
  const int n = p.dynamics().dof();
  check_step(h);
  const Eigen::VectorXd u = vector_arg(tau, "tau", n);
  if (tau_K.is_none()) return p.step(h, u);
  const Eigen::VectorXd ext = vector_arg(tau_K, "tau_K", n);
  p.step(h, u, [&](double, const Eigen::VectorXd&, const Eigen::VectorXd&, Eigen::VectorXd& out) { out = ext; });
}

void bind_rigid_plant(py::module_& m) {
  py::class_<RigidPlant>(m, "RigidPlant",
                         "RK4 rigid-arm plant: M qdd + C qd + g = tau - tau_f + tau_K, tau held per step (sim/rigid_plant.hpp)")
      .def(py::init([](const ModelArg& model, const Int& substeps) {
             return std::make_unique<RigidPlant>(model_arg(model), int_value(substeps, "substeps"));
           }),
           py::arg("model"), py::arg("substeps") = 8)
      .def(
          "set_state",
          [](RigidPlant& p, const py::object& q, const py::object& qd, const Real& t_) {
            const double t = real_arg(t_, "t");
            const int n = p.dynamics().dof();
            p.set_state(vector_arg(q, "q", n), vector_arg(qd, "qd", n), t);
          },
          py::arg("q"), py::arg("qd"), py::arg("t") = 0.0, "Set q (n,) [rad], qd (n,) [rad/s] and the time t [s].")
      .def(
          "step",
          &step_held<RigidPlant>,
          py::arg("h"), py::arg("tau"), py::arg("tau_K") = py::none(),
          "Advance by h [s] with tau held; tau_K: an external joint torque held over the step [N m].")
      .def_property_readonly("q", [](RigidPlant& p) { return p.q(); }, "(n,) position [rad]")
      .def_property_readonly("qd", [](RigidPlant& p) { return p.qd(); }, "(n,) velocity [rad/s]")
      .def_property_readonly("t", &RigidPlant::t, "time [s]");
}

void bind_elastic_plant(py::module_& m) {
  py::class_<ElasticPlant>(m, "ElasticPlant", R"doc(RK4 elastic-joint plant (sim/elastic_plant.hpp), SPEC (7), (8):
    M(q) qdd + C qd + g = tau_J + D (thetad - qd) + tau_K,   tau_J = K (theta - q)
    B thetadd + tau_J + D (thetad - qd) = tau - tau_f(thetad)     (friction on the motor side)
theta, thetad are motor positions through the gear (link side). The model needs drive
parameters (a drive file). Pick substeps with ElasticPlant.substeps_for(model, h) so that the
sub-step resolves the fastest two-mass mode (lwr3: 8 at h = 333 us, 24 at h = 1 ms).)doc")
      .def(py::init([](const ModelArg& model, const Int& substeps) {
             return std::make_unique<ElasticPlant>(model_arg(model), int_value(substeps, "substeps"));
           }),
           py::arg("model"), py::arg("substeps"))
      .def_static(
          "omega_max",
          [](const ModelArg& model_, const py::object& q) {
            const ModelPtr model = model_arg(model_);
            return ElasticPlant::omega_max(*model, vector_arg(q, "q", model->dof()));
          },
          py::arg("model"), py::arg("q"),
          "Highest natural frequency [rad/s] of the undamped chain linearised at posture q")
      .def_static(
          "substeps_for", [](const ModelArg& model_, const Real& h_, const Real& omega_dt_) {
            const ModelPtr model = model_arg(model_);
            const double h = real_arg(h_, "h");
            const double omega_dt = real_arg(omega_dt_, "omega_dt");
            return ElasticPlant::substeps_for(*model, h, omega_dt);
          },
          py::arg("model"), py::arg("h"), py::arg("omega_dt") = 0.2,
          "Sub-steps making h / substeps <= omega_dt / w_max (w_max over q = 0 and fixed postures)")
      .def(
          "set_state",
          [](ElasticPlant& p, const py::object& q, const py::object& qd, const py::object& theta,
             const py::object& theta_dot, const Real& t_) {
            const double t = real_arg(t_, "t");
            const int n = p.dynamics().dof();
            p.set_state(vector_arg(q, "q", n), vector_arg(qd, "qd", n), vector_arg(theta, "theta", n),
                        vector_arg(theta_dot, "theta_dot", n), t);
          },
          py::arg("q"), py::arg("qd"), py::arg("theta"), py::arg("theta_dot"), py::arg("t") = 0.0,
          "Set link q [rad], qd [rad/s], motor theta [rad], theta_dot [rad/s] and time t [s].")
      .def(
          "set_static",
          [](ElasticPlant& p, const py::object& q, const Real& t_) {
            const double t = real_arg(t_, "t");
            p.set_static(vector_arg(q, "q", p.dynamics().dof()), t);
          },
          py::arg("q"), py::arg("t") = 0.0,
          "At rest at link position q with theta = q + K^-1 g(q); nothing moves under tau = tau_J = g(q).")
      .def(
          "step",
          &step_held<ElasticPlant>,
          py::arg("h"), py::arg("tau"), py::arg("tau_K") = py::none(),
          "Advance by h [s] with the motor torque tau held; tau_K: an external link-side torque held over the step [N m].")
      .def_property_readonly("q", [](const ElasticPlant& p) { return p.q(); }, "(n,) link position [rad]")
      .def_property_readonly("qd", [](const ElasticPlant& p) { return p.qd(); }, "(n,) link velocity [rad/s]")
      .def_property_readonly("theta", [](const ElasticPlant& p) { return p.theta(); }, "(n,) motor position through the gear [rad]")
      .def_property_readonly("theta_dot", [](const ElasticPlant& p) { return p.theta_dot(); }, "(n,) motor velocity [rad/s]")
      .def_property_readonly("tau_J", [](const ElasticPlant& p) { return p.tau_J(); }, "(n,) joint torque K (theta - q) [N m]")
      .def_property_readonly("t", &ElasticPlant::t, "time [s]")
      .def_property_readonly("substeps", &ElasticPlant::substeps, "RK4 sub-steps per step()")
      .def_property_readonly("energy", &ElasticPlant::energy,
                             "T + U + 1/2 (theta-q)^T K (theta-q) + 1/2 theta_dot^T B theta_dot [J]");
}

void bind_trapezoid(py::module_& m) {
  py::class_<TrapezoidProfile>(m, "TrapezoidProfile",
                               R"doc(The synchronised trapezoidal velocity profile of trajectory/trapezoid.hpp: the
longest-path joint accelerates at a_max to v_cruise, cruises and decelerates; every joint follows the same
normalised s(t), a straight line in joint space. Holds q_start before t_start and q_end after arrival.)doc")
      .def(py::init([](const py::object& q_start, const py::object& q_end, const Real& v_cruise_, const Real& a_max_,
                       const Real& t_start_) {
             const double v_cruise = real_arg(v_cruise_, "v_cruise");
             const double a_max = real_arg(a_max_, "a_max");
             const double t_start = real_arg(t_start_, "t_start");
             const Eigen::VectorXd q0 = vector_arg(q_start, "q_start", -1);
             const Eigen::VectorXd q1 = vector_arg(q_end, "q_end", static_cast<int>(q0.size()));
             return TrapezoidProfile(q0, q1, v_cruise, a_max, t_start);  // throws ValueError on bad values
           }),
           py::arg("q_start"), py::arg("q_end"), py::arg("v_cruise"), py::arg("a_max"), py::arg("t_start") = 0.0,
           "q_start, q_end (n,) [rad]; v_cruise [rad/s] and a_max [rad/s^2] of the longest-path joint; t_start [s]")
      .def(
          "sample",
          [](const TrapezoidProfile& p, const Real& t_) {
            const double t = real_arg(t_, "t");
            const Eigen::Index n = p.start().size();
            Eigen::VectorXd q(n), qd(n), qdd(n);
            p.sample(t, q, qd, qdd);
            return py::make_tuple(q, qd, qdd);
          },
          py::arg("t"), "(q [rad], qd [rad/s], qdd [rad/s^2]) at time t [s]")
      .def_property_readonly("duration", &TrapezoidProfile::duration, "T [s] from t_start to arrival")
      .def_property_readonly("t_start", &TrapezoidProfile::t_start, "[s]")
      .def_property_readonly("accel_time", &TrapezoidProfile::accel_time, "T_a [s]")
      .def_property_readonly("peak_speed", &TrapezoidProfile::peak_speed, "of the longest-path joint [rad/s]");
}

}  // namespace

void bind_sim(py::module_& m) {
  bind_rigid_plant(m);
  bind_elastic_plant(m);
  bind_trapezoid(m);
}

}  // namespace safereflex::python
