// Construction-time checks of configuration vectors and scalars (not real-time: they throw
// safereflex::ConfigError, a std::invalid_argument, carrying the field and the joint index, with
// a message naming the field, the index and the value).
#pragma once

#include <Eigen/Core>
#include <string>

#include "safereflex/config_error.hpp"

namespace safereflex::detail {

enum class Bound { positive, nonnegative, positive_or_inf };  // positive_or_inf: > 0, +inf allowed (off)

// Whether x satisfies the bound, and the bound as text ("finite and > 0").
bool satisfies(double x, Bound bound);
const char* wanted(Bound bound);

// v has n entries, each finite and > 0 (positive) or >= 0 (nonnegative); `unit` ends the message.
void check_vector(const char* field, const Eigen::VectorXd& v, int n, Bound bound, const char* unit);
// Same for an optional vector: empty is accepted.
void check_optional_vector(const char* field, const Eigen::VectorXd& v, int n, Bound bound, const char* unit);
// x finite and > 0 / >= 0.
void check_scalar(const char* field, double x, Bound bound, const char* unit);
// A number for messages: up to 10 significant digits ("0.1", "inf", "nan").
std::string number(double x);

// c after c.validate(model) (which throws): for a constructor's initializer list.
template <class Config, class Model>
const Config& validated(const Config& c, const Model& model) {
  c.validate(model);
  return c;
}

// Run a nested check (a member's validate()) and rethrow its ConfigError under the member's
// name: nested("detection", [&] { detection.validate(n); }) turns "r_low" into "detection.r_low".
template <class Check>
void nested(const char* member, Check&& check) {
  try {
    check();
  } catch (const ConfigError& e) {
    throw e.within(member);
  }
}

}  // namespace safereflex::detail
