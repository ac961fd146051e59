"""The built-in robot models, loaded from the package data (safereflex/data/models).

- planar_2r(): two revolute joints in a vertical plane (closed form in its URDF header)
- elbow_3r():  a 3R elbow arm with off-axis centres of mass
- lwr3():      a DLR-III-like 7-DoF arm from KUKA LWR 4 data (docs/models.md)

Each comes with drive parameters (gear ratio, B, K, D) from its <name>.drive.toml.

Units of what a person reads and writes (tables, configuration postures): revolute joints in
degrees, prismatic joints in metres (posture_units, posture_to_si, posture_from_si); the
programming interfaces are SI (rad, m) throughout.
"""

import math
from pathlib import Path

import numpy as np

from . import _core

MODEL_DIR = Path(__file__).resolve().parent / "data" / "models"


def builtin(name: str) -> "_core.RobotModel":
    """Load the built-in model `name` (one of names())."""
    return _core.builtin_model(name, MODEL_DIR)


def names() -> list:
    """Names of the built-in models."""
    return list(_core.builtin_model_names())


def planar_2r() -> "_core.RobotModel":
    return builtin("planar_2r")


def elbow_3r() -> "_core.RobotModel":
    return builtin("elbow_3r")


def lwr3() -> "_core.RobotModel":
    return builtin("lwr3")


def from_urdf(path, *, base_link: str, tip_link: str, gravity=(0.0, 0.0, -9.81), drive_file=None) -> "_core.RobotModel":
    """RobotModel.from_urdf with a progress line on stderr while a large file loads (the
    command line's way to load a URDF: `safereflex model`, `replay --urdf`, robot.urdf)."""
    from .progress import while_running

    with while_running(f"  loading {Path(path).name}"):
        return _core.RobotModel.from_urdf(path, base_link=base_link, tip_link=tip_link, gravity=gravity,
                                          drive_file=drive_file)


def has_collision_geometry(model) -> bool:
    """Whether some link of the model has collision geometry (candidate points to localise on,
    docs/localization.md)."""
    return any(len(model.surface(i)["points"]) for i in range(model.dof))


def posture_units(model) -> list:
    """Per joint, the unit of a posture a person reads or writes: 'deg' (revolute) or 'm' (prismatic)."""
    return ["deg" if k == "revolute" else "m" for k in model.joint_types]


def posture_to_si(model, values) -> np.ndarray:
    """A posture in posture_units (deg for revolute joints, m for prismatic ones) -> (n,) [rad or m]."""
    scale = np.array([math.pi / 180.0 if u == "deg" else 1.0 for u in posture_units(model)])
    return np.asarray(values, float) * scale


def posture_from_si(model, q) -> np.ndarray:
    """(n,) [rad or m] -> posture_units (deg for revolute joints, m for prismatic ones)."""
    scale = np.array([180.0 / math.pi if u == "deg" else 1.0 for u in posture_units(model)])
    return np.asarray(q, float) * scale
