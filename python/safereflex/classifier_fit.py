"""Fit the contact classifier's parameters (docs/classification.md) from labelled logs.

    safereflex tune-classifier LABELS.csv --robot lwr3 [--thresholds 3%] [--holdout 0.3] [--grid F=V1,V2]
                               [--out DIR]

LABELS.csv has a header `log,label` and one row per log: its path (relative to the CSV) and what
the contact in it was, `collision` or `intended`. Each log is a joint log that replay reads (CSV,
NPZ, bags, ...), holding one contact. Its residual is computed once (as `safereflex replay`
does); then every configuration of the grid (ClassifierConfig fields, the defaults among them)
classifies every log with the C++ classifier (safereflex.detect), and the first episode's class
is the log's. The logs are split, per label and reproducibly from the seed, into a training part
and a held-out part; the configuration is chosen on the training part alone, by

  1. the fewest collisions called intended (the unsafe error), then
  2. the most logs classified right, then
  3. the most decisions within 20 ms of the flag, then
  4. the fewest fields changed from the defaults,

and judged, with the defaults beside it, on both parts: accuracy per label with a Wilson 95 %
interval (scipy.stats.binomtest), the decision delay (median, p95, share within 20 ms), the logs
in which no contact was detected. Written into --out (default results/tune-classifier/<name>):
results.json (both reports, every log's class and delay under both configurations),
recommendation.toml (a [classification] table with the fitted values) and delays.png.

From Python:
    config, report = safereflex.fit_classifier(logs, labels, model, thresholds="3%")
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from . import _core
from . import logs as _logs
from . import outputs as _outputs
from . import replay as _replay
from .progress import while_running

LABELS = ("collision", "intended")
FAST = 0.020  # [s] the decision delay the report counts against
FILES = ("results.json", "recommendation.toml", "delays.png")

# The default grid: the rules' margins, each around its default (docs/classification.md).
DEFAULT_GRID = {
    "work_margin": (0.001, 0.003, 0.01, 0.03),
    "fall_fraction": (0.3, 0.5, 0.7, 1.0),
    "decide_drop": (0.2, 0.3, 0.5),
    "passive_fraction": (0.3, 0.5, 0.7),
    "impact_level": (1.5, 2.0, 3.0),
}


@dataclasses.dataclass
class Sample:
    """One labelled log, ready for the classifier: t (N,) [s], r (N, n) [N m], qd (N, n) [rad/s]."""

    name: str
    label: str
    t: np.ndarray
    r: np.ndarray
    qd: np.ndarray


def _classifier(settings: dict) -> _core.ClassifierConfig:
    c = _core.ClassifierConfig()
    for key, value in settings.items():
        setattr(c, key, value)
    return c


def classify(sample: Sample, thresholds, K_I, config: _core.ClassifierConfig) -> dict:
    """The first contact's class in a sample, as replay.detect finds it: kind ("none": nothing
    detected), rule, delay [s] from the flag to the decision (None when undecided or nothing
    detected)."""
    events = _replay.detect(sample.t, sample.r, thresholds, qd=sample.qd, classification=config, K_I=K_I).events
    if not events:
        return {"kind": "none", "rule": "none", "delay": None}
    e = events[0]
    return {"kind": e.kind, "rule": e.kind_rule, "delay": None if e.decided_at is None else e.decided_at - e.t_start}


def wilson(k: int, n: int) -> tuple:
    """The Wilson 95 % interval of k successes in n (nan, nan for n = 0), by scipy.stats.binomtest."""
    if n == 0:
        return (math.nan, math.nan)
    from scipy.stats import binomtest  # here: the CLI imports this module for every subcommand

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return (float(ci.low), float(ci.high))


def _interval(k: int, n: int):
    """[low, high] of wilson(k, n), None without runs (JSON has no NaN)."""
    return list(wilson(k, n)) if n else None


def evaluate(samples, results) -> dict:
    """Accuracy per label (correct, runs, accuracy, Wilson 95 %), the unsafe errors, the missed
    logs and the decision delay over (samples, their classify() results)."""
    per_label = {}
    for label in LABELS:
        rows = [res for s, res in zip(samples, results) if s.label == label]
        k = sum(res["kind"] == label for res in rows)
        per_label[label] = {"correct": k, "runs": len(rows), "accuracy": k / len(rows) if rows else None,
                            "ci95": _interval(k, len(rows))}
    correct = sum(res["kind"] == s.label for s, res in zip(samples, results))
    delays = np.array([res["delay"] for res in results if res["delay"] is not None], float)
    return {
        "runs": len(samples), "correct": correct, "accuracy": correct / len(samples) if samples else None,
        "ci95": _interval(correct, len(samples)), "per_label": per_label,
        "collisions_called_intended": [s.name for s, res in zip(samples, results)
                                       if s.label == "collision" and res["kind"] == "intended"],
        "missed": [s.name for s, res in zip(samples, results) if res["kind"] == "none"],
        "delay_median_s": float(np.median(delays)) if delays.size else None,
        "delay_p95_s": float(np.percentile(delays, 95)) if delays.size else None,
        "within_20ms": float(np.mean(delays <= FAST + 1e-9)) if delays.size else None,
    }


def split(samples, holdout: float, seed: int):
    """(train, held_out) index lists: per label, round(holdout * count) logs held out (at least one,
    and at most all but one, of each label with two or more logs when holdout > 0), drawn
    reproducibly from seed."""
    if not 0.0 <= holdout < 1.0:
        raise ValueError(f"holdout = {holdout}: expected a fraction in [0, 1)")
    rng = np.random.default_rng(seed)
    train, held = [], []
    for label in LABELS:
        idx = [i for i, s in enumerate(samples) if s.label == label]
        rng.shuffle(idx)
        k = int(round(holdout * len(idx)))
        if holdout > 0 and k == 0 and len(idx) >= 2:
            k = 1
        if len(idx) >= 2:
            k = min(k, len(idx) - 1)  # a label keeps a training log
        held += idx[:k]
        train += idx[k:]
    return sorted(train), sorted(held)


def _score(samples, results, changed):
    """The choice's order on the training part: larger is better (module docstring)."""
    unsafe = sum(s.label == "collision" and res["kind"] == "intended" for s, res in zip(samples, results))
    correct = sum(res["kind"] == s.label for s, res in zip(samples, results))
    fast = sum(res["delay"] is not None and res["delay"] <= FAST + 1e-9 for res in results)
    return (-unsafe, correct, fast, -changed)


