#include "safereflex/sim/simulation.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"
#include "safereflex/control/elastic_gravity.hpp"
#include "safereflex/dynamics/friction.hpp"
#include "safereflex/sim/elastic_plant.hpp"
#include "safereflex/sim/rigid_plant.hpp"
#include "safereflex/trajectory/trapezoid.hpp"

namespace safereflex {
namespace {

constexpr double deg = 3.14159265358979323846 / 180.0;

Eigen::VectorXd degrees(const std::array<double, 7>& v) {
  Eigen::VectorXd x(static_cast<Eigen::Index>(v.size()));
  int i = 0;
  for (double d : v) x[i++] = d * deg;
  return x;
}

void check_reference(const char* field, const Eigen::VectorXd& v, int n) {
  if (v.size() != n)
    throw ConfigError(field, std::string(field) + ": expected " + std::to_string(n) + " values (one per joint), got " +
                                 std::to_string(v.size()));
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i]))
      throw ConfigError(field, i, std::string(field) + "[" + std::to_string(i) + "] = " + detail::number(v[i]) +
                                     ": expected finite [rad]");
}

// Write a (N,) vector into row s of a samples x N matrix.
template <class V>
void put(RowMatrix& m, int s, const V& v) {
  m.row(s) = v.transpose();
}

// What both loops' configurations share: the profile, the run and the contacts.
void check_profile(const char* in, const char* fin, const Eigen::VectorXd& q_in, const Eigen::VectorXd& q_fin,
                   double cruise_speed, double acceleration, double t_start, int n) {
  using detail::Bound;
  check_reference(in, q_in, n);
  check_reference(fin, q_fin, n);
  detail::check_scalar("cruise_speed", cruise_speed, Bound::positive, "[rad/s]");
  detail::check_scalar("acceleration", acceleration, Bound::positive, "[rad/s^2]");
  detail::check_scalar("t_start", t_start, Bound::nonnegative, "[s]");
}

void check_payloads(const std::vector<PayloadSwitch>& payloads, const RobotModel& model) {
  for (std::size_t i = 0; i < payloads.size(); ++i) {
    const std::string at = "payloads[" + std::to_string(i) + "]";
    const PayloadSwitch& p = payloads[i];
    if (!std::isfinite(p.t) || p.t < 0.0)
      throw ConfigError(at + ".t", at + ".t = " + detail::number(p.t) + ": expected finite and >= 0 [s]");
    if (i > 0 && p.t < payloads[i - 1].t)
      throw ConfigError(at + ".t", at + ".t = " + detail::number(p.t) + " s: expected >= payloads[" +
                                       std::to_string(i - 1) + "].t = " + detail::number(payloads[i - 1].t) + " s (in time order)");
    if (!std::isfinite(p.estimate_window) || p.estimate_window < 0.0)
      throw ConfigError(at + ".estimate_window", at + ".estimate_window = " + detail::number(p.estimate_window) +
                                                     ": expected finite and >= 0 [s] (0: no estimate)");
    if (p.estimate_window > 0.0 && p.announced)
      throw ConfigError(at + ".estimate_window", at + ".estimate_window = " + detail::number(p.estimate_window) +
                                                     " s with announced = true: a load the pipeline is told of needs no estimate");
    if (!(std::isfinite(p.mass_max) && p.mass_max > 0.0))
      throw ConfigError(at + ".mass_max", at + ".mass_max = " + detail::number(p.mass_max) + ": expected finite and > 0 [kg]");
    try {
      (void)model.with_payload(p.load.mass, p.load.com, p.load.I_com);  // its checks and their message
    } catch (const std::invalid_argument& e) {
      throw ConfigError(at + ".load", at + ".load: " + e.what());
    }
  }
}

