"""A labelled set of contact scenarios in MuJoCo: collisions and intended contacts (issue 14).

Test-only data for a collision / intended-contact classifier: each scenario is a small
dataclass (Scenario) that says what happens physically, and run(scenario) simulates it in
MuJoCo with safereflex's RigidPipeline as the controller (safereflex.mujoco_plant.run_pipeline)
and returns the Trace with the scenario attached (trace.scenario). arrays(trace) gives the
classifier's inputs and the label as plain arrays; figures(trace) the per-scenario numbers.

    from contact_scenarios import scenarios, run, arrays, contact_config
    for sc in scenarios("panda"):
        trace = run(sc, config=contact_config(sc))     # the 3 % contact level; run(sc): defaults
        data = arrays(trace)                           # r, qd, q, tau, state, collision, onset ...
    for data in dataset("lwr3", noise=True): ...       # the same for every scenario

    .venv/bin/python tests/python/contact_scenarios.py --all      # every scenario, a table

Kinds (label): the arm hits something it should not (collision) or a person / the task
touches it on purpose (intended).

  impact_hard, impact_soft (collision): the arm moves at constant joint speed (after a smooth
    ramp) so that a point on the contact capsule of link L (2..7) hits a sphere placed in its
    path at the nominal speed 0.2-1.5 m/s (capped by what the link can reach within 80 % of
    the joint speed limits). Hard: a 4 cm sphere, solref 2 ms (a fixture, a table edge); soft:
    a 7 cm padded ball, solref 30 ms with a foam-like impedance ramp. The arm keeps driving
    after the impact (as a controller that has not noticed it would).
  creep (collision): the same at 2-5 cm/s, driving on for 0.8 s: the force rises slowly
    (against the soft sphere; against the hard one it jumps: the link's effective mass is large).
  clamp (collision): link L moves at 2-5 cm/s onto a soft "hand" (a 2.5 cm box, soft contact)
    lying on a rigid plate and squeezes it against the plate, 1 s.
  push_static (intended): a prescribed force on a point of link L's surface, into the surface,
    rising smoothly (quintic smoothstep) over 0.2-2 s to 5-40 N, held 0.15 s, released over
    0.15 s; the arm holds its posture. push_moving: the same while the arm follows a slow
    rest-to-rest move (0.05-0.25 m/s at the pushed point).
  tool_press (intended): the tool on the last link moves along its axis at 1-5 cm/s onto a
    rigid table and stops with the reference 5-30 N "into" the table (through the PD's
    stiffness; at least the force detectable at the contact level, as for pushes): a tool
    pressing inside what will be a declared contact.

Geometry: every scenario puts capsules on links 2-7 (CAPSULES, in the URDF link frames) and a
tool stick on link 7; only arm / obstacle pairs collide. The obstacle is placed from
safereflex's own kinematics (point_position / point_jacobian): the contact point p on link L's
capsule surface is chosen with its outward normal along its velocity at the contact posture,
and the obstacle touches the capsule exactly there at the stated onset. A candidate is kept
only if, along the planned motion, no other capsule comes within 5 mm of the obstacle before
the onset + 20 ms and link L does not touch before the onset (a kinematic sweep every 2 ms);
pushes keep 5 cm from the table under the arm.

The motions keep the joint speeds within 80 % of the limits and the reference's rigid-body
torque within 80 % of tau_max up to the onset, and joints 2, 4, 6 at least 0.3 rad from the
postures where two joint axes line up (where the PD loop goes unstable), so that the arm
follows the plan and the contact happens where it was placed.

The pipeline: RigidPipelineConfig.defaults with the PD gains of examples/mujoco_panda_obstacle.py
(K_P = 30^2 M_ii(q0), K_D = 2 30 M_ii(q0), the same for the hold) and the defaults' reaction
(damped reflex K_R = 1, then braking and hold). base_config(sc) is that config with the
default thresholds (10 % of tau_max); contact_config(sc) lowers them to CONTACT_LEVEL (3 % of
tau_max), where every scenario is detected. Pushes on proximal links are given at least the
force that makes 1.25 times the contact level on some joint (a 5 N push on the lwr3's link 2
makes 0.5 N m at joint 2, under any usable threshold); the force range is otherwise 5-40 N.

MuJoCo: RK4 at 1 ms / SUBSTEPS (10, the converged step of tests/python/test_mujoco_plant.py).
Deterministic: scenarios() is seeded (SEED), run() is bitwise repeatable; noise=True adds the
sensor noise of the project's simulations (1e-5 rad on q, 1e-3 rad/s on qd, seeded).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

import safereflex
from safereflex import mujoco_plant as mp

ROOT = Path(__file__).resolve().parents[2]
SEED = 14                  # the number
SUBSTEPS = 10              # MuJoCo RK4 steps per 1 ms period
OMEGA = 30.0               # PD bandwidth [rad/s], gains from M(q0)
CONTACT_LEVEL = 0.03       # the lower, "contact" threshold level [fraction of tau_max]
NOISE = (1e-5, 1e-3)       # sensor noise: q [rad], qd [rad/s]
LABELS = ("collision", "intended")
KINDS = {"impact_hard": "collision", "impact_soft": "collision", "creep": "collision", "clamp": "collision",
         "push_static": "intended", "push_moving": "intended", "tool_press": "intended"}

ROBOTS = {
    "lwr3": dict(urdf=safereflex.models.MODEL_DIR / "lwr3.urdf", base="lwr3_base", tip="lwr3_flange",
                 link="lwr3_link_{}", home=np.radians([0.0, 40.0, 0.0, -70.0, 0.0, 50.0, 0.0])),
    "panda": dict(urdf=ROOT / "tests" / "data" / "robots" / "panda.urdf", base="panda_link0", tip="panda_link8",
                  link="panda_link{}", home=np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])),
}

# link number -> (from, to) [m] in the URDF link frame (MuJoCo's body frame), radius [m].
# Rough hulls of the real links; "tool" is a stick on link 7 (its tip is the tool point).
CAPSULES = {
    "lwr3": {2: ((0, 0, 0.03), (0, 0, 0.17), 0.06), 3: ((0, 0, 0.04), (0, 0, 0.16), 0.06),
             4: ((0, 0, 0.03), (0, 0, 0.17), 0.06), 5: ((0, 0, 0.04), (0, 0, 0.12), 0.055),
             6: ((0, 0, -0.02), (0, 0, 0.03), 0.05), 7: ((0, 0, 0.035), (0, 0, 0.06), 0.045),
             "tool": ((0, 0, 0.06), (0, 0, 0.13), 0.012)},
    "panda": {2: ((0, -0.03, 0), (0, -0.10, 0), 0.06), 3: ((0, 0, -0.19), (0, 0, -0.05), 0.06),
              4: ((0, 0, 0), (-0.06, 0.12, 0), 0.06), 5: ((0, 0, -0.26), (0, 0, -0.08), 0.06),
              6: ((0, 0, 0), (0.05, 0, 0), 0.055), 7: ((0, 0, 0.05), (0, 0, 0.10), 0.045),
              "tool": ((0, 0, 0.107), (0, 0, 0.20), 0.012)},
}

HARD = mp.SoftContact(solref=(0.002, 1.0), solimp=(0.9, 0.95, 0.001, 0.5, 2.0))      # a fixture, a table
SOFT = mp.SoftContact(solref=(0.03, 1.0), solimp=(0.01, 0.95, 0.02, 0.5, 2.0))       # a padded surface
HAND = mp.SoftContact(solref=(0.03, 1.0), solimp=(0.01, 0.95, 0.025, 0.5, 2.0))      # a hand
CLASSES = {"hard": HARD, "soft": SOFT}
ARM = mp.SoftContact(solref=(0.002, 1.0), solimp=(0.9, 0.95, 0.001, 0.5, 2.0))
OBSTACLE_PRIORITY = 1      # > the arm's 0: MuJoCo takes a contact's solref / solimp / friction from the obstacle


@dataclasses.dataclass
class Obstacle:
    """A geom fixed in the world: shape ("sphere" / "box"), pos (3,) [m], size, quat (w, x, y, z),
    stiffness class ("hard" / "soft" / "hand"), name."""

    shape: str
    pos: np.ndarray
    size: np.ndarray
    quat: np.ndarray
    stiffness: str
    name: str


@dataclasses.dataclass
class Scenario:
    """One labelled scenario.

    name: unique, e.g. "panda-impact_hard-L4-03"; robot "lwr3" / "panda"; label "collision" /
    "intended"; kind (KINDS); link: the 1-based link number a person reads (the joint that
    moves it), link_name: its URDF link; stiffness: the obstacle class "hard" / "soft" / None
    (pushes; "soft" for a clamp's hand); speed: nominal speed of the contact point at first
    contact [m/s] (impacts, creeps, clamps, tool presses; pushes on a moving arm: the pushed
    point's nominal peak speed); force: nominal peak force [N] (pushes, tool presses); rise:
    the push's rise time [s]; onset: the stated start of the contact [s] (first touch, or the
    push's start); duration [s].
    Simulation inputs: q0 (n,) start posture; reference: ("move", q_a, qd, t0, t_acc, t_stop)
    or ("quintic", q_a, q_b, t0, T) or ("hold", q0); point: contact / push point on the link,
    URDF link frame [m]; direction (3,) world unit vector: the contact point's velocity (impact
    kinds) or the push force's direction; obstacles: list of Obstacle; push: (t0, rise, hold,
    release) [s] of the force profile or None.
    """

    name: str
    robot: str
    label: str
    kind: str
    link: int
    link_name: str
    stiffness: str | None
    speed: float | None
    force: float | None
    rise: float | None
    onset: float
    duration: float
    q0: np.ndarray
    reference: tuple
    point: np.ndarray
    direction: np.ndarray
    obstacles: list
    push: tuple | None = None

    def __post_init__(self):
        if self.robot not in ROBOTS:
            raise ValueError(f"scenario {self.name}: robot {self.robot!r}, expected one of {', '.join(ROBOTS)}")
        if KINDS.get(self.kind) != self.label:
            raise ValueError(f"scenario {self.name}: kind {self.kind!r} with label {self.label!r}; kinds and labels: "
                             + ", ".join(f"{k} ({v})" for k, v in KINDS.items()))
        if not 1 <= self.link <= 7:
            raise ValueError(f"scenario {self.name}: link {self.link}, expected 1..7")


# ---- robots, frames, kinematics -------------------------------------------------------------------

@lru_cache(maxsize=None)
def robot_model(robot):
    """safereflex's model of `robot` ("lwr3" or "panda"), from the URDF MuJoCo reads."""
    if robot not in ROBOTS:
        raise ValueError(f"robot {robot!r}: expected one of {', '.join(ROBOTS)}")
    r = ROBOTS[robot]
    return safereflex.RobotModel.from_urdf(r["urdf"], base_link=r["base"], tip_link=r["tip"])


