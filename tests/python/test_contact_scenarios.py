"""The labelled contact scenarios (tests/python/contact_scenarios.py) are what their labels claim.

The set itself: 60-120 scenarios, both robots, every kind, labels roughly balanced, nominal
values in the issue's ranges, generated deterministically. Then a deterministic subset (the
first scenario of each robot and kind, 14 runs) is simulated in MuJoCo at the contact level
(3 % of tau_max) and checked physically:

- impacts: the contact begins on the intended link, at the stated onset, at the nominal
  contact-point speed within +-15 % (MuJoCo's contact point, MuJoCo's velocities);
- creeps and clamps: likewise, at a few cm/s; a clamp first touches the hand, not the plate;
- pushes: the applied force peaks at the nominal force, is zero before the onset, rises over
  the nominal rise time; the arm touches nothing during the run; on a moving arm, the pushed
  point moves while the force rises; the push's joint torque is in tau_K;
- tool presses: the tool touches the table first;
- no scenario has contact or a collision flag before its onset, where the arm follows its
  reference (within 1e-3 rad, unsaturated, within the speed limits); every one is detected at
  the contact level; the count detected at the defaults (10 % of tau_max) is printed;
- runs are bitwise deterministic (with noise: for the same seed, and noise of the stated size);
- MuJoCo's step is converged for a hard impact (20 instead of 10 steps per period).

    .venv/bin/python -m pytest -s tests/python/test_contact_scenarios.py      # about 60 s of CPU
    .venv/bin/python tests/python/contact_scenarios.py --all                   # every scenario, a table
"""

from functools import lru_cache

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the MuJoCo scenarios need `pip install safereflex[mujoco]`")

import mujoco  # noqa: E402

import contact_scenarios as cs  # noqa: E402
import safereflex  # noqa: E402
from safereflex import mujoco_plant as mp  # noqa: E402

SPEED_TOL = 0.15   # impacts: measured first-touch speed within 15 % of the nominal


def subset():
    """The first scenario of each (robot, kind): deterministic, every kind on both robots."""
    seen, out = set(), []
    for sc in cs.scenarios():
        if (sc.robot, sc.kind) not in seen:
            seen.add((sc.robot, sc.kind))
            out.append(sc)
    return out


SUBSET = {sc.name: sc for sc in subset()}


@lru_cache(maxsize=None)
def traced(name, level="contact", noise=False, seed=0, substeps=cs.SUBSTEPS):
    sc = SUBSET[name]
    config = cs.contact_config(sc) if level == "contact" else cs.base_config(sc)
    return cs.run(sc, config, noise=noise, seed=seed, substeps=substeps)


# ---- the set --------------------------------------------------------------------------------

def test_the_set_covers_the_issue():
    sets = cs.scenarios()
    assert 60 <= len(sets) <= 120, len(sets)
    assert len({sc.name for sc in sets}) == len(sets)
    for robot in cs.ROBOTS:
        kinds = {sc.kind for sc in sets if sc.robot == robot}
        assert kinds == set(cs.KINDS), (robot, set(cs.KINDS) - kinds)
    collisions = sum(sc.label == "collision" for sc in sets)
    assert 0.4 <= collisions / len(sets) <= 0.6, collisions
    impacts = [sc for sc in sets if sc.kind.startswith("impact")]
    # impacts on links 2..7 of the lwr3; the Panda's link 2 (its capsule is 3-10 cm along from
    # the joint-2 axis) reaches about 0.13 m/s within 80 % of the speed limits, under 0.2 m/s
    assert {sc.link for sc in impacts if sc.robot == "lwr3"} == {2, 3, 4, 5, 6, 7}
    assert {sc.link for sc in impacts if sc.robot == "panda"} == {3, 4, 5, 6, 7}
    assert {sc.stiffness for sc in impacts} == {"hard", "soft"}
    for sc in sets:
        assert sc.label == cs.KINDS[sc.kind]
        assert sc.link_name == cs.robot_model(sc.robot).link_names[sc.link - 1]
        assert 0.5 <= sc.duration <= 2.5, (sc.name, sc.duration)
        if sc.kind.startswith("impact"):
            assert 0.2 <= sc.speed <= 1.5 and sc.stiffness == sc.kind.split("_")[1], sc
        elif sc.kind in ("creep", "clamp"):
            assert 0.02 <= sc.speed <= 0.05 and sc.stiffness in ("hard", "soft"), sc
        elif sc.kind.startswith("push"):
            assert 5.0 <= sc.force <= 40.0 and 0.2 <= sc.rise <= 2.0 and sc.stiffness is None, sc
            assert (sc.speed is None) == (sc.kind == "push_static")
        else:
            assert sc.link == 7 and 0.01 <= sc.speed <= 0.05 and 5.0 <= sc.force <= 30.0, sc


def test_the_command_line_lists_the_set(capsys):
    assert cs.main([]) == 0
    out = capsys.readouterr().out
    assert f"{len(cs.scenarios())} scenarios; --all runs them" in out
    assert "panda intended tool_press" in out and "lwr3 collision clamp" in out


