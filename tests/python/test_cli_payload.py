"""`safereflex payload LOG`: the payload of a log written as payload.json that `safereflex replay
--payload` takes back; on a motion of the loaded lwr3 with Pinocchio's torques (an independent
implementation), the estimate is the load and the replayed floor falls to the residual's own."""

import json

import numpy as np
import pytest

from safereflex import cli
from test_payload import COM, INERTIA, MASS, motion_log, still_log


def write_log(path, q, qd, tau, dt=1e-3):
    np.savez(path, t=dt * np.arange(len(q)), q=q, qd=qd, tau=tau)
    return path


def test_a_motion_log_gives_the_load_and_replay_takes_it_back(tmp_path, capsys):
    _, q, qd, tau = motion_log("lwr3", 4.0)
    log = write_log(tmp_path / "moving.npz", q, qd, tau)
    assert cli.main(["payload", str(log), "--robot", "lwr3", "--method", "motion", "--out", str(tmp_path / "est")]) == 0
    text = capsys.readouterr().out
    est = json.loads((tmp_path / "est" / "payload.json").read_text())
    print(text)
    assert est["mass"] == pytest.approx(MASS, rel=1e-5) and np.allclose(est["com"], COM, atol=1e-5)
    assert est["inertia"] is not None and np.abs(np.array(est["inertia"]) - INERTIA).max() < 0.02 * np.abs(INERTIA).max()
    floor = est["residual_floor"]
    assert max(floor["with"]) < 0.01 * max(floor["without"])  # the load was all the residual saw
    assert (tmp_path / "est" / "payload.png").is_file() and "mass   1.5000" in text
    # replay with it, and with the same load given by hand
    for spec in (str(tmp_path / "est" / "payload.json"), f"{MASS},{COM[0]},{COM[1]},{COM[2]}"):
        out = tmp_path / ("replay" + str(len(spec)))
        assert cli.main(["replay", str(log), "--robot", "lwr3", "--payload", spec, "--out", str(out)]) == 0
        summary = json.loads((out / "summary.json").read_text())
        assert summary["model"]["payload"]["mass"] == pytest.approx(MASS, rel=1e-5)
    capsys.readouterr()


def test_still_poses_by_default_and_bad_payload_specs_are_named(tmp_path, capsys):
    _, q, qd, tau = still_log("lwr3", 6, 100, 0.0, 1)
    log = write_log(tmp_path / "still.npz", q, qd, tau)
    assert cli.main(["payload", str(log), "--robot", "lwr3", "--out", str(tmp_path / "est"), "--no-plot"]) == 0
    est = json.loads((tmp_path / "est" / "payload.json").read_text())
    assert est["method"] == "still" and est["poses"] == 6 and est["inertia"] is None
    assert est["mass"] == pytest.approx(MASS, rel=1e-9)
    capsys.readouterr()
    for spec, message in (("1.5,0.1", "MASS,CX,CY,CZ"), (str(tmp_path / "none.json"), "no such file"),
                          ("-1,0,0,0", "mass")):
        code = cli.main(["replay", str(log), "--robot", "lwr3", f"--payload={spec}", "--out", str(tmp_path / "r")])
        err = capsys.readouterr().err
        assert code == 2 and message in err, (spec, err)
