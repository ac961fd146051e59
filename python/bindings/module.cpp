// The compiled module safereflex._core: gathers one bind_<module>() per C++ module.
#include "bind_common.hpp"

namespace safereflex::python {
void bind_defaults(py::module_& m);
void bind_model(py::module_& m);
void bind_dynamics(py::module_& m);
void bind_observers(py::module_& m);
void bind_detection(py::module_& m);
void bind_identification(py::module_& m);
void bind_rt(py::module_& m);
void bind_sim(py::module_& m);
void bind_elastic_gravity(py::module_& m);
void bind_simulation(py::module_& m);
}  // namespace safereflex::python

PYBIND11_MODULE(_core, m) {
  m.doc() = "safereflex C++ core: robot models, dynamics, observers (see the safereflex package)";
  safereflex::python::bind_config_error(m);  // first: the translator covers every binding
  safereflex::python::bind_progress(m);      // before the batch functions and simulators that take one
  safereflex::python::bind_defaults(m);
  safereflex::python::bind_model(m);
  safereflex::python::bind_dynamics(m);
  safereflex::python::bind_observers(m);
  safereflex::python::bind_identification(m);
  safereflex::python::bind_rt(m);
  safereflex::python::bind_detection(m);
  safereflex::python::bind_sim(m);
  safereflex::python::bind_elastic_gravity(m);
  safereflex::python::bind_simulation(m);
}
