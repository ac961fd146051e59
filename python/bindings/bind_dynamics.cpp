// Python bindings of dynamics/: the Dynamics workspace. Inputs are validated here (ValueError
// naming the argument); the C++ status then can only be ok.
#include "bind_common.hpp"
#include "safereflex/dynamics/dynamics.hpp"

namespace safereflex::python {

void bind_dynamics(py::module_& m) {
  using Vec = Eigen::VectorXd;
  py::class_<Dynamics>(m, "Dynamics", R"doc(
Rigid-body dynamics of a RobotModel; owns its workspace (one per thread).

All methods take float64 arrays of shape (dof,): q [rad], qd [rad/s], qdd [rad/s^2],
tau [N m], and return new arrays. Bad shapes or non-finite values raise ValueError.)doc")
      .def(py::init([](std::shared_ptr<RobotModel> model) { return std::make_unique<Dynamics>(std::move(model)); }),
           py::arg("model"))
      .def_property_readonly("dof", &Dynamics::dof, "number of joints n")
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
           "ct_qd = C^T qd (n,) [N m], g (n,) [N m], T [J], U [J].");
}

}  // namespace safereflex::python
