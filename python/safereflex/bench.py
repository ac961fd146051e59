"""Benchmarks from Python: the per-call cost of the bindings and the throughput of the
batch momentum residual against a NumPy + Pinocchio implementation of the same observer.

    safereflex bench [--python] [--samples N] [--repeats R] [--peer-repeats R] [--min-time S]
                     [--clock cpu|wall] [--core N] [--panda URDF] [--json PATH]

--python (the default; the C++ benchmarks are benches/run.sh) measures, in one process:

 1. Per-call time of binding calls from Python: RobotModel.dof (a property read, the floor of
    any call), Dynamics.gravity and Dynamics.observer_terms on planar_2r (2 DoF) and lwr3
    (7 DoF), RigidPipeline.tick on lwr3 (holding still, NORMAL), momentum_residual on a 1-sample
    log. Where Python can see a C++ time, the overhead is printed: the C++ reference is the
    marginal cost of one sample inside a batch, (t(N samples) - t(1 sample)) / (N - 1), of
    momentum_residual on the same model. observer_terms' overhead is then a lower bound (a batch
    sample also runs the residual update); the 1-sample call's is its fixed cost.
 2. Batch residual throughput: momentum_residual(model, q, qd, tau, dt=1e-3, K_I=25, torque="held") on N
    samples (default 10^5) of planar_2r, lwr3 and the Panda (tests/data/robots/panda.urdf,
    panda_link0 -> panda_link8), in samples/s, against pinocchio_momentum_residual() below: the
    same discrete observer with M by pin.crba, C^T qd by pin.computeCoriolisMatrix(...).T @ qd,
    g by pin.computeGeneralizedGravity (Pinocchio's Python bindings, one call each per sample),
    everything else vectorised in NumPy. The Pinocchio model comes from the same URDF with
    safereflex's gravity; before any timing, M and g of both libraries are compared on 16 states
    and the two residuals on the whole log: a relative difference above 1e-6 (residual) or 1e-9
    (M, g) stops the run with exit code 1. The ratio is Pinocchio's time per sample over ours.
    Without Pinocchio (pip install pin) the peer is skipped with a message.

The log is a smooth motion (a sinusoid per joint inside its limits) whose torque is the rigid
inverse dynamics at mid-period (so a held command is consistent to O(dt^2)) minus a constant
external torque tau_K from t = 0; the residual must then be tau_K (1 - e^{-K_I t}), and the
largest deviation relative to |tau_K| is reported as "r vs tau_K" (a check that the residual
timed is a real one).

Timing: timeit's loop (garbage collector off) on the process's CPU time (--clock cpu, the
default, as the C++ tables: the intervals in which another process had the core are not
counted; --clock wall for elapsed time), the number of calls per repeat chosen so that one
repeat lasts >= --min-time, the best (minimum) of --repeats repeats: noise only adds time.
The throughput target (batch residual >= 10^6 samples/s for 7 DoF from Python) is shown as met
or MISSED with the figure; a missed target is a result, not an error (exit code 0). --json PATH
writes every number (the fields: benches/README.md, section "From Python").
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
import timeit
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _core, models, outputs, text
from .progress import Progress

TARGET_SAMPLES_PER_S = 1e6  # the target: batch residual >= 10^6 samples/s for 7 DoF from Python
TARGET_DOF = 7
DT = 1e-3  # [s] the loop period of the paper
K_I = _core.defaults.RESIDUAL_GAIN  # [1/s] residual gain
RESIDUAL_TOL = 1e-6  # max relative difference of the two residuals
MODEL_TOL = 1e-9  # max relative difference of M and g between the two libraries
SCHEMA = "safereflex-bench-python-1"
CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}  # --clock

BUILTINS = ("planar_2r", "lwr3")  # built-in models benchmarked, then the Panda (found by _panda_urdf)
PANDA_LINKS = ("panda_link0", "panda_link8")


class AgreementError(RuntimeError):
    """The two implementations disagree: the benchmark would compare different computations."""


def add_arguments(parser):
    parser.add_argument("--python", action="store_true",
                        help="per-call overhead of the bindings and batch residual throughput against "
                             "NumPy + Pinocchio (the default)")
    parser.add_argument("--samples", type=int, default=100_000,
                        help="samples of the batch residual log (default: 100000)")
    parser.add_argument("--repeats", type=int, default=5,
                        help="repeats of each safereflex timing; the best is kept (default: 5)")
    parser.add_argument("--peer-repeats", type=int, default=3,
                        help="repeats of the NumPy + Pinocchio timing (default: 3)")
    parser.add_argument("--min-time", type=float, default=0.1,
                        help="seconds one repeat lasts at least (default: 0.1)")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="cpu",
                        help="cpu: the process's CPU time (default; what another process takes from the core "
                             "is not counted), wall: elapsed time")
    parser.add_argument("--core", type=int, default=None,
                        help="pin the process to this core (default: no pinning)")
    parser.add_argument("--panda", default=None,
                        help="the Panda URDF (default: tests/data/robots/panda.urdf of the current "
                             "directory or of the source tree; the Panda is skipped when not found)")
    parser.add_argument("--json", default=None, metavar="PATH", help="write the numbers to this JSON file")


def _check_args(args):
    if args.samples < 10:
        raise ValueError(f"--samples: expected an integer >= 10, got {args.samples}")
    for name in ("repeats", "peer_repeats"):
        value = getattr(args, name)
        if value < 1:
            raise ValueError(f"--{name.replace('_', '-')}: expected an integer >= 1, got {value}")
    if not (args.min_time > 0.0 and math.isfinite(args.min_time)):
        raise ValueError(f"--min-time: expected a finite number of seconds > 0, got {args.min_time}")
    if args.core is not None:
        if not hasattr(os, "sched_setaffinity"):
            raise ValueError(f"--core: pinning to a core is not available on {platform.system()}")
        allowed = sorted(os.sched_getaffinity(0))
        if args.core not in allowed:
            raise ValueError(f"--core: expected one of the cores this process may use {allowed}, got {args.core}")
    if args.panda is not None and not Path(args.panda).is_file():
        raise FileNotFoundError(f"--panda: {args.panda}: URDF file not found")
    if args.json:
        outputs.check_file_target(args.json, "--json")  # before the minutes of timing


def run(args) -> int:
    _check_args(args)
    if args.core is not None:
        os.sched_setaffinity(0, {args.core})
    timing = Timing(repeats=args.repeats, min_time=args.min_time, clock=args.clock)
    result = bench_python(samples=args.samples, timing=timing, peer_repeats=args.peer_repeats, panda=args.panda)
    result["machine"]["core_pinned"] = args.core
    print_report(result)
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        outputs.write_json(path, result)
        print(f"\nnumbers written to {path}")
    failed = [row for row in result["batch"] if row["agreement"] and not row["agreement"]["ok"]]
    if failed:
        for row in failed:
            print(f"safereflex bench: FAILED: {row['model']}: {row['agreement']['message']}", file=sys.stderr)
        return 1
    return 0


# ---- the peer: the same observer in NumPy + Pinocchio -------------------------------------------

def pinocchio_model(model, urdf):
    """(pin.Model, pin.Data) from the URDF of `model`, with its gravity; the joints must be the
    chain's (the URDFs benchmarked here have no joints off the chain)."""
    import pinocchio as pin

    pm = pin.buildModelFromUrdf(str(urdf))
    names = list(pm.names)[1:]
    if (pm.nq, pm.nv) != (model.dof, model.dof) or names != list(model.joint_names):
        raise AgreementError(f"{urdf}: Pinocchio reads joints {names} (nq {pm.nq}, nv {pm.nv}), safereflex's "
                             f"chain has {list(model.joint_names)}: not the same model")
    pm.gravity = pin.Motion(np.asarray(model.gravity, dtype=float), np.zeros(3))
    return pm, pm.createData()


