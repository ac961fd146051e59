"""MuJoCo as an independent plant for the momentum residual (tests/python/test_mujoco_residual.py).

MuJoCo reads the same URDF as safereflex: the model, M(q) / bias and the quintic reference are
safereflex.mujoco_plant's (the package's MuJoCo plant, docs/mujoco.md). The arm is tracked by a
PD + gravity controller evaluated every 1 ms and held over the period (qfrc_applied). MuJoCo
steps it with its RK4 integrator at a finer step (DT / substeps). Recorded:

- at the 1 ms samples: q, qd, and the torque command tau held over [t_k, t_k+1)
- on every fine step i: the external joint torque tau_K that MuJoCo applied, at the start of
  the step (tau_K_start) and at its end (tau_K_end, the left limit with the same command)

tau_K is either J_K^T F for a force F on a point of a link (safereflex.mujoco_plant's PointForce
and apply_point_forces, mj_applyFT at the start of each fine step, added to qfrc_applied, so it
is exactly constant over the fine step; the same code as run_pipeline's push=), or the
contact force qfrc_constraint of a compliant obstacle (no joint limits, so it is contact
only). ideal_residual() is the exact continuous low-pass K_I/(s + K_I) of tau_K, tau_K linear
over each fine step; for the force case start == end and it is exact.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

import safereflex
from safereflex.mujoco_plant import DT  # control and sample period [s]
from safereflex.mujoco_plant import PointForce, apply_point_forces  # noqa: F401 (PointForce: for the tests)


def pd_tracking(model, ref, omega=50.0, zeta=0.7):
    """(16)-(17): tau = g(q) + tau'_d + K_P (q_d - q) + K_D (qd_d - qd), tau'_d = M qdd_d + C qd_d.

    Gains per joint from the diagonal of M(q_d(0)): K_P = omega^2 M_ii, K_D = 2 zeta omega M_ii.
    """
    dyn = safereflex.Dynamics(model)
    mii = np.diag(dyn.mass_matrix(ref(0.0)[0]))
    Kp, Kd = omega**2 * mii, 2 * zeta * omega * mii

    def control(t, q, qd):
        qr, vr, ar = ref(t)
        feedforward = dyn.inverse_dynamics(qr, vr, ar) - dyn.gravity(qr)
        return dyn.gravity(q) + feedforward + Kp * (qr - q) + Kd * (vr - qd)
    return control


def raised_cosine(t0, width, peak):
    """A smooth force pulse (3,) [N]: peak * (1 - cos)/2 on [t0, t0 + width], zero elsewhere."""
    peak = np.asarray(peak, float)

    def force(t):
        s = (t - t0) / width
        return peak * (0.5 - 0.5 * np.cos(2 * np.pi * s)) if 0.0 <= s <= 1.0 else 0.0 * peak
    return force


@dataclass
class Run:
    t: np.ndarray  # (N,) sample instants k DT
    q: np.ndarray  # (N, n)
    qd: np.ndarray  # (N, n)
    tau: np.ndarray  # (N, n) command held over [t_k, t_k+1)
    tau_K_start: np.ndarray  # (N-1) S x n, external joint torque at the start of each fine step
    tau_K_end: np.ndarray  # same, at the end of the step (left limit)
    substeps: int
    max_contacts: int

    @property
    def h(self):
        return DT / self.substeps

    @property
    def peak(self):
        return float(max(np.abs(self.tau_K_start).max(), np.abs(self.tau_K_end).max()))


def simulate(m, control, q0, duration, substeps=10, force=None, force_hold=1):
    """Run MuJoCo (its integrator as set in m.opt, RK4 by default) at DT / substeps.

    control(t, q, qd) -> tau is evaluated at each 1 ms sample and held. force: a PointForce,
    or None for a contact run (tau_K = qfrc_constraint). J^T F is evaluated every force_hold
    fine steps and held in between (a convergence check doubles substeps and force_hold, so
    that both runs get the same input).
    """
    assert substeps % force_hold == 0
    m.opt.timestep = DT / substeps
    d = mujoco.MjData(m)
    n = m.nv
    d.qpos[:] = q0
    d.qvel[:] = 0.0
    N = int(round(duration / DT)) + 1
    q, qd, tau = np.zeros((N, n)), np.zeros((N, n)), np.zeros((N, n))
    start, end = np.zeros(((N - 1) * substeps, n)), np.zeros(((N - 1) * substeps, n))
    ext, i, max_contacts = np.zeros(n), 0, 0
    for k in range(N):
        q[k], qd[k] = d.qpos, d.qvel
        tau[k] = control(k * DT, q[k].copy(), qd[k].copy())
        if k + 1 == N:
            break
        for j in range(substeps):
            if force is not None:
                if j % force_hold == 0:
                    apply_point_forces(m, d, [force], k * DT + j * m.opt.timestep, out=ext)
                start[i] = end[i] = ext
                d.qfrc_applied[:] = tau[k] + ext
                mujoco.mj_step(m, d)
            else:
                d.qfrc_applied[:] = tau[k]
                if j == 0:  # the command just changed: the contact force responds to it
                    mujoco.mj_forward(m, d)
                    start[i] = d.qfrc_constraint
                else:
                    start[i] = end[i - 1]
                mujoco.mj_step(m, d)
                mujoco.mj_forward(m, d)  # the end state, same command: the left limit
                end[i] = d.qfrc_constraint
                max_contacts = max(max_contacts, d.ncon)
            i += 1
    return Run(np.arange(N) * DT, q, qd, tau, start, end, substeps, max_contacts)


def ideal_residual(run, K_I):
    """The continuous r with rdot = K_I (tau_K - r), r(0) = 0, on the fine grid ((N-1) S + 1, n).

    Exact for tau_K linear over each fine step from tau_K_start to tau_K_end:
    r+ = a r + (1 - a) tau_s + c (tau_e - tau_s), a = exp(-K h), c = 1 - (1 - a) / (K h).
    """
    K = np.broadcast_to(np.asarray(K_I, float), (run.tau_K_start.shape[1],))
    a = np.exp(-K * run.h)
    c = 1.0 - (1.0 - a) / (K * run.h)
    drive = (1.0 - a) * run.tau_K_start + c * (run.tau_K_end - run.tau_K_start)
    r = np.zeros((len(drive) + 1, len(K)))
    for i in range(len(drive)):
        r[i + 1] = a * r[i] + drive[i]
    return r


def sampled_ideal(run, K_I):
    """The best any 1 ms observer can do: exact low-pass of each interval's mean tau_K."""
    n = run.tau_K_start.shape[1]
    mean = (0.5 * (run.tau_K_start + run.tau_K_end)).reshape(-1, run.substeps, n).mean(axis=1)
    a = np.exp(-np.broadcast_to(np.asarray(K_I, float), (n,)) * DT)
    r = np.zeros((len(mean) + 1, n))
    for k in range(len(mean)):
        r[k + 1] = a * r[k] + (1.0 - a) * mean[k]
    return r


