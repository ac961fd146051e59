"""The collision detector bound to Python (detection/collision_detector.hpp) and the friction law
(dynamics/friction.hpp).

- safereflex.detect over a log is the per-sample CollisionDetector run sample by sample (same
  flags, thresholds, isolation, episodes), with irregular sample times and dynamic thresholds.
- On a simulated collision (the lwr3 log of test_replay, a force on link 4), detect() fed what
  the RigidPipeline's detector was fed gives the pipeline's own collision flag, joint, isolated
  link and peak at every tick, with dynamic thresholds on.
- Behaviour: sample 0 is judged; the margin is the largest raise of a joint's threshold that still
  trips the detector (checked by running it just below and just above); per-sample thresholds;
  the dynamic threshold asks for its inputs; bad shapes, NaN and time stamps are ValueErrors.
- friction_torque against the viscous + Coulomb-tanh law evaluated here in numpy.
"""

import numpy as np
import pytest

import safereflex
from conftest import REAL_ROBOTS, ROBOTS
from test_replay import DT, rigid_log


def config(r_low, min_samples=1, release_fraction=0.5, **dynamic):
    c = safereflex.DetectionConfig()
    c.r_low, c.min_samples, c.release_fraction = np.asarray(r_low, float), min_samples, release_fraction
    for k, v in dynamic.items():
        setattr(c, k, v)
    return c


