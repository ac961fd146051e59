#include "safereflex/sim/sensors.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {
namespace {
constexpr double two_pi = 6.28318530717958647692;
}  // namespace

SensorConfig SensorConfig::typical(const RobotModel& model) {
  SensorConfig c;
  c.encoder_counts = 4096.0;
  c.torque_noise = Eigen::VectorXd::Constant(model.dof(), 0.1);
  return c;
}

void SensorConfig::validate(const RobotModel& model, const char* where) const {
  const std::string w = std::string(where) + ".";
  const int n = model.dof();
  detail::check_scalar((w + "encoder_counts").c_str(), encoder_counts, detail::Bound::nonnegative, "[counts/rev]");
  if (encoder_counts > 0.0 && !model.has_drive())
    throw ConfigError(w + "encoder_counts",
                      w + "encoder_counts: model '" + model.name() + "' has no gear ratios (drive parameters)");
  detail::check_optional_vector((w + "torque_noise").c_str(), torque_noise, n, detail::Bound::nonnegative, "[N m]");
  if (torque_bias.size() != 0) {
    if (torque_bias.size() != n)
      throw ConfigError(w + "torque_bias", w + "torque_bias: expected " + std::to_string(n) +
                                               " values (one per joint) or none, got " + std::to_string(torque_bias.size()));
    for (int i = 0; i < n; ++i)
      if (!std::isfinite(torque_bias[i]))
        throw ConfigError(w + "torque_bias", i, w + "torque_bias[" + std::to_string(i) + "] = " +
                                                    detail::number(torque_bias[i]) + ": expected finite [N m]");
  }
  if (delay_ticks < 0 || delay_ticks > 1000000)
    throw ConfigError(w + "delay_ticks", w + "delay_ticks = " + std::to_string(delay_ticks) + ": expected 0 .. 1e6 joint ticks");
}

double quantize_encoder(double theta, double gear_ratio, double counts) noexcept {
  // theta_meas = round(theta G c / (2 pi)) 2 pi / (c G)
  if (!(counts > 0.0)) return theta;
  const double per_count = two_pi / (counts * gear_ratio);
  return std::round(theta * gear_ratio * counts / two_pi) * per_count;
}

double GaussianNoise::operator()() noexcept {
  if (have_spare_) {
    have_spare_ = false;
    return spare_;
  }
  // u1 in (0, 1], u2 in [0, 1) from the top 53 bits; z = sqrt(-2 ln u1) (cos, sin)(2 pi u2)
  constexpr double scale = 1.0 / 9007199254740992.0;  // 2^-53
  const double u1 = 1.0 - static_cast<double>(rng_() >> 11) * scale;
  const double u2 = static_cast<double>(rng_() >> 11) * scale;
  const double rho = std::sqrt(-2.0 * std::log(u1));
  spare_ = rho * std::sin(two_pi * u2);
  have_spare_ = true;
  return rho * std::cos(two_pi * u2);
}

DelayLine::DelayLine(Eigen::Index n, int delay) {
  if (n < 0 || delay < 0)
    throw std::invalid_argument("DelayLine: n = " + std::to_string(n) + ", delay = " + std::to_string(delay) +
                                ": expected both >= 0");
  ring_.setZero(n, delay + 1);
}

void DelayLine::reset(const Eigen::Ref<const Eigen::VectorXd>& x) noexcept {
  ring_.colwise() = x;
  head_ = 0;
}

const Eigen::Ref<const Eigen::VectorXd> DelayLine::push(const Eigen::Ref<const Eigen::VectorXd>& x) noexcept {
  // write at head, read the oldest: the column after head (d = 0: the one just written)
  ring_.col(head_) = x;
  head_ = (head_ + 1) % ring_.cols();
  return ring_.col(head_);
}

namespace {
std::shared_ptr<const RobotModel> checked(std::shared_ptr<const RobotModel> model, const SensorConfig& config) {
  if (!model) throw std::invalid_argument("Sensors: model is null");
  config.validate(*model);
  return model;
}
}  // namespace

Sensors::Sensors(std::shared_ptr<const RobotModel> model, const SensorConfig& config)
    : model_(checked(std::move(model), config)),
      config_(config),
      n_(model_->dof()),
      noise_(config.seed),
      delay_(2 * n_, config.delay_ticks) {
  gear_ = model_->has_drive() ? model_->drive().gear_ratio : Eigen::VectorXd::Ones(n_);
  sigma_ = config_.torque_noise.size() ? config_.torque_noise : Eigen::VectorXd::Zero(n_);
  bias_ = config_.torque_bias.size() ? config_.torque_bias : Eigen::VectorXd::Zero(n_);
  tau_max_ = model_->tau_max();
  sample_.setZero(2 * n_);
}

void Sensors::sample(In theta, In tau_J, bool noisy) noexcept {
  // theta_meas = quantized theta; tau_J_meas = tau_J + bias + sigma w
  for (int j = 0; j < n_; ++j) {
    sample_[j] = quantize_encoder(theta[j], gear_[j], config_.encoder_counts);
    double tau = tau_J[j] + bias_[j];
    if (noisy && sigma_[j] > 0.0) tau += sigma_[j] * noise_();
    sample_[n_ + j] = tau;
  }
}

void Sensors::reset(In theta, In tau_J) noexcept {
  noise_.seed(config_.seed);
  if (theta.size() != n_ || tau_J.size() != n_) return;
  sample(theta, tau_J, false);
  delay_.reset(sample_);
}

Status Sensors::measure(In theta, In tau_J, Out theta_meas, Out tau_J_meas) noexcept {
  if (theta.size() != n_ || tau_J.size() != n_ || theta_meas.size() != n_ || tau_J_meas.size() != n_)
    return Status::wrong_size;
  if (!theta.allFinite() || !tau_J.allFinite()) return Status::not_finite;
  // sample now, read the sample of delay_ticks ago
  sample(theta, tau_J, true);
  const Eigen::Ref<const Eigen::VectorXd> out = delay_.push(sample_);
  theta_meas = out.head(n_);
  tau_J_meas = out.tail(n_);
  return Status::ok;
}

bool Sensors::saturate(Out tau) const noexcept {
  if (!config_.saturate) return false;
  bool clamped = false;
  for (int j = 0; j < n_ && j < tau.size(); ++j) {
    if (std::isfinite(tau_max_[j]) && std::abs(tau[j]) > tau_max_[j]) {
      tau[j] = std::copysign(tau_max_[j], tau[j]);
      clamped = true;
    }
  }
  return clamped;
}

}  // namespace safereflex
