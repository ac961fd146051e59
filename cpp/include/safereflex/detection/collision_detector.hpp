// Collision detection and isolation from the momentum residual r (paper Sect. III-B, (15)).
//
// ---- Thresholds, per joint j, at every sample -------------------------------------------------
//     r_th,j = r_low,j + y_j,       y = LP_j( eps/(1-eps) |tau_j| + k_qd,j |qd_j| + k_qdd,j |qdd_d,j| )
// r_low: the static threshold (default 10 % of tau_max,j, as in the paper's experiments).
// y: the dynamic part, the bound b_j of the model error passed through the residual's own filter
// LP_j = K_I,j / (s + K_I,j) (exact step y <- e^{-K h} y + (1 - e^{-K h}) b). Why this form:
// in free motion a model error d(t) in the torque balance reaches the residual as r = LP(d), and
// since LP has a positive impulse response, |LP(d)| <= LP(|d|) whenever |d| <= b. Hence
//  - eps, the stated relative uncertainty of the inertial parameters: if the true parameters are
//    the model's times (1 + delta), |delta| <= eps, then in free motion d = tau delta/(1 + delta),
//    and |d| <= eps/(1 - eps) |tau| exactly (tau the applied torque). A payload error is not a
//    uniform scaling: there eps is a rule of thumb, not a bound.
//  - k_qd |qd|: unmodelled viscous friction; k_qdd |qdd_d|: unmodelled inertia (motor rotors,
//    payload), with the desired acceleration standing in for the unmeasured one.
// User-supplied thresholds: set_r_low() between or during samples (real-time safe).
//
// ---- The collision flag -----------------------------------------------------------------------
//  over:      some |r_j| > r_th,j, or ||r|| > r_norm_low (optional norm test).
//  collision: rises after min_samples samples in a row that are over (1 = at once; more rejects
//             single-sample spikes at the price of min_samples - 1 samples of delay); drops when
//             every |r_j| < release_fraction r_th,j and ||r|| < release_fraction r_norm_low
//             (hysteresis, so the flag does not chatter around the threshold).
//  isolated_link (15): a contact on link i (the body moved by joint i) leaves r_i+1 ... r_N ~ 0,
//             so the colliding link is the last joint over threshold; reported as the highest
//             such index seen since the flag rose (0-based; -1 when none).
//
// Real-time: construction validates and allocates (throws std::invalid_argument naming the
// field, joint and value); reset(), start(), update() and set_r_low() allocate nothing and never
// throw.
#pragma once

#include <Eigen/Core>
#include <limits>

#include "safereflex/config_error.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

struct DetectionConfig {
  Eigen::VectorXd r_low;      // (N,) static thresholds [N m], finite and > 0
  double r_norm_low = std::numeric_limits<double>::infinity();  // norm threshold [N m]; inf = off
  int min_samples = 1;        // samples in a row over threshold before the flag rises, >= 1
  double release_fraction = 0.5;  // in (0, 1]: hysteresis of the flag
  double model_uncertainty = 0.0; // eps in [0, 1): relative error of the inertial parameters
  Eigen::VectorXd k_qd;       // (N,) >= 0 [N m s/rad], or empty for none
  Eigen::VectorXd k_qdd;      // (N,) >= 0 [N m s^2/rad], or empty for none

  // r_low = fraction * tau_max (the paper: 10 %). Throws when a joint has no finite torque limit.
  static DetectionConfig from_torque_limits(const RobotModel& model, double fraction = 0.1);
  // Throws ConfigError (a std::invalid_argument) with the field ("r_low") and the joint index as
  // data and a message naming the field, the index and the value.
  void validate(int n) const;
};

// One sample's verdict.
struct Detection {
  bool over = false;       // a residual over its threshold at this sample
  bool collision = false;  // the collision flag
  bool rising = false;     // the flag rose at this sample
  int joint = -1;          // joint with the largest |r_j| / r_th,j when over, else -1
  int isolated_link = -1;  // (15) last joint over threshold since the flag rose, else -1
  double peak = 0.0;       // largest |r_j| since the flag rose (this sample's when down) [N m]
  double r_norm = 0.0;     // ||r|| [N m]
};

class CollisionDetector {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;
  // K_I: the residual's gains (N,) [1/s], for the dynamic threshold's filter.
  CollisionDetector(DetectionConfig config, const Eigen::VectorXd& K_I);

  // Flag down, dynamic part zero.
  void reset();
  // The first sample of a record (a log, or a restart without a step before it): reset(), then
  // the verdict on r against r_low alone (no time has passed: the dynamic part stays zero). It
  // counts towards min_samples like any sample. Status: wrong_size, not_finite, else ok.
  Status start(In r, Detection& out);
  // One sample: h [s] since the previous one (> 0), the residual r, and for the dynamic part
  // the joint velocities qd [rad/s], the desired accelerations qdd_d [rad/s^2] and the applied
  // torque tau [N m] of the step. Status: wrong_size, not_finite, bad_time, else ok.
  Status update(double h, In r, In qd, In qdd_d, In tau, Detection& out);
  // Replace the static thresholds (N,), each finite and > 0; wrong_size / not_finite otherwise.
  Status set_r_low(In r_low);

  const Eigen::VectorXd& threshold() const { return r_th_; }  // r_th at the last sample [N m]
  const DetectionConfig& config() const { return config_; }

 private:
  DetectionConfig config_;
  Eigen::VectorXd K_I_, y_, r_th_;
  Detection last_;
  int over_run_ = 0;  // samples in a row over threshold

  // The verdict on r against r_th_ (flag, debounce, hysteresis, (15), peak); r checked by the caller.
  void judge(In r, Detection& out);
};

}  // namespace safereflex
