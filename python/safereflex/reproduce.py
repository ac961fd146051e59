"""The paper's experiments (Sect. V) on the built-in DLR-III-like arm, simulated.

- Balloon: the wrist hits a clamped balloon from above while joints 2 and 4 follow a
  trapezoidal profile on the motor reference theta_d from theta_in to theta_fin, at 10 deg/s
  (slow) and 100 deg/s (fast), with each reaction strategy 0-4 (SPEC.md section 3).
- Human arm: a compliant arm (a mass on a spring) hit between links 4 and 6 at 40, 60 and
  90 deg/s with strategy 3, then a scripted push after the first collision.

`run_all(out_dir)` writes figures, `report.md`, `summary.json`, the traces (NPZ) and the
effective configuration (`config.json`) into out_dir; `safereflex reproduce --out DIR` calls it.

Balloon placement (calibrated once, `calibrate_balloon()`, the result is BALLOON below):
- the probe is the wrist: a sphere of radius 0.06 m about the wrist centre (the origin of the
  body moved by joint 6);
- the contact normal is tilted from the vertical so that the balloon's push loads joint 4: a
  vertical push at the wrist puts only about a tenth of the force on joint 4 in this posture
  (0.11 N m per N, against 0.52 on joint 2). Of the normals within acos(head_on) of the motion's
  reverse (the balloon pushes back mostly against the wrist's motion), it is the one with the
  largest joint-4 torque per newton: with head_on = 0.7 that is 50 deg from the vertical, 0.35 N m
  per N on joint 4 and 0.18 on joint 2;
- the balloon sits where the wrist is at a fraction `path_fraction` of the slow motion, along
  that normal; `path_fraction` is set so that strategy 0 ends pressing with 35 N m at joint 4,
  the paper's figure. Stiffness and damping are a soft Hunt-Crossley law, not calibrated.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

import numpy as np

from . import _core
from . import models as _models
from . import outputs as _outputs
from .delays import detection_delay

THETA_IN_DEG = list(_core.defaults.BALLOON_THETA_IN_DEG)
THETA_FIN_DEG = list(_core.defaults.BALLOON_THETA_FIN_DEG)
SPEEDS_DEG = {"slow": _core.defaults.BALLOON_SLOW_SPEED_DEG, "fast": _core.defaults.BALLOON_FAST_SPEED_DEG}
STRATEGIES = (0, 1, 2, 3, 4)
K_R = {s: _core.defaults.reflex_gain(s) for s in (3, 4)}  # the paper's reflex / admittance gains
WRIST_BODY = 5           # body moved by joint 6: its frame origin is the wrist centre
JOINT4 = 3               # index of joint 4
WINDOW_S = 1.5           # the paper's traces: 1.5 s
BEFORE_IMPACT_S = 0.2    # of which this much before the first contact
RELEASED_NM = 0.5        # contact torque at joint 4 below which the balloon counts as released
BUS_DELAY_TICKS = 15     # the paper's 4-6 ms high-level -> joint delay: 5 ms at 3 kHz
# what run_all writes into its folder (an earlier run's are removed first)
FILES = ("report.md", "summary.json", "human_arm.json", "config.json", "balloon_*_r4_qd4.png", "balloon_*_contact.png",
         "human_arm.png", "traces/balloon_*.npz", "traces/human_arm_*.npz")


@dataclasses.dataclass
class Balloon:
    """Where the balloon is and how it responds (world frame, SI units)."""

    path_fraction: float = 0.6885    # the wrist touches it at this fraction of the slow motion (calibrated)
    head_on: float = 0.7             # the normal is within acos(head_on) of the reversed motion
    radius: float = 0.15             # [m]
    probe_radius: float = 0.06       # wrist sphere [m]
    stiffness: float = 1.0e4         # Hunt-Crossley k [N/m^p]
    exponent: float = 1.5            # p
    damping: float = 0.5             # c [s/m]

    def geometry(self, model):
        """(centre, normal, wrist point at first touch) in the world frame."""
        theta_in, theta_fin = np.radians(THETA_IN_DEG), np.radians(THETA_FIN_DEG)
        q_touch = theta_in + self.path_fraction * (theta_fin - theta_in)
        p = _core.point_position(model, q_touch, WRIST_BODY)
        J = _core.point_jacobian(model, q_touch, WRIST_BODY, np.zeros(3))[3:]
        v = J @ (theta_fin - theta_in)
        v /= np.linalg.norm(v)
        # candidate unit normals on a 1-degree grid; keep those within acos(head_on) of -v and take
        # the one whose push loads joint 4 the most (tau_4 = J_4 . n per newton, against the motion)
        th, ph = np.meshgrid(np.radians(np.arange(0, 181)), np.radians(np.arange(0, 360)), indexing="ij")
        n = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1).reshape(-1, 3)
        allowed = n @ v <= -self.head_on
        normal = n[allowed][np.argmax(-(n[allowed] @ J[:, JOINT4]))]
        centre = p - (self.radius + self.probe_radius) * normal
        return centre, normal, p

    def tilt_deg(self, model):
        """The contact normal's angle from the vertical [deg]."""
        return math.degrees(math.acos(self.geometry(model)[1][2]))

    def contact(self, model):
        centre, _, _ = self.geometry(model)
        c = _core.ContactSpec.balloon(
            centre=centre, radius=self.radius, stiffness=self.stiffness, exponent=self.exponent,
            damping=self.damping, body=WRIST_BODY, point=np.zeros(3), probe_radius=self.probe_radius)
        c.label = "balloon"
        return c


