#include "safereflex/model/urdf_loader.hpp"

#include <console_bridge/console.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <urdf_parser/urdf_parser.h>

namespace safereflex {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Collects urdfdom's console_bridge error messages while a parse runs, so that they end up in
// the exception instead of on stderr. An error fails the load even when urdfdom still returns a
// model (urdfdom 3.0 does that for a malformed <inertial>, dropping it: a "nan" mass would
// silently become a massless link). console_bridge's handler is global: a mutex serialises parses.
class CaptureOutput : public console_bridge::OutputHandler {
 public:
  CaptureOutput() { console_bridge::useOutputHandler(this); }
  ~CaptureOutput() override { console_bridge::restorePreviousOutputHandler(); }
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_ERROR) text_ += (text_.empty() ? "" : "; ") + text;
  }
  const std::string& text() const { return text_; }

 private:
  std::string text_;
};
std::mutex g_parse_mutex;

KDL::Frame to_kdl(const urdf::Pose& p) {
  return KDL::Frame(KDL::Rotation::Quaternion(p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w),
                    KDL::Vector(p.position.x, p.position.y, p.position.z));
}

// The link's inertial in the link frame (KDL convention: inertia about the frame origin).
KDL::RigidBodyInertia to_kdl(const urdf::InertialSharedPtr& in) {
  if (!in) return KDL::RigidBodyInertia::Zero();
  const KDL::Frame origin = to_kdl(in->origin);
  const KDL::RotationalInertia I_frame(in->ixx, in->iyy, in->izz, in->ixy, in->ixz, in->iyz);
  // rotate the inertia about the COM from the inertial frame into the link axes
  const KDL::RigidBodyInertia rotated = origin.M * KDL::RigidBodyInertia(0.0, KDL::Vector::Zero(), I_frame);
  return KDL::RigidBodyInertia(in->mass, origin.p, rotated.getRotationalInertia());
}

KDL::Joint to_kdl(const urdf::Joint& j, const std::string& source) {
  const KDL::Frame F = to_kdl(j.parent_to_joint_origin_transform);
  const KDL::Vector axis(j.axis.x, j.axis.y, j.axis.z);
  const std::string where = source + ": joint '" + j.name + "'";
  switch (j.type) {
    case urdf::Joint::FIXED:
      return KDL::Joint(j.name, KDL::Joint::None);
    case urdf::Joint::REVOLUTE:
    case urdf::Joint::CONTINUOUS:
    case urdf::Joint::PRISMATIC: {
      const double n = axis.Norm();
      if (!(n > 1e-12) || !std::isfinite(n))
        throw std::invalid_argument(where + ": axis (" + std::to_string(axis.x()) + ", " +
                                    std::to_string(axis.y()) + ", " + std::to_string(axis.z()) +
                                    ") has zero length");
      const auto type = j.type == urdf::Joint::PRISMATIC ? KDL::Joint::TransAxis : KDL::Joint::RotAxis;
      return KDL::Joint(j.name, F.p, F.M * (axis / n), type);
    }
    case urdf::Joint::FLOATING:
      throw std::invalid_argument(where + " is floating: only revolute, continuous, prismatic and fixed joints can be on the chain");
    case urdf::Joint::PLANAR:
      throw std::invalid_argument(where + " is planar: only revolute, continuous, prismatic and fixed joints can be on the chain");
    default:
      throw std::invalid_argument(where + " has an unknown type");
  }
}

