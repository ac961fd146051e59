"""`safereflex tune CONFIG`: Monte Carlo threshold tuning, end to end and what it means.

- The example (examples/configs/lwr3_tune.toml) runs from the command line (8 runs) and writes
  results.json, recommendation.toml, tuning.png and effective_config.toml; the recommendation
  pasted into the example loads, and the effective configuration loads back to the run's.
- Reproducible: the same seed gives bitwise the same results.json with 1 and 2 workers; another
  seed gives other results.
- The statistics: the Clopper-Pearson bound against an exact binomial sum written here and its
  closed form for 0 events; per joint the recommendation lets at most the allowed number of free
  motions over it, and the next lower observed residual would break the target.
- The open-loop prediction is what the pipeline does: with the recommended thresholds (and a
  dynamic threshold, min_samples = 2) the pipeline itself, reacting, detects the probe exactly
  at the predicted delay, and a free motion alarms iff a residual exceeded a threshold.
- The plant's model error: with no error the rebuilt plant model is the nominal one; masses x s
  scale g(q) by s; a payload adds -J_v^T m_p gravity at its point (point_jacobian, independent).
- Physics: a larger mass error and payload raise the recommended thresholds of the loaded joints
  2 and 4; a larger sensor noise raises the thresholds where noise dominates.
- Elastic mode (the balloon example, 2 runs) tunes too; bad configurations and options exit
  with code 2 and a message naming the key.
- Too few runs for the target: every file is written, the recommendation commented out under
  the reason (pasted as it is it sets nothing), exit code 3 (EXIT_NOT_DEMONSTRATED).
- The workers get the configuration held in memory (loads_config, with_values), with fork and
  with spawn; Ctrl-C, SIGTERM and SIGKILL of a 2-worker run return within 2 s and leave no
  process of its session.
"""

import json
import math
import os
import signal
import time
import tomllib

import numpy as np
import pytest

import safereflex
from safereflex import cli
from safereflex import config as C
from safereflex import tune as T

import processes
from conftest import ROOT

EXAMPLE = ROOT / "examples" / "configs" / "lwr3_tune.toml"
BALLOON = ROOT / "examples" / "configs" / "lwr3_balloon_strategy3.toml"


def run_cli(argv, capsys):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


NO_PLOT = "\n[output]\nplot = false\n"


def variant(tmp_path, name, replace=(), append=NO_PLOT):
    """The example with some lines replaced (exact text) and text appended (by default: no figure)."""
    text = EXAMPLE.read_text()
    for old, new in replace:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text + append)
    return path


def results(out_dir):
    return json.loads((out_dir / "results.json").read_text())


def without_timing(rep):
    return {k: v for k, v in rep.items() if k not in ("wall_time_s", "workers")}


RUNS = 6  # of the checked run
SHORT = [("duration = 0.8", "duration = 0.4"), ("t0 = 0.5", "t0 = 0.25"), ("t1 = 0.7", "t1 = 0.35")]


@pytest.fixture(scope="module")
def example_run(tmp_path_factory):
    """The example, 8 runs on 2 workers."""
    out = tmp_path_factory.mktemp("tune_example")
    code = cli.main(["tune", str(EXAMPLE), "--out", str(out), "--runs", "8", "--workers", "2"])
    assert code == T.EXIT_NOT_DEMONSTRATED == 3  # 8 runs cannot demonstrate 5 % at 95 %
    return out


@pytest.fixture(scope="module")
def checked_run(tmp_path_factory):
    """A short variant with a dynamic threshold, min_samples = 2 and a target that 6 runs can
    demonstrate (0.6: one false alarm in 6 allowed)."""
    tmp = tmp_path_factory.mktemp("tune_checked")
    path = variant(tmp, "checked.toml", SHORT + [
        ("r_low_fraction = 0.05", "r_low_fraction = 0.05\nmodel_uncertainty = 0.05\nmin_samples = 2"),
        ("target_false_alarm_rate = 0.05", "target_false_alarm_rate = 0.6")])
    out = tmp / "out"
    assert cli.main(["tune", str(path), "--out", str(out), "--runs", str(RUNS), "--workers", "2"]) == 0
    snippet = (out / "recommendation.toml").read_text()  # demonstrated: the line is active, to paste
    assert tomllib.loads(snippet)["thresholds"]["r_low"] == results(out)["recommended_r_low_Nm"]
    return C.load_config(path).with_values({"tune.runs": RUNS}), results(out)