BALLOON = Balloon()


def balloon_config(model, speed: str, strategy: int, balloon: Balloon = BALLOON, duration: float | None = None,
                   sensors: bool = True):
    """The simulation configuration of one balloon run."""
    if speed not in SPEEDS_DEG:
        raise ValueError(f"speed: expected one of {sorted(SPEEDS_DEG)}, got {speed!r}")
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy: expected 0..4, got {strategy!r}")
    cfg = _core.SimulationConfig.defaults(model, strategy)
    cfg.cruise_speed = math.radians(SPEEDS_DEG[speed])
    cfg.pipeline.K_R = np.full(model.dof, K_R.get(strategy, 0.0))
    cfg.pipeline.reaction_delay_ticks = BUS_DELAY_TICKS
    cfg.contacts = [balloon.contact(model)]
    if sensors:
        cfg.sensors = _core.SensorConfig.typical(model)
    # long enough for the window after the impact, and for strategy 0 to end its motion pressing
    cfg.duration = duration if duration is not None else _default_duration(cfg, balloon)
    return cfg


def _motion_time(cfg):
    theta_in, theta_fin = np.asarray(cfg.theta_in), np.asarray(cfg.theta_fin)
    path = np.abs(theta_fin - theta_in).max()
    v, a = cfg.cruise_speed, cfg.acceleration
    v = min(v, math.sqrt(a * path))
    return cfg.t_start + path / v + v / a


def _default_duration(cfg, balloon):
    t_touch = cfg.t_start + balloon.path_fraction * (_motion_time(cfg) - cfg.t_start)
    return max(_motion_time(cfg) + 0.5, t_touch + WINDOW_S + 0.3)


def config_dict(cfg) -> dict:
    """The effective configuration of one run, as plain JSON-able data."""
    p = cfg.pipeline
    arr = lambda v: [float(x) for x in np.asarray(v)]
    contact = lambda c: {"label": c.label, "kind": str(c.kind).split(".")[-1], "body": c.body, "point": arr(c.point),
                         "probe_radius": c.probe_radius, "centre": arr(c.centre), "radius": c.radius,
                         "stiffness": c.stiffness, "exponent": c.exponent, "damping": c.damping, "mass": c.mass,
                         "anchor_stiffness": c.anchor_stiffness, "anchor_damping": c.anchor_damping,
                         "force": arr(c.force), "t0": c.t0, "t1": c.t1, "ramp": c.ramp}
    return {
        "theta_in_rad": arr(cfg.theta_in), "theta_fin_rad": arr(cfg.theta_fin), "cruise_speed_rad_s": cfg.cruise_speed,
        "acceleration_rad_s2": cfg.acceleration, "t_start_s": cfg.t_start, "duration_s": cfg.duration,
        "pipeline": {"joint_rate_hz": p.joint_rate_hz, "divider": p.divider, "strategy": int(p.strategy),
                     "reaction_delay_ticks": p.reaction_delay_ticks, "K_I": arr(p.K_I), "K_R": arr(p.K_R),
                     "r_low_Nm": arr(p.detection.r_low), "r_stop_Nm": p.supervisor.r_stop,
                     "gains": {k: arr(getattr(p.gains, k)) for k in ("B_theta", "D_s", "K_theta", "D_theta")},
                     "hold_gains": {k: arr(getattr(p.hold_gains, k)) for k in ("B_theta", "D_s", "K_theta", "D_theta")}},
        "sensors": {"encoder_counts": cfg.sensors.encoder_counts, "torque_noise_Nm": arr(cfg.sensors.torque_noise),
                    "torque_bias_Nm": arr(cfg.sensors.torque_bias), "delay_ticks": cfg.sensors.delay_ticks,
                    "seed": cfg.sensors.seed},
        "contacts": [contact(c) for c in cfg.contacts],
    }


