#include "safereflex/control/guidance.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "../config_checks.hpp"
#include "safereflex/defaults.hpp"

namespace safereflex {

GuidanceConfig GuidanceConfig::resolved(const Eigen::VectorXd& r_low) const {
  GuidanceConfig c = *this;
  if (c.r_collision.size() == 0) c.r_collision = defaults::kCollisionLevelFactor * r_low;
  if (c.speed_max.size() == 0) c.speed_max = Eigen::VectorXd::Constant(r_low.size(), defaults::kGuidedSpeed);
  if (c.cartesian()) {
    const Eigen::VectorXd off = Eigen::VectorXd::Constant(3, std::numeric_limits<double>::infinity());
    if (c.force_collision.size() == 0) c.force_collision = off;
    if (c.moment_collision.size() == 0) c.moment_collision = off;
  }
  return c;
}

void GuidanceConfig::validate(int n, const Eigen::VectorXd& r_low) const {
  detail::check_optional_vector("r_collision", r_collision, n, detail::Bound::positive, "[N m]");
  detail::check_optional_vector("speed_max", speed_max, n, detail::Bound::positive, "[rad/s]");
  detail::check_scalar("rejoin_time", rejoin_time, detail::Bound::positive, "[s]");
  detail::check_optional_vector("force_collision", force_collision, 3, detail::Bound::positive_or_inf, "[N]");
  detail::check_optional_vector("moment_collision", moment_collision, 3, detail::Bound::positive_or_inf, "[N m]");
  for (int i = 0; i < 3; ++i)
    if (!std::isfinite(tool_point[i]))
      throw ConfigError("tool_point", i, "tool_point[" + std::to_string(i) + "] = " + detail::number(tool_point[i]) +
                                             ": expected finite [m]");
  // the collision level is above the contact level, or a contact would be a collision at once
  for (int j = 0; j < r_collision.size() && j < r_low.size(); ++j)
    if (!(r_collision[j] > r_low[j]))
      throw ConfigError("r_collision", j, "r_collision[" + std::to_string(j) + "] = " + detail::number(r_collision[j]) +
                                              ": expected above the contact level r_low = " + detail::number(r_low[j]) +
                                              " [N m]");
}

Guidance::Guidance(const GuidanceConfig& config)
    : config_(config),
      n_(static_cast<int>(config.r_collision.size())),
      q_ref_(Eigen::VectorXd::Zero(n_)),
      v_(Eigen::VectorXd::Zero(n_)),
      offset_(Eigen::VectorXd::Zero(n_)),
      offset_rate_(Eigen::VectorXd::Zero(n_)) {}

void Guidance::start(ConstVec q) noexcept {
  q_ref_ = q;
  v_.setZero();
}

void Guidance::step(double h, ConstVec r) noexcept {
  for (int j = 0; j < n_; ++j) {
    const double vmax = config_.speed_max[j];
    v_[j] = std::clamp(vmax * r[j] / config_.r_collision[j], -vmax, vmax);
  }
  q_ref_.noalias() += h * v_;
}

void Guidance::start_rejoin(ConstVec q, ConstVec qd, ConstVec q_task, ConstVec qd_task) noexcept {
  offset_ = q - q_task;
  offset_rate_ = qd - qd_task;
  double T = config_.rejoin_time;
  for (int j = 0; j < n_; ++j) T = std::max(T, 1.875 * std::abs(offset_[j]) / config_.speed_max[j]);
  rejoin_T_ = rejoin_left_ = T;
}

void Guidance::rejoin(double h, double* q_d, double* qd_d, double* qdd_d, double* qddd_d) noexcept {
  if (rejoin_left_ <= 0.0) return;
  // p(t) = e0 f(x) + e1 T g(x), x = t / T: f = 1 - s fades the offset e0 out, g the rate offset e1
  // (f(0) = 1, g'(0) = 1, every other value and derivative up to the second 0 at both ends)
  const double T = rejoin_T_, x = std::clamp(1.0 - rejoin_left_ / T, 0.0, 1.0);
  const double x2 = x * x, x3 = x2 * x, x4 = x3 * x, x5 = x4 * x;
  const double f = 1.0 - (10.0 * x3 - 15.0 * x4 + 6.0 * x5), g = x - 6.0 * x3 + 8.0 * x4 - 3.0 * x5;
  const double f1 = -(30.0 * x2 - 60.0 * x3 + 30.0 * x4), g1 = 1.0 - 18.0 * x2 + 32.0 * x3 - 15.0 * x4;
  const double f2 = -(60.0 * x - 180.0 * x2 + 120.0 * x3), g2 = -36.0 * x + 96.0 * x2 - 60.0 * x3;
  const double f3 = -(60.0 - 360.0 * x + 360.0 * x2), g3 = -36.0 + 192.0 * x - 180.0 * x2;
  for (int j = 0; j < n_; ++j) {
    const double e0 = offset_[j], e1 = offset_rate_[j];
    q_d[j] += e0 * f + e1 * T * g;
    qd_d[j] += e0 * f1 / T + e1 * g1;
    qdd_d[j] += e0 * f2 / (T * T) + e1 * g2 / T;
    if (qddd_d != nullptr) qddd_d[j] += e0 * f3 / (T * T * T) + e1 * g3 / (T * T);
  }
  rejoin_left_ -= h;
}

}  // namespace safereflex
