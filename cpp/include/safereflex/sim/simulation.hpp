// Closed-loop simulation of the arm with its pipeline, both kinds (paper Sect. III-V): the
// elastic-joint arm (ElasticPlant) with the ElasticPipeline at the joint rate, sensors in
// between (simulate), and the rigid arm (RigidPlant) with the RigidPipeline once per period
// (simulate_rigid); point contacts on the links in both, evaluated at every RK4 stage, their own
// states (a human arm's) integrated with the arm as one RK4 system (sim/external_load.hpp).
//
// ---- simulate: one joint tick k (t_k = k / joint_rate_hz, integer ticks, no drifting clock) --
//   1. reference   theta_d(t_k), its rate and acceleration from the TrapezoidProfile from
//                  theta_in to theta_fin (cruise_speed, acceleration, t_start), given to the
//                  pipeline as q_d, qd_d, qdd_d (qddd_d = 0). With pipeline.reference = motor
//                  (the paper's balloon experiment, as defaults() sets) this is the motor
//                  reference theta_d itself; with reference = link it is the link trajectory.
//   2. sensors     theta, tau_J of the plant -> quantized, noisy, delayed (sim/sensors.hpp)
//   3. pipeline    ElasticPipeline::tick -> tau_cmd (r_EJ, detection, supervisor every
//                  divider-th tick); its events are drained into the trace
//   4. record      every record_every-th tick: the plant state at t_k, this tick's output, and
//                  every contact evaluated at the plant state at t_k
//   5. plant       ElasticPlant::step(1 / joint_rate_hz, clamp(tau_cmd, +-tau_max)) by
//                  `substeps` RK4 sub-steps (0: ElasticPlant::substeps_for, lwr3: 8 at 3 kHz),
//                  tau_K(t, q, qd, y) = sum_i J_v,i^T F_i from the contacts at every RK4 stage.
//
// Payloads: after step 3 of the first tick k at or after each PayloadSwitch's t (to half a tick),
// the plant carries its load from t_k on (a grasp, a put-down, a tool change: step 5 with it) and,
// when the switch is announced, the pipeline is told at once (set_payload: its observers take the
// load as on since the sample of tick k, its laws from tick k + 1's command on), as a robot's
// program would when the gripper has closed. An unannounced one is a load the pipeline does not
// know of (its residual shows the load's weight and inertia), unless its estimate_window is set:
// then the pipeline estimates the load online (estimate_payload) from that tick. A switch at t = 0
// is in force before the first tick, the initial state included.
//
// Initial state, at rest: for reference = motor the plant starts where the motor sits at
// theta_in with the links static, q = q_bar(theta_in) (ElasticGravity: K (theta_in - q_bar) =
// g(q_bar)), then set_static(q_bar), so theta = theta_in to 1e-12 relative and tau_J = g(q_bar);
// for reference = link, set_static(theta_in) (q = theta_in). Nothing moves before t_start when
// no contact touches.
//
// ---- simulate_rigid: one control tick k (t_k = k dt, dt = pipeline.dt) -----------------------
//   1. reference   q_d(t_k), qd_d, qdd_d from the TrapezoidProfile from q_in to q_fin
//   2. sensors     q_meas = q + sigma_q w, qd_meas = qd + sigma_qd w, w ~ N(0, 1) per joint and
//                  tick from GaussianNoise(seed) (sim/sensors.hpp): position noise of every
//                  joint first, then velocity noise, each drawn only if some sigma is > 0
//   3. pipeline    RigidPipeline::tick(q_meas, qd_meas, tau_applied = the previous command, the
//                  reference) -> tau_cmd; its events are drained into the trace
//   4. record      every record_every-th tick, as in simulate
//   5. plant       RigidPlant::step(dt, tau_cmd) by `substeps` RK4 sub-steps (0: 8), with the
//                  contacts' tau_K and the unmodelled friction -tau_f(qd) of `friction`
//                  (dynamics/friction.hpp; the pipeline's model does not know it) at every stage.
// Initial state: at rest at q_in, tau_applied of the first tick g(q_in) of the pipeline's model.
//
// ---- the trace -------------------------------------------------------------------------------
// Both return a SimulationTrace with the same fields for the shared quantities (t, tick, q, qd,
// q_d, tau_cmd, r, threshold, tau_K, state, collision, isolated_link, contacts, events, ...);
// the elastic-only ones (theta, theta_dot, tau_J, theta_d, tau_J_d) are 0 x N in a rigid trace
// (elastic = false). Samples: ticks k = 0, record_every, ... below duration / period.
//
// Deterministic: the same model and config give a bitwise-identical trace (the noise is seeded,
// the order of operations fixed, no wall clock is read). Not real-time code: it allocates the
// trace up front and throws.
//
// Cost (lwr3, 3 kHz joint rate, 8 RK4 sub-steps = 32 forward-dynamics calls per tick, Release,
// one core; printed by tests/cpp/test_simulation.cpp): about 0.19 s wall per simulated second
// without contacts, 0.25 with a balloon, 0.27-0.32 with a human arm (and a push). A contact
// apart costs one point-position pass per RK4 stage; touching, one more for its Jacobian.
// The rigid loop (1 kHz, 8 sub-steps: 32 forward-dynamics calls per tick, a third of the elastic
// loop's per simulated second) costs about a third of it (test_simulation.cpp prints both).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "safereflex/progress.hpp"
#include "safereflex/rt/elastic_pipeline.hpp"
#include "safereflex/rt/rigid_pipeline.hpp"
#include "safereflex/sim/contact.hpp"
#include "safereflex/sim/sensors.hpp"
#include "safereflex/supervisor/supervisor.hpp"