def simulate(model, cfg):
    """Run the C++ simulator (GIL released); returns its trace as a dict of arrays."""
    return _core.simulate_elastic(model, cfg)


# ---- measures of one run --------------------------------------------------------------------

def balloon_metrics(trace, speed: str, strategy: int) -> dict:
    """The summary of one balloon run (the fields of summary.json), times from the trace window start."""
    t = np.asarray(trace["t"])
    contact = trace["contacts"][0]
    touching = np.asarray(contact["touching"], bool)
    tau4 = np.abs(np.asarray(contact["tau_K"])[:, JOINT4])
    force = np.linalg.norm(np.asarray(contact["force"]), axis=1)
    pen = np.asarray(contact["penetration"])
    r4 = np.asarray(trace["r"])[:, JOINT4]
    qd4 = np.asarray(trace["qd"])[:, JOINT4]
    q4 = np.asarray(trace["q"])[:, JOINT4]
    first_touch = int(np.argmax(touching)) if touching.any() else None
    t, t0, window = _window(trace)
    rel = lambda k: None if k is None else float(t[k] - t0)
    det = next((e for e in trace["events"] if e["cause"] == "collision"), None)
    k_det = None if det is None else int(np.searchsorted(t, det["tick"] * trace["joint_dt"]))
    # a detection before the balloon is touched is a false alarm, not a negative delay
    delay = detection_delay([] if det is None else [det["tick"] * trace["joint_dt"]],
                            None if first_touch is None else t[first_touch])
    out = {
        "experiment": "balloon", "speed": speed, "strategy": strategy,
        "detected_at_s": rel(k_det), "first_contact_s": rel(first_touch),
        "false_alarm": delay["false_alarms"] > 0, "detection_delay_s": delay["delay_s"],
        "first_reversal_s": None, "contact_released_at_s": None, "contact_lost_at_s": None,
        "peak_r4_Nm": float(np.abs(r4[window]).max()), "final_r4_Nm": float(abs(r4[window][-1])),
        "peak_contact_torque4_Nm": float(tau4[window].max()), "final_contact_torque4_Nm": float(tau4[window][-1]),
        "peak_contact_force_N": float(force[window].max()), "final_contact_force_N": float(force[window][-1]),
        "max_penetration_m": float(max(pen[window].max(), 0.0)), "back_travel4_deg": 0.0,
    }
    last = int(np.nonzero(window)[0][-1])
    if k_det is not None:
        # first sign change of qd4 after detection (the approach moves joint 4 forward, qd4 > 0)
        after = np.arange(k_det, last + 1)
        rev = after[qd4[after] < 0]
        out["first_reversal_s"] = rel(int(rev[0])) if rev.size else None
        # largest retraction of joint 4 from its furthest point after detection
        q_after = q4[after]
        out["back_travel4_deg"] = float(np.degrees(np.max(np.maximum.accumulate(q_after) - q_after)))
        lost = after[~touching[after]]
        out["contact_lost_at_s"] = rel(int(lost[0])) if lost.size else None
    if first_touch is not None:
        # from when the joint-4 contact torque stays below RELEASED_NM to the end of the window
        above = np.nonzero(window & (tau4 >= RELEASED_NM))[0]
        if above.size and above[-1] < last:
            out["contact_released_at_s"] = rel(int(above[-1]) + 1)
    return out


