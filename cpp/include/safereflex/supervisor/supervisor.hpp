// The operation states of the paper's Fig. 1 as one deterministic state machine, with an event
// log of every transition, and the GUIDED state of an intended contact (control/guidance.hpp).
//
//   NORMAL ──collision flag──▶ REFLEX ──‖r‖ ≤ r_stop──▶ DISSIPATION ──all |qd_i| ≤ qd_stop──▶ STOPPED
//     ▲  ▲                       ▲ ▲ │                       │  │                               │
//     │  │                       │ │ └──class intended──┐    │  └──class intended──┐            │
//     │  │                       │ └────flag up and over┼────┘                     ▼            │
//     │  └───contact released─── GUIDED ◀───────────────┴──────────────────────────┘            │
//     │                            └──collision level, impact, class not intended──▶ REFLEX     │
//     │                          └──────────────────────flag up and over─────────────────────────┤
//     └──────────────── resume request, granted only when the flag is down and nothing is over ─┘
//   any state ──bad input──▶ FAULT ──reset request with good input──▶ NORMAL
//
// - REFLEX: the reflex torque (18) pushes the arm away along the residual. A new collision while
//   there (the flag rising again) is logged and keeps the state.
// - DISSIPATION: the kinetic energy is braked away within the torque bounds (Sect. III-D). If
//   the flag is up and a residual is over threshold again (a new or renewed contact), back to
//   REFLEX. The residual generator never stops running, in any state.
// - STOPPED: hold with the brake request raised; a renewed collision goes back to REFLEX. Leaving
//   takes an explicit resume, refused (and logged) while the flag is up or a residual is over:
//   never an automatic restart into the obstacle.
// - GUIDED (with guidance on): the contact that took the arm out of NORMAL was classified
//   intended (contact_classifier.hpp) while the arm was still in REFLEX or DISSIPATION: the arm
//   yields to it with bounded speed (guidance.hpp). Until the class is decided the arm is in
//   REFLEX, so a collision's reaction starts exactly when it did without the classifier. Out of
//   GUIDED: back to REFLEX at once when a residual crosses the collision level, when the contact
//   force jumps as an impact does (Classification::jump), or when the class is no longer
//   intended; to NORMAL (the task, rejoined without a jump) when the contact is over (its
//   episode ended, nothing over threshold). Only the episode that left NORMAL can be guided: once
//   it was a collision, or once it ended, every later contact is handled as in the paper, so the
//   arm never goes back to its task after a collision without a resume.
// - A declared contact (detection/declared_contact.hpp): while the contact is inside a
//   declaration and under the collision level, NORMAL keeps its task (one declared_contact event
//   when the flag rises); the moment it leaves the declaration, NORMAL -> REFLEX as for any contact.
// - FAULT: bad input (a Status other than ok). Leaving takes an explicit reset with good input.
//   A reset request in any other state is refused and logged.
//
// Every change of state, every refused request and every re-detection is an Event. The log is a
// fixed-capacity queue filled by the tick and drained by its owner (pop()); when full, further
// events are counted in dropped(), never overwritten silently.
//
// Real-time: the constructor validates and allocates the log; step(), the log's push() and pop()
// allocate nothing and never throw.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "safereflex/config_error.hpp"
#include "safereflex/detection/collision_detector.hpp"
#include "safereflex/detection/contact_classifier.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

enum class OperationState : std::uint8_t { normal, reflex, dissipation, stopped, fault, guided };
enum class Request : std::uint8_t { none, resume, reset };
enum class EventCause : std::uint8_t {
  collision,       // the collision flag rose (also a re-detection while in REFLEX)
  residual_low,    // ||r|| <= r_stop: reflex done
  motion_stopped,  // every |qd_i| <= qd_stop
  renewed_contact, // flag up and over threshold during DISSIPATION or STOPPED
  resume,          // resume granted
  resume_refused,  // resume asked while the flag was up or a residual over threshold, or not STOPPED
  fault,           // bad input; status says which
  reset,           // reset granted (FAULT -> NORMAL)
  reset_refused,   // reset asked outside FAULT, or with bad input
  classified,      // the contact's class was decided (Event::kind; rt/safety_frame.hpp logs it)
  guided,          // the contact is intended: the arm yields to it (GUIDED)
  collision_level, // GUIDED: a residual crossed the collision level -> REFLEX
  escalated,       // GUIDED: an impact-like jump of the contact force, or the class no longer intended -> REFLEX
  released,        // GUIDED: the intended contact is over -> NORMAL, the task rejoined
  declared_contact,// NORMAL: the flag rose for a contact inside a declaration (detection/declared_contact.hpp): no reaction
  payload,         // the payload switched (a grasp, a tool change; Event::payload_mass), from this tick on; no transition
  payload_estimation, // an online payload estimate began (status ok), ended without a load (bad_value; payload_mass:
                      // the mass it gave), or was cut short by a reset or a switch (not_converged)
};

