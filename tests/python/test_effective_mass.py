"""safereflex.effective_mass (issue 17, ISO/TS 15066's m_R): against Pinocchio (an independent
implementation: its CRBA and the frame Jacobian of an operational frame at the point) to 1e-9,
batch over q equal to one call per q, and bad input named."""

import numpy as np
import pinocchio as pin
import pytest

import safereflex
from conftest import REAL_ROBOTS, load, random_states, rel_err
from test_identification import PinocchioPoints


@pytest.mark.parametrize("name", list(REAL_ROBOTS))
def test_effective_mass_matches_pinocchio(name):
    model = load(name)
    ref = PinocchioPoints(name, model)
    rng = np.random.default_rng(3)
    worst = 0.0
    for q, _, _ in random_states(model, 6, 17):
        for link in range(1, model.dof):
            point, u = rng.uniform(-0.1, 0.1, 3), rng.normal(size=3)
            M = pin.crba(ref.pm, ref.pm.createData(), q).copy()
            M = np.triu(M) + np.triu(M, 1).T
            Jp = ref.jacobian(q, link, point)[3:]  # (angular; linear): the linear rows
            v = Jp.T @ (u / np.linalg.norm(u))
            expected = 1.0 / (v @ np.linalg.solve(M, v))
            worst = max(worst, rel_err(safereflex.effective_mass(model, q, link, point, u), expected))
    print(f"{name}: effective mass vs Pinocchio {worst:.1e}")
    assert worst < 1e-9


def test_batch_over_q_and_bad_input():
    model = load("panda")
    Q = np.array([q for q, _, _ in random_states(model, 5, 2)])
    u, point = np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 0.1])
    batch = safereflex.effective_mass(model, Q, 6, point, u)
    assert batch.shape == (5,)
    assert np.array_equal(batch, [safereflex.effective_mass(model, q, 6, point, u) for q in Q])
    assert isinstance(safereflex.effective_mass(model, Q[0], "panda_link7", point, u), float)
    with pytest.raises(ValueError, match="direction"):
        safereflex.effective_mass(model, Q[0], 6, point, np.zeros(3))
    with pytest.raises(ValueError, match="link"):
        safereflex.effective_mass(model, Q[0], 9, point, u)
