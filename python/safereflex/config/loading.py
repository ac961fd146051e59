"""Reading a configuration file: TOML, the checks in order (_Loader), the resolved Config; and
writing one back (the effective configuration, tomli_w)."""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import warnings
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import tomli_w

from .. import _core
from .. import models as _models
from .schema import (
    ARRAY_PREFIXES, ARRAYS, BY_PATH, CONTACT_PREFIX, ConfigError, ConfigWarning, DERIVED, E, FIELDS, Field, INT_LIMIT,
    KINDS, KNOWN, OPTIONAL, R, REQUIRED, SECTIONS, SPHERES, TABLES, TYPE_TEXT, _applies, _expected, _show, _table_order,
    _tuple,
)
from .mapping import (_contact_spec, _cpp_error, _declared_contact, _elastic_config, _payload_switch, _read_back_elastic,
                      _read_back_rigid, _rigid_config, _rigid_simulation_config)

try:  # Python >= 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.9/3.10 with the tomli backport
    import tomli as _toml


# ---- the result --------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class Config:
    """A validated configuration: every key resolved, defaults filled in. Read-only; the methods
    return fresh binding objects. cfg[key] is a value (tuples for per-joint and vector keys)."""

    source: str                              # the file as it was named
    values: Mapping[str, Any]                # "section.key" -> value (no contacts, no declared contacts)
    contacts: tuple[Mapping[str, Any], ...]  # one mapping per [[contacts]] table, keys without prefix
    model: Any                               # the RobotModel (immutable)
    declared: tuple[Mapping[str, Any], ...] = ()  # one mapping per [[declared]] table, keys without prefix
    payloads: tuple[Mapping[str, Any], ...] = ()  # one mapping per [[payloads]] table, keys without prefix

    def __getitem__(self, key):
        return self.values[key]

    @property
    def mode(self) -> str:
        return self.values["simulation.mode"]

    def same_as(self, other: "Config") -> bool:
        """Same resolved values, contacts and declared contacts (the source file may differ)."""
        return dict(self.values) == dict(other.values) and all(
            [dict(c) for c in getattr(self, a)] == [dict(c) for c in getattr(other, a)] for a in ARRAYS)

    def __reduce__(self):
        """Pickled as its values, contacts, declared contacts and payloads (what the parent holds in memory,
        with_values changes included: safereflex tune's worker processes get exactly that); the
        immutable model is rebuilt from the robot.* values on the other side and checked against
        this one (model_fingerprint)."""
        return _unpickle_config, (self.source, dict(self.values), [dict(c) for c in self.contacts],
                                  model_fingerprint(self.model), [dict(d) for d in self.declared],
                                  [dict(p) for p in self.payloads])

    def with_values(self, changes: Mapping[str, Any], contacts=None) -> "Config":
        """A copy with some resolved values (and, if given, the contacts) replaced, NOT validated
        again: for programs that vary a validated configuration (safereflex tune). The robot.*
        keys cannot change (the model is built from them): load a new configuration instead."""
        values = dict(self.values)
        for key, value in changes.items():
            if key not in values:
                raise KeyError(f"with_values: {key!r} is not a key of this configuration")
            if key.startswith("robot.") and value != values[key]:
                raise KeyError(f"with_values: {key!r}: the model is built from the robot.* keys; expected them "
                               "unchanged (load a configuration with the other robot instead)")
            values[key] = value
        frozen = self.contacts if contacts is None else tuple(types.MappingProxyType(dict(c)) for c in contacts)
        return dataclasses.replace(self, values=types.MappingProxyType(values), contacts=frozen)

    def with_output_dir(self, path) -> "Config":
        """A copy with output.dir replaced (the command line's --out)."""
        values = dict(self.values)
        values["output.dir"] = str(Path(path).resolve())
        return dataclasses.replace(self, values=types.MappingProxyType(values))

    # fresh binding objects
    def simulation_config(self):
        """A new SimulationConfig (elastic mode)."""
        _require_mode(self, E)
        return _elastic_config(self.model, self.values, self.contact_specs(), self.declared_contacts(),
                               self.payload_switches())

    def rigid_pipeline_config(self):
        """A new RigidPipelineConfig (rigid mode)."""
        _require_mode(self, R)
        return _rigid_config(self.model, self.values, self.declared_contacts())

    def rigid_simulation_config(self):
        """A new RigidSimulationConfig (rigid mode), for safereflex.simulate_rigid."""
        _require_mode(self, R)
        return _rigid_simulation_config(self.model, self.values, self.contact_specs(), self.declared_contacts(),
                                        self.payload_switches())

    def contact_specs(self) -> list:
        """New ContactSpec objects, one per [[contacts]] table."""
        return [_contact_spec(self.model, c) for c in self.contacts]

    def declared_contacts(self) -> list:
        """New DeclaredContact objects, one per [[declared]] table (the pipeline's declared)."""
        return [_declared_contact(d) for d in self.declared]

    def payload_switches(self) -> list:
        """New PayloadSwitch objects, one per [[payloads]] table (both simulation configs' payloads)."""
        return [_payload_switch(p) for p in self.payloads]

    def trajectory(self):
        """(start [rad or m], end [rad or m], cruise speed [rad/s], acceleration [rad/s^2], t_start [s])."""
        v = self.values
        return (_models.posture_to_si(self.model, v["trajectory.start_deg"]),
                _models.posture_to_si(self.model, v["trajectory.end_deg"]),
                math.radians(v["trajectory.speed_deg_s"]), math.radians(v["trajectory.acceleration_deg_s2"]),
                v["trajectory.t_start"])

    def effective(self) -> dict:
        """The effective configuration as nested plain data (sections, then contacts and declared
        contacts)."""
        out: dict = {}
        for path, value in self.values.items():
            node = out
            *tables, key = path.split(".")
            for t in tables:
                node = node.setdefault(t, {})
            node[key] = list(value) if isinstance(value, tuple) else value
        for array in ARRAYS:  # contacts, declared, payloads
            if getattr(self, array):
                out[array] = [{k: list(v) if isinstance(v, tuple) else v for k, v in t.items()}
                              for t in getattr(self, array)]
        return out

    def to_toml(self) -> str:
        head = (f"# Effective configuration of {self.source}: every key with its value, defaults filled in.\n"
                f"# Generated by safereflex {_version()}; `safereflex simulate` reads it back unchanged.\n")
        return head + dumps_toml(self.effective())


