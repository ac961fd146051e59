"""`safereflex simulate CONFIG [--out DIR]` end to end, and what its runs mean physically.

- Every example runs through the command line and writes traces.npz, summary.json,
  simulation.png and effective_config.toml; the effective configuration loads back to the run's
  configuration.
- Rigid push on link 4: detected after the push begins, within 50 ms; over the episode the
  isolated link is the last joint that J_v^T F (computed here from point_jacobian, not from the
  trace) loads above its threshold; the same file without the push raises nothing.
- Elastic balloon (strategy 3): detected after the first touch; the isolated link is the last
  joint on which the balloon's own joint torque (the simulator's contact tau_K) exceeds r_low;
  after the reflex the balloon is released. Without the balloon: no detection.
- Bad files give exit code 2 with the message on stderr, and nothing is written.
- The rigid runs are driven along safereflex.TrapezoidProfile, the profile the elastic simulator
  follows inside (its theta_d in NORMAL with reference = motor).
- One trace schema: simulate_rigid and simulate_elastic return the same keys (and per-contact keys)
  for the shared quantities, shaped alike; the elastic trace adds exactly its five own signals. The
  rigid simulator runs in another thread while Python goes on (the GIL is released), and a rigid
  configuration with a balloon and a human arm maps onto it.
"""

import io
import json
import re

import numpy as np
import pytest

import safereflex
from safereflex import cli
from safereflex import config as C
from safereflex import simulate as S

from conftest import ROOT

EXAMPLES = sorted((ROOT / "examples" / "configs").glob("*.toml"))
RIGID = ROOT / "examples" / "configs" / "lwr3_rigid_push.toml"
BALLOON = ROOT / "examples" / "configs" / "lwr3_balloon_strategy3.toml"


