#include "bind_common.hpp"

#include <pybind11/gil_safe_call_once.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "safereflex/config_error.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/dynamics/singular.hpp"
#include "safereflex/progress.hpp"

namespace safereflex::python {

std::string shape_string(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

std::string type_name(const py::handle& obj) { return py::str(py::type::handle_of(obj).attr("__name__")); }

std::string short_repr(const py::handle& obj) {
  if (obj.is_none()) return "";
  std::string r;
  try {
    r = py::repr(obj);
  } catch (const py::error_already_set&) {
    return "";
  }
  return r.size() <= 60 && r.find(" object at 0x") == std::string::npos ? " = " + r : "";
}

void wrong_object(const py::handle& obj, const char* name, const std::string& expected) {
  throw py::type_error(std::string(name) + short_repr(obj) + ": expected " + expected + ", got " +
                       (obj.is_none() ? std::string("None") : type_name(obj)));
}

namespace {

// "none = 0, hold = 1, ..." of an enum type, in the order of its values
std::string enum_members(const py::handle& type) {
  std::string s;
  for (const auto& item : py::reinterpret_borrow<py::dict>(type.attr("__members__")))
    s += (s.empty() ? "" : ", ") + std::string(py::str(item.first)) + " = " + std::string(py::str(py::int_(py::reinterpret_borrow<py::object>(item.second))));
  return s;
}

}  // namespace

std::string bound_type_name(const py::handle& type) {
  std::string s = "a safereflex." + std::string(py::str(type.attr("__name__")));
  if (py::hasattr(type, "__members__")) s += " (" + enum_members(type) + ")";
  return s;
}

void check_enum_value(long long value, const py::handle& obj, const char* name, const py::handle& type) {
  for (const auto& item : py::reinterpret_borrow<py::dict>(type.attr("__members__")))
    if (py::int_(py::reinterpret_borrow<py::object>(item.second)).cast<long long>() == value) return;
  throw py::value_error(std::string(name) + short_repr(obj) + ": expected " + bound_type_name(type) + ", got " +
                        type_name(obj));
}

namespace {

// numpy.ma.MaskedArray, looked up once
const py::object& masked_array_type() {
  PYBIND11_CONSTINIT static py::gil_safe_call_once_and_store<py::object> storage;
  return storage.call_once_and_store_result([] { return py::module_::import("numpy.ma").attr("MaskedArray"); }).get_stored();
}

// The checks float_array and int_arg share: `expected` starts the message ("q: expected a float
// array of shape (7,), got "); returns numpy's own array for the input (no cast yet).
py::array numeric_array(const py::handle& obj, const char* name, const std::string& expected) {
  if (obj.is_none()) throw py::value_error(expected + "None");
  if (py::isinstance<py::str>(obj) || py::isinstance<py::bytes>(obj)) throw py::value_error(expected + type_name(obj));
  py::object src = py::reinterpret_borrow<py::object>(obj);
  if (py::isinstance(src, masked_array_type())) {
    py::array mask = py::array::ensure(py::module_::import("numpy.ma").attr("getmaskarray")(src));
    const auto* m = static_cast<const bool*>(mask.data());
    py::ssize_t count = 0, first = -1;
    for (py::ssize_t i = 0; i < mask.size(); ++i)
      if (m[i]) count += 1, first = first < 0 ? i : first;
    if (count)
      throw py::value_error(std::string(name) + ": a masked array with " + std::to_string(count) +
                            " masked entr" + (count == 1 ? "y" : "ies") + " (the first at flat index " +
                            std::to_string(first) + "): fill them (a.filled(value)) or drop those samples first");
    src = src.attr("data");  // nothing masked: the values
  }
  py::array raw;
  try {
    raw = py::array::ensure(src);  // numpy's own dtype for the input: no cast yet
  } catch (const py::error_already_set&) {
  }
  if (!raw) throw py::value_error(expected + type_name(obj));
  const char kind = raw.dtype().kind();
  if (kind == 'c')  // complex: refuse rather than keep the real part (numpy would, with a ComplexWarning)
    throw py::value_error(std::string(name) + ": expected real numbers, got a complex " +
                          (raw.ndim() ? "array" : "number") + " (" + std::string(py::str(raw.dtype())) +
                          "): pass its real part (.real) or its magnitude (abs) explicitly");
  if (kind != 'b' && kind != 'i' && kind != 'u' && kind != 'f') {
    const char* what = kind == 'O' ? "an object array (Python objects, e.g. None, Decimal, str or mixed types)"
                     : kind == 'U' || kind == 'S' ? "strings"
                     : kind == 'M' ? "datetimes" : kind == 'm' ? "time differences (timedelta)" : "structured records";
    throw py::value_error(expected + what + " (dtype " + std::string(py::str(raw.dtype())) + "), not numbers");
  }
  return raw;
}

}  // namespace

// The one conversion of every array argument and array field: refuse what is not a real number
// before numpy would cast it (strings to floats, complex to its real part, a mask dropped).
py::array_t<double> float_array(const py::handle& obj, const char* name, const std::string& wanted) {
  const py::array raw = numeric_array(obj, name, std::string(name) + ": expected a float array of shape " + wanted + ", got ");
  return py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(raw);
}

double real_arg(const py::handle& obj, const char* name) {
  const py::array raw = numeric_array(obj, name, std::string(name) + ": expected a number, got ");
  const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(raw);
  if (a.ndim() != 0 && a.size() != 1)
    throw py::value_error(std::string(name) + ": expected a number, got an array of shape " + shape_string(a));
  return *a.data();
}

long long int_arg(const py::handle& obj, const char* name) {
  const std::string expected = std::string(name) + ": expected an integer, got ";
  py::object value = py::reinterpret_borrow<py::object>(obj);
  if (py::isinstance<py::array>(obj)) {  // an integer array of one element (numpy's checks first)
    const py::array raw = numeric_array(obj, name, expected);
    const char kind = raw.dtype().kind();
    if ((kind != 'i' && kind != 'u') || raw.size() != 1)
      throw py::type_error(expected + "an array of dtype " + std::string(py::str(raw.dtype())) + " and shape " +
                           shape_string(raw));
    value = raw.attr("item")(0);
  }
  if (py::isinstance<py::str>(value) || py::isinstance<py::bytes>(value) || py::isinstance<py::bool_>(value) ||
      !py::hasattr(value, "__index__"))
    throw py::type_error(expected + type_name(value) + (value.is_none() ? "" : " " + std::string(py::repr(value))));
  py::int_ i;
  try {
    i = value.attr("__index__")();
  } catch (const py::error_already_set&) {
    throw py::type_error(expected + type_name(value));
  }
  const long long v = PyLong_AsLongLong(i.ptr());
  if (v == -1 && PyErr_Occurred()) {
    PyErr_Clear();
    throw py::value_error(std::string(name) + " = " + std::string(py::str(i)) + ": expected an integer of magnitude below 2^63");
  }
  return v;
}

namespace {

void check_finite(const double* data, py::ssize_t size, const char* name) {
  for (py::ssize_t i = 0; i < size; ++i)
    if (!std::isfinite(data[i]))
      throw py::value_error(std::string(name) + ": non-finite value " + std::to_string(data[i]) +
                            " at flat index " + std::to_string(i));
}

}  // namespace

Eigen::VectorXd vector_arg(const py::handle& obj, const char* name, Eigen::Index n) {
  const std::string wanted = n < 0 ? "(n,)" : "(" + std::to_string(n) + ",)";
  py::array_t<double> a = float_array(obj, name, wanted);
  if (a.ndim() != 1 || (n >= 0 && a.shape(0) != n))
    throw py::value_error(std::string(name) + ": expected shape " + wanted + ", got " + shape_string(a));
  check_finite(a.data(), a.size(), name);
  return Eigen::Map<const Eigen::VectorXd>(a.data(), a.shape(0));
}

Eigen::MatrixXd matrix_arg(const py::handle& obj, const char* name, Eigen::Index rows, Eigen::Index cols) {
  const std::string wanted = "(" + (rows < 0 ? std::string("N") : std::to_string(rows)) + ", " + std::to_string(cols) + ")";
  py::array_t<double> a = float_array(obj, name, wanted);
  if (a.ndim() != 2 || (rows >= 0 && a.shape(0) != rows) || a.shape(1) != cols)
    throw py::value_error(std::string(name) + ": expected shape " + wanted + ", got " + shape_string(a));
  check_finite(a.data(), a.size(), name);
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  return Eigen::Map<const RowMajor>(a.data(), a.shape(0), a.shape(1));
}

void bind_config_error(py::module_& m) {
  PYBIND11_CONSTINIT static py::gil_safe_call_once_and_store<py::object> storage;
  storage.call_once_and_store_result([&]() {
    py::object type = py::reinterpret_steal<py::object>(
        PyErr_NewExceptionWithDoc("safereflex._core.ConfigError",
                                  "A configuration value a C++ validate() rejected (a ValueError).\n\n"
                                  "field: str, the member's path in the object that was checked, dotted like the C++ "
                                  "members (\"K_I\", \"detection.r_low\", \"pipeline.gains.B_theta\", "
                                  "\"contacts[1].radius\"); index: int, the joint (0-based) of a per-joint vector, "
                                  "or None. str(error) is the message, which starts with the same path when it names "
                                  "the field first (\"detection.r_low[2] = -1: expected finite and > 0 [N m]\").",
                                  PyExc_ValueError, nullptr));
    if (!type) throw py::error_already_set();
    type.attr("field") = py::none();  // class defaults: a ConfigError raised from Python may leave them
    type.attr("index") = py::none();
    return type;
  });
  m.attr("ConfigError") = storage.get_stored();
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const ConfigError& e) {
      const py::object& type = storage.get_stored();
      py::object error = type(e.what());
      error.attr("field") = e.field();
      error.attr("index") = e.index() >= 0 ? py::object(py::int_(e.index())) : py::object(py::none());
      PyErr_SetObject(type.ptr(), error.ptr());
    }
  });
}

