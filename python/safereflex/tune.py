"""Monte Carlo threshold tuning: false alarms against detection delay, per joint (docs/tuning.md).

    safereflex tune CONFIG [--out DIR] [--runs N] [--seed S] [--workers W]

CONFIG is a simulation configuration (docs/configuration.md) with a [tune] table. Each run i
draws its variation from (tune.seed, i) alone: link masses of the plant x (1 +- mass_error),
an unmodelled payload, a cruise speed, a shift of the trajectory, a sensor-noise scale (the
pipeline keeps the nominal model). It then simulates the motion twice, with the same sensor
noise and the detector watching but never reacting (thresholds out of reach): without contacts
(its largest residual per joint: a false alarm for every threshold below it) and with the
[[contacts]] (the first time after the first touch that each joint's residual exceeds a
threshold: the detection delay for every threshold at once). Residual means |r| minus the
dynamic part of the threshold, held min_samples samples in a row. Runs go in parallel over the
cores; each worker process gets the configuration as the parent holds it (with --runs/--seed
and any in-memory change), so the results are bitwise the same whatever the number of workers.
Ctrl-C (or SIGTERM) stops the workers at once (exit code 130, or 143 for SIGTERM); they also die
with the parent if it is killed.

The recommendation per joint is the smallest r_low whose false-alarm rate meets
tune.target_false_alarm_rate with tune.confidence: the one-sided Clopper-Pearson upper bound
of the binomial rate (runs over r_low / runs) must not exceed the target. It prints a table
per joint and writes into the output folder (--out, default results/tune/<config name>; checked
before the runs start, each file written atomically, docs/outputs.md):
  results.json           the recommendation, the curves (false-alarm rate, bound and delay
                         against the threshold) and every run's variation and statistics
  recommendation.toml    [thresholds] r_low = [...] to paste into a configuration; when the runs
                         cannot demonstrate the target, the line is commented out under the reason
  tuning.png             per joint: false-alarm rate and delay against the threshold, the
                         recommendation marked; and false-alarm bound against delay (unless
                         output.plot = false)
  effective_config.toml  the configuration with every default (and --runs/--seed/--workers)
  manifest.json          what this run wrote and whether it completed
Exit codes: 0 the target is demonstrated; 3 the runs completed but are too few to demonstrate
the target (NOT DEMONSTRATED: every file is written, the recommendation commented out); 2 bad
input; 130 interrupted; 1 internal error.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from . import _core
from . import config as _config
from . import models as _models
from . import outputs as _outputs
from . import simulate as _simulate
from . import text as _text
from .delays import detection_delay
from .progress import Progress

# The free and probe runs set every r_low out of reach so that the pipeline never reacts: the
# residual is the one the detector would see up to its first detection, for any threshold.
OUT_OF_REACH = 1.0e6  # [N m]
PAYLOAD_RADIUS = 0.05  # [m] the payload is a solid sphere of this radius
PAYLOAD_LINK = "safereflex_tune_payload"
FILES = ("results.json", "recommendation.toml", "tuning.png", "effective_config.toml")  # what write_outputs writes
EXIT_NOT_DEMONSTRATED = 3  # the exit code when the runs cannot demonstrate the target (docs/tuning.md)


def add_arguments(parser):
    parser.add_argument("config", help="the TOML configuration with a [tune] table (docs/tuning.md)")
    parser.add_argument("--out", default=None, help="output folder (default: results/tune/<config name>)")
    parser.add_argument("--runs", type=int, default=None, help="Monte Carlo runs (overrides tune.runs)")
    parser.add_argument("--seed", type=int, default=None, help="base seed (overrides tune.seed)")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes, 0: os.cpu_count() (overrides tune.workers)")


def run(args) -> int:
    cfg = _config.load_config(args.config)
    overrides = {}
    for key, value, lo in (("tune.runs", args.runs, 1), ("tune.seed", args.seed, 0), ("tune.workers", args.workers, 0)):
        if value is not None:
            if value < lo:
                raise ValueError(f"--{key.split('.')[1]} = {value}: expected an integer >= {lo}")
            overrides[key] = value
    cfg = cfg.with_values(overrides)
    check_tunable(cfg)
    out = Path(args.out) if args.out is not None else Path("results", "tune", Path(cfg.source).name.removesuffix(".toml"))
    out = _outputs.check_folder(out)
    workers = worker_count(cfg)
    _simulate.check_trace_memory(variant_config(cfg, draw_variation(cfg, 0), probe=True), copies=workers,
                                 fix="expected a shorter simulation.duration or fewer --workers (the tuner records "
                                     "every detector sample, whatever simulation.record_every says)")
    runs = cfg["tune.runs"]
    print(f"safereflex tune: {cfg.source} ({cfg.mode}, model '{cfg.model.name}', {runs} runs x 2 simulations of "
          f"{cfg['simulation.duration']:g} s, seed {cfg['tune.seed']}, {workers} worker{'s' * (workers != 1)})")
    if math.isfinite(cfg["thresholds.r_norm"]):
        print(f"  note: thresholds.r_norm = {cfg['thresholds.r_norm']:g} is not tuned; its alarms are not counted")
    start = time.monotonic()
    results = run_all(cfg, workers, Progress(f"  tuning ({runs} runs, {workers} workers)"))
    wall = time.monotonic() - start
    report = analyse(cfg, results)
    report["wall_time_s"], report["workers"] = wall, workers
    print_table(report)
    with _outputs.ResultFolder(out, "tune", FILES):
        write_outputs(cfg, report, out)
    print(f"\n{runs} runs in {wall:.1f} s; output written to {out}")
    if not report["target_demonstrated"]:
        print(f"safereflex tune: the target is NOT DEMONSTRATED with {runs} runs (needs >= "
              f"{report['runs_needed_for_target']}): recommendation.toml holds the thresholds commented out; "
              f"exit code {EXIT_NOT_DEMONSTRATED}", file=sys.stderr)
        return EXIT_NOT_DEMONSTRATED
    return 0


# ---- what can be tuned -----------------------------------------------------------------------

def check_tunable(cfg):
    """What the configuration asks that the tuner cannot do, as a ValueError naming the key."""
    src = cfg.source
    if cfg.mode == "elastic":
        dynamic = cfg["thresholds.model_uncertainty"] > 0 or any(cfg["thresholds.k_qd"]) or any(cfg["thresholds.k_qdd"])
        if dynamic:
            raise ValueError(f"{src}: thresholds.model_uncertainty / k_qd / k_qdd: the elastic trace does not record "
                             "the dynamic threshold; expected them 0 to tune r_low in elastic mode")


def worker_count(cfg) -> int:
    w = cfg["tune.workers"]
    return max(1, min(w if w > 0 else (os.cpu_count() or 1), cfg["tune.runs"]))


# ---- model error: the plant's own model ----------------------------------------------------------

def _chain_source(cfg):
    """(URDF path, base link, tip link, drive file or None) of the configuration's arm."""
    v = cfg.values
    model = cfg.model
    if "robot.urdf" in v:
        return Path(v["robot.urdf"]), v["robot.base"], v["robot.tip"], v.get("robot.drive")
    name = v["robot.builtin"]
    urdf = _models.MODEL_DIR / f"{name}.urdf"
    drive = v.get("robot.drive") or (_models.MODEL_DIR / f"{name}.drive.toml")
    root = ET.parse(urdf).getroot()
    joints = root.findall("joint")
    first = next(j for j in joints if j.get("name") == model.joint_names[0])
    tip = model.link_names[-1]
    while True:  # the built-ins end in massless fixed frames (lwr3_link_7 -> lwr3_flange)
        fixed = [j for j in joints if j.find("parent").get("link") == tip and j.get("type") == "fixed"]
        if len(fixed) != 1:
            break
        tip = fixed[0].find("child").get("link")
    return urdf, first.find("parent").get("link"), tip, drive if model.has_drive else None


