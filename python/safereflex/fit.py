"""Fit a model to a no-contact log: the links' inertial parameters, joint friction and torque
offsets (docs/fitting.md, ../shared/PIPELINE.md §3). `safereflex fit` is its command line.

What is minimised is the momentum residual itself. Its discrete recursion is linear in
theta = [inertial parameters (10 per body), viscous, Coulomb, offset (one each per joint)]
(residual_regression, C++: observers/residual_regressor.hpp): r_k = Phi_k theta - y_k with the
same K_I, torque mode and time steps as the replay. So the fit sees the data as the observer does:
no acceleration is formed and the data are not filtered, and the training residual it reports is
the residual the thresholds will be set against. The log's rows reduce by one QR to a 13n x 13n
triangle, so the solve costs the same for any log length.

- Identifiable parameters. Not every parameter moves the residual (the first link's mass never
  does, joint 1 being vertical), and some only in combination (the base parameters). The SVD of
  the reduced regressor, each column scaled by a typical size of its parameter (parameter_sizes),
  tells: a direction is identifiable from this log when the data fix it to better than one such
  size (its standard error, the unconstrained fit's noise over its singular value, below 1; the
  noise counts one independent sample per joint per 2 / K_I s, the residual's correlation time).
  The rest keeps the given model's values as far as real bodies allow; the report names it.
- Physical consistency. Every fitted body is a real body (its pseudo-inertia positive definite,
  Wensing, Kim, Slotine, RA-L 2017: positive mass, positive definite inertia, the triangle
  inequalities), for any input however short, and viscous and Coulomb friction stay >= 0. The
  pseudo-inertia is linear in theta, so this is a convex problem; it is solved by the log-barrier
  method (Boyd & Vandenberghe, ch. 11; _barrier_newton), which stays strictly inside the real
  bodies at every step, with the given model as a Gaussian prior of one typical size per parameter
  (it moves nothing the data fix). A fit over the log-Cholesky parameters (Rucker & Wensing, RA-L
  2022) is the other common route; its Gauss-Newton crawled on these ill-conditioned problems
  (thousands of evaluations, exact data not recovered to 1e-6) where the barrier converges in
  140-210 least-squares steps.
- The Coulomb law is tanh(qd / s); s per joint is taken from VELOCITY_SCALES by the training
  residual (an unconstrained fit per candidate), unless given.
- Judged on data it did not see: the last `holdout` fraction of the log is left out of the fit,
  and both models' residuals on it come from momentum_residual (the replay's path, not Phi).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from . import _core
from . import progress as _progress

VELOCITY_SCALES = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2)  # [rad/s] candidates for the Coulomb tanh
RANK_TOL = 1e-8  # relative singular value under which a direction is not identifiable
RIDGE = 1e-11  # the least relative weight of the prior (keeps exact data strictly convex)
FTOL = 1e-6  # the solver stops when the duality gap is below this fraction of the cost
THRESHOLD_MARGIN = 2.0  # recommended threshold = margin x the floor (docs/validating-on-your-robot.md: 1.5-2)
INERTIAL_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")


def parameter_names(model) -> list:
    """Names of theta's entries: "<link>.m", "<link>.mcx", ..., "<joint>.viscous", ... ."""
    names = [f"{link}.{p}" for link in model.link_names for p in INERTIAL_NAMES]
    for kind in ("viscous", "coulomb", "offset"):
        names += [f"{j}.{kind}" for j in model.joint_names]
    return names


def parameter_sizes(model) -> np.ndarray:
    """A typical size of each parameter (the scale of the SVD and of the prior): per body its mass
    M (at least 1 % of the arm's), M x 0.1 m for the first moment, M x (0.1 m)^2 for the inertia;
    0.1 N m (s/rad) for friction and offsets."""
    masses = np.asarray(model.masses, dtype=float)
    floor = 0.01 * max(masses.sum(), 1e-3)
    sizes = []
    for m in masses:
        M = max(m, floor)
        sizes += [M] + [0.1 * M] * 3 + [0.01 * M] * 6
    return np.concatenate([sizes, np.full(3 * model.dof, 0.1)])


