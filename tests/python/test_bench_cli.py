"""`safereflex bench --python` end to end, and the NumPy + Pinocchio peer it times us against.

No timing assertions (this is a shared machine; the figures are in benches/PYTHON.md). What is
checked is what makes the figures mean something:
- the run writes every number to JSON, and the numbers are consistent with each other (overhead =
  per call - C++ per sample, ratio = peer time / ours, the target verdict follows the figures);
- the residual timed is a real one: it recovers the log's injected external torque, and the two
  independent implementations (safereflex's fused C++ pass, Pinocchio's crba + Coriolis matrix +
  gravity) agree on it to < 1e-6 before anything is timed;
- the peer is the same discrete observer as safereflex.momentum_residual in both torque modes,
  with friction and per-joint gains, and its vectorised low-pass equals the plain recursion;
- a disagreement stops the run with exit code 1; without Pinocchio the peer is skipped with a
  message; bad arguments give exit code 2.
"""

import json

import numpy as np
import pinocchio  # noqa: F401  (the peer; CI installs the wheel `pin`)
import pytest

import safereflex
from safereflex import bench, cli

from conftest import ROBOTS

PANDA = str(ROBOTS / "panda.urdf")
FAST = ["--repeats", "1", "--peer-repeats", "1", "--min-time", "0.005"]


