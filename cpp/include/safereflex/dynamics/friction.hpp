// Joint friction torque of the model's friction parameters (robot_model.hpp):
//   tau_f,i = viscous_i qd_i + coulomb_i tanh(qd_i / velocity_scale_i) + offset_i   [N m]
// (offset: a constant, e.g. a torque sensor's bias; none when f.offset is empty).
// Its velocity terms oppose motion: the arm obeys M qdd + C qd + g = tau - tau_f + tau_K. The
// plants (sim/) apply the offset as a real constant torque, which is what the residual then sees.
// Real-time safe (no allocation; sizes are the caller's responsibility, checked by callers).
#pragma once

#include <Eigen/Core>

#include "safereflex/model/robot_model.hpp"

namespace safereflex {

void friction_torque(const FrictionParameters& f, const Eigen::Ref<const Eigen::VectorXd>& qd,
                     Eigen::Ref<Eigen::VectorXd> tau_f);

}  // namespace safereflex
