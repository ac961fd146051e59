// Python bindings of detection/identification.hpp and localization.hpp: identify_contact() (F_K
// from r ~ J_K^T F_K, (10), (15)), localize_contact() (where on the link, batch over samples),
// point_jacobian() (J_K of a point on a link) and point_position(). Inputs are validated here
// (ValueError naming the argument); the C++ status then can only be ok.
#include <pybind11/stl.h>

#include <cmath>
#include <limits>
#include <optional>

#include "bind_common.hpp"
#include "safereflex/safety/effective_mass.hpp"
#include "safereflex/detection/collision_detector.hpp"
#include "safereflex/detection/identification.hpp"
#include "safereflex/detection/localization.hpp"

namespace safereflex::python {
namespace {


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

  m.def("effective_mass",
        [](const ModelArg& model_, const py::object& q, const py::object& link, const py::object& point,
           const py::object& direction) -> py::object {
          const ModelPtr model = model_arg(model_);
          const int n = model->dof(), body = link_arg(*model, link);
          const Eigen::Vector3d p = vector_arg(point, "point", 3), u = vector_arg(direction, "direction", 3);
          if (!(u.norm() > 0.0)) throw py::value_error("direction: expected a non-zero vector (3,), got zeros");
          const bool batch = float_array(q, "q", "(n,) or (N, n)").ndim() == 2;
          const Eigen::MatrixXd Q = batch ? Eigen::MatrixXd(matrix_arg(q, "q", -1, n))
                                          : Eigen::MatrixXd(vector_arg(q, "q", n).transpose());
          EffectiveMass em(model);
          Eigen::VectorXd out(Q.rows());
          for (Eigen::Index k = 0; k < Q.rows(); ++k) {
            const Eigen::VectorXd qk = Q.row(k).transpose();
            const Status s = em.compute(qk, body, p, u, out[k]);
            if (s == Status::singular)
              throw py::value_error("q" + (batch ? "[" + std::to_string(k) + "]" : std::string()) +
                                    ": M(q) is singular to working precision");
            throw_on_error(s, "effective_mass");
          }
          if (!batch) return py::float_(out[0]);
          return py::cast(out);
        },
        py::arg("model"), py::arg("q"), py::arg("link"), py::arg("point"), py::arg("direction"),
        R"doc(The robot's effective mass [kg] at a point of a link along a direction (ISO/TS 15066; C++
EffectiveMass, safety/effective_mass.hpp): m_R = (u^T J_p M^-1 J_p^T u)^-1, the mass a body hitting the
point along u feels. link as point_jacobian counts it (index or name), point (3,) in its URDF frame [m],
direction (3,) in the world frame (any length > 0). q (n,) gives a float, (N, n) an array (N,); +inf where
the point cannot move along u.)doc");

