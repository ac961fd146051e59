"""Validated TOML configurations of a simulation (`safereflex simulate CONFIG`).

    cfg = safereflex.config.load_config("examples/configs/lwr3_balloon_strategy3.toml")
    cfg.mode                      # "elastic" or "rigid"
    cfg["thresholds.r_low"]       # every key resolved, defaults filled in (tuples per joint)
    cfg.simulation_config()       # a fresh SimulationConfig (elastic) ...
    cfg.rigid_pipeline_config()   # ... or RigidPipelineConfig (rigid); cfg.contact_specs()
    cfg.to_toml()                 # the effective configuration; load_config() of it gives cfg again

One table, FIELDS, declares every key: its path, type, unit, default, allowed range and meaning.
Validation, defaults and the reference docs/configuration.md (reference_markdown(); regenerate
with `python -m safereflex.config docs/configuration.md`) all come from it.

Validation happens completely before anything runs, in this order: TOML syntax, unknown keys (the
closest known key is suggested), types, the robot (the model is loaded), per-joint lengths (= the
model's dof), ranges, what depends on the model (joint limits, link names, drive parameters),
then the C++ checks of the binding objects (validate()). Every error is a ValueError (ConfigError)
whose message starts with the file name and names the key path, the value and what was expected:

    cfg.toml: thresholds.r_low[3] = -2.0: expected a number > 0 [N m]
    unknown key 'observer.K_l' in cfg.toml; did you mean 'observer.K_I'?

A failing load raises and returns nothing; a successful one returns a new, read-only Config (its
values are tuples in read-only mappings; every binding object it hands out is a fresh copy).

Units as in the rest of the package (SI) except the trajectory, which is in degrees. Paths in
the file (robot.urdf, robot.drive) are relative to the file's folder; output.dir is relative to
the current directory.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import re
import sys
import types
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from . import _core
from . import models as _models

try:  # Python >= 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.9/3.10 with the tomli backport
    import tomli as _toml


INT_LIMIT = 2 ** 31  # integer keys go into C++ int fields


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the file, the key and the value."""


REQUIRED = "required"  # the key must be given
OPTIONAL = "optional"  # may be absent (then off / not used); never filled in
DERIVED = "derived"    # filled in from other keys or the C++ defaults (Field.derived says how)