namespace safereflex {

// A load the arm picks up, puts down or changes during a run (see the header comment).
struct PayloadSwitch {
  double t = 0.0;          // when [s], >= 0, in time order across the list
  Payload load;            // on the tip link from then on (model/inertial_parameters.hpp; Payload{}: none)
  bool announced = true;   // the pipeline's set_payload too, in the same tick; false: the plant only
  // > 0 and not announced: the pipeline is told that a load of unknown mass came, and estimates it
  // online over this window [s] (estimate_payload(estimate_window, mass_max)), in the same tick
  double estimate_window = 0.0;
  double mass_max = 10.0;  // [kg] the estimate's bound (estimate_payload)
};

struct SimulationConfig {
  ElasticPipelineConfig pipeline;  // observer, detection, supervisor, strategy, gains
  // the reference: a TrapezoidProfile (trajectory/trapezoid.hpp)
  Eigen::VectorXd theta_in, theta_fin;  // (N,) start and end [rad]
  double cruise_speed = 0.0;            // of the longest-path joint [rad/s], > 0
  double acceleration = 10.0;           // [rad/s^2], > 0
  double t_start = 0.1;                 // when the motion begins [s], >= 0
  SensorConfig sensors;
  std::vector<ContactSpec> contacts;
  std::vector<PayloadSwitch> payloads;  // loads on the tip link over the run (none: the model's own)
  double duration = 3.0;                // simulated time [s], > 0
  int record_every = 1;                 // record every k-th joint tick, >= 1
  int substeps = 0;                     // RK4 sub-steps per joint tick; 0: ElasticPlant::substeps_for

  // The paper's balloon motion (SPEC §3): theta_in = [60 31 -78 23 158 -15 -15] deg ->
  // theta_fin = [60 65 -78 53 158 -15 -15] deg at 10 deg/s, acceleration 10 rad/s^2 (ours; the
  // paper does not give it), t_start 0.1 s, 3 s; ElasticPipelineConfig::defaults(model,
  // strategy) with reference = motor; ideal sensors, no contact. Needs a 7-joint model.
  static SimulationConfig defaults(const RobotModel& model, Strategy strategy = Strategy::reflex_torque);
  // Throws ConfigError with the field path (e.g. "cruise_speed", "contacts[0].radius", "payloads[1].t",
  // "sensors.torque_noise" with index 2, the pipeline's fields under "pipeline.").
  void validate(const RobotModel& model) const;
};

struct RigidSimulationConfig {
  RigidPipelineConfig pipeline;         // observers, detection, supervisor, control laws; dt the period
  // the reference: a TrapezoidProfile (trajectory/trapezoid.hpp), the link trajectory
  Eigen::VectorXd q_in, q_fin;          // (N,) start and end [rad]
  double cruise_speed = 0.0;            // of the longest-path joint [rad/s], > 0
  double acceleration = 10.0;           // [rad/s^2], > 0
  double t_start = 0.1;                 // when the motion begins [s], >= 0
  // the measurements: q + sigma_q w, qd + sigma_qd w (step 2 above)
  Eigen::VectorXd position_noise;       // (N,) sigma_q [rad], >= 0; empty: none
  Eigen::VectorXd velocity_noise;       // (N,) sigma_qd [rad/s], >= 0; empty: none
  std::uint64_t seed = 1;               // of the noise
  // unmodelled plant friction tau_f = viscous qd + coulomb tanh(qd / velocity_scale) (each (N,);
  // viscous, coulomb >= 0, velocity_scale > 0; all empty: none), on top of the plant model's own
  FrictionParameters friction;
  std::vector<ContactSpec> contacts;
  std::vector<PayloadSwitch> payloads;  // loads on the tip link over the run (none: the model's own)
  double duration = 3.0;                // simulated time [s], > 0
  int record_every = 1;                 // record every k-th tick, >= 1
  int substeps = 0;                     // RK4 sub-steps per period; 0: 8