def test_generation_is_deterministic():
    again = cs._generate.__wrapped__("lwr3")  # not the cached one
    first = cs.scenarios("lwr3")
    assert [sc.name for sc in again] == [sc.name for sc in first]
    for a, b in zip(again, first):
        np.testing.assert_array_equal(a.q0, b.q0)
        np.testing.assert_array_equal(a.point, b.point)
        assert [o.pos.tolist() for o in a.obstacles] == [o.pos.tolist() for o in b.obstacles]


def test_bad_inputs_name_the_problem():
    with pytest.raises(ValueError, match="robot 'ur5'"):
        cs.scenarios("ur5")
    with pytest.raises(ValueError, match="expected a Scenario"):
        cs.run("panda-impact_hard-L4-00")
    sc = cs.scenarios("panda")[0]
    with pytest.raises(ValueError, match="threshold level 3"):
        cs.base_config(sc, 3)
    with pytest.raises(ValueError, match="kind 'creep' with label 'intended'"):
        cs.Scenario("x", "panda", "intended", "creep", 4, "panda_link4", None, 0.03, None, None, 0.3, 1.0,
                    sc.q0, sc.reference, sc.point, sc.direction, [])
    m = cs.mujoco_model(sc)
    pipe = safereflex.RigidPipeline(cs.robot_model("panda"), cs.base_config(sc))
    hold = cs.reference(cs.Scenario("h", "panda", "intended", "push_static", 4, "panda_link4", None, None, 5.0,
                                    0.2, 0.1, 1.0, sc.q0, ("hold", sc.q0), sc.point, sc.direction, []))
    with pytest.raises(ValueError, match="push body 'panda_hand'"):
        mp.run_pipeline(m, pipe, hold, sc.q0, 0.01, push=mp.PointForce("panda_hand", np.zeros(3), lambda t: np.zeros(3)))
    with pytest.raises(ValueError, match="expected a mujoco_plant.PointForce"):
        mp.run_pipeline(m, pipe, hold, sc.q0, 0.01, push=[("panda_link4", np.zeros(3))])
    with pytest.raises(ValueError, match="push on 'panda_link4'.*expected 3 finite"):
        mp.run_pipeline(m, pipe, hold, sc.q0, 0.01, push=mp.PointForce("panda_link4", np.zeros(3), lambda t: np.ones(2)))
    with pytest.raises(ValueError, match="noise"):
        mp.run_pipeline(m, pipe, hold, sc.q0, 0.01, noise=1e-3)


# ---- the physics of each label ------------------------------------------------------------------

def _contact_kind(sc):
    return not sc.kind.startswith("push")


@pytest.mark.parametrize("name", list(SUBSET))
def test_scenario_is_what_its_label_says(name):
    sc = SUBSET[name]
    trace = traced(name)
    f = cs.figures(trace)
    onset = f["onset"]
    print(f"\n{name}: onset {onset:.4f} s, detected after {cs._ms(f['delay'])} ms, peak force {f['peak_force']:.1f} N, "
          f"first-touch speed {f['impact_speed']} m/s (nominal {sc.speed}), link {f['touch_link']}")
    # nothing before the onset: no contact, no flag; the arm followed its planned motion there
    assert not trace.collision[trace.t < onset].any(), "collision flag before the onset"
    model = cs.robot_model(sc.robot)
    before = trace.t < onset
    assert np.abs(trace.q[before] - trace.q_d[before]).max() < 1e-3, "the arm did not follow its reference"
    assert (np.abs(trace.tau[before]) < model.tau_max).all() and (np.abs(trace.qd[before]) <= model.qd_max).all()
    touching = trace.contact_fine
    if _contact_kind(sc):
        touch = trace.first_touch
        assert touch is not None, "the planned contact never happened"
        # the contact begins where and when it was planned
        assert abs(touch["t"] - sc.onset) <= 2e-3, (touch["t"], sc.onset)
        assert f["touch_link"] == sc.link and touch["arm_body"] == sc.link_name, touch
        assert not touching[trace.t_fine < sc.onset - 1.5e-3].any()
        if sc.kind.startswith("impact") or sc.kind == "creep":  # a sphere: the touch is at the planned point
            assert abs(touch["speed"] - sc.speed) <= SPEED_TOL * sc.speed, (touch["speed"], sc.speed)
            assert touch["normal_speed"] > 0.8 * touch["speed"]  # moving into the obstacle
        if sc.kind in ("creep", "clamp"):
            # a few cm/s (a clamp's capsule meets the hand's face anywhere along it: not at the
            # planned point's speed)
            assert 0.015 <= touch["speed"] <= 0.08, touch["speed"]
            assert touch["normal_speed"] > 0.5 * touch["speed"]
        if sc.kind == "clamp":
            assert touch["obstacle_geom"] == "hand"
        if sc.kind == "tool_press":
            assert touch["arm_geom"] == "tool" and touch["obstacle_geom"] == "table"
            assert touch["speed"] <= 0.06
    else:
        push = trace.push_norm
        assert not touching.any(), "the arm touched an obstacle during a push"
        t0, rise, hold, release = sc.push
        assert push.max() == pytest.approx(sc.force, rel=1e-12)
        assert push[trace.t <= t0].max() == 0.0
        k_half = int(np.argmax(push >= 0.5 * sc.force))
        assert trace.t[k_half] == pytest.approx(t0 + 0.5 * rise, abs=1.5e-3)  # the smoothstep's midpoint
        assert push[trace.t >= t0 + rise + hold + release].max() == 0.0  # released
        if sc.kind == "push_moving":  # the pushed point moves while the force rises (the reference)
            q_d, qd_d, _ = cs.reference(sc)(trace.t[k_half])
            v = np.linalg.norm(cs.jacobian(sc.robot, q_d, sc.link, sc.point) @ qd_d)
            assert v >= 0.2 * sc.speed and v > 0.01, (v, sc.speed)
        # the push's joint torque is in tau_K (MuJoCo: no contact, so tau_K is J^T F alone)
        k = int(np.argmax(push))
        J = cs.jacobian(sc.robot, trace.q[k], sc.link, sc.point)
        np.testing.assert_allclose(trace.tau_K[k], J.T @ trace.push_force[k], atol=1e-9 * sc.force)
        assert np.abs(trace.tau_K[k]).max() > 1.0 * cs.CONTACT_LEVEL * model.tau_max.min()
    # detected at the contact level, after the onset
    assert f["detected"] is not None, f"not detected at the contact level {cs.CONTACT_LEVEL:.0%} of tau_max"
    assert f["detected"] >= onset


