"""`safereflex replay LOG` and the batch detector (safereflex.replay).

- detect() against hand-made residuals (debounce, hysteresis, isolation (15), peak) and against
  the C++ detector inside RigidPipeline, fed the same residual.
- Behaviour: synthetic logs of the lwr3 (RigidPlant, ElasticPlant) with a known contact on link k
  replay to one event isolated on link k, after the contact onset; without contact, to none.
- The real Panda log (../shared): no false collision at 10 % tau_max, and the per-joint floor that
  tests/python/test_panda_log.py measures (an independent load and residual call).
- Bad command lines: exit code 2 and a message that names the problem.
"""

import json

import numpy as np
import pytest

import safereflex
from conftest import REAL_ROBOTS, ROBOTS, SHARED
from safereflex import cli, logs, replay, reproduce

PANDA_LOG = SHARED / "data" / "panda-exciting-trajectory"
FRICTION_FILE = ROBOTS / "panda_friction.drive.toml"
# max |r_j| on the Panda log, no friction model, K_I = 25 (test_panda_log.py, measured)
PANDA_FLOOR = [1.633, 3.548, 2.166, 1.813, 0.594, 0.441, 0.386]
DT = 1e-3
T_CONTACT = 0.5
POINT = np.array([0.05, 0.03, 0.05])  # on the link, off its joint axis


# ---- synthetic logs ------------------------------------------------------------------------------

def _force_for(model, q, body, target):
    """A constant world force on POINT of `body` giving `target` N m at joint `body` in posture q."""
    c = safereflex.point_jacobian(model, q, body, POINT)[3:, body]
    return target * c / (c @ c)


def _contact(model, q, body, F, t):
    if body is None or t < T_CONTACT:
        return np.zeros(model.dof)
    return safereflex.point_jacobian(model, q, body, POINT)[3:].T @ F


def rigid_log(model, body, duration=1.0, factor=3.0):
    """The lwr3 tracking a 0.5 Hz swing of joints 2 and 4 (PD + gravity), a constant force on link
    `body` from T_CONTACT giving factor x its 10 % threshold at joint `body`. tau: held command."""
    dyn = safereflex.Dynamics(model)
    q0 = np.radians(reproduce.THETA_IN_DEG)
    m = np.diag(dyn.mass_matrix(q0))
    Kp, Kd = 30.0**2 * m, 2 * 0.7 * 30.0 * m
    amp, w = np.where(np.isin(np.arange(7), [1, 3]), 0.3, 0.0), 2 * np.pi * 0.5
    F = None if body is None else _force_for(model, q0, body, factor * 0.1 * model.tau_max[body])
    plant = safereflex.RigidPlant(model)
    plant.set_state(q0, np.zeros(7))
    out = {k: [] for k in ("t", "q", "qd", "tau", "tau_K")}
    for k in range(int(round(duration / DT)) + 1):
        t, q, qd = k * DT, plant.q, plant.qd
        tau = dyn.gravity(q) + Kp * (q0 + amp * np.sin(w * t) - q) + Kd * (amp * w * np.cos(w * t) - qd)
        tau_K = _contact(model, q, body, F, t)
        for key, v in (("t", t), ("q", q), ("qd", qd), ("tau", tau), ("tau_K", tau_K)):
            out[key].append(v)
        plant.step(DT, tau, tau_K)
    return {k: np.array(v) for k, v in out.items()}


