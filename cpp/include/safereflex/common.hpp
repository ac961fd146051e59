// What every part of the library shares: the capacity of the plain tick structs and the Eigen
// aliases for a view onto such a struct's arrays. Include this instead of another component's
// header for a constant.
#pragma once

#include <Eigen/Core>

namespace safereflex {

inline constexpr int kMaxDof = 32;  // capacity of the plain tick structs (RigidInput, ElasticOutput, ...)

using ConstVectorMap = Eigen::Map<const Eigen::VectorXd>;  // a read-only (N,) view, e.g. of RigidInput::q
using ConstVec = Eigen::Ref<const Eigen::VectorXd>;        // an (N,) argument, read
using OutVec = Eigen::Ref<Eigen::VectorXd>;                // an (N,) argument, written
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;  // samples x N traces

}  // namespace safereflex