def pinocchio_terms(pm, pd, q, qd, chunk=8192):
    """p = M qd, C^T qd and g for each row of q, qd (N, n), one Pinocchio call of each per sample.
    M and C are stored by chunks and multiplied in one einsum (faster than a product per sample)."""
    import pinocchio as pin

    crba, coriolis, gravity = pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity
    N, n = q.shape
    p, ct, g = np.empty((N, n)), np.empty((N, n)), np.empty((N, n))
    Ms, Cs = np.empty((min(chunk, N), n, n)), np.empty((min(chunk, N), n, n))
    for start in range(0, N, chunk):
        stop = min(start + chunk, N)
        for i, k in enumerate(range(start, stop)):
            qk, vk = q[k], qd[k]
            Ms[i] = crba(pm, pd, qk)  # the full symmetric M in Pinocchio 4 (_agree checks it)
            Cs[i] = coriolis(pm, pd, qk, vk)
            g[k] = gravity(pm, pd, qk)
        m = stop - start
        p[start:stop] = np.einsum("kij,kj->ki", Ms[:m], qd[start:stop])
        ct[start:stop] = np.einsum("kji,kj->ki", Cs[:m], qd[start:stop])
    return p, ct, g


def first_order_scan(u, a):
    """y_k = a * y_{k-1} + u_k with y_{-1} = 0, per column; u (M, n), 0 < a < 1 (n,).

    Vectorised by blocks of L samples: inside a block y = a^j cumsum(a^-i u_i) plus the carry of
    the previous block times a^(j+1); L keeps a^-L <= e^2, so the cumulative sum loses at most
    one digit. Only the carries (M / L of them) are a Python loop."""
    u = np.asarray(u, dtype=float)
    M, n = u.shape
    if M == 0:
        return u.copy()
    a = np.asarray(a, dtype=float)
    L = int(max(1, min(M, 2.0 / max(float(np.max(-np.log(a))), 1e-12))))
    B = -(-M // L)
    U = np.zeros((B * L, n))
    U[:M] = u
    U = U.reshape(B, L, n)
    j = np.arange(L)[:, None]
    S = np.cumsum(U * a ** (-j), axis=1) * a ** j  # zero-state response of each block
    aL = a ** L
    carry = np.empty((B, n))
    prev = np.zeros(n)
    for b in range(B):
        prev = S[b, -1] + aL * prev
        carry[b] = prev
    S[1:] += a ** (j + 1) * carry[:-1, None, :]
    return S.reshape(B * L, n)[:M]


def pinocchio_momentum_residual(pm, pd, q, qd, tau, *, dt, K_I=K_I, torque="held", friction=None):
    """The momentum residual (13) of safereflex.momentum_residual, in NumPy + Pinocchio.

    Same discretisation (observers/momentum_residual.cpp): with b = C^T qd - g - tau_f,
        dz_k = p_k - p_{k-1} - dt/2 (b_{k-1} + b_k) - dt tau_{k-1}          (torque="held")
                                                  - dt/2 (tau_{k-1} + tau_k)   (torque="sampled")
        r_k  = r_{k-1} + (1 - e^{-K_I dt}) (dz_k / dt - r_{k-1}),   r_0 = 0,
    the exact step of r' = K_I (dz/dt - r) for a piecewise-constant tau_K. friction: None or
    (viscous, coulomb, velocity_scale[, offset]), tau_f = viscous qd + coulomb tanh(qd / scale)
    (+ offset) by the library's law (safereflex.friction_torque); the rest of the peer is
    independent of it.
    q, qd, tau: (N, n); returns r (N, n) [N m]."""
    q, qd, tau = (np.ascontiguousarray(x, dtype=float) for x in (q, qd, tau))
    if torque not in ("held", "sampled"):
        raise ValueError(f'torque: expected "held" or "sampled", got "{torque}"')
    p, ct, g = pinocchio_terms(pm, pd, q, qd)
    b = ct - g
    if friction is not None:
        viscous, coulomb, scale = (np.asarray(x, dtype=float) for x in friction[:3])
        if viscous.any() or coulomb.any():
            b -= _core.friction_torque(qd, viscous=viscous, coulomb=coulomb, velocity_scale=scale)
        if len(friction) > 3:
            b -= np.asarray(friction[3], dtype=float)
    h = float(dt)
    dz = p[1:] - p[:-1] - 0.5 * h * (b[:-1] + b[1:])
    dz -= h * tau[:-1] if torque == "held" else 0.5 * h * (tau[:-1] + tau[1:])
    K = np.broadcast_to(np.asarray(K_I, dtype=float), (q.shape[1],))
    c = -np.expm1(-K * h)  # 1 - e^{-K h}
    r = np.zeros_like(q)
    r[1:] = first_order_scan(c * dz / h, 1.0 - c)
    return r


# ---- the log ------------------------------------------------------------------------------------

def residual_log(model, samples, dt=DT, seed=6):
    """A smooth motion of `model`: q, qd, tau (samples, n) and the external torque tau_K (n,).

    q_j = c_j + A_j sin(w_j t + phi_j) inside the joint limits; tau[k] is the inverse dynamics (plus
    the model's friction) at t_k + dt/2 minus tau_K, i.e. the command held over [t_k, t_k+1)."""
    n = model.dof
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(model.q_min, -np.pi), np.minimum(model.q_max, np.pi)
    centre, amp = 0.5 * (lo + hi), np.minimum(0.3 * (hi - lo), 0.5)
    w = 2 * np.pi * rng.uniform(0.2, 0.5, n)
    phi = rng.uniform(0, 2 * np.pi, n)

    def state(t):
        s, c = np.sin(np.outer(t, w) + phi), np.cos(np.outer(t, w) + phi)
        return centre + amp * s, amp * w * c, -amp * w * w * s

    t = np.arange(samples) * dt
    q, qd, _ = state(t)
    qm, qdm, qddm = state(t + 0.5 * dt)
    dyn = _core.Dynamics(model)
    tau = np.array([dyn.inverse_dynamics(a, b, c) for a, b, c in zip(qm, qdm, qddm)])
    tau += _core.friction_torque(model, qdm)
    tau_K = np.array([(-1.0) ** j * (1.0 + j / n) for j in range(n)])  # [N m]
    return q, qd, tau - tau_K, tau_K


# ---- timing -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Timing:
    """How every figure is timed: best of `repeats`, each lasting >= `min_time` s on `clock`:
    "cpu", the process's CPU time (as the C++ tables: time the core spent on another tenant's
    process is not counted), or "wall"."""

    repeats: int = 5
    min_time: float = 0.1
    clock: str = "cpu"

    def best(self, stmt, namespace, number=None, repeats=None):
        return best_time(stmt, namespace, repeats or self.repeats, self.min_time, number, CLOCKS[self.clock])


def best_time(stmt, namespace, repeats, min_time, number=None, clock=time.perf_counter):
    """Best seconds per execution of `stmt` (a statement in `namespace`): timeit's loop, GC off,
    `number` executions per repeat (default: as many as make a repeat last >= min_time)."""
    timer = timeit.Timer(stmt, timer=clock, globals=namespace)
    if number is None:
        number, first = 1, timer.timeit(1)
        while first < min_time:
            number = max(number * 2, int(number * 1.2 * min_time / max(first, 1e-9)))
            first = timer.timeit(number)
    else:
        first = timer.timeit(number)
    return min([first] + [timer.timeit(number) for _ in range(repeats - 1)]) / number


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(float(np.max(np.abs(b))), 1e-12))