def test_the_example_runs_and_writes_its_outputs(example_run, capsys):
    out = example_run
    for name in ("results.json", "recommendation.toml", "tuning.png", "effective_config.toml", "manifest.json"):
        assert (out / name).is_file(), name
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["command"] == "tune"
    assert manifest["files"] == sorted(["results.json", "recommendation.toml", "tuning.png", "effective_config.toml"])
    rep = results(out)
    cfg = C.load_config(EXAMPLE)
    assert rep["runs"] == 8 and len(rep["per_run"]) == 8 and rep["probe_runs"] == 8
    # 8 runs cannot show a 5 % rate at 95 %: 0 of 8 bounds it at 1 - 0.05^(1/8) = 31 %
    assert not rep["target_demonstrated"] and rep["runs_needed_for_target"] == 59
    assert rep["arm"]["false_alarms"] == 0
    # the push on link 4 is seen by joints 2 and 4 in every run, within 50 ms
    for j in (1, 3):
        d = rep["joints"][j]["delay_at_recommended"]
        assert d["detected_fraction"] == 1.0 and 0 < d["median_s"] < 0.05, d
    # not demonstrated: the snippet pasted as it is sets nothing; it says why, and its commented
    # line, uncommented and pasted into the example, is a valid configuration with those thresholds
    snippet = (out / "recommendation.toml").read_text()
    assert tomllib.loads(snippet) == {}
    assert "NOT DEMONSTRATED" in snippet and "--runs 59" in snippet
    (line,) = [l[2:] for l in snippet.splitlines() if l.startswith("# r_low = ")]
    r_low = tomllib.loads(line)["r_low"]
    assert r_low == rep["recommended_r_low_Nm"]
    pasted = variant(out, "pasted.toml", [("r_low_fraction = 0.05", line)], append="")
    assert C.load_config(pasted)["thresholds.r_low"] == tuple(r_low)
    effective = C.load_config(out / "effective_config.toml")
    assert effective.same_as(cfg.with_values({"tune.runs": 8, "tune.workers": 2}))


def test_same_seed_same_results_with_1_and_2_workers_other_seed_differs(tmp_path, capsys):
    path = variant(tmp_path, "repro.toml", SHORT)
    reps = {}
    for name, extra in (("w1", ["--workers", "1"]), ("w2", ["--workers", "2"]), ("s2", ["--workers", "2", "--seed", "2"])):
        code, out, err = run_cli(["tune", path, "--out", tmp_path / name, "--runs", "3"] + extra, capsys)
        assert code == T.EXIT_NOT_DEMONSTRATED, err  # 3 runs: every file written, the target not shown
        for text in ("recommended", "free max", "lwr3_joint_7", "whole arm", "NOT DEMONSTRATED", "output written to"):
            assert text in out, text
        reps[name] = without_timing(results(tmp_path / name))
    assert not (tmp_path / "w1" / "tuning.png").exists()  # output.plot = false
    assert json.dumps(reps["w1"]) == json.dumps(reps["w2"])  # floats written exactly: bitwise the same
    assert reps["s2"]["per_run"][0]["mass_scale"] != reps["w1"]["per_run"][0]["mass_scale"]
    assert reps["s2"]["recommended_r_low_Nm"] != reps["w1"]["recommended_r_low_Nm"]


def exact_cdf(x, n, p):
    return sum(math.comb(n, k) * p ** k * (1 - p) ** (n - k) for k in range(x + 1))


