#include "safereflex/model/robot_model.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <kdl/chaindynparam.hpp>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "safereflex/dynamics/dynamics.hpp"  // factor_mass_matrix, kMassMatrixFloor
#include "safereflex/model/inertial_parameters.hpp"
#include "safereflex/model/drive_parameters.hpp"

namespace safereflex {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

Eigen::Matrix3d to_eigen(const KDL::Rotation& R) {
  Eigen::Matrix3d out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = R(r, c);
  return out;
}

Eigen::Vector3d to_eigen(const KDL::Vector& v) { return {v.x(), v.y(), v.z()}; }

std::string fmt(double x) {
  std::ostringstream s;
  s.precision(6);
  s << x;
  return s.str();
}

// A rigid transform (R, p): x_parent = R x_child + p.
struct Transform {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Transform operator*(const Transform& b) const { return {R * b.R, R * b.p + p}; }
  Transform inverse() const { return {R.transpose(), -(R.transpose() * p)}; }
};

Transform to_transform(const KDL::Frame& F) { return {to_eigen(F.M), to_eigen(F.p)}; }

// Add a rigid body (mass m, COM c, inertia Ic about COM, all in frame X relative to the body)
// into body b (inertial_parameters.hpp: merged).
void merge_inertia(Body& b, const Transform& X, double m, const Eigen::Vector3d& c,
                   const Eigen::Matrix3d& Ic) {
  const RigidBodyInertia sum = merged({b.mass, b.com, b.I_com}, m, X.R * c + X.p, X.R * Ic * X.R.transpose());
  b.mass = sum.mass;
  b.com = sum.com;
  b.I_com = sum.I_com;
}

// Joint axis and the point it passes through, in the segment root frame; checks that the KDL
// joint is a plain rotation/translation (no scale or offset), by comparing poses.
void joint_axis(const KDL::Segment& seg, Eigen::Vector3d& origin, Eigen::Vector3d& axis) {
  const KDL::Joint& j = seg.getJoint();
  origin = to_eigen(j.JointOrigin());
  axis = to_eigen(j.JointAxis());
  const double n = axis.norm();
  if (!(n > 1e-12) || !std::isfinite(n))
    throw std::invalid_argument("joint '" + j.getName() + "' (segment '" + seg.getName() +
                                "'): joint axis has zero length");
  axis /= n;
  const bool rot = j.getType() <= KDL::Joint::RotZ;
  for (double q : {0.0, 0.7}) {
    // KDL's joint pose: a frame at the origin o, rotated about / translated along the axis
    Transform expected;
    expected.p = origin;
    if (rot)
      expected.R = Eigen::AngleAxisd(q, axis).toRotationMatrix();
    else
      expected.p += axis * q;
    const Transform got = to_transform(j.pose(q));
    if (!got.R.isApprox(expected.R, 1e-12) || (got.p - expected.p).norm() > 1e-12)
      throw std::invalid_argument("joint '" + j.getName() +
                                  "': KDL joints with a scale or offset are not supported");
  }
}

void check_vector(const Eigen::VectorXd& v, int n, const std::string& what) {
  if (v.size() != n)
    throw std::invalid_argument(what + ": expected " + std::to_string(n) + " values, got " +
                                std::to_string(v.size()));
}

Eigen::VectorXd or_fill(const Eigen::VectorXd& v, int n, double fill, const std::string& what) {
  if (v.size() == 0) return Eigen::VectorXd::Constant(n, fill);
  check_vector(v, n, what);
  return v;
}

// Gravity: finite and at most 1000 m/s^2 (~100 g), so that no product in the dynamics overflows.
void check_gravity(const Eigen::Vector3d& g) {
  if (!g.allFinite() || g.norm() > 1000.0) {
    std::ostringstream s;
    s << "gravity = (" << g.x() << ", " << g.y() << ", " << g.z() << "): expected finite, with a norm <= 1000 m/s^2";
    throw std::invalid_argument(s.str());
  }
}

// Probe configurations for the mass-matrix check: the middle of each joint's range (0 for an
// unbounded revolute joint: the home posture), then three spread over the range by a
// low-discrepancy sequence. Unbounded sides are cut to +-pi rad or +-0.5 m.
std::vector<Eigen::VectorXd> probe_configurations(const std::vector<Body>& bodies, const JointLimits& L) {
  const int n = static_cast<int>(bodies.size());
  std::vector<Eigen::VectorXd> out(4, Eigen::VectorXd(n));
  for (int i = 0; i < n; ++i) {
    const double R = bodies[i].type == JointType::revolute ? M_PI : 0.5;
    const double lo = std::isfinite(L.q_min[i]) ? L.q_min[i] : (std::isfinite(L.q_max[i]) ? L.q_max[i] - 2 * R : -R);
    const double hi = std::isfinite(L.q_max[i]) ? L.q_max[i] : lo + 2 * R;
    for (int k = 0; k < 4; ++k) {
      const double u = k == 0 ? 0.5 : std::fmod(0.5 + 0.6180339887 * k + 0.4142135624 * i, 1.0);
      out[k][i] = lo + u * (hi - lo);
    }
  }
  return out;
}

// "'a', 'b'" for a list of names; past `most` names, "... and N more"
std::string quoted(const std::vector<std::string>& names, std::size_t most = 8) {
  std::string s;
  for (std::size_t i = 0; i < names.size() && i < most; ++i) s += (s.empty() ? "'" : ", '") + names[i] + "'";
  if (names.size() > most) s += " and " + std::to_string(names.size() - most) + " more";
  return s;
}

// A model that cannot be simulated: M(q) (KDL's ChainDynParam, independent of our own pass) must
// pass factor_mass_matrix at every probe configuration, the same test every M^-1 takes at run
// time (each Cholesky pivot at least kMassMatrixFloor x the largest diagonal entry). A pivot is
// what joint i moves that no motion of the joints before it reproduces, so the test does not
// tighten with the length of the chain as a ratio of eigenvalues would (a 1500-joint chain of unit
// masses has lambda_min / lambda_max ~ 1e-12 and its smallest pivot ~ 6e-10 x the largest
// diagonal entry); coaxial joints with a massless link between them give a pivot of rounding
// size. Otherwise throw, naming the joints whose columns are dependent (the large entries of the
// eigenvector of the smallest eigenvalue, computed on this failing path only) and the massless
// links that make them so.
void check_mass_matrix(const RobotModel& m) {
  const int n = m.dof();
  KDL::ChainDynParam solver(m.kdl_chain(), KDL::Vector::Zero());
  KDL::JntArray q(n);
  KDL::JntSpaceInertiaMatrix M(n);
  Eigen::LLT<Eigen::MatrixXd> llt(n);
  for (const Eigen::VectorXd& qk : probe_configurations(m.bodies(), m.limits())) {
    q.data = qk;
    if (solver.JntToMass(q, M) != 0) throw std::invalid_argument("model '" + m.name() + "': KDL could not compute M(q)");
    if (factor_mass_matrix(M.data, llt) == Status::ok) continue;
    // the joints of the null direction, and the massless bodies they span
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(M.data);
    const double lmin = eig.eigenvalues()[0], lmax = eig.eigenvalues()[n - 1];
    const Eigen::VectorXd v = eig.eigenvectors().col(0).cwiseAbs();
    std::vector<std::string> joints, links;
    int first = n, last = -1;
    for (int i = 0; i < n; ++i)
      if (v[i] >= 0.1 * v.maxCoeff()) joints.push_back(m.joint_names()[i]), first = std::min(first, i), last = i;
    const int end = joints.size() == 1 ? n : last;  // one joint: everything it carries
    for (int i = first; i < end; ++i)
      if (m.bodies()[i].mass == 0.0) links.push_back(m.bodies()[i].link_name);
    std::ostringstream s;
    s << "model '" << m.name() << "' cannot be simulated: M(q) is singular (smallest eigenvalue " << fmt(lmin)
      << " against the largest " << fmt(lmax) << " kg m^2; a Cholesky pivot below " << kMassMatrixFloor
      << " x the largest diagonal entry) at ";
    if (n <= 12) {
      s << "q = (";
      for (int i = 0; i < n; ++i) s << (i ? ", " : "") << fmt(qk[i]);
      s << ")";
    } else {
      s << "a probe posture";
    }
    s << ": ";
    if (joints.size() == 1)
      s << "joint '" << joints[0] << "' moves no inertia";
    else
      s << "joints " << quoted(joints) << " have dependent columns (they move the same inertia about the same axis)";
    if (!links.empty())
      s << "; link(s) " << quoted(links) << (joints.size() == 1 ? " that it carries" : " between them")
        << " have no mass (a URDF link without <inertial> has mass 0): give them an <inertial>, or make the joint fixed";
    throw std::invalid_argument(s.str());
  }
}

}  // namespace

