// The library's named defaults (safereflex/defaults.hpp): the Strategy enum and the constants
// module safereflex.defaults, so that Python code and users read the paper's numbers from the
// one place C++ defines them.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include <array>
#include <vector>

#include "bind_common.hpp"
#include "safereflex/defaults.hpp"

namespace safereflex::python {

void bind_defaults(py::module_& m) {
  py::enum_<Strategy> strategy(m, "Strategy", py::arithmetic(),
                      "The elastic pipeline's reaction strategies 0-4 (paper Sect. IV); an int 0-4 converts, and "
                      "int(s) gives the paper's number");
  strategy.value("none", Strategy::none, "0: keep tracking; the states are only logged")
      .value("hold", Strategy::hold, "1: freeze theta_d where it was, high-gain position hold")
      .value("floating", Strategy::floating, "2: tau_J,d = g_bar(theta), K_P = 0: the arm floats")
      .value("reflex_torque", Strategy::reflex_torque, "3: tau_J,d = K_R r_EJ + g_bar(theta), K_P = 0")
      .value("admittance", Strategy::admittance, "4: tau_J,d = g_bar(theta), theta_d_dot = K_R r_EJ integrated");
  py::implicitly_convertible<int, Strategy>();
  // a strategy equals its paper number (pybind11's enum class compares with its own type only)
  auto same = [](const py::object& a, const py::object& b) {
    return (py::isinstance<py::int_>(b) || py::isinstance<Strategy>(b)) && py::int_(a).equal(py::int_(b));
  };
  strategy.attr("__eq__") = py::cpp_function(same, py::is_method(strategy), py::arg("other"));
  strategy.attr("__ne__") = py::cpp_function([same](const py::object& a, const py::object& b) { return !same(a, b); },
                                             py::is_method(strategy), py::arg("other"));

  // a namespace of constants (a class, so that the module stays one file for the stub generator)
  struct DefaultsNamespace {};
  py::class_<DefaultsNamespace> d(m, "defaults", "The library's default constants (safereflex/defaults.hpp)");
  d.attr("RESIDUAL_GAIN") = defaults::kResidualGain;
  d.attr("ENERGY_GAIN") = defaults::kEnergyGain;
  d.attr("THRESHOLD_FRACTION") = defaults::kThresholdFraction;
  d.attr("R_STOP_FRACTION") = defaults::kRStopFraction;
  d.attr("REFLEX_TORQUE_GAIN") = defaults::kReflexTorqueGain;
  d.attr("ADMITTANCE_GAIN") = defaults::kAdmittanceGain;
  d.attr("DISSIPATION_LINEAR_ZONE") = defaults::kDissipationLinearZone;
  d.attr("COLLISION_LEVEL_FACTOR") = defaults::kCollisionLevelFactor;
  d.attr("GUIDED_SPEED") = defaults::kGuidedSpeed;
  auto degrees = [](const std::array<double, 7>& a) { return py::tuple(py::cast(std::vector<double>(a.begin(), a.end()))); };
  d.attr("BALLOON_THETA_IN_DEG") = degrees(defaults::kBalloonThetaInDeg);
  d.attr("BALLOON_THETA_FIN_DEG") = degrees(defaults::kBalloonThetaFinDeg);
  d.attr("BALLOON_SLOW_SPEED_DEG") = defaults::kBalloonSlowSpeedDeg;
  d.attr("BALLOON_FAST_SPEED_DEG") = defaults::kBalloonFastSpeedDeg;
  d.def_static(
      "r_stop", [](const py::object& r_low) { return defaults::r_stop(vector_arg(r_low, "r_low", -1)); }, py::arg("r_low"),
      "r_stop below which REFLEX ends: R_STOP_FRACTION * min(r_low) [N m]");
  d.def_static(
      "reflex_gain", [](const Arg<Strategy>& s) { return defaults::reflex_gain(object_arg(s, "strategy")); }, py::arg("strategy"),
      "the paper's K_R of a strategy: 1.4 (3) [-], 0.05 (4) [rad/s per N m], else 0");
}

}  // namespace safereflex::python