# ---- calibration ----------------------------------------------------------------------------

def calibrate_balloon(model=None, target_Nm: float = 35.0, progress=print) -> Balloon:
    """Place the balloon along the slow path so that strategy 0 ends pressing with target_Nm at
    joint 4 (bisection on path_fraction: the earlier the touch, the deeper the final press)."""
    model = model or _models.lwr3()
    lo, hi = 0.3, 0.98
    best = BALLOON
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        b = dataclasses.replace(BALLOON, path_fraction=mid)
        m = balloon_metrics(simulate(model, balloon_config(model, "slow", 0, b, sensors=False)), "slow", 0)
        final = m["final_contact_torque4_Nm"]
        progress(f"  calibration: path_fraction {mid:.4f} -> final contact torque at joint 4 {final:.2f} N m")
        best = b
        if final > target_Nm:
            lo = mid  # pressing too hard: touch later
        else:
            hi = mid
    return best


# ---- figures and report ------------------------------------------------------------------------

def _window(trace):
    """(t, t0, mask) of the paper's 1.5 s window, from BEFORE_IMPACT_S before the first touch."""
    t = np.asarray(trace["t"])
    touch = np.asarray(trace["contacts"][0]["touching"], bool)
    t0 = (t[np.argmax(touch)] if touch.any() else t[0]) - BEFORE_IMPACT_S
    return t, t0, (t >= t0) & (t <= t0 + WINDOW_S)


def _plot_balloon(traces, speed, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_r, ax_v) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for strategy, (trace, m) in traces.items():
        t, t0, w = _window(trace)
        line, = ax_r.plot(t[w] - t0, np.asarray(trace["r"])[w, JOINT4], label=f"Strategy {strategy}")
        ax_v.plot(t[w] - t0, np.degrees(np.asarray(trace["qd"])[w, JOINT4]), color=line.get_color())
        if m["detected_at_s"] is not None:
            for ax in (ax_r, ax_v):
                ax.axvline(m["detected_at_s"], color=line.get_color(), ls=":", lw=0.8)
    ax_r.set_ylabel("r4 [N m]")
    ax_v.set_ylabel("q̇4 [deg/s]")
    ax_v.set_xlabel("time [s] (dotted: detection)")
    ax_r.set_title(f"Balloon, {speed} impact ({SPEEDS_DEG[speed]:g} deg/s): residual and velocity at joint 4")
    ax_r.legend(loc="best", fontsize=8)
    for ax in (ax_r, ax_v):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    _outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)


def _plot_contact(traces, speed, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_f, ax_t) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for strategy, (trace, m) in traces.items():
        t, t0, w = _window(trace)
        c = trace["contacts"][0]
        ax_f.plot(t[w] - t0, np.linalg.norm(np.asarray(c["force"])[w], axis=1), label=f"Strategy {strategy}")
        ax_t.plot(t[w] - t0, np.abs(np.asarray(c["tau_K"])[w, JOINT4]))
    ax_f.set_ylabel("contact force [N]")
    ax_t.set_ylabel("|contact torque4| [N m]")
    ax_t.set_xlabel("time [s]")
    ax_f.set_title(f"Balloon, {speed} impact: contact force and its torque at joint 4")
    ax_f.legend(loc="best", fontsize=8)
    for ax in (ax_f, ax_t):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    _outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)