// A mesh's URDF filename as a path: file://, package://<pkg>/... (looked up in ROS_PACKAGE_PATH,
// in AMENT_PREFIX_PATH/share, then as a folder <pkg> at or above the URDF's folder), or a path
// relative to the URDF's folder.
std::string resolve_mesh(const std::string& name, const std::string& urdf_dir, const std::string& where) {
  namespace fs = std::filesystem;
  const std::string file = "file://", package = "package://";
  if (name.rfind(file, 0) == 0) return name.substr(file.size());
  if (name.rfind(package, 0) != 0) {
    const fs::path p(name);
    return p.is_absolute() || urdf_dir.empty() ? p.string() : (fs::path(urdf_dir) / p).string();
  }
  const std::string rest = name.substr(package.size());
  const size_t slash = rest.find('/');
  const std::string pkg = rest.substr(0, slash), inside = slash == std::string::npos ? "" : rest.substr(slash + 1);
  std::vector<fs::path> roots;
  const auto split = [&](const char* var, const char* suffix) {
    const char* v = std::getenv(var);
    for (std::string s = v ? v : ""; !s.empty();) {
      const size_t c = s.find(':');
      const std::string dir = s.substr(0, c);
      if (!dir.empty()) roots.push_back(fs::path(dir) / suffix / pkg);
      s = c == std::string::npos ? "" : s.substr(c + 1);
    }
  };
  split("ROS_PACKAGE_PATH", "");
  split("AMENT_PREFIX_PATH", "share");
  for (fs::path d = fs::absolute(urdf_dir.empty() ? "." : urdf_dir); !d.empty(); d = d.parent_path()) {
    if (d.filename() == pkg) roots.push_back(d);
    roots.push_back(d / pkg);
    if (d == d.parent_path()) break;
  }
  for (const fs::path& r : roots)
    if (fs::is_regular_file(r / inside)) return (r / inside).string();
  throw std::invalid_argument(where + ": mesh '" + name + "': package '" + pkg +
                              "' not found in ROS_PACKAGE_PATH, AMENT_PREFIX_PATH or above the URDF's folder");
}

// The link's <collision> elements, in the link frame.
std::vector<CollisionShape> collision_of(const urdf::Link& link, const std::string& urdf_dir, const std::string& source) {
  std::vector<CollisionShape> out;
  for (const urdf::CollisionSharedPtr& c : link.collision_array) {
    if (!c || !c->geometry) continue;
    const std::string where = source + ": link '" + link.name + "' <collision>";
    CollisionShape s;
    switch (c->geometry->type) {
      case urdf::Geometry::SPHERE:
        s.kind = CollisionShape::Kind::sphere;
        s.size = {static_cast<const urdf::Sphere&>(*c->geometry).radius, 0.0, 0.0};
        break;
      case urdf::Geometry::BOX: {
        const urdf::Vector3& d = static_cast<const urdf::Box&>(*c->geometry).dim;
        s.kind = CollisionShape::Kind::box;
        s.size = {d.x, d.y, d.z};
        break;
      }
      case urdf::Geometry::CYLINDER: {
        const auto& g = static_cast<const urdf::Cylinder&>(*c->geometry);
        s.kind = CollisionShape::Kind::cylinder;
        s.size = {g.radius, g.length, 0.0};
        break;
      }
      case urdf::Geometry::MESH: {
        const auto& g = static_cast<const urdf::Mesh&>(*c->geometry);
        try {
          s = read_mesh(resolve_mesh(g.filename, urdf_dir, where), {g.scale.x, g.scale.y, g.scale.z});
        } catch (const std::invalid_argument& e) {
          throw std::invalid_argument(where + ": " + e.what());
        }
        break;
      }
      default: continue;
    }
    const urdf::Pose& o = c->origin;
    s.R = Eigen::Quaterniond(o.rotation.w, o.rotation.x, o.rotation.y, o.rotation.z).normalized().toRotationMatrix();
    s.p = {o.position.x, o.position.y, o.position.z};
    s.source_link = link.name;
    out.push_back(std::move(s));
  }
  return out;
}

std::string link_list(const urdf::ModelInterface& model) {
  std::string s;
  int count = 0;
  for (const auto& [name, link] : model.links_) {
    if (count++ == 12) return s + ", ...";
    s += (s.empty() ? "" : ", ") + name;
  }
  return s;
}

}  // namespace