def random_log(seed=3, N=400, n=4):
    """A residual with bursts over threshold, irregular stamps, and the dynamic-threshold inputs."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, N))
    r = rng.normal(0.0, 0.4, (N, n))
    for i, k0 in enumerate(rng.integers(0, N - 20, 2 * n)):  # two bursts per joint, 1 to 14 samples
        r[k0:k0 + rng.integers(1, 15), i % n] += rng.choice([-3.0, 3.0])
    qd, qdd_d, tau = rng.normal(0, 1, (N, n)), rng.normal(0, 3, (N, n)), rng.normal(0, 10, (N, n))
    return t, r, qd, qdd_d, tau


def test_batch_detect_is_the_per_sample_detector():
    t, r, qd, qdd_d, tau = random_log()
    K_I = np.array([20.0, 25.0, 30.0, 40.0])
    cfg = config([1.0, 1.5, 1.0, 0.8], min_samples=2, release_fraction=0.6, model_uncertainty=0.02,
                 k_qd=np.full(4, 0.1), k_qdd=np.full(4, 0.02))
    det = safereflex.detect(t, r, cfg, K_I, qd=qd, qdd_d=qdd_d, tau=tau)
    one = safereflex.CollisionDetector(cfg, K_I)
    rows, th = [one.start(r[0])], [one.threshold]
    for k in range(1, len(t)):
        rows.append(one.update(t[k] - t[k - 1], r[k], qd[k], qdd_d[k], tau[k]))
        th.append(one.threshold)
    for key in ("over", "collision", "rising", "joint", "isolated_link", "peak"):
        assert np.array_equal(det[key], [getattr(d, key) for d in rows]), key
    assert np.array_equal(det["threshold"], th)
    assert (det["threshold"][1:] > cfg.r_low).all()  # the dynamic part is on
    # the episodes, rebuilt from the per-sample flags
    up = np.asarray(det["collision"])
    starts = np.flatnonzero(up & ~np.r_[False, up[:-1]])
    assert len(starts) >= 3 and [e["start"] for e in det["episodes"]] == starts.tolist()
    for e in det["episodes"]:
        s = e["start"]
        end = e["end"] if e["end"] is not None else len(t)
        assert up[s:end].all() and (e["end"] is None or not up[e["end"]])
        seg = np.abs(r[s:end])
        k, j = np.unravel_index(np.argmax(seg), seg.shape)
        assert (e["peak"], e["peak_joint"], e["t_peak"]) == (seg[k, j], j, t[s + k])
        assert e["isolated_link"] == rows[end - 1].isolated_link and e["joint"] == rows[s].joint
        assert e["t_start"] == t[s] and (e["t_end"] is None or e["t_end"] == t[e["end"]])


def pipeline_run(model, min_samples):
    """The rigid lwr3 log with a force on link 4 fed to the RigidPipeline with dynamic thresholds;
    the inputs its detector saw and its outputs."""
    log = rigid_log(model, body=3)
    N = len(log["t"])
    w, amp = 2 * np.pi * 0.5, np.where(np.isin(np.arange(7), [1, 3]), 0.3, 0.0)
    qdd_d = -amp * w * w * np.sin(w * log["t"])[:, None]
    cfg = safereflex.RigidPipelineConfig.defaults(model)
    cfg.dt = DT
    d = cfg.detection
    d.min_samples, d.model_uncertainty, d.k_qd, d.k_qdd = min_samples, 0.05, np.full(7, 0.5), np.full(7, 0.05)
    cfg.detection = d
    pipe = safereflex.RigidPipeline(model, cfg)
    tau = np.array([log["tau"][max(k - 1, 0)] for k in range(N)])  # what acted over the last period
    outs = [pipe.tick(log["q"][k], log["qd"][k], tau[k], qdd_d=qdd_d[k]) for k in range(N)]
    return log, cfg, qdd_d, tau, outs


@pytest.mark.parametrize("min_samples", [1, 3])
def test_detect_gives_the_rigid_pipelines_own_verdicts(min_samples):
    model = safereflex.models.lwr3()
    log, cfg, qdd_d, tau, outs = pipeline_run(model, min_samples)
    r = np.array([o.r for o in outs])
    det = safereflex.detect(log["t"], r, cfg.detection, cfg.K_I, qd=log["qd"], qdd_d=qdd_d, tau=tau)
    pipe = {k: np.array([getattr(o, k) for o in outs]) for k in ("collision", "joint", "isolated_link", "peak", "threshold")}
    assert pipe["collision"].any() and (pipe["threshold"][1:] > cfg.detection.r_low).all()
    assert np.allclose(det["threshold"], pipe["threshold"], rtol=1e-12, atol=0)  # h = t_k - t_k-1 vs dt
    for key in ("collision", "joint", "isolated_link"):
        assert np.array_equal(det[key], pipe[key]), key
    assert np.array_equal(det["peak"], pipe["peak"])
    (episode,) = det["episodes"]
    assert episode["isolated_link"] == outs[-1].isolated_link == 3  # (15): the force is on link 4
    assert log["t"][episode["start"]] > 0.5  # after the contact's onset


def test_sample_zero_is_judged_and_counts_towards_min_samples():
    t, r = np.arange(6) * 1e-3, np.zeros((6, 2))
    r[:2, 1] = 2.0  # over from the first sample
    assert [e["start"] for e in safereflex.detect(t, r, config([1.0, 1.0]))["episodes"]] == [0]
    det = safereflex.detect(t, r, config([1.0, 1.0], min_samples=2))
    assert det["over"][:2].all() and [(e["start"], e["end"]) for e in det["episodes"]] == [(1, 2)]


def test_release_at_the_release_fraction_and_isolation_is_the_highest_joint_over():
    t, r = np.arange(8) * 1e-3, np.zeros((8, 3))
    r[1:6, 0] = 3.0
    r[2, 2] = 1.5      # joint 3 over once: the episode's link is 3 (0-based 2), not the worst joint 1
    r[6, 0] = 0.59     # above 0.5 of the threshold, not over: still up at 0.5, released at 0.6
    det = safereflex.detect(t, r, config([1.0, 1.0, 1.0]))
    (e,) = det["episodes"]
    assert (e["start"], e["end"], e["joint"], e["isolated_link"]) == (1, 7, 0, 2)
    assert det["isolated_link"].tolist() == [-1, 0, 2, 2, 2, 2, 2, -1]
    (e,) = safereflex.detect(t, r, config([1.0, 1.0, 1.0], release_fraction=0.6))["episodes"]
    assert e["end"] == 6


@pytest.mark.parametrize("m", [1, 3])
def test_the_margin_is_how_far_a_joints_threshold_may_rise(m):
    """margin[k, j] > c iff joint j alone, its threshold raised by c, is over m samples in a row
    ending at k: run the detector on joint j alone just below and just above max margin."""
    t, r, *_ = random_log(seed=5, n=3)
    r_low = np.array([1.0, 1.2, 0.9])
    margin = safereflex.detect(t, r, config(r_low, min_samples=m))["margin"]
    assert np.isneginf(margin[:m - 1]).all() and np.isfinite(margin[m - 1:]).all()
    for j in range(3):
        alone = np.zeros_like(r)
        alone[:, j] = r[:, j]
        c = margin[:, j].max()
        assert c > 0  # the log has bursts on every joint
        for raise_by, rises in ((c - 1e-9, True), (c + 1e-9, False)):
            th = r_low.copy()
            th[j] += raise_by
            assert bool(safereflex.detect(t, alone, config(th, min_samples=m))["episodes"]) == rises, (j, raise_by)


def test_per_sample_thresholds_replace_r_low():
    t, r = np.arange(5) * 1e-3, np.full((5, 1), 2.0)
    r_low = np.array([[1.0], [3.0], [3.0], [1.5], [1.5]])
    det = safereflex.detect(t, r, config([1.0]), r_low=r_low)
    assert det["over"].tolist() == [True, False, False, True, True]
    assert np.array_equal(det["threshold"], r_low)


def test_bad_arguments_are_value_errors_that_name_them():
    t, r = np.arange(5) * 1e-3, np.zeros((5, 2))
    with pytest.raises(ValueError, match=r"r: expected shape \(N, 2\), got \(5, 3\)"):
        safereflex.detect(t, np.zeros((5, 3)), config([1.0, 1.0]))
    with pytest.raises(ValueError, match="t has 4 samples, r has 5"):
        safereflex.detect(t[:4], r, config([1.0, 1.0]))
    bad = r.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="r: non-finite value nan at flat index 5"):
        safereflex.detect(t, bad, config([1.0, 1.0]))
    with pytest.raises(ValueError, match=r"t: time stamps must increase strictly; t\[2\]"):
        safereflex.detect(np.array([0.0, 1.0, 1.0, 2.0, 3.0]), r, config([1.0, 1.0]))
    with pytest.raises(ValueError, match=r"tau: the dynamic threshold \(model_uncertainty > 0\) needs it"):
        safereflex.detect(t, r, config([1.0, 1.0], model_uncertainty=0.1))
    with pytest.raises(ValueError, match=r"qd: the dynamic threshold \(k_qd > 0\) needs it"):
        safereflex.detect(t, r, config([1.0, 1.0], k_qd=np.ones(2)))
    with pytest.raises(ValueError, match=r"qd: expected shape \(5, 2\), got \(4, 2\)"):
        safereflex.detect(t, r, config([1.0, 1.0], k_qd=np.ones(2)), qd=np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"r_low\[3, 0\] = 0.0+: expected > 0"):
        safereflex.detect(t, r, config([1.0, 1.0]), r_low=np.where(np.arange(5)[:, None] == 3, 0.0, 1.0) * np.ones((5, 2)))
    with pytest.raises(ValueError, match=r"min_samples = 0: expected >= 1"):
        safereflex.detect(t, r, config([1.0, 1.0], min_samples=0))
    with pytest.raises(ValueError, match="K_I: gains must be > 0"):
        safereflex.detect(t, r, config([1.0, 1.0]), K_I=[25.0, 0.0])
    det = safereflex.CollisionDetector(config([1.0, 1.0]))
    with pytest.raises(ValueError, match="h must be a finite step > 0"):
        det.update(0.0, np.zeros(2))
    with pytest.raises(ValueError, match=r"r: expected shape \(2,\), got \(3,\)"):
        det.update(1e-3, np.zeros(3))


def test_friction_torque_is_the_viscous_coulomb_tanh_law():
    path, base, tip = REAL_ROBOTS["panda"]
    model = safereflex.RobotModel.from_urdf(path, base_link=base, tip_link=tip).with_drive_file(
        ROBOTS / "panda_friction.drive.toml")
    rng = np.random.default_rng(1)
    qd = rng.normal(0.0, 0.05, (50, 7))  # around the tanh's velocity scale
    v, c, s = model.friction_viscous, model.friction_coulomb, model.friction_velocity_scale
    assert v.any() and c.any()
    expected = v * qd + c * np.tanh(qd / s)
    assert np.allclose(safereflex.friction_torque(model, qd), expected, rtol=1e-14, atol=1e-15)
    assert np.allclose(safereflex.friction_torque(model, qd[3]), expected[3], rtol=1e-14, atol=1e-15)
    explicit = safereflex.friction_torque(qd, viscous=2 * v, coulomb=0 * c, velocity_scale=s)
    assert np.allclose(explicit, 2 * v * qd, rtol=1e-14, atol=0)
    # it opposes the motion: qd tau_f >= 0 joint by joint
    assert (qd * safereflex.friction_torque(model, qd) >= 0).all()
    with pytest.raises(ValueError, match=r"velocity_scale\[2\] = 0.0+: expected > 0"):
        safereflex.friction_torque(qd, viscous=v, coulomb=c, velocity_scale=np.where(np.arange(7) == 2, 0.0, s))
    with pytest.raises(ValueError, match=r"qd: expected shape \(N, 7\), got \(50, 6\)"):
        safereflex.friction_torque(model, qd[:, :6])
