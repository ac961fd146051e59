"""Input that is not a real number is refused by every bound function (issue 19), with the
ValueError / TypeError the API documents, naming the argument: never converted silently
(strings to floats, datetimes to their epoch count, complex to its real part, a masked array's
hidden values used), and never pybind11's raw "incompatible function arguments" / "Unable to
cast".

The bindings convert every array in one place (bind_common.cpp: float_array, behind vector_arg,
matrix_arg, real_arg and the array fields of the configuration structs); this test sweeps every
public function, method and numeric field of safereflex._core with each bad kind of input, and
checks that the sweep covers the whole bound API (a new binding must join CALLS or NO_NUMBERS).
"""

import inspect
import warnings

import numpy as np
import pytest

import safereflex
from safereflex import _core

RAW = ("incompatible function arguments", "incompatible constructor arguments", "Unable to cast",
       "unable to cast")


def lwr3():
    return safereflex.models.lwr3()


def planar():
    return safereflex.models.planar_2r()


def bad_values(good):
    """Each bad kind, shaped like the good value where shape matters."""
    a = np.asarray(good, float)
    masked = np.ma.masked_array(a, mask=np.zeros(a.shape, bool))
    masked.mask.flat[0] = True
    out = {
        "str": "1.0",
        "bytes": b"1.0",
        "numeric strings": a.astype(str),                      # numpy would cast these to floats
        "datetimes": np.full(a.shape, np.datetime64("2020-01-01T00:00:00"), dtype="datetime64[ns]"),
        "timedeltas": np.full(a.shape, np.timedelta64(1, "s")),
        "object array": a.astype(object),
        "complex": a + 1j,                                      # numpy would keep the real part
        "masked": masked,                                       # numpy would use the hidden values
        "None": None,
    }
    if a.ndim:
        out["list with None"] = [None] + list(a.reshape(-1)[1:]) if a.ndim == 1 else [[None] * a.shape[1]] * a.shape[0]
    return out


N = 50
T = np.arange(N) * 1e-3


def q7():
    return np.linspace(-0.5, 0.5, 7)


def _still_poses():
    """q, qd, tau of the lwr3 holding three poses for 80 ms each with a 1 kg load (estimate_payload)."""
    loaded = safereflex.Dynamics(lwr3().with_payload(1.0, [0.0, 0.0, 0.05]))
    q = np.repeat(np.random.default_rng(5).uniform(-1.0, 1.0, (3, 7)), 80, axis=0)
    return {"q": q, "qd": np.zeros_like(q), "tau": np.array([loaded.gravity(x) for x in q])}


