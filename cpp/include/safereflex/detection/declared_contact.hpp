// Declared contacts (PIPELINE.md §2): a task says where it expects contact — a tool pressing on
// a surface, a part pushed into a fixture — and a contact inside its declaration is not a
// collision; any other contact while a declaration is active, or the declared one beyond its
// force bound or out of its direction cone, still is.
//
// ---- What a declaration is -----------------------------------------------------------------
//   link, point   the link (0-based body index, model.bodies()) and the point on it, in its URDF
//                 link frame [m]: the tool point, or the centre of the region of the link expected
//                 to touch
//   direction,    the force the environment is expected to apply ON THE ARM at the point, in the
//   cone          world frame (a unit vector), within `cone` [rad] of it (pi: any direction)
//   force_max     the bound on that force [N]
//   t_begin,      the time window on the pipeline's clock (tick * period) [s]
//   t_end
//   fit_tolerance how well a force at the point must explain the residual:
//                 ||J^T F - r|| <= fit_tolerance ||r||
//
// ---- The test, each sample with the collision flag up -----------------------------------------
// For every active declaration (t in its window) the force at its point is estimated from the
// residual, F = argmin ||J_v^T F - r|| (detection/identification.hpp, damped least squares over
// the joints up to the link). The contact is inside the declaration when
//   - it is not beyond the link: the isolated link (15) is <= link (a contact on the tool loads
//     joints up to the last, but the last ones may stay under their thresholds),
//   - a force at the point explains the residual within fit_tolerance (default 0.1; a contact
//     elsewhere on the arm does not, as far as the joints tell them apart: on the lwr3 in the
//     balloon posture a push on the forearm is explained by a force at the flange with a relative
//     fit residual of 0.135, a flange force by 1e-15; a real arm's model error raises both, so
//     check the tolerance on logged presses),
//   - F is within `cone` of `direction`, and |F| <= force_max.
// A contact inside a declaration: class intended, rule `declared`, and the arm stays in NORMAL
// (its task expects it). A contact while some declaration is active but inside none: class
// collision, rule `undeclared` (outside every declaration, or beyond its bound): the reflex. The
// class follows the contact sample by sample: a declared press that grows past its bound becomes
// a collision at once, and stays one until the episode ends (rt/safety_frame.hpp). Without an
// active declaration the classifier's own rules decide.
//
// Real-time: the constructor validates and allocates; set(), clear(), active() and match()
// allocate nothing and never throw (set() refuses a bad declaration with a Status instead).
#pragma once

#include <Eigen/Core>
#include <array>
#include <limits>
#include <memory>
#include <vector>

#include "safereflex/common.hpp"
#include "safereflex/detection/identification.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

inline constexpr int kMaxDeclaredContacts = 4;  // slots a pipeline holds

struct DeclaredContact {
  int link = -1;                                            // 0-based body index; -1: an empty slot
  Eigen::Vector3d point = Eigen::Vector3d::Zero();          // on the link, in its frame (URDF) [m]
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();     // expected force on the arm, world frame (normalized)
  double cone = 3.141592653589793;                          // half angle [rad] in (0, pi]
  double force_max = std::numeric_limits<double>::infinity();  // [N] > 0
  double t_begin = 0.0;                                     // [s]
  double t_end = std::numeric_limits<double>::infinity();  // [s] > t_begin
  double fit_tolerance = 0.1;                               // (0, 1]

  // ok, or wrong_size (link outside [0, dof)), not_finite (NaN/Inf in point or direction),
  // bad_value (direction of zero length, cone outside (0, pi], force_max <= 0, t_end <= t_begin,
  // fit_tolerance outside (0, 1]). Real-time safe.
  Status check(int dof) const noexcept;
  // The same as a ConfigError naming the field and the value (not real-time).
  void validate(int dof) const;
};

// At most kMaxDeclaredContacts, each valid: throws ConfigError "declared[i].field" otherwise.
void validate_declared(const std::vector<DeclaredContact>& declared, int dof);

// The outcome of match() at one sample.
struct DeclaredMatch {
  bool any_active = false;  // some declaration's window holds t
  int slot = -1;            // the declaration the contact is inside, or -1
  double force = 0.0;       // |F| at the first active declaration tested [N]
  double angle = 0.0;       // its angle to the declared direction [rad]
  double fit = 0.0;         // ||J^T F - r|| / ||r|| there [-]
};

class DeclaredContacts {
 public:
  // initial: the declarations of the configuration (validate_declared: throws ConfigError), in
  // slots 0, 1, ... Allocates.
  DeclaredContacts(std::shared_ptr<const RobotModel> model, const std::vector<DeclaredContact>& initial);

  // Put c into slot (0 .. kMaxDeclaredContacts - 1), replacing what was there: wrong_size for a
  // slot out of range, else c.check()'s status (the slot is unchanged unless ok).
  Status set(int slot, const DeclaredContact& c) noexcept;
  void clear(int slot) noexcept;  // an out-of-range slot is ignored
  void clear() noexcept;
  const DeclaredContact& at(int slot) const noexcept { return slots_[static_cast<std::size_t>(slot)]; }
  bool active(double t) const noexcept;

  // The test above for a contact at time t [s] with the residual r, at q, isolated to
  // isolated_link (-1 when none).
  DeclaredMatch match(double t, ConstVec q, ConstVec r, int isolated_link) noexcept;

 private:
  int n_;
  std::array<DeclaredContact, kMaxDeclaredContacts> slots_;
  ContactIdentifier identifier_;
  ContactEstimate estimate_;
};

}  // namespace safereflex
