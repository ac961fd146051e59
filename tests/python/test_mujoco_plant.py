"""safereflex.mujoco_plant: the RigidPipeline as the controller of a MuJoCo Panda that runs into a block.

The scenario is examples/mujoco_panda_obstacle.py's (loaded from the file, so the example and
the test cannot drift apart), run for 1.2 s instead of 2 s: the Panda lowers its forearm (a
capsule on panda_link4) into a soft block under three reactions (none, reflex (18), stop).
MuJoCo decides what touches what; the pipeline sees only q, qd and its own command. Asserted:

- detection comes after the first contact (no early alarm) and within 30 ms of it;
- the isolated link is the body that carries the touching geom (MuJoCo's geom -> body ->
  joint, against the pipeline's isolation (15));
- until detection the three runs are the same run: the "none" run's residual crosses the
  reacting thresholds at the very sample the reacting runs detect;
- the reflex and the stop give a lower peak contact force and a much shorter contact than no
  reaction (under a fifth of it), release the block, and go REFLEX -> DISSIPATION -> STOPPED and stay there; the
  reflex pushes the arm further back than the stop;
- without the block: no detection, and the free-motion residual stays under 1 % of the
  thresholds (MuJoCo's arm is safereflex's model);
- the MuJoCo side is converged: 20 instead of 10 steps per period changes none of the figures
  by more than 0.5 %.

    .venv/bin/python -m pytest -s tests/python/test_mujoco_plant.py     # about 10 s
"""

import importlib.util
from functools import lru_cache

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the MuJoCo plant needs `pip install safereflex[mujoco]`")

import mujoco  # noqa: E402

import safereflex  # noqa: E402
from conftest import ROOT  # noqa: E402
from safereflex import mujoco_plant as mp  # noqa: E402

DURATION = 1.2  # [s]: the contact starts at ~0.58 s; the reactions end by ~0.8 s
S = safereflex.OperationState


