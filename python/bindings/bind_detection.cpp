// Python bindings of detection/collision_detector.hpp: the per-sample CollisionDetector and its
// verdict Detection, and the batch detect() that runs the same detector over a whole log (the
// loop in C++, GIL released) and gathers the collision episodes. DetectionConfig itself is bound
// with the pipelines' configurations (bind_rt.cpp). Inputs are checked here: ValueError naming
// the argument, the shape it got and the shape wanted, or the non-finite value.
#include <pybind11/stl.h>

#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "bind_common.hpp"
#include "safereflex/defaults.hpp"
#include "safereflex/detection/collision_detector.hpp"
#include "safereflex/detection/contact_classifier.hpp"
#include "safereflex/detection/contact_tracker.hpp"
#include "safereflex/progress.hpp"

namespace safereflex::python {
namespace {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMatrixI = Eigen::Matrix<int, Eigen::Dynamic, 1>;

// A per-sample input of the dynamic threshold: (N, n), or zeros when not given and not needed.
RowMatrix dynamic_input(const py::object& obj, const char* name, Eigen::Index N, Eigen::Index n, bool needed,
                        const std::string& why) {
  if (obj.is_none()) {
    if (needed) throw py::value_error(std::string(name) + ": the dynamic threshold (" + why + ") needs it, shape (" +
                                      std::to_string(N) + ", " + std::to_string(n) + ")");
    return RowMatrix::Zero(N, n);
  }
  return matrix_arg(obj, name, N, n);
}

// One collision episode of detect(): the flag up from sample `start` to `end` (-1: up at the end).
struct Episode {
  Eigen::Index start = 0, end = -1, peak_sample = 0;
  int joint = -1, isolated_link = -1, peak_joint = 0;
  double peak = -1.0;
  Classification cls;  // its class (contact_classifier.hpp); decided_tick the sample, -1: undecided
  ContactLocation where;      // the contact's estimate: ContactTracker::strongest() (found = false: none)
  Eigen::Index where_sample = -1;
};

struct Batch {
  std::vector<char> over, collision, rising;
  std::vector<ContactClass> kind;
  RowMatrixI joint, isolated_link;
  Eigen::VectorXd peak;
  RowMatrix threshold, margin;
  std::vector<Episode> episodes;
};

// The detector over the log: start() on sample 0, update() with h_k = t_k - t_k-1 after it;
// r_low (N, n) when given replaces the static thresholds before each sample (set_r_low).
// margin: min over the last m = min_samples samples of |r_j| - r_th,j (-inf for k < m - 1).
// The classifier after the detector on every sample but the first, as the pipelines run it; a
// class decided at sample k goes to the episode it belongs to (the open one, or the last one when
// decided as it ended). tracker (optional): the contact localised as the pipelines do it, on q
// (N, n); the episode keeps the tracker's strongest() estimate. progress (optional): advanced
// after each sample.
Batch run(CollisionDetector& det, ContactClassifier& cls, ContactTracker* tracker, const RowMatrix& q,
          const Eigen::VectorXd& h, const RowMatrix& r, const RowMatrix& qd, const RowMatrix& qdd_d,
          const RowMatrix& tau, const RowMatrix& r_low, SimulationProgress* progress) {
  const Eigen::Index N = r.rows(), n = r.cols();
  const int m = det.config().min_samples;
  Batch b;
  b.over.resize(N), b.collision.resize(N), b.rising.resize(N), b.kind.resize(N);
  Classification c;
  b.joint.resize(N), b.isolated_link.resize(N), b.peak.resize(N);
  b.threshold.resize(N, n), b.margin.resize(N, n);
  RowMatrix excess(N, n);  // |r| - r_th
  Eigen::VectorXd rk(n), qdk(n), qddk(n), tauk(n), qk(n);
  Detection d;
  Episode* open = nullptr;
  if (progress) progress->start(N);
  for (Eigen::Index k = 0; k < N; ++k) {
    rk = r.row(k).transpose();
    if (r_low.size()) throw_on_error(det.set_r_low(r_low.row(k).transpose()), "set_r_low");
    if (k == 0) {
      throw_on_error(det.start(rk, d), "start");
    } else {
      qdk = qd.row(k).transpose(), qddk = qdd_d.row(k).transpose(), tauk = tau.row(k).transpose();
      throw_on_error(det.update(h[k - 1], rk, qdk, qddk, tauk, d), "update");
      cls.update(k, h[k - 1], rk, qdk, d, det.threshold(), c);
    }
    b.kind[k] = c.kind;
    b.over[k] = d.over, b.collision[k] = d.collision, b.rising[k] = d.rising;
    b.joint[k] = d.joint, b.isolated_link[k] = d.isolated_link, b.peak[k] = d.peak;
    b.threshold.row(k) = det.threshold().transpose();
    excess.row(k) = rk.cwiseAbs().transpose() - b.threshold.row(k);
    // the episodes: opened at the rise, the largest |r_j| located, closed when the flag drops
    if (d.rising) b.episodes.push_back(Episode{k, -1, k, d.joint}), open = &b.episodes.back();
    if (tracker) {
      qk = q.row(k).transpose();
      if (tracker->update(k, qk, rk, d) && open && tracker->strongest_tick() == k)
        open->where = tracker->strongest(), open->where_sample = k;
    }
    if (open && d.collision) {
      Eigen::Index j;
      const double a = rk.cwiseAbs().maxCoeff(&j);
      if (a > open->peak) open->peak = a, open->peak_sample = k, open->peak_joint = static_cast<int>(j);
      open->isolated_link = d.isolated_link;  // the detector keeps the highest since the rise
    }
    if (c.decided_tick == k && !b.episodes.empty() && b.episodes.back().cls.decided_tick < 0) b.episodes.back().cls = c;
    if (open && !d.collision) open->end = k, open = nullptr;
    if (progress) progress->step_done(k);
  }
  // margin: joint j alone is over for m samples in a row ending at k iff margin[k, j] > 0
  b.margin.topRows(std::min<Eigen::Index>(m - 1, N)).setConstant(-std::numeric_limits<double>::infinity());
  for (Eigen::Index k = m - 1; k < N; ++k) b.margin.row(k) = excess.middleRows(k - m + 1, m).colwise().minCoeff();
  return b;
}

py::array_t<bool> bool_array(const std::vector<char>& v) {
  py::array_t<bool> a(static_cast<py::ssize_t>(v.size()));
  auto w = a.mutable_unchecked<1>();
  for (std::size_t i = 0; i < v.size(); ++i) w(static_cast<py::ssize_t>(i)) = v[i] != 0;
  return a;
}

py::dict detection_dict(const Batch& b, const Eigen::VectorXd& t) {
  py::dict out;
  out["over"] = bool_array(b.over);
  out["collision"] = bool_array(b.collision);
  out["rising"] = bool_array(b.rising);
  py::list kind;
  for (ContactClass k : b.kind) kind.append(to_string(k));
  out["kind"] = py::array(kind);
  out["joint"] = b.joint;
  out["isolated_link"] = b.isolated_link;
  out["peak"] = b.peak;
  out["threshold"] = b.threshold;
  out["margin"] = b.margin;
  py::list episodes;
  for (const Episode& e : b.episodes) {
    py::dict d;
    d["start"] = e.start;
    d["end"] = e.end < 0 ? py::object(py::none()) : py::object(py::int_(e.end));
    d["t_start"] = t[e.start];
    d["t_end"] = e.end < 0 ? py::object(py::none()) : py::object(py::float_(t[e.end]));
    d["joint"] = e.joint;
    d["isolated_link"] = e.isolated_link;
    d["peak"] = e.peak;
    d["peak_joint"] = e.peak_joint;
    d["t_peak"] = t[e.peak_sample];
    const bool decided = e.cls.decided_tick >= 0;
    d["kind"] = decided ? to_string(e.cls.kind) : "undecided";
    d["kind_rule"] = to_string(e.cls.rule);
    d["decided"] = decided ? py::object(py::int_(e.cls.decided_tick)) : py::object(py::none());
    d["t_decided"] = decided ? py::object(py::float_(t[e.cls.decided_tick])) : py::object(py::none());
    const bool found = e.where.found;
    const auto vec = [found](const Eigen::Vector3d& v) { return found ? py::object(py::cast(Eigen::Vector3d(v))) : py::object(py::none()); };
    d["contact_link"] = found ? e.where.link : -1;
    d["point"] = vec(e.where.point);
    d["point_world"] = vec(e.where.point_world);
    d["force"] = vec(e.where.force);
    d["contact_residual"] = found ? py::object(py::float_(e.where.fit_residual)) : py::object(py::none());
    d["contact_ambiguous"] = found ? py::object(py::bool_(e.where.ambiguous)) : py::object(py::none());
    py::list candidates;
    for (int l = 0; found && l < 32; ++l)
      if (e.where.candidate_links >> l & 1u) candidates.append(l);
    d["candidate_links"] = py::tuple(candidates);
    d["t_contact"] = found ? py::object(py::float_(t[e.where_sample])) : py::object(py::none());
    episodes.append(d);
  }
  out["episodes"] = episodes;
  return out;
}

Detection checked(Status s, const Detection& d, const char* what) {
  if (s == Status::bad_time) throw py::value_error(std::string(what) + ": h must be a finite step > 0 s");
  throw_on_error(s, what);  // sizes and values were checked when converting the arguments
  return d;
}

}  // namespace

void bind_detection(py::module_& m) {
  py::class_<Detection>(m, "Detection", "One sample's verdict of the CollisionDetector (detection/collision_detector.hpp)")
      .def(py::init<>())
      .def_readonly("over", &Detection::over, "a residual over its threshold at this sample")
      .def_readonly("collision", &Detection::collision, "the collision flag (debounced rise, hysteretic fall)")
      .def_readonly("rising", &Detection::rising, "the flag rose at this sample")
      .def_readonly("joint", &Detection::joint, "joint with the largest |r_j| / r_th,j when over, else -1 (0-based)")
      .def_readonly("isolated_link", &Detection::isolated_link,
                    "(15): the highest joint over threshold since the flag rose, else -1 (0-based)")
      .def_readonly("peak", &Detection::peak, "largest |r_j| since the flag rose (this sample's when down) [N m]")
      .def_readonly("r_norm", &Detection::r_norm, "||r|| [N m]")
      .def("__repr__", [](const Detection& d) {
        return "Detection(over=" + std::string(d.over ? "True" : "False") + ", collision=" +
               (d.collision ? "True" : "False") + ", joint=" + std::to_string(d.joint) +
               ", isolated_link=" + std::to_string(d.isolated_link) + ", peak=" + std::to_string(d.peak) + ")";
      });

  py::class_<CollisionDetector>(m, "CollisionDetector", R"doc(The collision detector of the pipelines (detection/collision_detector.hpp),
one sample at a time. Thresholds r_th,j = r_low,j + y_j, y the low-passed model-error bound
eps/(1-eps)|tau_j| + k_qd,j |qd_j| + k_qdd,j |qdd_d,j| through K_I,j/(s + K_I,j); over when some
|r_j| > r_th,j (or ||r|| > r_norm_low); the flag rises after min_samples over samples in a row and
drops when every |r_j| < release_fraction r_th,j; isolated_link by (15). For a whole log: detect().)doc")
      .def(py::init([](const Arg<DetectionConfig>& config_, const py::object& K_I) {
             const DetectionConfig config = object_arg(config_, "config");
             return CollisionDetector(config, gains_arg(K_I, "K_I", static_cast<int>(config.r_low.size())));
           }),
           py::arg("config"), py::arg("K_I") = defaults::kResidualGain,
           "config: DetectionConfig (n joints: len(config.r_low)); K_I: scalar or (n,) residual gains [1/s] "
           "(the dynamic threshold's filter). ValueError naming a bad field.")
      .def("reset", &CollisionDetector::reset, "flag down, dynamic part zero")
      .def("start",
           [](CollisionDetector& det, const py::object& r) {
             const Eigen::VectorXd rv = vector_arg(r, "r", det.threshold().size());
             Detection d;
             return checked(det.start(rv, d), d, "start");
           },
           py::arg("r"),
           "The first sample of a record: reset(), then the verdict on r (n,) [N m] against r_low alone "
           "(no time step: the dynamic part is zero). Returns the Detection.")
      .def("update",
           [](CollisionDetector& det, const Real& h_, const py::object& r, const py::object& qd, const py::object& qdd_d,
              const py::object& tau) {
             const double h = real_arg(h_, "h");
             const Eigen::Index n = det.threshold().size();
             const auto opt = [n](const py::object& v, const char* name) {
               return v.is_none() ? Eigen::VectorXd(Eigen::VectorXd::Zero(n)) : vector_arg(v, name, n);
             };
             const Eigen::VectorXd rv = vector_arg(r, "r", n), a = opt(qd, "qd"), b = opt(qdd_d, "qdd_d"), c = opt(tau, "tau");
             Detection d;
             return checked(det.update(h, rv, a, b, c, d), d, "update");
           },
           py::arg("h"), py::arg("r"), py::arg("qd") = py::none(), py::arg("qdd_d") = py::none(),
           py::arg("tau") = py::none(),
           "One sample: h [s] since the previous one (> 0), the residual r (n,) [N m], and for the dynamic part "
           "qd [rad/s], qdd_d [rad/s^2], the applied torque tau [N m] (n,) each (None: zeros). Returns the Detection.")
      .def("set_r_low",
           [](CollisionDetector& det, const py::object& r_low) {
             const Eigen::VectorXd v = vector_arg(r_low, "r_low", det.threshold().size());
             if (det.set_r_low(v) != Status::ok) throw py::value_error("r_low: expected values > 0 [N m]");
           },
           py::arg("r_low"), "replace the static thresholds (n,) [N m], each > 0 (between or during samples)")
      .def_property_readonly("threshold", [](const CollisionDetector& det) { return det.threshold(); },
                             "(n,) r_th at the last sample [N m]")
      .def_property_readonly("config", [](const CollisionDetector& det) { return det.config(); },
                             "the DetectionConfig (a copy)");

  m.def(
      "detect",
      [](const py::object& t, const py::object& r, const Arg<DetectionConfig>& config_, const py::object& K_I,
         const py::object& qd, const py::object& qdd_d, const py::object& tau, const py::object& r_low,
         const Arg<SimulationProgress*>& progress_, const Arg<ClassifierConfig>& classification_,
         const ModelArg& model_, const py::object& q, const Arg<TrackingConfig>& localization_) {
        const DetectionConfig config = object_arg(config_, "config");
        SimulationProgress* progress = object_or_none(progress_, "progress");
        const RowMatrix rm = matrix_arg(r, "r", -1, static_cast<Eigen::Index>(config.r_low.size()));
        const Eigen::Index N = rm.rows(), n = rm.cols();
        if (N < 1) throw py::value_error("r: need at least one sample, got shape (0, " + std::to_string(n) + ")");
        const py::array ta = py::array::ensure(t);
        if (ta && ta.ndim() == 1 && ta.shape(0) != N)
          throw py::value_error("t has " + std::to_string(ta.shape(0)) + " samples, r has " + std::to_string(N));
        const Eigen::VectorXd ts = vector_arg(t, "t", N), h = intervals_arg(py::none(), t, N);
        const Eigen::VectorXd gains = gains_arg(K_I, "K_I", static_cast<int>(n));
        CollisionDetector det(config, gains);
        ContactClassifier cls(classification_.value.is_none() ? ClassifierConfig{} : object_arg(classification_, "classification"),
                              gains);
        const auto any = [](const Eigen::VectorXd& v) { return v.size() && (v.array() != 0.0).any(); };
        const RowMatrix a = dynamic_input(qd, "qd", N, n, any(config.k_qd), "k_qd > 0");
        const RowMatrix b = dynamic_input(qdd_d, "qdd_d", N, n, any(config.k_qdd), "k_qdd > 0");
        const RowMatrix c = dynamic_input(tau, "tau", N, n, config.model_uncertainty > 0.0, "model_uncertainty > 0");
        RowMatrix lows;
        if (!r_low.is_none()) {
          lows = matrix_arg(r_low, "r_low", N, n);
          for (Eigen::Index k = 0; k < N; ++k)
            for (Eigen::Index j = 0; j < n; ++j)
              if (!(lows(k, j) > 0.0))
                throw py::value_error("r_low[" + std::to_string(k) + ", " + std::to_string(j) + "] = " +
                                      std::to_string(lows(k, j)) + ": expected > 0 [N m]");
        }
        // the contact point: a model and q (N, n), and localization (default: on)
        TrackingConfig tc;
        tc.enabled = true;
        if (!localization_.value.is_none()) tc = object_arg(localization_, "localization");
        std::optional<ContactTracker> tracker;
        RowMatrix qm;
        if (!model_.value.is_none()) {
          const ModelPtr model = model_arg(model_);
          if (model->dof() != n)
            throw py::value_error("model " + model->name() + " has " + std::to_string(model->dof()) + " joints, r has " +
                                  std::to_string(n) + " columns");
          if (q.is_none()) throw py::value_error("q: the contact localisation (model given) needs the positions, shape (" +
                                                 std::to_string(N) + ", " + std::to_string(n) + ")");
          qm = matrix_arg(q, "q", N, n);
          tracker.emplace(model, tc);  // ConfigError naming the field
          if (!tracker->enabled()) tracker.reset();
        }
        Batch batch;
        {
          py::gil_scoped_release release;
          batch = run(det, cls, tracker ? &*tracker : nullptr, qm, h, rm, a, b, c, lows, progress);
        }
        return detection_dict(batch, ts);
      },
      py::arg("t"), py::arg("r"), py::arg("config"), py::arg("K_I") = defaults::kResidualGain, py::kw_only(), py::arg("qd") = py::none(),
      py::arg("qdd_d") = py::none(), py::arg("tau") = py::none(), py::arg("r_low") = py::none(),
      py::arg("progress") = py::none(), py::arg("classification") = py::none(), py::arg("model") = py::none(),
      py::arg("q") = py::none(), py::arg("localization") = py::none(),
      R"doc(The CollisionDetector over a whole log, in C++ (GIL released): start() on sample 0 (judged
against r_low; the dynamic part starts at zero), update() with h = t_k - t_k-1 after it.

t (N,) [s], strictly increasing; r (N, n) residual [N m]; config: DetectionConfig (n = len(config.r_low));
K_I: scalar or (n,) [1/s], the residual's gains (filter of the dynamic threshold). For the dynamic
threshold, per sample as the pipelines pass them: qd (N, n) [rad/s] (needed when k_qd > 0), qdd_d
(N, n) [rad/s^2] (k_qdd > 0), tau (N, n) applied torque [N m] (model_uncertainty > 0); None: zeros.
r_low (N, n) [N m], > 0: static thresholds per sample (set_r_low before each), e.g. the thresholds
a pipeline recorded; default config.r_low. progress: a SimulationProgress that another thread may
read while this one runs (samples done of N, its fraction), or None.
Returns a dict, per sample: over, collision, rising (N,) bool; joint, isolated_link (N,) int
(-1: none; isolated_link by (15), the highest joint over threshold since the rise); peak (N,) [N m];
threshold (N, n) r_th [N m]; margin (N, n) [N m], the least |r_j| - r_th,j over the last min_samples
samples (-inf before the first min_samples - 1): joint j alone keeps the detector over for
min_samples samples in a row ending at k iff margin[k, j] > 0, so a static threshold raised by c
still trips iff margin > c. episodes: list of dicts {start, end (sample where the flag dropped, None:
up at the end), t_start, t_end [s], joint (most over at the rise), isolated_link (15), peak [N m]
(largest |r_j| over the episode), peak_joint, t_peak [s], kind ("collision", "intended" or
"undecided": the log ended first), kind_rule, decided (sample), t_decided [s] (None: undecided)}.
The contact classifier (ClassifierConfig classification, default ClassifierConfig()) runs after the
detector on every sample as in the pipelines; it needs qd (docs/classification.md: without it the
work and the retreat are zero and only the rise-time rule and the window decide); kind (N,) str:
the class at each sample ("none", "undecided", "collision", "intended").
With a model (RobotModel, n joints, with collision geometry) and q (N, n) [rad] the contact is localised
as the pipelines do it (detection/contact_tracker.hpp; localization: a TrackingConfig, default one with
enabled = True): at the rise and every `every`-th flagged sample; each episode then has its contact's
estimate (the last one made while ||r|| was at least half its largest value in the episode so far): contact_link (-1: none), point (3,) in that link's URDF frame [m], point_world (3,)
[m], force (3,) on the arm, world [N], contact_residual [N m], contact_ambiguous, t_contact [s] (None
where no estimate), candidate_links (a tuple of the links that fit as well; the answer is the most
proximal, docs/localization.md).)doc");
}

}  // namespace safereflex::python
