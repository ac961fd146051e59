"""Fitting the contact classifier from labelled logs (safereflex.fit_classifier, `safereflex
tune-classifier`, python/safereflex/classifier_fit.py).

The labelled logs are Panda runs of the MuJoCo scenario set (tests/python/contact_scenarios.py:
its creeps and clamps, half its pushes, a sixth of its impacts) at the 3 % contact level with the sensor noise, written as joint logs (t, q, qd, tau: what the pipeline read, and
its command held over the period). Checked:
  - the replay residual of each log classifies it as the pipeline did in the loop (two
    computations: the closed-loop tick, and the residual recomputed from the log);
  - the fit picks what the physics says from a grid with broken values (a work margin of 1 J
    takes the pushes' active_work rule away; fall_fraction 1 leaves force_fell only a fall to zero
    and slows the decisions), and its report's classes are safereflex.detect's with the fitted
    configuration; held-out accuracy per label with its Wilson interval;
  - the command writes its files and names a bad label's row.
"""

import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import safereflex  # noqa: E402
from safereflex import classifier_fit as cf  # noqa: E402
from safereflex import cli, logs, replay  # noqa: E402

pytest.importorskip("mujoco")
import contact_scenarios as cs  # noqa: E402

K_I = np.full(7, 25.0)


@pytest.fixture(scope="module")
def runs():
    """[(scenario, JointLog, the pipeline's class)] for the Panda's creeps and clamps, every second of
    its pushes and every sixth of its impacts (18 runs)."""
    out = []
    every = cs.scenarios("panda")
    picked = [sc for sc in every if sc.kind in ("creep", "clamp")]
    picked += [sc for sc in every if sc.kind.startswith("push")][::2]
    picked += [sc for sc in every if sc.kind.startswith("impact")][::6]
    for i, sc in enumerate(picked):
        tr = cs.run(sc, cs.contact_config(sc), noise=True, seed=100 + i)
        got = next((e["kind"] for e in tr.events if e["cause"] == "classified"), "none")
        out.append((sc, logs.JointLog(t=tr.t, q=tr.q_meas, qd=tr.qd_meas, tau=tr.tau), got))
    return out


@pytest.fixture(scope="module")
def samples(runs):
    model = cs.robot_model("panda")
    return cf.prepare([lg for _, lg, _ in runs], [sc.label for sc, _, _ in runs], model, K_I=K_I, torque="held",
                      names=[sc.name for sc, _, _ in runs])


def thresholds():
    return cs.CONTACT_LEVEL * np.asarray(cs.robot_model("panda").tau_max)


def test_the_replayed_logs_classify_as_the_pipeline_did_in_the_loop(runs, samples):
    assert {sc.label for sc, _, _ in runs} == {"collision", "intended"} and len(runs) >= 16
    for (sc, _, in_loop), s in zip(runs, samples):
        got = cf.classify(s, thresholds(), K_I, safereflex.ClassifierConfig())
        assert got["kind"] == in_loop, f"{sc.name}: replayed {got}, in the loop {in_loop}"


def test_the_fit_chooses_by_the_physics_and_reports_held_out_figures(samples):
    grid = {"work_margin": (1.0, 0.003), "fall_fraction": (1.0, 0.5)}
    fitted, report = cf.fit_samples(samples, thresholds(), K_I, grid=grid, holdout=0.3, seed=1)
    # the broken values cost something on these logs, so the choice below is not a tie
    train = [samples[i] for i, s in enumerate(samples) if s.name in report["train"]]
    def score(**settings):
        c = safereflex.ClassifierConfig()
        for k, v in settings.items():
            setattr(c, k, v)
        res = [cf.classify(s, thresholds(), K_I, c) for s in train]
        return cf.evaluate(train, res)
    no_work = score(work_margin=1.0)
    good = score()
    assert no_work["per_label"]["intended"]["correct"] < good["per_label"]["intended"]["correct"]
    assert score(fall_fraction=1.0)["within_20ms"] < good["within_20ms"]
    assert (fitted.work_margin, fitted.fall_fraction) == (0.003, 0.5)
    assert report["changed"] == {}  # the good values are the defaults
    # the split: disjoint, every log in one part, about 30 % of each label held out
    assert set(report["train"]).isdisjoint(report["held_out"])
    assert sorted(report["train"] + report["held_out"]) == sorted(s.name for s in samples)
    for label in cf.LABELS:
        n = sum(s.label == label for s in samples)
        held = sum(s.label == label and s.name in report["held_out"] for s in samples)
        assert held == max(1, round(0.3 * n))
    # the report's classes are the C++ detect's with the fitted configuration and the gains
    config = safereflex.DetectionConfig()
    config.r_low = thresholds()
    for row, s in zip(report["fitted_config"]["logs"], samples):
        det = safereflex.detect(s.t, s.r, config, K_I, qd=s.qd, classification=fitted)
        assert row["kind"] == (det["episodes"][0]["kind"] if det["episodes"] else "none"), s.name
    held = report["fitted_config"]["held_out"]
    assert held["collisions_called_intended"] == [] and held["missed"] == []
    assert held["accuracy"] >= 0.9
    for x in held["per_label"].values():
        lo, hi = x["ci95"]
        assert lo <= x["accuracy"] <= hi and 0.0 <= lo < hi <= 1.0


