#include "safereflex/model/builtin_models.hpp"

#include <cstdlib>
#include <stdexcept>

namespace safereflex {
namespace {

struct Builtin {
  const char* name;
  const char* base_link;
  const char* tip_link;
};
constexpr Builtin kBuiltins[] = {
    {"planar_2r", "base", "tip"},
    {"elbow_3r", "base", "tip"},
    {"lwr3", "lwr3_base", "lwr3_flange"},
};

}  // namespace

std::string default_model_dir() {
  if (const char* dir = std::getenv("SAFEREFLEX_MODEL_DIR")) return dir;
  return SAFEREFLEX_MODEL_INSTALL_DIR;
}

std::vector<std::string> builtin_model_names() {
  std::vector<std::string> names;
  for (const Builtin& b : kBuiltins) names.emplace_back(b.name);
  return names;
}

RobotModel builtin_model(const std::string& name, const std::string& model_dir) {
  for (const Builtin& b : kBuiltins) {
    if (name != b.name) continue;
    const std::string stem = model_dir + "/" + b.name;
    return RobotModel::from_urdf(stem + ".urdf", b.base_link, b.tip_link,
                                 RobotModel::default_gravity(), stem + ".drive.toml");
  }
  std::string known;
  for (const Builtin& b : kBuiltins) known += (known.empty() ? "" : ", ") + std::string(b.name);
  throw std::invalid_argument("no built-in model '" + name + "' (known: " + known + ")");
}

}  // namespace safereflex