def run_cli(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def without_contacts(path, tmp_path):
    """The example's text with its [[contacts]] tables removed (they come last in the examples)."""
    text = path.read_text()
    new = tmp_path / path.name.replace(".toml", "_free.toml")
    new.write_text(text[:text.index("[[contacts]]")])
    return new


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_every_example_runs_from_the_command_line(path, tmp_path, capsys):
    out_dir = tmp_path / "out"
    code, out, err = run_cli(["simulate", str(path), "--out", str(out_dir)], capsys)
    assert code == 0, err
    for name in ("traces.npz", "summary.json", "simulation.png", "effective_config.toml"):
        assert (out_dir / name).is_file(), name
    assert out.rstrip().endswith(f"output written to {out_dir.resolve()}")
    for label in ("detection", "isolated link", "peak |r|", "final state", "first touch"):
        assert label in out
    summary = json.loads((out_dir / "summary.json").read_text())
    effective = C.load_config(out_dir / "effective_config.toml")
    assert effective.same_as(C.load_config(path).with_output_dir(out_dir))
    traces = np.load(out_dir / "traces.npz")
    assert traces["r"].shape == (summary["samples"], 7) and traces["contact0_force"].shape == (summary["samples"], 3)
    # every example has its contact detected after the contact begins
    assert summary["detected"] and summary["detection_delay_s"] > 0
    print(f"{path.name}: detected {1e3 * summary['detection_delay_s']:.1f} ms after the first contact, "
          f"isolated link {summary['isolated_link_episode']['name']}, peak |F| "
          f"{summary['contacts'][0]['peak_force_N']:.1f} N, final state {summary['final_state']}")


def test_rigid_push_is_detected_after_onset_on_the_pushed_link(tmp_path):
    cfg = C.load_config(RIGID)
    trace = S.simulate(cfg)
    s = S.summarize(cfg, trace)
    (push,) = cfg.contact_specs()
    # the expected isolation from the push alone: J_v^T F at the posture where the push begins
    q = np.asarray(trace["q"])[int(np.searchsorted(trace["t"], push.t0))]
    tau = safereflex.point_jacobian(cfg.model, q, push.body, push.point)[3:].T @ np.asarray(push.force)
    loaded = np.nonzero(np.abs(tau) > np.asarray(cfg["thresholds.r_low"]) * 1.2)[0]
    assert loaded.max() == push.body == 3  # the file is set up so: the push loads its own joint
    assert np.abs(tau[push.body + 1:]).max() < 1e-9  # nothing beyond the link (15)
    delay = s["detection_time_s"] - push.t0
    print(f"rigid push: detected {1e3 * delay:.0f} ms after onset at joint {s['detection_joint']['name']}, "
          f"isolated at detection {s['isolated_link']['name']}, over the episode {s['isolated_link_episode']['name']}")
    assert 0 < delay < 0.05
    assert s["isolated_link_episode"]["index"] == loaded.max() and s["isolated_link"]["index"] <= loaded.max()
    assert s["detections"] == 1 and s["final_state"] == "stopped"
    # the push rises to 60 N in 20 ms, as fast as an impact: classified a collision at the flag
    # (docs/classification.md, the rule "impact"); a hand's push rises over hundreds of ms
    assert s["contact_class"] == {"kind": "collision", "decided_s": s["detection_time_s"], "after_detection_s": 0.0}
    # the residual recovers the push's joint torque: while it is held, r -> tau_K (first-order, K_I = 25)
    t = np.asarray(trace["t"])
    held = (t > push.t0 + 0.1) & (t < push.t1 - push.ramp)
    r, tau_K = np.asarray(trace["r"])[held], np.asarray(trace["tau_K"])[held]
    assert np.abs(r[-1] - tau_K[-1]).max() < 0.1 * np.abs(tau_K[-1]).max()
    # the same run without the push: no detection, and the residual stays under every threshold
    free = C.load_config(without_contacts(RIGID, tmp_path))
    trace = S.simulate(free)
    s = S.summarize(free, trace)
    ratio = np.max(np.abs(trace["r"]) / trace["threshold"])
    print(f"rigid, no contact: max |r| / threshold {ratio:.2f}")
    assert not s["detected"] and s["events"] == [] and s["final_state"] == "normal" and ratio < 0.7


def test_a_grasp_during_motion_told_or_estimated_raises_nothing_untold_is_a_false_collision(tmp_path, capsys):
    """examples/configs/lwr3_rigid_grasp.toml: a 3 kg load taken on at 0.5 s while the arm swings,
    a push on link 4 at 1.0 s. Told ([[payloads]] announced), or not told but estimated online
    (estimate_window), the residual stays near the floor of an exact model through the grasp and
    the push is the only detection; untold, the load's weight is a collision flagged at the grasp."""
    path = ROOT / "examples" / "configs" / "lwr3_rigid_grasp.toml"
    variants = {"told": "announced = true", "untold": "announced = false",
                "estimated": "announced = false\nestimate_window = 0.3"}
    out = {}
    for name, keys in variants.items():
        cfg = C.loads_config(path.read_text().replace("announced = true", keys), source=str(path))
        trace = S.simulate(cfg)
        s = S.summarize(cfg, trace)
        t = np.asarray(trace["t"])
        grasp = (t >= 0.5) & (t < 1.0)  # after the grasp, before the push
        ratio = float(np.max(np.abs(np.asarray(trace["r"])[grasp]) / np.asarray(trace["threshold"])[grasp]))
        assert float(np.abs(np.asarray(trace["qd"])[np.searchsorted(t, 0.5)]).max()) > 0.2  # during motion
        out[name] = (s, ratio)
    for name in ("told", "estimated"):
        s, ratio = out[name]
        assert ratio < 0.3 and s["false_alarms"] == 0, name
        assert s["detections"] == 1 and 1.0 < s["detection_time_s"] < 1.05, name  # the push, on the loaded model
        assert s["isolated_link_episode"]["index"] == 3, name
    told, estimated, untold = out["told"][0], out["estimated"][0], out["untold"][0]
    assert told["events"][0]["cause"] == "payload" and told["events"][0]["payload_mass"] == 3.0
    assert told["payloads"] == [{"t_s": 0.5, "mass_kg": 3.0, "announced": True, "estimate_window_s": 0.0}]
    (e,) = estimated["payload_estimates"]
    assert e["began_s"] == pytest.approx(0.5, abs=2e-3) and e["t_s"] == pytest.approx(0.8, abs=2e-3) and e["mass_kg"] == pytest.approx(3.0, rel=0.02)
    assert out["untold"][1] > 1.0 and untold["false_alarms"] >= 1 and 0.5 <= untold["detection_time_s"] < 1.0
    assert untold["payload_estimates"] == []
    # the command line prints the load
    cli.main(["simulate", str(path), "--out", str(tmp_path / "cli")])
    assert "3 kg at 0.500 s (told)" in capsys.readouterr().out


def test_elastic_balloon_is_detected_after_touch_and_released(tmp_path):
    cfg = C.load_config(BALLOON)
    trace = S.simulate(cfg)
    s = S.summarize(cfg, trace)
    c = trace["contacts"][0]
    touching = np.asarray(c["touching"])
    t = np.asarray(trace["t"])
    # the last joint the balloon itself loads above r_low while touching (the simulator's own J^T F)
    tau_K = np.abs(np.asarray(c["tau_K"])[touching])
    loaded = np.nonzero((tau_K > np.asarray(cfg["thresholds.r_low"])).any(axis=0))[0]
    print(f"balloon: first touch {s['first_contact_s']:.3f} s, detected {1e3 * s['detection_delay_s']:.1f} ms later, "
          f"isolated link {s['isolated_link_episode']['name']}, joints loaded above r_low: {loaded.tolist()}, "
          f"final contact force {s['contacts'][0]['final_force_N']:.2f} N")
    assert 0 < s["detection_delay_s"] < 0.1
    assert s["isolated_link_episode"]["index"] == loaded.max()
    # strategy 3 pushes the arm back: the balloon is left, the arm ends stopped
    assert not touching[-1] and s["contacts"][0]["final_force_N"] == 0.0 and s["final_state"] == "stopped"
    assert "reflex" in s["states_visited"] and t[np.argmax(touching)] == s["first_contact_s"]
    free = C.load_config(without_contacts(BALLOON, tmp_path))
    s = S.summarize(free, S.simulate(free))
    assert not s["detected"] and s["final_state"] == "normal" and s["contacts"] == []


def test_the_rigid_runs_reference_is_the_elastic_simulators_profile(tmp_path):
    """The rigid runner samples safereflex.TrapezoidProfile; the elastic simulator samples the same
    C++ profile inside; both from cfg.trajectory(). (The profile itself: tests/cpp/test_trapezoid.cpp.)"""
    text = BALLOON.read_text()
    text = text[:text.index("[[contacts]]")].replace("duration = 1.2", "duration = 0.7")
    cfg = C.load_config(tmp_path.joinpath("free.toml").write_text(text) and tmp_path / "free.toml")
    trace = S.simulate(cfg)
    traj = safereflex.TrapezoidProfile(*cfg.trajectory())
    expected = np.array([traj.sample(t)[0] for t in trace["t"]])
    err = np.abs(np.asarray(trace["theta_d"]) - expected).max()
    assert err < 1e-12, err
    # and its velocity is the derivative of its position, peaking at the cruise speed
    t = np.linspace(0, 0.7, 7001)
    q = np.array([traj.sample(x)[0] for x in t])
    qd = np.array([traj.sample(x)[1] for x in t])
    assert np.abs(np.gradient(q, t, axis=0) - qd).max() < 2e-3
    assert np.isclose(np.abs(qd).max(), np.radians(100.0))


@pytest.mark.parametrize("body, expected", [
    ('[observer]\nK_l = 25\n', r"unknown key 'observer\.K_l' in .*bad\.toml; did you mean 'observer\.K_I'\?"),
    ('[thresholds]\nmin_samples = "2"\n', r"bad\.toml: thresholds\.min_samples = '2': expected an integer >= 1"),
    ('[thresholds]\nk_qd = [0.1, 0.1]\n', r"bad\.toml: thresholds\.k_qd = \[0\.1, 0\.1\]: expected a number or a list of "
                                           r"7 numbers \(one per joint of 'lwr3'\), got 2 values"),
    ('[thresholds]\nr_low = [9, 9, 4, -2, 1, 1, 1]\n', r"bad\.toml: thresholds\.r_low\[3\] = -2: expected a number > 0 \[N m\]"),
    ('[simulation]\nduration = -1\n', r"bad\.toml: simulation\.duration = -1: expected a number > 0 \[s\]"),
])
def test_bad_configs_exit_with_code_2_and_write_nothing(body, expected, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(f'[robot]\nbuiltin = "lwr3"\n[trajectory]\nstart_deg = [60, 31, -78, 23, 158, -15, -15]\n{body}')
    out_dir = tmp_path / "out"
    code, out, err = run_cli(["simulate", str(path), "--out", str(out_dir)], capsys)
    assert code == 2 and re.search(expected, err), err
    assert err.startswith("safereflex: error: ") and out == "" and not out_dir.exists()


def test_missing_file_and_bad_urdf_path_exit_with_code_2(tmp_path, capsys):
    code, _, err = run_cli(["simulate", str(tmp_path / "none.toml")], capsys)
    assert code == 2 and "none.toml: configuration file not found" in err
    path = tmp_path / "urdf.toml"
    path.write_text('[robot]\nurdf = "robots/arm.urdf"\nbase = "b"\ntip = "t"\n[trajectory]\nstart_deg = [0]\n')
    code, _, err = run_cli(["simulate", str(path)], capsys)
    assert code == 2
    assert f"{path}: robot.urdf = 'robots/arm.urdf': file not found (looked for {tmp_path / 'robots/arm.urdf'})" in err


def test_progress_line():
    from safereflex.progress import Progress

    stream = io.StringIO()
    p = Progress("  run", stream=stream, after=0.0, every=0.0, enabled=True)  # as on a terminal
    p.update(0.5)
    p.done()
    text = stream.getvalue()
    assert "[###############...............]  50%" in text and "run: done in" in text
    quiet = io.StringIO()
    q = Progress("  run", stream=quiet, after=60.0, enabled=True)
    q.update(0.5)
    q.done()
    assert quiet.getvalue() == ""  # short runs print nothing


def test_unmodelled_friction_false_alarms_unless_k_qd_covers_it(tmp_path):
    """The Panda example's plant has viscous friction the model lacks: without contact, k_qd at the
    friction coefficient keeps the residual under the dynamic threshold; k_qd = 0 does not."""
    path = ROOT / "examples" / "configs" / "panda_rigid.toml"
    text = path.read_text()
    text = text[:text.index("[[contacts]]")]
    ratios = {}
    for k_qd in (2.0, 0.0):
        # beside the example, so that its relative URDF path holds
        cfg = C.loads_config(re.sub(r"(?m)^k_qd = .*$", f"k_qd = {k_qd}", text), f"panda_free_kqd{k_qd}.toml",
                             base_dir=path.parent)
        trace = S.simulate(cfg)
        ratios[k_qd] = (np.max(np.abs(trace["r"]) / trace["threshold"]), S.summarize(cfg, trace))
        if k_qd:
            ratios["trace"] = trace
    # the friction torque itself is well over joint 6's static threshold in the covered run
    friction = 2.0 * np.abs(ratios["trace"]["qd"][:, 5]).max() / cfg["thresholds.r_low"][5]
    print(f"peak unmodelled friction torque on joint 6: {friction:.2f} x r_low")
    assert friction > 1.3
    print("Panda with unmodelled friction, no contact: max |r| / threshold "
          f"{ratios[2.0][0]:.2f} with k_qd = 2, {ratios[0.0][0]:.2f} with k_qd = 0")
    assert ratios[2.0][0] < 0.9 and not ratios[2.0][1]["detected"]
    assert ratios[0.0][0] > 1.0 and ratios[0.0][1]["detected"]
    assert ratios[0.0][1]["detection_joint"]["name"] == "panda_joint6"


def test_rigid_and_elastic_traces_have_the_same_keys_for_the_shared_quantities():
    model = safereflex.models.builtin("lwr3")
    contacts = [safereflex.ContactSpec.balloon([0.3, -0.3, 0.9]), safereflex.ContactSpec.human_arm([0.3, 0.3, 0.9]),
                safereflex.ContactSpec.push([0.0, 0.0, -5.0], 0.01, 0.03, ramp=0.005)]
    e = safereflex.SimulationConfig.defaults(model)
    r = safereflex.RigidSimulationConfig.defaults(model)
    for c in (e, r):
        c.duration, c.contacts = 0.05, contacts
    elastic, rigid = safereflex.simulate_elastic(model, e), safereflex.simulate_rigid(model, r)
    own = {"theta", "theta_dot", "tau_J", "theta_d", "tau_J_d"}
    assert set(elastic) - set(rigid) == own and set(rigid) <= set(elastic)
    shared = {"t", "tick", "q", "qd", "q_d", "tau_cmd", "r", "threshold", "tau_K", "state", "collision", "isolated_link",
              "contacts", "events", "events_dropped", "joint_dt", "record_every", "substeps", "state_names"}
    assert shared <= set(rigid)
    for trace in (elastic, rigid):
        S = trace["t"].size
        for key in ("q", "qd", "q_d", "tau_cmd", "r", "threshold", "tau_K"):
            assert trace[key].shape == (S, 7), key
        for key in ("tick", "state", "collision", "isolated_link"):
            assert trace[key].shape == (S,), key
        assert np.array_equal(trace["tick"] * trace["joint_dt"], trace["t"])
        assert [c["kind"] for c in trace["contacts"]] == ["balloon", "human_arm", "push"]
    assert [set(c) for c in elastic["contacts"]] == [set(c) for c in rigid["contacts"]]
    assert {type(elastic[k]) for k in shared - {"contacts", "events", "state_names"}} == \
        {type(rigid[k]) for k in shared - {"contacts", "events", "state_names"}}
    assert rigid["joint_dt"] == r.pipeline.dt and rigid["substeps"] == 8 and rigid["t"].size == 50
    # the thresholds are the detector's: static r_low here, in both
    assert np.allclose(rigid["threshold"], r.pipeline.detection.r_low)
    assert np.allclose(elastic["threshold"], e.pipeline.detection.r_low)


def test_simulate_rigid_releases_the_gil():
    import threading

    model = safereflex.models.builtin("lwr3")
    cfg = safereflex.RigidSimulationConfig.defaults(model)
    cfg.duration = 2.0
    done = threading.Event()
    worker = threading.Thread(target=lambda: (safereflex.simulate_rigid(model, cfg), done.set()))
    worker.start()
    counted = 0
    while not done.is_set():  # Python keeps running while the simulation does
        counted += 1
        done.wait(0.001)
    worker.join()
    assert counted > 5


def test_a_rigid_configuration_maps_balloons_and_human_arms_onto_the_cpp_loop(tmp_path):
    text = RIGID.read_text()
    text = text[:text.index("[[contacts]]")] + """
[[contacts]]
kind = "balloon"
body = 6
centre = [0.5, 0.0, 0.2]

[[contacts]]
kind = "human_arm"
body = 3
centre = [0.0, 0.5, 0.5]
"""
    path = tmp_path / "rigid_spheres.toml"
    path.write_text(text)
    cfg = C.load_config(path)
    rc = cfg.rigid_simulation_config()
    assert [str(c.kind).split(".")[-1] for c in rc.contacts] == ["balloon", "human_arm"]
    assert np.allclose(rc.q_in, np.radians(cfg["trajectory.start_deg"])) and rc.seed == cfg["simulation.seed"]
    assert np.allclose(rc.position_noise, cfg["sensors.position_noise"]) and rc.pipeline.dt == 1.0 / cfg["simulation.rate_hz"]
    assert np.allclose(rc.friction_velocity_scale, cfg["robot.friction.velocity_scale"])
    trace = S.simulate(cfg)
    assert [c["kind"] for c in trace["contacts"]] == ["balloon", "human_arm"] and "theta" not in trace
