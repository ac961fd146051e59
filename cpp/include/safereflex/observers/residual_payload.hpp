// A payload on the tip link estimated from the momentum residual, while the arm moves or holds
// still (../shared/PIPELINE.md §3): the mass, the centre of mass and, when the motion excites it,
// the inertia of a load the model lacks. Streaming and real-time safe, so it runs online (a
// pipeline's estimate after a grasp) as well as over a log (safereflex.estimate_payload).
//
// ---- The regression -------------------------------------------------------------------------
// The residual is linear in the model's parameters (residual_regressor.hpp). A load with the 10
// inertial parameters pi (inertial_parameters.hpp order; here in the TIP LINK's frame: m, m c,
// the inertia about the tip link's origin) added to the last body changes the residual by
// Phi_k pi, where Phi runs the residual's own recursion on that body's regressor columns
// (Dynamics::body_regressor, moved to the tip frame by the fixed rigid transform T), per joint i:
//     Phi_k = e^{-K h} Phi_k-1 + (1 - e^{-K h}) [ Y_p,k - Y_p,k-1 - h/2 (Y_h,k + Y_h,k-1) ] T / h,
// from Phi = 0 at start(). With no contact the loaded model's residual only decays from its value
// r_s at the start:  r_k + Phi_k pi = e_k,  e_k = e^{-K h} e_k-1,  e_s = r_s.  So z_k = e_k - r_k =
// Phi_k pi is linear least squares in pi over the samples since start(); the 10 x 10 normal
// equations accumulate per sample. No acceleration, no filter; still samples count too (gravity
// fixes m and m c there). r is the residual of whatever model the observer runs (bare, or with a
// payload already): the estimate is the load ADDED to it.
//
// ---- The estimate ---------------------------------------------------------------------------
// estimate(): with the parameters scaled by typical sizes (1 kg, 0.1 kg m, 0.01 kg m^2), the full
// 10-parameter solution is taken when every rotational parameter's standard error is below a
// quarter of the largest inertia entry (at least 1e-4 kg m^2) and the body it gives is real
// (pseudo-inertia positive definite): mass, com and inertia. Otherwise the motion did not identify
// the inertia and the load is fitted as a point mass, pi(m, h) = (m, h, I_o = (|h|^2 1 - h h^T)/m),
// by Gauss-Newton on the same normal equations (at most 20 steps of a 4 x 4 solve), has_inertia
// false. Uncertainties: s^2 = |z - Phi pi|^2 / (N n - p) per equation, cov = s^2 (normal matrix)^-1
// times 2 / (K_I h) (the residual is correlated over 2 / K_I: K_I h / 2 independent samples per
// sample), c = h / m by the delta method; the inertia's by entry, about the origin's (its com
// shift neglected). current() is the cheap per-tick answer: the full ridge-regularised solution
// (a 10 x 10 LDLT), for the corrected residual r + Phi pi.
//
// Real-time: the constructor allocates (std::invalid_argument for a bad gain); start(), add(),
// current(), corrected() and estimate() allocate nothing and throw nothing (add: one O(N)
// body-regressor pass plus O(N) x 10 x 10; estimate: a 10 x 10 eigendecomposition and a bounded
// Gauss-Newton).
#pragma once

#include <Eigen/Core>
#include <memory>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/dynamics/payload_estimator.hpp"
#include "safereflex/model/inertial_parameters.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

class ResidualPayloadEstimator {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;
  using Out = Eigen::Ref<Eigen::VectorXd>;
  using Matrix10 = Eigen::Matrix<double, kInertialParameters, kInertialParameters>;

  // K_I: (N,) the residual's gains [1/s] (those of the observer whose r is given).
  ResidualPayloadEstimator(std::shared_ptr<const RobotModel> model, const Eigen::VectorXd& K_I);

  int dof() const { return dyn_.dof(); }
  // Start at a sample: its link position, velocity and the observer's residual there (Phi = 0).
  Status start(In q, In qd, In r);
  // One sample h [s] after the previous one, with the observer's residual at it.
  Status add(double h, In q, In qd, In r);
  // The load so far by ridge-regularised least squares (tip frame pi; zero before two samples).
  void current(InertialVector& pi) const;
  // r + Phi pi: the residual at the last sample of the model with the load pi added.
  void corrected(const InertialVector& pi, Out r_c) const;
  // The estimate over every sample since start() (see above); valid false before enough samples.
  // pi (optional): the tip-frame parameters it chose (the full fit, or the point mass; with a
  // mass <= 0, the linear fit of m, m c with no inertia), what corrected() and Phi take.
  Status estimate(PayloadEstimate& out, InertialVector* pi = nullptr) const;
  int samples() const { return samples_; }
  const Eigen::MatrixXd& Phi() const { return Phi_; }  // N x 10, tip frame

 private:
  Status columns_at(In q, In qd);  // D_ = [Y_p, Y_h] T of the last body at this sample

  Dynamics dyn_;
  Eigen::VectorXd K_I_;
  Matrix10 T_;                       // tip-frame pi -> last body's frame pi
  Eigen::MatrixXd Y_p_, Y_h_, P_, H_, P_prev_, H_prev_, Phi_;  // N x 10
  Eigen::VectorXd e_, r_, z_;
  Matrix10 A_ = Matrix10::Zero();
  InertialVector b_ = InertialVector::Zero();
  double zz_ = 0.0, h_sum_ = 0.0;
  int samples_ = 0;
  bool started_ = false;
};

}  // namespace safereflex
