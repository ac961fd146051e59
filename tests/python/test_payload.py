"""RobotModel.with_payload (issue 16) against Pinocchio: the same payload added, in Pinocchio, to
the inertia of the joint that carries the tip link, through Pinocchio's own placement of that
link's frame; M, g and the inverse dynamics agree to 1e-9. And the errors, naming the value."""

import numpy as np
import pinocchio as pin
import pytest

import safereflex
from conftest import REAL_ROBOTS, load, random_states, rel_err, robot_source

MASS = 1.5                                    # [kg]
COM = np.array([0.02, -0.03, 0.08])           # tip link frame [m]
INERTIA = np.array([[0.006, 0.0008, -0.0005],  # about the COM [kg m^2]
                    [0.0008, 0.004, 0.0003],
                    [-0.0005, 0.0003, 0.003]])


def pinocchio_with_payload(name, mass, com, inertia):
    path, _, tip = robot_source(name)
    pm = pin.buildModelFromUrdf(str(path))
    frame = pm.frames[pm.getFrameId(tip)]
    joint = frame.parentJoint if hasattr(frame, "parentJoint") else frame.parent
    pm.inertias[joint] = pm.inertias[joint] + frame.placement.act(pin.Inertia(mass, com, inertia))
    return pm, pm.createData()