def _stack(Phi, y):
    return Phi.reshape(-1, Phi.shape[2]), y.reshape(-1)


def _reduce(A, b):
    """min |A theta - b|^2 as min |R theta - c|^2 + rest (QR of [A b])."""
    P = A.shape[1]
    R = np.linalg.qr(np.column_stack([A, b]), mode="r")
    R = R[: P + 1] if R.shape[0] >= P + 1 else np.vstack([R, np.zeros((P + 1 - R.shape[0], P + 1))])
    return R[:P, :P], R[:P, P], float(R[P, P] ** 2)


def _choose_velocity_scale(model, data, K_I, torque, progress):
    """Per joint, the candidate scale whose unconstrained fit leaves the lowest training residual."""
    t, q, qd, tau = data
    n = model.dof
    coulomb = slice(11 * n, 12 * n)  # only these columns depend on the scale
    Phi, columns = None, []
    for s in VELOCITY_SCALES:
        Phi_s, y = _core.residual_regression(model, q, qd, tau, t=t, K_I=K_I, torque=torque,
                                             velocity_scale=np.full(n, s), progress=progress.counter())
        Phi = Phi_s if Phi is None else Phi
        columns.append(Phi_s[:, :, coulomb].copy())
    Phi = Phi * parameter_sizes(model)  # scaled, as the fit's SVD
    best = np.full(n, np.inf)
    choice = np.zeros(n, dtype=int)
    for g, col in enumerate(columns):
        Phi[:, :, coulomb] = col * 0.1  # the friction parameters' size (parameter_sizes)
        A, b = _stack(Phi, y)
        x, *_ = np.linalg.lstsq(A, b, rcond=RANK_TOL)
        rms = np.sqrt(np.mean((Phi @ x - y) ** 2, axis=0))
        better = rms < best
        best[better], choice[better] = rms[better], g
    return np.array([VELOCITY_SCALES[g] for g in choice])


def _identifiability(Rm, sizes, names, noise):
    """A direction v (unit, in parameters / sizes) is identifiable from this log when the data fix
    it to better than one typical size: its standard error noise / s (s its singular value, noise
    the residual's size per independent sample) is below 1, and s is above RANK_TOL s_max (rounding)."""
    _, s, Vt = np.linalg.svd(Rm * sizes)
    rank = int(np.sum(s > max(RANK_TOL * s[0], noise))) if s[0] > 0 else 0
    V0 = Vt[rank:].T  # null directions, in parameters / sizes
    visible = np.linalg.norm(Vt[:rank], axis=0) if rank else np.zeros(len(names))  # |projection of e_j|
    visible = np.clip(visible, 0.0, 1.0)
    report = {
        "rank": rank,
        "noise": noise,  # the unconstrained fit's residual per independent sample [N m]
        "parameters": len(names),
        "singular_values": (s / s[0]).tolist() if s[0] > 0 else s.tolist(),  # relative, scaled parameters
        "not_identifiable": [nm for nm, v in zip(names, visible) if v < 1e-6],
        "only_in_combination": [nm for nm, v in zip(names, visible) if 1e-6 <= v < 1 - 1e-6],
        "visibility": dict(zip(names, visible.tolist())),
    }
    return V0, report


def _pseudo_basis():
    """A_i = d J / d pi_i (4 x 4 each): the pseudo-inertia is linear in pi."""
    return np.array([_core.pseudo_inertia(e) for e in np.eye(10)])


_PSEUDO = _pseudo_basis()


