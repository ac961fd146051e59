"""Observers (13) and (11) against the continuous ideal low-pass, in closed loop.

The reference simulation (rigid_sim.py) integrates the arm with RK4 at dt/20 and, alongside,
the continuous ideal observers rdot = K_I (tau_ext - r), sigmadot = k_D (qd^T tau_ext - sigma).
The discrete observers see only the samples a controller would have.
"""

import numpy as np
import pytest

import safereflex
from rigid_sim import pd_gravity, simulate

DT = 1e-3


def bump(t0, width, amplitude):
    """A smooth raised-cosine pulse of external joint torque starting at t0."""
    amplitude = np.asarray(amplitude, float)

    def tau_ext(t, q, qd):
        s = (t - t0) / width
        return amplitude * (0.5 - 0.5 * np.cos(2 * np.pi * s)) if 0.0 <= s <= 1.0 else 0.0 * amplitude
    return tau_ext


def step(t0, amplitude):
    amplitude = np.asarray(amplitude, float)
    return lambda t, q, qd: amplitude if t >= t0 - 1e-12 else 0.0 * amplitude


def euler_residual(model, q, qd, tau, h, K_I):
    """The textbook forward-Euler form of (13), for comparison only."""
    dyn = safereflex.Dynamics(model)
    p0 = dyn.momentum(q[0], qd[0])
    integral = np.zeros(model.dof)
    r = np.zeros_like(q)
    for k in range(1, len(q)):
        b = tau[k - 1] + dyn.coriolis_transpose(q[k - 1], qd[k - 1]) - dyn.gravity(q[k - 1])
        integral += (b + r[k - 1]) * h
        r[k] = K_I * (dyn.momentum(q[k], qd[k]) - p0 - integral)
    return r


@pytest.fixture(scope="module")
def lwr3_bump_run():
    model = safereflex.models.lwr3()
    q0 = np.radians([60, 31, -78, 23, 158, -15, -15])
    # the arm moves (PD towards another posture) while a torque pulse hits joints 1-4
    control = pd_gravity(model, q0 + np.radians([0, 20, 0, 20, 0, 0, 0]))
    ext = bump(0.2, 0.15, [3.0, -12.0, 4.0, 8.0, 0.0, 0.0, 0.0])
    runs = {K: simulate(model, q0, 0.6, ext, control=control, K_I=K, k_D=K) for K in (25.0, 100.0)}
    return model, runs


@pytest.mark.parametrize("K_I, bound", [(25.0, 3e-3), (100.0, 6e-3)])
def test_residual_tracks_the_continuous_residual(lwr3_bump_run, K_I, bound):
    # A smooth pulse changes within each 1 ms sample interval, and no causal scheme can know
    # how: the discrete r low-passes its interval means, a lag of about dt/2 on the pulse's
    # flanks. (For a contact torque constant over each interval it is exact: next test.)
    model, runs = lwr3_bump_run
    s = runs[K_I]
    r = safereflex.momentum_residual(model, s["q"], s["qd"], s["tau"], dt=DT, K_I=K_I, torque="held")
    peak = np.abs(s["r_ideal"]).max()
    err = np.abs(r - s["r_ideal"]).max() / peak
    print(f"K_I={K_I}: max |r - r_ideal| = {err:.2e} of the peak {peak:.2f} N m")
    assert r[0] == pytest.approx(np.zeros(7))
    assert err < bound
    # isolation (15): the pulse hits joints 1-4 only; residuals 5-7 stay at the noise floor
    leak = np.abs(r[:, 4:]).max() / peak
    assert leak < 2e-3, leak


def test_textbook_euler_is_worse_by_orders(lwr3_bump_run):
    model, runs = lwr3_bump_run
    s = runs[100.0]
    ours = safereflex.momentum_residual(model, s["q"], s["qd"], s["tau"], dt=DT, K_I=100.0, torque="held")
    euler = euler_residual(model, s["q"], s["qd"], s["tau"], DT, 100.0)
    peak = np.abs(s["r_ideal"]).max()
    e_ours = np.abs(ours - s["r_ideal"]).max() / peak
    e_euler = np.abs(euler - s["r_ideal"]).max() / peak
    print(f"K_I=100: ours {e_ours:.2e}, Euler {e_euler:.2e} of the peak")
    assert e_euler > 0.02 and e_ours < e_euler / 20


def test_energy_signal_equals_the_continuous_signal_sampled(lwr3_bump_run):
    model, runs = lwr3_bump_run
    s = runs[25.0]
    sigma = safereflex.energy_signal(model, s["q"], s["qd"], s["tau"], dt=DT, k_D=25.0, torque="held")
    peak = np.abs(s["sigma_ideal"]).max()
    assert sigma[0] == 0.0 and peak > 0.1
    assert np.abs(sigma - s["sigma_ideal"]).max() / peak < 1e-3


