// The elastic-joint arm's per-cycle entry point (paper Sect. IV), at two rates:
//
//   every joint tick (DLR-III: 333 us)     measurement theta, tau_J (and theta_dot if measured)
//                                          -> theta_dot, tau_J_dot (backward differences) -> (25)
//   every divider-th tick (1 ms)           r_EJ (22) -> detection / isolation -> supervisor
//                                          (its output is held between high-level ticks)
//
// Reaction strategies (SPEC §2), all as targets and gain sets of the one law (25):
//   strategy  reacting (REFLEX), after detection                               trajectory
//   0         none: keeps tracking (the states are still logged)                follows
//   1         theta_d frozen where it was, high-gain hold (hold gains)           stopped
//   2         tau_J,d = g_bar(theta), K_P = 0: the arm floats, motor-side damped  stopped
//   3         tau_J,d = K_R r_EJ + g_bar(theta), K_P = 0 (K_R = 0: strategy 2)   stopped
//   4         tau_J,d = g_bar(theta), theta_d_dot = K_R r_EJ integrated          stopped
//   DISSIPATION (||r|| <= r_stop): strategies 2-4 float as strategy 2; strategy 1 keeps holding.
//   STOPPED: hold where the motion stopped with the hold gains, brake requested.
//   GUIDED (strategies 1-4; an intended contact, control/guidance.hpp): tau_J,d = g_bar(theta), the
//           motor reference moved by the bounded admittance on r_EJ, the normal gains; on release,
//           NORMAL rejoins the task along a quintic from where the arm is.
//   NORMAL: feedforward from q_d (ElasticController::feedforward) with the normal gains; or, with
//           reference = motor (the paper's balloon experiment puts its profile on theta_d), the
//           input's q_d, qd_d taken as theta_d, theta_d_dot and tau_J,d = g_bar(theta_d).
//   FAULT: motor torque g_bar(last finite theta) - K_D theta_dot (only with a velocity from this
//          tick's data), brake requested.
//   Strategy 0 never holds, so it never requests the brake outside FAULT.
// Every command is clamped to +-tau_max and rate-limited to tau_rate_max around the previous
// command (not on the first tick: there is none).
//
// Communication delay (the paper saw 4-6 ms): on the DLR-III the joint controllers are local
// and fast while the high level talks to them over a bus. reaction_delay_ticks delays what the
// joint level receives from the high level (the state and r_EJ) by that many joint ticks; the
// joint loop itself (theta, tau_J feedback) is not delayed. FAULT acts at once, never delayed.
//
// Contract of tick(): plain structs in and out, no allocation, no exception, no lock, bounded
// work (per joint tick: one feedforward (3 RNEA), at most max_iterations gravity passes for
// g_bar; per high-level tick one observer pass), bitwise-deterministic. Time is integer joint
// ticks (rt/tick_clock.hpp). Wrong sizes or NaN/Inf, and the implausible inputs of
// supervisor/input_monitor.hpp (repeated sequence number, a lost sample: max_sample_gap must be
// 1 here, since the joint level differentiates over ticks; an encoder jump; tau_J beyond the
// sensor range; overruns in a row), put the supervisor in FAULT in the same tick.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <algorithm>
#include <memory>
#include <vector>

#include "safereflex/common.hpp"
#include "safereflex/control/elastic_control.hpp"
#include "safereflex/control/elastic_gravity.hpp"
#include "safereflex/defaults.hpp"
#include "safereflex/observers/elastic_residual.hpp"
#include "safereflex/rt/safety_frame.hpp"
#include "safereflex/rt/tick_clock.hpp"

