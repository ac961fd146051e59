// Python bindings of the closed-loop simulators (sim/simulation.hpp) and their parts: point
// contacts (sim/contact.hpp), sensors (sim/sensors.hpp), simulate_elastic() and simulate_rigid(),
// which run with the GIL released and return a dict of numpy arrays with the same keys for the
// shared quantities (the elastic-only ones only in elastic traces). Configuration errors raise
// ValueError with the C++ message naming the field.
#include <pybind11/stl.h>

#include <cstring>
#include <string>

#include "bind_common.hpp"
#include "safereflex/sim/simulation.hpp"

namespace safereflex::python {
namespace {


// A samples x cols row-major matrix as a new (samples, cols) float64 array.
py::array_t<double> to_array(const RowMatrix& m) {
  py::array_t<double> a({m.rows(), m.cols()});
  if (m.size()) std::memcpy(a.mutable_data(), m.data(), sizeof(double) * m.size());
  return a;
}
py::array_t<double> to_array(const Eigen::VectorXd& v) {
  py::array_t<double> a(v.size());
  if (v.size()) std::memcpy(a.mutable_data(), v.data(), sizeof(double) * v.size());
  return a;
}
py::array_t<bool> to_bool_array(const std::vector<std::uint8_t>& v) {
  py::array_t<bool> a(static_cast<py::ssize_t>(v.size()));
  bool* d = a.mutable_data();
  for (std::size_t i = 0; i < v.size(); ++i) d[i] = v[i] != 0;
  return a;
}

py::dict contact_dict(const ContactTrace& c) {
  py::dict d;
  d["label"] = c.label;
  d["kind"] = std::string(to_string(c.kind));
  d["force"] = to_array(c.force);
  d["probe"] = to_array(c.probe);
  d["other"] = to_array(c.other);
  d["penetration"] = to_array(c.penetration);
  d["touching"] = to_bool_array(c.touching);
  d["tau_K"] = to_array(c.tau_K);
  return d;
}

py::dict trace_dict(const SimulationTrace& tr) {
  py::dict d;
  py::array_t<std::int64_t> tick(static_cast<py::ssize_t>(tr.tick.size()));
  std::copy(tr.tick.begin(), tr.tick.end(), tick.mutable_data());
  py::array_t<std::uint8_t> state(static_cast<py::ssize_t>(tr.state.size()));
  for (std::size_t i = 0; i < tr.state.size(); ++i) state.mutable_data()[i] = static_cast<std::uint8_t>(tr.state[i]);
  py::array_t<std::int64_t> isolated(static_cast<py::ssize_t>(tr.isolated_link.size()));
  std::copy(tr.isolated_link.begin(), tr.isolated_link.end(), isolated.mutable_data());
  // the shared quantities
  d["t"] = to_array(tr.t);
  d["tick"] = tick;
  d["q"] = to_array(tr.q);
  d["qd"] = to_array(tr.qd);
  d["q_d"] = to_array(tr.q_d);
  d["tau_cmd"] = to_array(tr.tau_cmd);
  d["r"] = to_array(tr.r);
  d["threshold"] = to_array(tr.threshold);
  d["tau_K"] = to_array(tr.tau_K);
  d["state"] = state;
  py::list names;
  for (OperationState s : {OperationState::normal, OperationState::reflex, OperationState::dissipation,
                           OperationState::stopped, OperationState::fault, OperationState::guided})
    names.append(std::string(to_string(s)));
  d["state_names"] = names;
  d["collision"] = to_bool_array(tr.collision);
  d["isolated_link"] = isolated;
  py::array_t<std::int64_t> contact_link(static_cast<py::ssize_t>(tr.contact_link.size()));
  std::copy(tr.contact_link.begin(), tr.contact_link.end(), contact_link.mutable_data());
  d["contact_link"] = contact_link;
  d["contact_point"] = to_array(tr.contact_point);
  d["contact_force"] = to_array(tr.contact_force);
  py::list contacts;
  for (const ContactTrace& c : tr.contacts) contacts.append(contact_dict(c));
  d["contacts"] = contacts;
  py::list events;
  for (const Event& e : tr.events) events.append(event_dict(e));
  d["events"] = events;
  d["events_dropped"] = tr.events_dropped;
  d["joint_dt"] = tr.joint_dt;
  d["record_every"] = tr.record_every;
  d["substeps"] = tr.substeps;
  // elastic only
  if (tr.elastic) {
    d["theta"] = to_array(tr.theta);
    d["theta_dot"] = to_array(tr.theta_dot);
    d["tau_J"] = to_array(tr.tau_J);
    d["theta_d"] = to_array(tr.theta_d);
    d["tau_J_d"] = to_array(tr.tau_J_d);
  }
  return d;
}

// Run one of the simulators with the GIL released; the trace as a dict.
template <class Config, class Run>
py::dict run_released(const ModelArg& model_, const Arg<Config>& config_, const ModelArg& plant_model_,
                      const Arg<SimulationProgress*>& progress_, Run run) {
  const ModelPtr model = model_arg(model_), plant_model = object_or_none(plant_model_, "plant_model");
  const Config config = object_arg(config_, "config");
  SimulationProgress* progress = object_or_none(progress_, "progress");
  SimulationTrace trace;
  {
    py::gil_scoped_release release;
    trace = run(model, config, plant_model, progress);
  }
  return trace_dict(trace);
}

// The trace keys, for the docstrings.
constexpr const char* kTraceDoc = R"doc(Returns a dict of numpy arrays, S samples (every record_every-th tick), n joints; the same keys in
both simulators for the shared quantities:
  t (S,) [s], tick (S,), q, qd (S, n) the true link state, q_d (S, n) the reference sample given to the
  pipeline, tau_cmd, r, threshold, tau_K (S, n) [N m], state (S,) uint8 (int(OperationState); names in
  state_names), collision (S,) bool, isolated_link (S,) int ((15) link of the episode, -1: none),
  contact_link (S,) int, contact_point, contact_force (S, 3) [m], [N] world: the pipeline's estimate of the
  current or last contact (config.pipeline.localization; -1 and NaN: none),
  contacts: list of dicts {label, kind, force (S, 3) [N], probe (S, 3) [m], other (S, 3) [m],
            penetration (S,) [m] (< 0: gap), touching (S,) bool, tau_K (S, n) [N m]},
  events: list of dicts {tick, from, to (OperationState), cause, status (str), joint, isolated_link, peak_residual},
  events_dropped, joint_dt [s] (the tick's period), record_every, substeps (RK4 sub-steps per tick);
and in elastic traces only: theta, theta_dot, tau_J, theta_d, tau_J_d (S, n).
Same config -> bitwise the same arrays.)doc";

void bind_contacts(py::module_& m) {
  py::enum_<ContactKind>(m, "ContactKind", "Kinds of point contact (sim/contact.hpp)")
      .value("balloon", ContactKind::balloon, "a sphere fixed in space, unilateral Hunt-Crossley")
      .value("human_arm", ContactKind::human_arm, "a sphere on a spring-damper anchor, itself pushed away")
      .value("push", ContactKind::push, "a scripted world force over [t0, t1] with raised-cosine ramps");

  py::class_<ContactSpec>(m, "ContactSpec", R"doc(One point contact on a link (sim/contact.hpp).

The probe is a sphere of radius probe_radius [m] centred at `point` [m] in the URDF link frame of body `body`
(0-based, the body moved by joint `body`). Balloon and human arm push it along the normal with
    F_n = max(0, stiffness * delta**exponent * (1 + damping * delta_dot))   (Hunt-Crossley)
delta [m] the penetration of the spheres, delta_dot [m/s] its rate; stiffness [N/m^p],
damping [s/m]. The human arm is a sphere of `mass` [kg] held at `centre` by anchor_stiffness
[N/m] and anchor_damping [N s/m]. A push is force [N] (world) over [t0, t1] with ramps [s].
Build one with ContactSpec.balloon(...), .human_arm(...) or .push(...).)doc")
      .def(py::init<>())
      .def_static(
          "balloon",
          [](const py::object& centre, const Real& radius_, const Real& stiffness_,
             const Real& exponent_, const Real& damping_, const Int& body_,
             const py::object& point, const Real& probe_radius_, const Arg<std::string>& label) {
            const double radius = real_arg(radius_, "radius");
            const double stiffness = real_arg(stiffness_, "stiffness");
            const double exponent = real_arg(exponent_, "exponent");
            const double damping = real_arg(damping_, "damping");
            const int body = int_value(body_, "body");
            const double probe_radius = real_arg(probe_radius_, "probe_radius");
            ContactSpec s = ContactSpec::balloon(vector_arg(centre, "centre", 3), radius, stiffness, exponent, damping, body,
                                                 vector_arg(point, "point", 3), probe_radius);
            s.label = object_arg(label, "label");
            return s;
          },
          py::arg("centre"), py::kw_only(), py::arg("radius") = 0.15, py::arg("stiffness") = 1.0e4,
          py::arg("exponent") = 1.5, py::arg("damping") = 0.5, py::arg("body") = 6,
          py::arg("point") = py::make_tuple(0.0, 0.0, 0.0), py::arg("probe_radius") = 0.05, py::arg("label") = "balloon",
          "A clamped balloon: a sphere at centre [m] (world) of radius [m]; stiffness [N/m^p], exponent, damping [s/m].")
      .def_static(
          "human_arm",
          [](const py::object& centre, const Real& radius_, const Real& mass_,
             const Real& anchor_stiffness_, const Real& anchor_damping_, const Real& stiffness_,
             const Real& exponent_, const Real& damping_, const Int& body_, const py::object& point,
             const Real& probe_radius_, const Arg<std::string>& label) {
            const double radius = real_arg(radius_, "radius");
            const double mass = real_arg(mass_, "mass");
            const double anchor_stiffness = real_arg(anchor_stiffness_, "anchor_stiffness");
            const double anchor_damping = real_arg(anchor_damping_, "anchor_damping");
            const double stiffness = real_arg(stiffness_, "stiffness");
            const double exponent = real_arg(exponent_, "exponent");
            const double damping = real_arg(damping_, "damping");
            const int body = int_value(body_, "body");
            const double probe_radius = real_arg(probe_radius_, "probe_radius");
            ContactSpec s = ContactSpec::human_arm(vector_arg(centre, "centre", 3), radius, mass, anchor_stiffness,
                                                   anchor_damping, stiffness, exponent, damping, body,
                                                   vector_arg(point, "point", 3), probe_radius);
            s.label = object_arg(label, "label");
            return s;
          },
          py::arg("centre"), py::kw_only(), py::arg("radius") = 0.04, py::arg("mass") = 2.0,
          py::arg("anchor_stiffness") = 300.0, py::arg("anchor_damping") = 30.0, py::arg("stiffness") = 4.0e4,
          py::arg("exponent") = 1.0, py::arg("damping") = 0.2, py::arg("body") = 4,
          py::arg("point") = py::make_tuple(0.0, 0.0, 0.0), py::arg("probe_radius") = 0.05,
          py::arg("label") = "human_arm",
          "A human arm resting at centre [m]: sphere radius [m], mass [kg], anchor spring [N/m] and damper [N s/m], "
          "contact stiffness [N/m^p], exponent, damping [s/m].")
      .def_static(
          "push",
          [](const py::object& force, const Real& t0_, const Real& t1_, const Real& ramp_,
             const Int& body_, const py::object& point, const Arg<std::string>& label) {
            const double t0 = real_arg(t0_, "t0");
            const double t1 = real_arg(t1_, "t1");
            const double ramp = real_arg(ramp_, "ramp");
            const int body = int_value(body_, "body");
            ContactSpec s = ContactSpec::push(vector_arg(force, "force", 3), t0, t1, ramp, body, vector_arg(point, "point", 3));
            s.label = object_arg(label, "label");
            return s;
          },
          py::arg("force"), py::arg("t0"), py::arg("t1"), py::kw_only(), py::arg("ramp") = 0.05, py::arg("body") = 6,
          py::arg("point") = py::make_tuple(0.0, 0.0, 0.0), py::arg("label") = "push",
          "A scripted push: world force [N] on the point of body over [t0, t1] [s], raised-cosine ramps of ramp [s].")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, kind), "ContactKind")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, label), "name in traces and summaries")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, body), "probe body index, 0 .. dof-1")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, point), "probe centre in the link's frame (URDF) [m]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, probe_radius), "[m]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, centre), "balloon centre / human arm rest position, world [m]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, radius), "[m]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, stiffness), "Hunt-Crossley k [N/m^p]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, exponent), "Hunt-Crossley p [-], >= 1")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, damping), "Hunt-Crossley c [s/m]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, mass), "human arm mass [kg]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, anchor_stiffness), "human arm anchor spring [N/m]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, anchor_damping), "human arm anchor damper [N s/m]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, force), "push force, world [N]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, t0), "push start [s]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, t1), "push end [s]")
      .def_property(SAFEREFLEX_FIELD(ContactSpec, ramp), "push ramp time [s]")
      .def("validate", [](const ContactSpec& s, const ModelArg& model, const Arg<std::string>& where) {
             s.validate(*model_arg(model), object_arg(where, "where"));
           },
           py::arg("model"), py::arg("where") = "contact",
           "raise ConfigError (a ValueError) for a bad field; .field is where + '.' + the field (\"contacts[1].radius\")")
      .def("__repr__", [](const ContactSpec& s) {
        return "ContactSpec(" + std::string(to_string(s.kind)) + ", label='" + s.label + "', body=" + std::to_string(s.body) + ")";
      });
}