def _barrier(theta, n):
    """phi = -sum_k log det J_k - sum log(friction >= 0 terms), its gradient and Hessian in theta;
    None when theta is outside (a body not real, a friction term not positive)."""
    P = len(theta)
    grad, hess, value = np.zeros(P), np.zeros((P, P)), 0.0
    J = np.einsum("kiab,ki->kab", np.broadcast_to(_PSEUDO, (n, 10, 4, 4)), theta[:10 * n].reshape(n, 10))
    for k in range(n):
        try:
            L = np.linalg.cholesky(J[k])
        except np.linalg.LinAlgError:
            return None
        value -= 2.0 * np.sum(np.log(np.diag(L)))
        Jinv = np.linalg.inv(J[k])
        B = np.einsum("ab,ibc->iac", Jinv, _PSEUDO)  # J^-1 A_i
        sl = slice(10 * k, 10 * k + 10)
        grad[sl] = -np.einsum("iaa->i", B)
        hess[sl, sl] = np.einsum("iab,jba->ij", B, B)
    f = theta[10 * n:12 * n]  # viscous, Coulomb
    if np.any(f <= 0):
        return None
    value -= np.sum(np.log(f))
    grad[10 * n:12 * n] = -1.0 / f
    hess[range(10 * n, 12 * n), range(10 * n, 12 * n)] = 1.0 / f ** 2
    return value, grad, hess


def _barrier_newton(A, b, base, T, n, max_steps, anchor):
    """min 1/2 |A z - b|^2 over z such that theta = base + T z is real bodies and nonnegative
    friction: a convex problem (the pseudo-inertias are linear in theta and must be positive
    definite), solved by the log-barrier method (Boyd & Vandenberghe, Convex Optimization,
    ch. 11): Newton steps on the cost + mu phi(theta) for a falling mu, each step a least-squares
    solve (precise where A is ill-conditioned), with a line search that never leaves the real
    bodies. z = 0 must be strictly inside. The result is strictly consistent, its cost within
    the duality gap mu * (barrier terms) of the constrained optimum. The barrier alone would pull
    what the data do not see toward ever heavier bodies (log det J grows with the mass), so it
    carries mu |z - anchor|^2 / 2 too: the central path stays near the anchor and the term
    vanishes with mu (so mu * terms bounds the gap only up to mu (z - anchor).(z* - z), small as
    mu falls). Converged: the last centring ended on its Newton decrement (not on a step limit) and
    the gap is within FTOL of the cost."""
    z = np.zeros(A.shape[1])
    rows = lambda z: A @ z - b
    cost = lambda z: 0.5 * np.sum(rows(z) ** 2)
    terms = 4 * n + 2 * n
    scale = max(np.linalg.norm(A, 2) ** 2, 1e-300)
    mu = max(cost(z), 1e-12 * scale) / terms
    gap_ok = lambda z, mu: mu * terms <= FTOL * cost(z) + 1e-30 * scale
    steps, centred = 0, False
    while steps < max_steps:
        centred = False
        for _ in range(50):  # centring: Newton on cost + mu phi
            value, grad, hess = _barrier(base + T @ z, n)
            value += 0.5 * np.sum((z - anchor) ** 2)
            g_phi, H_phi = T.T @ grad + (z - anchor), T.T @ hess @ T + np.eye(len(z))
            w, V = np.linalg.eigh(H_phi)
            root = V * np.sqrt(np.maximum(w, 0.0))  # H_phi = root root^T
            M = np.vstack([A, math.sqrt(mu) * root.T])
            # mu (g.s + s.H s / 2) = mu |root^T s + root^+ g|^2 / 2 + const, root^+ g in eigen coordinates
            pinv_g = np.where(w > 1e-300, (V.T @ g_phi) / np.sqrt(np.maximum(w, 1e-300)), 0.0)
            step = np.linalg.lstsq(M, np.concatenate([-rows(z), -math.sqrt(mu) * pinv_g]), rcond=None)[0]
            steps += 1
            decrement = -(A.T @ rows(z) + mu * g_phi) @ step
            if decrement < 1e-12 * max(cost(z), mu):
                centred = True
                break
            total = cost(z) + mu * value
            t = 1.0
            while t > 1e-12:
                trial = z + t * step
                bt = _barrier(base + T @ trial, n)
                if bt is not None and cost(trial) + mu * (bt[0] + 0.5 * np.sum((trial - anchor) ** 2)) <= \
                        total - 0.25 * t * decrement:
                    break
                t *= 0.5
            else:  # no step lowers the objective any more: as centred as rounding allows
                centred = True
                break
            z = z + t * step
            if steps >= max_steps:
                break
        if not centred or gap_ok(z, mu):
            break
        mu *= 0.1
    return z, {"steps": steps, "converged": bool(centred and gap_ok(z, mu)), "gap": float(mu * terms)}


