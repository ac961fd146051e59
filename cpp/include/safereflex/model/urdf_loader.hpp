// URDF → KDL chain, our own conversion (Debian's kdl_parser would pull ROS 1 into the library).
//
// Reads a URDF with urdfdom and cuts the serial chain from base_link to tip_link: one KDL
// segment per link on that path, named after the link, with the URDF joint above it
// (revolute and continuous → rotation, prismatic → translation, fixed → KDL::Joint::None),
// the link's inertial (mass, COM, inertia rotated into the link frame), and the joint limits.
// Each link's <collision> elements (box, cylinder, sphere, mesh; collision_geometry.hpp), in the
// link frame. A mesh's filename is resolved as file://, package://<pkg>/... (ROS_PACKAGE_PATH,
// AMENT_PREFIX_PATH/share, or a folder <pkg> at or above the URDF's folder) or relative to the
// URDF's folder, and read with Assimp.
// Links off the base→tip path are not part of the model, even when rigidly attached: pick the
// tip link so that it includes the tool you want (e.g. a hand link).
//
// Errors (std::invalid_argument, naming the file and the element): file not found, XML or
// URDF syntax errors (urdfdom's own message), missing base or tip link, no path from base to
// tip, floating/planar/mimic joints on the chain, a zero joint axis, a negative or NaN mass,
// an inertia that is not positive definite or breaks the triangle inequality, a chain whose
// M(q) is singular (e.g. a link without <inertial>, so mass 0, between two coaxial joints)
// (checked when the RobotModel is built from the chain). Not real-time.
#pragma once

#include <kdl/chain.hpp>
#include <string>
#include <vector>

#include "safereflex/model/collision_geometry.hpp"
#include "safereflex/model/robot_model.hpp"

namespace safereflex {

struct UrdfChain {
  std::string robot_name;
  KDL::Chain chain;
  std::vector<std::string> joint_names;  // moving joints, base to tip
  JointLimits limits;
  std::vector<std::vector<CollisionShape>> collision;  // per chain segment (link), in its frame
};

// Parse URDF text; `source` (a path or "<string>") prefixes every error message; urdf_dir is
// the folder relative mesh filenames start from ("" : the working directory).
UrdfChain urdf_chain_from_string(const std::string& xml, const std::string& base_link,
                                 const std::string& tip_link, const std::string& source,
                                 const std::string& urdf_dir = "");

}  // namespace safereflex
