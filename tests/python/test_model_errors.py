"""Bad robot descriptions and bad API input: each gets a clear error naming what is wrong."""

import math

import numpy as np
import pytest

import safereflex
from conftest import REAL_ROBOTS, ROBOTS

GOOD_LINK = """<link name="{name}"><inertial><origin xyz="0 0 0.1"/><mass value="{mass}"/>
  <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial></link>"""


def urdf(joint_type="revolute", axis="0 0 1", mass="1.0", ixx="0.01", iyy="0.01", izz="0.01", extra=""):
    """A two-link robot base -> a (joint j1) -> b (joint j2), with one thing to break."""
    return f"""<robot name="r">
  <link name="base"/>
  {GOOD_LINK.format(name="a", mass=mass, ixx=ixx, iyy=iyy, izz=izz)}
  {GOOD_LINK.format(name="b", mass="1.0", ixx="0.01", iyy="0.01", izz="0.01")}
  <joint name="j1" type="{joint_type}"><parent link="base"/><child link="a"/>
    <axis xyz="{axis}"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  {extra}
</robot>"""


def load(xml, base="base", tip="b"):
    return safereflex.RobotModel.from_urdf_string(xml, base_link=base, tip_link=tip)


def test_the_good_robot_loads():
    m = load(urdf())
    assert (m.dof, m.joint_names, m.link_names) == (2, ["j1", "j2"], ["a", "b"])
    assert np.allclose(m.tau_max, [10, 10]) and np.allclose(m.q_max, [1, 1])


@pytest.mark.parametrize("xml, base, tip, message", [
    ("<robot name='r'><link name='a'>", "base", "b", "not a valid URDF"),
    (urdf(), "nope", "b", "has no link 'nope' (base_link)"),
    (urdf(), "base", "nope", "has no link 'nope' (tip_link)"),
    (urdf(), "b", "base", "no path from base link 'b' to tip link 'base'"),
    (urdf(joint_type="floating"), "base", "b", "joint 'j1' is floating"),
    (urdf(joint_type="planar"), "base", "b", "joint 'j1' is planar"),
    (urdf(axis="0 0 0"), "base", "b", "joint 'j1': axis (0.000000, 0.000000, 0.000000) has zero length"),
    (urdf(mass="-1.0"), "base", "b", "link 'a': mass must be finite and >= 0 kg, got -1"),
    (urdf(ixx="-0.01"), "base", "b", "link 'a': inertia is not positive definite"),
    (urdf(ixx="0.01", iyy="0.01", izz="0.05"), "base", "b", "link 'a': inertia breaks the triangle inequality"),
])
def test_bad_urdf_is_refused_with_its_message(xml, base, tip, message):
    with pytest.raises(ValueError) as e:
        load(xml, base, tip)
    assert message in str(e.value), str(e.value)
    assert str(e.value).startswith("<string>: "), "the message names its source"


def test_nan_mass_is_refused():
    for bad in ("nan", "inf", "heavy"):
        with pytest.raises(ValueError, match=rf"not a valid URDF: Inertial: mass \[{bad}\] is not a float"):
            load(urdf(mass=bad))


def test_file_errors_name_the_file(tmp_path):
    missing = tmp_path / "missing.urdf"
    with pytest.raises(ValueError, match="missing.urdf: URDF file not found"):
        safereflex.RobotModel.from_urdf(missing, base_link="base", tip_link="b")
    broken = tmp_path / "broken.urdf"
    broken.write_text(urdf(mass="-2"))
    with pytest.raises(ValueError, match=r"broken.urdf: link 'a': mass must be finite and >= 0 kg, got -2"):
        safereflex.RobotModel.from_urdf(broken, base_link="base", tip_link="b")


def test_mimic_joint_on_the_chain_is_refused():
    xml = urdf().replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><mimic joint="j1"/>')
    with pytest.raises(ValueError, match="joint 'j2' mimics 'j1'"):
        load(xml)