void bind_progress(py::module_& m) {
  py::class_<SimulationProgress>(m, "SimulationProgress", R"doc(How far a long C++ loop is (safereflex/progress.hpp):
simulate_elastic / simulate_rigid (in joint ticks) or a batch function over a log (detect,
momentum_residual, energy_signal, elastic_residual: in samples). Pass one as progress= and read it
from another thread (the GIL is released while the loop runs); total is 0 until the run starts,
and a run given a used counter starts it again from 0.)doc")
      .def(py::init<>())
      .def_property_readonly("done", [](const SimulationProgress& p) { return p.done.load(std::memory_order_relaxed); },
                             "steps (ticks or samples) done so far")
      .def_property_readonly("total", [](const SimulationProgress& p) { return p.total.load(std::memory_order_relaxed); },
                             "steps of the whole run (0 before it starts)")
      .def_property_readonly("fraction",
                             [](const SimulationProgress& p) {
                               const auto total = p.total.load(std::memory_order_relaxed);
                               return total > 0 ? static_cast<double>(p.done.load(std::memory_order_relaxed)) / total : 0.0;
                             },
                             "done / total in [0, 1] (0 before the run starts)");
}

Eigen::VectorXd gains_arg(const py::object& K, const char* name, int n) {
  Eigen::VectorXd g;
  if (py::isinstance<py::float_>(K) || py::isinstance<py::int_>(K))
    g = Eigen::VectorXd::Constant(n, real_arg(K, name));
  else
    g = vector_arg(K, name, n);
  for (int i = 0; i < n; ++i)
    if (!(g[i] > 0.0))
      throw py::value_error(std::string(name) + ": gains must be > 0 [1/s], got " + std::to_string(g[i]) +
                            " at index " + std::to_string(i));
  return g;
}

