"""Replay a recorded joint log: the momentum residual r (13) (or r_EJ (22) for elastic joints), the
energy signal sigma (11), the collisions the paper's detector finds in it (isolation by (15)),
and a per-joint residual-floor report. See docs/replay.md.

  safereflex replay run.csv --robot lwr3
  safereflex replay ../shared/data/panda-exciting-trajectory --urdf tests/data/robots/panda.urdf \\
      --base panda_link0 --tip panda_link8 [--friction tests/data/robots/panda_friction.drive.toml]

LOG is a CSV (header t, q_1..q_n, qd_1..qd_n, tau_1..tau_n; or theta_j, tau_J_j for elastic
joints), an NPZ, a ROS 1 / ROS 2 bag or MCAP with sensor_msgs/JointState (needs
pip install 'safereflex[rosbags]'), or the Panda text folder. Written into --out: traces.npz and
traces.csv (t, r_j, sigma, collision), events.csv, summary.json and residual.png, and
contacts.png (the arm at each contact, with the estimated point and force) when an event was
localised (the model needs collision geometry); the floor table and the events are printed, and the output folder last.

From Python:
    from safereflex import logs, replay
    result = replay.replay(logs.load_log("run.csv"), model, thresholds="10%")
    result.detections.events          # [Event(t_start, joint, isolated_link, peak, ...)]
    replay.detect(t, r, thresholds)   # the detector alone, on any residual (N, n)
"""

from __future__ import annotations

import csv
import dataclasses
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from . import _core
from . import contact_plot as _contact_plot
from . import logs as _logs
from . import models as _models
from . import outputs as _outputs
from . import text as _text
from .progress import Stages, while_running

DEFAULT_THRESHOLDS = "10%"  # the paper's experiments: 10 % of tau_max per joint
REPLAY_STAGES = 3  # the C++ calls of replay(): the residual, sigma, the detection
# what run() writes (contacts.png when an event was localised)
FILES = ("traces.npz", "traces.csv", "events.csv", "summary.json", "residual.png", "contacts.png")


# ---- the detector ------------------------------------------------------------------------------

@dataclasses.dataclass
class Event:
    """One collision episode: the flag up from sample `start` to `end` (None: still up at the end).

    joint: the joint with the largest |r_j| / threshold_j at the rise (0-based). isolated_link:
    the paper's rule (15), the highest joint over threshold at any sample of the episode
    (0-based: the body moved by that joint). peak: the largest |r_j| over the episode [N m], on
    peak_joint at t_peak. kind: "collision" or "intended" (docs/classification.md), "undecided"
    when the log ended first; kind_rule: why; decided_at: when [s] (None: undecided).

    Where the contact was (docs/localization.md; when it was not localised, a model without
    collision geometry or no estimate within the episode, contact_link is -1, candidate_links ()
    and the others None): contact_link, the body it is on
    (0-based, as isolated_link), point (3,) in that link's URDF frame [m], point_world (3,) [m],
    force (3,) on the arm, world frame [N]: the last estimate made while ||r|| was at least half its
    largest value in the episode so far (at t_contact [s]; the residual decays after the contact),
    with its fit residual [N m] and whether the equations left it ambiguous; candidate_links: the
    links that fit as well (contact_link is the most proximal; more than one: the residual cannot
    tell them apart)."""

    start: int
    end: int | None
    t_start: float
    t_end: float | None
    joint: int
    isolated_link: int
    peak: float
    peak_joint: int
    t_peak: float
    kind: str = "undecided"
    kind_rule: str = "none"
    decided_at: float | None = None
    contact_link: int = -1
    point: np.ndarray | None = None
    point_world: np.ndarray | None = None
    force: np.ndarray | None = None
    contact_residual: float | None = None
    contact_ambiguous: bool | None = None
    t_contact: float | None = None
    candidate_links: tuple = ()

    @classmethod
    def from_episode(cls, e: dict) -> "Event":
        """From an episode dict of safereflex.detect."""
        keep = {f.name for f in dataclasses.fields(cls)} - {"decided_at"}
        return cls(**{k: v for k, v in e.items() if k in keep}, decided_at=e["t_decided"])

    def as_dict(self, names=None) -> dict:
        """JSON / CSV form for programs: 0-based indices (the *_index fields, as everywhere in the
        programming interfaces) and the joints' names when given."""
        name = (lambda j: None) if names is None else (lambda j: names[j])
        return {"t_start_s": self.t_start, "t_end_s": self.t_end, "duration_s": None if self.t_end is None
                else self.t_end - self.t_start, "joint_index": self.joint, "joint_name": name(self.joint),
                "isolated_link_index": self.isolated_link, "isolated_joint_name": name(self.isolated_link),
                "peak_Nm": self.peak, "peak_joint_index": self.peak_joint, "t_peak_s": self.t_peak,
                "kind": self.kind, "kind_rule": self.kind_rule, "t_decided_s": self.decided_at,
                "contact_link_index": self.contact_link, "t_contact_s": self.t_contact,
                **{f"{key}_{axis}{unit}": None if v is None else float(v[i])
                   for key, v, unit in (("point", self.point, "_m"), ("point_world", self.point_world, "_m"),
                                        ("force", self.force, "_N"))
                   for i, axis in enumerate("xyz")},
                "contact_residual_Nm": self.contact_residual, "contact_ambiguous": self.contact_ambiguous,
                "candidate_link_indices": " ".join(str(l) for l in self.candidate_links)}


