// The safety frame: what both per-cycle pipelines (rt/rigid_pipeline.hpp, rt/elastic_pipeline.hpp)
// share, written once. A pipeline composes one SafetyFrame and keeps only what is its own (its
// observers, its control laws, its safe command). Every tick of either pipeline runs
//
//   admit()      the sample's shape (sizes, NaN/Inf: the pipeline's check), its plausibility
//                and the loop's timing (supervisor/input_monitor.hpp) -> the tick's input status
//   accept()     the sample was used: the next plausibility check compares with it
//   judge()      the residual the rest of the tick judges: the observer's, or while a payload
//                of unknown mass is being estimated (a grasp), the residual of the model with
//                the estimate so far (observers/residual_payload.hpp); residual() holds it
//   detect()     the collision detector on the residual (detection/collision_detector.hpp),
//                when the pipeline's observers ran (reset() on a restart), then the contact's
//                class (detection/contact_classifier.hpp: collision or intended; while a
//                declared contact is active, detection/declared_contact.hpp decides it)
//                and whether a residual is above its collision level, per joint or per axis
//                of the wrench it implies at the tool (control/guidance.hpp); then, when
//                localisation is on, where the contact is and with what force
//                (detection/contact_tracker.hpp: at the rise and every m-th flagged tick)
//   step()       the supervisor (supervisor/supervisor.hpp): Fig. 1's states, GUIDED for an
//                intended contact, and the event log (plus a `classified` event when the class
//                was decided at this tick)
//   guidance()   the law of GUIDED and the return to the task (control/guidance.hpp), which
//                each pipeline drives at its own rate
//   act()        the command of the state; a law that fails sends the supervisor to FAULT in
//                the same tick and the pipeline's safe command replaces it; then limit():
//                the torque-rate limit around a reference (when there is one), then the torque
//                limits (one clamp, whatever came before)
//   report()     the fields every output shares (TickReport)
// and, between ticks, switch_payload(): a load on the tip link into every model workspace the
// pipeline gives, logged as a `payload` event; or start_payload_estimate(): a load of unknown mass
// estimated online over a window, then switched to (payload_estimated()).
//
// A new phase of the collision pipeline (classification, localisation, payload, speed limits)
// is added here once and both pipelines have it.
//
// Real-time: the constructor validates and allocates; every other member allocates nothing,
// throws nothing and does bounded work (O(N) plus the detector's O(N), plus one localisation on
// a localising tick: contact_tracker.hpp states its cost).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <optional>
#include <vector>

#include "safereflex/common.hpp"
#include "safereflex/control/guidance.hpp"
#include "safereflex/detection/collision_detector.hpp"
#include "safereflex/detection/contact_classifier.hpp"
#include "safereflex/detection/contact_tracker.hpp"
#include "safereflex/detection/declared_contact.hpp"
#include "safereflex/detection/identification.hpp"
#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/observers/residual_payload.hpp"
#include "safereflex/status.hpp"
#include "safereflex/supervisor/input_monitor.hpp"
#include "safereflex/supervisor/supervisor.hpp"

