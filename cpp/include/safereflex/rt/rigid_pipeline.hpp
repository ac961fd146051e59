// The rigid arm's per-cycle entry point: one call per control period that runs the whole chain
// of the paper's Sect. III,
//
//   measurement ─▶ {p, C^T qd, g, T, U} ─▶ observers r (13), sigma (11) ─▶ detection/isolation
//     ─▶ supervisor (Fig. 1) ─▶ control law of the state ─▶ torque command, saturated
//
//   state        command tau (all with gravity compensation g(q), (16))      brake
//   NORMAL       g + PD with feedforward (17) on the desired sample          no
//   REFLEX       g + K_R r (18) - D_reflex qd (default D_reflex = K_D; 0: the paper's law)   no
//   DISSIPATION  g + braking within the torque bounds (Sect. III-D)          no
//   STOPPED      g + hold at the position where motion stopped               yes
//   GUIDED       g + PD (17) on the admittance reference (control/guidance.hpp)  no
//                (an intended contact: the arm yields with bounded speed; on release, NORMAL
//                rejoins the task along a quintic from where the arm is)
//   FAULT        g(last good q) - D_fault qd (qd if finite)                  yes
// and every command is clamped to +-tau_max and rate-limited to tau_rate_max around
// tau_applied (the torque the drives executed last).
//
// Contract of tick(): plain structs in and out (no pointers, no ownership), no allocation, no
// exception, no lock, a bounded amount of work (one observer pass; then one RNEA and one gravity
// pass in NORMAL, one CRBA and an N x N Cholesky in DISSIPATION; O(N) logic), and bitwise-deterministic: the output depends only on the configuration and the
// sequence of inputs. Time is the integer tick count times dt; nothing reads a clock.
// The first tick starts the observers at its measurement (r = 0). Inputs of the wrong size or
// with NaN/Inf, and the implausible ones of supervisor/input_monitor.hpp (a repeated sequence
// number, too many lost samples, an encoder jump, too many overruns in a row) put the supervisor
// in FAULT in the same tick, with the safe command above; the observers skip the bad sample and
// carry on over the longer interval at the next good one (by sequence number when given).
//
// tau_applied is the torque that acted over the previous period: the last command as the drives
// executed it (the observers treat it as held over the period, TorqueMode::held).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>

#include "safereflex/common.hpp"
#include "safereflex/control/rigid_control.hpp"
#include "safereflex/observers/momentum_residual.hpp"
#include "safereflex/rt/safety_frame.hpp"

namespace safereflex {

struct RigidInput {
  int n = 0;                         // joints filled in; must equal the model's dof
  double q[kMaxDof] = {};            // measured positions [rad]
  double qd[kMaxDof] = {};           // measured velocities [rad/s]
  double tau_applied[kMaxDof] = {};  // torque applied over the previous period [N m]
  double q_d[kMaxDof] = {};          // desired trajectory sample: position [rad],
  double qd_d[kMaxDof] = {};         //   velocity [rad/s],
  double qdd_d[kMaxDof] = {};        //   acceleration [rad/s^2]
  Request request = Request::none;   // resume (leave STOPPED) or reset (leave FAULT)
  std::int64_t sequence = -1;        // the drives' sample counter (-1: none; see input_monitor.hpp)
  bool deadline_missed = false;      // the previous cycle overran its period (PeriodicRunner)
};

// The shared fields (TickReport: tick, status, state, flags, joint, isolated_link, peak, r_norm,
// tau_cmd, r = the momentum residual, threshold) and the energy signal.
struct RigidOutput : TickReport {
  double sigma = 0.0;                // energy signal [W]
};

// The shared part (SafetyFrameConfig: K_I, detection, supervisor, tau_rate_max, input) and the
// rigid arm's own.
struct RigidPipelineConfig : SafetyFrameConfig {
  double dt = 1e-3;                  // period [s]
  double k_D = 25.0;                 // energy-signal gain [1/s]
  Eigen::VectorXd K_P, K_D;          // (17) [N m/rad], [N m s/rad]
  Eigen::VectorXd K_R;               // (18) reflex gains [-]
  Eigen::VectorXd D_reflex;          // damping added to (18) [N m s/rad]; default K_D; 0: the paper's law.
                                     // (18) alone lets a light joint the contact does not load whip
                                     // past its speed limit while the arm yields (lwr3: 58 rad/s
                                     // under (18) alone, 3.3 rad/s with D_reflex = K_D)
  Eigen::VectorXd tau_dissipation;   // braking bound, <= tau_max (III-D) [N m]
  Eigen::VectorXd eps_dissipation;   // linear zone of the braking law [rad/s]
  Eigen::VectorXd K_P_hold, K_D_hold;  // hold in STOPPED [N m/rad], [N m s/rad]
  Eigen::VectorXd D_fault;           // damping in FAULT [N m s/rad]

