"""The momentum residual (13) against an independent physics engine, MuJoCo.

MuJoCo loads the same URDF (safereflex.mujoco_plant.mujoco_model) and is checked to be the same
robot first: M(q) and C qd + g agree with safereflex to ~1e-15. Then it simulates the arm
under a PD + gravity controller (1 ms, held) while something pushes it: a smooth force pulse
on one link (lwr3 and Panda), or a soft obstacle that the lwr3 forearm runs into (MuJoCo's
contact forces). safereflex.momentum_residual sees only the 1 ms samples of q, qd and the
held command; it is compared with the exact continuous low-pass K_I/(s + K_I) of the external
joint torque tau_K that MuJoCo applied, computed on MuJoCo's fine steps.

Criteria (docs/validation-mujoco.md), relative to the peak |tau_K|, at K_I = 25 and 100:
  max |r - r_ideal| < 1 %; detection (max_j |r_j| > 10 % of the peak) no later than the
  ideal's crossing + one 1 ms sample; joints after the pushed link: |r_j| < 0.2 %.

    .venv/bin/python -m pytest -s tests/python/test_mujoco_residual.py
"""

from functools import lru_cache

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="MuJoCo validation needs `pip install mujoco` (the test extra)")

import mujoco  # noqa: E402

import safereflex  # noqa: E402
from conftest import rel_err, robot_source  # noqa: E402
from mujoco_scenarios import PointForce, figures, pd_tracking, raised_cosine, simulate  # noqa: E402
from safereflex.mujoco_plant import (  # noqa: E402
    SoftContact, add_geom, mass_matrix_and_bias, mujoco_model, quintic)

GAINS = (25.0, 100.0)
ERR_MAX = 1e-2        # max |r - r_ideal| / peak
OWN_ERR_MAX = 1e-4    # max |r - sampled ideal| / peak: the residual's own error (see figures())
LEAK_MAX = 2e-3       # joints after the pushed link
THRESHOLD = 0.1       # detection threshold, fraction of the peak

LWR3_IN = np.radians([60, 31, -78, 23, 158, -15, -15])    # the paper's move (docs/models.md)
LWR3_FIN = np.radians([60, 65, -78, 53, 158, -15, -15])
PANDA_IN = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
PANDA_FIN = PANDA_IN + np.array([0.5, 0.4, -0.3, 0.5, 0.4, -0.4, 0.3])


def add_soft_ball(spec):
    """A sphere on the lwr3 forearm (link 4) and a soft ball fixed in the world in its path.

    Only these two geoms exist, and only arm-geom/world-geom pairs collide (add_geom's roles:
    contype 1 / conaffinity 1 on one side each), so every contact force acts on link 4. The
    ball sits on the approach path so that, at the goal posture, the forearm sphere would
    overlap it by 3 cm. Soft (SoftContact's defaults): solref (time constant 50 ms, damping
    ratio 1), solimp impedance ramping from 1e-4 at first touch to 0.95 at 5 cm (the force
    starts from ~0 and stiffens), friction 0.5.
    """
    soft = SoftContact()
    assert soft.solref == (0.05, 1.0) and soft.solimp == (0.0001, 0.95, 0.05, 0.5, 2.0)  # as documented
    add_geom(spec.body("lwr3_link_4"), "sphere", 0.05, [0.0, 0.0, 0.1], "arm", soft)
    add_geom(spec.worldbody, "sphere", 0.04, [-0.1431, -0.419, 0.4657], "obstacle", soft)
    spec.option.tolerance = 1e-12  # solve the contact forces to round-off


# name -> robot, model edit, start, goal, push (PointForce or None for contact), duration,
# first joint (0-based) that the push cannot reach
SCENARIOS = {
    "lwr3-force": dict(
        robot="lwr3", edit=None, q0=LWR3_IN, q1=LWR3_FIN, duration=0.6, free=4,
        push=PointForce("lwr3_link_4", np.array([0.0, 0.05, 0.1]),
                        raised_cosine(0.15, 0.15, [30.0, -20.0, -15.0]))),
    "panda-force": dict(
        robot="panda", edit=None, q0=PANDA_IN, q1=PANDA_FIN, duration=0.6, free=5,
        push=PointForce("panda_link5", np.array([0.0, 0.05, -0.1]),
                        raised_cosine(0.15, 0.15, [-10.0, 20.0, 10.0]))),
    "lwr3-contact": dict(
        robot="lwr3", edit=add_soft_ball, q0=LWR3_IN, q1=LWR3_FIN, duration=0.7, free=4,
        push=None, omega=20.0),
}


@lru_cache(maxsize=None)
def models(name):
    """(safereflex model, MuJoCo model) of a scenario, both from the same URDF."""
    sc = SCENARIOS[name]
    path, base, tip = robot_source(sc["robot"])
    ours = safereflex.RobotModel.from_urdf(path, base_link=base, tip_link=tip)
    return ours, mujoco_model(path, sc["edit"])


@lru_cache(maxsize=None)
def run(name, substeps=10, force_hold=1):
    sc = SCENARIOS[name]
    ours, m = models(name)
    control = pd_tracking(ours, quintic(sc["q0"], sc["q1"], 0.05, 0.5), omega=sc.get("omega", 50.0))
    return simulate(m, control, sc["q0"], sc["duration"], substeps=substeps, force=sc["push"],
                    force_hold=force_hold)


@lru_cache(maxsize=None)
def measured(name, K_I, substeps=10, force_hold=1):
    return figures(run(name, substeps, force_hold), models(name)[0], K_I,
                   first_free_joint=SCENARIOS[name]["free"], threshold=THRESHOLD)


