"""Shared fixtures: the robots every dynamics test runs on, and random states."""

import os
from pathlib import Path

if "PYTEST_XDIST_WORKER" in os.environ:  # one BLAS thread per worker: -n workers already fill the cores,
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # and oversubscribed
        os.environ.setdefault(_var, "1")  # OpenBLAS threads spin: the fit tests ran 10x slower

import numpy as np
import pytest

import safereflex

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "tests" / "data" / "robots"
SHARED = ROOT.parent / "shared"

# name -> (urdf path, base link, tip link); the built-ins come from the installed package data.
REAL_ROBOTS = {
    "panda": (ROBOTS / "panda.urdf", "panda_link0", "panda_link8"),
    "ur5": (ROBOTS / "ur5.urdf", "base_link", "tool0"),
    "xarm7": (ROBOTS / "xarm7.urdf", "link_base", "link7"),
}
BUILTIN_LINKS = {"planar_2r": ("base", "tip"), "elbow_3r": ("base", "tip"), "lwr3": ("lwr3_base", "lwr3_flange")}


def robot_source(name):
    """(urdf path, base, tip) of a test robot, built-in or real."""
    if name in REAL_ROBOTS:
        return REAL_ROBOTS[name]
    base, tip = BUILTIN_LINKS[name]
    return safereflex.models.MODEL_DIR / f"{name}.urdf", base, tip


ALL_ROBOTS = list(BUILTIN_LINKS) + list(REAL_ROBOTS)


def load(name):
    if name in BUILTIN_LINKS:
        return safereflex.models.builtin(name)
    path, base, tip = REAL_ROBOTS[name]
    return safereflex.RobotModel.from_urdf(path, base_link=base, tip_link=tip)


def random_states(model, count, seed):
    """Random (q, qd, qdd) with q inside the joint limits (or +-pi when unbounded)."""
    rng = np.random.default_rng(seed)
    lo = np.maximum(model.q_min, -np.pi)
    hi = np.minimum(model.q_max, np.pi)
    for _ in range(count):
        yield (rng.uniform(lo, hi), rng.uniform(-2, 2, model.dof), rng.uniform(-5, 5, model.dof))


def rel_err(a, b, floor=1e-9):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), floor))


@pytest.fixture(params=ALL_ROBOTS)
def robot(request):
    return request.param
