"""Atheris fuzz harness of the Python layer of safereflex (docs/fuzzing.md).

    .venv/bin/python tests/fuzz/atheris_bindings.py --target urdf -max_total_time=20 CORPUS_DIR [SEED_DIR ...]

Targets (--target, one per run):

  urdf     safereflex.RobotModel.from_urdf_string on fuzzed text, base/tip links and gravity
           (an input whose first line is "#<base> <tip> [gravity words]" names the links and
           the gravity argument, like the C++ target fuzz_urdf; otherwise the first <link name>
           of the text and the last one, and the default gravity);
  config   safereflex.config.loads_config on fuzzed TOML (the simulation configurations,
           seeds: examples/configs), when the installed package has it;
  rigid    RigidPipeline.tick on the built-in lwr3 with fuzzed arguments: arrays of every
           size, dtype and value (NaN, Inf, huge), lists, scalars, None, strings, requests;
  elastic  ElasticPipeline.tick likewise (strategy 0-4 chosen by the input).

Allowed outcomes: a result, ValueError or RuntimeError (the C++ std::invalid_argument /
std::runtime_error), TypeError for arguments of the wrong Python type; for `config` also
FileNotFoundError / IsADirectoryError (a path in the file that does not exist). Anything else
propagates and atheris reports it as a crash, with the input saved. A tick that returns must
keep the C++ tick invariants: a status other than "ok" only with state FAULT, the brake in
FAULT, and a finite command within +-tau_max. Non-finite input values must raise ValueError
(the bindings check them before the C++ tick would go to FAULT).

Runs against the installed package (`import safereflex`). The C++ core is not instrumented,
so coverage feedback comes from the Python layer (safereflex.*, instrumented on import) and the
harness's own branches (which kind of argument, which exception) only.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile

import atheris

with atheris.instrument_imports(include=["safereflex"]):
    import numpy as np
    import safereflex

    try:
        from safereflex import config as sr_config
    except ImportError:  # an installed package without the configuration loader
        sr_config = None

ALLOWED = (ValueError, RuntimeError, TypeError)
REQUESTS = ["none", "resume", "reset", "", "RESET", "stop", "none\x00"]
DTYPES = [np.float64, np.float32, np.int64, np.int8, np.complex128, np.bool_, object]

_lwr3 = None


def lwr3():
    global _lwr3
    if _lwr3 is None:
        _lwr3 = safereflex.models.lwr3()
    return _lwr3


# ---- argument makers --------------------------------------------------------------------------


@atheris.instrument_func
def fuzzed_float(fdp: atheris.FuzzedDataProvider) -> float:
    kind = fdp.ConsumeIntInRange(0, 7)
    if kind == 0:
        return fdp.ConsumeFloat()  # any double: NaN, +-Inf, denormals, huge
    if kind == 1:
        return fdp.PickValueInList([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, -0.0])
    return fdp.ConsumeFloatInRange(-4.0, 4.0)


@atheris.instrument_func
def fuzzed_vector(fdp: atheris.FuzzedDataProvider, n: int):
    """Mostly a well-formed (n,) float64 array; sometimes the wrong size, shape, dtype or type."""
    kind = fdp.ConsumeIntInRange(0, 15)
    if kind <= 9:
        return np.array([fuzzed_float(fdp) for _ in range(n)], dtype=np.float64)
    if kind == 10:
        size = fdp.ConsumeIntInRange(0, 2 * n + 1)
        return np.array([fuzzed_float(fdp) for _ in range(size)])
    if kind == 11:
        return np.zeros((n, fdp.ConsumeIntInRange(0, 3)))
    if kind == 12:
        dtype = fdp.PickValueInList(DTYPES)
        try:
            return np.array([fuzzed_float(fdp) for _ in range(n)]).astype(dtype)
        except (ValueError, OverflowError):
            return np.zeros(n, dtype=dtype)
    if kind == 13:
        return [fuzzed_float(fdp) for _ in range(n)]
    if kind == 14:
        return np.array([fuzzed_float(fdp) for _ in range(2 * n)])[::2]  # a strided view
    return fdp.PickValueInList([None, "q", 1.0, {}, object(), b"\x00" * 8, [None] * n])


def finite_array(x) -> bool | None:
    """True/False: x is a well-formed float array that is / is not all finite; None otherwise."""
    if isinstance(x, np.ndarray) and x.dtype in (np.float64, np.float32) and x.ndim == 1:
        return bool(np.all(np.isfinite(x)))
    return None


def check_output(out, model, where: str) -> None:
    tau = np.asarray(out.tau_cmd)
    tau_max = np.asarray(model.tau_max)
    if out.status != "ok" and out.state != safereflex.OperationState.fault:
        raise AssertionError(f"{where}: status {out.status} without state FAULT (state {out.state})")
    if out.state == safereflex.OperationState.fault and not out.brake:
        raise AssertionError(f"{where}: FAULT without a brake request")
    if tau.shape != tau_max.shape or not np.all(np.isfinite(tau)) or np.any(np.abs(tau) > tau_max):
        raise AssertionError(f"{where}: torque command {tau} not finite or outside +-tau_max {tau_max}")


# ---- targets ----------------------------------------------------------------------------------


@atheris.instrument_func
def fuzz_urdf(data: bytes) -> None:
    text = data.decode("utf-8", errors="replace")
    gravity = (0.0, 0.0, -9.81)
    if text.startswith("#"):
        header, _, text = text.partition("\n")
        words = header[1:].split(" ")
        base, tip = (words + ["", ""])[:2]
        if len(words) >= 3:  # gravity: numbers (float(): also nan, inf), or the words as they are
            try:
                gravity = tuple(float(w) for w in words[2:])
            except ValueError:
                gravity = words[2] if len(words) == 3 else words[2:]
    else:
        names = [part.split('"', 2)[1] for part in text.split("<link name=")[1:] if part.count('"') >= 2]
        base, tip = (names[0], names[-1]) if names else ("base_link", "tool0")
    try:
        model = safereflex.RobotModel.from_urdf_string(text, base_link=base, tip_link=tip, gravity=gravity)
    except ALLOWED:
        return
    if model.dof < 0 or len(model.joint_names) != model.dof:
        raise AssertionError("a loaded model's joint names do not match its dof")
    try:
        pipe = safereflex.RigidPipeline(model)
    except ALLOWED:
        return
    zero = np.zeros(model.dof)
    check_output(pipe.tick(zero, zero, zero), model, "tick on a fuzzed model")


@atheris.instrument_func
def fuzz_config(data: bytes) -> None:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return
    with tempfile.TemporaryDirectory() as base_dir:  # relative paths in the file point nowhere
        try:
            sr_config.loads_config(text, source="<fuzz>", base_dir=base_dir)
        except (ValueError, FileNotFoundError, IsADirectoryError):
            return


@atheris.instrument_func
def fuzz_rigid(data: bytes) -> None:
    fdp = atheris.FuzzedDataProvider(data)
    model = lwr3()
    n = model.dof
    try:
        pipe = safereflex.RigidPipeline(model)
    except ALLOWED:
        raise AssertionError("the default RigidPipeline of lwr3 was refused")
    for t in range(fdp.ConsumeIntInRange(1, 40)):
        args = [fuzzed_vector(fdp, n) for _ in range(3)]
        kw = {k: fuzzed_vector(fdp, n) if fdp.ConsumeBool() else None for k in ("q_d", "qd_d", "qdd_d")}
        kw["request"] = fdp.PickValueInList(REQUESTS)
        try:
            out = pipe.tick(*args, **kw)
        except ALLOWED:
            continue
        if any(finite_array(a) is False for a in args + [v for v in kw.values() if v is not None]):
            raise AssertionError("a tick with non-finite input values returned instead of raising ValueError")
        check_output(out, model, f"rigid tick {t}")
    pipe.events()


@atheris.instrument_func
def fuzz_elastic(data: bytes) -> None:
    fdp = atheris.FuzzedDataProvider(data)
    model = lwr3()
    n = model.dof
    strategy = fdp.ConsumeIntInRange(0, 4)
    pipe = safereflex.ElasticPipeline(model, safereflex.ElasticPipelineConfig.defaults(model, strategy))
    for t in range(fdp.ConsumeIntInRange(1, 40)):
        theta, tau_J = fuzzed_vector(fdp, n), fuzzed_vector(fdp, n)
        kw = {"q_d": fuzzed_vector(fdp, n)}
        for k in ("qd_d", "qdd_d", "qddd_d", "theta_dot"):
            kw[k] = fuzzed_vector(fdp, n) if fdp.ConsumeBool() else None
        kw["request"] = fdp.PickValueInList(REQUESTS)
        try:
            out = pipe.tick(theta, tau_J, **kw)
        except ALLOWED:
            continue
        if any(finite_array(a) is False for a in [theta, tau_J] + [v for v in kw.values() if v is not None]):
            raise AssertionError("a tick with non-finite input values returned instead of raising ValueError")
        check_output(out, model, f"elastic tick {t}")
    pipe.events()


TARGETS = {"urdf": fuzz_urdf, "config": fuzz_config, "rigid": fuzz_rigid, "elastic": fuzz_elastic}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    parser.add_argument("--target", choices=sorted(TARGETS), required=True)
    args, rest = parser.parse_known_args()
    if args.target == "config" and sr_config is None:
        print("atheris_bindings: the installed safereflex has no config module; nothing to fuzz", file=sys.stderr)
        sys.exit(0)
    atheris.Setup([sys.argv[0]] + rest, TARGETS[args.target])
    atheris.Fuzz()


if __name__ == "__main__":
    main()
