"""A wrong object where the bound API expects one of its own types (issue 19): a str, None, a dict
or an instance of another bound class passed as a RobotModel, a configuration, a plant, a progress
counter or an enum (or something else than a str or a path where one is expected) is refused with
a TypeError or ValueError that names the parameter and the type expected ("model = 'lwr3':
expected a safereflex.RobotModel, got str"), never with pybind11's raw "incompatible function
arguments" / "Unable to cast" (and never by a crash: a None model used to load as a null pointer).

The bindings convert such parameters in one place (bind_common.hpp: object_arg, behind Arg<T> and
the fields set through SAFEREFLEX_FIELD). This sweep finds the parameters itself, from the
signatures pybind11 writes into every function's, method's and constructor's __doc__ and from the
getters of the read-write properties, so a new binding is covered without touching this file:
every parameter or field annotated with a class or enum of safereflex._core, str or a path is
tried with each wrong kind of object.
"""

import re

import numpy as np
import pytest

import safereflex
from safereflex import _core
from test_non_numeric_input import CALLS, RAW

PREFIX = "safereflex._core."
CLASSES = {name: obj for name, obj in vars(_core).items()
           if isinstance(obj, type) and not name.startswith("_") and not issubclass(obj, BaseException)}


def split_top(s, sep=","):
    """s split at the separators outside brackets, parentheses and quotes."""
    parts, depth, quote, cur = [], 0, None, ""
    for ch in s:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "([{<":
            depth += 1
        elif ch in ")]}>":
            depth -= 1
        elif ch == sep and depth == 0:
            parts.append(cur.strip())
            cur = ""
            continue
        cur += ch
    if cur.strip():
        parts.append(cur.strip())
    return parts


def signatures(fn, name):
    """[(parameter name, annotation, default text or None)] of each overload of a pybind11 callable."""
    out = []
    for line in (fn.__doc__ or "").splitlines():
        m = re.match(rf"^(?:\d+\. )?{re.escape(name)}\((.*)\) -> .*$", line.strip())
        if not m or m.group(1) == "*args, **kwargs":
            continue
        params = []
        for p in split_top(m.group(1)):
            if p in ("*", "/") or p.startswith("self:") or p.startswith("self "):
                continue
            pname, _, rest = p.partition(":")
            annotation, _, default = rest.partition("=")
            params.append((pname.strip(), annotation.strip(), default.strip() or None))
        out.append(params)
    return out


PATH = "os.PathLike | str | bytes"


def bound_class(annotation):
    """The _core class a parameter is typed with (also "X | None"), or None for any other type."""
    a = annotation.replace(" | None", "")
    if a.startswith(PREFIX) and a[len(PREFIX):] in CLASSES:
        return CLASSES[a[len(PREFIX):]]
    return None


def checked_type(annotation):
    """(what the message must say was expected, the class) of a parameter typed with a _core
    class, str or a path; None for the numbers and arrays (test_non_numeric_input.py)."""
    cls = bound_class(annotation)
    if cls is not None:
        return f"safereflex.{cls.__name__}", cls
    a = annotation.replace(" | None", "")
    if a == "str":
        return "expected str", str
    if a == PATH:
        return "a path", PATH
    return None


def callables():
    """(label, owner class or None, attribute name) of every public callable of _core."""
    out = []
    for name, obj in vars(_core).items():
        if name.startswith("_") or isinstance(obj, type) and issubclass(obj, BaseException):
            continue
        if isinstance(obj, type):
            for k, v in vars(obj).items():
                if k.startswith("_") and k != "__init__" or isinstance(v, property):
                    continue
                if callable(v) or isinstance(v, staticmethod):
                    out.append((f"{name}.{k}", obj, k))
        elif callable(obj):
            out.append((name, None, name))
    return out


def bound_parameters():
    """(label, owner, attribute, overload index, parameter) for every parameter typed with a _core class."""
    out = []
    for label, owner, attr in callables():
        fn = getattr(owner, attr) if owner is not None else getattr(_core, attr)
        for i, params in enumerate(signatures(fn, attr)):
            for pname, annotation, _ in params:
                if checked_type(annotation) is not None:
                    out.append((label, owner, attr, i, pname))
    return out


