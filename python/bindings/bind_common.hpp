// Helpers shared by the bind_<module>.cpp files: argument conversion with the errors the
// Python API promises (ValueError naming the argument, the shape it got and the shape wanted;
// TypeError naming it for a number of the wrong kind or an object of the wrong type). Arrays go
// through float_array, numbers through real_arg / int_value (parameters typed Real / Int / Bool),
// objects of a bound type through object_arg (parameters typed Arg<T>), fields of the bound
// structs through SAFEREFLEX_FIELD: nothing reaches pybind11's own conversion, which would cast
// strings and complex values silently, load None as a null model, or answer "incompatible
// function arguments".
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "safereflex/model/inertial_parameters.hpp"
#include "safereflex/status.hpp"
#include "safereflex/supervisor/supervisor.hpp"

namespace safereflex {
class RobotModel;
}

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

// What a wrong object was, for the messages: " = 'lwr3'" (its repr, when at most 60 characters and
// not the default "<... object at 0x...>"), else nothing.
std::string short_repr(const py::handle& obj);
// Raise the error for `obj` where `name` expects `expected` ("a safereflex.RobotModel"): TypeError
// "name = 'lwr3': expected a safereflex.RobotModel, got str" ("name: expected ..., got None").
[[noreturn]] void wrong_object(const py::handle& obj, const char* name, const std::string& expected);
// The Python type bound for a C++ type (a class or enum), or a null handle.
inline py::handle bound_type(const std::type_info& t) {
  const auto* info = py::detail::get_type_info(t);
  return info ? py::handle(reinterpret_cast<PyObject*>(info->type)) : py::handle();
}
// "a safereflex.X" for the bound class or enum `type`; an enum adds its members and values,
// "a safereflex.Strategy (none = 0, hold = 1, ...)".
std::string bound_type_name(const py::handle& type);
// ValueError naming `name` unless `value` is one of the enum `type`'s members (an int converted
// to an enum by py::implicitly_convertible is not checked by pybind11).
void check_enum_value(long long value, const py::handle& obj, const char* name, const py::handle& type);

namespace detail {
// The bound class behind a parameter type: T for T, const T&, T*, std::shared_ptr<T> and
// std::optional<T>.
template <class T>
struct bound {
  using type = std::remove_cv_t<std::remove_reference_t<T>>;
};
template <class T>
struct bound<T*> {
  using type = std::remove_cv_t<T>;
};
template <class T>
struct bound<std::shared_ptr<T>> {
  using type = std::remove_cv_t<T>;
};
template <class T>
struct bound<std::optional<T>> {
  using type = std::remove_cv_t<T>;
};
template <class T>
struct is_vector : std::false_type {};
template <class T, class A>
struct is_vector<std::vector<T, A>> : std::true_type {};
}  // namespace detail

// What object_arg<T> says it expected: "str", "a path (str or os.PathLike)", "a list of
// safereflex.ContactSpec", bound_type_name.
template <class T>
std::string expected_name() {
  using U = typename detail::bound<T>::type;
  if constexpr (std::is_same_v<U, std::string>) {
    return "str";
  } else if constexpr (std::is_same_v<U, std::filesystem::path>) {
    return "a path (str or os.PathLike)";
  } else if constexpr (detail::is_vector<U>::value) {
    const std::string element = expected_name<typename U::value_type>();  // "a safereflex.X": "safereflex.X"
    return "a list of " + (element.rfind("a ", 0) == 0 ? element.substr(2) : element);
  } else {
    const py::handle type = bound_type(typeid(U));
    return type ? bound_type_name(type) : py::type_id<U>();
  }
}

// The one conversion of an object to a bound C++ type T (a bound class by value, reference,
// pointer or shared_ptr; an enum; str; a path; a list of a bound class, element by element as
// "name[i]"): TypeError naming `name`, the object and the type expected (wrong_object) instead of
// pybind11's "Unable to cast"; None is refused (a shared_ptr or pointer would load it as null:
// pass an optional one through object_or_none); an enum value that is no member is a ValueError.
template <class T>
T object_arg(const py::handle& obj, const char* name) {
  using U = typename detail::bound<T>::type;
  if constexpr (detail::is_vector<U>::value) {
    if (!py::isinstance<py::sequence>(obj) || py::isinstance<py::str>(obj) || py::isinstance<py::bytes>(obj))
      wrong_object(obj, name, expected_name<U>());
    const py::sequence seq = py::reinterpret_borrow<py::sequence>(obj);
    U out;
    out.reserve(seq.size());
    for (std::size_t i = 0; i < seq.size(); ++i)
      out.push_back(object_arg<typename U::value_type>(seq[i], (std::string(name) + "[" + std::to_string(i) + "]").c_str()));
    return out;
  } else {
    if (obj.is_none()) wrong_object(obj, name, expected_name<T>());
    try {
      if constexpr (std::is_enum_v<U>) {
        const U v = obj.cast<U>();
        check_enum_value(static_cast<long long>(v), obj, name, bound_type(typeid(U)));
        return v;
      } else {
        return obj.cast<T>();
      }
    } catch (const py::cast_error&) {
      wrong_object(obj, name, expected_name<T>());
    }
  }
}

