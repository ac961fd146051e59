"""The reaction to an intended contact (GUIDED, control/guidance.hpp) with MuJoCo as the plant.

Scenarios of the labelled set (contact_scenarios.py) run with guidance on, at the set's contact
level (3 % of tau_max), each 2.5 s longer than in the set so that the return to the task can end:
- a push on the Panda's forearm is guided and released, and the arm is back on its reference to
  the numerical floor, never faster than the guided bound once the reflex's own motion is over;
- a push that guides the lwr3's wrist down into the table gets the reflex the moment the tool
  touches the table (the contact stopped looking intended), and the arm stops;
- hard impacts on both arms are never guided.
The closed loops of the C++ simulators (tests/cpp/test_guidance.cpp) test the same on the lwr3,
rigid and elastic, with the command's continuity at the release.
"""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the MuJoCo scenarios need `pip install safereflex[mujoco]`")

import contact_scenarios as cs  # noqa: E402
import safereflex  # noqa: E402

SETTLE = 0.05  # [s] the reflex before the decision set the arm moving; GUIDED's bound holds after it


def run_guided(name):
    sc = {s.name: s for s in cs.scenarios()}[name]
    sc = dataclasses.replace(sc, duration=sc.duration + 2.5)
    cfg = cs.contact_config(sc)
    cfg.guidance.enabled = True
    return sc, cs.run(sc, cfg)


def causes(trace):
    return [e["cause"] for e in trace.events if e["cause"] != "classified"]


def at(trace, cause):
    (t,) = [e["tick"] * 1e-3 for e in trace.events if e["cause"] == cause][:1] or [None]
    return t


def test_a_push_on_the_panda_is_guided_and_the_task_resumes():
    sc, tr = run_guided("panda-push_static-L4-01")
    assert causes(tr) == ["collision", "guided", "released"]
    (cls,) = [e for e in tr.events if e["cause"] == "classified"]
    assert cls["kind"] == "intended"
    t_guided, t_released = at(tr, "guided"), at(tr, "released")
    guided = (tr.t >= t_guided + SETTLE) & (tr.t < t_released)
    speed = np.abs(tr.qd[guided]).max()
    moved = np.abs(tr.q[tr.t < t_released][-1] - sc.q0).max()
    end = np.abs(tr.q[-200:] - tr.q_d[-200:]).max()
    print(f"guided {t_released - t_guided:.2f} s, moved {moved:.3f} rad, max speed {speed:.3f} rad/s; "
          f"at the end |q - q_d| {end:.2g} rad")
    assert moved > 0.05, "the arm did not yield to the push"
    assert speed <= safereflex.defaults.GUIDED_SPEED
    assert end < 1e-6, "the task did not resume"
    assert not tr.contact_fine.any()


def test_a_guided_arm_pushed_into_the_table_gets_the_reflex_at_the_touch():
    sc, tr = run_guided("lwr3-push_static-L3-00")
    got = causes(tr)
    assert got[:3] == ["collision", "guided", "escalated"], got
    assert "released" not in got
    touch = tr.first_touch
    assert touch is not None and touch["obstacle_geom"] == "table"
    t_escalated = at(tr, "escalated")
    print(f"the tool touched the table at {touch['t']:.4f} s; escalated at {t_escalated:.3f} s")
    assert touch["t"] - 1e-3 <= t_escalated <= touch["t"] + 5e-3
    assert tr.state[-1] == int(safereflex.OperationState.stopped)


@pytest.mark.parametrize("name", ["lwr3-impact_hard-L4-02", "panda-impact_hard-L5-02"])
def test_an_impact_is_never_guided(name):
    sc, tr = run_guided(name)
    got = causes(tr)
    assert got[0] == "collision" and "guided" not in got, got
    assert tr.state[-1] == int(safereflex.OperationState.stopped)
