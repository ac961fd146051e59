"""The contact classifier (docs/classification.md) on the labelled MuJoCo scenario set.

Every scenario of tests/python/contact_scenarios.py runs with the pipeline in the loop at the
contact level (3 % of tau_max), clean or with the sensor noise; the class is the pipeline's own
(its first `classified` event), the rule that decided it comes from safereflex.detect over the
same run (the same C++ classifier on the recorded residual and velocities). Reported: accuracy
per label with a Wilson 95 % interval, the confusion per kind, per link and per obstacle
stiffness, and the decision delay after the flag. Tool presses are intended only inside the
contact their task declares: they run with it (contact_scenarios.declare_press) and count like
the rest; --undeclared runs them without it and reports them apart.

    .venv/bin/python tests/python/classification_eval.py            # clean and noisy, both robots
    .venv/bin/python tests/python/classification_eval.py --robot panda --clean
    .venv/bin/python tests/python/classification_eval.py --guidance --clean   # what GUIDED does with each run
    .venv/bin/python tests/python/classification_eval.py --write-logs results/labelled   # for tune-classifier
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import contact_scenarios as cs  # noqa: E402

import safereflex  # noqa: E402
from safereflex.classifier_fit import wilson  # noqa: E402

DECLARED = ("tool_press",)  # intended only through a declared contact


def classify_run(args):
    """One scenario: its row (name, robot, kind, label, link, stiffness, detected, predicted,
    rule, delay [s] from the flag to the decision, reaction: the supervisor's events)."""
    index, noise, seed, settings, declare, guidance = args
    sc = cs.scenarios()[index]
    cfg = cs.contact_config(sc)
    for key, value in settings.items():
        setattr(cfg.classification, key, value)
    if declare and sc.kind in DECLARED:
        cs.declare_press(sc, cfg)
    cfg.guidance.enabled = guidance
    trace = cs.run(sc, cfg, noise=noise, seed=seed + index)
    flag = next((e for e in trace.events if e["cause"] in ("collision", "declared_contact")), None)
    got = next((e for e in trace.events if e["cause"] == "classified"), None)
    cfg = trace.config
    det = safereflex.detect(trace.t, trace.r, cfg.detection, cfg.K_I, qd=trace.qd_meas, classification=cfg.classification)
    episode = det["episodes"][0] if det["episodes"] else None
    dt = float(trace.t[1] - trace.t[0])
    return {
        "name": sc.name, "robot": sc.robot, "kind": sc.kind, "label": sc.label, "link": sc.link,
        "stiffness": sc.stiffness or "-", "detected": flag is not None,
        "predicted": got["kind"] if got else ("undecided" if flag else "none"),
        # detect() knows no declarations: a declared run's rule is the declaration's
        "rule": (("declared" if got and got["kind"] == "intended" else "undeclared") if cfg.declared
                 else episode["kind_rule"] if episode else "none"),
        "delay": None if (flag is None or got is None) else (got["tick"] - flag["tick"]) * dt,
        "reaction": " ".join(e["cause"] for e in trace.events if e["cause"] != "classified"),
        "declared": bool(cfg.declared),
    }


def evaluate(noise=False, seed=0, robot=None, processes=2, progress=True, settings=None, indices=None, declare=True,
             guidance=False):
    """Rows for every scenario (of `robot`, None: both; or those of `indices` into scenarios());
    settings: ClassifierConfig fields to change; declare: the tool presses inside their declared
    contacts; guidance: GUIDED on (the class is decided before it acts)."""
    all_sc = cs.scenarios()
    idx = [i for i, sc in enumerate(all_sc) if (robot is None or sc.robot == robot) and (indices is None or i in indices)]
    jobs = [(i, noise, seed, dict(settings or {}), declare, guidance) for i in idx]
    rows, t0 = [], time.monotonic()
    with multiprocessing.get_context("fork").Pool(processes) as pool:
        for k, row in enumerate(pool.imap(classify_run, jobs), 1):
            rows.append(row)
            if progress and sys.stderr.isatty():
                print(f"\r  {k}/{len(jobs)} scenarios, {time.monotonic() - t0:.0f} s", end="", file=sys.stderr)
    if progress and sys.stderr.isatty():
        print(file=sys.stderr)
    return rows


def write_log(args):
    """One scenario's run (noisy when asked) as a joint log CSV in folder/<robot>/: t, q, qd as the
    pipeline read them, tau its command held over the period (replay --torque held). Its row of
    labels.csv."""
    index, noise, seed, folder = args
    sc = cs.scenarios()[index]
    trace = cs.run(sc, cs.contact_config(sc), noise=noise, seed=seed + index)
    path = Path(folder) / sc.robot / f"{sc.name}.csv"
    safereflex.logs.save_csv(path, trace.t, {"q": trace.q_meas, "qd": trace.qd_meas, "tau": trace.tau})
    return sc.robot, f"{sc.name}.csv,{sc.label}"


def write_logs(folder, noise=True, seed=0, robot=None, processes=2):
    """Every scenario but the tool presses (intended only inside a declaration, which a log does not
    carry) as labelled logs for `safereflex tune-classifier`: folder/<robot>/labels.csv and its logs."""
    idx = [i for i, sc in enumerate(cs.scenarios()) if sc.kind not in DECLARED and (robot is None or sc.robot == robot)]
    for name in {cs.scenarios()[i].robot for i in idx}:
        (Path(folder) / name).mkdir(parents=True, exist_ok=True)
    rows = defaultdict(list)
    with multiprocessing.get_context("fork").Pool(processes) as pool:
        for name, row in pool.imap(write_log, [(i, noise, seed, folder) for i in idx]):
            rows[name].append(row)
    for name, lines in rows.items():
        (Path(folder) / name / "labels.csv").write_text("log,label\n" + "\n".join(lines) + "\n")
        print(f"{Path(folder) / name / 'labels.csv'}: {len(lines)} labelled logs")


def scored_rows(rows):
    """The runs that count: all but the tool presses run without their declaration."""
    return [r for r in rows if r["kind"] not in DECLARED or r["declared"]]


def summary(rows):
    """Accuracy over the classifiable runs (every label; undeclared tool presses apart), per group."""
    scored = scored_rows(rows)
    ok = [r["predicted"] == r["label"] for r in scored]
    delays = np.array([r["delay"] for r in scored if r["delay"] is not None])
    out = {"runs": len(scored), "correct": int(sum(ok)), "accuracy": float(np.mean(ok)) if ok else float("nan"),
           "ci95": wilson(int(sum(ok)), len(ok)),
           "per_label": {}, "delay_p50": float(np.median(delays)) if delays.size else None,
           "delay_p95": float(np.percentile(delays, 95)) if delays.size else None,
           "within_20ms": float(np.mean(delays <= 0.020 + 1e-9)) if delays.size else None,
           "impact_called_intended": [r["name"] for r in scored if r["kind"] in ("impact_hard", "impact_soft")
                                      and r["predicted"] == "intended"]}
    for label in ("collision", "intended"):
        sub = [r for r in scored if r["label"] == label]
        k = sum(r["predicted"] == label for r in sub)
        out["per_label"][label] = (k, len(sub), wilson(k, len(sub)))
    return out


def confusion(rows, key):
    """{group: {predicted: count}} for the classifiable runs."""
    table = defaultdict(lambda: defaultdict(int))
    for r in scored_rows(rows):
        table[(r["label"], r[key])][r["predicted"]] += 1
    return table


def print_report(rows, title, out=sys.stdout):
    s = summary(rows)
    lo, hi = s["ci95"]
    print(f"\n## {title}\n", file=out)
    print(f"correct {s['correct']} / {s['runs']} = {100 * s['accuracy']:.1f} % (Wilson 95 %: {100 * lo:.1f}-{100 * hi:.1f} %)",
          file=out)
    for label, (k, n, (a, b)) in s["per_label"].items():
        print(f"  {label}: {k} / {n} ({100 * a:.0f}-{100 * b:.0f} %)", file=out)
    if s["delay_p50"] is not None:
        print(f"decision after the flag: median {1e3 * s['delay_p50']:.1f} ms, p95 {1e3 * s['delay_p95']:.1f} ms, "
              f"{100 * s['within_20ms']:.0f} % within 20 ms", file=out)
    print(f"impacts classified intended: {s['impact_called_intended'] or 'none'}", file=out)
    for key in ("kind", "link", "stiffness"):
        table = confusion(rows, key)
        print(f"\n| label | {key} | collision | intended | other |\n|---|---|---|---|---|", file=out)
        for (label, group) in sorted(table, key=lambda g: (g[0], str(g[1]))):
            c = table[(label, group)]
            other = sum(v for p, v in c.items() if p not in ("collision", "intended"))
            print(f"| {label} | {group} | {c['collision']} | {c['intended']} | {other} |", file=out)
    rules = defaultdict(lambda: defaultdict(int))
    for r in rows:
        rules[r["kind"]][r["rule"]] += 1
    print("\nrules by kind: " + "; ".join(f"{k}: " + ", ".join(f"{rule} {n}" for rule, n in sorted(v.items()))
                                          for k, v in sorted(rules.items())), file=out)
    undeclared = [r for r in rows if r["kind"] in DECLARED and not r["declared"]]
    if undeclared:
        print(f"tool presses without their declaration: " + ", ".join(
            f"{p} {sum(r['predicted'] == p for r in undeclared)}" for p in ("collision", "intended")), file=out)
    reactions = defaultdict(lambda: defaultdict(int))
    for r in rows:
        reactions[(r["label"], r["kind"])][r["reaction"] or "-"] += 1
    print("\nreactions (the supervisor's events) by label and kind:", file=out)
    for (label, kind), v in sorted(reactions.items()):
        print(f"  {label} {kind}: " + "; ".join(f"{n} x [{ev}]" for ev, n in sorted(v.items(), key=lambda x: -x[1])),
              file=out)
    wrong = [r for r in scored_rows(rows) if r["predicted"] != r["label"]]
    for r in wrong:
        d = "-" if r["delay"] is None else f"{1e3 * r['delay']:.0f} ms"
        print(f"  wrong: {r['name']} ({r['stiffness']}): {r['predicted']} by {r['rule']}, {d}", file=out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", choices=("lwr3", "panda"))
    p.add_argument("--clean", action="store_true", help="clean runs only")
    p.add_argument("--processes", type=int, default=2)
    p.add_argument("--undeclared", action="store_true", help="the tool presses without their declared contact")
    p.add_argument("--guidance", action="store_true", help="GUIDED on: report what the reaction does with each run")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="a ClassifierConfig field for every run, e.g. --set derivative_samples=8")
    p.add_argument("--write-logs", metavar="DIR", help="write the runs (noisy unless --clean) as labelled logs "
                   "DIR/<robot>/labels.csv for safereflex tune-classifier, and stop")
    a = p.parse_args(argv)
    if a.write_logs:
        write_logs(a.write_logs, noise=not a.clean, robot=a.robot, processes=a.processes)
        return 0
    settings = {}
    for item in a.set:
        key, _, value = item.partition("=")
        if not hasattr(safereflex.ClassifierConfig(), key):
            p.error(f"--set {item}: ClassifierConfig has no field {key!r}")
        settings[key] = int(value) if key == "derivative_samples" else float(value)
    for noise in (False,) if a.clean else (False, True):
        rows = evaluate(noise=noise, robot=a.robot, processes=a.processes, settings=settings,
                        declare=not a.undeclared, guidance=a.guidance)
        print_report(rows, f"{a.robot or 'both robots'}, {'noisy' if noise else 'clean'}"
                     + (f", {settings}" if settings else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
