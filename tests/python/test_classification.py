"""Collision or intended contact through the Python API (docs/classification.md).

The C++ classifier (detection/contact_classifier.hpp) runs inside the rigid pipeline's tick; here
the lwr3 in closed loop with the RK4 plant meets an active push on link 4 (a hand: a torque
that rises over 0.4 s, whatever the arm does) and a passive stop on joint 4 (a spring-damper that
pushes only while the joint is past it), and each is classified as the physics says. The tick
results and the event log carry the class; the TOML table [classification] reaches the binding
objects and its bad values name the key.
"""

import numpy as np
import pytest

import safereflex
from safereflex import config as C
from safereflex import logs, replay

Q0 = np.array([0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3])


def closed_loop(contact, ticks=1200, speed=0.0):
    """The lwr3 tracking q_d = Q0 + speed t on joint 4 (index 3); contact(t, q, qd) -> tau_K (7,)."""
    model = safereflex.models.lwr3()
    pipe = safereflex.RigidPipeline(model)
    plant = safereflex.RigidPlant(model)
    plant.set_state(Q0, np.zeros(7))
    tau = safereflex.Dynamics(model).gravity(Q0)
    kinds, events, rows = [], [], []
    for k in range(ticks):
        t = k * 1e-3
        q_d, qd_d = Q0.copy(), np.zeros(7)
        q_d[3] += speed * t
        qd_d[3] = speed
        out = pipe.tick(plant.q, plant.qd, tau, q_d=q_d, qd_d=qd_d)
        kinds.append((out.kind, out.kind_rule, out.decided_tick))
        events += pipe.events()
        rows.append((t, plant.q.copy(), plant.qd.copy(), tau.copy()))  # tau: what acted over the last period
        tau = out.tau_cmd
        plant.step(1e-3, tau, tau_K=contact(t, plant.q, plant.qd))
    closed_loop.log = logs.JointLog(t=np.array([r[0] for r in rows]), q=np.array([r[1] for r in rows]),
                                    qd=np.array([r[2] for r in rows]), tau=np.array([r[3] for r in rows]))
    return kinds, events


def push_on_link4(t, q, qd):
    """A hand: 30 N m on joint 4 rising as a raised cosine over 0.4 s from t = 0.2 s, held."""
    s = np.clip((t - 0.2) / 0.4, 0.0, 1.0)
    tau = np.zeros(7)
    tau[3] = 30.0 * 0.5 * (1.0 - np.cos(np.pi * s))
    return tau


def stop_on_joint4(q_stop, k=2000.0, c=20.0):
    """A passive stop: -k (q_4 - q_stop) - c qd_4 while q_4 > q_stop, never pulling."""
    def tau(t, q, qd):
        out = np.zeros(7)
        if q[3] > q_stop:
            out[3] = min(0.0, -k * (q[3] - q_stop) - c * qd[3])
        return out
    return tau


def classified(events):
    return [e for e in events if e["cause"] == "classified"]


def test_a_push_by_a_hand_is_intended():
    kinds, events = closed_loop(push_on_link4)
    got = classified(events)
    collisions = [e for e in events if e["cause"] == "collision"]
    assert collisions, "the push was not detected"
    assert len(got) == 1 and got[0]["kind"] == "intended", got
    assert got[0]["tick"] >= collisions[0]["tick"]
    kind, rule, decided = kinds[got[0]["tick"]]
    assert (kind, decided) == ("intended", got[0]["tick"]) and rule in ("active_work", "force_holds")


def test_a_passive_stop_the_joint_runs_into_is_a_collision():
    # joint 4 moves at 0.5 rad/s from Q0 and meets the stop 0.05 rad further on after 0.1 s
    kinds, events = closed_loop(stop_on_joint4(Q0[3] + 0.05), ticks=600, speed=0.5)
    got = classified(events)
    assert any(e["cause"] == "collision" for e in events), "the stop was not detected"
    assert len(got) == 1 and got[0]["kind"] == "collision", got
    # before the flag there is no class; until the decision it is undecided
    first = next(i for i, (kind, _, _) in enumerate(kinds) if kind != "none")
    assert kinds[first][0] in ("undecided", "collision")
    assert all(kind == "none" for kind, _, _ in kinds[:first])


