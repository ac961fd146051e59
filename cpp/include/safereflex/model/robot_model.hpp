// RobotModel: the immutable description of a serial robot arm that every other part reads.
//
// It holds
//  - the Orocos KDL chain (one segment per URDF link on the base→tip path, fixed joints kept),
//    used by the reference solvers in tests and benchmarks;
//  - the same chain in the hot-path form (`Body`, one per moving joint, fixed joints merged),
//    converted once to Eigen;
//  - the links' collision geometry per body (the URDF's <collision> elements, in the link
//    frame; collision_geometry.hpp) and candidate contact points sampled on its surface;
//  - joint names and limits (position, velocity, torque), gravity in the base frame;
//  - optional drive parameters for elastic joints (gear ratio, reflected motor inertia B,
//    stiffness K, damping D) and a joint friction model.
//
// Building a model allocates and may throw std::invalid_argument with a message naming the
// offending link, joint or value. A model that cannot be simulated is refused too: M(q)
// (KDL's ChainDynParam) must pass factor_mass_matrix (dynamics.hpp: each Cholesky pivot at least
// kMassMatrixFloor x the largest diagonal entry), at four probe configurations (the middle of
// the joint ranges, then three spread over them); the message names the joints whose columns
// are dependent and the massless links between them. A link may be massless (a URDF link
// without <inertial> has mass 0) as long as M stays positive definite. A built model never changes: share it across threads
// (std::shared_ptr<const RobotModel>) and give each loop its own workspace (e.g. Dynamics).
// Nothing in this header is real-time code except the const accessors (real-time safe).
#pragma once

#include <Eigen/Core>
#include <kdl/chain.hpp>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "safereflex/model/collision_geometry.hpp"

namespace safereflex {

enum class JointType { revolute, prismatic };

// One moving body of the chain in hot-path form: the links between this moving joint and the
// next, merged. Its frame sits on the joint axis; at q_i = 0 its axes are those of the KDL
// segment root (the parent link of the URDF joint), and it moves with the joint.
struct Body {
  std::string link_name;       // URDF link (KDL segment) carrying the joint
  Eigen::Matrix3d R_parent;    // rotation of the body frame at q_i = 0, in the parent body frame
  Eigen::Vector3d p_parent;    // origin of the body frame (on the joint axis), parent frame [m]
  Eigen::Vector3d axis;        // unit joint axis, body frame
  // The frame of the link the joint moves (the KDL segment link_name; for a model read from a
  // URDF, that URDF link's frame), in the body frame: a point p given in it is R_link p + p_link
  // in the body frame. Every public API that takes or returns a point on a link uses that link
  // frame (Dynamics::point_position and point_jacobian convert); it equals the body frame only
  // when the joint origin has no rotation (lwr3: yes; Panda, UR5: no).
  Eigen::Matrix3d R_link = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p_link = Eigen::Vector3d::Zero();  // [m]
  JointType type = JointType::revolute;
  double mass = 0.0;           // [kg], including links merged through fixed joints
  Eigen::Vector3d com;         // centre of mass, body frame [m]
  Eigen::Matrix3d I_com;       // rotational inertia about the COM, body axes [kg m^2]
};

// Joint limits, one entry per moving joint. Units: rad or m, rad/s or m/s, N m or N.
// +inf where a limit is absent (continuous joints, URDF effort or velocity given as 0).
struct JointLimits {
  Eigen::VectorXd q_min, q_max, qd_max, tau_max;
};

// Drive parameters of elastic joints (paper Sect. IV, (7)–(8)), link-side quantities.
struct DriveParameters {
  Eigen::VectorXd gear_ratio;  // motor turns per link turn [-]
  Eigen::VectorXd B;           // motor inertia reflected to the link side [kg m^2]
  Eigen::VectorXd K;           // joint stiffness [N m/rad]
  Eigen::VectorXd D;           // joint viscous damping [N m s/rad]
};

// Joint friction: tau_f = viscous * qd + coulomb * tanh(qd / velocity_scale) + offset.
// The offset is a constant torque the joint shows with no load, a torque sensor's bias: it is
// subtracted from the measured torque with the friction (a model fitted to a log finds it).
struct FrictionParameters {
  Eigen::VectorXd viscous;         // [N m s/rad]
  Eigen::VectorXd coulomb;         // [N m]
  Eigen::VectorXd velocity_scale;  // [rad/s], > 0
  Eigen::VectorXd offset;          // [N m]; empty means zero
};

struct UrdfChain;  // urdf_loader.hpp

class RobotModel {
 public:
  // Gravity used when none is given: (0, 0, -9.81) m/s^2 in the base frame.
  static Eigen::Vector3d default_gravity();