namespace safereflex {

inline constexpr int kMaxReactionDelay = 3000;  // 1 s at 3 kHz

struct ElasticInput {
  int n = 0;                          // joints filled in; must equal the model's dof
  double theta[kMaxDof] = {};         // motor positions through the gear [rad]
  double tau_J[kMaxDof] = {};         // joint torques [N m]
  bool has_theta_dot = false;         // theta_dot measured (else differentiated); must stay as it was at
                                      // the first tick (or the last reset): a change is bad input
  double theta_dot[kMaxDof] = {};     // [rad/s]
  double q_d[kMaxDof] = {};           // desired link trajectory: position [rad],
  double qd_d[kMaxDof] = {};          //   velocity [rad/s],
  double qdd_d[kMaxDof] = {};         //   acceleration [rad/s^2],
  double qddd_d[kMaxDof] = {};        //   jerk [rad/s^3] (0 if unknown)
  Request request = Request::none;    // resume (leave STOPPED) or reset (leave FAULT)
  std::int64_t sequence = -1;         // the drives' sample counter (-1: none; see input_monitor.hpp)
  bool deadline_missed = false;       // the previous cycle overran its period (PeriodicRunner)
};

// The shared fields (TickReport: tick = the joint tick, status, state, flags, joint,
// isolated_link, peak, r_norm, tau_cmd = the motor torque, r = r_EJ one differentiator lag old,
// threshold) and the elastic arm's own.
struct ElasticOutput : TickReport {
  bool high_level = false;            // the observer/supervisor ran at this tick
  bool trajectory_stopped = false;    // the reference no longer follows q_d (strategies 1-4 after detection)
  int gravity_iterations = 0;         // g_bar passes at this tick (0 when not needed)
  double theta_d[kMaxDof] = {};       // motor reference used [rad]
  double tau_J_d[kMaxDof] = {};       // desired joint torque used [N m]
};

// What the input's desired sample is: the link trajectory q_d (with feedforward), or the motor
// reference theta_d directly (gravity by g_bar(theta_d)).
enum class ReferenceKind : std::uint8_t { link, motor };

// The shared part (SafetyFrameConfig: K_I = the r_EJ gains, detection, supervisor, tau_rate_max =
// the motor torque-rate limit, input: max_sample_gap must be 1) and the elastic arm's own.
struct ElasticPipelineConfig : SafetyFrameConfig {
  std::int64_t joint_rate_hz = 3000;  // joint-level rate
  int divider = 3;                    // high level every divider-th joint tick
  int differentiator_window = 3;      // r_EJ's centred differentiator
  Strategy strategy = Strategy::reflex_torque;
  ReferenceKind reference = ReferenceKind::link;
  int reaction_delay_ticks = 0;       // high level -> joint level delay [joint ticks], 0..kMaxReactionDelay
  Eigen::VectorXd K_R;                // strategy 3: [-]; strategy 4: [rad/s per N m]
  ElasticGains gains;                 // NORMAL tracking and strategy 4
  ElasticGains hold_gains;            // strategy 1 and STOPPED: high-gain position hold
  ElasticGravityOptions gravity;

  // SafetyFrameConfig::defaults (K_I = 25, thresholds 10 % tau_max, r_stop a quarter of the
  // smallest, no rate limit), strategy as given with
  // the paper's K_R (1.4 for strategy 3, 0.05 for 4, else 0), ElasticGains::defaults, hold gains
  // at 4x the bandwidth. Throws std::invalid_argument (no drive parameters, no torque limits).
  static ElasticPipelineConfig defaults(const RobotModel& model, Strategy strategy = Strategy::reflex_torque);
  void validate(const RobotModel& model) const;
};

class ElasticPipeline {
 public:
  ElasticPipeline(std::shared_ptr<const RobotModel> model, ElasticPipelineConfig config);  // allocates, throws

  void tick(const ElasticInput& in, ElasticOutput& out) noexcept;

  // A contact the task expects (detection/declared_contact.hpp) into slot 0 .. kMaxDeclaredContacts - 1,
  // at any tick: wrong_size (slot or link out of range), not_finite, bad_value, else ok (the slot
  // is unchanged unless ok). Real-time safe.
  Status declare_contact(int slot, const DeclaredContact& contact) noexcept { return frame_.declared().set(slot, contact); }
  void clear_declared_contact(int slot) noexcept { frame_.declared().clear(slot); }
  const DeclaredContact& declared_contact(int slot) const noexcept { return frame_.declared().at(slot); }

