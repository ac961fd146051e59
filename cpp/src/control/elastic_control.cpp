#include "safereflex/control/elastic_control.hpp"

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {
namespace {

using detail::Bound;
using detail::number;
constexpr double kPi = 3.14159265358979323846;

const DriveParameters& drive_of(const RobotModel& model, const char* who) {
  if (!model.has_drive())
    throw std::invalid_argument(std::string(who) + ": model '" + model.name() +
                                "' has no drive parameters (B, K, D); load them with a drive file "
                                "(RobotModel::with_drive_file)");
  return model.drive();
}

std::string joint(const RobotModel& model, int i) {
  return "joint '" + model.joint_names()[static_cast<std::size_t>(i)] + "' (index " + std::to_string(i) + ")";
}

// Size via check_vector, then each entry with the joint's name in the message
// ("ElasticGains.B_theta of joint 'j1' (index 0) = -1: ..."); the ConfigError's field is the
// member ("B_theta") and its index the joint.
void check_field(const RobotModel& model, const char* field, const Eigen::VectorXd& v, Bound bound,
                 const char* unit) {
  const int n = model.dof();
  if (v.size() != n) {
    try {
      detail::check_vector(field, v, n, bound, unit);
    } catch (const ConfigError& e) {
      throw ConfigError(field, std::string("ElasticGains.") + e.what());
    }
  }
  for (int i = 0; i < n; ++i)
    if (!detail::satisfies(v[i], bound))
      throw ConfigError(field, i, std::string("ElasticGains.") + field + " of " + joint(model, i) + " = " + number(v[i]) +
                                      ": expected " + detail::wanted(bound) + " " + unit);
}

template <class... V>
Status check_inputs(Eigen::Index n, const V&... x) {
  for (const ElasticIn* v : {&x...})
    if (v->size() != n) return Status::wrong_size;
  for (const ElasticIn* v : {&x...})
    if (!v->allFinite()) return Status::not_finite;
  return Status::ok;
}

}  // namespace

Eigen::VectorXd max_link_inertia(const RobotModel& model, int samples) {
  if (samples < 0) throw std::invalid_argument("max_link_inertia: samples = " + std::to_string(samples) + ": expected >= 0");
  const int n = model.dof();
  Dynamics dyn(std::make_shared<const RobotModel>(model));
  Eigen::MatrixXd M(n, n);
  Eigen::VectorXd q = Eigen::VectorXd::Zero(n), lo(n), hi(n), best = Eigen::VectorXd::Zero(n);
  // each joint over its position range, +-pi where unlimited
  for (int i = 0; i < n; ++i) {
    lo[i] = std::isfinite(model.q_min()[i]) ? model.q_min()[i] : -kPi;
    hi[i] = std::isfinite(model.q_max()[i]) ? model.q_max()[i] : kPi;
  }
  std::mt19937 rng(20060101);  // fixed: the defaults are repeatable
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int k = 0; k <= samples; ++k) {
    if (k > 0)  // k = 0: the zero posture
      for (int i = 0; i < n; ++i) q[i] = lo[i] + (hi[i] - lo[i]) * u(rng);
    if (dyn.mass_matrix(q, M) != Status::ok)
      throw std::invalid_argument("max_link_inertia: model '" + model.name() + "': mass matrix failed");
    best = best.cwiseMax(M.diagonal());
  }
  return best;
}

ElasticGains ElasticGains::defaults(const RobotModel& model, double bandwidth_hz, double inertia_ratio, double zeta,
                                    double passivity_margin) {
  const DriveParameters& drive = drive_of(model, "ElasticGains::defaults");
  detail::check_scalar("ElasticGains::defaults bandwidth_hz", bandwidth_hz, Bound::positive, "Hz");
  if (!(inertia_ratio > 0.0 && inertia_ratio < 1.0))
    throw std::invalid_argument("ElasticGains::defaults inertia_ratio = " + number(inertia_ratio) +
                                ": expected in (0, 1) (B_theta = inertia_ratio B < B)");
  detail::check_scalar("ElasticGains::defaults zeta", zeta, Bound::positive, "");
  if (!(passivity_margin >= 1.0 && std::isfinite(passivity_margin)))
    throw std::invalid_argument("ElasticGains::defaults passivity_margin = " + number(passivity_margin) +
                                ": expected finite and >= 1");
  for (int i = 0; i < model.dof(); ++i)
    if (!(drive.D[i] > 0.0))
      throw std::invalid_argument("ElasticGains::defaults: " + joint(model, i) + ": D = " + number(drive.D[i]) +
                                  " N m s/rad: a joint with D = 0 admits only D_s = 0 (passivity), and D_s must be > 0");
  const double w = 2.0 * kPi * bandwidth_hz;
  const Eigen::ArrayXd M_max = max_link_inertia(model).array();
  ElasticGains g;
  // B_theta = ratio B
  g.B_theta = inertia_ratio * drive.B;
  // rigid mode (B_theta + M_max) s^2 + D_theta s + k at w_i = min(w, sqrt(K / (2 J))) (k <= K / 2),
  // k = w_i^2 J the link-side stiffness of K_theta in series with K: K_theta = k K / (K - k)
  const Eigen::ArrayXd J = g.B_theta.array() + M_max, K = drive.K.array();
  const Eigen::ArrayXd w_i = (K / (2.0 * J)).sqrt().min(w), k = w_i * w_i * J;
  g.K_theta = (k * K / (K - k)).matrix();
  g.D_theta = (2.0 * zeta * w_i * J).matrix();
  // D_s = D + 2 sqrt(D D_theta / margin): passivity holds with D = margin (D_s - D)^2 / (4 D_theta)
  g.D_s = drive.D + 2.0 * (drive.D.cwiseProduct(g.D_theta) / passivity_margin).cwiseSqrt();
  g.validate(model);
  return g;
}

