// Collision or intended contact (PIPELINE.md §2): the class of each detected contact, from the
// residual r and the joint velocities qd, decided within a bounded window after the collision
// flag rises. Both pipelines run it every tick (rt/safety_frame.hpp); the class is reported and
// drives the supervisor (an intended contact is GUIDED, supervisor/supervisor.hpp), and until it is
// decided the reaction is the reflex at the flag, as without the classifier.
//
// ---- The estimate of the external torque --------------------------------------------------------
// The residual is a first-order low pass of the external joint torque tau_K: rdot = K_I (tau_K - r)
// (paper (13)). Its lag (1/K_I: 40 ms at K_I = 25) hides what the contact does in the first tens
// of ms, so the classifier inverts the filter over m samples:
//     tau_hat = r_k + (r_k - r_{k-m}) / (m h K_I)          (N,) [N m]
// (exact for a tau_K constant over the m samples; m = derivative_samples trades lag for noise).
// It is tau_K averaged over those m samples, m h / 2 late; the power and the retreat below use
// qd averaged over the same samples, so that a stiff contact's force and the arm's motion line up.
//
// ---- The physics: who does the work ------------------------------------------------------------
// The power the contact puts into the arm is P = qd^T tau_K [W]; its work since the contact began
// W = ∫ P dt [J] (from the onset: max_j |tau_hat_j| / r_th,j >= onset_fraction).
//  - A collision is with a passive body: an obstacle, a padded surface, a hand the arm clamps
//    against a table. It can only store or dissipate what the arm puts in, so W <= 0, and an
//    elastic contact holding the torque R = u^T tau_K (u = tau_hat/|tau_hat| at the flag) stores
//    E = R^2 / (2 k_q) <= -W, k_q its stiffness seen along u. Hence k_q >= k_min = R^2 / (2 (-W)):
//    when the arm retreats by s = ∫ qd^T u dt [rad] (the reflex pushes it along r), a passive
//    contact's R falls by at least min(k_min s, R) (a damped one by more; a stiffening, Hertz-like
//    one too: its local stiffness is 2p/(p+1) >= 1 times k_min).
//  - An intended contact is driven by an active source (a hand pushing, guiding): it can put
//    energy in (W > 0 once the arm yields) and its force does not fall when the arm retreats.
//  A frequency rule on r alone cannot tell a slow collision (creeping into an obstacle, clamping)
//  from a push: here the slow collision's force falls when the arm retreats, the push's does not.
//
// ---- The decision, at each sample after the flag rose ---------------------------------------------
//   impact        tau_hat went from the onset to impact_level times its threshold (max_j
//                 |tau_hat_j| / r_th,j >= impact_level) within impact_rise: a fast, broadband rise
//                 (decided at the flag, which the residual's lag brings later; 0 turns the rule
//                 off). The level keeps sensor noise, which crosses the onset on its own at low
//                 thresholds, from making a slow push look fast.
//   active_work   W > work_margin: the contact did net work on the arm -> intended
//   force_fell    R fell by fall_fraction below its peak since the flag -> collision: the arm stopped
//                 pressing (the reflex), and a passive contact's force went with it; a source's
//                 does not. This needs no retreat: a hard obstacle lets go long before the arm has
//                 backed off measurably (a creep, a clamp). R is at least about one threshold at
//                 the flag, and the noise of tau_hat (m = 8) was 0.06-0.11 thresholds per joint on
//                 the MuJoCo set's noisy runs at 3 % of tau_max, so a fall of 0.5 R is 5-8 sigma.
//                 fall_fraction 1 leaves only a fall to zero or below
//   passive_drop  the retreat is informative and R fell as a passive contact's must -> collision
//   force_holds   the retreat is informative and R did not fall so -> intended
//   window        `window` seconds after the flag without a decision -> collision (the safe side)
//   ended         the contact was over (flag down, below the onset) before a decision: collision
//                 unless W > work_margin (an obstacle knocked away, a touch too short to judge)
// The retreat s and the drop are counted from where the arm was furthest into the contact (after
// the flag it goes on advancing until the reflex turns it): there R_ref and W_ref, k_min =
// R_ref^2 / (2 max(-W_ref, work_margin)) (a contact with no work done yet predicts a drop as large
// as a stiff obstacle's), the passive drop min(k_min s, R_ref). Informative: that drop is at least
// decide_drop R_ref; fallen: R_ref - R is at least passive_fraction of it. The class stays until
// the episode ends (the flag down and every |tau_hat_j| below onset_fraction r_th,j; that sample
// still reports it); a flag that rises again in the same episode keeps the decided class. While undecided the reaction is the
// reflex (a collision's reaction starts no later than without the classifier); a soft contact
// needs the arm to retreat further before its drop is measurable, so its decision comes later.
// Every sample also reports `jump`, the largest change of tau_hat_j over the last m samples in
// units of r_th,j, in or out of an episode: the supervisor leaves GUIDED for the reflex when a
// guided contact jumps by impact_level - onset_fraction (an impact on top of the push).
//
// Real-time: the constructor validates and allocates (the m residual samples kept); reset() and
// update() allocate nothing, throw nothing and do O(N m) work.
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "safereflex/common.hpp"
#include "safereflex/detection/collision_detector.hpp"

