"""Units nobody checked (issue 19): a log in the wrong units is refused or warned about, with the
likely cause and the flag that fixes it, instead of loading as valid and reporting false
collisions.

The real Panda log (../shared/data/panda-exciting-trajectory, read from there) converted in the
test to time stamps in ms, positions in degrees, velocities in deg/s: each is caught by what
the log holds (qd against the differences of q over t, the sampling period, the positions
against the joint limits), and loading it with the right time_unit / angle_unit gives back the
seconds-and-radians log, whose replay finds no collision.
"""

import subprocess
import sys
import warnings

import numpy as np
import pytest

import safereflex
from safereflex import logs, replay
from conftest import REAL_ROBOTS, SHARED

LOG = SHARED / "data" / "panda-exciting-trajectory"
DEG = 180.0 / np.pi


@pytest.fixture(scope="module")
def panda_log():
    if not LOG.is_dir():
        pytest.fail(f"the real-robot log is missing: expected it at {LOG}")
    return logs.load_panda_text(LOG)


@pytest.fixture(scope="module")
def panda():
    path, base, tip = REAL_ROBOTS["panda"]
    return safereflex.RobotModel.from_urdf(path, base_link=base, tip_link=tip)


def write(tmp_path, log, t_scale=1.0, q_scale=1.0, qd_scale=1.0, name="log.csv"):
    path = tmp_path / name
    logs.save_csv(path, log.t * t_scale, {"q": log.q * q_scale, "qd": log.qd * qd_scale, "tau": log.tau})
    return path


def test_the_real_log_in_si_units_passes_the_checks(panda_log):
    ratio, joints = logs.velocity_ratio(panda_log.t, panda_log.q, panda_log.qd)
    assert len(joints) == 7 and abs(ratio - 1.0) < 0.1, ratio  # 0.95: the measured qd is filtered
    with warnings.catch_warnings():
        warnings.simplefilter("error", logs.LogWarning)
        logs.check_units(panda_log)


@pytest.mark.parametrize("t_scale, unit", [(1e3, "ms"), (1e6, "us"), (1e9, "ns")])
def test_time_stamps_in_another_unit_are_refused_with_the_flag(tmp_path, panda_log, t_scale, unit):
    path = write(tmp_path, panda_log, t_scale=t_scale)
    with pytest.raises(ValueError, match=rf"most likely t is in {unit}; fix: time_unit='{unit}' \(--time-unit {unit}\)"):
        logs.load_log(path)
    fixed = logs.load_log(path, time_unit=unit)
    assert np.allclose(fixed.t, panda_log.t, rtol=1e-8, atol=1e-9)


def test_seconds_read_as_ms_are_refused(tmp_path, panda_log):
    path = write(tmp_path, panda_log)
    with pytest.raises(ValueError, match=r"t is in s, not in the time unit given; fix: time_unit='s'"):
        logs.load_log(path, time_unit="ms")


def test_positions_in_degrees_with_velocities_in_rad_s_are_refused(tmp_path, panda_log):
    path = write(tmp_path, panda_log, q_scale=DEG)
    with pytest.raises(ValueError, match=r"most likely q \(theta\) is in degrees and qd \(theta_dot\) in rad/s"):
        logs.load_log(path)
    path = write(tmp_path, panda_log, qd_scale=DEG, name="qd_deg.csv")
    with pytest.raises(ValueError, match=r"qd \(theta_dot\) is in deg/s and q \(theta\) in rad"):
        logs.load_log(path)


def test_a_log_all_in_degrees_is_caught_by_the_joint_limits(tmp_path, panda_log, panda):
    # q in deg and qd in deg/s agree with each other: only the model's limits betray them
    path = write(tmp_path, panda_log, q_scale=DEG, qd_scale=DEG)
    log = logs.load_log(path)
    with pytest.raises(ValueError, match=r"q is most likely in degrees; fix: angle_unit='deg' \(--angle-unit deg\)"):
        replay.replay(log, panda)
    fixed = logs.load_log(path, angle_unit="deg")
    assert np.allclose(fixed.q, panda_log.q, rtol=1e-7, atol=1e-9)
    assert np.allclose(fixed.qd, panda_log.qd, rtol=1e-7, atol=1e-9)
    res = replay.replay(fixed, panda)
    assert not res.detections.events, "the log in SI units has no collision"


def test_an_implausible_sampling_period_is_warned_with_the_unit(panda_log):
    raw = {"t": panda_log.t * 1e3, "theta": panda_log.q, "tau_J": panda_log.tau}  # no velocity to compare
    with pytest.warns(logs.LogWarning, match=r"median sampling period is [\d.]+ s \([\d.]+ Hz\), outside .*; if t "
                                             r"is in ms, load with time_unit='ms' \(--time-unit ms\)"):
        logs.check_log(raw, source="x")


def test_angle_unit_is_refused_for_a_model_with_a_prismatic_joint(tmp_path):
    from test_model_errors import load, urdf

    model = load(urdf(joint_type="prismatic"))
    assert model.joint_types == ["prismatic", "revolute"]
    t = np.arange(200) * 1e-3
    q = np.column_stack([0.1 * np.sin(t), 10 * np.sin(t)])
    log = logs.check_log({"t": t, "q": q, "qd": np.gradient(q, t, axis=0), "tau": np.zeros_like(q)},
                         source="p", angle_unit="deg")
    with pytest.raises(ValueError, match=r"prismatic joint\(s\) \['j1'\] \(in m, m/s\)"):
        replay.replay(log, model)


def test_the_cli_refuses_a_log_in_ms_with_exit_2_and_the_flag(tmp_path, panda_log):
    path = write(tmp_path, panda_log, t_scale=1e3)
    path_base, base, tip = REAL_ROBOTS["panda"]
    cmd = [sys.executable, "-m", "safereflex", "replay", str(path), "--urdf", str(path_base), "--base", base,
           "--tip", tip, "--out", str(tmp_path / "out"), "--no-plot"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert "--time-unit ms" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "out").exists()
    p = subprocess.run(cmd + ["--time-unit", "ms"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "no collision detected" in p.stdout


def test_the_cli_reads_degrees_with_angle_unit(tmp_path, panda_log):
    path = write(tmp_path, panda_log, q_scale=DEG, qd_scale=DEG)
    path_base, base, tip = REAL_ROBOTS["panda"]
    cmd = [sys.executable, "-m", "safereflex", "replay", str(path), "--urdf", str(path_base), "--base", base,
           "--tip", tip, "--out", str(tmp_path / "out"), "--no-plot"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 2 and "--angle-unit deg" in p.stderr and "Traceback" not in p.stderr, p.stderr
    p = subprocess.run(cmd + ["--angle-unit", "deg"], capture_output=True, text=True)
    assert p.returncode == 0 and "no collision detected" in p.stdout, p.stderr
