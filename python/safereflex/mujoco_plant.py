"""MuJoCo as an independent plant for safereflex (optional extra: pip install 'safereflex[mujoco]').

MuJoCo shares no code with safereflex. It reads the same URDF, simulates the arm and whatever
it touches, and safereflex's RigidPipeline runs as the arm's controller, seeing only what a
real controller sees: q and qd sampled every period and its own torque command.

    from safereflex import mujoco_plant as mp
    m = mp.mujoco_model("panda.urdf", edit=lambda spec: (
        mp.add_link_geom(spec, "panda_link4", "capsule", ...),      # what of the arm can touch
        mp.add_obstacle(spec, "box", pos=..., size=...)))           # a soft obstacle in the world
    pipe = safereflex.RigidPipeline(robot, cfg)                     # robot from the same URDF
    trace = mp.run_pipeline(m, pipe, mp.quintic(q0, q1, 0.1, 1.0), q0, duration=2.0)
    mp.contact_metrics(trace)     # detection after first contact, peak force, time in contact ...
    push = mp.PointForce("panda_link5", (0, 0.06, -0.1), lambda t: np.array([0.0, 20.0 * min(t, 1.0), 0.0]))
    trace = mp.run_pipeline(m, pipe, mp.quintic(q0, q0, 0.0, 1.0), q0, 2.0, push=push, noise=(1e-5, 1e-3), seed=1)

- mujoco_model(): the URDF as a MuJoCo model of the same rigid chain (no joint limits,
  damping, friction loss, armature or springs; inertia never from geoms; RK4). Checked to be
  the same robot as safereflex's to ~1e-15 in tests/python/test_mujoco_residual.py.
- add_link_geom() / add_obstacle(): contact geometry. The URDFs of this project carry no
  collision geometry, so the arm touches nothing until a geom is added to a link. Only
  arm-geom / obstacle pairs collide (contype / conaffinity), so every contact force is between
  the arm and an obstacle. SoftContact documents MuJoCo's solref / solimp.
- run_pipeline(): the closed loop. Each period dt (the pipeline's, 1 ms by default) the
  pipeline ticks on MuJoCo's q, qd; its command is held in qfrc_applied while MuJoCo takes
  `substeps` RK4 steps of dt / substeps. Recorded: q, qd, the command, r, thresholds, the
  supervisor state, the collision flag, the isolated link, the external joint torque
  (qfrc_constraint), the contact force on the arm at every fine step, and the distance
  between chosen geoms. Optional: prescribed point forces on links (push=, PointForce:
  a hand pushing, applied with mj_applyFT every fine step) and Gaussian sensor noise on what
  the pipeline reads (noise=, seeded).

MuJoCo versions before 3.14 diagonalise full inertia tensors only to ~1e-7 relative
(docs/validation-mujoco.md); the extra asks for mujoco>=3.14. See docs/mujoco.md.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from .progress import Progress

DT = 1e-3  # the default control and sample period [s]
_INSTALL_HINT = "MuJoCo is not installed: pip install 'safereflex[mujoco]' (or pip install 'mujoco>=3.14')"


def _mj():
    """The mujoco module, imported on first use; ImportError with the install line if missing."""
    try:
        import mujoco
    except ImportError as e:
        raise ImportError(_INSTALL_HINT) from e
    return mujoco


# ---- the model ----------------------------------------------------------------------------------

def _zero(obj, attr):
    # scalars in MuJoCo 3.x specs, 3-vectors (polynomial coefficients) in 4.x
    value = getattr(obj, attr)
    setattr(obj, attr, np.zeros_like(value) if np.ndim(value) else 0.0)


def mujoco_model(urdf, edit=None, collision=False):
    """The URDF as a MuJoCo model of the same rigid chain as safereflex's.

    MuJoCo's URDF import keeps the <inertial> elements (full tensors are diagonalised into a
    principal frame: exact to rounding from MuJoCo 3.14 on, only to ~1e-7 relative before,
    measured on the Panda with 3.13), discards visuals, and fuses bodies on fixed joints
    into their parent (fusestatic). Changed here: inertia never from geoms (geoms added for
    contact must not add mass), no inertia balancing; on every joint no limit, damping
    (the Panda URDF carries damping 0.003, which safereflex ignores), friction loss,
    armature or spring. Gravity stays MuJoCo's default (0, 0, -9.81), the same as ours.
    collision: keep the URDF's <collision> elements as geoms (the arm's own surface, for
    contact-point truth), as add_geom's "arm" role with SoftContact's defaults (they touch
    obstacles only, never each other); by default they are dropped, so the arm touches nothing
    until a geom is added.
    edit(spec): optional hook to add geoms or change options before compiling.
    The integrator is RK4; the time step is set by whoever steps the model.
    """
    mujoco = _mj()
    path = Path(urdf)
    if not path.is_file():
        raise FileNotFoundError(f"URDF {path}: no such file")
    spec = mujoco.MjSpec.from_file(str(path))
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.balanceinertia = False
    for joint in spec.joints:
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        for attr in ("damping", "stiffness"):
            _zero(joint, attr)
        joint.frictionloss = 0.0
        joint.armature = 0.0
    for geom in list(spec.geoms):
        if not collision:
            spec.delete(geom)
            continue
        # the arm's own surface: it touches obstacles only (no self-contact), softly as add_geom's
        c = SoftContact()
        geom.contype, geom.conaffinity = _ROLES["arm"]
        geom.condim = int(c.condim)
        geom.friction = np.asarray(c.friction, float)
        geom.solref = np.asarray(c.solref, float)
        geom.solimp = np.asarray(c.solimp, float)
        geom.margin = 0.0
    if edit is not None:
        edit(spec)
    model = spec.compile()
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    return model


def mass_matrix_and_bias(m, d, q, qd):
    """MuJoCo's M(q) (mj_fullM) and qfrc_bias = C(q, qd) qd + g(q)."""
    mujoco = _mj()
    d.qpos[:] = q
    d.qvel[:] = qd
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M, d.qfrc_bias.copy()