def position(robot, q, link, p):
    """World position [m] of the point p (URDF link frame) of link `link` (1-based) at q."""
    return np.asarray(safereflex.point_position(robot_model(robot), q, link - 1, p))


def jacobian(robot, q, link, p):
    """Linear-velocity Jacobian (3, n) of that point."""
    return np.asarray(safereflex.point_jacobian(robot_model(robot), q, link - 1, p))[3:]


def rotation(robot, q, link):
    """World rotation of the URDF link frame at q."""
    o = position(robot, q, link, np.zeros(3))
    return np.column_stack([position(robot, q, link, e) - o for e in np.eye(3)])


def capsules(robot):
    """[(link number, from, to, radius, name)] of the arm's contact geoms; the tool is on link 7."""
    out = []
    for key, (a, b, rho) in CAPSULES[robot].items():
        link = 7 if key == "tool" else key
        out.append((link, np.array(a, float), np.array(b, float), rho, "tool" if key == "tool" else f"link{key}"))
    return out


# ---- references -----------------------------------------------------------------------------------

def _smooth(s):
    """Quintic smoothstep S(s), its integral and derivative; S = 0 before 0 and 1 after 1."""
    s = min(max(s, 0.0), 1.0)
    return (10 * s**3 - 15 * s**4 + 6 * s**5, 2.5 * s**4 - 3 * s**5 + s**6, 30 * s**2 - 60 * s**3 + 30 * s**4)