def perturbed_urdf(text: str, link_names, tip: str, mass_scale, payload_kg: float, payload_offset) -> str:
    """The URDF with the mass and inertia of body i (link_names[i] and the links fixed to it)
    times mass_scale[i], and a payload sphere (payload_kg, radius PAYLOAD_RADIUS) fixed to the tip
    at payload_offset (link PAYLOAD_LINK, the new tip). Centres of mass stay where they are."""
    root = ET.fromstring(text)
    links = {l.get("name"): l for l in root.findall("link")}
    joints = root.findall("joint")
    for name, s in zip(link_names, mass_scale):
        todo = [name]
        while todo:
            link = links[todo.pop()]
            inertial = link.find("inertial")
            if inertial is not None:
                mass = inertial.find("mass")
                mass.set("value", repr(float(mass.get("value")) * s))
                inertia = inertial.find("inertia")
                if inertia is not None:
                    for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                        inertia.set(k, repr(float(inertia.get(k, "0")) * s))
            todo += [j.find("child").get("link") for j in joints
                     if j.get("type") == "fixed" and j.find("parent").get("link") == link.get("name")]
    payload = ET.SubElement(root, "link", name=PAYLOAD_LINK)
    inertial = ET.SubElement(payload, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(float(payload_kg)))
    i = 0.4 * payload_kg * PAYLOAD_RADIUS ** 2
    ET.SubElement(inertial, "inertia", ixx=repr(i), ixy="0", ixz="0", iyy=repr(i), iyz="0", izz=repr(i))
    joint = ET.SubElement(root, "joint", name=PAYLOAD_LINK + "_joint", type="fixed")
    ET.SubElement(joint, "parent", link=tip)
    ET.SubElement(joint, "child", link=PAYLOAD_LINK)
    ET.SubElement(joint, "origin", xyz=" ".join(repr(float(x)) for x in payload_offset), rpy="0 0 0")
    return ET.tostring(root, encoding="unicode")


