"""The real Franka Panda log (../shared/data/panda-exciting-trajectory): an exciting motion
with nothing touching the arm, irregular time stamps (0.7-8.8 ms), measured torques.

With the arm-only Panda model (no hand, as the recording most likely had), the momentum
residual must stay under the thresholds of 10 % tau_max on every joint: no false collision,
both without a friction model and with the published Panda friction (Gaz et al., RA-L 2019,
fitted to our viscous + Coulomb-tanh law in tests/data/robots/panda_friction.drive.toml).
The per-joint floor is what model error, friction and sensor noise leave on a real robot.
Without a friction model the residual reads the joint friction as an external torque opposing
the motion; the friction model takes most of that out, but not the short spike at t = 20.35 s
that sets the joint 2 and 4 peaks, and it over-compensates joint 2 (docs/observers.md).
"""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import safereflex
from conftest import REAL_ROBOTS, ROBOTS, SHARED

LOG = SHARED / "data" / "panda-exciting-trajectory"
FRICTION_FILE = ROBOTS / "panda_friction.drive.toml"
K_I = 25.0

# Gaz, Cognetti, Oliva, Robuffo Giordano, De Luca, IEEE RA-L 2019; values from the public repo
# marcocognetti/FrankaEmikaPandaDynModel (franka_model.h, get_FrictionTorque.m). Per joint:
# tau_f = phi1/(1+exp(-phi2 (qd+phi3))) - phi1/(1+exp(-phi2 phi3)).
PHI1 = np.array([0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489])
PHI2 = np.array([5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336])
PHI3 = np.array([0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526])


def gaz_friction(qd):
    return PHI1 / (1 + np.exp(-PHI2 * (qd + PHI3))) - PHI1 / (1 + np.exp(-PHI2 * PHI3))


def load_log():
    if not LOG.is_dir():
        pytest.fail(f"the real-robot log is missing: expected it at {LOG} (shared/ beside the repository)")
    read = lambda name, cols: np.loadtxt(LOG / f"exciting_traj_{name}.txt").reshape(-1, cols)
    t = read("time", 1)[:, 0]
    return t, read("positions", 7), read("velocity", 7), read("torques", 7)


def panda():
    path, base, tip = REAL_ROBOTS["panda"]
    return safereflex.RobotModel.from_urdf(path, base_link=base, tip_link=tip)


def residual(model, log):
    t, q, qd, tau = log
    return safereflex.momentum_residual(model, q, qd, tau, t=t, K_I=K_I, torque="sampled")


def sign_correlation(r, qd):
    return np.array([np.corrcoef(r[:, j], np.sign(qd[:, j]))[0, 1] for j in range(r.shape[1])])


@pytest.fixture(scope="module")
def log():
    return load_log()


@pytest.fixture(scope="module")
def runs(log):
    """Residuals (N, 7) without and with the friction model, and the models."""
    plain = panda()
    with_friction = plain.with_drive_file(FRICTION_FILE)
    return {"plain": plain, "friction": with_friction,
            "r0": residual(plain, log), "r1": residual(with_friction, log)}


def test_no_false_collision_on_the_real_panda_log(log, runs):
    t, q, qd, tau = log
    assert q.shape == (len(t), 7) and np.all(np.diff(t) > 0)
    threshold = 0.1 * runs["plain"].tau_max
    floor0 = np.abs(runs["r0"]).max(axis=0)
    floor1 = np.abs(runs["r1"]).max(axis=0)
    print("\njoint  floor no friction [N m] (/10% tau_max)  floor with friction [N m] (/10% tau_max)"
          "  with/without  10% tau_max")
    for j in range(7):
        print(f"  {j + 1}    {floor0[j]:6.3f} ({floor0[j] / threshold[j]:.3f})"
              f"                  {floor1[j]:6.3f} ({floor1[j] / threshold[j]:.3f})"
              f"                    {floor1[j] / floor0[j]:.3f}        {threshold[j]:.1f}")
    assert np.all(floor0 < threshold), floor0 / threshold
    assert np.all(floor1 < threshold), floor1 / threshold
    assert floor0.max() > 0.1 and floor1.max() > 0.1, "a real log has a floor: the residual did run on the data"


def test_friction_model_lowers_the_floor(log, runs):
    r0, r1 = runs["r0"], runs["r1"]
    floor_ratio = np.abs(r1).max(axis=0) / np.abs(r0).max(axis=0)
    rms_ratio = np.sqrt((r1**2).mean(axis=0) / (r0**2).mean(axis=0))
    print("\nfloor with/without friction:", np.array2string(floor_ratio, precision=3))
    print("rms   with/without friction:", np.array2string(rms_ratio, precision=3))
    # measured: floor 0.87 0.88 0.84 0.97 0.72 0.69 0.65, rms 0.83 0.97 0.82 0.57 0.47 0.58 0.23
    assert np.all(floor_ratio < 1.0), floor_ratio  # worse nowhere (joint 4: only 3 % lower)
    assert np.all(floor_ratio[4:] < 0.8), floor_ratio  # the wrist, where friction is most of the floor
    assert np.all(rms_ratio < 1.0), rms_ratio
    assert np.all(rms_ratio[3:] < 0.7), rms_ratio