# ---- contact geometry ---------------------------------------------------------------------------

@dataclasses.dataclass
class SoftContact:
    """MuJoCo's soft-contact parameters of a geom (MuJoCo combines those of the two geoms).

    solref (timeconst [s], dampratio): the contact's reference response is a spring-damper
      that, in the contact's own effective mass, has this time constant and damping ratio. The
      default, 50 ms at critical damping, is a soft cushion (MuJoCo's own default is 20 ms).
      Not a fixed stiffness in N/m: the same solref gives a heavier contacting body a stiffer
      contact. The time constant should stay well above the MuJoCo step.
    solimp (dmin, dmax, width [m], midpoint, power): the impedance d in (0, 1), the fraction
      of the reference response the contact enforces, rises from dmin at first touch to dmax
      at a penetration of `width`, along a sigmoid (midpoint, power). The default ramps from
      1e-4 to 0.95 over 5 cm: the force starts from about zero and stiffens like foam, which
      keeps the onset smooth (MuJoCo's default (0.9, 0.95, 0.001) makes it abrupt).
    friction (sliding, torsional, rolling); condim 3: sliding friction only (a friction cone).
    """

    solref: tuple = (0.05, 1.0)
    solimp: tuple = (1e-4, 0.95, 0.05, 0.5, 2.0)
    friction: tuple = (0.5, 0.005, 0.0001)
    condim: int = 3


_SHAPES = {"sphere": ("mjGEOM_SPHERE", 1), "box": ("mjGEOM_BOX", 3), "capsule": ("mjGEOM_CAPSULE", 2),
           "cylinder": ("mjGEOM_CYLINDER", 2)}
_ROLES = {"arm": (1, 0), "obstacle": (0, 1)}  # (contype, conaffinity): only arm/obstacle pairs collide


