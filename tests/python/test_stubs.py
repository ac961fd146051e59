"""The type stubs python/safereflex/_core.pyi against the compiled module they describe.

Every public name of safereflex._core (functions, classes, and each class's methods,
properties and enum members) must be in the stub, and the stub must name nothing the module
lacks. When pybind11-stubgen is installed, the stub must also be what scripts/gen_stubs.py
generates from the installed module now (a rebuild that changed a signature or docstring
needs `.venv/bin/python scripts/gen_stubs.py`).
"""

import ast
import importlib.util
from pathlib import Path

import pytest

from safereflex import _core

ROOT = Path(__file__).resolve().parents[2]
STUB = ROOT / "python" / "safereflex" / "_core.pyi"
REGENERATE = ".venv/bin/python scripts/gen_stubs.py"


def _stub_tree():
    return ast.parse(STUB.read_text(), filename=str(STUB))


def _class_members(node: ast.ClassDef) -> set:
    names = set()
    for item in node.body:
        if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(item.name)
        elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            names.add(item.target.id)
        elif isinstance(item, ast.Assign):
            names.update(t.id for t in item.targets if isinstance(t, ast.Name))
    return {n for n in names if not n.startswith("_")}


def _module_public():
    return {n for n in dir(_core) if not n.startswith("_")}


def test_py_typed_marker_is_shipped_beside_the_stub():
    assert (STUB.parent / "py.typed").is_file()


def test_stub_names_the_module_public_names_and_nothing_else():
    tree = _stub_tree()
    top = {n.name for n in tree.body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
    public = _module_public()
    assert public - top == set(), f"in safereflex._core but not in the stub: regenerate with {REGENERATE}"
    assert {n for n in top if not n.startswith("_")} - public == set(), \
        f"in the stub but not in safereflex._core: regenerate with {REGENERATE}"
    declared = next(ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.AnnAssign)
                    and getattr(n.target, "id", "") == "__all__")
    assert set(declared) == public


def test_stub_classes_have_exactly_the_members_of_the_module_classes():
    classes = {n.name: n for n in _stub_tree().body if isinstance(n, ast.ClassDef)}
    problems = []
    for name in sorted(_module_public()):
        obj = getattr(_core, name)
        if not isinstance(obj, type):
            continue
        real = {k for k in vars(obj) if not k.startswith("_")}
        stub = _class_members(classes[name])
        if real != stub:
            problems.append(f"{name}: missing {sorted(real - stub)}, extra {sorted(stub - real)}")
    assert not problems, "\n".join(problems) + f"\nregenerate with {REGENERATE}"


def test_array_arguments_are_typed_not_any():
    # the bindings take arrays as plain objects; the stub must say what they accept
    text = STUB.read_text()
    for arg in ("q", "qd", "tau", "theta", "tau_J"):
        assert f"{arg}: typing.Any" not in text
    assert "def momentum_residual(model: RobotModel, q: numpy.typing.ArrayLike" in text
    assert "K_I: float | numpy.typing.ArrayLike = 25.0" in text


@pytest.mark.skipif(importlib.util.find_spec("pybind11_stubgen") is None,
                    reason="pybind11-stubgen is not installed (.venv/bin/pip install pybind11-stubgen)")
def test_stub_is_what_the_generator_makes_from_the_installed_module():
    spec = importlib.util.spec_from_file_location("gen_stubs", ROOT / "scripts" / "gen_stubs.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    fresh = gen.generate()
    assert STUB.read_text() == fresh, (
        f"python/safereflex/_core.pyi is out of date with the installed safereflex._core: run {REGENERATE}")