def test_residual_reads_the_unmodelled_friction(log, runs):
    qd = log[2]
    r0, r1 = runs["r0"], runs["r1"]
    c0, c1 = sign_correlation(r0, qd), sign_correlation(r1, qd)
    # r1 - r0 is the observer's low-passed image of the model friction; how much of it is in r0:
    lp_friction = r1 - r0
    seen = -np.einsum("ij,ij->j", r0, lp_friction) / np.einsum("ij,ij->j", lp_friction, lp_friction)
    print("\ncorr(r, sign qd) without friction:", np.array2string(c0, precision=3))
    print("corr(r, sign qd) with friction:   ", np.array2string(c1, precision=3))
    print("-<r0, LP tau_f>/|LP tau_f|^2:       ", np.array2string(seen, precision=3))
    # Without the model the residual opposes the motion (r = tau_K = -tau_f), and it holds about
    # the published friction: measured 1.05 0.62 0.83 0.97 0.84 1.07 1.02 of it.
    assert np.all((seen > 0.5) & (seen < 1.3)), seen
    # Joint 2 is the exception: its residual is mostly model error (corr -0.28 only) and the
    # published level over-compensates it (corr +0.35 with friction), so it is left out here.
    joints = [0, 2, 3, 4, 5, 6]
    assert np.all(c0[joints] < -0.45), c0  # measured -0.62 -0.56 -0.78 -0.90 -0.81 -0.94
    assert np.all(np.abs(c1[joints]) < 0.25), c1  # measured -0.09 0.16 0.04 0.17 -0.03 -0.05


def test_drive_file_matches_the_published_friction(log):
    qd = log[2]
    m = panda().with_drive_file(FRICTION_FILE)
    ours = safereflex.friction_torque(m, qd)  # the library's law with the drive file's parameters
    theirs = gaz_friction(qd)
    assert np.allclose(gaz_friction(np.zeros(7)), 0.0, atol=1e-15)  # the offset makes tau_f(0) = 0
    err = ours - theirs
    rms, worst = np.sqrt((err**2).mean(axis=0)), np.abs(err).max(axis=0)
    print("\nfit error over the log's velocities, rms [N m]:", np.array2string(rms, precision=3))
    print("                                    max [N m]:", np.array2string(worst, precision=3))
    # measured rms 0.021 0.043 0.062 0.049 0.037 0.025 0.005, max 0.034 ... 0.105 (joint 3)
    assert np.all(rms < 0.07) and np.all(worst < 0.12), (rms, worst)
    assert np.all(rms < 0.25 * np.sqrt((theirs**2).mean(axis=0)))


def test_urdf_dynamics_tags_are_not_the_friction(log, runs, tmp_path):
    """panda.urdf's <dynamics damping friction mu_viscous mu_coulomb> are the same on all joints.
    As a friction model, the standard damping/friction change nothing and mu_viscous = 16 N m s/rad
    gives false collisions on every joint: placeholders, not identified values."""
    joints = [j for j in ET.parse(REAL_ROBOTS["panda"][0]).getroot().iter("joint") if j.get("type") == "revolute"]
    dyn = [j.find("dynamics").attrib for j in joints]
    assert len(dyn) == 7 and all(d == dyn[0] for d in dyn), dyn
    threshold = 0.1 * runs["plain"].tau_max
    floor0 = np.abs(runs["r0"]).max(axis=0)
    floors = {}
    for name, viscous, coulomb in (("damping/friction", "damping", "friction"),
                                   ("mu_viscous/mu_coulomb", "mu_viscous", "mu_coulomb")):
        path = tmp_path / f"{viscous}.drive.toml"
        text = ['format = "safereflex-drive-1"']
        for j, d in zip(joints, dyn):
            text += [f"[joints.{j.get('name')}]", "gear_ratio = 100.0", "B = 0.5", "K = 7000.0", "D = 1.0",
                     f"friction_viscous = {float(d[viscous])!r}", f"friction_coulomb = {float(d[coulomb])!r}"]
        path.write_text("\n".join(text) + "\n")
        floors[name] = np.abs(residual(runs["plain"].with_drive_file(path), log)).max(axis=0)
        print(f"\nURDF {name} = {dyn[0][viscous]}/{dyn[0][coulomb]}: floor [N m]",
              np.array2string(floors[name], precision=3),
              "/ 10% tau_max", np.array2string(floors[name] / threshold, precision=2))
    assert np.allclose(floors["damping/friction"], floor0, rtol=0.01)
    assert np.all(floors["mu_viscous/mu_coulomb"] > 1.5 * threshold)
