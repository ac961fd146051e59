"""Run a simulation described by a TOML configuration (docs/configuration.md).

    safereflex simulate CONFIG [--out DIR]

The whole file is validated first (an error names the file, the key, the value and what was
expected; exit code 2). Then, by simulation.mode:
  elastic  the C++ closed-loop simulator: the ElasticPipeline (r_EJ, detection, supervisor,
           strategies 0-4) on the RK4 elastic-joint plant, sensors and contacts in between
           (safereflex.simulate_elastic);
  rigid    the C++ closed loop of the rigid arm: the RigidPipeline (momentum residual,
           detection, supervisor, reflex, braking) once per period against the RK4 RigidPlant,
           with the same contacts, unmodelled plant friction and measurement noise as configured
           (safereflex.simulate_rigid).
Both return traces with the same keys for the shared quantities (the elastic ones add theta,
theta_dot, tau_J, theta_d, tau_J_d).
It prints a summary table (detection time, joint, isolated link, peak |r|, peak contact force
and torque, final state; joints and links numbered from 1, as in the paper) and writes into the
output folder (output.dir, or --out):
  traces.npz             every recorded signal (contact i's as contact<i>_<name>)
  summary.json           the summary, the events and the run's facts (joints as {"index": 0-based,
                         "name": ...}; a detection before the first contact is counted in
                         false_alarms, and detection_delay_s is that of the first detection at
                         or after the contact, never negative; with record_every > 1 the contact
                         counts from the earliest tick it could have begun)
  simulation.png         residuals against thresholds, operation state, contact forces
  contacts.png           the arm at each localised contact, the estimated and the true point and
                         force (when localization is on: by default on a model with collision
                         geometry; docs/localization.md)
  effective_config.toml  the configuration with every default filled in (loads back unchanged)
  manifest.json          what this run wrote and whether it completed (docs/outputs.md)
Before simulating it checks that the output folder can be written and that the trace fits in
the memory available (exit code 2 otherwise). Each file is written atomically; the files of an
earlier run in the folder are removed first (and the removal printed).
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
import types
from pathlib import Path

import numpy as np

from .progress import Progress
from . import _core
from . import contact_plot as _contact_plot
from . import text as _text
from .delays import detection_delay
from . import config as _config
from . import outputs as _outputs
from . import reproduce as _reproduce

DETECTIONS = ("collision", "renewed_contact")
FILES = ("traces.npz", "summary.json", "simulation.png", "contacts.png", "effective_config.toml")  # what write_outputs may write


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
    what = "--out" if args.out is not None else "output.dir"
    out = _outputs.check_folder(out, what)
    check_trace_memory(cfg)
    start = time.monotonic()
    trace = simulate(cfg)
    wall = time.monotonic() - start
    summary = summarize(cfg, trace, wall)
    print_summary(summary)
    with _outputs.ResultFolder(out, "simulate", FILES, what=what):
        write_outputs(cfg, trace, summary, out)
    print(f"\noutput written to {out}")
    return 0


# ---- running ---------------------------------------------------------------------------------

def simulate(cfg) -> dict:
    """Run the configured simulation; returns the trace (safereflex.simulate_elastic's or
    safereflex.simulate_rigid's: the same keys for the shared quantities)."""
    if cfg.mode == "elastic":
        return simulate_elastic(cfg)
    return simulate_rigid(cfg)


def simulate_elastic(cfg, progress=None, plant_model=None) -> dict:
    """safereflex.simulate_elastic in a worker thread (it releases the GIL) with a progress display
    (fraction done and time left, from the simulator's SimulationProgress).
    plant_model: the arm the plant simulates when it differs from cfg.model (model error)."""
    counter = _core.SimulationProgress()
    return _in_worker(lambda: _core.simulate_elastic(cfg.model, cfg.simulation_config(), plant_model, progress=counter),
                      progress or Progress("  simulating (elastic, C++)"), counter)


def simulate_rigid(cfg, progress=None, plant_model=None) -> dict:
    """safereflex.simulate_rigid in a worker thread (it releases the GIL) with a progress display.
    plant_model: the plant's own model (model error, as safereflex tune makes it: other masses, a
    payload; same chain); the pipeline keeps cfg.model. Default cfg.model."""
    counter = _core.SimulationProgress()
    return _in_worker(lambda: _core.simulate_rigid(cfg.model, cfg.rigid_simulation_config(), plant_model,
                                                   progress=counter),
                      progress or Progress("  simulating (rigid, C++)"), counter)


def available_memory():
    """Bytes of memory available to a new allocation (Linux MemAvailable, else the free physical
    pages), None when the system does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def trace_bytes(cfg) -> tuple[int, int]:
    """(samples, bytes) of the trace the configured simulation will return: the samples from the
    duration, the rate and simulation.record_every, the bytes per sample measured on a run of a few
    ticks of the same configuration (every channel, every contact), twice (the C++ trace and its
    NumPy copy coexist while it is handed over)."""
    rate = cfg["simulation.joint_rate_hz"] if cfg.mode == "elastic" else cfg["simulation.rate_hz"]
    every = cfg["simulation.record_every"]
    samples = math.ceil(round(cfg["simulation.duration"] * rate, 6) / every)
    short = cfg.with_values({"simulation.duration": 64 * every / rate})
    run = _core.simulate_elastic if cfg.mode == "elastic" else _core.simulate_rigid
    small = run(cfg.model, short.simulation_config() if cfg.mode == "elastic" else short.rigid_simulation_config())

    def nbytes(x):
        if isinstance(x, dict):
            return sum(nbytes(v) for v in x.values())
        if isinstance(x, (list, tuple)):
            return sum(nbytes(v) for v in x)
        return getattr(x, "nbytes", 0)

    per_sample = nbytes({k: v for k, v in small.items() if k != "events"}) / max(len(small["t"]), 1)
    return samples, int(2 * per_sample * samples)


def check_trace_memory(cfg, copies: int = 1,
                       fix: str = "expected a shorter simulation.duration or a larger simulation.record_every"):
    """Refuse (ValueError naming the keys) a simulation whose trace cannot fit in the memory
    available now, before it runs rather than after (copies: traces held at once, e.g. by workers;
    fix: what the user can change)."""
    avail = available_memory()
    if avail is None:
        return
    samples, need = trace_bytes(cfg)
    if copies * need > avail:
        raise ValueError(
            f"{cfg.source}: simulation.duration = {cfg['simulation.duration']:g} s with simulation.record_every = "
            f"{cfg['simulation.record_every']}: the trace would hold {samples} samples, about "
            f"{copies * need / 1e9:.3g} GB{f' ({copies} at once)' if copies > 1 else ''}, more than the "
            f"{avail / 1e9:.3g} GB of memory available; {fix}")


def _in_worker(run, progress, counter) -> dict:
    """run() (a simulator that releases the GIL) in a worker thread, updating `progress` meanwhile
    with the fraction of `counter` (the SimulationProgress the simulator advances)."""
    result: dict = {}

    def work():
        try:
            result["trace"] = run()
        except BaseException as e:  # noqa: BLE001 - re-raised in the caller's thread
            result["error"] = e

    worker = threading.Thread(target=work, daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(timeout=0.25)
        progress.update(counter.fraction)
    progress.done()
    if "error" in result:
        raise result["error"]
    return result["trace"]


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
    declared = [e for e in events if e["cause"] == "declared_contact"]  # expected: no reaction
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
                         "peak_torque_Nm": float(tau_K.max()) if tau_K.size else 0.0, "peak_torque_joint_index": j})
    touches = [c["first_touch_s"] for c in contacts if c["first_touch_s"] is not None]
    first_touch = min(touches) if touches else None
    det = detections[0] if detections else None
    # the first contact's class (detection/contact_classifier.hpp), from its `classified` event
    cls = next((e for e in events if e["cause"] == "classified"), None)
    # a detection before the first contact is a false alarm, not a negative delay (delays.py); the
    # touch is known to a record interval: it counts from the earliest tick it could have been
    earliest = None
    if first_touch is not None:
        k = int(np.searchsorted(t, first_touch))
        earliest = float(t[k - 1] + trace["joint_dt"]) if k > 0 else first_touch
    delay = detection_delay([e["t_s"] for e in detections], earliest)
    jr = int(np.unravel_index(np.argmax(np.abs(r)), r.shape)[1])
    visited = []
    for s in state:
        if names[s] not in visited:
            visited.append(names[s])
    episode_link = None if det is None else _episode_isolation(trace, det["t_s"])
    link = lambda i: None if i is None or i < 0 else {"index": int(i), "name": model.link_names[i]}
    joint = lambda i: None if i is None or i < 0 else {"index": int(i), "name": model.joint_names[i]}
    return {
        "config": cfg.source, "mode": cfg.mode, "model": model.name, "dof": model.dof,
        "duration_s": float(cfg["simulation.duration"]), "samples": int(t.size),
        "wall_time_s": None if wall_s is None else float(wall_s),
        "detected": det is not None,
        "detection_time_s": None if det is None else float(det["t_s"]),
        "false_alarms": delay["false_alarms"], "first_false_alarm_s": delay["first_false_alarm_s"],
        "detection_after_contact_s": delay["detection_s"], "detection_delay_s": delay["delay_s"],
        "detection_joint": None if det is None else joint(det["joint"]),
        "isolated_link": None if det is None else link(det["isolated_link"]),
        "isolated_link_episode": link(episode_link),
        "detections": len(detections),
        "declared_contacts": [{"t_s": float(e["t_s"]), "isolated_link": link(e["isolated_link"])} for e in declared],
        # the loads of [[payloads]] (an unannounced one is in no event: the pipeline never knew of it)
        "payloads": [{"t_s": float(p["t"]), "mass_kg": float(p["mass"]), "announced": bool(p["announced"]),
                      "estimate_window_s": float(p["estimate_window"])} for p in cfg.payloads],
        # what the pipeline's online estimates gave (the `payload` events after a `payload_estimation`)
        "payload_estimates": _payload_estimates(events),
        "contact_class": None if cls is None else {
            "kind": cls["kind"], "decided_s": float(cls["t_s"]),
            "after_detection_s": None if det is None else float(cls["t_s"] - det["t_s"])},
        "first_contact_s": first_touch,
        "peak_abs_r_Nm": float(np.abs(r).max()), "peak_r_joint": joint(jr),
        "contacts": contacts,
        "contact_estimates": contact_estimates(model, trace),
        "final_state": names[int(state[-1])], "states_visited": visited,
        "events": events, "events_dropped": int(trace["events_dropped"]),
    }


def contact_estimates(model, trace) -> list:
    """Per episode of the collision flag with a contact estimate (the trace's contact_link,
    contact_point, contact_force, made by the pipeline): the estimate against the true contact (the
    simulated contact with the largest force at the sample; its probe centre lies on the force's
    line of action) over the samples of the episode where a true contact acts: the distance from
    the estimated point to the true line of action [m] (median, 90th percentile, largest: the
    largest is at the flag's rise or as the force falls, where the residual lags it) and the force
    error [N] (median and largest), and the estimate at the last such sample where the true force
    is at least half its largest (what contacts.png draws). An episode where nothing
    touched the arm has contact None and its last estimate."""
    flag = np.asarray(trace["collision"], bool)
    links = np.asarray(trace["contact_link"])
    t = np.asarray(trace["t"])
    forces = [np.asarray(c["force"]) for c in trace["contacts"]]
    magnitude = np.stack([np.linalg.norm(f, axis=1) for f in forces]) if forces else np.zeros((0, flag.size))
    rises = np.flatnonzero(flag & ~np.concatenate(([False], flag[:-1])))
    out = []
    for k0 in rises:
        k1 = k0 + (int(np.argmin(flag[k0:])) if not flag[k0:].all() else flag.size - k0)
        ks = k0 + np.flatnonzero(links[k0:k1] >= 0)
        if ks.size == 0:
            continue
        touched = ks[magnitude[:, ks].max(axis=0) > 0] if magnitude.size else ks[:0]
        line, force_error, label = [], [], None
        for k in touched:
            c = int(np.argmax(magnitude[:, k]))
            x, G = np.asarray(trace["contacts"][c]["probe"])[k], forces[c][k]
            u, d = G / np.linalg.norm(G), np.asarray(trace["contact_point"][k]) - x
            line.append(float(np.linalg.norm(d - d.dot(u) * u)))
            force_error.append(float(np.linalg.norm(np.asarray(trace["contact_force"][k]) - G)))
            label = trace["contacts"][c]["label"]
        # the sample drawn: the last one while the true force is at least half its largest
        strong = magnitude[:, touched].max(axis=0) if touched.size else None
        k = int(touched[strong >= 0.5 * strong.max()][-1] if touched.size else ks[-1])
        e = {"t_s": float(t[k]), "sample": k, "link": {"index": int(links[k]), "name": model.link_names[int(links[k])]},
             "point_world_m": np.asarray(trace["contact_point"][k], float).tolist(),
             "force_N": np.asarray(trace["contact_force"][k], float).tolist(), "contact": label}
        if label is not None:
            c = int(np.argmax(magnitude[:, k]))
            e.update(true_point_m=np.asarray(trace["contacts"][c]["probe"])[k].tolist(), true_force_N=forces[c][k].tolist(),
                     samples_compared=len(line), line_error_median_m=float(np.median(line)),
                     line_error_p90_m=float(np.percentile(line, 90)), line_error_max_m=float(np.max(line)), force_error_median_N=float(np.median(force_error)),
                     force_error_max_N=float(np.max(force_error)))
        out.append(e)
    return out


def _episode_isolation(trace, t_det):
    """(15) over the whole episode: the highest joint over threshold from the detection until the
    collision flag drops (the event reports it at the detection instant), from the pipeline's own
    isolated_link in the trace (both simulators record it)."""
    t = np.asarray(trace["t"])
    k0 = int(np.searchsorted(t, t_det - 1e-12))
    flag = np.asarray(trace["collision"], bool)[k0:]
    k1 = k0 + (int(np.argmin(flag)) if not flag.all() else flag.size)
    k1 = max(k1, k0 + 1)
    return int(np.max(np.asarray(trace["isolated_link"])[k0:k1]))


def _fmt(x, unit="", digits=3):
    return "–" if x is None else f"{x:.{digits}f}{unit}"


def _payload_estimates(events) -> list:
    """Each online payload estimate: when it began, and the payload's mass after it (its `payload`
    event) or None when it was dropped or cut short."""
    out, begun = [], None
    for e in events:
        if e["cause"] == "payload_estimation" and e["status"] == "ok":
            begun = e["t_s"]
        elif begun is not None and e["cause"] in ("payload", "payload_estimation"):
            out.append({"began_s": float(begun), "t_s": float(e["t_s"]),
                        "mass_kg": float(e["payload_mass"]) if e["cause"] == "payload" else None})
            begun = None
    return out


def _payload_text(p) -> str:
    how = "told" if p["announced"] else (f"estimated online over {p['estimate_window_s']:g} s"
                                         if p["estimate_window_s"] > 0 else "NOT told")
    return f"{p['mass_kg']:g} kg at {p['t_s']:.3f} s ({how})"


def print_summary(s, out=None):
    """The summary as a person reads it: joints and links numbered from 1, as in the paper (the
    JSON keeps the 0-based "index" beside the name)."""
    out = out or sys.stdout
    who = lambda d, what="joint": "–" if d is None else _text.joint_label(d["index"], {d["index"]: d["name"]}, what)
    wall = "" if s["wall_time_s"] is None else f" in {s['wall_time_s']:.1f} s"
    if not s["detected"]:
        detection = "none"
    else:
        detection = _fmt(s["detection_time_s"], " s")
        if s["false_alarms"]:
            detection += (f", a FALSE ALARM ({s['false_alarms']} detection(s) before the first contact)"
                          if s["first_contact_s"] is not None else ", a FALSE ALARM (nothing touched the arm)")
        if s["detection_delay_s"] is not None:
            detection += (f" ({1e3 * s['detection_delay_s']:.1f} ms after the first contact)" if not s["false_alarms"]
                          else f"; the contact detected at {s['detection_after_contact_s']:.3f} s, "
                               f"{1e3 * s['detection_delay_s']:.1f} ms after it")
    rows = [
        ("simulated", f"{s['duration_s']:g} s, {s['samples']} samples{wall}"),
        ("first contact", _fmt(s["first_contact_s"], " s")),
        ("detection", detection),
        ("detected on", who(s["detection_joint"])),
        ("isolated link", f"{who(s['isolated_link'], 'link')} at detection, {who(s['isolated_link_episode'], 'link')} "
                          "over the episode" if s["detected"] else "–"),
        ("detections", str(s["detections"])),
        ("declared contacts", "–" if not s["declared_contacts"] else
                              ", ".join(f"at {d['t_s']:.3f} s on {who(d['isolated_link'], 'link')}"
                                        for d in s["declared_contacts"]) + " (expected: the task went on)"),
        ("payloads", "–" if not s["payloads"] else ", ".join(_payload_text(p) for p in s["payloads"])),
        ("payload estimates", "–" if not s["payload_estimates"] else
                              ", ".join(f"{e['mass_kg']:.3f} kg at {e['t_s']:.3f} s" if e["mass_kg"] is not None
                                        else f"dropped at {e['t_s']:.3f} s" for e in s["payload_estimates"])),
        ("class", "–" if s["contact_class"] is None else
                  f"{s['contact_class']['kind']}, decided at {s['contact_class']['decided_s']:.3f} s"
                  + ("" if s["contact_class"]["after_detection_s"] is None else
                     f" ({1e3 * s['contact_class']['after_detection_s']:.0f} ms after the detection)")),
        ("localised contact", _estimates_text(s["contact_estimates"], who)),
        ("peak |r|", f"{s['peak_abs_r_Nm']:.2f} N m on {who(s['peak_r_joint'])}"),
        ("final state", f"{s['final_state']} (visited: {', '.join(s['states_visited'])})"),
    ]
    print("", file=out)
    print(_text.table(None, rows, align="<<"), file=out)
    if s["contacts"]:
        head = ("contact", "kind", "first touch [s]", "peak |F| [N]", "final |F| [N]", "peak |tau_K| [N m]", "on")
        cells = [(c["label"], c["kind"], _fmt(c["first_touch_s"]), f"{c['peak_force_N']:.1f}",
                  f"{c['final_force_N']:.1f}", f"{c['peak_torque_Nm']:.2f}",
                  _text.joint_label(c["peak_torque_joint_index"])) for c in s["contacts"]]
        print("", file=out)
        print(_text.table(head, cells, align="<<>>>><"), file=out)
    else:
        print("\n  no contacts", file=out)


def _estimates_text(estimates, who) -> str:
    """The first contact estimate as a line: link, point [mm], |F|, and against the truth."""
    if not estimates:
        return "–"
    e = estimates[0]
    p = ", ".join(f"{1000 * x:.0f}" for x in e["point_world_m"])
    text = f"on {who(e['link'], 'link')} at ({p}) mm, |F| {np.linalg.norm(e['force_N']):.1f} N (at {e['t_s']:.3f} s)"
    if e["contact"] is not None:
        text += (f"; over the contact {1000 * e['line_error_median_m']:.1f} mm (median; 90 %: "
                 f"{1000 * e['line_error_p90_m']:.1f}) from the true line of action, force off by "
                 f"{e['force_error_median_N']:.1f} N (largest {e['force_error_max_N']:.1f})")
    if len(estimates) > 1:
        text += f" (+{len(estimates) - 1} more episode(s) in summary.json)"
    return text


# ---- the output folder -------------------------------------------------------------------------

def write_outputs(cfg, trace, summary, out: Path):
    """FILES into out, each atomically (safereflex.outputs)."""
    out.mkdir(parents=True, exist_ok=True)
    if cfg["output.traces"]:
        _reproduce.save_trace(trace, out / "traces.npz")
    _outputs.write_json(out / "summary.json", summary)
    _outputs.write_text(out / "effective_config.toml", cfg.to_toml())
    if cfg["output.plot"]:  # matplotlib is a dependency: figures are a main output
        plot(cfg, trace, summary, out / "simulation.png")
        if summary["contact_estimates"]:
            items = [(types.SimpleNamespace(contact_link=e["link"]["index"], point_world=e["point_world_m"],
                                            force=e["force_N"]), e["sample"],
                      None if e["contact"] is None else (np.asarray(e["true_point_m"]), np.asarray(e["true_force_N"])))
                     for e in summary["contact_estimates"]]
            _contact_plot.plot_contacts(cfg.model, items, np.asarray(trace["q"]), out / "contacts.png",
                                        f"{Path(cfg.source).name}: {cfg.mode} simulation")


def plot(cfg, trace, summary, path):
    """Residuals with the thresholds of the most loaded joint, the operation state, contact forces."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, r = np.asarray(trace["t"]), np.asarray(trace["r"])
    th, th_label = np.asarray(trace["threshold"]), "threshold"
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
    ax_f.set_xlabel("time [s]" + ("  (dotted: detection; state panel: each contact's class at its decision)"
                                  if summary["detected"] else ""))
    for ax in (ax_r, ax_s, ax_f):
        ax.grid(alpha=0.3)
        if summary["detected"]:
            ax.axvline(summary["detection_time_s"], color="r", ls=":", lw=1)
    # the payload switches: the plant's load from then on (dashed: the pipeline was not told)
    for p in summary["payloads"]:
        ax_r.axvline(p["t_s"], color="0.35", ls="-" if p["announced"] else "--", lw=1)
        ax_r.text(p["t_s"], 0.98, f" payload {p['mass_kg']:g} kg" + ("" if p["announced"] else
                                                                       " (estimated)" if p["estimate_window_s"] > 0
                                                                       else " (not told)"),
                  transform=ax_r.get_xaxis_transform(), fontsize=7, color="0.35", ha="left", va="top")
    # each contact's class at its decision (the `classified` events)
    for e in summary["events"]:
        if e["cause"] == "classified":
            colour = _text.CLASS_COLOURS.get(e["kind"], "0.5")
            ax_s.axvline(e["t_s"], color=colour, lw=1.2)
            ax_s.text(e["t_s"], 1.02, e["kind"], transform=ax_s.get_xaxis_transform(), fontsize=7, color=colour,
                      ha="left", va="bottom")
    ax_r.set_title(f"{Path(cfg.source).name}: {cfg.mode} simulation of '{cfg.model.name}'")
    fig.tight_layout()
    _outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)