def _plot_human(traces, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_f, ax_r, ax_s) = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for v, trace in zip(HUMAN_SPEEDS_DEG, traces):
        t = np.asarray(trace["t"])
        arm = trace["contacts"][0]
        line, = ax_f.plot(t, np.linalg.norm(np.asarray(arm["force"]), axis=1), label=f"{v:g} deg/s")
        if len(trace["contacts"]) > 1:
            ax_f.plot(t, np.linalg.norm(np.asarray(trace["contacts"][1]["force"]), axis=1), color=line.get_color(), ls="--")
        ax_r.plot(t, np.linalg.norm(np.asarray(trace["r"]), axis=1), color=line.get_color())
        ax_s.plot(t, np.asarray(trace["state"]), color=line.get_color())
    ax_f.set_ylabel("force [N]\n(solid: arm, dashed: push)")
    ax_r.set_ylabel("‖r_EJ‖ [N m]")
    ax_s.set_ylabel("state")
    ax_s.set_yticks(range(6), ["normal", "reflex", "dissipation", "stopped", "fault", "guided"])
    ax_s.set_xlabel("time [s]")
    ax_f.set_title("Human arm, strategy 3: the hit, then a scripted push")
    ax_f.legend(loc="best", fontsize=8)
    for ax in (ax_f, ax_r, ax_s):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    _outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)


def save_trace(trace, path):
    """The trace as an NPZ (contact i's arrays as contact<i>_<name>), written atomically."""
    flat = {k: np.asarray(v) for k, v in trace.items() if k not in ("contacts", "events")}
    for i, c in enumerate(trace["contacts"]):
        for k, v in c.items():
            if k not in ("label", "kind"):
                flat[f"contact{i}_{k}"] = np.asarray(v)
    _outputs.save_npz(path, **flat)


def _fmt(x, unit=""):
    return "–" if x is None else f"{x:.3f}{unit}"


def balloon_table(rows):
    head = ("| speed | strategy | detected [s] | delay [ms] | reversal [s] | released [s] | contact lost [s] |"
            " peak r4 [N m] | final r4 [N m] | peak τ4 contact [N m] | final τ4 contact [N m] | peak F [N] |"
            " final F [N] | max δ [mm] | back travel4 [deg] |")
    lines = [head, "|" + "---|" * 15]
    for m in rows:
        delay = ("false alarm" if m["false_alarm"] else "–" if m["detection_delay_s"] is None
                 else f"{1e3 * m['detection_delay_s']:.1f}")
        lines.append(
            f"| {m['speed']} | {m['strategy']} | {_fmt(m['detected_at_s'])} | {delay} | {_fmt(m['first_reversal_s'])} |"
            f" {_fmt(m['contact_released_at_s'])} | {_fmt(m['contact_lost_at_s'])} | {m['peak_r4_Nm']:.1f} |"
            f" {m['final_r4_Nm']:.1f} | {m['peak_contact_torque4_Nm']:.1f} | {m['final_contact_torque4_Nm']:.1f} |"
            f" {m['peak_contact_force_N']:.0f} | {m['final_contact_force_N']:.0f} | {1e3 * m['max_penetration_m']:.1f} |"
            f" {m['back_travel4_deg']:.2f} |")
    return "\n".join(lines)


