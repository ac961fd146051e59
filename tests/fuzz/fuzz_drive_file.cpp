// libFuzzer target: the drive-parameter TOML parser (model/drive_parameters.hpp) for the joints of
// the built-in lwr3, through RobotModel::with_drive_file (parse, then the size and sign checks of
// with_drive / with_friction).
//
// The loader takes a path: each input is written to one temporary file per process (in /dev/shm
// when there is one, else $TMPDIR or /tmp). When drive_parameters.hpp declares the string entry
// point drive_file_from_string(text, joint_names, source), CMake defines
// SAFEREFLEX_FUZZ_DRIVE_FROM_STRING and the harness calls it instead (no file system per run).
//
// Allowed outcome: a model, or std::invalid_argument / std::runtime_error. Any other exception,
// a crash or a sanitizer report is a finding. A file that loads must give finite parameters, and
// an elastic pipeline on it is either refused at construction (std::invalid_argument) or keeps
// the tick invariants (fuzz_common.hpp) over a few ticks at rest, with NaN input and a reset.
#include <unistd.h>

#include <cstdio>
#include <filesystem>

#include "fuzz_common.hpp"
#include "safereflex/model/drive_parameters.hpp"

using namespace safereflex;
using namespace safereflex::fuzz;

namespace {

#ifndef SAFEREFLEX_FUZZ_DRIVE_FROM_STRING
const std::string& temp_path() {
  static const std::string path = [] {
    std::string dir = std::filesystem::is_directory("/dev/shm") ? "/dev/shm" : "";
    if (dir.empty()) dir = std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp";
    return dir + "/safereflex_fuzz_drive_" + std::to_string(getpid()) + ".toml";
  }();
  return path;
}

struct RemoveAtExit {
  ~RemoveAtExit() { std::remove(temp_path().c_str()); }
};
#endif

RobotModel load(const RobotModel& base, const std::uint8_t* data, std::size_t size) {
#ifdef SAFEREFLEX_FUZZ_DRIVE_FROM_STRING
  const DriveFile d = drive_file_from_string(std::string(reinterpret_cast<const char*>(data), size),
                                             base.joint_names(), "<fuzz>");
  // as RobotModel::with_drive_file: a friction-only file keeps the base model's drive parameters
  return d.drive ? base.with_drive(*d.drive).with_friction(d.friction) : base.with_friction(d.friction);
#else
  static RemoveAtExit cleanup;
  std::FILE* f = std::fopen(temp_path().c_str(), "wb");
  require(f != nullptr, "cannot write the temporary drive file");
  require(std::fwrite(data, 1, size, f) == size, "cannot write the temporary drive file");
  std::fclose(f);
  return base.with_drive_file(temp_path());
#endif
}

void check_drive(const RobotModel& m) {
  const DriveParameters& d = m.drive();
  const FrictionParameters& f = m.friction();
  for (const Eigen::VectorXd* v : {&d.gear_ratio, &d.B, &d.K, &d.D, &f.viscous, &f.coulomb, &f.velocity_scale, &f.offset}) {
    require(v->size() == m.dof(), "drive parameter vector of the wrong size", -1, -1, static_cast<double>(v->size()));
    require(v->allFinite(), "drive parameter not finite");
  }
}

void tick_model(const std::shared_ptr<const RobotModel>& model) {
  std::unique_ptr<ElasticPipeline> pipe;
  if (!guarded([&] { pipe = std::make_unique<ElasticPipeline>(model, ElasticPipelineConfig::defaults(*model)); }))
    return;
  ElasticInput in;
  in.n = model->dof();
  ElasticOutput out;
  for (int t = 0; t < 8; ++t) {
    in.theta[0] = t == 5 ? std::numeric_limits<double>::quiet_NaN() : 0.01 * t;
    in.request = t == 6 ? Request::reset : Request::none;
    pipe->tick(in, out);
    check_tick(*model, out, pipe->state(), t, t == 5);
  }
  drain_events(pipe->events());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::shared_ptr<const RobotModel> base = lwr3();
  std::shared_ptr<const RobotModel> model;
  if (!guarded([&] { model = std::make_shared<const RobotModel>(load(*base, data, size)); })) return 0;
  require(model->has_drive(), "a loaded drive file gave a model without drive parameters");
  check_drive(*model);
  tick_model(model);
  return 0;
}
