// Rigid-body dynamics of a serial arm (paper Sect. II): the terms of (1)–(6).
//
//   M(q) qdd + C(q,qd) qd + g(q) = tau                                           (1)
//   p = M(q) qd,   T = 1/2 qd^T M qd,   U = U_g(q),   g = (dU/dq)^T               (3), (5)
//   pdot = tau + C^T(q,qd) qd - g(q),   (C^T qd)_i = dT/dq_i                       (6)
//
// `Dynamics` is the workspace: it reads a shared immutable RobotModel and owns all scratch
// memory, sized once in the constructor (which allocates). Every other member function is
// real-time safe: no allocation, no exception, no lock, O(N) or O(N^2) work, and a Status
// that says ok / wrong_size / not_finite / singular. Outputs are left untouched unless the
// status is ok. One Dynamics per thread; many may share one model.
//
// Arguments: q [rad or m], qd [rad/s or m/s], qdd [rad/s^2 or m/s^2], tau [N m or N], each a
// vector of model.dof() entries. Pass Eigen::VectorXd (or a Map of contiguous memory): an
// expression argument would be evaluated into a temporary, which allocates.
//
// ---- The fused observer pass {p, C^T qd, g, T, U} in O(N) (derivation) --------------------
// All spatial vectors are in the base (world) frame at the world origin O: a motion vector is
// (w, v_O), a force vector (n_O, f). S_i is the motion axis of joint i (revolute about unit
// axis z through o: S = (z, o x z); prismatic: S = (0, z)). Link velocities v_i = v_{i-1} +
// S_i qd_i. Body momenta h_k = I_k v_k, with I_k the world-frame spatial inertia (it depends on
// q), and subtree momenta H_i = sum_{k>=i} h_k.
//  * p_i = S_i . H_i, since (M qd)_i = sum_{k>=i} S_i^T I_k v_k.
//  * dT/dq_i: moving q_i by d turns the whole subtree k >= i rigidly by the screw d S_i. That
//    changes (a) the axes S_j, j > i, by d S_i x S_j, so v_k changes by d S_i x (v_k - v_{i-1}),
//    and (b) the inertias, I_k -> I_k + d (S_i x* I_k - I_k S_i x). With T = 1/2 sum v_k.h_k:
//        dT/dq_i = sum_{k>=i} [ h_k.(S_i x (v_k - v_{i-1})) - h_k.(S_i x v_k) ]
//                = -sum_{k>=i} h_k.(S_i x v_{i-1}) = (v_i x S_i) . H_i,
//    using v_{i-1} x S_i = v_i x S_i. (v_i x S_i is dS_i/dt.) Term (b) is what one forgets:
//    without it the result is sum_k h_k.(S_i x (v_k - v_{i-1})), plausible and wrong.
//  * g_i = dU/dq_i = -S_i . W_i with W_i = sum_{k>=i} (c_k x m_k g, m_k g), the gravity wrench
//    of the subtree (g the gravity vector, c_k the world COM): only subtree mass and first
//    moment need accumulating.
//  * T = 1/2 sum_k v_k . h_k,   U = -g . sum_k m_k c_k.
// One forward pass (poses, axes, velocities, momenta) and one backward pass (H, W) give all.
//
// The other terms: M by the composite-rigid-body algorithm, RNEA for tau(q,qd,qdd) and for
// C qd (RNEA with qdd = 0 and no gravity), g alone by the backward sums of subtree mass and
// first moment, forward dynamics by M qdd = tau - C qd - g solved with a preallocated
// Cholesky factorisation.
//
// ---- Speed: joints about a coordinate axis ------------------------------------------------
// The forward pose pass is where most of the time goes. The constructor classifies each
// joint once: an axis along +-x, +-y or +-z of its frame (within 1e-12; every joint of the
// lwr3, Panda, UR5, xArm) turns two columns of the rotation by (cos q, sin q), 12
// multiplications instead of building and multiplying a 3x3 matrix; the world axis is then a
// column of R. A URDF origin rotation that is the identity is a copy, one that is a signed
// permutation (rpy of multiples of pi/2, entries within 1e-12 of 0 or +-1, as the Panda's
// and UR5's) a column shuffle; such entries are read as exact 0 / +-1, which moves results
// by ~1e-16 relative. Any other axis or rotation takes the general route.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <memory>
#include <vector>

#include "safereflex/model/inertial_parameters.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

// The bundle the observers need each cycle.
struct ObserverTerms {
  Eigen::VectorXd p;      // M(q) qd, generalized momentum (5)          [N m s]
  Eigen::VectorXd ct_qd;  // C(q,qd)^T qd = (dT/dq)^T (6)                 [N m]
  Eigen::VectorXd g;      // gravity torque g(q) = (dU/dq)^T (3)          [N m]
  double T = 0.0;         // kinetic energy                              [J]
  double U = 0.0;         // potential energy (0 at the base origin)     [J]
  explicit ObserverTerms(int n = 0) : p(n), ct_qd(n), g(n) {}
};