def _panda_urdf(panda):
    if panda is not None:
        return Path(panda)
    for root in (Path.cwd(), Path(__file__).resolve().parents[2]):
        candidate = root / "tests" / "data" / "robots" / "panda.urdf"
        if candidate.is_file():
            return candidate
    return None


def _robots(panda):
    """[(label, model, urdf)] and the reason the Panda is left out (or None)."""
    robots = [(name, models.builtin(name), models.MODEL_DIR / f"{name}.urdf") for name in BUILTINS]
    urdf = _panda_urdf(panda)
    if urdf is None:
        return robots, "tests/data/robots/panda.urdf not found (run from a clone or give --panda URDF)"
    base, tip = PANDA_LINKS
    robots.append(("panda", _core.RobotModel.from_urdf(urdf, base_link=base, tip_link=tip), urdf))
    return robots, None


def _machine():
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import pinocchio as pin

        pin_version = pin.__version__
    except ImportError:
        pin_version = None
    from . import __version__

    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__, "pinocchio": pin_version,
            "safereflex": __version__, "load_average_start": list(os.getloadavg()),
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


# ---- the benchmark ------------------------------------------------------------------------------

def bench_python(samples=100_000, timing=Timing(), peer_repeats=3, panda=None, progress=None):
    """Run both parts; returns the JSON-ready result (see the module docstring)."""
    try:
        import pinocchio  # noqa: F401

        peer_missing = None
    except ImportError:
        peer_missing = "Pinocchio is not installed (pip install pin): the NumPy + Pinocchio peer is skipped"
        print(f"safereflex bench: {peer_missing}", file=sys.stderr)
    robots, panda_missing = _robots(panda)
    if panda_missing:
        print(f"safereflex bench: the Panda is skipped: {panda_missing}", file=sys.stderr)
    machine = _machine()
    steps = 8 + len(robots) * (2 + (0 if peer_missing else 1 + peer_repeats))
    progress = progress or Progress("  safereflex bench --python")
    done = [0]

    def step(k=1):
        done[0] += k
        progress.update(done[0] / steps)

    by_name = {label: model for label, model, _ in robots}
    per_call = _per_call_times(by_name, timing, step)
    batch = [_batch_row(label, model, urdf, samples, timing, peer_repeats, peer_missing, step)
             for label, model, urdf in robots]
    progress.done()

    # the C++ reference: the marginal cost of one more sample in a batch, t(N) - t(1) over N - 1
    for row in per_call:
        ref = next((b for b in batch if b["model"] == row["model"]), None)
        one = next((c for c in per_call
                    if c["model"] == row["model"] and c["call"].startswith("momentum_residual")), None)
        row["cpp_reference"], row["cpp_ns"], row["overhead_ns"], row["overhead_kind"] = None, None, None, None
        if ref is None or one is None or not row["call"].startswith(("Dynamics.observer_terms", "momentum_residual")):
            continue
        marginal = max((1e9 * ref["safereflex"]["seconds"] - one["per_call_ns"]) / (samples - 1), 0.0)
        ref["safereflex"]["marginal_ns_per_sample"] = marginal
        row["cpp_reference"] = f"momentum_residual per sample in a batch ({row['model']})"
        row["cpp_ns"] = marginal
        row["overhead_ns"] = row["per_call_ns"] - marginal
        row["overhead_kind"] = "lower bound" if row["call"].startswith("Dynamics") else "fixed cost of a batch call"

    rows7 = {b["model"]: b["safereflex"]["samples_per_s"] for b in batch if b["dof"] == TARGET_DOF}
    worst = min(rows7.values())
    machine["load_average_end"] = list(os.getloadavg())
    return {
        "schema": SCHEMA,
        "machine": machine,
        "settings": {"samples": samples, "repeats": timing.repeats, "peer_repeats": peer_repeats,
                     "min_time_s": timing.min_time, "clock": timing.clock,
                     "dt_s": DT, "K_I": K_I, "torque": "held", "residual_tolerance": RESIDUAL_TOL,
                     "model_tolerance": MODEL_TOL, "panda_skipped": panda_missing},
        "per_call": per_call,
        "batch": batch,
        "target": {"statement": "batch residual >= 10^6 samples/s for 7 DoF from Python",
                   "samples_per_s_min": TARGET_SAMPLES_PER_S, "dof": TARGET_DOF, "samples_per_s": rows7,
                   "worst": worst, "met": worst >= TARGET_SAMPLES_PER_S},
    }