def test_fixed_joints_are_merged_into_the_moving_body():
    # A 0.5 kg sensor on a fixed joint between the two moving joints moves with link a.
    xml = urdf(extra="").replace(
        '<joint name="j2" type="revolute"><parent link="a"/>',
        '<link name="s"><inertial><origin xyz="0.1 0 0"/><mass value="0.5"/>'
        '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>'
        '<joint name="fix" type="fixed"><parent link="a"/><child link="s"/><origin xyz="0 0 0.1"/></joint>'
        '<joint name="j2" type="revolute"><parent link="s"/>')
    m = load(xml)
    assert m.dof == 2 and m.joint_names == ["j1", "j2"]
    assert m.masses == pytest.approx([1.5, 1.0])
    # the merged inertia and the shifted joint frame are right: M, g and C^T qd as Pinocchio
    import pinocchio as pin
    pm = pin.buildModelFromXML(xml)
    pd = pm.createData()
    dyn = safereflex.Dynamics(m)
    q, qd = np.array([0.3, -0.7]), np.array([1.1, 0.4])
    M = np.triu(pin.crba(pm, pd, q)); M = M + np.triu(M, 1).T
    assert np.allclose(dyn.mass_matrix(q), M, rtol=1e-12, atol=1e-14)
    assert np.allclose(dyn.gravity(q), pin.computeGeneralizedGravity(pm, pd, q), rtol=1e-12, atol=1e-14)
    C = pin.computeCoriolisMatrix(pm, pd, q, qd)
    assert np.allclose(dyn.coriolis_transpose(q, qd), C.T @ qd, rtol=1e-12, atol=1e-14)


def test_continuous_joint_is_unbounded_and_zero_effort_means_no_limit():
    xml = urdf(joint_type="continuous").replace('effort="10" velocity="1"/></joint>\n  <joint name="j2"',
                                                'effort="0" velocity="0"/></joint>\n  <joint name="j2"')
    m = load(xml)
    assert m.q_min[0] == -math.inf and m.q_max[0] == math.inf
    assert m.tau_max[0] == math.inf and m.qd_max[0] == math.inf


def test_model_without_drive_parameters_says_how_to_get_them():
    path, base, tip = REAL_ROBOTS["panda"]
    m = safereflex.RobotModel.from_urdf(path, base_link=base, tip_link=tip)
    assert not m.has_drive
    with pytest.raises(ValueError, match="has no drive parameters: load it with drive_file="):
        m.K


def test_builtin_models_have_drive_parameters():
    m = safereflex.models.lwr3()
    assert m.has_drive and m.dof == 7
    assert list(m.gear_ratio) == [160, 160, 160, 160, 100, 160, 160]
    assert np.all((m.K >= 10e3) & (m.K <= 15e3))
    assert list(m.tau_max) == [180, 180, 80, 80, 30, 30, 30]
    with pytest.raises(ValueError, match="no built-in model 'lwr4' \\(known: planar_2r, elbow_3r, lwr3\\)"):
        safereflex.models.builtin("lwr4")


@pytest.mark.parametrize("body, message", [
    ('format = "other"', 'key \'format\' must be "safereflex-drive-1", got "other"'),
    ('format = "safereflex-drive-1"\n[joints.joint_1]\ngear_ratio = 100\nB = 0.5\nK = 5000\nD = 5\n',
     "missing table [joints.joint_2]"),
    ('format = "safereflex-drive-1"\n[joints.joint_9]\nB = 1\n', "[joints.joint_9] names no moving joint"),
    ('format = "safereflex-drive-1"\n[joints.joint_1]\nstiffness = 1\n', "unknown key 'joints.joint_1.stiffness'"),
    ('format = "safereflex-drive-1"\n[joints.joint_1]\ngear_ratio = "x"\nB = 1\nK = 1\nD = 1\n',
     "key 'joints.joint_1.gear_ratio' must be a finite number"),
    ('format = "safereflex-drive-1"\nextra = 1\n', "unknown top-level key 'extra'"),
    ('format = = 1', "TOML error at line 1"),
])
def test_bad_drive_file_is_refused_with_its_message(tmp_path, body, message):
    f = tmp_path / "drive.toml"
    f.write_text(body)
    with pytest.raises(ValueError) as e:
        safereflex.models.planar_2r().with_drive_file(f)
    assert message in str(e.value) and "drive.toml" in str(e.value), str(e.value)