def test_clopper_pearson_bound():
    for n in (8, 50, 200):
        assert T.upper_bound(0, n, 0.95) == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-12)
        for x in (1, 3, 7):
            u = T.upper_bound(x, n, 0.95)
            assert exact_cdf(x, n, u) == pytest.approx(0.05, rel=1e-9)
            assert T.upper_bound(x - 1, n, 0.95) < u < T.upper_bound(x + 1, n, 0.95)
        assert T.upper_bound(n, n, 0.95) == 1.0
    # 200 runs, target 5 %: 4 allowed (bound 4.9 %), 5 not (5.7 %)
    assert T.allowed_exceedances(200, 0.05, 0.95) == 4
    assert T.upper_bound(4, 200, 0.95) <= 0.05 < T.upper_bound(5, 200, 0.95)
    assert T.allowed_exceedances(58, 0.05, 0.95) is None and T.allowed_exceedances(59, 0.05, 0.95) == 0
    assert T.runs_needed(0.05, 0.95) == 59 and T.runs_needed(0.01, 0.95) == 299


def test_the_bound_has_the_closed_forms_at_both_ends():
    """Clopper-Pearson from scipy's Beta quantile against the closed forms: 0 of n gives
    (1 - u)^n = 1 - c, n - 1 of n gives 1 - u^n = 1 - c; and the binomial CDF against the sum."""
    for c in (0.5, 0.9, 0.95, 0.99, 0.999):
        for n in (1, 2, 8, 59, 1000):
            assert T.upper_bound(0, n, c) == pytest.approx(1 - (1 - c) ** (1 / n), rel=1e-12)
            assert T.upper_bound(n - 1, n, c) == pytest.approx(c ** (1 / n), rel=1e-12)
    for n, p in ((10, 0.3), (200, 0.02), (59, 0.05)):
        for x in (0, 1, 4, 9):
            assert T.binomial_cdf(x, n, p) == pytest.approx(exact_cdf(x, n, p), rel=1e-12)
    assert T.binomial_cdf(3, 10, 0.0) == 1.0 and T.binomial_cdf(3, 10, 1.0) == 0.0 and T.binomial_cdf(10, 10, 1.0) == 1.0


def test_the_recommendation_meets_the_target_and_is_the_smallest(checked_run):
    cfg, rep = checked_run
    x = rep["allowed_false_alarms"]
    assert x == 1 and rep["target_demonstrated"]
    assert T.upper_bound(x, RUNS, 0.95) <= 0.6 < T.upper_bound(x + 1, RUNS, 0.95)
    free = np.array([r["free_max_Nm"] for r in rep["per_run"]])
    for j, joint in enumerate(rep["joints"]):
        rec = joint["recommended_r_low_Nm"]
        over = int(np.sum(free[:, j] > rec))
        assert over <= x and over == joint["false_alarms"]
        desc = np.sort(free[:, j])[::-1]
        assert desc[x] <= rec <= desc[x] * (1 + 1e-3)  # the (x+1)-th largest, rounded up
        assert rec >= desc[x + 1]  # >= every residual but the x largest
        assert np.sum(free[:, j] > desc[x + 1]) >= x + 1  # one order statistic lower breaks the target
        # the curve agrees with the runs
        c = joint["curve"]
        for th, k in zip(c["threshold_Nm"], c["false_alarms"]):
            assert k == int(np.sum(free[:, j] > th))