Eigen::Vector3d RobotModel::default_gravity() { return {0.0, 0.0, -9.81}; }

namespace {
// check_inertia's test, its message prefixed with `where`; point_mass: a zero inertia is allowed
// with any mass (a payload small against its distance from the joints), not only with none
void check_rigid_body(const std::string& where, double mass, const Eigen::Vector3d& com, const Eigen::Matrix3d& I,
                      bool point_mass = false) {
  if (!std::isfinite(mass) || mass < 0.0)
    throw std::invalid_argument(where + "mass must be finite and >= 0 kg, got " + fmt(mass));
  if (!com.allFinite() || !I.allFinite())
    throw std::invalid_argument(where + "centre of mass and inertia must be finite");
  const double scale = std::max(I.cwiseAbs().maxCoeff(), 1e-300);
  if ((I - I.transpose()).cwiseAbs().maxCoeff() > 1e-12 * scale)
    throw std::invalid_argument(where + "inertia matrix is not symmetric");
  if ((mass == 0.0 || point_mass) && I.isZero(0.0)) return;  // a massless link, or a point mass
  const Eigen::Vector3d lambda = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(I).eigenvalues();
  const double tol = 1e-9 * lambda.cwiseAbs().sum();
  const std::string eig = "(principal moments " + fmt(lambda[0]) + ", " + fmt(lambda[1]) + ", " +
                          fmt(lambda[2]) + " kg m^2)";
  if (mass > 0.0 ? !(lambda[0] > 0.0) : !(lambda[0] >= -tol))
    throw std::invalid_argument(where + "inertia is not positive definite " + eig);
  // ascending eigenvalues: the only triangle inequality that can fail is l0 + l1 >= l2
  if (lambda[0] + lambda[1] < lambda[2] - tol)
    throw std::invalid_argument(where + "inertia breaks the triangle inequality " + eig +
                                ": no rigid body has these moments");
}
}  // namespace