def fit_samples(samples, thresholds, K_I, *, grid=None, holdout=0.3, seed=0, progress=None):
    """fit_classifier on prepared Samples. progress(done, total) is called after each configuration."""
    if not samples:
        raise ValueError("fit_classifier: no labelled logs")
    for s in samples:
        if s.label not in LABELS:
            raise ValueError(f"{s.name}: label {s.label!r}: expected one of {', '.join(LABELS)}")
    grid = DEFAULT_GRID if grid is None else grid
    default = _core.ClassifierConfig()
    for key, values in grid.items():
        if key.startswith("_") or not hasattr(default, key):
            raise ValueError(f"grid: ClassifierConfig has no field {key!r}")
        if len(values) == 0:
            raise ValueError(f"grid[{key!r}]: expected at least one value")
    train, held = split(samples, holdout, seed)
    train_samples = [samples[i] for i in train]
    if all(classify(s, thresholds, K_I, default)["kind"] == "none" for s in train_samples):
        raise ValueError(f"fit_classifier: no contact detected in any of the {len(train_samples)} training logs at "
                         f"the thresholds {np.array2string(np.asarray(thresholds), precision=3)} N m: lower them")
    keys = list(grid)
    combos = list(itertools.product(*(grid[k] for k in keys)))
    best = None
    for done, values in enumerate(combos, 1):
        settings = dict(zip(keys, values))
        config = _classifier(settings)  # a value out of range: detect() raises a ConfigError naming the field
        results = [classify(s, thresholds, K_I, config) for s in train_samples]
        changed = sum(getattr(default, k) != v for k, v in settings.items())
        score = _score(train_samples, results, changed)
        if best is None or score > best[0]:
            best = (score, settings)
        if progress is not None:
            progress(done, len(combos))
    fitted = _classifier(best[1])
    report = {"grid": {k: list(v) for k, v in grid.items()}, "configurations": len(combos),
              "holdout": holdout, "seed": seed, "train": [samples[i].name for i in train],
              "held_out": [samples[i].name for i in held],
              "fitted": {k: getattr(fitted, k) for k in keys},
              "changed": {k: {"default": getattr(default, k), "fitted": getattr(fitted, k)} for k in keys
                          if getattr(default, k) != getattr(fitted, k)}}
    for name, config in (("default", default), ("fitted_config", fitted)):
        results = [classify(s, thresholds, K_I, config) for s in samples]
        report[name] = {
            "train": evaluate(train_samples, [results[i] for i in train]),
            "held_out": evaluate([samples[i] for i in held], [results[i] for i in held]),
            "logs": [{"log": s.name, "label": s.label, **res} for s, res in zip(samples, results)],
        }
    return fitted, report