def _solve(Rm, c, theta0, sizes, V0, n, max_steps, noise):
    """The fit in two convex steps, both over real bodies and nonnegative friction, in the
    parameters scaled by their sizes: (1) the data, |Rm theta - c|^2, with the given model as a
    Gaussian prior of one typical size per parameter (the ridge `noise` |theta - theta0|^2 /
    sizes^2: the maximum a posteriori estimate, which leaves what the data fix untouched and
    shrinks what they barely see); (2) with the identifiable part so found fixed, the
    unidentifiable one (theta moving along V0) as close to the given model's as the bodies allow."""
    P = len(theta0)
    x0 = theta0 / sizes
    start = theta0.copy()  # strictly inside: friction > 0, and every body strictly real
    start[10 * n:12 * n] = np.maximum(start[10 * n:12 * n], 1e-3 * sizes[10 * n:12 * n])
    margin = _core.consistency_margin(start[:10 * n].reshape(n, 10))
    for k in np.flatnonzero(margin <= 1e-6 * sizes[10 * np.arange(n) + 4]):  # against the inertia's size
        # a massless link, or one on the edge (a flat disk): add a small ball at the body origin,
        # 1e-3 of the body's typical mass, radius 1 cm (pi of a ball at the origin: m, 0, 2/5 m r^2 1)
        m, inertia = 1e-3 * sizes[10 * k], 0.4 * 1e-3 * sizes[10 * k] * 0.01 ** 2
        start[10 * k:10 * k + 10] += [m, 0, 0, 0, inertia, 0, 0, inertia, 0, inertia]
    Rs = Rm * sizes
    ridge = max(noise, RIDGE * np.linalg.norm(Rs, 2))
    A = np.vstack([Rs, ridge * np.eye(P)])
    b = np.concatenate([c - Rs @ (start / sizes), ridge * (x0 - start / sizes)])
    z, first = _barrier_newton(A, b, start, np.diag(sizes), n, max_steps, anchor=x0 - start / sizes)
    theta = start + sizes * z
    second = {"steps": 0, "converged": True, "gap": 0.0}
    if V0.shape[1]:
        T = sizes[:, None] * V0
        target = V0.T @ (x0 - theta / sizes)
        z, second = _barrier_newton(np.eye(V0.shape[1]), target, theta, T, n, max_steps, anchor=target)
        theta = theta + T @ z
    converged = first["converged"] and second["converged"]
    return theta, {"steps": first["steps"] + second["steps"], "converged": converged,
                   "gap": first["gap"], "message": "duality gap within ftol of the cost" if converged
                   else "step limit reached before the duality gap closed"}


def _figures(r) -> dict:
    return {"rms": np.sqrt(np.mean(r ** 2, axis=0)).tolist(), "floor": np.abs(r).max(axis=0).tolist()}


def _with_theta(model, theta, velocity_scale):
    n = model.dof
    fitted = model.with_inertial_parameters(theta[:10 * n])
    return fitted.with_friction(viscous=theta[10 * n:11 * n], coulomb=theta[11 * n:12 * n],
                                velocity_scale=velocity_scale, offset=theta[12 * n:])


