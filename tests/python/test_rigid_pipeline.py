"""The rigid per-cycle pipeline from Python, in closed loop with the RK4 RigidPlant.

- Dynamic thresholds: the plant's inertial parameters are 15 % above the model's. With a tight
  static threshold the model error alone raises false alarms in fast free motion; with the stated
  uncertainty eps = 0.15 the dynamic threshold grows with the torque and the alarms vanish, while
  a real contact is still detected.
- Sensor noise (1e-5 rad, 1e-3 rad/s) in tracked free motion at K_I = 25: no false alarm.
- The state enum, the event log and request handling through the bindings.
"""

import re

import numpy as np
import pytest

import safereflex

DT = 1e-3
LWR_LINKS = ("lwr3_base", "lwr3_flange")


def scaled_lwr3(factor):
    """The lwr3 with every mass and inertia tensor times `factor` (COMs unchanged)."""
    text = (safereflex.models.MODEL_DIR / "lwr3.urdf").read_text()
    scale = lambda m: f'{m.group(1)}="{float(m.group(2)) * factor!r}"'
    text, n_mass = re.subn(r'(<mass value)="([^"]+)"', lambda m: f'<mass value="{float(m.group(2)) * factor!r}"', text)
    text, n_inertia = re.subn(r'\b(ixx|ixy|ixz|iyy|iyz|izz)="([^"]+)"', scale, text)
    assert n_mass >= 7 and n_inertia >= 42
    return safereflex.RobotModel.from_urdf_string(text, base_link=LWR_LINKS[0], tip_link=LWR_LINKS[1])


def desired(t, q0):
    """A fast smooth motion of every joint: amplitude 0.5 rad, up to ~1.5 rad/s."""
    w = np.array([2.0, 2.5, 3.0, 2.2, 3.5, 3.0, 2.8])
    return q0 + 0.5 * np.sin(w * t), 0.5 * w * np.cos(w * t), -0.5 * w**2 * np.sin(w * t)


def run(pipe, plant_model, seconds, q0, push=None, noise=None, seed=0):
    """Closed loop: the pipeline commands the plant each period; returns per-tick outputs and events."""
    plant = safereflex.RigidPlant(plant_model, substeps=4)
    q_d, qd_d, _ = desired(0.0, q0)
    plant.set_state(q_d, qd_d)
    rng = np.random.default_rng(seed)
    tau = np.zeros(plant_model.dof)
    outs = []
    for k in range(int(round(seconds / DT))):
        t = k * DT
        q_d, qd_d, qdd_d = desired(t, q0)
        q, qd = plant.q, plant.qd
        if noise:
            q = q + rng.normal(0, noise[0], q.shape)
            qd = qd + rng.normal(0, noise[1], qd.shape)
        out = pipe.tick(q, qd, tau, q_d=q_d, qd_d=qd_d, qdd_d=qdd_d)
        outs.append(out)
        tau = out.tau_cmd
        plant.step(DT, tau, None if push is None else push(t))
    return outs, pipe.events()


def pipeline(model, r_low_fraction, eps):
    cfg = safereflex.RigidPipelineConfig.defaults(model)
    cfg.detection.r_low = r_low_fraction * model.tau_max
    cfg.detection.model_uncertainty = eps
    cfg.supervisor.r_stop = 0.25 * cfg.detection.r_low.min()
    return safereflex.RigidPipeline(model, cfg)


Q0 = np.radians([10, 40, 0, -60, 0, 30, 0])