ElasticGains ElasticGains::with_zero_stiffness() const {
  ElasticGains g = *this;
  g.K_theta.setZero();
  return g;
}

void ElasticGains::validate(const RobotModel& model) const {
  const DriveParameters& drive = drive_of(model, "ElasticGains");
  check_field(model, "B_theta", B_theta, Bound::positive, "kg m^2");
  check_field(model, "D_s", D_s, Bound::positive, "N m s/rad");
  check_field(model, "K_theta", K_theta, Bound::nonnegative, "N m/rad");
  check_field(model, "D_theta", D_theta, Bound::positive, "N m s/rad");
  for (int i = 0; i < model.dof(); ++i) {
    // motor-inertia shaping (23) needs 0 < B_theta < B
    if (!(B_theta[i] < drive.B[i]))
      throw ConfigError("B_theta", i, "ElasticGains: " + joint(model, i) + ": B_theta = " + number(B_theta[i]) +
                                          " kg m^2 must be below the motor inertia B = " + number(drive.B[i]) + " kg m^2");
    // passivity: D >= (D_s - D)^2 / (4 D_theta) <=> 4 D D_theta >= (D_s - D)^2
    const double d = drive.D[i], ds = D_s[i], dt = D_theta[i];
    if (!(4.0 * d * dt >= (ds - d) * (ds - d))) {
      const double half = 2.0 * std::sqrt(d * dt);
      std::string msg = "ElasticGains: " + joint(model, i) +
                        ": passivity needs D >= (D_s - D)^2 / (4 D_theta), i.e. D_s in " +
                        (d - half > 0.0 ? "[" + number(d - half) : std::string("(0")) + ", " + number(d + half) +
                        "] N m s/rad; got D = " + number(d) + ", D_s = " + number(ds) +
                        ", D_theta = " + number(dt) + " N m s/rad, (D_s - D)^2 / (4 D_theta) = " +
                        number((ds - d) * (ds - d) / (4.0 * dt));
      if (d == 0.0) msg += " (a joint with D = 0 admits only D_s = 0, and D_s must be > 0)";
      throw ConfigError("D_s", i, msg);  // the damping shaping D_s against the drive's D (and D_theta)
    }
  }
}

ElasticTorqueGains ElasticTorqueGains::from(const RobotModel& model, const ElasticGains& gains) {
  gains.validate(model);
  return from_unchecked(model.drive(), gains);
}

ElasticTorqueGains ElasticTorqueGains::from_unchecked(const DriveParameters& drive, const ElasticGains& gains) {
  const Eigen::Index n = drive.B.size();
  if (gains.B_theta.size() != n || gains.D_s.size() != n || gains.K_theta.size() != n || gains.D_theta.size() != n)
    throw std::invalid_argument("ElasticTorqueGains::from_unchecked: B_theta, D_s, K_theta, D_theta need " +
                                std::to_string(n) + " entries each (one per joint)");
  // r = B B_theta^-1 (diagonal)
  const Eigen::ArrayXd r = drive.B.array() / gains.B_theta.array();
  ElasticTorqueGains t;
  t.K_P = (r * gains.K_theta.array()).matrix();                                      // B B_theta^-1 K_theta
  t.K_D = (r * gains.D_theta.array()).matrix();                                      // B B_theta^-1 D_theta
  t.K_Ptau = (r - 1.0).matrix();                                                     // B B_theta^-1 - I
  t.K_Dtau = ((r * gains.D_s.array() - drive.D.array()) / drive.K.array()).matrix();  // (B B_theta^-1 D_s - D) K^-1
  return t;
}

ElasticTorqueGains ElasticTorqueGains::with_zero_stiffness() const {
  ElasticTorqueGains t = *this;
  t.K_P.setZero();
  return t;
}

