#include "safereflex/sim/elastic_plant.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

#include "safereflex/dynamics/friction.hpp"
#include "safereflex/dynamics/singular.hpp"

namespace safereflex {
namespace {

const RobotModel& with_drive_checked(const RobotModel& model) {
  if (!model.has_drive())
    throw std::invalid_argument("ElasticPlant: model '" + model.name() +
                                "' has no drive parameters (B, K, D); load a drive file with "
                                "RobotModel::with_drive_file(path) or from_urdf(..., drive_file) "
                                "(format: model/drive_parameters.hpp)");
  return model;
}

std::shared_ptr<const RobotModel> with_drive_checked(std::shared_ptr<const RobotModel> model) {
  if (!model) throw std::invalid_argument("ElasticPlant: model is null");
  with_drive_checked(*model);
  return model;
}

constexpr double pi = 3.14159265358979323846;

void check_vector(const Eigen::VectorXd& v, int n, const char* name) {
  if (v.size() != n)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(n) + " values, got " +
                                std::to_string(v.size()));
  if (!v.allFinite()) throw std::invalid_argument(std::string(name) + " must be finite");
}

}  // namespace

ElasticPlant::ElasticPlant(std::shared_ptr<const RobotModel> model, int substeps, std::shared_ptr<ContactSet> contacts)
    : dyn_(with_drive_checked(std::move(model))), substeps_(substeps),
      load_(dyn_.dof(), 4 * dyn_.dof(), std::move(contacts)), rk4_(load_.size()) {
  if (substeps < 1) throw std::invalid_argument("substeps = " + std::to_string(substeps) + ": expected >= 1");
  x_.setZero(load_.size());
  load_.reset(x_);
  for (Eigen::VectorXd* v : {&q_, &qd_, &theta_, &theta_dot_, &tau_J_, &tau_spring_, &tau_link_, &tau_ext_, &tau_f_})
    v->setZero(dyn_.dof());
  split_state();
}

double ElasticPlant::omega_max(const RobotModel& model, const Eigen::VectorXd& q) {
  const DriveParameters& d = with_drive_checked(model).drive();
  const int n = model.dof();
  check_vector(q, n, "omega_max: q");
  // M(q) from a workspace on a non-owning pointer to the caller's model
  Dynamics dyn(std::shared_ptr<const RobotModel>(std::shared_ptr<const RobotModel>(), &model));
  Eigen::MatrixXd M(n, n);
  if (dyn.mass_matrix(q, M) != Status::ok) throw std::invalid_argument("omega_max: M(q) failed");
  // [K -K; -K K] v = w^2 diag(M, B) v
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(2 * n, 2 * n), I = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  const Eigen::MatrixXd K = d.K.asDiagonal();
  S << K, -K, -K, K;
  I.topLeftCorner(n, n) = M;
  I.bottomRightCorner(n, n) = d.B.asDiagonal();
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> eig(S, I, Eigen::EigenvaluesOnly);
  if (eig.info() != Eigen::Success) throw std::invalid_argument("omega_max: the eigenproblem failed (M(q) singular?)");
  return std::sqrt(std::max(eig.eigenvalues().maxCoeff(), 0.0));
}

int ElasticPlant::substeps_for(const RobotModel& model, double h, double omega_dt) {
  if (!(std::isfinite(h) && h > 0.0) || !(std::isfinite(omega_dt) && omega_dt > 0.0))
    throw std::invalid_argument("substeps_for: h = " + std::to_string(h) + " s and omega_dt = " +
                                std::to_string(omega_dt) + ": expected both finite and > 0");
  const int n = with_drive_checked(model).dof();
  // w_max over q = 0 and 32 postures drawn uniformly within the limits (clipped to [-pi, pi]);
  // mt19937's raw output is fixed by the standard, so the postures are the same everywhere
  const Eigen::VectorXd lo = model.q_min().cwiseMax(-pi), hi = model.q_max().cwiseMin(pi);
  std::mt19937 rng(20060101);
  Eigen::VectorXd q = Eigen::VectorXd::Zero(n);
  double w = omega_max(model, q);
  for (int k = 0; k < 32; ++k) {
    for (int i = 0; i < n; ++i) q[i] = lo[i] + (hi[i] - lo[i]) * (static_cast<double>(rng()) / 4294967296.0);
    w = std::max(w, omega_max(model, q));
  }
  // h / substeps <= omega_dt / w
  const double s = std::ceil(h * w / omega_dt);
  if (s > 1e8) throw std::invalid_argument("substeps_for: h = " + std::to_string(h) + " s needs more than 1e8 sub-steps");
  return std::max(1, static_cast<int>(s));
}

