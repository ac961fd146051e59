#include "safereflex/dynamics/dynamics.hpp"

#include <Eigen/Geometry>
#include <cmath>

namespace safereflex {
namespace {

using Vec3 = Eigen::Vector3d;

Eigen::Matrix3d skew(const Vec3& x) {
  Eigen::Matrix3d S;
  S << 0, -x.z(), x.y(), x.z(), 0, -x.x(), -x.y(), x.x(), 0;
  return S;
}

}  // namespace

Status factor_mass_matrix(const Eigen::MatrixXd& M, Eigen::LLT<Eigen::MatrixXd>& llt) {
  llt.compute(M);
  if (llt.info() != Eigen::Success) return Status::singular;
  // pivot d_k = L_kk^2 against the largest diagonal entry of M (a NaN fails the test too)
  const double floor = kMassMatrixFloor * M.diagonal().maxCoeff();
  const auto L = llt.matrixLLT().diagonal();
  for (Eigen::Index k = 0; k < L.size(); ++k)
    if (!(L[k] * L[k] >= floor)) return Status::singular;
  return Status::ok;
}

Dynamics::Dynamics(std::shared_ptr<const RobotModel> model)
    : model_(std::move(model)),
      n_(model_->dof()),
      R_(n_),
      o_(n_),
      c_(n_),
      S_(n_),
      v_(n_),
      f_(n_),
      terms_(n_),
      zeros_(Eigen::VectorXd::Zero(n_)),
      bias_(n_),
      M_(n_, n_),
      llt_(n_) {
  for (const Body& b : model_->bodies()) {
    shapes_.push_back(classify(b));
    inertia_.push_back({b.mass, b.com, b.I_com});  // what every pass reads
  }
}

Status Dynamics::set_payload(const Payload& load) {
  const double mass = load.mass;
  const Eigen::Vector3d& com = load.com;
  const Eigen::Matrix3d& I_com = load.I_com;
  if (!std::isfinite(mass) || !com.allFinite() || !I_com.allFinite()) return Status::not_finite;
  if (mass == 0.0 && I_com.isZero(0.0)) return clear_payload(), Status::ok;
  // a real body or a point mass: its pseudo-inertia positive semidefinite (inertial_parameters.hpp),
  // the inertia symmetric
  const double scale = std::max(I_com.cwiseAbs().maxCoeff(), 1e-300);
  if (mass < 0.0 || (I_com - I_com.transpose()).cwiseAbs().maxCoeff() > 1e-12 * scale) return Status::bad_value;
  const InertialVector pi = inertial_parameters(mass, com, I_com);
  if (consistency_margin(pi) < -1e-12 * std::max(mass, 1e-300) * (1.0 + com.squaredNorm()) - 1e-12 * scale)
    return Status::bad_value;
  // into the model's last body, moved from the tip link frame to the body frame, as with_payload does
  const Body& b = model_->bodies().back();
  const Eigen::Matrix3d& R = model_->tip_rotation();
  inertia_.back() = merged({b.mass, b.com, b.I_com}, mass, R * com + model_->tip_translation(), R * I_com * R.transpose());
  payload_ = load;
  return Status::ok;
}

void Dynamics::clear_payload() {
  const Body& b = model_->bodies().back();
  inertia_.back() = {b.mass, b.com, b.I_com};
  payload_ = Payload{};
}

Dynamics::JointShape Dynamics::classify(const Body& b) {
  constexpr double tol = 1e-12;
  JointShape j;
  for (int k = 0; k < 3; ++k)
    for (double sign : {1.0, -1.0})
      if ((b.axis - sign * Vec3::Unit(k)).cwiseAbs().maxCoeff() < tol) j.axis = k, j.sign = sign;
  if (b.R_parent.isIdentity(0.0)) {
    j.parent = JointShape::Parent::identity;
    return j;
  }
  bool permutation = true;
  for (int c = 0; c < 3 && permutation; ++c) {
    int found = -1;
    for (int r = 0; r < 3; ++r) {
      const double x = b.R_parent(r, c);
      if (std::abs(std::abs(x) - 1.0) < tol && found < 0)
        found = r, j.perm[c] = r, j.perm_sign[c] = x > 0 ? 1.0 : -1.0;
      else if (std::abs(x) >= tol)
        permutation = false;
    }
    if (found < 0) permutation = false;
  }
  if (permutation) j.parent = JointShape::Parent::permutation;
  return j;
}

// Forward pass for poses: body i = parent * (R_parent, p_parent) * joint motion(q_i).
void Dynamics::kinematics(In q) {
  const auto& bodies = model_->bodies();
  Eigen::Matrix3d R_prev = Eigen::Matrix3d::Identity();
  Vec3 o_prev = Vec3::Zero();
  for (int i = 0; i < n_; ++i) {
    const Body& b = bodies[i];
    const JointShape& j = shapes_[i];
    Eigen::Matrix3d& R = R_[i];  // first the joint frame at q_i = 0, R_prev * R_parent
    switch (j.parent) {
      case JointShape::Parent::identity: R = R_prev; break;
      case JointShape::Parent::permutation:
        for (int c = 0; c < 3; ++c) R.col(c) = j.perm_sign[c] * R_prev.col(j.perm[c]);
        break;
      case JointShape::Parent::general: R.noalias() = R_prev * b.R_parent; break;
    }
    o_[i] = o_prev;
    o_[i].noalias() += R_prev * b.p_parent;
    if (b.type == JointType::revolute) {
      Vec3 z;  // world joint axis
      if (j.axis >= 0) {
        z = j.sign * R.col(j.axis);
        // R * rotation(sign e_k, q): the columns k1, k2 cyclic after k turn by sign * q
        const int k1 = (j.axis + 1) % 3, k2 = (j.axis + 2) % 3;
        const double c = std::cos(q[i]), s = j.sign * std::sin(q[i]);
        const Vec3 a = R.col(k1), d = R.col(k2);
        R.col(k1) = c * a + s * d;
        R.col(k2) = c * d - s * a;
      } else {
        z.noalias() = R * b.axis;
        R = R * Eigen::AngleAxisd(q[i], b.axis).toRotationMatrix();
      }
      S_[i] = {z, o_[i].cross(z)};  // rotation about the line through o along z
    } else {
      const Vec3 z = R * b.axis;
      o_[i] += z * q[i];
      S_[i] = {Vec3::Zero(), z};
    }
    c_[i] = o_[i];
    c_[i].noalias() += R * inertia_[i].com;
    R_prev = R;
    o_prev = o_[i];
  }
}

// g_i = -S_i . W_i with the subtree's gravity wrench W_i = (mc_sub x g, m_sub g)
void Dynamics::gravity_pass(Out g) {
  const Vec3& gvec = model_->gravity();
  double m_sub = 0.0;
  Vec3 mc_sub = Vec3::Zero();
  for (int i = n_ - 1; i >= 0; --i) {
    m_sub += inertia_[i].mass;
    mc_sub += inertia_[i].mass * c_[i];
    g[i] = -(S_[i].a.dot(mc_sub.cross(gvec)) + S_[i].l.dot(m_sub * gvec));
  }
}

// v_i = v_{i-1} + S_i qd_i
void Dynamics::velocities(In qd) {
  Vec6 v{Vec3::Zero(), Vec3::Zero()};
  for (int i = 0; i < n_; ++i) {
    v.a += S_[i].a * qd[i];
    v.l += S_[i].l * qd[i];
    v_[i] = v;
  }
}

// I_k m for a motion m = (w, v_O): linear P = m_k (v_O + w x c), angular L_O = R Ic R^T w + c x P.
Dynamics::Vec6 Dynamics::apply_inertia(int k, const Vec6& m) const {
  const RigidBodyInertia& b = inertia_[k];
  const Vec3 P = b.mass * (m.l + m.a.cross(c_[k]));
  const Vec3 L = R_[k] * (b.I_com * (R_[k].transpose() * m.a)) + c_[k].cross(P);
  return {L, P};
}

void Dynamics::observer_pass(ObserverTerms& out) {
  const Vec3& gvec = model_->gravity();
  Vec6 H{Vec3::Zero(), Vec3::Zero()};  // subtree momentum
  double m_sub = 0.0;                  // subtree mass
  Vec3 mc_sub = Vec3::Zero();          // subtree first moment sum m_k c_k
  double T2 = 0.0;                     // 2 T
  for (int i = n_ - 1; i >= 0; --i) {
    // body momentum h_i = I_i v_i; accumulate H_i, subtree mass and first moment
    const Vec6 h = apply_inertia(i, v_[i]);
    T2 += v_[i].a.dot(h.a) + v_[i].l.dot(h.l);
    H.a += h.a;
    H.l += h.l;
    m_sub += inertia_[i].mass;
    mc_sub += inertia_[i].mass * c_[i];
    const Vec6& S = S_[i];
    // p_i = S_i . H_i
    out.p[i] = S.a.dot(H.a) + S.l.dot(H.l);
    // (C^T qd)_i = (v_i x S_i) . H_i, motion cross product (w x s_w, w x s_v + v x s_w)
    const Vec3 dS_a = v_[i].a.cross(S.a);
    const Vec3 dS_l = v_[i].a.cross(S.l) + v_[i].l.cross(S.a);
    out.ct_qd[i] = dS_a.dot(H.a) + dS_l.dot(H.l);
    // g_i = -S_i . W_i, W_i = (mc_sub x g, m_sub g)
    out.g[i] = -(S.a.dot(mc_sub.cross(gvec)) + S.l.dot(m_sub * gvec));
  }
  out.T = 0.5 * T2;
  out.U = -gvec.dot(mc_sub);
}

// RNEA in the world frame: a_i = a_{i-1} + S_i qdd_i + (v_i x S_i) qd_i, a_0 = (0, -g);
// f_i = I_i a_i + v_i x* I_i v_i; backward F_i = f_i + F_{i+1}, tau_i = S_i . F_i.
void Dynamics::rnea(In qd, In qdd, bool with_gravity, Out tau) {
  velocities(qd);
  Vec6 a{Vec3::Zero(), with_gravity ? Vec3(-model_->gravity()) : Vec3::Zero()};
  for (int i = 0; i < n_; ++i) {
    const Vec6& S = S_[i];
    const Vec6& v = v_[i];
    a.a += S.a * qdd[i] + v.a.cross(S.a) * qd[i];
    a.l += S.l * qdd[i] + (v.a.cross(S.l) + v.l.cross(S.a)) * qd[i];
    const Vec6 Ia = apply_inertia(i, a);
    const Vec6 h = apply_inertia(i, v);
    // force cross product v x* h = (w x n + v x f, w x f)
    f_[i] = {Ia.a + v.a.cross(h.a) + v.l.cross(h.l), Ia.l + v.a.cross(h.l)};
  }
  Vec6 F{Vec3::Zero(), Vec3::Zero()};
  for (int i = n_ - 1; i >= 0; --i) {
    F.a += f_[i].a;
    F.l += f_[i].l;
    tau[i] = S_[i].a.dot(F.a) + S_[i].l.dot(F.l);
  }
}

// CRBA: composite inertia Ic_i = sum_{k>=i} I_k (6x6, world frame at O);
// M_ij = S_j . (Ic_i S_i) for j <= i.
void Dynamics::crba(Eigen::Ref<Eigen::MatrixXd> M) {
  Eigen::Matrix<double, 6, 6> Ic = Eigen::Matrix<double, 6, 6>::Zero();
  for (int i = n_ - 1; i >= 0; --i) {
    // world spatial inertia of body i: [[Ic - m [c]x[c]x, m [c]x], [-m [c]x, m 1]]
    const RigidBodyInertia& b = inertia_[i];
    const Eigen::Matrix3d cx = skew(c_[i]);
    Ic.topLeftCorner<3, 3>().noalias() += R_[i] * b.I_com * R_[i].transpose() - b.mass * cx * cx;
    Ic.topRightCorner<3, 3>() += b.mass * cx;
    Ic.bottomLeftCorner<3, 3>() -= b.mass * cx;
    Ic.bottomRightCorner<3, 3>().diagonal().array() += b.mass;
    Eigen::Matrix<double, 6, 1> S;
    S << S_[i].a, S_[i].l;
    const Eigen::Matrix<double, 6, 1> F = Ic * S;
    for (int j = 0; j <= i; ++j) {
      M(i, j) = S_[j].a.dot(F.head<3>()) + S_[j].l.dot(F.tail<3>());
      M(j, i) = M(i, j);
    }
  }
}

Status Dynamics::observer_terms(In q, In qd, ObserverTerms& out) {
  if (Status s = check(q, qd); s != Status::ok) return s;
  if (out.p.size() != n_ || out.ct_qd.size() != n_ || out.g.size() != n_) return Status::wrong_size;
  kinematics(q);
  velocities(qd);
  observer_pass(out);
  return Status::ok;
}

Status Dynamics::observer_regressor(In q, In qd, Eigen::Ref<Eigen::MatrixXd> Y_p, Eigen::Ref<Eigen::MatrixXd> Y_h) {
  if (Status s = check(q, qd); s != Status::ok) return s;
  if (Y_p.rows() != n_ || Y_p.cols() != 10 * n_ || Y_h.rows() != n_ || Y_h.cols() != 10 * n_)
    return Status::wrong_size;
  kinematics(q);
  velocities(qd);
  for (int k = 0; k < n_; ++k) body_columns(k, Y_p.middleCols<10>(10 * k), Y_h.middleCols<10>(10 * k));
  return Status::ok;
}

Status Dynamics::body_regressor(In q, In qd, int body, Eigen::Ref<Eigen::MatrixXd> Y_p, Eigen::Ref<Eigen::MatrixXd> Y_h) {
  if (Status s = check(q, qd); s != Status::ok) return s;
  if (body < 0 || body >= n_ || Y_p.rows() != n_ || Y_p.cols() != 10 || Y_h.rows() != n_ || Y_h.cols() != 10)
    return Status::wrong_size;
  kinematics(q);
  velocities(qd);
  body_columns(body, Y_p, Y_h);
  return Status::ok;
}

void Dynamics::body_columns(int k, Eigen::Ref<Eigen::MatrixXd> Y_p, Eigen::Ref<Eigen::MatrixXd> Y_h) const {
  Y_p.setZero();
  Y_h.setZero();
  // A world motion vector (a, l at the world origin) in body k's frame at its origin o:
  // (R^T a, R^T (l + a x o)). A force f on body k paired with it is then the body-frame pairing,
  // so every row below is (motion in body frame)^T (6 x 10 body-frame matrix).
  const Eigen::Matrix3d Rt = R_[k].transpose();
  const Vec3& o = o_[k];
  const Vec3 w = Rt * v_[k].a;                         // body angular velocity
  const Vec3 u = Rt * (v_[k].l + v_[k].a.cross(o));    // velocity of the body origin
  const Vec3 gb = Rt * model_->gravity();
  // h_k = K pi_k in the body frame at its origin: angular (I_o w + mc x u), linear (m u + w x mc)
  Eigen::Matrix<double, 6, 10> K = Eigen::Matrix<double, 6, 10>::Zero();
  K.block<3, 1>(3, 0) = u;
  K.block<3, 3>(0, 1) = -skew(u);
  K.block<3, 3>(3, 1) = skew(w);
  K(0, 4) = w.x();                   // I_xx
  K(0, 5) = w.y(), K(1, 5) = w.x();  // I_xy
  K(0, 6) = w.z(), K(2, 6) = w.x();  // I_xz
  K(1, 7) = w.y();                   // I_yy
  K(1, 8) = w.z(), K(2, 8) = w.y();  // I_yz
  K(2, 9) = w.z();                   // I_zz
  for (int i = 0; i <= k; ++i) {
    const Vec6& S = S_[i];
    Eigen::Matrix<double, 1, 6> s, d;  // S_i and dS_i/dt = v_i x S_i in body k's frame
    s << (Rt * S.a).transpose(), (Rt * (S.l + S.a.cross(o))).transpose();
    const Vec3 da = v_[i].a.cross(S.a);
    const Vec3 dl = v_[i].a.cross(S.l) + v_[i].l.cross(S.a);
    d << (Rt * da).transpose(), (Rt * (dl + da.cross(o))).transpose();
    Y_p.row(i).noalias() = s * K;
    Y_h.row(i).noalias() = d * K;
    // -g_i share: g_i = -S_i . W_k with the gravity wrench W_k = (mc x g, m g) at the origin,
    // so -g_i gets m s_l . g + mc . (g x s_a)
    Y_h(i, 0) += s.tail<3>().dot(gb.transpose());
    Y_h.block<1, 3>(i, 1) += gb.cross(s.head<3>().transpose()).transpose();
  }
}

Status Dynamics::mass_matrix(In q, Eigen::Ref<Eigen::MatrixXd> M) {
  if (Status s = check(q); s != Status::ok) return s;
  if (M.rows() != n_ || M.cols() != n_) return Status::wrong_size;
  kinematics(q);
  crba(M);
  return Status::ok;
}

Status Dynamics::gravity(In q, Out g) {
  if (Status s = check(q); s != Status::ok) return s;
  if (g.size() != n_) return Status::wrong_size;
  kinematics(q);
  gravity_pass(g);
  return Status::ok;
}

Status Dynamics::coriolis(In q, In qd, Out c_qd) {
  if (Status s = check(q, qd); s != Status::ok) return s;
  if (c_qd.size() != n_) return Status::wrong_size;
  kinematics(q);
  rnea(qd, zeros_, false, c_qd);
  return Status::ok;
}

Status Dynamics::coriolis_transpose(In q, In qd, Out ct_qd) {
  if (Status s = observer_terms(q, qd, terms_); s != Status::ok) return s;
  if (ct_qd.size() != n_) return Status::wrong_size;
  ct_qd = terms_.ct_qd;
  return Status::ok;
}

Status Dynamics::momentum(In q, In qd, Out p) {
  if (Status s = observer_terms(q, qd, terms_); s != Status::ok) return s;
  if (p.size() != n_) return Status::wrong_size;
  p = terms_.p;
  return Status::ok;
}

Status Dynamics::kinetic_energy(In q, In qd, double& T) {
  if (Status s = observer_terms(q, qd, terms_); s != Status::ok) return s;
  T = terms_.T;
  return Status::ok;
}

Status Dynamics::potential_energy(In q, double& U) {
  if (Status s = observer_terms(q, zeros_, terms_); s != Status::ok) return s;
  U = terms_.U;
  return Status::ok;
}

Status Dynamics::checked_rnea(In q, In qd, In qdd, bool with_gravity, Out tau) {
  if (Status s = check(q, qd, qdd); s != Status::ok) return s;
  if (tau.size() != n_) return Status::wrong_size;
  kinematics(q);
  rnea(qd, qdd, with_gravity, tau);
  return Status::ok;
}

Status Dynamics::inverse_dynamics(In q, In qd, In qdd, Out tau) { return checked_rnea(q, qd, qdd, true, tau); }

Status Dynamics::inverse_dynamics_without_gravity(In q, In qd, In qdd, Out tau) {
  return checked_rnea(q, qd, qdd, false, tau);
}

Status Dynamics::forward_dynamics(In q, In qd, In tau, Out qdd) {
  if (Status s = check(q, qd, tau); s != Status::ok) return s;
  if (qdd.size() != n_) return Status::wrong_size;
  kinematics(q);
  crba(M_);
  rnea(qd, zeros_, true, bias_);  // C qd + g
  if (Status s = factor_mass_matrix(M_, llt_); s != Status::ok) return s;
  qdd = tau - bias_;
  llt_.solveInPlace(qdd);
  return Status::ok;
}

Status Dynamics::check_point(In q, int body, const Eigen::Vector3d& point) const {
  if (Status s = check(q); s != Status::ok) return s;
  if (body < 0 || body >= n_) return Status::wrong_size;
  if (!point.allFinite()) return Status::not_finite;
  return Status::ok;
}

// the point in the body frame, from the link frame it is given in (struct Body)
Eigen::Vector3d Dynamics::in_body(int body, const Vec3& point) const {
  const Body& b = model_->bodies()[body];
  Vec3 x = b.p_link;
  x.noalias() += b.R_link * point;
  return x;
}

// p = o_body + R_body x, x the point in the body frame
Status Dynamics::point_position(In q, int body, const Vec3& point, Vec3& p_world) {
  if (Status s = check_point(q, body, point); s != Status::ok) return s;
  kinematics(q);
  p_world = o_[body];
  p_world.noalias() += R_[body] * in_body(body, point);
  return Status::ok;
}

Status Dynamics::link_pose(In q, int body, Eigen::Matrix3d& R, Vec3& o) {
  if (Status s = check_point(q, body, Vec3::Zero()); s != Status::ok) return s;
  kinematics(q);
  const Body& b = model_->bodies()[body];
  R.noalias() = R_[body] * b.R_link;
  o = o_[body];
  o.noalias() += R_[body] * b.p_link;
  return Status::ok;
}

Status Dynamics::link_pose(In q, int body, Eigen::Matrix3d& R, Vec3& o,
                           Eigen::Ref<Eigen::Matrix<double, 6, Eigen::Dynamic>> J) {
  if (J.cols() != n_) return Status::wrong_size;
  if (Status s = link_pose(q, body, R, o); s != Status::ok) return s;
  fill_point_jacobian(body, o, J);  // the kinematics of link_pose, not a second pass
  return Status::ok;
}

// Column j <= body: the joint twist S_j = (z_j, v_O) moved from the world origin to p,
// (z_j, v_O + z_j x p); this is (z_j, z_j x (p - o_j)) for revolute and (0, z_j) for prismatic.
Status Dynamics::point_jacobian(In q, int body, const Vec3& point,
                                Eigen::Ref<Eigen::Matrix<double, 6, Eigen::Dynamic>> J) {
  if (Status s = check_point(q, body, point); s != Status::ok) return s;
  if (J.cols() != n_) return Status::wrong_size;
  kinematics(q);
  Vec3 p = o_[body];
  p.noalias() += R_[body] * in_body(body, point);
  fill_point_jacobian(body, p, J);
  return Status::ok;
}

void Dynamics::fill_point_jacobian(int body, const Vec3& p, Eigen::Ref<Eigen::Matrix<double, 6, Eigen::Dynamic>> J) const {
  for (int j = 0; j <= body; ++j) {
    J.col(j).head<3>() = S_[j].a;
    J.col(j).tail<3>() = S_[j].l + S_[j].a.cross(p);
  }
  J.rightCols(n_ - body - 1).setZero();
}

}  // namespace safereflex