Status elastic_torque(const ElasticTorqueGains& gains, ElasticIn theta, ElasticIn theta_dot, ElasticIn tau_J,
                      ElasticIn tau_J_dot, ElasticIn theta_d, ElasticIn theta_d_dot, ElasticIn tau_J_d,
                      ElasticOut tau) noexcept {
  const Eigen::Index n = gains.K_P.size();
  if (gains.K_D.size() != n || gains.K_Ptau.size() != n || gains.K_Dtau.size() != n || tau.size() != n)
    return Status::wrong_size;
  if (Status s = check_inputs(n, theta, theta_dot, tau_J, tau_J_dot, theta_d, theta_d_dot, tau_J_d); s != Status::ok)
    return s;
  // (25): K_P (theta_d - theta) + K_D (theta_d_dot - theta_dot) + K_Ptau (tau_J,d - tau_J) - K_Dtau tau_J_dot + tau_J,d
  tau = gains.K_P.cwiseProduct(theta_d - theta) + gains.K_D.cwiseProduct(theta_d_dot - theta_dot) +
        gains.K_Ptau.cwiseProduct(tau_J_d - tau_J) - gains.K_Dtau.cwiseProduct(tau_J_dot) + tau_J_d;
  return Status::ok;
}

ElasticController::ElasticController(std::shared_ptr<const RobotModel> model)
    : dyn_(model ? std::move(model) : throw std::invalid_argument("ElasticController: null model")),
      K_(drive_of(dyn_.model(), "ElasticController").K),
      D_(dyn_.model().drive().D),
      q_s_(dyn_.dof()), qd_s_(dyn_.dof()), qdd_s_(dyn_.dof()),
      id_0_(dyn_.dof()), id_p_(dyn_.dof()), id_m_(dyn_.dof()), id_dot_(dyn_.dof()) {}

Status ElasticController::feedforward(ElasticIn q_d, ElasticIn qd_d, ElasticIn qdd_d, ElasticIn qddd_d,
                                      ElasticOut tau_J_d, ElasticOut tau_J_d_dot, ElasticOut theta_d,
                                      ElasticOut theta_d_dot) {
  const Eigen::Index n = dof();
  if (tau_J_d.size() != n || tau_J_d_dot.size() != n || theta_d.size() != n || theta_d_dot.size() != n)
    return Status::wrong_size;
  if (Status s = check_inputs(n, q_d, qd_d, qdd_d, qddd_d); s != Status::ok) return s;
  // tau_ID = M(q_d) qdd_d + C(q_d, qd_d) qd_d + g(q_d), RNEA
  if (Status s = dyn_.inverse_dynamics(q_d, qd_d, qdd_d, id_0_); s != Status::ok) return s;
  // tau_ID_dot: central difference of RNEA along the cubic q(s) = q_d + s qd_d + s^2/2 qdd_d + s^3/6 qddd_d
  for (const double s : {kFeedforwardStep, -kFeedforwardStep}) {
    q_s_ = q_d + s * qd_d + (0.5 * s * s) * qdd_d + (s * s * s / 6.0) * qddd_d;
    qd_s_ = qd_d + s * qdd_d + (0.5 * s * s) * qddd_d;
    qdd_s_ = qdd_d + s * qddd_d;
    if (Status st = dyn_.inverse_dynamics(q_s_, qd_s_, qdd_s_, s > 0 ? id_p_ : id_m_); st != Status::ok) return st;
  }
  id_dot_ = (id_p_ - id_m_) / (2.0 * kFeedforwardStep);
  // first order of (I + D K^-1 s)^-1: tau_J,d = tau_ID - D K^-1 tau_ID_dot, tau_J_dot_d = tau_ID_dot
  id_0_ -= D_.cwiseProduct(id_dot_).cwiseQuotient(K_);
  // (8): theta_d = q_d + K^-1 tau_J,d, theta_d_dot = qd_d + K^-1 tau_J_dot_d
  theta_d = q_d + id_0_.cwiseQuotient(K_);
  theta_d_dot = qd_d + id_dot_.cwiseQuotient(K_);
  tau_J_d = id_0_;
  tau_J_d_dot = id_dot_;
  return Status::ok;
}

Status ElasticController::torque(const ElasticTorqueGains& gains, ElasticIn theta, ElasticIn theta_dot,
                                 ElasticIn tau_J, ElasticIn tau_J_dot, ElasticIn theta_d, ElasticIn theta_d_dot,
                                 ElasticIn tau_J_d, ElasticOut tau) const noexcept {
  if (gains.dof() != dof()) return Status::wrong_size;
  return elastic_torque(gains, theta, theta_dot, tau_J, tau_J_dot, theta_d, theta_d_dot, tau_J_d, tau);
}

}  // namespace safereflex