# name -> () -> (callable, {argument: good value}, [the numeric arguments to break])
CALLS = {
    "Dynamics.mass_matrix": lambda: (safereflex.Dynamics(lwr3()).mass_matrix, {"q": q7()}, ["q"]),
    "Dynamics.gravity": lambda: (safereflex.Dynamics(lwr3()).gravity, {"q": q7()}, ["q"]),
    "Dynamics.coriolis": lambda: (safereflex.Dynamics(lwr3()).coriolis, {"q": q7(), "qd": q7()}, ["q", "qd"]),
    "Dynamics.coriolis_transpose": lambda: (safereflex.Dynamics(lwr3()).coriolis_transpose, {"q": q7(), "qd": q7()},
                                            ["q", "qd"]),
    "Dynamics.momentum": lambda: (safereflex.Dynamics(lwr3()).momentum, {"q": q7(), "qd": q7()}, ["q", "qd"]),
    "Dynamics.kinetic_energy": lambda: (safereflex.Dynamics(lwr3()).kinetic_energy, {"q": q7(), "qd": q7()},
                                        ["q", "qd"]),
    "Dynamics.potential_energy": lambda: (safereflex.Dynamics(lwr3()).potential_energy, {"q": q7()}, ["q"]),
    "Dynamics.inverse_dynamics": lambda: (safereflex.Dynamics(lwr3()).inverse_dynamics,
                                          {"q": q7(), "qd": q7(), "qdd": q7()}, ["q", "qd", "qdd"]),
    "Dynamics.forward_dynamics": lambda: (safereflex.Dynamics(lwr3()).forward_dynamics,
                                          {"q": q7(), "qd": q7(), "tau": q7()}, ["q", "qd", "tau"]),
    "Dynamics.observer_terms": lambda: (safereflex.Dynamics(lwr3()).observer_terms, {"q": q7(), "qd": q7()},
                                        ["q", "qd"]),
    "friction_torque": lambda: (safereflex.friction_torque, {"qd": q7(), "viscous": np.ones(7), "coulomb": np.ones(7),
                                                             "velocity_scale": np.ones(7)},
                                ["qd", "viscous", "coulomb", "velocity_scale"]),
    "friction_torque(model)": lambda: (safereflex.friction_torque, {"model": lwr3(), "qd": q7()}, ["qd"]),
    "momentum_residual": lambda: (safereflex.momentum_residual, {"model": lwr3(), "q": np.zeros((N, 7)),
                                                                 "qd": np.zeros((N, 7)), "tau": np.zeros((N, 7)),
                                                                 "t": T, "K_I": 25.0},
                                  ["q", "qd", "tau", "t", "K_I"]),
    "momentum_residual(dt)": lambda: (safereflex.momentum_residual, {"model": lwr3(), "q": np.zeros((N, 7)),
                                                                     "qd": np.zeros((N, 7)), "tau": np.zeros((N, 7)),
                                                                     "dt": 1e-3}, ["dt"]),
    "energy_signal": lambda: (safereflex.energy_signal, {"model": lwr3(), "q": np.zeros((N, 7)), "qd": np.zeros((N, 7)),
                                                         "tau": np.zeros((N, 7)), "t": T, "k_D": 25.0},
                              ["q", "qd", "tau", "t", "k_D"]),
    "elastic_residual": lambda: (safereflex.elastic_residual, {"model": lwr3(), "theta": np.zeros((N, 7)),
                                                               "tau_J": np.zeros((N, 7)), "t": T, "K_I": 25.0,
                                                               "theta_dot": np.zeros((N, 7))},
                                 ["theta", "tau_J", "t", "K_I", "theta_dot"]),
    "detect": lambda: (safereflex.detect, {"t": T, "r": np.zeros((N, 2)),
                                           "config": safereflex.DetectionConfig.from_torque_limits(planar())},
                       ["t", "r"]),
    "detect(localised)": lambda: (safereflex.detect, {"t": T, "r": np.zeros((N, 7)),
                                                      "config": safereflex.DetectionConfig.from_torque_limits(lwr3()),
                                                      "model": lwr3(), "q": np.zeros((N, 7))}, ["q"]),
    "elastic_gravity": lambda: (safereflex.elastic_gravity, {"model": lwr3(), "theta": q7(), "max_iterations": 50,
                                                             "tolerance": 1e-9},
                                ["theta", "max_iterations", "tolerance"]),
    "identify_contact": lambda: (safereflex.identify_contact, {"model": lwr3(), "q": q7(), "r": np.ones(7), "link": 5,
                                                               "point": np.zeros(3), "damping": 0.01,
                                                               "max_condition": 100.0},
                                 ["q", "r", "point", "damping", "max_condition"]),
    "point_jacobian": lambda: (safereflex.point_jacobian, {"model": lwr3(), "q": q7(), "link": 5, "point": np.zeros(3)},
                               ["q", "point"]),
    "localize_contact": lambda: (safereflex.localize_contact, {"model": lwr3(), "q": q7(), "r": np.ones(7), "link": 5,
                                                               "threshold": 1.0, "friction_coefficient": 0.6},
                                 ["q", "r", "threshold", "friction_coefficient"]),
    "RobotModel.with_surface_spacing": lambda: (lwr3().with_surface_spacing, {"spacing": 0.03}, ["spacing"]),
    "point_position": lambda: (safereflex.point_position, {"model": lwr3(), "q": q7(), "link": 5, "point": np.zeros(3)},
                               ["q", "point"]),
    "RobotModel.from_urdf_string": lambda: (safereflex.RobotModel.from_urdf_string,
                                            {"xml": (safereflex.models.MODEL_DIR / "planar_2r.urdf").read_text(),
                                             "base_link": "base", "tip_link": "link_2", "gravity": np.array([0, 0, -9.81])},
                                            ["gravity"]),
    "RobotModel.from_urdf": lambda: (safereflex.RobotModel.from_urdf,
                                     {"path": safereflex.models.MODEL_DIR / "planar_2r.urdf", "base_link": "base",
                                      "tip_link": "link_2", "gravity": np.array([0, 0, -9.81])}, ["gravity"]),
    "RobotModel.with_gravity": lambda: (lwr3().with_gravity, {"gravity": np.array([0, 0, -9.81])}, ["gravity"]),
    "RobotModel.with_payload": lambda: (lwr3().with_payload, {"mass": 1.0, "com": np.array([0.0, 0.0, 0.05]),
                                                              "inertia": 0.01 * np.eye(3)}, ["mass", "com", "inertia"]),
    "Dynamics.set_payload": lambda: (safereflex.Dynamics(lwr3()).set_payload,
                                     {"mass": 1.0, "com": np.array([0.0, 0.0, 0.05]), "inertia": 0.01 * np.eye(3)},
                                     ["mass", "com", "inertia"]),
    "effective_mass": lambda: (safereflex.effective_mass, {"model": lwr3(), "q": q7(), "link": 5, "point": np.zeros(3),
                                                           "direction": np.array([0.0, 0.0, 1.0])},
                               ["q", "point", "direction"]),
    "RigidPipeline.set_payload": lambda: (safereflex.RigidPipeline(lwr3()).set_payload,
                                          {"mass": 1.0, "com": np.array([0.0, 0.0, 0.05]), "inertia": 0.01 * np.eye(3)},
                                          ["mass", "com", "inertia"]),
    "ElasticPipeline.set_payload": lambda: (safereflex.ElasticPipeline(lwr3()).set_payload,
                                            {"mass": 1.0, "com": np.array([0.0, 0.0, 0.05]), "inertia": 0.01 * np.eye(3)},
                                            ["mass", "com", "inertia"]),
    "PayloadSwitch.__init__": lambda: (safereflex.PayloadSwitch, {"t": 0.5, "mass": 1.0, "com": np.array([0.0, 0.0, 0.05]),
                                                                  "inertia": 0.01 * np.eye(3), "announced": False,
                                                                  "estimate_window": 0.2, "mass_max": 5.0},
                                       ["t", "mass", "com", "inertia", "announced", "estimate_window", "mass_max"]),
    "RigidPipeline.estimate_payload": lambda: (safereflex.RigidPipeline(lwr3()).estimate_payload,
                                               {"duration": 0.2, "mass_max": 5.0}, ["duration", "mass_max"]),
    "ElasticPipeline.estimate_payload": lambda: (safereflex.ElasticPipeline(lwr3()).estimate_payload,
                                                 {"duration": 0.2, "mass_max": 5.0}, ["duration", "mass_max"]),
    "Dynamics.observer_regressor": lambda: (safereflex.Dynamics(lwr3()).observer_regressor, {"q": q7(), "qd": q7()},
                                            ["q", "qd"]),
    "RobotModel.with_friction": lambda: (lwr3().with_friction, {"viscous": np.full(7, 0.1), "coulomb": np.full(7, 0.2),
                                                                "velocity_scale": np.full(7, 0.05),
                                                                "offset": np.zeros(7)},
                                         ["viscous", "coulomb", "velocity_scale", "offset"]),
    "RobotModel.with_inertial_parameters": lambda: (lwr3().with_inertial_parameters,
                                                    {"pi": safereflex.inertial_parameters(lwr3())}, ["pi"]),
    "RobotModel.link_inertia": lambda: (lwr3().link_inertia, {"body": 2}, ["body"]),
    "consistency_margin": lambda: (safereflex.consistency_margin, {"pi": safereflex.inertial_parameters(lwr3())[:10]},
                                   ["pi"]),
    "pseudo_inertia": lambda: (safereflex.pseudo_inertia, {"pi": safereflex.inertial_parameters(lwr3())[:10]}, ["pi"]),
    "rigid_body_inertia": lambda: (safereflex.rigid_body_inertia, {"pi": safereflex.inertial_parameters(lwr3())[:10]},
                                   ["pi"]),
    "residual_regression": lambda: (safereflex.residual_regression, {"model": lwr3(), **_still_poses(), "dt": 1e-3,
                                                                     "K_I": 25.0, "velocity_scale": np.full(7, 0.05)},
                                    ["q", "qd", "tau", "dt", "K_I", "velocity_scale"]),
    "estimate_payload": lambda: (safereflex.estimate_payload, {"model": lwr3(), **_still_poses(), "dt": 1e-3,
                                                               "still_speed": 0.01, "settle": 0.05, "K_I": 25.0},
                                 ["q", "qd", "tau", "dt", "still_speed", "settle", "K_I"]),
    "CollisionDetector.__init__": lambda: (safereflex.CollisionDetector,
                                           {"config": safereflex.DetectionConfig.from_torque_limits(planar()),
                                            "K_I": 25.0}, ["K_I"]),
    "CollisionDetector.start": lambda: (_detector().start, {"r": np.zeros(2)}, ["r"]),
    "CollisionDetector.update": lambda: (_started().update, {"h": 1e-3, "r": np.zeros(2), "qd": np.zeros(2),
                                                             "qdd_d": np.zeros(2), "tau": np.zeros(2)},
                                         ["h", "r", "qd", "qdd_d", "tau"]),
    "CollisionDetector.set_r_low": lambda: (_detector().set_r_low, {"r_low": np.ones(2)}, ["r_low"]),
    "DetectionConfig.from_torque_limits": lambda: (safereflex.DetectionConfig.from_torque_limits,
                                                   {"model": planar(), "fraction": 0.1}, ["fraction"]),
    "ElasticGains.defaults": lambda: (safereflex.ElasticGains.defaults, {"model": lwr3(), "bandwidth_hz": 5.0,
                                                                         "inertia_ratio": 0.3, "zeta": 0.7,
                                                                         "passivity_margin": 4.0},
                                      ["bandwidth_hz", "inertia_ratio", "zeta", "passivity_margin"]),
    "RigidPipeline.tick": lambda: (safereflex.RigidPipeline(lwr3()).tick,
                                   {"q": q7(), "qd": np.zeros(7), "tau_applied": np.zeros(7), "q_d": q7(),
                                    "qd_d": np.zeros(7), "qdd_d": np.zeros(7), "sequence": 1},
                                   ["q", "qd", "tau_applied", "q_d", "qd_d", "qdd_d", "sequence"]),
    "RigidPipeline.declare_contact": lambda: (safereflex.RigidPipeline(lwr3()).declare_contact,
                                              {"slot": 0, "contact": _declared()}, ["slot"]),
    "RigidPipeline.clear_declared_contact": lambda: (safereflex.RigidPipeline(lwr3()).clear_declared_contact,
                                                     {"slot": 0}, ["slot"]),
    "RigidPipeline.declared_contact": lambda: (safereflex.RigidPipeline(lwr3()).declared_contact, {"slot": 0}, ["slot"]),
    "ElasticPipeline.declare_contact": lambda: (safereflex.ElasticPipeline(lwr3()).declare_contact,
                                                {"slot": 0, "contact": _declared()}, ["slot"]),
    "ElasticPipeline.clear_declared_contact": lambda: (safereflex.ElasticPipeline(lwr3()).clear_declared_contact,
                                                       {"slot": 0}, ["slot"]),
    "ElasticPipeline.declared_contact": lambda: (safereflex.ElasticPipeline(lwr3()).declared_contact, {"slot": 0},
                                                 ["slot"]),
    "DeclaredContact.validate": lambda: (_declared().validate, {"dof": 7}, ["dof"]),
    "ElasticPipeline.tick": lambda: (safereflex.ElasticPipeline(lwr3()).tick,
                                     {"theta": q7(), "tau_J": np.zeros(7), "q_d": q7(), "sequence": 1},
                                     ["theta", "tau_J", "q_d", "sequence"]),
    "RigidPlant.__init__": lambda: (safereflex.RigidPlant, {"model": lwr3(), "substeps": 8}, ["substeps"]),
    "RigidPlant.set_state": lambda: (safereflex.RigidPlant(lwr3()).set_state, {"q": q7(), "qd": np.zeros(7), "t": 0.0},
                                     ["q", "qd", "t"]),
    "RigidPlant.step": lambda: (safereflex.RigidPlant(lwr3()).step, {"h": 1e-3, "tau": np.zeros(7),
                                                                     "tau_K": np.zeros(7)}, ["h", "tau", "tau_K"]),
    "ElasticPlant.__init__": lambda: (safereflex.ElasticPlant, {"model": lwr3(), "substeps": 8}, ["substeps"]),
    "ElasticPlant.omega_max": lambda: (safereflex.ElasticPlant.omega_max, {"model": lwr3(), "q": q7()}, ["q"]),
    "ElasticPlant.substeps_for": lambda: (safereflex.ElasticPlant.substeps_for, {"model": lwr3(), "h": 1e-3,
                                                                                 "omega_dt": 0.2}, ["h", "omega_dt"]),
    "ElasticPlant.set_state": lambda: (safereflex.ElasticPlant(lwr3(), 8).set_state,
                                       {"q": q7(), "qd": np.zeros(7), "theta": q7(), "theta_dot": np.zeros(7), "t": 0.0},
                                       ["q", "qd", "theta", "theta_dot", "t"]),
    "ElasticPlant.set_static": lambda: (safereflex.ElasticPlant(lwr3(), 8).set_static, {"q": q7(), "t": 0.0},
                                        ["q", "t"]),
    "ElasticPlant.step": lambda: (_elastic_plant().step, {"h": 1e-3, "tau": np.zeros(7), "tau_K": np.zeros(7)},
                                  ["h", "tau", "tau_K"]),
    "TrapezoidProfile.__init__": lambda: (safereflex.TrapezoidProfile, {"q_start": np.zeros(2), "q_end": np.ones(2),
                                                                        "v_cruise": 1.0, "a_max": 5.0, "t_start": 0.0},
                                          ["q_start", "q_end", "v_cruise", "a_max", "t_start"]),
    "TrapezoidProfile.sample": lambda: (safereflex.TrapezoidProfile(np.zeros(2), np.ones(2), 1.0, 5.0).sample,
                                        {"t": 0.1}, ["t"]),
    "ContactSpec.balloon": lambda: (safereflex.ContactSpec.balloon, {"centre": np.zeros(3), "radius": 0.1,
                                                                     "stiffness": 1e4, "exponent": 1.5, "damping": 0.5,
                                                                     "body": 6, "point": np.zeros(3),
                                                                     "probe_radius": 0.05},
                                    ["centre", "radius", "stiffness", "exponent", "damping", "body", "point",
                                     "probe_radius"]),
    "ContactSpec.human_arm": lambda: (safereflex.ContactSpec.human_arm,
                                      {"centre": np.zeros(3), "radius": 0.04, "mass": 2.0, "anchor_stiffness": 300.0,
                                       "anchor_damping": 30.0, "stiffness": 4e4, "exponent": 1.0, "damping": 0.2,
                                       "body": 4, "point": np.zeros(3), "probe_radius": 0.05},
                                      ["centre", "radius", "mass", "anchor_stiffness", "anchor_damping", "stiffness",
                                       "exponent", "damping", "body", "point", "probe_radius"]),
    "ContactSpec.push": lambda: (safereflex.ContactSpec.push, {"force": np.ones(3), "t0": 0.1, "t1": 0.2, "ramp": 0.05,
                                                               "body": 6, "point": np.zeros(3)},
                                 ["force", "t0", "t1", "ramp", "body", "point"]),
    "builtin_model": lambda: (_core.builtin_model, {"name": "planar_2r", "model_dir": safereflex.models.MODEL_DIR},
                              []),
    "RobotModel.with_drive_file": lambda: (lwr3().with_drive_file,
                                           {"path": safereflex.models.MODEL_DIR / "lwr3.drive.toml"}, []),
    "defaults.r_stop": lambda: (safereflex.defaults.r_stop, {"r_low": np.ones(7)}, ["r_low"]),
}