def bound_fields():
    """(class, field) for every read-write property whose getter returns a _core class or a list of one."""
    out = []
    for cname, cls in CLASSES.items():
        for k, v in vars(cls).items():
            if isinstance(v, property) and v.fset is not None and v.fget is not None:
                ret = (v.fget.__doc__ or "").split("->")[-1].strip().splitlines()[0] if v.fget.__doc__ else ""
                inner = ret[len("list["):-1] if ret.startswith("list[") else ret
                if bound_class(inner) is not None:
                    out.append((cname, k))
    return out


def lwr3():
    return safereflex.models.lwr3()


# Instances of the classes that need constructor arguments; the others come from cls() or
# cls.defaults(model) (see instance()).
MADE = {
    "RobotModel": lwr3,
    "Dynamics": lambda: _core.Dynamics(lwr3()),
    "DetectionConfig": lambda: _core.DetectionConfig.from_torque_limits(lwr3()),
    "CollisionDetector": lambda: _core.CollisionDetector(_core.DetectionConfig.from_torque_limits(lwr3())),
    "RigidPipeline": lambda: _core.RigidPipeline(lwr3()),
    "ElasticPipeline": lambda: _core.ElasticPipeline(lwr3()),
    "RigidPlant": lambda: _core.RigidPlant(lwr3()),
    "ElasticPlant": lambda: _core.ElasticPlant(lwr3(), 8),
    "TrapezoidProfile": lambda: _core.TrapezoidProfile(np.zeros(2), np.ones(2), 1.0, 5.0),
    "ContactSpec": lambda: _core.ContactSpec.balloon(centre=np.zeros(3)),
    "SensorConfig": lambda: _core.SensorConfig.typical(lwr3()),
}


def instance(cls):
    """A good object of a _core class or enum."""
    if cls.__name__ in MADE:
        return MADE[cls.__name__]()
    if hasattr(cls, "__members__"):
        return next(iter(cls.__members__.values()))
    if hasattr(cls, "defaults"):
        return cls.defaults(lwr3())
    return cls()


def good_call(label, owner, attr, params):
    """(callable, good keyword arguments) for one overload: the non-numeric test's good values when
    they fit this overload, else a good object for each required parameter typed with a _core class."""
    names = {p for p, _, _ in params}
    required = {p for p, _, d in params if d is None}
    for key, make in CALLS.items():
        if key.split("(")[0] == label:
            fn, good, _ = make()
            if required <= set(good) <= names:
                return fn, dict(good)
    if owner is None:
        fn = getattr(_core, attr)
    elif attr == "__init__":
        fn = owner
    elif isinstance(vars(owner)[attr], staticmethod):
        fn = getattr(owner, attr)
    else:
        fn = getattr(instance(owner), attr)
    good = {}
    for p, annotation, default in params:
        if default is None:
            cls = bound_class(annotation)
            assert cls is not None, (f"{label}: no good value for the required parameter {p}: {annotation}; "
                                     f"add the call to CALLS in test_non_numeric_input.py")
            good[p] = instance(cls)
    return fn, good


def other_object(cls):
    """An instance of a bound class that is not (a subclass of) cls."""
    for other in (_core.SupervisorConfig, _core.InputMonitorConfig):
        if not (isinstance(cls, type) and issubclass(other, cls)):
            return other()
    raise AssertionError(cls)


def wrong_objects(cls, none_allowed):
    out = {"dict": {"model": "lwr3"}, "other bound object": other_object(cls)}
    if cls in (str, PATH):
        out["int"] = 5
    else:
        out["str"] = "lwr3"
    if not none_allowed:
        out["None"] = None
    if hasattr(cls, "__members__"):
        out["int outside the enum"] = 99
        out["float"] = 1.5
    return out


def check_refused(call, where, kind, must_name):
    try:
        call()
    except (TypeError, ValueError) as e:
        msg = str(e)
        assert not any(r in msg for r in RAW), f"{where} with {kind}: raw pybind11 error: {msg}"
        assert must_name in msg, f"{where} with {kind}: the message does not name {must_name}: {msg}"
        return msg
    pytest.fail(f"{where} with {kind}: accepted")


PARAMETERS = bound_parameters()
FIELDS = bound_fields()