@dataclasses.dataclass(frozen=True)
class Check:
    """A numeric range: lo < x (or <=) and x < hi (or <=); `text` is how messages say it."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False

    def __call__(self, x) -> bool:
        return ((x > self.lo) if self.lo_open else (x >= self.lo)) and ((x < self.hi) if self.hi_open else (x <= self.hi))

    @property
    def text(self) -> str:
        g = lambda v: f"{v:g}"
        if math.isinf(self.hi):
            return f"{'>' if self.lo_open else '>='} {g(self.lo)}"
        if math.isinf(self.lo):
            return f"{'<' if self.hi_open else '<='} {g(self.hi)}"
        return f"in {'(' if self.lo_open else '['}{g(self.lo)}, {g(self.hi)}{')' if self.hi_open else ']'}"


POSITIVE, NONNEGATIVE = Check(0.0, lo_open=True), Check(0.0)
FRACTION = Check(0.0, 1.0, lo_open=True)   # (0, 1]
UNIT_OPEN = Check(0.0, 1.0, hi_open=True)  # [0, 1)
AT_LEAST_1 = Check(1.0)

# Value types: float, int, bool, str, path (a file, relative to the config's folder), dir (relative
# to the current directory), vec3 (3 numbers), joints (one number for every joint, or a list of dof
# numbers), posture (a list of dof numbers), link (a body index 0 .. dof-1 or a link name), range
# (2 numbers, low <= high).
TYPE_TEXT = {
    "float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
    "path": "a file path (string)", "dir": "a folder path (string)", "vec3": "a list of 3 numbers",
    "joints": "a number or a list with one number per joint", "posture": "a list with one number per joint",
    "link": "a body index (integer, 0-based) or a link name",
    "range": "a list of 2 numbers [low, high]",
}


@dataclasses.dataclass(frozen=True)
class Field:
    path: str                 # "thresholds.r_low"; a contact's keys are "contacts[].radius"
    type: str                 # a key of TYPE_TEXT
    unit: str                 # "" when dimensionless
    default: Any              # a value, REQUIRED, OPTIONAL or DERIVED
    doc: str
    check: Check | None = None
    choices: tuple | None = None
    mode: str | None = None   # "elastic" / "rigid": the key applies to that simulation mode only
    kinds: tuple | None = None  # contacts: the contact kinds the key applies to
    derived: str = ""         # how a DERIVED default is found (for the docs)
    allow_inf: bool = False


E, R = "elastic", "rigid"
KINDS = ("balloon", "human_arm", "push")
SPHERES = ("balloon", "human_arm")
F = Field

FIELDS: tuple[Field, ...] = (
    # ---- robot
    F("robot.builtin", "str", "", OPTIONAL, "a built-in model (safereflex.models.names()); or give robot.urdf",
      choices=tuple(_models.names())),
    F("robot.urdf", "path", "", OPTIONAL, "URDF file of the arm (with robot.base and robot.tip); or give robot.builtin"),
    F("robot.base", "str", "", OPTIONAL, "base link of the chain in the URDF (required with robot.urdf)"),
    F("robot.tip", "str", "", OPTIONAL, "tip link of the chain in the URDF (required with robot.urdf)"),
    F("robot.drive", "path", "", OPTIONAL,
      "drive-parameter TOML (docs/drive-parameters.md): gear, B, K, D and the model's friction; "
      "with robot.builtin it replaces the built-in one"),
    F("robot.gravity", "vec3", "m/s^2", (0.0, 0.0, -9.81), "gravity in the base frame"),
    F("robot.friction.viscous", "joints", "N m s/rad", 0.0,
      "unmodelled viscous friction: the simulated plant has it, the pipeline's model does not", NONNEGATIVE, mode=R),
    F("robot.friction.coulomb", "joints", "N m", 0.0,
      "unmodelled Coulomb friction of the plant: coulomb * tanh(qd / velocity_scale)", NONNEGATIVE, mode=R),
    F("robot.friction.velocity_scale", "joints", "rad/s", 0.01, "tanh smoothing velocity of the unmodelled Coulomb term",
      POSITIVE, mode=R),
    # ---- simulation
    F("simulation.mode", "str", "", DERIVED,
      "elastic: the C++ closed-loop simulator of the elastic-joint arm (ElasticPipeline, simulate_elastic); "
      "rigid: the C++ closed loop of the rigid arm (RigidPipeline against the RK4 RigidPlant, simulate_rigid)", choices=(E, R),
      derived="elastic when the model has drive parameters, else rigid"),
    F("simulation.duration", "float", "s", 2.0, "simulated time", POSITIVE),
    F("simulation.joint_rate_hz", "int", "Hz", 3000, "joint-level rate (the DLR-III: 3 kHz)", POSITIVE, mode=E),
    F("simulation.divider", "int", "", 3, "observer and supervisor every divider-th joint tick", AT_LEAST_1, mode=E),
    F("simulation.rate_hz", "float", "Hz", 1000.0, "control rate of the rigid pipeline (dt = 1 / rate_hz)", POSITIVE,
      mode=R),
    F("simulation.substeps", "int", "", 0,
      "RK4 sub-steps of the plant per period; 0: automatic (elastic: ElasticPlant.substeps_for, rigid: 8)",
      NONNEGATIVE),
    F("simulation.record_every", "int", "", 1, "record every k-th tick in the traces", AT_LEAST_1),
    F("simulation.seed", "int", "", 1, "seed of the sensor noise", NONNEGATIVE),
    # ---- observer
    F("observer.K_I", "joints", "1/s", _core.defaults.RESIDUAL_GAIN, "gains of the residual (r_EJ elastic, r rigid)", POSITIVE),
    F("observer.k_D", "float", "1/s", _core.defaults.ENERGY_GAIN, "gain of the energy signal sigma", POSITIVE, mode=R),
    F("observer.differentiator_window", "int", "", 3, "window of r_EJ's centred differentiator [samples]",
      AT_LEAST_1, mode=E),
    # ---- thresholds
    F("thresholds.r_low", "joints", "N m", DERIVED, "static detection threshold per joint", POSITIVE,
      derived="thresholds.r_low_fraction x tau_max"),
    F("thresholds.r_low_fraction", "float", "", _core.defaults.THRESHOLD_FRACTION, "r_low as a fraction of tau_max when r_low is not given "
      "(the paper: 10 %)", FRACTION),
    F("thresholds.r_norm", "float", "N m", math.inf, "threshold on ||r|| (inf: off)", POSITIVE, allow_inf=True),
    F("thresholds.min_samples", "int", "", 1, "samples in a row over threshold before the flag rises", AT_LEAST_1),
    F("thresholds.release_fraction", "float", "", 0.5, "the flag drops below this fraction of the thresholds", FRACTION),
    F("thresholds.model_uncertainty", "float", "", 0.0, "relative inertial-parameter error eps of the dynamic "
      "threshold", UNIT_OPEN),
    F("thresholds.k_qd", "joints", "N m s/rad", 0.0, "dynamic threshold per |qd| (unmodelled friction)", NONNEGATIVE),
    F("thresholds.k_qdd", "joints", "N m s^2/rad", 0.0, "dynamic threshold per |qdd_d| (unmodelled inertia)",
      NONNEGATIVE),
    # ---- supervisor
    F("supervisor.r_stop", "float", "N m", DERIVED, "||r|| that ends the reflex (below every r_low)", POSITIVE,
      derived="a quarter of the smallest r_low"),
    F("supervisor.qd_stop", "float", "rad/s", 0.01, "every |qd_i| below it counts as stopped", POSITIVE),
    F("supervisor.event_capacity", "int", "", 1024, "size of the event log", AT_LEAST_1),
    # ---- reaction
    F("reaction.strategy", "int", "", 3, "reaction strategy: 0 none, 1 stop, 2 float (torque control with gravity "
      "compensation), 3 reflex K_R r_EJ, 4 admittance (SPEC section 2)", choices=(0, 1, 2, 3, 4), mode=E),
    F("reaction.K_R", "joints", "- (rad/s per N m for strategy 4)", DERIVED, "reflex gains", NONNEGATIVE,
      derived="elastic: 1.4 for strategy 3, 0.05 for 4, else 0 (the paper's); rigid: 1"),
    F("reaction.delay_ticks", "int", "", 0, "high level -> joint level delay [joint ticks] (the paper: 4-6 ms)",
      NONNEGATIVE, mode=E),
    F("reaction.tau_dissipation", "joints", "N m", DERIVED, "braking torque bound in DISSIPATION", POSITIVE, mode=R,
      derived="tau_max"),
    F("reaction.eps_dissipation", "joints", "rad/s", 0.05, "linear zone of the braking law", POSITIVE, mode=R),
    F("reaction.D_reflex", "joints", "N m s/rad", DERIVED, "damping added to the reflex (18); 0: the paper's law, which "
      "lets a light joint whip while the arm yields (docs/detection-and-reaction.md)", NONNEGATIVE, mode=R,
      derived="control.K_D (the damped reflex)"),
    # ---- input checks (supervisor/input_monitor.hpp, docs/faults.md)
    F("input.max_sample_gap", "int", "", 1, "sequence advance one tick may span (elastic: must be 1)", AT_LEAST_1),
    F("input.max_speed_factor", "float", "", 10.0, "encoder jump: a step that neither the measured velocity nor this "
      "factor times qd_max explains (inf: off)", AT_LEAST_1, allow_inf=True),
    F("input.max_torque_factor", "float", "", 2.0, "measured joint torque beyond this factor times tau_max (inf: off)",
      AT_LEAST_1, allow_inf=True),
    F("input.max_deadline_misses", "int", "", 3, "overruns in a row that send the arm to FAULT (0: never)", NONNEGATIVE),
    # ---- control
    F("control.tau_rate_max", "joints", "N m/s", math.inf, "torque-rate limit of every command (inf: none)", POSITIVE,
      allow_inf=True),
    F("control.K_P", "joints", "N m/rad", DERIVED, "PD stiffness of (17)", NONNEGATIVE, mode=R,
      derived="RigidPipelineConfig.defaults: joint inertia at mid-range, 30 rad/s"),
    F("control.K_D", "joints", "N m s/rad", DERIVED, "PD damping of (17)", NONNEGATIVE, mode=R,
      derived="RigidPipelineConfig.defaults (critically damped)"),
    F("control.K_P_hold", "joints", "N m/rad", DERIVED, "hold stiffness in STOPPED", NONNEGATIVE, mode=R,
      derived="control.K_P defaults"),
    F("control.K_D_hold", "joints", "N m s/rad", DERIVED, "hold damping in STOPPED", NONNEGATIVE, mode=R,
      derived="control.K_D defaults"),
    F("control.D_fault", "joints", "N m s/rad", DERIVED, "damping in FAULT", NONNEGATIVE, mode=R,
      derived="RigidPipelineConfig.defaults"),
    F("control.B_theta", "joints", "kg m^2", DERIVED, "desired motor inertia of (23)-(24), 0 < B_theta < B",
      POSITIVE, mode=E, derived="ElasticGains.defaults (5 Hz bandwidth)"),
    F("control.D_s", "joints", "N m s/rad", DERIVED, "torque damping", NONNEGATIVE, mode=E,
      derived="ElasticGains.defaults"),
    F("control.K_theta", "joints", "N m/rad", DERIVED, "motor-side stiffness", NONNEGATIVE, mode=E,
      derived="ElasticGains.defaults"),
    F("control.D_theta", "joints", "N m s/rad", DERIVED, "motor-side damping", NONNEGATIVE, mode=E,
      derived="ElasticGains.defaults"),
    # ---- trajectory
    F("trajectory.kind", "str", "", "trapezoid", "a synchronised trapezoidal velocity profile from start_deg to "
      "end_deg (a straight line in joint space)", choices=("trapezoid",)),
    F("trajectory.start_deg", "posture", "deg", REQUIRED, "start posture, within the joint limits"),
    F("trajectory.end_deg", "posture", "deg", DERIVED, "end posture, within the joint limits",
      derived="trajectory.start_deg (hold still)"),
    F("trajectory.speed_deg_s", "float", "deg/s", 10.0, "cruise speed of the joint with the longest path", POSITIVE),
    F("trajectory.move_time", "float", "s", OPTIONAL, "instead of speed_deg_s: the time from start to end (the "
      "effective configuration has the speed)", POSITIVE),
    F("trajectory.acceleration_deg_s2", "float", "deg/s^2", math.degrees(10.0), "acceleration (10 rad/s^2)", POSITIVE),
    F("trajectory.t_start", "float", "s", 0.1, "when the motion begins", NONNEGATIVE),
    F("trajectory.reference", "str", "", "motor", "what the profile drives: the motor reference theta_d (the paper's "
      "balloon experiment) or the link trajectory (with flexible-joint feedforward)", choices=("motor", "link"), mode=E),
    # ---- sensors
    F("sensors.encoder_counts", "float", "", 0.0, "motor encoder counts per revolution (0: ideal)", NONNEGATIVE, mode=E),
    F("sensors.torque_noise", "joints", "N m", 0.0, "standard deviation of the joint torque sensor noise",
      NONNEGATIVE, mode=E),
    F("sensors.torque_bias", "joints", "N m", 0.0, "joint torque sensor bias", mode=E),
    F("sensors.delay_ticks", "int", "", 0, "measurement delay [joint ticks]", NONNEGATIVE, mode=E),
    F("sensors.saturate", "bool", "", True, "clamp the applied motor torque to +-tau_max", mode=E),
    F("sensors.position_noise", "joints", "rad", 0.0, "standard deviation of the measured q", NONNEGATIVE, mode=R),
    F("sensors.velocity_noise", "joints", "rad/s", 0.0, "standard deviation of the measured qd", NONNEGATIVE, mode=R),
    # ---- contacts ([[contacts]], any number)
    F("contacts[].kind", "str", "", REQUIRED, "balloon: a sphere fixed in space; human_arm: a sphere on a spring-damper "
      "anchor; push: a scripted world force", choices=KINDS),
    F("contacts[].label", "str", "", DERIVED, "name in traces and the summary", derived="the kind"),
    F("contacts[].body", "link", "", REQUIRED, "the probe's body: index (0-based, the body moved by joint body+1) "
      "or link name"),
    F("contacts[].point", "vec3", "m", (0.0, 0.0, 0.0), "probe centre in the body frame"),
    F("contacts[].probe_radius", "float", "m", DERIVED, "radius of the probe sphere", NONNEGATIVE, kinds=SPHERES,
      derived="0.05"),
    F("contacts[].centre", "vec3", "m", DERIVED, "obstacle centre (balloon) / rest position (human arm), world frame",
      kinds=SPHERES, derived="from contacts[].path_fraction"),
    F("contacts[].path_fraction", "float", "", OPTIONAL, "instead of centre: put the obstacle straight ahead of the "
      "probe where it is at this fraction of the trajectory, just touching (the effective configuration has the "
      "centre)", Check(0.0, 1.0), kinds=SPHERES),
    F("contacts[].radius", "float", "m", DERIVED, "obstacle sphere radius", POSITIVE, kinds=SPHERES,
      derived="balloon 0.15, human_arm 0.04"),
    F("contacts[].stiffness", "float", "N/m^p", DERIVED, "Hunt-Crossley k", POSITIVE, kinds=SPHERES,
      derived="balloon 1e4, human_arm 4e4"),
    F("contacts[].exponent", "float", "", DERIVED, "Hunt-Crossley p", AT_LEAST_1, kinds=SPHERES,
      derived="balloon 1.5, human_arm 1"),
    F("contacts[].damping", "float", "s/m", DERIVED, "Hunt-Crossley c", NONNEGATIVE, kinds=SPHERES,
      derived="balloon 0.5, human_arm 0.2"),
    F("contacts[].mass", "float", "kg", DERIVED, "human arm mass", POSITIVE, kinds=("human_arm",), derived="2"),
    F("contacts[].anchor_stiffness", "float", "N/m", DERIVED, "human arm anchor spring", NONNEGATIVE,
      kinds=("human_arm",), derived="300"),
    F("contacts[].anchor_damping", "float", "N s/m", DERIVED, "human arm anchor damper", NONNEGATIVE,
      kinds=("human_arm",), derived="30"),
    F("contacts[].force", "vec3", "N", REQUIRED, "push force, world frame", kinds=("push",)),
    F("contacts[].t0", "float", "s", REQUIRED, "push start", NONNEGATIVE, kinds=("push",)),
    F("contacts[].t1", "float", "s", REQUIRED, "push end (> t0)", NONNEGATIVE, kinds=("push",)),
    F("contacts[].ramp", "float", "s", DERIVED, "raised-cosine ramp at both ends, <= (t1 - t0) / 2", NONNEGATIVE,
      kinds=("push",), derived="0.05"),
    # ---- output
    F("output.dir", "dir", "", DERIVED, "output folder (the command line's --out overrides it)",
      derived="results/simulate/<config file name without .toml>"),
    F("output.traces", "bool", "", True, "write the traces (traces.npz)"),
    F("output.plot", "bool", "", True, "write the figure (simulation.png; safereflex tune: tuning.png; needs "
      "matplotlib)"),
    # ---- tune (safereflex tune CONFIG, docs/tuning.md; safereflex simulate ignores the table)
    F("tune.runs", "int", "", 100, "Monte Carlo runs; each is one free motion and one with the [[contacts]]",
      AT_LEAST_1),
    F("tune.seed", "int", "", 1, "base seed: run i draws everything from (seed, i), whatever the number of "
      "workers", NONNEGATIVE),
    F("tune.workers", "int", "", 0, "worker processes (0: os.cpu_count()); the results do not depend on it",
      NONNEGATIVE),
    F("tune.target_false_alarm_rate", "float", "", 0.05, "per joint: the accepted fraction of free motions with a "
      "false alarm on that joint", Check(0.0, 1.0, lo_open=True, hi_open=True)),
    F("tune.confidence", "float", "", 0.95, "one-sided confidence of the false-alarm bound (Clopper-Pearson "
      "upper limit) that must meet the target", Check(0.0, 1.0, lo_open=True, hi_open=True)),
    F("tune.mass_error_percent", "float", "%", 0.0, "model error: the plant's link i has mass and inertia x (1 + "
      "u_i e / 100), u_i uniform in [-1, 1] per link and run; the pipeline keeps the nominal model (rigid mode "
      "only)", Check(0.0, 100.0, hi_open=True)),
    F("tune.payload_kg", "float", "kg", 0.0, "model error: an unmodelled payload at the tip, mass uniform in "
      "[0, payload_kg] per run (a sphere of radius 0.05 m; rigid mode only)", NONNEGATIVE),
    F("tune.payload_offset", "vec3", "m", (0.0, 0.0, 0.0), "payload centre in the tip link's frame"),
    F("tune.noise_scale", "range", "", (1.0, 1.0), "the sensors' noise standard deviations (rigid: position_noise "
      "and velocity_noise; elastic: torque_noise) times a factor uniform in [low, high] per run", NONNEGATIVE),
    F("tune.speed_deg_s", "range", "deg/s", DERIVED, "cruise speed uniform in [low, high] per run", POSITIVE,
      derived="trajectory.speed_deg_s at both ends"),
    F("tune.trajectory_offset_deg", "joints", "deg", 0.0, "start and end postures shifted together by u_j x "
      "offset_j, u_j uniform in [-1, 1] per joint and run; both must stay within the joint limits",
      NONNEGATIVE),
    F("tune.grid_points", "int", "", 60, "thresholds per joint on the curves (the recommendation itself is "
      "exact, not read off the grid)", Check(2.0)),
)
del F

BY_PATH: dict[str, Field] = {f.path: f for f in FIELDS}
CONTACT_PREFIX = "contacts[]."
SECTIONS = ("robot", "simulation", "observer", "thresholds", "supervisor", "input", "reaction", "control", "trajectory",
            "sensors", "contacts", "output", "tune")
# Tables that hold keys (a dotted prefix of some field), and every known name for suggestions.
TABLES = sorted({f.path.rsplit(".", 1)[0] for f in FIELDS} | {"robot.friction"})
KNOWN = sorted(set(BY_PATH) | set(TABLES))


# ---- the result --------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class Config:
    """A validated configuration: every key resolved, defaults filled in. Read-only; the methods
    return fresh binding objects. cfg[key] is a value (tuples for per-joint and vector keys)."""

    source: str                              # the file as it was named
    values: Mapping[str, Any]                # "section.key" -> value (no contacts)
    contacts: tuple[Mapping[str, Any], ...]  # one mapping per [[contacts]] table, keys without prefix
    model: Any                               # the RobotModel (immutable)

    def __getitem__(self, key):
        return self.values[key]

    @property
    def mode(self) -> str:
        return self.values["simulation.mode"]

    def same_as(self, other: "Config") -> bool:
        """Same resolved values and contacts (the source file may differ)."""
        return dict(self.values) == dict(other.values) and [dict(c) for c in self.contacts] == [
            dict(c) for c in other.contacts]

    def with_values(self, changes: Mapping[str, Any], contacts=None) -> "Config":
        """A copy with some resolved values (and, if given, the contacts) replaced, NOT validated
        again: for programs that vary a validated configuration (safereflex tune)."""
        values = dict(self.values)
        for key, value in changes.items():
            if key not in values:
                raise KeyError(f"with_values: {key!r} is not a key of this configuration")
            values[key] = value
        frozen = self.contacts if contacts is None else tuple(types.MappingProxyType(dict(c)) for c in contacts)
        return dataclasses.replace(self, values=types.MappingProxyType(values), contacts=frozen)

    def with_output_dir(self, path) -> "Config":
        """A copy with output.dir replaced (the command line's --out)."""
        values = dict(self.values)
        values["output.dir"] = str(Path(path).resolve())
        return dataclasses.replace(self, values=types.MappingProxyType(values))

    # fresh binding objects
    def simulation_config(self):
        """A new SimulationConfig (elastic mode)."""
        _require_mode(self, E)
        return _elastic_config(self.model, self.values, self.contact_specs())

    def rigid_pipeline_config(self):
        """A new RigidPipelineConfig (rigid mode)."""
        _require_mode(self, R)
        return _rigid_config(self.model, self.values)

    def rigid_simulation_config(self):
        """A new RigidSimulationConfig (rigid mode), for safereflex.simulate_rigid."""
        _require_mode(self, R)
        return _rigid_simulation_config(self.model, self.values, self.contact_specs())

    def contact_specs(self) -> list:
        """New ContactSpec objects, one per [[contacts]] table."""
        return [_contact_spec(self.model, c) for c in self.contacts]

    def trajectory(self):
        """(start [rad], end [rad], cruise speed [rad/s], acceleration [rad/s^2], t_start [s])."""
        v = self.values
        return (np.radians(v["trajectory.start_deg"]), np.radians(v["trajectory.end_deg"]),
                math.radians(v["trajectory.speed_deg_s"]), math.radians(v["trajectory.acceleration_deg_s2"]),
                v["trajectory.t_start"])

    def effective(self) -> dict:
        """The effective configuration as nested plain data (sections, then contacts)."""
        out: dict = {}
        for path, value in self.values.items():
            node = out
            *tables, key = path.split(".")
            for t in tables:
                node = node.setdefault(t, {})
            node[key] = list(value) if isinstance(value, tuple) else value
        if self.contacts:
            out["contacts"] = [{k: list(v) if isinstance(v, tuple) else v for k, v in c.items()} for c in self.contacts]
        return out

    def to_toml(self) -> str:
        head = (f"# Effective configuration of {self.source}: every key with its value, defaults filled in.\n"
                f"# Generated by safereflex {_version()}; `safereflex simulate` reads it back unchanged.\n")
        return head + dumps_toml(self.effective())


def _require_mode(cfg, mode):
    if cfg.mode != mode:
        raise ValueError(f"{cfg.source}: simulation.mode is '{cfg.mode}', not '{mode}'")


def _version():
    from . import __version__

    return __version__


# ---- loading -----------------------------------------------------------------------------------

def load_config(path) -> Config:
    """Read, validate and resolve a configuration file; raises ConfigError (a ValueError) or
    FileNotFoundError naming the file, before anything is built or run."""
    source = str(path)
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{source}: configuration file not found")
    if p.is_dir():
        raise IsADirectoryError(f"{source}: is a folder, expected a TOML configuration file")
    try:
        raw = _toml.loads(p.read_text(encoding="utf-8"))
    except _toml.TOMLDecodeError as e:
        raise ConfigError(f"{source}: TOML error: {e}") from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"{source}: not a UTF-8 text file ({e})") from None
    return _Loader(source, p.resolve().parent).load(raw)


