// The library's default constants, named once: the paper's gains and experiment (SPEC §3) and
// the rules the configuration defaults follow. Python exports them as safereflex.defaults.*;
// nothing else writes these numbers down.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>

namespace safereflex {

// The elastic pipeline's reaction strategies (paper Sect. IV, SPEC §2; the table in
// rt/elastic_pipeline.hpp says what each does). The values are the paper's numbers.
enum class Strategy : std::uint8_t {
  none = 0,           // keep tracking; the states are only logged
  hold = 1,           // freeze theta_d where it was, high-gain position hold
  floating = 2,       // tau_J,d = g_bar(theta), K_P = 0: the arm floats
  reflex_torque = 3,  // tau_J,d = K_R r_EJ + g_bar(theta), K_P = 0
  admittance = 4,     // tau_J,d = g_bar(theta), theta_d_dot = K_R r_EJ integrated
};
inline constexpr int kStrategyCount = 5;
const char* to_string(Strategy s) noexcept;
// true for 0..4; anything else is not a strategy
constexpr bool is_strategy(int s) noexcept { return s >= 0 && s < kStrategyCount; }

namespace defaults {

inline constexpr double kResidualGain = 25.0;       // K_I of r (13) and r_EJ (22) [1/s]
inline constexpr double kEnergyGain = 25.0;         // k_D of sigma (11) [1/s]
inline constexpr double kThresholdFraction = 0.1;   // r_low = this * tau_max per joint [-]
inline constexpr double kRStopFraction = 0.25;      // r_stop = this * the smallest r_low [-]
inline constexpr double kReflexTorqueGain = 1.4;    // the paper's K_R of strategy 3 [-]
inline constexpr double kAdmittanceGain = 0.05;     // the paper's K_R of strategy 4 [rad/s per N m]
inline constexpr double kDissipationLinearZone = 0.05;  // the paper's eps of the braking law (III-D) [rad/s]
inline constexpr double kCollisionLevelFactor = 3.0;   // the collision level r_collision = this * r_low [-]
inline constexpr double kGuidedSpeed = 0.5;            // a guided joint's speed at the collision level [rad/s]

// r_stop below which REFLEX ends: kRStopFraction * min(r_low) [N m].
inline double r_stop(const Eigen::VectorXd& r_low) { return kRStopFraction * r_low.minCoeff(); }
// The paper's K_R for a strategy: 1.4 (3), 0.05 (4), 0 for the strategies that use none.
constexpr double reflex_gain(Strategy s) noexcept {
  return s == Strategy::reflex_torque ? kReflexTorqueGain : s == Strategy::admittance ? kAdmittanceGain : 0.0;
}

// The paper's balloon experiment (SPEC §3): the motor reference from theta_in to theta_fin [deg]
// on the 7-joint DLR-III (lwr3), the longest-path joint cruising at one of two speeds.
inline constexpr std::array<double, 7> kBalloonThetaInDeg = {60, 31, -78, 23, 158, -15, -15};
inline constexpr std::array<double, 7> kBalloonThetaFinDeg = {60, 65, -78, 53, 158, -15, -15};
inline constexpr double kBalloonSlowSpeedDeg = 10.0;   // the slow impact's cruise speed [deg/s]
inline constexpr double kBalloonFastSpeedDeg = 100.0;  // the fast impact's [deg/s]

}  // namespace defaults
}  // namespace safereflex