def test_step_response_unit_dc_gain_and_time_constant():
    # planar 2R held by PD + gravity compensation; a torque step at a sample instant. The
    # residual equals the continuous one sampled up to the trapezoid on C^T qd - g.
    model = safereflex.models.planar_2r()
    q0 = np.array([0.4, -0.3])
    K_I = 25.0
    amp = np.array([2.0, -1.0])
    s = simulate(model, q0, 0.5, step(0.1, amp), control=pd_gravity(model, q0), K_I=K_I)
    r = safereflex.momentum_residual(model, s["q"], s["qd"], s["tau"], dt=DT, K_I=K_I, torque="held")
    k0 = int(round(0.1 / DT))
    k_tau = k0 + int(round(1 / K_I / DT))                       # one time constant later
    assert np.abs(r - s["r_ideal"]).max() / np.abs(amp).max() < 3e-4
    assert r[k_tau] / amp == pytest.approx(1 - np.exp(-1), rel=5e-4)
    assert r[-1] / amp == pytest.approx(1 - np.exp(-K_I * 0.4), rel=5e-4)  # unit DC gain
    assert np.abs(r[:k0]).max() < 1e-9


def test_stable_for_any_gain_step_product():
    # K_I dt = 50 (Euler would need < 2): still stable, and the DC value is right.
    model = safereflex.models.planar_2r()
    q0 = np.array([0.4, -0.3])
    amp = np.array([2.0, -1.0])
    s = simulate(model, q0, 0.3, step(0.1, amp), control=pd_gravity(model, q0), K_I=1.0)
    r = safereflex.momentum_residual(model, s["q"], s["qd"], s["tau"], dt=DT, K_I=50.0 / DT, torque="held")
    assert np.all(np.isfinite(r))
    assert r[-1] == pytest.approx(amp, rel=1e-6)


def test_measured_torque_and_irregular_time_stamps():
    # A continuous torque measured at irregular instants (0.7-2.5 ms apart), as real logs have.
    model = safereflex.models.planar_2r()
    q0 = np.array([0.2, 0.5])
    g_dyn = safereflex.Dynamics(model)
    torque_fn = lambda t, q, qd: g_dyn.gravity(q) + np.array([3.0 * np.sin(5 * t), -2.0 * np.cos(3 * t)]) - 5.0 * qd
    rng = np.random.default_rng(0)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.7e-3, 2.5e-3, 500))])
    s = simulate(model, q0, None, bump(0.3, 0.2, [4.0, 2.0]), torque_fn=torque_fn, sample_times=t, substeps=40)
    r = safereflex.momentum_residual(model, s["q"], s["qd"], s["tau"], t=s["t"], torque="sampled")
    peak = np.abs(s["r_ideal"]).max()
    err = np.abs(r - s["r_ideal"]).max() / peak
    print(f"sampled torque, irregular t: {err:.2e} of the peak")
    assert err < 1e-3


def test_energy_signal_blind_spots():
    model = safereflex.models.planar_2r()
    q0 = np.array([0.4, -0.3])
    ctrl = pd_gravity(model, q0, omega=150.0, zeta=1.0)  # stiff hold: the arm barely moves
    # 1. at rest: r sees the push, sigma sees (almost) nothing, since qd = 0
    s = simulate(model, q0, 0.4, step(0.1, [3.0, 1.5]), control=ctrl)
    r = safereflex.momentum_residual(model, s["q"], s["qd"], s["tau"], dt=DT, torque="held")
    sigma = safereflex.energy_signal(model, s["q"], s["qd"], s["tau"], dt=DT, torque="held")
    assert np.abs(r[-1]) == pytest.approx([3.0, 1.5], rel=1e-3)
    assert np.abs(sigma - s["sigma_ideal"]).max() < 1e-3
    assert np.abs(sigma).max() < 0.01  # W: useless for detection, while r reads 3 N m
    # 2. moving, with the contact force orthogonal to the velocity (zero power): same blindness
    ortho = lambda t, q, qd: 40.0 * np.array([-qd[1], qd[0]]) if t >= 0.1 else np.zeros(2)
    swing = lambda t, q, qd: g_hold(q) + np.array([4.0 * np.sin(6 * t), 3.0 * np.cos(4 * t)]) - 1.0 * qd
    g_hold = safereflex.Dynamics(model).gravity
    s = simulate(model, q0, 0.6, ortho, torque_fn=swing)
    r = safereflex.momentum_residual(model, s["q"], s["qd"], s["tau"], dt=DT, torque="sampled")
    sigma = safereflex.energy_signal(model, s["q"], s["qd"], s["tau"], dt=DT, torque="sampled")
    assert np.abs(r).max() > 1.0  # the residual sees the orthogonal force
    assert np.abs(sigma).max() < 1e-2 * np.abs(r).max() * np.abs(s["qd"]).max()


