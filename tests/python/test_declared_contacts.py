"""Declared contacts (detection/declared_contact.hpp) with MuJoCo as the plant: the tool presses of
the labelled scenario set (contact_scenarios.py; the tool on link 7 pressed along its axis onto a
hard table), which the classifier alone calls collisions (a passive contact), declared.

Each press is declared where the task expects it: link 7's tool point, the table's force on the
arm (-n, n the tool axis) within 30 deg, at most 3 x the nominal press force. The set's contact
level is 3 % of tau_max; the hard table's touch spikes past the default collision level (9 %),
so the task that declares the press sets its collision level to 30 % of tau_max; and on the Panda
the residual of a press is explained by a force at the tool point only to a relative misfit of
0.39 (the pipeline model's own error at these small torques: a force with a moment fits to 3e-5),
so the Panda's declaration allows fit_tolerance 0.5 (the lwr3 keeps the default 0.1).
- every press is intended (rule declared) at the flag, and the arm never leaves NORMAL;
- with the bound at half the nominal force, the press is a collision: the reflex and the stop.
"""

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the MuJoCo scenarios need `pip install safereflex[mujoco]`")

import contact_scenarios as cs  # noqa: E402
import safereflex  # noqa: E402

PRESSES = [s.name for s in cs.scenarios() if s.kind == "tool_press"]
FIT = {"lwr3": 0.1, "panda": 0.5}


def run_declared(name, bound):
    sc = {s.name: s for s in cs.scenarios()}[name]
    model = cs.robot_model(sc.robot)
    cfg = cs.contact_config(sc)
    cfg.guidance.enabled = True
    cfg.guidance.r_collision = 0.3 * model.tau_max
    d = safereflex.DeclaredContact()
    d.link, d.point, d.direction = 6, sc.point, -np.asarray(sc.direction)
    d.cone, d.force_max, d.fit_tolerance = np.radians(30.0), bound * sc.force, FIT[sc.robot]
    cfg.declared = [d]
    return sc, cs.run(sc, cfg)


def test_there_are_tool_presses_on_both_arms():
    assert len(PRESSES) == 12 and {n.split("-")[0] for n in PRESSES} == {"lwr3", "panda"}


@pytest.mark.parametrize("name", PRESSES)
def test_a_declared_tool_press_keeps_the_task_going(name):
    sc, tr = run_declared(name, 3.0)
    causes = [e["cause"] for e in tr.events if e["cause"] != "classified"]
    (cls,) = [e for e in tr.events if e["cause"] == "classified"]
    assert causes == ["declared_contact"], causes
    assert cls["kind"] == "intended" and cls["tick"] == tr.events[0]["tick"]
    assert (tr.state == int(safereflex.OperationState.normal)).all()
    assert tr.first_touch is not None and tr.first_touch["arm_geom"] == "tool"


@pytest.mark.parametrize("name", [PRESSES[0], PRESSES[-1]])
def test_a_press_past_its_declared_bound_is_a_collision(name):
    sc, tr = run_declared(name, 0.5)
    causes = [e["cause"] for e in tr.events if e["cause"] != "classified"]
    kinds = [e["kind"] for e in tr.events if e["cause"] == "classified"]
    assert "collision" in causes and kinds[-1] == "collision", (causes, kinds)
    assert "guided" not in causes
    assert tr.state[-1] == int(safereflex.OperationState.stopped)
