"""A small reference simulation for observer tests (the full simulator is a later issue).

RK4 on the rigid arm M qdd + C qd + g = tau_ctrl + tau_ext(t) - tau_f(qd), with the control
torque held over each control period (a zero-order hold, as a controller applies it) or a
continuous function of time. Alongside the plant it integrates the *continuous* ideal
observers rdot = K_I (tau_ext - r) and sigmadot = k_D (qd^T tau_ext - sigma), so the tests can
compare the discrete observers with the continuous ones sampled.
"""

import numpy as np

import safereflex


def simulate(model, q0, duration, tau_ext, control=None, torque_fn=None, dt=1e-3, substeps=20,
             K_I=25.0, k_D=25.0, sample_times=None):
    """Simulate and sample.

    control(q, qd) -> tau: a controller evaluated at each sample and held until the next.
    torque_fn(t, q, qd) -> tau: alternatively a torque that is continuous in time.
    tau_ext(t, q, qd) -> external joint torque.
    sample_times: optional increasing array of sample instants (irregular logs); default k dt.
    Returns dict with t, q, qd, tau (held command, or torque_fn at the sample), r_ideal, sigma_ideal.
    """
    dyn = safereflex.Dynamics(model)
    n = model.dof
    K = np.broadcast_to(np.asarray(K_I, float), (n,))
    times = np.arange(0.0, duration + 1e-12, dt) if sample_times is None else np.asarray(sample_times)
    x = np.concatenate([q0, np.zeros(n), np.zeros(n), [0.0]])  # q, qd, r_ideal, sigma_ideal
    out = {k: [] for k in ("t", "q", "qd", "tau", "r_ideal", "sigma_ideal")}

    def deriv(t, x, tau_held):
        q, qd, r, s = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n]
        tau = tau_held if torque_fn is None else torque_fn(t, q, qd)
        te = tau_ext(t, q, qd)
        qdd = dyn.forward_dynamics(q, qd, tau + te - safereflex.friction_torque(model, qd))
        return np.concatenate([qd, qdd, K * (te - r), [k_D * (qd @ te - s)]])

    for k, t in enumerate(times):
        q, qd = x[:n], x[n:2 * n]
        tau = control(q, qd) if control is not None else torque_fn(t, q, qd)
        for key, val in (("t", t), ("q", q.copy()), ("qd", qd.copy()), ("tau", tau),
                         ("r_ideal", x[2 * n:3 * n].copy()), ("sigma_ideal", x[3 * n])):
            out[key].append(val)
        if k + 1 == len(times):
            break
        h = (times[k + 1] - t) / substeps
        for j in range(substeps):
            s = t + j * h
            k1 = deriv(s, x, tau)
            k2 = deriv(s + h / 2, x + h / 2 * k1, tau)
            k3 = deriv(s + h / 2, x + h / 2 * k2, tau)
            k4 = deriv(s + h, x + h * k3, tau)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return {k: np.array(v) for k, v in out.items()}


def pd_gravity(model, q_d, omega=50.0, zeta=0.7):
    """Joint PD around q_d with gravity compensation (16)-(17) without feedforward.

    Gains per joint from the diagonal of M(q_d): Kp = omega^2 M_ii, Kd = 2 zeta omega M_ii, so
    that the light wrist joints stay stable under a 1 ms zero-order hold.
    """
    dyn = safereflex.Dynamics(model)
    m = np.diag(dyn.mass_matrix(q_d))
    Kp, Kd = omega ** 2 * m, 2 * zeta * omega * m
    return lambda q, qd: dyn.gravity(q) + Kp * (q_d - q) - Kd * qd