UrdfChain urdf_chain_from_string(const std::string& xml, const std::string& base_link,
                                 const std::string& tip_link, const std::string& source,
                                 const std::string& urdf_dir) {
  urdf::ModelInterfaceSharedPtr model;
  std::string messages;
  {
    std::lock_guard<std::mutex> lock(g_parse_mutex);
    CaptureOutput capture;
    model = urdf::parseURDF(xml);
    messages = capture.text();
  }
  if (!model || !messages.empty())
    throw std::invalid_argument(source + ": not a valid URDF: " + (messages.empty() ? "parse failed" : messages));

  const std::string robot = "robot '" + model->getName() + "'";
  for (const std::string* l : {&base_link, &tip_link}) {
    if (!model->getLink(*l))
      throw std::invalid_argument(source + ": " + robot + " has no link '" + *l + "' (" +
                                  (l == &base_link ? "base_link" : "tip_link") + "); links: " + link_list(*model));
  }

  // urdfdom accepts a joint whose parent is its child, which would make the walk below endless
  for (const auto& [name, joint] : model->joints_)
    if (joint && joint->parent_link_name == joint->child_link_name)
      throw std::invalid_argument(source + ": joint '" + name + "' has link '" + joint->child_link_name +
                                  "' as both parent and child: expected a tree");
  // Walk up from the tip to the base, at most one step per link (a cycle cannot loop forever).
  std::vector<urdf::LinkConstSharedPtr> path;  // tip first, base excluded
  for (urdf::LinkConstSharedPtr l = model->getLink(tip_link); l->name != base_link;) {
    if (path.size() > model->links_.size())
      throw std::invalid_argument(source + ": the links above '" + tip_link + "' form a cycle: expected a tree");
    path.push_back(l);
    urdf::LinkConstSharedPtr parent = l->getParent();
    if (!parent)
      throw std::invalid_argument(source + ": no path from base link '" + base_link + "' to tip link '" + tip_link +
                                  "': '" + tip_link + "' is not below '" + base_link + "' (its root is '" + l->name + "')");
    l = parent;
  }
  if (path.empty()) throw std::invalid_argument(source + ": base link and tip link are both '" + base_link + "'");

  UrdfChain out;
  out.robot_name = model->getName();
  std::vector<double> lo, hi, vel, eff;
  for (auto it = path.rbegin(); it != path.rend(); ++it) {
    const urdf::Link& link = **it;
    const urdf::Joint& j = *link.parent_joint;
    if (j.mimic)
      throw std::invalid_argument(source + ": joint '" + j.name + "' mimics '" + j.mimic->joint_name +
                                  "': mimic joints on the chain are not supported");
    const KDL::Joint joint = to_kdl(j, source);
    out.chain.addSegment(KDL::Segment(link.name, joint, to_kdl(j.parent_to_joint_origin_transform), to_kdl(link.inertial)));
    out.collision.push_back(collision_of(link, urdf_dir, source));
    if (j.type == urdf::Joint::FIXED) continue;
    out.joint_names.push_back(j.name);
    const bool bounded = j.type != urdf::Joint::CONTINUOUS && j.limits;
    lo.push_back(bounded ? j.limits->lower : -kInf);
    hi.push_back(bounded ? j.limits->upper : kInf);
    // URDF writes 0 for an unspecified velocity or effort limit
    vel.push_back(j.limits && j.limits->velocity > 0.0 ? j.limits->velocity : kInf);
    eff.push_back(j.limits && j.limits->effort > 0.0 ? j.limits->effort : kInf);
  }
  auto vec = [](const std::vector<double>& v) { return Eigen::Map<const Eigen::VectorXd>(v.data(), v.size()).eval(); };
  out.limits = {vec(lo), vec(hi), vec(vel), vec(eff)};
  return out;
}

RobotModel RobotModel::from_urdf_chain(const UrdfChain& c, const Eigen::Vector3d& gravity, const std::string& source) {
  try {
    return from_kdl_chain(c.chain, c.robot_name, c.limits, gravity, c.joint_names).with_collision_of_segments(c.collision);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(source + ": " + e.what());
  }
}

RobotModel RobotModel::from_urdf_string(const std::string& xml, const std::string& base_link,
                                        const std::string& tip_link, const Eigen::Vector3d& gravity,
                                        const std::string& source) {
  return from_urdf_chain(urdf_chain_from_string(xml, base_link, tip_link, source), gravity, source);
}

RobotModel RobotModel::from_urdf(const std::string& path, const std::string& base_link,
                                 const std::string& tip_link, const Eigen::Vector3d& gravity,
                                 const std::string& drive_file) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument(path + ": URDF file not found or not readable");
  std::stringstream xml;
  xml << in.rdbuf();
  // relative mesh filenames start from the URDF's folder
  const std::string dir = std::filesystem::path(path).parent_path().string();
  RobotModel m = from_urdf_chain(urdf_chain_from_string(xml.str(), base_link, tip_link, path, dir), gravity, path);
  return drive_file.empty() ? m : m.with_drive_file(drive_file);
}

}  // namespace safereflex
