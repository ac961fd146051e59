"""Run a simulation described by a TOML configuration (docs/configuration.md).

    safereflex simulate CONFIG [--out DIR]

The whole file is validated first (an error names the file, the key, the value and what was
expected; exit code 2). Then, by simulation.mode:
  elastic  the C++ closed-loop simulator: the ElasticPipeline (r_EJ, detection, supervisor,
           strategies 0-4) on the RK4 elastic-joint plant, sensors and contacts in between
           (safereflex.simulate_elastic);
  rigid    the RigidPipeline (momentum residual, detection, supervisor, reflex, braking) once
           per period against the RK4 RigidPlant, driven from Python (push contacts,
           unmodelled plant friction and measurement noise as configured).
It prints a summary table (detection time, joint, isolated link, peak |r|, peak contact force
and torque, final state) and writes into the output folder (output.dir, or --out):
  traces.npz             every recorded signal (contact i's as contact<i>_<name>)
  summary.json           the summary, the events and the run's facts
  simulation.png         residuals against thresholds, operation state, contact forces
  effective_config.toml  the configuration with every default filled in (loads back unchanged)
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from pathlib import Path

import numpy as np

from .progress import Progress
from . import _core
from . import config as _config
from . import reproduce as _reproduce

DETECTIONS = ("collision", "renewed_contact")


def add_arguments(parser):
    parser.add_argument("config", help="the TOML configuration (docs/configuration.md)")
    parser.add_argument("--out", default=None, help="output folder (default: output.dir of the configuration, "
                                                    "else results/simulate/<config name>)")


def run(args) -> int:
    cfg = _config.load_config(args.config)
    if args.out is not None:
        cfg = cfg.with_output_dir(args.out)
    out = Path(cfg["output.dir"])
    print(f"safereflex simulate: {cfg.source} ({cfg.mode}, model '{cfg.model.name}', {cfg.model.dof} joints, "
          f"{cfg['simulation.duration']:g} s)")
    start = time.monotonic()
    trace = simulate(cfg)
    wall = time.monotonic() - start
    summary = summarize(cfg, trace, wall)
    print_summary(summary)
    write_outputs(cfg, trace, summary, out)
    print(f"\noutput written to {out}")
    return 0


# ---- running ---------------------------------------------------------------------------------

def simulate(cfg) -> dict:
    """Run the configured simulation; returns the trace as simulate_elastic does (the rigid one has
    the same keys where they apply, plus q_d and threshold)."""
    if cfg.mode == "elastic":
        return simulate_elastic(cfg)
    return simulate_rigid(cfg)


def simulate_elastic(cfg, progress=None, plant_model=None) -> dict:
    """safereflex.simulate_elastic in a worker thread (it releases the GIL) with an elapsed-time display.
    plant_model: the arm the plant simulates when it differs from cfg.model (model error)."""
    sim_cfg = cfg.simulation_config()
    result: dict = {}

    def work():
        try:
            result["trace"] = _core.simulate_elastic(cfg.model, sim_cfg, plant_model)
        except BaseException as e:  # noqa: BLE001 - re-raised in the caller's thread
            result["error"] = e

    progress = progress or Progress("  simulating (elastic, C++)")
    worker = threading.Thread(target=work, daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(timeout=0.25)
        progress.update()
    progress.done()
    if "error" in result:
        raise result["error"]
    return result["trace"]


def push_shape(spec, t):
    """s(t) of a push (sim/contact.hpp): raised-cosine ramps over [t0, t1]."""
    if t < spec.t0 or t > spec.t1:
        return 0.0
    if spec.ramp > 0.0 and t < spec.t0 + spec.ramp:
        return 0.5 * (1.0 - math.cos(math.pi * (t - spec.t0) / spec.ramp))
    if spec.ramp > 0.0 and t > spec.t1 - spec.ramp:
        return 0.5 * (1.0 - math.cos(math.pi * (spec.t1 - t) / spec.ramp))
    return 1.0


def simulate_rigid(cfg, progress=None, plant_model=None) -> dict:
    """The RigidPipeline once per period dt against the RK4 RigidPlant (as tests/python's rigid
    closed loops do): measure (true state plus noise), tick (with the torque applied over the last
    period), then step the plant by dt with the command and the external torque held: the push
    forces evaluated at mid-period, J_v^T F with J_v at the period's start, minus the unmodelled
    friction of the period's start velocity. The arm starts at rest at trajectory.start_deg.
    plant_model: the plant's own model (model error, as safereflex tune makes it: other masses, a
    payload; same chain); the pipeline and the contact geometry keep cfg.model. Default cfg.model."""
    model, v = cfg.model, cfg.values
    n = model.dof
    if plant_model is not None and plant_model.dof != n:
        raise ValueError(f"plant_model has {plant_model.dof} joints, the configuration's model {n}")
    pcfg = cfg.rigid_pipeline_config()
    pipe = _core.RigidPipeline(model, pcfg)
    dt = pcfg.dt
    plant = _core.RigidPlant(model if plant_model is None else plant_model, substeps=v["simulation.substeps"] or 8)
    traj = _core.TrapezoidProfile(*cfg.trajectory())
    q0 = traj.sample(0.0)[0]
    plant.set_state(q0, np.zeros(n))
    specs = cfg.contact_specs()
    rng = np.random.default_rng(v["simulation.seed"])
    pos_noise, vel_noise = np.array(v["sensors.position_noise"]), np.array(v["sensors.velocity_noise"])
    viscous, coulomb = np.array(v["robot.friction.viscous"]), np.array(v["robot.friction.coulomb"])
    scale = np.array(v["robot.friction.velocity_scale"])
    ticks = int(round(v["simulation.duration"] / dt))
    every = v["simulation.record_every"]
    samples = ticks // every + 1
    rec = {k: np.zeros((samples, n)) for k in ("q", "qd", "q_d", "tau_cmd", "r", "threshold", "tau_K")}
    rec.update(t=np.zeros(samples), tick=np.zeros(samples, np.int64), state=np.zeros(samples, np.uint8),
               collision=np.zeros(samples, bool), isolated_link=np.zeros(samples, np.int64))
    contacts = [{"label": s.label, "kind": "push", "force": np.zeros((samples, 3)), "probe": np.zeros((samples, 3)),
                 "other": np.zeros((samples, 3)), "penetration": np.zeros(samples), "touching": np.zeros(samples, bool),
                 "tau_K": np.zeros((samples, n))} for s in specs]
    events: list = []
    tau = _core.Dynamics(model).gravity(q0)
    progress = progress or Progress("  simulating (rigid)")
    for k in range(ticks + 1):
        t = k * dt
        q_d, qd_d, qdd_d = traj.sample(t)
        q, qd = plant.q, plant.qd
        q_meas = q + rng.normal(0.0, 1.0, n) * pos_noise if pos_noise.any() else q
        qd_meas = qd + rng.normal(0.0, 1.0, n) * vel_noise if vel_noise.any() else qd
        out = pipe.tick(q_meas, qd_meas, tau, q_d=q_d, qd_d=qd_d, qdd_d=qdd_d)
        tau = out.tau_cmd
        tau_K = np.zeros(n)
        per_contact = []
        for s in specs:
            F = push_shape(s, t + 0.5 * dt) * np.asarray(s.force)
            tk = _core.point_jacobian(model, q, s.body, s.point)[3:].T @ F if F.any() else np.zeros(n)
            tau_K += tk
            per_contact.append((F, tk))
        if k % every == 0:
            i = k // every
            rec["t"][i], rec["tick"][i] = t, k
            for key, val in (("q", q), ("qd", qd), ("q_d", q_d), ("tau_cmd", tau), ("r", out.r),
                             ("threshold", out.threshold), ("tau_K", tau_K)):
                rec[key][i] = val
            rec["state"][i], rec["collision"][i], rec["isolated_link"][i] = int(out.state), out.collision, out.isolated_link
            for s, c, (F, tk) in zip(specs, contacts, per_contact):
                p = _core.point_position(model, q, s.body, s.point)
                c["force"][i], c["probe"][i], c["other"][i], c["touching"][i], c["tau_K"][i] = F, p, p, F.any(), tk
        if k % 100 == 0:
            events += pipe.events()
            progress.update(k / max(ticks, 1))
        if k == ticks:
            break
        friction = viscous * qd + coulomb * np.tanh(qd / scale)
        plant.step(dt, tau, tau_K - friction)
    events += pipe.events()
    progress.done()
    state_names = [str(s).split(".")[-1] for s in (_core.OperationState.normal, _core.OperationState.reflex,
                                                   _core.OperationState.dissipation, _core.OperationState.stopped,
                                                   _core.OperationState.fault)]
    return {**rec, "state_names": state_names, "contacts": contacts, "events": events,
            "events_dropped": pipe.events_dropped, "joint_dt": dt, "record_every": every,
            "substeps": v["simulation.substeps"] or 8}


# ---- the summary -----------------------------------------------------------------------------

def _name(x):
    return str(x).split(".")[-1]


def summarize(cfg, trace, wall_s=None) -> dict:
    """What a person looks at first: detection (time, joint, isolated link), peak |r|, per contact
    its first touch, peak force and torque, and the final state; times in s from the start."""
    model = cfg.model
    t, r = np.asarray(trace["t"]), np.asarray(trace["r"])
    names = list(trace["state_names"])
    state = np.asarray(trace["state"])
    events = [{k: (_name(x) if k in ("from", "to") else x) for k, x in e.items()} for e in trace["events"]]
    for e in events:
        e["t_s"] = e["tick"] * trace["joint_dt"]
    detections = [e for e in events if e["cause"] in DETECTIONS]
    contacts = []
    for c in trace["contacts"]:
        touching = np.asarray(c["touching"], bool)
        force = np.linalg.norm(np.asarray(c["force"]), axis=1)
        tau_K = np.abs(np.asarray(c["tau_K"]))
        j = int(np.unravel_index(np.argmax(tau_K), tau_K.shape)[1]) if tau_K.size else 0
        contacts.append({"label": c["label"], "kind": c["kind"],
                         "first_touch_s": float(t[np.argmax(touching)]) if touching.any() else None,
                         "peak_force_N": float(force.max()) if force.size else 0.0,
                         "final_force_N": float(force[-1]) if force.size else 0.0,
                         "peak_torque_Nm": float(tau_K.max()) if tau_K.size else 0.0, "peak_torque_joint": j})
    touches = [c["first_touch_s"] for c in contacts if c["first_touch_s"] is not None]
    first_touch = min(touches) if touches else None
    det = detections[0] if detections else None
    jr = int(np.unravel_index(np.argmax(np.abs(r)), r.shape)[1])
    visited = []
    for s in state:
        if names[s] not in visited:
            visited.append(names[s])
    episode_link, exact = (None, True) if det is None else _episode_isolation(cfg, trace, det["t_s"])
    link = lambda i: None if i is None or i < 0 else {"index": int(i), "name": model.link_names[i]}
    joint = lambda i: None if i is None or i < 0 else {"index": int(i), "name": model.joint_names[i]}
    return {
        "config": cfg.source, "mode": cfg.mode, "model": model.name, "dof": model.dof,
        "duration_s": float(cfg["simulation.duration"]), "samples": int(t.size),
        "wall_time_s": None if wall_s is None else float(wall_s),
        "detected": det is not None,
        "detection_time_s": None if det is None else float(det["t_s"]),
        "detection_delay_s": None if det is None or first_touch is None else float(det["t_s"] - first_touch),
        "detection_joint": None if det is None else joint(det["joint"]),
        "isolated_link": None if det is None else link(det["isolated_link"]),
        "isolated_link_episode": link(episode_link), "isolated_link_episode_exact": exact,
        "detections": len(detections),
        "first_contact_s": first_touch,
        "peak_abs_r_Nm": float(np.abs(r).max()), "peak_r_joint": joint(jr),
        "contacts": contacts,
        "final_state": names[int(state[-1])], "states_visited": visited,
        "events": events, "events_dropped": int(trace["events_dropped"]),
    }


def _episode_isolation(cfg, trace, t_det):
    """(15) over the whole episode: the highest joint over threshold from the detection until the
    collision flag drops (the event reports it at the detection instant), by the detector itself
    (safereflex.detect over the episode's recorded residual, min_samples 1). Against the recorded
    thresholds r_th when the trace has them (exact), else the static r_low (exact unless a dynamic
    threshold is configured)."""
    t = np.asarray(trace["t"])
    k0 = int(np.searchsorted(t, t_det - 1e-12))
    flag = np.asarray(trace["collision"], bool)[k0:]
    k1 = k0 + (int(np.argmin(flag)) if not flag.all() else flag.size)
    k1 = max(k1, k0 + 1)
    r = np.asarray(trace["r"], dtype=float)[k0:k1]
    r_low = np.asarray(cfg["thresholds.r_low"], dtype=float)
    recorded = "threshold" in trace
    r_th = np.asarray(trace["threshold"], dtype=float)[k0:k1] if recorded else np.broadcast_to(r_low, r.shape)
    config = _core.DetectionConfig()
    config.r_low = r_th[0]  # min_samples 1: every sample over threshold is in some episode of the detector
    link = int(_core.detect(t[k0:k1], r, config, r_low=r_th)["isolated_link"].max())
    dynamic = cfg["thresholds.model_uncertainty"] > 0 or any(cfg["thresholds.k_qd"]) or any(cfg["thresholds.k_qdd"])
    return (link if link >= 0 else None), recorded or not dynamic


def _fmt(x, unit="", digits=3):
    return "–" if x is None else f"{x:.{digits}f}{unit}"


def print_summary(s, out=None):
    out = out or sys.stdout
    who = lambda d: "–" if d is None else f"{d['index']} ({d['name']})"
    wall = "" if s["wall_time_s"] is None else f" in {s['wall_time_s']:.1f} s"
    rows = [
        ("simulated", f"{s['duration_s']:g} s, {s['samples']} samples{wall}"),
        ("first contact", _fmt(s["first_contact_s"], " s")),
        ("detection", "none" if not s["detected"] else f"{_fmt(s['detection_time_s'], ' s')}"
         + ("" if s["detection_delay_s"] is None else f" ({1e3 * s['detection_delay_s']:.1f} ms after the first contact)")),
        ("joint (0-based)", who(s["detection_joint"])),
        ("isolated link", f"{who(s['isolated_link'])} at detection, {who(s['isolated_link_episode'])} over the "
                          "episode" + ("" if s["isolated_link_episode_exact"] else " (static thresholds)")
         if s["detected"] else "–"),
        ("detections", str(s["detections"])),
        ("peak |r|", f"{s['peak_abs_r_Nm']:.2f} N m at joint {who(s['peak_r_joint'])}"),
        ("final state", f"{s['final_state']} (visited: {', '.join(s['states_visited'])})"),
    ]
    print("", file=out)
    for k, val in rows:
        print(f"  {k:<18}{val}", file=out)
    if s["contacts"]:
        print(f"\n  {'contact':<20}{'kind':<11}{'first touch':>12}{'peak |F| N':>12}{'final |F| N':>12}"
              f"{'peak |tau_K| N m':>18}", file=out)
        for c in s["contacts"]:
            print(f"  {c['label'][:19]:<20}{c['kind']:<11}{_fmt(c['first_touch_s'], ' s'):>12}{c['peak_force_N']:>12.1f}"
                  f"{c['final_force_N']:>12.1f}{c['peak_torque_Nm']:>12.2f} (j{c['peak_torque_joint']})", file=out)
    else:
        print("\n  no contacts", file=out)


# ---- the output folder -------------------------------------------------------------------------

def write_outputs(cfg, trace, summary, out: Path):
    out.mkdir(parents=True, exist_ok=True)
    if cfg["output.traces"]:
        _reproduce.save_trace(trace, out / "traces.npz")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "effective_config.toml").write_text(cfg.to_toml())
    if cfg["output.plot"]:
        try:
            plot(cfg, trace, summary, out / "simulation.png")
        except ImportError:
            print("matplotlib is not installed: no figure (pip install 'safereflex[plots]')", file=sys.stderr)


def plot(cfg, trace, summary, path):
    """Residuals with the thresholds of the most loaded joint, the operation state, contact forces."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, r = np.asarray(trace["t"]), np.asarray(trace["r"])
    if "threshold" in trace:
        th, th_label = np.asarray(trace["threshold"]), "threshold"
    else:
        th, th_label = np.broadcast_to(np.asarray(cfg["thresholds.r_low"]), r.shape), "static threshold r_low"
    det = summary["detection_joint"]
    j = det["index"] if det else int(np.argmax(np.max(np.abs(r) / th, axis=0)))
    fig, (ax_r, ax_s, ax_f) = plt.subplots(3, 1, figsize=(9, 8), sharex=True,
                                           gridspec_kw={"height_ratios": [3, 1.2, 2]})
    for i in range(r.shape[1]):
        ax_r.plot(t, r[:, i], lw=1.6 if i == j else 0.8, label=f"r{i + 1}")
    line_color = ax_r.lines[j].get_color()
    ax_r.plot(t, th[:, j], color=line_color, ls="--", lw=0.9, label=f"±{th_label} (joint {j + 1})")
    ax_r.plot(t, -th[:, j], color=line_color, ls="--", lw=0.9)
    ax_r.set_ylabel("residual [N m]")
    ax_r.legend(loc="upper left", fontsize=7, ncol=4)
    ax_s.step(t, np.asarray(trace["state"]), where="post", color="k", lw=1)
    names = list(trace["state_names"])
    ax_s.set_yticks(range(len(names)), names, fontsize=7)
    ax_s.set_ylabel("state")
    if trace["contacts"]:
        for c in trace["contacts"]:
            ax_f.plot(t, np.linalg.norm(np.asarray(c["force"]), axis=1), label=c["label"])
        ax_f.legend(loc="upper left", fontsize=7)
    else:
        ax_f.text(0.5, 0.5, "no contacts", transform=ax_f.transAxes, ha="center", va="center", color="0.5")
    ax_f.set_ylabel("contact force |F| [N]")
    ax_f.set_xlabel("time [s]" + ("  (dotted: detection)" if summary["detected"] else ""))
    for ax in (ax_r, ax_s, ax_f):
        ax.grid(alpha=0.3)
        if summary["detected"]:
            ax.axvline(summary["detection_time_s"], color="r", ls=":", lw=1)
    ax_r.set_title(f"{Path(cfg.source).name}: {cfg.mode} simulation of '{cfg.model.name}'")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