def elastic_log(model, body, duration=1.0, factor=3.0):
    """The lwr3 with elastic joints (its drive file), motor PD + gravity around a swing; the
    log holds what the DLR-III measures: theta, theta_dot and tau_J."""
    dyn = safereflex.Dynamics(model)
    q0 = np.radians(reproduce.THETA_IN_DEG)
    plant = safereflex.ElasticPlant(model, safereflex.ElasticPlant.substeps_for(model, DT))
    plant.set_static(q0)
    theta0, g0 = plant.theta.copy(), dyn.gravity(q0)
    amp, w = np.where(np.isin(np.arange(7), [1, 3]), 0.2, 0.0), 2 * np.pi * 0.5
    F = None if body is None else _force_for(model, q0, body, factor * 0.1 * model.tau_max[body])
    out = {k: [] for k in ("t", "theta", "theta_dot", "tau_J")}
    for k in range(int(round(duration / DT)) + 1):
        t = k * DT
        tau = (g0 + 2000.0 * (theta0 + amp * np.sin(w * t) - plant.theta)
               + 100.0 * (amp * w * np.cos(w * t) - plant.theta_dot))
        for key, v in (("t", t), ("theta", plant.theta), ("theta_dot", plant.theta_dot), ("tau_J", plant.tau_J)):
            out[key].append(v)
        plant.step(DT, tau, _contact(model, plant.q, body, F, t))
    return {k: np.array(v) for k, v in out.items()}


def run_replay(capsys, *argv):
    code = cli.main(["replay", *map(str, argv)])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def summary_of(out_dir):
    return json.loads((out_dir / "summary.json").read_text())


# ---- the detector --------------------------------------------------------------------------------

def test_detect_on_hand_made_residuals():
    th = np.array([1.0, 2.0, 1.0])
    t = np.arange(40) * 0.01
    r = np.zeros((40, 3))
    r[3, 0] = 1.5                      # a one-sample spike on joint 1
    r[10:20, 1] = -3.0                 # joint 2 over for 10 samples ...
    r[14, 2] = 1.2                     # ... and joint 3 once inside: (15) isolates link 3
    r[20:25, 1] = 1.5                  # under threshold but over the release level: the flag stays up
    r[25:, 1] = 0.9                    # below 0.5 x 2.0 on every joint: released at sample 25
    det = replay.detect(t, r, th)
    assert [(e.start, e.end) for e in det.events] == [(3, 4), (10, 25)]
    spike, episode = det.events
    assert spike.joint == 0 and spike.isolated_link == 0 and spike.peak == 1.5
    assert episode.joint == 1 and episode.isolated_link == 2  # 0-based: joint 2, link 3
    assert episode.peak == 3.0 and episode.peak_joint == 1 and episode.t_peak == t[10]
    assert episode.t_start == t[10] and episode.t_end == t[25]
    assert det.collision.sum() == 1 + 15 and det.over.sum() == 1 + 10
    d = episode.as_dict(["a", "b", "c"])
    assert (d["joint_index"], d["isolated_link_index"], d["isolated_joint_name"]) == (1, 2, "c")  # 0-based in JSON
    # debounce: the spike is not a collision with min_samples = 3, the episode rises 2 samples late
    det3 = replay.detect(t, r, th, min_samples=3)
    assert [(e.start, e.end) for e in det3.events] == [(12, 25)]
    # release_fraction = 1: the flag drops as soon as every |r_j| is under its threshold
    assert [(e.start, e.end) for e in replay.detect(t, r, th, release_fraction=1.0).events] == [(3, 4), (10, 20)]
    # still up at the end of the log
    r[25:, 1] = 5.0
    last = replay.detect(t, r, th).events[-1]
    assert last.end is None and last.t_end is None and last.peak == 5.0


def test_detect_rejects_bad_arguments():
    t, r = np.arange(5.0), np.zeros((5, 2))
    with pytest.raises(ValueError, match="thresholds: expected finite values > 0"):
        replay.detect(t, r, [1.0, 0.0])
    with pytest.raises(ValueError, match="min_samples"):
        replay.detect(t, r, 1.0, min_samples=0)
    with pytest.raises(ValueError, match="t has 4 samples, r has 5"):
        replay.detect(t[:4], r, 1.0)