// The N-1 sample intervals from exactly one of dt (uniform) and t (N time stamps).
Eigen::VectorXd intervals_arg(const py::object& dt, const py::object& t, Eigen::Index N) {
  if (dt.is_none() == t.is_none()) throw py::value_error("give exactly one of dt (uniform step) and t (time stamps)");
  Eigen::VectorXd h(std::max<Eigen::Index>(N - 1, 0));
  if (!dt.is_none()) {
    const double step = real_arg(dt, "dt");
    if (!(step > 0.0) || !std::isfinite(step)) throw py::value_error("dt: expected a finite step > 0 s, got " + std::to_string(step));
    h.setConstant(step);
    return h;
  }
  const Eigen::VectorXd ts = vector_arg(t, "t", N);
  for (Eigen::Index k = 0; k + 1 < N; ++k) {
    h[k] = ts[k + 1] - ts[k];
    if (!(h[k] > 0.0))
      throw py::value_error("t: time stamps must increase strictly; t[" + std::to_string(k + 1) + "] = " +
                            std::to_string(ts[k + 1]) + " follows t[" + std::to_string(k) + "] = " + std::to_string(ts[k]));
  }
  return h;
}

void throw_on_error(Status s, const char* what) {
  if (s == Status::singular) throw std::runtime_error(std::string(what) + " failed: " + kSingularMassMatrix);
  if (s != Status::ok) throw std::runtime_error(std::string(what) + " failed: " + to_string(s));
}