void ElasticPlant::set_state(const Eigen::VectorXd& q, const Eigen::VectorXd& qd, const Eigen::VectorXd& theta,
                             const Eigen::VectorXd& theta_dot, double t) {
  const int n = dyn_.dof();
  check_vector(q, n, "set_state: q");
  check_vector(qd, n, "set_state: qd");
  check_vector(theta, n, "set_state: theta");
  check_vector(theta_dot, n, "set_state: theta_dot");
  if (!std::isfinite(t)) throw std::invalid_argument("set_state: t must be finite");
  x_.head(4 * n) << q, qd, theta, theta_dot;
  load_.reset(x_);
  t_ = t;
  split_state();
}

void ElasticPlant::set_static(const Eigen::VectorXd& q, double t) {
  const int n = dyn_.dof();
  check_vector(q, n, "set_static: q");
  // theta = q + K^-1 g(q): the springs hold the links
  Eigen::VectorXd g(n);
  if (dyn_.gravity(q, g) != Status::ok) throw std::invalid_argument("set_static: g(q) failed");
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(n);
  set_state(q, zero, q + g.cwiseQuotient(drive().K), zero, t);
}

void ElasticPlant::derivative(double t, const Eigen::VectorXd& x, const Eigen::VectorXd& tau,
                              const ExternalTorque& tau_K, Eigen::VectorXd& xdot) {
  const int n = dyn_.dof();
  const DriveParameters& d = drive();
  const auto q = x.head(n), qd = x.segment(n, n), theta = x.segment(2 * n, n), theta_dot = x.segment(3 * n, n);
  // tau_J + D K^-1 tau_J_dot = K (theta - q) + D (thetad - qd)
  tau_spring_ = d.K.cwiseProduct(theta - q) + d.D.cwiseProduct(theta_dot - qd);
  // tau_K(t, q, qd, y), and the contacts' ydot into xdot's tail
  if (!load_.at(t, x, tau_K, tau_ext_, xdot))
    throw std::runtime_error("ElasticPlant: the contacts failed at t = " + std::to_string(t) + " s (state not finite?)");
  // link side: M qdd + C qd + g = tau_J + D K^-1 tau_J_dot + tau_K
  tau_link_ = tau_spring_ + tau_ext_;
  if (const Status s = dyn_.forward_dynamics(q, qd, tau_link_, xdot.segment(n, n)); s != Status::ok)
    throw std::runtime_error("ElasticPlant: forward dynamics failed at t = " + std::to_string(t) + " s: " +
                             (s == Status::singular ? kSingularMassMatrix : "state or tau_K not finite"));
  // motor side: B thetadd = tau - tau_f(thetad) - (tau_J + D K^-1 tau_J_dot)
  friction_torque(dyn_.model().friction(), theta_dot, tau_f_);
  xdot.segment(3 * n, n) = (tau - tau_f_ - tau_spring_).cwiseQuotient(d.B);
  // positions move with the velocities
  xdot.head(n) = qd;
  xdot.segment(2 * n, n) = theta_dot;
}

void ElasticPlant::step(double h, const Eigen::VectorXd& tau, const ExternalTorque& tau_K) {
  if (!(std::isfinite(h) && h > 0.0))
    throw std::invalid_argument("step: h = " + std::to_string(h) + " s: expected finite and > 0");
  check_vector(tau, dyn_.dof(), "step: tau");
  const auto xdot = [&](double t, const Eigen::VectorXd& x, Eigen::VectorXd& dx) { derivative(t, x, tau, tau_K, dx); };
  t_ = rk4_.steps(xdot, t_, h, substeps_, x_);
  if (!x_.allFinite())
    throw std::runtime_error("ElasticPlant: the state stopped being finite at t = " + std::to_string(t_) +
                             " s (sub-step too long for the joint stiffness? see substeps_for)");
  split_state();
}

void ElasticPlant::split_state() {
  const int n = dyn_.dof();
  q_ = x_.head(n);
  qd_ = x_.segment(n, n);
  theta_ = x_.segment(2 * n, n);
  theta_dot_ = x_.segment(3 * n, n);
  y_ = x_.tail(x_.size() - 4 * n);
  // tau_J = K (theta - q)
  tau_J_ = drive().K.cwiseProduct(theta_ - q_);
}

double ElasticPlant::energy() {
  // E = T + U + 1/2 (theta-q)^T K (theta-q) + 1/2 thetad^T B thetad
  double T = 0.0, U = 0.0;
  if (dyn_.kinetic_energy(q_, qd_, T) != Status::ok || dyn_.potential_energy(q_, U) != Status::ok)
    throw std::runtime_error("ElasticPlant::energy: the dynamics failed");
  return T + U + 0.5 * (theta_ - q_).dot(tau_J_) + 0.5 * theta_dot_.dot(drive().B.cwiseProduct(theta_dot_));
}

}  // namespace safereflex
