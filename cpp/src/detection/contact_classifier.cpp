#include "safereflex/detection/contact_classifier.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {

const char* to_string(ContactClass k) noexcept {
  switch (k) {
    case ContactClass::none: return "none";
    case ContactClass::undecided: return "undecided";
    case ContactClass::collision: return "collision";
    case ContactClass::intended: return "intended";
  }
  return "unknown";
}

const char* to_string(ClassRule r) noexcept {
  switch (r) {
    case ClassRule::none: return "none";
    case ClassRule::impact: return "impact";
    case ClassRule::active_work: return "active_work";
    case ClassRule::passive_drop: return "passive_drop";
    case ClassRule::force_holds: return "force_holds";
    case ClassRule::window: return "window";
    case ClassRule::ended: return "ended";
    case ClassRule::declared: return "declared";
    case ClassRule::undeclared: return "undeclared";
    case ClassRule::force_fell: return "force_fell";
  }
  return "unknown";
}

namespace {
void check_fraction(const char* field, double x, bool one_allowed) {
  if (!(x > 0.0 && (one_allowed ? x <= 1.0 : x < 1.0)))
    throw ConfigError(field, std::string(field) + " = " + detail::number(x) + ": expected in (0, 1" +
                                 (one_allowed ? "]" : ")"));
}
}  // namespace

void ClassifierConfig::validate() const {
  check_fraction("onset_fraction", onset_fraction, false);
  detail::check_scalar("window", window, detail::Bound::positive, "[s]");
  detail::check_scalar("impact_rise", impact_rise, detail::Bound::nonnegative, "[s]");
  if (!(impact_level >= 1.0 && std::isfinite(impact_level)))
    throw ConfigError("impact_level", "impact_level = " + detail::number(impact_level) + ": expected finite and >= 1");
  detail::check_scalar("work_margin", work_margin, detail::Bound::positive, "[J]");
  check_fraction("fall_fraction", fall_fraction, true);
  check_fraction("decide_drop", decide_drop, true);
  check_fraction("passive_fraction", passive_fraction, true);
  if (derivative_samples < 1 || derivative_samples > 64)
    throw ConfigError("derivative_samples", "derivative_samples = " + std::to_string(derivative_samples) +
                                                ": expected an integer in [1, 64]");
}

namespace {
const ClassifierConfig& validated(const ClassifierConfig& c) {
  c.validate();
  return c;
}
}  // namespace

ContactClassifier::ContactClassifier(const ClassifierConfig& config, const Eigen::VectorXd& K_I)
    : config_(validated(config)),
      n_(static_cast<int>(K_I.size())),
      m_(config.derivative_samples),
      K_I_(K_I),
      tau_hat_(Eigen::VectorXd::Zero(n_)),
      u_(Eigen::VectorXd::Zero(n_)),
      qd_mean_(Eigen::VectorXd::Zero(n_)),
      history_(Eigen::MatrixXd::Zero(n_, m_)),
      qd_history_(Eigen::MatrixXd::Zero(n_, m_)),
      tau_hat_history_(Eigen::MatrixXd::Zero(n_, m_)),
      times_(Eigen::VectorXd::Zero(m_)) {}

void ContactClassifier::reset() noexcept {
  head_ = filled_ = 0;
  time_ = 0.0;
  phase_ = Phase::idle;
  current_ = Classification{};
}

void ContactClassifier::decide(std::int64_t tick, ContactClass kind, ClassRule rule) noexcept {
  phase_ = Phase::decided;
  current_.kind = kind;
  current_.rule = rule;
  current_.decided_tick = tick;
}

