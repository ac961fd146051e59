"""Recorded joint logs from files, checked, as one `JointLog` (docs/replay.md).

    from safereflex import logs
    log = logs.load_log("run.csv")                       # format from the extension / folder layout
    log = logs.load_log("run.csv", columns={"q": "pos{i}", "t": "stamp"}, time_unit="ns")
    log = logs.load_log("run_bag/", topic="/joint_states")  # ROS 1 / ROS 2 bag, MCAP (rosbags extra)
    log = logs.load_panda_text("../shared/data/panda-exciting-trajectory")
    log.t, log.q, log.qd, log.tau                        # (N,) [s], (N, n) [rad, rad/s, N m]

Formats
- CSV (.csv, .txt): one header line of column names, then one row per sample (',' ';' tab or
  whitespace separated; lines starting with '#' are comments).
- NPZ (.npz): arrays by name, either one (N, n) array per quantity (`q`) or one (N,) array per
  column (`q_1`, ...), optionally `names` (n,) with the joint names.
- ROS 1 bag (.bag), ROS 2 bag (a folder with metadata.yaml, or its .db3 / .mcap file), MCAP:
  sensor_msgs/JointState (position, velocity, effort = q, qd, tau), through the optional
  `rosbags` package (pip install 'safereflex[rosbags]').
- The real Panda text layout (a folder of exciting_traj_{time,positions,velocity,torques}.txt).

Column naming: `t` [s], then `<quantity>_<j>` with j = 1..n (the paper's joint numbering):
q_j [rad], qd_j [rad/s], tau_j [N m] for the rigid residual; theta_j (motor position through
the gear, link side) [rad], theta_dot_j [rad/s] and tau_J_j (joint torque) [N m] for the elastic
one. `columns` maps a quantity to other names: a pattern with {j} (1-based) or {i} (0-based),
e.g. {"q": "field.position{i}"}; a bare name (a prefix for `<name>_<j>` columns, or an (N, n)
NPZ array).

Units: t in seconds and angles in radians unless told otherwise: time_unit ("s", "ms", "us",
"ns"; CSV, NPZ and the Panda text) scales t, angle_unit ("rad", "deg") scales q, qd, theta and
theta_dot of every joint (so not for a model with prismatic joints, whose columns are metres).

Checks (every loader): a missing or ragged column, a non-finite value (an error naming row and
column; nan="drop" drops those rows instead, with a warning), time running backwards (an error
naming the row), units (check_units: qd against the differences of q over t, and the sampling
period; check_against_model: positions against the joint limits). Repeated stamps are dropped (the first row kept), gaps (steps over gap_factor
times the median) and irregular sampling are kept: each is a `LogWarning` with a count and the
first few times. The observers integrate over the actual stamps.
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
import zipfile
from pathlib import Path

import numpy as np

from . import outputs
from .text import joint_label, joint_number
from .progress import Progress

QUANTITIES = ("q", "qd", "tau", "theta", "theta_dot", "tau_J")
RIGID = ("q", "qd", "tau")
ELASTIC = ("theta", "tau_J")
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
ANGLE_UNITS = {"rad": 1.0, "deg": np.pi / 180.0}
ANGULAR = ("q", "qd", "theta", "theta_dot")  # the channels angle_unit scales
# What a log's sampling period may plausibly be [s]: robot joint logs run at 10 Hz to 100 kHz.
PLAUSIBLE_STEP_S = (1e-5, 0.1)
PANDA_FILES = {"t": "time", "q": "positions", "qd": "velocity", "tau": "torques"}
JOINT_STATE = "sensor_msgs/msg/JointState"
ROSBAGS_HINT = "pip install 'safereflex[rosbags]'"
_FIRST = 5  # how many times a warning lists
EPOCH_LIKE_S = 1e6  # a first stamp beyond this [s] is absolute time: t is moved to start at 0


class LogWarning(UserWarning):
    """Something in a log that the loader repaired or that the user should know about."""


class MissingExtra(ValueError, ImportError):
    """An optional dependency a log format needs is not installed (the message says what to install)."""


@dataclasses.dataclass
class JointLog:
    """One joint log: time stamps and per-joint channels, all float64, rows = samples.

    t (N,) [s], strictly increasing. q, qd, tau (N, n) [rad, rad/s, N m]: link positions,
    velocities and applied/measured joint torques, for the rigid residual. theta, theta_dot, tau_J
    (N, n): motor positions through the gear (link side) [rad], their velocities [rad/s] and the
    joint (spring) torques [N m], for the elastic residual r_EJ. Channels not in the log are None.
    names: the joint names when the log carries them. t_origin: absolute time of t = 0 (bags).
    time_unit, angle_unit: the units the file had (the arrays here are in s and rad).
    """

    t: np.ndarray
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    tau: np.ndarray | None = None
    theta: np.ndarray | None = None
    theta_dot: np.ndarray | None = None
    tau_J: np.ndarray | None = None
    names: list | None = None
    source: str = ""
    format: str = ""
    t_origin: float = 0.0
    time_unit: str = "s"
    angle_unit: str = "rad"

    @property
    def samples(self) -> int:
        return len(self.t)

    @property
    def dof(self) -> int:
        return next(getattr(self, k).shape[1] for k in QUANTITIES if getattr(self, k) is not None)

    @property
    def channels(self) -> list:
        return [k for k in QUANTITIES if getattr(self, k) is not None]

    @property
    def has_rigid(self) -> bool:
        return all(getattr(self, k) is not None for k in RIGID)

    @property
    def has_elastic(self) -> bool:
        return all(getattr(self, k) is not None for k in ELASTIC)

    def select(self, names) -> "JointLog":
        """The log with its columns in the order of `names` (joints not listed are dropped)."""
        if self.names is None:
            raise ValueError(f"{self.source}: the log has no joint names; cannot select joints {list(names)}")
        missing = [n for n in names if n not in self.names]
        if missing:
            raise ValueError(f"{self.source}: joint(s) {missing} are not in the log; it has {self.names}")
        idx = [self.names.index(n) for n in names]
        cols = {k: None if getattr(self, k) is None else getattr(self, k)[:, idx] for k in QUANTITIES}
        return dataclasses.replace(self, names=list(names), **cols)

    def step_stats(self) -> dict:
        """min / median / max of the sample step [s]."""
        h = np.diff(self.t)
        return {"dt_min_s": float(h.min()), "dt_median_s": float(np.median(h)), "dt_max_s": float(h.max())}


# ---- the common checks -------------------------------------------------------------------------

def _times(t, idx):
    """'t = 1.234, 5.678, ... s' for the first few indices."""
    shown = ", ".join(f"{t[k]:.6g}" for k in idx[:_FIRST])
    return f"t = {shown}{', ...' if len(idx) > _FIRST else ''} s"


def _warn(msg):
    warnings.warn(msg, LogWarning, stacklevel=3)


def _real_above(x, lo: float) -> bool:
    """x is a real number (not a bool or a string), finite and > lo."""
    if isinstance(x, (bool, str, bytes)):
        return False
    try:
        v = float(x)
    except (TypeError, ValueError):
        return False
    return math.isfinite(v) and v > lo


def check_log(raw: dict, *, source: str, labels: dict | None = None, row_label=None, names=None, fmt="",
              nan: str = "error", gap_factor: float = 5.0, irregular_tolerance: float = 0.5,
              t_origin: float = 0.0, time_unit: str = "s", angle_unit: str = "rad") -> JointLog:
    """Validate and clean raw channels into a JointLog.

    raw: {"t": (N,), quantity: (N, n) or None}. labels: {quantity: [column name per joint]} for
    messages. row_label(k) -> how a message names sample k (default "sample k").
    nan: "error" (default) or "drop" (rows with a non-finite value are dropped, with a warning).
    gap_factor: a step over gap_factor x the median step is a gap (warned). irregular_tolerance:
    steps off the median by more than this fraction count as irregular (warned). A first stamp
    beyond 1e6 s is taken as absolute (epoch) time: t then counts from it, and t_origin holds it.
    time_unit / angle_unit: the units of raw t and of the angular channels (TIME_UNITS,
    ANGLE_UNITS); the JointLog is in s and rad. Then check_units() judges the result.
    """
    if nan not in ("error", "drop"):
        raise ValueError(f"nan: expected 'error' or 'drop', got {nan!r}")
    if time_unit not in TIME_UNITS:
        raise ValueError(f"time_unit: expected one of {', '.join(TIME_UNITS)}, got {time_unit!r}")
    if angle_unit not in ANGLE_UNITS:
        raise ValueError(f"angle_unit: expected one of {', '.join(ANGLE_UNITS)}, got {angle_unit!r}")
    # a gap factor <= 1 calls the median step itself (or every step) a gap: meaningless
    if not _real_above(gap_factor, 1.0):
        raise ValueError(f"gap_factor (--gap-factor): expected a finite number > 1 (times the median step), "
                         f"got {gap_factor!r}")
    if not _real_above(irregular_tolerance, 0.0):
        raise ValueError(f"irregular_tolerance: expected a finite fraction > 0 of the median step, got "
                         f"{irregular_tolerance!r}")
    row_label = row_label or (lambda k: f"sample {k}")
    labels = dict(labels or {})
    if raw.get("t") is None:
        raise ValueError(f"{source}: missing time column 't' [s] (map another column with columns={{'t': NAME}})")
    t = np.asarray(raw["t"], dtype=float).reshape(-1) * TIME_UNITS[time_unit]
    N = len(t)
    chans = {}
    for k in QUANTITIES:
        if raw.get(k) is None:
            continue
        a = np.asarray(raw[k], dtype=float)
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2:
            raise ValueError(f"{source}: {k}: expected an (N, n) array, got shape {a.shape}")
        if a.shape[0] != N:
            raise ValueError(f"{source}: {k} has {a.shape[0]} rows but t has {N}: every channel needs one row per time stamp")
        chans[k] = a * ANGLE_UNITS[angle_unit] if k in ANGULAR else a
        labels.setdefault(k, [f"{k}_{j + 1}" for j in range(a.shape[1])])
    dofs = {k: a.shape[1] for k, a in chans.items()}
    if len(set(dofs.values())) > 1:
        raise ValueError(f"{source}: channels have different joint counts: "
                         + ", ".join(f"{k} {n}" for k, n in dofs.items()))
    if not (all(k in chans for k in RIGID) or all(k in chans for k in ELASTIC)):
        have = ", ".join(chans) or "none"
        need_r = [k for k in RIGID if k not in chans]
        need_e = [k for k in ELASTIC if k not in chans]
        raise ValueError(f"{source}: missing column(s): the rigid residual needs q, qd, tau (missing "
                         f"{', '.join(need_r)}), the elastic one theta, tau_J (missing {', '.join(need_e)}); "
                         f"channels found: {have}. Columns are named t, q_1..q_n, qd_1.., tau_1.. "
                         f"(docs/replay.md), or map yours with columns=/--columns")
    if names is not None and len(names) != next(iter(dofs.values())):
        raise ValueError(f"{source}: {len(names)} joint names for {next(iter(dofs.values()))} columns: {list(names)}")
    if N == 0:
        raise ValueError(f"{source}: the log is empty (no samples)")

    # non-finite values
    all_cols = [("t", "t", t[:, None])] + [(k, labels[k], a) for k, a in chans.items()]
    bad = np.zeros(N, bool)
    for _, _, a in all_cols:
        bad |= ~np.isfinite(a).all(axis=1)
    if bad.any():
        k0 = int(np.argmax(bad))
        where = next((k, lab, a) for k, lab, a in all_cols if not np.isfinite(a[k0]).all())
        j0 = int(np.argmax(~np.isfinite(where[2][k0])))
        col = where[1] if isinstance(where[1], str) else where[1][j0]
        if nan == "error":
            raise ValueError(f"{source}: {row_label(k0)}, column {col}: value {where[2][k0, j0]} is not finite "
                             f"({int(bad.sum())} row(s) with non-finite values in all); clean the log, or drop "
                             f"such rows with nan='drop' (--nan drop)")
        idx = np.nonzero(bad)[0]
        _warn(f"{source}: dropped {len(idx)} row(s) with non-finite values (first: {row_label(k0)}, column {col}; "
              f"{_times(t, idx) if np.isfinite(t[idx]).any() else 'no valid time'}); they leave gaps")
        keep = ~bad
        t, chans = t[keep], {k: a[keep] for k, a in chans.items()}
        origin = np.nonzero(keep)[0]
        row_label = (lambda old: (lambda k: old(int(origin[k]))))(row_label)
        N = len(t)
        if N == 0:
            raise ValueError(f"{source}: no sample left after dropping the non-finite rows")

    if abs(t[0]) > EPOCH_LIKE_S:  # absolute (epoch) time: count from the first sample, keep the origin
        t_origin, t = t_origin + float(t[0]), t - t[0]

    # time: backwards is an error, repeated stamps are dropped
    h = np.diff(t)
    back = np.nonzero(h < 0)[0]
    if back.size:
        k = int(back[0]) + 1
        raise ValueError(f"{source}: time goes backwards at {row_label(k)}: t = {t[k]:.9g} s after "
                         f"t = {t[k - 1]:.9g} s ({len(back)} such step(s)); time stamps must increase")
    dup = np.nonzero(h == 0)[0] + 1
    if dup.size:
        stacked = np.hstack([a for a in chans.values()])
        same = np.all(stacked[dup] == stacked[dup - 1], axis=1)
        if same.any():
            _warn(f"{source}: dropped {int(same.sum())} duplicate row(s) (same stamp, same values) at "
                  f"{_times(t, dup[same])}")
        if (~same).any():
            _warn(f"{source}: dropped {int((~same).sum())} row(s) repeating the previous time stamp with other "
                  f"values (kept the first) at {_times(t, dup[~same])}")
        keep = np.ones(N, bool)
        keep[dup] = False
        t, chans = t[keep], {k: a[keep] for k, a in chans.items()}
        N = len(t)
    if N < 2:
        raise ValueError(f"{source}: {N} sample(s): a residual needs at least 2 time stamps")

    # irregular sampling and gaps: kept, reported
    h = np.diff(t)
    med = float(np.median(h))
    gaps = np.nonzero(h > gap_factor * med)[0]
    if gaps.size:
        longest = float(h[gaps].max())
        _warn(f"{source}: {len(gaps)} gap(s) longer than {gap_factor:g} x the median step ({1e3 * med:.3g} ms), "
              f"the longest {1e3 * longest:.3g} ms, starting at {_times(t, gaps)}; the residual integrates "
              f"across them, and a contact inside a gap is seen only after it")
    off = np.abs(h - med) > irregular_tolerance * med
    if off.any():
        _warn(f"{source}: irregular sampling: the step runs from {1e3 * h.min():.3g} to {1e3 * h.max():.3g} ms "
              f"(median {1e3 * med:.3g} ms), {int(off.sum())} of {len(h)} steps off the median by more than "
              f"{100 * irregular_tolerance:g} %, first at {_times(t, np.nonzero(off)[0])}; the observers use the "
              f"actual stamps")
    log = JointLog(t=t, names=None if names is None else list(names), source=source, format=fmt,
                   t_origin=t_origin, time_unit=time_unit, angle_unit=angle_unit, **chans)
    check_units(log)
    return log


# ---- units -------------------------------------------------------------------------------------

# Wrong units betray themselves as a ratio qd / (dq/dt) far from 1: (ratio, likely cause, fix).
_UNIT_RATIOS = (
    (1e3, "t is in ms", "time_unit='ms' (--time-unit ms)"),
    (1e6, "t is in us", "time_unit='us' (--time-unit us)"),
    (1e9, "t is in ns", "time_unit='ns' (--time-unit ns)"),
    (1e-3, "t is in s, not in the time unit given", "time_unit='s' (--time-unit s), or the unit t is in"),
    (np.pi / 180.0, "q (theta) is in degrees and qd (theta_dot) in rad/s",
     "convert qd to deg/s and load with angle_unit='deg' (--angle-unit deg), or convert q to rad"),
    (180.0 / np.pi, "qd (theta_dot) is in deg/s and q (theta) in rad",
     "convert q to degrees and load with angle_unit='deg' (--angle-unit deg), or convert qd to rad/s"),
)
_FIT = 0.9         # R^2 of qd against dq/dt above which the ratio is trusted
_RATIO_TOL = 0.25  # a ratio within 25 % of a known factor is that factor


def velocity_ratio(t, q, qd):
    """(ratio, joints): the least-squares factor s in qd ~ s dq/dt, the median over the joints that
    move and whose fit explains over 90 % of qd (R^2 > 0.9); (None, []) when no joint qualifies.
    1 for a log in consistent units."""
    d = np.gradient(q, t, axis=0)
    ratios, joints = [], []
    for j in range(q.shape[1]):
        dd, vv = float(d[:, j] @ d[:, j]), float(qd[:, j] @ qd[:, j])
        if not (dd > 0.0 and vv > 0.0):
            continue
        s = float(qd[:, j] @ d[:, j]) / dd
        if 1.0 - float(np.sum((qd[:, j] - s * d[:, j]) ** 2)) / vv > _FIT:
            ratios.append(s)
            joints.append(j)
    return (float(np.median(ratios)) if ratios else None), joints


def check_units(log: JointLog):
    """Judge the units of a loaded log from what it holds (check_log calls it).

    - qd against the differences of q over t (theta_dot against theta): a ratio near 1e3, 1e6,
      1e9, 1e-3 (time unit) or 180/pi, pi/180 (degrees against radians) is a ValueError naming
      the likely cause and the flag that fixes it; another ratio off 1 by more than 2x is a
      LogWarning.
    - the median sampling period outside PLAUSIBLE_STEP_S (10 Hz .. 100 kHz): a LogWarning
      naming the time unit that would make it plausible."""
    src = log.source
    for pos, vel in (("q", "qd"), ("theta", "theta_dot")):
        q, qd = getattr(log, pos), getattr(log, vel)
        if q is None or qd is None or log.samples < 3:
            continue
        ratio, joints = velocity_ratio(log.t, q, qd)
        if ratio is None or (ratio > 0.0 and abs(np.log(ratio)) < np.log(2.0)):
            continue
        seen = (f"{vel} is {ratio:.4g} x the differences of {pos} over t on joint(s) "
                f"{', '.join(str(joint_number(j)) for j in joints)} (expected 1; loaded with time_unit='{log.time_unit}', "
                f"angle_unit='{log.angle_unit}')")
        for factor, cause, fix in _UNIT_RATIOS:
            if abs(ratio / factor - 1.0) < _RATIO_TOL:
                raise ValueError(f"{src}: units: {seen}: most likely {cause}; fix: {fix}")
        _warn(f"{src}: units: {seen}; check the units of t, {pos} and {vel}")
    h = float(np.median(np.diff(log.t)))
    lo, hi = PLAUSIBLE_STEP_S
    if not lo <= h <= hi:
        unit = next((u for u, f in TIME_UNITS.items() if lo <= h / TIME_UNITS[log.time_unit] * f <= hi), None)
        hint = f"; if t is in {unit}, load with time_unit='{unit}' (--time-unit {unit})" if unit else ""
        _warn(f"{src}: units: the median sampling period is {h:.4g} s ({1.0 / h:.4g} Hz), outside the "
              f"{lo:g} .. {hi:g} s a joint log plausibly has{hint}")


def check_against_model(log: JointLog, model, revolute=None):
    """Positions against the model's joint limits (replay calls it once the columns are in the
    model's order). q (or theta) beyond a limit by more than 10 % of the range: a ValueError
    when a joint goes beyond a full turn (2 pi) and the same samples read as degrees fit every
    joint's limits (naming angle_unit='deg'), otherwise a LogWarning naming the joints. revolute: (n,) bool, the joint
    types (model.joint_types == 'revolute' when not given). angle_unit='deg' on a model with
    prismatic joints is a ValueError: those columns are metres."""
    rev = np.asarray([k == "revolute" for k in model.joint_types] if revolute is None else revolute, bool)
    if log.angle_unit != "rad" and not rev.all():
        raise ValueError(f"{log.source}: angle_unit='{log.angle_unit}' scales every joint's column, but model "
                         f"'{model.name}' has prismatic joint(s) {[model.joint_names[j] for j in np.nonzero(~rev)[0]]} "
                         f"(in m, m/s): convert the revolute columns to rad yourself and load with angle_unit='rad'")
    lo, hi = np.asarray(model.q_min, float), np.asarray(model.q_max, float)
    margin = np.where(np.isfinite(hi - lo), 0.1 * (hi - lo), 0.0)
    for pos in ("q", "theta"):
        q = getattr(log, pos)
        if q is None:
            continue
        qmin, qmax = q.min(axis=0), q.max(axis=0)
        out = np.nonzero((qmin < lo - margin) | (qmax > hi + margin))[0]
        if not out.size:
            continue
        j = int(out[0])
        seen = (f"{pos} leaves the limits of joint(s) {', '.join(str(joint_number(k)) for k in out)} of model "
                f"'{model.name}': {joint_label(j, model.joint_names)} spans [{qmin[j]:.4g}, {qmax[j]:.4g}] against "
                f"[{lo[j]:.4g}, {hi[j]:.4g}] {'rad' if rev[j] else 'm'}")
        as_rad = np.where(rev, np.pi / 180.0, 1.0)
        # degrees: beyond a full turn somewhere (no bounded joint reaches 2 pi rad), and within every limit as degrees
        turn = np.max(np.maximum(-qmin[out], qmax[out])) > 2.0 * np.pi
        if log.angle_unit == "rad" and rev[out].all() and turn and \
                np.all((qmin * as_rad >= lo - margin) & (qmax * as_rad <= hi + margin)):
            raise ValueError(f"{log.source}: units: {seen}; read as degrees every joint is within its limits: "
                             f"{pos} is most likely in degrees; fix: angle_unit='deg' (--angle-unit deg), which "
                             f"scales the velocities too")
        _warn(f"{log.source}: {seen}: wrong model, joint order or units?")


# ---- columns -----------------------------------------------------------------------------------

def parse_columns(text: str | None) -> dict:
    """'q=pos{i},t=stamp' -> {'q': 'pos{i}', 't': 'stamp'} (the --columns option)."""
    if not text:
        return {}
    out = {}
    for item in text.split(","):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not value:
            raise ValueError(f"--columns: expected QUANTITY=NAME items separated by commas, got {item!r}")
        out[key] = value
    _check_mapping(out)
    return out


def _check_mapping(columns):
    unknown = [k for k in columns if k not in ("t",) + QUANTITIES]
    if unknown:
        raise ValueError(f"columns: unknown quantity {unknown[0]!r}; expected t or one of {', '.join(QUANTITIES)}")


def _gather(table: dict, source: str, columns: dict):
    """Channels from a name -> array table (CSV columns, NPZ arrays), by the naming convention."""
    _check_mapping(columns)
    raw, labels = {}, {}
    tname = columns.get("t", "t")
    if tname in table:
        raw["t"] = np.asarray(table[tname], float).reshape(-1)
    elif "t" in columns:
        raise ValueError(f"{source}: time column {tname!r} (columns t={tname}) not found; columns: {_names(table)}")
    for k in QUANTITIES:
        pat = columns.get(k, k)
        if "{j}" in pat or "{i}" in pat:
            cols = []
            while (name := pat.format(j=len(cols) + 1, i=len(cols))) in table:
                cols.append(name)
            if not cols and k in columns:
                raise ValueError(f"{source}: no column {pat.format(j=1, i=0)!r} for {k} (columns {k}={pat}); "
                                 f"columns: {_names(table)}")
        elif pat in table and np.ndim(table[pat]) == 2:
            raw[k], labels[k] = np.asarray(table[pat], float), [f"{pat}[:, {j}]" for j in range(np.shape(table[pat])[1])]
            continue
        else:
            cols = []
            while (name := f"{pat}_{len(cols) + 1}") in table:
                cols.append(name)
            numbered = sorted(int(m.group(1)) for c in table if (m := re.fullmatch(re.escape(pat) + r"_(\d+)", c)))
            if numbered and numbered != list(range(1, len(cols) + 1)):
                hint = (f"; for 0-based names map them with columns {k}={pat}_{{i}}" if numbered[0] == 0 else "")
                raise ValueError(f"{source}: {k}: columns {', '.join(f'{pat}_{j}' for j in numbered)} are not "
                                 f"numbered 1..n without gaps{hint}")
            if not cols and k in columns:
                raise ValueError(f"{source}: no column {pat}_1 or array {pat!r} for {k} (columns {k}={pat}); "
                                 f"columns: {_names(table)}")
        if cols:
            lengths = {len(table[c]) for c in cols}
            if len(lengths) > 1:
                raise ValueError(f"{source}: columns of {k} have different lengths: "
                                 + ", ".join(f"{c} {len(table[c])}" for c in cols))
            raw[k], labels[k] = np.column_stack([np.asarray(table[c], float) for c in cols]), cols
    return raw, labels


def _names(table, most=12):
    keys = list(table)
    return ", ".join(keys[:most]) + (", ..." if len(keys) > most else "") if keys else "(none)"


# ---- CSV ---------------------------------------------------------------------------------------

def _split(line, delim):
    return [c.strip().strip('"').strip("'") for c in (line.split(delim) if delim else line.split())]


def load_csv(path, columns: dict | None = None, time_unit: str = "s", angle_unit: str = "rad", **check) -> JointLog:
    """A CSV log (header line of column names, one row per sample). check: options of check_log."""
    path = Path(path)
    text = path.read_text(encoding="utf-8-sig")
    lines = text.splitlines()
    head_at = next((i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")), None)
    if head_at is None:
        raise ValueError(f"{path}: the file is empty (expected a header line of column names, then data rows)")
    header = lines[head_at]
    delim = next((d for d in (",", ";", "\t") if d in header), None)
    names = _split(header, delim)
    if any(_is_number(n) for n in names):
        raise ValueError(f"{path}: line {head_at + 1} should be the header of column names (t, q_1, ...), "
                         f"got numbers: {header[:80]!r}")
    dupl = sorted({n for n in names if names.count(n) > 1})
    if dupl:
        raise ValueError(f"{path}: column name(s) {dupl} appear more than once in the header")
    body = [(i, ln) for i, ln in enumerate(lines[head_at + 1:], head_at + 2)
            if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise ValueError(f"{path}: the log is empty (a header and no data rows)")
    try:
        data = np.loadtxt([ln for _, ln in body], delimiter=delim, ndmin=2, dtype=float)
    except ValueError:
        data = None
    if data is None or data.shape[1] != len(names):
        _raise_bad_row(path, body, names, delim)
    table = {n: data[:, j] for j, n in enumerate(names)}
    raw, labels = _gather(table, str(path), columns or {})
    lines_of = [i for i, _ in body]
    return check_log(raw, source=str(path), labels=labels, fmt="csv", time_unit=time_unit, angle_unit=angle_unit,
                     row_label=lambda k: f"row {k + 1} (line {lines_of[k]})", **check)


def _is_number(s):
    try:
        float(s)
        return True
    except ValueError:
        return False


def _raise_bad_row(path, body, names, delim):
    """Find the first row numpy could not read and say why (only on the error path)."""
    for r, (line_no, ln) in enumerate(body, 1):
        cells = _split(ln, delim)
        if len(cells) != len(names):
            raise ValueError(f"{path}: row {r} (line {line_no}) has {len(cells)} fields, the header has "
                             f"{len(names)} ({', '.join(names[:8])}{', ...' if len(names) > 8 else ''})")
        for c, name in zip(cells, names):
            if not _is_number(c):
                raise ValueError(f"{path}: row {r} (line {line_no}), column {name}: {c!r} is not a number")
    raise ValueError(f"{path}: could not read the data rows as numbers")


# ---- NPZ ---------------------------------------------------------------------------------------

def load_npz(path, columns: dict | None = None, time_unit: str = "s", angle_unit: str = "rad", **check) -> JointLog:
    """An NPZ log: (N, n) arrays q, qd, tau, ... or (N,) columns q_1, ...; t (N,); optional names (n,)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            table = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:  # EOFError: 0 bytes; BadZipFile: truncated
        raise ValueError(f"{path}: not a readable NPZ file ({type(e).__name__}: {e})") from None
    if not table:
        raise ValueError(f"{path}: the file is empty (no arrays)")
    names = table.pop("names", None)
    if names is not None:
        names = [str(n) for n in np.asarray(names).reshape(-1)]
    raw, labels = _gather(table, str(path), columns or {})
    return check_log(raw, source=str(path), labels=labels, names=names, fmt="npz", time_unit=time_unit,
                     angle_unit=angle_unit, **check)