const char* to_string(OperationState s) noexcept;
const char* to_string(EventCause c) noexcept;

struct Event {
  std::int64_t tick = 0;  // joint-tick count of the sample that caused it
  OperationState from = OperationState::normal, to = OperationState::normal;
  EventCause cause = EventCause::collision;
  Status status = Status::ok;  // the bad input's status for a fault
  int joint = -1;              // joint with the largest |r_j| / r_th,j, or -1
  int isolated_link = -1;      // (15), or -1
  double peak_residual = 0.0;  // largest |r_j| of the collision episode [N m]
  ContactClass kind = ContactClass::none;  // for `classified`: the class decided
  double payload_mass = 0.0;   // for `payload`: the load's mass from this tick on [kg] (0: none)
};

class EventLog {
 public:
  explicit EventLog(std::size_t capacity);  // allocates
  void push(const Event& e) noexcept;       // counts into dropped() when full
  bool pop(Event& e) noexcept;              // oldest first; false when empty
  std::size_t size() const noexcept { return size_; }
  std::size_t capacity() const noexcept { return buffer_.size(); }
  std::uint64_t dropped() const noexcept { return dropped_; }
  void clear() noexcept { head_ = size_ = 0; }

 private:
  std::vector<Event> buffer_;
  std::size_t head_ = 0, size_ = 0;
  std::uint64_t dropped_ = 0;
};

struct SupervisorConfig {
  double r_stop = 0.0;         // [N m] ||r|| at which the reflex ends; > 0 and below every r_low,j
  double qd_stop = 0.01;       // [rad/s] every |qd_i| below it counts as stopped; > 0
  std::size_t event_capacity = 1024;

  // Against the detector's static thresholds (r_stop below all of them, or REFLEX and
  // DISSIPATION could alternate). Throws ConfigError (field "r_stop" ...).
  void validate(const Eigen::VectorXd& r_low, double r_norm_low = std::numeric_limits<double>::infinity()) const;
};

// What the contact's class says, each tick (rt/safety_frame.hpp fills it in).
struct ContactVerdict {
  ContactClass kind = ContactClass::none;  // the classifier's class of the current contact
  bool over_collision_level = false;       // a residual above its collision level (guidance.hpp)
  bool impact = false;                     // the contact force jumped as an impact does
  bool declared = false;                   // the contact is inside a declaration: NORMAL keeps its task
};

class Supervisor {
 public:
  // r_low, r_norm_low: the detector's static thresholds, to check r_stop against (below all of
  // them, or REFLEX and DISSIPATION could alternate). guide: an intended contact is GUIDED (else
  // the paper's machine: every contact a collision). Throws std::invalid_argument.
  Supervisor(const SupervisorConfig& config, const Eigen::VectorXd& r_low,
             double r_norm_low = std::numeric_limits<double>::infinity(), bool guide = false);

  // One sample. input: the status of this tick's input (not ok -> FAULT). d: this sample's
  // detection (ignored when input is not ok). qd_abs_max: max_i |qd_i| [rad/s]. request: what the
  // owner asks for this tick. contact: the class of the contact (GUIDED's entry and exits).
  // Returns the state for this tick.
  OperationState step(std::int64_t tick, Status input, const Detection& d, double qd_abs_max, Request request,
                      const ContactVerdict& contact = {}) noexcept;
  // Back to NORMAL without an event (construction-time state); the log is kept.
  void restart() noexcept { state_ = OperationState::normal, guidable_ = false, last_kind_ = ContactClass::none; }

  OperationState state() const noexcept { return state_; }
  EventLog& events() noexcept { return log_; }
  const SupervisorConfig& config() const noexcept { return config_; }

 private:
  void go(std::int64_t tick, OperationState to, EventCause cause, const Detection& d, Status s = Status::ok) noexcept;

  SupervisorConfig config_;
  bool guide_;
  OperationState state_ = OperationState::normal;
  bool guidable_ = false;                      // the contact that left NORMAL may still be guided
  ContactClass last_kind_ = ContactClass::none;
  EventLog log_;
};

}  // namespace safereflex