namespace safereflex {

// The fields every tick output has (RigidOutput and ElasticOutput derive from it).
struct TickReport {
  std::int64_t tick = 0;             // index of this tick (elastic: the joint tick), 0 for the first
  Status status = Status::ok;        // this tick's input status (not ok: state is FAULT)
  OperationState state = OperationState::normal;
  bool collision = false;            // the collision flag
  bool over = false;                 // a residual over threshold at this tick
  bool brake = false;                // brake request (STOPPED, FAULT)
  bool saturated = false;            // the command was clamped to tau_max or rate-limited
  int joint = -1;                    // joint most over threshold, or -1
  int isolated_link = -1;            // (15) colliding link of the episode, or -1
  double peak = 0.0;                 // peak |r_j| of the episode [N m]
  double r_norm = 0.0;               // ||r|| [N m]
  ContactClass kind = ContactClass::none;  // the contact's class (none outside a contact, undecided until decided)
  ClassRule kind_rule = ClassRule::none; // why it was decided so
  std::int64_t decided_tick = -1;    // tick of the decision of the current contact, or -1
  bool over_collision_level = false; // a residual above its collision level, or the tool wrench above its own (guidance.hpp)
  bool rejoining = false;            // NORMAL on the way back to the task after a guided contact
  int declared_slot = -1;            // the declared contact (slot) the contact is inside, or -1
  bool estimating_payload = false;   // a payload of unknown mass is being estimated: r is that of the model with the estimate so far
  ContactReport contact;             // where the current or last contact is, and its force (localisation on)
  double tau_cmd[kMaxDof] = {};      // torque command for the next period [N m] (elastic: motor torque)
  double r[kMaxDof] = {};            // the residual (rigid r (13), elastic r_EJ (22)) [N m]
  double threshold[kMaxDof] = {};    // detection thresholds in force [N m]
};

// The configuration every pipeline shares (RigidPipelineConfig and ElasticPipelineConfig derive
// from it).
struct SafetyFrameConfig {
  Eigen::VectorXd K_I;               // residual gains (N,) [1/s]
  DetectionConfig detection;         // thresholds
  SupervisorConfig supervisor;       // r_stop, qd_stop, the event log
  Eigen::VectorXd tau_rate_max;      // torque-rate limit (N,) [N m/s] (+inf: none)
  InputMonitorConfig input;          // plausibility and timing checks of each tick
  ClassifierConfig classification;   // collision or intended contact
  GuidanceConfig guidance;           // the collision level, and GUIDED for an intended contact
  std::vector<DeclaredContact> declared;  // the contacts the task expects from the start (at most kMaxDeclaredContacts)
  TrackingConfig localization;       // the contact point and force while flagged (off by default)

  // The library's defaults (defaults.hpp): K_I = 25, thresholds 10 % tau_max, r_stop a quarter
  // of the smallest, no torque-rate limit, the InputMonitorConfig defaults. Throws
  // std::invalid_argument when a joint has no finite torque limit.
  static SafetyFrameConfig defaults(const RobotModel& model);
  // Throws std::invalid_argument naming the field, the joint and the value (and a model with
  // more than kMaxDof joints).
  void validate(const RobotModel& model) const;
};

class SafetyFrame {
 public:
  // Validates the shared part of the configuration and allocates (not real-time). dt: the
  // period of one tick [s] (the rate limit's step is tau_rate_max * dt).
  // model: shared with the pipeline (the declared contacts' force estimate keeps it).
  SafetyFrame(std::shared_ptr<const RobotModel> model, const SafetyFrameConfig& config, double dt);

  // The pipeline's shape check: `given` joints against the model's, and every entry of each
  // array finite (a nullptr array is not given and not checked). wrong_size, not_finite or ok.
  Status check_shape(int given, std::initializer_list<const double*> arrays) const noexcept;

  // The sample a tick received, for the plausibility checks (input_monitor.hpp).
  struct Sample {
    std::int64_t sequence = -1;               // the drives' counter (-1: none)
    const double* q = nullptr;                // positions (elastic: theta)
    const double* qd = nullptr;               // measured velocities, or nullptr (differentiated ones explain nothing)
    const double* tau = nullptr;              // measured torques (rigid: tau_applied, elastic: tau_J)
    std::int64_t ticks_since_accepted = 0;    // ticks since the accepted sample
    bool compare_position = true;             // false on a reset tick (the arm may have moved in FAULT)
  };
  // Every tick, first: shape is the pipeline's check_shape() of this sample. The timing is
  // counted on every tick; a sample of the right shape is checked for plausibility. Returns the
  // tick's input status: the shape's, else the plausibility's, else the timing's. usable() then
  // tells whether the sample may be used at all (right shape and plausible), whatever the timing.
  Status admit(Status shape, const Sample& sample, bool deadline_missed) noexcept;
  bool usable() const noexcept { return usable_; }
  // The admitted sample was used: it becomes the reference of the next position check.
  void accept(const Sample& sample) noexcept { monitor_.accept(sample.sequence, sample.q, sample.qd); }
  std::int64_t sequence_advance() const noexcept { return monitor_.advance(); }  // 0 without a sequence