def plant_model(cfg, mass_scale, payload_kg: float):
    """The plant's RobotModel of a run: cfg.model with scaled link masses and inertias and a
    payload at the tip (perturbed_urdf), same chain, gravity and drive/friction parameters."""
    urdf, base, tip, drive = _chain_source(cfg)
    text = perturbed_urdf(urdf.read_text(encoding="utf-8"), cfg.model.link_names, tip, mass_scale, payload_kg,
                          cfg["tune.payload_offset"])
    model = _core.RobotModel.from_urdf_string(text, base_link=base, tip_link=PAYLOAD_LINK,
                                              gravity=np.array(cfg["robot.gravity"]))
    return model.with_drive_file(drive) if drive is not None else model


# ---- one run ---------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Variation:
    """What run `index` changes, drawn from (tune.seed, index) in a fixed order."""

    index: int
    mass_scale: tuple      # per body, the plant's mass and inertia factor
    payload_kg: float
    speed_deg_s: float
    offset_deg: tuple      # per joint, added to start and end postures
    noise_scale: float
    noise_seed: int        # sensor-noise seed of both simulations (the same noise up to the touch)

    def as_dict(self):
        return dataclasses.asdict(self)


def draw_variation(cfg, index: int) -> Variation:
    n = cfg.model.dof
    rng = np.random.default_rng([cfg["tune.seed"], index])
    e = cfg["tune.mass_error_percent"] / 100.0
    mass = 1.0 + e * rng.uniform(-1.0, 1.0, n)
    payload = cfg["tune.payload_kg"] * rng.uniform()
    speed = rng.uniform(*cfg["tune.speed_deg_s"])
    offset = np.asarray(cfg["tune.trajectory_offset_deg"]) * rng.uniform(-1.0, 1.0, n)
    noise = rng.uniform(*cfg["tune.noise_scale"])
    seed = int(rng.integers(0, 2 ** 31 - 1))
    return Variation(index, _config._tuple(mass), float(payload), float(speed), _config._tuple(offset), float(noise),
                     seed)


def variant_config(cfg, var: Variation, probe: bool, r_low=None):
    """The configuration of one of the run's simulations: its speed, postures, noise and seed;
    without contacts unless `probe`; r_low out of reach (the pipeline never reacts) unless given
    (then r_stop is lowered below it if need be); r_norm off; every detector sample recorded."""
    n = cfg.model.dof
    off = np.asarray(var.offset_deg)
    changes = {
        "trajectory.start_deg": _config._tuple(np.asarray(cfg["trajectory.start_deg"]) + off),
        "trajectory.end_deg": _config._tuple(np.asarray(cfg["trajectory.end_deg"]) + off),
        "trajectory.speed_deg_s": var.speed_deg_s,
        "simulation.seed": var.noise_seed,
        "thresholds.r_low": (OUT_OF_REACH,) * n if r_low is None else _config._tuple(r_low),
        "thresholds.r_norm": math.inf,
    }
    if r_low is not None:  # the supervisor needs r_stop below every threshold (the configuration's rule)
        changes["supervisor.r_stop"] = min(cfg["supervisor.r_stop"], _core.defaults.r_stop(np.asarray(r_low, float)))
    if cfg.mode == "rigid":
        changes["simulation.record_every"] = 1
        for key in ("sensors.position_noise", "sensors.velocity_noise"):
            changes[key] = _config._tuple(var.noise_scale * np.asarray(cfg[key]))
    else:  # the detector runs on every divider-th joint tick, tick 0 first: one sample each
        changes["simulation.record_every"] = cfg["simulation.divider"]
        changes["sensors.torque_noise"] = _config._tuple(var.noise_scale * np.asarray(cfg["sensors.torque_noise"]))
    return cfg.with_values(changes, contacts=None if probe else ())


