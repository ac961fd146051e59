"""The built-in robot models, loaded from the package data (safereflex/data/models).

- planar_2r(): two revolute joints in a vertical plane (closed form in its URDF header)
- elbow_3r():  a 3R elbow arm with off-axis centres of mass
- lwr3():      a DLR-III-like 7-DoF arm from KUKA LWR 4 data (docs/models.md)

Each comes with drive parameters (gear ratio, B, K, D) from its <name>.drive.toml.
"""

from pathlib import Path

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
