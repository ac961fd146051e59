"""Mapping a resolved configuration onto the C++ binding objects (SimulationConfig,
RigidPipelineConfig, ContactSpec, DeclaredContact), and the errors of the C++ checks back onto the
keys they come from."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .. import _core
from .. import models as _models
from .schema import ConfigError, _tuple


# InputMonitorConfig's and ClassifierConfig's fields: each is the key input.<field> /
# classification.<field>.
_INPUT_KEYS = ("max_sample_gap", "max_speed_factor", "max_torque_factor", "max_deadline_misses")
_CLASSIFIER_KEYS = ("onset_fraction", "window", "impact_rise", "impact_level", "work_margin", "fall_fraction", "decide_drop", "passive_fraction", "derivative_samples")

# C++ field paths (safereflex.ConfigError.field: relative to the pipeline configuration, or to the
# SimulationConfig for its own members) -> the key they come from. The sensors' and the contacts'
# paths ("sensors.delay_ticks", "contacts[0].radius") are their keys already; a declared contact's
# ("declared[1].cone") are, but for the fields under another name (_DECLARED_KEYS).
_CPP_KEYS = {
    "K_I": "observer.K_I", "k_D": "observer.k_D", "K_R": "reaction.K_R",
    "detection.r_low": "thresholds.r_low", "detection.r_norm_low": "thresholds.r_norm",
    "detection.min_samples": "thresholds.min_samples", "detection.release_fraction": "thresholds.release_fraction",
    "detection.model_uncertainty": "thresholds.model_uncertainty", "detection.k_qd": "thresholds.k_qd",
    "detection.k_qdd": "thresholds.k_qdd", "supervisor.r_stop": "supervisor.r_stop",
    "supervisor.qd_stop": "supervisor.qd_stop", "supervisor.event_capacity": "supervisor.event_capacity",
    "strategy": "reaction.strategy", "reaction_delay_ticks": "reaction.delay_ticks",
    "tau_dissipation": "reaction.tau_dissipation", "eps_dissipation": "reaction.eps_dissipation",
    "D_reflex": "reaction.D_reflex", "K_P": "control.K_P", "K_D": "control.K_D", "K_P_hold": "control.K_P_hold",
    "K_D_hold": "control.K_D_hold", "D_fault": "control.D_fault", "tau_rate_max": "control.tau_rate_max",
    "gains.B_theta": "control.B_theta", "gains.D_s": "control.D_s", "gains.K_theta": "control.K_theta",
    "gains.D_theta": "control.D_theta",
    **{f"input.{k}": f"input.{k}" for k in _INPUT_KEYS},
    **{f"classification.{k}": f"classification.{k}" for k in _CLASSIFIER_KEYS},
    **{f"localization.{k}": f"localization.{k}" for k in ("enabled", "every", "temporal")},
    "localization.options.friction_coefficient": "localization.friction_coefficient",
    "localization.options.window": "localization.window",
    **{f"guidance.{k}": f"guidance.{k}" for k in ("enabled", "r_collision", "speed_max", "rejoin_time",
                                                                "force_collision", "moment_collision", "tool_point")},
    "joint_rate_hz": "simulation.joint_rate_hz", "divider": "simulation.divider", "dt": "simulation.rate_hz",
    "duration": "simulation.duration", "record_every": "simulation.record_every", "substeps": "simulation.substeps",
    "cruise_speed": "trajectory.speed_deg_s", "acceleration": "trajectory.acceleration_deg_s2",
    "t_start": "trajectory.t_start", "theta_in": "trajectory.start_deg", "theta_fin": "trajectory.end_deg",
    "q_in": "trajectory.start_deg", "q_fin": "trajectory.end_deg", "position_noise": "sensors.position_noise",
    "velocity_noise": "sensors.velocity_noise", "friction.viscous": "robot.friction.viscous",
    "friction.coulomb": "robot.friction.coulomb", "friction.velocity_scale": "robot.friction.velocity_scale",
}


# DeclaredContact's fields -> the keys of a [[declared]] table, where they differ (the cone in degrees).
_DECLARED_KEYS = {"cone": "cone_deg"}


def _cpp_key(field: str | None) -> str | None:
    """The configuration key a C++ ConfigError.field comes from, or None (no key sets it)."""
    if field is None:
        return None
    field = field.removeprefix("pipeline.")
    if field.startswith(("sensors.", "contacts[")):
        return field
    if field.startswith("payloads["):  # "payloads[1].t", or "payloads[0].load": the table's mass and inertia
        return field.removesuffix(".load")
    if field == "declared" or field.startswith("declared["):  # their number, or "declared[1].cone"
        table, _, attr = field.partition(".")
        return f"{table}.{_DECLARED_KEYS.get(attr, attr)}" if attr else table
    return _CPP_KEYS.get(field)


def _cpp_error(source: str, e: ValueError) -> ConfigError:
    """The ConfigError for an error of the C++ checks: their message, then the key it comes from
    when the message's path is not the key itself ("K_I[2] = -1: ... (from the key observer.K_I)")."""
    field = getattr(e, "field", None)  # a safereflex.ConfigError; a plain ValueError has none
    key = _cpp_key(field)
    hint = f" (from the key {key})" if key is not None and key != field else ""
    return ConfigError(f"{source}: {e}{hint}", field=key, index=getattr(e, "index", None))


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