def move(q_a, qd, t0, t_acc, t_stop=math.inf):
    """From rest at q_a: the joint speed ramps to qd over [t0, t0 + t_acc] (smoothstep), stays,
    and from t_stop (>= t0 + t_acc) ramps down to rest over t_acc. ref(t) -> (q_d, qd_d, qdd_d)."""
    q_a, qd = np.asarray(q_a, float), np.asarray(qd, float)
    if t_stop < t0 + t_acc:
        raise ValueError(f"move: t_stop = {t_stop} s before the ramp ends at {t0 + t_acc} s")

    def ref(t):
        if t <= t0:
            return q_a.copy(), 0 * qd, 0 * qd
        if t < t0 + t_acc:
            S, I, dS = _smooth((t - t0) / t_acc)
            return q_a + qd * t_acc * I, qd * S, qd * dS / t_acc
        cruise_end = min(t, t_stop)
        q = q_a + qd * (0.5 * t_acc + cruise_end - t0 - t_acc)
        if t <= t_stop:
            return q, qd.copy(), 0 * qd
        S, I, dS = _smooth((t - t_stop) / t_acc)
        s = min((t - t_stop) / t_acc, 1.0)
        return q + qd * t_acc * (s - I), qd * (1 - S), -qd * dS / t_acc
    return ref


def reference(sc):
    """The scenario's joint reference ref(t) -> (q_d, qd_d, qdd_d)."""
    kind = sc.reference[0]
    if kind == "move":
        return move(*sc.reference[1:])
    if kind == "quintic":
        return mp.quintic(*sc.reference[1:])
    if kind == "hold":
        q = np.asarray(sc.reference[1], float)
        return lambda t: (q.copy(), 0 * q, 0 * q)
    raise ValueError(f"scenario {sc.name}: reference kind {kind!r}, expected move, quintic or hold")


def push_profile(sc):
    """The push's world force f(t) (3,) [N]: 0 before t0, smoothstep rise to `force` over `rise`,
    held, smoothstep release; None for scenarios without a push."""
    if sc.push is None:
        return None
    t0, rise, hold, release = sc.push
    F = sc.force * np.asarray(sc.direction, float)

    zero = 0.0 * F

    def f(t):
        if t <= t0:
            return zero
        if t < t0 + rise:
            s = (t - t0) / rise
        elif t <= t0 + rise + hold:
            return F
        elif t < t0 + rise + hold + release:
            s = 1.0 - (t - t0 - rise - hold) / release
        else:
            return zero
        return F * (s * s * s * (10.0 - 15.0 * s + 6.0 * s * s))  # the quintic smoothstep
    return f


# ---- generation -----------------------------------------------------------------------------------

def _perp(v, axis):
    v = v - (v @ axis) * axis
    nv = np.linalg.norm(v)
    return v / nv if nv > 1e-9 else None