void check_inertia(const std::string& link, double mass, const Eigen::Vector3d& com,
                   const Eigen::Matrix3d& I) {
  check_rigid_body("link '" + link + "': ", mass, com, I);
}

RobotModel RobotModel::from_kdl_chain(const KDL::Chain& chain, const std::string& name,
                                      const JointLimits& limits, const Eigen::Vector3d& gravity,
                                      std::vector<std::string> joint_names) {
  check_gravity(gravity);
  RobotModel m;
  m.name_ = name;
  m.chain_ = chain;
  m.gravity_ = gravity;

  // Walk the segments: each moving joint starts a new body; fixed segments merge into the body
  // before them (or, before the first joint, into the base transform).
  Transform X;  // from the current body frame (or base) to the current segment root frame
  for (unsigned s = 0; s < chain.getNrOfSegments(); ++s) {
    const KDL::Segment& seg = chain.getSegment(s);
    const KDL::RigidBodyInertia& rbi = seg.getInertia();
    const Eigen::Vector3d c = to_eigen(rbi.getCOG());
    // KDL stores the rotational inertia about the tip frame origin: shift it back to the COM.
    const double mass = rbi.getMass();
    const Eigen::Matrix3d I_origin = Eigen::Map<const Eigen::Matrix3d>(rbi.getRotationalInertia().data);
    const Eigen::Matrix3d I_com = I_origin - mass * (c.squaredNorm() * Eigen::Matrix3d::Identity() - c * c.transpose());
    check_inertia(seg.getName(), mass, c, I_com);

    const Transform F_tip = to_transform(seg.getFrameToTip());
    if (seg.getJoint().getType() == KDL::Joint::None) {
      X = X * F_tip;  // root of the next segment, seen from the current body
      if (!m.bodies_.empty()) merge_inertia(m.bodies_.back(), X, mass, c, I_com);
      continue;
    }
    Eigen::Vector3d o, a;
    joint_axis(seg, o, a);
    // Body frame: at the joint point o, axes of the segment root; the segment tip is T(-o) F_tip.
    Body b;
    b.link_name = seg.getName();
    b.R_parent = X.R;
    b.p_parent = X.R * o + X.p;
    b.axis = a;
    b.type = seg.getJoint().getType() <= KDL::Joint::RotZ ? JointType::revolute : JointType::prismatic;
    b.com.setZero();
    b.I_com.setZero();
    X = Transform{Eigen::Matrix3d::Identity(), -o} * F_tip;
    b.R_link = X.R;  // the segment's (the URDF link's) frame, seen from the body
    b.p_link = X.p;
    merge_inertia(b, X, mass, c, I_com);
    m.bodies_.push_back(b);
  }
  if (m.bodies_.empty()) throw std::invalid_argument("model '" + name + "' has no moving joint");
  m.R_tip_ = X.R;
  m.p_tip_ = X.p;

  const int n = m.dof();
  if (joint_names.empty()) {
    for (unsigned s = 0; s < chain.getNrOfSegments(); ++s)
      if (chain.getSegment(s).getJoint().getType() != KDL::Joint::None)
        joint_names.push_back(chain.getSegment(s).getJoint().getName());
  }
  if (static_cast<int>(joint_names.size()) != n)
    throw std::invalid_argument("joint_names: expected " + std::to_string(n) + " names, got " +
                                std::to_string(joint_names.size()));
  m.joint_names_ = std::move(joint_names);

  m.limits_.q_min = or_fill(limits.q_min, n, -kInf, "q_min");
  m.limits_.q_max = or_fill(limits.q_max, n, kInf, "q_max");
  m.limits_.qd_max = or_fill(limits.qd_max, n, kInf, "qd_max");
  m.limits_.tau_max = or_fill(limits.tau_max, n, kInf, "tau_max");
  for (int i = 0; i < n; ++i) {
    const std::string j = "joint '" + m.joint_names_[i] + "': ";
    if (std::isnan(m.limits_.q_min[i]) || std::isnan(m.limits_.q_max[i]) || m.limits_.q_min[i] > m.limits_.q_max[i])
      throw std::invalid_argument(j + "position limits must satisfy lower <= upper, got [" +
                                  fmt(m.limits_.q_min[i]) + ", " + fmt(m.limits_.q_max[i]) + "]");
    if (!(m.limits_.qd_max[i] > 0.0) || !(m.limits_.tau_max[i] > 0.0))
      throw std::invalid_argument(j + "velocity and torque limits must be > 0, got " +
                                  fmt(m.limits_.qd_max[i]) + " and " + fmt(m.limits_.tau_max[i]));
  }
  m.friction_ = {Eigen::VectorXd::Zero(n), Eigen::VectorXd::Zero(n), Eigen::VectorXd::Constant(n, 0.01),
                 Eigen::VectorXd::Zero(n)};  // as a drive file's default
  m.collision_.assign(n, {});
  m.surface_.assign(n, {});
  check_mass_matrix(m);
  return m;
}

