// Payload estimation from still poses (../shared/PIPELINE.md §3): the mass m and the centre of
// mass c of a load fixed to the tip link (a tool, a grasped object) that the model lacks.
//
// At rest the arm's joint torque holds gravity, tau = g(q) + dg(q), and the load's share is that
// of a point mass m at the world point x = o(q) + R(q) c (o, R: the tip link frame's origin and
// axes in the world, c in that frame):
//     dg = -J_v(x)^T m gravity,   J_v(x) = J_v(o) - [R c]x J_w   (J_w: the tip link's angular rows)
// With (R c) x gravity = -[gravity]x R c this is linear in theta = (m, m c):
//     dg = A(q) theta,   A = [ -J_v(o)^T gravity ,  J_w^T [gravity]x R ]     (n x 4)
// so still samples (q_k, y_k = tau_k - g(q_k), g the model without the load) give theta by linear
// least squares over the stacked A_k: the normal equations (4 x 4, sum of A_k^T A_k) and A_k^T y_k
// are accumulated per sample, so the estimate can converge online while the arm holds still
// (after a grasp) as well as from a log. The inertia needs motion (not estimated here).
//
// Identifiability: the load's weight acts at x, so one pose shows m and the moment of the weight
// about o, i.e. the two components of R c across gravity; the component along gravity shows only
// once the tip link meets gravity at another angle. Poses that tilt the tip link differently fix
// all four. The estimate is valid when the 4 x 4 normal matrix has full numerical rank (its
// smallest eigenvalue above 1e-10 x its largest; `condition` reports the ratio).
// Uncertainties: the residual variance s^2 = |y - A theta|^2 / (N n - 4) over the samples,
// cov(theta) = s^2 (A^T A)^-1, and c = (m c) / m to first order (the delta method): they hold for
// noise independent between samples, so samples of one held pose at 1 kHz overstate the
// certainty; give a few samples per pose, or average each pose first.
//
// PayloadEstimator is a workspace: the constructor allocates; add_still, estimate and reset are
// real-time safe (no allocation, no exception, no lock; add_still does two passes over the chain,
// the gravity and the last link's pose with its Jacobian; estimate a 4 x 4 eigendecomposition).
#pragma once

#include <Eigen/Core>
#include <memory>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

struct PayloadEstimate {
  bool valid = false;      // false: no sample, or the poses do not fix (m, m c) (rank < 4)
  double mass = 0.0;       // [kg]
  Eigen::Vector3d com = Eigen::Vector3d::Zero();  // tip link frame [m] (NaN when mass <= 0)
  double mass_std = 0.0;   // [kg], one standard deviation
  Eigen::Vector3d com_std = Eigen::Vector3d::Zero();  // [m], per axis of the tip link frame
  double rms = 0.0;        // RMS of y - A theta over the samples' joint torques [N m]
  double condition = 0.0;  // of the 4 x 4 normal matrix (inf when singular)
  int samples = 0;
  // the inertia about the centre of mass, tip link frame [kg m^2], when the motion identifies it
  // (ResidualPayloadEstimator only; else has_inertia false: a point mass)
  bool has_inertia = false;
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d inertia_std = Eigen::Matrix3d::Zero();  // per entry [kg m^2]
};

// The standard deviation per axis of c = h / m from the covariance of (m, h) (4 x 4), to first
// order (the delta method: dc / d(m, h) = [-c / m, 1 / m]). Both estimators report it so.
Eigen::Vector3d com_std(double mass, const Eigen::Vector3d& com, const Eigen::Matrix4d& cov);

class PayloadEstimator {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;

  // Not real-time: allocates. The model is the arm without the load.
  explicit PayloadEstimator(std::shared_ptr<const RobotModel> model);

  const RobotModel& model() const { return dyn_.model(); }

  // --- real-time safe ---
  // One still sample: q (dof()) and the joint torque tau (dof()) that holds the arm there (the
  // measured torque, or for a residual r at rest, g(q) - r). wrong_size / not_finite as usual.
  Status add_still(In q, In tau);
  // The least-squares estimate over the samples since the last reset.
  Status estimate(PayloadEstimate& out) const;
  void reset();

 private:
  Dynamics dyn_;
  Eigen::VectorXd g_, y_;
  Eigen::Matrix<double, 6, Eigen::Dynamic> J_;
  Eigen::Matrix<double, Eigen::Dynamic, 4> A_;
  Eigen::Matrix4d AtA_ = Eigen::Matrix4d::Zero();
  Eigen::Vector4d Aty_ = Eigen::Vector4d::Zero();
  double yty_ = 0.0;
  int samples_ = 0;
  Eigen::Vector3d tip_in_link_;  // the tip link frame's origin in the last body's link frame
  Eigen::Matrix3d tip_axes_;     // the tip link frame's axes in the last body's link frame
};

}  // namespace safereflex
