#include "safereflex/detection/collision_detector.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {

using detail::Bound;

DetectionConfig DetectionConfig::from_torque_limits(const RobotModel& model, double fraction) {
  detail::check_scalar("threshold fraction of tau_max", fraction, Bound::positive, "");
  DetectionConfig c;
  c.r_low = fraction * model.tau_max();
  for (int j = 0; j < model.dof(); ++j)
    if (!std::isfinite(c.r_low[j]))
      throw std::invalid_argument("joint " + model.joint_names()[j] +
                                  " has no torque limit (URDF <limit effort>): give the detection thresholds r_low explicitly");
  return c;
}

void DetectionConfig::validate(int n) const {
  detail::check_vector("r_low", r_low, n, Bound::positive, "[N m]");
  if (!(r_norm_low > 0.0))  // inf allowed: the norm test is off
    throw ConfigError("r_norm_low", "r_norm_low = " + detail::number(r_norm_low) + ": expected > 0 [N m] (inf for no norm test)");
  if (min_samples < 1)
    throw ConfigError("min_samples", "min_samples = " + std::to_string(min_samples) + ": expected >= 1");
  if (!(release_fraction > 0.0 && release_fraction <= 1.0))
    throw ConfigError("release_fraction", "release_fraction = " + detail::number(release_fraction) + ": expected in (0, 1]");
  if (!(model_uncertainty >= 0.0 && model_uncertainty < 1.0))
    throw ConfigError("model_uncertainty", "model_uncertainty = " + detail::number(model_uncertainty) + ": expected in [0, 1)");
  detail::check_optional_vector("k_qd", k_qd, n, Bound::nonnegative, "[N m s/rad]");
  detail::check_optional_vector("k_qdd", k_qdd, n, Bound::nonnegative, "[N m s^2/rad]");
}

CollisionDetector::CollisionDetector(DetectionConfig config, const Eigen::VectorXd& K_I)
    : config_(std::move(config)), K_I_(K_I) {
  const int n = static_cast<int>(K_I.size());
  detail::check_vector("K_I", K_I, n, Bound::positive, "[1/s]");
  config_.validate(n);
  if (config_.k_qd.size() == 0) config_.k_qd.setZero(n);
  if (config_.k_qdd.size() == 0) config_.k_qdd.setZero(n);
  y_.setZero(n);
  r_th_ = config_.r_low;
}

void CollisionDetector::reset() {
  y_.setZero();
  r_th_ = config_.r_low;
  last_ = Detection{};
  over_run_ = 0;
}

Status CollisionDetector::set_r_low(In r_low) {
  if (r_low.size() != y_.size()) return Status::wrong_size;
  for (Eigen::Index j = 0; j < r_low.size(); ++j)
    if (!(std::isfinite(r_low[j]) && r_low[j] > 0.0)) return Status::not_finite;
  config_.r_low = r_low;
  return Status::ok;
}

Status CollisionDetector::start(In r, Detection& out) {
  if (r.size() != y_.size()) return Status::wrong_size;
  if (!r.allFinite()) return Status::not_finite;
  reset();  // r_th = r_low: the dynamic part starts at zero
  judge(r, out);
  return Status::ok;
}

Status CollisionDetector::update(double h, In r, In qd, In qdd_d, In tau, Detection& out) {
  const Eigen::Index n = y_.size();
  // check everything before touching the state
  for (const In* v : {&r, &qd, &qdd_d, &tau}) {
    if (v->size() != n) return Status::wrong_size;
    if (!v->allFinite()) return Status::not_finite;
  }
  if (!(std::isfinite(h) && h > 0.0)) return Status::bad_time;
  const double eps = config_.model_uncertainty, tau_gain = eps / (1.0 - eps);
  for (Eigen::Index j = 0; j < n; ++j) {
    // dynamic part: y = LP(b), b = eps/(1-eps)|tau| + k_qd|qd| + k_qdd|qdd_d|, exact step
    const double b = tau_gain * std::abs(tau[j]) + config_.k_qd[j] * std::abs(qd[j]) + config_.k_qdd[j] * std::abs(qdd_d[j]);
    y_[j] += -std::expm1(-K_I_[j] * h) * (b - y_[j]);
    r_th_[j] = config_.r_low[j] + y_[j];
  }
  judge(r, out);
  return Status::ok;
}

void CollisionDetector::judge(In r, Detection& out) {
  Detection d;
  d.r_norm = r.norm();
  double worst_ratio = -1.0;
  int worst = 0;
  bool all_released = config_.release_fraction * config_.r_norm_low > d.r_norm;
  d.over = d.r_norm > config_.r_norm_low;
  for (Eigen::Index j = 0; j < r.size(); ++j) {
    // over / release tests, the worst joint, and (15): the last joint over threshold
    const double a = std::abs(r[j]), ratio = a / r_th_[j];
    if (a >= config_.release_fraction * r_th_[j]) all_released = false;
    if (ratio > 1.0) d.over = true, d.isolated_link = static_cast<int>(j);
    if (ratio > worst_ratio) worst_ratio = ratio, worst = static_cast<int>(j);
    d.peak = std::max(d.peak, a);
  }
  if (d.over) d.joint = worst;
  // debounced rise, hysteretic fall
  over_run_ = d.over ? std::min(over_run_ + 1, config_.min_samples) : 0;  // saturating: never overflows
  d.collision = last_.collision ? !all_released : over_run_ >= config_.min_samples;
  d.rising = d.collision && !last_.collision;
  if (d.collision && !d.rising) {  // keep the episode's peak and isolated link
    d.peak = std::max(d.peak, last_.peak);
    d.isolated_link = std::max(d.isolated_link, last_.isolated_link);
  }
  last_ = d;
  out = d;
}

}  // namespace safereflex