def _guidance(base, v):
    """GuidanceConfig from the [guidance] table (r_collision only when given: else 3 r_low in C++)."""
    g = base
    g.enabled = v["guidance.enabled"]
    g.speed_max = _arr(v["guidance.speed_max"])
    g.rejoin_time = v["guidance.rejoin_time"]
    _set_if(g, "r_collision", v, "guidance.r_collision")
    _set_if(g, "force_collision", v, "guidance.force_collision")
    _set_if(g, "moment_collision", v, "guidance.moment_collision")
    g.tool_point = _arr(v["guidance.tool_point"])
    return g


def _localization(model, base, v):
    """TrackingConfig from the [localization] table (enabled: as given, else whether the model has
    collision geometry)."""
    c = base
    c.enabled = v.get("localization.enabled", _models.has_collision_geometry(model))
    c.every = v["localization.every"]
    c.temporal = v["localization.temporal"]
    o = c.options
    o.friction_coefficient = v["localization.friction_coefficient"]
    o.window = v["localization.window"]
    c.options = o
    return c


def _section(obj, v, section, fields):
    """obj with each field set from the key <section>.<field>."""
    for attr in fields:
        setattr(obj, attr, v[f"{section}.{attr}"])
    return obj


def _set_if(obj, attr, v, key, convert=_arr):
    if key in v:
        setattr(obj, attr, convert(v[key]))


def _elastic_config(model, v, specs, declared=(), payloads=()):
    p = _core.ElasticPipelineConfig.defaults(model, v["reaction.strategy"])
    p.joint_rate_hz = v["simulation.joint_rate_hz"]
    p.divider = v["simulation.divider"]
    p.K_I = _arr(v["observer.K_I"])
    p.differentiator_window = v["observer.differentiator_window"]
    p.detection = _detection(model, v)
    p.supervisor = _supervisor(p.supervisor, v)
    p.reference = getattr(_core.ReferenceKind, v["trajectory.reference"])
    p.reaction_delay_ticks = v["reaction.delay_ticks"]
    p.input = _section(p.input, v, "input", _INPUT_KEYS)
    p.classification = _section(p.classification, v, "classification", _CLASSIFIER_KEYS)
    p.guidance = _guidance(p.guidance, v)
    p.localization = _localization(model, p.localization, v)
    p.tau_rate_max = _arr(v["control.tau_rate_max"])
    p.declared = list(declared)
    _set_if(p, "K_R", v, "reaction.K_R")
    gains = p.gains
    for attr in ("B_theta", "D_s", "K_theta", "D_theta"):
        _set_if(gains, attr, v, f"control.{attr}")
    p.gains = gains
    c = _core.SimulationConfig()
    c.pipeline = p
    c.theta_in = _models.posture_to_si(model, v["trajectory.start_deg"])
    c.theta_fin = _models.posture_to_si(model, v["trajectory.end_deg"])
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
    return _set_run(c, v, specs, payloads)