@pytest.mark.parametrize("name", list(REAL_ROBOTS))
def test_a_payload_gives_pinocchios_loaded_dynamics(name):
    model = load(name)
    loaded = safereflex.Dynamics(model.with_payload(MASS, COM, INERTIA))
    bare = safereflex.Dynamics(model)
    pm, pd = pinocchio_with_payload(name, MASS, COM, INERTIA)
    worst, changed = 0.0, 0.0
    for q, qd, qdd in random_states(model, 10, 4):
        M = pin.crba(pm, pd, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(pm, pd, q).copy()
        tau = pin.rnea(pm, pd, q, qd, qdd).copy()
        worst = max(worst, rel_err(loaded.mass_matrix(q), M), rel_err(loaded.gravity(q), g),
                    rel_err(loaded.inverse_dynamics(q, qd, qdd), tau))
        changed = max(changed, rel_err(bare.gravity(q), g))
    print(name, f"worst {worst:.1e}, the bare model off by {changed:.1e}")
    assert worst < 1e-9
    assert changed > 1e-3  # the payload is not negligible: the comparison could fail


def test_a_point_mass_is_a_payload_without_inertia_and_a_bad_one_is_named():
    model = load("panda")
    q = np.full(7, 0.3)
    point = safereflex.Dynamics(model.with_payload(MASS, COM))
    pm, pd = pinocchio_with_payload("panda", MASS, COM, np.zeros((3, 3)))
    assert rel_err(point.gravity(q), pin.computeGeneralizedGravity(pm, pd, q)) < 1e-9
    with pytest.raises(ValueError, match="mass must be finite and >= 0 kg, got -1"):
        model.with_payload(-1.0, COM)
    with pytest.raises(ValueError, match="triangle inequality"):
        model.with_payload(1.0, COM, np.diag([1.0, 0.1, 0.1]))
    with pytest.raises(ValueError, match="com"):
        model.with_payload(1.0, np.zeros(2))
    with pytest.raises(ValueError, match="inertia"):
        model.with_payload(1.0, COM, np.eye(2))
    with pytest.raises(ValueError, match="mass: expected a number, got str"):
        model.with_payload("1", COM)
    # the model it came from is unchanged (immutable)
    assert rel_err(safereflex.Dynamics(model).gravity(q), safereflex.Dynamics(load("panda")).gravity(q)) == 0.0


def still_log(name, poses, per_pose, torque_noise, seed, move=0.0):
    """A 1 kHz log of the arm with the payload holding `poses` random poses for per_pose samples
    each, moving (0.5 rad/s, 10 samples) between them; its torques from Pinocchio's loaded model
    plus noise. move: a speed [rad/s] given to every sample instead (no sample is still)."""
    model = load(name)
    pm, pd = pinocchio_with_payload(name, MASS, COM, INERTIA)
    rng = np.random.default_rng(seed)
    q, qd, tau = [], [], []
    for _ in range(poses):
        qk = model.q_min + (0.5 + 0.4 * rng.uniform(-1, 1, model.dof)) * (model.q_max - model.q_min)
        g = pin.computeGeneralizedGravity(pm, pd, qk).copy()
        for s in range(per_pose + 10):
            q.append(qk)
            qd.append(np.full(model.dof, move if s < per_pose else 0.5))
            tau.append(g + torque_noise * rng.normal(size=model.dof))
    return model, np.array(q), np.array(qd), np.array(tau)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_still_poses_give_pinocchios_payload(name):
    model, q, qd, tau = still_log(name, 6, 100, 0.0, 1)
    est = safereflex.estimate_payload(model, q, qd, tau, 1e-3)
    assert est["mass"] == pytest.approx(MASS, rel=1e-9)
    assert np.linalg.norm(est["com"] - COM) < 1e-9
    assert est["inertia"] is None and est["inertia_std"] is None
    assert est["poses"] == 6
    assert est["samples"] == 6 * 50  # the first 50 ms of each pose are left to settle


def test_noisy_still_poses_give_the_payload_to_2_percent_and_5_mm_within_their_spread():
    """Issue 16: the mass to 2 % and the centre of mass to 5 mm with realistic noise: 20 poses
    held for 150 ms, 0.05 N m of torque noise per joint and sample. The applied model then leaves
    the still torques at the noise."""
    model, q, qd, tau = still_log("panda", 20, 150, 0.05, 2)
    est = safereflex.estimate_payload(model, q, qd, tau, dt=1e-3)
    print({k: v for k, v in est.items()})
    assert est["poses"] == 20 and est["samples"] == 20 * 100
    assert abs(est["mass"] - MASS) < 0.02 * MASS
    assert np.linalg.norm(est["com"] - COM) < 5e-3
    assert abs(est["mass"] - MASS) < 4 * est["mass_std"]
    assert np.all(np.abs(est["com"] - COM) < 4 * est["com_std"])
    fitted = safereflex.Dynamics(model.with_payload(est["mass"], est["com"]))
    bare = safereflex.Dynamics(model)
    left = np.array([tau[k] - fitted.gravity(q[k]) for k in range(0, len(q), 160)])
    unloaded = np.array([tau[k] - bare.gravity(q[k]) for k in range(0, len(q), 160)])
    assert np.sqrt(np.mean(left ** 2)) < 0.1 * np.sqrt(np.mean(unloaded ** 2))


def test_a_log_without_still_poses_or_with_one_pose_is_refused_naming_why():
    model, q, qd, tau = still_log("panda", 3, 100, 0.0, 3, move=0.2)
    with pytest.raises(ValueError, match="no still pose.*still_speed"):
        safereflex.estimate_payload(model, q, qd, tau, dt=1e-3)
    # a pose shorter than settle is no pose
    model, q, qd, tau = still_log("panda", 6, 40, 0.0, 3)
    with pytest.raises(ValueError, match="no still pose"):
        safereflex.estimate_payload(model, q, qd, tau, dt=1e-3)
    assert safereflex.estimate_payload(model, q, qd, tau, dt=1e-3, settle=0.02)["poses"] == 6
    model, q, qd, tau = still_log("panda", 1, 100, 0.0, 3)
    with pytest.raises(ValueError, match="do not fix the mass and the centre of mass"):
        safereflex.estimate_payload(model, q, qd, tau, dt=1e-3)
    with pytest.raises(ValueError, match="torque"):
        safereflex.estimate_payload(model, q, qd, tau, dt=1e-3, torque="measured")
    with pytest.raises(ValueError, match="still_speed"):
        safereflex.estimate_payload(model, q, qd, tau, dt=1e-3, still_speed=0.0)
    with pytest.raises(ValueError, match="dt"):
        safereflex.estimate_payload(model, q, qd, tau)


def test_a_moving_arm_s_reversal_is_not_a_still_pose():
    """A joint reversing between two poses passes under still_speed for an instant, with its
    acceleration's torque in tau: settle keeps it out (with settle = 0 it would bias the mass)."""
    model, q, qd, tau = still_log("panda", 8, 100, 0.0, 4)
    k = 105  # in the motion between the first two poses
    qd2, tau2 = qd.copy(), tau.copy()
    qd2[k] = 0.0
    tau2[k] += 5.0
    a = safereflex.estimate_payload(model, q, qd, tau, dt=1e-3)
    b = safereflex.estimate_payload(model, q, qd2, tau2, dt=1e-3)
    assert a["mass"] == b["mass"] and a["poses"] == b["poses"] == 8
    c = safereflex.estimate_payload(model, q, qd2, tau2, dt=1e-3, settle=0.0)
    assert c["poses"] == 9 and abs(c["mass"] - MASS) > 1e-3


@pytest.mark.parametrize("name", list(REAL_ROBOTS))
def test_a_payload_switched_at_run_time_gives_pinocchios_loaded_dynamics(name):
    """Dynamics.set_payload (the workspace, C++ Dynamics::set_payload, for the pipelines' switch)
    against Pinocchio with the load; clear_payload gives the bare model back; a load no body is,
    refused with the one before kept."""
    model = load(name)
    dyn = safereflex.Dynamics(model)
    dyn.set_payload(MASS, COM, INERTIA)
    assert dyn.payload_mass == MASS
    pm, pd = pinocchio_with_payload(name, MASS, COM, INERTIA)
    worst = 0.0
    for q, qd, qdd in random_states(model, 6, 9):
        M = pin.crba(pm, pd, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        worst = max(worst, rel_err(dyn.mass_matrix(q), M), rel_err(dyn.gravity(q), pin.computeGeneralizedGravity(pm, pd, q)),
                    rel_err(dyn.inverse_dynamics(q, qd, qdd), pin.rnea(pm, pd, q, qd, qdd)))
    assert worst < 1e-9
    with pytest.raises(ValueError, match="no rigid body"):
        dyn.set_payload(1.0, COM, np.diag([1.0, 0.1, 0.1]))
    assert dyn.payload_mass == MASS
    dyn.clear_payload()
    q = np.full(model.dof, 0.3)
    assert np.array_equal(dyn.gravity(q), safereflex.Dynamics(model).gravity(q))


def test_the_pipelines_switch_a_payload_and_log_it():
    """RigidPipeline / ElasticPipeline.set_payload (C++ SafetyFrame::switch_payload): the load is
    reported back, logged as a "payload" event with its mass, a load no body is refused with the
    one before kept; in a simulated grasp during motion, told, nothing is raised, untold, the load
    is a false collision (tests/cpp/test_payload_switch.cpp checks the bit-for-bit equality)."""
    model = load("lwr3")
    for pipe in (safereflex.RigidPipeline(model, safereflex.RigidPipelineConfig.defaults(model)),
                 safereflex.ElasticPipeline(model, safereflex.ElasticPipelineConfig.defaults(model))):
        pipe.set_payload(MASS, COM, INERTIA)
        assert pipe.payload["mass"] == MASS and np.array_equal(pipe.payload["com"], COM)
        assert np.array_equal(pipe.payload["inertia"], INERTIA)
        with pytest.raises(ValueError, match="no rigid body"):
            pipe.set_payload(-1.0, COM)
        with pytest.raises(ValueError, match="com"):
            pipe.set_payload(1.0, [0.0, 0.1])
        assert pipe.payload["mass"] == MASS
        (event,) = pipe.events()
        assert event["cause"] == "payload" and event["payload_mass"] == MASS and event["tick"] == 0
        pipe.set_payload(0.0, np.zeros(3))  # put down
        assert pipe.payload["mass"] == 0.0 and pipe.events()[0]["payload_mass"] == 0.0

    cfg = safereflex.RigidSimulationConfig.defaults(model)
    cfg.cruise_speed, cfg.duration = np.radians(30.0), 2.0
    causes = {}
    for told in (True, False):
        cfg.payloads = [safereflex.PayloadSwitch(0.6, 4.0, [0.0, 0.0, 0.06], np.diag([0.01, 0.01, 0.006]), announced=told)]
        tr = safereflex.simulate_rigid(model, cfg)
        causes[told] = [e["cause"] for e in tr["events"]]
    assert causes[True] == ["payload"]
    assert "collision" in causes[False] and "payload" not in causes[False]
    cfg.payloads = [safereflex.PayloadSwitch(0.6, 1.0, COM), safereflex.PayloadSwitch(0.2, 0.0, COM)]
    with pytest.raises(ValueError, match=r"payloads\[1\]\.t"):
        safereflex.simulate_rigid(model, cfg)


def motion_log(name, seconds, q_noise=0.0, qd_noise=0.0, tau_noise=0.0, seed=5):
    """A 1 kHz log of the arm with the payload moving along sums of sines (amplitude 0.3 rad
    about the middle of each joint's range, periods 1.3 to 4 s): q, qd exact, tau from
    Pinocchio's RNEA of the loaded model at each sample ("sampled" torques), plus noise."""
    model = load(name)
    pm, pd = pinocchio_with_payload(name, MASS, COM, INERTIA)
    n = model.dof
    mid = 0.5 * (model.q_min + model.q_max)
    t = np.arange(0.0, seconds, 1e-3)[:, None]
    om = 2 * np.pi / np.linspace(1.3, 4.0, n)[None, :]
    q = mid + 0.3 * np.sin(om * t + np.arange(n))
    qd = 0.3 * om * np.cos(om * t + np.arange(n))
    qdd = -0.3 * om ** 2 * np.sin(om * t + np.arange(n))
    tau = np.array([pin.rnea(pm, pd, q[k], qd[k], qdd[k]) for k in range(len(t))])
    rng = np.random.default_rng(seed)
    return (model, q + q_noise * rng.normal(size=q.shape), qd + qd_noise * rng.normal(size=q.shape),
            tau + tau_noise * rng.normal(size=q.shape))


@pytest.mark.parametrize("name", ["panda", "lwr3"])
def test_a_moving_arm_gives_pinocchios_payload_with_its_inertia(name):
    """estimate_payload(method="motion"): the residual of the bare model over a motion of the
    loaded arm (torques from Pinocchio, an independent implementation) gives the load's mass,
    centre of mass and inertia; exact data to the residual's discretisation error."""
    model, q, qd, tau = motion_log(name, 6.0)
    est = safereflex.estimate_payload(model, q, qd, tau, dt=1e-3, method="motion")
    print(name, est["mass"], est["com"], np.abs(est["inertia"] - INERTIA).max() if est["inertia"] is not None else None)
    assert est["mass"] == pytest.approx(MASS, rel=1e-5)
    assert np.linalg.norm(est["com"] - COM) < 1e-5
    assert est["inertia"] is not None and np.abs(est["inertia"] - INERTIA).max() < 0.02 * np.abs(INERTIA).max()
    assert est["poses"] is None and est["samples"] == len(q) - 1


def test_a_moving_arm_with_sensor_noise_gives_the_payload_to_2_percent_and_5_mm():
    """Realistic noise: 1e-5 rad, 1e-3 rad/s (the MuJoCo tests'), 0.05 N m of torque noise."""
    model, q, qd, tau = motion_log("panda", 6.0, 1e-5, 1e-3, 0.05)
    est = safereflex.estimate_payload(model, q, qd, tau, dt=1e-3, method="motion")
    dm, dc = est["mass"] - MASS, est["com"] - COM
    print(f"noisy motion: mass error {100 * dm / MASS:.2f} % (std {est['mass_std']:.4f} kg), com error "
          f"{1e3 * np.linalg.norm(dc):.2f} mm, inertia {'estimated' if est['inertia'] is not None else 'not identified'}")
    assert abs(dm) < 0.02 * MASS and np.linalg.norm(dc) < 5e-3
    assert abs(dm) < 5 * est["mass_std"]
    with pytest.raises(ValueError, match="method"):
        safereflex.estimate_payload(model, q, qd, tau, dt=1e-3, method="moving")