def _segment_distance(c, a, b):
    """Distance from points c (..., 3) to the segments a-b (..., 3)."""
    ab = b - a
    s = np.clip(np.sum((c - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(c - (a + s[..., None] * ab), axis=-1)


@lru_cache(maxsize=None)
def _bare_model(robot):
    import mujoco

    m = mp.mujoco_model(ROBOTS[robot]["urdf"])
    return m, mujoco.MjData(m)


def _sweep(robot, ref, times):
    """World ends of every capsule at the reference postures: [(link, name, A (T, 3), B (T, 3), radius)].
    A geometric check only (MuJoCo's forward kinematics, one call per posture)."""
    import mujoco

    m, d = _bare_model(robot)
    caps = capsules(robot)
    ids = [m.body(ROBOTS[robot]["link"].format(link)).id for link, *_ in caps]
    pos = np.zeros((len(times), m.nbody, 3))
    mat = np.zeros((len(times), m.nbody, 3, 3))
    for k, t in enumerate(times):
        d.qpos[:] = ref(t)[0]
        mujoco.mj_kinematics(m, d)
        pos[k] = d.xpos
        mat[k] = d.xmat.reshape(-1, 3, 3)
    return [(link, name, pos[:, body] + mat[:, body] @ a, pos[:, body] + mat[:, body] @ b, rho)
            for (link, a, b, rho, name), body in zip(caps, ids)]


def _clear_path(robot, ref, link, obstacle_center, radius, onset):
    """Link `link` touches the sphere first, at the onset: before it, its capsule stays clear; no
    other capsule comes within 5 mm until onset + 20 ms."""
    times = np.arange(0.0, onset + 0.02, 2e-3)
    for lk, name, A, B, rho in _sweep(robot, ref, times):
        gap = _segment_distance(obstacle_center, A, B) - rho - radius
        if lk == link and name != "tool":
            if (gap[times < onset - 1.5e-3] <= 0.0).any():
                return False
        elif (gap < 0.005).any():
            return False
    return True


COAXIAL_MIN = 0.3   # [rad]: |q2|, |q4|, |q6| at least this far from 0 (see _within_torque_limits)


def _within_torque_limits(robot, ref, t_end, fraction=0.8):
    """The reference's rigid-body torque (inverse dynamics, every 5 ms up to t_end) stays within
    fraction * tau_max, and joints 2, 4, 6 stay COAXIAL_MIN from 0, where on both arms the
    neighbouring joint axes (1 and 3, 3 and 5, 5 and 7) line up: there the PD's diagonal gains
    from M_ii meet a much smaller inertia of the two joints turning against each other, and the
    1 kHz loop goes unstable (seen: joints 1 and 3 of the Panda at q2 = -0.03 rad, saturating
    within 5 ms). So the arm follows the planned motion."""
    model = robot_model(robot)
    dyn = safereflex.Dynamics(model)
    limit = fraction * np.asarray(model.tau_max)
    for t in np.arange(0.0, t_end + 1e-9, 5e-3):
        q, qd, qdd = ref(t)
        if (np.abs(q[[1, 3, 5]]) < COAXIAL_MIN).any():
            return False
        if (np.abs(dyn.inverse_dynamics(q, qd, qdd)) > limit).any():
            return False
    return True


def _quat_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _box_gap(A, B, rho, box):
    """Approximate gap [m] (T,) between capsules A-B (T, 3) of radius rho and an Obstacle box
    (the segment sampled at 9 points; negative: overlap)."""
    u = np.linspace(0.0, 1.0, 9)[None, :, None]
    P = A[:, None, :] + u * (B - A)[:, None, :]
    local = (P - box.pos) @ _quat_matrix(box.quat)
    excess = np.abs(local) - box.size
    outside = np.linalg.norm(np.maximum(excess, 0.0), axis=-1)
    inside = np.minimum(excess.max(axis=-1), 0.0)
    return (outside + inside).min(axis=1) - rho


def _clear_boxes(robot, ref, link, first, others, onset):
    """Link `link` reaches the box `first` only at the onset (other capsules: 5 mm clear until
    onset + 20 ms), and no capsule comes within 5 mm of the boxes `others` until then."""
    times = np.arange(0.0, onset + 0.02, 2e-3)
    for lk, name, A, B, rho in _sweep(robot, ref, times):
        gap = _box_gap(A, B, rho, first)
        if lk == link and name != "tool":
            if (gap[times < onset - 1.5e-3] <= 0.0).any():
                return False
        elif (gap < 0.005).any():
            return False
        if any((_box_gap(A, B, rho, ob) < 0.005).any() for ob in others):
            return False
    return True


def _lowest(robot, ref, times):
    return min(min(A[:, 2].min(), B[:, 2].min()) - rho for _, _, A, B, rho in _sweep(robot, ref, times))


def _link_point(rng, robot, q, link):
    """A point c on link `link`'s capsule axis (30-70 % along) and its world axis direction."""
    a, b, rho = CAPSULES[robot][link]
    a, b = np.array(a, float), np.array(b, float)
    u = rng.uniform(0.3, 0.7)
    c = a + u * (b - a)
    R = rotation(robot, q, link)
    axis = R @ (b - a)
    return c, axis / np.linalg.norm(axis), rho, R


def _joint_speed_for(robot, q, link, p, v):
    """Least-norm joint speeds (joints 1..link) giving the point p (URDF link frame) velocity v."""
    J = jacobian(robot, q, link, p)[:, :link]
    qd = np.zeros(robot_model(robot).dof)
    qd[:link] = np.linalg.lstsq(J, v, rcond=None)[0]
    achieved = jacobian(robot, q, link, p) @ qd
    return qd, achieved


def _motion_to_contact(rng, robot, link, speed, direction_fn, tries=30):
    """Pick a contact posture q_c near home, a point p on link `link`'s capsule surface with
    outward normal n = direction_fn(...) and joint speeds qd moving p at `speed`, within 32 deg
    of n (the least-norm joint speeds for n: links 2 and 3 cannot move every way), within 80 %
    of the joint speed limits. If no try reaches `speed`, the fastest one is taken at the
    speed it reaches. Returns (q_c, p (link frame), n (world), qd, speed) or None."""
    model = robot_model(robot)
    home = ROBOTS[robot]["home"]
    best = None
    for _ in range(tries):
        q_c = home + rng.uniform(-0.35, 0.35, model.dof)
        c, axis, rho, R = _link_point(rng, robot, q_c, link)
        n = direction_fn(rng, q_c, c, axis)
        if n is None:
            continue
        p = c + rho * (R.T @ n)
        qd, v = _joint_speed_for(robot, q_c, link, p, n)
        if np.linalg.norm(v) < 1e-6 or v @ n < 0.85 * np.linalg.norm(v):
            continue  # the link cannot move (nearly) that way
        qd /= np.linalg.norm(v)  # |v| = 1: the contact point's speed, mostly along n
        v_max = 0.8 / float(np.max(np.abs(qd) / model.qd_max))
        if v_max >= speed:
            return q_c, p, n, qd * speed, speed
        if best is None or v_max > best[4]:
            best = (q_c, p, n, qd, v_max)
    if best is None:
        return None
    v = round(best[4] * 0.999, 3)
    return best[0], best[1], best[2], best[3] * v, v


def _random_velocity_dir(robot, link):
    def fn(rng, q, c, axis):
        w = np.zeros(robot_model(robot).dof)
        w[:link] = rng.normal(size=link)
        return _perp(jacobian(robot, q, link, c) @ w, axis)
    return fn


def _downward_dir(rng, q, c, axis):
    n = _perp(np.array([0.0, 0.0, -1.0]), axis)
    return n if n is not None and n[2] < -0.7 else None


def _quat_z_to(n):
    """(w, x, y, z) rotating +z onto the unit vector n."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(z @ n)
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    angle = math.atan2(s, c)
    return np.r_[math.cos(angle / 2), math.sin(angle / 2) * axis / s]


def _approach(robot, q_c, qd, t_pre, t0=0.05):
    """A move() that reaches q_c at speed qd at t_c = t0 + t_acc + t_pre: (ref tuple, t_c)."""
    model = robot_model(robot)
    t_acc = max(0.15, 1.875 * float(np.max(np.abs(qd) / (0.5 * model.qd_max))) * 0.2)  # accel <= ~2.5 qd_max /s
    q_a = q_c - qd * (0.5 * t_acc + t_pre)
    return ("move", q_a, qd, t0, t_acc, math.inf), t0 + t_acc + t_pre


def _impact(rng, robot, kind, link, speed, stiffness, idx):
    """An impact or a creep of link `link` into a sphere; None if no clear candidate was found."""
    model = robot_model(robot)
    radius = 0.04 if stiffness == "hard" else 0.07
    t_pre, t_post = (0.1, 0.15) if kind.startswith("impact") else (0.1, 0.8)
    for _ in range(40):
        found = _motion_to_contact(rng, robot, link, speed, _random_velocity_dir(robot, link))
        if found is None:
            return None
        q_c, p, n, qd, speed = found
        if speed < (0.2 if kind.startswith("impact") else 0.02):
            continue
        ref_t, t_c = _approach(robot, q_c, qd, t_pre)
        ref = move(*ref_t[1:])
        center = position(robot, q_c, link, p) + radius * n
        if not _within_torque_limits(robot, ref, t_c) or not _clear_path(robot, ref, link, center, radius, t_c):
            continue
        obstacle = Obstacle("sphere", center, np.array([radius]), np.array([1.0, 0, 0, 0]), stiffness, "obstacle")
        return Scenario(f"{robot}-{kind}-L{link}-{idx:02d}", robot, "collision", kind, link,
                        model.link_names[link - 1], stiffness, speed, None, None, t_c, max(t_c + t_post, 0.5),
                        ref_t[1], ref_t, p, n, [obstacle])
    return None


def _clamp(rng, robot, link, speed, idx):
    """Link `link` moves down at `speed` onto a soft hand lying on a rigid plate."""
    model = robot_model(robot)
    hand_half = np.array([0.045, 0.05, 0.0125])
    for _ in range(40):
        found = _motion_to_contact(rng, robot, link, speed, _downward_dir)
        if found is None:
            return None
        q_c, p, n, qd, speed = found
        if speed < 0.02:
            continue
        ref_t, t_c = _approach(robot, q_c, qd, 0.1)
        ref = move(*ref_t[1:])
        P = position(robot, q_c, link, p)
        quat = _quat_z_to(-n)  # the boxes' +z faces the arm
        hand = Obstacle("box", P + n * hand_half[2], hand_half, quat, "hand", "hand")
        plate = Obstacle("box", P + n * (2 * hand_half[2] + 0.02), np.array([0.07, 0.07, 0.02]), quat, "hard", "plate")
        if not _within_torque_limits(robot, ref, t_c) or not _clear_boxes(robot, ref, link, hand, [plate], t_c):
            continue
        return Scenario(f"{robot}-clamp-L{link}-{idx:02d}", robot, "collision", "clamp", link,
                        model.link_names[link - 1], "soft", speed, None, None, t_c, t_c + 1.0,
                        ref_t[1], ref_t, p, n, [hand, plate])
    return None


def _push_force_needed(robot, q, link, p, direction):
    """The force [N] that makes 1.25 times the contact level on the most loaded joint."""
    model = robot_model(robot)
    tau = jacobian(robot, q, link, p).T @ direction
    ratio = np.abs(tau) / (CONTACT_LEVEL * model.tau_max)
    return 1.25 / ratio.max() if ratio.max() > 0 else math.inf


def _push(rng, robot, kind, link, force, rise, idx):
    """A push on link `link`'s surface, on a static arm or one that follows a slow move."""
    model = robot_model(robot)
    home = ROBOTS[robot]["home"]
    t0, hold, release = 0.1, 0.15, 0.15
    duration = t0 + rise + hold + release + 0.05
    for _ in range(200):
        q0 = home + rng.uniform(-0.35, 0.35, model.dof)
        if kind == "push_moving":
            speed = rng.uniform(0.05, 0.25)
            dq = rng.normal(size=model.dof)
            T = duration - 0.1
            c_try = np.array(CAPSULES[robot][link][0], float) * 0.5 + np.array(CAPSULES[robot][link][1], float) * 0.5
            v_unit = np.linalg.norm(jacobian(robot, q0, link, c_try) @ dq) * 1.875 / T
            if v_unit < 1e-6:
                continue
            dq *= speed / v_unit
            if (np.abs(dq) * 1.875 / T > 0.8 * model.qd_max).any():
                continue
            ref_t = ("quintic", q0, q0 + dq, 0.05, T)
            q_push = q0 + 0.5 * dq  # about where the arm is during the push
        else:
            speed = None
            ref_t = ("hold", q0)
            q_push = q0
        c, axis, rho, R = _link_point(rng, robot, q_push, link)
        n = _perp(rng.normal(size=3), axis)
        if n is None:
            continue
        p = c + rho * (R.T @ n)
        direction = -n  # into the surface
        needed = _push_force_needed(robot, q_push, link, p, direction)
        f = round(max(force, needed), 1)
        if f > 40.0:
            continue
        ref = reference(Scenario("probe", robot, "intended", kind, link, "", None, None, None, None,
                                 0.0, duration, q0, ref_t, p, direction, []))
        if not _within_torque_limits(robot, ref, duration):
            continue
        low = _lowest(robot, ref, np.arange(0.0, duration, 0.05))
        if low < 0.1:
            continue  # keep the arm well above the table
        table = Obstacle("box", np.array([0.0, 0.0, low - 0.05 - 0.02]), np.array([0.8, 0.8, 0.02]),
                         np.array([1.0, 0, 0, 0]), "hard", "table")
        return Scenario(f"{robot}-{kind}-L{link}-{idx:02d}", robot, "intended", kind, link,
                        model.link_names[link - 1], None, speed, float(f), rise, t0, duration, q0, ref_t,
                        p, direction, [table], (t0, rise, hold, release))
    return None


def _tool_press(rng, robot, speed, force, idx):
    """The tool tip moves along the tool axis onto a rigid table, then presses with ~force."""
    model = robot_model(robot)
    a, b, rho = CAPSULES[robot]["tool"]
    tip = np.array(b, float) + rho * (np.array(b, float) - np.array(a, float)) / np.linalg.norm(np.subtract(b, a))
    home = ROBOTS[robot]["home"]
    for _ in range(200):
        q_c = home + rng.uniform(-0.3, 0.3, model.dof)
        R = rotation(robot, q_c, 7)
        n = R @ (tip - np.array(a, float))
        n /= np.linalg.norm(n)
        if n[2] > -0.8:
            continue  # the tool points down, onto a table within 37 deg of horizontal
        qd, v = _joint_speed_for(robot, q_c, 7, tip, speed * n)
        if np.linalg.norm(v - speed * n) > 0.02 * speed or (np.abs(qd) > 0.8 * model.qd_max).any():
            continue
        # the PD's stiffness along n at q_c: F = delta / (n^T J K_P^-1 J^T n)
        mii = np.diag(safereflex.Dynamics(model).mass_matrix(q_c))
        J = jacobian(robot, q_c, 7, tip)
        compliance = float(n @ J @ np.diag(1.0 / (OMEGA**2 * mii)) @ J.T @ n)
        f = round(max(force, _push_force_needed(robot, q_c, 7, tip, -n)), 1)  # detectable at the contact level
        if f > 30.0:
            continue
        depth = f * compliance  # reference travel past the surface
        t_pre = 0.1
        ref_t, t_c = _approach(robot, q_c, qd, t_pre)
        t_acc = ref_t[4]
        t_stop = t_c + max(depth / speed - 0.5 * t_acc, 0.0)
        ref_t = ref_t[:5] + (max(t_stop, ref_t[3] + t_acc),)
        ref = move(*ref_t[1:])
        if not _within_torque_limits(robot, ref, t_c):
            continue
        P = position(robot, q_c, 7, tip)
        table = Obstacle("box", P + n * 0.02, np.array([0.3, 0.3, 0.02]), _quat_z_to(-n), "hard", "table")
        # nothing but the tool within 2 cm of the table before the onset
        times = np.arange(0.0, t_c + 0.02, 0.01)
        if any((_box_gap(A, B, r, table) < 0.02).any()
               for lk, name, A, B, r in _sweep(robot, ref, times) if name != "tool"):
            continue
        duration = min(ref_t[5] + t_acc + 0.4, 2.5)
        return Scenario(f"{robot}-tool_press-L7-{idx:02d}", robot, "intended", "tool_press", 7,
                        model.link_names[6], "hard", speed, float(f), None, t_c, duration, ref_t[1], ref_t,
                        tip, n, [table])
    return None


# how many of each kind per robot, and the links they use
PLAN = {
    "impact_hard": 10, "impact_soft": 8, "creep": 5, "clamp": 3,
    "push_static": 8, "push_moving": 8, "tool_press": 6,
}


@lru_cache(maxsize=None)
def _generate(robot):
    rng = np.random.default_rng([SEED, list(ROBOTS).index(robot)])
    out = []
    links = [2, 3, 4, 5, 6, 7]
    for kind, count in PLAN.items():
        made = 0
        for i in range(count * 3):
            if made == count:
                break
            link = links[i % len(links)]
            if kind in ("impact_hard", "impact_soft"):
                sc = _impact(rng, robot, kind, link, round(float(rng.uniform(0.2, 1.5)), 3), kind.split("_")[1], made)
            elif kind == "creep":
                sc = _impact(rng, robot, kind, link, round(float(rng.uniform(0.02, 0.05)), 4),
                             ("hard", "soft")[made % 2], made)
            elif kind == "clamp":
                sc = _clamp(rng, robot, [4, 5, 6, 3][made % 4], round(float(rng.uniform(0.02, 0.05)), 4), made)
            elif kind.startswith("push"):
                sc = _push(rng, robot, kind, link, round(float(rng.uniform(5.0, 40.0)), 1),
                           round(float(rng.uniform(0.2, 2.0)), 2), made)
            else:
                sc = _tool_press(rng, robot, round(float(rng.uniform(0.01, 0.05)), 4),
                                 round(float(rng.uniform(5.0, 30.0)), 1), made)
            if sc is not None:
                out.append(sc)
                made += 1
    return tuple(out)


def scenarios(robot=None):
    """The labelled scenarios, deterministic (SEED): of one robot ("lwr3", "panda") or both (None)."""
    if robot is None:
        return [sc for name in ROBOTS for sc in _generate(name)]
    if robot not in ROBOTS:
        raise ValueError(f"robot {robot!r}: expected one of {', '.join(ROBOTS)} or None")
    return list(_generate(robot))


# ---- running ----------------------------------------------------------------------------------------

def mujoco_model(sc):
    """The MuJoCo model of a scenario: the arm with its capsules, the scenario's obstacles."""
    def edit(spec):
        link_fmt = ROBOTS[sc.robot]["link"]
        for link, a, b, rho, name in capsules(sc.robot):
            mp.add_link_geom(spec, link_fmt.format(link), "capsule", rho, contact=ARM, name=name, fromto=np.r_[a, b])
        for ob in sc.obstacles:
            contact = HAND if ob.stiffness == "hand" else CLASSES[ob.stiffness]
            g = mp.add_obstacle(spec, ob.shape, ob.pos, ob.size, contact=contact, quat=ob.quat, name=ob.name)
            g.priority = OBSTACLE_PRIORITY
    return mp.mujoco_model(ROBOTS[sc.robot]["urdf"], edit)


def base_config(sc, level=None):
    """RigidPipelineConfig.defaults with the PD gains from M(q0) (OMEGA); thresholds r_low =
    level * tau_max (None: the defaults, 10 %). The reaction to an intended contact (GUIDED) is
    off: the set measures the class, which is decided before GUIDED would begin, and a guided arm
    yields for as long as the push lasts, into the scene's other obstacles (test_guidance.py and
    tests/cpp/test_guidance.cpp run GUIDED in closed loop)."""
    model = robot_model(sc.robot)
    cfg = safereflex.RigidPipelineConfig.defaults(model)
    cfg.guidance.enabled = False
    mii = np.diag(safereflex.Dynamics(model).mass_matrix(sc.q0))
    cfg.K_P = OMEGA**2 * mii
    cfg.K_D = 2.0 * OMEGA * mii
    cfg.K_P_hold, cfg.K_D_hold = cfg.K_P, cfg.K_D
    cfg.D_reflex = cfg.K_D
    if level is not None:
        if not 0.0 < level < 1.0:
            raise ValueError(f"threshold level {level}: expected a fraction of tau_max in (0, 1)")
        cfg.detection.r_low = level * model.tau_max
    return cfg


def contact_config(sc):
    """base_config at the contact level CONTACT_LEVEL (3 % of tau_max)."""
    return base_config(sc, CONTACT_LEVEL)


# A tool press is intended inside the contact its task declares (detection/declared_contact.hpp):
# the tool point, the table's force on the arm (-n) within 30 deg, at most 3 x the nominal force,
# the default fit tolerance (a press fits a force at the tool point to a relative misfit of at most
# 2e-4 on both arms). The hard table's touch spikes past the default collision level at the set's
# 3 % contact level, so the task that declares the press raises it to 30 % of tau_max.


def declare_press(sc, cfg, bound=3.0):
    """cfg (a RigidPipelineConfig) with the declared contact of tool press sc: force_max = bound x
    the nominal press force."""
    if sc.kind != "tool_press":
        raise ValueError(f"declare_press: {sc.name} is a {sc.kind}, not a tool press")
    d = safereflex.DeclaredContact()
    d.link, d.point, d.direction = 6, sc.point, -np.asarray(sc.direction)
    d.cone, d.force_max = np.radians(30.0), bound * sc.force
    cfg.declared = [d]
    cfg.guidance.r_collision = 0.3 * robot_model(sc.robot).tau_max
    return cfg


def run(sc, config=None, noise=False, seed=0, substeps=SUBSTEPS):
    """Simulate scenario sc; the Trace with trace.scenario = sc (and trace.config).

    config: a RigidPipelineConfig (None: base_config(sc), the default thresholds); noise: the
    sensor noise NOISE on what the pipeline reads, from seed."""
    if not isinstance(sc, Scenario):
        raise ValueError(f"run: expected a Scenario, got {type(sc).__name__}")
    model = robot_model(sc.robot)
    cfg = base_config(sc) if config is None else config
    pipe = safereflex.RigidPipeline(model, cfg)
    push = None
    if sc.push is not None:
        push = mp.PointForce(ROBOTS[sc.robot]["link"].format(sc.link), np.asarray(sc.point, float), push_profile(sc))
    trace = mp.run_pipeline(mujoco_model(sc), pipe, reference(sc), sc.q0, sc.duration, substeps=substeps,
                            push=push, noise=NOISE if noise else None, seed=seed)
    trace.scenario = sc
    trace.config = cfg
    return trace


def onset_time(trace):
    """The contact's start [s]: the first touch in MuJoCo, or the push's onset."""
    sc = trace.scenario
    if sc.push is not None:
        return sc.push[0]
    return None if trace.first_touch is None else trace.first_touch["t"]


def figures(trace):
    """Per-scenario numbers: onset [s]; detected [s] (first sample with the collision flag) and
    delay (detected - onset) [s]; crossing: first sample from the onset with |r_j| > threshold_j
    for some j, minus the onset [s] (with min_samples = 1 the flag's sample); peak_force [N]
    (contact force over the fine grid, or the push's applied force); impact_speed [m/s] (the
    first touch, MuJoCo's contact point); touch_link (1-based link number of the first touch)."""
    sc = trace.scenario
    onset = onset_time(trace)
    detected = float(trace.t[np.argmax(trace.collision)]) if trace.collision.any() else None
    over = (np.abs(trace.r) > trace.threshold).any(axis=1) & (trace.t >= (onset if onset is not None else np.inf))
    crossing = float(trace.t[np.argmax(over)]) - onset if over.any() else None
    peak = float(trace.push_norm.max()) if sc.push is not None else float(trace.force_norm.max())
    touch = trace.first_touch
    touch_link = None
    if touch is not None:
        touch_link = robot_model(sc.robot).link_names.index(touch["arm_body"]) + 1
    return {
        "onset": onset,
        "detected": detected,
        "delay": None if detected is None or onset is None else detected - onset,
        "crossing": crossing,
        "peak_force": peak,
        "impact_speed": None if touch is None else touch["speed"],
        "touch_link": touch_link,
    }


def arrays(trace):
    """A run as plain arrays for a classifier: t, q, qd (what the pipeline read), tau, r,
    threshold, state (OperationState ints), collision (bool), contact_force (per sample, N),
    push_force (per sample, N); onset [s] (first touch or push start, nan if none); label 1 for
    a collision, 0 for an intended contact; and the scenario's name, kind, robot, link."""
    sc = trace.scenario
    onset = onset_time(trace)
    return {
        "t": trace.t, "q": trace.q_meas, "qd": trace.qd_meas, "tau": trace.tau, "r": trace.r,
        "threshold": trace.threshold, "state": trace.state, "collision": trace.collision,
        "contact_force": trace.force_norm[:: trace.substeps], "push_force": trace.push_norm,
        "onset": np.nan if onset is None else onset, "label": int(sc.label == "collision"),
        "name": sc.name, "kind": sc.kind, "robot": sc.robot, "link": sc.link,
    }


def dataset(robot=None, level=CONTACT_LEVEL, noise=False, seed=0):
    """Yield arrays(run(sc, ...)) for every scenario of `robot` (None: both), thresholds at
    `level` * tau_max (None: the defaults); noise with seed + the scenario's index."""
    for i, sc in enumerate(scenarios(robot)):
        yield arrays(run(sc, base_config(sc, level), noise=noise, seed=seed + i))


# ---- the table --------------------------------------------------------------------------------------

def _ms(x):
    return "-" if x is None else f"{1e3 * x:.1f}"


def table(rows):
    """Markdown table of (scenario, figures at the defaults, figures at the contact level)."""
    lines = ["| scenario | label | kind | robot | link | nominal | detected after onset, default / contact level [ms] "
             "| crossing [ms] (contact level) | peak force [N] | first-touch speed [m/s] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for sc, fd, fc in rows:
        nominal = f"{sc.speed:.3f} m/s" if sc.kind.startswith(("impact", "creep", "clamp")) else (
            f"{sc.force:.1f} N / {sc.rise:.2f} s" if sc.push else f"{sc.force:.1f} N at {sc.speed:.3f} m/s")
        speed = "-" if fc["impact_speed"] is None else f"{fc['impact_speed']:.3f}"
        lines.append(f"| {sc.name} | {sc.label} | {sc.kind} | {sc.robot} | {sc.link} ({sc.link_name}) | {nominal} | "
                     f"{_ms(fd['delay'])} / {_ms(fc['delay'])} | {_ms(fc['crossing'])} | {fc['peak_force']:.1f} | {speed} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--all", action="store_true", help="run every scenario at the default and the contact level")
    parser.add_argument("--robot", choices=list(ROBOTS), help="only this robot")
    parser.add_argument("--noise", action="store_true", help="with sensor noise")
    args = parser.parse_args(argv)
    sets = scenarios(args.robot)
    if not args.all:
        counts = {}
        for sc in sets:
            counts[(sc.robot, sc.label, sc.kind)] = counts.get((sc.robot, sc.label, sc.kind), 0) + 1
        for key, n in sorted(counts.items()):
            print(*key, n)
        print(f"{len(sets)} scenarios; --all runs them")
        return 0
    rows, spent = [], [0.0, 0.0]
    for i, sc in enumerate(sets):
        start = time.process_time()
        fd = figures(run(sc, noise=args.noise))
        middle = time.process_time()
        fc = figures(run(sc, contact_config(sc), noise=args.noise))
        spent[0] += middle - start
        spent[1] += time.process_time() - middle
        rows.append((sc, fd, fc))
        print(f"\r{i + 1}/{len(sets)} {sc.name:32s}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    print(table(rows))
    n_def = sum(fd["detected"] is not None for _, fd, _ in rows)
    n_con = sum(fc["detected"] is not None for _, _, fc in rows)
    print(f"\n{len(rows)} scenarios; detected at the defaults (10 % of tau_max): {n_def}; at the contact level "
          f"({100 * CONTACT_LEVEL:.0f} %): {n_con}; CPU time {spent[0]:.0f} s at the defaults, {spent[1]:.0f} s at the "
          "contact level")
    for label in LABELS:
        part = [(fd, fc) for sc, fd, fc in rows if sc.label == label]
        print(f"  {label}: {len(part)}, detected at the defaults {sum(fd['detected'] is not None for fd, _ in part)}, "
              f"at the contact level {sum(fc['detected'] is not None for _, fc in part)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
