#include "safereflex/dynamics/friction.hpp"

namespace safereflex {

void friction_torque(const FrictionParameters& f, const Eigen::Ref<const Eigen::VectorXd>& qd,
                     Eigen::Ref<Eigen::VectorXd> tau_f) {
  // tau_f = viscous qd + coulomb tanh(qd / scale) + offset
  tau_f = f.viscous.cwiseProduct(qd) +
          f.coulomb.cwiseProduct((qd.array() / f.velocity_scale.array()).tanh().matrix());
  if (f.offset.size() == tau_f.size()) tau_f += f.offset;
}

}  // namespace safereflex