// The payload switches due at tick time t (to half a tick dt), from index `next` on: the plant
// carries each load from t on, the pipeline is told when announced (validated: both accept it).
template <class Plant, class Pipeline>
void switch_payloads(const std::vector<PayloadSwitch>& payloads, std::size_t& next, double t, double dt, Plant& plant,
                     Pipeline& pipe) {
  for (; next < payloads.size() && payloads[next].t <= t + 0.5 * dt; ++next) {
    const PayloadSwitch& p = payloads[next];
    if (plant.dynamics().set_payload(p.load) != Status::ok || (p.announced && pipe.set_payload(p.load) != Status::ok) ||
        (p.estimate_window > 0.0 && pipe.estimate_payload(p.estimate_window, p.mass_max) != Status::ok))
      throw std::invalid_argument("payloads[" + std::to_string(next) + "].load: refused");
  }
}

void check_run(double duration, double rate_hz, int record_every, int substeps, const std::vector<ContactSpec>& contacts,
               const RobotModel& model) {
  detail::check_scalar("duration", duration, detail::Bound::positive, "[s]");
  if (duration * rate_hz > 1e9)
    throw ConfigError("duration", "duration = " + detail::number(duration) + " s: more than 1e9 ticks");
  if (record_every < 1)
    throw ConfigError("record_every", "record_every = " + std::to_string(record_every) + ": expected >= 1");
  if (substeps < 0 || substeps > 100000)
    throw ConfigError("substeps", "substeps = " + std::to_string(substeps) + ": expected 0 (automatic) .. 1e5");
  for (std::size_t i = 0; i < contacts.size(); ++i) contacts[i].validate(model, "contacts[" + std::to_string(i) + "]");
}

// The paper's balloon motion (start, end, slow cruise speed) into a config's profile fields.
template <class Config>
void balloon_motion(const RobotModel& model, const char* who, Config& c, Eigen::VectorXd& in, Eigen::VectorXd& fin) {
  if (model.dof() != 7)
    throw std::invalid_argument(std::string(who) + "::defaults: the paper's balloon motion is for 7 joints; model '" +
                                model.name() + "' has " + std::to_string(model.dof()));
  in = degrees(defaults::kBalloonThetaInDeg);
  fin = degrees(defaults::kBalloonThetaFinDeg);
  c.cruise_speed = defaults::kBalloonSlowSpeedDeg * deg;
}

}  // namespace

SimulationConfig SimulationConfig::defaults(const RobotModel& model, Strategy strategy) {
  SimulationConfig c;
  balloon_motion(model, "SimulationConfig", c, c.theta_in, c.theta_fin);
  c.pipeline = ElasticPipelineConfig::defaults(model, strategy);
  c.pipeline.reference = ReferenceKind::motor;
  return c;
}

void SimulationConfig::validate(const RobotModel& model) const {
  if (!model.has_drive())
    throw std::invalid_argument("simulate: model '" + model.name() + "' has no drive parameters (B, K, D): load a drive file");
  detail::nested("pipeline", [&] { pipeline.validate(model); });
  check_profile("theta_in", "theta_fin", theta_in, theta_fin, cruise_speed, acceleration, t_start, model.dof());
  check_run(duration, static_cast<double>(pipeline.joint_rate_hz), record_every, substeps, contacts, model);
  check_payloads(payloads, model);
  sensors.validate(model);
}

RigidSimulationConfig RigidSimulationConfig::defaults(const RobotModel& model) {
  RigidSimulationConfig c;  // acceleration, t_start and duration: the same defaults as SimulationConfig's
  balloon_motion(model, "RigidSimulationConfig", c, c.q_in, c.q_fin);
  c.pipeline = RigidPipelineConfig::defaults(model);
  return c;
}

