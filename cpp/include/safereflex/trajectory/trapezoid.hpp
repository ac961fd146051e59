// A synchronised trapezoidal velocity profile from q_start to q_end (paper Sect. V: the motor
// reference theta_d of the balloon experiment, cruise 10 or 100 deg/s).
//
// The joint with the longest path sets the timing: it accelerates at a_max to v_cruise, cruises,
// and decelerates at a_max (a triangle when the path is too short to reach v_cruise). Every other
// joint follows the same normalised profile s(t) in [0, 1], q(t) = q_start + s(t) (q_end -
// q_start), so all joints start and arrive together and the path is a straight line in joint
// space. Units: rad, rad/s, rad/s^2 (or m for prismatic joints).
//
//   s(t): 0 <= t < T_a:          s = 1/2 A t^2
//         T_a <= t < T - T_a:    s = 1/2 A T_a^2 + V (t - T_a)
//         T - T_a <= t < T:      s = 1 - 1/2 A (T - t)^2
//   with V = v/L, A = a/L for the longest path L and v the reached speed (v_cruise or the
//   triangle's peak sqrt(a L)). Before the start the profile holds q_start, after T it holds q_end.
//
// Real-time: construction validates (throws std::invalid_argument) and allocates; sample() is
// real-time safe.
#pragma once

#include <Eigen/Core>

namespace safereflex {

class TrapezoidProfile {
 public:
  using Out = Eigen::Ref<Eigen::VectorXd>;

  // t_start [s]: when the motion begins.
  TrapezoidProfile(const Eigen::VectorXd& q_start, const Eigen::VectorXd& q_end, double v_cruise, double a_max,
                   double t_start = 0.0);

  // Position, velocity and acceleration at time t [s]; outputs sized like q_start.
  void sample(double t, Out q, Out qd, Out qdd) const;

  double duration() const { return T_; }        // T [s] from t_start to arrival
  double t_start() const { return t0_; }
  const Eigen::VectorXd& start() const { return q0_; }  // q_start
  double accel_time() const { return T_a_; }    // T_a [s]
  double peak_speed() const { return v_peak_; } // of the longest-path joint [rad/s]

 private:
  Eigen::VectorXd q0_, dq_;
  double t0_ = 0.0, T_ = 0.0, T_a_ = 0.0, V_ = 0.0, A_ = 0.0, v_peak_ = 0.0;
};

}  // namespace safereflex