def check_against_paper(rows) -> list[dict]:
    """Each statement of SPEC section 3, measured: [{'statement', 'holds', 'measured'}]."""
    by = {(m["speed"], m["strategy"]): m for m in rows}
    g = lambda s, k, f: by[(s, k)][f]
    big = lambda x: math.inf if x is None else x
    checks = []

    def add(statement, holds, measured):
        checks.append({"statement": statement, "holds": bool(holds), "measured": measured})

    final0 = g("slow", 0, "final_contact_torque4_Nm")
    add("Strategy 0 ends pressing the balloon with 35 N m at joint 4 (slow; by the calibration)",
        abs(final0 - 35.0) < 5.0, f"{final0:.1f} N m slow, {g('fast', 0, 'final_contact_torque4_Nm'):.1f} N m fast")
    s1, f1 = g("slow", 1, "final_contact_torque4_Nm"), g("fast", 1, "final_contact_torque4_Nm")
    add("Strategy 1 leaves the balloon compressed", s1 > RELEASED_NM and f1 > RELEASED_NM,
        f"final contact torque4 {s1:.2f} N m slow, {f1:.2f} N m fast")
    add("... slightly more after the fast impact", f1 > s1, f"fast − slow = {f1 - s1:+.2f} N m")
    for k in (2, 3, 4):
        # judged by the torque (a floating, damped arm may creep against a vanishing force): the
        # final contact torque at most 5 % of its peak, at both speeds
        fs, ff = g("slow", k, "final_contact_torque4_Nm"), g("fast", k, "final_contact_torque4_Nm")
        ps, pf = g("slow", k, "peak_contact_torque4_Nm"), g("fast", k, "peak_contact_torque4_Nm")
        add(f"Strategy {k} brings the contact torque to zero (final <= 5 % of peak)", fs <= 0.05 * ps and ff <= 0.05 * pf,
            f"final {fs:.2f} of {ps:.1f} N m slow, {ff:.2f} of {pf:.1f} N m fast")
    r = {k: big(g("slow", k, "first_reversal_s")) for k in STRATEGIES}
    add("Slow: strategy 4 reverses fastest", r[4] <= min(r[1], r[2], r[3]),
        "first reversal " + ", ".join(f"S{k} {r[k]:.3f}" for k in (1, 2, 3, 4)) + " s")
    add("Slow: strategy 3 reverses before 2", r[3] < r[2], f"S3 {r[3]:.3f} s, S2 {r[2]:.3f} s")
    b3, b2 = g("slow", 3, "back_travel4_deg"), g("slow", 2, "back_travel4_deg")
    add("Slow: strategy 3 travels back further than 2", b3 > b2, f"S3 {b3:.2f} deg, S2 {b2:.2f} deg")
    rf = {k: big(g("fast", k, "first_reversal_s")) for k in STRATEGIES}
    add("Fast: strategies 1 and 4 reverse fastest", max(rf[1], rf[4]) <= min(rf[2], rf[3]),
        "first reversal " + ", ".join(f"S{k} {rf[k]:.3f}" for k in (1, 2, 3, 4)) + " s")
    # the impact peak, against the stop (strategy 1): strategy 0 has no impact peak, it presses on
    # to its final 35 N m, which every reacting strategy lowers
    p0, p1, p2, p3 = (g("fast", k, "peak_contact_torque4_Nm") for k in (0, 1, 2, 3))
    add("Fast: strategies 2 and 3 do not lower the peak contact torque (vs the stop, strategy 1)",
        min(p2, p3) > 0.95 * p1, f"peak contact torque4 S1 {p1:.1f}, S2 {p2:.1f}, S3 {p3:.1f} N m (S0 presses on to {p0:.1f})")
    l3, l2 = big(g("fast", 3, "contact_released_at_s")), big(g("fast", 2, "contact_released_at_s"))
    add("Fast: strategy 3 releases the contact before 2", l3 < l2, f"S3 {l3:.3f} s, S2 {l2:.3f} s")
    return checks


# ---- human arm ------------------------------------------------------------------------------

HUMAN_FROM_DEG = [90, 45, 0, 90, 0, 0, 0]
HUMAN_TO_DEG = [41.5, 84.5, 0, -10, 0, 0, 0]
HUMAN_SPEEDS_DEG = (40.0, 60.0, 90.0)
HUMAN_BODY = 4           # the forearm between joints 5 and 6 (body moved by joint 5)
HUMAN_PATH_FRACTION = 0.45


def human_config(model, speed_deg: float, push: bool = True, duration: float = 2.5):
    """Strategy 3, from HUMAN_FROM toward HUMAN_TO at speed_deg, a compliant arm in the way of the
    forearm, then (push=True) a scripted push on the forearm 0.6 s after the first contact."""
    cfg = _core.SimulationConfig.defaults(model, 3)
    cfg.theta_in, cfg.theta_fin = np.radians(HUMAN_FROM_DEG), np.radians(HUMAN_TO_DEG)
    cfg.cruise_speed = math.radians(speed_deg)
    cfg.pipeline.K_R = np.full(model.dof, K_R[3])
    cfg.pipeline.reaction_delay_ticks = BUS_DELAY_TICKS
    cfg.sensors = _core.SensorConfig.typical(model)
    q_touch = cfg.theta_in + HUMAN_PATH_FRACTION * (cfg.theta_fin - cfg.theta_in)
    point = np.array([0.0, 0.0, 0.1])  # on the forearm, 0.1 m past joint 5
    p = _core.point_position(model, q_touch, HUMAN_BODY, point)
    v = _core.point_jacobian(model, q_touch, HUMAN_BODY, point)[3:] @ (cfg.theta_fin - cfg.theta_in)
    radius, probe = 0.05, 0.05
    centre = p + (radius + probe) * v / np.linalg.norm(v)  # straight ahead of the motion
    arm = _core.ContactSpec.human_arm(centre=centre, radius=radius, body=HUMAN_BODY, point=point, probe_radius=probe)
    arm.label = "human arm"
    contacts = [arm]
    if push:
        t_touch = cfg.t_start + HUMAN_PATH_FRACTION * (_motion_time(cfg) - cfg.t_start)
        pusher = _core.ContactSpec.push(force=-40.0 * v / np.linalg.norm(v), t0=t_touch + 0.6, t1=t_touch + 1.2,
                                        ramp=0.1, body=HUMAN_BODY, point=point)
        pusher.label = "push"
        contacts.append(pusher)
    cfg.contacts = contacts
    cfg.duration = duration
    return cfg