def prepare(logs, labels, model, *, K_I=_core.defaults.RESIDUAL_GAIN, torque="sampled", names=None):
    """Samples from joint logs (safereflex.logs.JointLog) and their labels: the residual as replay
    computes it (rigid or elastic by the log's channels), the link velocities for the classifier."""
    logs, labels = list(logs), list(labels)
    if len(logs) != len(labels):
        raise ValueError(f"fit_classifier: {len(logs)} logs but {len(labels)} labels")
    names = list(names) if names is not None else [f"log {i}" for i in range(len(logs))]
    if len(names) != len(logs):
        raise ValueError(f"fit_classifier: {len(logs)} logs but {len(names)} names")
    samples = []
    for name, log, label in zip(names, logs, labels):
        log = _replay.match_joints(log, model)
        kind, r, _ = _replay.residuals(log, model, K_I=K_I, torque=torque)
        qd = _replay.link_velocities(log, model, kind)
        samples.append(Sample(name, label, np.asarray(log.t, float), r, np.asarray(qd, float)))
    return samples


def fit_classifier(logs, labels, model, *, thresholds="10%", K_I=_core.defaults.RESIDUAL_GAIN, torque="sampled",
                   grid=None, holdout=0.3, seed=0, names=None, progress=None):
    """(ClassifierConfig, report) fitted from labelled logs (module docstring).

    logs: safereflex.logs.JointLog objects, one contact each; labels: "collision" or "intended"
    per log; thresholds: as replay ("10%" of tau_max, a number or a list [N m]); K_I: the
    residual gain(s) [1/s]; torque: "sampled" or "held" (replay); grid: {ClassifierConfig field:
    values} (None: DEFAULT_GRID); holdout: the fraction of each label held out; names: one per
    log for the report."""
    th = _replay.thresholds_of(thresholds, model)
    K = np.broadcast_to(np.asarray(K_I, float), (model.dof,)).copy()
    samples = prepare(logs, labels, model, K_I=K, torque=torque, names=names)
    return fit_samples(samples, th, K, grid=grid, holdout=holdout, seed=seed, progress=progress)


# ---- command line --------------------------------------------------------------------------------