  // The paper's balloon motion as a link trajectory (SimulationConfig::defaults' profile: q_in
  // = theta_in, q_fin = theta_fin, 10 deg/s, 10 rad/s^2, from 0.1 s, 3 s) with
  // RigidPipelineConfig::defaults(model); no noise, no friction, no contact. Needs 7 joints.
  static RigidSimulationConfig defaults(const RobotModel& model);
  // Throws std::invalid_argument naming the field (e.g. "q_in[2]", "position_noise[1]", "payloads[0].load",
  // "friction.velocity_scale[0]", "contacts[0].radius", or the pipeline's own field).
  void validate(const RobotModel& model) const;
};

// One contact over the recorded samples (S of them).
struct ContactTrace {
  std::string label;
  ContactKind kind = ContactKind::balloon;
  RowMatrix force;                     // S x 3 world force on the probe [N]
  RowMatrix probe;                     // S x 3 probe centre, world [m]
  RowMatrix other;                     // S x 3 balloon centre / human arm centre / push point [m]
  Eigen::VectorXd penetration;         // S delta [m] (< 0: the gap)
  std::vector<std::uint8_t> touching;  // S, 1 while in contact (push: while the force is on)
  RowMatrix tau_K;                     // S x N this contact's J_v^T F [N m]
};

struct SimulationTrace {
  bool elastic = true;        // simulate (true) or simulate_rigid (false)
  int n = 0;                  // joints
  double joint_dt = 0.0;      // the tick's period [s] (elastic: the joint tick; rigid: dt)
  int record_every = 1;
  int substeps = 0;           // RK4 sub-steps used per tick
  // the shared quantities, S samples
  std::vector<std::int64_t> tick;       // S tick index of each sample
  Eigen::VectorXd t;                    // S [s] = tick * joint_dt
  RowMatrix q, qd;                      // S x N link position [rad], velocity [rad/s] (true)
  RowMatrix q_d;                        // S x N the reference sample given to the pipeline (rigid and
                                        //   elastic reference = link: link position [rad]; elastic
                                        //   reference = motor: the motor reference theta_d(t) [rad])
  RowMatrix tau_cmd;                    // S x N torque commanded at t, held to t + dt [N m]
  RowMatrix r;                          // S x N the residual as the pipeline output it (rigid r, elastic r_EJ) [N m]
  RowMatrix threshold;                  // S x N the detection thresholds it used [N m]
  RowMatrix tau_K;                      // S x N sum of the contacts' joint torques [N m]
  std::vector<OperationState> state;    // S
  std::vector<std::uint8_t> collision;  // S collision flag
  std::vector<int> isolated_link;       // S (15) colliding link of the episode, or -1
  // the pipeline's contact estimate (localization on; rt/safety_frame.hpp ContactReport)
  std::vector<int> contact_link;        // S body of the current or last estimate, -1: none
  RowMatrix contact_point;              // S x 3 its point, world [m] (NaN: none)
  RowMatrix contact_force;              // S x 3 its force on the arm, world [N] (NaN: none)
  std::vector<ContactTrace> contacts;   // one per config contact, same order
  std::vector<Event> events;            // the supervisor's event log, oldest first
  std::uint64_t events_dropped = 0;
  // elastic only (0 x N in a rigid trace)
  RowMatrix theta, theta_dot;           // S x N motor position [rad], velocity [rad/s] (true)
  RowMatrix tau_J;                      // S x N joint torque K (theta - q) [N m] (true)
  RowMatrix theta_d;                    // S x N motor reference the pipeline used [rad]
  RowMatrix tau_J_d;                    // S x N desired joint torque it used [N m]
  int samples() const { return static_cast<int>(t.size()); }
};

// Run the configured simulation (see the header comment). Throws std::invalid_argument for a
// bad model or config (naming the field), std::runtime_error if the plant's state diverges.
// plant_model (optional): the arm the plant, sensors and contacts simulate, when it differs from
// the model the pipeline uses (model error: other masses, a payload); same joints, with drive
// parameters. Null: the plant is `model`. progress (optional): counts the joint ticks
// (safereflex/progress.hpp: total set before the first, done after each).
SimulationTrace simulate(std::shared_ptr<const RobotModel> model, const SimulationConfig& config,
                         std::shared_ptr<const RobotModel> plant_model = nullptr,
                         SimulationProgress* progress = nullptr);

// Run the rigid closed loop (see the header comment). Same errors; plant_model (optional): the
// arm the plant and contacts simulate (same joints; other masses, a payload); null: `model`.
// progress (optional): as simulate's.
SimulationTrace simulate_rigid(std::shared_ptr<const RobotModel> model, const RigidSimulationConfig& config,
                               std::shared_ptr<const RobotModel> plant_model = nullptr,
                               SimulationProgress* progress = nullptr);

}  // namespace safereflex