  // The detector on this sample's residual over the interval h [s] (collision_detector.hpp), then
  // the classifier (contact_classifier.hpp) and the declared contacts (declared_contact.hpp) on
  // the same sample: q, qd the link position and velocity the residual r belongs to.
  void reset_detector() noexcept;
  Status detect(std::int64_t tick, double h, ConstVec q, ConstVec r, ConstVec qd, ConstVec qdd_d, ConstVec tau,
                Detection& d) noexcept;

  // The supervisor's transition for this tick (supervisor.hpp), and the `classified` event of a
  // class decided since the last step.
  OperationState step(std::int64_t tick, Status input, const Detection& d, double qd_abs_max, Request request) noexcept;

  // The command of `acting` (not FAULT): law(acting) writes the command and returns its status;
  // a law that fails is a fault too: the supervisor steps to FAULT now, `status` takes the law's
  // status and `state` becomes FAULT. Then, in FAULT, safe() writes the safe command. Returns the
  // state the tick ends in.
  template <class Law, class Safe>
  OperationState act(std::int64_t tick, OperationState state, OperationState acting, const Detection& d, Status& status,
                     Law&& law, Safe&& safe) noexcept {
    if (acting != OperationState::fault) {
      const Status c = law(acting);
      if (c != Status::ok) state = supervisor_.step(tick, c, d, 0.0, Request::none), status = c;
    }
    if (state == OperationState::fault) safe();
    return state;
  }
  // Every command: the torque-rate limit around rate_reference (nullptr: none known), then the
  // torque limits. true if either clamped.
  bool limit(const double* rate_reference, OutVec tau) const noexcept;

  // The shared output fields of this tick (out.tick is the pipeline's).
  void report(Status status, OperationState state, const Detection& d, bool brake, ConstVec r, ConstVec tau,
              TickReport& out) const noexcept;

  // The payload switch both pipelines forward (a grasp, a tool change): `load` into every
  // workspace given (each has set_payload(const Payload&): Dynamics::set_payload, the observers
  // re-based on it), in order, all or none, and a `payload` event at `tick`, the tick it acts
  // from. The pipeline gives every workspace that reads the inertias: its observers' (so the
  // residual the thresholds judge) and its control laws' (the gravity compensation and
  // feedforward of every state, the braking law's M). The localisation, the declared contacts
  // and the tool wrench read only kinematics: a load changes nothing there. Returns the first
  // workspace's status (not_finite, bad_value: nothing changed, no event; the others check the
  // same load the same way). A running online estimate (below) is cancelled: its data belong to
  // the model before the switch.
  template <class... Workspaces>
  Status switch_payload(std::int64_t tick, const Payload& load, Workspaces&... workspaces) noexcept {
    Status s = Status::ok;
    ((s = s == Status::ok ? workspaces.set_payload(load) : s), ...);
    if (s != Status::ok) return s;
    cancel_payload_estimate(tick);
    log_payload(tick, load);
    return s;
  }

  // ---- a payload of unknown mass, estimated online (a grasp) ----
  // From the next observer step on, for `duration` [s], judge() feeds the pipeline's residual to
  // a ResidualPayloadEstimator and the residual judged (detection, reactions, output) is that of
  // the model with the estimate so far, r + Phi pi, as long as its mass stays within mass_max [kg]
  // (a larger one is no payload: the raw residual is judged, and flags it). Logged as a
  // `payload_estimation` event (status ok) at `tick`. bad_value for a duration or mass_max not
  // finite and > 0; a running estimate starts again. The load is added to whatever payload the
  // pipeline has (a negative one takes some off: a put-down). Set before the first tick, it
  // begins with the first observer step; a restart of the observers (a reset) cuts a running one
  // short (a `payload_estimation` event with status not_converged), as does switch_payload.
  Status start_payload_estimate(std::int64_t tick, double duration, double mass_max) noexcept;
  bool estimating_payload() const noexcept { return estimate_phase_ != EstimatePhase::off; }
  // Every observer step, before detect(): the residual r of the pipeline's observer after the step
  // (q, qd the link position and velocity it belongs to, h the step [s]) into residual(). Call it
  // only when the residual stepped (the elastic one steps at its centre samples). An estimate
  // whose input fails its checks is cut short.
  void judge(double h, ConstVec q, ConstVec qd, ConstVec r) noexcept;
  const Eigen::VectorXd& residual() const noexcept { return r_judged_; }
  // Once the window is over: the estimate added to the pipeline's payload (residual.payload())
  // in inertial-parameter space, switched to by switch_payload(tick, next, residual,
  // workspaces...), and the observer shifted by Phi pi (residual.shift) so that its residual is
  // the loaded model's, the one judged. An estimate that is not valid, beyond mass_max or leaves
  // no real body is dropped instead: a `payload_estimation` event with status bad_value.
  template <class Residual, class... Workspaces>
  void adopt_payload_estimate(std::int64_t tick, Residual& residual, Workspaces&... workspaces) noexcept {
    Payload next;
    if (!payload_estimated(tick, residual.payload(), next)) return;
    if (switch_payload(tick, next, residual, workspaces...) != Status::ok || residual.shift(shift_) != Status::ok)
      return log_estimate_end(tick, Status::bad_value, next.mass);
    r_judged_ = residual.r();
  }