def _require_mode(cfg, mode):
    if cfg.mode != mode:
        raise ValueError(f"{cfg.source}: simulation.mode is '{cfg.mode}', not '{mode}'")


def _version():
    from .. import __version__

    return __version__


# ---- loading -----------------------------------------------------------------------------------

def load_config(path) -> Config:
    """Read, validate and resolve a configuration file; raises ConfigError (a ValueError) or
    FileNotFoundError naming the file, before anything is built or run."""
    source = str(path)
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{source}: configuration file not found")
    if p.is_dir():
        raise IsADirectoryError(f"{source}: is a folder, expected a TOML configuration file")
    try:
        raw = _toml.loads(p.read_text(encoding="utf-8"))
    except _toml.TOMLDecodeError as e:
        raise ConfigError(f"{source}: TOML error: {e}") from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"{source}: not a UTF-8 text file ({e})") from None
    return _Loader(source, p.resolve().parent).load(raw)


def loads_config(text: str, source: str = "<string>", base_dir=".") -> Config:
    """Same as load_config for TOML text; relative paths are taken from base_dir."""
    try:
        raw = _toml.loads(text)
    except _toml.TOMLDecodeError as e:
        raise ConfigError(f"{source}: TOML error: {e}") from None
    return _Loader(source, Path(base_dir).resolve()).load(raw)