void ContactClassifier::update(std::int64_t tick, double h, ConstVec r, ConstVec qd, const Detection& d, ConstVec r_th,
                               Classification& out) noexcept {
  // the filter inversion against the oldest of the m previous samples kept (fewer until m have
  // been seen)
  time_ += h;
  const int oldest = filled_ == m_ ? head_ : 0;
  if (filled_ > 0) {
    const double span = time_ - times_[oldest];
    tau_hat_ = r + (r - history_.col(oldest)).cwiseQuotient(K_I_) / span;
  } else {
    tau_hat_ = r;
  }
  double jump = 0.0;
  if (filled_ > 0)
    for (int j = 0; j < n_; ++j) jump = std::max(jump, std::abs(tau_hat_[j] - tau_hat_history_(j, oldest)) / r_th[j]);
  tau_hat_history_.col(head_) = tau_hat_;
  history_.col(head_) = r;
  times_[head_] = time_;
  qd_history_.col(head_) = qd;
  head_ = (head_ + 1) % m_;
  filled_ = std::min(filled_ + 1, m_);
  // the velocity over the same samples, so that power and retreat line up with tau_hat in time
  qd_mean_ = qd_history_.leftCols(filled_).rowwise().sum() / static_cast<double>(filled_);

  double level = 0.0;
  for (int j = 0; j < n_; ++j) level = std::max(level, std::abs(tau_hat_[j]) / r_th[j]);
  const bool onset = level >= config_.onset_fraction;

  if (phase_ == Phase::idle) current_ = Classification{};  // the last episode's class was shown once more
  if (phase_ == Phase::idle && (onset || d.collision)) {
    phase_ = Phase::watching;
    onset_tick_ = tick;
    since_onset_ = 0.0;
    rise_ = -1.0;
  }
  if (phase_ != Phase::idle) {
    current_.work += h * qd_mean_.dot(tau_hat_);
    if (tick != onset_tick_) since_onset_ += h;  // the onset sample itself took no time
    if (rise_ < 0.0 && level >= config_.impact_level) rise_ = since_onset_;  // the estimate rose to the impact level
  }
  switch (phase_) {
    case Phase::idle: break;
    case Phase::watching:
      if (d.collision) {
        phase_ = Phase::deciding;
        current_.kind = ContactClass::undecided;
        since_flag_ = 0.0;
        const double norm = tau_hat_.norm();
        if (norm > 0.0) u_ = tau_hat_ / norm;
        else u_ = r / std::max(r.norm(), 1e-300);
        force_ref_ = peak_ = u_.dot(tau_hat_);
        work_ref_ = current_.work;
        deepest_ = current_.retreat = 0.0;
        if (config_.impact_rise > 0.0 && rise_ >= 0.0 && rise_ <= config_.impact_rise)
          decide(tick, ContactClass::collision, ClassRule::impact);
      } else if (!onset && !d.over) {
        phase_ = Phase::idle;  // the onset came to nothing
        current_ = Classification{};
      }
      break;
    case Phase::deciding: {
      since_flag_ += h;
      current_.retreat += h * qd_mean_.dot(u_);
      const double force = u_.dot(tau_hat_);
      peak_ = std::max(peak_, force);
      if (current_.retreat < deepest_) {  // still advancing: the reference moves with the arm
        deepest_ = current_.retreat;
        force_ref_ = force;
        work_ref_ = current_.work;
      }
      const double k_min = force_ref_ * force_ref_ / (2.0 * std::max(-work_ref_, config_.work_margin));
      const double predicted = std::min(k_min * (current_.retreat - deepest_), force_ref_);
      if (current_.work > config_.work_margin) {
        decide(tick, ContactClass::intended, ClassRule::active_work);
      } else if (peak_ > 0.0 && peak_ - force >= config_.fall_fraction * peak_) {
        decide(tick, ContactClass::collision, ClassRule::force_fell);
      } else if (force_ref_ > 0.0 && predicted >= config_.decide_drop * force_ref_) {
        const bool fell = force_ref_ - force >= config_.passive_fraction * predicted;
        decide(tick, fell ? ContactClass::collision : ContactClass::intended,
               fell ? ClassRule::passive_drop : ClassRule::force_holds);
      } else if (since_flag_ >= config_.window) {
        decide(tick, ContactClass::collision, ClassRule::window);
      }
      break;
    }
    case Phase::decided: break;
  }
  // the episode ends when the flag is down and the contact has faded below the onset; one that
  // ends undecided is judged on its work (the arm's into a passive body, or a source's into it)
  if ((phase_ == Phase::deciding || phase_ == Phase::decided) && !d.collision && !onset) {
    if (phase_ == Phase::deciding)
      decide(tick, current_.work > config_.work_margin ? ContactClass::intended : ContactClass::collision, ClassRule::ended);
    phase_ = Phase::idle;
  }
  current_.tau_ext_norm = tau_hat_.norm();
  current_.jump = jump;
  out = current_;
  if (phase_ == Phase::watching) out.kind = ContactClass::none;  // no flag yet: nothing to classify
}

}  // namespace safereflex
