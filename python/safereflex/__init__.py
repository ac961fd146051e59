"""safereflex: collision detection and safe reaction for robot arms from joint sensors alone.

An implementation of De Luca, Albu-Schaeffer, Haddadin, Hirzinger, "Collision Detection and
Safe Reaction with the DLR-III Lightweight Manipulator Arm", IROS 2006.

    import safereflex
    model = safereflex.models.lwr3()
    dyn = safereflex.Dynamics(model)
    dyn.gravity(q)                      # g(q) [N m]
    dyn.coriolis_transpose(q, qd)       # C(q, qd)^T qd [N m]
    r = safereflex.momentum_residual(model, q_log, qd_log, tau_log, dt=1e-3)   # (N, n) residual of a log
    pipe = safereflex.RigidPipeline(model)  # detection + reaction, one tick() per period

SI units everywhere (rad, rad/s, N m, s); arrays are float64 numpy arrays.
"""

from ._core import (
    ConfigError,
    ContactKind,
    CollisionDetector,
    ContactReport,
    ContactSpec,
    Detection,
    DetectionConfig,
    Dynamics,
    ElasticGains,
    ElasticPipeline,
    ElasticPipelineConfig,
    ElasticPlant,
    PayloadSwitch,
    ClassifierConfig,
    GuidanceConfig,
    DeclaredContact,
    InputMonitorConfig,
    LocalizationOptions,
    OperationState,
    ReferenceKind,
    RigidPipeline,
    RigidPipelineConfig,
    RigidPlant,
    RigidSimulationConfig,
    RobotModel,
    SafetyFrameConfig,
    SensorConfig,
    SimulationConfig,
    SimulationProgress,
    Strategy,
    SupervisorConfig,
    TickOutput,
    TorqueMode,
    TrackingConfig,
    TrapezoidProfile,
    consistency_margin,
    detect,
    elastic_gravity,
    effective_mass,
    elastic_residual,
    energy_signal,
    estimate_payload,
    friction_torque,
    identify_contact,
    inertial_parameters,
    localize_contact,
    momentum_residual,
    point_jacobian,
    point_position,
    pseudo_inertia,
    residual_parameters,
    residual_regression,
    rigid_body_inertia,
    defaults,
    simulate_elastic,
    simulate_rigid,
)
from . import models, reproduce
from .classifier_fit import fit_classifier
from .fit import fit_model

__all__ = [
    "ConfigError",
    "consistency_margin",
    "inertial_parameters",
    "pseudo_inertia",
    "residual_parameters",
    "residual_regression",
    "rigid_body_inertia",
    "ContactKind",
    "CollisionDetector",
    "ContactReport",
    "ContactSpec",
    "Detection",
    "DetectionConfig",
    "Dynamics",
    "ElasticGains",
    "ElasticPipeline",
    "ElasticPipelineConfig",
    "ElasticPlant",
    "ClassifierConfig",
    "GuidanceConfig",
    "DeclaredContact",
    "InputMonitorConfig",
    "LocalizationOptions",
    "OperationState",
    "ReferenceKind",
    "RigidPipeline",
    "RigidPipelineConfig",
    "RigidPlant",
    "RigidSimulationConfig",
    "RobotModel",
    "SafetyFrameConfig",
    "SensorConfig",
    "SimulationConfig",
    "SimulationProgress",
    "Strategy",
    "SupervisorConfig",
    "TickOutput",
    "TorqueMode",
    "TrackingConfig",
    "TrapezoidProfile",
    "defaults",
    "detect",
    "elastic_gravity",
    "elastic_residual",
    "energy_signal",
    "estimate_payload",
    "fit_classifier",
    "fit_model",
    "friction_torque",
    "identify_contact",
    "localize_contact",
    "models",
    "momentum_residual",
    "point_jacobian",
    "point_position",
    "reproduce",
    "simulate_elastic",
    "simulate_rigid",
]


def _package_version() -> str:
    """The installed distribution's version (pyproject.toml's, through the package metadata)."""
    from importlib import metadata

    try:
        return metadata.version("safereflex")
    except metadata.PackageNotFoundError:  # a source tree on sys.path, not installed
        return "0+unknown"


__version__ = _package_version()