def human_metrics(trace, speed_deg):
    t = np.asarray(trace["t"])
    arm = trace["contacts"][0]
    force = np.linalg.norm(np.asarray(arm["force"]), axis=1)
    probe_speed = np.linalg.norm(np.gradient(np.asarray(arm["probe"]), t, axis=0), axis=1)
    touch = np.asarray(arm["touching"], bool)
    k0 = int(np.argmax(touch)) if touch.any() else None
    events = trace["events"]
    detections = [e for e in events if e["cause"] in ("collision", "renewed_contact")]
    delay = detection_delay([e["tick"] * trace["joint_dt"] for e in detections], None if k0 is None else t[k0])
    return {
        "experiment": "human_arm", "speed_deg_s": speed_deg,
        "contact_speed_m_s": None if k0 is None else float(probe_speed[k0]),
        "peak_contact_force_N": float(force.max()),
        "detected_at_s": None if not detections else float(detections[0]["tick"] * trace["joint_dt"]),
        "isolated_link_index": None if not detections else int(detections[0]["isolated_link"]),
        "detections": len(detections), "false_alarms": delay["false_alarms"], "detection_delay_s": delay["delay_s"],
        "states": sorted({str(e["to"]).split(".")[-1] for e in events}),
    }


# ---- the whole job ----------------------------------------------------------------------------

def run_all(out_dir, quick: bool = False, progress=print, balloon: Balloon | None = None):
    """Run every experiment and write the report into out_dir; returns the balloon summary rows.
    quick=True: ideal sensors and no human-arm runs (for tests). out_dir is a result folder
    (safereflex.outputs): checked first, FILES of an earlier run removed, each file written
    atomically as its run ends, manifest.json saying whether the whole job completed."""
    with _outputs.ResultFolder(out_dir, "reproduce", FILES) as folder:
        return _run_all(folder.path, quick, progress, balloon)