def test_out_of_range_drive_value_names_file_joint_and_value(tmp_path):
    good = (safereflex.models.MODEL_DIR / "planar_2r.drive.toml").read_text()
    f = tmp_path / "neg.toml"
    f.write_text(good.replace("K = 5000.0", "K = -5000.0", 1))
    assert "K = -5000.0" in f.read_text()
    with pytest.raises(ValueError, match=r"neg.toml: joint 'joint_1': drive parameters need .* got 100, 0.5, -5000, 5"):
        safereflex.models.planar_2r().with_drive_file(f)


@pytest.mark.parametrize("arg, message", [
    (np.zeros(6), "q: expected shape (7,), got (6,)"),
    (np.zeros((7, 1)), "q: expected shape (7,), got (7, 1)"),
    ("abc", "q: expected a float array of shape (7,), got str"),
    (None, "q: expected a float array of shape (7,), got None"),
    (np.array([0, 0, 0, np.nan, 0, 0, 0]), "q: non-finite value nan at flat index 3"),
])
def test_dynamics_input_errors_name_the_argument_and_shapes(arg, message):
    dyn = safereflex.Dynamics(safereflex.models.lwr3())
    with pytest.raises(ValueError) as e:
        dyn.gravity(arg)
    assert message in str(e.value), str(e.value)


def test_second_argument_is_named_too():
    dyn = safereflex.Dynamics(safereflex.models.lwr3())
    with pytest.raises(ValueError, match=r"qd: expected shape \(7,\), got \(3,\)"):
        dyn.coriolis(np.zeros(7), np.zeros(3))
    assert dyn.gravity([0.0] * 7).shape == (7,), "lists are accepted"


# ---- found by fuzzing (tests/fuzz; docs/fuzzing.md) -------------------------------------------

def test_a_joint_that_is_its_own_parent_is_refused_not_looped_on():
    xml = """<robot name="r"><link name="base"/><link name="a"/>
      <joint name="j" type="revolute"><parent link="a"/><child link="a"/><axis xyz="0 0 1"/>
      <limit effort="1" velocity="1"/></joint></robot>"""
    with pytest.raises(ValueError, match="joint 'j' has link 'a' as both parent and child: expected a tree"):
        load(xml, base="base", tip="a")


@pytest.mark.parametrize("g, message", [
    ([1e308, 1e308, 1e308], r"gravity = \(1e\+308, 1e\+308, 1e\+308\): expected finite, with a norm <= 1000 m/s\^2"),
    ([0, 0, -2000.0], r"gravity = \(0, 0, -2000\): expected finite, with a norm <= 1000 m/s\^2"),
    ([0, np.nan, 0], r"gravity: non-finite value nan at flat index 1"),
])
def test_absurd_gravity_is_refused(g, message):
    with pytest.raises(ValueError, match=message):
        safereflex.RobotModel.from_urdf_string(urdf(), base_link="base", tip_link="b", gravity=np.array(g))
    with pytest.raises(ValueError, match=message):
        safereflex.models.lwr3().with_gravity(np.array(g))


# ---- a model that cannot be simulated (issue 19) -----------------------------------------------