def test_the_pipeline_detects_at_the_predicted_delay(checked_run):
    """The delay is predicted from open-loop residuals; here the pipeline itself runs with the
    recommended thresholds (reacting) and its first detection must be at that instant."""
    cfg, rep = checked_run
    rec = rep["recommended_r_low_Nm"]
    free = np.array([r["free_max_Nm"] for r in rep["per_run"]])
    alarming = [i for i in range(RUNS) if rep["per_run"][i]["arm_false_alarm"]]
    quiet = [i for i in range(RUNS) if i not in alarming]
    # one run is allowed over each joint's threshold: joint alone m samples in a row over it is an
    # arm alarm too (the detector counts samples with any joint over)
    assert set(i for i in range(RUNS) if (free[i] > rec).any()) <= set(alarming)
    assert quiet and alarming and rep["arm"]["false_alarms"] == len(alarming)
    for i in quiet[:2] + alarming[:1]:
        var = T.draw_variation(cfg, i)
        assert {k: list(v) if isinstance(v, tuple) else v for k, v in var.as_dict().items()} == {
            k: rep["per_run"][i][k] for k in var.as_dict()}  # the run is rebuilt from (seed, index) alone
        free_trace = T.simulate_variant(cfg, var, probe=False, r_low=rec)
        alarms = [e for e in free_trace["events"] if e["cause"] == "collision"]
        assert bool(alarms) == (i in alarming), (i, alarms)
        if i in alarming:
            continue
        probe = T.simulate_variant(cfg, var, probe=True, r_low=rec)
        detections = [e for e in probe["events"] if e["cause"] == "collision"]
        predicted, onset = rep["per_run"][i]["arm_delay_s"], rep["per_run"][i]["onset_s"]
        assert predicted is not None and predicted > 0 and detections
        assert detections[0]["tick"] * probe["joint_dt"] - onset == pytest.approx(predicted, abs=1e-9)
        # each joint alone would detect no earlier than the arm
        delays = [d for d in rep["per_run"][i]["delay_at_recommended_s"] if d is not None]
        assert min(delays) >= predicted - 1e-12


def test_the_plant_model_carries_the_model_error():
    cfg = C.load_config(EXAMPLE)
    nominal, n = cfg.model, cfg.model.dof
    q = np.radians([10, 40, 5, -60, 20, 30, 10])
    same = T.plant_model(cfg, (1.0,) * n, 0.0)
    assert np.array_equal(same.masses, nominal.masses)
    d0, d1 = safereflex.Dynamics(nominal), safereflex.Dynamics(same)
    assert np.allclose(d1.gravity(q), d0.gravity(q), rtol=0, atol=1e-12)
    assert np.allclose(d1.mass_matrix(q), d0.mass_matrix(q), rtol=0, atol=1e-12)
    scaled = T.plant_model(cfg, (1.1,) * n, 0.0)
    assert np.allclose(scaled.masses, 1.1 * nominal.masses, rtol=1e-14)
    assert np.allclose(safereflex.Dynamics(scaled).gravity(q), 1.1 * d0.gravity(q), rtol=1e-12, atol=1e-12)
    m_p, offset = 0.7, np.array(cfg["tune.payload_offset"])
    loaded = T.plant_model(cfg, (1.0,) * n, m_p)
    assert loaded.masses[-1] == pytest.approx(nominal.masses[-1] + m_p, rel=1e-14)
    J = safereflex._core.point_jacobian(nominal, q, n - 1, offset)[3:]
    dg = safereflex.Dynamics(loaded).gravity(q) - d0.gravity(q)
    assert np.allclose(dg, -J.T @ (m_p * nominal.gravity), rtol=0, atol=1e-10)


def test_more_model_error_or_noise_raises_the_thresholds(tmp_path, capsys):
    base = SHORT + [("noise_scale = [0.5, 2.0]", "noise_scale = [1.0, 1.0]"),
                    ("trajectory_offset_deg = 5.0", "trajectory_offset_deg = 0.0")]
    cases = {
        "exact": [("mass_error_percent = 5.0", "mass_error_percent = 0.0"), ("payload_kg = 0.5", "payload_kg = 0.0")],
        "error": [("mass_error_percent = 5.0", "mass_error_percent = 10.0"), ("payload_kg = 0.5", "payload_kg = 1.0")],
        "noisy": [("mass_error_percent = 5.0", "mass_error_percent = 0.0"), ("payload_kg = 0.5", "payload_kg = 0.0"),
                  ("velocity_noise = 1e-3", "velocity_noise = 4e-3")],
    }
    rec = {}
    for name, rep_lines in cases.items():
        path = variant(tmp_path, f"{name}.toml", base + rep_lines)
        code, _, err = run_cli(["tune", path, "--out", tmp_path / name, "--runs", "3", "--workers", "2"], capsys)
        assert code == T.EXIT_NOT_DEMONSTRATED, err
        rec[name] = np.array(results(tmp_path / name)["recommended_r_low_Nm"])
    # gravity-loaded joints 2 and 4: the plant's extra (or missing) mass shows as a residual
    assert (rec["error"][[1, 3]] > 3 * rec["exact"][[1, 3]]).all(), rec
    # four times the velocity noise, without model error: the residual is mostly noise (the
    # momentum M qd carries the qd noise), so every threshold grows about fourfold
    assert (rec["noisy"] > 2.5 * rec["exact"]).all(), rec


