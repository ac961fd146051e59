#include "safereflex/detection/contact_tracker.hpp"

#include <algorithm>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {

void TrackingConfig::validate(const RobotModel& model) const {
  if (every < 1) throw ConfigError("every", "every = " + std::to_string(every) + ": expected a tick count >= 1");
  detail::nested("options", [&] { options.validate(model.dof()); });
  if (!enabled) return;
  for (int i = 0; i < model.dof(); ++i)
    if (model.surface(i).size() > 0) return;
  throw ConfigError("enabled", "enabled = true: model " + model.name() +
                                   " has no collision geometry on any link (URDF <collision>, or RobotModel::with_collision)");
}

ContactTracker::ContactTracker(std::shared_ptr<const RobotModel> model, const TrackingConfig& config)
    : config_(detail::validated(config, *model)) {
  if (config_.enabled) localizer_.emplace(std::move(model), config_.options);
}

void ContactTracker::reset() noexcept {
  if (localizer_) localizer_->reset();
  strongest_ = ContactLocation{};
  report_ = ContactReport{};
  strongest_tick_ = -1;
  peak_norm_ = 0.0;
  since_rise_ = 0;
}

bool ContactTracker::update(std::int64_t tick, ConstVec q, ConstVec r, const Detection& d) noexcept {
  if (!localizer_) return false;
  if (d.rising) reset();
  if (!d.collision || d.isolated_link < 0) return false;
  const double norm = r.norm();
  peak_norm_ = std::max(peak_norm_, norm);
  // never at the rise itself: that tick sends the reaction, and nothing may delay it
  const bool now = since_rise_ >= 1 && (since_rise_ - 1) % config_.every == 0;
  ++since_rise_;
  if (!now) return false;
  ContactLocation loc;
  const Status s = config_.temporal ? localizer_->update_from(q, r, d.isolated_link, loc)
                                    : localizer_->localize_from(q, r, d.isolated_link, loc);
  if (s != Status::ok || !loc.found) return false;  // sizes and values were the tick's to check; an
                                                     // answer that finds nothing keeps the last one
  if (norm >= 0.5 * peak_norm_) strongest_ = loc, strongest_tick_ = tick;
  report_.found = true;
  report_.ambiguous = loc.ambiguous;
  report_.link = loc.link;
  report_.candidate_links = loc.candidate_links;
  report_.link_ambiguous = loc.link_ambiguous;
  report_.tick = tick;
  report_.samples = loc.samples;
  for (int k = 0; k < 3; ++k) {
    report_.point[k] = loc.point[k];
    report_.point_world[k] = loc.point_world[k];
    report_.force[k] = loc.force[k];
  }
  report_.fit_residual = loc.fit_residual;
  return true;
}

}  // namespace safereflex