def loads_config(text: str, source: str = "<string>", base_dir=".") -> Config:
    """Same as load_config for TOML text; relative paths are taken from base_dir."""
    try:
        raw = _toml.loads(text)
    except _toml.TOMLDecodeError as e:
        raise ConfigError(f"{source}: TOML error: {e}") from None
    return _Loader(source, Path(base_dir).resolve()).load(raw)


def _show(v) -> str:
    """A value as it would be written in TOML (for messages)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, (list, tuple)):
        s = "[" + ", ".join(_show(x) for x in v) + "]"
        return s if len(s) <= 60 else s[:57] + "...]"
    return str(v)


class _Loader:
    def __init__(self, source: str, base_dir: Path):
        self.source, self.base_dir = source, base_dir
        self.model = None

    def error(self, path, value, expected) -> ConfigError:
        return ConfigError(f"{self.source}: {path} = {_show(value)}: expected {expected}")

    # -- 1. structure: split the parsed TOML into given values, refusing unknown keys
    def walk(self, raw: dict):
        given: dict[str, Any] = {}
        contacts: list[dict[str, Any]] = []
        for key, value in raw.items():
            if key == "contacts":
                if not (isinstance(value, list) and all(isinstance(c, dict) for c in value)):
                    raise self.error("contacts", value, "an array of tables ([[contacts]] sections)")
                for i, table in enumerate(value):
                    contacts.append(self._walk_table(table, "contacts[]", f"contacts[{i}]", {}))
            elif key in SECTIONS:
                if not isinstance(value, dict):
                    raise self.error(key, value, f"a table ([{key}] section)")
                self._walk_table(value, key, key, given)
            else:
                raise self.unknown(key, key)
        return given, contacts

    def _walk_table(self, table, schema_prefix, shown_prefix, into):
        for key, value in table.items():
            schema_path, shown = f"{schema_prefix}.{key}", f"{shown_prefix}.{key}"
            if schema_path in BY_PATH:  # a table given for a value is refused by convert(), with the model known
                into[schema_path if schema_prefix != "contacts[]" else key] = value
            elif schema_path in TABLES and schema_prefix != "contacts[]":
                if not isinstance(value, dict):
                    raise self.error(shown, value, f"a table ([{shown}] section)")
                self._walk_table(value, schema_path, shown, into)
            else:
                raise self.unknown(schema_path, shown)
        return into

    def unknown(self, schema_path, shown) -> ConfigError:
        """Unknown key: suggest the closest key of the same table, else the same name in another
        table (a key in the wrong section), else list the table's keys."""
        msg = f"unknown key '{shown}' in {self.source}"
        prefix, last = schema_path.rsplit(".", 1) if "." in schema_path else ("", schema_path)
        siblings = [k.rsplit(".", 1)[-1] for k in KNOWN if "." in k and k.rsplit(".", 1)[0] == prefix] if prefix \
            else list(SECTIONS)
        close = [f"{prefix}.{m}" if prefix else m for m in difflib.get_close_matches(last, siblings, n=1, cutoff=0.6)]
        if not close:
            close = [k for k in KNOWN if k.rsplit(".", 1)[-1] == last] or [
                k for m in difflib.get_close_matches(last, [k.rsplit(".", 1)[-1] for k in KNOWN], n=1, cutoff=0.85)
                for k in KNOWN if k.rsplit(".", 1)[-1] == m]
        if close:
            suggestion = "[[contacts]]" if close[0] == "contacts[]" else close[0]
            if shown.startswith("contacts[") and suggestion.startswith(CONTACT_PREFIX):
                suggestion = shown.split("]", 1)[0] + "]." + suggestion[len(CONTACT_PREFIX):]
            return ConfigError(f"{msg}; did you mean '{suggestion}'?")
        where = f"[{prefix.replace('contacts[]', '[contacts]')}]" if prefix else "the top level"
        return ConfigError(f"{msg}; known keys in {where}: {', '.join(siblings)}")

    # -- 2. values
    def convert(self, field: Field, value, shown: str):
        """The given value checked and converted (tuples for lists); raises ConfigError."""
        t = field.type
        if t in ("float", "int"):
            return self._number(field, value, shown)
        if t == "bool":
            if not isinstance(value, bool):
                raise self.error(shown, value, "true or false")
            return value
        if t in ("str", "path", "dir"):
            if not isinstance(value, str) or (t != "str" and not value):
                raise self.error(shown, value, TYPE_TEXT[t])
            if field.choices and value not in field.choices:
                raise self.error(shown, value, "one of " + ", ".join(repr(c) for c in field.choices))
            if t == "path":
                resolved = (self.base_dir / value).resolve()
                if not resolved.is_file():
                    raise ConfigError(f"{self.source}: {shown} = {value!r}: file not found (looked for {resolved})")
                return str(resolved)
            if t == "dir":
                return str(Path(value).resolve())
            return value
        if t == "vec3":
            return self._list(field, value, shown, 3, "a list of 3 numbers")
        if t == "range":
            lo, hi = self._list(field, value, shown, 2, _expected(field))
            if lo > hi:
                raise self.error(shown, value, _expected(field) + " with low <= high")
            return lo, hi
        if t in ("joints", "posture"):
            n = self.model.dof
            what = f"a list of {n} numbers (one per joint of '{self.model.name}')"
            if t == "joints":
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    return (self._number(field, value, shown),) * n
                what = "a number or " + what
            return self._list(field, value, shown, n, what)
        if t == "link":
            n = self.model.dof
            if isinstance(value, int) and not isinstance(value, bool):
                if not 0 <= value < n:
                    raise self.error(shown, value, f"a body index 0 .. {n - 1} (0-based) or a link name of "
                                                   f"'{self.model.name}' ({', '.join(self.model.link_names)})")
                return value
            if isinstance(value, str):
                if value not in self.model.link_names:
                    close = difflib.get_close_matches(value, self.model.link_names, n=1)
                    hint = f"; did you mean {close[0]!r}?" if close else ""
                    raise self.error(shown, value, "a link moved by a joint of "
                                                   f"'{self.model.name}': {', '.join(self.model.link_names)}{hint}")
                return self.model.link_names.index(value)
            raise self.error(shown, value, TYPE_TEXT["link"])
        raise AssertionError(t)  # pragma: no cover

    def _number(self, field, value, shown):
        integer = field.type == "int"
        ok = isinstance(value, int) if integer else isinstance(value, (int, float))
        if isinstance(value, bool) or not ok:
            raise self.error(shown, value, _expected(field, self.model, scalar=True))
        x = int(value) if integer else float(value)
        if integer and not -INT_LIMIT < x < INT_LIMIT:  # what the C++ fields (int) hold
            raise self.error(shown, value, f"an integer of magnitude below 2^31 ({_expected(field, self.model, scalar=True)})")
        if math.isnan(x) or (math.isinf(x) and not field.allow_inf):
            raise self.error(shown, value, _expected(field, self.model, scalar=True))
        if field.choices and x not in field.choices:
            raise self.error(shown, value, "one of " + ", ".join(str(c) for c in field.choices))
        if field.check and not (math.isinf(x) and field.allow_inf and x > 0) and not field.check(x):
            raise self.error(shown, value, _expected(field, self.model, scalar=True))
        return x

    def _list(self, field, value, shown, n, what):
        if not isinstance(value, list):
            raise self.error(shown, value, what)
        if len(value) != n:
            raise ConfigError(f"{self.source}: {shown} = {_show(value)}: expected {what}, got {len(value)} values")
        return tuple(self._number(dataclasses.replace(field, type="float"), x, f"{shown}[{i}]")
                     for i, x in enumerate(value))

    # -- 3. the whole file
    def load(self, raw: dict) -> Config:
        given, raw_contacts = self.walk(raw)
        self.given_speed = "trajectory.speed_deg_s" in given
        self.model = self.load_model(given)
        values: dict[str, Any] = {}
        for key in ("robot.builtin", "robot.urdf", "robot.base", "robot.tip", "robot.drive", "robot.gravity"):
            if key in given:
                values[key] = self.convert(BY_PATH[key], given[key], key)
        values["robot.gravity"] = values.get("robot.gravity", BY_PATH["robot.gravity"].default)
        mode = self.convert(BY_PATH["simulation.mode"], given["simulation.mode"], "simulation.mode") \
            if "simulation.mode" in given else (E if self.model.has_drive else R)
        if mode == E and not self.model.has_drive:
            raise ConfigError(f"{self.source}: simulation.mode = 'elastic': model '{self.model.name}' has no drive "
                              "parameters (B, K, D); give robot.drive (docs/drive-parameters.md) or use mode 'rigid'")
        values["simulation.mode"] = mode
        for f in FIELDS:
            if f.path in values or f.path.startswith(CONTACT_PREFIX):
                continue
            if f.mode not in (None, mode):
                if f.path in given:
                    raise ConfigError(f"{self.source}: {f.path} applies to simulation.mode = '{f.mode}' only "
                                      f"(this configuration is '{mode}')")
                continue
            if f.path in given:
                values[f.path] = self.convert(f, given[f.path], f.path)
            elif f.default is REQUIRED:
                raise ConfigError(f"{self.source}: missing key '{f.path}' ({_expected(f, self.model)})")
            elif f.default not in (OPTIONAL, DERIVED):
                d = f.default
                values[f.path] = (d,) * self.model.dof if f.type == "joints" else d
        try:
            self.fill_derived(values)
        except ConfigError:
            raise
        except ValueError as e:
            raise ConfigError(f"{self.source}: {e}") from None
        self.check_model(values)
        contacts = [self.contact(i, c, values) for i, c in enumerate(raw_contacts)]
        # build the binding objects once: the C++ defaults fill what is still derived, then the
        # C++ checks run on exactly what a simulation will get
        specs = [_contact_spec(self.model, c) for c in contacts]
        for i, (c, s) in enumerate(zip(contacts, specs)):
            for key in ("label", "probe_radius", "radius", "stiffness", "exponent", "damping", "mass",
                        "anchor_stiffness", "anchor_damping", "ramp"):
                if key not in c and _applies(BY_PATH[CONTACT_PREFIX + key], c["kind"]):
                    c[key] = getattr(s, key)
        try:
            if mode == E:
                obj = _elastic_config(self.model, values, specs)
                _read_back_elastic(obj, values)
                obj.validate(self.model)
                _core.ElasticPipeline(self.model, obj.pipeline)  # the constructor's checks too (r_stop ...)
            else:
                obj = _rigid_simulation_config(self.model, values, specs)
                _read_back_rigid(obj.pipeline, values)
                obj.validate(self.model)
                _core.RigidPipeline(self.model, obj.pipeline)
        except ValueError as e:
            raise ConfigError(f"{self.source}: {_cpp_hint(str(e))}") from None
        ordered = {f.path: values[f.path] for f in FIELDS if f.path in values}
        frozen = tuple(types.MappingProxyType({k: c[k] for k in _contact_order(c)}) for c in contacts)
        return Config(self.source, types.MappingProxyType(ordered), frozen, self.model)

    def load_model(self, given):
        builtin, urdf = given.get("robot.builtin"), given.get("robot.urdf")
        if builtin is None and urdf is None:
            raise ConfigError(f"{self.source}: missing key 'robot.builtin' or 'robot.urdf' (the arm: a built-in name, "
                              f"one of {', '.join(_models.names())}, or a URDF file with robot.base and robot.tip)")
        if builtin is not None and urdf is not None:
            raise ConfigError(f"{self.source}: robot.builtin and robot.urdf are both given; expected one of them")
        for key in ("robot.builtin", "robot.urdf", "robot.base", "robot.tip", "robot.drive", "robot.gravity"):
            if key in given:
                self.convert(BY_PATH[key], given[key], key)
        if builtin is None:
            for key in ("robot.base", "robot.tip"):
                if key not in given:
                    raise ConfigError(f"{self.source}: missing key '{key}' (robot.urdf needs robot.base and robot.tip)")
        elif "robot.base" in given or "robot.tip" in given:
            raise ConfigError(f"{self.source}: robot.base and robot.tip go with robot.urdf, not robot.builtin")
        drive = self.convert(BY_PATH["robot.drive"], given["robot.drive"], "robot.drive") if "robot.drive" in given else None
        gravity = self.convert(BY_PATH["robot.gravity"], given["robot.gravity"], "robot.gravity") \
            if "robot.gravity" in given else BY_PATH["robot.gravity"].default
        try:
            if builtin is not None:
                model = _models.builtin(builtin)
                if drive is not None:
                    model = model.with_drive_file(drive)
                if tuple(model.gravity) != tuple(gravity):
                    model = model.with_gravity(np.array(gravity))
            else:
                model = _core.RobotModel.from_urdf(self.convert(BY_PATH["robot.urdf"], urdf, "robot.urdf"),
                                                   base_link=given["robot.base"], tip_link=given["robot.tip"],
                                                   gravity=np.array(gravity), drive_file=drive)
        except ConfigError:
            raise
        except ValueError as e:
            raise ConfigError(f"{self.source}: robot: {e}") from None
        return model

    def fill_derived(self, v):
        m = self.model
        if "trajectory.end_deg" not in v:
            v["trajectory.end_deg"] = v["trajectory.start_deg"]
        if "trajectory.move_time" in v:
            v["trajectory.speed_deg_s"] = self.speed_for(v.pop("trajectory.move_time"), v)
        if "tune.speed_deg_s" not in v:
            v["tune.speed_deg_s"] = (v["trajectory.speed_deg_s"],) * 2
        if "thresholds.r_low" not in v:
            v["thresholds.r_low"] = _tuple(_core.DetectionConfig.from_torque_limits(m, v["thresholds.r_low_fraction"]).r_low)
        if "supervisor.r_stop" not in v:
            v["supervisor.r_stop"] = _core.defaults.r_stop(np.asarray(v["thresholds.r_low"], float))
        if "output.dir" not in v:
            stem = Path(self.source).name.removesuffix(".toml") or "simulation"
            v["output.dir"] = str(Path("results", "simulate", stem).resolve())

    def speed_for(self, T, v):
        """The cruise speed [deg/s] that makes the trapezoid last T: L/v + v/a = T."""
        if self.given_speed:
            raise ConfigError(f"{self.source}: trajectory.speed_deg_s and trajectory.move_time are both given; "
                              "expected one of them")
        L = max(abs(b - a) for a, b in zip(v["trajectory.start_deg"], v["trajectory.end_deg"]))
        a = v["trajectory.acceleration_deg_s2"]
        if L == 0.0:
            raise self.error("trajectory.move_time", T, "no move_time: the trajectory does not move (end_deg = start_deg)")
        if a * T * T < 4.0 * L:
            raise self.error("trajectory.move_time", T, f"a number >= {2.0 * math.sqrt(L / a):.6g} [s] (the fastest "
                                                        f"profile over {L:g} deg at {a:g} deg/s^2)")
        return 0.5 * (a * T - math.sqrt(a * a * T * T - 4.0 * a * L))

    def check_model(self, v):
        m = self.model
        below = min(min(v["thresholds.r_low"]), v["thresholds.r_norm"])
        if not v["supervisor.r_stop"] < below:
            raise self.error("supervisor.r_stop", v["supervisor.r_stop"], f"a number below every detection threshold "
                             f"(the smallest of thresholds.r_low and thresholds.r_norm: {below:g}) [N m]")
        for key in ("trajectory.start_deg", "trajectory.end_deg"):
            for i, x in enumerate(v[key]):
                lo, hi = math.degrees(m.q_min[i]), math.degrees(m.q_max[i])
                if not lo <= x <= hi:
                    raise self.error(f"{key}[{i}]", x, f"within the limits of joint '{m.joint_names[i]}', "
                                                       f"[{lo:g}, {hi:g}] deg")
        for i, off in enumerate(v["tune.trajectory_offset_deg"]):
            lo, hi = math.degrees(m.q_min[i]), math.degrees(m.q_max[i])
            a, b = sorted((v["trajectory.start_deg"][i], v["trajectory.end_deg"][i]))
            room = min(a - lo, hi - b)
            if off > room:
                raise self.error(f"tune.trajectory_offset_deg[{i}]", off, f"a number <= {room:g} [deg] (the "
                                 f"trajectory of joint '{m.joint_names[i]}' spans [{a:g}, {b:g}] deg within its "
                                 f"limits [{lo:g}, {hi:g}] deg)")

    def contact(self, i, raw: dict, values) -> dict:
        where = f"contacts[{i}]"
        if "kind" not in raw:
            raise ConfigError(f"{self.source}: missing key '{where}.kind' (one of {', '.join(map(repr, KINDS))})")
        kind = self.convert(BY_PATH["contacts[].kind"], raw["kind"], f"{where}.kind")
        c = {"kind": kind}
        for key, value in raw.items():
            f = BY_PATH[CONTACT_PREFIX + key]
            if not _applies(f, kind):
                raise ConfigError(f"{self.source}: {where}.{key} does not apply to kind {kind!r} "
                                  f"(only to {', '.join(map(repr, f.kinds))})")
            c[key] = self.convert(f, value, f"{where}.{key}")
        for f in FIELDS:
            key = f.path[len(CONTACT_PREFIX):]
            if not f.path.startswith(CONTACT_PREFIX) or key in c or not _applies(f, kind):
                continue
            if f.default is REQUIRED:
                raise ConfigError(f"{self.source}: missing key '{where}.{key}' ({_expected(f, self.model)})")
            if f.default not in (OPTIONAL, DERIVED):
                c[key] = f.default
        if kind in SPHERES:
            if ("centre" in c) == ("path_fraction" in c):
                raise ConfigError(f"{self.source}: {where}: expected exactly one of 'centre' (the obstacle, world "
                                  "frame [m]) and 'path_fraction' (placed on the probe's path)")
            if "path_fraction" in c:
                c["centre"] = self.place(c, values, where)
                del c["path_fraction"]
        if "label" not in c:
            c["label"] = kind
        return c

    def place(self, c, values, where):
        """The obstacle centre straight ahead of the probe where it is at path_fraction of the
        trajectory, just touching (distance radius + probe_radius)."""
        q0, q1 = np.radians(values["trajectory.start_deg"]), np.radians(values["trajectory.end_deg"])
        if not np.any(q1 != q0):
            raise ConfigError(f"{self.source}: {where}.path_fraction: the trajectory does not move "
                              "(trajectory.end_deg = start_deg); give contacts[].centre instead")
        defaults = _contact_spec(self.model, {**c, "centre": (0.0, 0.0, 0.0)})
        q = q0 + c["path_fraction"] * (q1 - q0)
        point = np.array(c["point"])
        p = _core.point_position(self.model, q, c["body"], point)
        v = _core.point_jacobian(self.model, q, c["body"], point)[3:] @ (q1 - q0)
        if np.linalg.norm(v) < 1e-9:
            raise ConfigError(f"{self.source}: {where}.path_fraction = {c['path_fraction']:g}: the probe does not "
                              "move there; give contacts[].centre instead")
        return _tuple(p + (defaults.radius + defaults.probe_radius) * v / np.linalg.norm(v))