  // A payload on the tip link, set between ticks (a grasp, a tool change; Payload{}: none; in the
  // tip link's frame, model/inertial_parameters.hpp): every model term the pipeline uses is then
  // that of model.with_payload(...), in r_EJ (22), the feedforward (25) and g_bar of every
  // strategy and of a motor reference. r_EJ takes the load as on since its last centre sample,
  // (differentiator_window - 1) / 2 joint ticks back (re-based there, ElasticResidual::set_payload:
  // no step from the switch itself; the intervals since are integrated with the load, a transient
  // of about (1 - e^{-K_I h}) x the load's torque per interval), the laws from the next tick on.
  // A running online estimate (estimate_payload) is cut short. Set before the first tick, the outputs are those of a
  // pipeline on model.with_payload(...) bit for bit. It replaces the payload set before and is
  // logged as a `payload` event at the next tick. not_finite / bad_value (Dynamics::set_payload)
  // leave the previous one in force. Real-time safe.
  Status set_payload(const Payload& load) noexcept;
  const Payload& payload() const noexcept { return residual_.payload(); }

  // A load of unknown mass was just taken on (a grasp): for `duration` [s] from the next high-level tick
  // the pipeline estimates it from its own residual (observers/residual_payload.hpp), and what it judges
  // (detection, reactions, the output's r) is the residual of the model with the estimate so far,
  // while that stays within mass_max [kg]; then it adds the estimate to its payload (set_payload,
  // a `payload` event; SafetyFrame::start_payload_estimate). A contact during the window can be
  // absorbed into the estimate as far as a load on the tip explains it: grasp, then move.
  // bad_value for a duration or mass_max not finite and > 0. Real-time safe.
  Status estimate_payload(double duration, double mass_max) noexcept {
    return frame_.start_payload_estimate(clock_.joint_ticks(), duration, mass_max);
  }
  bool estimating_payload() const noexcept { return frame_.estimating_payload(); }

  EventLog& events() noexcept { return frame_.events(); }
  OperationState state() const noexcept { return frame_.state(); }
  const TickClock& clock() const noexcept { return clock_; }
  int dof() const noexcept { return n_; }
  const ElasticPipelineConfig& config() const noexcept { return config_; }

 private:
  using Map = ConstVectorMap;
  Status high_level(const ElasticInput& in, bool restart, Detection& d) noexcept;
  void derivatives(const ElasticInput& in) noexcept;
  Status command(OperationState state, const ElasticInput& in, ElasticOutput& out) noexcept;
  void safe_command(const ElasticInput& in, ElasticOutput& out) noexcept;

  std::shared_ptr<const RobotModel> model_;
  ElasticPipelineConfig config_;
  int n_;
  TickClock clock_;
  SafetyFrame frame_;
  ElasticResidual residual_;
  ElasticController controller_;
  ElasticGravity gravity_, gravity_d_;  // g_bar(theta) for reactions, g_bar(theta_d) for a motor reference
  ElasticTorqueGains normal_, floating_, hold_;
  Detection detection_;                         // held between high-level ticks
  Eigen::VectorXd theta_prev_, tau_J_prev_, theta_dot_, tau_J_dot_;
  std::int64_t accepted_tick_ = -1;                  // joint tick of the last accepted sample
  bool theta_dot_fresh_ = false;                     // theta_dot_ comes from this tick's data
  Eigen::VectorXd tau_J_d_, tau_J_d_dot_, theta_d_, theta_d_dot_, q_bar_, g_bar_, tau_, qd_link_;
  Eigen::VectorXd theta_hold_, r_acting_, tau_prev_;
  Eigen::VectorXd q_task_, qd_task_, qdd_task_, qddd_task_, q_now_;  // the reference NORMAL tracks, where the arm is
  bool has_previous_command_ = false;
  Eigen::MatrixXd r_delay_;                      // ring of the high level's r_EJ, one column per joint tick
  std::vector<OperationState> state_delay_;      // ring of the high level's state
  int delay_head_ = 0;
  std::int64_t last_good_high_tick_ = -1;
  Request pending_ = Request::none;  // a request waiting for the next high-level tick
  bool started_ = false, frozen_ = false;
  OperationState previous_state_ = OperationState::normal;
};

}  // namespace safereflex
