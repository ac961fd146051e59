#include "safereflex/detection/declared_contact.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {

namespace {
constexpr double kPi = 3.141592653589793;
}

Status DeclaredContact::check(int dof) const noexcept {
  if (link < 0 || link >= dof) return Status::wrong_size;
  if (!point.allFinite() || !direction.allFinite()) return Status::not_finite;
  if (!(direction.norm() > 0.0) || !(cone > 0.0 && cone <= kPi) || !(force_max > 0.0) || std::isnan(t_begin) ||
      std::isnan(t_end) || !(t_end > t_begin) || !(fit_tolerance > 0.0 && fit_tolerance <= 1.0))
    return Status::bad_value;
  return Status::ok;
}

void DeclaredContact::validate(int dof) const {
  using detail::number;
  if (link < 0 || link >= dof)
    throw ConfigError("link", "link = " + std::to_string(link) + ": expected a 0-based link index in [0, " +
                                  std::to_string(dof - 1) + "]");
  if (!point.allFinite()) throw ConfigError("point", "point: expected 3 finite numbers [m]");
  if (!direction.allFinite() || !(direction.norm() > 0.0))
    throw ConfigError("direction", "direction: expected 3 finite numbers, not all 0 (the expected force on the arm)");
  if (!(cone > 0.0 && cone <= kPi))
    throw ConfigError("cone", "cone = " + number(cone) + ": expected a half angle in (0, pi] [rad]");
  if (!(force_max > 0.0)) throw ConfigError("force_max", "force_max = " + number(force_max) + ": expected > 0 [N] (inf: no bound)");
  if (std::isnan(t_begin)) throw ConfigError("t_begin", "t_begin = nan: expected a time [s]");
  if (!(t_end > t_begin))
    throw ConfigError("t_end", "t_end = " + number(t_end) + ": expected after t_begin = " + number(t_begin) + " [s]");
  if (!(fit_tolerance > 0.0 && fit_tolerance <= 1.0))
    throw ConfigError("fit_tolerance", "fit_tolerance = " + number(fit_tolerance) + ": expected in (0, 1]");
}

void validate_declared(const std::vector<DeclaredContact>& v, int dof) {
  if (v.size() > static_cast<std::size_t>(kMaxDeclaredContacts))
    throw ConfigError("declared", "declared: " + std::to_string(v.size()) + " contacts: expected at most " +
                                      std::to_string(kMaxDeclaredContacts));
  for (std::size_t i = 0; i < v.size(); ++i)
    detail::nested(("declared[" + std::to_string(i) + "]").c_str(), [&] { v[i].validate(dof); });
}

DeclaredContacts::DeclaredContacts(std::shared_ptr<const RobotModel> model, const std::vector<DeclaredContact>& initial)
    : n_(model->dof()), identifier_(model) {
  validate_declared(initial, n_);
  for (std::size_t i = 0; i < initial.size(); ++i) {
    slots_[i] = initial[i];
    slots_[i].direction.normalize();
  }
}

Status DeclaredContacts::set(int slot, const DeclaredContact& c) noexcept {
  if (slot < 0 || slot >= kMaxDeclaredContacts) return Status::wrong_size;
  if (Status s = c.check(n_); s != Status::ok) return s;
  slots_[static_cast<std::size_t>(slot)] = c;
  slots_[static_cast<std::size_t>(slot)].direction.normalize();
  return Status::ok;
}

void DeclaredContacts::clear(int slot) noexcept {
  if (slot >= 0 && slot < kMaxDeclaredContacts) slots_[static_cast<std::size_t>(slot)] = DeclaredContact{};
}

void DeclaredContacts::clear() noexcept {
  for (DeclaredContact& c : slots_) c = DeclaredContact{};
}

bool DeclaredContacts::active(double t) const noexcept {
  for (const DeclaredContact& c : slots_)
    if (c.link >= 0 && t >= c.t_begin && t <= c.t_end) return true;
  return false;
}

DeclaredMatch DeclaredContacts::match(double t, ConstVec q, ConstVec r, int isolated_link) noexcept {
  DeclaredMatch m;
  const double r_norm = r.norm();
  bool first = true;
  for (int i = 0; i < kMaxDeclaredContacts; ++i) {
    const DeclaredContact& c = slots_[static_cast<std::size_t>(i)];
    if (c.link < 0 || t < c.t_begin || t > c.t_end) continue;
    m.any_active = true;
    if (isolated_link > c.link) continue;  // the contact is beyond the declared link
    if (identifier_.identify(q, r, c.link, c.point, ContactModel::force, estimate_) != Status::ok) continue;
    const double force = estimate_.force.norm();
    const double angle = force > 0.0 ? std::acos(std::clamp(estimate_.force.dot(c.direction) / force, -1.0, 1.0)) : 0.0;
    const double fit = r_norm > 0.0 ? estimate_.fit_residual / r_norm : 0.0;
    if (first) m.force = force, m.angle = angle, m.fit = fit, first = false;
    if (fit <= c.fit_tolerance && angle <= c.cone && force <= c.force_max) {
      m.slot = i, m.force = force, m.angle = angle, m.fit = fit;
      return m;
    }
  }
  return m;
}

}  // namespace safereflex
