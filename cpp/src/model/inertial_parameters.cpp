#include "safereflex/model/inertial_parameters.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

namespace safereflex {
namespace {

// pi's inertia entries (xx, xy, xz, yy, yz, zz) <-> the symmetric matrix
Eigen::Matrix3d inertia_of(const InertialVector& pi) {
  Eigen::Matrix3d I;
  I << pi[4], pi[5], pi[6], pi[5], pi[7], pi[8], pi[6], pi[8], pi[9];
  return I;
}

}  // namespace

InertialVector inertial_parameters(double mass, const Eigen::Vector3d& com, const Eigen::Matrix3d& I_com) {
  const Eigen::Matrix3d I_o =
      I_com + mass * (com.squaredNorm() * Eigen::Matrix3d::Identity() - com * com.transpose());
  InertialVector pi;
  pi << mass, mass * com, I_o(0, 0), I_o(0, 1), I_o(0, 2), I_o(1, 1), I_o(1, 2), I_o(2, 2);
  return pi;
}

InertialVector inertial_parameters(const Body& body) {
  return inertial_parameters(body.mass, body.com, body.I_com);
}

Eigen::VectorXd inertial_parameters(const RobotModel& model) {
  Eigen::VectorXd pi(kInertialParameters * model.dof());
  for (int k = 0; k < model.dof(); ++k)
    pi.segment<kInertialParameters>(kInertialParameters * k) = inertial_parameters(model.bodies()[k]);
  return pi;
}

RigidBodyInertia rigid_body_inertia(const InertialVector& pi) {
  RigidBodyInertia b;
  b.mass = pi[0];
  b.com = pi[0] > 0.0 ? Eigen::Vector3d(pi.segment<3>(1) / pi[0])
                      : Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  const Eigen::Vector3d c = pi[0] > 0.0 ? b.com : Eigen::Vector3d::Zero();
  b.I_com = inertia_of(pi) - b.mass * (c.squaredNorm() * Eigen::Matrix3d::Identity() - c * c.transpose());
  return b;
}

RigidBodyInertia merged(const RigidBodyInertia& body, double m, const Eigen::Vector3d& c, const Eigen::Matrix3d& Ic) {
  if (m == 0.0 && Ic.isZero(0.0)) return body;
  const double M = body.mass + m;
  const Eigen::Vector3d com = M > 0.0 ? Eigen::Vector3d((body.mass * body.com + m * c) / M) : body.com;
  auto shift = [](double mass, const Eigen::Vector3d& d) {  // m (d.d 1 - d d^T)
    return Eigen::Matrix3d(mass * (d.squaredNorm() * Eigen::Matrix3d::Identity() - d * d.transpose()));
  };
  return {M, com, body.I_com + shift(body.mass, body.com - com) + Ic + shift(m, c - com)};
}

Eigen::Matrix4d pseudo_inertia(const InertialVector& pi) {
  const Eigen::Matrix3d I = inertia_of(pi);
  Eigen::Matrix4d J;
  J.topLeftCorner<3, 3>() = 0.5 * I.trace() * Eigen::Matrix3d::Identity() - I;
  J.topRightCorner<3, 1>() = pi.segment<3>(1);
  J.bottomLeftCorner<1, 3>() = pi.segment<3>(1).transpose();
  J(3, 3) = pi[0];
  return J;
}

double consistency_margin(const InertialVector& pi) {
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d>(pseudo_inertia(pi), Eigen::EigenvaluesOnly)
      .eigenvalues()[0];
}

}  // namespace safereflex