@pytest.mark.parametrize("min_samples", [1, 4])
def test_detect_matches_the_cpp_detector(min_samples):
    """The C++ detector runs inside RigidPipeline; fed the same log, its residual and thresholds
    through detect() must give the same flag at every sample and the same isolated link."""
    model = safereflex.models.lwr3()
    log = rigid_log(model, body=3)
    cfg = safereflex.RigidPipelineConfig.defaults(model)
    cfg.dt = DT
    det_cfg = cfg.detection
    det_cfg.min_samples = min_samples
    cfg.detection = det_cfg
    pipe = safereflex.RigidPipeline(model, cfg)
    outs = [pipe.tick(log["q"][k], log["qd"][k], log["tau"][max(k - 1, 0)]) for k in range(len(log["t"]))]
    r = np.array([o.r for o in outs])
    assert np.allclose([o.threshold for o in outs], cfg.detection.r_low)  # static thresholds only
    det = replay.detect(log["t"], r, cfg.detection.r_low, min_samples=min_samples,
                        release_fraction=cfg.detection.release_fraction)
    cpp = np.array([o.collision for o in outs])
    assert cpp.any() and np.array_equal(det.collision, cpp)
    (event,) = det.events
    assert event.isolated_link == outs[-1].isolated_link == 3
    assert event.peak == pytest.approx(outs[-1].peak)


# ---- behaviour: a known contact on link k --------------------------------------------------------

@pytest.mark.parametrize("body", [3, 5, None], ids=["link4", "link6", "no-contact"])
def test_rigid_log_with_contact_on_link_k(tmp_path, capsys, body):
    model = safereflex.models.lwr3()
    log = rigid_log(model, body)
    path = tmp_path / "run.csv"
    logs.save_csv(path, log["t"], {"q": log["q"], "qd": log["qd"], "tau": log["tau"]})
    code, out, err = run_replay(capsys, path, "--robot", "lwr3", "--torque", "held", "--out", tmp_path / "o",
                                "--no-plot")
    assert code == 0, err
    s = summary_of(tmp_path / "o")
    assert s["residual"]["kind"] == "rigid" and s["log"]["warnings"] == []
    if body is None:
        assert s["events"] == [] and "no collision detected" in out
        assert max(f["max_abs_r_Nm"] for f in s["floor"]) < 0.01  # the model is exact: the floor is the discretisation
        return
    (event,) = s["events"]
    assert event["isolated_link_index"] == body, event  # (15): the contact's link (0-based in JSON)
    assert T_CONTACT < event["t_start_s"] < T_CONTACT + 0.05 and event["t_end_s"] is None
    # joints past the contact's link carry nothing; the contact's joint does
    floor = [f["max_abs_r_Nm"] for f in s["floor"]]
    assert max(floor[body + 1:], default=0.0) < 0.01 and floor[body] > 0.1 * model.tau_max[body]
    assert "1 contact event(s), 1 collision" in out


@pytest.mark.parametrize("body", [3, None], ids=["link4", "no-contact"])
def test_elastic_log_gives_r_EJ_events(tmp_path, capsys, body):
    model = safereflex.models.lwr3()
    log = elastic_log(model, body)
    chans = {"theta": log["theta"], "tau_J": log["tau_J"]}
    if body is None:
        chans["theta_dot"] = log["theta_dot"]  # with and without the motor velocity
    np.savez(tmp_path / "run.npz", t=log["t"], **chans)
    code, out, err = run_replay(capsys, tmp_path / "run.npz", "--robot", "lwr3", "--out", tmp_path / "o", "--no-plot")
    assert code == 0, err
    s = summary_of(tmp_path / "o")
    assert s["residual"]["kind"] == "elastic" and "r_EJ" in out
    if body is None:
        assert s["events"] == []
        assert max(f["max_abs_r_Nm"] for f in s["floor"]) < 0.05
        return
    (event,) = s["events"]
    assert event["isolated_link_index"] == body
    assert T_CONTACT < event["t_start_s"] < T_CONTACT + 0.05


# ---- the real Panda log --------------------------------------------------------------------------

def panda_args(*extra):
    path, base, tip = REAL_ROBOTS["panda"]
    return [PANDA_LOG, "--urdf", path, "--base", base, "--tip", tip, *extra]


