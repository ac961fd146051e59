"""The contact point and force where the pipeline and the tools report them (issue 15:
detection/contact_tracker.hpp, docs/localization.md).

- The rigid pipeline ticked from Python with localisation on: a 15 N push into the surface of the
  lwr3's link 7 that follows the link while the arm gives way; every tick's out.contact is on
  link 7, within 5 mm of where the force acts (from 100 ms after the flag), with the force
  within 12 % (the residual lags the moving arm by 1/K_I).
- The same run's log replayed (torque="held", as the pipeline treats tau_applied): the event
  carries .point (link frame) and .force, against the truth, and events.csv has them; a model
  without collision geometry gives events without a point.
- `safereflex simulate` on an elastic configuration (strategy 0: the arm keeps its posture) with a
  push at a surface point of link 7: the summary compares the estimate with the true contact over
  the contact (within 1 mm of the line of action, median; 5 mm, 90 %), and contacts.png is written; with
  localization.enabled = false there is neither.
"""

import csv
import json
import re

import numpy as np
import pytest

import safereflex
from safereflex import cli, logs, replay

Q0 = np.array([0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3])
LINK = 6  # 0-based: the lwr3's last body


def link_frame(model, q, link):
    o = safereflex.point_position(model, q, link, np.zeros(3))
    return np.column_stack([safereflex.point_position(model, q, link, e) - o for e in np.eye(3)]), o


def surface_point(model, link, which):
    s = model.surface(link)
    return s["points"][which], s["normals"][which]


def push_torque(model, q, point, normal, f):
    """J_p^T F for the force -f n (into the surface, world frame) at the link point; and F, x."""
    R, o = link_frame(model, q, LINK)
    F = -f * (R @ normal)
    J = safereflex.point_jacobian(model, q, LINK, point)
    return J[3:].T @ F, F, R @ point + o


@pytest.fixture(scope="module")
def pushed_run():
    """The closed loop: the rigid pipeline (localisation every 5 ticks, thresholds 1 N m, a reflex
    of damping only so the arm gives way slowly) and its plant, pushed from t = 0.1 s."""
    model = safereflex.models.lwr3()
    cfg = safereflex.RigidPipelineConfig.defaults(model)
    cfg.guidance.enabled = False
    cfg.K_R = np.zeros(7)
    cfg.D_reflex = 5.0 * cfg.K_D
    cfg.detection.r_low = np.ones(7)
    cfg.supervisor.r_stop = 0.25
    loc = cfg.localization
    loc.enabled, loc.every = True, 5
    cfg.localization = loc
    pipe = safereflex.RigidPipeline(model, cfg)
    plant = safereflex.RigidPlant(model)
    plant.set_state(Q0, np.zeros(7))
    point, normal = surface_point(model, LINK, 11)
    tau = safereflex.Dynamics(model).gravity(Q0)
    rows, outs, truth = [], [], []
    for k in range(450):
        t = k * 1e-3
        f = 0.0 if t < 0.1 else 15.0 * min(1.0, (t - 0.1) / 0.05)
        out = pipe.tick(plant.q, plant.qd, tau, q_d=Q0)
        _, F, x = push_torque(model, plant.q, point, normal, f)
        outs.append(out)
        truth.append((x, F))
        rows.append((t, plant.q.copy(), plant.qd.copy(), tau.copy()))
        tau = out.tau_cmd
        plant.step(1e-3, tau, tau_K=push_torque(model, plant.q, point, normal, f)[0])
    log = logs.JointLog(t=np.array([r[0] for r in rows]), q=np.array([r[1] for r in rows]),
                        qd=np.array([r[2] for r in rows]), tau=np.array([r[3] for r in rows]))
    return model, outs, truth, log, point


def test_every_tick_reports_the_push_where_it_acts(pushed_run):
    model, outs, truth, _, point = pushed_run
    rise = next(k for k, o in enumerate(outs) if o.collision)
    assert 100 < rise < 130, rise
    errors, force_errors = [], []
    for o, (x, F) in list(zip(outs, truth))[rise + 100:]:
        c = o.contact
        assert c.found and c.link == LINK and LINK in c.candidate_links, c
        assert o.tick - 5 < c.tick <= o.tick, "localised every 5th flagged tick"
        errors.append(np.linalg.norm(c.point_world - x))
        force_errors.append(np.linalg.norm(c.force - F) / np.linalg.norm(F))
    print(f"point error median {1e3 * np.median(errors):.2f} mm, max {1e3 * max(errors):.2f} mm; force error max "
          f"{100 * max(force_errors):.1f} %")
    assert max(errors) < 5e-3
    assert max(force_errors) < 0.12
    assert np.linalg.norm(outs[-1].contact.point - point) < 5e-3, "the link-frame point is the surface point"
    assert outs[0].contact.found is False and outs[0].contact.tick == -1


