#include "safereflex/dynamics/payload_estimator.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

namespace safereflex {

PayloadEstimator::PayloadEstimator(std::shared_ptr<const RobotModel> model)
    : dyn_(std::move(model)), g_(dyn_.dof()), y_(dyn_.dof()), J_(6, dyn_.dof()), A_(dyn_.dof(), 4) {
  const RobotModel& m = dyn_.model();
  const Body& last = m.bodies().back();
  // the tip link frame in the last body's frame is (tip_rotation, tip_translation); in the last
  // body's link frame (what point_jacobian and link_pose use) it is R_link^T (...)
  tip_in_link_ = last.R_link.transpose() * (m.tip_translation() - last.p_link);
  tip_axes_ = last.R_link.transpose() * m.tip_rotation();
}

void PayloadEstimator::reset() {
  AtA_.setZero();
  Aty_.setZero();
  yty_ = 0.0;
  samples_ = 0;
}

Status PayloadEstimator::add_still(In q, In tau) {
  const int n = dyn_.dof();
  if (q.size() != n || tau.size() != n) return Status::wrong_size;
  if (!q.allFinite() || !tau.allFinite()) return Status::not_finite;
  Eigen::Matrix3d R;
  Eigen::Vector3d o;
  if (Status st = dyn_.gravity(q, g_); st != Status::ok) return st;
  // the last link's pose and the Jacobian of its frame origin from one kinematics pass, the
  // linear rows then moved to the tip link's origin d away: J_v + J_w x d, column by column
  if (Status st = dyn_.link_pose(q, n - 1, R, o, J_); st != Status::ok) return st;
  const Eigen::Vector3d d = R * tip_in_link_;
  for (int j = 0; j < n; ++j) J_.col(j).tail<3>() += J_.col(j).head<3>().cross(d);
  const Eigen::Vector3d& gravity = dyn_.model().gravity();
  const Eigen::Matrix3d R_tip = R * tip_axes_;  // the tip link's axes in the world
  Eigen::Matrix3d gx_R;  // [gravity]x R_tip, a column at a time
  for (int i = 0; i < 3; ++i) gx_R.col(i) = gravity.cross(R_tip.col(i));
  A_.col(0).noalias() = -J_.bottomRows<3>().transpose() * gravity;
  A_.rightCols<3>().noalias() = J_.topRows<3>().transpose() * gx_R;
  y_ = tau - g_;
  AtA_.noalias() += A_.transpose() * A_;
  Aty_.noalias() += A_.transpose() * y_;
  yty_ += y_.squaredNorm();
  ++samples_;
  return Status::ok;
}

Status PayloadEstimator::estimate(PayloadEstimate& out) const {
  out = PayloadEstimate{};
  out.samples = samples_;
  if (samples_ == 0) return Status::ok;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(AtA_);
  const Eigen::Vector4d lambda = eig.eigenvalues();  // ascending
  const double inf = std::numeric_limits<double>::infinity();
  out.condition = lambda[0] > 0.0 ? lambda[3] / lambda[0] : inf;
  if (!(lambda[0] > 1e-10 * lambda[3])) return Status::ok;
  const Eigen::Matrix4d inverse = eig.eigenvectors() * lambda.cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  const Eigen::Vector4d theta = inverse * Aty_;
  // |y - A theta|^2 = y'y - 2 theta' A'y + theta' A'A theta, summed over the samples
  const double rss = std::max(0.0, yty_ - 2.0 * theta.dot(Aty_) + theta.dot(AtA_ * theta));
  const int equations = samples_ * dyn_.dof();
  out.rms = std::sqrt(rss / equations);
  const double s2 = equations > 4 ? rss / (equations - 4) : 0.0;
  const Eigen::Matrix4d cov = s2 * inverse;
  out.valid = true;
  out.mass = theta[0];
  out.mass_std = std::sqrt(std::max(0.0, cov(0, 0)));
  if (!(theta[0] > 0.0)) {
    out.com.setConstant(std::numeric_limits<double>::quiet_NaN());
    out.com_std.setConstant(std::numeric_limits<double>::quiet_NaN());
    return Status::ok;
  }
  out.com = theta.tail<3>() / theta[0];
  out.com_std = com_std(theta[0], out.com, cov);
  return Status::ok;
}

Eigen::Vector3d com_std(double mass, const Eigen::Vector3d& com, const Eigen::Matrix4d& cov) {
  Eigen::Matrix<double, 3, 4> G;
  G.col(0) = -com / mass;
  G.rightCols<3>() = Eigen::Matrix3d::Identity() / mass;
  return (G * cov * G.transpose()).diagonal().cwiseMax(0.0).cwiseSqrt();
}

}  // namespace safereflex