def run_cli(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_bench_python_writes_consistent_numbers(tmp_path, capsys):
    path = tmp_path / "bench.json"
    argv = ["bench", "--python", "--samples", "2000", "--json", str(path), "--panda", PANDA, "--min-time", "0.02"]
    code, out, err = run_cli(argv, capsys)
    assert code == 0, err
    res = json.loads(path.read_text())
    assert res["schema"] == "safereflex-bench-python-1"
    assert res["settings"]["samples"] == 2000 and res["settings"]["panda_skipped"] is None
    assert {"cpu", "python", "numpy", "pinocchio", "load_average_start", "load_average_end"} <= set(res["machine"])

    calls = {(row["call"], row["model"]): row for row in res["per_call"]}
    for model in ("planar_2r", "lwr3"):
        for call in ("Dynamics.gravity", "Dynamics.observer_terms", "momentum_residual, 1-sample log"):
            assert calls[call, model]["per_call_ns"] > 0
    assert calls["RigidPipeline.tick (holding still)", "lwr3"]["per_call_ns"] > 0
    batch = {row["model"]: row for row in res["batch"]}
    assert set(batch) == {"planar_2r", "lwr3", "panda"}
    for row in res["per_call"]:
        if row["overhead_ns"] is not None:
            # the C++ reference is the model's marginal batch cost per sample
            assert row["cpp_ns"] == batch[row["model"]]["safereflex"]["marginal_ns_per_sample"]
            assert row["overhead_ns"] == pytest.approx(row["per_call_ns"] - row["cpp_ns"])
    assert calls["Dynamics.observer_terms", "lwr3"]["overhead_kind"] == "lower bound"

    for name, row in batch.items():
        a = row["agreement"]
        assert a["ok"] and a["residual_max_rel_diff"] < 1e-6, (name, a)
        assert a["mass_matrix_max_rel_diff"] < 1e-9 and a["gravity_max_rel_diff"] < 1e-9, (name, a)
        # the log's torque is consistent to O(dt^2): r = tau_K (1 - e^-K_I t), to 1e-3 of |tau_K|
        assert row["residual_vs_tau_K"] < 1e-3, (name, row["residual_vs_tau_K"])
        ours, peer = row["safereflex"], row["peer"]
        assert ours["samples_per_s"] == pytest.approx(2000 / ours["seconds"])
        assert row["ratio"] == pytest.approx(peer["ns_per_sample"] / ours["ns_per_sample"])
    target = res["target"]
    assert set(target["samples_per_s"]) == {"lwr3", "panda"}  # the 7-DoF rows
    assert target["worst"] == min(target["samples_per_s"].values())
    assert target["met"] == (target["worst"] >= 1e6)
    assert f"target: batch residual >= 10^6 samples/s for 7 DoF from Python: " \
           f"{'met' if target['met'] else 'MISSED'}" in out
    assert "1. per-call time from Python" in out and "2. batch momentum residual, 2000 samples" in out


@pytest.mark.parametrize("torque", ["held", "sampled"])
def test_peer_is_the_same_observer(tmp_path, torque):
    # planar_2r with friction and a gain per joint, on a log that is not the bench's own
    text = (safereflex.models.MODEL_DIR / "planar_2r.drive.toml").read_text()
    text = text.replace("friction_viscous = 0.0", "friction_viscous = 2.0").replace("friction_coulomb = 0.0",
                                                                                  "friction_coulomb = 1.5")
    (tmp_path / "f.toml").write_text(text)
    model = safereflex.models.planar_2r().with_drive_file(tmp_path / "f.toml")
    assert model.friction_coulomb.tolist() == [1.5, 1.5]
    rng = np.random.default_rng(4)
    q, qd, tau, _ = bench.residual_log(model, 400, seed=9)
    tau = tau + rng.normal(0.0, 2.0, tau.shape)
    K = np.array([25.0, 60.0])
    pm, pd = bench.pinocchio_model(model, safereflex.models.MODEL_DIR / "planar_2r.urdf")
    friction = (model.friction_viscous, model.friction_coulomb, model.friction_velocity_scale)
    theirs = bench.pinocchio_momentum_residual(pm, pd, q, qd, tau, dt=1e-3, K_I=K, torque=torque, friction=friction)
    ours = safereflex.momentum_residual(model, q, qd, tau, dt=1e-3, K_I=K, torque=torque)
    assert np.abs(ours).max() > 1.0  # a residual worth comparing
    assert np.abs(ours - theirs).max() / np.abs(ours).max() < 1e-9
    # without the friction the peer is a different observer, and it shows
    bare = bench.pinocchio_momentum_residual(pm, pd, q, qd, tau, dt=1e-3, K_I=K, torque=torque)
    assert np.abs(ours - bare).max() > 0.1


@pytest.mark.parametrize("a", [[0.975, 0.9], [0.5, 0.1], [1 - 1e-9, 0.999]])
@pytest.mark.parametrize("M", [1, 7, 1000])
def test_first_order_scan_is_the_recursion(a, M):
    a = np.array(a)
    u = np.random.default_rng(M).normal(size=(M, 2))
    y, expected = np.zeros(2), np.empty((M, 2))
    for k in range(M):
        y = a * y + u[k]
        expected[k] = y
    got = bench.first_order_scan(u, a)
    assert np.abs(got - expected).max() <= 1e-12 * max(np.abs(expected).max(), 1.0)


def test_a_disagreement_stops_the_run(tmp_path, capsys, monkeypatch):
    real = bench.pinocchio_momentum_residual
    monkeypatch.setattr(bench, "pinocchio_momentum_residual", lambda *a, **k: real(*a, **k) * (1 + 1e-5))
    path = tmp_path / "b.json"
    code, out, err = run_cli(["bench", "--samples", "200", "--panda", PANDA, "--json", str(path), *FAST], capsys)
    assert code == 1
    assert "FAILED: lwr3: safereflex against NumPy + Pinocchio" in err and "tolerance 1e-06" in err
    res = json.loads(path.read_text())
    for row in res["batch"]:
        assert not row["agreement"]["ok"] and 5e-6 < row["agreement"]["residual_max_rel_diff"] < 2e-5
        assert row["peer"] is None and row["peer_skipped"] == "the residuals disagree: not timed"


def test_without_pinocchio_the_peer_is_skipped(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "pinocchio", None)  # import pinocchio -> ImportError
    path = tmp_path / "b.json"
    code, out, err = run_cli(["bench", "--samples", "200", "--panda", PANDA, "--json", str(path), *FAST], capsys)
    assert code == 0, err
    assert "Pinocchio is not installed (pip install pin): the NumPy + Pinocchio peer is skipped" in err
    res = json.loads(path.read_text())
    assert res["machine"]["pinocchio"] is None
    for row in res["batch"]:
        assert row["peer"] is None and row["ratio"] is None and row["agreement"] is None
        assert row["safereflex"]["samples_per_s"] > 0


@pytest.mark.parametrize("argv, message", [
    (["--samples", "5"], "--samples: expected an integer >= 10, got 5"),
    (["--repeats", "0"], "--repeats: expected an integer >= 1, got 0"),
    (["--peer-repeats", "-1"], "--peer-repeats: expected an integer >= 1, got -1"),
    (["--min-time", "0"], "--min-time: expected a finite number of seconds > 0, got 0.0"),
    (["--min-time", "nan"], "--min-time: expected a finite number of seconds > 0, got nan"),
    (["--core", "4096"], "--core: expected one of the cores this process may use"),
    (["--panda", "no/such.urdf"], "--panda: no/such.urdf: URDF file not found"),
])
def test_bad_arguments_exit_2(argv, message, capsys, tmp_path):
    path = tmp_path / "b.json"
    code, out, err = run_cli(["bench", "--python", *argv, "--json", str(path)], capsys)
    assert code == 2 and message in err, err
    assert not path.exists()


def test_unparsable_arguments_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["bench", "--samples", "many"])
    assert e.value.code == 2 and "invalid int value: 'many'" in capsys.readouterr().err