# Bound callables whose arguments are no numbers (models, configurations, names, paths), or none.
NO_NUMBERS = {
    "Detection.__init__", "Detection.__repr__", "CollisionDetector.reset", "Dynamics.__init__", "Dynamics.clear_payload", "RobotModel.__repr__",
    "SimulationProgress.__init__",
    "RobotModel.with_drive_file", "inertial_parameters", "residual_parameters", "RobotModel.collision", "RobotModel.surface", "builtin_model", "builtin_model_names", "RigidPipeline.__init__",
    "RigidPipeline.events", "PayloadSwitch.__repr__", "ElasticPipeline.__init__", "ElasticPipeline.events", "ContactSpec.__init__",
    "ContactSpec.validate", "ContactSpec.__repr__", "SensorConfig.__init__", "SensorConfig.typical",
    "SensorConfig.validate", "SimulationConfig.__init__", "SimulationConfig.defaults", "SimulationConfig.validate",
    "RigidSimulationConfig.__init__", "RigidSimulationConfig.defaults", "RigidSimulationConfig.validate",
    "simulate_elastic", "simulate_rigid", "DetectionConfig.__init__", "SupervisorConfig.__init__",
    "InputMonitorConfig.__init__", "ClassifierConfig.__init__", "GuidanceConfig.__init__", "DeclaredContact.__init__", "SafetyFrameConfig.__init__", "SafetyFrameConfig.defaults",
    "SafetyFrameConfig.validate", "RigidPipelineConfig.__init__", "RigidPipelineConfig.defaults",
    "RigidPipelineConfig.validate", "ElasticGains.__init__", "ElasticGains.validate", "ElasticGains.with_zero_stiffness",
    "ElasticPipelineConfig.__init__", "ElasticPipelineConfig.defaults", "ElasticPipelineConfig.validate",
    "defaults.reflex_gain", "LocalizationOptions.__init__", "TrackingConfig.__init__", "ContactReport.__repr__",
    # no constructor from Python ("No constructor defined!")
    "RobotModel.__init__", "TickOutput.__init__", "ElasticTickOutput.__init__", "defaults.__init__",
    "ContactReport.__init__",
}