# ---- the real Panda text layout ------------------------------------------------------------------

def load_panda_text(folder, prefix: str = "exciting_traj_", dof: int = 7, time_unit: str = "s", **check) -> JointLog:
    """The Panda log layout of Gaz et al. (RA-L 2019), as in ../shared/data/panda-exciting-trajectory:
    four text files <prefix>{time,positions,velocity,torques}.txt, one value a line; time has N
    lines [s], the others N x dof lines in joint order 1..dof (sample by sample): q [rad], qd
    [rad/s] and the measured joint torques [N m] (used as tau). Joint names panda_joint1..dof."""
    folder = Path(folder)
    raw, lengths = {}, {}
    for key, stem in PANDA_FILES.items():
        f = folder / f"{prefix}{stem}.txt"
        if not f.is_file():
            raise FileNotFoundError(f"{folder}: missing {f.name} (the Panda layout needs "
                                    + ", ".join(f"{prefix}{s}.txt" for s in PANDA_FILES.values()) + ")")
        try:
            v = np.loadtxt(f, ndmin=1)
        except ValueError as e:
            raise ValueError(f"{f}: {e}") from None
        if v.ndim != 1:
            raise ValueError(f"{f}: expected one value a line, got {v.shape[1]} per line")
        raw[key], lengths[key] = v, len(v)
    N = lengths["t"]
    for key in RIGID:
        if lengths[key] != dof * N:
            raise ValueError(f"{folder / (prefix + PANDA_FILES[key] + '.txt')}: {lengths[key]} lines, expected "
                             f"{dof} x {N} = {dof * N} ({dof} values per time stamp of {prefix}time.txt)")
        raw[key] = raw[key].reshape(N, dof)
    labels = {k: [f"{prefix}{PANDA_FILES[k]}.txt joint {j + 1}" for j in range(dof)] for k in RIGID}
    return check_log(raw, source=str(folder), labels=labels, names=[f"panda_joint{j + 1}" for j in range(dof)],
                     fmt="panda-text", row_label=lambda k: f"sample {k + 1} (line {k + 1} of {prefix}time.txt)",
                     time_unit=time_unit, **check)