def _per_call_times(by_name, timing, step):
    """Part 1: per-call time [ns] of the representative binding calls."""
    per_call = []
    for label in ("planar_2r", "lwr3"):
        model = by_name[label]
        q, qd, tau, _ = residual_log(model, 1)
        ns = {"model": model, "dyn": _core.Dynamics(model), "q": q[0], "qd": qd[0], "q1": q, "qd1": qd, "tau1": tau,
              "mr": _core.momentum_residual, "DT": DT, "K": K_I}
        calls = [("RobotModel.dof (property: the floor)", "model.dof")] if label == "lwr3" else []
        calls += [("Dynamics.gravity", "dyn.gravity(q)"),
                  ("Dynamics.observer_terms", "dyn.observer_terms(q, qd)"),
                  ("momentum_residual, 1-sample log", "mr(model, q1, qd1, tau1, dt=DT, K_I=K)")]
        for call, stmt in calls:
            per_call.append({"call": call, "model": label, "dof": model.dof,
                             "per_call_ns": 1e9 * timing.best(stmt, ns)})
            step()
    # the rigid tick holding still at the log's first posture: tau_applied = g(q), r stays 0, NORMAL
    model = by_name["lwr3"]
    q0 = residual_log(model, 1)[0][0]
    pipe = _core.RigidPipeline(model)
    ns = {"pipe": pipe, "q": q0, "qd": np.zeros(model.dof), "tau": _core.Dynamics(model).gravity(q0)}
    per_call.append({"call": "RigidPipeline.tick (holding still)", "model": "lwr3", "dof": model.dof,
                     "per_call_ns": 1e9 * timing.best("pipe.tick(q, qd, tau)", ns)})
    state = str(pipe.state).split(".")[-1]
    if state != "normal":
        raise RuntimeError(f"RigidPipeline.tick timing: the pipeline left NORMAL ({state}) while holding still")
    step()
    return per_call


