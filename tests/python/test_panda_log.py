"""The real Franka Panda log (../shared/data/panda-exciting-trajectory): an exciting motion
with nothing touching the arm, irregular time stamps (0.7-8.8 ms), measured torques.

With the arm-only Panda model (no hand, as the recording most likely had), the momentum
residual must stay under the thresholds of 10 % tau_max on every joint: no false collision.
The per-joint floor is what model error, friction and sensor noise leave on a real robot.
"""

import numpy as np
import pytest

import safereflex
from conftest import REAL_ROBOTS, SHARED

LOG = SHARED / "data" / "panda-exciting-trajectory"


def load_log():
    if not LOG.is_dir():
        pytest.fail(f"the real-robot log is missing: expected it at {LOG} (shared/ beside the repository)")
    read = lambda name, cols: np.loadtxt(LOG / f"exciting_traj_{name}.txt").reshape(-1, cols)
    t = read("time", 1)[:, 0]
    return t, read("positions", 7), read("velocity", 7), read("torques", 7)


def test_no_false_collision_on_the_real_panda_log():
    t, q, qd, tau = load_log()
    assert q.shape == (len(t), 7) and np.all(np.diff(t) > 0)
    path, base, tip = REAL_ROBOTS["panda"]
    model = safereflex.RobotModel.from_urdf(path, base_link=base, tip_link=tip)
    r = safereflex.momentum_residual(model, q, qd, tau, t=t, K_I=25.0, torque="sampled")
    floor = np.abs(r).max(axis=0)
    margin = floor / (0.1 * model.tau_max)
    print("residual floor [N m]:", np.array2string(floor, precision=3))
    print("floor / (10% tau_max):", np.array2string(margin, precision=3))
    assert np.all(margin < 1.0), margin
    assert floor.max() > 0.1, "a real log has a floor: the residual did run on the data"