def _applies(field: Field, kind: str) -> bool:
    return field.kinds is None or kind in field.kinds


def _contact_order(c):
    keys = [f.path[len(CONTACT_PREFIX):] for f in FIELDS if f.path.startswith(CONTACT_PREFIX)]
    return [k for k in keys if k in c]


def _tuple(a):
    return tuple(float(x) for x in np.asarray(a, dtype=float))


def _expected(field: Field, model=None, scalar=False) -> str:
    if field.choices:
        return "one of " + ", ".join(repr(c) if isinstance(c, str) else str(c) for c in field.choices)
    t = "float" if scalar and field.type in ("joints", "posture", "vec3", "range") else field.type
    what = TYPE_TEXT[t]
    if t in ("joints", "posture") and model is not None:
        what = (("a number or " if t == "joints" else "") + f"a list of {model.dof} numbers "
                f"(one per joint of '{model.name}')")
    if field.check is not None:
        what += " " + (field.check.text + " or inf" if field.allow_inf else field.check.text)
    return what + (f" [{field.unit}]" if field.unit and field.unit != "-" else "")


# C++ field names in validate() messages -> the configuration key they come from
_CPP_KEYS = {
    "K_I": "observer.K_I", "k_D": "observer.k_D", "K_R": "reaction.K_R", "r_low": "thresholds.r_low",
    "r_stop": "supervisor.r_stop", "strategy": "reaction.strategy", "reaction_delay_ticks": "reaction.delay_ticks",
    "differentiator_window": "observer.differentiator_window", "tau_dissipation": "reaction.tau_dissipation",
    "eps_dissipation": "reaction.eps_dissipation", "K_P": "control.K_P", "K_D": "control.K_D",
    "K_P_hold": "control.K_P_hold", "K_D_hold": "control.K_D_hold", "D_fault": "control.D_fault",
    "joint_rate_hz": "simulation.joint_rate_hz", "divider": "simulation.divider", "dt": "simulation.rate_hz",
    "duration": "simulation.duration", "cruise_speed": "trajectory.speed_deg_s",
    "theta_in": "trajectory.start_deg", "theta_fin": "trajectory.end_deg",
    "q_in": "trajectory.start_deg", "q_fin": "trajectory.end_deg", "position_noise": "sensors.position_noise",
    "velocity_noise": "sensors.velocity_noise", "friction.viscous": "robot.friction.viscous",
    "friction.coulomb": "robot.friction.coulomb", "friction.velocity_scale": "robot.friction.velocity_scale",
}


