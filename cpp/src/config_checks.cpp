#include "config_checks.hpp"

#include <cmath>
#include <sstream>

namespace safereflex::detail {

bool satisfies(double x, Bound bound) {
  switch (bound) {
    case Bound::positive: return std::isfinite(x) && x > 0.0;
    case Bound::nonnegative: return std::isfinite(x) && x >= 0.0;
    case Bound::positive_or_inf: return x > 0.0;  // NaN fails
  }
  return false;
}
const char* wanted(Bound bound) {
  switch (bound) {
    case Bound::positive: return "finite and > 0";
    case Bound::nonnegative: return "finite and >= 0";
    case Bound::positive_or_inf: return "> 0 (inf: no limit)";
  }
  return "";
}

std::string number(double x) {
  std::ostringstream s;
  s.precision(10);
  s << x;
  return s.str();
}

void check_vector(const char* field, const Eigen::VectorXd& v, int n, Bound bound, const char* unit) {
  if (v.size() != n)
    throw ConfigError(field, std::string(field) + ": expected " + std::to_string(n) + " values (one per joint), got " +
                                 std::to_string(v.size()));
  for (int i = 0; i < n; ++i)
    if (!satisfies(v[i], bound))
      throw ConfigError(field, i, std::string(field) + "[" + std::to_string(i) + "] = " + number(v[i]) + ": expected " +
                                     wanted(bound) + " " + unit);
}

void check_optional_vector(const char* field, const Eigen::VectorXd& v, int n, Bound bound, const char* unit) {
  if (v.size() != 0) check_vector(field, v, n, bound, unit);
}

void check_scalar(const char* field, double x, Bound bound, const char* unit) {
  if (!satisfies(x, bound))
    throw ConfigError(field, std::string(field) + " = " + number(x) + ": expected " + wanted(bound) + " " + unit);
}

}  // namespace safereflex::detail