def _declared():
    c = safereflex.DeclaredContact()
    c.link = 6
    return c


def _detector():
    return safereflex.CollisionDetector(safereflex.DetectionConfig.from_torque_limits(planar()))


def _started():
    d = _detector()
    d.start(np.zeros(2))
    return d


def _elastic_plant():
    p = safereflex.ElasticPlant(lwr3(), 8)
    p.set_static(q7())
    return p


def bound_api():
    """Every public function and method of _core by name ("Class.method", "function")."""
    names = set()
    for name, obj in vars(_core).items():
        if name.startswith("_") or isinstance(obj, type) and issubclass(obj, BaseException):
            continue
        if inspect.isclass(obj):
            if issubclass(obj, int) or hasattr(obj, "__members__"):  # enums: no numeric input beyond the int
                continue
            for k, v in vars(obj).items():
                if (k.startswith("_") and k not in ("__init__", "__repr__")) or isinstance(v, property):
                    continue
                if callable(v) or isinstance(v, staticmethod):
                    names.add(f"{name}.{k}")
        elif callable(obj):
            names.add(name)
    return names


def test_the_sweep_covers_every_bound_function():
    covered = {k.split("(")[0] for k in CALLS} | NO_NUMBERS
    missing = sorted(bound_api() - covered)
    assert not missing, f"bound functions the sweep does not cover: {missing}"