  m.def("localize_contact",
        [](const ModelArg& model_, const py::object& q, const py::object& r, const py::object& link,
           const py::object& threshold, bool temporal, const Real& mu_, const py::object& floor_,
           const py::object& noise_) {
          using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
          const ModelPtr model = model_arg(model_);
          const int n = model->dof();
          const auto samples = [n](const py::object& x, const char* name, Eigen::Index N) {  // (N, n) or one (n,)
            if (float_array(x, name, "(N, " + std::to_string(n) + ")").ndim() == 1)
              return RowMatrix(vector_arg(x, name, n).transpose());
            return RowMatrix(matrix_arg(x, name, N, n));
          };
          const RowMatrix Q = samples(q, "q", -1);
          const RowMatrix Rm = samples(r, "r", Q.rows());
          const Eigen::Index N = Q.rows();
          const int forced = link.is_none() ? -1 : link_arg(*model, link);
          Eigen::VectorXd th(n);
          if (threshold.is_none()) {
            th = DetectionConfig::from_torque_limits(*model).r_low;  // the detector's default r_low
          } else if (py::isinstance<py::float_>(threshold) || py::isinstance<py::int_>(threshold)) {
            th.setConstant(real_arg(threshold, "threshold"));
          } else {
            th = vector_arg(threshold, "threshold", n);
          }
          if (!(th.array() > 0.0).all())
            throw py::value_error("threshold: expected thresholds > 0 [N m], got a minimum of " + std::to_string(th.minCoeff()));
          LocalizationOptions opt;
          opt.friction_coefficient = real_arg(mu_, "friction_coefficient");
          if (!noise_.is_none()) opt.residual_noise = vector_arg(noise_, "residual_noise", n);
          opt.residual_floor = floor_.is_none() ? (noise_.is_none() ? 0.02 : 3.0) : real_arg(floor_, "residual_floor");
          const double nan = std::numeric_limits<double>::quiet_NaN();
          Eigen::VectorXi links = Eigen::VectorXi::Constant(N, -1);
          Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> candidates =
              Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>::Constant(N, n, false);
          RowMatrix point = RowMatrix::Constant(N, 3, nan), world = point, force = point, normal = point;
          Eigen::VectorXd residual = Eigen::VectorXd::Constant(N, nan), relative = residual, second = residual,
                          distance = residual, condition = residual;
          Eigen::Matrix<bool, Eigen::Dynamic, 1> ambiguous = Eigen::Matrix<bool, Eigen::Dynamic, 1>::Constant(N, false),
                                                 link_ambiguous = ambiguous;
          ContactLocalizer loc(model, opt);  // checks the options (ValueError naming the field)
          {
            py::gil_scoped_release release;
            ContactLocation out;
            for (Eigen::Index k = 0; k < N; ++k) {
              const Eigen::VectorXd qk = Q.row(k).transpose(), rk = Rm.row(k).transpose();
              int i = forced;
              if (i < 0)  // isolation (15): the last joint over its threshold
                for (int j = n - 1; j >= 0 && i < 0; --j)
                  if (std::abs(rk[j]) > th[j]) i = j;
              if (i < 0) {
                loc.reset();
                continue;
              }
              // isolation gives the first link to try; a forced link is the only one
              const Status st = forced >= 0 ? (temporal ? loc.update(qk, rk, i, out) : loc.localize(qk, rk, i, out))
                                            : (temporal ? loc.update_from(qk, rk, i, out) : loc.localize_from(qk, rk, i, out));
              if (st != Status::ok || !out.found) continue;
              links[k] = out.link;
              point.row(k) = out.point.transpose();
              world.row(k) = out.point_world.transpose();
              force.row(k) = out.force.transpose();
              normal.row(k) = out.normal.transpose();
              residual[k] = out.fit_residual;
              relative[k] = out.relative_residual;
              second[k] = out.second_residual;
              distance[k] = out.second_distance;
              condition[k] = out.condition;
              ambiguous[k] = out.ambiguous;
              for (int l = 0; l < n; ++l) candidates(k, l) = (out.candidate_links >> l & 1u) != 0;
              link_ambiguous[k] = out.link_ambiguous;
            }
          }
          py::dict d;
          d["link"] = links;
          d["point"] = point;
          d["point_world"] = world;
          d["force"] = force;
          d["residual"] = residual;
          d["normal"] = normal;
          d["relative_residual"] = relative;
          d["ambiguous"] = ambiguous;
          d["second_residual"] = second;
          d["second_distance"] = distance;
          d["condition"] = condition;
          d["candidate_links"] = candidates;
          d["link_ambiguous"] = link_ambiguous;
          return d;
        },
        py::arg("model"), py::arg("q"), py::arg("r"), py::arg("link") = py::none(), py::kw_only(),
        py::arg("threshold") = py::none(), py::arg("temporal") = false, py::arg("friction_coefficient") = 0.6,
        py::arg("residual_floor") = py::none(), py::arg("residual_noise") = py::none(),
        R"doc(Where on the link a single contact is, and its force, from the residual alone.

q, r: (N, n) samples [rad], [N m] (a single (n,) sample is one row). link: None isolates
per sample (15): the last joint with |r_j| > threshold (default 10 % of tau_max, as the
detector's r_low; a scalar or (n,) [N m]), then takes the most proximal of that link and the
ones after it whose fit residual is within residual_floor [N m] of the best one (a contact on
a distal link can keep the distal joints under their thresholds); an int (0-based) or a link
or joint name forces it. residual_noise: (n,) standard deviations [N m] of the residual
without contact (from a no-contact log); the fits then weigh joint j by 1 / sigma_j (the
maximum-likelihood point) and residual_floor counts in sigmas (default 3; 0.02 N m without).
For each sample the link's sampled surface (RobotModel.surface) is searched for the point
whose J_p^T F, with F in the friction cone (friction_coefficient) pushing into the surface,
explains r best, then the point is refined on the surface (docs/localization.md).
temporal=True accumulates the fits of consecutive samples (a persistent contact seen from
changing configurations: needed on the proximal links, where one sample cannot fix the point);
on a link of 3 or 4 joints the answer is then refined over a window of 16 of the contact's
samples (LocalizationOptions.window; docs/localization.md, "Over time").
With link=None a sample with no joint over threshold ends the contact and the next one starts
anew; a forced link accumulates over all N samples (give one contact's samples).

Returns a dict of arrays over the N samples, NaN (link -1) where no contact is found:
"link" (N,) int: 0-based index of the last joint moving the contact link (as isolated_link);
"point" (N, 3) in that link's URDF frame [m]; "point_world" (N, 3) [m]; "force" (N, 3) world
frame [N]; "residual" (N,) |r - J_p^T F| [N m]; and "normal" (N, 3) (outward, link frame),
"relative_residual" (N,) residual / |r|, "ambiguous" (N,) bool (one sample: fewer than 5
joints carry the contact, or another region fits nearly as well; temporal: the latter only), "second_residual" (N,) [N m, or sigmas with
residual_noise] and
"second_distance" (N,) [m] of the best fit farther than 5 cm (temporal: accumulated, RMS per
sample), "condition" (N,) of A(p) (weighted with residual_noise); "candidate_links" (N, n)
bool, the links whose fit is within residual_floor of the best (with link=None; "link" is the
most proximal of them; a forced link: only it), and "link_ambiguous" (N,) bool, more than one:
the residual cannot tell those links apart. For localisation, isolate
well below the detection threshold (docs/localization.md): the default is the detector's.)doc");
}

}  // namespace safereflex::python