def coaxial(tip_inertial=True, middle_inertial=False):
    """base -(j1, z)-> a -(j2, z, the same line)-> b; link a without <inertial> is massless."""
    a = GOOD_LINK.format(name="a", mass="1.0", ixx="0.01", iyy="0.01", izz="0.01") if middle_inertial else '<link name="a"/>'
    b = GOOD_LINK.format(name="b", mass="1.0", ixx="0.01", iyy="0.01", izz="0.01") if tip_inertial else '<link name="b"/>'
    return f"""<robot name="r"><link name="base"/>{a}{b}
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>"""


def test_a_massless_link_between_coaxial_joints_is_refused_at_load():
    # it loaded with mass 0, M(q) singular: forward dynamics gave 1e17, the plant 1e15 rad
    with pytest.raises(ValueError) as e:
        load(coaxial())
    msg = str(e.value)
    assert msg.startswith("<string>: model 'r' cannot be simulated: M(q) is singular"), msg
    assert "joints 'j1', 'j2' have dependent columns" in msg and "link(s) 'a' between them have no mass" in msg
    assert "a URDF link without <inertial> has mass 0" in msg
    # with an inertial on 'a' it is a good model, and the dynamics are sane
    m = load(coaxial(middle_inertial=True))
    qdd = safereflex.Dynamics(m).forward_dynamics(np.zeros(2), np.zeros(2), np.ones(2))
    assert np.all(np.abs(qdd) < 1e3)


def test_a_joint_that_carries_no_mass_is_refused():
    with pytest.raises(ValueError, match="joint 'j2' moves no inertia; link\\(s\\) 'b' that it carries have no mass"):
        load(coaxial(tip_inertial=False, middle_inertial=True))


def test_every_real_and_builtin_model_passes_the_check():
    for name in safereflex.models.names():
        assert safereflex.models.builtin(name).dof > 0
    for path, base, tip in REAL_ROBOTS.values():
        assert safereflex.RobotModel.from_urdf(path, base_link=base, tip_link=tip).dof > 0


def test_the_cli_refuses_such_a_urdf_with_exit_2(tmp_path):
    import subprocess
    import sys

    f = tmp_path / "coaxial.urdf"
    f.write_text(coaxial())
    p = subprocess.run([sys.executable, "-m", "safereflex", "model", str(f), "--base", "base", "--tip", "b"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert "coaxial.urdf: model 'r' cannot be simulated" in p.stderr and "'a'" in p.stderr


def test_a_singular_mass_matrix_at_run_time_is_an_error_not_1e17():
    """tests/data/aligning_massless.urdf: regular over its joint ranges (so it loads), M(q) singular
    outside them (q2 = 0 lines j3 up with j1, and only the tip link has mass): forward dynamics
    and the plant raise instead of returning huge accelerations."""
    m = safereflex.RobotModel.from_urdf(ROBOTS.parent / "aligning_massless.urdf", base_link="base", tip_link="c")
    dyn = safereflex.Dynamics(m)
    assert np.all(np.abs(dyn.forward_dynamics(np.array([0.2, 0.5, -0.3]), np.zeros(3), np.ones(3))) < 1e3)
    for q2 in (0.0, 1e-9):
        with pytest.raises(RuntimeError, match="forward_dynamics failed: M\\(q\\) is singular at this q"):
            dyn.forward_dynamics(np.array([0.0, q2, 0.0]), np.zeros(3), np.ones(3))
    plant = safereflex.RigidPlant(m)
    plant.set_state(np.zeros(3), np.full(3, 0.1))
    with pytest.raises(RuntimeError, match="RigidPlant: forward dynamics failed at t = 0.* M\\(q\\) is singular") as e:
        plant.step(1e-3, np.ones(3))
    # one wording (dynamics.hpp: kSingularMassMatrix) in the plant and in the bindings
    with pytest.raises(RuntimeError) as f:
        dyn.forward_dynamics(np.array([0.0, 0.0, 0.0]), np.zeros(3), np.ones(3))
    said = str(f.value).split("forward_dynamics failed: ", 1)[1]
    assert str(e.value).endswith(": " + said), (str(e.value), said)