def crossing_time(t, signal, threshold):
    """First time max_j |signal_j| exceeds threshold, linearly interpolated between samples."""
    level = np.abs(signal).max(axis=1)
    k = int(np.argmax(level > threshold))
    assert level[k] > threshold, "never crosses"
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (threshold - level[k - 1]) / (level[k] - level[k - 1]) * (t[k] - t[k - 1]))


def figures(run, model, K_I, first_free_joint=None, threshold=0.1, torque="held"):
    """The measures of one run at one gain (all relative to the peak |tau_K| over joints and time).

    err: max |r - r_ideal|; err_sampled: max |r - sampled_ideal| (the residual's own error,
    without the within-sample variation of tau_K no 1 ms observer can see); delay_ms:
    detection time of max_j |r_j| > threshold * peak on the 1 ms samples minus the ideal
    low-pass's crossing time; leak: max |r_j| over joints j >= first_free_joint (0-based),
    which the contact cannot reach.
    """
    r = safereflex.momentum_residual(model, run.q, run.qd, run.tau, dt=DT, K_I=K_I, torque=torque)
    fine = ideal_residual(run, K_I)
    ideal = fine[:: run.substeps]
    peak = run.peak
    out = {
        "K_I": float(K_I),
        "peak": peak,
        "err": float(np.abs(r - ideal).max() / peak),
        "err_sampled": float(np.abs(r - sampled_ideal(run, K_I)).max() / peak),
    }
    t_fine = np.arange(len(fine)) * run.h
    t_ideal = crossing_time(t_fine, fine, threshold * peak)
    level = np.abs(r).max(axis=1)
    k = int(np.argmax(level > threshold * peak))
    assert level[k] > threshold * peak, "the residual never crosses the threshold"
    out["t_ideal"] = t_ideal
    out["t_detect"] = float(run.t[k])
    out["delay_ms"] = (run.t[k] - t_ideal) * 1e3
    if first_free_joint is not None:
        out["leak"] = float(np.abs(r[:, first_free_joint:]).max() / peak)
        out["leak_ideal"] = float(np.abs(ideal[:, first_free_joint:]).max() / peak)
        out["tau_K_free"] = float(max(np.abs(run.tau_K_start[:, first_free_joint:]).max(),
                                      np.abs(run.tau_K_end[:, first_free_joint:]).max()))
    return out