def _set_run(c, v, specs, payloads=()):
    """The fields both simulation configurations share: the contacts, the payloads and the run."""
    c.contacts = list(specs)
    c.payloads = list(payloads)
    c.duration = v["simulation.duration"]
    c.record_every = v["simulation.record_every"]
    c.substeps = v["simulation.substeps"]
    return c


def _read_back_elastic(c, v):
    p = c.pipeline
    v.setdefault("localization.enabled", p.localization.enabled)
    v.setdefault("reaction.K_R", _tuple(p.K_R))
    for attr in ("B_theta", "D_s", "K_theta", "D_theta"):
        v.setdefault(f"control.{attr}", _tuple(getattr(p.gains, attr)))


def _rigid_config(model, v, declared=()):
    c = _core.RigidPipelineConfig.defaults(model)
    c.dt = 1.0 / v["simulation.rate_hz"]
    c.K_I = _arr(v["observer.K_I"])
    c.k_D = v["observer.k_D"]
    c.detection = _detection(model, v)
    c.supervisor = _supervisor(c.supervisor, v)
    _set_if(c, "K_R", v, "reaction.K_R")
    c.input = _section(c.input, v, "input", _INPUT_KEYS)
    c.classification = _section(c.classification, v, "classification", _CLASSIFIER_KEYS)
    c.guidance = _guidance(c.guidance, v)
    c.localization = _localization(model, c.localization, v)
    c.tau_rate_max = _arr(v["control.tau_rate_max"])
    c.declared = list(declared)
    _set_if(c, "tau_dissipation", v, "reaction.tau_dissipation")
    c.eps_dissipation = _arr(v["reaction.eps_dissipation"])
    for attr in ("K_P", "K_D", "K_P_hold", "K_D_hold", "D_fault"):
        _set_if(c, attr, v, f"control.{attr}")
    c.D_reflex = _arr(v["reaction.D_reflex"]) if "reaction.D_reflex" in v else c.K_D
    return c


def _rigid_simulation_config(model, v, specs, declared=(), payloads=()):
    c = _core.RigidSimulationConfig()
    c.pipeline = _rigid_config(model, v, declared)
    c.q_in = _models.posture_to_si(model, v["trajectory.start_deg"])
    c.q_fin = _models.posture_to_si(model, v["trajectory.end_deg"])
    c.cruise_speed = math.radians(v["trajectory.speed_deg_s"])
    c.acceleration = math.radians(v["trajectory.acceleration_deg_s2"])
    c.t_start = v["trajectory.t_start"]
    c.position_noise = _arr(v["sensors.position_noise"])
    c.velocity_noise = _arr(v["sensors.velocity_noise"])
    c.seed = v["simulation.seed"]
    c.friction_viscous = _arr(v["robot.friction.viscous"])
    c.friction_coulomb = _arr(v["robot.friction.coulomb"])
    c.friction_velocity_scale = _arr(v["robot.friction.velocity_scale"])
    return _set_run(c, v, specs, payloads)


def _read_back_rigid(c, v):
    v.setdefault("localization.enabled", c.localization.enabled)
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


def _payload_switch(p: Mapping[str, Any]):
    """The PayloadSwitch of a [[payloads]] table (the inertia from its moments and products)."""
    ixx, iyy, izz = p["inertia"]
    ixy, ixz, iyz = p["inertia_products"]
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)
    return _core.PayloadSwitch(p["t"], p["mass"], np.array(p["com"], dtype=float), inertia, announced=p["announced"],
                               estimate_window=p["estimate_window"], mass_max=p["mass_max"])


def _declared_contact(d: Mapping[str, Any]):
    """The DeclaredContact of a [[declared]] table (the direction as given: the pipeline normalizes
    it when it declares the contact)."""
    c = _core.DeclaredContact()
    c.link = d["link"]
    c.point = np.array(d["point"], dtype=float)
    c.direction = np.array(d["direction"], dtype=float)
    c.cone = math.radians(d["cone_deg"])
    for attr in ("force_max", "t_begin", "t_end", "fit_tolerance"):
        setattr(c, attr, d[attr])
    return c
