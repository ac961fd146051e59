"""Contact localisation (docs/localization.md) against MuJoCo's contact data (issue 15).

The Panda of tests/data/robots/panda.urdf runs in MuJoCo with its own collision envelope as
contact geoms (mujoco_plant.mujoco_model(collision=True)): the same cylinders and spheres that
safereflex samples for its candidates, so MuJoCo's contact point is the truth on the surface
safereflex searches. A probe (a 1 cm mocap sphere) touches a random point of the outer surface
of link L (2..7), off the 2 cm candidate grid, moving against the outward normal tilted by up to
20 deg (inside the friction cone):

  push:   it touches at 5 cm/s, then presses force-controlled (Probe): the force rises to 10-40 N
          over 0.1-0.3 s and is held, following the arm as the reflex moves it, as a hand;
  impact: it hits at 0.3-1 m/s (a stiff contact, solref 5 ms): the force spikes; then it holds
          10-30 N against the arm.
Every force is at least what makes 2 x the contact level on some joint (detected) and 2 x the
isolation level (0.3 % of tau_max) on the contact link's own joint; points that would need over
60 N are not used (a force nearly through that joint's axis: no method can then tell the link
from the one before); scenarios.unobservable counts them per link. That is judged before the run,
for the force the probe plans; what the contact holds can be far less on the joint (own_joint_torque),
so a run whose own joint never carries its isolation level in MuJoCo's contact force is left out
of the set after it ran and replaced by the next usable draw of the same link and kind (the table
reports how many, and how they fared). Isolation (15) for localisation
uses that lower level: the detection threshold decides that a contact happened (above the
model's error), the joints that carry it show far below it.

The arm holds a random posture near the Panda's home under the RigidPipeline (PD gains of
contact_scenarios, the default reaction: the reflex moves the arm away, the push follows it),
with the residual at K_I = 50 and the contact level (3 % of tau_max) for detection. The estimate is the one
localize_contact(temporal=True) holds 200 ms after the onset (the first touch): its fits
accumulated over the samples with a joint over threshold since the onset, on the link isolation
(15) gives; the truth is MuJoCo's contact point at that sample (or the last one in contact, for
an impact that has ended), moved from the middle of the penetration onto the arm's surface, in
the link frame. Reported per link: the point error (median, 90th percentile), the correct-link
rate, how often the right link is among the candidate links (those that fit as well: the
residual cannot tell them apart) and how often the answer is flagged link-ambiguous, the force
error against the contact force low-passed as the residual sees it (K_I), and the same with the
sensor noise (1e-5 rad, 1e-3 rad/s).

    .venv/bin/python tests/python/localization_eval.py                 # clean and noisy, the table
    .venv/bin/python tests/python/localization_eval.py --clean --per-link 4
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
import sys
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import contact_scenarios as cs  # noqa: E402

import safereflex  # noqa: E402
from safereflex import mujoco_plant as mp  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "tests" / "data" / "robots" / "panda.urdf"
SEED = 15
K_I = 50.0
LEVEL = cs.CONTACT_LEVEL
ISOLATION = 0.003      # the joints that carry the contact: |r_j| over 0.3 % of tau_max (a tenth of LEVEL)
NOISE = cs.NOISE
AFTER = 0.2            # the estimate this long after the onset [s]
PROBE_RADIUS = 0.01    # [m]
KINDS = ("push", "impact")
SETTINGS = {}          # localize_contact's keyword options
HOME = cs.ROBOTS["panda"]["home"]
PUSH_CONTACT = mp.SoftContact(solref=(0.02, 1.0), solimp=(0.01, 0.95, 0.01, 0.5, 2.0))
IMPACT_CONTACT = mp.SoftContact(solref=(0.005, 1.0), solimp=(0.5, 0.95, 0.005, 0.5, 2.0))


@dataclasses.dataclass
class Scenario:
    """One localisation run: kind, link (1-based), the true point and outward normal on it (URDF
    link frame), the posture q0, the probe's path (start (3,) world, unit direction, approach
    speed [m/s], start time t0 [s]), the force it then holds (force [N], reached over rise [s]),
    and a name."""

    name: str
    kind: str
    link: int
    point: np.ndarray
    normal: np.ndarray
    q0: np.ndarray
    start: np.ndarray
    direction: np.ndarray
    speed: float
    force: float
    rise: float
    t0: float
    duration: float


class Probe:
    """The probe's path, force-controlled as a hand: it approaches along `direction` at `speed`
    from t0; once touching, an admittance moves it so that the contact's force along `direction`
    follows the target (rising linearly to `force` over `rise`, then held):
    ds/dt = (F_target - F) / ADMITTANCE. MuJoCo's contact stiffness grows with the link's
    effective mass (huge near the base), so a probe driven by position alone would press a
    proximal link with kN; this one presses with what a hand would."""

    ADMITTANCE = 100.0  # [N s/m]

    def __init__(self, sc, m):
        import mujoco
        self.sc, self.m = sc, m
        self.geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "probe")
        self.s, self.t, self.touch = 0.0, None, None
        self.out6 = np.zeros(6)

    def force_along(self, d):
        """The arm's force on the probe along the probe's direction of motion [N] (>= 0)."""
        import mujoco
        total = np.zeros(3)
        for k in range(d.ncon):
            c = d.contact[k]
            if self.geom not in (c.geom1, c.geom2):
                continue
            mujoco.mj_contactForce(self.m, d, k, self.out6)
            f = c.frame.reshape(3, 3).T @ self.out6[:3]  # on geom2
            total += f if c.geom2 == self.geom else -f
        return float(-total @ self.sc.direction)

    def __call__(self, t, d):
        sc = self.sc
        h = 0.0 if self.t is None else t - self.t
        self.t = t
        if t >= sc.t0:
            F = self.force_along(d)
            if self.touch is None and F > 0.0:
                self.touch = t
            if self.touch is None:
                self.s += sc.speed * h
            else:
                target = sc.force * min(1.0, (t - self.touch) / sc.rise)
                self.s += (target - F) / self.ADMITTANCE * h
        return (sc.start + self.s * sc.direction)[None, :]


@lru_cache(maxsize=None)
def model():
    return safereflex.RobotModel.from_urdf(URDF, base_link="panda_link0", tip_link="panda_link8")


@lru_cache(maxsize=None)
def fine_surface(i):
    """Points off the 2 cm grid to touch: the surface sampled at 7 mm."""
    return model().with_surface_spacing(0.007).surface(i)


def rotation(q, i):
    m = model()
    o = safereflex.point_position(m, q, i, np.zeros(3))
    return np.column_stack([safereflex.point_position(m, q, i, e) - o for e in np.eye(3)])


def _tilted(rng, n, max_angle):
    """-n tilted by a random angle up to max_angle about a random axis normal to n."""
    a = np.cross(n, rng.normal(size=3))
    a /= np.linalg.norm(a)
    th = rng.uniform(0.0, max_angle)
    d = -n * np.cos(th) + np.cross(a, n) * np.sin(th)
    return d / np.linalg.norm(d)


def _bare():
    return mp.mujoco_model(URDF, collision=True)


def _first_hit(m, d, start, direction):
    """(body name, distance) of the first arm geom along the ray, or (None, inf)."""
    import mujoco
    geomid = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(m, d, start, direction, None, 1, -1, geomid)
    if dist < 0 or geomid[0] < 0:
        return None, np.inf
    return m.body(m.geom_bodyid[geomid[0]]).name, dist


def scenarios(per_link=8, seed=SEED, first=0):
    """per_link runs of each kind on each of links 2..7, deterministic (numbered from first)."""
    import mujoco
    rng = np.random.default_rng(seed)
    m = _bare()
    d = mujoco.MjData(m)
    sm = model()
    out = []
    unobservable = {}  # per link: points drawn and left out, their own joint would not see the force
    for link in range(2, 8):
        i = link - 1
        S = fine_surface(i)
        for kind in KINDS:
            made, tries = 0, 0
            while made < per_link:
                tries += 1
                if tries > 4000:
                    raise RuntimeError(f"link {link} {kind}: found only {made} usable points in 4000 draws")
                q0 = np.clip(HOME + rng.uniform(-0.4, 0.4, 7), 0.9 * sm.q_min, 0.9 * sm.q_max)
                k = rng.integers(len(S["points"]))
                p, n = S["points"][k], S["normals"][k]
                R = rotation(q0, i)
                pw = safereflex.point_position(sm, q0, i, p)
                nw = R @ n
                direction = _tilted(rng, nw, np.radians(20.0))
                start = pw - direction * (0.02 + PROBE_RADIUS)  # probe surface 2 cm from the point
                if start[2] < 0.1 or pw[2] < 0.1:
                    continue  # keep off the floor and the base
                d.qpos[:] = q0
                mujoco.mj_forward(m, d)
                # the point must be the first thing the probe's path meets (ray from 20 cm out)
                ray0 = pw - direction * 0.2
                body, dist = _first_hit(m, d, ray0, direction)
                if body != f"panda_link{link}" and not (link == 7 and body == "panda_link8"):
                    continue
                if abs(dist - 0.2) > 0.004:
                    continue  # another part of the link (or a crease) lies in front of the point
                # the probe's sphere must not touch another link on the way (offset rays)
                clear = True
                side = np.cross(direction, rng.normal(size=3))
                side /= np.linalg.norm(side)
                for off in (side, np.cross(direction, side)):
                    for sgn in (1, -1):
                        b2, _ = _first_hit(m, d, ray0 + sgn * PROBE_RADIUS * off, direction)
                        if b2 is not None and b2 != f"panda_link{link}" and not (link == 7 and b2 == "panda_link8"):
                            clear = False
                if not clear:
                    continue
                # the force must be detected (2 x the contact level on some joint) and show on the
                # contact link's own joint (2 x the isolation level): a force through that joint's
                # axis leaves its torque zero, and then no method can tell the link from the one
                # before; at most 60 N
                Jp = safereflex.point_jacobian(sm, q0, i, p)[3:]
                per_newton = np.abs(Jp.T @ direction)
                need = max(2.0 * np.min(LEVEL * sm.tau_max / np.maximum(per_newton, 1e-12)),
                           2.0 * ISOLATION * sm.tau_max[i] / max(per_newton[i], 1e-12))
                if need > 60.0:
                    unobservable[link] = unobservable.get(link, 0) + 1
                    continue
                if kind == "push":
                    speed, force, rise = 0.05, max(rng.uniform(10.0, 40.0), need), rng.uniform(0.1, 0.3)
                else:
                    speed, force, rise = rng.uniform(0.3, 1.0), max(rng.uniform(10.0, 30.0), need), 0.01
                t0 = 0.05
                onset = t0 + 0.02 / speed
                out.append(Scenario(f"panda-{kind}-L{link}-{first + made:02d}", kind, link, p, n, q0, start, direction,
                                    speed, force, rise, t0, onset + AFTER + 0.02))
                made += 1
    scenarios.unobservable = unobservable
    return out


def mujoco_model(sc):
    def edit(spec):
        body = spec.worldbody.add_body()
        body.name = "probe"
        body.mocap = True
        body.pos = sc.start
        g = mp.add_geom(body, "sphere", PROBE_RADIUS, role="obstacle",
                        contact=PUSH_CONTACT if sc.kind == "push" else IMPACT_CONTACT, name="probe")
        g.priority = cs.OBSTACLE_PRIORITY
    return mp.mujoco_model(URDF, edit, collision=True)


def config(sc):
    sm = model()
    cfg = safereflex.RigidPipelineConfig.defaults(sm)
    cfg.guidance.enabled = False
    mii = np.diag(safereflex.Dynamics(sm).mass_matrix(sc.q0))
    cfg.K_P = cs.OMEGA**2 * mii
    cfg.K_D = 2.0 * cs.OMEGA * mii
    cfg.K_P_hold, cfg.K_D_hold = cfg.K_P, cfg.K_D
    cfg.D_reflex = cfg.K_D
    cfg.K_I = np.full(7, K_I)
    cfg.detection.r_low = LEVEL * sm.tau_max
    return cfg


def _truth(m, d):
    """(point on the arm's surface (3,) world, force on the arm (3,) world) of the arm/probe
    contact: the deepest contact's point moved from the middle of the penetration onto the arm,
    the force summed over the contacts; None without contact."""
    import mujoco
    out6 = np.zeros(6)
    total, point, deepest = np.zeros(3), None, np.inf
    probe = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "probe")
    for k in range(d.ncon):
        c = d.contact[k]
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        if probe not in (b1, b2):
            continue
        arm_first = b1 != probe
        normal = c.frame[:3] * (1.0 if arm_first else -1.0)  # from the arm into the probe
        mujoco.mj_contactForce(m, d, k, out6)
        f = c.frame.reshape(3, 3).T @ out6[:3]  # on geom2, world frame
        total += -f if arm_first else f
        if c.dist < deepest:
            deepest = c.dist
            point = c.pos + 0.5 * abs(c.dist) * normal
    return (point, total) if point is not None else None


@lru_cache(maxsize=None)
def residual_noise():
    """The residual's standard deviation per joint (7,) [N m] with the sensor noise and no
    contact: a 1 s hold at HOME, as a user measures it from a no-contact log."""
    sm = model()
    sc = Scenario("noise", "push", 2, np.zeros(3), np.zeros(3), HOME, np.array([0.0, 0.0, 3.0]), np.array([0, 0, 1.0]),
                  0.0, 0.0, 1.0, 0.0, 1.0)
    pipe = safereflex.RigidPipeline(sm, config(sc))
    tr = mp.run_pipeline(mujoco_model(sc), pipe, lambda t: (HOME, np.zeros(7), np.zeros(7)), HOME, 1.0,
                         substeps=cs.SUBSTEPS, noise=NOISE, seed=99, mocap=lambda t, d: sc.start[None, :])
    return tr.r[100:].std(axis=0)


def localization_settings(noise):
    """localize_contact's options: isolation over 0.3 % of tau_max, or over 4 x the residual's
    noise where that is higher; with noise, the fits weighed by the measured noise."""
    sm = model()
    if not noise:
        return dict(threshold=ISOLATION * sm.tau_max)
    sigma = residual_noise()
    return dict(threshold=np.maximum(ISOLATION * sm.tau_max, 4.0 * sigma), residual_noise=sigma)


def run(sc, noise=False, seed=0):
    """Simulate sc; returns the row of figures (dict)."""
    import mujoco
    m = mujoco_model(sc)
    sm = model()
    cfg = config(sc)
    pipe = safereflex.RigidPipeline(sm, cfg)
    hold = lambda t: (sc.q0, np.zeros(7), np.zeros(7))  # noqa: E731
    probe = Probe(sc, m)
    path = []  # the probe's position at each sample, for the truth below

    def mocap(t, d):
        pos = probe(t, d)
        path.append((t, pos))
        return pos
    trace = mp.run_pipeline(m, pipe, hold, sc.q0, sc.duration, substeps=cs.SUBSTEPS,
                            noise=NOISE if noise else None, seed=seed, mocap=mocap)
    at_sample = {round(t / trace.dt): pos for t, pos in path}
    # truth per sample: replay MuJoCo's kinematics from the recorded q and the probe's path
    d = mujoco.MjData(m)
    N = len(trace.t)
    truth_p = np.full((N, 3), np.nan)
    truth_f = np.zeros((N, 3))
    for k in range(N):
        d.qpos[:] = trace.q[k]
        d.qvel[:] = trace.qd[k]
        d.mocap_pos[:] = at_sample.get(k, at_sample[max(j for j in at_sample if j <= k)])
        d.qfrc_applied[:] = trace.tau[k]
        mujoco.mj_forward(m, d)
        got = _truth(m, d)
        if got is not None:
            truth_p[k], truth_f[k] = got
    touching = np.isfinite(truth_p[:, 0])
    if not touching.any():
        return dict(name=sc.name, kind=sc.kind, link=sc.link, touched=False)
    onset = int(np.argmax(touching))
    at = min(N - 1, onset + int(round(AFTER / trace.dt)))
    q_used = trace.q_meas
    est = safereflex.localize_contact(sm, q_used[onset:at + 1], trace.r[onset:at + 1], temporal=True,
                                      **{**localization_settings(noise), **SETTINGS})
    found = np.flatnonzero(est["link"] >= 0)
    own = own_joint_torque(sm, trace.q, truth_p, truth_f, sc.link - 1, 1.0 - np.exp(-K_I * trace.dt), onset, at)
    row = dict(name=sc.name, kind=sc.kind, link=sc.link, touched=True, detected=bool(trace.collision.any()),
               own_torque=own, observable=own >= ISOLATION * sm.tau_max[sc.link - 1])
    if found.size == 0:
        row.update(found=False)
        return row
    j = found[-1]  # the estimate held at `at`: the last sample with a contact on record
    k = onset + j
    last_touch = k if touching[k] else int(np.flatnonzero(touching[:k + 1])[-1])
    link_est = int(est["link"][j])
    i = sc.link - 1
    R = rotation(trace.q[last_touch], i)
    o = safereflex.point_position(sm, trace.q[last_touch], i, np.zeros(3))
    p_true = R.T @ (truth_p[last_touch] - o)
    # the force the residual carries: the contact force low-passed at K_I
    a = 1.0 - np.exp(-K_I * trace.dt)
    f_lp = np.zeros(3)
    for kk in range(k + 1):
        f_lp += a * (truth_f[kk] - f_lp)
    row.update(found=True, link_est=link_est + 1, correct_link=link_est == i,
               link_ambiguous=bool(est["link_ambiguous"][j]), among_candidates=bool(est["candidate_links"][j][i]),
               error=float(np.linalg.norm(est["point"][j] - p_true)) if link_est == i else np.nan,
               force_error=float(np.linalg.norm(est["force"][j] - f_lp) / max(np.linalg.norm(f_lp), 1e-9)),
               force=float(np.linalg.norm(f_lp)), ambiguous=bool(est["ambiguous"][j]),
               samples_used=int(j + 1), seconds_after=float((k - onset) * trace.dt), p_true=p_true)
    return row


def own_joint_torque(sm, q, truth_p, truth_f, i, a, onset, last):
    """The largest torque [N m] that MuJoCo's contact force puts on the contact link's own joint
    i over onset..last, low-passed as the residual sees it (a = 1 - exp(-K_I dt)): J_p^T f at
    MuJoCo's contact point. The scenario's filter asks 2 x the isolation level of the force it
    plans, along the probe's tilted path; what the contact holds can be far less. A cylinder about
    that joint's own axis takes a force through the axis unless friction turns it, and the
    friction MuJoCo holds need not lie across the axis (docs/localization.md). Below the isolation level
    on its own joint, isolation (15) at that level never names the link, and the residual tells it
    from the one before only through the other joints: evaluate leaves such a run out of the set
    and replaces it (a criterion on MuJoCo's truth alone, not on the localiser's answer; the
    runs left out stay in the list and are reported)."""
    tau, peak = 0.0, 0.0
    for kk in range(last + 1):
        t = 0.0
        if kk >= onset and np.isfinite(truth_p[kk, 0]):
            R = rotation(q[kk], i)
            pl = R.T @ (truth_p[kk] - safereflex.point_position(sm, q[kk], i, np.zeros(3)))
            t = float(safereflex.point_jacobian(sm, q[kk], i, pl)[3:, i] @ truth_f[kk])
        tau += a * (t - tau)
        peak = max(peak, abs(tau))
    return peak


def _run(args):
    sc, noise, seed = args
    return run(sc, noise, seed)


def evaluate(per_link=8, noise=False, seed=0, processes=2, progress=True, like=None):
    """The set's rows: per_link runs of each kind on each link whose own joint carries its
    isolation level in MuJoCo's contact force (row["observable"]), the others replaced by spare
    draws (kept in the list with row["in_set"] False); like: the rows of an earlier pass, whose
    runs (in the set or not) are run again instead (the noisy pass on the clean pass's set)."""
    by_name = {}

    def draws(round_):  # the set (round 0), then spare draws of every link and kind
        scs = scenarios(per_link, seed=SEED + round_, first=per_link * round_)
        by_name.update((sc.name, sc) for sc in scs)
        return scs

    rows, t, done = [], time.time(), [0]
    with multiprocessing.get_context("fork").Pool(processes) as pool:
        def run_all(scs):
            jobs = [(sc, noise, seed + len(rows) + k) for k, sc in enumerate(scs)]
            for row in pool.imap(_run, jobs):
                rows.append(row)
                done[0] += 1
                if progress and done[0] % 10 == 0:
                    print(f"  {done[0]} runs ({time.time() - t:.0f} s)", file=sys.stderr, flush=True)
        if like is not None:
            wanted = [r["name"] for r in like]
            rounds = 1 + max(int(n.rsplit("-", 1)[1]) // per_link for n in wanted)
            for k in range(rounds):
                draws(k)
            run_all([by_name[n] for n in wanted])
            keep = {r["name"]: r.get("in_set", True) for r in like}
            for row in rows:
                row["in_set"] = keep[row["name"]]
        else:
            run_all(draws(0))
            for row in rows:
                row["in_set"] = bool(row.get("observable", True))
            for round_ in range(1, 11):
                kept = {}
                for row in rows:
                    if row["in_set"]:
                        kept[row["link"], row["kind"]] = kept.get((row["link"], row["kind"]), 0) + 1
                need = {g: per_link - kept.get(g, 0) for g in ((link, kind) for link in range(2, 8) for kind in KINDS)}
                if not any(need.values()):
                    break
                # as many spares of each group as it lacks, the next ones in their order
                spares = [sc for sc in draws(round_) if need[sc.link, sc.kind] > 0]
                todo = []
                for sc in spares:
                    if need[sc.link, sc.kind] > 0:
                        todo.append(sc)
                        need[sc.link, sc.kind] -= 1
                start = len(rows)
                run_all(todo)
                for row in rows[start:]:
                    row["in_set"] = bool(row.get("observable", True))
    if progress:
        print(f"  {done[0]} runs ({time.time() - t:.0f} s)\n", file=sys.stderr)
    return rows


def table(rows):
    """Per link, over the set (rows in_set): runs, correct link, point error median / p90 [cm],
    force error median."""
    rows = [r for r in rows if r.get("in_set", True)]
    out = {}
    for link in range(2, 8):
        rs = [r for r in rows if r["link"] == link and r.get("found")]
        all_rs = [r for r in rows if r["link"] == link]
        err = np.array([r["error"] for r in rs if r["correct_link"]])
        ferr = np.array([r["force_error"] for r in rs if r["correct_link"]])
        out[link] = dict(runs=len(all_rs), found=len(rs), correct=sum(r["correct_link"] for r in rs),
                         among=sum(r["among_candidates"] for r in rs),
                         flagged=sum(r["link_ambiguous"] for r in rs),
                         median=float(np.median(err)) if err.size else np.nan,
                         p90=float(np.percentile(err, 90)) if err.size else np.nan,
                         force_median=float(np.median(ferr)) if ferr.size else np.nan)
    return out


def print_table(rows, title, out=sys.stdout):
    t = table(rows)
    print(f"\n{title}", file=out)
    print("| link | runs | correct link | among the candidate links | link ambiguous | point error median | p90 | "
          "force error median |", file=out)
    print("|---|---|---|---|---|---|---|---|", file=out)
    for link, v in t.items():
        print(f"| {link} | {v['runs']} | {v['correct']}/{v['runs']} | {v['among']}/{v['runs']} | {v['flagged']}/{v['runs']} | "
              f"{100 * v['median']:.2f} cm | {100 * v['p90']:.2f} cm | {100 * v['force_median']:.0f} % |", file=out)
    n = sum(v["runs"] for v in t.values())
    c = sum(v["correct"] for v in t.values())
    a = sum(v["among"] for v in t.values())
    print(f"correct link: {c}/{n} = {100 * c / max(n, 1):.1f} %; the right link among the candidates (the links that fit "
          f"as well): {a}/{n} = {100 * a / max(n, 1):.1f} %", file=out)
    out_ = [r for r in rows if not r.get("in_set", True)]
    if out_:
        print(f"left out and replaced: {len(out_)} runs whose own joint never carried its isolation level in MuJoCo's "
              f"contact force ({sum(r.get('correct_link', False) for r in out_)} of them given the right link, "
              f"{sum(r.get('among_candidates', False) for r in out_)} with the right link among the candidates): "
              + ", ".join(f"{r['name'][6:]} ({r['own_torque']:.3f} N m)" for r in out_), file=out)
    rows = [r for r in rows if r.get("in_set", True)]
    for kind in KINDS:
        e = np.array([r["error"] for r in rows if r["kind"] == kind and r.get("found") and r["correct_link"]])
        if e.size:
            print(f"{kind}: median {100 * np.median(e):.2f} cm, p90 {100 * np.percentile(e, 90):.2f} cm over {e.size}",
                  file=out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--per-link", type=int, default=8, help="runs of each kind per link (default 8)")
    ap.add_argument("--clean", action="store_true", help="only the runs without sensor noise")
    ap.add_argument("--processes", type=int, default=2)
    a = ap.parse_args(argv)
    clean = None
    for noise in ([False] if a.clean else [False, True]):
        rows = evaluate(a.per_link, noise=noise, processes=a.processes, like=clean)
        clean = clean or rows
        print_table(rows, "with sensor noise (1e-5 rad, 1e-3 rad/s), the same runs" if noise else "clean")
    return 0


if __name__ == "__main__":
    sys.exit(main())
