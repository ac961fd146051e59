"""The elastic-joint pieces from Python: g_bar(theta), the two-rate ElasticPipeline with the
ElasticPlant in closed loop, and the rigid limit of the elastic residual.

Rigid limit: as the joints stiffen (K x 1, 10, 100) the elastic residual r_EJ(theta, tau_J)
approaches the rigid residual computed from the same measurements as if the joints were rigid
(q = theta, qd = theta_dot, tau = tau_J), with a difference O(1/K).
"""

import re

import numpy as np
import pytest

import safereflex

Q0 = np.radians([60, 31, -78, 23, 158, -15, -15])
PUSH = np.array([6.0, -25.0, 5.0, 18.0, 0, 0, 0])


def pulse(t):
    return PUSH * (0.5 * (1 - np.cos(2 * np.pi * (t - 0.3) / 0.2)) if 0.3 <= t <= 0.5 else 0.0)


def stiffened_lwr3(tmp_path, scale):
    text = (safereflex.models.MODEL_DIR / "lwr3.drive.toml").read_text()
    text, count = re.subn(r"^K = ([0-9.e+]+)", lambda m: f"K = {float(m.group(1)) * scale!r}", text, flags=re.M)
    assert count == 7
    path = tmp_path / f"lwr3_K{scale:g}.drive.toml"
    path.write_text(text)
    urdf = safereflex.models.MODEL_DIR / "lwr3.urdf"
    return safereflex.RobotModel.from_urdf(urdf, base_link="lwr3_base", tip_link="lwr3_flange", drive_file=path)


def closed_loop(model, strategy, seconds, push=pulse):
    """ElasticPipeline driving the ElasticPlant at the joint rate; returns the per-tick record."""
    pipe = safereflex.ElasticPipeline(model, safereflex.ElasticPipelineConfig.defaults(model, strategy))
    dt = pipe.joint_dt
    plant = safereflex.ElasticPlant(model, safereflex.ElasticPlant.substeps_for(model, dt))
    plant.set_static(Q0)
    rec = {"theta": [], "theta_dot": [], "tau_J": [], "q": [], "out": []}
    for k in range(int(round(seconds / dt))):
        out = pipe.tick(plant.theta, plant.tau_J, q_d=Q0)
        for key, v in (("theta", plant.theta), ("theta_dot", plant.theta_dot), ("tau_J", plant.tau_J), ("q", plant.q)):
            rec[key].append(v)
        rec["out"].append(out)
        plant.step(dt, out.tau_cmd, push(k * dt))
    for key in ("theta", "theta_dot", "tau_J", "q"):
        rec[key] = np.array(rec[key])
    return pipe, rec


def test_elastic_gravity_balances_the_spring():
    model = safereflex.models.lwr3()
    dyn = safereflex.Dynamics(model)
    rng = np.random.default_rng(2)
    for _ in range(50):
        theta = rng.uniform(model.q_min, model.q_max)
        q_bar, g_bar, iterations, residual = safereflex.elastic_gravity(model, theta)
        assert np.abs(model.K * (theta - q_bar) - dyn.gravity(q_bar)).max() < 1e-10
        assert np.allclose(g_bar, dyn.gravity(q_bar), atol=1e-12) and iterations <= 8 and residual < 1e-10


def test_pipeline_and_plant_from_python_strategy_3():
    model = safereflex.models.lwr3()
    pipe, rec = closed_loop(model, 3, 0.8)
    events = pipe.events()
    assert events and events[0]["cause"] == "collision" and events[0]["isolated_link"] == 3
    hit = next(o for o in rec["out"] if o.state == safereflex.OperationState.reflex)
    assert hit.trajectory_stopped and hit.high_level
    # the reflex moves the arm along the push: the link ends displaced from where it was held
    assert np.abs(rec["q"][-1] - Q0).max() > 1e-3
    assert abs(pipe.time - 0.8) < 1e-12


def open_loop(model, seconds, dt=1e-3 / 3):
    """The plant from rest with its static motor torque held and the push: no feedback, so no
    controller bandwidth limits the comparison as the spring modes get faster."""
    plant = safereflex.ElasticPlant(model, safereflex.ElasticPlant.substeps_for(model, dt))
    plant.set_static(Q0)
    tau = plant.tau_J.copy()
    rec = {"theta": [], "theta_dot": [], "tau_J": []}
    for k in range(int(round(seconds / dt))):
        for key, v in (("theta", plant.theta), ("theta_dot", plant.theta_dot), ("tau_J", plant.tau_J)):
            rec[key].append(v)
        plant.step(dt, tau, pulse(k * dt))
    return {key: np.array(v) for key, v in rec.items()}


def test_elastic_residual_approaches_the_rigid_one_as_joints_stiffen(tmp_path):
    diffs = []
    dt = 1e-3 / 3
    for scale in (1.0, 10.0, 100.0):
        model = stiffened_lwr3(tmp_path, scale)
        rec = open_loop(model, 0.6, dt)
        r_ej = safereflex.elastic_residual(model, rec["theta"], rec["tau_J"], dt=dt, theta_dot=rec["theta_dot"])
        # rigid reading of the same data: q = theta, qd = theta_dot, tau = tau_J (sampled)
        r_rigid = safereflex.momentum_residual(model, rec["theta"], rec["theta_dot"], rec["tau_J"], dt=dt, torque="sampled")
        # r_ej[k] is the residual at t_{k-1}
        diffs.append(np.abs(r_ej[2:] - r_rigid[1:-1]).max())
    peak = np.abs(PUSH).max()
    print("max |r_EJ - r_rigid| / peak for K x 1, 10, 100:", ", ".join(f"{d / peak:.2e}" for d in diffs))
    assert diffs[0] / diffs[1] > 5 and diffs[1] / diffs[2] > 5
    assert diffs[2] < 1e-3 * peak


def test_configuration_errors_name_the_field():
    model = safereflex.models.lwr3()
    cfg = safereflex.ElasticPipelineConfig.defaults(model, 3)
    with pytest.raises(ValueError, match=r"ElasticPipelineConfig\.strategy = 7: expected a safereflex\.Strategy "
                                         r"\(none = 0, hold = 1, floating = 2, reflex_torque = 3, admittance = 4\)"):
        cfg.strategy = 7  # refused when set (the C++ validate() names it too: tests/cpp)
    cfg = safereflex.ElasticPipelineConfig.defaults(model, 3)
    gains = cfg.gains
    gains.B_theta = 2 * model.B
    cfg.gains = gains
    with pytest.raises(ValueError, match="lwr3_joint_1"):
        safereflex.ElasticPipeline(model, cfg)