EVENT_FIELDS = list(Event(0, None, 0.0, None, -1, -1, 0.0, 0, 0.0).as_dict())  # the columns of events.csv


def _at(t, when) -> int:
    """The sample of time `when` [s] in t (N,)."""
    return int(np.clip(np.searchsorted(t, when), 0, len(t) - 1))


@dataclasses.dataclass
class Detections:
    """The detector over a whole residual: per sample flags (N,) and the episodes."""

    thresholds: np.ndarray
    over: np.ndarray
    collision: np.ndarray
    events: list


def detect(t, r, thresholds, *, min_samples: int = 1, release_fraction: float = 0.5, qd=None, classification=None,
           K_I=_core.defaults.RESIDUAL_GAIN, progress=None, model=None, q=None, localization=None) -> Detections:
    """The collision detector of detection/collision_detector.hpp with static thresholds, over a log:
    safereflex.detect (the C++ detector, sample by sample, in C++) with these thresholds.

    t (N,) [s], strictly increasing; r (N, n) [N m]; thresholds: scalar or (n,) [N m], > 0. A
    sample is over when some |r_j| > threshold_j; the flag rises after min_samples over samples in
    a row and drops when every |r_j| < release_fraction threshold_j; sample 0 is judged like the
    others. For the dynamic thresholds and the norm test call safereflex.detect directly.
    qd (N, n) [rad/s]: the link velocities, for the contact classifier (classification: a
    ClassifierConfig, default ClassifierConfig()); without them only its rise-time rule and its
    window decide (docs/classification.md). K_I: the residual's gain(s) [1/s], scalar or (n,): the
    classifier inverts that filter, so give the gain the residual was computed with.
    progress: a SimulationProgress the C++ loop advances (samples done of total), or None.
    model, q (N, n) [rad] (the link positions): each episode's contact point and force, localised as
    the pipelines do it (localization: a TrackingConfig, default enabled; docs/localization.md)."""
    r = np.atleast_2d(np.asarray(r, float))
    th = np.broadcast_to(np.asarray(thresholds, float), (r.shape[1],)).copy()
    if not np.all(np.isfinite(th) & (th > 0)):
        raise ValueError(f"thresholds: expected finite values > 0 [N m], got {th}")
    if int(min_samples) != min_samples:
        raise ValueError(f"min_samples: expected an integer >= 1, got {min_samples}")
    config = _core.DetectionConfig()
    config.r_low, config.min_samples, config.release_fraction = th, int(min_samples), float(release_fraction)
    K = np.broadcast_to(np.asarray(K_I, float), (r.shape[1],)).copy()
    det = _core.detect(t, r, config, K, qd=qd, classification=classification, progress=progress, model=model, q=q,
                       localization=localization)
    return Detections(thresholds=th, over=det["over"], collision=det["collision"],
                      events=[Event.from_episode(e) for e in det["episodes"]])