def _batch_row(label, model, urdf, samples, timing, peer_repeats, peer_missing, step):
    """Part 2 for one robot: our throughput, the agreement check, then the peer's throughput."""
    q, qd, tau, tau_K = residual_log(model, samples)
    step()
    ns = {"mr": _core.momentum_residual, "model": model, "q": q, "qd": qd, "tau": tau, "DT": DT, "K": K_I}
    r = _core.momentum_residual(model, q, qd, tau, dt=DT, K_I=K_I, torque="held")
    t_ours = timing.best("mr(model, q, qd, tau, dt=DT, K_I=K)", ns)
    step()
    expected = np.outer(-np.expm1(-K_I * DT * np.arange(samples)), tau_K)  # tau_K (1 - e^{-K_I t})
    row = {"model": label, "dof": model.dof, "samples": samples, "urdf": str(urdf),
           "safereflex": {"seconds": t_ours, "samples_per_s": samples / t_ours,
                          "ns_per_sample": 1e9 * t_ours / samples, "marginal_ns_per_sample": None},
           "residual_vs_tau_K": float(np.max(np.abs(r - expected)) / np.max(np.abs(tau_K))),
           "peer": None, "peer_skipped": peer_missing, "ratio": None, "agreement": None}
    if peer_missing:
        return row
    pm, pd = pinocchio_model(model, urdf)
    friction = (model.friction_viscous, model.friction_coulomb, model.friction_velocity_scale, model.friction_offset)
    row["agreement"] = _agree(model, urdf, pm, pd, friction, q, qd, tau, r)
    step()
    if not row["agreement"]["ok"]:
        row["peer_skipped"] = "the residuals disagree: not timed"
        step(peer_repeats)
        return row
    ns.update(peer=pinocchio_momentum_residual, pm=pm, pd=pd, friction=friction)
    t_peer = math.inf
    for _ in range(peer_repeats):  # one call per repeat: seconds each
        t_peer = min(t_peer, timing.best("peer(pm, pd, q, qd, tau, dt=DT, K_I=K, friction=friction)", ns,
                                         number=1, repeats=1))
        step()
    row["peer"] = {"seconds": t_peer, "samples_per_s": samples / t_peer, "ns_per_sample": 1e9 * t_peer / samples}
    row["ratio"] = t_peer / t_ours
    return row