void RigidSimulationConfig::validate(const RobotModel& model) const {
  using detail::Bound;
  const int n = model.dof();
  detail::nested("pipeline", [&] { pipeline.validate(model); });
  check_profile("q_in", "q_fin", q_in, q_fin, cruise_speed, acceleration, t_start, n);
  detail::check_optional_vector("position_noise", position_noise, n, Bound::nonnegative, "[rad]");
  detail::check_optional_vector("velocity_noise", velocity_noise, n, Bound::nonnegative, "[rad/s]");
  detail::check_optional_vector("friction.viscous", friction.viscous, n, Bound::nonnegative, "[N m s/rad]");
  detail::check_optional_vector("friction.coulomb", friction.coulomb, n, Bound::nonnegative, "[N m]");
  detail::check_optional_vector("friction.velocity_scale", friction.velocity_scale, n, Bound::positive, "[rad/s]");
  if (friction.coulomb.size() && !friction.velocity_scale.size())
    throw ConfigError("friction.velocity_scale", "friction.velocity_scale: expected " + std::to_string(n) +
                                                     " values > 0 [rad/s] with friction.coulomb, got none");
  check_run(duration, 1.0 / pipeline.dt, record_every, substeps, contacts, model);
  check_payloads(payloads, model);
}

namespace {

// The trace, sized for `samples` samples of n joints and the given contacts (the elastic-only
// fields only for an elastic trace).
SimulationTrace allocate(const std::vector<ContactSpec>& contacts, bool elastic, int n, int samples, double dt,
                         int record_every, int substeps) {
  SimulationTrace tr;
  tr.elastic = elastic;
  tr.n = n;
  tr.joint_dt = dt;
  tr.record_every = record_every;
  tr.substeps = substeps;
  tr.tick.assign(samples, 0);
  tr.t.setZero(samples);
  for (RowMatrix* m : {&tr.q, &tr.qd, &tr.q_d, &tr.tau_cmd, &tr.r, &tr.threshold, &tr.tau_K}) m->setZero(samples, n);
  for (RowMatrix* m : {&tr.theta, &tr.theta_dot, &tr.tau_J, &tr.theta_d, &tr.tau_J_d}) m->setZero(elastic ? samples : 0, n);
  tr.state.assign(samples, OperationState::normal);
  tr.collision.assign(samples, 0);
  tr.isolated_link.assign(samples, -1);
  tr.contact_link.assign(samples, -1);
  tr.contact_point.setConstant(samples, 3, std::numeric_limits<double>::quiet_NaN());
  tr.contact_force.setConstant(samples, 3, std::numeric_limits<double>::quiet_NaN());
  for (const ContactSpec& s : contacts) {
    ContactTrace ct;
    ct.label = s.label;
    ct.kind = s.kind;
    ct.force.setZero(samples, 3);
    ct.probe.setZero(samples, 3);
    ct.other.setZero(samples, 3);
    ct.penetration.setZero(samples);
    ct.touching.assign(samples, 0);
    ct.tau_K.setZero(samples, n);
    tr.contacts.push_back(std::move(ct));
  }
  return tr;
}

// The pipeline's output fields both kinds share (RigidOutput, ElasticOutput).
template <class Output>
void record_output(SimulationTrace& tr, int s, const Output& out) {
  const int n = tr.n;
  put(tr.tau_cmd, s, Eigen::Map<const Eigen::VectorXd>(out.tau_cmd, n));
  put(tr.r, s, Eigen::Map<const Eigen::VectorXd>(out.r, n));
  put(tr.threshold, s, Eigen::Map<const Eigen::VectorXd>(out.threshold, n));
  tr.state[s] = out.state;
  tr.collision[s] = out.collision ? 1 : 0;
  tr.isolated_link[s] = out.isolated_link;
  if (out.contact.found) {
    tr.contact_link[s] = out.contact.link;
    put(tr.contact_point, s, Eigen::Map<const Eigen::Vector3d>(out.contact.point_world));
    put(tr.contact_force, s, Eigen::Map<const Eigen::Vector3d>(out.contact.force));
  }
}

// Sample s at tick k: time, the true link state, the reference, and every contact at the plant's
// state (q, qd, contact states y) at t_k.
void record_plant(SimulationTrace& tr, int s, std::int64_t k, double t, double t_plant, const Eigen::VectorXd& q,
                  const Eigen::VectorXd& qd, const Eigen::VectorXd& y, const Eigen::Ref<const Eigen::VectorXd>& q_d,
                  ContactSet& contacts, Eigen::VectorXd& tau_K) {
  if (contacts.evaluate(t_plant, q, qd, y, tau_K) != Status::ok)
    throw std::runtime_error("simulate: contacts could not be evaluated at t = " + detail::number(t) + " s");
  tr.tick[s] = k;
  tr.t[s] = t;
  put(tr.q, s, q);
  put(tr.qd, s, qd);
  put(tr.q_d, s, q_d);
  put(tr.tau_K, s, tau_K);
  for (int i = 0; i < contacts.size(); ++i) {
    const ContactReading& c = contacts.reading(i);
    ContactTrace& ct = tr.contacts[i];
    put(ct.force, s, c.force);
    put(ct.probe, s, c.probe);
    put(ct.other, s, c.other);
    ct.penetration[s] = c.penetration;
    ct.touching[s] = c.touching ? 1 : 0;
    put(ct.tau_K, s, contacts.tau_K(i));
  }
}

std::shared_ptr<const RobotModel> checked_plant_model(std::shared_ptr<const RobotModel> model,
                                                      std::shared_ptr<const RobotModel> plant_model) {
  if (!plant_model) return model;
  if (plant_model->dof() != model->dof())
    throw std::invalid_argument("plant_model '" + plant_model->name() + "' has " + std::to_string(plant_model->dof()) +
                                " joints: expected " + std::to_string(model->dof()) + ", as the pipeline's model");
  return plant_model;
}

std::int64_t tick_count(double duration, double rate_hz) {
  return static_cast<std::int64_t>(std::llround(duration * rate_hz));
}

// The plant at rest at the start of the reference (see the header), with the load it carries.
void start_at_rest(ElasticPlant& plant, std::shared_ptr<const RobotModel> model, const SimulationConfig& c) {
  if (c.pipeline.reference == ReferenceKind::link) return plant.set_static(c.theta_in);
  // q_bar(theta_in): K (theta_in - q_bar) = g(q_bar)
  ElasticGravity gravity(model, c.pipeline.gravity);
  (void)gravity.set_payload(plant.dynamics().payload());
  Eigen::VectorXd q_bar(model->dof()), g_bar(model->dof());
  if (gravity.solve(c.theta_in, q_bar, g_bar) != Status::ok)
    throw std::invalid_argument("theta_in: the static link position q_bar(theta_in) did not converge (residual " +
                                detail::number(gravity.residual()) + " N m)");
  plant.set_static(q_bar);
}

}  // namespace