namespace safereflex {

enum class ContactClass : std::uint8_t { none, undecided, collision, intended };
// declared / undeclared: a declared contact's test (detection/declared_contact.hpp), applied by rt/safety_frame.hpp
enum class ClassRule : std::uint8_t {
  none, impact, active_work, passive_drop, force_holds, window, ended, declared, undeclared, force_fell
};

const char* to_string(ContactClass k) noexcept;
const char* to_string(ClassRule r) noexcept;

struct ClassifierConfig {
  double onset_fraction = 0.3;    // (0, 1): the episode starts when a |tau_hat_j| passes this fraction of r_th,j
  double window = 0.1;            // [s] > 0: the decision comes at the latest this long after the flag
  double impact_rise = 0.01;      // [s] >= 0: a rise from the onset to impact_level within it is an impact (0: off)
  double impact_level = 2.0;      // >= 1: the multiple of the threshold the rise must reach (sensor noise alone does not)
  double work_margin = 0.003;     // [J] > 0: net work on the arm that counts as active
  double fall_fraction = 0.5;     // (0, 1]: R this fraction below its peak since the flag is a passive contact letting go (1: R <= 0)
  double decide_drop = 0.3;       // (0, 1]: the retreat is informative once a passive contact loses this fraction
  double passive_fraction = 0.5;  // (0, 1]: the share of the passive drop that must be seen
  int derivative_samples = 8;     // m in [1, 64]: the samples of the filter inversion

  // Throws ConfigError naming the field and the value.
  void validate() const;
};

// One sample's class.
struct Classification {
  ContactClass kind = ContactClass::none;  // none outside an episode, undecided until the decision
  ClassRule rule = ClassRule::none;      // why (none until decided)
  std::int64_t decided_tick = -1;        // tick of the decision in this episode, -1 before
  double work = 0.0;                     // W since the onset [J]
  double retreat = 0.0;                  // s since the flag [rad]
  double tau_ext_norm = 0.0;             // |tau_hat| [N m]
  double jump = 0.0;                     // max_j |tau_hat_j - its value m samples before| / r_th,j [-]:
                                         // how fast the contact force moves, in thresholds per m h
                                         // (the supervisor's escalation out of GUIDED on an impact)
};

class ContactClassifier {
 public:
  // K_I: the residual's gains (N,) [1/s]. Validates (throws ConfigError) and allocates.
  ContactClassifier(const ClassifierConfig& config, const Eigen::VectorXd& K_I);

  // Back to no episode, the residual history forgotten (a restart of the observers).
  void reset() noexcept;
  // One sample: the tick index, h [s] since the previous sample (> 0), the residual r (N,), the
  // joint velocities qd (N,), this sample's detection d and its thresholds r_th (N,). The caller
  // has checked sizes and finiteness (the detector did).
  void update(std::int64_t tick, double h, ConstVec r, ConstVec qd, const Detection& d, ConstVec r_th,
              Classification& out) noexcept;

  const ClassifierConfig& config() const noexcept { return config_; }

 private:
  enum class Phase : std::uint8_t { idle, watching, deciding, decided };
  void decide(std::int64_t tick, ContactClass kind, ClassRule rule) noexcept;

  ClassifierConfig config_;
  int n_, m_;
  Eigen::VectorXd K_I_, tau_hat_, u_, qd_mean_;
  Eigen::MatrixXd history_;     // N x m: the m previous residual samples, a ring
  Eigen::MatrixXd qd_history_;  // N x m: the m latest velocities (this one included), the same ring
  Eigen::MatrixXd tau_hat_history_;  // N x m: the m previous estimates, the same ring
  Eigen::VectorXd times_;    // their instants on the classifier's clock time_ [s]
  int head_ = 0, filled_ = 0;
  double time_ = 0.0;
  Phase phase_ = Phase::idle;
  Classification current_;
  std::int64_t onset_tick_ = -1;
  double since_onset_ = 0.0, since_flag_ = 0.0;
  double rise_ = -1.0;  // onset to tau_hat over its threshold [s], -1 before
  double deepest_ = 0.0, force_ref_ = 0.0, work_ref_ = 0.0;  // where the arm was furthest in, R and W there
  double peak_ = 0.0;  // the largest R since the flag [N m]
};

}  // namespace safereflex
