// Python bindings of the rigid per-cycle pipeline (rt/rigid_pipeline.hpp), its configuration,
// and the supervisor's states and events (the plants are in bind_sim.cpp).
// Configuration errors raise ValueError with the C++ message (field, joint, value).
#include <pybind11/stl.h>

#include <cstring>

#include "bind_common.hpp"
#include "safereflex/defaults.hpp"
#include "safereflex/rt/elastic_pipeline.hpp"
#include "safereflex/rt/rigid_pipeline.hpp"

namespace safereflex::python {
namespace {


Request request_arg(const std::string& s) {
  if (s == "none") return Request::none;
  if (s == "resume") return Request::resume;
  if (s == "reset") return Request::reset;
  throw py::value_error("request: expected \"none\", \"resume\" or \"reset\", got \"" + s + "\"");
}

// Copy a checked vector into a tick struct's array (n entries).
void fill(double* dst, const py::handle& v, const char* name, int n) {
  const Eigen::VectorXd x = vector_arg(v, name, n);
  std::memcpy(dst, x.data(), sizeof(double) * n);
}

Eigen::VectorXd head(const double* a, int n) { return Eigen::Map<const Eigen::VectorXd>(a, n); }

// What a tick returns to Python: the output struct with arrays cut to the model's size.
template <class Output>
struct Result {
  Output out;
  int n;
};
using TickResult = Result<RigidOutput>;
using ElasticTickResult = Result<ElasticOutput>;

// The properties of the fields every output shares (TickReport, rt/safety_frame.hpp).
template <class R>
void def_report(py::class_<R>& c, const char* residual, const char* command) {
  c.def_property_readonly("tick", [](const R& t) { return t.out.tick; }, "index of this tick (elastic: joint tick; 0 for the first)")
      .def_property_readonly("status", [](const R& t) { return std::string(to_string(t.out.status)); },
                             "this tick's input status, \"ok\" or the fault (\"stale_input\", ...; state is then FAULT)")
      .def_property_readonly("state", [](const R& t) { return t.out.state; }, "OperationState after this tick")
      .def_property_readonly("collision", [](const R& t) { return t.out.collision; }, "the collision flag")
      .def_property_readonly("over", [](const R& t) { return t.out.over; }, "some |r_j| over its threshold at this tick")
      .def_property_readonly("brake", [](const R& t) { return t.out.brake; }, "brake request (STOPPED, FAULT)")
      .def_property_readonly("saturated", [](const R& t) { return t.out.saturated; },
                             "the command was clamped to tau_max or rate-limited")
      .def_property_readonly("joint", [](const R& t) { return t.out.joint; }, "0-based joint most over its threshold, -1 when none")
      .def_property_readonly("isolated_link", [](const R& t) { return t.out.isolated_link; },
                             "0-based colliding link of the episode by (15), -1 when none")
      .def_property_readonly("peak", [](const R& t) { return t.out.peak; }, "peak |r_j| of the episode [N m]")
      .def_property_readonly("r_norm", [](const R& t) { return t.out.r_norm; }, "||r|| [N m]")
      .def_property_readonly("kind", [](const R& t) { return std::string(to_string(t.out.kind)); },
                             "the contact's class: \"none\" (no contact), \"undecided\", \"collision\" or \"intended\" "
                             "(detection/contact_classifier.hpp)")
      .def_property_readonly("kind_rule", [](const R& t) { return std::string(to_string(t.out.kind_rule)); },
                             "why the class was decided: \"impact\", \"active_work\", \"force_fell\", \"passive_drop\", "
                             "\"force_holds\", \"window\", \"ended\", \"declared\", \"undeclared\" (\"none\" before)")
      .def_property_readonly("decided_tick", [](const R& t) { return t.out.decided_tick; },
                             "tick at which the current contact's class was decided, -1 before")
      .def_property_readonly("over_collision_level", [](const R& t) { return t.out.over_collision_level; },
                             "a residual above its collision level (GuidanceConfig.r_collision), or the tool wrench above "
                             "force_collision / moment_collision: the reflex whatever the class")
      .def_property_readonly("estimating_payload", [](const R& t) { return t.out.estimating_payload; },
                             "a payload of unknown mass is being estimated (estimate_payload): r is that of the model with "
                             "the estimate so far")
      .def_property_readonly("rejoining", [](const R& t) { return t.out.rejoining; },
                             "NORMAL on its way back to the task after a guided contact (control/guidance.hpp)")
      .def_property_readonly("declared_slot", [](const R& t) { return t.out.declared_slot; },
                             "the declared contact (slot) the contact is inside, -1 when none")
      .def_property_readonly("contact", [](const R& t) { return t.out.contact; },
                             "ContactReport: where the current or last contact is, and its force (localisation on)")
      .def_property_readonly("tau_cmd", [](const R& t) { return head(t.out.tau_cmd, t.n); }, command)
      .def_property_readonly("r", [](const R& t) { return head(t.out.r, t.n); }, residual)
      .def_property_readonly("threshold", [](const R& t) { return head(t.out.threshold, t.n); },
                             "(n,) detection thresholds in force (static plus dynamic part) [N m]");
}


// A declared contact's slot: an int in 0 .. kMaxDeclaredContacts - 1, else ValueError.
int slot_arg(const Int& slot_) {
  const int slot = int_value(slot_.value, "slot");
  if (slot < 0 || slot >= kMaxDeclaredContacts)
    throw py::value_error("slot = " + std::to_string(slot) + ": expected 0.." + std::to_string(kMaxDeclaredContacts - 1));
  return slot;
}

py::list drain(EventLog& log) {
  py::list out;
  Event e;
  while (log.pop(e)) out.append(event_dict(e));
  return out;
}

// What both pipelines' Python classes have: the event log, the state, the size.
template <class P>
void def_pipeline(py::class_<P>& c) {
  c.def("events", [](P& p) { return drain(p.events()); }, "The events since the last call (oldest first), as dicts; drains the log.")
      .def_property_readonly("events_dropped", [](P& p) { return p.events().dropped(); },
                             "events lost because the log was full (SupervisorConfig.event_capacity)")
      .def_property_readonly("state", &P::state, "the current OperationState")
      .def_property_readonly("dof", &P::dof, "number of joints n")
      .def(
          "set_payload",
          [](P& p, const py::object& mass, const py::object& com, const py::object& inertia) {
            const Payload load = payload_arg(mass, com, inertia);
            check_payload_status(p.set_payload(load), load, "set_payload");
          },
          py::arg("mass"), py::arg("com"), py::arg("inertia") = py::none(),
          "Switch the payload on the tip link between ticks (a grasp, a tool change; mass 0: none): every model "
          "term is then that of model.with_payload(mass, com, inertia); the observers take it as on since the last "
          "tick's sample (no step in the residual), the laws from the next command on. mass [kg], com (3,) [m] and "
          "inertia (3, 3) about it [kg m^2] in the tip link frame (None: a point mass). Logged as a \"payload\" "
          "event; set before the first tick, the pipeline runs as one on model.with_payload bit for bit. ValueError "
          "for a load no rigid body is (the previous one stays).")
      .def(
          "estimate_payload",
          [](P& p, const Real& duration_, const Real& mass_max_) {
            const double duration = real_arg(duration_, "duration"), mass_max = real_arg(mass_max_, "mass_max");
            if (!(std::isfinite(duration) && duration > 0.0))
              throw py::value_error("duration: expected a finite time > 0 [s], got " + std::to_string(duration));
            if (!(std::isfinite(mass_max) && mass_max > 0.0))
              throw py::value_error("mass_max: expected a finite mass > 0 [kg], got " + std::to_string(mass_max));
            throw_on_error(p.estimate_payload(duration, mass_max), "estimate_payload");
          },
          py::arg("duration"), py::arg("mass_max"),
          "A load of unknown mass was just taken on (a grasp): for duration [s] the pipeline estimates it from its own "
          "residual (observers/residual_payload.hpp) and judges the residual of the model with the estimate so far "
          "(while its mass is within mass_max [kg]); then the estimate is added to its payload (a \"payload\" event). "
          "Logged as a \"payload_estimation\" event. A contact during the window can be absorbed as far as a load on "
          "the tip explains it.")
      .def_property_readonly("estimating_payload", [](const P& p) { return p.estimating_payload(); },
                             "an online payload estimate is running (estimate_payload)")
      .def_property_readonly("payload", [](const P& p) { return payload_dict(p.payload()); },
                             "the payload set by set_payload: {\"mass\" [kg], \"com\" (3,) [m], \"inertia\" (3, 3) [kg m^2]}")
      .def(
          "declare_contact",
          [](P& p, const Int& slot_, const Arg<DeclaredContact>& contact_) {
            const int slot = slot_arg(slot_);
            const DeclaredContact c = object_arg<DeclaredContact>(contact_.value, "contact");
            c.validate(p.dof());  // a ConfigError naming the field; the C++ setter would return its Status
            if (p.declare_contact(slot, c) != Status::ok) throw py::value_error("declare_contact: refused");
          },
          py::arg("slot"), py::arg("contact"),
          "Put a DeclaredContact into slot 0..3 (at any tick; detection/declared_contact.hpp): a contact inside it "
          "is expected and NORMAL keeps its task. ConfigError for a bad field, ValueError for a bad slot.")
      .def(
          "clear_declared_contact", [](P& p, const Int& slot_) { p.clear_declared_contact(int_value(slot_.value, "slot")); },
          py::arg("slot"), "Empty a declared contact's slot (an out-of-range slot is ignored).")
      .def(
          "declared_contact",
          [](const P& p, const Int& slot_) {
            const int slot = slot_arg(slot_);
            return p.declared_contact(slot);
          },
          py::arg("slot"), "A copy of the declared contact in a slot (link = -1: empty).");
}

}  // namespace

void bind_rt(py::module_& m) {
  py::enum_<OperationState>(m, "OperationState", "The operation states of the paper's Fig. 1, plus FAULT and GUIDED")
      .value("normal", OperationState::normal, "tracking the desired trajectory with the PD (17) (elastic: (25))")
      .value("reflex", OperationState::reflex, "collision detected: the reaction (18) (elastic: strategy 1-4)")
      .value("dissipation", OperationState::dissipation, "braking within the torque bounds once ||r|| <= r_stop")
      .value("stopped", OperationState::stopped, "at rest, position held, brake requested; request=\"resume\" leaves it")
      .value("fault", OperationState::fault, "bad input: damping only, brake requested; request=\"reset\" leaves it")
      .value("guided", OperationState::guided,
             "an intended contact: the arm yields to it with bounded speed and returns to the task when it is released");

  py::class_<DetectionConfig>(m, "DetectionConfig", "Thresholds of the collision detector (detection/collision_detector.hpp)")
      .def(py::init<>())
      .def_static("from_torque_limits", [](const ModelArg& model, const Real& fraction) {
                    return DetectionConfig::from_torque_limits(*model_arg(model), real_arg(fraction, "fraction"));
                  }, py::arg("model"), py::arg("fraction") = defaults::kThresholdFraction,
                  "r_low = fraction * tau_max per joint (the paper: 10 %); ValueError for a joint without a finite limit")
      .def_property(SAFEREFLEX_FIELD(DetectionConfig, r_low), "(n,) static thresholds [N m]")
      .def_property(SAFEREFLEX_FIELD(DetectionConfig, r_norm_low), "threshold on ||r|| [N m] (inf: off)")
      .def_property(SAFEREFLEX_FIELD(DetectionConfig, min_samples), "samples in a row over threshold before the flag rises")
      .def_property(SAFEREFLEX_FIELD(DetectionConfig, release_fraction), "the flag drops below this fraction of the thresholds")
      .def_property(SAFEREFLEX_FIELD(DetectionConfig, model_uncertainty), "relative inertial-parameter error eps in [0, 1)")
      .def_property(SAFEREFLEX_FIELD(DetectionConfig, k_qd), "(n,) dynamic threshold per |qd| [N m s/rad] (empty: none)")
      .def_property(SAFEREFLEX_FIELD(DetectionConfig, k_qdd), "(n,) dynamic threshold per |qdd_d| [N m s^2/rad] (empty: none)");

  py::class_<SupervisorConfig>(m, "SupervisorConfig", "When the Fig. 1 supervisor leaves REFLEX and counts the arm as stopped (supervisor/supervisor.hpp)")
      .def(py::init<>())
      .def_property(SAFEREFLEX_FIELD(SupervisorConfig, r_stop), "||r|| at which the reflex ends [N m], > 0 and below every r_low")
      .def_property(SAFEREFLEX_FIELD(SupervisorConfig, qd_stop), "every |qd_i| below it counts as stopped [rad/s]")
      .def_property(SAFEREFLEX_FIELD(SupervisorConfig, event_capacity),
                     "events the log holds between two events() calls; more are counted in events_dropped");

  py::class_<InputMonitorConfig>(m, "InputMonitorConfig",
                                 "Plausibility and timing checks of each tick (supervisor/input_monitor.hpp)")
      .def(py::init<>())
      .def_property(SAFEREFLEX_FIELD(InputMonitorConfig, max_sample_gap),
                     "sequence advance a tick may span (elastic pipeline: 1)")
      .def_property(SAFEREFLEX_FIELD(InputMonitorConfig, max_speed_factor),
                     "encoder jump: a step faster than this factor times qd_max (inf: off)")
      .def_property(SAFEREFLEX_FIELD(InputMonitorConfig, max_torque_factor),
                     "measured joint torque beyond this factor times tau_max (inf: off)")
      .def_property(SAFEREFLEX_FIELD(InputMonitorConfig, max_deadline_misses),
                     "overruns in a row that send the arm to FAULT (0: never)");

  py::class_<ClassifierConfig>(m, "ClassifierConfig",
                               "Collision or intended contact (detection/contact_classifier.hpp): who does the work, "
                               "and whether the force falls when the arm retreats")
      .def(py::init<>())
      .def_property(SAFEREFLEX_FIELD(ClassifierConfig, onset_fraction),
                     "the contact starts when an external-torque estimate passes this fraction of its threshold, (0, 1)")
      .def_property(SAFEREFLEX_FIELD(ClassifierConfig, window), "the class is decided at the latest this long after the flag [s]")
      .def_property(SAFEREFLEX_FIELD(ClassifierConfig, impact_rise),
                     "a rise from the onset to impact_level times the threshold within this time is an impact [s] (0: off)")
      .def_property(SAFEREFLEX_FIELD(ClassifierConfig, impact_level),
                     "the multiple of the threshold an impact's rise must reach, >= 1")
      .def_property(SAFEREFLEX_FIELD(ClassifierConfig, work_margin), "net work on the arm that counts as an active source [J]")
      .def_property(SAFEREFLEX_FIELD(ClassifierConfig, fall_fraction),
                     "the torque this fraction below its peak since the flag is a passive contact letting go, (0, 1]")
      .def_property(SAFEREFLEX_FIELD(ClassifierConfig, decide_drop),
                     "the retreat decides once a passive contact would have lost this fraction of its torque, (0, 1]")
      .def_property(SAFEREFLEX_FIELD(ClassifierConfig, passive_fraction),
                     "the share of that passive drop that must be seen for a collision, (0, 1]")
      .def_property(SAFEREFLEX_FIELD(ClassifierConfig, derivative_samples),
                     "samples of the residual filter's inversion, [1, 64]");

  py::class_<LocalizationOptions>(m, "LocalizationOptions",
                                  "Options of the contact localiser (detection/localization.hpp, docs/localization.md)")
      .def(py::init<>())
      .def_property(SAFEREFLEX_FIELD(LocalizationOptions, friction_coefficient),
                     "mu >= 0 of the friction cone the force must lie in (inf: any force pushing into the surface)")
      .def_property(SAFEREFLEX_FIELD(LocalizationOptions, region_radius), "another region is farther than this [m], > 0")
      .def_property(SAFEREFLEX_FIELD(LocalizationOptions, ambiguity_ratio),
                     "ambiguous when the second region fits within this ratio of the best, >= 1")
      .def_property(SAFEREFLEX_FIELD(LocalizationOptions, relative_floor), "added to the ambiguity test, times ||r||, >= 0")
      .def_property(SAFEREFLEX_FIELD(LocalizationOptions, residual_floor),
                     "fits closer than this are equal when choosing the link (the most proximal wins) [N m, or sigmas "
                     "with residual_noise], >= 0")
      .def_property(SAFEREFLEX_FIELD(LocalizationOptions, residual_noise),
                     "(n,) sigma of the residual without contact [N m]: the fit weighs joint j by 1/sigma_j (empty: equal)")
      .def_property(SAFEREFLEX_FIELD(LocalizationOptions, refine_iterations), "Levenberg-Marquardt steps per start, >= 0")
      .def_property(SAFEREFLEX_FIELD(LocalizationOptions, restarts), "refinements from the best candidates, 1..16")
      .def_property(SAFEREFLEX_FIELD(LocalizationOptions, forgetting), "the past's weight per localisation over time, (0, 1]")
      .def_property(SAFEREFLEX_FIELD(LocalizationOptions, window),
                     "samples kept over a contact to refine a point that one sample cannot fix (3 or 4 joints "
                     "carry it), 0 (off) or 2..64");

  py::class_<TrackingConfig>(m, "TrackingConfig",
                             "The contact point and force in the pipelines (detection/contact_tracker.hpp): localised on "
                             "the tick after the flag's rise and every `every`-th tick while the flag is up")
      .def(py::init<>())
      .def_property(SAFEREFLEX_FIELD(TrackingConfig, enabled),
                     "localise (False by default: a localising tick costs tens to hundreds of us, docs/performance.md)")
      .def_property(SAFEREFLEX_FIELD(TrackingConfig, every), "ticks between localisations while flagged, >= 1")
      .def_property(SAFEREFLEX_FIELD(TrackingConfig, temporal),
                     "accumulate the fits over the contact (the proximal links need it), or one sample at a time")
      .def_property(SAFEREFLEX_FIELD(TrackingConfig, options), "LocalizationOptions");

  py::class_<ContactReport>(m, "ContactReport",
                            "Where the current or last contact is (a tick output's .contact; detection/contact_tracker.hpp)")
      .def_readonly("found", &ContactReport::found, "an estimate of the current or last contact")
      .def_readonly("ambiguous", &ContactReport::ambiguous, "the equations leave the point undetermined (docs/localization.md)")
      .def_readonly("link", &ContactReport::link, "0-based body index (as isolated_link), -1: none")
      .def_property_readonly("candidate_links",
                             [](const ContactReport& c) {
                               std::vector<int> links;
                               for (int l = 0; l < 32; ++l)
                                 if (c.candidate_links >> l & 1u) links.push_back(l);
                               return links;
                             },
                             "the links (0-based) whose fit is as good as the best (within residual_floor); link is "
                             "the most proximal of them")
      .def_readonly("link_ambiguous", &ContactReport::link_ambiguous,
                    "more than one candidate link: the residual cannot tell them apart")
      .def_readonly("tick", &ContactReport::tick, "the tick the estimate was made at, -1: none")
      .def_readonly("samples", &ContactReport::samples, "samples accumulated into it")
      .def_property_readonly("point", [](const ContactReport& c) { return Eigen::Vector3d(c.point); },
                             "(3,) in the link's URDF frame [m]")
      .def_property_readonly("point_world", [](const ContactReport& c) { return Eigen::Vector3d(c.point_world); },
                             "(3,) world frame [m]")
      .def_property_readonly("force", [](const ContactReport& c) { return Eigen::Vector3d(c.force); },
                             "(3,) on the arm, world frame [N]")
      .def_readonly("fit_residual", &ContactReport::fit_residual, "||r - J_p^T F|| [N m]")
      .def("__repr__", [](const ContactReport& c) {
        if (!c.found) return std::string("ContactReport(found=False)");
        const auto v = [](const double* x) {
          return "[" + std::to_string(x[0]) + ", " + std::to_string(x[1]) + ", " + std::to_string(x[2]) + "]";
        };
        return "ContactReport(link=" + std::to_string(c.link) + ", point=" + v(c.point) + ", force=" + v(c.force) +
               ", tick=" + std::to_string(c.tick) + (c.ambiguous ? ", ambiguous" : "") + ")";
      });

  py::class_<GuidanceConfig>(m, "GuidanceConfig",
                             "The collision level, and the reaction to an intended contact (control/guidance.hpp): "
                             "the arm guided with bounded speed, back to its task on release")
      .def(py::init<>())
      .def_property(SAFEREFLEX_FIELD(GuidanceConfig, enabled),
                     "an intended contact is GUIDED (False: every contact gets the reflex, as in the paper)")
      .def_property(SAFEREFLEX_FIELD(GuidanceConfig, r_collision),
                     "(n,) the collision level [N m], above r_low; above it the reflex fires whatever the class "
                     "(empty: 3 r_low)")
      .def_property(SAFEREFLEX_FIELD(GuidanceConfig, speed_max),
                     "(n,) the guided joint speed at the collision level, its bound [rad/s] (empty: 0.5)")
      .def_property(SAFEREFLEX_FIELD(GuidanceConfig, rejoin_time), "the shortest return to the task after the release [s]")
      .def_property(SAFEREFLEX_FIELD(GuidanceConfig, force_collision),
                     "(3,) the collision level at the tool per base-frame axis [N], > 0 or inf (off on that axis); "
                     "checked on the wrench the residual implies at tool_point while a contact is flagged (empty: off)")
      .def_property(SAFEREFLEX_FIELD(GuidanceConfig, moment_collision),
                     "(3,) the same for the moment about tool_point [N m] (empty: off)")
      .def_property(SAFEREFLEX_FIELD(GuidanceConfig, tool_point),
                     "(3,) the tool point on the last link, in its frame (URDF, as identify_contact) [m]");

  py::class_<DeclaredContact>(m, "DeclaredContact",
                              "A contact the task expects (detection/declared_contact.hpp): a contact inside it is not a "
                              "collision; any other while it is active, or it beyond its bound, still is")
      .def(py::init<>())
      .def_property(SAFEREFLEX_FIELD(DeclaredContact, link), "0-based body index (the body moved by joint link+1); -1: empty")
      .def_property(SAFEREFLEX_FIELD(DeclaredContact, point), "(3,) the contact point on the link, in its frame (URDF) [m]")
      .def_property(SAFEREFLEX_FIELD(DeclaredContact, direction),
                     "(3,) the force expected on the arm, world frame (normalized when declared)")
      .def_property(SAFEREFLEX_FIELD(DeclaredContact, cone), "half angle around direction [rad], (0, pi]; pi: any direction")
      .def_property(SAFEREFLEX_FIELD(DeclaredContact, force_max), "bound on the force [N] (inf: none)")
      .def_property(SAFEREFLEX_FIELD(DeclaredContact, t_begin), "start of the window on the pipeline's clock [s]")
      .def_property(SAFEREFLEX_FIELD(DeclaredContact, t_end), "end of the window [s] (inf: none)")
      .def_property(SAFEREFLEX_FIELD(DeclaredContact, fit_tolerance),
                     "how well a force at the point must explain the residual, ||J^T F - r|| / ||r||, (0, 1]")
      .def("validate", [](const DeclaredContact& c, const Int& dof) { c.validate(int_value(dof.value, "dof")); },
           py::arg("dof"), "raise ConfigError for a bad field (.field: \"cone\", ...)");

  py::class_<SafetyFrameConfig>(m, "SafetyFrameConfig",
                                "What both pipelines' configurations share (rt/safety_frame.hpp): the residual gains, "
                                "thresholds, supervisor, torque-rate limit and input checks")
      .def(py::init<>())
      .def_static("defaults", with_model(&SafetyFrameConfig::defaults), py::arg("model"),
                  "K_I = 25, thresholds 10 % tau_max, r_stop a quarter of the smallest, no torque-rate limit")
      .def_property(SAFEREFLEX_FIELD(SafetyFrameConfig, K_I), "(n,) residual gains [1/s] (rigid r (13), elastic r_EJ (22))")
      .def_property(SAFEREFLEX_FIELD(SafetyFrameConfig, detection), "DetectionConfig: thresholds")
      .def_property(SAFEREFLEX_FIELD(SafetyFrameConfig, supervisor), "SupervisorConfig")
      .def_property(SAFEREFLEX_FIELD(SafetyFrameConfig, tau_rate_max),
                     "(n,) torque-rate limit [N m/s] (inf: none; elastic: of the motor torque)")
      .def_property(SAFEREFLEX_FIELD(SafetyFrameConfig, input),
                     "InputMonitorConfig: plausibility and timing checks (elastic: max_sample_gap must be 1)")
      .def_property(SAFEREFLEX_FIELD(SafetyFrameConfig, classification), "ClassifierConfig: collision or intended contact")
      .def_property(SAFEREFLEX_FIELD(SafetyFrameConfig, guidance),
                     "GuidanceConfig: the collision level, and GUIDED for an intended contact")
      .def_property(SAFEREFLEX_FIELD(SafetyFrameConfig, localization),
                     "TrackingConfig: the contact point and force while a contact is flagged (off by default)")
      .def_property(SAFEREFLEX_FIELD(SafetyFrameConfig, declared),
                     "list of DeclaredContact the task expects from the start (at most 4; declare_contact() at any tick)")
      .def("validate", with_model(&SafetyFrameConfig::validate), py::arg("model"),
           "raise ConfigError (a ValueError) for a bad field; .field is its path (\"K_I\", \"detection.r_low\"), "
           ".index the joint or None");

  py::class_<RigidPipelineConfig, SafetyFrameConfig>(m, "RigidPipelineConfig",
                                  "Configuration of RigidPipeline; start from RigidPipelineConfig.defaults(model). "
                                  "Assign whole arrays (cfg.K_R = ...): element writes act on a copy.")
      .def(py::init<>())
      .def_static("defaults", with_model(&RigidPipelineConfig::defaults), py::arg("model"),
                  "SafetyFrameConfig.defaults, dt 1 ms, k_D = 25, K_R = 1, D_reflex = K_D, braking at tau_max, PD gains "
                  "from the joint inertia at mid-range (a starting point: set K_P, K_D for your postures)")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, dt), "period [s]")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, k_D), "energy-signal gain [1/s]")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, K_P), "(n,) PD stiffness of (17) [N m/rad]")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, K_D), "(n,) PD damping of (17) [N m s/rad]")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, K_R), "(n,) reflex gains of (18), tau' = K_R r [-]")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, D_reflex),
                     "(n,) damping added to the reflex (18) [N m s/rad]; default K_D (the damped reflex); 0: the paper's law")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, tau_dissipation), "(n,) braking bound [N m]")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, eps_dissipation), "(n,) linear zone of the braking law [rad/s]")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, K_P_hold), "(n,) position hold in STOPPED [N m/rad]")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, K_D_hold), "(n,) damping of the hold in STOPPED [N m s/rad]")
      .def_property(SAFEREFLEX_FIELD(RigidPipelineConfig, D_fault), "(n,) damping in FAULT [N m s/rad]")
      .def("validate", with_model(&RigidPipelineConfig::validate), py::arg("model"),
           "raise ConfigError (a ValueError) for a bad field; .field is its path (\"K_I\", \"detection.r_low\"), "
           ".index the joint or None");

  py::class_<TickResult> tick_output(m, "TickOutput", "One tick's output (arrays are copies)");
  def_report(tick_output, "(n,) momentum residual (13) [N m]", "(n,) torque command for the next period [N m]");
  tick_output.def_property_readonly("sigma", [](const TickResult& t) { return t.out.sigma; }, "energy signal sigma (11) [W]");

  py::class_<RigidPipeline> rigid(m, "RigidPipeline",
                            R"doc(The rigid arm's per-cycle pipeline: observers, detection, the Fig. 1 supervisor and the
control law of each state, one tick() per period (rt/rigid_pipeline.hpp).)doc");
  rigid.def(py::init([](const ModelArg& model_, const py::object& config) {
             const ModelPtr model = model_arg(model_);
             RigidPipelineConfig c = config.is_none() ? RigidPipelineConfig::defaults(*model) : object_arg<RigidPipelineConfig>(config, "config");
             return std::make_unique<RigidPipeline>(model, std::move(c));
           }),
           py::arg("model"), py::arg("config") = py::none())
      .def(
          "tick",
          [](RigidPipeline& p, const py::object& q, const py::object& qd, const py::object& tau_applied,
             const py::object& q_d, const py::object& qd_d, const py::object& qdd_d, const Arg<std::string>& request,
             const Int& sequence_, const Bool& deadline_missed_) {
            const std::int64_t sequence = field_value<std::int64_t>(sequence_.value, "sequence");
            const bool deadline_missed = field_value<bool>(deadline_missed_.value, "deadline_missed");
            const int n = p.dof();
            RigidInput in;
            in.sequence = sequence;
            in.deadline_missed = deadline_missed;
            in.n = n;
            fill(in.q, q, "q", n);
            fill(in.qd, qd, "qd", n);
            fill(in.tau_applied, tau_applied, "tau_applied", n);
            fill(in.q_d, q_d.is_none() ? q : q_d, "q_d", n);
            if (!qd_d.is_none()) fill(in.qd_d, qd_d, "qd_d", n);
            if (!qdd_d.is_none()) fill(in.qdd_d, qdd_d, "qdd_d", n);
            in.request = request_arg(object_arg(request, "request"));
            TickResult r{RigidOutput{}, n};
            p.tick(in, r.out);
            return r;
          },
          py::arg("q"), py::arg("qd"), py::arg("tau_applied"), py::kw_only(), py::arg("q_d") = py::none(),
          py::arg("qd_d") = py::none(), py::arg("qdd_d") = py::none(), py::arg("request") = "none",
          py::arg("sequence") = -1, py::arg("deadline_missed") = false,
          R"doc(One period. q, qd [rad, rad/s]; tau_applied: the torque that acted over the previous period [N m];
q_d, qd_d, qdd_d: the desired sample (default: hold q, zero velocity and acceleration).
request: "none", "resume" (leave STOPPED; refused while a residual is over threshold) or "reset" (leave FAULT).
sequence: the drives' sample counter (-1: none); deadline_missed: the previous cycle overran (InputMonitorConfig).
Returns a TickOutput; non-finite inputs raise ValueError here (the C++ tick would go to FAULT).)doc")
      .def_property_readonly("ticks", &RigidPipeline::ticks, "ticks run so far")
      .def_property_readonly("config", &RigidPipeline::config, "a copy of the RigidPipelineConfig in use");
  def_pipeline(rigid);

  py::class_<ElasticGains>(m, "ElasticGains", "Gains of the DLR-III controller (23)-(24) (control/elastic_control.hpp)")
      .def(py::init<>())
      .def_static("defaults", [](const ModelArg& model, const Real& bandwidth_hz, const Real& inertia_ratio, const Real& zeta,
                                 const Real& passivity_margin) {
                    return ElasticGains::defaults(*model_arg(model), real_arg(bandwidth_hz, "bandwidth_hz"),
                                                  real_arg(inertia_ratio, "inertia_ratio"), real_arg(zeta, "zeta"),
                                                  real_arg(passivity_margin, "passivity_margin"));
                  }, py::arg("model"), py::arg("bandwidth_hz") = 5.0,
                  py::arg("inertia_ratio") = 0.3, py::arg("zeta") = 0.7, py::arg("passivity_margin") = 4.0,
                  "B_theta = inertia_ratio B; the slow mode of each joint at bandwidth_hz [Hz] with damping ratio zeta; "
                  "D_s passive with passivity_margin (docs/elastic-control.md). ValueError without drive parameters")
      .def_property(SAFEREFLEX_FIELD(ElasticGains, B_theta), "(n,) desired motor inertia, 0 < B_theta < B [kg m^2]")
      .def_property(SAFEREFLEX_FIELD(ElasticGains, D_s), "(n,) torque damping [N m s/rad]")
      .def_property(SAFEREFLEX_FIELD(ElasticGains, K_theta), "(n,) motor-side stiffness [N m/rad]")
      .def_property(SAFEREFLEX_FIELD(ElasticGains, D_theta), "(n,) motor-side damping [N m s/rad]")
      .def("validate", with_model(&ElasticGains::validate), py::arg("model"),
           "raise ConfigError (a ValueError) naming the joint and values; .field \"B_theta\" ..., .index the joint");

  py::enum_<ReferenceKind>(m, "ReferenceKind", "What ElasticPipeline.tick's q_d is")
      .value("link", ReferenceKind::link, "the desired link trajectory (flexible-joint feedforward)")
      .value("motor", ReferenceKind::motor, "the motor reference theta_d itself (gravity by g_bar(theta_d))");

  py::class_<ElasticPipelineConfig, SafetyFrameConfig>(m, "ElasticPipelineConfig",
                                    "Configuration of ElasticPipeline; start from ElasticPipelineConfig.defaults(model, strategy).")
      .def(py::init<>())
      .def_static("defaults", [](const ModelArg& model, const Arg<Strategy>& strategy) {
                    return ElasticPipelineConfig::defaults(*model_arg(model), object_arg(strategy, "strategy"));
                  }, py::arg("model"), py::arg("strategy") = Strategy::reflex_torque,
                  "K_I = 25, thresholds 10 % tau_max, the strategy with the paper's K_R (1.4 for 3, 0.05 for 4, else 0), "
                  "ElasticGains.defaults, hold gains at 4x the bandwidth; ValueError without drive parameters")
      .def_property(SAFEREFLEX_FIELD(ElasticPipelineConfig, joint_rate_hz), "joint-level rate [Hz] (3000: 333 us)")
      .def_property(SAFEREFLEX_FIELD(ElasticPipelineConfig, divider), "high level every divider-th joint tick")
      .def_property(SAFEREFLEX_FIELD(ElasticPipelineConfig, differentiator_window),
                     "samples of r_EJ's centred differentiator of q and tau_J")
      .def_property(SAFEREFLEX_FIELD(ElasticPipelineConfig, strategy), "Strategy (an int 0-4 converts)")
      .def_property(SAFEREFLEX_FIELD(ElasticPipelineConfig, reference), "ReferenceKind.link (default) or .motor")
      .def_property(SAFEREFLEX_FIELD(ElasticPipelineConfig, reaction_delay_ticks),
                     "high level -> joint level delay [joint ticks] (the paper's 4-6 ms bus delay)")
      .def_property(SAFEREFLEX_FIELD(ElasticPipelineConfig, K_R), "(n,) strategy 3: reflex gain [-]; strategy 4: [rad/s per N m]")
      .def_property(SAFEREFLEX_FIELD(ElasticPipelineConfig, gains), "ElasticGains of NORMAL tracking and strategy 4")
      .def_property(SAFEREFLEX_FIELD(ElasticPipelineConfig, hold_gains), "ElasticGains of strategy 1 and STOPPED (high-gain hold)")
      .def("validate", with_model(&ElasticPipelineConfig::validate), py::arg("model"),
           "raise ConfigError (a ValueError) for a bad field; .field is its path (\"K_I\", \"detection.r_low\"), "
           ".index the joint or None");

  py::class_<ElasticTickResult> elastic_output(m, "ElasticTickOutput", "One joint tick's output (arrays are copies)");
  def_report(elastic_output, "(n,) r_EJ (22), one differentiator lag old [N m]",
             "(n,) motor torque command for the next joint period [N m]");
  elastic_output
      .def_property_readonly("high_level", [](const ElasticTickResult& t) { return t.out.high_level; },
                             "the observer and the supervisor ran at this tick (every divider-th)")
      .def_property_readonly("trajectory_stopped", [](const ElasticTickResult& t) { return t.out.trajectory_stopped; },
                             "the reference no longer follows q_d (strategies 1-4 after a detection)")
      .def_property_readonly("gravity_iterations", [](const ElasticTickResult& t) { return t.out.gravity_iterations; },
                             "g_bar(theta) passes at this tick (0 when not needed)")
      .def_property_readonly("theta_d", [](const ElasticTickResult& t) { return head(t.out.theta_d, t.n); },
                             "(n,) motor reference used [rad]")
      .def_property_readonly("tau_J_d", [](const ElasticTickResult& t) { return head(t.out.tau_J_d, t.n); },
                             "(n,) desired joint torque used [N m]");

  py::class_<ElasticPipeline> elastic(m, "ElasticPipeline",
                              R"doc(The elastic-joint pipeline (rt/elastic_pipeline.hpp): the controller (25) every joint tick,
r_EJ, detection and the supervisor every divider-th tick, strategies 0-4.)doc");
  elastic.def(py::init([](const ModelArg& model_, const py::object& config) {
             const ModelPtr model = model_arg(model_);
             ElasticPipelineConfig c =
                 config.is_none() ? ElasticPipelineConfig::defaults(*model) : object_arg<ElasticPipelineConfig>(config, "config");
             return std::make_unique<ElasticPipeline>(model, std::move(c));
           }),
           py::arg("model"), py::arg("config") = py::none())
      .def(
          "tick",
          [](ElasticPipeline& p, const py::object& theta, const py::object& tau_J, const py::object& q_d,
             const py::object& qd_d, const py::object& qdd_d, const py::object& qddd_d, const py::object& theta_dot,
             const Arg<std::string>& request, const Int& sequence_, const Bool& deadline_missed_) {
            const std::int64_t sequence = field_value<std::int64_t>(sequence_.value, "sequence");
            const bool deadline_missed = field_value<bool>(deadline_missed_.value, "deadline_missed");
            const int n = p.dof();
            ElasticInput in;
            in.sequence = sequence;
            in.deadline_missed = deadline_missed;
            in.n = n;
            fill(in.theta, theta, "theta", n);
            fill(in.tau_J, tau_J, "tau_J", n);
            fill(in.q_d, q_d, "q_d", n);
            if (!qd_d.is_none()) fill(in.qd_d, qd_d, "qd_d", n);
            if (!qdd_d.is_none()) fill(in.qdd_d, qdd_d, "qdd_d", n);
            if (!qddd_d.is_none()) fill(in.qddd_d, qddd_d, "qddd_d", n);
            in.has_theta_dot = !theta_dot.is_none();
            if (in.has_theta_dot) fill(in.theta_dot, theta_dot, "theta_dot", n);
            in.request = request_arg(object_arg(request, "request"));
            ElasticTickResult r{ElasticOutput{}, n};
            p.tick(in, r.out);
            return r;
          },
          py::arg("theta"), py::arg("tau_J"), py::kw_only(), py::arg("q_d"), py::arg("qd_d") = py::none(),
          py::arg("qdd_d") = py::none(), py::arg("qddd_d") = py::none(), py::arg("theta_dot") = py::none(),
          py::arg("request") = "none", py::arg("sequence") = -1, py::arg("deadline_missed") = false,
          R"doc(One joint tick. theta (n,): motor positions through the gear (link side) [rad]; tau_J (n,): joint
torques [N m]; q_d, qd_d, qdd_d, qddd_d (n,): the desired sample [rad, rad/s, rad/s^2, rad/s^3] of the link
trajectory (config.reference = link) or of the motor reference theta_d (= motor); theta_dot (n,): measured
motor velocities [rad/s] (default: differentiated). request, sequence, deadline_missed as in RigidPipeline.tick.
Returns an ElasticTickOutput (tau_cmd is the motor torque for the next joint period).)doc")
      .def_property_readonly("time", [](const ElasticPipeline& p) { return p.clock().time(); }, "[s], from the integer tick count")
      .def_property_readonly("joint_dt", [](const ElasticPipeline& p) { return p.clock().joint_dt(); },
                             "joint period 1 / joint_rate_hz [s]");
  def_pipeline(elastic);
}

}  // namespace safereflex::python
