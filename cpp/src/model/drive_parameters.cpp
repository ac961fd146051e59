#include "safereflex/model/drive_parameters.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <toml++/toml.h>

namespace safereflex {
namespace {

constexpr const char* kFormat = "safereflex-drive-1";

struct Key {
  const char* name;
  bool required;
  double fallback;
};
// the first four (the drive) go together: every joint has all four, or no joint has any (a
// friction-only file, for a rigid model)
constexpr int kDriveKeys = 4;
constexpr Key kKeys[] = {{"gear_ratio", true, 0.0},        {"B", true, 0.0},
                         {"K", true, 0.0},                 {"D", true, 0.0},
                         {"friction_viscous", false, 0.0}, {"friction_coulomb", false, 0.0},
                         {"friction_velocity_scale", false, 0.01}, {"friction_offset", false, 0.0}};

[[noreturn]] void fail(const std::string& path, const std::string& msg) {
  throw std::invalid_argument(path + ": " + msg);
}

std::string known_keys() {
  std::string s;
  for (const Key& k : kKeys) s += (s.empty() ? "" : ", ") + std::string(k.name);
  return s;
}

}  // namespace

DriveFile load_drive_file(const std::string& path, const std::vector<std::string>& joint_names) {
  if (!std::filesystem::is_regular_file(path)) fail(path, "drive-parameter file not found");
  std::ifstream file(path, std::ios::binary);
  std::ostringstream text;
  text << file.rdbuf();
  if (!file) fail(path, "could not be read");
  return drive_file_from_string(text.str(), joint_names, path);
}

DriveFile drive_file_from_string(std::string_view toml_text, const std::vector<std::string>& joint_names,
                                 const std::string& source) {
  const std::string& path = source;  // every message starts with it
  toml::table doc;
  try {
    doc = toml::parse(toml_text, source);
  } catch (const toml::parse_error& e) {
    std::ostringstream s;
    s << "TOML error at line " << e.source().begin.line << ", column " << e.source().begin.column
      << ": " << e.description();
    fail(path, s.str());
  }
  for (auto&& [key, node] : doc)
    if (key != "format" && key != "joints")
      fail(path, "unknown top-level key '" + std::string(key.str()) + "' (expected 'format' and 'joints')");
  const auto format = doc["format"].value<std::string>();
  if (format != kFormat)
    fail(path, "key 'format' must be \"" + std::string(kFormat) + "\"" +
                   (format ? ", got \"" + *format + "\""
                           : doc.contains("format") ? std::string(", got a value that is not a string")
                                                    : std::string(", but it is missing")));
  const toml::table* joints = doc["joints"].as_table();
  if (!joints) fail(path, doc.contains("joints") ? "key 'joints' must be a table ([joints.<name>] sections)" : "missing table [joints]");

  const int n = static_cast<int>(joint_names.size());
  std::map<std::string, int> index;
  for (int i = 0; i < n; ++i) index[joint_names[i]] = i;
  for (auto&& [name, node] : *joints) {
    if (!index.count(std::string(name.str())))
      fail(path, "[joints." + std::string(name.str()) + "] names no moving joint of the model");
    if (!node.is_table()) fail(path, "joints." + std::string(name.str()) + " must be a table");
  }

  std::vector<Eigen::VectorXd> values(std::size(kKeys), Eigen::VectorXd(n));
  // whether the file gives drive parameters: the first joint's table decides, the rest must agree
  bool has_drive = false;
  if (n > 0)
    if (const toml::table* t = (*joints)[joint_names[0]].as_table())
      for (int k = 0; k < kDriveKeys; ++k) has_drive |= t->contains(kKeys[k].name);
  for (int i = 0; i < n; ++i) {
    const std::string where = "joints." + joint_names[i];
    const toml::table* t = (*joints)[joint_names[i]].as_table();
    if (!t) fail(path, "missing table [" + where + "]: every moving joint needs a table (an empty one for no friction)");
    std::set<std::string> seen;
    for (auto&& [key, node] : *t) {
      bool known = false;
      for (const Key& k : kKeys) known |= key.str() == k.name;
      if (!known)
        fail(path, "unknown key '" + where + "." + std::string(key.str()) + "' (known: " + known_keys() + ")");
    }
    for (size_t k = 0; k < std::size(kKeys); ++k) {
      const toml::node* node = t->get(kKeys[k].name);
      const std::string key = where + "." + kKeys[k].name;
      if (!node) {
        if (kKeys[k].required && has_drive)
          fail(path, "missing key '" + key + "' (gear_ratio, B, K and D go together: give all four on every joint, or "
                     "none for a friction-only file)");
        values[k][i] = kKeys[k].fallback;
        continue;
      }
      const auto x = node->value<double>();  // accepts integers and floats
      if (!x || !(node->is_integer() || node->is_floating_point()) || !std::isfinite(*x))
        fail(path, "key '" + key + "' must be a finite number");
      if (kKeys[k].required && !has_drive)
        fail(path, "key '" + key + "': joints." + joint_names[0] + " has no drive parameters, so this is a "
                   "friction-only file (gear_ratio, B, K and D go together: give all four on every joint, or none)");
      values[k][i] = *x;
    }
  }
  DriveFile out;
  if (has_drive) out.drive = DriveParameters{values[0], values[1], values[2], values[3]};
  out.friction = {values[4], values[5], values[6], values[7]};
  return out;
}

}  // namespace safereflex
