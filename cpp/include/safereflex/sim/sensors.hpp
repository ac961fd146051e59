// The DLR-III's joint sensors as the simulator sees them, between the plant and the pipeline:
// motor encoders (theta) and joint torque sensors (tau_J), sampled at every joint tick
// (333 us), plus a measurement delay line and the plant-side actuator clamp.
//
//   encoder       theta_meas = round(theta G c / (2 pi)) 2 pi / (c G)
//                 G the gear ratio (model.drive().gear_ratio), c the counts per motor
//                 revolution; theta is the motor position through the gear (link side) [rad],
//                 so one count is 2 pi / (c G) at the link (lwr3, c = 4096, G = 160:
//                 9.6e-6 rad). c = 0: no quantization.
//   torque        tau_J_meas = tau_J + bias + sigma w,  w ~ N(0, 1) independent per joint and tick
//                 [N m]. w comes from a std::mt19937_64 seeded with `seed` through Box-Muller on
//                 its raw 64-bit output (not std::normal_distribution, whose algorithm differs
//                 between standard libraries), so a seed gives the same noise everywhere.
//   delay         the pipeline gets the sample taken delay_ticks joint ticks earlier (FIFO,
//                 preallocated). Until that many samples exist it gets the first one (the
//                 line starts full of the sample given to reset()).
//   actuator      tau_applied = clamp(tau_cmd, -tau_max, tau_max) (model.limits().tau_max), on
//                 the plant side; the pipeline clamps its command already.
// Velocities are not measured: the pipeline differentiates theta and tau_J itself (backward
// differences for (25), the centred differentiator for r_EJ), so the simulated controller sees
// the quantization and noise through its own differentiators.
//
// The paper's 4-6 ms communication delay sits between the high level (observer, supervisor)
// and the joints, inside the pipeline (ElasticPipelineConfig). delay_ticks here is a delay of
// the measurements themselves (sensor-side), 0 by default.
//
// Real-time: construction and validate() allocate / throw std::invalid_argument naming the
// field; reset(), measure() and saturate() allocate nothing and throw nothing.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <random>

#include "safereflex/model/robot_model.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

struct SensorConfig {
  double encoder_counts = 0.0;    // counts per motor revolution [-], >= 0; 0: ideal
  Eigen::VectorXd torque_noise;   // (N,) standard deviation [N m], >= 0; empty: none
  Eigen::VectorXd torque_bias;    // (N,) [N m]; empty: none
  int delay_ticks = 0;            // measurement delay [joint ticks], >= 0
  std::uint64_t seed = 1;         // of the torque noise
  bool saturate = true;           // clamp the applied motor torque to +-tau_max

  // Our choice of a DLR-III-like set (not published): 4096 counts per motor revolution,
  // 0.1 N m torque noise on every joint, no bias, no delay.
  static SensorConfig typical(const RobotModel& model);
  // Throws ConfigError (field `where`.field, index the joint) naming the field, the joint and the value.
  void validate(const RobotModel& model, const char* where = "sensors") const;
};

// theta_meas = round(theta G c / (2 pi)) 2 pi / (c G); c = 0 returns theta. Real-time safe.
double quantize_encoder(double theta, double gear_ratio, double counts) noexcept;

// Standard normal numbers from a std::mt19937_64 by Box-Muller (pairs; the second is kept).
class GaussianNoise {
 public:
  explicit GaussianNoise(std::uint64_t seed) : rng_(seed) {}
  double operator()() noexcept;  // N(0, 1)
  void seed(std::uint64_t s) noexcept { rng_.seed(s), have_spare_ = false; }

 private:
  std::mt19937_64 rng_;
  double spare_ = 0.0;
  bool have_spare_ = false;
};

// A fixed delay of d samples for vectors of n values: push(x) returns the value pushed d calls
// earlier (d = 0: x itself). Preallocated ring of d + 1 columns.
class DelayLine {
 public:
  DelayLine(Eigen::Index n, int delay);  // allocates; throws for n < 0 or delay < 0
  void reset(const Eigen::Ref<const Eigen::VectorXd>& x) noexcept;  // fill the line with x
  const Eigen::Ref<const Eigen::VectorXd> push(const Eigen::Ref<const Eigen::VectorXd>& x) noexcept;
  int delay() const noexcept { return static_cast<int>(ring_.cols()) - 1; }

 private:
  Eigen::MatrixXd ring_;  // n x (d + 1)
  Eigen::Index head_ = 0;  // the column written next
};

class Sensors {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;
  using Out = Eigen::Ref<Eigen::VectorXd>;

  Sensors(std::shared_ptr<const RobotModel> model, const SensorConfig& config);  // validates, allocates

  // Restart: reseed the noise and fill the delay line with the noiseless sample of (theta,
  // tau_J) (quantized, with bias). Real-time safe.
  void reset(In theta, In tau_J) noexcept;
  // One joint tick: the true motor positions theta [rad] and joint torques tau_J [N m] (N,) in,
  // what the pipeline reads out (quantized, noisy, delayed). wrong_size / not_finite: outputs
  // untouched, no noise drawn.
  Status measure(In theta, In tau_J, Out theta_meas, Out tau_J_meas) noexcept;
  // Clamp tau (N,) [N m] to +-tau_max when config.saturate; true if any entry was clamped.
  bool saturate(Out tau) const noexcept;

  const SensorConfig& config() const noexcept { return config_; }

 private:
  void sample(In theta, In tau_J, bool noisy) noexcept;  // into sample_

  std::shared_ptr<const RobotModel> model_;
  SensorConfig config_;
  int n_;
  Eigen::VectorXd gear_, sigma_, bias_, tau_max_, sample_;  // sample_ = (theta_meas, tau_J_meas)
  GaussianNoise noise_;
  DelayLine delay_;
};

}  // namespace safereflex
