#include "safereflex/sim/contact.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {
namespace {

using detail::Bound;
constexpr double pi = 3.14159265358979323846;

void check_point(const std::string& field, const Eigen::Vector3d& v) {
  if (!v.allFinite())
    throw ConfigError(field, field + " = (" + detail::number(v.x()) + ", " + detail::number(v.y()) + ", " +
                                    detail::number(v.z()) + "): expected finite [m or N]");
}

void check(const std::string& field, double x, Bound b, const char* unit) { detail::check_scalar(field.c_str(), x, b, unit); }

// Normal n from c to p and the penetration of a probe of radius r_p into a sphere of radius R.
void sphere_geometry(const Eigen::Vector3d& p, const Eigen::Vector3d& c, double R, double r_p, Eigen::Vector3d& n,
                     double& delta) {
  const Eigen::Vector3d d = p - c;
  const double dist = d.norm();
  n = dist > 0.0 ? Eigen::Vector3d(d / dist) : Eigen::Vector3d::UnitZ();  // coincident centres: push up
  delta = R + r_p - dist;
}

}  // namespace

const char* to_string(ContactKind k) noexcept {
  switch (k) {
    case ContactKind::balloon: return "balloon";
    case ContactKind::human_arm: return "human_arm";
    case ContactKind::push: return "push";
  }
  return "?";
}

double HuntCrossley::force(double delta, double delta_dot) const noexcept {
  // F_n = max(0, k delta^p (1 + c delta_dot)) for delta > 0
  if (!(delta > 0.0)) return 0.0;
  const double elastic = p == 1.0 ? k * delta : k * std::pow(delta, p);
  return std::max(0.0, elastic * (1.0 + c * delta_dot));
}

// ---- specs -----------------------------------------------------------------------------------

ContactSpec ContactSpec::balloon(const Eigen::Vector3d& centre, double radius, double stiffness, double exponent,
                                 double damping, int body, const Eigen::Vector3d& point, double probe_radius) {
  ContactSpec s;
  s.kind = ContactKind::balloon;
  s.label = "balloon";
  s.centre = centre, s.radius = radius, s.stiffness = stiffness, s.exponent = exponent, s.damping = damping;
  s.body = body, s.point = point, s.probe_radius = probe_radius;
  return s;
}

ContactSpec ContactSpec::human_arm(const Eigen::Vector3d& centre, double radius, double mass, double anchor_stiffness,
                                   double anchor_damping, double stiffness, double exponent, double damping, int body,
                                   const Eigen::Vector3d& point, double probe_radius) {
  ContactSpec s;
  s.kind = ContactKind::human_arm;
  s.label = "human_arm";
  s.centre = centre, s.radius = radius, s.mass = mass;
  s.anchor_stiffness = anchor_stiffness, s.anchor_damping = anchor_damping;
  s.stiffness = stiffness, s.exponent = exponent, s.damping = damping;
  s.body = body, s.point = point, s.probe_radius = probe_radius;
  return s;
}

ContactSpec ContactSpec::push(const Eigen::Vector3d& force, double t0, double t1, double ramp, int body,
                              const Eigen::Vector3d& point) {
  ContactSpec s;
  s.kind = ContactKind::push;
  s.label = "push";
  s.force = force, s.t0 = t0, s.t1 = t1, s.ramp = ramp;
  s.body = body, s.point = point, s.probe_radius = 0.0;
  return s;
}

void ContactSpec::validate(const RobotModel& model, const std::string& where) const {
  const std::string w = where + ".";
  if (kind != ContactKind::balloon && kind != ContactKind::human_arm && kind != ContactKind::push)
    throw ConfigError(w + "kind", w + "kind = " + std::to_string(static_cast<int>(kind)) + ": expected balloon, human_arm or push");
  if (body < 0 || body >= model.dof())
    throw ConfigError(w + "body", w + "body = " + std::to_string(body) + ": expected a body index in [0, " +
                                          std::to_string(model.dof() - 1) + "] of model '" + model.name() + "'");
  check_point(w + "point", point);
  if (kind == ContactKind::push) {
    check_point(w + "force", force);
    if (!std::isfinite(t0) || !std::isfinite(t1) || !(t1 > t0))
      throw ConfigError(w + "t1", w + "t0, t1 = " + detail::number(t0) + ", " + detail::number(t1) +
                                        " s: expected finite with t0 < t1");
    if (!(std::isfinite(ramp) && ramp >= 0.0 && ramp <= 0.5 * (t1 - t0)))
      throw ConfigError(w + "ramp", w + "ramp = " + detail::number(ramp) + " s: expected 0 <= ramp <= (t1 - t0)/2 = " +
                                            detail::number(0.5 * (t1 - t0)) + " s");
    return;
  }
  check(w + "probe_radius", probe_radius, Bound::nonnegative, "[m]");
  check_point(w + "centre", centre);
  check(w + "radius", radius, Bound::positive, "[m]");
  check(w + "stiffness", stiffness, Bound::positive, "[N/m^p]");
  if (!(std::isfinite(exponent) && exponent >= 1.0))
    throw ConfigError(w + "exponent", w + "exponent = " + detail::number(exponent) + ": expected finite and >= 1");
  check(w + "damping", damping, Bound::nonnegative, "[s/m]");
  if (kind == ContactKind::human_arm) {
    check(w + "mass", mass, Bound::positive, "[kg]");
    check(w + "anchor_stiffness", anchor_stiffness, Bound::nonnegative, "[N/m]");
    check(w + "anchor_damping", anchor_damping, Bound::nonnegative, "[N s/m]");
  }
}