// Relative floor on M(q)'s positive definiteness: a Cholesky pivot (a Schur complement, >= the
// smallest eigenvalue) below kMassMatrixFloor x the largest diagonal entry of M means M is
// singular to working precision (a joint that moves no inertia, or two joints that move the same
// inertia about the same axis). A real arm sits many decades above it (its lightest wrist
// against its heaviest shoulder is ~1e-5); rounding on a singular M lands near 1e-16.
inline constexpr double kMassMatrixFloor = 1e-10;

// Factorise M = L L^T into llt and check it against kMassMatrixFloor: ok, or singular (llt then
// unusable). The one test every M^-1 in safereflex goes through (forward dynamics, the braking
// law's energy prediction). Real-time safe when llt was sized in advance (Eigen::LLT(n)).
Status factor_mass_matrix(const Eigen::MatrixXd& M, Eigen::LLT<Eigen::MatrixXd>& llt);

class Dynamics {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;
  using Out = Eigen::Ref<Eigen::VectorXd>;

  // Not real-time: allocates the workspace.
  explicit Dynamics(std::shared_ptr<const RobotModel> model);

  const RobotModel& model() const { return *model_; }
  int dof() const { return n_; }

  // --- a payload switched at run time (a grasp, a tool change), real-time safe ---
  // From the next call on, every term is that of the model carrying this load on its tip link,
  // bit for bit as RobotModel::with_payload(load.mass, load.com, load.I_com) gives it: mass [kg]
  // >= 0, com [m] and the inertia about it [kg m^2] in the tip link's frame (inertial_parameters.hpp;
  // zero: a point mass). It replaces the load set here before (not the model's own); the shared
  // model does not change; a load of mass 0 and no inertia (Payload{}) is clear_payload().
  // not_finite / bad_value (a negative mass, an unsymmetric inertia, or no rigid body:
  // pseudo-inertia not positive semidefinite) leave the previous load in force. O(1), no allocation.
  Status set_payload(const Payload& load);
  void clear_payload();                                 // back to the model's own bodies
  const Payload& payload() const { return payload_; }   // the load set here (mass 0: none)
  double payload_mass() const { return payload_.mass; } // [kg]

  // --- all below: real-time safe ---
  // {p, C^T qd, g, T, U} in one O(N) pass; out must be sized dof() (ObserverTerms(dof())).
  Status observer_terms(In q, In qd, ObserverTerms& out);
  Status mass_matrix(In q, Eigen::Ref<Eigen::MatrixXd> M);  // M(q), dof x dof [kg m^2]
  Status gravity(In q, Out g);                               // g(q) [N m]
  Status coriolis(In q, In qd, Out c_qd);                    // C(q,qd) qd [N m]
  Status coriolis_transpose(In q, In qd, Out ct_qd);         // C(q,qd)^T qd [N m]
  Status momentum(In q, In qd, Out p);                       // M(q) qd [N m s]
  Status kinetic_energy(In q, In qd, double& T);             // [J]
  Status potential_energy(In q, double& U);                  // [J]
  Status inverse_dynamics(In q, In qd, In qdd, Out tau);     // RNEA (1) [N m]
  // M(q) qdd + C(q,qd) qd: RNEA without gravity, for a feedforward that adds g separately [N m]
  Status inverse_dynamics_without_gravity(In q, In qd, In qdd, Out tau);
  Status forward_dynamics(In q, In qd, In tau, Out qdd);     // qdd from (1) [rad/s^2]
                                                             // singular: M(q) below kMassMatrixFloor

  // The observer terms as linear functions of the inertial parameters pi (the regressor of
  // (5), (6); inertial_parameters.hpp orders pi, 10 per body):
  //     p = M(q) qd = Y_p(q, qd) pi,     C^T(q, qd) qd - g(q) = Y_h(q, qd) pi
  // Both dof() x 10 dof(); Y_h is dT/dq - dU/dq, the Lagrangian's gradient. Row i has zeros in
  // the blocks of the bodies before i. The same spatial algebra as the fused pass above, with
  // each body momentum h_k and gravity wrench written as a 6 x 10 matrix times pi_k in the body
  // frame: no acceleration is needed, which is what the momentum-based fit (residual_regressor.hpp)
  // rests on. O(N^2) work, real-time safe; wrong_size for a wrong output size.
  Status observer_regressor(In q, In qd, Eigen::Ref<Eigen::MatrixXd> Y_p, Eigen::Ref<Eigen::MatrixXd> Y_h);
  // The 10 columns of one body (0-based) of both, each dof() x 10: what a payload on that body
  // adds (residual_payload.hpp). O(N) work; wrong_size for a bad body or output size.
  Status body_regressor(In q, In qd, int body, Eigen::Ref<Eigen::MatrixXd> Y_p, Eigen::Ref<Eigen::MatrixXd> Y_h);