def simulate_variant(cfg, var: Variation, probe: bool, r_low=None) -> dict:
    """Simulate one of the run's motions (the plant with the run's model error)."""
    vcfg = variant_config(cfg, var, probe, r_low)
    silent = Progress("", after=math.inf)
    plant = plant_model(cfg, var.mass_scale, var.payload_kg)
    if cfg.mode == "elastic":
        return _simulate.simulate_elastic(vcfg, progress=silent, plant_model=plant)
    return _simulate.simulate_rigid(vcfg, progress=silent, plant_model=plant)


def motion(trace) -> dict:
    """What the detector saw in a simulated motion: t (S,) [s], r (S, n) and the dynamic part of
    the thresholds (S, n) [N m] at each detector sample: the recorded r_th minus its static part
    OUT_OF_REACH (both simulators record the thresholds in force)."""
    r = np.asarray(trace["r"], dtype=float)
    dynamic = np.asarray(trace["threshold"], dtype=float) - OUT_OF_REACH
    return {"t": np.asarray(trace["t"], dtype=float), "r": r, "dynamic": dynamic}


def _detect(mo, r_low, m: int, release_fraction: float):
    """safereflex.detect over the motion with static thresholds r_low (n,) plus its dynamic part."""
    r_th = mo["dynamic"] + np.asarray(r_low, dtype=float)
    config = _core.DetectionConfig()
    config.r_low, config.min_samples, config.release_fraction = r_th[0], m, release_fraction
    return _core.detect(mo["t"], mo["r"], config, r_low=r_th)


def joint_levels(mo, m: int) -> np.ndarray:
    """(S, n): the largest static r_low that joint j alone exceeds for m samples in a row ending at
    k (-inf for k < m - 1), by the detector itself: its margin (the least |r_j| - r_th,j over the m
    samples) with any static part (1 N m here) added back."""
    base = np.ones(mo["r"].shape[1])
    return _detect(mo, base, m, 0.5)["margin"] + base


def first_alarm(mo, r_low, m: int, start: int = 0):
    """The detector's rule for the whole arm with static thresholds r_low (plus the dynamic part):
    the first sample k >= start that ends m samples in a row on which some joint is over; None when
    there is none. safereflex.detect with release_fraction = 1, whose flag is up exactly on the
    samples that end m over samples in a row."""
    hits = alarms(mo, r_low, m)
    hits = hits[hits >= start]
    return int(hits[0]) if hits.size else None


def alarms(mo, r_low, m: int) -> np.ndarray:
    """Every sample that ends m samples in a row on which some joint is over (first_alarm's rule)."""
    return np.flatnonzero(_detect(mo, r_low, m, 1.0)["collision"])


def first_touch_index(trace):
    touching = [np.asarray(c["touching"], bool) for c in trace["contacts"]]
    firsts = [int(np.argmax(t)) for t in touching if t.any()]
    return min(firsts) if firsts else None


def run_one(cfg, index: int) -> dict:
    """Run `index`: its variation; per joint the free motion's largest joint_levels exceedance
    (a false alarm for every r_low below it) and the records (delay after the first touch [s],
    running maximum of the exceedance) from which the delay for any r_low follows (the first
    record whose value exceeds it); and both motions (the whole arm's rule couples the joints
    when min_samples > 1: `arm` evaluates it once the thresholds are known)."""
    m = cfg["thresholds.min_samples"]
    var = draw_variation(cfg, index)
    free = motion(simulate_variant(cfg, var, probe=False))
    result = {"variation": var.as_dict(), "free_max": _config._tuple(joint_levels(free, m).max(axis=0)),
              "onset_s": None, "records": None, "free_motion": free, "probe_motion": None, "touch_index": None}
    if cfg.contacts:
        trace = simulate_variant(cfg, var, probe=True)
        k0 = first_touch_index(trace)
        if k0 is not None:
            probe = motion(trace)
            t = probe["t"]
            e = joint_levels(probe, m)[k0:]
            running = np.maximum.accumulate(e, axis=0)
            records = []
            for j in range(e.shape[1]):
                idx = np.concatenate([[0], np.flatnonzero(running[1:, j] > running[:-1, j]) + 1])
                records.append((_config._tuple(t[k0 + idx] - t[k0]), _config._tuple(running[idx, j])))
            result.update(onset_s=float(t[k0]), records=records, probe_motion=probe, touch_index=k0)
    return result