const DriveParameters& RobotModel::drive() const {
  if (!drive_) throw std::logic_error("model '" + name_ + "' has no drive parameters (load a drive file)");
  return *drive_;
}

RobotModel RobotModel::with_drive(const DriveParameters& d) const {
  const int n = dof();
  check_vector(d.gear_ratio, n, "gear_ratio");
  check_vector(d.B, n, "B");
  check_vector(d.K, n, "K");
  check_vector(d.D, n, "D");
  for (int i = 0; i < n; ++i) {
    const std::string j = "joint '" + joint_names_[i] + "': ";
    if (!(d.gear_ratio[i] > 0.0) || !(d.B[i] > 0.0) || !(d.K[i] > 0.0) || !(d.D[i] >= 0.0) ||
        !std::isfinite(d.gear_ratio[i] + d.B[i] + d.K[i] + d.D[i]))
      throw std::invalid_argument(j + "drive parameters need gear_ratio > 0, B > 0, K > 0, D >= 0 (finite), got " +
                                  fmt(d.gear_ratio[i]) + ", " + fmt(d.B[i]) + ", " + fmt(d.K[i]) + ", " + fmt(d.D[i]));
  }
  RobotModel m = *this;
  m.drive_ = d;
  return m;
}

RobotModel RobotModel::with_friction(const FrictionParameters& f) const {
  const int n = dof();
  check_vector(f.viscous, n, "friction viscous");
  check_vector(f.coulomb, n, "friction coulomb");
  check_vector(f.velocity_scale, n, "friction velocity_scale");
  if (f.offset.size() != 0) check_vector(f.offset, n, "friction offset");
  for (int i = 0; i < n; ++i)
    if (!(f.viscous[i] >= 0.0) || !(f.coulomb[i] >= 0.0) || !(f.velocity_scale[i] > 0.0) ||
        !std::isfinite(f.viscous[i] + f.coulomb[i] + f.velocity_scale[i]))
      throw std::invalid_argument("joint '" + joint_names_[i] +
                                  "': friction needs viscous >= 0, coulomb >= 0, velocity_scale > 0 (finite), got " +
                                  fmt(f.viscous[i]) + ", " + fmt(f.coulomb[i]) + ", " + fmt(f.velocity_scale[i]));
  for (int i = 0; i < f.offset.size(); ++i)
    if (!std::isfinite(f.offset[i]))
      throw std::invalid_argument("joint '" + joint_names_[i] + "': friction offset must be finite [N m], got " +
                                  fmt(f.offset[i]));
  RobotModel m = *this;
  m.friction_ = f;
  if (m.friction_.offset.size() == 0) m.friction_.offset = Eigen::VectorXd::Zero(n);
  return m;
}