def add_geom(body, shape, size, pos=(0.0, 0.0, 0.0), role="arm", contact=None, quat=None, name="", fromto=None):
    """Add a contact geom to an MjSpec body; returns the geom spec.

    shape: "sphere" (size: radius), "box" (half sizes x, y, z), "capsule" / "cylinder" (radius,
    half length along the geom's z). pos [m] and quat (w, x, y, z) in the MuJoCo body frame (the
    URDF link frame, as safereflex's points). Or, for a capsule or cylinder, fromto = (x1, y1, z1,
    x2, y2, z2) [m] in that frame and size = radius.
    role: "arm" (contype 1, conaffinity 0) or "obstacle" (contype 0, conaffinity 1), so arm
    geoms collide only with obstacles and obstacles only with the arm.
    """
    mujoco = _mj()
    if shape not in _SHAPES:
        raise ValueError(f"geom shape {shape!r}: expected one of {', '.join(_SHAPES)}")
    if role not in _ROLES:
        raise ValueError(f"geom role {role!r}: expected 'arm' or 'obstacle'")
    kind, count = _SHAPES[shape]
    if fromto is not None:
        fromto = np.asarray(fromto, float)
        if shape not in ("capsule", "cylinder") or fromto.shape != (6,) or not np.all(np.isfinite(fromto)):
            raise ValueError(f"geom fromto {np.ravel(fromto).tolist()} for a {shape}: expected 6 finite values, "
                             "for a capsule or cylinder only")
        count = 1
    size = np.atleast_1d(np.asarray(size, float))
    if size.shape != (count,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
        raise ValueError(f"geom size {size.tolist()} for a {shape}: expected {count} finite value(s) > 0 [m]")
    c = contact or SoftContact()
    g = body.add_geom()
    if name:
        g.name = name
    g.type = getattr(mujoco.mjtGeom, kind)
    g.size = np.r_[size, np.zeros(3 - count)]
    g.pos = np.asarray(pos, float)
    if fromto is not None:
        g.fromto = fromto
    if quat is not None:
        g.quat = np.asarray(quat, float)
    g.contype, g.conaffinity = _ROLES[role]
    g.condim = int(c.condim)
    g.friction = np.asarray(c.friction, float)
    g.solref = np.asarray(c.solref, float)
    g.solimp = np.asarray(c.solimp, float)
    g.margin = 0.0
    return g


def add_link_geom(spec, link, shape, size, pos=(0.0, 0.0, 0.0), contact=None, quat=None, name="", fromto=None):
    """A contact geom fixed to the URDF link `link` (a link on a fixed joint is fused into its
    parent when compiled; the geom moves with it). ValueError if the link is not in the model."""
    body = spec.body(link)
    if body is None:
        names = [b.name for b in spec.bodies if b.name != "world"]
        raise ValueError(f"link {link!r}: not in the URDF (links: {', '.join(names)})")
    return add_geom(body, shape, size, pos, "arm", contact, quat, name, fromto)


def add_obstacle(spec, shape, pos, size, contact=None, quat=None, name="obstacle"):
    """A soft obstacle fixed in the world at pos [m] (world frame); see add_geom for shape/size."""
    return add_geom(spec.worldbody, shape, size, pos, "obstacle", contact, quat, name)


# ---- references ---------------------------------------------------------------------------------

def quintic(q0, q1, t0, duration):
    """Rest-to-rest quintic reference from q0 (before t0) to q1 (after t0 + duration).

    Returns ref(t) -> (q_d, qd_d, qdd_d)."""
    q0, dq = np.asarray(q0, float), np.asarray(q1, float) - np.asarray(q0, float)

    def ref(t):
        s = (t - t0) / duration
        if s <= 0.0 or s >= 1.0:
            return q0 + (s >= 1.0) * dq, 0.0 * dq, 0.0 * dq
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        v = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
        a = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
        return q0 + p * dq, v * dq, a * dq
    return ref


# ---- prescribed forces ---------------------------------------------------------------------------

@dataclasses.dataclass
class PointForce:
    """A prescribed force on a point of a link (a hand pushing, a test load).

    body: the MuJoCo body = URDF link it acts on (a link on a fixed joint is fused into its
    parent: give the parent); point (3,): in the body (URDF link) frame [m]; force(t) -> (3,) world-frame
    force [N] at time t [s]. No torque about the point.
    """

    body: str
    point: np.ndarray
    force: object

    def __post_init__(self):
        self.point = np.asarray(self.point, float)


def _point_force_bodies(m, forces):
    """MuJoCo body ids of the PointForces; ValueError naming a body that is not in the model."""
    mujoco = _mj()
    ids = []
    for f in forces:
        if not isinstance(f, PointForce):
            raise ValueError(f"push {f!r}: expected a mujoco_plant.PointForce(body, point, force)")
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, str(f.body))
        if bid < 1:
            names = [m.body(i).name for i in range(1, m.nbody)]
            raise ValueError(f"push body {f.body!r}: not a body of the MuJoCo model (bodies: {', '.join(names)})")
        point = np.asarray(f.point, float)
        if point.shape != (3,) or not np.all(np.isfinite(point)):
            raise ValueError(f"push point {np.ravel(point).tolist()} on {f.body!r}: expected 3 finite values [m]")
        ids.append(bid)
    return ids