def test_the_classification_table_reaches_the_pipeline_and_bad_values_name_the_key():
    text = ('[robot]\nbuiltin = "lwr3"\n[simulation]\nmode = "rigid"\n'
            '[classification]\nwindow = 0.05\nimpact_rise = 0.0\nderivative_samples = 8\n'
            '[trajectory]\nstart_deg = [0, 30, 0, -60, 0, 30, 0]\n')
    p = C.loads_config(text, "c.toml").rigid_pipeline_config()
    assert (p.classification.window, p.classification.impact_rise, p.classification.derivative_samples) == (0.05, 0.0, 8)
    assert p.classification.work_margin == safereflex.ClassifierConfig().work_margin
    with pytest.raises(C.ConfigError, match=r"classification.onset_fraction = 1\.5: expected"):
        C.loads_config(text.replace("window = 0.05", "onset_fraction = 1.5"), "c.toml")
    with pytest.raises(C.ConfigError, match=r"classification.derivative_samples = 100: expected"):
        C.loads_config(text.replace("derivative_samples = 8", "derivative_samples = 100"), "c.toml")


@pytest.mark.parametrize("contact, speed, ticks", [(push_on_link4, 0.0, 1200), (stop_on_joint4(Q0[3] + 0.05), 0.5, 600)],
                         ids=["push", "stop"])
def test_replay_classifies_a_log_as_the_pipeline_did_in_the_loop(contact, speed, ticks):
    """The same classifier over the recorded log (the residual recomputed from q, qd, tau with
    torque="held", as the pipeline treats tau_applied): the same class, decided within 2 ms."""
    _, events = closed_loop(contact, ticks=ticks, speed=speed)
    (live,) = classified(events)
    res = replay.replay(closed_loop.log, safereflex.models.lwr3(), torque="held")
    first = res.detections.events[0]
    print(f"pipeline: {live['kind']} at {live['tick'] * 1e-3:.3f} s; replay: {first.kind} ({first.kind_rule}) at "
          f"{first.decided_at:.3f} s")
    assert first.kind == live["kind"]
    assert abs(first.decided_at - live["tick"] * 1e-3) <= 0.002 + 1e-9
    row = first.as_dict()
    assert row["kind"] == first.kind and row["t_decided_s"] == first.decided_at


def test_the_labelled_scenarios_are_classified_by_their_physics():
    """Every third scenario of the MuJoCo set (tests/python/contact_scenarios.py: impacts, creeps
    and clamps against pushes on a static and a moving arm and tool presses inside their declared
    contacts, lwr3 and Panda) at the 3 % contact level, with the sensor noise: no collision called
    intended, no impact missed, at least 90 % of the pushes and presses intended. The full set, clean and noisy, with the confusion per link and
    stiffness: .venv/bin/python tests/python/classification_eval.py (docs/classification.md)."""
    pytest.importorskip("mujoco")
    import classification_eval as ev

    every = list(range(0, len(ev.cs.scenarios()), 3))
    rows = ev.evaluate(noise=True, progress=False, indices=every)
    scored = ev.scored_rows(rows)
    collisions = [r for r in scored if r["label"] == "collision"]
    pushes = [r for r in scored if r["label"] == "intended"]
    ev.print_report(rows, f"every third scenario, noisy ({len(rows)} runs)")
    assert len(collisions) >= 12 and len(pushes) >= 8
    assert all(r["detected"] for r in scored)
    assert [r["name"] for r in collisions if r["predicted"] != "collision"] == []
    assert sum(r["predicted"] == "intended" for r in pushes) >= 0.9 * len(pushes)