  // Defaults: SafetyFrameConfig::defaults (K_I = 25, thresholds 10 % tau_max, r_stop a quarter of
  // the smallest threshold, qd_stop 0.01 rad/s), dt 1 ms, k_D = 25, K_R = 1, D_reflex = K_D (the damped reflex; set 0 for the paper's (18)), braking at tau_max with eps 0.05 rad/s, no
  // torque-rate limit, the InputMonitorConfig defaults, PD gains
  // from the joint inertia at the middle of the limits (omega 30 rad/s, critically damped; hold
  // the same). The PD gains are a starting point only: at mid-range (the lwr3 stretched upward)
  // joint 1 sees almost no inertia, so a bent arm gets a soft base joint; set K_P and K_D for
  // the postures you use. Throws when a joint has no finite torque limit.
  static RigidPipelineConfig defaults(const RobotModel& model);
  // Throws std::invalid_argument naming the field, the joint and the value.
  void validate(const RobotModel& model) const;
};

class RigidPipeline {
 public:
  // Validates the configuration and allocates every workspace (not real-time).
  RigidPipeline(std::shared_ptr<const RobotModel> model, RigidPipelineConfig config);

  // One control period (real-time safe, see the contract above).
  void tick(const RigidInput& in, RigidOutput& out) noexcept;

  // A contact the task expects (detection/declared_contact.hpp) into slot 0 .. kMaxDeclaredContacts - 1,
  // at any tick: wrong_size (slot or link out of range), not_finite, bad_value, else ok (the slot
  // is unchanged unless ok). Real-time safe.
  Status declare_contact(int slot, const DeclaredContact& contact) noexcept { return frame_.declared().set(slot, contact); }
  void clear_declared_contact(int slot) noexcept { frame_.declared().clear(slot); }
  const DeclaredContact& declared_contact(int slot) const noexcept { return frame_.declared().at(slot); }

  // A payload on the tip link, set between ticks (a grasp, a tool change; Payload{}: none; in the
  // tip link's frame, model/inertial_parameters.hpp): every model term the pipeline uses is then
  // that of model.with_payload(...), in the observers (the residual the
  // thresholds judge, sigma) and in every state's law (g, the feedforward of (17), the braking law's M). The observers take the load as on since the last tick's sample (re-based
  // there, MomentumResidual::set_payload: the switch itself puts no step into the residual), the
  // laws from the next tick's command on; a running online estimate (estimate_payload) is cut
  // short. Set before the first tick, the outputs are those of a
  // pipeline on model.with_payload(...) bit for bit. It replaces the payload set before and is
  // logged as a `payload` event at the next tick. not_finite / bad_value (Dynamics::set_payload)
  // leave the previous one in force. Real-time safe.
  Status set_payload(const Payload& load) noexcept;
  const Payload& payload() const noexcept { return residual_.payload(); }

  // A load of unknown mass was just taken on (a grasp): for `duration` [s] from the next tick the
  // pipeline estimates it from its own residual (observers/residual_payload.hpp), and what it judges
  // (detection, reactions, the output's r) is the residual of the model with the estimate so far,
  // while that stays within mass_max [kg]; then it adds the estimate to its payload (set_payload,
  // a `payload` event; SafetyFrame::start_payload_estimate). A contact during the window can be
  // absorbed into the estimate as far as a load on the tip explains it: grasp, then move.
  // bad_value for a duration or mass_max not finite and > 0. Real-time safe.
  Status estimate_payload(double duration, double mass_max) noexcept {
    return frame_.start_payload_estimate(tick_, duration, mass_max);
  }
  bool estimating_payload() const noexcept { return frame_.estimating_payload(); }

  EventLog& events() noexcept { return frame_.events(); }
  OperationState state() const noexcept { return frame_.state(); }
  std::int64_t ticks() const noexcept { return tick_; }  // ticks done
  int dof() const noexcept { return n_; }
  const RigidPipelineConfig& config() const noexcept { return config_; }
  const RobotModel& model() const noexcept { return *model_; }

 private:
  using Map = ConstVectorMap;
  Status start_observers(Map q, Map qd, Map tau) noexcept;
  Status observe(Map q, Map qd, Map tau, Map qdd_d, Detection& d) noexcept;
  Status command(OperationState state, const RigidInput& in) noexcept;  // tau_ before the limits; not ok: FAULT
  void safe_command(const RigidInput& in) noexcept;                     // tau_ of FAULT, before the limits

  std::shared_ptr<const RobotModel> model_;
  RigidPipelineConfig config_;
  int n_;
  SafetyFrame frame_;
  MomentumResidual residual_;
  EnergySignal energy_;
  RigidController controller_;
  Eigen::VectorXd tau_, tau_prime_, g_safe_, q_hold_;
  Eigen::VectorXd q_d_, qd_d_, qdd_d_;  // the reference NORMAL tracks (the task's, or on its way back to it)
  std::int64_t tick_ = 0, last_good_tick_ = -1;
  bool started_ = false;
  OperationState previous_state_ = OperationState::normal;
};

}  // namespace safereflex