SimulationTrace simulate(std::shared_ptr<const RobotModel> model, const SimulationConfig& config,
                         std::shared_ptr<const RobotModel> plant_model, SimulationProgress* progress) {
  if (!model) throw std::invalid_argument("simulate: model is null");
  config.validate(*model);
  const int n = model->dof();
  plant_model = checked_plant_model(model, plant_model);
  if (!plant_model->has_drive())
    throw std::invalid_argument("plant_model '" + plant_model->name() + "' has no drive parameters: expected an elastic arm");
  ElasticPipeline pipe(model, config.pipeline);
  const double dt = pipe.clock().joint_dt();
  const int substeps = config.substeps > 0 ? config.substeps : ElasticPlant::substeps_for(*plant_model, dt);
  auto contacts = std::make_shared<ContactSet>(plant_model, config.contacts);
  ElasticPlant plant(plant_model, substeps, contacts);
  std::size_t next_payload = 0;
  switch_payloads(config.payloads, next_payload, 0.0, dt, plant, pipe);
  start_at_rest(plant, plant_model, config);
  Sensors sensors(plant_model, config.sensors);
  sensors.reset(plant.theta(), plant.tau_J());
  const TrapezoidProfile profile(config.theta_in, config.theta_fin, config.cruise_speed, config.acceleration,
                                 config.t_start);

  const std::int64_t ticks = tick_count(config.duration, static_cast<double>(pipe.clock().joint_rate_hz()));
  const int samples = static_cast<int>((ticks + config.record_every - 1) / config.record_every);
  SimulationTrace tr = allocate(config.contacts, true, n, samples, dt, config.record_every, substeps);

  ElasticInput in;
  in.n = n;
  ElasticOutput out;
  Eigen::VectorXd theta_meas(n), tau_J_meas(n), tau(n), tau_K(n);
  Eigen::Map<Eigen::VectorXd> q_d(in.q_d, n), qd_d(in.qd_d, n), qdd_d(in.qdd_d, n);
  Event e;
  if (progress) progress->start(ticks);
  for (std::int64_t k = 0; k < ticks; ++k) {
    const double t = static_cast<double>(k) * dt;
    // 1. reference, 2. sensors
    profile.sample(t, q_d, qd_d, qdd_d);
    if (sensors.measure(plant.theta(), plant.tau_J(), theta_meas, tau_J_meas) != Status::ok)
      throw std::runtime_error("simulate: the plant's state stopped being finite at t = " + detail::number(t) + " s");
    Eigen::Map<Eigen::VectorXd>(in.theta, n) = theta_meas;
    Eigen::Map<Eigen::VectorXd>(in.tau_J, n) = tau_J_meas;
    // 3. pipeline
    pipe.tick(in, out);
    switch_payloads(config.payloads, next_payload, t, dt, plant, pipe);  // a grasp from t_k on
    while (pipe.events().pop(e)) tr.events.push_back(e);
    tau = Eigen::Map<const Eigen::VectorXd>(out.tau_cmd, n);
    (void)sensors.saturate(tau);
    // 4. record
    if (k % config.record_every == 0) {
      const int s = static_cast<int>(k / config.record_every);
      record_plant(tr, s, k, t, plant.t(), plant.q(), plant.qd(), plant.contact_state(), q_d, *contacts, tau_K);
      record_output(tr, s, out);
      put(tr.tau_cmd, s, tau);
      put(tr.theta, s, plant.theta());
      put(tr.theta_dot, s, plant.theta_dot());
      put(tr.tau_J, s, plant.tau_J());
      put(tr.theta_d, s, Eigen::Map<const Eigen::VectorXd>(out.theta_d, n));
      put(tr.tau_J_d, s, Eigen::Map<const Eigen::VectorXd>(out.tau_J_d, n));
    }
    // 5. plant, with the contacts' tau_K at every RK4 stage
    plant.step(dt, tau);
    if (progress) progress->step_done(k);
  }
  tr.events_dropped = pipe.events().dropped();
  return tr;
}