def check_refused(call, where, kind):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a ComplexWarning would mean numpy dropped the imaginary part
        try:
            call()
        except (ValueError, TypeError) as e:
            msg = str(e)
            assert not any(r in msg for r in RAW), f"{where} with {kind}: raw pybind11 error: {msg}"
            return msg
    pytest.fail(f"{where} with {kind}: accepted")


@pytest.mark.parametrize("name", sorted(CALLS))
def test_every_bad_kind_is_refused_naming_the_argument(name):
    fn, good, numeric = CALLS[name]()
    fn(**good)  # the good call works
    for arg in numeric:
        for kind, bad in bad_values(good[arg]).items():
            if kind == "None" and arg in ("qd", "qdd_d", "tau", "tau_K", "theta_dot", "q_d", "qd_d", "damping", "threshold", "t",
                                          "dt", "inertia", "offset", "velocity_scale"):
                continue  # None is a documented default there
            fn, good, _ = CALLS[name]()  # fresh objects: a refused call must not depend on an earlier one
            msg = check_refused(lambda: fn(**{**good, arg: bad}), f"{name}({arg}=...)", kind)
            assert arg in msg, f"{name}: the message for {arg} = {kind} does not name it: {msg}"


def _localization_options():
    o = safereflex.LocalizationOptions()
    o.residual_noise = np.ones(7)
    return o


