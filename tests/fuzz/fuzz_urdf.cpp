// libFuzzer target: RobotModel::from_urdf_string on arbitrary text.
//
// Base and tip link: an input whose first line is "#<base> <tip> [gx gy gz]" names them, and
// optionally the gravity vector [m/s^2] (the rest is the URDF; default gravity otherwise); otherwise the harness parses the text with urdfdom itself (silently) and takes the root
// link as base and the deepest link (first by name on a tie) as tip, so that any URDF the fuzzer
// makes is cut along its longest chain. Text urdfdom refuses gets the names "base_link"/"tool0".
//
// Allowed outcome: a model, or std::invalid_argument / std::runtime_error. Any other exception,
// a crash or a sanitizer report is a finding. A model that loads must be a defined one: finite
// body data, unit joint axes, mass >= 0, no NaN joint limit, torque and speed limits > 0. Then
// RigidPipelineConfig::defaults + RigidPipeline (which may refuse the model, e.g. no finite torque
// limit) and a few ticks (rest, mid-range, NaN, reset) with the tick invariants of fuzz_common.hpp.
#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include <map>
#include <sstream>

#include "fuzz_common.hpp"

using namespace safereflex;
using namespace safereflex::fuzz;

namespace {

class Silent : public console_bridge::OutputHandler {
 public:
  void log(const std::string&, console_bridge::LogLevel, const char*, int) override {}
};

// Root link and the deepest link of what urdfdom makes of the text; false if it refuses it.
bool longest_chain(const std::string& xml, std::string& base, std::string& tip) {
  Silent silent;
  console_bridge::useOutputHandler(&silent);
  const urdf::ModelInterfaceSharedPtr m = urdf::parseURDF(xml);
  console_bridge::restorePreviousOutputHandler();
  if (!m || !m->getRoot()) return false;
  base = m->getRoot()->name;
  int best = -1;
  for (const auto& [name, link] : m->links_) {  // std::map: by name
    int depth = 0;
    for (urdf::LinkConstSharedPtr l = link; l && l->getParent() && depth <= 10000; l = l->getParent()) ++depth;
    if (depth > best) best = depth, tip = name;
  }
  return true;
}

void check_model(const RobotModel& m) {
  for (int i = 0; i < m.dof(); ++i) {
    const Body& b = m.bodies()[i];
    require(b.R_parent.allFinite() && b.p_parent.allFinite() && b.axis.allFinite() && b.com.allFinite() &&
                b.I_com.allFinite() && std::isfinite(b.mass),
            "loaded model has a non-finite body entry", -1, i);
    require(std::abs(b.axis.norm() - 1.0) < 1e-9, "loaded model has a joint axis that is not a unit vector", -1, i,
            b.axis.norm());
    require(b.mass >= 0.0, "loaded model has a negative mass", -1, i, b.mass);
    require(!std::isnan(m.q_min()[i]) && !std::isnan(m.q_max()[i]), "loaded model has a NaN position limit", -1, i);
    require(m.qd_max()[i] > 0.0, "loaded model has a speed limit that is not > 0", -1, i, m.qd_max()[i]);
    require(m.tau_max()[i] > 0.0, "loaded model has a torque limit that is not > 0", -1, i, m.tau_max()[i]);
  }
  require(m.tip_rotation().allFinite() && m.tip_translation().allFinite(), "loaded model has a non-finite tip frame");
}

// A few ticks of a rigid pipeline on the loaded model, when it accepts the model.
void tick_model(const std::shared_ptr<const RobotModel>& model) {
  const int n = model->dof();
  if (n > kMaxDof) return;
  std::unique_ptr<RigidPipeline> pipe;
  if (!guarded([&] { pipe = std::make_unique<RigidPipeline>(model, RigidPipelineConfig::defaults(*model)); })) return;
  RigidInput in;
  in.n = n;
  RigidOutput out;
  for (int t = 0; t < 4; ++t) {
    for (int j = 0; j < n; ++j) {
      const double lo = model->q_min()[j], hi = model->q_max()[j];
      in.q[j] = in.q_d[j] = t == 1 && std::isfinite(lo) && std::isfinite(hi) ? 0.5 * (lo + hi) : 0.0;
    }
    if (t == 2 && n > 0) in.q[0] = std::numeric_limits<double>::quiet_NaN();
    in.request = t == 3 ? Request::reset : Request::none;
    const bool bad = t == 2 && n > 0;
    pipe->tick(in, out);
    check_tick(*model, out, pipe->state(), t, bad);
  }
  drain_events(pipe->events());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string xml(reinterpret_cast<const char*>(data), size);
  std::string base = "base_link", tip = "tool0";
  Eigen::Vector3d gravity = RobotModel::default_gravity();
  if (!xml.empty() && xml[0] == '#') {
    const std::size_t eol = xml.find('\n');
    std::istringstream header(xml.substr(1, eol == std::string::npos ? std::string::npos : eol - 1));
    header >> base >> tip;
    std::string g[3];
    if (header >> g[0] >> g[1] >> g[2])  // strtod: also "nan", "inf", "1e308"
      for (int i = 0; i < 3; ++i) gravity[i] = std::strtod(g[i].c_str(), nullptr);
    xml = eol == std::string::npos ? "" : xml.substr(eol + 1);
  } else {
    longest_chain(xml, base, tip);
  }
  std::shared_ptr<const RobotModel> model;
  if (!guarded([&] {
        model = std::make_shared<const RobotModel>(RobotModel::from_urdf_string(xml, base, tip, gravity));
      }))
    return 0;
  check_model(*model);
  tick_model(model);
  return 0;
}