def parse_thresholds(spec, model) -> np.ndarray:
    """Thresholds (n,) [N m] from "10%" (of tau_max), "5" (every joint) or "20,20,8,8,3,3,3"."""
    n = model.dof
    text = str(spec).strip()
    if text.endswith("%"):
        frac = _number(text[:-1], "thresholds") / 100.0
        if not frac > 0:
            raise ValueError(f"thresholds: expected a fraction of tau_max > 0 %, got {spec!r}")
        tau_max = np.asarray(model.tau_max, float)
        if not np.all(np.isfinite(tau_max)):
            bad = [model.joint_names[j] for j in range(n) if not math.isfinite(tau_max[j])]
            raise ValueError(f"thresholds {spec!r}: joint(s) {bad} of model '{model.name}' have no torque limit "
                             f"(URDF <limit effort>); give the thresholds in N m (--thresholds 5 or a list)")
        return frac * tau_max
    return _per_joint(text, n, "thresholds", "[N m]")


def _number(text, what):
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a number") from None


def _per_joint(text, n, what, unit):
    vals = np.array([_number(x, what) for x in str(text).split(",") if x.strip()], float)
    if vals.size == 1:
        vals = np.full(n, vals[0])
    if vals.size != n:
        raise ValueError(f"{what}: expected one value or {n} (one per joint), got {vals.size}: {text!r}")
    if not np.all(np.isfinite(vals) & (vals > 0)):
        raise ValueError(f"{what}: expected finite values > 0 {unit}, got {text!r}")
    return vals


# ---- residuals ---------------------------------------------------------------------------------

def match_joints(log, model):
    """The log with its columns in the model's joint order (by name when the log has names),
    its positions checked against the model's limits (logs.check_against_model)."""
    log = _match_joints(log, model)
    _logs.check_against_model(log, model)
    return log


def _match_joints(log, model):
    if log.names is not None and log.names != list(model.joint_names):
        if set(model.joint_names) <= set(log.names):
            return log.select(list(model.joint_names))
        if log.dof == model.dof:
            warnings.warn(f"{log.source}: joint names {log.names} differ from model '{model.name}''s "
                          f"{list(model.joint_names)}; using the log's column order", _logs.LogWarning, stacklevel=2)
            return log
        raise ValueError(f"{log.source}: the log's joints {log.names} do not include model '{model.name}''s "
                         f"{list(model.joint_names)}")
    if log.dof != model.dof:
        raise ValueError(f"{log.source}: the log has {log.dof} joints, model '{model.name}' has {model.dof} "
                         f"({', '.join(model.joint_names)})")
    return log


def residual_kind(log, kind="auto"):
    """'rigid' (q, qd, tau) or 'elastic' (theta, tau_J); auto: rigid when the log has q, qd, tau."""
    if kind not in ("auto", "rigid", "elastic"):
        raise ValueError(f"residual: expected auto, rigid or elastic, got {kind!r}")
    if kind == "auto":
        kind = "rigid" if log.has_rigid else "elastic"
    need = _logs.RIGID if kind == "rigid" else _logs.ELASTIC
    missing = [k for k in need if getattr(log, k) is None]
    if missing:
        raise ValueError(f"{log.source}: the {kind} residual needs {', '.join(need)}; the log lacks "
                         f"{', '.join(missing)} (it has {', '.join(log.channels)})")
    return kind


def residuals(log, model, *, kind="auto", K_I=_core.defaults.RESIDUAL_GAIN, k_D=_core.defaults.ENERGY_GAIN,
              torque="sampled", stages=None):
    """(kind, r (N, n) [N m], sigma (N,) [W]) of a log whose columns are in the model's order.

    rigid: r = momentum_residual(q, qd, tau), sigma = energy_signal(q, qd, tau) over the stamps.
    elastic: r = elastic_residual(theta, tau_J[, theta_dot]) (r_EJ, one sample of lag), and sigma
    on the link side, q = theta - K^-1 tau_J with qd from its derivative and
    tau = tau_J + D K^-1 tau_J_dot (the torque (20) puts on the links).
    stages: a progress.Stages whose next two counters the two C++ calls advance, or None."""
    kind = residual_kind(log, kind)

    def counter():
        return None if stages is None else stages.counter()

    if kind == "rigid":
        r = _core.momentum_residual(model, log.q, log.qd, log.tau, t=log.t, K_I=K_I, torque=torque,
                                    progress=counter())
        sigma = _core.energy_signal(model, log.q, log.qd, log.tau, t=log.t, k_D=k_D, torque=torque,
                                    progress=counter())
        return kind, r, sigma
    if not model.has_drive:
        raise ValueError(f"the elastic residual needs the joint stiffness K and damping D: model '{model.name}' "
                         f"has no drive parameters; give a drive file (--drive FILE, docs/drive-parameters.md)")
    r = _core.elastic_residual(model, log.theta, log.tau_J, t=log.t, K_I=K_I, theta_dot=log.theta_dot,
                               progress=counter())
    D = np.asarray(model.D)
    q, qd, tau_J_dot = _link_side(log, model)
    sigma = _core.energy_signal(model, q, qd, log.tau_J + D / np.asarray(model.K) * tau_J_dot, t=log.t, k_D=k_D,
                                torque="sampled", progress=counter())
    return kind, r, sigma


