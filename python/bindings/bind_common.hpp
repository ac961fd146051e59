// Helpers shared by the bind_<module>.cpp files: argument conversion with the errors the
// Python API promises (ValueError naming the argument, the shape it got and the shape wanted).
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <string>

#include "safereflex/status.hpp"
#include "safereflex/supervisor/supervisor.hpp"

namespace safereflex::python {

namespace py = pybind11;

// Shape of a numpy array as "(a, b)".
std::string shape_string(const py::array& a);

// Convert `obj` to a float64 vector of length n (n < 0: any length); raise ValueError naming
// `name` for a non-numeric input, a wrong shape or a non-finite value.
Eigen::VectorXd vector_arg(const py::handle& obj, const char* name, Eigen::Index n);
// Same for a (rows, cols) matrix; rows < 0 means any number of rows.
Eigen::MatrixXd matrix_arg(const py::handle& obj, const char* name, Eigen::Index rows, Eigen::Index cols);

// safereflex.ConfigError: the Python face of safereflex::ConfigError (config_error.hpp), a
// ValueError subclass with .field (the C++ path, "detection.r_low") and .index (the joint, or
// None). Registered first, so every binding that lets a validate() error through raises it.
void bind_config_error(py::module_& m);

// Gains K (scalar or (n,)), each > 0 [1/s]; ValueError naming `name` otherwise.
Eigen::VectorXd gains_arg(const py::object& K, const char* name, int n);
// The N-1 sample intervals [s] from exactly one of dt (uniform step) and t (N time stamps,
// strictly increasing); ValueError naming the argument and the offending stamps otherwise.
Eigen::VectorXd intervals_arg(const py::object& dt, const py::object& t, Eigen::Index N);

// Raise RuntimeError for a non-ok status that argument checking should have prevented.
void throw_on_error(Status s, const char* what);

// A supervisor event as a dict: tick, from, to (OperationState), cause, status (str), joint,
// isolated_link, peak_residual.
py::dict event_dict(const Event& e);

}  // namespace safereflex::python