namespace {

// The unmodelled friction with every part filled in (empty: none).
FrictionParameters full_friction(const FrictionParameters& f, int n) {
  FrictionParameters g;
  g.viscous = f.viscous.size() ? f.viscous : Eigen::VectorXd::Zero(n);
  g.coulomb = f.coulomb.size() ? f.coulomb : Eigen::VectorXd::Zero(n);
  g.velocity_scale = f.velocity_scale.size() ? f.velocity_scale : Eigen::VectorXd::Ones(n);
  return g;
}

// x + sigma w, w ~ N(0, 1) per entry; nothing drawn when sigma is empty or zero.
void add_noise(GaussianNoise& w, const Eigen::VectorXd& sigma, double* x, int n) {
  if (!sigma.size() || !(sigma.array() > 0.0).any()) return;
  for (int j = 0; j < n; ++j) x[j] += sigma[j] * w();
}

}  // namespace

SimulationTrace simulate_rigid(std::shared_ptr<const RobotModel> model, const RigidSimulationConfig& config,
                               std::shared_ptr<const RobotModel> plant_model, SimulationProgress* progress) {
  if (!model) throw std::invalid_argument("simulate_rigid: model is null");
  config.validate(*model);
  const int n = model->dof();
  plant_model = checked_plant_model(model, plant_model);
  RigidPipeline pipe(model, config.pipeline);
  const double dt = config.pipeline.dt;
  const int substeps = config.substeps > 0 ? config.substeps : 8;
  auto contacts = std::make_shared<ContactSet>(plant_model, config.contacts);
  RigidPlant plant(plant_model, substeps, contacts);
  plant.set_state(config.q_in, Eigen::VectorXd::Zero(n));
  std::size_t next_payload = 0;
  switch_payloads(config.payloads, next_payload, 0.0, dt, plant, pipe);
  const TrapezoidProfile profile(config.q_in, config.q_fin, config.cruise_speed, config.acceleration, config.t_start);
  GaussianNoise noise(config.seed);
  // the unmodelled friction -tau_f(qd), at every RK4 stage
  const FrictionParameters friction = full_friction(config.friction, n);
  Eigen::VectorXd tau_f(n);
  const bool has_friction = config.friction.viscous.size() || config.friction.coulomb.size();
  const ExternalTorque none{}, unmodelled = [&](double, const Eigen::VectorXd&, const Eigen::VectorXd& qd, Eigen::VectorXd& tau_ext) {
    friction_torque(friction, qd, tau_f);
    tau_ext -= tau_f;
  };

  const std::int64_t ticks = tick_count(config.duration, 1.0 / dt);
  const int samples = static_cast<int>((ticks + config.record_every - 1) / config.record_every);
  SimulationTrace tr = allocate(config.contacts, false, n, samples, dt, config.record_every, substeps);

  RigidInput in;
  in.n = n;
  RigidOutput out;
  // tau_applied of the first tick: g(q_in) of the pipeline's model, with the load it knows of
  {
    Dynamics dyn(model);
    (void)dyn.set_payload(pipe.payload());
    Eigen::VectorXd g(n);
    if (dyn.gravity(config.q_in, g) != Status::ok) throw std::invalid_argument("q_in: g(q_in) failed");
    Eigen::Map<Eigen::VectorXd>(in.tau_applied, n) = g;
  }
  Eigen::VectorXd tau(n), tau_K(n);
  Eigen::Map<Eigen::VectorXd> q_d(in.q_d, n), qd_d(in.qd_d, n), qdd_d(in.qdd_d, n);
  Event e;
  if (progress) progress->start(ticks);
  for (std::int64_t k = 0; k < ticks; ++k) {
    const double t = static_cast<double>(k) * dt;
    // 1. reference, 2. sensors
    profile.sample(t, q_d, qd_d, qdd_d);
    Eigen::Map<Eigen::VectorXd>(in.q, n) = plant.q();
    Eigen::Map<Eigen::VectorXd>(in.qd, n) = plant.qd();
    add_noise(noise, config.position_noise, in.q, n);
    add_noise(noise, config.velocity_noise, in.qd, n);
    // 3. pipeline; its command acts over the next period and is the next tick's tau_applied
    pipe.tick(in, out);
    switch_payloads(config.payloads, next_payload, t, dt, plant, pipe);  // a grasp from t_k on
    while (pipe.events().pop(e)) tr.events.push_back(e);
    tau = Eigen::Map<const Eigen::VectorXd>(out.tau_cmd, n);
    Eigen::Map<Eigen::VectorXd>(in.tau_applied, n) = tau;
    // 4. record
    if (k % config.record_every == 0) {
      const int s = static_cast<int>(k / config.record_every);
      record_plant(tr, s, k, t, plant.t(), plant.q(), plant.qd(), plant.contact_state(), q_d, *contacts, tau_K);
      record_output(tr, s, out);
    }
    // 5. plant, with the contacts' tau_K and the unmodelled friction at every RK4 stage
    plant.step(dt, tau, has_friction ? unmodelled : none);
    if (progress) progress->step_done(k);
  }
  tr.events_dropped = pipe.events().dropped();
  return tr;
}

}  // namespace safereflex