void bind_payload_switch(py::module_& m) {
  py::class_<PayloadSwitch>(m, "PayloadSwitch", R"doc(A load the arm picks up, puts down or changes during a
simulated run (sim/simulation.hpp): from the first tick at or after t, the plant carries it on its tip link
and, when announced, the pipeline is told (set_payload) in the same tick; unannounced, the pipeline does not
know of it. mass 0: no load (a put-down).)doc")
      .def(py::init([](const Real& t, const py::object& mass, const py::object& com, const py::object& inertia,
                       const Bool& announced, const Real& estimate_window, const Real& mass_max) {
             PayloadSwitch s;
             s.t = real_arg(t, "t");
             s.load = payload_arg(mass, com, inertia);
             s.announced = field_value<bool>(announced.value, "announced");
             s.estimate_window = real_arg(estimate_window, "estimate_window");
             s.mass_max = real_arg(mass_max, "mass_max");
             return s;
           }),
           py::arg("t"), py::arg("mass"), py::arg("com"), py::arg("inertia") = py::none(), py::arg("announced") = true,
           py::arg("estimate_window") = 0.0, py::arg("mass_max") = 10.0,
           "t [s], mass [kg], com (3,) [m] and inertia (3, 3) about it [kg m^2] in the tip link frame (None: a point "
           "mass), announced: the pipeline is told; estimate_window [s] > 0 (not announced): the pipeline estimates "
           "the load online over it (estimate_payload, bounded by mass_max [kg])")
      .def_property(SAFEREFLEX_FIELD(PayloadSwitch, t), "when [s]")
      .def_property(SAFEREFLEX_FIELD(PayloadSwitch, announced), "the pipeline is told (set_payload) in the same tick")
      .def_property(SAFEREFLEX_FIELD(PayloadSwitch, estimate_window),
                     "> 0: the pipeline estimates the load online over this window [s] (estimate_payload)")
      .def_property(SAFEREFLEX_FIELD(PayloadSwitch, mass_max), "the online estimate's bound [kg]")
      .def_property_readonly("load", [](const PayloadSwitch& s) { return payload_dict(s.load); },
                             "{\"mass\" [kg], \"com\" (3,) [m], \"inertia\" (3, 3) [kg m^2]}, tip link frame")
      .def("__repr__", [](const PayloadSwitch& s) {
        return "PayloadSwitch(t=" + std::to_string(s.t) + ", mass=" + std::to_string(s.load.mass) +
               ", announced=" + (s.announced ? "True" : "False") + ")";
      });
}