def _agree(model, urdf, pm, pd, friction, q, qd, tau, r):
    """Compare M and g on 16 states of the log, then the whole residual r, with the peer's."""
    import pinocchio as pin

    dyn = _core.Dynamics(model)
    idx = np.linspace(0, len(q) - 1, 16).astype(int)
    m_err = max(_rel(dyn.mass_matrix(q[k]), pin.crba(pm, pd, q[k])) for k in idx)
    g_err = max(_rel(dyn.gravity(q[k]), pin.computeGeneralizedGravity(pm, pd, q[k])) for k in idx)
    r_err = _rel(r, pinocchio_momentum_residual(pm, pd, q, qd, tau, dt=DT, K_I=K_I, torque="held", friction=friction))
    ok = m_err <= MODEL_TOL and g_err <= MODEL_TOL and r_err <= RESIDUAL_TOL
    message = (f"safereflex against NumPy + Pinocchio on {urdf}: M {m_err:.1e}, g {g_err:.1e} (tolerance "
               f"{MODEL_TOL:g}), residual {r_err:.1e} (tolerance {RESIDUAL_TOL:g}) max relative difference")
    return {"mass_matrix_max_rel_diff": m_err, "gravity_max_rel_diff": g_err, "residual_max_rel_diff": r_err,
            "tolerance": RESIDUAL_TOL, "ok": ok, "message": message}


