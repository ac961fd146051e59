"""Every dynamics term against Pinocchio, an independent library reading the same URDF.

Done-when of the foundation issue: relative error <= 1e-9 for M, g, C qd, C^T qd, p, T,
RNEA and forward dynamics on three real robots (Panda, UR5, xArm7) and the built-ins.
"""

import numpy as np
import pinocchio as pin
import pytest

import safereflex
from conftest import ALL_ROBOTS, load, random_states, rel_err, robot_source

TOL = 1e-9


def pinocchio_model(name):
    path, base, tip = robot_source(name)
    model = pin.buildModelFromUrdf(str(path))
    return model, model.createData()


def pinocchio_terms(pm, pd, q, qd, qdd):
    M = pin.crba(pm, pd, q).copy()
    M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
    C = pin.computeCoriolisMatrix(pm, pd, q, qd).copy()
    g = pin.computeGeneralizedGravity(pm, pd, q).copy()
    tau = pin.rnea(pm, pd, q, qd, qdd).copy()
    return {
        "M": M, "g": g, "c": C @ qd, "ct": C.T @ qd, "p": M @ qd,
        "T": pin.computeKineticEnergy(pm, pd, q, qd),
        "U": pin.computePotentialEnergy(pm, pd, q),
        "tau": tau, "qdd_fd": pin.aba(pm, pd, q, qd, tau).copy(),
    }


def our_terms(dyn, q, qd, qdd):
    tau = dyn.inverse_dynamics(q, qd, qdd)
    return {
        "M": dyn.mass_matrix(q), "g": dyn.gravity(q), "c": dyn.coriolis(q, qd),
        "ct": dyn.coriolis_transpose(q, qd), "p": dyn.momentum(q, qd),
        "T": dyn.kinetic_energy(q, qd), "U": dyn.potential_energy(q),
        "tau": tau, "qdd_fd": dyn.forward_dynamics(q, qd, tau),
    }


def worst_errors(name, count=25, seed=11):
    model = load(name)
    pm, pd = pinocchio_model(name)
    assert (pm.nq, pm.nv) == (model.dof, model.dof), "same joints in both libraries"
    dyn = safereflex.Dynamics(model)
    worst = {}
    for q, qd, qdd in random_states(model, count, seed):
        ours, theirs = our_terms(dyn, q, qd, qdd), pinocchio_terms(pm, pd, q, qd, qdd)
        for key in ours:
            worst[key] = max(worst.get(key, 0.0), rel_err(ours[key], theirs[key]))
    return worst


@pytest.mark.parametrize("name", ALL_ROBOTS)
def test_all_terms_match_pinocchio(name):
    worst = worst_errors(name)
    print(name, {k: f"{v:.1e}" for k, v in worst.items()})
    assert max(worst.values()) <= TOL, worst


def test_not_comparing_a_function_with_itself():
    # The two libraries agree to ~1e-15 but not bit for bit on a 7-DoF arm: independent code.
    model = load("panda")
    pm, pd = pinocchio_model("panda")
    q, qd, _ = next(random_states(model, 1, 3))
    ours = safereflex.Dynamics(model).coriolis_transpose(q, qd)
    theirs = pin.computeCoriolisMatrix(pm, pd, q, qd).T @ qd
    assert not np.array_equal(ours, theirs)
    assert rel_err(ours, theirs) < TOL
