#include "safereflex/safety/effective_mass.hpp"

#include <cmath>
#include <limits>

namespace safereflex {

EffectiveMass::EffectiveMass(std::shared_ptr<const RobotModel> model)
    : dyn_(std::move(model)), M_(dyn_.dof(), dyn_.dof()), llt_(dyn_.dof()), J_(6, dyn_.dof()), v_(dyn_.dof()) {}

Status EffectiveMass::compute(In q, int body, const Eigen::Vector3d& point, const Eigen::Vector3d& direction,
                              double& m_R) noexcept {
  if (!direction.allFinite()) return Status::not_finite;
  const double norm = direction.norm();
  if (!(norm > 0.0)) return Status::bad_value;
  if (Status s = dyn_.point_jacobian(q, body, point, J_); s != Status::ok) return s;
  if (Status s = dyn_.mass_matrix(q, M_); s != Status::ok) return s;
  if (Status s = factor_mass_matrix(M_, llt_); s != Status::ok) return s;
  // v = J_p^T u; u^T J_p M^-1 J_p^T u = v^T M^-1 v = |L^-1 v|^2
  v_.noalias() = J_.bottomRows<3>().transpose() * (direction / norm);
  llt_.matrixL().solveInPlace(v_);
  const double inverse = v_.squaredNorm();
  m_R = inverse > 0.0 ? 1.0 / inverse : std::numeric_limits<double>::infinity();
  return Status::ok;
}

}  // namespace safereflex
