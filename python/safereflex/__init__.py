"""safereflex: collision detection and safe reaction for robot arms from joint sensors alone.

An implementation of De Luca, Albu-Schaeffer, Haddadin, Hirzinger, "Collision Detection and
Safe Reaction with the DLR-III Lightweight Manipulator Arm", IROS 2006.

    import safereflex
    model = safereflex.models.lwr3()
    dyn = safereflex.Dynamics(model)
    dyn.gravity(q)                      # g(q) [N m]
    dyn.coriolis_transpose(q, qd)       # C(q, qd)^T qd [N m]

SI units everywhere (rad, rad/s, N m, s); arrays are float64 numpy arrays.
"""

from ._core import Dynamics, RobotModel, TorqueMode, energy_signal, momentum_residual
from . import models

__all__ = ["Dynamics", "RobotModel", "TorqueMode", "energy_signal", "models", "momentum_residual"]
__version__ = "0.1.0"