void bind_sensors(py::module_& m) {
  py::class_<SensorConfig>(m, "SensorConfig", R"doc(Simulated joint sensors (sim/sensors.hpp):
encoder quantization theta_meas = round(theta*G*c/(2 pi)) * 2 pi/(c G), torque noise N(0, sigma^2)
plus bias, a measurement delay in joint ticks, and the plant-side clamp of the motor torque.)doc")
      .def(py::init<>())
      .def_static("typical", with_model(&SensorConfig::typical), py::arg("model"),
                  "4096 counts per motor revolution, 0.1 N m torque noise, no bias, no delay (our choice)")
      .def_property(SAFEREFLEX_FIELD(SensorConfig, encoder_counts), "counts per motor revolution (0: ideal)")
      .def_property(SAFEREFLEX_FIELD(SensorConfig, torque_noise), "(n,) standard deviation [N m] (empty: none)")
      .def_property(SAFEREFLEX_FIELD(SensorConfig, torque_bias), "(n,) [N m] (empty: none)")
      .def_property(SAFEREFLEX_FIELD(SensorConfig, delay_ticks), "measurement delay [joint ticks]")
      .def_property(SAFEREFLEX_FIELD(SensorConfig, seed), "seed of the torque noise")
      .def_property(SAFEREFLEX_FIELD(SensorConfig, saturate), "clamp the applied motor torque to +-tau_max")
      .def("validate", [](const SensorConfig& c, const ModelArg& model) { c.validate(*model_arg(model)); }, py::arg("model"),
           "raise ConfigError (a ValueError) for a bad field; .field \"sensors.torque_noise\", .index the joint");
}

}  // namespace