def numeric_fields():
    """(class, field, good value) for every read-write field of a number or numbers."""
    model = lwr3()
    objects = [safereflex.DetectionConfig.from_torque_limits(model), safereflex.SupervisorConfig(),
               safereflex.InputMonitorConfig(), safereflex.ClassifierConfig(), safereflex.GuidanceConfig(), _declared(),
               safereflex.SafetyFrameConfig.defaults(model),
               safereflex.RigidPipelineConfig.defaults(model), safereflex.ElasticGains.defaults(model),
               safereflex.ElasticPipelineConfig.defaults(model), safereflex.ContactSpec.balloon(centre=np.zeros(3)),
               safereflex.SensorConfig.typical(model), safereflex.SimulationConfig.defaults(model),
               safereflex.RigidSimulationConfig.defaults(model), _localization_options(), safereflex.TrackingConfig()]
    out = []
    for obj in objects:
        for k, v in vars(type(obj)).items():
            if isinstance(v, property) and v.fset is not None:
                value = getattr(obj, k)
                if isinstance(value, (float, int, np.ndarray)) and not isinstance(value, bool) and \
                        not hasattr(value, "__members__"):
                    out.append((obj, k, np.copy(value) if isinstance(value, np.ndarray) else value))
    return out


def test_every_numeric_field_refuses_each_bad_kind():
    fields = numeric_fields()
    assert len(fields) > 60, len(fields)
    for obj, k, value in fields:
        where = f"{type(obj).__name__}.{k}"
        setattr(obj, k, value)  # the good value goes back in
        good = value if np.size(value) else np.ones(3)
        for kind, bad in bad_values(good).items():
            if kind == "None" or (kind == "list with None" and isinstance(value, (int, float))):
                continue
            msg = check_refused(lambda: setattr(obj, k, bad), where, kind)
            assert where in msg, f"{where} = {kind}: the message does not name the field: {msg}"
        assert np.array_equal(getattr(obj, k), value), f"{where}: a refused value was half-applied"


