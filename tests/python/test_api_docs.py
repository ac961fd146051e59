"""docs/api.md, the API reference, against the installed package it documents.

scripts/gen_api.py writes the page from the docstrings and signatures of safereflex._core (the
pybind11 bindings) and of the Python modules. The page must be exactly what the generator
makes now: a docstring, a signature or a name changed since (in python/bindings/*.cpp after a
rebuild, or in python/safereflex/*.py) fails here until the page is regenerated.
"""

import difflib
import subprocess
import sys
from pathlib import Path

import pytest

from safereflex import _core

ROOT = Path(__file__).resolve().parents[2]
API = ROOT / "docs" / "api.md"
REGENERATE = ".venv/bin/python scripts/gen_api.py > docs/api.md"


@pytest.fixture(scope="module")
def generated():
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "gen_api.py")], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_api_reference_is_up_to_date(generated):
    current = API.read_text()
    if current != generated:
        diff = "".join(list(difflib.unified_diff(current.splitlines(True), generated.splitlines(True),
                                                 "docs/api.md", "scripts/gen_api.py output", n=1))[:40])
        pytest.fail(f"docs/api.md is out of date with the installed package; regenerate it with\n    {REGENERATE}\n"
                    f"(after a rebuild and reinstall when the bindings changed). First differences:\n{diff}")


def test_every_public_name_of_the_core_has_a_section(generated):
    missing = [n for n in dir(_core) if not n.startswith("_") and f"#### `{n}`" not in generated]
    assert not missing, f"gen_api.py left out {missing}"


def test_signatures_show_shapes_and_the_stub_argument_types(generated):
    # the binding signature of momentum_residual, made readable: array-like inputs, a 2-D result
    assert ("momentum_residual(model: RobotModel, q: ArrayLike, qd: ArrayLike, tau: ArrayLike, *, "
            "dt: float | None = None, t: ArrayLike | None = None, K_I: float | ArrayLike = 25.0, "
            "torque: str = 'sampled', progress: SimulationProgress = None) -> float64[:, :]") in generated
    assert "| `gravity` | `float64[3]` | read-only |" in generated   # RobotModel.gravity, a fixed-size vector
    assert "safereflex._core." not in generated.replace("`safereflex._core.", "")  # no module prefixes in types


def test_generated_text_does_not_depend_on_the_machine(generated):
    assert str(ROOT) not in generated
    assert " at 0x" not in generated
