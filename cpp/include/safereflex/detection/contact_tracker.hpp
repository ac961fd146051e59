// Contact tracking: the localiser (localization.hpp) run through a contact, as both pipelines
// run it (rt/safety_frame.hpp), and as the batch detection over a log does.
//
// While the collision flag is up, the contact on the isolated link (15) or a more distal one is
// localised on the tick after the flag's rise and then every `every`-th tick (never on the rise
// itself: that tick sends the reaction, which nothing may delay) (ContactLocalizer::update_from:
// the candidates' fits accumulated since the rise, so a persistent contact seen from changing
// configurations narrows down; temporal = false: localize_from, the current sample alone). The
// rise resets the accumulation. Between localisations, after one that finds nothing, and after
// the flag has dropped, the report holds the last estimate (its tick says when it was made),
// until the next rise.
// strongest() is the contact's estimate for an event: the last one made while ||r|| was at least
// half its largest value since the rise (after a contact ends the residual decays through its
// filter, and so does the force it implies).
//
// Cost: a localising tick costs what update_from costs (docs/performance.md, bench parts
// ContactLocalizer::*; tens to hundreds of us on a 7-joint arm, more the more proximal the
// isolated link); the others cost nothing. `every` lowers the rate, not the cost of a localising
// tick: at 1 kHz, every = 10 localises at 100 Hz. On the elastic pipeline the high level runs
// inside a joint tick, so a localising tick must fit the joint-level period (333 us at 3 kHz):
// today it does not (docs/performance.md).
//
// Real-time: the constructor validates and allocates (the localiser's workspace, only when
// enabled); update() and reset() allocate nothing, throw nothing, lock nothing, and do bounded
// work (one localisation at most per call).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <optional>

#include "safereflex/common.hpp"
#include "safereflex/detection/collision_detector.hpp"
#include "safereflex/detection/localization.hpp"
#include "safereflex/model/robot_model.hpp"

namespace safereflex {

struct TrackingConfig {
  bool enabled = false;        // off by default: a localising tick costs far more than a tick
  int every = 10;              // >= 1: localise the detection after the rise and every `every`-th one
                               // while flagged (rigid: every tick; elastic: every high-level tick)
  bool temporal = true;        // accumulate over the contact (true) or one sample at a time
  LocalizationOptions options;  // the localiser's (localization.hpp)

  // Throws ConfigError naming the field: every < 1, a bad option, or enabled on a model without
  // collision geometry on any link (nothing to localise on).
  void validate(const RobotModel& model) const;
};

// The estimate as the tick structs carry it (plain arrays: no allocation to copy).
struct ContactReport {
  bool found = false;          // an estimate of the current or last contact
  bool ambiguous = true;       // ContactLocation::ambiguous
  int link = -1;               // 0-based body index (as isolated_link), -1: none
  std::uint32_t candidate_links = 0;  // bit l: link l fits as well (localization.hpp), the answer the most proximal
  bool link_ambiguous = false;  // more than one: the residual cannot tell those links apart
  std::int64_t tick = -1;      // the tick it was made at, -1: none since the start / the last rise
  int samples = 0;             // samples accumulated into it
  double point[3] = {};        // in the link's URDF frame [m]
  double point_world[3] = {};  // [m]
  double force[3] = {};        // world frame, on the arm [N]
  double fit_residual = 0.0;   // ||r - J_p^T F|| [N m]
};

class ContactTracker {
 public:
  ContactTracker(std::shared_ptr<const RobotModel> model, const TrackingConfig& config);

  bool enabled() const noexcept { return localizer_.has_value(); }
  const TrackingConfig& config() const noexcept { return config_; }

  // One tick: the detector's verdict d on the residual r at the link position q. true when it
  // localised at this tick. Disabled: does nothing.
  bool update(std::int64_t tick, ConstVec q, ConstVec r, const Detection& d) noexcept;
  // No estimate, nothing accumulated (a restart of the observers).
  void reset() noexcept;

  const ContactReport& report() const noexcept { return report_; }
  const ContactLocation& strongest() const noexcept { return strongest_; }  // see the header
  std::int64_t strongest_tick() const noexcept { return strongest_tick_; }  // -1: none

 private:
  TrackingConfig config_;
  std::optional<ContactLocalizer> localizer_;
  ContactLocation strongest_;
  ContactReport report_;
  std::int64_t strongest_tick_ = -1;
  double peak_norm_ = 0.0;       // the largest ||r|| since the rise [N m]
  std::int64_t since_rise_ = 0;  // flagged ticks since the rise
};

}  // namespace safereflex
