// Helpers shared by the bind_<module>.cpp files: argument conversion with the errors the
// Python API promises (ValueError naming the argument, the shape it got and the shape wanted;
// TypeError naming it for a number of the wrong kind). Arrays go through float_array, numbers
// through real_arg / int_value (parameters typed Real / Int / Bool), fields of the bound structs
// through SAFEREFLEX_FIELD: nothing reaches pybind11's own conversion, which would cast strings
// and complex values silently or answer "incompatible function arguments".
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <limits>
#include <string>
#include <type_traits>

#include "safereflex/status.hpp"
#include "safereflex/supervisor/supervisor.hpp"

namespace safereflex::python {

namespace py = pybind11;

// Shape of a numpy array as "(a, b)".
std::string shape_string(const py::array& a);
// The Python type name of obj ("str", "RobotModel"), for error messages.
std::string type_name(const py::handle& obj);

// The one place array input is converted, for every bound function and every array field:
// `obj` as a float64 array (any shape), after refusing what is not a real number with a
// ValueError naming `name` and `wanted` (the shape expected): None, str, bytes, an object
// array, strings, datetimes, timedeltas, structured records, complex values (never their real
// part alone), and a masked array with masked entries (one without keeps its values). Bool,
// integer and float input of any precision is accepted.
py::array_t<double> float_array(const py::handle& obj, const char* name, const std::string& wanted);
// A real number (a float, int, bool, numpy scalar or a one-element array) through float_array;
// ValueError naming `name` otherwise. Not checked for finiteness (validate() does that).
double real_arg(const py::handle& obj, const char* name);
// An integer (int or numpy integer; not bool, float or str): TypeError naming `name` otherwise,
// ValueError beyond 64 bits.
long long int_arg(const py::handle& obj, const char* name);

// Convert `obj` to a float64 vector of length n (n < 0: any length); raise ValueError naming
// `name` for a non-numeric input, a wrong shape or a non-finite value.
Eigen::VectorXd vector_arg(const py::handle& obj, const char* name, Eigen::Index n);
// Same for a (rows, cols) matrix; rows < 0 means any number of rows.
Eigen::MatrixXd matrix_arg(const py::handle& obj, const char* name, Eigen::Index rows, Eigen::Index cols);

// `obj` as a T (a bound class, an enum, str, a list of a bound class); TypeError naming `name`
// and the type expected instead of pybind11's "Unable to cast".
template <class T>
T object_arg(const py::handle& obj, const char* name) {
  try {
    return obj.cast<T>();
  } catch (const py::cast_error&) {
    std::string want = std::is_same_v<T, std::string> ? "str" : py::type_id<T>();
    if (const auto* info = py::detail::get_type_info(typeid(T))) want = info->type->tp_name;
    throw py::type_error(std::string(name) + ": expected " + want + ", got " +
                         type_name(obj));
  }
}

// The value of a field of type M set from Python, by the conversions above: a VectorXd through
// float_array (1-D, any length, not checked for finiteness: the struct's validate() names a bad
// entry), a Vector3d (3 entries, likewise), bool (True/False only), floating point by real_arg,
// integers by int_arg (and M's range), anything else by object_arg.
template <class M>
M field_value(const py::handle& v, const char* name) {
  if constexpr (std::is_same_v<M, Eigen::VectorXd>) {
    py::array_t<double> a = float_array(v, name, "(n,)");
    if (a.ndim() != 1) throw py::value_error(std::string(name) + ": expected shape (n,), got " + shape_string(a));
    return Eigen::Map<const Eigen::VectorXd>(a.data(), a.shape(0));
  } else if constexpr (std::is_same_v<M, Eigen::Vector3d>) {
    py::array_t<double> a = float_array(v, name, "(3,)");
    if (a.ndim() != 1 || a.shape(0) != 3) throw py::value_error(std::string(name) + ": expected shape (3,), got " + shape_string(a));
    return Eigen::Map<const Eigen::Vector3d>(a.data());
  } else if constexpr (std::is_same_v<M, bool>) {
    const bool numpy_bool = !py::isinstance<py::array>(v) && py::hasattr(v, "dtype") &&
                            std::string(py::str(v.attr("dtype").attr("kind"))) == "b";  // numpy.bool_
    if (!py::isinstance<py::bool_>(v) && !numpy_bool)
      throw py::type_error(std::string(name) + ": expected True or False, got " +
                           type_name(v));
    return py::cast<bool>(v);
  } else if constexpr (std::is_floating_point_v<M>) {
    return static_cast<M>(real_arg(v, name));
  } else if constexpr (std::is_integral_v<M>) {
    const long long x = int_arg(v, name);
    if (x < static_cast<long long>(std::numeric_limits<M>::min()) ||
        (x > 0 && static_cast<unsigned long long>(x) > static_cast<unsigned long long>(std::numeric_limits<M>::max())))
      throw py::value_error(std::string(name) + " = " + std::to_string(x) + ": expected an integer in [" +
                            std::to_string(std::numeric_limits<M>::min()) + ", " +
                            std::to_string(std::numeric_limits<M>::max()) + "]");
    return static_cast<M>(x);
  } else {
    return object_arg<M>(v, name);
  }
}

// An int argument by the same rules (int_arg, then int's range).
inline int int_value(const py::handle& obj, const char* name) { return field_value<int>(obj, name); }

// Argument types for numbers a bound function checks itself: they take any Python object (so
// pybind11 never answers a bad value with "incompatible function arguments") and show in
// signatures and stubs as pybind11's own double / int / bool do. Read them with real_arg(x, name),
// int_value(x, name), field_value<M>(x.value, name).
struct Real {
  py::object value;
};
struct Int {
  py::object value;
};
struct Bool {
  py::object value;
};
inline double real_arg(const Real& x, const char* name) { return real_arg(x.value, name); }
inline int int_value(const Int& x, const char* name) { return int_value(x.value, name); }

// def_readwrite with the checked setter: .def_property(SAFEREFLEX_FIELD(C, x), doc) is
// .def_property("x", getter(&C::x), setter(&C::x, "C.x"), doc); every field of a bound struct is
// set through field_value, so a bad value raises naming "C.x". The getter is def_readwrite's (a
// reference into the object, kept alive by it).
#define SAFEREFLEX_FIELD(C, x) #x, ::safereflex::python::getter(&C::x), ::safereflex::python::setter(&C::x, #C "." #x)
template <class C, class M>
auto getter(M C::*pm) {
  return [pm](const C& c) -> const M& { return c.*pm; };
}
template <class C, class M>
auto setter(M C::*pm, const char* name) {
  return [pm, name](C& c, const py::object& v) { c.*pm = field_value<M>(v, name); };
}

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
// isolated_link, peak_residual, kind (the class decided, for cause "classified"; else "none").
py::dict event_dict(const Event& e);

}  // namespace safereflex::python

namespace pybind11::detail {
// Real, Int, Bool: any object loads (the binding checks it, naming the argument); the name is
// that of double, int, bool.
#define SAFEREFLEX_ANY_NUMBER_CASTER(T, Like)                                                        \
  template <>                                                                                      \
  struct type_caster<safereflex::python::T> {                                                      \
    PYBIND11_TYPE_CASTER(safereflex::python::T, make_caster<Like>::name);                          \
    bool load(handle src, bool) {                                                                  \
      value.value = reinterpret_borrow<object>(src);                                               \
      return true;                                                                                 \
    }                                                                                              \
    static handle cast(const safereflex::python::T& v, return_value_policy, handle) { return v.value.inc_ref(); } \
  };
SAFEREFLEX_ANY_NUMBER_CASTER(Real, double)
SAFEREFLEX_ANY_NUMBER_CASTER(Int, int)
SAFEREFLEX_ANY_NUMBER_CASTER(Bool, bool)
#undef SAFEREFLEX_ANY_NUMBER_CASTER
}  // namespace pybind11::detail