def _run_all(out, quick, progress, balloon):
    (out / "traces").mkdir(parents=True, exist_ok=True)
    model = _models.lwr3()
    balloon = balloon or BALLOON
    start = time.monotonic()
    rows, traces, configs = [], {"slow": {}, "fast": {}}, {}
    runs = [(s, k) for s in SPEEDS_DEG for k in STRATEGIES]
    for i, (speed, strategy) in enumerate(runs, 1):
        cfg = balloon_config(model, speed, strategy, balloon, sensors=not quick)
        configs[f"balloon_{speed}_s{strategy}"] = config_dict(cfg)
        trace = simulate(model, cfg)
        m = balloon_metrics(trace, speed, strategy)
        rows.append(m)
        traces[speed][strategy] = (trace, m)
        save_trace(trace, out / "traces" / f"balloon_{speed}_s{strategy}.npz")
        progress(f"[{i:2d}/{len(runs)}] balloon {speed:4s} strategy {strategy}: detected "
                 f"{_fmt(m['detected_at_s'], ' s')}, final contact torque4 {m['final_contact_torque4_Nm']:.2f} N m "
                 f"({time.monotonic() - start:.1f} s)")
    for speed in SPEEDS_DEG:
        _plot_balloon(traces[speed], speed, out / f"balloon_{speed}_r4_qd4.png")
        _plot_contact(traces[speed], speed, out / f"balloon_{speed}_contact.png")
    human = []
    if not quick:
        human_traces = []
        for j, v in enumerate(HUMAN_SPEEDS_DEG, 1):
            cfg = human_config(model, v)
            configs[f"human_arm_{v:g}"] = config_dict(cfg)
            trace = simulate(model, cfg)
            human.append(human_metrics(trace, v))
            human_traces.append(trace)
            save_trace(trace, out / "traces" / f"human_arm_{v:g}.npz")
            progress(f"[{j}/{len(HUMAN_SPEEDS_DEG)}] human arm at {v:g} deg/s: contact at "
                     f"{_fmt(human[-1]['contact_speed_m_s'], ' m/s')}, {human[-1]['detections']} detection(s)")
        _plot_human(human_traces, out / "human_arm.png")
    checks = check_against_paper(rows)
    _outputs.write_json(out / "summary.json", rows)
    _outputs.write_json(out / "human_arm.json", human)
    _outputs.write_json(out / "config.json", {"runs": configs, "balloon": dataclasses.asdict(balloon), "quick": quick,
                                              "K_R": K_R, "speeds_deg_s": SPEEDS_DEG,
                                              "theta_in_deg": THETA_IN_DEG, "theta_fin_deg": THETA_FIN_DEG,
                                              "human_from_deg": HUMAN_FROM_DEG, "human_to_deg": HUMAN_TO_DEG})
    _write_report(out, rows, human, checks, balloon)
    progress(f"done in {time.monotonic() - start:.1f} s")
    return rows, human, checks


def _write_report(out, rows, human, checks, balloon):
    lines = ["# The paper's experiments, simulated on the built-in DLR-III-like arm", "",
             "De Luca, Albu-Schäffer, Haddadin, Hirzinger, IROS 2006, Sect. V; see SPEC.md §3.", "",
             f"Balloon: radius {balloon.radius} m, Hunt–Crossley k = {balloon.stiffness:g} N/m^{balloon.exponent:g}, "
             f"c = {balloon.damping} s/m, touched by the wrist at {100 * balloon.path_fraction:.1f} % of the slow path "
             f"with the contact normal {balloon.tilt_deg(_models.lwr3()):.0f}° from the vertical (placement calibrated so that strategy 0 ends at 35 N m).", ""]
    for speed in SPEEDS_DEG:
        lines += [f"## Balloon, {speed} impact ({SPEEDS_DEG[speed]:g} deg/s)", "",
                  f"![r4 and q̇4](balloon_{speed}_r4_qd4.png)", "", f"![contact](balloon_{speed}_contact.png)", ""]
    lines += ["## Summary", "", balloon_table(rows), "", "## Against the paper", "",
              "| statement | holds | measured |", "|---|---|---|"]
    lines += [f"| {c['statement']} | {'yes' if c['holds'] else 'no'} | {c['measured']} |" for c in checks]
    if human:
        lines += ["", "## Human arm (strategy 3, then a scripted push)", "", "![human arm](human_arm.png)", "",
                  "| cruise [deg/s] | contact speed [m/s] | peak force [N] | detected [s] | delay [ms] | isolated link |"
                  " detections | states |",
                  "|---|---|---|---|---|---|---|---|"]
        delay = lambda h: ("false alarm" if h["false_alarms"] else "–" if h["detection_delay_s"] is None
                           else f"{1e3 * h['detection_delay_s']:.1f}")
        link = lambda h: "–" if h["isolated_link_index"] is None else str(h["isolated_link_index"] + 1)  # from 1
        lines += [f"| {h['speed_deg_s']:g} | {_fmt(h['contact_speed_m_s'])} | {h['peak_contact_force_N']:.0f} | "
                  f"{_fmt(h['detected_at_s'])} | {delay(h)} | {link(h)} | {h['detections']} | {', '.join(h['states'])} |"
                  for h in human]
    _outputs.write_text(out / "report.md", "\n".join(lines) + "\n")


def print_summary(rows, checks, out=sys.stdout):
    print(balloon_table(rows), file=out)
    print("\nagainst the paper:", file=out)
    for c in checks:
        print(f"  [{'yes' if c['holds'] else 'no '}] {c['statement']}: {c['measured']}", file=out)
