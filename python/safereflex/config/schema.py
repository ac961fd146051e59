"""The schema of the configuration files: FIELDS (every key: path, type, unit, default, allowed
range, meaning), the range checks and the text that describes a field or a value."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from .. import _core
from .. import models as _models


INT_LIMIT = 2 ** 31  # integer keys go into C++ int fields


class ConfigError(_core.ConfigError):
    """A configuration that cannot be used; the message names the file, the key and the value.

    A ValueError and a safereflex.ConfigError. field: the key at fault ("observer.K_I",
    "contacts[0].radius") when the C++ checks found the error, else None; index: the joint
    (0-based) of a per-joint key, or None.
    """

    def __init__(self, message: str, field: str | None = None, index: int | None = None):
        super().__init__(message)
        self.field, self.index = field, index


class ConfigWarning(UserWarning):
    """A configuration that runs but of which a part means nothing (a push cut off by the end of
    the run, gains the chosen strategy does not use); the message names the file and the key.
    `safereflex simulate` and `tune` print it as "safereflex: warning: ..."."""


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

# The C++ defaults of the plain configuration structs: the schema reads them instead of
# writing the numbers again (safereflex/defaults.hpp and the structs' member initializers).
_DETECTION = _core.DetectionConfig()
_SUPERVISOR = _core.SupervisorConfig()
_INPUT = _core.InputMonitorConfig()
_CLASSIFIER = _core.ClassifierConfig()
_GUIDANCE = _core.GuidanceConfig()
_ELASTIC = _core.ElasticPipelineConfig()
_RIGID = _core.RigidPipelineConfig()
_DECLARED = _core.DeclaredContact()
_TRACKING = _core.TrackingConfig()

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
    F("simulation.joint_rate_hz", "int", "Hz", _ELASTIC.joint_rate_hz, "joint-level rate (the DLR-III: 3 kHz)", POSITIVE, mode=E),
    F("simulation.divider", "int", "", _ELASTIC.divider, "observer and supervisor every divider-th joint tick", AT_LEAST_1, mode=E),
    F("simulation.rate_hz", "float", "Hz", 1.0 / _RIGID.dt, "control rate of the rigid pipeline (dt = 1 / rate_hz)", POSITIVE,
      mode=R),
    F("simulation.substeps", "int", "", 0,
      "RK4 sub-steps of the plant per period; 0: automatic (elastic: ElasticPlant.substeps_for, rigid: 8)",
      NONNEGATIVE),
    F("simulation.record_every", "int", "", 1, "record every k-th tick in the traces (the trace must hold at least "
      "2 samples)", AT_LEAST_1),
    F("simulation.seed", "int", "", 1, "seed of the sensor noise", NONNEGATIVE),
    # ---- observer
    F("observer.K_I", "joints", "1/s", _core.defaults.RESIDUAL_GAIN, "gains of the residual (r_EJ elastic, r rigid)", POSITIVE),
    F("observer.k_D", "float", "1/s", _core.defaults.ENERGY_GAIN, "gain of the energy signal sigma", POSITIVE, mode=R),
    F("observer.differentiator_window", "int", "", _ELASTIC.differentiator_window, "window of r_EJ's centred differentiator [samples]",
      AT_LEAST_1, mode=E),
    # ---- thresholds
    F("thresholds.r_low", "joints", "N m", DERIVED, "static detection threshold per joint", POSITIVE,
      derived=f"thresholds.r_low_fraction x tau_max; without it {_core.defaults.THRESHOLD_FRACTION:g} x tau_max (the "
              "paper's 10 %)"),
    F("thresholds.r_low_fraction", "float", "", OPTIONAL, "instead of r_low: r_low as this fraction of tau_max; giving "
      "both is an error (the effective configuration has r_low)", FRACTION),
    F("thresholds.r_norm", "float", "N m", _DETECTION.r_norm_low, "threshold on ||r|| (inf: off)", POSITIVE, allow_inf=True),
    F("thresholds.min_samples", "int", "", _DETECTION.min_samples, "samples in a row over threshold before the flag rises "
      "(at most the detector samples of the run)", AT_LEAST_1),
    F("thresholds.release_fraction", "float", "", _DETECTION.release_fraction, "the flag drops below this fraction of the thresholds", FRACTION),
    F("thresholds.model_uncertainty", "float", "", _DETECTION.model_uncertainty, "relative inertial-parameter error eps of the dynamic "
      "threshold", UNIT_OPEN),
    F("thresholds.k_qd", "joints", "N m s/rad", 0.0, "dynamic threshold per |qd| (unmodelled friction)", NONNEGATIVE),
    F("thresholds.k_qdd", "joints", "N m s^2/rad", 0.0, "dynamic threshold per |qdd_d| (unmodelled inertia)",
      NONNEGATIVE),
    # ---- supervisor
    F("supervisor.r_stop", "float", "N m", DERIVED, "||r|| that ends the reflex (below every r_low)", POSITIVE,
      derived="a quarter of the smallest r_low"),
    F("supervisor.qd_stop", "float", "rad/s", _SUPERVISOR.qd_stop, "every |qd_i| below it counts as stopped", POSITIVE),
    F("supervisor.event_capacity", "int", "", _SUPERVISOR.event_capacity, "size of the event log", AT_LEAST_1),
    # ---- reaction
    F("reaction.strategy", "int", "", int(_ELASTIC.strategy), "reaction strategy: 0 none, 1 stop, 2 float (torque control with gravity "
      "compensation), 3 reflex K_R r_EJ, 4 admittance (SPEC section 2)", choices=(0, 1, 2, 3, 4), mode=E),
    F("reaction.K_R", "joints", "- (rad/s per N m for strategy 4)", DERIVED, "reflex gains", NONNEGATIVE,
      derived="elastic: 1.4 for strategy 3, 0.05 for 4, else 0 (the paper's); rigid: 1"),
    F("reaction.delay_ticks", "int", "", _ELASTIC.reaction_delay_ticks, "high level -> joint level delay [joint ticks] (the paper: 4-6 ms)",
      NONNEGATIVE, mode=E),
    F("reaction.tau_dissipation", "joints", "N m", DERIVED, "braking torque bound in DISSIPATION", POSITIVE, mode=R,
      derived="tau_max"),
    F("reaction.eps_dissipation", "joints", "rad/s", _core.defaults.DISSIPATION_LINEAR_ZONE, "linear zone of the braking law", POSITIVE, mode=R),
    F("reaction.D_reflex", "joints", "N m s/rad", DERIVED, "damping added to the reflex (18); 0: the paper's law, which "
      "lets a light joint whip while the arm yields (docs/detection-and-reaction.md)", NONNEGATIVE, mode=R,
      derived="control.K_D (the damped reflex)"),
    # ---- input checks (supervisor/input_monitor.hpp, docs/faults.md)
    F("input.max_sample_gap", "int", "", _INPUT.max_sample_gap, "sequence advance one tick may span (elastic: must be 1)", AT_LEAST_1),
    F("input.max_speed_factor", "float", "", _INPUT.max_speed_factor, "encoder jump: a step that neither the measured velocity nor this "
      "factor times qd_max explains (inf: off)", AT_LEAST_1, allow_inf=True),
    F("input.max_torque_factor", "float", "", _INPUT.max_torque_factor, "measured joint torque beyond this factor times tau_max (inf: off)",
      AT_LEAST_1, allow_inf=True),
    F("input.max_deadline_misses", "int", "", _INPUT.max_deadline_misses, "overruns in a row that send the arm to FAULT (0: never)", NONNEGATIVE),
    # ---- collision or intended contact (detection/contact_classifier.hpp, docs/classification.md)
    F("classification.onset_fraction", "float", "", _CLASSIFIER.onset_fraction, "the contact starts when the external-torque "
      "estimate passes this fraction of a threshold", Check(0.0, 1.0, lo_open=True, hi_open=True)),
    F("classification.window", "float", "s", _CLASSIFIER.window, "the class is decided at the latest this long after the flag",
      POSITIVE),
    F("classification.impact_rise", "float", "s", _CLASSIFIER.impact_rise, "a rise from the onset to impact_level times "
      "the threshold within this time is an impact (0: off)", NONNEGATIVE),
    F("classification.impact_level", "float", "", _CLASSIFIER.impact_level, "the multiple of the threshold an impact's "
      "rise must reach", AT_LEAST_1),
    F("classification.work_margin", "float", "J", _CLASSIFIER.work_margin, "net work done on the arm that counts as an "
      "active source (a hand)", POSITIVE),
    F("classification.fall_fraction", "float", "", _CLASSIFIER.fall_fraction, "the torque this fraction below its peak "
      "since the flag is a passive contact letting go (a collision)", FRACTION),
    F("classification.decide_drop", "float", "", _CLASSIFIER.decide_drop, "the retreat decides once a passive contact would "
      "have lost this fraction of its torque", FRACTION),
    F("classification.passive_fraction", "float", "", _CLASSIFIER.passive_fraction, "the share of that drop that must be "
      "seen for a collision", FRACTION),
    F("classification.derivative_samples", "int", "", _CLASSIFIER.derivative_samples, "samples of the residual filter's "
      "inversion", Check(1.0, 64.0)),
    # ---- where the contact is (detection/contact_tracker.hpp, docs/localization.md)
    F("localization.enabled", "bool", "", DERIVED, "localise each flagged contact on the collision geometry (the point "
      "and the force, in the trace, the summary and contacts.png)", derived="true when the model has collision geometry"),
    F("localization.every", "int", "", _TRACKING.every, "ticks between localisations while a contact is flagged "
      "(one costs tens to hundreds of us: docs/performance.md)", AT_LEAST_1),
    F("localization.temporal", "bool", "", _TRACKING.temporal, "accumulate the fits over the contact (the proximal "
      "links need it); false: each sample alone"),
    F("localization.friction_coefficient", "float", "", _TRACKING.options.friction_coefficient, "the friction cone "
      "the contact force must lie in (inf: any force pushing into the surface)", NONNEGATIVE, allow_inf=True),
    F("localization.window", "int", "", _TRACKING.options.window, "samples kept over a contact to refine a point that "
      "one sample cannot fix (a link of 3 or 4 joints): 0 (off) or 2..64", Check(0.0, 64.0)),
    # ---- the collision level and the reaction to an intended contact (control/guidance.hpp, docs/classification.md)
    F("guidance.enabled", "bool", "", _GUIDANCE.enabled, "an intended contact is guided (the arm yields with bounded speed "
      "and returns to its task on release); false: every contact gets the reflex, as in the paper"),
    F("guidance.r_collision", "joints", "N m", OPTIONAL, "the collision level per joint, above thresholds.r_low: above it "
      f"the reflex fires whatever the class; without it {_core.defaults.COLLISION_LEVEL_FACTOR:g} x r_low", POSITIVE),
    F("guidance.speed_max", "joints", "rad/s", _core.defaults.GUIDED_SPEED, "the guided joint speed at the collision "
      "level, its bound", POSITIVE),
    F("guidance.rejoin_time", "float", "s", _GUIDANCE.rejoin_time, "the shortest return to the task after the release",
      POSITIVE),
    F("guidance.force_collision", "vec3", "N", OPTIONAL, "the collision level at the tool per base-frame axis, on the "
      "size of each force component of the wrench the residual implies at guidance.tool_point while a contact is "
      "flagged; inf: off on that axis; without it: no Cartesian level", POSITIVE, allow_inf=True),
    F("guidance.moment_collision", "vec3", "N m", OPTIONAL, "the same for the moment about guidance.tool_point",
      POSITIVE, allow_inf=True),
    F("guidance.tool_point", "vec3", "m", (0.0, 0.0, 0.0), "the tool point on the last link, in its URDF link frame "
      "(as identify_contact)"),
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
    F("trajectory.start_deg", "posture", "deg", REQUIRED, "start posture, within the joint limits (a prismatic joint's entry in m)"),
    F("trajectory.end_deg", "posture", "deg", DERIVED, "end posture, within the joint limits (a prismatic joint's entry in m)",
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
    F("contacts[].point", "vec3", "m", (0.0, 0.0, 0.0), "probe centre in the link's URDF frame"),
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
    F("contacts[].t0", "float", "s", REQUIRED, "push start, before simulation.duration", NONNEGATIVE, kinds=("push",)),
    F("contacts[].t1", "float", "s", REQUIRED, "push end (> t0; after simulation.duration: cut off, warned)", NONNEGATIVE,
      kinds=("push",)),
    F("contacts[].ramp", "float", "s", DERIVED, "raised-cosine ramp at both ends, <= (t1 - t0) / 2", NONNEGATIVE,
      kinds=("push",), derived="0.05"),
    # ---- declared contacts ([[declared]], at most MAX_DECLARED; detection/declared_contact.hpp)
    F("declared[].link", "link", "", REQUIRED, "the link expected to touch: index (0-based, the body moved by joint "
      "link+1) or link name"),
    F("declared[].point", "vec3", "m", tuple(float(x) for x in _DECLARED.point), "the expected contact point on the "
      "link (the tool point, or the centre of the region expected to touch), in the link's URDF frame"),
    F("declared[].direction", "vec3", "", REQUIRED, "the direction of the force expected ON THE ARM at the point, "
      "world frame (any length but 0; normalized when declared)"),
    F("declared[].cone_deg", "float", "deg", math.degrees(_DECLARED.cone), "the force must be within this angle of "
      "direction (180: any direction)", Check(0.0, 180.0, lo_open=True)),
    F("declared[].force_max", "float", "N", _DECLARED.force_max, "the bound on the force (inf: none); a press beyond "
      "it is a collision", POSITIVE, allow_inf=True),
    F("declared[].t_begin", "float", "s", _DECLARED.t_begin, "start of the declaration's time window (the pipeline's "
      "clock, 0 at the start of the run)", NONNEGATIVE),
    F("declared[].t_end", "float", "s", _DECLARED.t_end, "end of the time window, after t_begin (inf: none)", POSITIVE,
      allow_inf=True),
    F("declared[].fit_tolerance", "float", "", _DECLARED.fit_tolerance, "how well a force at the point must explain "
      "the residual r: the norm of J^T F - r at most this fraction of the norm of r (a contact elsewhere on the arm "
      "fits worse)", FRACTION),
    # ---- payloads ([[payloads]], any number, in time order; sim/simulation.hpp PayloadSwitch)
    F("payloads[].t", "float", "s", 0.0, "when the arm picks the load up, puts it down or changes it: from the "
      "first tick at or after t the plant carries it on its tip link (0: from the start)", NONNEGATIVE),
    F("payloads[].mass", "float", "kg", REQUIRED, "the load from then on (0: none, a put-down)", NONNEGATIVE),
    F("payloads[].com", "vec3", "m", (0.0, 0.0, 0.0), "its centre of mass in the tip link's URDF frame"),
    F("payloads[].inertia", "vec3", "kg m^2", (0.0, 0.0, 0.0), "its moments of inertia Ixx, Iyy, Izz about the "
      "centre of mass, tip link axes (all 0 with inertia_products 0: a point mass)"),
    F("payloads[].inertia_products", "vec3", "kg m^2", (0.0, 0.0, 0.0), "its products of inertia Ixy, Ixz, Iyz "
      "(URDF's ixy, ixz, iyz)"),
    F("payloads[].announced", "bool", "", True, "the pipeline is told (set_payload) in the same tick; false: the "
      "plant only, a load the pipeline does not know of"),
    F("payloads[].estimate_window", "float", "s", 0.0, "with announced = false: the pipeline is told that a load of "
      "unknown mass came and estimates it online from its residual over this window, then takes it on "
      "(estimate_payload; 0: no estimate)", NONNEGATIVE),
    F("payloads[].mass_max", "float", "kg", 10.0, "the online estimate's bound: a larger load is no payload (the "
      "raw residual is judged, and flags it)", POSITIVE),
    # ---- output
    F("output.dir", "dir", "", DERIVED, "output folder (the command line's --out overrides it)",
      derived="results/simulate/<config file name without .toml>"),
    F("output.traces", "bool", "", True, "write the traces (traces.npz)"),
    F("output.plot", "bool", "", True, "write the figure (simulation.png; safereflex tune: tuning.png)"),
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
# The arrays of tables ([[contacts]], [[declared]], [[payloads]]) and the most tables each may have, with why
# (None: any number). Their keys are "<array>[].<key>"; in messages "<array>[<i>].<key>".
MAX_DECLARED = 4  # the declared-contact slots of a pipeline (C++ kMaxDeclaredContacts)
ARRAYS = {"contacts": None, "declared": (MAX_DECLARED, "the declared-contact slots of a pipeline"), "payloads": None}
ARRAY_PREFIXES = tuple(f"{a}[]." for a in ARRAYS)
CONTACT_PREFIX = ARRAY_PREFIXES[0]
SECTIONS = ("robot", "simulation", "observer", "thresholds", "supervisor", "input", "classification", "localization", "guidance", "reaction", "control", "trajectory",
            "sensors", "contacts", "declared", "payloads", "output", "tune")
# Tables that hold keys (a dotted prefix of some field), and every known name for suggestions.
TABLES = sorted({f.path.rsplit(".", 1)[0] for f in FIELDS} | {"robot.friction"})
KNOWN = sorted(set(BY_PATH) | set(TABLES))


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


def _applies(field: Field, kind: str) -> bool:
    return field.kinds is None or kind in field.kinds


def _table_order(array: str, c):
    """The keys of one table of an array of tables that c holds, in the schema's order."""
    prefix = f"{array}[]."
    keys = [f.path[len(prefix):] for f in FIELDS if f.path.startswith(prefix)]
    return [k for k in keys if k in c]


def _contact_order(c):
    return _table_order("contacts", c)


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