def test_a_log_is_classified_with_the_gain_its_residual_has():
    """The classifier inverts the residual's filter with K_I: a log replayed at K_I = 50 is
    classified as the pipeline classified it in the loop at K_I = 50, decision tick included;
    inverted with the default 25 instead, the decision comes at another tick."""
    sc = next(sc for sc in cs.scenarios("panda") if sc.kind == "creep" and not sc.name.endswith("00"))
    cfg = cs.contact_config(sc)
    cfg.K_I = np.full(7, 50.0)
    tr = cs.run(sc, cfg)
    got = next(e for e in tr.events if e["cause"] == "classified")
    log = logs.JointLog(t=tr.t, q=tr.q, qd=tr.qd, tau=tr.tau)
    res = replay.replay(log, cs.robot_model("panda"), thresholds=cfg.detection.r_low, K_I=cfg.K_I, torque="held")
    (event,) = res.detections.events[:1]
    assert (event.kind, round(event.decided_at / 1e-3)) == (got["kind"], got["tick"]), (event, got)
    default_gain = replay.detect(log.t, res.r, cfg.detection.r_low, qd=log.qd)
    assert round(default_gain.events[0].decided_at / 1e-3) != got["tick"]


def test_bad_input_is_named(samples):
    with pytest.raises(ValueError, match="ClassifierConfig has no field 'work_marign'"):
        cf.fit_samples(samples, thresholds(), K_I, grid={"work_marign": (0.1,)})
    with pytest.raises(ValueError, match="holdout = 1.0: expected a fraction in"):
        cf.fit_samples(samples, thresholds(), K_I, holdout=1.0)
    with pytest.raises(safereflex.ConfigError, match="fall_fraction"):
        cf.fit_samples(samples, thresholds(), K_I, grid={"fall_fraction": (1.5,)})
    with pytest.raises(ValueError, match="3 logs but 2 labels"):
        cf.prepare([None] * 3, ["collision"] * 2, cs.robot_model("panda"))


def test_the_command_writes_the_fit_and_names_a_bad_label(runs, tmp_path, capsys):
    rows = []
    for k, (sc, lg, _) in enumerate(runs[:8]):
        path = tmp_path / "logs" / f"{sc.name}.csv"
        path.parent.mkdir(exist_ok=True)
        logs.save_csv(path, lg.t, {"q": lg.q, "qd": lg.qd, "tau": lg.tau})
        rows.append(f"logs/{path.name},{sc.label}")
    labels = tmp_path / "labels.csv"
    labels.write_text("log,label\n" + "\n".join(rows) + "\n")
    out = tmp_path / "fit"
    code = cli.main(["tune-classifier", str(labels), "--urdf", str(cs.ROBOTS["panda"]["urdf"]), "--base", "panda_link0",
                     "--tip", "panda_link8", "--thresholds", "3%", "--torque", "held", "--grid",
                     "work_margin=0.003,1", "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "held-out:" in printed and "output:" in printed
    report = json.loads((out / "results.json").read_text())
    assert len(report["fitted_config"]["logs"]) == 8 and report["fitted"] == {"work_margin": 0.003}
    rec = tomllib.loads((out / "recommendation.toml").read_text())
    assert rec == {"classification": {"work_margin": 0.003}}
    assert (out / "delays.png").stat().st_size > 0
    labels.write_text("log,label\n" + rows[0].rsplit(",", 1)[0] + ",push\n")
    assert cli.main(["tune-classifier", str(labels), "--robot", "lwr3", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "labels.csv:2: label 'push': expected one of collision, intended" in err