def thresholds_of(spec, model) -> np.ndarray:
    """Thresholds (n,) [N m] from a text spec (parse_thresholds: "10%", "5", "20,20,8,...") or from
    a number or an array."""
    if isinstance(spec, str):
        return parse_thresholds(spec, model)
    return np.broadcast_to(np.asarray(spec, float), (model.dof,)).copy()


def link_positions(log, model, kind) -> np.ndarray:
    """The link positions (N, n) [rad] the residual of `kind` belongs to: the log's q (rigid), or
    the link side's (elastic, _link_side)."""
    return log.q if kind == "rigid" else _link_side(log, model)[0]


def link_velocities(log, model, kind) -> np.ndarray:
    """The link velocities (N, n) [rad/s] the contact classifier reads with a residual of `kind`:
    the log's qd (rigid), or the link side's (elastic, _link_side)."""
    return log.qd if kind == "rigid" else _link_side(log, model)[1]


def _link_side(log, model):
    """An elastic log's link side: q = theta - K^-1 tau_J, qd (from theta_dot when logged, else
    the derivative of q) and tau_J_dot, each (N, n)."""
    K = np.asarray(model.K)
    tau_J_dot = np.gradient(log.tau_J, log.t, axis=0)
    q = log.theta - log.tau_J / K
    qd = (np.gradient(q, log.t, axis=0) if log.theta_dot is None else log.theta_dot - tau_J_dot / K)
    return q, qd, tau_J_dot


def floor_report(t, r, thresholds) -> list:
    """Per joint (joint_index, 0-based): max |r_j| [N m], its time, the rms, the threshold and
    max |r_j| / threshold."""
    a = np.abs(r)
    k = np.argmax(a, axis=0)
    return [{"joint_index": j, "max_abs_r_Nm": float(a[k[j], j]), "t_max_s": float(t[k[j]]),
             "rms_r_Nm": float(np.sqrt(np.mean(r[:, j] ** 2))), "threshold_Nm": float(thresholds[j]),
             "ratio": float(a[k[j], j] / thresholds[j])} for j in range(r.shape[1])]


@dataclasses.dataclass
class Replay:
    """What replay() found in a log."""

    log: _logs.JointLog
    kind: str
    r: np.ndarray
    sigma: np.ndarray
    detections: Detections
    floor: list


def replay(log, model, *, thresholds=DEFAULT_THRESHOLDS, kind="auto", K_I=_core.defaults.RESIDUAL_GAIN, k_D=_core.defaults.ENERGY_GAIN, torque="sampled",
           min_samples=1, release_fraction=0.5, stages=None) -> Replay:
    """Residual, sigma, detections and floor of a log. thresholds: "10%" (of tau_max), a number or
    a list [N m] (parse_thresholds), or an (n,) array. stages: a progress.Stages(REPLAY_STAGES) the
    three C++ calls (residual, sigma, detection) advance, for a progress display; or None."""
    log = match_joints(log, model)
    th = thresholds_of(thresholds, model)
    kind, r, sigma = residuals(log, model, kind=kind, K_I=K_I, k_D=k_D, torque=torque, stages=stages)
    qd = link_velocities(log, model, kind)
    # the contact point where the model has collision geometry (docs/localization.md)
    located = _models.has_collision_geometry(model)
    det = detect(log.t, r, th, min_samples=min_samples, release_fraction=release_fraction, qd=qd, K_I=K_I,
                 progress=None if stages is None else stages.counter(), model=model if located else None,
                 q=link_positions(log, model, kind) if located else None)
    return Replay(log=log, kind=kind, r=r, sigma=sigma, detections=det, floor=floor_report(log.t, r, th))


# ---- outputs -----------------------------------------------------------------------------------

