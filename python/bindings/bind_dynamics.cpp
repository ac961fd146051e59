// Python bindings of dynamics/: the Dynamics workspace, the friction law (friction.hpp), and the
// inertial parameters with their consistency (model/inertial_parameters.hpp, for fit_model).
// Inputs are validated here (ValueError naming the argument); the C++ status then can only be ok.
#include <string>

#include "bind_common.hpp"
#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/dynamics/friction.hpp"
#include "safereflex/model/inertial_parameters.hpp"
#include "safereflex/observers/residual_regressor.hpp"

namespace safereflex::python {
namespace {

// friction_torque over qd of shape (n,) or (N, n): the same shape back.
py::array_t<double> friction_of(const FrictionParameters& f, const py::object& qd) {
  const Eigen::Index n = f.viscous.size();
  const py::array a = py::array::ensure(qd);
  if (a && a.ndim() == 1) {
    Eigen::VectorXd tau_f(n);
    friction_torque(f, vector_arg(qd, "qd", n), tau_f);
    return py::cast(tau_f);
  }
  using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const RowMatrix Q = matrix_arg(qd, "qd", -1, n);
  RowMatrix T(Q.rows(), n);
  Eigen::VectorXd row(n), tau_f(n);
  for (Eigen::Index k = 0; k < Q.rows(); ++k) {
    row = Q.row(k).transpose();
    friction_torque(f, row, tau_f);
    T.row(k) = tau_f.transpose();
  }
  return py::cast(T);
}

FrictionParameters friction_arg(const py::object& viscous, const py::object& coulomb, const py::object& velocity_scale) {
  FrictionParameters f;
  f.viscous = vector_arg(viscous, "viscous", -1);
  const Eigen::Index n = f.viscous.size();
  f.coulomb = vector_arg(coulomb, "coulomb", n);
  f.velocity_scale = vector_arg(velocity_scale, "velocity_scale", n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const auto bad = [i](const char* name, double v, const char* want) {
      return py::value_error(std::string(name) + "[" + std::to_string(i) + "] = " + std::to_string(v) + ": expected " + want);
    };
    if (!(f.viscous[i] >= 0.0)) throw bad("viscous", f.viscous[i], ">= 0 [N m s/rad]");
    if (!(f.coulomb[i] >= 0.0)) throw bad("coulomb", f.coulomb[i], ">= 0 [N m]");
    if (!(f.velocity_scale[i] > 0.0)) throw bad("velocity_scale", f.velocity_scale[i], "> 0 [rad/s]");
  }
  return f;
}

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// (10,) or (B, 10) inertial vectors in, as rows
RowMatrix inertial_rows(const py::object& x, const char* name) {
  const py::array a = py::array::ensure(x);
  if (a && a.ndim() == 1) return RowMatrix(vector_arg(x, name, kInertialParameters).transpose());
  return matrix_arg(x, name, -1, kInertialParameters);
}

}  // namespace

void bind_dynamics(py::module_& m) {
  using Vec = Eigen::VectorXd;
  py::class_<Dynamics>(m, "Dynamics", R"doc(
Rigid-body dynamics of a RobotModel; owns its workspace (one per thread).

All methods take float64 arrays of shape (dof,): q [rad], qd [rad/s], qdd [rad/s^2],
tau [N m], and return new arrays. Bad shapes or non-finite values raise ValueError.)doc")
      .def(py::init([](const ModelArg& model) { return std::make_unique<Dynamics>(model_arg(model)); }),
           py::arg("model"))
      .def_property_readonly("dof", &Dynamics::dof, "number of joints n")
      .def("set_payload", [](Dynamics& d, const py::object& mass, const py::object& com, const py::object& inertia) {
             const Payload p = payload_arg(mass, com, inertia);
             check_payload_status(d.set_payload(p), p, "set_payload");
           }, py::arg("mass"), py::arg("com"), py::arg("inertia") = py::none(),
           "Switch a payload on the tip link at run time (the workspace, not the shared model): from the next call on every "
           "term is that of model.with_payload(mass, com, inertia). mass [kg], com (3,) [m] and inertia (3, 3) about it "
           "[kg m^2] in the tip link frame (None: a point mass); replaces the load set before. Real-time safe in C++.")
      .def("clear_payload", &Dynamics::clear_payload, "Back to the model's own bodies (as set_payload(0, (0, 0, 0))).")
      .def_property_readonly("payload_mass", &Dynamics::payload_mass, "the load set by set_payload [kg] (0: none)")
      .def("mass_matrix", [](Dynamics& d, const py::object& q) {
             Eigen::MatrixXd M(d.dof(), d.dof());
             throw_on_error(d.mass_matrix(vector_arg(q, "q", d.dof()), M), "mass_matrix");
             return M;
           }, py::arg("q"), "M(q), shape (dof, dof) [kg m^2]")
      .def("gravity", [](Dynamics& d, const py::object& q) {
             Vec g(d.dof());
             throw_on_error(d.gravity(vector_arg(q, "q", d.dof()), g), "gravity");
             return g;
           }, py::arg("q"), "g(q) = dU/dq, the torque that holds the arm against gravity [N m]")
      .def("coriolis", [](Dynamics& d, const py::object& q, const py::object& qd) {
             Vec c(d.dof());
             throw_on_error(d.coriolis(vector_arg(q, "q", d.dof()), vector_arg(qd, "qd", d.dof()), c), "coriolis");
             return c;
           }, py::arg("q"), py::arg("qd"), "C(q, qd) qd [N m]")
      .def("coriolis_transpose", [](Dynamics& d, const py::object& q, const py::object& qd) {
             Vec c(d.dof());
             throw_on_error(d.coriolis_transpose(vector_arg(q, "q", d.dof()), vector_arg(qd, "qd", d.dof()), c),
                            "coriolis_transpose");
             return c;
           }, py::arg("q"), py::arg("qd"), "C(q, qd)^T qd = dT/dq [N m], the term in the momentum residual (13)")
      .def("momentum", [](Dynamics& d, const py::object& q, const py::object& qd) {
             Vec p(d.dof());
             throw_on_error(d.momentum(vector_arg(q, "q", d.dof()), vector_arg(qd, "qd", d.dof()), p), "momentum");
             return p;
           }, py::arg("q"), py::arg("qd"), "p = M(q) qd [N m s]")
      .def("kinetic_energy", [](Dynamics& d, const py::object& q, const py::object& qd) {
             double T = 0.0;
             throw_on_error(d.kinetic_energy(vector_arg(q, "q", d.dof()), vector_arg(qd, "qd", d.dof()), T), "kinetic_energy");
             return T;
           }, py::arg("q"), py::arg("qd"), "T = 1/2 qd^T M qd [J]")
      .def("potential_energy", [](Dynamics& d, const py::object& q) {
             double U = 0.0;
             throw_on_error(d.potential_energy(vector_arg(q, "q", d.dof()), U), "potential_energy");
             return U;
           }, py::arg("q"), "U_g(q) [J], zero with every COM at the base origin height")
      .def("inverse_dynamics", [](Dynamics& d, const py::object& q, const py::object& qd, const py::object& qdd) {
             Vec tau(d.dof());
             throw_on_error(d.inverse_dynamics(vector_arg(q, "q", d.dof()), vector_arg(qd, "qd", d.dof()),
                                               vector_arg(qdd, "qdd", d.dof()), tau), "inverse_dynamics");
             return tau;
           }, py::arg("q"), py::arg("qd"), py::arg("qdd"), "tau = M qdd + C qd + g (RNEA) [N m]")
      .def("forward_dynamics", [](Dynamics& d, const py::object& q, const py::object& qd, const py::object& tau) {
             Vec qdd(d.dof());
             throw_on_error(d.forward_dynamics(vector_arg(q, "q", d.dof()), vector_arg(qd, "qd", d.dof()),
                                               vector_arg(tau, "tau", d.dof()), qdd), "forward_dynamics");
             return qdd;
           }, py::arg("q"), py::arg("qd"), py::arg("tau"), "qdd = M^-1 (tau - C qd - g) [rad/s^2]")
      .def("observer_terms", [](Dynamics& d, const py::object& q, const py::object& qd) {
             ObserverTerms t(d.dof());
             throw_on_error(d.observer_terms(vector_arg(q, "q", d.dof()), vector_arg(qd, "qd", d.dof()), t), "observer_terms");
             py::dict out;
             out["p"] = t.p;
             out["ct_qd"] = t.ct_qd;
             out["g"] = t.g;
             out["T"] = t.T;
             out["U"] = t.U;
             return out;
           }, py::arg("q"), py::arg("qd"), "The fused O(n) pass at q (n,) [rad], qd (n,) [rad/s]: dict with p = M qd (n,) [N m s], "
           "ct_qd = C^T qd (n,) [N m], g (n,) [N m], T [J], U [J].")
      .def("observer_regressor", [](Dynamics& d, const py::object& q, const py::object& qd) {
             const int n = d.dof();
             Eigen::MatrixXd Y_p(n, 10 * n), Y_h(n, 10 * n);
             throw_on_error(d.observer_regressor(vector_arg(q, "q", n), vector_arg(qd, "qd", n), Y_p, Y_h),
                            "observer_regressor");
             return py::make_tuple(Y_p, Y_h);
           }, py::arg("q"), py::arg("qd"),
           "(Y_p, Y_h), each (n, 10 n): p = M qd = Y_p @ pi and C^T qd - g = Y_h @ pi for the inertial parameters "
           "pi = inertial_parameters(model) (10 per body: m, m c, I about the body origin, body frame).");

  m.def("inertial_parameters", [](const ModelArg& model) { return inertial_parameters(*model_arg(model)); },
        py::arg("model"),
        "(10 n,) the bodies' inertial parameters in body order, each (m [kg], m c (3) [kg m], I_xx, I_xy, I_xz, I_yy, "
        "I_yz, I_zz [kg m^2]) with the inertia about the body frame's origin, in the body frame "
        "(model/inertial_parameters.hpp). Dynamics.observer_regressor multiplies them.");
  m.def("residual_parameters", [](const ModelArg& model) { return ResidualRegressor::parameters_of(*model_arg(model)); },
        py::arg("model"),
        "(13 n,) theta of residual_regression: inertial_parameters(model), then the friction's viscous, Coulomb and "
        "offset per joint.");
  m.def("consistency_margin",
        [](const py::object& pi) {
          const RowMatrix P = inertial_rows(pi, "pi");
          Eigen::VectorXd out(P.rows());
          for (Eigen::Index k = 0; k < P.rows(); ++k) out[k] = consistency_margin(P.row(k).transpose());
          return out;
        },
        py::arg("pi"),
        "The smallest eigenvalue of the pseudo-inertia of pi (10,) or each row of (B, 10) [kg m^2]: > 0 exactly for a "
        "real body (positive mass, positive definite inertia, the triangle inequalities). Returns (B,) ((1,) for one).");
  m.def("pseudo_inertia",
        [](const py::object& pi) { return Eigen::Matrix4d(pseudo_inertia(vector_arg(pi, "pi", kInertialParameters))); },
        py::arg("pi"),
        "The pseudo-inertia J (4, 4) of one inertial vector (10,): [[Sigma, m c], [m c^T, m]], Sigma = tr(I)/2 1 - I, the "
        "mass's second moment. Linear in pi; positive definite exactly for a real body.");
  m.def("rigid_body_inertia",
        [](const py::object& pi) {
          const RigidBodyInertia b = rigid_body_inertia(vector_arg(pi, "pi", kInertialParameters));
          return py::make_tuple(b.mass, Eigen::Vector3d(b.com), Eigen::Matrix3d(b.I_com));
        },
        py::arg("pi"), "(mass [kg], com (3,) [m], inertia about the com (3, 3) [kg m^2]) of one inertial vector (10,).");

  m.def("friction_torque",
        [](const ModelArg& model, const py::object& qd) { return friction_of(model_arg(model)->friction(), qd); },
        py::arg("model"), py::arg("qd"),
        "Joint friction of the model's parameters (dynamics/friction.hpp): tau_f = viscous qd + coulomb "
        "tanh(qd / velocity_scale) + offset [N m], opposing motion (M qdd + C qd + g = tau - tau_f + tau_K). "
        "qd: (n,) or (N, n) [rad/s]; returns the same shape.");
  m.def("friction_torque",
        [](const py::object& qd, const py::object& viscous, const py::object& coulomb, const py::object& velocity_scale) {
          return friction_of(friction_arg(viscous, coulomb, velocity_scale), qd);
        },
        py::arg("qd"), py::kw_only(), py::arg("viscous"), py::arg("coulomb"), py::arg("velocity_scale"),
        "The same law with explicit parameters, (n,) each: viscous >= 0 [N m s/rad], coulomb >= 0 [N m], "
        "velocity_scale > 0 [rad/s] (n from viscous). qd: (n,) or (N, n) [rad/s]; returns the same shape.");
}

}  // namespace safereflex::python