def test_numbers_of_any_real_dtype_and_clean_masked_arrays_still_work():
    dyn = safereflex.Dynamics(lwr3())
    ref = dyn.gravity(q7())
    for q in (q7().astype(np.float32), list(q7()), tuple(q7()), np.ma.masked_array(q7()), np.zeros(7, int),
              np.zeros(7, np.uint8), np.zeros(7, bool)):
        g = dyn.gravity(q)
        assert g.shape == (7,)
    assert np.allclose(dyn.gravity(np.ma.masked_array(q7(), mask=np.zeros(7, bool))), ref)
    c = safereflex.DetectionConfig()
    c.r_low = [1, 2, 3]
    c.min_samples = np.int64(3)
    assert list(c.r_low) == [1.0, 2.0, 3.0] and c.min_samples == 3
    s = safereflex.SensorConfig()
    s.saturate = np.True_
    assert s.saturate is True
    out = safereflex.RigidPipeline(lwr3()).tick(q7(), np.zeros(7), np.zeros(7), sequence=np.int32(4),
                                                deadline_missed=np.False_)
    assert out.status == "ok"
    with pytest.raises(TypeError, match="SensorConfig.saturate: expected True or False, got int"):
        s.saturate = 1


def test_the_messages_say_what_was_wrong():
    dyn = safereflex.Dynamics(lwr3())
    with pytest.raises(ValueError, match=r"q: expected real numbers, got a complex array \(complex128\)"):
        dyn.gravity(q7() + 1j)
    with pytest.raises(ValueError, match=r"q: a masked array with 1 masked entry \(the first at flat index 3\)"):
        dyn.gravity(np.ma.masked_array(q7(), mask=np.arange(7) == 3))
    with pytest.raises(ValueError, match=r"q: expected a float array of shape \(7,\), got strings \(dtype <U"):
        dyn.gravity(q7().astype(str))
    with pytest.raises(ValueError, match=r"q: expected a float array of shape \(7,\), got datetimes"):
        dyn.gravity(np.full(7, np.datetime64("2020-01-01")))
    with pytest.raises(ValueError, match=r"q: expected a float array of shape \(7,\), got an object array"):
        dyn.gravity(np.array([0.0] * 6 + [None]))
    with pytest.raises(ValueError, match=r"^h: expected a number, got str$"):
        safereflex.RigidPlant(lwr3()).step("1e-3", np.zeros(7))
    with pytest.raises(ValueError, match=r"^h: expected real numbers, got a complex number"):
        safereflex.RigidPlant(lwr3()).step(1e-3 + 0j, np.zeros(7))
    with pytest.raises(TypeError, match=r"substeps: expected an integer, got float 2.5"):
        safereflex.RigidPlant(lwr3(), 2.5)
    with pytest.raises(TypeError, match=r"^config = 'defaults': expected a safereflex\.RigidPipelineConfig, got str$"):
        safereflex.RigidPipeline(lwr3(), "defaults")
    c = safereflex.DetectionConfig()
    with pytest.raises(ValueError, match=r"DetectionConfig.min_samples = 4294967296: expected an integer in"):
        c.min_samples = 2 ** 32
