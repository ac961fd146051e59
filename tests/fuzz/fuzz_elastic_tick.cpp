// libFuzzer target: the input bytes choose an ElasticPipeline configuration (strategy 0-4, link
// or motor reference, reaction delay, divider, measured or differentiated theta_dot) and drive a
// sequence of joint ticks on the built-in lwr3 (7 joints, with drive parameters). Every tick's
// output is checked (fuzz_common.hpp, check_tick): status != ok only with state FAULT, bad input
// always reported, a known state, the brake in FAULT, a finite command within +-tau_max; and,
// when the header asks for it, a twin pipeline fed the same inputs must give bitwise the same outputs.
//
// Input layout (every byte string is a valid program; a used-up input reads as zeros):
//   byte 0          strategy b % 5; motor reference if (b / 5) is odd; theta_dot measured from
//                   the first tick if (b / 10) is odd
//   byte 1          reaction delay b & 7 joint ticks (kMaxReactionDelay if bit 7 is set);
//                   divider 1 + ((b >> 3) & 3); bit 5: plausibility checks off (input monitor's
//                   speed and torque factors inf); bit 6 a twin pipeline checks determinism
//   then per step   control byte c:
//                     bits 0-1  request: none, resume, reset, none
//                     bit 2     wrong size: the next byte (signed) is the input's n
//                     bit 3     feedback: tau_J = the previous motor command
//                     bit 4     integrate: theta += theta_dot * joint dt before the tick
//                     bits 5-7  number of edits 0..6; 7 = no edits, the next byte + 1 is a repeat
//                               count (the same input ticked again, request on the first only)
//                   edits, each: field byte f (field f % 10, joint (f / 10) % 8 with 7 = all,
//                     add instead of set when (f / 80) is odd) and a value (Bytes::value):
//                     fields 0-6 theta, tau_J, theta_dot, q_d, qd_d, qdd_d, qddd_d;
//                     7 = toggle has_theta_dot (a change is bad input by contract);
//                     8 = sequence numbering on, offset += next signed byte (where ElasticInput
//                     has `sequence`); 9 = deadline missed on this tick (where it has it).
#include <algorithm>
#include <array>
#include <cstring>
#include <optional>

#include "fuzz_common.hpp"

using namespace safereflex;
using namespace safereflex::fuzz;

namespace {

constexpr int kMaxTicks = 1024;

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

void require_same(const ElasticOutput& a, const ElasticOutput& b, int n, long t) {
  bool same = a.tick == b.tick && a.high_level == b.high_level && a.status == b.status && a.state == b.state &&
              a.collision == b.collision && a.over == b.over && a.brake == b.brake && a.saturated == b.saturated &&
              a.trajectory_stopped == b.trajectory_stopped && a.joint == b.joint &&
              a.isolated_link == b.isolated_link && same_bits(a.peak, b.peak) && same_bits(a.r_norm, b.r_norm) &&
              a.gravity_iterations == b.gravity_iterations;
  for (int j = 0; j < n; ++j)
    same = same && same_bits(a.tau_cmd[j], b.tau_cmd[j]) && same_bits(a.r[j], b.r[j]) &&
           same_bits(a.threshold[j], b.threshold[j]) && same_bits(a.theta_d[j], b.theta_d[j]) &&
           same_bits(a.tau_J_d[j], b.tau_J_d[j]);
  require(same, "two pipelines fed the same inputs gave different outputs (not deterministic)", t);
}

bool bad_input(const ElasticInput& in, int n) {
  if (in.n != n) return true;
  for (const double* v : {in.theta, in.tau_J, in.q_d, in.qd_d, in.qdd_d, in.qddd_d})
    for (int j = 0; j < n; ++j)
      if (!std::isfinite(v[j])) return true;
  if (in.has_theta_dot)
    for (int j = 0; j < n; ++j)
      if (!std::isfinite(in.theta_dot[j])) return true;
  return false;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::shared_ptr<const RobotModel> model = lwr3();
  static const std::array<ElasticPipelineConfig, 5> defaults = {
      ElasticPipelineConfig::defaults(*model, static_cast<Strategy>(0)), ElasticPipelineConfig::defaults(*model, static_cast<Strategy>(1)),
      ElasticPipelineConfig::defaults(*model, static_cast<Strategy>(2)), ElasticPipelineConfig::defaults(*model, static_cast<Strategy>(3)),
      ElasticPipelineConfig::defaults(*model, static_cast<Strategy>(4))};
  const int n = model->dof();

  Bytes bytes(data, size);
  const std::uint8_t b0 = bytes.u8(), b1 = bytes.u8();
  ElasticPipelineConfig config = defaults[b0 % 5];
  config.reference = (b0 / 5) % 2 ? ReferenceKind::motor : ReferenceKind::link;
  config.reaction_delay_ticks = (b1 & 0x80) ? kMaxReactionDelay : (b1 & 7);
  config.divider = 1 + ((b1 >> 3) & 3);
  if (b1 & 0x20) relax_input_checks(config, 0);
  ElasticPipeline pipe(model, config);
  std::optional<ElasticPipeline> twin;
  const bool with_twin = b1 & 0x40;
  if (with_twin) twin.emplace(model, config);

  ElasticInput in;
  in.n = n;
  in.has_theta_dot = (b0 / 10) % 2 == 1;
  ElasticOutput out, twin_out;
  double* fields[7] = {in.theta, in.tau_J, in.theta_dot, in.q_d, in.qd_d, in.qdd_d, in.qddd_d};
  const double dt = pipe.clock().joint_dt();
  bool numbered = false;
  std::int64_t offset = 0, tick = 0;

  while (!bytes.empty() && tick < kMaxTicks) {
    const std::uint8_t c = bytes.u8();
    const Request request = request_of(c);
    in.n = (c & 4) ? bytes.i8() : n;
    const bool feedback = c & 8, integrate = c & 16;
    const int k = c >> 5;
    const int repeat = k == 7 ? 1 + bytes.u8() : 1;
    bool deadline_missed = false;
    for (int e = 0; e < (k == 7 ? 0 : k); ++e) {
      const std::uint8_t f = bytes.u8();
      const int field = f % 10, joint = (f / 10) % 8;
      const bool add = (f / 80) % 2 == 1;
      if (field == 7) {
        in.has_theta_dot = !in.has_theta_dot;
        continue;
      }
      if (field == 8) {
        numbered = true;
        offset += bytes.i8();
        continue;
      }
      if (field == 9) {
        deadline_missed = true;
        continue;
      }
      const double v = bytes.value();
      for (int j = joint == 7 ? 0 : joint; j < (joint == 7 ? n : joint + 1); ++j)
        fields[field][j] = add ? fields[field][j] + v : v;
    }
    for (int r = 0; r < repeat && tick < kMaxTicks; ++r) {
      in.request = r == 0 ? request : Request::none;
      if (feedback) std::copy(out.tau_cmd, out.tau_cmd + n, in.tau_J);
      if (integrate)
        for (int j = 0; j < n; ++j) in.theta[j] += in.theta_dot[j] * dt;
      if (numbered) set_sequence(in, tick + offset, 0);
      set_deadline_missed(in, deadline_missed && r == 0, 0);
      const bool bad = bad_input(in, n);
      pipe.tick(in, out);
      if (with_twin) twin->tick(in, twin_out);
      check_tick(*model, out, pipe.state(), tick, bad);
      if (with_twin) require_same(out, twin_out, n, static_cast<long>(tick));
      ++tick;
      if (tick % 64 == 0) drain_events(pipe.events());
    }
  }
  drain_events(pipe.events());
  return 0;
}