def test_the_sweep_finds_the_bound_parameters():
    labels = {f"{label}({p})" for label, _, _, _, p in PARAMETERS}
    # a few that must be there: if the signatures change form, the parser must follow
    for expected in ("Dynamics.__init__(model)", "RigidPipeline.__init__(model)", "detect(config)",
                     "simulate_elastic(progress)", "ElasticPipelineConfig.defaults(strategy)",
                     "defaults.reflex_gain(strategy)", "SafetyFrameConfig.validate(model)",
                     "RigidPipeline.tick(request)", "RobotModel.from_urdf(drive_file)", "builtin_model(name)"):
        assert expected in labels, (expected, sorted(labels))
    assert len(PARAMETERS) >= 40, len(PARAMETERS)
    assert {("SafetyFrameConfig", "detection"), ("SimulationConfig", "contacts"),
            ("ElasticPipelineConfig", "strategy")} <= set(FIELDS), FIELDS


@pytest.mark.parametrize("label, owner, attr, overload, param", PARAMETERS,
                         ids=[f"{p[0]}#{p[3]}({p[4]})" for p in PARAMETERS])
def test_a_wrong_object_is_refused_naming_the_parameter(label, owner, attr, overload, param):
    fn = getattr(owner, attr) if owner is not None else getattr(_core, attr)
    params = signatures(fn, attr)[overload]
    _, annotation, default = next(p for p in params if p[0] == param)
    expected, cls = checked_type(annotation)
    call, good = good_call(label, owner, attr, params)
    call(**good)  # the right objects work
    for kind, bad in wrong_objects(cls, none_allowed=default == "None").items():
        call, good = good_call(label, owner, attr, params)  # fresh objects for each try
        msg = check_refused(lambda: call(**{**good, param: bad}), f"{label}({param}=...)", kind, param)
        assert expected in msg, f"{label}({param}={kind}): the message does not say {expected!r} was expected: {msg}"


@pytest.mark.parametrize("cname, field", FIELDS, ids=[f"{c}.{f}" for c, f in FIELDS])
def test_a_wrong_object_in_a_field_is_refused_naming_it(cname, field):
    obj = instance(CLASSES[cname])
    value = getattr(obj, field)
    setattr(obj, field, value)  # the right object works
    is_list = isinstance(value, list)
    cls = type(value[0]) if is_list and value else (_core.ContactSpec if is_list else type(value))
    bad_kinds = wrong_objects(cls, none_allowed=False)
    if is_list:
        bad_kinds = {**bad_kinds, "list with a str": [instance(cls), "lwr3"], "list with None": [None]}
    for kind, bad in bad_kinds.items():
        check_refused(lambda: setattr(obj, field, bad), f"{cname}.{field}", kind, f"{cname}.{field}")
    assert repr(getattr(obj, field)) == repr(value), f"{cname}.{field}: a refused value was applied"


def test_the_messages_say_what_was_expected():
    with pytest.raises(TypeError, match=r"^model = 'lwr3': expected a safereflex\.RobotModel, got str$"):
        safereflex.Dynamics("lwr3")
    with pytest.raises(TypeError, match=r"^model: expected a safereflex\.RobotModel, got None$"):
        safereflex.RigidPipeline(None)
    with pytest.raises(TypeError, match=r"^config = <RobotModel 'lwr3' dof=7 with drive parameters>: "
                                        r"expected a safereflex\.DetectionConfig, got RobotModel$"):
        safereflex.detect(np.arange(3.0), np.zeros((3, 7)), lwr3())
    with pytest.raises(ValueError, match=r"^ElasticPipelineConfig\.strategy = 7: expected a safereflex\.Strategy "
                                         r"\(none = 0, hold = 1, floating = 2, reflex_torque = 3, admittance = 4\), "
                                         r"got int$"):
        safereflex.ElasticPipelineConfig().strategy = 7
    with pytest.raises(TypeError, match=r"^SimulationConfig\.contacts\[1\] = 'x': expected a safereflex\."
                                        r"ContactSpec, got str$"):
        safereflex.SimulationConfig().contacts = [safereflex.ContactSpec(), "x"]
    with pytest.raises(TypeError, match=r"^name = 3: expected str, got int$"):
        _core.builtin_model(3, safereflex.models.MODEL_DIR)
    with pytest.raises(TypeError, match=r"^path = 3: expected a path \(str or os\.PathLike\), got int$"):
        lwr3().with_drive_file(3)
    with pytest.raises(TypeError, match=r"^request: expected str, got None$"):
        safereflex.RigidPipeline(lwr3()).tick(np.zeros(7), np.zeros(7), np.zeros(7), request=None)
    cfg = safereflex.ElasticPipelineConfig()
    cfg.strategy = 2  # an int of the enum still converts (documented)
    assert cfg.strategy == safereflex.Strategy.floating