def _cpp_hint(msg: str) -> str:
    head = msg.split(" ", 1)[0].split("[", 1)[0].rstrip(":=")
    key = _CPP_KEYS.get(head)
    return f"{msg} (from the key {key})" if key else msg


# ---- mapping onto the binding objects -----------------------------------------------------------

def _arr(v):
    return np.array(v, dtype=float)


def _detection(model, v):
    d = _core.DetectionConfig()
    d.r_low = _arr(v["thresholds.r_low"])
    d.r_norm_low = v["thresholds.r_norm"]
    d.min_samples = v["thresholds.min_samples"]
    d.release_fraction = v["thresholds.release_fraction"]
    d.model_uncertainty = v["thresholds.model_uncertainty"]
    d.k_qd = _arr(v["thresholds.k_qd"])
    d.k_qdd = _arr(v["thresholds.k_qdd"])
    return d


def _supervisor(base, v):
    s = base
    s.r_stop = v["supervisor.r_stop"]
    s.qd_stop = v["supervisor.qd_stop"]
    s.event_capacity = v["supervisor.event_capacity"]
    return s


def _input(base, v):
    m = base
    for attr in ("max_sample_gap", "max_speed_factor", "max_torque_factor", "max_deadline_misses"):
        setattr(m, attr, v[f"input.{attr}"])
    return m