def fit_model(model, t, q, qd, tau, torque: str = "sampled", *, K_I=25.0, holdout: float = 0.4,
              velocity_scale=None, max_steps: int = 2000):
    """Fit the inertial parameters, friction (viscous, Coulomb, offset per joint) of `model` to a
    no-contact log; returns (fitted model, report).

    t (N,) [s], q, qd, tau (N, n) [rad, rad/s, N m]: a log of the arm moving with nothing touching
    it, as `safereflex replay` reads one; torque "sampled" (measured at t_k) or "held". K_I [1/s]:
    the residual's gain, as the replay will use it. holdout: the last fraction of the log left out
    of the fit and used to judge it (0 <= holdout < 1; 0: judge on the training part only).
    velocity_scale: (n,) [rad/s] of the Coulomb tanh, or None to choose per joint.

    The fitted model is physically consistent for any input; parameters the log does not excite
    keep model's values (report["identifiable"] lists them). report: "train" and "holdout", each
    {"before": {"rms", "floor"}, "after": {...}} per joint [N m] (floor = max |r|); "thresholds":
    the recommended r_low (THRESHOLD_MARGIN x the held-out floor, or the training one without a
    hold-out); "identifiable"; "bodies" (per link: mass, com, inertia about the com in the link
    frame, before and after); "friction"; "consistency_margin" per body [kg m^2]; "solver".
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    if not (isinstance(holdout, (int, float, np.floating, np.integer)) and 0.0 <= holdout < 1.0):
        raise ValueError(f"holdout: expected a fraction 0 <= holdout < 1 of the log, got {holdout!r}")
    N = len(t)
    split = N - int(round(holdout * N))
    if split < 3:
        raise ValueError(f"the log is too short to fit: {N} samples with holdout={holdout} leave {split} for the fit "
                         "(expected at least 3)")
    n = model.dof
    q, qd, tau = (np.asarray(x, dtype=float) for x in (q, qd, tau))
    for name, x in (("q", q), ("qd", qd), ("tau", tau)):
        if x.ndim != 2 or x.shape != (N, n):
            raise ValueError(f"{name}: expected shape ({N}, {n}) (t has {N} samples, the model {n} joints), got {x.shape}")
    if N - split == 1:
        split = N  # one sample is no hold-out: fit on it too
    train = (t[:split], q[:split], qd[:split], tau[:split])
    test = (t[split:], q[split:], qd[split:], tau[split:]) if split < N else None

    stages = _progress.Stages(len(VELOCITY_SCALES) + 1 if velocity_scale is None else 1)
    with _progress.while_running("fit", stages.fraction):
        if velocity_scale is None:
            velocity_scale = _choose_velocity_scale(model, train, K_I, torque, stages)
        velocity_scale = np.asarray(velocity_scale, dtype=float)
        if velocity_scale.shape not in ((), (n,)):
            raise ValueError(f"velocity_scale: expected one value or {n} (one per joint) [rad/s], got shape "
                             f"{velocity_scale.shape}")
        velocity_scale = np.broadcast_to(velocity_scale, (n,)).copy()
        Phi, y = _core.residual_regression(model, *train[1:], t=train[0], K_I=K_I, torque=torque,
                                           velocity_scale=velocity_scale, progress=stages.counter())
        Rm, c, rest = _reduce(*_stack(Phi, y))
        # the unconstrained fit's noise, counting the residual's samples as independent only once per
        # correlation time: r is low-passed at K_I, so a joint's log of duration D holds about
        # D K_I / 2 independent values
        independent = min(n * (train[0][-1] - train[0][0]) * float(np.mean(K_I)) / 2, Phi.shape[0] * n)
        noise = math.sqrt(rest / max(independent - Phi.shape[2], 1.0))
        names = parameter_names(model)
        sizes = parameter_sizes(model)
        theta0 = _core.residual_parameters(model)
        V0, ident = _identifiability(Rm, sizes, names, noise)
        theta, solver = _solve(Rm, c, theta0, sizes, V0, n, max_steps, noise)
    fitted = _with_theta(model, theta, velocity_scale)

    def judge(m, part):
        tt, qq, qqd, ttau = part
        return _core.momentum_residual(m, qq, qqd, ttau, t=tt, K_I=K_I, torque=torque)

    report = {
        "K_I": np.broadcast_to(np.asarray(K_I, dtype=float), (n,)).tolist(),
        "torque": torque,
        "samples": {"train": split, "holdout": N - split},
        "t_split": float(t[split]) if split < N else None,
        "train": {"before": _figures(judge(model, train)), "after": _figures(judge(fitted, train))},
        "holdout": None if test is None else {"before": _figures(judge(model, test)), "after": _figures(judge(fitted, test))},
        "identifiable": ident,
        "solver": solver,
        "consistency_margin": _core.consistency_margin(theta[:10 * n].reshape(n, 10)).tolist(),
    }
    basis = report["holdout"] or report["train"]
    report["thresholds"] = {"r_low": (THRESHOLD_MARGIN * np.array(basis["after"]["floor"])).tolist(),
                            "margin": THRESHOLD_MARGIN, "from": "holdout" if report["holdout"] else "train"}
    report["bodies"] = [_body_entry(model, fitted, k) for k in range(n)]
    report["friction"] = {"viscous": theta[10 * n:11 * n].tolist(), "coulomb": theta[11 * n:12 * n].tolist(),
                          "offset": theta[12 * n:].tolist(), "velocity_scale": velocity_scale.tolist()}
    return fitted, report


def _body_entry(before, after, k):
    m0, c0, I0 = before.link_inertia(k)
    m1, c1, I1 = after.link_inertia(k)
    return {"link": before.link_names[k], "mass": m1, "com": c1.tolist(), "inertia": I1.tolist(),
            "mass_before": m0, "com_before": c0.tolist(), "inertia_before": I0.tolist()}


# ---- output: a URDF and a drive file that from_urdf loads ----------------------------------

def _fmt(x: float) -> str:
    return repr(float(x))


def fitted_urdf(urdf_text: str, fitted, base_link: str, tip_link: str) -> str:
    """The URDF text with the fitted inertias: each moving body's inertia on the link its joint
    moves (origin at the centre of mass, no rotation, the full inertia tensor), and the <inertial>
    of the fixed links merged into a body removed (their share is in the body's). Everything else
    is kept (comments too; the XML declaration and attribute quoting are rewritten). Links off the
    base-tip chain keep their inertias, which the fitted body has absorbed: a tool that reads the
    whole tree would count them twice."""
    root = ET.fromstring(urdf_text, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    links = {l.get("name"): l for l in root.findall("link")}
    parent_joint = {j.find("child").get("link"): j for j in root.findall("joint")}
    chain = [tip_link]
    while chain[-1] != base_link:
        j = parent_joint.get(chain[-1])
        if j is None:
            raise ValueError(f"URDF: no joint leads to link '{chain[-1]}' on the way from '{tip_link}' to '{base_link}'")
        chain.append(j.find("parent").get("link"))
    chain.reverse()  # base ... tip
    body = -1
    names = list(fitted.link_names)
    for link in chain[1:]:
        moving = parent_joint[link].get("type") != "fixed"
        element = links[link]
        old = element.find("inertial")
        if moving:
            body += 1
            if names[body] != link:
                raise ValueError(f"URDF: body {body} of the model is '{names[body]}', the chain has '{link}' there")
            mass, com, I = fitted.link_inertia(body)
            new = ET.Element("inertial")
            ET.SubElement(new, "origin", xyz=" ".join(_fmt(x) for x in com), rpy="0 0 0")
            ET.SubElement(new, "mass", value=_fmt(mass))
            ET.SubElement(new, "inertia", ixx=_fmt(I[0, 0]), ixy=_fmt(I[0, 1]), ixz=_fmt(I[0, 2]),
                          iyy=_fmt(I[1, 1]), iyz=_fmt(I[1, 2]), izz=_fmt(I[2, 2]))
            new.tail = old.tail if old is not None else "\n  "
            if old is not None:
                element.insert(list(element).index(old), new)
                element.remove(old)
            else:
                element.insert(0, new)
        elif body >= 0 and old is not None:
            element.remove(old)
    start = urdf_text.find("<robot")  # what ElementTree drops before the root: the declaration, comments
    return (urdf_text[:start] if start > 0 else "") + ET.tostring(root, encoding="unicode")


def drive_toml(fitted, report) -> str:
    """A friction-only drive file (format safereflex-drive-1) with the fitted friction."""
    import tomli_w

    f = report["friction"]
    joints = {name: {"friction_viscous": f["viscous"][i], "friction_coulomb": f["coulomb"][i],
                     "friction_velocity_scale": f["velocity_scale"][i], "friction_offset": f["offset"][i]}
              for i, name in enumerate(fitted.joint_names)}
    head = ("# Joint friction fitted by `safereflex fit` (safereflex.fit_model) to a no-contact log:\n"
            "# tau_f = viscous qd + coulomb tanh(qd / velocity_scale) + offset (docs/drive-parameters.md).\n"
            "# Friction only: load it with the fitted URDF (from_urdf(..., drive_file=...), replay --friction).\n")
    return head + tomli_w.dumps({"format": "safereflex-drive-1", "joints": joints})


# ---- the subcommand: safereflex fit LOG --urdf FILE --base B --tip T --out DIR ----------------

FILES = ("fitted.urdf", "fitted.drive.toml", "report.json", "fit.png")


def add_arguments(p):
    from . import replay as _replay

    _replay.add_log_arguments(p)
    m = p.add_argument_group("model")
    m.add_argument("--urdf", required=True, help="the URDF to start from (its inertias are fitted and written back)")
    m.add_argument("--base", required=True, help="base link of the chain")
    m.add_argument("--tip", required=True, help="tip link of the chain")
    m.add_argument("--drive", "--friction", dest="drive", metavar="FILE",
                   help="a drive-parameter TOML whose friction is the starting point (default: none)")
    f = p.add_argument_group("fit")
    f.add_argument("--holdout", type=float, default=0.4,
                   help="the last fraction of the log left out of the fit and used to judge it (default 0.4)")
    f.add_argument("--K-I", dest="K_I", default="25",
                   help="residual gain(s) [1/s] the fit minimises the residual at, one value or one per joint, "
                        "as replay takes it (default 25)")
    f.add_argument("--torque", default="sampled", choices=("sampled", "held"),
                   help="tau[k] measured at t_k (default) or held over [t_k, t_k+1)")
    p.add_argument("--out", help="output folder (default results/fit/<log name>)")
    p.add_argument("--no-plot", action="store_true", help="skip fit.png")


def print_report(report, names) -> None:
    from . import text as _text

    rows = []
    for j, name in enumerate(names):
        tr = report["train"]
        row = [_text.joint_label(j, names), f"{tr['before']['rms'][j]:.3f}", f"{tr['after']['rms'][j]:.3f}"]
        h = report["holdout"]
        if h:
            row += [f"{h['before']['rms'][j]:.3f}", f"{h['after']['rms'][j]:.3f}",
                    f"{h['before']['floor'][j]:.3f}", f"{h['after']['floor'][j]:.3f}"]
        row.append(f"{report['thresholds']['r_low'][j]:.3f}")
        rows.append(row)
    header = ["joint", "train rms before", "after"]
    if report["holdout"]:
        header += ["held-out rms before", "after", "floor before", "after"]
    header.append("threshold")
    print("residual [N m] (floor = max |r|; threshold = "
          f"{report['thresholds']['margin']:g} x the {report['thresholds']['from']} floor):")
    print(_text.table(header, rows))
    if report["holdout"]:
        h = report["holdout"]
        ratio = np.array(h["after"]["rms"]) / np.array(h["before"]["rms"])
        print(f"held-out rms: {100 * (1 - ratio.mean()):.0f} % lower on average (per joint "
              f"{', '.join(f'{100 * (1 - x):.0f}' for x in ratio)} %)")
    ident = report["identifiable"]
    print(f"identifiable: {ident['rank']} of {ident['parameters']} parameter directions; not identifiable at all "
          f"(kept as given where real bodies allow): {', '.join(ident['not_identifiable']) or 'none'}")
    print(f"solver: {report['solver']['message']} ({report['solver']['steps']} Newton steps)")


def plot(path, t, r_before, r_after, names, t_split) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import outputs as _outputs

    n = r_before.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.6 * n + 1), sharex=True, squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        ax.plot(t, r_before[:, j], lw=0.6, color="0.55", label="given model")
        ax.plot(t, r_after[:, j], lw=0.6, color="C0", label="fitted model")
        ax.set_ylabel(f"r{j + 1} [N m]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(loc="upper right", fontsize=7, ncol=2)
    axes[0, 0].set_title(f"momentum residual on the held-out part (from t = {t_split:.2f} s): given against fitted",
                         fontsize=9)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    _outputs.save_figure(fig, path)
    plt.close(fig)


def run(args) -> int:
    import json
    import sys

    from . import models as _models
    from . import outputs as _outputs
    from . import replay as _replay

    urdf = Path(args.urdf)
    if not urdf.is_file():
        raise FileNotFoundError(f"--urdf: no such file {args.urdf}")
    model = _models.from_urdf(urdf, base_link=args.base, tip_link=args.tip)
    if args.drive:
        model = model.with_drive_file(args.drive)
        if model.has_drive:
            print(f"safereflex fit: note: {args.drive}'s drive parameters (gear_ratio, B, K, D) are not in the "
                  "friction-only fitted.drive.toml; add them to it for an elastic model", file=sys.stderr)
    K_I = _replay._per_joint(args.K_I, model.dof, "--K-I", "[1/s]")
    out = _outputs.check_folder(args.out if args.out else Path("results") / "fit" / (Path(args.log).stem or "log"))
    print(f"safereflex fit: {args.log}", file=sys.stderr)
    log = _replay.match_joints(_replay.read_log(args), model)
    if log.q is None or log.qd is None or log.tau is None:
        raise ValueError(f"{log.source}: the fit needs q, qd and tau (a rigid log); it has {', '.join(log.channels)}")
    fitted, report = fit_model(model, log.t, log.q, log.qd, log.tau, args.torque, K_I=K_I,
                               holdout=args.holdout)
    print(f"log: {log.samples} samples over {log.t[-1] - log.t[0]:.3f} s; fitted on the first "
          f"{report['samples']['train']}, judged on the last {report['samples']['holdout']}")
    print_report(report, list(model.joint_names))
    with _outputs.ResultFolder(out, "fit", FILES):
        _outputs.write_text(out / "fitted.urdf", fitted_urdf(urdf.read_text(encoding="utf-8"), fitted, args.base, args.tip))
        _outputs.write_text(out / "fitted.drive.toml", drive_toml(fitted, report))
        _outputs.write_json(out / "report.json", json.loads(json.dumps(report)))
        if not args.no_plot and report["holdout"]:
            split = report["samples"]["train"]
            part = (log.t[split:], log.q[split:], log.qd[split:], log.tau[split:])
            r0, r1 = (_core.momentum_residual(m, *part[1:], t=part[0], K_I=K_I, torque=args.torque)
                      for m in (model, fitted))
            plot(out / "fit.png", part[0], r0, r1, list(model.joint_names), report["t_split"])
    print(f"\noutput: {out}\nreplay with it: safereflex replay {args.log} --urdf {out / 'fitted.urdf'} "
          f"--base {args.base} --tip {args.tip} --friction {out / 'fitted.drive.toml'}")
    return 0