def test_detection_counts_at_the_two_levels():
    names = list(SUBSET)
    contact = [cs.figures(traced(n))["detected"] is not None for n in names]
    default = [cs.figures(traced(n, "default"))["detected"] is not None for n in names]
    print(f"\nsubset of {len(names)}: detected at the contact level ({cs.CONTACT_LEVEL:.0%} of tau_max) {sum(contact)}, "
          f"at the defaults (10 %) {sum(default)}")
    for n, d in zip(names, default):
        if not d:
            print(f"  not detected at the defaults: {n}")
    assert all(contact)
    # a detection at the defaults is a detection at the lower level too (same run until then)
    for n, d in zip(names, default):
        if d:
            assert cs.figures(traced(n))["detected"] <= cs.figures(traced(n, "default"))["detected"]


# ---- determinism, noise, convergence ------------------------------------------------------------

FIELDS = ("q", "qd", "tau", "r", "threshold", "state", "collision", "tau_K", "force_fine", "push_force", "q_meas", "qd_meas")


def _same(a, b):
    for key in FIELDS:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_runs_are_bitwise_deterministic():
    for kind in ("impact_hard", "push_moving"):
        name = next(n for n, sc in SUBSET.items() if sc.kind == kind)
        _same(traced(name), cs.run(SUBSET[name], cs.contact_config(SUBSET[name])))


def test_noise_is_seeded_and_of_the_stated_size():
    name = next(n for n, sc in SUBSET.items() if sc.kind == "push_static" and sc.robot == "lwr3")
    a = traced(name, noise=True, seed=3)
    _same(a, cs.run(SUBSET[name], cs.contact_config(SUBSET[name]), noise=True, seed=3))
    b = traced(name, noise=True, seed=4)
    assert not np.array_equal(a.q_meas, b.q_meas)
    clean = traced(name)
    np.testing.assert_array_equal(clean.q_meas, clean.q)
    assert np.std(a.q_meas - a.q) == pytest.approx(cs.NOISE[0], rel=0.05)
    assert np.std(a.qd_meas - a.qd) == pytest.approx(cs.NOISE[1], rel=0.05)
    assert cs.figures(a)["detected"] is not None and not a.collision[a.t < SUBSET[name].push[0]].any()


def test_mujoco_steps_are_converged_for_a_hard_impact():
    name = next(n for n, sc in SUBSET.items() if sc.kind == "impact_hard" and sc.robot == "panda")
    a, b = traced(name), traced(name, substeps=20)
    fa, fb = cs.figures(a), cs.figures(b)
    print(f"\n{name}: peak force {fa['peak_force']:.1f} N (10 steps) vs {fb['peak_force']:.1f} N (20 steps)")
    assert fa["detected"] == fb["detected"]
    assert abs(a.first_touch["t"] - b.first_touch["t"]) <= 1e-4
    assert a.first_touch["speed"] == pytest.approx(b.first_touch["speed"], rel=1e-2)
    assert fa["peak_force"] == pytest.approx(fb["peak_force"], rel=0.05)


def test_arrays_hold_what_a_classifier_needs():
    name = next(iter(SUBSET))
    trace = traced(name)
    data = cs.arrays(trace)
    N = len(trace.t)
    for key in ("q", "qd", "tau", "r", "threshold"):
        assert data[key].shape == (N, 7), key
    for key in ("state", "collision", "contact_force", "push_force"):
        assert data[key].shape == (N,), key
    assert data["label"] == 1 and data["onset"] == pytest.approx(trace.first_touch["t"])
    assert mujoco.__version__  # MuJoCo ran these