@pytest.fixture(scope="module")
def panda_direct():
    """The Panda log read independently (np.loadtxt) and its residual with K_I = 100."""
    if not PANDA_LOG.is_dir():
        pytest.fail(f"the real-robot log is missing: expected it at {PANDA_LOG}")
    read = lambda name: np.loadtxt(PANDA_LOG / f"exciting_traj_{name}.txt")
    t = read("time")
    q, qd, tau = (read(n).reshape(-1, 7) for n in ("positions", "velocity", "torques"))
    model = safereflex.RobotModel.from_urdf(REAL_ROBOTS["panda"][0], base_link=REAL_ROBOTS["panda"][1],
                                            tip_link=REAL_ROBOTS["panda"][2])
    return t, safereflex.momentum_residual(model, q, qd, tau, t=t, K_I=100.0, torque="sampled")


def test_panda_log_no_false_collision_and_its_floor(tmp_path, capsys):
    code, out, err = run_replay(capsys, *panda_args("--out", tmp_path / "plain"))
    assert code == 0, err
    s = summary_of(tmp_path / "plain")
    assert s["collision_detected"] is False and s["events"] == [] and "no collision detected" in out
    floor = np.array([f["max_abs_r_Nm"] for f in s["floor"]])
    np.testing.assert_allclose(floor, PANDA_FLOOR, atol=1.5e-3)
    np.testing.assert_allclose(s["detection"]["thresholds_Nm"], [8.7] * 4 + [1.2] * 3)
    assert all(f["ratio"] < 1 for f in s["floor"])
    assert s["floor"][1]["t_max_s"] == pytest.approx(20.348, abs=2e-3)  # the spike test_panda_log names
    assert s["log"]["samples"] == 20544 and s["log"]["format"] == "panda-text"
    assert any("4 gap(s)" in w for w in s["log"]["warnings"]) and "4 gap(s)" in err
    # the outputs: traces agree with each other, the plot exists, the folder is printed last
    z = np.load(tmp_path / "plain" / "traces.npz")
    np.testing.assert_allclose(np.abs(z["r"]).max(axis=0), floor)
    csv_traces = np.loadtxt(tmp_path / "plain" / "traces.csv", delimiter=",", skiprows=1)
    assert csv_traces.shape == (20544, 1 + 7 + 2)
    np.testing.assert_allclose(csv_traces[:, 1:8], z["r"], rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(csv_traces[:, 8], z["sigma"], rtol=1e-8, atol=1e-9)
    assert (tmp_path / "plain" / "residual.png").stat().st_size > 10_000
    assert out.strip().splitlines()[-1] == f"output: {tmp_path / 'plain'}"
    # the friction model lowers the floor on every joint and still detects nothing
    code, _, err = run_replay(capsys, *panda_args("--friction", FRICTION_FILE, "--out", tmp_path / "f", "--no-plot"))
    assert code == 0, err
    sf = summary_of(tmp_path / "f")
    assert sf["events"] == [] and sf["model"]["drive_file"] == str(FRICTION_FILE.resolve())
    assert np.all(np.array([f["max_abs_r_Nm"] for f in sf["floor"]]) < floor)


def test_panda_log_has_no_contact_at_the_default_levels():
    """The real log (no contact) at the library's default levels: no collision flag, no contact
    episode for the classifier, every residual below the collision level (GuidanceConfig's 3 r_low),
    in the C++ detector and classifier run sample by sample on its own time stamps."""
    read = lambda name: np.loadtxt(PANDA_LOG / f"exciting_traj_{name}.txt")
    t = read("time")
    q, qd, tau = (read(n).reshape(-1, 7) for n in ("positions", "velocity", "torques"))
    model = safereflex.RobotModel.from_urdf(REAL_ROBOTS["panda"][0], base_link=REAL_ROBOTS["panda"][1],
                                            tip_link=REAL_ROBOTS["panda"][2])
    r = safereflex.momentum_residual(model, q, qd, tau, t=t, torque="sampled")  # K_I = 25, the default
    detection = safereflex.DetectionConfig.from_torque_limits(model)          # 10 % tau_max
    d = safereflex.detect(t, r, detection, safereflex.defaults.RESIDUAL_GAIN, qd=qd,
                          classification=safereflex.ClassifierConfig())
    assert not d["collision"].any() and d["episodes"] == []
    assert set(d["kind"]) == {"none"}
    level = safereflex.defaults.COLLISION_LEVEL_FACTOR * detection.r_low
    worst = (np.abs(r) / detection.r_low).max(axis=0)
    print("max |r_j| / r_low,j:", np.round(worst, 2))
    assert (np.abs(r) < level).all() and worst.max() < 1.0


def test_panda_log_other_gain_and_thresholds(tmp_path, capsys, panda_direct):
    t, r100 = panda_direct
    code, _, err = run_replay(capsys, *panda_args("--K-I", "100", "--out", tmp_path / "k", "--no-plot"))
    assert code == 0, err
    s = summary_of(tmp_path / "k")
    assert s["residual"]["K_I_per_s"] == [100.0] * 7
    np.testing.assert_allclose([f["max_abs_r_Nm"] for f in s["floor"]], np.abs(r100).max(axis=0), rtol=1e-12)
    # a threshold just under the joint-2 floor only: events on joint 2 alone, the worst at its max
    code, out, err = run_replay(capsys, *panda_args("--thresholds", "50,3.0,50,50,50,50,50",
                                                    "--out", tmp_path / "j2", "--no-plot"))
    assert code == 0, err
    events = summary_of(tmp_path / "j2")["events"]
    assert events and all(e["joint_index"] == 1 and e["isolated_link_index"] == 1 for e in events)
    worst = max(events, key=lambda e: e["peak_Nm"])
    assert worst["peak_Nm"] == pytest.approx(PANDA_FLOOR[1], abs=1.5e-3)
    assert worst["t_peak_s"] == pytest.approx(20.348, abs=2e-3)
    # a fraction of tau_max
    code, _, _ = run_replay(capsys, *panda_args("--thresholds", "2%", "--out", tmp_path / "p", "--no-plot"))
    s = summary_of(tmp_path / "p")
    np.testing.assert_allclose(s["detection"]["thresholds_Nm"], [1.74] * 4 + [0.24] * 3)
    over = {f["joint_index"] for f in s["floor"] if f["ratio"] > 1}
    assert code == 0 and over and {e["isolated_link_index"] for e in s["events"]} <= over


# ---- bad command lines ---------------------------------------------------------------------------

def test_replay_errors_name_the_problem(tmp_path, capsys):
    model = safereflex.models.lwr3()
    log = rigid_log(model, None, duration=0.05)
    csv7 = tmp_path / "seven.csv"
    logs.save_csv(csv7, log["t"], {"q": log["q"], "qd": log["qd"], "tau": log["tau"]})
    csv2 = tmp_path / "two.csv"
    logs.save_csv(csv2, log["t"], {"q": log["q"][:, :2], "qd": log["qd"][:, :2], "tau": log["tau"][:, :2]})
    el = tmp_path / "el.npz"
    np.savez(el, t=log["t"], theta=log["q"], tau_J=log["tau"])
    urdf, base, tip = REAL_ROBOTS["panda"]
    o = ["--out", tmp_path / "o", "--no-plot"]
    cases = [
        ([csv7, *o], "which robot? give --robot NAME"),
        ([csv7, "--robot", "lwr3", "--urdf", urdf, *o], "not both"),
        ([csv7, "--urdf", urdf, "--base", base, *o], "needs --tip"),
        ([csv7, "--robot", "nope", *o], "no built-in model 'nope'"),
        ([csv7, "--robot", "lwr3", "--thresholds", "1,2,3", *o], "thresholds: expected one value or 7"),
        ([csv7, "--robot", "lwr3", "--thresholds", "-5", *o], "thresholds: expected finite values > 0"),
        ([csv7, "--robot", "lwr3", "--K-I", "abc", *o], "--K-I: 'abc' is not a number"),
        ([csv2, "--robot", "lwr3", *o], "the log has 2 joints, model 'lwr3' has 7"),
        ([csv7, "--robot", "lwr3", "--residual", "elastic", *o], "the log lacks theta, tau_J"),
        ([el, "--urdf", urdf, "--base", base, "--tip", tip, *o], "has no drive parameters; give a drive file"),
        ([csv7, "--robot", "lwr3", "--columns", "q", *o], "--columns: expected QUANTITY=NAME"),
        ([tmp_path / "missing.csv", "--robot", "lwr3", *o], "no such log file"),
        ([csv7, "--robot", "lwr3", "--friction", tmp_path / "none.toml", *o], "no such file"),
    ]
    for argv, message in cases:
        code, _, err = run_replay(capsys, *argv)
        assert code == 2 and message in err, (argv, err)


def test_rosbag_replay_matches_the_csv_replay(tmp_path, capsys):
    """The same contact log as a ROS 2 bag, joints shuffled and a gripper joint added: replay
    picks the model's joints by name and finds the same event as from the CSV."""
    pytest.importorskip("rosbags", reason="the rosbags extra (pip install 'safereflex[rosbags]')")
    from test_logs import _write_bag

    model = safereflex.models.lwr3()
    log = rigid_log(model, 3)
    names = list(model.joint_names)
    order = [6, 0, 5, 1, 4, 2, 3]
    msgs = [(10**9 + int(round(t * 1e9)), [names[i] for i in order] + ["gripper"],
             list(q[order]) + [0.0], list(qd[order]) + [0.0], list(tau[order]) + [0.0])
            for t, q, qd, tau in zip(log["t"], log["q"], log["qd"], log["tau"])]
    bag = _write_bag(tmp_path / "bag", "ros2", msgs)
    logs.save_csv(tmp_path / "run.csv", log["t"], {"q": log["q"], "qd": log["qd"], "tau": log["tau"]})
    for src, out in ((bag, "b"), (tmp_path / "run.csv", "c")):
        code, _, err = run_replay(capsys, src, "--robot", "lwr3", "--torque", "held", "--out", tmp_path / out,
                                  "--no-plot")
        assert code == 0, err
    b, c = summary_of(tmp_path / "b"), summary_of(tmp_path / "c")
    assert b["log"]["format"] == "ros2-bag" and len(b["events"]) == 1
    assert b["events"][0]["isolated_link_index"] == c["events"][0]["isolated_link_index"] == 3
    assert b["events"][0]["t_start_s"] == pytest.approx(c["events"][0]["t_start_s"], abs=1e-9)
    np.testing.assert_allclose([f["max_abs_r_Nm"] for f in b["floor"]], [f["max_abs_r_Nm"] for f in c["floor"]],
                               rtol=1e-6, atol=1e-5)


# ---- one torque default ------------------------------------------------------------------------

def test_python_and_the_command_line_give_the_same_numbers_for_a_log(tmp_path, capsys):
    """The batch functions, replay.replay and `safereflex replay` share one default (torque =
    "sampled"): the same log gives the same r and sigma from Python and from the CLI, and only
    an explicit torque="held" changes them."""
    model = safereflex.models.lwr3()
    raw = rigid_log(model, 3, duration=0.5)
    path = tmp_path / "run.csv"
    logs.save_csv(path, raw["t"], {"q": raw["q"], "qd": raw["qd"], "tau": raw["tau"]})
    code, _, err = run_replay(capsys, path, "--robot", "lwr3", "--out", tmp_path / "o", "--no-plot")
    assert code == 0, err
    cli_traces = np.load(tmp_path / "o" / "traces.npz")
    assert summary_of(tmp_path / "o")["residual"]["torque"] == "sampled"
    log = logs.load_log(path)
    r = safereflex.momentum_residual(model, log.q, log.qd, log.tau, t=log.t)
    sigma = safereflex.energy_signal(model, log.q, log.qd, log.tau, t=log.t)
    np.testing.assert_array_equal(r, cli_traces["r"])
    np.testing.assert_array_equal(sigma, cli_traces["sigma"])
    np.testing.assert_array_equal(replay.replay(log, model).r, cli_traces["r"])
    held = safereflex.momentum_residual(model, log.q, log.qd, log.tau, t=log.t, torque="held")
    assert np.abs(held - r).max() > 1e-3  # the choice matters on this log: it is not a no-op