def test_elastic_mode_tunes_the_balloon(tmp_path, capsys):
    path = tmp_path / "balloon_tune.toml"
    path.write_text(BALLOON.read_text() + "\n[tune]\nnoise_scale = [0.5, 2.0]\nspeed_deg_s = [90.0, 110.0]\n"
                    "mass_error_percent = 5.0\npayload_kg = 0.3\n")  # model error reaches the elastic plant
    code, out, err = run_cli(["tune", path, "--out", tmp_path / "o", "--runs", "2", "--workers", "2"], capsys)
    assert code == T.EXIT_NOT_DEMONSTRATED, err
    rep = results(tmp_path / "o")
    assert rep["mode"] == "elastic" and rep["probe_runs"] == 2
    d = rep["joints"][3]["delay_at_recommended"]  # the balloon loads joint 4 most (SPEC section 3)
    assert d["detected_fraction"] == 1.0 and 0 < d["median_s"] < 0.1, d


@pytest.mark.parametrize("text, expected", [
    ("[tune]\nruns = 0\n", "tune.runs = 0: expected an integer >= 1"),
    ("[tune]\nrun = 10\n", "unknown key 'tune.run' in {path}; did you mean 'tune.runs'?"),
    ("[tune]\nspeed_deg_s = [40.0, 20.0]\n", "tune.speed_deg_s = [40.0, 20.0]: expected a list of 2 numbers [low, "
                                            "high] > 0 [deg/s] with low <= high"),
    ("[tune]\nnoise_scale = [1.0]\n", "tune.noise_scale = [1.0]: expected a list of 2 numbers [low, high] >= 0, "
                                     "got 1 values"),
    ("[tune]\ntarget_false_alarm_rate = 1.5\n", "tune.target_false_alarm_rate = 1.5: expected a number in (0, 1)"),
    ("[tune]\nmass_error_percent = -5\n", "tune.mass_error_percent = -5: expected a number in [0, 100) [%]"),
    ("[tune]\ntrajectory_offset_deg = 200\n", "tune.trajectory_offset_deg[0] = 200.0: expected a number <= "),
])
def test_bad_tune_tables_exit_with_code_2(text, expected, tmp_path, capsys):
    body = EXAMPLE.read_text().split("[tune]")[0]
    path = tmp_path / "bad.toml"
    path.write_text(body + text)
    code, out, err = run_cli(["tune", path, "--out", tmp_path / "o"], capsys)
    assert code == 2, err
    assert expected.format(path=path) in err and str(path) in err, err
    assert not (tmp_path / "o").exists()


def test_what_the_tuner_cannot_do_exits_with_code_2(tmp_path, capsys):
    dynamic = tmp_path / "elastic_dynamic.toml"
    dynamic.write_text(BALLOON.read_text().replace("[reaction]", "[thresholds]\nk_qd = 0.5\n\n[reaction]"))
    code, _, err = run_cli(["tune", dynamic, "--out", tmp_path / "o"], capsys)
    assert code == 2 and "the elastic trace does not record the dynamic threshold" in err, err
    code, _, err = run_cli(["tune", EXAMPLE, "--out", tmp_path / "o", "--runs", "0"], capsys)
    assert code == 2 and "--runs = 0: expected an integer >= 1" in err, err
    code, _, err = run_cli(["tune", tmp_path / "missing.toml"], capsys)
    assert code == 2 and "configuration file not found" in err, err
    assert not (tmp_path / "o").exists()


# ---- the workers: the parent's configuration, and no process left behind -----------------------