  // Load a URDF and cut the serial chain from base_link to tip_link (see urdf_loader.hpp for
  // what is accepted). drive_file: optional drive-parameter TOML (drive_parameters.hpp).
  static RobotModel from_urdf(const std::string& path, const std::string& base_link,
                              const std::string& tip_link,
                              const Eigen::Vector3d& gravity = default_gravity(),
                              const std::string& drive_file = "");
  // Same from URDF text; `source` names it in error messages. Relative mesh filenames start
  // from the working directory (from_urdf: from the URDF's folder).
  static RobotModel from_urdf_string(const std::string& xml, const std::string& base_link,
                                     const std::string& tip_link,
                                     const Eigen::Vector3d& gravity = default_gravity(),
                                     const std::string& source = "<string>");

  // Build from a KDL chain. limits: empty vectors mean "no limit" (+-inf). joint_names: empty
  // means the KDL joint names.
  static RobotModel from_kdl_chain(const KDL::Chain& chain, const std::string& name,
                                   const JointLimits& limits = {},
                                   const Eigen::Vector3d& gravity = default_gravity(),
                                   std::vector<std::string> joint_names = {});

  // A copy of this model with drive and friction parameters from a drive TOML file.
  RobotModel with_drive_file(const std::string& drive_file) const;
  // A copy with the given drive / friction parameters (sizes and signs checked).
  RobotModel with_drive(const DriveParameters& drive) const;
  RobotModel with_friction(const FrictionParameters& friction) const;
  // A copy with another gravity vector (base frame, m/s^2).
  RobotModel with_gravity(const Eigen::Vector3d& gravity) const;
  // A copy carrying a payload rigidly fixed to the tip link (a tool, a grasped object): mass
  // [kg] >= 0, its centre of mass com [m] and its inertia about com I_com [kg m^2], both in the
  // tip link's frame (the URDF frame of the chain's last link). I_com zero is a point mass;
  // otherwise it must be a rigid body's (check_inertia). Both the last body and the KDL chain's
  // tip segment carry it, so every solver sees the same robot. Payloads add up: with_payload on
  // a model with a payload adds another. std::invalid_argument naming the bad value.
  RobotModel with_payload(double mass, const Eigen::Vector3d& com,
                          const Eigen::Matrix3d& I_com = Eigen::Matrix3d::Zero()) const;
  // A copy with other inertias: pi (10 dof() entries) the bodies' inertial parameters in body
  // order, each (m, m c, I about the body frame's origin) in its body frame
  // (inertial_parameters.hpp; what a fit returns). Each must be a real body (its pseudo-inertia
  // positive definite, or all zero for a massless body) and M(q) must stay positive definite;
  // std::invalid_argument naming the body otherwise. In the KDL chain, the segment that carries
  // each joint takes its body's inertia and the fixed segments merged into it take none.
  RobotModel with_inertial_parameters(const Eigen::VectorXd& pi) const;
  // Body k's inertia in the frame of the link its joint moves (struct Body, R_link): mass [kg],
  // centre of mass [m] and inertia about it [kg m^2], as a URDF <inertial> of that link gives them.
  void link_inertia(int body, double& mass, Eigen::Vector3d& com, Eigen::Matrix3d& I_com) const;
  // A copy with this collision geometry: one list of shapes per body (dof() lists), each in
  // that body's link frame; the surface is sampled again. std::invalid_argument for a wrong
  // count or a bad shape.
  RobotModel with_collision(std::vector<std::vector<CollisionShape>> shapes) const;
  // A copy with the surface sampled about `spacing` [m] apart (finite, > 0; default 0.02).
  RobotModel with_surface_spacing(double spacing) const;

