#include "safereflex/sim/simulation.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"
#include "safereflex/control/elastic_gravity.hpp"
#include "safereflex/sim/elastic_plant.hpp"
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

}  // namespace

SimulationConfig SimulationConfig::defaults(const RobotModel& model, Strategy strategy) {
  if (model.dof() != 7)
    throw std::invalid_argument("SimulationConfig::defaults: the paper's balloon motion is for 7 joints; model '" +
                                model.name() + "' has " + std::to_string(model.dof()));
  SimulationConfig c;
  c.pipeline = ElasticPipelineConfig::defaults(model, strategy);
  c.pipeline.reference = ReferenceKind::motor;
  c.theta_in = degrees(defaults::kBalloonThetaInDeg);
  c.theta_fin = degrees(defaults::kBalloonThetaFinDeg);
  c.cruise_speed = defaults::kBalloonSlowSpeedDeg * deg;
  return c;
}

void SimulationConfig::validate(const RobotModel& model) const {
  using detail::Bound;
  const int n = model.dof();
  if (!model.has_drive())
    throw std::invalid_argument("simulate: model '" + model.name() + "' has no drive parameters (B, K, D): load a drive file");
  detail::nested("pipeline", [&] { pipeline.validate(model); });
  check_reference("theta_in", theta_in, n);
  check_reference("theta_fin", theta_fin, n);
  detail::check_scalar("cruise_speed", cruise_speed, Bound::positive, "[rad/s]");
  detail::check_scalar("acceleration", acceleration, Bound::positive, "[rad/s^2]");
  detail::check_scalar("t_start", t_start, Bound::nonnegative, "[s]");
  detail::check_scalar("duration", duration, Bound::positive, "[s]");
  if (duration * static_cast<double>(pipeline.joint_rate_hz) > 1e9)
    throw ConfigError("duration", "duration = " + detail::number(duration) + " s: more than 1e9 joint ticks");
  if (record_every < 1)
    throw ConfigError("record_every", "record_every = " + std::to_string(record_every) + ": expected >= 1");
  if (substeps < 0 || substeps > 100000)
    throw ConfigError("substeps", "substeps = " + std::to_string(substeps) + ": expected 0 (automatic) .. 1e5");
  sensors.validate(model);
  for (std::size_t i = 0; i < contacts.size(); ++i) contacts[i].validate(model, "contacts[" + std::to_string(i) + "]");
}

