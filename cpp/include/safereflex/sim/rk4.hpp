// One classical Runge-Kutta (RK4) step for x' = f(t, x), shared by the plants in sim/:
//
//   k1 = f(t, x),                 k2 = f(t + dt/2, x + dt/2 k1),
//   k3 = f(t + dt/2, x + dt/2 k2), k4 = f(t + dt, x + dt k3),
//   x <- x + dt/6 (k1 + 2 k2 + 2 k3 + k4)                       (local error O(dt^5))
//
// `Rk4` owns the stage vectors, sized once (the constructor allocates); step() allocates
// nothing and is real-time safe if f is. f is called as f(double t, const Eigen::VectorXd& x,
// Eigen::VectorXd& xdot) with x and xdot of size(), and must fill all of xdot.
// Stability on an undamped mode of angular frequency w needs w dt < 2.8; accuracy wants far
// less (the energy of that mode decays by about (w dt)^6 / 144 per step).
#pragma once

#include <Eigen/Core>

namespace safereflex {

class Rk4 {
 public:
  // Not real-time: allocates the stage vectors for states of n entries.
  explicit Rk4(Eigen::Index n = 0) : k1_(n), k2_(n), k3_(n), k4_(n), x_stage_(n) {}

  Eigen::Index size() const { return k1_.size(); }

  // Advance x (size()) from t to t + dt in place. Real-time safe if f is.
  template <class F>
  void step(F&& f, double t, double dt, Eigen::VectorXd& x) {
    // the four slopes
    f(t, x, k1_);
    x_stage_ = x + 0.5 * dt * k1_;
    f(t + 0.5 * dt, x_stage_, k2_);
    x_stage_ = x + 0.5 * dt * k2_;
    f(t + 0.5 * dt, x_stage_, k3_);
    x_stage_ = x + dt * k3_;
    f(t + dt, x_stage_, k4_);
    // x <- x + dt/6 (k1 + 2 k2 + 2 k3 + k4)
    x += dt / 6.0 * (k1_ + 2.0 * k2_ + 2.0 * k3_ + k4_);
  }

  // Advance x from t to t + h by `substeps` equal steps (t + s h / substeps after step s);
  // returns the new time. Real-time safe if f is.
  template <class F>
  double steps(F&& f, double t, double h, int substeps, Eigen::VectorXd& x) {
    const double dt = h / substeps;
    for (int s = 0; s < substeps; ++s) {
      step(f, t, dt, x);
      t += dt;
    }
    return t;
  }

 private:
  Eigen::VectorXd k1_, k2_, k3_, k4_, x_stage_;
};

}  // namespace safereflex