def _set_if(obj, attr, v, key, convert=_arr):
    if key in v:
        setattr(obj, attr, convert(v[key]))


def _elastic_config(model, v, specs):
    p = _core.ElasticPipelineConfig.defaults(model, v["reaction.strategy"])
    p.joint_rate_hz = v["simulation.joint_rate_hz"]
    p.divider = v["simulation.divider"]
    p.K_I = _arr(v["observer.K_I"])
    p.differentiator_window = v["observer.differentiator_window"]
    p.detection = _detection(model, v)
    p.supervisor = _supervisor(p.supervisor, v)
    p.reference = getattr(_core.ReferenceKind, v["trajectory.reference"])
    p.reaction_delay_ticks = v["reaction.delay_ticks"]
    p.input = _input(p.input, v)
    p.tau_rate_max = _arr(v["control.tau_rate_max"])
    _set_if(p, "K_R", v, "reaction.K_R")
    gains = p.gains
    for attr in ("B_theta", "D_s", "K_theta", "D_theta"):
        _set_if(gains, attr, v, f"control.{attr}")
    p.gains = gains
    c = _core.SimulationConfig()
    c.pipeline = p
    c.theta_in = np.radians(v["trajectory.start_deg"])
    c.theta_fin = np.radians(v["trajectory.end_deg"])
    c.cruise_speed = math.radians(v["trajectory.speed_deg_s"])
    c.acceleration = math.radians(v["trajectory.acceleration_deg_s2"])
    c.t_start = v["trajectory.t_start"]
    s = _core.SensorConfig()
    s.encoder_counts = v["sensors.encoder_counts"]
    s.torque_noise = _arr(v["sensors.torque_noise"])
    s.torque_bias = _arr(v["sensors.torque_bias"])
    s.delay_ticks = v["sensors.delay_ticks"]
    s.seed = v["simulation.seed"]
    s.saturate = v["sensors.saturate"]
    c.sensors = s
    c.contacts = list(specs)
    c.duration = v["simulation.duration"]
    c.record_every = v["simulation.record_every"]
    c.substeps = v["simulation.substeps"]
    return c


