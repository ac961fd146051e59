"""Validated TOML configurations of a simulation (`safereflex simulate CONFIG`).

    cfg = safereflex.config.load_config("examples/configs/lwr3_balloon_strategy3.toml")
    cfg.mode                      # "elastic" or "rigid"
    cfg["thresholds.r_low"]       # every key resolved, defaults filled in (tuples per joint)
    cfg.simulation_config()       # a fresh SimulationConfig (elastic) ...
    cfg.rigid_pipeline_config()   # ... or RigidPipelineConfig (rigid); cfg.contact_specs()
    cfg.declared_contacts()       # the [[declared]] tables as DeclaredContact (in both configs' declared)
    cfg.payload_switches()        # the [[payloads]] tables as PayloadSwitch (in both simulation configs' payloads)
    cfg.to_toml()                 # the effective configuration; load_config() of it gives cfg again

One table, FIELDS, declares every key: its path, type, unit, default, allowed range and meaning.
Validation, defaults and the reference docs/configuration.md (reference_markdown(); regenerate
with `python -m safereflex.config docs/configuration.md`) all come from it.

Validation happens completely before anything runs, in this order: TOML syntax, unknown keys (the
closest known key is suggested), types, the robot (the model is loaded), per-joint lengths (= the
model's dof), ranges, what depends on the model (joint limits, link names, drive parameters),
then the C++ checks of the binding objects (validate()). Every error is a ConfigError (a ValueError
and a safereflex.ConfigError) whose message starts with the file name and names the key path, the
value and what was expected; one found by the C++ checks also carries the key as .field (mapped
from the C++ field path the check reports, see _cpp_key) and the joint as .index:

    cfg.toml: thresholds.r_low[3] = -2.0: expected a number > 0 [N m]
    unknown key 'observer.K_l' in cfg.toml; did you mean 'observer.K_I'?

A failing load raises and returns nothing; a successful one returns a new, read-only Config (its
values are tuples in read-only mappings; every binding object it hands out is a fresh copy).

Units as in the rest of the package (SI) except the trajectory postures, in degrees (metres for a
prismatic joint's entries) and its speed and acceleration in deg/s, deg/s^2. Paths in
the file (robot.urdf, robot.drive) are relative to the file's folder; output.dir is relative to
the current directory.

The package, by concern: schema.py (FIELDS, the checks, the text of a field or a value),
loading.py (load_config / loads_config, _Loader, Config, writing TOML), mapping.py (the binding
objects from a Config, the C++ checks' errors back onto keys), docs.py (reference_markdown).
Everything is importable from safereflex.config, as when it was one module.
"""

from __future__ import annotations

from .schema import (  # noqa: F401
    INT_LIMIT, ConfigError, ConfigWarning, REQUIRED, OPTIONAL, DERIVED, Check, POSITIVE, NONNEGATIVE, FRACTION, UNIT_OPEN,
    AT_LEAST_1, TYPE_TEXT, Field, E, R, KINDS, SPHERES, FIELDS, BY_PATH, MAX_DECLARED, ARRAYS, ARRAY_PREFIXES,
    CONTACT_PREFIX, SECTIONS, TABLES, KNOWN, _show, _applies, _table_order, _contact_order, _tuple, _expected,
)
from .mapping import (  # noqa: F401
    _CPP_KEYS, _cpp_key, _cpp_error, _arr, _detection, _supervisor, _section, _set_if, _elastic_config,
    _read_back_elastic, _rigid_config, _rigid_simulation_config, _read_back_rigid, _contact_spec, _declared_contact,
    _payload_switch,
)
from .loading import (  # noqa: F401
    Config, _require_mode, _version, load_config, loads_config, _Loader, dumps_toml, _refuse_nan, _toml,
)
from .docs import (  # noqa: F401
    _default_text, DOC_INTRO, SECTION_DOCS, reference_markdown, _main,
)

# the public names are documented (scripts/gen_api.py) and shown as safereflex.config's
for _obj in (ConfigError, ConfigWarning, Check, Field, Config, load_config, loads_config, dumps_toml, reference_markdown):
    _obj.__module__ = __name__
del _obj