py::dict event_dict(const Event& e) {
  py::dict d;
  d["tick"] = e.tick;
  d["from"] = e.from;
  d["to"] = e.to;
  d["cause"] = std::string(to_string(e.cause));
  d["status"] = std::string(to_string(e.status));
  d["joint"] = e.joint;
  d["isolated_link"] = e.isolated_link;
  d["peak_residual"] = e.peak_residual;
  d["kind"] = std::string(to_string(e.kind));
  d["payload_mass"] = e.payload_mass;
  return d;
}

Payload payload_arg(const py::handle& mass, const py::handle& com, const py::handle& inertia) {
  Payload p;
  p.mass = real_arg(mass, "mass");
  p.com = vector_arg(com, "com", 3);
  p.I_com = inertia.is_none() ? Eigen::Matrix3d::Zero() : Eigen::Matrix3d(matrix_arg(inertia, "inertia", 3, 3));
  return p;
}

py::dict payload_dict(const Payload& p) {
  py::dict d;
  d["mass"] = p.mass;
  d["com"] = Eigen::VectorXd(p.com);
  d["inertia"] = Eigen::MatrixXd(p.I_com);
  return d;
}

void check_payload_status(Status s, const Payload& p, const char* what) {
  if (s == Status::bad_value)
    throw py::value_error(std::string(what) + ": mass " + std::to_string(p.mass) +
                          " kg with this inertia is no rigid body (expected mass >= 0 and a symmetric inertia about "
                          "the com that a body can have, or None)");
  throw_on_error(s, what);
}

int link_arg(const RobotModel& m, const py::object& link) {
  if (!py::isinstance<py::str>(link) && !py::isinstance<py::bool_>(link) && py::hasattr(link, "__index__")) {
    const long i = link.attr("__index__")().cast<long>();  // int, numpy integers
    if (i < 0 || i >= m.dof())
      throw py::value_error("link: expected a body index in [0, " + std::to_string(m.dof()) + "), got " +
                            std::to_string(i));
    return static_cast<int>(i);
  }
  if (!py::isinstance<py::str>(link))
    throw py::value_error("link: expected a body index (int) or a link or joint name (str), got " +
                          type_name(link));
  const std::string name = link.cast<std::string>();
  std::string links, joints;
  for (int i = 0; i < m.dof(); ++i) {
    if (m.bodies()[i].link_name == name || m.joint_names()[i] == name) return i;
    links += (i ? ", " : "") + m.bodies()[i].link_name;
    joints += (i ? ", " : "") + m.joint_names()[i];
  }
  throw py::value_error("link: unknown link \"" + name + "\" in model '" + m.name() + "'; links: " + links +
                        "; joints: " + joints);
}


}  // namespace safereflex::python