def apply_point_forces(m, d, forces, t, bodies=None, out=None):
    """The joint torque (nv,) of PointForces at time t, in MuJoCo's current state d.

    Positions are updated first (mj_kinematics, mj_comPos: the point moves with the link), then
    each force is mapped through the point's Jacobian by mj_applyFT (J^T F) and summed into out
    (zeroed first). Returns (out, total world force (3,) [N]). bodies: the ids from
    _point_force_bodies (looked up when None). The one place a point force enters a MuJoCo run
    (run_pipeline and tests/python/mujoco_scenarios.py).
    """
    mujoco = _mj()
    if bodies is None:
        bodies = _point_force_bodies(m, forces)
    out = np.zeros(m.nv) if out is None else out
    out[:] = 0.0
    total = np.zeros(3)
    if not forces:
        return out, total
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    xpos, xmat = d.xpos, d.xmat
    for f, body in zip(forces, bodies):
        F = f.force(t)
        if type(F) is not np.ndarray or F.dtype != np.float64:
            F = np.asarray(F, float)
        if F.shape != (3,) or not math.isfinite(F[0] + F[1] + F[2]):
            raise ValueError(f"push on {f.body!r} at t = {t:.4f} s: force {np.ravel(F).tolist()}, expected 3 finite values [N]")
        point = xpos[body] + xmat[body].reshape(3, 3) @ f.point
        mujoco.mj_applyFT(m, d, F, _ZERO3, point, body, out)
        total += F
    return out, total


_ZERO3 = np.zeros(3)


# ---- the closed loop ----------------------------------------------------------------------------

