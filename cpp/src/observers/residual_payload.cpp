#include "safereflex/observers/residual_payload.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

#include "../config_checks.hpp"

namespace safereflex {
namespace {

using Matrix10 = ResidualPayloadEstimator::Matrix10;
using Vector4 = Eigen::Matrix<double, 4, 1>;

// Typical sizes of a payload's parameters: 1 kg, 0.1 kg m, 0.01 kg m^2 (the scaling of the
// identifiability test and of the ridge).
InertialVector typical_sizes() {
  InertialVector s;
  s << 1.0, 0.1, 0.1, 0.1, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01;
  return s;
}

Eigen::Matrix3d inertia_of(const InertialVector& pi) {  // the 3 x 3 of pi's last six entries
  Eigen::Matrix3d I;
  I << pi[4], pi[5], pi[6], pi[5], pi[7], pi[8], pi[6], pi[8], pi[9];
  return I;
}

void set_inertia(InertialVector& pi, const Eigen::Matrix3d& I) {
  pi.tail<6>() << I(0, 0), I(0, 1), I(0, 2), I(1, 1), I(1, 2), I(2, 2);
}

// pi of a load given in frame t moved to frame b, x_b = R x_t + p: m, m c and the inertia about
// the origin (sum of m (|x|^2 1 - x x^T)) transform linearly.
InertialVector moved(const InertialVector& t, const Eigen::Matrix3d& R, const Eigen::Vector3d& p) {
  const double m = t[0];
  const Eigen::Vector3d h = R * t.segment<3>(1);
  const Eigen::Matrix3d one = Eigen::Matrix3d::Identity();
  const Eigen::Matrix3d I = R * inertia_of(t) * R.transpose() + m * (p.squaredNorm() * one - p * p.transpose()) +
                            2.0 * p.dot(h) * one - (h * p.transpose() + p * h.transpose());
  InertialVector b;
  b[0] = m;
  b.segment<3>(1) = h + m * p;
  set_inertia(b, I);
  return b;
}

// A point mass m at c = h / m about the frame's origin, and d pi / d (m, h).
InertialVector point_mass(const Vector4& x, Eigen::Matrix<double, 10, 4>& J) {
  const double m = x[0];
  const Eigen::Vector3d h = x.tail<3>();
  const Eigen::Matrix3d one = Eigen::Matrix3d::Identity();
  const Eigen::Matrix3d I = (h.squaredNorm() * one - h * h.transpose()) / m;
  InertialVector pi;
  pi[0] = m;
  pi.segment<3>(1) = h;
  set_inertia(pi, I);
  J.setZero();
  J(0, 0) = 1.0;
  J.block<3, 3>(1, 1).setIdentity();
  InertialVector d;
  set_inertia(d, -I / m);
  J.block<6, 1>(4, 0) = d.tail<6>();
  for (int a = 0; a < 3; ++a) {
    const Eigen::Vector3d e = Eigen::Vector3d::Unit(a);
    set_inertia(d, (2.0 * h[a] * one - (e * h.transpose() + h * e.transpose())) / m);
    J.block<6, 1>(4, 1 + a) = d.tail<6>();
  }
  return pi;
}

}  // namespace

ResidualPayloadEstimator::ResidualPayloadEstimator(std::shared_ptr<const RobotModel> model, const Eigen::VectorXd& K_I)
    : dyn_(std::move(model)), K_I_(K_I) {
  const int n = dyn_.dof();
  detail::check_vector("K_I", K_I, n, detail::Bound::positive, "[1/s]");
  const RobotModel& m = dyn_.model();
  for (int j = 0; j < kInertialParameters; ++j)
    T_.col(j) = moved(InertialVector::Unit(j), m.tip_rotation(), m.tip_translation());
  for (Eigen::MatrixXd* M : {&Y_p_, &Y_h_, &P_, &H_, &P_prev_, &H_prev_, &Phi_}) M->setZero(n, kInertialParameters);
  for (Eigen::VectorXd* v : {&e_, &r_, &z_}) v->setZero(n);
}

Status ResidualPayloadEstimator::columns_at(In q, In qd) {
  if (Status s = dyn_.body_regressor(q, qd, dyn_.dof() - 1, Y_p_, Y_h_); s != Status::ok) return s;
  P_.noalias() = Y_p_ * T_;
  H_.noalias() = Y_h_ * T_;
  return Status::ok;
}

Status ResidualPayloadEstimator::start(In q, In qd, In r) {
  if (r.size() != dyn_.dof()) return Status::wrong_size;
  if (!r.allFinite()) return Status::not_finite;
  if (Status s = columns_at(q, qd); s != Status::ok) return s;
  P_prev_.swap(P_);
  H_prev_.swap(H_);
  Phi_.setZero();
  e_ = r;
  r_ = r;
  A_.setZero();
  b_.setZero();
  zz_ = h_sum_ = 0.0;
  samples_ = 0;
  started_ = true;
  return Status::ok;
}

Status ResidualPayloadEstimator::add(double h, In q, In qd, In r) {
  if (!started_) return Status::not_started;
  if (!(std::isfinite(h) && h > 0.0)) return Status::bad_time;
  if (r.size() != dyn_.dof()) return Status::wrong_size;
  if (!r.allFinite()) return Status::not_finite;
  if (Status s = columns_at(q, qd); s != Status::ok) return s;
  for (int i = 0; i < dyn_.dof(); ++i) {
    const double one_minus_a = -std::expm1(-K_I_[i] * h);
    Phi_.row(i) += one_minus_a * ((P_.row(i) - P_prev_.row(i) - 0.5 * h * (H_.row(i) + H_prev_.row(i))) / h - Phi_.row(i));
    e_[i] *= 1.0 - one_minus_a;
  }
  P_prev_.swap(P_);
  H_prev_.swap(H_);
  r_ = r;
  z_ = e_ - r;
  A_.noalias() += Phi_.transpose() * Phi_;
  b_.noalias() += Phi_.transpose() * z_;
  zz_ += z_.squaredNorm();
  h_sum_ += h;
  ++samples_;
  return Status::ok;
}

void ResidualPayloadEstimator::current(InertialVector& pi) const {
  pi.setZero();
  if (samples_ < 2) return;
  // in the scaled parameters A_s = S A S; a ridge of 1e-9 of its mean eigenvalue
  const InertialVector S = typical_sizes();
  Matrix10 A_s = S.asDiagonal() * A_ * S.asDiagonal();
  const double ridge = 1e-9 * A_s.trace() / kInertialParameters + 1e-300;
  A_s.diagonal().array() += ridge;
  const Eigen::LDLT<Matrix10> ldlt(A_s);
  pi = S.asDiagonal() * ldlt.solve(S.asDiagonal() * b_);
}

void ResidualPayloadEstimator::corrected(const InertialVector& pi, Out r_c) const {
  r_c = r_;
  r_c.noalias() += Phi_ * pi;  // (no temporary)
}

Status ResidualPayloadEstimator::estimate(PayloadEstimate& out, InertialVector* chosen) const {
  out = PayloadEstimate{};
  if (chosen) chosen->setZero();
  out.samples = samples_;
  const int n = dyn_.dof();
  const int equations = samples_ * n;
  if (samples_ < 2 || equations <= kInertialParameters) return Status::ok;
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const auto rss_of = [&](const InertialVector& pi) {  // |z - Phi pi|^2 over the samples
    return std::max(0.0, zz_ - 2.0 * pi.dot(b_) + pi.dot(A_ * pi));
  };
  // correlated residual samples: K_I h / 2 independent ones per sample (at least 1)
  const double mean_h = h_sum_ / samples_, K = K_I_.mean();
  const double inflation = std::max(1.0, 2.0 / (K * mean_h));

  // 1. the full solution, with the inertia when every rotational direction is identified
  const InertialVector S = typical_sizes();
  const Matrix10 A_s = S.asDiagonal() * A_ * S.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Matrix10> eig(A_s);
  const InertialVector lambda = eig.eigenvalues();  // ascending
  if (lambda[kInertialParameters - 1] > 0.0 && lambda[0] > 1e-12 * lambda[kInertialParameters - 1]) {
    const Matrix10 inv_s = eig.eigenvectors() * lambda.cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
    const InertialVector pi = S.asDiagonal() * (inv_s * (S.asDiagonal() * b_));
    const double s2 = rss_of(pi) / (equations - kInertialParameters) * inflation;
    const InertialVector sd = (S.array() * (s2 * inv_s.diagonal()).cwiseMax(0.0).cwiseSqrt().array()).matrix();
    const RigidBodyInertia body = pi[0] > 0.0 ? rigid_body_inertia(pi) : RigidBodyInertia{};
    const double scale = std::max(body.I_com.cwiseAbs().maxCoeff(), 1e-4);
    if (pi[0] > 0.0 && consistency_margin(pi) > 0.0 && sd.tail<6>().maxCoeff() < 0.25 * scale) {
      const Eigen::Matrix4d cov = s2 * (S.head<4>().asDiagonal() * inv_s.topLeftCorner<4, 4>() * S.head<4>().asDiagonal());
      out.valid = true;
      out.has_inertia = true;
      out.mass = body.mass;
      out.com = body.com;
      out.inertia = 0.5 * (body.I_com + body.I_com.transpose());
      out.inertia_std = inertia_of(sd);
      out.mass_std = std::sqrt(std::max(0.0, cov(0, 0)));
      out.com_std = com_std(body.mass, body.com, cov);
      out.rms = std::sqrt(rss_of(pi) / equations);
      out.condition = lambda[kInertialParameters - 1] / lambda[0];
      if (chosen) *chosen = pi;
      return Status::ok;
    }
  }

  // 2. a point mass: Gauss-Newton on (m, h), from the linear fit with no inertia about the origin
  const Eigen::Matrix4d A4 = A_.topLeftCorner<4, 4>();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig4(A4);
  const Vector4 l4 = eig4.eigenvalues();
  out.condition = l4[0] > 0.0 ? l4[3] / l4[0] : inf;
  if (!(l4[0] > 1e-12 * l4[3])) return Status::ok;
  Vector4 x = eig4.eigenvectors() * l4.cwiseInverse().asDiagonal() * eig4.eigenvectors().transpose() * b_.head<4>();
  Eigen::Matrix<double, 10, 4> J;
  Eigen::Matrix4d N = A4;
  InertialVector pi;  // with a mass <= 0, the linear fit itself: no inertia about the origin
  pi << x, Eigen::Matrix<double, 6, 1>::Zero();
  if (x[0] > 0.0) {
    Eigen::Matrix<double, 10, 4> J_trial;
    for (int step = 0; step < 20; ++step) {
      pi = point_mass(x, J);
      N = J.transpose() * A_ * J;
      const Vector4 dx = N.ldlt().solve(J.transpose() * (b_ - A_ * pi));
      // halve a step that would make the mass non-positive or raise the error
      double t = 1.0;
      while (t > 1e-3 && (x[0] + t * dx[0] <= 0.0 || rss_of(point_mass(x + t * dx, J_trial)) > rss_of(pi))) t *= 0.5;
      if (t <= 1e-3) break;
      x += t * dx;
      if ((t * dx).cwiseAbs().maxCoeff() < 1e-12 * (1.0 + x.cwiseAbs().maxCoeff())) break;
    }
    pi = point_mass(x, J);  // pi, J and N at the x reached
    N = J.transpose() * A_ * J;
  }
  const double s2 = rss_of(pi) / (equations - 4) * inflation;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eigN(N);
  const Vector4 lN = eigN.eigenvalues();
  const Eigen::Matrix4d cov = lN[0] > 0.0 ? Eigen::Matrix4d(s2 * eigN.eigenvectors() * lN.cwiseInverse().asDiagonal() *
                                                            eigN.eigenvectors().transpose())
                                          : Eigen::Matrix4d::Constant(inf);
  out.valid = true;
  out.mass = x[0];
  out.mass_std = std::sqrt(std::max(0.0, cov(0, 0)));
  out.rms = std::sqrt(rss_of(pi) / equations);
  if (chosen) *chosen = pi;
  if (!(x[0] > 0.0)) {
    out.com.setConstant(nan);
    out.com_std.setConstant(nan);
    return Status::ok;
  }
  out.com = x.tail<3>() / x[0];
  out.com_std = com_std(x[0], out.com, cov);
  return Status::ok;
}

}  // namespace safereflex