# ---- ROS bags ----------------------------------------------------------------------------------

def _rosbags():
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as e:
        raise MissingExtra(f"reading ROS bags and MCAP needs the rosbags package: {ROSBAGS_HINT} "
                           f"(import failed: {e})") from None
    return AnyReader, Stores, get_typestore


def load_rosbag(path, topic: str | None = None, time_source: str = "header", **check) -> JointLog:
    """sensor_msgs/JointState messages of a ROS 1 bag (.bag), a ROS 2 bag (folder, or its .db3 /
    .mcap file) or an MCAP file: position, velocity, effort -> q, qd, tau; names from the first
    message (later messages may list the joints in another order). topic: the JointState topic
    (needed when there are several). time_source: "header" (header.stamp) or "receive" (the
    bag's record time). t counts from the first message; t_origin holds its absolute time [s]."""
    if time_source not in ("header", "receive"):
        raise ValueError(f"time_source: expected 'header' or 'receive', got {time_source!r}")
    AnyReader, Stores, get_typestore = _rosbags()
    path = Path(path)
    if path.suffix == ".db3":
        path = path.parent  # a ROS 2 sqlite bag is read through its folder
    src = str(path)
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except FileNotFoundError:
        raise
    except Exception as e:  # noqa: BLE001 - rosbags raises its own error types per format
        raise ValueError(f"{src}: not a readable ROS bag / MCAP file ({type(e).__name__}: {e})") from None
    try:
        states = [c for c in reader.connections if c.msgtype == JOINT_STATE]
        topics = sorted({c.topic for c in states})
        if topic is None:
            if len(topics) != 1:
                found = ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections) or "none"
                raise ValueError(f"{src}: {'no' if not topics else 'several'} {JOINT_STATE} topic(s)"
                                 f"{': ' + ', '.join(topics) + ' (choose one with topic= / --topic)' if topics else ''}; "
                                 f"topics in the bag: {found}")
            topic = topics[0]
        conns = [c for c in states if c.topic == topic]
        if not conns:
            raise ValueError(f"{src}: no {JOINT_STATE} messages on topic {topic!r}; JointState topics: "
                             f"{', '.join(topics) or 'none'}")
        total = sum(c.msgcount for c in conns)
        if total == 0:
            raise ValueError(f"{src}: the log is empty (topic {topic} has no messages)")
        progress = Progress(f"reading {topic}")
        names, stamps, recv, rows = None, [], [], {"position": [], "velocity": [], "effort": []}
        for k, (conn, timestamp, data) in enumerate(reader.messages(connections=conns)):
            msg = reader.deserialize(data, conn.msgtype)
            got = list(msg.name)
            if names is None:
                names = got
                if len(set(names)) != len(names) or not names:
                    raise ValueError(f"{src}: message 1 on {topic} has joint names {names}: expected distinct names")
            order = None
            if got != names:
                missing = [n for n in names if n not in got]
                if missing:
                    raise ValueError(f"{src}: message {k + 1} on {topic} lacks joint(s) {missing} "
                                     f"(first message: {names})")
                order = [got.index(n) for n in names]
            for field, store in rows.items():
                v = np.asarray(getattr(msg, field), float)
                if v.size not in (0, len(got)):
                    raise ValueError(f"{src}: message {k + 1} on {topic}: {field} has {v.size} values for "
                                     f"{len(got)} joint names")
                store.append(v if order is None or v.size == 0 else v[order])
            stamps.append(int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec))
            recv.append(int(timestamp))
            progress.update((k + 1) / total)
        progress.done()
    finally:
        reader.close()
    stamps_ns = np.asarray(stamps if time_source == "header" else recv, np.int64)
    if time_source == "header" and not stamps_ns.any():
        _warn(f"{src}: every header.stamp on {topic} is zero; using the bag's record time instead")
        stamps_ns = np.asarray(recv, np.int64)
    raw = {"t": (stamps_ns - stamps_ns[0]) * 1e-9}
    for field, key in (("position", "q"), ("velocity", "qd"), ("effort", "tau")):
        sizes = {v.size for v in rows[field]}
        if sizes == {0}:
            continue
        if 0 in sizes:
            k = next(i for i, v in enumerate(rows[field]) if v.size == 0)
            raise ValueError(f"{src}: message {k + 1} on {topic} has an empty {field} while others carry it")
        raw[key] = np.vstack(rows[field])
    fmt = "ros1-bag" if path.suffix == ".bag" else ("mcap" if path.suffix == ".mcap" else "ros2-bag")
    labels = {key: [f"{field}[{n}]" for n in names] for field, key in
              (("position", "q"), ("velocity", "qd"), ("effort", "tau"))}
    return check_log(raw, source=f"{src} {topic}", labels=labels, names=names, fmt=fmt,
                     row_label=lambda k: f"message {k + 1}", t_origin=float(stamps_ns[0]) * 1e-9, **check)