def _read_back_elastic(c, v):
    p = c.pipeline
    v.setdefault("reaction.K_R", _tuple(p.K_R))
    for attr in ("B_theta", "D_s", "K_theta", "D_theta"):
        v.setdefault(f"control.{attr}", _tuple(getattr(p.gains, attr)))


def _rigid_config(model, v):
    c = _core.RigidPipelineConfig.defaults(model)
    c.dt = 1.0 / v["simulation.rate_hz"]
    c.K_I = _arr(v["observer.K_I"])
    c.k_D = v["observer.k_D"]
    c.detection = _detection(model, v)
    c.supervisor = _supervisor(c.supervisor, v)
    _set_if(c, "K_R", v, "reaction.K_R")
    c.input = _input(c.input, v)
    c.tau_rate_max = _arr(v["control.tau_rate_max"])
    _set_if(c, "tau_dissipation", v, "reaction.tau_dissipation")
    c.eps_dissipation = _arr(v["reaction.eps_dissipation"])
    for attr in ("K_P", "K_D", "K_P_hold", "K_D_hold", "D_fault"):
        _set_if(c, attr, v, f"control.{attr}")
    c.D_reflex = _arr(v["reaction.D_reflex"]) if "reaction.D_reflex" in v else c.K_D
    return c


def _rigid_simulation_config(model, v, specs):
    c = _core.RigidSimulationConfig()
    c.pipeline = _rigid_config(model, v)
    c.q_in = np.radians(v["trajectory.start_deg"])
    c.q_fin = np.radians(v["trajectory.end_deg"])
    c.cruise_speed = math.radians(v["trajectory.speed_deg_s"])
    c.acceleration = math.radians(v["trajectory.acceleration_deg_s2"])
    c.t_start = v["trajectory.t_start"]
    c.position_noise = _arr(v["sensors.position_noise"])
    c.velocity_noise = _arr(v["sensors.velocity_noise"])
    c.seed = v["simulation.seed"]
    c.friction_viscous = _arr(v["robot.friction.viscous"])
    c.friction_coulomb = _arr(v["robot.friction.coulomb"])
    c.friction_velocity_scale = _arr(v["robot.friction.velocity_scale"])
    c.contacts = list(specs)
    c.duration = v["simulation.duration"]
    c.record_every = v["simulation.record_every"]
    c.substeps = v["simulation.substeps"]
    return c