def test_no_false_alarm_in_noisy_free_motion():
    # lwr3 tracking a motion with sensor noise 1e-5 rad, 1e-3 rad/s: r stays far below 10% tau_max.
    model = safereflex.models.lwr3()
    q0 = np.radians([60, 31, -78, 23, 158, -15, -15])
    ctrl = pd_gravity(model, q0 + np.radians([10, 30, -10, 30, 20, 10, 10]))
    s = simulate(model, q0, 1.0, lambda t, q, qd: np.zeros(7), control=ctrl)
    rng = np.random.default_rng(1)
    q = s["q"] + rng.normal(0, 1e-5, s["q"].shape)
    qd = s["qd"] + rng.normal(0, 1e-3, s["qd"].shape)
    r = safereflex.momentum_residual(model, q, qd, s["tau"], dt=DT, K_I=25.0, torque="held")
    floor = np.abs(r).max(axis=0)
    print("noise floor per joint [N m]:", np.array2string(floor, precision=3))
    assert np.all(floor < 0.1 * model.tau_max), floor


def test_batch_input_errors():
    model = safereflex.models.planar_2r()
    z = np.zeros((5, 2))
    with pytest.raises(ValueError, match="give exactly one of dt"):
        safereflex.momentum_residual(model, z, z, z)
    with pytest.raises(ValueError, match=r"t: time stamps must increase strictly; t\[2\] = 0.001000 follows t\[1\] = 0.001000"):
        safereflex.momentum_residual(model, z, z, z, t=[0, 1e-3, 1e-3, 2e-3, 3e-3])
    with pytest.raises(ValueError, match=r"qd: expected shape \(5, 2\), got \(4, 2\)"):
        safereflex.momentum_residual(model, z, z[:4], z, dt=1e-3)
    with pytest.raises(ValueError, match='torque: expected "held" or "sampled", got "mean"'):
        safereflex.momentum_residual(model, z, z, z, dt=1e-3, torque="mean")
    with pytest.raises(ValueError, match=r"K_I: gains must be > 0 \[1/s\], got -1.000000 at index 0"):
        safereflex.momentum_residual(model, z, z, z, dt=1e-3, K_I=-1.0)
    with pytest.raises(ValueError, match="dt: expected a finite step > 0 s"):
        safereflex.energy_signal(model, z, z, z, dt=0.0)


def test_friction_in_the_model_is_accounted_for(tmp_path):
    # The plant has viscous + Coulomb friction; a residual built with the same friction model
    # reads only the contact, one built without it reads the friction as a false contact.
    plain = safereflex.models.planar_2r()
    text = (safereflex.models.MODEL_DIR / "planar_2r.drive.toml").read_text()
    text = text.replace("friction_viscous = 0.0", "friction_viscous = 2.0").replace("friction_coulomb = 0.0", "friction_coulomb = 1.5")
    assert text.count("friction_viscous = 2.0") == 2 and text.count("friction_coulomb = 1.5") == 2
    (tmp_path / "f.toml").write_text(text)
    rough = plain.with_drive_file(tmp_path / "f.toml")
    assert list(rough.friction_coulomb) == [1.5, 1.5]
    q0 = np.array([0.2, 0.5])
    hold = safereflex.Dynamics(rough).gravity
    swing = lambda t, q, qd: hold(q) + np.array([6.0 * np.sin(4 * t), 4.0 * np.cos(5 * t)])
    s = simulate(rough, q0, 0.8, bump(0.4, 0.2, [3.0, -2.0]), torque_fn=swing)
    with_f = safereflex.momentum_residual(rough, s["q"], s["qd"], s["tau"], dt=DT, torque="sampled")
    without_f = safereflex.momentum_residual(plain, s["q"], s["qd"], s["tau"], dt=DT, torque="sampled")
    peak = np.abs(s["r_ideal"]).max()
    # The error (0.4 % of the peak, seen) comes from the Coulomb switches, at start-up and at
    # each velocity reversal: tanh(qd / 0.01 rad/s) turns over within one sample, which the
    # trapezoid cannot follow; the low-pass then carries it off with time constant 1/K_I.
    assert np.abs(with_f - s["r_ideal"]).max() / peak < 6e-3
    assert np.abs(without_f - s["r_ideal"]).max() / peak > 0.3