def show(name, f):
    print(f"\n{name:13s} K_I={f['K_I']:5.0f}  peak |tau_K| {f['peak']:6.2f} N m  "
          f"err {f['err']:.1e}  own err {f['err_sampled']:.1e}  "
          f"detect {f['t_detect'] * 1e3:6.1f} ms (ideal {f['t_ideal'] * 1e3:7.2f}, delay {f['delay_ms']:+.2f} ms)  "
          f"leak {f['leak']:.1e}")


# ---- the two models are the same robot ------------------------------------------------------

@pytest.mark.parametrize("name", list(SCENARIOS))
def test_mujoco_model_is_our_robot(name):
    ours, m = models(name)
    d = mujoco.MjData(m)
    dyn = safereflex.Dynamics(ours)
    assert m.nq == m.nv == ours.dof
    assert [m.joint(i).name for i in range(m.njnt)] == list(ours.joint_names)
    assert not m.jnt_limited.any() and not m.dof_damping.any() and not m.dof_armature.any()
    assert not m.dof_frictionloss.any()
    np.testing.assert_array_equal(m.opt.gravity, ours.gravity)
    rng = np.random.default_rng(5)
    worst_M = worst_b = 0.0
    for _ in range(25):
        q, qd = rng.uniform(-np.pi, np.pi, ours.dof), rng.uniform(-2, 2, ours.dof)
        M, bias = mass_matrix_and_bias(m, d, q, qd)
        worst_M = max(worst_M, rel_err(M, dyn.mass_matrix(q)))
        worst_b = max(worst_b, rel_err(bias, dyn.inverse_dynamics(q, qd, np.zeros(ours.dof))))
    print(f"\n{name}: MuJoCo vs safereflex, relative error M {worst_M:.1e}, C qd + g {worst_b:.1e}")
    assert worst_M < 1e-9 and worst_b < 1e-9, (
        f"MuJoCo {mujoco.__version__}: before 3.14 its URDF import diagonalises full inertia "
        "tensors only to ~1e-7 (docs/validation-mujoco.md)")


# ---- the scenarios are what they claim ------------------------------------------------------

@pytest.mark.parametrize("name", list(SCENARIOS))
def test_scenario_sanity(name):
    sc = SCENARIOS[name]
    ours, m = models(name)
    s = run(name)
    # limits are off in MuJoCo, so the motion must stay inside them by itself
    assert np.all(s.q >= ours.q_min) and np.all(s.q <= ours.q_max)
    # the push is a few tens of N m at most, and nothing acts before it
    assert 5.0 < s.peak < 100.0, s.peak
    assert np.abs(s.tau_K_start[: int(0.1 / s.h)]).max() == 0.0
    if sc["push"] is None:
        assert m.ngeom == 2 and s.max_contacts >= 1  # forearm sphere vs the ball, nothing else
    else:
        assert m.ngeom == 0  # no geoms and no limits: MuJoCo has no constraint forces at all


def test_mujoco_trajectory_is_converged():
    # RK4 at 0.1 ms against RK4 at 0.05 ms, same input (the force's J^T F refreshed every
    # 0.1 ms in both): the trajectories agree to 1e-6 rad and the figures do not move, so
    # the MuJoCo side is not what limits them.
    for name in ("lwr3-force", "lwr3-contact"):
        coarse, fine = run(name, 10), run(name, 20, 2)
        dq = np.abs(coarse.q - fine.q).max()
        a, b = measured(name, 100.0, 10), measured(name, 100.0, 20, 2)
        print(f"\n{name}: |q(0.1 ms) - q(0.05 ms)| {dq:.1e} rad, err {a['err']:.2e} vs {b['err']:.2e}")
        assert dq < 1e-6
        assert abs(a["err"] - b["err"]) < 0.05 * b["err"] + 1e-6


# ---- the criteria ---------------------------------------------------------------------------

@pytest.mark.parametrize("K_I", GAINS)
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_residual_is_the_low_pass_of_mujocos_external_torque(name, K_I):
    f = measured(name, K_I)
    show(name, f)
    assert f["err"] < ERR_MAX, f
    assert f["err_sampled"] < OWN_ERR_MAX, f


@pytest.mark.parametrize("K_I", GAINS)
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_detection_no_later_than_one_sample_after_the_ideal(name, K_I):
    f = measured(name, K_I)
    assert -0.1 < f["delay_ms"] <= 1.0 + 1e-9, f


@pytest.mark.parametrize("K_I", GAINS)
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_isolation_joints_after_the_pushed_link_stay_quiet(name, K_I):
    f = measured(name, K_I)
    assert f["tau_K_free"] == 0.0 and f["leak_ideal"] == 0.0  # exactly zero in MuJoCo
    assert f["leak"] < LEAK_MAX, f


# ---- the criteria have teeth ----------------------------------------------------------------

@pytest.mark.parametrize("name", ["lwr3-force", "panda-force"])
def test_criteria_catch_a_wrong_model_or_torque_convention(name):
    # gravity 1 % too strong in our model, or the held command read as a sampled one
    s = run(name)
    ours, _ = models(name)
    free = SCENARIOS[name]["free"]
    heavy = figures(s, ours.with_gravity(1.01 * ours.gravity), 100.0, free)
    sampled = figures(s, ours, 100.0, free, torque="sampled")
    print(f"\n{name} K_I=100: err with g +1 % {heavy['err']:.1e}, with torque='sampled' {sampled['err']:.1e}")
    assert heavy["err"] > ERR_MAX and sampled["err"] > ERR_MAX
