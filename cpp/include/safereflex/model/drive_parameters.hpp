// Drive-parameter files: the elastic-joint and friction parameters of an arm, as TOML.
//
// Format "safereflex-drive-1" (docs/drive-parameters.md has the full description):
//
//     format = "safereflex-drive-1"
//     [joints.<urdf joint name>]      # one table per moving joint; every joint must be listed
//     gear_ratio = 160.0              # motor turns per link turn [-]
//     B = 3.1                         # motor inertia reflected to the link side [kg m^2]
//     K = 15000.0                     # joint stiffness [N m/rad]
//     D = 15.0                        # joint viscous damping [N m s/rad]
//     friction_viscous = 0.0          # optional [N m s/rad], default 0
//     friction_coulomb = 0.0          # optional [N m], default 0
//     friction_velocity_scale = 0.01  # optional [rad/s], default 0.01 (tanh smoothing)
//     friction_offset = 0.0           # optional [N m], default 0 (a torque sensor's bias)
//
// gear_ratio, B, K and D go together: every joint has all four, or no joint has any (a
// friction-only file, for a rigid model: what `safereflex fit` writes).
//
// Unknown keys, missing joints, joints not in the model, and values of the wrong type or
// range are refused with a message naming the file, the key path and the value.
// Not real-time (parses a file, allocates, throws std::invalid_argument).
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "safereflex/model/robot_model.hpp"

namespace safereflex {

struct DriveFile {
  std::optional<DriveParameters> drive;  // none in a friction-only file
  FrictionParameters friction;
};

// Parse `path` for the joints `joint_names` (model order).
DriveFile load_drive_file(const std::string& path, const std::vector<std::string>& joint_names);
// Same from TOML text; `source` (a path or "<string>") prefixes every error message.
DriveFile drive_file_from_string(std::string_view toml_text, const std::vector<std::string>& joint_names,
                                 const std::string& source = "<string>");

}  // namespace safereflex
