"""Declared contacts (detection/declared_contact.hpp) with MuJoCo as the plant: the tool presses of
the labelled scenario set (contact_scenarios.py; the tool on link 7 pressed along its axis onto a
hard table), which the classifier alone calls collisions (a passive contact), declared.

Each press is declared where the task expects it (contact_scenarios.declare_press: link 7's tool
point, the table's force on the arm within 30 deg, at most 3 x the nominal press force, the
collision level at 30 % of tau_max, the default fit tolerance 0.1: a force at the tool point fits
each press of either arm to a relative misfit of at most 2e-4).
- every press is intended (rule declared) at the flag, and the arm never leaves NORMAL;
- with the bound at half the nominal force, the press is a collision: the reflex and the stop.
"""

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the MuJoCo scenarios need `pip install safereflex[mujoco]`")

import contact_scenarios as cs  # noqa: E402
import safereflex  # noqa: E402

PRESSES = [s.name for s in cs.scenarios() if s.kind == "tool_press"]


def run_declared(name, bound):
    sc = {s.name: s for s in cs.scenarios()}[name]
    cfg = cs.declare_press(sc, cs.contact_config(sc), bound)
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