@dataclasses.dataclass
class Trace:
    """A closed-loop run. Per sample k (time t[k] = k dt), N samples:

    q, qd (N, n): MuJoCo's state at t_k, what the pipeline read; q_d (N, n) the reference;
    tau (N, n): the pipeline's command, held over [t_k, t_k+1); r, threshold (N, n);
    state (N,) int (safereflex.OperationState values); collision (N,) bool; isolated_link
    (N,) int (-1: none); tau_K (N, n): MuJoCo's contact joint torque qfrc_constraint at t_k
    (with the new command); distance (N,): signed distance between the `distance` geoms [m]
    (negative: penetration; nan if none were given).
    On the fine grid (time i h, h = dt / substeps, (N-1) S + 1 instants; every S-th is a sample):
    force_fine ((N-1) S + 1, 3): total contact force on the arm, world frame [N], at the start
    of each fine step (at a sample: with the new command); contact_fine bool: an arm/obstacle
    contact (geometric overlap) at that instant.
    events: the pipeline's event log (dicts), drained at the end; dt: the period [s].
    tau_K includes the joint torque of the prescribed forces (push) at t_k; push_force (N, 3):
    their total world-frame force at t_k [N] (zero without push). q_meas, qd_meas (N, n):
    what the pipeline read (q, qd plus the sensor noise; equal to q, qd without noise).
    first_touch: the first arm/obstacle contact on the fine grid, a dict (None: no contact):
    t [s], arm_body and arm_geom (MuJoCo names; the body is the URDF link), obstacle_geom,
    pos (3,) world contact point [m], speed: |velocity| of the arm's material point there
    [m/s] with the velocities before the fine step in which the contact appeared (during it
    the contact already acts), normal_speed: its component along the contact normal from the
    arm into the obstacle (approach speed) [m/s].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_d: np.ndarray
    tau: np.ndarray
    r: np.ndarray
    threshold: np.ndarray
    state: np.ndarray
    collision: np.ndarray
    isolated_link: np.ndarray
    tau_K: np.ndarray
    distance: np.ndarray
    force_fine: np.ndarray
    contact_fine: np.ndarray
    substeps: int
    events: list
    dt: float  # the control period [s]
    push_force: np.ndarray = None
    q_meas: np.ndarray = None
    qd_meas: np.ndarray = None
    first_touch: dict = None

    @property
    def h(self):
        return self.dt / self.substeps

    @property
    def t_fine(self):
        return np.arange(len(self.force_fine)) * self.h

    @property
    def force_norm(self):
        """|contact force| on the fine grid [N]."""
        return np.linalg.norm(self.force_fine, axis=1)

    @property
    def push_norm(self):
        """|prescribed force| per sample [N] (zeros without push)."""
        return np.linalg.norm(self.push_force, axis=1)


def _arm_contact_force(mujoco, m, d, out6):
    """Sum of the contact forces on the arm (world frame) over arm/world contacts; and whether any."""
    total = np.zeros(3)
    any_contact = False
    for i in range(d.ncon):
        c = d.contact[i]
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        if (b1 == 0) == (b2 == 0):
            continue  # not between the arm and the world
        any_contact = True
        mujoco.mj_contactForce(m, d, i, out6)
        f = c.frame.reshape(3, 3).T @ out6[:3]  # on geom2, world frame
        total += f if b1 == 0 else -f
    return total, any_contact


def _first_touch(mujoco, m, d, t, qvel_before):
    """The first_touch dict of Trace: the deepest arm/world contact of d, at time t; the speed is
    that of the arm's material point there with the velocities before the step in which the
    contact appeared (qvel_before; during that step the contact already decelerates the arm)."""
    best = None
    for i in range(d.ncon):
        c = d.contact[i]
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        if (b1 == 0) == (b2 == 0):
            continue
        if best is None or c.dist < best.dist:
            best = c
    if best is None:
        return None
    arm_geom, obstacle_geom = (best.geom2, best.geom1) if m.geom_bodyid[best.geom1] == 0 else (best.geom1, best.geom2)
    body = int(m.geom_bodyid[arm_geom])
    pos = best.pos.copy()
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jacp, None, pos, body)
    v = jacp @ qvel_before
    normal = best.frame[:3].copy()  # from geom1 to geom2
    if arm_geom == best.geom2:
        normal = -normal  # now from the arm into the obstacle
    return {"t": float(t), "arm_body": m.body(body).name, "arm_geom": m.geom(arm_geom).name,
            "obstacle_geom": m.geom(obstacle_geom).name, "pos": pos, "speed": float(np.linalg.norm(v)),
            "normal_speed": float(v @ normal)}


def run_pipeline(m, pipeline, reference, q0, duration, substeps=10, qd0=None, distance=None, progress=None,
                 push=None, noise=None, seed=0, mocap=None):
    """Run safereflex's RigidPipeline as the controller of the MuJoCo model m; returns a Trace.

    Every period dt = pipeline.config.dt: read q, qd from MuJoCo; tick the pipeline with the
    torque that acted over the previous period and the reference sample reference(t) ->
    (q_d, qd_d, qdd_d); hold its command in qfrc_applied over `substeps` MuJoCo steps of
    dt / substeps (RK4 unless m.opt.integrator was changed). At t = 0 the arm is at rest at q0
    (qd0 = 0 by default) and the torque taken as "applied before" is MuJoCo's qfrc_bias there.
    distance: optional (arm geom name, obstacle geom name) whose signed distance is recorded.
    progress: a label for a stderr progress bar, or None.
    push: optional PointForce or list of them, prescribed forces on link points (a hand
    pushing). Each fine step, J^T F at the step's start state (apply_point_forces, mj_applyFT)
    is added to the held command in qfrc_applied and held over that step (RK4). The pipeline
    does not see it, only its effect on q, qd; tau_K records it at each sample.
    noise: optional (sigma_q [rad], sigma_qd [rad/s]): zero-mean Gaussian noise added to the
    q, qd the pipeline reads (numpy default_rng(seed), per sample and joint); MuJoCo's state
    is not touched. The noise of the other tests: (1e-5, 1e-3).
    mocap: optional mocap(t, d) -> (nmocap, 3) world positions [m] of the model's mocap bodies
    (a probe moved along a path, which may depend on MuJoCo's state d, e.g. a force-controlled
    hand), set before every fine step and at t = 0.
    The pipeline's DOF and joint order must be MuJoCo's (the same URDF and chain).
    """
    mujoco = _mj()
    if m.nv != pipeline.dof or m.nq != m.nv:
        raise ValueError(f"MuJoCo model has nq={m.nq}, nv={m.nv}; the pipeline has {pipeline.dof} joints: "
                         "expected one revolute/prismatic joint per pipeline joint")
    if int(substeps) < 1:
        raise ValueError(f"substeps = {substeps}: expected an integer >= 1")
    pushes = [] if push is None else ([push] if isinstance(push, PointForce) else list(push))
    push_bodies = _point_force_bodies(m, pushes)
    rng = None
    if noise is not None:
        sigma = np.asarray(noise, float)
        if sigma.shape != (2,) or not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
            raise ValueError(f"noise {np.ravel(sigma).tolist()}: expected (sigma_q [rad], sigma_qd [rad/s]), "
                             "two finite values >= 0")
        rng = np.random.default_rng(seed)
    dt = float(pipeline.config.dt)
    substeps = int(substeps)
    m.opt.timestep = dt / substeps
    d = mujoco.MjData(m)
    n = m.nv
    d.qpos[:] = np.asarray(q0, float)
    d.qvel[:] = 0.0 if qd0 is None else np.asarray(qd0, float)
    if mocap is not None:
        d.mocap_pos[:] = mocap(0.0, d)
    mujoco.mj_forward(m, d)
    tau_prev = d.qfrc_bias.copy()
    pair = None
    if distance is not None:
        pair = []
        for name in distance:
            gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
            if gid < 0:
                raise ValueError(f"distance geom {name!r}: no geom of that name in the MuJoCo model")
            pair.append(gid)

    N = int(round(duration / dt)) + 1
    rec = {k: np.zeros((N, n)) for k in ("q", "qd", "q_d", "tau", "r", "threshold", "tau_K", "q_meas", "qd_meas")}
    push_force = np.zeros((N, 3))
    ext = np.zeros(n)
    first_touch = None
    qvel_before = d.qvel.copy()
    state = np.zeros(N, int)
    collision = np.zeros(N, bool)
    isolated = np.full(N, -1, int)
    dist = np.full(N, np.nan)
    force_fine = np.zeros(((N - 1) * substeps + 1, 3))
    contact_fine = np.zeros((N - 1) * substeps + 1, bool)
    out6 = np.zeros(6)
    bar = Progress(progress) if progress else None
    i = 0
    for k in range(N):
        q, qd = d.qpos.copy(), d.qvel.copy()
        q_meas, qd_meas = q, qd
        if rng is not None:
            q_meas = q + rng.normal(0.0, sigma[0], n)
            qd_meas = qd + rng.normal(0.0, sigma[1], n)
        q_d, qd_d, qdd_d = reference(k * dt)
        out = pipeline.tick(q_meas, qd_meas, tau_prev, q_d=q_d, qd_d=qd_d, qdd_d=qdd_d)
        tau = out.tau_cmd
        rec["q"][k], rec["qd"][k], rec["q_d"][k], rec["tau"][k] = q, qd, q_d, tau
        rec["q_meas"][k], rec["qd_meas"][k] = q_meas, qd_meas
        rec["r"][k], rec["threshold"][k] = out.r, out.threshold
        state[k], collision[k], isolated[k] = int(out.state), out.collision, out.isolated_link
        if pair is not None:
            dist[k] = mujoco.mj_geomDistance(m, d, pair[0], pair[1], 10.0, None)
        if pushes:
            _, push_force[k] = apply_point_forces(m, d, pushes, k * dt, push_bodies, ext)
        d.qfrc_applied[:] = tau + ext
        mujoco.mj_forward(m, d)  # the soft contact force responds to the new command at once
        rec["tau_K"][k] = d.qfrc_constraint + ext
        force_fine[i], contact_fine[i] = _arm_contact_force(mujoco, m, d, out6)
        if contact_fine[i] and first_touch is None:
            first_touch = _first_touch(mujoco, m, d, i * m.opt.timestep, qvel_before)
        if k + 1 == N:
            break
        for j in range(substeps):
            if pushes and j > 0:
                apply_point_forces(m, d, pushes, k * dt + j * m.opt.timestep, push_bodies, ext)
                d.qfrc_applied[:] = tau + ext
            qvel_before[:] = d.qvel
            if mocap is not None:
                d.mocap_pos[:] = mocap(k * dt + j * m.opt.timestep, d)
            mujoco.mj_step(m, d)
            # after an RK4 mj_step, contacts and constraint forces are those of the step's end
            # state with the same command: record them except at the interval's end, where the
            # next command takes over (recorded at the next sample)
            if j + 1 < substeps:
                force_fine[i + j + 1], contact_fine[i + j + 1] = _arm_contact_force(mujoco, m, d, out6)
                if contact_fine[i + j + 1] and first_touch is None:
                    first_touch = _first_touch(mujoco, m, d, (i + j + 1) * m.opt.timestep, qvel_before)
        i += substeps
        tau_prev = tau
        if bar is not None:
            bar.update((k + 1) / (N - 1))
    if bar is not None:
        bar.done()
    return Trace(np.arange(N) * dt, rec["q"], rec["qd"], rec["q_d"], rec["tau"], rec["r"], rec["threshold"],
                 state, collision, isolated, rec["tau_K"], dist, force_fine, contact_fine, substeps,
                 pipeline.events(), dt, push_force, rec["q_meas"], rec["qd_meas"], first_touch)


def contact_metrics(trace, force_min=1.0):
    """Figures of one run (times in s, force in N, distance in m; None where undefined).

    first_contact: the first fine instant with an arm/obstacle contact (geometric overlap,
      where a soft contact's force starts from about zero);
    detected: the first sample with the pipeline's collision flag up;
    detection_delay: detected - first_contact;
    peak_force: max |contact force on the arm| over the fine grid;
    time_in_contact: total time with |contact force| > force_min [N]. Force, not overlap: a
      MuJoCo soft contact that is separating can stay overlapped with zero force;
    released: the end of the last stretch with |force| > force_min (None: still pressing at
      the end, or never);
    final_distance: signed arm-obstacle distance at the last sample (negative: overlap);
    isolated_link: the largest isolated link the pipeline reported (0-based joint index of
      the body it moves; -1: none); states: the supervisor states visited in order
      (OperationState ints, repeats removed).
    """
    tf, h = trace.t_fine, trace.h
    touching = trace.contact_fine
    force = trace.force_norm
    pressing = force > force_min
    first = float(tf[np.argmax(touching)]) if touching.any() else None
    detected = float(trace.t[np.argmax(trace.collision)]) if trace.collision.any() else None
    released = None
    if pressing.any() and not pressing[-1]:
        released = float(tf[len(pressing) - 1 - np.argmax(pressing[::-1])] + h)
    states = [int(s) for k, s in enumerate(trace.state) if k == 0 or s != trace.state[k - 1]]
    return {
        "first_contact": first,
        "detected": detected,
        "detection_delay": None if first is None or detected is None else detected - first,
        "peak_force": float(force.max()),
        "time_in_contact": float(pressing.sum() * h),
        "released": released,
        "final_distance": float(trace.distance[-1]),
        "isolated_link": int(trace.isolated_link.max()),
        "states": states,
    }
