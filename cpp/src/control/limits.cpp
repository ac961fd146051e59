#include "safereflex/control/limits.hpp"

#include <algorithm>

namespace safereflex {

namespace {
// Clamp each tau_i to [lo_i, hi_i]; true if any was clamped.
template <class Lo, class Hi>
bool clamp_each(const Lo& lo, const Hi& hi, OutVec tau) {
  bool clamped = false;
  for (Eigen::Index i = 0; i < tau.size(); ++i) {
    const double t = std::clamp(tau[i], lo(i), hi(i));
    clamped |= t != tau[i];
    tau[i] = t;
  }
  return clamped;
}
}  // namespace

bool saturate(ConstVec tau_max, OutVec tau) {
  return clamp_each([&](Eigen::Index i) { return -tau_max[i]; }, [&](Eigen::Index i) { return tau_max[i]; }, tau);
}

bool limit_rate(ConstVec tau_prev, ConstVec max_step, OutVec tau) {
  return clamp_each([&](Eigen::Index i) { return tau_prev[i] - max_step[i]; },
                    [&](Eigen::Index i) { return tau_prev[i] + max_step[i]; }, tau);
}

}  // namespace safereflex
