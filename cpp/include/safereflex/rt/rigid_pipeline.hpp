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
#include "safereflex/detection/collision_detector.hpp"
#include "safereflex/observers/momentum_residual.hpp"
#include "safereflex/supervisor/input_monitor.hpp"
#include "safereflex/supervisor/supervisor.hpp"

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

struct RigidOutput {
  std::int64_t tick = 0;             // index of this tick (0 for the first)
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
  double sigma = 0.0;                // energy signal [W]
  double tau_cmd[kMaxDof] = {};      // torque command for the next period [N m]
  double r[kMaxDof] = {};            // momentum residual [N m]
  double threshold[kMaxDof] = {};    // detection thresholds in force [N m]
};

struct RigidPipelineConfig {
  double dt = 1e-3;                  // period [s]
  Eigen::VectorXd K_I;               // residual gains (N,) [1/s]
  double k_D = 25.0;                 // energy-signal gain [1/s]
  DetectionConfig detection;
  SupervisorConfig supervisor;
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
  Eigen::VectorXd tau_rate_max;      // torque-rate limit [N m/s] (+inf: none)
  InputMonitorConfig input;          // plausibility and timing checks of each tick

  // Defaults: dt 1 ms, K_I = k_D = 25, thresholds 10 % tau_max, r_stop a quarter of the smallest
  // threshold, qd_stop 0.01 rad/s, K_R = 1, D_reflex = K_D (the damped reflex; set 0 for the paper's (18)), braking at tau_max with eps 0.05 rad/s, no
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

  EventLog& events() noexcept { return supervisor_.events(); }
  OperationState state() const noexcept { return supervisor_.state(); }
  std::int64_t ticks() const noexcept { return tick_; }  // ticks done
  int dof() const noexcept { return n_; }
  const RigidPipelineConfig& config() const noexcept { return config_; }
  const RobotModel& model() const noexcept { return *model_; }

 private:
  using Map = Eigen::Map<const Eigen::VectorXd>;
  Status check(const RigidInput& in) const noexcept;
  Status start_observers(Map q, Map qd, Map tau) noexcept;
  Status observe(Map q, Map qd, Map tau, Map qdd_d, Detection& d) noexcept;
  Status command(OperationState state, const RigidInput& in) noexcept;  // tau_ before the limits; not ok: FAULT
  void safe_command(const RigidInput& in) noexcept;                     // tau_ of FAULT, before the limits

  std::shared_ptr<const RobotModel> model_;
  RigidPipelineConfig config_;
  int n_;
  MomentumResidual residual_;
  EnergySignal energy_;
  CollisionDetector detector_;
  Supervisor supervisor_;
  InputMonitor monitor_;
  RigidController controller_;
  Eigen::VectorXd tau_, tau_prime_, g_safe_, q_hold_, zero_, rate_step_;
  Detection last_detection_;
  std::int64_t tick_ = 0, last_good_tick_ = -1;
  bool started_ = false;
  OperationState previous_state_ = OperationState::normal;
};

}  // namespace safereflex
