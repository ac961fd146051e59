"""Prismatic joints are metres in what a person reads and writes (issue 19): `safereflex model`
prints them in m, m/s and N (revolute joints in deg, deg/s, N m), and a configuration's postures
take metres for them, checked against the limits in metres. They were printed and configured
as if in degrees (a 1 m limit shown as 57.3)."""

import math

import numpy as np
import pytest

import safereflex
from safereflex import cli, config, models
from test_model_errors import urdf


@pytest.fixture
def urdf_file(tmp_path):
    f = tmp_path / "slider.urdf"
    f.write_text(urdf(joint_type="prismatic"))  # j1 prismatic in [-1, 1] m, 1 m/s, 10 N; j2 revolute
    return f


def test_the_model_table_prints_metres_for_a_prismatic_joint(urdf_file, capsys):
    assert cli.main(["model", str(urdf_file), "--base", "base", "--tip", "b"]) == 0
    out = capsys.readouterr().out
    # columns: joint number, name, type, link, mass, q_min, q_max, qd_max, tau_max, units
    rows = {line.split()[1]: line for line in out.splitlines() if line.split()[1:2] in (["j1"], ["j2"])}
    assert rows["j1"].split()[2] == "prismatic" and rows["j1"].rstrip().endswith("m, m/s, N"), rows["j1"]
    assert rows["j1"].split()[5:8] == ["-1.000", "1.000", "1.000"], rows["j1"]  # q_min, q_max, qd_max in m, m/s
    assert "57.3" not in rows["j1"]
    assert rows["j2"].split()[2] == "revolute" and rows["j2"].split()[5:8] == ["-57.3", "57.3", "57.3"], rows["j2"]
    assert rows["j2"].rstrip().endswith("deg, deg/s, N m")


def test_posture_units_follow_the_joint_types(urdf_file):
    m = safereflex.RobotModel.from_urdf(urdf_file, base_link="base", tip_link="b")
    assert models.posture_units(m) == ["m", "deg"]
    assert np.allclose(models.posture_to_si(m, [0.5, 90.0]), [0.5, math.pi / 2])
    assert np.allclose(models.posture_from_si(m, models.posture_to_si(m, [0.25, -30.0])), [0.25, -30.0])


def toml(urdf_file, start, end):
    return (f'[robot]\nurdf = "{urdf_file}"\nbase = "base"\ntip = "b"\n[simulation]\nmode = "rigid"\n'
            f'[trajectory]\nstart_deg = {start}\nend_deg = {end}\n')


def test_a_configuration_takes_metres_for_a_prismatic_joint(urdf_file):
    c = config.loads_config(toml(urdf_file, [0.2, 10.0], [0.6, 20.0]), "slider.toml")
    start, end = c.trajectory()[:2]
    assert np.allclose(start, [0.2, math.radians(10.0)]) and np.allclose(end, [0.6, math.radians(20.0)])
    sim = c.rigid_simulation_config()
    assert np.allclose(sim.q_in, [0.2, math.radians(10.0)]) and np.allclose(sim.q_fin, [0.6, math.radians(20.0)])
    # 30 is beyond the 1 m limit (it was taken as 30 deg = 0.52 m before)
    with pytest.raises(config.ConfigError, match=r"trajectory.start_deg\[0\] = 30.0: expected within the limits of "
                                                 r"joint 'j1', \[-1, 1\] m"):
        config.loads_config(toml(urdf_file, [30.0, 10.0], [0.6, 20.0]), "slider.toml")