def _read_back_rigid(c, v):
    v.setdefault("reaction.K_R", _tuple(c.K_R))
    v.setdefault("reaction.tau_dissipation", _tuple(c.tau_dissipation))
    v.setdefault("reaction.D_reflex", _tuple(c.D_reflex))
    for attr in ("K_P", "K_D", "K_P_hold", "K_D_hold", "D_fault"):
        v.setdefault(f"control.{attr}", _tuple(getattr(c, attr)))


def _contact_spec(model, c: Mapping[str, Any]):
    kind, body, point = c["kind"], c["body"], np.array(c["point"])
    optional = lambda *keys: {k: c[k] for k in keys if k in c}
    if kind == "push":
        s = _core.ContactSpec.push(force=np.array(c["force"]), t0=c["t0"], t1=c["t1"], body=body, point=point,
                                   **optional("ramp"))
    else:
        keys = ("radius", "stiffness", "exponent", "damping", "probe_radius")
        if kind == "human_arm":
            keys += ("mass", "anchor_stiffness", "anchor_damping")
        factory = _core.ContactSpec.balloon if kind == "balloon" else _core.ContactSpec.human_arm
        s = factory(centre=np.array(c["centre"]), body=body, point=point, **optional(*keys))
    if "label" in c:
        s.label = c["label"]
    return s


# ---- a small TOML writer ---------------------------------------------------------------------

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            raise ValueError("TOML writer: nan has no meaning in a configuration")
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"TOML writer: cannot write {type(v).__name__}")


def dumps_toml(data: Mapping[str, Any]) -> str:
    """Nested dicts (tables), lists of dicts (arrays of tables) and scalars / lists as TOML text."""
    lines: list[str] = []

    def table(d, name):
        scalars = {k: x for k, x in d.items() if not isinstance(x, dict) and not _is_table_array(x)}
        if name and (scalars or not any(isinstance(x, dict) for x in d.values())):
            lines.append(f"\n[{name}]")
        for k, x in scalars.items():
            lines.append(f"{_key(k)} = {_toml_value(x)}")
        for k, x in d.items():
            sub = f"{name}.{_key(k)}" if name else _key(k)
            if isinstance(x, dict):
                table(x, sub)
            elif _is_table_array(x):
                for item in x:
                    lines.append(f"\n[[{sub}]]")
                    for k2, y in item.items():
                        lines.append(f"{_key(k2)} = {_toml_value(y)}")

    table(dict(data), "")
    return "\n".join(lines).lstrip("\n") + "\n"


def _is_table_array(x):
    return isinstance(x, list) and bool(x) and all(isinstance(i, dict) for i in x)


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_value(k)


# ---- the reference documentation -----------------------------------------------------------------

def _default_text(f: Field) -> str:
    if f.default is REQUIRED:
        return "**required**"
    if f.default is OPTIONAL:
        return "–"
    if f.default is DERIVED:
        return f"({f.derived})"
    return "`" + _toml_value(f.default) + "`"


DOC_INTRO = """# Configuration files (`safereflex simulate CONFIG`)

A simulation is described by one TOML file. `safereflex simulate CONFIG [--out DIR]` validates it
completely, runs it and writes traces (`traces.npz`), `summary.json`, a figure (`simulation.png`)
and the effective configuration (`effective_config.toml`, every default filled in; it loads back
to the same configuration). Examples: [examples/configs/](../examples/configs/).

    [robot]
    builtin = "lwr3"
    [trajectory]
    start_deg = [60, 31, -78, 23, 158, -15, -15]   # the paper's balloon motion
    end_deg = [60, 65, -78, 53, 158, -15, -15]
    speed_deg_s = 100
    [[contacts]]
    kind = "balloon"
    body = 5
    path_fraction = 0.69

Rules:
- Every key below, nothing else: an unknown key is refused with the closest known key suggested
  (`unknown key 'observer.K_l' in cfg.toml; did you mean 'observer.K_I'?`).
- Errors name the file, the key path, the value and what was expected, e.g.
  `cfg.toml: thresholds.r_low[3] = -2.0: expected a number > 0 [N m]`. Nothing runs before the
  whole file is valid (the C++ checks of the pipeline, sensors and contacts included).
- *joints*: one number for every joint, or a list with one number per joint (length = the model's
  number of joints). *posture*: a list with one number per joint. *vec3*: 3 numbers. Integers are
  accepted for numbers; `inf` only where said.
- Keys marked *elastic* or *rigid* belong to that `simulation.mode` only; given in the other mode
  they are refused. Contact keys apply to the kinds listed.
- Paths (`robot.urdf`, `robot.drive`) are relative to the configuration file's folder;
  `output.dir` is relative to the current directory.
- Defaults in parentheses are derived; the effective configuration shows the values they took.
- The same file drives `safereflex tune CONFIG` (Monte Carlo threshold tuning, its `[tune]`
  table; [docs/tuning.md](tuning.md)).
- Units are SI except the trajectory (degrees). Body indices are 0-based: body *i* is the link
  moved by joint *i + 1* (`model.link_names[i]`).

This page is generated from the schema in `python/safereflex/config.py`
(`python -m safereflex.config docs/configuration.md`); a test checks that it matches.
"""

SECTION_DOCS = {
    "robot": "The arm: a built-in model, or a URDF chain (with an optional drive-parameter file).",
    "simulation": "How the run is simulated.",
    "observer": "The collision residual (r rigid (13), r_EJ elastic (22)) and the energy signal.",
    "thresholds": "Collision detection: r_th,j = r_low,j + LP(eps/(1-eps) |tau_j| + k_qd,j |qd_j| + k_qdd,j |qdd_d,j|).",
    "supervisor": "The operation states of the paper's Fig. 1.",
    "input": "Plausibility and timing checks of every tick (supervisor/input_monitor.hpp): a failed one is a FAULT in "
             "the same tick; docs/faults.md says what each fault does.",
    "reaction": "What the arm does after a detection (elastic: strategies 0-4; rigid: the reflex (18), then braking).",
    "control": "Gains of the control law in normal operation (elastic: (23)-(24); rigid: PD (17)).",
    "trajectory": "The commanded motion.",
    "sensors": "Simulated measurement errors (elastic: motor encoders and joint torque sensors; rigid: q and qd).",
    "contacts": "Any number of `[[contacts]]` tables, point contacts on the links (SPEC (9), (10)).",
    "output": "What is written into the output folder.",
    "tune": "Monte Carlo threshold tuning (`safereflex tune CONFIG`, [docs/tuning.md](tuning.md)): the run "
            "variations, the target and its confidence. `safereflex simulate` ignores this table. The "
            "`[[contacts]]` are the probe whose detection delay is measured.",
}


def reference_markdown() -> str:
    lines = [DOC_INTRO]
    for section in SECTIONS:
        fields = [f for f in FIELDS if f.path.split(".", 1)[0].removesuffix("[]") == section]
        lines += [f"## [{'[contacts]' if section == 'contacts' else section}]", "", SECTION_DOCS[section], "",
                  "| key | type | unit | default | allowed | applies to | meaning |", "|---|---|---|---|---|---|---|"]
        for f in fields:
            allowed = (", ".join(f"`{_toml_value(c)}`" for c in f.choices) if f.choices else
                       (f.check.text + (" or inf" if f.allow_inf else "") if f.check else ""))
            applies = f.mode or (", ".join(f.kinds) if f.kinds else "all")
            key = f.path.replace(CONTACT_PREFIX, "")
            lines.append(f"| `{key}` | {f.type} | {f.unit or '–'} | {_default_text(f)} | {allowed or '–'} | "
                         f"{applies} | {f.doc} |")
        lines.append("")
    return "\n".join(lines)


def _main(argv):
    if len(argv) != 1:
        print("usage: python -m safereflex.config OUT.md   (writes the configuration reference)", file=sys.stderr)
        return 2
    Path(argv[0]).write_text(reference_markdown(), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