def test_workers_get_the_configuration_held_in_memory(tmp_path):
    """In-memory changes reach the workers: with a configuration that exists only in memory
    (loads_config) and a with_values change, 1 and 2 workers give bitwise the same report, and the
    change shows in it. (The workers used to load cfg.source from disk again: '<in memory>' was
    not found with 2 workers, and a with_values change was dropped there but kept with 1.)"""
    text = variant(tmp_path, "mem.toml", SHORT).read_text()
    base = C.loads_config(text, source="<in memory>", base_dir=ROOT).with_values({"tune.runs": 2})
    noisy = base.with_values({"sensors.velocity_noise": tuple(4 * x for x in base["sensors.velocity_noise"])})
    report = lambda cfg, workers: json.dumps(T.analyse(cfg, T.run_all(cfg, workers)))
    one = report(noisy, 1)
    assert report(noisy, 2) == one
    assert report(base, 2) != one


def test_a_configuration_crosses_to_a_spawned_worker_as_held():
    """The start methods that pickle (spawn: macOS, Windows; forkserver) get the same Config:
    its values and contacts, the model rebuilt and checked; the run there equals the run here."""
    import multiprocessing
    import os
    import pickle

    cfg = C.load_config(EXAMPLE).with_values({"tune.runs": 1, "simulation.duration": 0.3, "tune.seed": 7})
    back = pickle.loads(pickle.dumps(cfg))
    assert back.same_as(cfg) and back.source == cfg.source and back["tune.seed"] == 7
    assert C.loading.model_fingerprint(back.model) == C.loading.model_fingerprint(cfg.model)
    with multiprocessing.get_context("spawn").Pool(1, initializer=T._init_worker, initargs=(cfg, os.getpid())) as pool:
        index, there = pool.apply(T._run_in_worker, (0,))
    here = T.run_one(cfg, 0)
    assert index == 0 and there["free_max"] == here["free_max"] and there["records"] == here["records"]
    # the model is built from the robot.* keys: changing them in memory would leave it behind
    with pytest.raises(KeyError, match="robot.builtin"):
        cfg.with_values({"robot.builtin": "elbow_3r"})


INTERRUPTIONS = {  # how, the signal sent (to the group for a terminal's Ctrl-C), the exit code, the message
    "ctrl-c": (lambda p: os.killpg(p.pid, signal.SIGINT), 130, "safereflex: interrupted"),
    "sigterm": (lambda p: p.send_signal(signal.SIGTERM), 143, "safereflex: terminated (SIGTERM)"),
    "sigkill": (lambda p: p.kill(), -signal.SIGKILL, None),
}


@processes.needs_proc
@pytest.mark.parametrize("how", list(INTERRUPTIONS))
def test_interrupting_tune_stops_every_worker_at_once(how, tmp_path):
    """tune with 2 workers, interrupted once both work: it returns within 2 s (exit 130 for
    Ctrl-C, 143 for SIGTERM, each with one line and no traceback) and no process of its session
    is left, also when the parent is killed outright (the workers die with it). It used to wait
    for every submitted run, and a killed parent left its workers running."""
    send, code, message = INTERRUPTIONS[how]
    proc = processes.start_cli(["tune", EXAMPLE, "--out", tmp_path / "o", "--runs", "40", "--workers", "2"])
    try:
        assert processes.wait_until(lambda: len(processes.children(proc.pid)) >= 2, 60), proc.stderr.read()
        time.sleep(1.0)  # the runs have begun
        start = time.monotonic()
        send(proc)
        _, err = proc.communicate(timeout=10)
        elapsed = time.monotonic() - start
        assert processes.wait_until(lambda: not processes.session_processes(proc.pid), 2.0), \
            processes.session_processes(proc.pid)
    finally:
        processes.kill_session(proc)
    assert elapsed < 2.0, elapsed
    assert proc.returncode == code, err
    if message is not None:
        assert err.rstrip().splitlines()[-1] == message and "Traceback" not in err, err
    assert not (tmp_path / "o" / "results.json").exists()  # interrupted before writing: nothing half-done