// A parameter of a bound type T that the binding converts itself, by object_arg(x, name) (or
// object_or_none for an optional one): any object loads, so pybind11 never answers a wrong one
// with "incompatible function arguments" (or a None model with a null pointer); signatures and
// stubs show T as pybind11 would.
template <class T>
struct Arg {
  py::object value;
};
template <class T>
T object_arg(const Arg<T>& x, const char* name) {
  return object_arg<T>(x.value, name);
}
// The same for a parameter that may be None: T{} (a null shared_ptr or pointer) then.
template <class T>
T object_or_none(const Arg<T>& x, const char* name) {
  return x.value.is_none() ? T{} : object_arg<T>(x.value, name);
}

// The model argument of the bound API: a RobotModel (never None) by object_arg.
using ModelPtr = std::shared_ptr<RobotModel>;
// A link as a 0-based body index or a name: Body::link_name or the joint that moves it;
// ValueError naming `link` and listing the model's links and joints otherwise.
int link_arg(const RobotModel& m, const py::object& link);
using ModelArg = Arg<ModelPtr>;
inline ModelPtr model_arg(const ModelArg& m) { return object_arg(m, "model"); }
// A C++ function f(const RobotModel& model, a...) (a static defaults(), typical()) or const
// member c.f(model) (validate()) as a binding whose model argument goes through model_arg.
template <class R, class... A>
auto with_model(R (*f)(const RobotModel&, A...)) {
  return [f](const ModelArg& model, A... a) { return f(*model_arg(model), a...); };
}
template <class C>
auto with_model(void (C::*f)(const RobotModel&) const) {
  return [f](const C& c, const ModelArg& model) { (c.*f)(*model_arg(model)); };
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

// safereflex.SimulationProgress, the counter of every long C++ loop (safereflex/progress.hpp):
// bound before the functions that take one, so that their signatures name it.
void bind_progress(py::module_& m);

// Gains K (scalar or (n,)), each > 0 [1/s]; ValueError naming `name` otherwise.
Eigen::VectorXd gains_arg(const py::object& K, const char* name, int n);
// The N-1 sample intervals [s] from exactly one of dt (uniform step) and t (N time stamps,
// strictly increasing); ValueError naming the argument and the offending stamps otherwise.
Eigen::VectorXd intervals_arg(const py::object& dt, const py::object& t, Eigen::Index N);

// Raise RuntimeError for a non-ok status that argument checking should have prevented.
void throw_on_error(Status s, const char* what);

// A supervisor event as a dict: tick, from, to (OperationState), cause, status (str), joint,
// isolated_link, peak_residual, kind (the class decided, for cause "classified"; else "none"),
// payload_mass (for cause "payload": the load from that tick on [kg]).
py::dict event_dict(const Event& e);

// A payload from Python arguments: mass [kg], com (3,) [m], inertia (3, 3) [kg m^2] or None (a
// point mass), named in errors as the arguments are.
Payload payload_arg(const py::handle& mass, const py::handle& com, const py::handle& inertia);
// {"mass": float, "com": (3,), "inertia": (3, 3)}
py::dict payload_dict(const Payload& p);
// A set_payload status as Python errors: ValueError for a load no rigid body is, else throw_on_error.
void check_payload_status(Status s, const Payload& p, const char* what);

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
// Arg<T>: any object loads (object_arg checks it, naming the argument); the name is T's.
template <class T>
struct type_caster<safereflex::python::Arg<T>> {
  PYBIND11_TYPE_CASTER(safereflex::python::Arg<T>, make_caster<T>::name);
  bool load(handle src, bool) {
    value.value = reinterpret_borrow<object>(src);
    return true;
  }
  static handle cast(const safereflex::python::Arg<T>& v, return_value_policy, handle) { return v.value.inc_ref(); }
};
}  // namespace pybind11::detail
