// The built-in robot models, shipped as data files: <name>.urdf + <name>.drive.toml.
//
//   planar_2r  2 revolute joints in a vertical plane (closed-form dynamics in the tests)
//   elbow_3r   a 3R elbow arm with off-axis centres of mass
//   lwr3       a DLR-III-like 7-DoF lightweight arm (KUKA LWR 4 data; docs/models.md)
//
// The data files are installed to <prefix>/share/safereflex/models and, in the Python
// package, to safereflex/data/models. Not real-time (reads files, allocates, throws).
#pragma once

#include <string>
#include <vector>

#include "safereflex/model/robot_model.hpp"

namespace safereflex {

// The folder of the installed model files; the environment variable SAFEREFLEX_MODEL_DIR
// overrides it.
std::string default_model_dir();

// Names of the built-in models.
std::vector<std::string> builtin_model_names();

// Load built-in model `name` (URDF, base and tip link, drive parameters) from `model_dir`.
RobotModel builtin_model(const std::string& name, const std::string& model_dir = default_model_dir());

}  // namespace safereflex