std::unique_ptr<PointContact> make_contact(const ContactSpec& s, const RobotModel& model, const std::string& where) {
  s.validate(model, where);
  const HuntCrossley law{s.stiffness, s.exponent, s.damping};
  switch (s.kind) {
    case ContactKind::balloon:
      return std::make_unique<BalloonContact>(s.body, s.point, s.probe_radius, s.centre, s.radius, law);
    case ContactKind::human_arm:
      return std::make_unique<HumanArmContact>(s.body, s.point, s.probe_radius, s.centre, s.radius, s.mass,
                                               s.anchor_stiffness, s.anchor_damping, law);
    case ContactKind::push:
      return std::make_unique<PushContact>(s.body, s.point, s.force, s.t0, s.t1, s.ramp);
  }
  throw std::invalid_argument(where + ".kind: unknown");
}

// ---- the kinds -------------------------------------------------------------------------------

BalloonContact::BalloonContact(int body, const Eigen::Vector3d& point, double probe_radius,
                               const Eigen::Vector3d& centre, double radius, const HuntCrossley& law)
    : PointContact(body, point, probe_radius), centre_(centre), radius_(radius), law_(law) {}

void BalloonContact::evaluate(double, const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                              const Eigen::Ref<const Eigen::VectorXd>&, ContactReading& out,
                              Eigen::Ref<Eigen::VectorXd>) const noexcept {
  // delta = R + r_p - |p - c|, delta_dot = -n . v, F = F_n(delta, delta_dot) n
  Eigen::Vector3d n;
  double delta;
  sphere_geometry(p, centre_, radius_, probe_radius(), n, delta);
  out.probe = p;
  out.other = centre_;
  out.penetration = delta;
  out.penetration_rate = -n.dot(v);
  out.touching = delta > 0.0;
  out.force = law_.force(delta, out.penetration_rate) * n;
}

HumanArmContact::HumanArmContact(int body, const Eigen::Vector3d& point, double probe_radius,
                                 const Eigen::Vector3d& rest, double radius, double mass, double anchor_stiffness,
                                 double anchor_damping, const HuntCrossley& law)
    : PointContact(body, point, probe_radius),
      rest_(rest),
      radius_(radius),
      mass_(mass),
      k_a_(anchor_stiffness),
      c_a_(anchor_damping),
      law_(law) {}

void HumanArmContact::initial_state(Eigen::Ref<Eigen::VectorXd> y) const noexcept {
  y.head<3>() = rest_;
  y.tail<3>().setZero();
}

void HumanArmContact::evaluate(double, const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                               const Eigen::Ref<const Eigen::VectorXd>& y, ContactReading& out,
                               Eigen::Ref<Eigen::VectorXd> ydot) const noexcept {
  const Eigen::Vector3d x = y.head<3>(), xd = y.tail<3>();
  // contact: delta = R + r_p - |p - x|, delta_dot = -n . (v - xd), F on the probe = F_n n
  Eigen::Vector3d n;
  double delta;
  sphere_geometry(p, x, radius_, probe_radius(), n, delta);
  out.probe = p;
  out.other = x;
  out.penetration = delta;
  out.penetration_rate = -n.dot(v - xd);
  out.touching = delta > 0.0;
  out.force = law_.force(delta, out.penetration_rate) * n;
  // the arm: m xdd = -k_a (x - a) - c_a xd - F
  ydot.head<3>() = xd;
  ydot.tail<3>() = (-k_a_ * (x - rest_) - c_a_ * xd - out.force) / mass_;
}

PushContact::PushContact(int body, const Eigen::Vector3d& point, const Eigen::Vector3d& force, double t0, double t1,
                         double ramp)
    : PointContact(body, point, 0.0), force_(force), t0_(t0), t1_(t1), ramp_(ramp) {}

double PushContact::shape(double t) const noexcept {
  // 0 outside [t0, t1], raised-cosine ramps of ramp_ s, 1 in between
  if (t < t0_ || t > t1_) return 0.0;
  if (ramp_ > 0.0 && t < t0_ + ramp_) return 0.5 * (1.0 - std::cos(pi * (t - t0_) / ramp_));
  if (ramp_ > 0.0 && t > t1_ - ramp_) return 0.5 * (1.0 - std::cos(pi * (t1_ - t) / ramp_));
  return 1.0;
}

void PushContact::evaluate(double t, const Eigen::Vector3d& p, const Eigen::Vector3d&,
                           const Eigen::Ref<const Eigen::VectorXd>&, ContactReading& out,
                           Eigen::Ref<Eigen::VectorXd>) const noexcept {
  // F = F0 s(t)
  const double s = shape(t);
  out.probe = p;
  out.other = p;
  out.penetration = 0.0;
  out.penetration_rate = 0.0;
  out.touching = s > 0.0;
  out.force = s * force_;
}