def arm(cfg, result, r_low):
    """The whole arm with thresholds r_low, by the detector's own rule: (false alarm in the free
    motion, detection delay of the probe [s] or None)."""
    m = cfg["thresholds.min_samples"]
    alarm = first_alarm(result["free_motion"], r_low, m) is not None
    probe = result["probe_motion"]
    if probe is None:
        return alarm, None
    # an alarm of the probe before its first touch is the free motion's false alarm (the same
    # motion and noise up to the touch), not a negative delay: the delay is the first at or after it
    t = probe["t"]
    return alarm, detection_delay(t[alarms(probe, r_low, m)], t[result["touch_index"]])["delay_s"]


def delay_for(records_j, threshold: float):
    """The detection delay [s] of one joint for a threshold, None when it never exceeds it."""
    times, values = records_j
    k = int(np.searchsorted(np.asarray(values), threshold, side="right"))
    return times[k] if k < len(times) else None


# ---- all runs, in parallel ---------------------------------------------------------------------

# Worker processes get the parent's Config itself (pickled: its values and contacts, the model
# rebuilt and checked, Config.__reduce__), never the file again: in-memory changes (with_values,
# loads_config, --runs/--seed) reach them, and the results do not depend on the worker count.
# They ignore SIGINT (a Ctrl-C reaches the whole process group: the parent alone stops them) and
# die with the parent (PR_SET_PDEATHSIG on Linux, and a thread watching the parent's pid).
_WORKER_CFG = None


def _die_with_parent(creator: int):
    """End this worker when its parent process ends: the main process (fork, spawn) or the
    forkserver, which ends with the main process. creator: the main process's pid."""
    try:  # Linux: the kernel sends SIGKILL when the parent exits, even by SIGKILL
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass
    parent = os.getppid()
    try:
        os.kill(creator, 0)  # gone before this line ran: nobody would notice
    except ProcessLookupError:
        os._exit(1)
    except OSError:
        pass

    def watch():  # elsewhere (and as a second guard): poll the parent
        while os.getppid() == parent:
            time.sleep(0.2)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="safereflex-parent-watch").start()


def _init_worker(cfg, creator: int):
    global _WORKER_CFG
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # Pool.terminate(): end at once
    _die_with_parent(creator)
    warnings.simplefilter("ignore", _config.ConfigWarning)  # the parent has printed them once
    _WORKER_CFG = cfg


def _run_in_worker(index):
    return index, run_one(_WORKER_CFG, index)


def run_all(cfg, workers: int, progress=None) -> list:
    """run_one for every run index, in index order; in `workers` processes when more than one,
    each given `cfg` as this process holds it. An exception or an interruption (KeyboardInterrupt)
    terminates the workers at once (multiprocessing.Pool.terminate) and propagates."""
    runs = cfg["tune.runs"]
    progress = progress or Progress("  tuning")
    results = [None] * runs
    if workers <= 1:
        for i in range(runs):
            results[i] = run_one(cfg, i)
            progress.update((i + 1) / runs)
    else:
        # Pool's context manager calls terminate() on the way out, whatever the way
        with multiprocessing.Pool(workers, initializer=_init_worker, initargs=(cfg, os.getpid())) as pool:
            pending = pool.imap_unordered(_run_in_worker, range(runs))
            done = 0
            while done < runs:
                try:
                    i, r = pending.next(timeout=0.25)
                except multiprocessing.TimeoutError:
                    progress.update(done / runs)
                    continue
                results[i] = r
                done += 1
                progress.update(done / runs)
    progress.done()
    return results


# ---- statistics ---------------------------------------------------------------------------------

def binomial_cdf(x: int, n: int, p: float) -> float:
    """P(X <= x) for X ~ Binomial(n, p) (scipy.stats.binom)."""
    from scipy import stats  # here, not at the top: the CLI imports this module for every subcommand

    return float(stats.binom.cdf(x, n, p))


def upper_bound(x: int, n: int, confidence: float) -> float:
    """One-sided Clopper-Pearson upper confidence limit of a binomial rate after x of n: the p
    with P(X <= x; n, p) = 1 - confidence (1 when x = n), the confidence quantile of
    Beta(x + 1, n - x). x = 0: 1 - (1 - confidence)^(1/n)."""
    from scipy import stats

    if x >= n:
        return 1.0
    return float(stats.beta.ppf(confidence, x + 1, n - x))


def allowed_exceedances(n: int, target: float, confidence: float):
    """The most runs over the threshold (of n) whose upper bound still meets the target; None
    when even 0 of n does not (too few runs)."""
    x = -1
    while x + 1 < n and upper_bound(x + 1, n, confidence) <= target:
        x += 1
    return None if x < 0 else x