  // GUIDED's admittance and the return to the task (the pipelines drive it)
  Guidance& guidance() noexcept { return guidance_; }
  // The declared contacts, settable at any tick (declared_contact.hpp)
  DeclaredContacts& declared() noexcept { return declared_; }
  const DeclaredContacts& declared() const noexcept { return declared_; }

  // The localisation of the current or last contact (contact_tracker.hpp)
  const ContactTracker& tracker() const noexcept { return tracker_; }

  EventLog& events() noexcept { return supervisor_.events(); }
  OperationState state() const noexcept { return supervisor_.state(); }
  const Eigen::VectorXd& threshold() const noexcept { return detector_.threshold(); }

 private:
  SafetyFrame(const RobotModel& model, std::shared_ptr<const RobotModel> model_ptr, const SafetyFrameConfig& config,
              double dt);
  void log_payload(std::int64_t tick, const Payload& load) noexcept;
  // the online estimate: its end (true once, next = current + estimate, shift_ = Phi pi), an
  // event for an estimate that ends without a load (bad_value) or is cut short (not_converged)
  bool payload_estimated(std::int64_t tick, const Payload& current, Payload& next) noexcept;
  void log_estimate_end(std::int64_t tick, Status why, double mass) noexcept;
  void cancel_payload_estimate(std::int64_t tick) noexcept;
  // the wrench the residual implies at the tool above a Cartesian collision level
  bool over_tool_level(ConstVec q, ConstVec r) noexcept;

  int n_;
  double dt_;
  InputMonitor monitor_;
  CollisionDetector detector_;
  Supervisor supervisor_;
  ContactClassifier classifier_;
  Classification class_;
  Guidance guidance_;
  DeclaredContacts declared_;
  ContactTracker tracker_;
  Eigen::VectorXd r_low_;       // the contact level's static part [N m]
  bool over_level_ = false;     // a residual above its collision level at the last detect()
  std::optional<ContactIdentifier> tool_;  // the wrench at the tool, when a Cartesian level is set
  DeclaredMatch match_;         // the declared contacts' test at the last detect()
  ResidualPayloadEstimator payload_;  // the online payload estimate
  enum class EstimatePhase : std::uint8_t { off, pending, running, done } estimate_phase_ = EstimatePhase::off;
  double estimate_window_ = 0.0, estimate_elapsed_ = 0.0, mass_max_ = 0.0;
  InertialVector estimate_pi_ = InertialVector::Zero();
  Eigen::VectorXd r_judged_, shift_;
  std::int64_t last_tick_ = 0;  // of the last detect(): when an estimate cut short by a restart is logged
  std::int64_t declared_tick_ = -1;  // when the declared test last changed the class, -1: it did not decide
  ContactClass declared_kind_ = ContactClass::none;
  Eigen::VectorXd tau_max_, rate_step_;
  bool usable_ = false;
  bool class_event_ = false;  // a class decided, its event not yet logged
  bool estimating_ = false;   // (TickReport) judged with a payload estimate at the last sample
};

}  // namespace safereflex