// ---- the set -----------------------------------------------------------------------------------

namespace {
std::vector<std::unique_ptr<PointContact>> build(const RobotModel& model, const std::vector<ContactSpec>& specs) {
  std::vector<std::unique_ptr<PointContact>> out;
  for (std::size_t i = 0; i < specs.size(); ++i)
    out.push_back(make_contact(specs[i], model, "contacts[" + std::to_string(i) + "]"));
  return out;
}
std::shared_ptr<const RobotModel> non_null(std::shared_ptr<const RobotModel> m) {
  if (!m) throw std::invalid_argument("ContactSet: model is null");
  return m;
}
}  // namespace

ContactSet::ContactSet(std::shared_ptr<const RobotModel> model, const std::vector<ContactSpec>& specs)
    : ContactSet(non_null(model), build(*model, specs)) {}

ContactSet::ContactSet(std::shared_ptr<const RobotModel> model, std::vector<std::unique_ptr<PointContact>> contacts)
    : model_(non_null(std::move(model))), contacts_(std::move(contacts)), dyn_(model_), J_(6, model_->dof()) {
  init();
}

void ContactSet::init() {
  const int n = model_->dof();
  int m = 0;
  for (std::size_t i = 0; i < contacts_.size(); ++i) {
    const PointContact* c = contacts_[i].get();
    const std::string w = "contacts[" + std::to_string(i) + "]";
    if (!c) throw std::invalid_argument(w + " is null");
    if (c->body() < 0 || c->body() >= n)
      throw std::invalid_argument(w + ".body = " + std::to_string(c->body()) + ": expected [0, " + std::to_string(n - 1) + "]");
    if (c->state_size() < 0) throw std::invalid_argument(w + ": negative state size");
    offset_.push_back(m);
    m += c->state_size();
  }
  readings_.assign(contacts_.size(), ContactReading{});
  stage_readings_ = readings_;
  tau_K_i_.assign(contacts_.size(), Eigen::VectorXd::Zero(n));
  y0_.setZero(m);
  ydot_.setZero(m);
  for (std::size_t i = 0; i < contacts_.size(); ++i)
    contacts_[i]->initial_state(y0_.segment(offset_[i], contacts_[i]->state_size()));
}

void ContactSet::forces(double t, In q, In qd, In y, std::vector<ContactReading>& readings, Out ydot, Out tau_K,
                        bool keep) noexcept {
  tau_K.setZero();
  const Eigen::Vector3d at_rest = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < contacts_.size(); ++i) {
    const PointContact& c = *contacts_[i];
    const int m = c.state_size();
    const auto y_i = y.segment(offset_[i], m);
    auto ydot_i = ydot.segment(offset_[i], m);
    // p = p_b(q); for a plant stage, a contact apart needs no velocity (F = 0 whatever v)
    Eigen::Vector3d p;
    if (dyn_.point_position(q, c.body(), c.point(), p) != Status::ok) {
      tau_K.setConstant(std::numeric_limits<double>::quiet_NaN());  // unreachable after check()
      return;
    }
    if (!keep) {
      c.evaluate(t, p, at_rest, y_i, readings[i], ydot_i);
      if (!readings[i].touching) continue;
    }
    // v = J_v qd, F from the contact law, tau_K,i = J_v^T F
    if (dyn_.point_jacobian(q, c.body(), c.point(), J_) != Status::ok) {
      tau_K.setConstant(std::numeric_limits<double>::quiet_NaN());
      return;
    }
    const Eigen::Vector3d v = J_.bottomRows<3>() * qd;
    c.evaluate(t, p, v, y_i, readings[i], ydot_i);
    if (keep) {
      tau_K_i_[i].noalias() = J_.bottomRows<3>().transpose() * readings[i].force;
      tau_K += tau_K_i_[i];
    } else {
      tau_K.noalias() += J_.bottomRows<3>().transpose() * readings[i].force;
    }
  }
}

Status ContactSet::check(double t, In q, In qd, In y, const Out& tau_K) const noexcept {
  const int n = model_->dof();
  if (q.size() != n || qd.size() != n || tau_K.size() != n || y.size() != y0_.size()) return Status::wrong_size;
  if (!q.allFinite() || !qd.allFinite() || !y.allFinite() || !std::isfinite(t)) return Status::not_finite;
  return Status::ok;
}

Status ContactSet::rates(double t, In q, In qd, In y, Out tau_K, Out ydot) noexcept {
  if (ydot.size() != y0_.size()) return Status::wrong_size;
  if (const Status s = check(t, q, qd, y, tau_K); s != Status::ok) return s;
  forces(t, q, qd, y, stage_readings_, ydot, tau_K, false);
  return Status::ok;
}

Status ContactSet::evaluate(double t, In q, In qd, In y, Out tau_K) noexcept {
  if (const Status s = check(t, q, qd, y, tau_K); s != Status::ok) return s;
  forces(t, q, qd, y, readings_, ydot_, tau_K, true);
  return Status::ok;
}

}  // namespace safereflex