  // Kinematics of a point fixed on a moving body, for tau_K = J_K^T(q) F_K (9), (10).
  // body: 0-based index into model().bodies(), the body moved by joint `body`; point: the
  // point in the frame of the link that joint moves (for a model read from a URDF, that URDF
  // link's frame; struct Body, R_link / p_link) [m]. Everything out is in the world (base) frame.
  //  p_world: the point's position [m].
  //  J: 6 x dof(), [w; v_p] = J qd: rows 0-2 angular velocity of the body [rad/s], rows 3-5
  //     linear velocity of the point [m/s]. Column j <= body: (z_j, z_j x (p - o_j)) for a
  //     revolute joint, (0, z_j) for a prismatic one; columns j > body are zero.
  // wrong_size: body outside [0, dof()) or q / J of the wrong size; not_finite: NaN/Inf in q
  // or point. Pass J as a Matrix<double, 6, Dynamic> (a MatrixXd binds too, but one with
  // rows != 6 trips Eigen's assertion instead of giving a Status). Real-time safe.
  Status point_position(In q, int body, const Eigen::Vector3d& point, Eigen::Vector3d& p_world);
  Status point_jacobian(In q, int body, const Eigen::Vector3d& point,
                        Eigen::Ref<Eigen::Matrix<double, 6, Eigen::Dynamic>> J);
  // The pose of body's link frame in the world: a point x given in it is at R x + o [m].
  // wrong_size / not_finite as above. Real-time safe.
  Status link_pose(In q, int body, Eigen::Matrix3d& R, Eigen::Vector3d& o);
  // The same and, from the same kinematics pass, J of the link frame's origin (point_jacobian
  // of the point 0).
  Status link_pose(In q, int body, Eigen::Matrix3d& R, Eigen::Vector3d& o,
                   Eigen::Ref<Eigen::Matrix<double, 6, Eigen::Dynamic>> J);

 private:
  // a point given in body's link frame, in the body frame (struct Body: R_link point + p_link)
  Eigen::Vector3d in_body(int body, const Eigen::Vector3d& point) const;
  struct Vec6 {  // spatial vector in the world frame: (angular, linear)
    Eigen::Vector3d a, l;
  };
  // wrong_size / not_finite / ok for a set of dof()-sized input vectors
  template <class... V>
  Status check(const V&... x) const {
    for (const In* v : {&x...}) {
      if (v->size() != n_) return Status::wrong_size;
      if (!v->allFinite()) return Status::not_finite;
    }
    return Status::ok;
  }
  Status check_point(In q, int body, const Eigen::Vector3d& point) const;  // for point_*()
  // J of the world point p on body (columns 0..body; the rest zero), after kinematics()
  void fill_point_jacobian(int body, const Eigen::Vector3d& p,
                           Eigen::Ref<Eigen::Matrix<double, 6, Eigen::Dynamic>> J) const;
  // How the pose pass treats joint i (see "Speed" above), fixed at construction.
  struct JointShape {
    int axis = -1;     // 0, 1, 2: about sign * x, y or z of the joint frame; -1: another axis
    double sign = 1.0;
    enum class Parent { identity, permutation, general } parent = Parent::general;
    int perm[3] = {0, 1, 2};  // permutation: R_parent.col(c) = perm_sign[c] * e_perm[c]
    double perm_sign[3] = {1.0, 1.0, 1.0};
  };
  static JointShape classify(const Body& b);
  void kinematics(In q);                              // poses, world axes S_i, world COMs
  void gravity_pass(Out g);                           // after kinematics()
  void velocities(In qd);                             // v_i
  Vec6 apply_inertia(int k, const Vec6& m) const;     // I_k m
  void rnea(In qd, In qdd, bool with_gravity, Out tau);
  Status checked_rnea(In q, In qd, In qdd, bool with_gravity, Out tau);  // checks, kinematics, rnea
  void observer_pass(ObserverTerms& out);          // after kinematics() and velocities()
  void crba(Eigen::Ref<Eigen::MatrixXd> M);
  // body k's 10 columns of observer_regressor's Y_p and Y_h, after kinematics() and velocities()
  void body_columns(int k, Eigen::Ref<Eigen::MatrixXd> Y_p, Eigen::Ref<Eigen::MatrixXd> Y_h) const;

  std::shared_ptr<const RobotModel> model_;
  int n_;
  std::vector<JointShape> shapes_;
  // the bodies' inertias every pass reads (body frame): the model's, the last with the payload merged
  std::vector<RigidBodyInertia> inertia_;
  Payload payload_;
  // per body, world frame
  std::vector<Eigen::Matrix3d> R_;  // body rotation
  std::vector<Eigen::Vector3d> o_;  // body origin
  std::vector<Eigen::Vector3d> c_;  // COM
  std::vector<Vec6> S_, v_, f_;
  ObserverTerms terms_;
  Eigen::VectorXd zeros_, bias_;
  Eigen::MatrixXd M_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
};

}  // namespace safereflex
