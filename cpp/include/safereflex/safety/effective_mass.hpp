// The robot's effective mass at a point of a link along a direction (issue 17, power and force
// limiting after ISO/TS 15066; ../shared/PIPELINE.md §4):
//
//     m_R = (u^T J_p(q) M(q)^-1 J_p(q)^T u)^-1
//
// J_p the linear rows of the point's Jacobian (Dynamics::point_jacobian), u the unit direction in
// the world frame. It is the mass a body hit at the point along u feels: an impulse u P there
// changes the point's speed along u by P / m_R (the arm's joints free). A point that cannot move
// along u (u^T J_p M^-1 J_p^T u = 0, e.g. on the base link) has m_R = +inf.
//
// EffectiveMass is a workspace: the constructor allocates; compute() and set_payload() are
// real-time safe (one CRBA, one N x N Cholesky, one point Jacobian: O(N^2) + O(N^3 / 6)).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <memory>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

class EffectiveMass {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;
  explicit EffectiveMass(std::shared_ptr<const RobotModel> model);  // allocates

  // m_R [kg] at q of the point (body: 0-based, as Dynamics::point_jacobian; point in that link's
  // URDF frame [m]) along direction (world frame, any length > 0). wrong_size (q, body),
  // not_finite, bad_value (a zero direction), singular (M(q) below kMassMatrixFloor); m_R is
  // untouched unless ok.
  Status compute(In q, int body, const Eigen::Vector3d& point, const Eigen::Vector3d& direction, double& m_R) noexcept;
  // The load on the tip link that M(q) includes (Dynamics::set_payload).
  Status set_payload(const Payload& load) noexcept { return dyn_.set_payload(load); }
  int dof() const { return dyn_.dof(); }

 private:
  Dynamics dyn_;
  Eigen::MatrixXd M_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
  Eigen::Matrix<double, 6, Eigen::Dynamic> J_;
  Eigen::VectorXd v_;
};

}  // namespace safereflex