void bind_simulation(py::module_& m) {
  bind_contacts(m);
  bind_payload_switch(m);
  bind_sensors(m);

  py::class_<SimulationConfig>(m, "SimulationConfig", R"doc(Configuration of simulate_elastic (sim/simulation.hpp).
Start from SimulationConfig.defaults(model, strategy): the paper's balloon motion on the motor reference.
Assign whole values (cfg.contacts = [...], cfg.theta_fin = ...): element writes act on a copy.)doc")
      .def(py::init<>())
      .def_static("defaults", [](const ModelArg& model, const Arg<Strategy>& strategy) {
                    return SimulationConfig::defaults(*model_arg(model), object_arg(strategy, "strategy"));
                  }, py::arg("model"), py::arg("strategy") = Strategy::reflex_torque,
                  "The paper's balloon motion: theta_in -> theta_fin at 10 deg/s, 10 rad/s^2, from 0.1 s, 3 s long, "
                  "ElasticPipelineConfig.defaults(model, strategy) with reference = motor, ideal sensors, no contact "
                  "(a 7-joint model)")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, pipeline), "ElasticPipelineConfig (reference = motor for the paper)")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, theta_in), "(n,) start of the reference [rad]")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, theta_fin), "(n,) end of the reference [rad]")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, cruise_speed), "[rad/s] of the longest-path joint")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, acceleration), "[rad/s^2]")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, t_start), "when the motion begins [s]")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, sensors), "SensorConfig")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, contacts), "list of ContactSpec")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, payloads), "list of PayloadSwitch, in time order")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, duration), "simulated time [s]")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, record_every), "record every k-th joint tick")
      .def_property(SAFEREFLEX_FIELD(SimulationConfig, substeps), "RK4 sub-steps per joint tick (0: automatic)")
      .def("validate", with_model(&SimulationConfig::validate), py::arg("model"),
           "raise ConfigError (a ValueError) for a bad field; .field is its path (\"theta_fin\", "
           "\"pipeline.detection.r_low\", \"contacts[0].radius\"), .index the joint or None");

  py::class_<RigidSimulationConfig>(m, "RigidSimulationConfig", R"doc(Configuration of simulate_rigid (sim/simulation.hpp).
Start from RigidSimulationConfig.defaults(model): the paper's balloon motion as a link trajectory.
Assign whole values (cfg.contacts = [...], cfg.q_fin = ...): element writes act on a copy.)doc")
      .def(py::init<>())
      .def_static("defaults", with_model(&RigidSimulationConfig::defaults), py::arg("model"),
                  "The paper's balloon motion as a link trajectory: q_in -> q_fin at 10 deg/s, 10 rad/s^2, from "
                  "0.1 s, 3 s long, RigidPipelineConfig.defaults(model), no noise, no friction, no contact (7 joints)")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, pipeline), "RigidPipelineConfig (dt: the period)")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, q_in), "(n,) start of the link trajectory [rad]")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, q_fin), "(n,) end of the link trajectory [rad]")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, cruise_speed), "[rad/s] of the longest-path joint")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, acceleration), "[rad/s^2]")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, t_start), "when the motion begins [s]")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, position_noise),
                     "(n,) standard deviation of the measured q [rad] (empty: none)")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, velocity_noise),
                     "(n,) standard deviation of the measured qd [rad/s] (empty: none)")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, seed), "seed of the measurement noise")
      .def_property(
          "friction_viscous", [](const RigidSimulationConfig& c) { return c.friction.viscous; },
          [](RigidSimulationConfig& c, const py::object& v) { c.friction.viscous = field_value<Eigen::VectorXd>(v, "RigidSimulationConfig.friction_viscous"); },
          "(n,) unmodelled plant friction: viscous coefficient [N m s/rad] (empty: none)")
      .def_property(
          "friction_coulomb", [](const RigidSimulationConfig& c) { return c.friction.coulomb; },
          [](RigidSimulationConfig& c, const py::object& v) { c.friction.coulomb = field_value<Eigen::VectorXd>(v, "RigidSimulationConfig.friction_coulomb"); },
          "(n,) unmodelled plant friction: Coulomb level of coulomb * tanh(qd / velocity_scale) [N m] (empty: none)")
      .def_property(
          "friction_velocity_scale", [](const RigidSimulationConfig& c) { return c.friction.velocity_scale; },
          [](RigidSimulationConfig& c, const py::object& v) { c.friction.velocity_scale = field_value<Eigen::VectorXd>(v, "RigidSimulationConfig.friction_velocity_scale"); },
          "(n,) tanh smoothing velocity of the unmodelled Coulomb term [rad/s] (required with friction_coulomb)")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, contacts), "list of ContactSpec")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, payloads), "list of PayloadSwitch, in time order")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, duration), "simulated time [s]")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, record_every), "record every k-th tick")
      .def_property(SAFEREFLEX_FIELD(RigidSimulationConfig, substeps), "RK4 sub-steps per period (0: 8)")
      .def("validate", with_model(&RigidSimulationConfig::validate),
           py::arg("model"), "raise ValueError naming a bad field");

  m.def(
      "simulate_elastic",
      [](const ModelArg& model, const Arg<SimulationConfig>& config, const ModelArg& plant_model,
         const Arg<SimulationProgress*>& progress) {
        return run_released(model, config, plant_model, progress,
                            [](const ModelPtr& a, const SimulationConfig& c, const ModelPtr& p, SimulationProgress* g) {
                              return simulate(a, c, p, g);
                            });
      },
      py::arg("model"), py::arg("config"), py::arg("plant_model") = py::none(), py::arg("progress") = nullptr,
      (std::string(R"doc(Run the elastic-joint arm with the ElasticPipeline in closed loop at the joint rate (sim/simulation.hpp),
with the GIL released. plant_model: the arm the plant simulates when it differs from the pipeline's model
(model error: other masses, a payload; same joints, with drive parameters); None: the same.
progress: a SimulationProgress that another thread may read while this one runs (its fraction).
)doc") + kTraceDoc).c_str());

  m.def(
      "simulate_rigid",
      [](const ModelArg& model, const Arg<RigidSimulationConfig>& config, const ModelArg& plant_model,
         const Arg<SimulationProgress*>& progress) {
        return run_released(model, config, plant_model, progress,
                            [](const ModelPtr& a, const RigidSimulationConfig& c, const ModelPtr& p, SimulationProgress* g) {
                              return simulate_rigid(a, c, p, g);
                            });
      },
      py::arg("model"), py::arg("config"), py::arg("plant_model") = py::none(), py::arg("progress") = nullptr,
      (std::string(R"doc(Run the rigid arm with the RigidPipeline in closed loop, one tick per period dt, against the RK4
RigidPlant (sim/simulation.hpp), with the GIL released: push, balloon and human-arm contacts at every RK4
stage, the unmodelled friction and the measurement noise of the config. plant_model: the arm the plant
and contacts simulate when it differs from the pipeline's model (same joints); None: the same.
progress: a SimulationProgress that another thread may read while this one runs (its fraction).
)doc") + kTraceDoc).c_str());
}

}  // namespace safereflex::python