# ---- the report ---------------------------------------------------------------------------------

def _si(x, unit):
    return f"{x / 1e6:.3f} M{unit}" if x >= 1e6 else f"{x / 1e3:.1f} k{unit}"


def print_report(result, out=None):
    out = out or sys.stdout
    m, s = result["machine"], result["settings"]
    print(f"safereflex bench --python: {m['cpu']}, {m['cores']} cores, load {m['load_average_start'][0]:.2f}; "
          f"Python {m['python']}, NumPy {m['numpy']}, Pinocchio {m['pinocchio'] or '-'}", file=out)
    print(f"{s['clock']} time, best of {s['repeats']} repeats (>= {s['min_time_s']:g} s each; the peer: best of "
          f"{s['peer_repeats']}), GC off\n", file=out)
    print("1. per-call time from Python [ns]", file=out)
    rows = []
    for row in result["per_call"]:
        cpp = "-" if row["cpp_ns"] is None else f"{row['cpp_ns']:.0f}"
        if row["overhead_ns"] is None:
            over, note = "-", ""
        else:
            over = (">= " if row["overhead_kind"] == "lower bound" else "") + f"{row['overhead_ns']:.0f}"
            note = row["overhead_kind"]
        rows.append((row["call"], row["model"], f"{row['per_call_ns']:.0f}", cpp, over, note))
    print(text.table(("call", "model", "per call [ns]", "C++/sample [ns]", "overhead [ns]", "note"), rows,
                     align="<<>>><", indent=""), file=out)
    print("C++/sample: the marginal cost of one sample of momentum_residual in a batch (observer_terms + update).",
          file=out)

    print(f"\n2. batch momentum residual, {s['samples']} samples, dt {s['dt_s']:g} s, K_I {s['K_I']:g}, "
          f"torque {s['torque']}", file=out)
    rows = []
    for row in result["batch"]:
        ours, peer, agree = row["safereflex"], row["peer"], row["agreement"]
        rows.append((row["model"], row["dof"], _si(ours["samples_per_s"], "S/s"), f"{ours['ns_per_sample']:.0f}",
                     _si(peer["samples_per_s"], "S/s") if peer else "-", f"{peer['ns_per_sample']:.0f}" if peer else "-",
                     f"{row['ratio']:.1f}x" if peer else "-",
                     f"{agree['residual_max_rel_diff']:.1e}" if agree else "-",
                     f"{agree['mass_matrix_max_rel_diff']:.1e}" if agree else "-", f"{row['residual_vs_tau_K']:.1e}"))
    print(text.table(("model", "DoF", "safereflex", "[ns/sample]", "NumPy+Pinocchio", "[ns/sample]", "ratio",
                      "r agree", "M agree", "r vs tau_K"), rows, indent=""), file=out)
    print("ratio: NumPy + Pinocchio time per sample over safereflex's; r agree, M agree: max relative difference "
          "of the two\nlibraries (checked before timing); r vs tau_K: max |r - tau_K (1 - e^-K_I t)| / |tau_K|.",
          file=out)
    for row in result["batch"]:
        if row["peer_skipped"]:
            print(f"  {row['model']}: peer skipped: {row['peer_skipped']}", file=out)
    if s["panda_skipped"]:
        print(f"  panda skipped: {s['panda_skipped']}", file=out)

    tg = result["target"]
    figures = ", ".join(f"{k} {_si(v, 'samples/s')}" for k, v in tg["samples_per_s"].items())
    print(f"\ntarget: {tg['statement']}: {'met' if tg['met'] else 'MISSED'} ({figures}; "
          f"worst {tg['worst'] / tg['samples_per_s_min']:.2f}x the target)", file=out)