RobotModel RobotModel::with_gravity(const Eigen::Vector3d& gravity) const {
  check_gravity(gravity);
  RobotModel m = *this;
  m.gravity_ = gravity;
  return m;
}

RobotModel RobotModel::with_payload(double mass, const Eigen::Vector3d& com, const Eigen::Matrix3d& I_com) const {
  const std::string where = "payload on link '" + chain_.getSegment(chain_.getNrOfSegments() - 1).getName() + "': ";
  check_rigid_body(where, mass, com, I_com, /*point_mass=*/true);
  RobotModel m = *this;
  merge_inertia(m.bodies_.back(), Transform{R_tip_, p_tip_}, mass, com, I_com);
  // the KDL chain's tip segment: its inertia is about (and in) its tip frame, the tip link's frame
  KDL::Segment& seg = m.chain_.segments.back();
  KDL::RotationalInertia Ic;
  Eigen::Map<Eigen::Matrix3d>(Ic.data) = I_com;
  const KDL::RigidBodyInertia load(mass, KDL::Vector(com[0], com[1], com[2]), Ic);
  seg = KDL::Segment(seg.getName(), seg.getJoint(), seg.getFrameToTip(), seg.getInertia() + load);
  return m;
}

RobotModel RobotModel::with_inertial_parameters(const Eigen::VectorXd& pi) const {
  const int n = dof();
  check_vector(pi, n * kInertialParameters, "inertial parameters");
  RobotModel m = *this;
  for (int k = 0; k < n; ++k) {
    const InertialVector p = pi.segment<kInertialParameters>(kInertialParameters * k);
    const std::string where = "body " + std::to_string(k) + " ('" + bodies_[k].link_name + "'): ";
    if (!p.allFinite()) throw std::invalid_argument(where + "inertial parameters must be finite");
    if (!p.isZero(0.0) && !(consistency_margin(p) > 0.0))
      throw std::invalid_argument(where + "the inertial parameters are not a real body (pseudo-inertia's smallest "
                                  "eigenvalue " + fmt(consistency_margin(p)) + " kg m^2, expected > 0)");
    const RigidBodyInertia b = rigid_body_inertia(p);
    Body& body = m.bodies_[k];
    body.mass = b.mass;
    body.com = b.mass > 0.0 ? b.com : Eigen::Vector3d::Zero();
    body.I_com = 0.5 * (b.I_com + b.I_com.transpose());
  }
  // KDL: the moving segment of body k holds it (in its tip frame, the link frame), fixed ones none
  int k = -1;
  for (KDL::Segment& seg : m.chain_.segments) {
    KDL::RigidBodyInertia inertia = KDL::RigidBodyInertia::Zero();
    if (seg.getJoint().getType() != KDL::Joint::None) {
      double mass;
      Eigen::Vector3d c;
      Eigen::Matrix3d Ic;
      m.link_inertia(++k, mass, c, Ic);
      KDL::RotationalInertia I;
      Eigen::Map<Eigen::Matrix3d>(I.data) = Ic;
      inertia = KDL::RigidBodyInertia(mass, KDL::Vector(c[0], c[1], c[2]), I);
    } else if (k < 0) {
      continue;  // before the first joint: the base, which no joint moves
    }
    seg = KDL::Segment(seg.getName(), seg.getJoint(), seg.getFrameToTip(), inertia);
  }
  check_mass_matrix(m);
  return m;
}