def _load_example():
    spec = importlib.util.spec_from_file_location("mujoco_panda_obstacle", ROOT / "examples" / "mujoco_panda_obstacle.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ex = _load_example()


@lru_cache(maxsize=None)
def run(reaction, obstacle=True, substeps=10):
    return ex.run(reaction, obstacle=obstacle, duration=DURATION, substeps=substeps)


def show(name, m):
    delay = "-" if m["detection_delay"] is None else f"{1e3 * m['detection_delay']:.1f} ms"
    print(f"\n{name:7s} first contact {m['first_contact']:.4f} s, detected after {delay}, peak force "
          f"{m['peak_force']:.1f} N, in contact {1e3 * m['time_in_contact']:.1f} ms, final distance "
          f"{1e3 * m['final_distance']:.1f} mm, isolated {m['isolated_link']}, peak |qd| {m['peak_qd']:.2f} rad/s "
          f"(joint {m['peak_qd_joint'] + 1})")


def touching_joint():
    """The 0-based joint that moves the body carrying the forearm geom, from MuJoCo's model."""
    m = ex.mujoco_model()
    body = m.geom_bodyid[m.geom(ex.FOREARM["name"]).id]
    assert m.body_jntnum[body] == 1
    return int(m.body_jntadr[body])


@pytest.mark.parametrize("reaction", ["reflex", "stop"])
def test_detected_after_the_first_contact_and_isolated_on_the_touching_link(reaction):
    trace, m = run(reaction)
    show(reaction, m)
    assert m["first_contact"] is not None and m["detected"] is not None
    assert 0.0 < m["detection_delay"] < 0.03, m
    # nothing touches before the move has brought the forearm down, and no alarm before the touch
    assert m["first_contact"] > ex.MOVE_START + 0.3
    assert not trace.collision[trace.t < m["first_contact"]].any()
    joint = touching_joint()
    assert joint == 3  # panda_link4, moved by joint 4
    assert m["isolated_link"] == joint and m["isolated_link_name"] == ex.FOREARM["link"]
    # the joints after the touching link feel nothing in MuJoCo, and their residuals stay ~0
    assert np.abs(trace.tau_K[:, joint + 1:]).max() == 0.0
    assert np.abs(trace.r[:, joint + 1:]).max() < 1e-3 * np.abs(trace.r).max()


def test_the_runs_are_identical_until_detection():
    none, m_none = run("none")
    reflex, m_reflex = run("reflex")
    k = int(np.argmax(reflex.collision))
    np.testing.assert_array_equal(none.q[: k + 1], reflex.q[: k + 1])
    assert m_none["detected"] is None and m_none["residual_detect"] == m_reflex["detected"]
    assert m_none["first_contact"] == m_reflex["first_contact"]


def test_reactions_lower_the_peak_force_and_shorten_the_contact():
    _, none = run("none")
    show("none", none)
    assert none["states"] == [int(S.normal)] and none["released"] is None  # still pressing at the end
    assert none["time_in_contact"] > DURATION - none["first_contact"] - 0.01
    for reaction in ("reflex", "stop"):
        trace, m = run(reaction)
        assert m["peak_force"] < 0.75 * none["peak_force"], (reaction, m["peak_force"], none["peak_force"])
        assert m["time_in_contact"] < 0.2 * none["time_in_contact"], (reaction, m)
        assert m["released"] is not None and m["final_distance"] > 0.0, m  # let go of the block
        assert m["states"] == [int(S.normal), int(S.reflex), int(S.dissipation), int(S.stopped)], m["states"]
        assert trace.state[-1] == int(S.stopped) and np.abs(trace.qd[-1]).max() < 1e-2
        # after the release the contact force is zero to the end
        assert trace.force_norm[trace.t_fine >= m["released"]].max() < 1.0
    _, reflex = run("reflex")
    _, stop = run("stop")
    assert reflex["final_distance"] > stop["final_distance"] + 0.01  # the reflex backs away


def test_no_detection_without_the_obstacle():
    trace, m = run("reflex", obstacle=False)
    assert not trace.collision.any() and trace.events == []
    assert m["first_contact"] is None and m["peak_force"] == 0.0 and np.isnan(m["final_distance"])
    assert np.all(trace.state == int(S.normal))
    worst = float((np.abs(trace.r) / trace.threshold).max())
    print(f"\nno obstacle: max |r_j| / threshold_j = {worst:.1e}")
    assert worst < 1e-2
    # and the arm reached its goal (the PD of (17) tracks the move)
    assert np.abs(trace.q[-1] - ex.Q1).max() < 1e-3


def test_mujoco_steps_are_converged():
    for reaction in ("none", "reflex"):
        _, a = run(reaction)
        _, b = run(reaction, substeps=20)
        for key in ("peak_force", "time_in_contact", "final_distance"):
            assert abs(a[key] - b[key]) <= 5e-3 * abs(b[key]) + 1e-4, (reaction, key, a[key], b[key])
        assert a["detected"] == b["detected"]


def test_contact_force_is_mujocos_constraint_force():
    # the recorded contact force, mapped through the contact point's Jacobian, is MuJoCo's
    # qfrc_constraint (one contact: F on the arm at the contact point)
    trace, m = run("none")
    model = ex.mujoco_model()
    d = mujoco.MjData(model)
    k = int(np.argmax(trace.t > m["first_contact"] + 0.05))
    d.qpos[:] = trace.q[k]
    d.qvel[:] = trace.qd[k]
    d.qfrc_applied[:] = trace.tau[k]
    mujoco.mj_forward(model, d)
    assert d.ncon == 1
    c = d.contact[0]
    arm_geom = c.geom2 if model.geom_bodyid[c.geom1] == 0 else c.geom1
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jac(model, d, jacp, None, c.pos, model.geom_bodyid[arm_geom])
    F = trace.force_fine[k * trace.substeps]
    np.testing.assert_allclose(jacp.T @ F, trace.tau_K[k], rtol=1e-6, atol=1e-6 * np.abs(trace.tau_K[k]).max())
    np.testing.assert_allclose(trace.tau_K[k], d.qfrc_constraint, rtol=1e-9, atol=1e-9)


def test_bad_inputs_name_the_problem(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.urdf"):
        mp.mujoco_model(tmp_path / "nothing.urdf")
    with pytest.raises(ValueError, match="panda_link42"):
        mp.mujoco_model(ex.URDF, lambda spec: mp.add_link_geom(spec, "panda_link42", "sphere", 0.05))
    with pytest.raises(ValueError, match="expected 3 finite"):
        mp.mujoco_model(ex.URDF, lambda spec: mp.add_obstacle(spec, "box", (0, 0, 0), (0.1, 0.1)))
    with pytest.raises(ValueError, match="torus"):
        mp.mujoco_model(ex.URDF, lambda spec: mp.add_obstacle(spec, "torus", (0, 0, 0), 0.1))
    model = ex.robot()
    with pytest.raises(ValueError, match="distance geom 'nope'"):
        mp.run_pipeline(ex.mujoco_model(), safereflex.RigidPipeline(model), mp.quintic(ex.Q0, ex.Q0, 0, 1), ex.Q0,
                        0.01, distance=("forearm", "nope"))


def test_missing_mujoco_names_the_extra(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` now raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'safereflex\[mujoco\]'"):
        mp.mujoco_model(ex.URDF)