def test_dynamic_threshold_absorbs_a_stated_model_error_and_still_detects():
    model, plant_model = safereflex.models.lwr3(), scaled_lwr3(1.15)
    # static only: the 15 % inertia error reads as a collision
    outs, events = run(pipeline(model, 0.03, 0.0), plant_model, 1.5, Q0)
    assert any(o.collision for o in outs), "expected false alarms from the model error at a static 3 % threshold"
    worst_static = max(np.max(np.abs(o.r) / o.threshold) for o in outs)
    # with eps = 0.15 stated, the threshold grows with |tau| and covers the error
    outs, events = run(pipeline(model, 0.03, 0.15), plant_model, 1.5, Q0)
    worst_dynamic = max(np.max(np.abs(o.r) / o.threshold) for o in outs)
    print(f"max |r|/threshold in free motion with a 15 % inertia error: static {worst_static:.2f} (false alarm, then reaction), dynamic {worst_dynamic:.2f}")
    assert not any(o.collision for o in outs) and events == []
    assert worst_dynamic < 1.0
    # a real contact (joint torque pulse of 20 N m on link 3, from 0.8 s) is still detected
    push = lambda t: np.array([0, -20.0, 0, 20.0, 0, 0, 0]) if 0.8 <= t < 1.0 else None
    outs, events = run(pipeline(model, 0.03, 0.15), plant_model, 1.2, Q0, push=push)
    hits = [e for e in events if e["cause"] == "collision"]
    assert hits, "the contact was not detected"
    delay = hits[0]["tick"] * DT - 0.8
    print(f"contact detected {1e3 * delay:.0f} ms after onset, isolated link {hits[0]['isolated_link']}")
    assert 0 <= delay < 0.05
    assert hits[0]["isolated_link"] == 3


def test_no_false_alarm_with_sensor_noise_in_tracked_motion():
    model = safereflex.models.lwr3()
    outs, events = run(safereflex.RigidPipeline(model), model, 1.5, Q0, noise=(1e-5, 1e-3))
    floor = np.max([np.abs(o.r) for o in outs], axis=0)
    print("pipeline residual floor with noise [N m]:", np.array2string(floor, precision=3))
    assert events == [] and not any(o.collision for o in outs)
    assert np.all(floor < 0.5 * 0.1 * model.tau_max)


def test_states_events_and_requests_through_the_bindings():
    model = safereflex.models.lwr3()
    pipe = safereflex.RigidPipeline(model)
    q = np.radians([0, 30, 0, -60, 0, 30, 0])
    g = safereflex.Dynamics(model).gravity(q)
    out = pipe.tick(q, np.zeros(7), g, request="resume")
    assert out.state == safereflex.OperationState.normal
    (event,) = pipe.events()
    assert event["cause"] == "resume_refused" and event["to"] == safereflex.OperationState.normal
    # at rest with gravity compensation, the command is g(q) (PD terms zero)
    assert np.allclose(out.tau_cmd, g, atol=1e-9)
    # a held push at rest: the residual rises, the flag goes up, the state becomes REFLEX
    states = []
    for _ in range(200):
        out = pipe.tick(q, np.zeros(7), g + np.array([0, 0, 0, -30.0, 0, 0, 0]))
        states.append(out.state)
    assert safereflex.OperationState.reflex in states
    event, kind = pipe.events()
    assert event["cause"] == "collision" and event["isolated_link"] == 3 and event["joint"] == 3
    # a torque step is a fast, broadband rise: the classifier calls it an impact at the flag
    assert (kind["cause"], kind["kind"], kind["tick"]) == ("classified", "collision", event["tick"])
    assert (out.kind, out.kind_rule) == ("collision", "impact")
    assert pipe.ticks == 201 and pipe.events_dropped == 0


def test_configuration_errors_are_value_errors_naming_the_field():
    model = safereflex.models.lwr3()
    cfg = safereflex.RigidPipelineConfig.defaults(model)
    cfg.K_R = -np.ones(7)
    with pytest.raises(ValueError, match=r"K_R\[0\] = -1: expected finite and >= 0"):
        safereflex.RigidPipeline(model, cfg)
    cfg = safereflex.RigidPipelineConfig.defaults(model)
    cfg.detection.release_fraction = 1.5
    with pytest.raises(ValueError, match=r"release_fraction = 1.5: expected in \(0, 1\]"):
        safereflex.RigidPipeline(model, cfg)
    pipe = safereflex.RigidPipeline(model)
    with pytest.raises(ValueError, match=r"qd: expected"):
        pipe.tick(np.zeros(7), np.zeros(6), np.zeros(7))
    with pytest.raises(ValueError, match='request: expected "none", "resume" or "reset", got "go"'):
        pipe.tick(np.zeros(7), np.zeros(7), np.zeros(7), request="go")