def runs_needed(target: float, confidence: float) -> int:
    """The fewest runs for which 0 false alarms meets the target: (1 - target)^n <= 1 - confidence."""
    return int(math.ceil(math.log(1.0 - confidence) / math.log1p(-target)))


def _ceil_sig(x: float, digits: int = 4) -> float:
    """x rounded up to `digits` significant digits (never below x: a safe threshold to paste)."""
    if x <= 0.0:
        return 0.0
    e = math.floor(math.log10(x)) - digits + 1
    y = math.ceil(x / 10.0 ** e) * 10.0 ** e
    y = float(f"{y:.{digits}g}")
    return y if y >= x else float(np.nextafter(y, math.inf))


def _quantile(delays, q):
    """Quantile of delays with misses as +inf; None when it falls on a miss."""
    if not len(delays):
        return None
    a = np.sort(np.array([math.inf if d is None else d for d in delays]))
    v = a[min(len(a) - 1, int(math.ceil(q * len(a))) - 1) if q > 0 else 0]
    return None if math.isinf(v) else float(v)


def _delay_stats(delays):
    hits = [d for d in delays if d is not None]
    return {"median_s": _quantile(delays, 0.5), "p90_s": _quantile(delays, 0.9),
            "detected_fraction": len(hits) / len(delays) if delays else None}


def analyse(cfg, results) -> dict:
    """The report: per joint the recommendation, its statistics and the curves; arm-level figures."""
    model = cfg.model
    n, N = model.dof, len(results)
    target, conf = cfg["tune.target_false_alarm_rate"], cfg["tune.confidence"]
    free = np.array([r["free_max"] for r in results])  # (N, n)
    probes = [r for r in results if r["records"] is not None]
    x_allowed = allowed_exceedances(N, target, conf)
    configured = np.asarray(cfg["thresholds.r_low"])
    joints, recommended = [], []
    for j in range(n):
        desc = np.sort(free[:, j])[::-1]
        exact = float(desc[x_allowed]) if x_allowed is not None else float(desc[0])
        rec = max(_ceil_sig(exact), 1e-6)
        recommended.append(rec)
        over = int(np.sum(free[:, j] > rec))
        at = lambda th: _delay_stats([delay_for(p["records"][j], th) for p in probes]) if probes else None
        peaks = [p["records"][j][1][-1] for p in probes]
        # log-spaced from below the smallest free-motion residual to above the configured r_low and
        # the probe's typical peak (where the delay curve ends: the probe is missed)
        hi = max(1.2 * float(desc[0]), 1.2 * configured[j], 1.1 * float(np.median(peaks)) if peaks else 0.0)
        lo = 0.5 * float(desc[-1]) if desc[-1] > 0 else 1e-4 * hi
        grid = np.geomspace(lo, hi, cfg["tune.grid_points"])
        curve = {"threshold_Nm": _config._tuple(grid), "false_alarms": [], "false_alarm_rate": [],
                 "false_alarm_upper": [], "delay_median_s": [], "delay_p90_s": [], "detected_fraction": []}
        for th in grid:
            x = int(np.sum(free[:, j] > th))
            curve["false_alarms"].append(x)
            curve["false_alarm_rate"].append(x / N)
            curve["false_alarm_upper"].append(upper_bound(x, N, conf))
            s = at(th) or {"median_s": None, "p90_s": None, "detected_fraction": None}
            curve["delay_median_s"].append(s["median_s"])
            curve["delay_p90_s"].append(s["p90_s"])
            curve["detected_fraction"].append(s["detected_fraction"])
        x_cfg = int(np.sum(free[:, j] > configured[j]))
        joints.append({
            "index": j, "name": model.joint_names[j],
            "free_max_Nm": float(desc[0]), "free_median_Nm": float(np.median(free[:, j])),
            "recommended_r_low_Nm": rec, "order_statistic_Nm": exact,
            "false_alarms": over, "false_alarm_rate": over / N, "false_alarm_upper": upper_bound(over, N, conf),
            "delay_at_recommended": at(rec),
            "probe_peak_median_Nm": float(np.median(peaks)) if peaks else None,
            "configured_r_low_Nm": float(configured[j]), "configured_false_alarms": x_cfg,
            "configured_false_alarm_upper": upper_bound(x_cfg, N, conf), "delay_at_configured": at(configured[j]),
            "curve": curve,
        })
    rec = np.array(recommended)
    any_over, arm_delays, per_run = 0, [], []
    for r in results:
        d = [delay_for(r["records"][j], rec[j]) for j in range(n)] if r["records"] is not None else None
        alarm, arm_delay = arm(cfg, r, rec)
        any_over += alarm
        if r["records"] is not None:
            arm_delays.append(arm_delay)
        per_run.append({**r["variation"], "free_max_Nm": list(r["free_max"]), "onset_s": r["onset_s"],
                        "delay_at_recommended_s": d, "arm_false_alarm": alarm, "arm_delay_s": arm_delay})
    return {
        "config": cfg.source, "mode": cfg.mode, "model": model.name, "dof": n, "runs": N,
        "seed": cfg["tune.seed"], "duration_s": cfg["simulation.duration"],
        "target_false_alarm_rate": target, "confidence": conf,
        "bound": "one-sided Clopper-Pearson upper limit of the binomial false-alarm rate",
        "allowed_false_alarms": x_allowed, "target_demonstrated": x_allowed is not None,
        "runs_needed_for_target": runs_needed(target, conf),
        "probe_runs": len(probes), "probe_runs_without_touch": len(results) - len(probes) if cfg.contacts else None,
        "joints": joints, "recommended_r_low_Nm": list(map(float, rec)),
        "arm": {"false_alarms": any_over, "false_alarm_rate": any_over / N,
                "false_alarm_upper": upper_bound(any_over, N, conf),
                "delay": _delay_stats(arm_delays) if arm_delays else None},
        "per_run": per_run,
    }