# ---- by path -----------------------------------------------------------------------------------

def log_format(path) -> str:
    """The format load_log reads `path` as: csv, npz, ros1-bag, ros2-bag, mcap or panda-text."""
    path = Path(path)
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "ros2-bag"
        if any(path.glob(f"*{PANDA_FILES['t']}.txt")):
            return "panda-text"
        raise ValueError(f"{path}: a folder that is neither a ROS 2 bag (metadata.yaml) nor the Panda text layout "
                         f"(*time.txt, *positions.txt, *velocity.txt, *torques.txt)")
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such log file")
    ext = path.suffix.lower()
    known = {".csv": "csv", ".txt": "csv", ".tsv": "csv", ".npz": "npz", ".bag": "ros1-bag", ".db3": "ros2-bag",
             ".mcap": "mcap"}
    if ext not in known:
        raise ValueError(f"{path}: unknown log format {ext or '(no extension)'!r}: expected .csv (.txt, .tsv), .npz, "
                         f".bag (ROS 1), .mcap, .db3 or a ROS 2 bag folder, or a Panda text folder (docs/replay.md)")
    return known[ext]


def load_log(path, *, columns: dict | None = None, time_unit: str = "s", topic: str | None = None,
             time_source: str = "header", **check) -> JointLog:
    """Load a joint log, the format from log_format(path). columns: CSV and NPZ; time_unit: CSV,
    NPZ and the Panda text (bags carry their own stamps); topic / time_source: bags and MCAP;
    check: angle_unit, nan, gap_factor, irregular_tolerance (check_log)."""
    fmt = log_format(path)
    if fmt in ("csv", "npz"):
        if topic is not None:
            raise ValueError(f"topic: only for ROS bags and MCAP, not a {fmt} log")
        return (load_csv if fmt == "csv" else load_npz)(path, columns=columns, time_unit=time_unit, **check)
    if columns:
        raise ValueError(f"columns: only for CSV and NPZ logs, not a {fmt} log")
    if fmt == "panda-text":
        prefix = next(Path(path).glob(f"*{PANDA_FILES['t']}.txt")).name[:-len(PANDA_FILES["t"] + ".txt")]
        return load_panda_text(path, prefix=prefix, time_unit=time_unit, **check)
    if time_unit != "s":
        raise ValueError(f"time_unit: a {fmt} log carries its own time stamps (ns); time_unit={time_unit!r} "
                         f"is only for CSV, NPZ and the Panda text")
    return load_rosbag(path, topic=topic, time_source=time_source, **check)


def save_csv(path, t, columns: dict):
    """Write a CSV in the loader's convention: t, then each (N, n) array as <name>_1..<name>_n
    and each (N,) array as <name>; atomically (safereflex.outputs)."""

    names, cols = ["t"], [np.asarray(t, float)]
    for name, a in columns.items():
        a = np.asarray(a, float)
        if a.ndim == 1:
            names.append(name)
            cols.append(a)
        else:
            names += [f"{name}_{j + 1}" for j in range(a.shape[1])]
            cols += list(a.T)
    with outputs.open_replacing(path, "w") as f:
        np.savetxt(f, np.column_stack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.9g")