def test_a_replayed_log_has_the_point_and_force_on_its_event(pushed_run, tmp_path):
    model, outs, truth, log, point = pushed_run
    res = replay.replay(log, model, thresholds=1.0, torque="held")
    (e,) = res.detections.events
    assert e.contact_link == LINK and LINK in e.candidate_links
    k = int(np.searchsorted(log.t, e.t_contact))
    x, F = truth[k]
    print(f"event at {e.t_start:.3f} s: point {1e3 * np.linalg.norm(e.point - point):.2f} mm from the pushed one, force "
          f"off by {np.linalg.norm(e.force - F):.2f} N of {np.linalg.norm(F):.1f}")
    assert np.linalg.norm(e.point - point) < 5e-3
    assert np.linalg.norm(e.point_world - x) < 5e-3
    assert np.linalg.norm(e.force - F) < 0.1 * np.linalg.norm(F)
    files = replay.write_outputs(tmp_path, res, model, plots=True)
    assert "contacts_plot" in files
    with open(files["events_csv"]) as f:
        (row,) = list(csv.DictReader(f))
    assert abs(float(row["point_x_m"]) - e.point[0]) < 1e-12 and row["contact_link_index"] == str(LINK)
    # without collision geometry there is nothing to localise on: no point, no contacts.png
    urdf = (safereflex.models.MODEL_DIR / "lwr3.urdf").read_text()
    bare = safereflex.RobotModel.from_urdf_string(re.sub(r"<collision>.*?</collision>", "", urdf, flags=re.S),
                                                  base_link="lwr3_base", tip_link="lwr3_flange")
    assert not safereflex.models.has_collision_geometry(bare)
    res = replay.replay(log, bare, thresholds=1.0, torque="held")
    assert res.detections.events[0].point is None
    assert "contacts_plot" not in replay.write_outputs(tmp_path / "bare", res, bare, plots=True)


CONFIG = """
[robot]
builtin = "lwr3"
[simulation]
mode = "elastic"
duration = 0.7
[thresholds]
r_low = [1, 1, 1, 1, 1, 1, 1]
[supervisor]
r_stop = 0.25
[reaction]
strategy = 0
[trajectory]
start_deg = {q}
end_deg = {q}
[[contacts]]
kind = "push"
label = "push on link 7"
body = 6
point = {point}
force = {force}
t0 = 0.1
t1 = 0.6
ramp = 0.05
"""


def test_simulate_compares_the_estimate_with_the_true_contact(tmp_path, capsys):
    model = safereflex.models.lwr3()
    point, normal = surface_point(model, LINK, 11)
    R, _ = link_frame(model, Q0, LINK)
    toml = lambda v: "[" + ", ".join(f"{x:.12g}" for x in v) + "]"
    text = CONFIG.format(q=toml(np.degrees(Q0)), point=toml(point), force=toml(-20.0 * (R @ normal)))
    (tmp_path / "push.toml").write_text(text)
    assert cli.main(["simulate", str(tmp_path / "push.toml"), "--out", str(tmp_path / "on")]) == 0
    out = capsys.readouterr().out
    assert "localised contact" in out and "from the true line of action" in out
    summary = json.loads((tmp_path / "on" / "summary.json").read_text())
    (e,) = summary["contact_estimates"]
    print({k: v for k, v in e.items() if "error" in k})
    assert e["link"]["index"] == LINK and e["contact"] == "push on link 7"
    assert e["samples_compared"] > 300
    assert e["line_error_median_m"] < 1e-3 and e["line_error_p90_m"] < 5e-3
    assert e["force_error_median_N"] < 1.0
    assert (tmp_path / "on" / "contacts.png").stat().st_size > 10_000
    (tmp_path / "off.toml").write_text(text + "[localization]\nenabled = false\n")
    assert cli.main(["simulate", str(tmp_path / "off.toml"), "--out", str(tmp_path / "off")]) == 0
    assert json.loads((tmp_path / "off" / "summary.json").read_text())["contact_estimates"] == []
    assert not (tmp_path / "off" / "contacts.png").exists()