# ---- output -------------------------------------------------------------------------------------

def _ms(x):
    return "–" if x is None else f"{1e3 * x:.1f}"


def _pct(x):
    return "–" if x is None else f"{100 * x:.1f}"


def print_table(rep, out=None):
    out = out or sys.stdout
    N, conf = rep["runs"], rep["confidence"]
    x = rep["allowed_false_alarms"]
    print(f"\n  target: false-alarm rate <= {rep['target_false_alarm_rate']:g} per joint and run, "
          f"{100 * conf:g} % one-sided Clopper-Pearson bound", file=out)
    if x is None:
        print(f"  NOT DEMONSTRATED with {N} runs (0 false alarms in {N} bounds the rate at "
              f"{upper_bound(0, N, conf):.4f}); needs >= {rep['runs_needed_for_target']} runs. Recommended: the "
              "largest free-motion residual seen.", file=out)
    else:
        print(f"  with {N} runs: at most {x} free motions over the threshold", file=out)
    head = ("joint", "name", "now [N m]", "FA", "delay [ms]", "free max [N m]", "new [N m]", "FA", "FA bound",
            "delay [ms]", "p90 [ms]", "detected [%]")
    rows = []
    for j in rep["joints"]:
        d = j["delay_at_recommended"] or {}
        now = j["delay_at_configured"] or {}
        rows.append((_text.joint_number(j["index"]), j["name"], f"{j['configured_r_low_Nm']:.4g}",
                     j["configured_false_alarms"], _ms(now.get("median_s")), f"{j['free_max_Nm']:.4g}",
                     f"{j['recommended_r_low_Nm']:.4g}", j["false_alarms"], f"{j['false_alarm_upper']:.4f}",
                     _ms(d.get("median_s")), _ms(d.get("p90_s")), _pct(d.get("detected_fraction"))))
    print(f"\n  now: the configured r_low, its false alarms (FA: free motions of {N} over it) and median delay; new: "
          "the recommended r_low,\n  its FA, their bound, the median and p90 delay and the probe runs detected. "
          "Delays from the first contact.\n", file=out)
    print(_text.table(head, rows, align="<<" + ">" * 10), file=out)
    arm = rep["arm"]
    d = arm["delay"] or {}
    print(f"\n  whole arm with the recommendation: {arm['false_alarms']} of {N} free motions alarm (bound "
          f"{arm['false_alarm_upper']:.4f}); detection delay median {_ms(d.get('median_s'))} ms, p90 "
          f"{_ms(d.get('p90_s'))} ms, detected in {_pct(d.get('detected_fraction'))} % of the probe runs", file=out)