void RobotModel::link_inertia(int body, double& mass, Eigen::Vector3d& com, Eigen::Matrix3d& I_com) const {
  const Body& b = bodies_.at(body);
  mass = b.mass;
  com = b.R_link.transpose() * (b.com - b.p_link);
  I_com = b.R_link.transpose() * b.I_com * b.R_link;
}

RobotModel RobotModel::with_collision(std::vector<std::vector<CollisionShape>> shapes) const {
  if (static_cast<int>(shapes.size()) != dof())
    throw std::invalid_argument("collision shapes: expected one list per body (" + std::to_string(dof()) + "), got " +
                                std::to_string(shapes.size()));
  RobotModel m = *this;
  m.collision_ = std::move(shapes);
  m.sample_surfaces();
  return m;
}

RobotModel RobotModel::with_surface_spacing(double spacing) const {
  if (!(std::isfinite(spacing) && spacing > 0.0))
    throw std::invalid_argument("surface spacing: expected a finite distance > 0 [m], got " + fmt(spacing));
  RobotModel m = *this;
  m.surface_spacing_ = spacing;
  m.sample_surfaces();
  return m;
}

void RobotModel::sample_surfaces() {
  surface_.assign(dof(), {});
  for (int i = 0; i < dof(); ++i) {
    try {
      surface_[i] = sample_surface(collision_[i], surface_spacing_);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("body " + std::to_string(i) + " ('" + bodies_[i].link_name + "'): " + e.what());
    }
  }
}

// Segment s's link frame seen from the link frame of the body that carries it: identity for a
// moving segment, the product of the fixed segments' tips since the last moving one otherwise.
RobotModel RobotModel::with_collision_of_segments(const std::vector<std::vector<CollisionShape>>& per_segment) const {
  std::vector<std::vector<CollisionShape>> shapes(dof());
  int body = -1;
  Transform X;
  for (unsigned s = 0; s < chain_.getNrOfSegments() && s < per_segment.size(); ++s) {
    const KDL::Segment& seg = chain_.getSegment(s);
    if (seg.getJoint().getType() != KDL::Joint::None) {
      ++body;
      X = Transform{};
    } else {
      X = X * to_transform(seg.getFrameToTip());
    }
    if (body < 0) continue;  // before the first joint: the base, which no joint moves
    for (CollisionShape c : per_segment[s]) {
      c.p = X.R * c.p + X.p;
      c.R = X.R * c.R;
      shapes[body].push_back(std::move(c));
    }
  }
  return with_collision(std::move(shapes));
}

RobotModel RobotModel::with_drive_file(const std::string& drive_file) const {
  const DriveFile f = load_drive_file(drive_file, joint_names_);
  try {
    return f.drive ? with_drive(*f.drive).with_friction(f.friction) : with_friction(f.friction);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(drive_file + ": " + e.what());
  }
}

}  // namespace safereflex
