// Contact identification (paper Sect. III, (10) and (15)): estimate the contact force F_K
// from the momentum residual r, using r ~ tau_K = J_K^T(q) F_K at a contact point that is
// known or assumed.
//
// Inputs: q [rad or m] and r [N m or N] (dof() entries each), the link i in contact (0-based
// index into model.bodies(): the body moved by joint i) and the contact point on it, in that
// link's frame [m] (the URDF frame of the link joint i moves; struct Body, R_link). A contact on
// link i moves no joint after i (isolation (15)): the rows j > i of J_K^T are zero, so only
// r_0 .. r_i carry information about F_K.
//
// Unknowns F (world frame), with J_K = [J_w; J_v] the 6 x N point Jacobian of (10):
//   ContactModel::force  : F = f (3) [N],             tau_K = J_v^T f            (the usual case)
//   ContactModel::wrench : F = (n, f) (6) [N m, N],   tau_K = J_w^T n + J_v^T f  (n about the point)
// Let A = J_K^T restricted to rows 0..i and to the unknowns' columns ((i+1) x m, m = 3 or 6),
// and J = A^T (m x (i+1)). The damped least-squares (Tikhonov) estimate is
//   F = argmin_F ||A F - r_{0..i}||^2 + lambda^2 ||F||^2 = (J J^T + lambda^2 1)^-1 J r_{0..i}   (DLS)
// J J^T = V diag(s_k^2) V^T (fixed-size m x m eigen-decomposition) gives the singular values
// s_k of A and F = V diag(1 / (s_k^2 + lambda^2)) V^T J r_{0..i}. Directions with
// s_k^2 + lambda^2 <= m eps s_max^2 carry no information and get zero (a pseudo-inverse), so F
// is always finite.
//
// Reported with F: s_max and s_min (the m-th singular value; 0 when i+1 < m), the condition
// number s_max / s_min (inf when s_min = 0), ill_conditioned (condition > max_condition, or
// fewer joints 0..i than unknowns), the damping lambda used and the fit residual
// ||J_K^T F - r|| over all N joints: a wrong link or contact point, or a second contact,
// shows up there (including the r_j, j > i, that no F on link i can explain). A wrong point
// is only detectable with more equations than unknowns (i+1 > m); with the wrench model, a
// moment absorbs any shift of the point along the link, so the point hardly matters.
//
// Damping: lambda = options.damping if given, else relative_damping * s_max (default 1e-6
// s_max). That biases a well-conditioned estimate by about (1e-6 condition)^2 relative and
// caps the gain from r to F at 1 / (2 lambda). Units: A has units of m for the force rows
// (J_v per rad), 1 for the moment rows, so for the wrench model the singular values and the
// condition number depend on the length unit (SI: m).
//
// ContactIdentifier is a workspace: the constructor allocates (and throws
// std::invalid_argument for bad options); identify() is real-time safe: no allocation, no
// exception, no lock, O(N) work. One per thread; many may share one model.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <optional>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

enum class ContactModel {
  force,   // 3-D force at the contact point (a point contact: no moment)
  wrench,  // 6-D: moment about the contact point and force
};

struct IdentificationOptions {
  std::optional<double> damping;   // lambda, >= 0; unset: relative_damping * s_max
  double relative_damping = 1e-6;  // >= 0, used when damping is unset
  double max_condition = 100.0;    // >= 1 (inf allowed): above it, ill_conditioned
};

// The estimate of F_K and how far to trust it. Vectors in the world (base) frame.
struct ContactEstimate {
  Eigen::Vector3d force = Eigen::Vector3d::Zero();   // f [N]
  Eigen::Vector3d moment = Eigen::Vector3d::Zero();  // n about the point [N m]; 0 for force model
  double sigma_max = 0.0;      // largest singular value of A
  double sigma_min = 0.0;      // m-th singular value of A (0 when i+1 < m)
  double condition = 0.0;      // sigma_max / sigma_min, inf when sigma_min = 0
  bool ill_conditioned = true;  // condition > max_condition or i+1 < m
  double fit_residual = 0.0;   // ||J_K^T F - r|| over all joints [N m]
  double damping = 0.0;        // lambda used
};

class ContactIdentifier {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;

  // Not real-time: allocates the workspace; throws std::invalid_argument for bad options.
  explicit ContactIdentifier(std::shared_ptr<const RobotModel> model,
                             const IdentificationOptions& options = {});

  const RobotModel& model() const { return dyn_.model(); }
  const IdentificationOptions& options() const { return options_; }

  // --- real-time safe ---
  // Estimate F_K by (DLS) from q (dof()), r (dof()) [N m], the link index in [0, dof()) and
  // the contact point in the link's frame (URDF) [m]. wrong_size (checked first): q or r of the
  // wrong size, link out of range; not_finite: NaN/Inf in q, r or point. `out` is untouched
  // unless ok.
  [[nodiscard]] Status identify(In q, In r, int link, const Eigen::Vector3d& point,
                                ContactModel contact, ContactEstimate& out);

  // J_K of the last ok identify() call, 6 x dof() (Dynamics::point_jacobian).
  const Eigen::Matrix<double, 6, Eigen::Dynamic>& jacobian() const { return J_K_; }

 private:
  template <int m>
  void solve(In r, int link, ContactEstimate& out) const;  // (DLS) with m unknowns

  IdentificationOptions options_;
  Dynamics dyn_;
  Eigen::Matrix<double, 6, Eigen::Dynamic> J_K_;
};

}  // namespace safereflex
