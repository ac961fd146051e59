// Python bindings of detection/identification.hpp: identify_contact() (F_K from r ~ J_K^T F_K,
// (10), (15)) and point_jacobian() (J_K of a point on a link). Inputs are validated here
// (ValueError naming the argument); the C++ status then can only be ok.
#include <pybind11/stl.h>

#include <cmath>
#include <optional>

#include "bind_common.hpp"
#include "safereflex/detection/identification.hpp"

namespace safereflex::python {
namespace {


// A link as a 0-based body index or a name: Body::link_name or the joint that moves it.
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

ContactModel contact_arg(const std::string& s) {
  if (s == "force") return ContactModel::force;
  if (s == "wrench") return ContactModel::wrench;
  throw py::value_error("contact: expected \"force\" or \"wrench\", got \"" + s + "\"");
}

IdentificationOptions options_arg(const py::object& damping, double max_condition) {
  IdentificationOptions opt;
  if (!damping.is_none()) {
    const double lambda = real_arg(damping, "damping");
    if (!(std::isfinite(lambda) && lambda >= 0.0))
      throw py::value_error("damping: expected a finite lambda >= 0 or None, got " + std::to_string(lambda));
    opt.damping = lambda;
  }
  if (!(max_condition >= 1.0))
    throw py::value_error("max_condition: expected a condition number >= 1 (inf allowed), got " +
                          std::to_string(max_condition));
  opt.max_condition = max_condition;
  return opt;
}

}  // namespace

void bind_identification(py::module_& m) {
  m.def("identify_contact",
        [](const ModelArg& model_, const py::object& q, const py::object& r, const py::object& link,
           const py::object& point, const Arg<std::string>& contact_, const py::object& damping, const Real& max_condition_) {
          const ModelPtr model = model_arg(model_);
          const std::string contact = object_arg(contact_, "contact");
          const double max_condition = real_arg(max_condition_, "max_condition");
          const int n = model->dof();
          const Eigen::VectorXd qv = vector_arg(q, "q", n), rv = vector_arg(r, "r", n);
          const Eigen::Vector3d p = vector_arg(point, "point", 3);
          const int i = link_arg(*model, link);
          const ContactModel c = contact_arg(contact);
          ContactIdentifier id(model, options_arg(damping, max_condition));
          ContactEstimate est;
          throw_on_error(id.identify(qv, rv, i, p, c, est), "identify_contact");
          py::dict out;
          out["force"] = Eigen::VectorXd(est.force);
          out["moment"] = c == ContactModel::wrench ? py::cast(Eigen::VectorXd(est.moment)) : py::none();
          out["sigma_max"] = est.sigma_max;
          out["sigma_min"] = est.sigma_min;
          out["condition"] = est.condition;
          out["ill_conditioned"] = est.ill_conditioned;
          out["fit_residual"] = est.fit_residual;
          out["damping"] = est.damping;
          return out;
        },
        py::arg("model"), py::arg("q"), py::arg("r"), py::arg("link"), py::arg("point"), py::kw_only(),
        py::arg("contact") = "force", py::arg("damping") = py::none(), py::arg("max_condition") = 100.0,
        R"doc(Estimate the contact force F_K from the residual r ~ tau_K = J_K^T F_K (10), (15).

q (n,) [rad], r (n,) [N m]; link: body index in [0, n), link name or joint name (the link
moved by that joint); point (3,): the contact point in that link's frame (its URDF link frame) [m].
contact="force": F = f (3,) [N] (a point contact); "wrench": F = (moment about the point
[N m], force [N]). Only r[0..link] is used: F = argmin |J_K^T F - r|^2 + damping^2 |F|^2.
damping: lambda; None means 1e-6 * sigma_max. max_condition: above it, ill_conditioned.

Returns a dict (world frame): force (3,), moment (3,) or None for "force", sigma_max,
sigma_min (the singular values of the J_K^T rows used; sigma_min = 0 with fewer joints up to
the link than unknowns), condition (inf when sigma_min = 0), ill_conditioned, fit_residual
= |J_K^T F - r| over all joints [N m] (large for a wrong link or point), damping.)doc");

  m.def("point_jacobian",
        [](const ModelArg& model_, const py::object& q, const py::object& link, const py::object& point) {
          const ModelPtr model = model_arg(model_);
          const Eigen::VectorXd qv = vector_arg(q, "q", model->dof());
          const Eigen::Vector3d p = vector_arg(point, "point", 3);
          const int i = link_arg(*model, link);
          Dynamics dyn(model);
          Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, model->dof());
          throw_on_error(dyn.point_jacobian(qv, i, p, J), "point_jacobian");
          return Eigen::MatrixXd(J);
        },
        py::arg("model"), py::arg("q"), py::arg("link"), py::arg("point"),
        R"doc(World-frame Jacobian J_K (6, n) of a point fixed on a link (10).

q (n,) [rad]; link: body index, link name or joint name; point (3,): in the link's frame (URDF)
[m]. Rows 0-2: angular velocity [rad/s], rows 3-5: linear velocity of the point [m/s], per
unit joint velocity; columns after the link are zero.)doc");

  m.def("point_position",
        [](const ModelArg& model_, const py::object& q, const py::object& link, const py::object& point) {
          const ModelPtr model = model_arg(model_);
          const Eigen::VectorXd qv = vector_arg(q, "q", model->dof());
          const Eigen::Vector3d p = vector_arg(point, "point", 3);
          Dynamics dyn(model);
          Eigen::Vector3d x;
          throw_on_error(dyn.point_position(qv, link_arg(*model, link), p, x), "point_position");
          return Eigen::VectorXd(x);
        },
        py::arg("model"), py::arg("q"), py::arg("link"), py::arg("point") = Eigen::Vector3d::Zero(),
        "World position (3,) [m] of a point (3,) fixed on a link (in its URDF link frame), at q (n,) [rad].");
}

}  // namespace safereflex::python