  // --- accessors (real-time safe) ---
  const std::string& name() const { return name_; }
  int dof() const { return static_cast<int>(bodies_.size()); }
  const std::vector<std::string>& joint_names() const { return joint_names_; }
  const std::vector<Body>& bodies() const { return bodies_; }
  const Eigen::Matrix3d& tip_rotation() const { return R_tip_; }     // tip link in last body
  const Eigen::Vector3d& tip_translation() const { return p_tip_; }  // [m]
  const KDL::Chain& kdl_chain() const { return chain_; }
  const JointLimits& limits() const { return limits_; }
  const Eigen::VectorXd& q_min() const { return limits_.q_min; }
  const Eigen::VectorXd& q_max() const { return limits_.q_max; }
  const Eigen::VectorXd& qd_max() const { return limits_.qd_max; }
  const Eigen::VectorXd& tau_max() const { return limits_.tau_max; }
  const Eigen::Vector3d& gravity() const { return gravity_; }
  bool has_drive() const { return drive_.has_value(); }
  // Drive parameters; throws std::logic_error (not real-time) when has_drive() is false.
  const DriveParameters& drive() const;
  // Friction parameters; zero friction when none were given.
  const FrictionParameters& friction() const { return friction_; }
  // Collision shapes of body i (0-based, as bodies()), in its link frame; empty when the URDF
  // gives none for the links merged into it.
  const std::vector<CollisionShape>& collision(int body) const { return collision_[body]; }
  // Candidate contact points with outward normals on body i's collision surface, link frame.
  const SurfaceSamples& surface(int body) const { return surface_[body]; }
  double surface_spacing() const { return surface_spacing_; }  // [m]
  static constexpr double kDefaultSurfaceSpacing = 0.02;       // [m]

 private:
  RobotModel() = default;
  // with_collision from shapes per KDL segment (each in its segment's link frame): fixed
  // segments' shapes move into the body before them; those before the first joint are dropped.
  RobotModel with_collision_of_segments(const std::vector<std::vector<CollisionShape>>& per_segment) const;
  // The model of a parsed URDF chain (urdf_loader.hpp); errors prefixed with `source`.
  static RobotModel from_urdf_chain(const UrdfChain& chain, const Eigen::Vector3d& gravity,
                                    const std::string& source);
  void sample_surfaces();

  std::string name_;
  KDL::Chain chain_;
  std::vector<Body> bodies_;
  Eigen::Matrix3d R_tip_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p_tip_ = Eigen::Vector3d::Zero();
  std::vector<std::string> joint_names_;
  JointLimits limits_;
  Eigen::Vector3d gravity_ = default_gravity();
  std::optional<DriveParameters> drive_;
  FrictionParameters friction_;
  std::vector<std::vector<CollisionShape>> collision_;  // per body, link frame
  std::vector<SurfaceSamples> surface_;                 // per body, link frame
  double surface_spacing_ = kDefaultSurfaceSpacing;
};

// Checks a rigid-body inertia and throws std::invalid_argument naming `link`: mass finite and
// >= 0; inertia about the COM finite, symmetric, positive definite (all zero allowed only for a
// massless link) and its principal moments satisfy the triangle inequality. Not real-time.
void check_inertia(const std::string& link, double mass, const Eigen::Vector3d& com,
                   const Eigen::Matrix3d& I_com);

}  // namespace safereflex