class _Loader:
    def __init__(self, source: str, base_dir: Path):
        self.source, self.base_dir = source, base_dir
        self.model = None

    def error(self, path, value, expected) -> ConfigError:
        return ConfigError(f"{self.source}: {path} = {_show(value)}: expected {expected}")

    # -- 1. structure: split the parsed TOML into given values, refusing unknown keys
    def walk(self, raw: dict):
        """(given: "section.key" -> value, arrays: array name -> one dict per table, keys without
        prefix)."""
        given: dict[str, Any] = {}
        arrays: dict[str, list[dict[str, Any]]] = {array: [] for array in ARRAYS}
        for key, value in raw.items():
            if key in ARRAYS:
                arrays[key] = self._walk_array(key, value)
            elif key in SECTIONS:
                if not isinstance(value, dict):
                    raise self.error(key, value, f"a table ([{key}] section)")
                self._walk_table(value, key, key, given)
            else:
                raise self.unknown(key, key)
        return given, arrays

    def _walk_array(self, array, value):
        """An array of tables ([[contacts]], [[declared]]): a list of tables, at most as many as it may have."""
        if not (isinstance(value, list) and all(isinstance(c, dict) for c in value)):
            raise self.error(array, value, f"an array of tables ([[{array}]] sections)")
        limit = ARRAYS[array]
        if limit is not None and len(value) > limit[0]:
            raise ConfigError(f"{self.source}: {len(value)} [[{array}]] tables: expected at most {limit[0]} ({limit[1]})")
        return [self._walk_table(table, f"{array}[]", f"{array}[{i}]", {}) for i, table in enumerate(value)]

    def _walk_table(self, table, schema_prefix, shown_prefix, into):
        in_array = schema_prefix.endswith("[]")  # a table of an array: keys without prefix, no sub-tables
        for key, value in table.items():
            schema_path, shown = f"{schema_prefix}.{key}", f"{shown_prefix}.{key}"
            if schema_path in BY_PATH:  # a table given for a value is refused by convert(), with the model known
                into[key if in_array else schema_path] = value
            elif schema_path in TABLES and not in_array:
                if not isinstance(value, dict):
                    raise self.error(shown, value, f"a table ([{shown}] section)")
                self._walk_table(value, schema_path, shown, into)
            else:
                raise self.unknown(schema_path, shown)
        return into

    def unknown(self, schema_path, shown) -> ConfigError:
        """Unknown key: suggest the closest key of the same table, else the same name in another
        table (a key in the wrong section), else list the table's keys."""
        msg = f"unknown key '{shown}' in {self.source}"
        prefix, last = schema_path.rsplit(".", 1) if "." in schema_path else ("", schema_path)
        siblings = [k.rsplit(".", 1)[-1] for k in KNOWN if "." in k and k.rsplit(".", 1)[0] == prefix] if prefix \
            else list(SECTIONS)
        close = [f"{prefix}.{m}" if prefix else m for m in difflib.get_close_matches(last, siblings, n=1, cutoff=0.6)]
        if not close:
            close = [k for k in KNOWN if k.rsplit(".", 1)[-1] == last] or [
                k for m in difflib.get_close_matches(last, [k.rsplit(".", 1)[-1] for k in KNOWN], n=1, cutoff=0.85)
                for k in KNOWN if k.rsplit(".", 1)[-1] == m]
        if close:
            suggestion = f"[[{close[0][:-2]}]]" if close[0].endswith("[]") else close[0]  # an array of tables
            for array, array_prefix in zip(ARRAYS, ARRAY_PREFIXES):  # a key of the same table: its index
                if shown.startswith(f"{array}[") and suggestion.startswith(array_prefix):
                    suggestion = shown.split("]", 1)[0] + "]." + suggestion[len(array_prefix):]
            return ConfigError(f"{msg}; did you mean '{suggestion}'?")
        where = (f"[[{prefix[:-2]}]]" if prefix.endswith("[]") else f"[{prefix}]") if prefix else "the top level"
        return ConfigError(f"{msg}; known keys in {where}: {', '.join(siblings)}")

    # -- 2. values
    def convert(self, field: Field, value, shown: str):
        """The given value checked and converted (tuples for lists); raises ConfigError."""
        t = field.type
        if t in ("float", "int"):
            return self._number(field, value, shown)
        if t == "bool":
            if not isinstance(value, bool):
                raise self.error(shown, value, "true or false")
            return value
        if t in ("str", "path", "dir"):
            if not isinstance(value, str) or (t != "str" and not value):
                raise self.error(shown, value, TYPE_TEXT[t])
            if field.choices and value not in field.choices:
                raise self.error(shown, value, "one of " + ", ".join(repr(c) for c in field.choices))
            if t == "path":
                resolved = (self.base_dir / value).resolve()
                if not resolved.is_file():
                    raise ConfigError(f"{self.source}: {shown} = {value!r}: file not found (looked for {resolved})")
                return str(resolved)
            if t == "dir":
                return str(Path(value).resolve())
            return value
        if t == "vec3":
            return self._list(field, value, shown, 3, "a list of 3 numbers")
        if t == "range":
            lo, hi = self._list(field, value, shown, 2, _expected(field))
            if lo > hi:
                raise self.error(shown, value, _expected(field) + " with low <= high")
            return lo, hi
        if t in ("joints", "posture"):
            n = self.model.dof
            what = f"a list of {n} numbers (one per joint of '{self.model.name}')"
            if t == "joints":
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    return (self._number(field, value, shown),) * n
                what = "a number or " + what
            return self._list(field, value, shown, n, what)
        if t == "link":
            n = self.model.dof
            if isinstance(value, int) and not isinstance(value, bool):
                if not 0 <= value < n:
                    raise self.error(shown, value, f"a body index 0 .. {n - 1} (0-based) or a link name of "
                                                   f"'{self.model.name}' ({', '.join(self.model.link_names)})")
                return value
            if isinstance(value, str):
                if value not in self.model.link_names:
                    close = difflib.get_close_matches(value, self.model.link_names, n=1)
                    hint = f"; did you mean {close[0]!r}?" if close else ""
                    raise self.error(shown, value, "a link moved by a joint of "
                                                   f"'{self.model.name}': {', '.join(self.model.link_names)}{hint}")
                return self.model.link_names.index(value)
            raise self.error(shown, value, TYPE_TEXT["link"])
        raise AssertionError(t)  # pragma: no cover

    def _number(self, field, value, shown):
        integer = field.type == "int"
        ok = isinstance(value, int) if integer else isinstance(value, (int, float))
        if isinstance(value, bool) or not ok:
            raise self.error(shown, value, _expected(field, self.model, scalar=True))
        x = int(value) if integer else float(value)
        if integer and not -INT_LIMIT < x < INT_LIMIT:  # what the C++ fields (int) hold
            raise self.error(shown, value, f"an integer of magnitude below 2^31 ({_expected(field, self.model, scalar=True)})")
        if math.isnan(x) or (math.isinf(x) and not field.allow_inf):
            raise self.error(shown, value, _expected(field, self.model, scalar=True))
        if field.choices and x not in field.choices:
            raise self.error(shown, value, "one of " + ", ".join(str(c) for c in field.choices))
        if field.check and not (math.isinf(x) and field.allow_inf and x > 0) and not field.check(x):
            raise self.error(shown, value, _expected(field, self.model, scalar=True))
        return x

    def _list(self, field, value, shown, n, what):
        if not isinstance(value, list):
            raise self.error(shown, value, what)
        if len(value) != n:
            raise ConfigError(f"{self.source}: {shown} = {_show(value)}: expected {what}, got {len(value)} values")
        return tuple(self._number(dataclasses.replace(field, type="float"), x, f"{shown}[{i}]")
                     for i, x in enumerate(value))

    # -- 3. the whole file
    def load(self, raw: dict) -> Config:
        given, raw_arrays = self.walk(raw)
        self.given_speed = "trajectory.speed_deg_s" in given
        if "thresholds.r_low" in given and "thresholds.r_low_fraction" in given:
            raise ConfigError(f"{self.source}: thresholds.r_low and thresholds.r_low_fraction are both given; expected "
                              "one of them (r_low_fraction sets r_low when r_low is not given, and would be ignored)")
        self.model = self.load_model(given)
        values: dict[str, Any] = {}
        for key in ("robot.builtin", "robot.urdf", "robot.base", "robot.tip", "robot.drive", "robot.gravity"):
            if key in given:
                values[key] = self.convert(BY_PATH[key], given[key], key)
        values["robot.gravity"] = values.get("robot.gravity", BY_PATH["robot.gravity"].default)
        mode = self.convert(BY_PATH["simulation.mode"], given["simulation.mode"], "simulation.mode") \
            if "simulation.mode" in given else (E if self.model.has_drive else R)
        if mode == E and not self.model.has_drive:
            raise ConfigError(f"{self.source}: simulation.mode = 'elastic': model '{self.model.name}' has no drive "
                              "parameters (B, K, D); give robot.drive (docs/drive-parameters.md) or use mode 'rigid'")
        values["simulation.mode"] = mode
        for f in FIELDS:
            if f.path in values or f.path.startswith(ARRAY_PREFIXES):
                continue
            if f.mode not in (None, mode):
                if f.path in given:
                    raise ConfigError(f"{self.source}: {f.path} applies to simulation.mode = '{f.mode}' only "
                                      f"(this configuration is '{mode}')")
                continue
            if f.path in given:
                values[f.path] = self.convert(f, given[f.path], f.path)
            elif f.default is REQUIRED:
                raise ConfigError(f"{self.source}: missing key '{f.path}' ({_expected(f, self.model)})")
            elif f.default not in (OPTIONAL, DERIVED):
                d = f.default
                values[f.path] = (d,) * self.model.dof if f.type == "joints" else d
        try:
            self.fill_derived(values)
        except ConfigError:
            raise
        except ValueError as e:
            raise ConfigError(f"{self.source}: {e}") from None
        self.check_model(values)
        contacts = [self.contact(i, c, values) for i, c in enumerate(raw_arrays["contacts"])]
        declared = [self.declared(i, d) for i, d in enumerate(raw_arrays["declared"])]
        payloads = [self.table("payloads", i, p) for i, p in enumerate(raw_arrays["payloads"])]
        self.check_meaning(values, contacts, given, declared, payloads)
        # build the binding objects once: the C++ defaults fill what is still derived, then the
        # C++ checks run on exactly what a simulation will get
        specs = [_contact_spec(self.model, c) for c in contacts]
        for i, (c, s) in enumerate(zip(contacts, specs)):
            for key in ("label", "probe_radius", "radius", "stiffness", "exponent", "damping", "mass",
                        "anchor_stiffness", "anchor_damping", "ramp"):
                if key not in c and _applies(BY_PATH[CONTACT_PREFIX + key], c["kind"]):
                    c[key] = getattr(s, key)
        declared_objs = [_declared_contact(d) for d in declared]
        switches = [_payload_switch(p) for p in payloads]
        try:
            if mode == E:
                obj = _elastic_config(self.model, values, specs, declared_objs, switches)
                _read_back_elastic(obj, values)
                obj.pipeline.validate(self.model)  # first: its fields relative to the pipeline, as in the rigid mode
                obj.validate(self.model)
                _core.ElasticPipeline(self.model, obj.pipeline)  # the constructor's checks too (r_stop ...)
            else:
                obj = _rigid_simulation_config(self.model, values, specs, declared_objs, switches)
                _read_back_rigid(obj.pipeline, values)
                obj.pipeline.validate(self.model)  # first: its fields relative to the pipeline, as in the elastic mode
                obj.validate(self.model)
                _core.RigidPipeline(self.model, obj.pipeline)
        except ValueError as e:
            raise _cpp_error(self.source, e) from None
        ordered = {f.path: values[f.path] for f in FIELDS if f.path in values}
        freeze = lambda array, tables: tuple(types.MappingProxyType({k: t[k] for k in _table_order(array, t)})
                                             for t in tables)
        return Config(self.source, types.MappingProxyType(ordered), freeze("contacts", contacts), self.model,
                      freeze("declared", declared), freeze("payloads", payloads))

    def load_model(self, given):
        builtin, urdf = given.get("robot.builtin"), given.get("robot.urdf")
        if builtin is None and urdf is None:
            raise ConfigError(f"{self.source}: missing key 'robot.builtin' or 'robot.urdf' (the arm: a built-in name, "
                              f"one of {', '.join(_models.names())}, or a URDF file with robot.base and robot.tip)")
        if builtin is not None and urdf is not None:
            raise ConfigError(f"{self.source}: robot.builtin and robot.urdf are both given; expected one of them")
        for key in ("robot.builtin", "robot.urdf", "robot.base", "robot.tip", "robot.drive", "robot.gravity"):
            if key in given:
                self.convert(BY_PATH[key], given[key], key)
        if builtin is None:
            for key in ("robot.base", "robot.tip"):
                if key not in given:
                    raise ConfigError(f"{self.source}: missing key '{key}' (robot.urdf needs robot.base and robot.tip)")
        elif "robot.base" in given or "robot.tip" in given:
            raise ConfigError(f"{self.source}: robot.base and robot.tip go with robot.urdf, not robot.builtin")
        drive = self.convert(BY_PATH["robot.drive"], given["robot.drive"], "robot.drive") if "robot.drive" in given else None
        gravity = self.convert(BY_PATH["robot.gravity"], given["robot.gravity"], "robot.gravity") \
            if "robot.gravity" in given else BY_PATH["robot.gravity"].default
        if urdf is not None:
            urdf = self.convert(BY_PATH["robot.urdf"], urdf, "robot.urdf")
        try:
            return build_model(builtin, urdf, given.get("robot.base"), given.get("robot.tip"), drive, gravity)
        except ConfigError:
            raise
        except ValueError as e:
            raise ConfigError(f"{self.source}: robot: {e}") from None

    def fill_derived(self, v):
        m = self.model
        if "trajectory.end_deg" not in v:
            v["trajectory.end_deg"] = v["trajectory.start_deg"]
        if "trajectory.move_time" in v:
            v["trajectory.speed_deg_s"] = self.speed_for(v.pop("trajectory.move_time"), v)
        if "tune.speed_deg_s" not in v:
            v["tune.speed_deg_s"] = (v["trajectory.speed_deg_s"],) * 2
        if "thresholds.r_low" not in v:  # the effective configuration has r_low (one setting of the thresholds)
            fraction = v.pop("thresholds.r_low_fraction", _core.defaults.THRESHOLD_FRACTION)
            v["thresholds.r_low"] = _tuple(_core.DetectionConfig.from_torque_limits(m, fraction).r_low)
        if "supervisor.r_stop" not in v:
            v["supervisor.r_stop"] = _core.defaults.r_stop(np.asarray(v["thresholds.r_low"], float))
        if "output.dir" not in v:
            stem = Path(self.source).name.removesuffix(".toml") or "simulation"
            v["output.dir"] = str(Path("results", "simulate", stem).resolve())

    def speed_for(self, T, v):
        """The cruise speed [deg/s] that makes the trapezoid last T: L/v + v/a = T."""
        if self.given_speed:
            raise ConfigError(f"{self.source}: trajectory.speed_deg_s and trajectory.move_time are both given; "
                              "expected one of them")
        L = max(abs(b - a) for a, b in zip(v["trajectory.start_deg"], v["trajectory.end_deg"]))
        a = v["trajectory.acceleration_deg_s2"]
        if L == 0.0:
            raise self.error("trajectory.move_time", T, "no move_time: the trajectory does not move (end_deg = start_deg)")
        if a * T * T < 4.0 * L:
            raise self.error("trajectory.move_time", T, f"a number >= {2.0 * math.sqrt(L / a):.6g} [s] (the fastest "
                                                        f"profile over {L:g} deg at {a:g} deg/s^2)")
        return 0.5 * (a * T - math.sqrt(a * a * T * T - 4.0 * a * L))

    def check_model(self, v):
        m = self.model
        below = min(min(v["thresholds.r_low"]), v["thresholds.r_norm"])
        if not v["supervisor.r_stop"] < below:
            raise self.error("supervisor.r_stop", v["supervisor.r_stop"], f"a number below every detection threshold "
                             f"(the smallest of thresholds.r_low and thresholds.r_norm: {below:g}) [N m]")
        # postures: deg for revolute joints, m for prismatic ones (models.posture_units)
        units, q_lo, q_hi = _models.posture_units(m), _models.posture_from_si(m, m.q_min), _models.posture_from_si(m, m.q_max)
        for key in ("trajectory.start_deg", "trajectory.end_deg"):
            for i, x in enumerate(v[key]):
                lo, hi = q_lo[i], q_hi[i]
                if not lo <= x <= hi:
                    raise self.error(f"{key}[{i}]", x, f"within the limits of joint '{m.joint_names[i]}', "
                                                       f"[{lo:g}, {hi:g}] {units[i]}")
        for i, off in enumerate(v["tune.trajectory_offset_deg"]):
            lo, hi = q_lo[i], q_hi[i]
            a, b = sorted((v["trajectory.start_deg"][i], v["trajectory.end_deg"][i]))
            room = min(a - lo, hi - b)
            if off > room:
                raise self.error(f"tune.trajectory_offset_deg[{i}]", off, f"a number <= {room:g} [{units[i]}] (the "
                                 f"trajectory of joint '{m.joint_names[i]}' spans [{a:g}, {b:g}] {units[i]} within its "
                                 f"limits [{lo:g}, {hi:g}] {units[i]})")

    def check_meaning(self, v, contacts, given, declared=(), payloads=()):
        """What is valid key by key but means nothing as a whole: an error (ConfigError naming the
        key) when the run could not show anything, a ConfigWarning when part of it is ignored."""
        T = v["simulation.duration"]
        rate_key = "simulation.joint_rate_hz" if v["simulation.mode"] == E else "simulation.rate_hz"
        ticks = int(math.floor(T * v[rate_key] + 0.5))  # the simulators' tick count (llround, both > 0)
        samples = -(-ticks // v["simulation.record_every"])
        if ticks < 2:
            raise self.error(rate_key, v[rate_key], f"a rate giving at least 2 ticks over simulation.duration = {T:g} s "
                             f"(it gives {ticks}: a trace of at most one sample)")
        if samples < 2:
            raise self.error("simulation.record_every", v["simulation.record_every"], f"at most {ticks - 1} (the run has "
                             f"{ticks} ticks: {T:g} s at {v[rate_key]:g} Hz; this records {samples} sample)")
        detector = -(-ticks // v["simulation.divider"]) if v["simulation.mode"] == E else ticks
        if v["thresholds.min_samples"] > detector:
            raise self.error("thresholds.min_samples", v["thresholds.min_samples"], f"at most {detector} (the detector "
                             f"sees {detector} samples in the run: it could never detect)")
        moves = any(a != b for a, b in zip(v["trajectory.start_deg"], v["trajectory.end_deg"]))
        if moves and v["trajectory.t_start"] >= T:
            raise self.error("trajectory.t_start", v["trajectory.t_start"], f"a time before the end of the run "
                             f"(simulation.duration = {T:g} s): the motion would never begin")
        for key in ("sensors.delay_ticks", "reaction.delay_ticks"):
            if key in v and v[key] >= ticks:
                raise self.error(key, v[key], f"fewer than the run's {ticks} ticks (simulation.duration = {T:g} s): "
                                 "nothing would arrive before the end")
        for i, c in enumerate(contacts):
            where = f"contacts[{i}]"
            if c["kind"] == "push":
                if c["t0"] >= T:
                    raise self.error(f"{where}.t0", c["t0"], f"a start before the end of the run (simulation.duration "
                                     f"= {T:g} s): the push would never act")
                if c["t1"] > T:
                    self.warn(f"{where}.t1 = {c['t1']:g} s is after the end of the run (simulation.duration = {T:g} s): "
                              "the push is cut off there")
        for i, p in enumerate(payloads):
            if i > 0 and p["t"] < payloads[i - 1]["t"]:
                raise self.error(f"payloads[{i}].t", p["t"], f"a time >= payloads[{i - 1}].t = {payloads[i - 1]['t']:g} "
                                 "[s] (the [[payloads]] tables in time order)")
            if p["t"] >= T:
                self.warn(f"payloads[{i}].t = {p['t']:g} s is not before the end of the run (simulation.duration = "
                          f"{T:g} s): the load never comes")
        for i, d in enumerate(declared):
            if d["t_begin"] >= T:
                self.warn(f"declared[{i}].t_begin = {d['t_begin']:g} s is not before the end of the run "
                          f"(simulation.duration = {T:g} s): the declaration is never active")
        if v["simulation.mode"] == E and "reaction.K_R" in given and v["reaction.strategy"] not in (3, 4) \
                and any(v["reaction.K_R"]):
            self.warn(f"reaction.K_R is given but reaction.strategy = {v['reaction.strategy']} does not use it (only "
                      "strategies 3 and 4 do)")
        if v["tune.payload_kg"] == 0 and any(v["tune.payload_offset"]):
            self.warn("tune.payload_offset is given but tune.payload_kg = 0: there is no payload to place")
        noises = ("sensors.torque_noise",) if v["simulation.mode"] == E else ("sensors.position_noise",
                                                                                "sensors.velocity_noise")
        # (the effective configuration has every key: a warning only for a value that means a change)
        if tuple(v["tune.noise_scale"]) != (1.0, 1.0) and not any(any(v[k]) for k in noises):
            self.warn(f"tune.noise_scale is given but {' and '.join(noises)} are 0: there is no noise to scale")
        if v["tune.speed_deg_s"][0] != v["tune.speed_deg_s"][1] and not moves:
            self.warn("tune.speed_deg_s is given but the trajectory does not move (trajectory.end_deg = start_deg)")

    def warn(self, message):
        warnings.warn(f"{self.source}: {message}", ConfigWarning, stacklevel=4)

    def table(self, array, i, raw: dict, kind=None) -> dict:
        """Table i of an array of tables (contacts[i], declared[i]): its keys converted, then the
        defaults of the keys not given (of those that apply to the contact's kind); a required key
        missing is an error."""
        where, prefix = f"{array}[{i}]", f"{array}[]."
        t = {} if kind is None else {"kind": kind}
        for key, value in raw.items():
            f = BY_PATH[prefix + key]
            if not _applies(f, kind):
                raise ConfigError(f"{self.source}: {where}.{key} does not apply to kind {kind!r} "
                                  f"(only to {', '.join(map(repr, f.kinds))})")
            t[key] = self.convert(f, value, f"{where}.{key}")
        for f in FIELDS:
            key = f.path[len(prefix):]
            if not f.path.startswith(prefix) or key in t or not _applies(f, kind):
                continue
            if f.default is REQUIRED:
                raise ConfigError(f"{self.source}: missing key '{where}.{key}' ({_expected(f, self.model)})")
            if f.default not in (OPTIONAL, DERIVED):
                t[key] = f.default
        return t

    def contact(self, i, raw: dict, values) -> dict:
        where = f"contacts[{i}]"
        if "kind" not in raw:
            raise ConfigError(f"{self.source}: missing key '{where}.kind' (one of {', '.join(map(repr, KINDS))})")
        kind = self.convert(BY_PATH["contacts[].kind"], raw["kind"], f"{where}.kind")
        c = self.table("contacts", i, raw, kind)
        if kind in SPHERES:
            if ("centre" in c) == ("path_fraction" in c):
                raise ConfigError(f"{self.source}: {where}: expected exactly one of 'centre' (the obstacle, world "
                                  "frame [m]) and 'path_fraction' (placed on the probe's path)")
            if "path_fraction" in c:
                c["centre"] = self.place(c, values, where)
                t_touch = _time_at_fraction(values, c["path_fraction"])
                if t_touch >= values["simulation.duration"]:
                    raise self.error(f"{where}.path_fraction", c["path_fraction"], f"a point of the path reached before "
                                     f"the end of the run: the probe gets there at t = {t_touch:.4g} s, after "
                                     f"simulation.duration = {values['simulation.duration']:g} s (the contact would "
                                     "never happen)")
                del c["path_fraction"]
        if "label" not in c:
            c["label"] = kind
        return c

    def declared(self, i, raw: dict) -> dict:
        """A [[declared]] table (detection/declared_contact.hpp): what the C++ check refuses, refused
        here first with the key and the value."""
        where = f"declared[{i}]"
        d = self.table("declared", i, raw)
        if not any(d["direction"]):
            raise self.error(f"{where}.direction", d["direction"], "a direction: 3 numbers, not all 0 (the force "
                                                                   "expected on the arm, world frame)")
        if not d["t_end"] > d["t_begin"]:
            raise self.error(f"{where}.t_end", d["t_end"], f"a time after {where}.t_begin = {d['t_begin']:g} [s]")
        return d

    def place(self, c, values, where):
        """The obstacle centre straight ahead of the probe where it is at path_fraction of the
        trajectory, just touching (distance radius + probe_radius)."""
        q0 = _models.posture_to_si(self.model, values["trajectory.start_deg"])
        q1 = _models.posture_to_si(self.model, values["trajectory.end_deg"])
        if not np.any(q1 != q0):
            raise ConfigError(f"{self.source}: {where}.path_fraction: the trajectory does not move "
                              "(trajectory.end_deg = start_deg); give contacts[].centre instead")
        defaults = _contact_spec(self.model, {**c, "centre": (0.0, 0.0, 0.0)})
        q = q0 + c["path_fraction"] * (q1 - q0)
        point = np.array(c["point"])
        p = _core.point_position(self.model, q, c["body"], point)
        v = _core.point_jacobian(self.model, q, c["body"], point)[3:] @ (q1 - q0)
        if np.linalg.norm(v) < 1e-9:
            raise ConfigError(f"{self.source}: {where}.path_fraction = {c['path_fraction']:g}: the probe does not "
                              "move there; give contacts[].centre instead")
        return _tuple(p + (defaults.radius + defaults.probe_radius) * v / np.linalg.norm(v))


def _time_at_fraction(values, fraction: float) -> float:
    """When the trajectory's TrapezoidProfile has covered `fraction` of its path [s] (bisection
    on the longest-path joint, whose position is monotonic along the profile)."""
    q0, q1 = np.radians(values["trajectory.start_deg"]), np.radians(values["trajectory.end_deg"])
    profile = _core.TrapezoidProfile(q0, q1, math.radians(values["trajectory.speed_deg_s"]),
                                     math.radians(values["trajectory.acceleration_deg_s2"]), values["trajectory.t_start"])
    j = int(np.argmax(np.abs(q1 - q0)))
    lo, hi = values["trajectory.t_start"], values["trajectory.t_start"] + profile.duration
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if (profile.sample(mid)[0][j] - q0[j]) / (q1[j] - q0[j]) < fraction:
            lo = mid
        else:
            hi = mid
    return hi


# ---- writing TOML ------------------------------------------------------------------------------

def build_model(builtin, urdf, base, tip, drive, gravity):
    """The RobotModel of the [robot] table, from resolved values: a built-in name or a URDF file
    (with its base and tip links), an optional drive file, the gravity vector."""
    if builtin is not None:
        model = _models.builtin(builtin)
        if drive is not None:
            model = model.with_drive_file(drive)
        if tuple(model.gravity) != tuple(gravity):
            model = model.with_gravity(np.array(gravity))
        return model
    return _models.from_urdf(urdf, base_link=base, tip_link=tip, gravity=np.array(gravity), drive_file=drive)


def model_fingerprint(model) -> tuple:
    """What tells two RobotModels apart: names, limits, drive data, and M(q) and g(q) at a fixed
    posture inside the limits (geometry and inertia); equal for models built from the same files."""
    q = np.clip(np.linspace(0.3, -0.4, model.dof), model.q_min, model.q_max)
    dyn = _core.Dynamics(model)
    arrays = [model.masses, model.gravity, model.q_min, model.q_max, model.qd_max, model.tau_max,
              dyn.mass_matrix(q), dyn.gravity(q)]
    if model.has_drive:
        arrays += [model.B, model.K, model.D, model.gear_ratio]
    return (model.name, tuple(model.joint_names), tuple(model.link_names), model.has_drive,
            tuple(np.asarray(a, float).tobytes() for a in arrays))


def _unpickle_config(source, values, contacts, fingerprint, declared=(), payloads=()):
    """Config.__reduce__'s inverse: the model rebuilt from the robot.* values, checked against the
    sender's."""
    v = values
    model = build_model(v.get("robot.builtin"), v.get("robot.urdf"), v.get("robot.base"), v.get("robot.tip"),
                        v.get("robot.drive"), v["robot.gravity"])
    if model_fingerprint(model) != fingerprint:
        raise ValueError(f"{source}: the robot model rebuilt from robot.* ({v.get('robot.urdf') or v.get('robot.builtin')}"
                         f"{', ' + v['robot.drive'] if v.get('robot.drive') else ''}) differs from the one the "
                         "configuration was loaded with: a model file changed on disk since")
    return Config(source, types.MappingProxyType(dict(values)),
                  tuple(types.MappingProxyType(dict(c)) for c in contacts), model,
                  tuple(types.MappingProxyType(dict(d)) for d in declared),
                  tuple(types.MappingProxyType(dict(p)) for p in payloads))


def dumps_toml(data: Mapping[str, Any]) -> str:
    """Nested dicts (tables), lists of dicts (arrays of tables) and scalars / lists as TOML text,
    written by tomli_w. inf is written as TOML's inf (and reads back as float("inf")); nan is
    refused: it has no meaning in a configuration (and would not read back equal)."""
    _refuse_nan(data)
    return tomli_w.dumps(data)


def _refuse_nan(x) -> None:
    if isinstance(x, float) and math.isnan(x):
        raise ValueError("TOML writer: nan has no meaning in a configuration")
    for item in x.values() if isinstance(x, Mapping) else x if isinstance(x, (list, tuple)) else ():
        _refuse_nan(item)
