// libFuzzer target: the input bytes drive a sequence of RigidPipeline::tick() calls on the
// built-in lwr3 (7 joints), and every tick's output is checked (fuzz_common.hpp, check_tick):
// status != ok only with state FAULT, bad input always reported, a known state, the brake in
// FAULT, and a finite command within +-tau_max. When the header asks for it, a twin pipeline gets
// the same inputs and must give bitwise the same outputs (the tick's determinism contract).
//
// Input layout (every byte string is a valid program; a used-up input reads as zeros):
//   byte 0          bits 0-1 period dt: 1 ms, 0.25 ms, 4 ms or 10 ms; bit 2 plausibility
//                   checks off (input monitor's speed and torque factors inf); bits 3-4
//                   max_sample_gap - 1; bit 7 a twin pipeline checks determinism
//   then per step   control byte c:
//                     bits 0-1  request: none, resume, reset, none
//                     bit 2     wrong size: the next byte (signed) is the input's n
//                     bit 3     feedback: tau_applied = the previous command (a closed loop)
//                     bit 4     integrate: q += qd * dt before the tick
//                     bits 5-7  number of edits 0..6; 7 = no edits, the next byte + 1 is a repeat
//                               count (the same input ticked again, request on the first only)
//                   edits, each: field byte f (field f % 8, joint (f / 8) % 8 with 7 = all,
//                     add instead of set when (f / 64) is odd) and a value (Bytes::value):
//                     fields 0-5 q, qd, tau_applied, q_d, qd_d, qdd_d; 6 = sequence numbering on,
//                     offset += next signed byte (only where RigidInput has `sequence`);
//                     7 = deadline missed on this tick (only where RigidInput has it).
// The inputs persist between steps: an edit changes one entry and the rest stays as it was.
#include <algorithm>
#include <cstring>
#include <optional>

#include "fuzz_common.hpp"

using namespace safereflex;
using namespace safereflex::fuzz;

namespace {

constexpr int kMaxTicks = 1024;

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

void require_same(const RigidOutput& a, const RigidOutput& b, int n, long t) {
  bool same = a.tick == b.tick && a.status == b.status && a.state == b.state && a.collision == b.collision &&
              a.over == b.over && a.brake == b.brake && a.saturated == b.saturated && a.joint == b.joint &&
              a.isolated_link == b.isolated_link && same_bits(a.peak, b.peak) && same_bits(a.r_norm, b.r_norm) &&
              same_bits(a.sigma, b.sigma);
  for (int j = 0; j < n; ++j)
    same = same && same_bits(a.tau_cmd[j], b.tau_cmd[j]) && same_bits(a.r[j], b.r[j]) &&
           same_bits(a.threshold[j], b.threshold[j]);
  require(same, "two pipelines fed the same inputs gave different outputs (not deterministic)", t);
}

bool bad_input(const RigidInput& in, int n) {
  if (in.n != n) return true;
  for (const double* v : {in.q, in.qd, in.tau_applied, in.q_d, in.qd_d, in.qdd_d})
    for (int j = 0; j < n; ++j)
      if (!std::isfinite(v[j])) return true;
  return false;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::shared_ptr<const RobotModel> model = lwr3();
  static const RigidPipelineConfig defaults = RigidPipelineConfig::defaults(*model);
  const int n = model->dof();

  Bytes bytes(data, size);
  RigidPipelineConfig config = defaults;
  static constexpr double kDt[4] = {1e-3, 2.5e-4, 4e-3, 1e-2};
  const std::uint8_t b0 = bytes.u8();
  config.dt = kDt[b0 & 3];
  if (b0 & 4) relax_input_checks(config, 0);
  set_max_sample_gap(config, 1 + ((b0 >> 3) & 3), 0);
  RigidPipeline pipe(model, config);
  std::optional<RigidPipeline> twin;
  const bool with_twin = b0 & 0x80;
  if (with_twin) twin.emplace(model, config);

  RigidInput in;
  in.n = n;
  RigidOutput out, twin_out;
  double* fields[6] = {in.q, in.qd, in.tau_applied, in.q_d, in.qd_d, in.qdd_d};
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
      const int field = f % 8, joint = (f / 8) % 8;
      const bool add = (f / 64) % 2 == 1;
      if (field == 6) {
        numbered = true;
        offset += bytes.i8();
        continue;
      }
      if (field == 7) {
        deadline_missed = true;
        continue;
      }
      const double v = bytes.value();
      for (int j = joint == 7 ? 0 : joint; j < (joint == 7 ? n : joint + 1); ++j)
        fields[field][j] = add ? fields[field][j] + v : v;
    }
    for (int r = 0; r < repeat && tick < kMaxTicks; ++r) {
      in.request = r == 0 ? request : Request::none;
      if (feedback) std::copy(out.tau_cmd, out.tau_cmd + n, in.tau_applied);
      if (integrate)
        for (int j = 0; j < n; ++j) in.q[j] += in.qd[j] * config.dt;
      if (numbered) set_sequence(in, tick + offset, 0);
      set_deadline_missed(in, deadline_missed && r == 0, 0);
      const bool bad = bad_input(in, n);
      pipe.tick(in, out);
      if (with_twin) twin->tick(in, twin_out);
      check_tick(*model, out, pipe.state(), tick, bad);
      require(pipe.ticks() == tick + 1, "ticks() is not the number of ticks done", static_cast<long>(tick));
      if (with_twin) require_same(out, twin_out, n, static_cast<long>(tick));
      ++tick;
      if (tick % 64 == 0) drain_events(pipe.events());
    }
  }
  drain_events(pipe.events());
  return 0;
}