def recommendation_toml(rep) -> str:
    """The [thresholds] snippet. When the target is demonstrated, one r_low line to paste over a
    configuration's (tomli_w writes an array over several lines; the thresholds are finite floats,
    whose repr is TOML). When it is not, the same line commented out under the reason: a snippet
    that would be pasted as it is sets nothing."""
    x = rep["allowed_false_alarms"]
    line = "r_low = [" + ", ".join(repr(float(r)) for r in rep["recommended_r_low_Nm"]) + "]\n"
    head = (f"# safereflex tune {rep['config']}: {rep['runs']} runs, seed {rep['seed']}\n"
            f"# target: per joint false-alarm rate <= {rep['target_false_alarm_rate']:g} at "
            f"{100 * rep['confidence']:g} % confidence (one-sided Clopper-Pearson)\n")
    if x is not None:
        return head + f"# at most {x} of {rep['runs']} free motions over r_low per joint\n[thresholds]\n" + line
    return (head + f"# NOT DEMONSTRATED: {rep['runs']} runs cannot show the target (0 false alarms in {rep['runs']} "
            f"bound the rate at {upper_bound(0, rep['runs'], rep['confidence']):.4f}; it needs >= "
            f"{rep['runs_needed_for_target']} runs).\n"
            "# The line below is the largest free-motion residual seen per joint, not a recommendation: run\n"
            f"# safereflex tune with --runs {rep['runs_needed_for_target']} or more before using thresholds from it.\n"
            "# [thresholds]\n# " + line)


def write_outputs(cfg, rep, out: Path):
    """FILES into out, each atomically (safereflex.outputs)."""
    out.mkdir(parents=True, exist_ok=True)
    _outputs.write_json(out / "results.json", rep, indent=1)
    _outputs.write_text(out / "recommendation.toml", recommendation_toml(rep))
    _outputs.write_text(out / "effective_config.toml", cfg.to_toml())
    if not cfg["output.plot"]:
        return
    plot(rep, out / "tuning.png")  # matplotlib is a dependency: figures are a main output


def plot(rep, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = rep["dof"]
    cols = 2
    rows = (n + 2) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.6 * rows), squeeze=False)
    nan = lambda a: np.array([np.nan if v is None else v for v in a], dtype=float)
    for j, ax in zip(rep["joints"], axes.flat):
        c = j["curve"]
        th = np.array(c["threshold_Nm"])
        ax.step(th, c["false_alarm_rate"], where="post", color="C0", label="false-alarm rate")
        ax.plot(th, c["false_alarm_upper"], color="C0", ls="--", lw=0.9, label=f"{100 * rep['confidence']:g} % bound")
        ax.axhline(rep["target_false_alarm_rate"], color="C0", ls=":", lw=0.8)
        ax.axvline(j["recommended_r_low_Nm"], color="C3", lw=1.2, label=f"recommended {j['recommended_r_low_Nm']:.4g}")
        ax.axvline(j["configured_r_low_Nm"], color="0.5", ls=":", lw=1.0, label="configured")
        ax.set_xscale("log")
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel("false alarms", color="C0", fontsize=8)
        ax.set_title(f"joint {j['index'] + 1} ({j['name']})", fontsize=9)
        ax2 = ax.twinx()
        ax2.plot(th, 1e3 * nan(c["delay_median_s"]), color="C1", label="delay median")
        ax2.plot(th, 1e3 * nan(c["delay_p90_s"]), color="C1", ls="--", lw=0.8, label="delay p90")
        ax2.set_ylabel("delay [ms]", color="C1", fontsize=8)
        ax.tick_params(labelsize=7)
        ax2.tick_params(labelsize=7)
        if j["index"] == 0:
            h1, l1 = ax.get_legend_handles_labels()
            h2, l2 = ax2.get_legend_handles_labels()
            ax.legend(h1 + h2, l1 + l2, fontsize=6, loc="center left")
        else:
            ax.legend(fontsize=6, loc="center left", handles=ax.get_legend_handles_labels()[0][2:3])
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    ax = list(axes.flat)[n]
    ax.axis("on")
    for j in rep["joints"]:
        c = j["curve"]
        ax.plot(1e3 * nan(c["delay_median_s"]), c["false_alarm_upper"], marker=".", ms=2, lw=0.9,
                label=f"joint {j['index'] + 1}")
    ax.axhline(rep["target_false_alarm_rate"], color="k", ls=":", lw=0.8)
    ax.set_xlabel("median detection delay [ms]", fontsize=8)
    ax.set_ylabel("false-alarm bound", fontsize=8)
    ax.set_title("trade-off per joint", fontsize=9)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=6, ncol=2)
    for ax in axes[-1]:
        if ax.axison and ax is not list(axes.flat)[n]:
            ax.set_xlabel("threshold r_low [N m]", fontsize=8)
    fig.suptitle(f"{Path(rep['config']).name}: {rep['runs']} runs, seed {rep['seed']}, target "
                 f"{rep['target_false_alarm_rate']:g} at {100 * rep['confidence']:g} %", fontsize=10)
    fig.tight_layout()
    _outputs.save_figure(fig, path, dpi=100)
    plt.close(fig)