namespace {

// The trace, sized for `samples` samples of n joints and the given contacts.
SimulationTrace allocate(const SimulationConfig& c, int n, int samples, double dt, int substeps) {
  SimulationTrace tr;
  tr.n = n;
  tr.joint_dt = dt;
  tr.record_every = c.record_every;
  tr.substeps = substeps;
  tr.tick.assign(samples, 0);
  tr.t.setZero(samples);
  for (RowMatrix* m : {&tr.q, &tr.qd, &tr.theta, &tr.theta_dot, &tr.tau_J, &tr.tau_cmd, &tr.r, &tr.theta_d, &tr.tau_J_d,
                       &tr.tau_K})
    m->setZero(samples, n);
  tr.state.assign(samples, OperationState::normal);
  tr.collision.assign(samples, 0);
  for (const ContactSpec& s : c.contacts) {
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

// The plant at rest at the start of the reference (see the header).
void start_at_rest(ElasticPlant& plant, std::shared_ptr<const RobotModel> model, const SimulationConfig& c) {
  if (c.pipeline.reference == ReferenceKind::link) return plant.set_static(c.theta_in);
  // q_bar(theta_in): K (theta_in - q_bar) = g(q_bar)
  ElasticGravity gravity(model, c.pipeline.gravity);
  Eigen::VectorXd q_bar(model->dof()), g_bar(model->dof());
  if (gravity.solve(c.theta_in, q_bar, g_bar) != Status::ok)
    throw std::invalid_argument("theta_in: the static link position q_bar(theta_in) did not converge (residual " +
                                detail::number(gravity.residual()) + " N m)");
  plant.set_static(q_bar);
}

}  // namespace

SimulationTrace simulate(std::shared_ptr<const RobotModel> model, const SimulationConfig& config,
                         std::shared_ptr<const RobotModel> plant_model) {
  if (!model) throw std::invalid_argument("simulate: model is null");
  config.validate(*model);
  const int n = model->dof();
  if (!plant_model) plant_model = model;
  if (plant_model->dof() != n)
    throw std::invalid_argument("plant_model '" + plant_model->name() + "' has " + std::to_string(plant_model->dof()) +
                                " joints: expected " + std::to_string(n) + ", as the pipeline's model");
  if (!plant_model->has_drive())
    throw std::invalid_argument("plant_model '" + plant_model->name() + "' has no drive parameters: expected an elastic arm");
  ElasticPipeline pipe(model, config.pipeline);
  const double dt = pipe.clock().joint_dt();
  const int substeps = config.substeps > 0 ? config.substeps : ElasticPlant::substeps_for(*plant_model, dt);
  ElasticPlant plant(plant_model, substeps);
  start_at_rest(plant, plant_model, config);
  Sensors sensors(plant_model, config.sensors);
  sensors.reset(plant.theta(), plant.tau_J());
  ContactSet contacts(plant_model, config.contacts);
  const TrapezoidProfile profile(config.theta_in, config.theta_fin, config.cruise_speed, config.acceleration,
                                 config.t_start);

  const auto ticks = static_cast<std::int64_t>(std::llround(config.duration * static_cast<double>(pipe.clock().joint_rate_hz())));
  const int samples = static_cast<int>((ticks + config.record_every - 1) / config.record_every);
  SimulationTrace tr = allocate(config, n, samples, dt, substeps);

  ElasticInput in;
  in.n = n;
  ElasticOutput out;
  Eigen::VectorXd theta_meas(n), tau_J_meas(n), tau(n), tau_K(n);
  Eigen::Map<Eigen::VectorXd> q_d(in.q_d, n), qd_d(in.qd_d, n), qdd_d(in.qdd_d, n);
  const ElasticPlant::ExternalTorque external = [&contacts](double t, const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                                                            Eigen::VectorXd& out_tau) { contacts.stage(t, q, qd, out_tau); };
  const ElasticPlant::ExternalTorque none{};
  const ElasticPlant::ExternalTorque& tau_K_of = contacts.size() ? external : none;
  Event e;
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
    while (pipe.events().pop(e)) tr.events.push_back(e);
    tau = Eigen::Map<const Eigen::VectorXd>(out.tau_cmd, n);
    (void)sensors.saturate(tau);
    // 4. record
    if (k % config.record_every == 0) {
      const int s = static_cast<int>(k / config.record_every);
      if (contacts.evaluate(plant.t(), plant.q(), plant.qd(), tau_K) != Status::ok)
        throw std::runtime_error("simulate: contacts could not be evaluated at t = " + detail::number(t) + " s");
      tr.tick[s] = k;
      tr.t[s] = t;
      put(tr.q, s, plant.q());
      put(tr.qd, s, plant.qd());
      put(tr.theta, s, plant.theta());
      put(tr.theta_dot, s, plant.theta_dot());
      put(tr.tau_J, s, plant.tau_J());
      put(tr.tau_cmd, s, tau);
      put(tr.r, s, Eigen::Map<const Eigen::VectorXd>(out.r, n));
      put(tr.theta_d, s, Eigen::Map<const Eigen::VectorXd>(out.theta_d, n));
      put(tr.tau_J_d, s, Eigen::Map<const Eigen::VectorXd>(out.tau_J_d, n));
      put(tr.tau_K, s, tau_K);
      tr.state[s] = out.state;
      tr.collision[s] = out.collision ? 1 : 0;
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
    // 5. plant, with the contacts' tau_K at every RK4 stage
    contacts.begin_step(dt / substeps);
    plant.step(dt, tau, tau_K_of);
  }
  tr.events_dropped = pipe.events().dropped();
  return tr;
}

}  // namespace safereflex
