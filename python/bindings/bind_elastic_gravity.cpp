// Python binding of control/elastic_gravity.hpp: elastic_gravity(model, theta), the static link
// position q_bar and gravity torque g_bar(theta) = g(q_bar) with K (theta - q_bar) = g(q_bar).
#include <sstream>

#include "bind_common.hpp"
#include "safereflex/control/elastic_gravity.hpp"

namespace safereflex::python {
namespace {


std::string num(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

}  // namespace

void bind_elastic_gravity(py::module_& m) {
  m.def("elastic_gravity",
        [](const ModelArg& model_, const py::object& theta, const Int& max_iterations_, const Real& tolerance_) {
          const ModelPtr model = model_arg(model_);
          const int max_iterations = int_value(max_iterations_, "max_iterations");
          const double tolerance = real_arg(tolerance_, "tolerance");
          if (!model->has_drive())
            throw py::value_error("model '" + model->name() +
                                  "' has no drive parameters (joint stiffness K): load it with drive_file=... "
                                  "or model.with_drive_file(path) (see docs/drive-parameters.md)");
          ElasticGravityOptions o;
          o.max_iterations = max_iterations;
          o.tolerance = tolerance;
          o.warm_start = false;
          ElasticGravity eg(model, o);  // bad options: std::invalid_argument -> ValueError
          const Eigen::VectorXd th = vector_arg(theta, "theta", model->dof());
          Eigen::VectorXd q_bar(model->dof()), g_bar(model->dof());
          const Status s = eg.solve(th, q_bar, g_bar);
          if (s == Status::not_converged)
            throw std::runtime_error("elastic_gravity: not converged after " + std::to_string(eg.iterations()) +
                                     " gravity passes, residual " + num(eg.residual()) + " N m (tolerance " +
                                     num(tolerance) + " relative to max(1 N m, |g|)); the joint stiffness K is "
                                     "too soft for the contraction ||K^-1 dg/dq|| < 1, or max_iterations too low");
          throw_on_error(s, "elastic_gravity");
          return py::make_tuple(q_bar, g_bar, eg.iterations(), eg.residual());
        },
        py::arg("model"), py::arg("theta"), py::kw_only(),
        py::arg("max_iterations") = ElasticGravityOptions{}.max_iterations,
        py::arg("tolerance") = ElasticGravityOptions{}.tolerance,
        R"doc(Gravity compensation for elastic joints: g_bar(theta) = g(q_bar), K (theta - q_bar) = g(q_bar).

theta: (dof,) motor positions through the gear (link side) [rad]. The model needs drive
parameters (K from its drive file). Iterates q_bar <- theta - K^-1 g(q_bar) from q_bar = theta,
a contraction when ||K^-1 dg/dq|| < 1; stops when ||K (theta - q_bar) - g(q_bar)||_inf <=
tolerance * max(1 N m, ||g||_inf), after at most max_iterations gravity passes.
Returns (q_bar (dof,) [rad], g_bar (dof,) [N m], iterations, residual [N m]).
Raises ValueError for a model without drive parameters or bad arguments, RuntimeError when the
tolerance is not met within max_iterations.)doc");
}

}  // namespace safereflex::python