def read_labels(path):
    """[(log path, label)] from LABELS.csv (header log,label; paths relative to the file)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"labels: no such file {path}")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or not {"log", "label"} <= set(reader.fieldnames):
            raise ValueError(f"{path}: expected a header with the columns log,label, got {reader.fieldnames}")
        rows = []
        for line, row in enumerate(reader, 2):
            label = (row["label"] or "").strip()
            if label not in LABELS:
                raise ValueError(f"{path}:{line}: label {row['label']!r}: expected one of {', '.join(LABELS)}")
            log = (path.parent / (row["log"] or "").strip()).resolve()
            if not log.exists():
                raise FileNotFoundError(f"{path}:{line}: log {row['log']!r}: no such file ({log})")
            rows.append((log, label))
    if not rows:
        raise ValueError(f"{path}: no labelled logs")
    return rows


def add_arguments(p):
    p.add_argument("labels", help="a CSV with the columns log,label (collision or intended), paths relative to it")
    _replay.add_model_arguments(p)
    o = p.add_argument_group("residual, detection and the fit")
    o.add_argument("--K-I", dest="K_I", default=f"{_core.defaults.RESIDUAL_GAIN:g}",
                   help="residual gain(s) [1/s]: one value or one per joint (default %(default)s)")
    o.add_argument("--torque", default="sampled", choices=("sampled", "held"),
                   help="tau[k] measured at t_k (default) or held over [t_k, t_k+1) (a log of commands)")
    o.add_argument("--thresholds", default=_replay.DEFAULT_THRESHOLDS,
                   help="'10%%' of tau_max (default), one value [N m], or one per joint")
    o.add_argument("--holdout", type=float, default=0.3, help="the fraction of each label held out (default 0.3)")
    o.add_argument("--seed", type=int, default=0, help="the split's seed (default 0)")
    o.add_argument("--grid", action="append", default=[], metavar="FIELD=V1,V2,...",
                   help="the values to try for a ClassifierConfig field (repeatable; given: only these fields "
                        "vary; default: " + "; ".join(f"{k}={','.join(f'{v:g}' for v in vs)}"
                                                       for k, vs in DEFAULT_GRID.items()) + ")")
    p.add_argument("--out", help="output folder (default results/tune-classifier/<labels name>)")
    p.add_argument("--no-plot", action="store_true", help="skip delays.png")


def _line(name, ev):
    if not ev["runs"]:
        return f"  {name:<22s} no logs"
    lo, hi = ev["ci95"]
    parts = [f"{ev['correct']}/{ev['runs']} = {100 * ev['accuracy']:.1f} % (Wilson 95 % {100 * lo:.1f}-{100 * hi:.1f} %)"]
    for label, x in ev["per_label"].items():
        if x["runs"]:
            parts.append(f"{label} {x['correct']}/{x['runs']} ({100 * x['ci95'][0]:.0f}-{100 * x['ci95'][1]:.0f} %)")
    if ev["delay_median_s"] is not None:
        parts.append(f"delay median {1e3 * ev['delay_median_s']:.0f} ms, p95 {1e3 * ev['delay_p95_s']:.0f} ms, "
                     f"{100 * ev['within_20ms']:.0f} % within 20 ms")
    if ev["collisions_called_intended"]:
        parts.append(f"COLLISIONS CALLED INTENDED: {', '.join(ev['collisions_called_intended'])}")
    if ev["missed"]:
        parts.append(f"no contact detected in {len(ev['missed'])}: {', '.join(ev['missed'])}")
    return f"  {name:<22s} " + "; ".join(parts)


def print_report(report, out=None):
    """The fit's report as text: the split, what changed, and the defaults against the fitted
    configuration on the training and the held-out logs."""
    out = out or sys.stdout
    print(f"{report['configurations']} configurations on {len(report['train'])} training logs, "
          f"{len(report['held_out'])} held out (seed {report['seed']})", file=out)
    changed = report["changed"]
    print("fitted: " + (", ".join(f"{k} {v['default']:g} -> {v['fitted']:g}" for k, v in changed.items())
                        or "the defaults (no change does better)"), file=out)
    for part in ("train", "held_out"):
        print(f"{part.replace('_', '-')}:", file=out)
        print(_line("defaults", report["default"][part]), file=out)
        print(_line("fitted", report["fitted_config"][part]), file=out)


def _plot(report, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, name, title in ((axes[0], "default", "defaults"), (axes[1], "fitted_config", "fitted")):
        for label, colour in zip(LABELS, ("tab:red", "tab:blue")):
            d = [1e3 * x["delay"] for x in report[name]["logs"] if x["label"] == label and x["delay"] is not None]
            if d:
                ax.hist(d, bins=np.linspace(0, max(110.0, max(d) + 5), 23), alpha=0.6, color=colour, label=label)
        ax.axvline(1e3 * FAST, color="k", ls="--", lw=1)
        ax.set_title(f"{title}: decision delay after the flag")
        ax.set_xlabel("delay [ms]")
        ax.legend()
    axes[0].set_ylabel("logs")
    fig.tight_layout()
    _outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)


def recommendation_toml(report) -> str:
    """The fitted values as a [classification] table (tomli_w), under a comment with the held-out score."""
    import tomli_w

    head = (f"# safereflex tune-classifier: the fitted classifier on {len(report['train'])} training logs; "
            f"held out: {report['fitted_config']['held_out']['correct']}/{report['fitted_config']['held_out']['runs']} "
            "right\n")
    return head + tomli_w.dumps({"classification": report["fitted"]})


def parse_grid(items) -> dict | None:
    """{field: values} from --grid FIELD=V1,V2 items (None when there are none)."""
    if not items:
        return None
    fields = {k for k in dir(_core.ClassifierConfig()) if not k.startswith("_")}
    grid = {}
    for item in items:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or key not in fields:
            raise ValueError(f"--grid {item!r}: expected FIELD=V1,V2,... with a ClassifierConfig field "
                             f"({', '.join(sorted(fields))})")
        convert = int if key == "derivative_samples" else float
        try:
            grid[key] = tuple(convert(v) for v in values.split(","))
        except ValueError:
            raise ValueError(f"--grid {item!r}: expected numbers after '='") from None
    return grid


def run(args) -> int:
    start = time.monotonic()
    model, source = _replay.load_model(args)
    grid = parse_grid(args.grid)
    rows = read_labels(args.labels)
    out = _outputs.check_folder(args.out if args.out else Path("results") / "tune-classifier" / Path(args.labels).stem)
    print(f"safereflex tune-classifier: {len(rows)} labelled logs from {args.labels}", file=sys.stderr)
    logs, names = [], []
    for i, (path, _) in enumerate(rows, 1):
        with while_running(f"loading log {i}/{len(rows)}: {path.name}"):
            logs.append(_logs.load_log(path))
        names.append(os.path.relpath(path, Path(args.labels).resolve().parent))
    state = {"done": 0, "total": 1}
    with while_running("computing the residuals"):
        th = _replay.thresholds_of(args.thresholds, model)
        K = _replay._per_joint(args.K_I, model.dof, "--K-I", "[1/s]")
        samples = prepare(logs, [label for _, label in rows], model, K_I=K, torque=args.torque, names=names)
    with while_running("fitting", fraction=lambda: state["done"] / state["total"]):
        fitted, report = fit_samples(samples, th, K, grid=grid, holdout=args.holdout, seed=args.seed,
                                     progress=lambda d, n: state.update(done=d, total=n))
    report.update({"labels": str(Path(args.labels).resolve()), "model": source, "thresholds_Nm": th.tolist(),
                   "K_I": K.tolist(), "torque": args.torque, "elapsed_s": time.monotonic() - start})
    print_report(report)
    files = FILES if not args.no_plot else FILES[:2]
    with _outputs.ResultFolder(out, "tune-classifier", files):
        _outputs.write_json(out / "results.json", report)
        _outputs.write_text(out / "recommendation.toml", recommendation_toml(report))
        if not args.no_plot:
            _plot(report, out / "delays.png")
    print(f"\noutput: {out}")
    return 0
