// What a Status::singular from dynamics.hpp means (factor_mass_matrix, behind forward_dynamics,
// is its only source): the one spelling of it in every error message that reports one (the
// plants' forward dynamics, the Python bindings' throw_on_error). Not real-time code: a string
// for a message that ends the run.
#pragma once

#include "safereflex/dynamics/dynamics.hpp"

namespace safereflex {

inline constexpr const char* kSingularMassMatrix =
    "M(q) is singular at this q (a Cholesky pivot below kMassMatrixFloor = 1e-10 x its largest diagonal "
    "entry): no acceleration is defined";
static_assert(kMassMatrixFloor == 1e-10, "kSingularMassMatrix states the floor: change both");

}  // namespace safereflex
