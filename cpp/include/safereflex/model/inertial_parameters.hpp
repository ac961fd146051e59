// Inertial parameters of a rigid body as one linear vector and their physical consistency
// (../shared/PIPELINE.md §3).
//
//   pi = (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz)
// mass [kg], first moment m c [kg m] and the rotational inertia about the frame's ORIGIN
// [kg m^2] (I_o = I_com + m (|c|^2 1 - c c^T)), all in one frame; for a RobotModel body, its body
// frame (struct Body). The dynamics is linear in pi (Dynamics::observer_regressor).
//
// Physical consistency: pi is a real body iff its pseudo-inertia
//     J = [ Sigma  h ; h^T  m ],   Sigma = tr(I_o)/2 1 - I_o  (the second moment of the mass),  h = m c,
// is positive definite (Wensing, Kim, Slotine, RA-L 2017): a positive mass, a positive definite
// inertia about the centre of mass and the triangle inequalities, at once.
// Not real-time code (small fixed-size work; the model-level functions allocate).
#pragma once

#include <Eigen/Core>

#include "safereflex/model/robot_model.hpp"

namespace safereflex {

inline constexpr int kInertialParameters = 10;  // per body
using InertialVector = Eigen::Matrix<double, kInertialParameters, 1>;

// pi of a body given by its mass [kg], centre of mass [m] and inertia about the centre of mass
// [kg m^2], in one frame.
InertialVector inertial_parameters(double mass, const Eigen::Vector3d& com, const Eigen::Matrix3d& I_com);
// pi of a model body, in its body frame.
InertialVector inertial_parameters(const Body& body);
// All bodies' pi, stacked in body order (10 dof() entries): what observer_regressor multiplies.
Eigen::VectorXd inertial_parameters(const RobotModel& model);

struct RigidBodyInertia {
  double mass = 0.0;                                   // [kg]
  Eigen::Vector3d com = Eigen::Vector3d::Zero();        // [m] (NaN when mass <= 0)
  Eigen::Matrix3d I_com = Eigen::Matrix3d::Zero();      // about the centre of mass [kg m^2]
};
// The inverse of inertial_parameters(mass, com, I_com).
RigidBodyInertia rigid_body_inertia(const InertialVector& pi);
// `body` with a second rigid body added, mass m, centre of mass c and inertia about it Ic, both in
// body's frame: the combined mass, centre of mass and inertia about it (parallel-axis theorem).
// The one merge of the library: fixed URDF links into their body, a payload into the last one
// (RobotModel::with_payload, Dynamics::set_payload). Real-time safe (fixed-size work).
RigidBodyInertia merged(const RigidBodyInertia& body, double m, const Eigen::Vector3d& c, const Eigen::Matrix3d& Ic);

// A load fixed to the tip link (a tool, a grasped object): its mass, centre of mass and inertia
// about it, in the tip link's frame (the URDF frame of the chain's last link); I_com zero is a
// point mass, Payload{} (mass 0) none. What RobotModel::with_payload loads into a model and
// Dynamics::set_payload / the pipelines' set_payload switch at run time.
using Payload = RigidBodyInertia;

Eigen::Matrix4d pseudo_inertia(const InertialVector& pi);
// The smallest eigenvalue of the pseudo-inertia [kg m^2]: > 0 exactly for a real body.
double consistency_margin(const InertialVector& pi);

}  // namespace safereflex