def write_outputs(out: Path, res: Replay, model, plots=True, title="") -> dict:
    """traces.npz, traces.csv, events.csv and residual.png into out, each atomically
    (safereflex.outputs); returns {name: path}."""
    out.mkdir(parents=True, exist_ok=True)
    log, det, names = res.log, res.detections, list(model.joint_names)
    files = {"traces_npz": out / "traces.npz", "traces_csv": out / "traces.csv", "events_csv": out / "events.csv"}
    _outputs.save_npz(files["traces_npz"], t=log.t, r=res.r, sigma=res.sigma, thresholds=det.thresholds,
                        collision=det.collision, names=np.array(names))
    _logs.save_csv(files["traces_csv"], log.t, {"r": res.r, "sigma": res.sigma,
                                                "collision": det.collision.astype(float)})
    with _outputs.open_replacing(files["events_csv"], "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=EVENT_FIELDS)
        w.writeheader()
        for e in det.events:
            w.writerow(e.as_dict(names))
    if plots:  # matplotlib is a dependency: figures are a main output
        files["plot"] = out / "residual.png"
        _plot(res, model, files["plot"], title or Path(res.log.source).name)
        located = [e for e in det.events if e.point_world is not None]
        if located:
            files["contacts_plot"] = out / "contacts.png"
            _contact_plot.plot_contacts(model, [(e, _at(log.t, e.t_contact), None) for e in located],
                                        link_positions(log, model, res.kind), files["contacts_plot"],
                                        title or Path(res.log.source).name)
    return {k: str(v) for k, v in files.items()}


def _plot(res, model, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, r, det, n = res.log.t, res.r, res.detections, model.dof
    fig, axes = plt.subplots(n + 1, 1, figsize=(9, 1.35 * (n + 1) + 1.0), sharex=True)
    symbol = "r" if res.kind == "rigid" else "r_EJ"
    for j, ax in enumerate(axes[:n]):
        ax.plot(t, r[:, j], lw=0.7, color="C0")
        th = det.thresholds[j]
        ax.axhline(th, color="C3", ls="--", lw=0.8)
        ax.axhline(-th, color="C3", ls="--", lw=0.8)
        f = res.floor[j]
        ax.plot(f["t_max_s"], r[np.argmax(np.abs(r[:, j])), j], "o", ms=3, color="k")
        ax.set_ylabel(f"{symbol}{j + 1}\n[N m]", fontsize=8)
        ax.text(0.995, 0.96, f"max |{symbol}{j + 1}| {f['max_abs_r_Nm']:.3g} N m = {100 * f['ratio']:.0f} % of "
                f"{th:.3g}", transform=ax.transAxes, ha="right", va="top", fontsize=7,
                bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
        ax.grid(alpha=0.3)
    axes[n].plot(t, res.sigma, lw=0.7, color="C2")
    axes[n].set_ylabel("σ [W]", fontsize=8)
    axes[n].grid(alpha=0.3)
    axes[n].set_xlabel("time [s]" + (" (shaded: the flag up, by class: red collision, blue intended, grey "
                                     "undecided; solid line: the decision)" if det.events else ""))
    for e in det.events:
        colour = _text.CLASS_COLOURS.get(e.kind, "0.5")
        for ax in axes:
            ax.axvspan(e.t_start, t[-1] if e.t_end is None else e.t_end, color=colour, alpha=0.15, lw=0)
            if e.decided_at is not None:
                ax.axvline(e.decided_at, color=colour, lw=0.8)
        axes[0].text(e.t_start, 1.02, e.kind, transform=axes[0].get_xaxis_transform(), fontsize=7, color=colour,
                     ha="left", va="bottom")
    n_ev = len(det.events)
    fig.suptitle(f"{title}: {res.kind} residual per joint against "
                 f"± thresholds (dashed), dot: max |{symbol}j|; {n_ev} contact event{'s' if n_ev != 1 else ''}"
                 + (f" ({_class_counts(det.events)})" if n_ev else ""),
                 fontsize=9)
    fig.tight_layout()
    _outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)


def _class_counts(events) -> str:
    """'2 collision, 1 intended': the episodes per class, in the classifier's order."""
    kinds = [e.kind for e in events]
    return ", ".join(f"{kinds.count(k)} {k}" for k in ("collision", "intended", "undecided") if k in kinds)


def print_report(res: Replay, model, out=None):
    """The floor table and the events, joints numbered from 1 as in the paper."""
    out = out or sys.stdout
    names = list(model.joint_names)
    symbol = "r" if res.kind == "rigid" else "r_EJ"
    print(f"\nresidual floor ({res.kind}; max |{symbol}_j| over the log against its threshold):", file=out)
    rows = [(_text.joint_number(f["joint_index"]), names[f["joint_index"]], f"{f['max_abs_r_Nm']:.3f}",
             f"{f['t_max_s']:.3f}", f"{f['rms_r_Nm']:.3f}", f"{f['threshold_Nm']:.3f}", f"{f['ratio']:.3f}",
             "OVER" if f["ratio"] > 1 else "") for f in res.floor]
    print(_text.table(("joint", "name", f"max |{symbol}| [N m]", "at t [s]", f"rms {symbol} [N m]", "threshold [N m]",
                       "max / threshold", ""), rows, align="<<>>>>><"), file=out)
    events = res.detections.events
    if not events:
        print("\nno collision detected", file=out)
        return
    print(f"\n{len(events)} contact event(s), {_class_counts(events)} (isolated link by (15): the highest joint "
          "over threshold):", file=out)
    rows = [(i, f"{e.t_start:.4f}", "-" if e.t_end is None else f"{e.t_end:.4f}", _text.joint_number(e.joint),
             _text.joint_number(e.isolated_link), f"{e.peak:.3f}", _text.joint_number(e.peak_joint), f"{e.t_peak:.4f}",
             e.kind, "-" if e.decided_at is None else f"{e.decided_at:.4f}", *_where(e))
            for i, e in enumerate(events, 1)]
    print(_text.table(("#", "start [s]", "end [s]", "joint", "isolated link", "peak [N m]", "on joint", "at t [s]",
                       "class", "decided [s]", "contact on link", "point (link frame) [mm]", "|F| [N]"), rows), file=out)


def _where(e) -> tuple:
    """The contact estimate's columns of an event: link number (and the others that fit as well:
    "4 or 5"), point [mm], force [N] ('-': none)."""
    if e.point is None:
        return "-", "-", "-"
    p = ", ".join(f"{1000 * x:.0f}" for x in e.point)
    others = [l for l in e.candidate_links if l != e.contact_link]
    link = f"{_text.joint_number(e.contact_link)}" + ("".join(f" or {_text.joint_number(l)}" for l in others))
    return (link + (" (point not fixed)" if e.contact_ambiguous else ""), f"({p})",
            f"{np.linalg.norm(e.force):.1f}")


# ---- the subcommand ----------------------------------------------------------------------------

def add_model_arguments(p):
    """The model options load_model() reads: --robot, or --urdf with --base and --tip; --drive."""
    m = p.add_argument_group("model")
    m.add_argument("--robot", help=f"a built-in model ({', '.join(_models.names())})")
    m.add_argument("--urdf", help="a URDF file (with --base and --tip)")
    m.add_argument("--base", help="base link of the chain in --urdf")
    m.add_argument("--tip", help="tip link of the chain in --urdf")
    m.add_argument("--drive", "--friction", dest="drive", metavar="FILE",
                   help="a drive-parameter TOML (docs/drive-parameters.md): its friction enters the rigid "
                        "residual, its K and D the elastic one")
    m.add_argument("--payload", metavar="SPEC",
                   help="a load on the tip link the model lacks: MASS,CX,CY,CZ [kg, m in the tip link frame; a point "
                        "mass] or the payload.json of `safereflex payload` (mass, com, inertia)")


def add_log_arguments(p):
    """The log and how to read it (read_log() reads them): the positional LOG, --columns, units, ..."""
    p.add_argument("log", help="the log: .csv, .npz, .bag, .mcap, a ROS 2 bag folder or the Panda text folder")
    i = p.add_argument_group("log input")
    i.add_argument("--columns", help="map quantities to your column names: QUANTITY=NAME,... with {j} (1-based) "
                                     "or {i} (0-based), e.g. 't=time,q=pos{i},qd=vel{i},tau=eff{i}'")
    i.add_argument("--time-unit", default="s", choices=sorted(_logs.TIME_UNITS), help="unit of t (default s)")
    i.add_argument("--angle-unit", default="rad", choices=sorted(_logs.ANGLE_UNITS),
                   help="unit of q, qd, theta, theta_dot (default rad, rad/s; deg scales every joint's column)")
    i.add_argument("--topic", help="the sensor_msgs/JointState topic of a bag (when it has several)")
    i.add_argument("--time-source", default="header", choices=("header", "receive"),
                   help="bags: header.stamp (default) or the record time")
    i.add_argument("--nan", default="error", choices=("error", "drop"),
                   help="a non-finite value: an error (default) or drop its rows (warned)")
    i.add_argument("--gap-factor", type=float, default=5.0,
                   help="a step over this many median steps is reported as a gap (default 5)")


def read_log(args):
    """The log named by add_log_arguments' options."""
    columns = _logs.parse_columns(args.columns)
    # a MissingExtra (rosbags not installed) is a ValueError: exit code 2 with the pip hint
    return _logs.load_log(args.log, columns=columns or None, time_unit=args.time_unit, topic=args.topic,
                          time_source=args.time_source, nan=args.nan, gap_factor=args.gap_factor,
                          angle_unit=args.angle_unit)


def add_arguments(p):
    add_log_arguments(p)
    add_model_arguments(p)
    o = p.add_argument_group("residual and detection")
    o.add_argument("--residual", default="auto", choices=("auto", "rigid", "elastic"),
                   help="rigid r from q, qd, tau; elastic r_EJ from theta, tau_J (auto: rigid when q, qd, tau exist)")
    o.add_argument("--K-I", dest="K_I", default="25", help="residual gain(s) [1/s]: one value or one per joint (default 25)")
    o.add_argument("--k-D", dest="k_D", type=float, default=_core.defaults.ENERGY_GAIN, help="energy-signal gain [1/s] (default %(default)g)")
    o.add_argument("--torque", default="sampled", choices=("sampled", "held"),
                   help="tau[k] measured at t_k (default, as safereflex.momentum_residual: a log of measured "
                        "torques) or held over [t_k, t_k+1) (a log of commands)")
    o.add_argument("--thresholds", default=DEFAULT_THRESHOLDS,
                   help="'10%%' of tau_max (default), one value [N m], or one per joint '20,20,8,8,3,3,3'")
    o.add_argument("--min-samples", type=int, default=1, help="over samples in a row before the flag rises (default 1)")
    o.add_argument("--release", type=float, default=0.5,
                   help="the flag drops when every |r_j| is below this fraction of its threshold (default 0.5)")
    p.add_argument("--out", help="output folder (default results/replay/<log name>)")
    p.add_argument("--no-plot", action="store_true", help="skip residual.png")


def load_model(args):
    """The model from --robot or --urdf/--base/--tip, with --drive."""
    if args.robot and args.urdf:
        raise ValueError("give either --robot NAME or --urdf FILE --base B --tip T, not both")
    if args.robot:
        model = _models.builtin(args.robot)
        source = {"robot": args.robot}
    elif args.urdf:
        missing = [o for o, v in (("--base", args.base), ("--tip", args.tip)) if not v]
        if missing:
            raise ValueError(f"--urdf {args.urdf} needs {' and '.join(missing)} (the chain's base and tip links)")
        if not Path(args.urdf).is_file():
            raise FileNotFoundError(f"--urdf: no such file {args.urdf}")
        model = _models.from_urdf(args.urdf, base_link=args.base, tip_link=args.tip)
        source = {"urdf": str(Path(args.urdf).resolve()), "base": args.base, "tip": args.tip}
    else:
        raise ValueError(f"which robot? give --robot NAME ({', '.join(_models.names())}) or "
                         f"--urdf FILE --base B --tip T")
    if args.drive:
        if not Path(args.drive).is_file():
            raise FileNotFoundError(f"--drive/--friction: no such file {args.drive}")
        model = model.with_drive_file(args.drive)
        source["drive_file"] = str(Path(args.drive).resolve())
    if getattr(args, "payload", None):
        load = parse_payload(args.payload)
        model = model.with_payload(load["mass"], np.array(load["com"]), load["inertia"])
        source["payload"] = {k: (None if v is None else np.asarray(v, float).tolist()) for k, v in load.items()}
    return model, source


def parse_payload(spec: str) -> dict:
    """--payload: "MASS,CX,CY,CZ" (a point mass) or a JSON file with mass, com and inertia (None or
    3 x 3), as `safereflex payload` writes it; ValueError naming what is wrong."""
    path = Path(spec)
    if path.suffix == ".json" or path.is_file():
        if not path.is_file():
            raise FileNotFoundError(f"--payload: no such file {spec}")
        import json

        data = json.loads(path.read_text(encoding="utf-8"))
        missing = [k for k in ("mass", "com") if k not in data]
        if missing:
            raise ValueError(f"--payload {spec}: expected the keys mass, com (and inertia) of `safereflex payload`; "
                             f"missing {', '.join(missing)}")
        inertia = data.get("inertia")
        return {"mass": float(data["mass"]), "com": np.asarray(data["com"], float),
                "inertia": None if inertia is None else np.asarray(inertia, float)}
    parts = [p.strip() for p in spec.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 4:
        raise ValueError(f"--payload {spec!r}: expected MASS,CX,CY,CZ (4 numbers: kg, then m in the tip link frame) "
                         "or a payload.json file")
    return {"mass": values[0], "com": np.array(values[1:]), "inertia": None}


def run(args) -> int:
    start = time.monotonic()
    model, model_source = load_model(args)
    K_I = _per_joint(args.K_I, model.dof, "--K-I", "[1/s]")
    out = _outputs.check_folder(args.out if args.out else Path("results") / "replay" / (Path(args.log).stem or "log"))
    print(f"safereflex replay: {args.log}", file=sys.stderr)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = read_log(args)
        # replay() matches the columns to the model and checks the positions against its limits
        stages = Stages(REPLAY_STAGES)  # C++, GIL released: the fraction from its counters
        with while_running(f"computing the residual and sigma over {log.samples} samples", fraction=stages.fraction):
            res = replay(log, model, thresholds=args.thresholds, kind=args.residual, K_I=K_I, k_D=args.k_D,
                         torque=args.torque, min_samples=args.min_samples, release_fraction=args.release,
                         stages=stages)
    log = res.log
    notes = [str(w.message) for w in caught]
    for msg in notes:
        print(f"safereflex: warning: {msg}", file=sys.stderr)
    steps = log.step_stats()
    print(f"log: {log.format}, {log.samples} samples over {log.t[-1] - log.t[0]:.3f} s "
          f"(step {1e3 * steps['dt_min_s']:.3g} / {1e3 * steps['dt_median_s']:.3g} / {1e3 * steps['dt_max_s']:.3g} ms "
          f"min / median / max), channels {', '.join(log.channels)}")
    print(f"model: '{model.name}', {model.dof} joints" + (f", drive file {args.drive}" if args.drive else ""))
    kind_text = ("rigid momentum residual r (13)" if res.kind == "rigid" else "elastic-joint residual r_EJ (22)")
    print(f"residual: {kind_text}, K_I = {np.array2string(K_I, precision=3)} 1/s, torque {args.torque}; "
          f"thresholds {args.thresholds} = {np.array2string(res.detections.thresholds, precision=3)} N m")
    print_report(res, model)
    print(f"writing traces{'' if args.no_plot else ', plot'} and summary ...", file=sys.stderr, flush=True)
    with _outputs.ResultFolder(out, "replay", FILES):
        files = write_outputs(out, res, model, plots=not args.no_plot, title=Path(args.log).name)
        _write_summary(args, start, out, log, notes, steps, model, model_source, K_I, res, files)
    print(f"\noutput: {out}")
    return 0


def _write_summary(args, start, out, log, notes, steps, model, model_source, K_I, res, files):
    names = list(model.joint_names)
    summary = {
        "log": {"path": str(Path(args.log).resolve()), "format": log.format, "samples": log.samples,
                "duration_s": float(log.t[-1] - log.t[0]), "t_origin_s": log.t_origin, "joints": names,
                "channels": log.channels, **steps, "warnings": notes},
        "model": {"name": model.name, "dof": model.dof, **model_source},
        "residual": {"kind": res.kind, "K_I_per_s": K_I.tolist(), "k_D_per_s": args.k_D, "torque": args.torque},
        "detection": {"thresholds_spec": args.thresholds, "thresholds_Nm": res.detections.thresholds.tolist(),
                      "min_samples": args.min_samples, "release_fraction": args.release},
        "collision_detected": bool(res.detections.events),
        "events": [e.as_dict(names) for e in res.detections.events],
        "floor": [dict(f, name=names[f["joint_index"]]) for f in res.floor],
        "sigma": {"max_abs_W": float(np.abs(res.sigma).max()),
                  "t_max_s": float(log.t[int(np.argmax(np.abs(res.sigma)))])},
        "outputs": files,
        "elapsed_s": time.monotonic() - start,
    }
    _outputs.write_json(out / "summary.json", summary)
