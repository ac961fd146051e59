// Python bindings of model/: RobotModel and the built-in models.
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <filesystem>

#include "bind_common.hpp"
#include "safereflex/model/builtin_models.hpp"
#include "safereflex/model/robot_model.hpp"

namespace safereflex::python {

namespace {


ModelPtr share(RobotModel m) { return std::make_shared<RobotModel>(std::move(m)); }

Eigen::Vector3d gravity_arg(const py::handle& g) { return vector_arg(g, "gravity", 3); }

const DriveParameters& drive_of(const RobotModel& m) {
  if (!m.has_drive())
    throw py::value_error("model '" + m.name() +
                          "' has no drive parameters: load it with drive_file=... (see docs/drive-parameters.md)");
  return m.drive();
}

}  // namespace

void bind_model(py::module_& m) {
  py::class_<RobotModel, ModelPtr>(m, "RobotModel", R"doc(
Immutable description of a serial arm: chain, inertias, limits, gravity, drive parameters.

Build it with RobotModel.from_urdf(...) or safereflex.models.lwr3() / planar_2r() / elbow_3r().
Vectors are float64 numpy arrays in model joint order (base to tip), SI units.)doc")
      .def_static(
          "from_urdf",
          [](const Arg<std::filesystem::path>& path_, const Arg<std::string>& base_link_, const Arg<std::string>& tip_link_,
             const py::object& gravity, const Arg<std::optional<std::filesystem::path>>& drive_file_) {
            const std::filesystem::path path = object_arg(path_, "path");
            const std::string base_link = object_arg(base_link_, "base_link"), tip_link = object_arg(tip_link_, "tip_link");
            const std::optional<std::filesystem::path> drive_file = object_or_none(drive_file_, "drive_file");
            const Eigen::Vector3d g = gravity_arg(gravity);
            const std::string drive = drive_file ? drive_file->string() : "";
            py::gil_scoped_release release;  // a large URDF takes a while: other threads (a progress display) run
            return share(RobotModel::from_urdf(path.string(), base_link, tip_link, g, drive));
          },
          py::arg("path"), py::kw_only(), py::arg("base_link"), py::arg("tip_link"),
          py::arg("gravity") = py::make_tuple(0.0, 0.0, -9.81), py::arg("drive_file") = py::none(),
          R"doc(Load the serial chain base_link -> tip_link of a URDF file.

gravity: (3,) base-frame gravity [m/s^2]. drive_file: optional drive-parameter TOML.
Raises ValueError naming the file, element and value for bad input.)doc")
      .def_static(
          "from_urdf_string",
          [](const Arg<std::string>& xml_, const Arg<std::string>& base_link_, const Arg<std::string>& tip_link_,
             const py::object& gravity) {
            const std::string xml = object_arg(xml_, "xml");
            const std::string base_link = object_arg(base_link_, "base_link"), tip_link = object_arg(tip_link_, "tip_link");
            const Eigen::Vector3d g = gravity_arg(gravity);
            py::gil_scoped_release release;
            return share(RobotModel::from_urdf_string(xml, base_link, tip_link, g));
          },
          py::arg("xml"), py::kw_only(), py::arg("base_link"), py::arg("tip_link"),
          py::arg("gravity") = py::make_tuple(0.0, 0.0, -9.81), "Same as from_urdf, from URDF text.")
      .def("with_drive_file", [](const RobotModel& self, const Arg<std::filesystem::path>& p) {
             return share(self.with_drive_file(object_arg(p, "path").string()));
           }, py::arg("path"), "A copy with drive and friction parameters from a drive TOML file.")
      .def("with_gravity", [](const RobotModel& self, const py::object& g) { return share(self.with_gravity(gravity_arg(g))); },
           py::arg("gravity"), "A copy with another gravity vector (3,) [m/s^2].")
      .def("with_payload", [](const RobotModel& self, const Real& mass, const py::object& com, const py::object& inertia) {
             const Eigen::Vector3d c = vector_arg(com, "com", 3);
             const Eigen::Matrix3d I = inertia.is_none() ? Eigen::Matrix3d::Zero()
                                                         : Eigen::Matrix3d(matrix_arg(inertia, "inertia", 3, 3));
             return share(self.with_payload(real_arg(mass, "mass"), c, I));
           }, py::arg("mass"), py::arg("com"), py::arg("inertia") = py::none(),
           "A new model carrying a payload rigidly fixed to the tip link (a tool, a grasped object): mass [kg]\n"
           ">= 0, its centre of mass com (3,) [m] and its inertia about com (3, 3) [kg m^2], both in the tip\n"
           "link's URDF frame; inertia None is a point mass. Payloads add up. ValueError naming a bad value\n"
           "(a negative mass, an inertia no rigid body has).")
      .def("with_surface_spacing", [](const RobotModel& self, const Real& s) {
             return share(self.with_surface_spacing(real_arg(s, "spacing")));
           }, py::arg("spacing"),
           "A copy with the collision surface sampled about `spacing` [m] apart (default 0.02).")
      .def_property_readonly("surface_spacing", &RobotModel::surface_spacing,
                             "spacing of the sampled candidate contact points [m]")
      .def("collision", [](const RobotModel& self, const py::object& link) {
             const int i = link_arg(self, link);
             py::list out;
             for (const CollisionShape& c : self.collision(i)) {
               py::dict d;
               d["kind"] = to_string(c.kind);
               d["rotation"] = Eigen::MatrixXd(c.R);
               d["position"] = Eigen::VectorXd(c.p);
               d["size"] = Eigen::VectorXd(c.size);
               d["source_link"] = c.source_link;
               if (c.kind == CollisionShape::Kind::mesh) {
                 d["mesh_file"] = c.mesh_file;
                 d["vertices"] = Eigen::MatrixXd(c.vertices.transpose());
                 d["triangles"] = Eigen::MatrixXi(c.triangles.transpose());
               }
               out.append(d);
             }
             return out;
           }, py::arg("link"),
           R"doc(Collision shapes of a body (0-based, as isolated_link counts), in its URDF link frame.

A list of dicts: "kind" ("box", "cylinder", "sphere", "mesh"), "rotation" (3, 3) and
"position" (3,) [m] of the shape frame in the link frame, "size" (3,) (box: edge lengths;
cylinder: radius, length, 0 (axis along the shape's z); sphere: radius, 0, 0; mesh: scale),
"source_link" (the URDF link it came from: fixed links merge into the body before them), and
for a mesh "mesh_file", "vertices" (V, 3) [m, shape frame] and "triangles" (T, 3).)doc")
      .def("surface", [](const RobotModel& self, const py::object& link) {
             const SurfaceSamples& s = self.surface(link_arg(self, link));
             py::dict d;
             d["points"] = Eigen::MatrixXd(s.points.transpose());
             d["normals"] = Eigen::MatrixXd(s.normals.transpose());
             d["shape"] = Eigen::VectorXi(s.shape);
             return d;
           }, py::arg("link"),
           "The candidate contact points of a body: a dict with \"points\" (K, 3) [m] and outward unit\n"
           "\"normals\" (K, 3), both in the link's URDF frame, and \"shape\" (K,), the index into collision(link).")
      .def_property_readonly("name", &RobotModel::name, "the model's name (the URDF robot name, or the built-in's)")
      .def_property_readonly("dof", &RobotModel::dof, "number of moving joints")
      .def_property_readonly("joint_names", &RobotModel::joint_names, "(dof,) names of the moving joints, base to tip")
      .def_property_readonly("link_names", [](const RobotModel& self) {
        std::vector<std::string> names;
        for (const Body& b : self.bodies()) names.push_back(b.link_name);
        return names;
      }, "the link moved by each joint")
      .def_property_readonly("joint_types", [](const RobotModel& self) {
        std::vector<std::string> types;
        for (const Body& b : self.bodies()) types.push_back(b.type == JointType::revolute ? "revolute" : "prismatic");
        return types;
      }, "(dof,) 'revolute' (positions in rad, torques in N m) or 'prismatic' (m, N) per joint")
      .def_property_readonly("q_min", &RobotModel::q_min, "(dof,) lower position limits [rad or m]")
      .def_property_readonly("q_max", &RobotModel::q_max, "(dof,) upper position limits [rad or m]")
      .def_property_readonly("qd_max", &RobotModel::qd_max, "(dof,) speed limits [rad/s or m/s]")
      .def_property_readonly("tau_max", &RobotModel::tau_max, "(dof,) torque limits [N m or N]")
      .def_property_readonly("gravity", &RobotModel::gravity, "(3,) gravity in the base frame [m/s^2]")
      .def_property_readonly("masses", [](const RobotModel& self) {
        Eigen::VectorXd m(self.dof());
        for (int i = 0; i < self.dof(); ++i) m[i] = self.bodies()[i].mass;
        return m;
      }, "(dof,) mass moved by each joint alone (fixed links merged) [kg]")
      .def_property_readonly("has_drive", &RobotModel::has_drive,
                             "True when drive parameters (gear_ratio, B, K, D) were loaded from a drive file")
      .def_property_readonly("gear_ratio", [](const RobotModel& s) { return drive_of(s).gear_ratio; }, "(dof,) gear ratio, motor to link [-]")
      .def_property_readonly("B", [](const RobotModel& s) { return drive_of(s).B; }, "(dof,) motor inertia reflected through the gear (link side) [kg m^2]")
      .def_property_readonly("K", [](const RobotModel& s) { return drive_of(s).K; }, "(dof,) joint stiffness, tau_J = K (theta - q) [N m/rad]")
      .def_property_readonly("D", [](const RobotModel& s) { return drive_of(s).D; }, "(dof,) joint viscosity D of (20), (21) [N m s/rad]")
      .def_property_readonly("friction_viscous", [](const RobotModel& s) { return s.friction().viscous; }, "(dof,) viscous coefficient of tau_f = viscous qd + coulomb tanh(qd / velocity_scale) [N m s/rad]")
      .def_property_readonly("friction_coulomb", [](const RobotModel& s) { return s.friction().coulomb; }, "(dof,) Coulomb level of the friction law [N m]")
      .def_property_readonly("friction_velocity_scale", [](const RobotModel& s) { return s.friction().velocity_scale; }, "(dof,) tanh smoothing velocity of the Coulomb term [rad/s]")
      .def("with_friction", [](const RobotModel& self, const py::object& viscous, const py::object& coulomb,
                               const py::object& velocity_scale, const py::object& offset) {
             const int n = self.dof();
             FrictionParameters f{vector_arg(viscous, "viscous", n), vector_arg(coulomb, "coulomb", n),
                                  vector_arg(velocity_scale, "velocity_scale", n),
                                  offset.is_none() ? Eigen::VectorXd::Zero(n) : vector_arg(offset, "offset", n)};
             return share(self.with_friction(f));
           }, py::kw_only(), py::arg("viscous"), py::arg("coulomb"), py::arg("velocity_scale"), py::arg("offset") = py::none(),
           "A new model with this joint friction, (dof,) each: tau_f = viscous qd + coulomb tanh(qd / velocity_scale) + "
           "offset; viscous, coulomb >= 0 [N m s/rad, N m], velocity_scale > 0 [rad/s], offset [N m] (None: 0). "
           "ValueError naming the joint and value otherwise.")
      .def("with_inertial_parameters", [](const RobotModel& self, const py::object& pi) {
             return share(self.with_inertial_parameters(vector_arg(pi, "pi", 10 * self.dof())));
           }, py::arg("pi"),
           "A new model with other inertias: pi (10 dof,) as inertial_parameters(model) orders them (per body m, m c, I "
           "about the body origin, body frame). Each body must be real and M(q) positive definite (ValueError naming the "
           "body). What fit_model returns is built with it.")
      .def("link_inertia", [](const RobotModel& self, const py::object& body_) {
             const long long body = int_arg(body_, "body");
             if (body < 0 || body >= self.dof())
               throw py::value_error("body: expected 0 <= body < " + std::to_string(self.dof()) + ", got " + std::to_string(body));
             double mass;
             Eigen::Vector3d c;
             Eigen::Matrix3d I;
             self.link_inertia(static_cast<int>(body), mass, c, I);
             return py::make_tuple(mass, c, I);
           }, py::arg("body"),
           "(mass [kg], com (3,) [m], inertia about the com (3, 3) [kg m^2]) of body `body` (0-based, with the links merged "
           "into it), in the frame of the link its joint moves: what that URDF link's <inertial> holds.")
      .def_property_readonly("friction_offset", [](const RobotModel& s) { return s.friction().offset; }, "(dof,) constant torque of the friction law, e.g. a torque sensor's bias [N m]")
      .def("__repr__", [](const RobotModel& self) {
        return "<RobotModel '" + self.name() + "' dof=" + std::to_string(self.dof()) +
               (self.has_drive() ? " with drive parameters>" : ">");
      });

  m.def("builtin_model", [](const Arg<std::string>& name, const Arg<std::filesystem::path>& dir) {
          return share(builtin_model(object_arg(name, "name"), object_arg(dir, "model_dir").string()));
        }, py::arg("name"), py::arg("model_dir"), "Load a built-in model by name from the folder of its data files (safereflex.models.builtin(name) passes the package's).");
  m.def("builtin_model_names", &builtin_model_names, "Names of the built-in models (safereflex.models.names()).");
}

}  // namespace safereflex::python
