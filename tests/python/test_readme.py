"""The README and the guide docs/validating-on-your-robot.md say only what runs.

- README's Python snippets run, in order, in one namespace (in a scratch folder where
  tests/ and examples/ point into the repository), and what their comments claim holds.
- Every shell command of the README and the guide is accounted for: each `safereflex ...`
  command parses with the real command line, the cheap ones (model, replay, simulate) run with
  their output redirected into a scratch folder, and print what the text says they print;
  the others are listed in NOT_RUN with the reason.
- The C++ and CMake snippets are excerpts of examples/ (which CI builds and runs), line by line.
- The Panda floor numbers the guide quotes are what a replay gives now.
- Relative links of the pages resolve; the Python names docs/notation.md cites exist.
"""

import math
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import safereflex
from safereflex import _core, cli, logs, replay
from safereflex.fit import fit_model

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"
README = ROOT / "README.md"
GUIDE = ROOT / "docs" / "validating-on-your-robot.md"
PANDA_LOG = SHARED / "data" / "panda-exciting-trajectory"
PANDA = ("tests/data/robots/panda.urdf", "panda_link0", "panda_link8")
FRICTION = ROOT / "tests" / "data" / "robots" / "panda_friction.drive.toml"

RUN = {"model", "replay", "simulate", "fit", "payload"}  # subcommands cheap enough to run here (< 5 s each)
NOT_RUN = {  # every other shell command in the two pages, and why it is not run here
    "bash scripts/quickstart.sh main": "the quick start itself: sets up the machine and runs the main job",
    "bash scripts/quickstart.sh test": "the quick start itself: runs every test, this one included",
    "bash benches/run.sh": "builds and runs the C++ benchmarks (minutes); CI builds the benchmarks",
    ".venv/bin/python examples/mujoco_panda_obstacle.py --out results/mujoco_panda":
        "three MuJoCo runs; its --help is run here, tests/python/test_mujoco_plant.py runs the loop",
}
EXPECT = {  # a command (by a part of it) -> what its output must contain
    "--thresholds 50,3.0,50,50,50,50,50": "1 contact event(s), 1 collision",
    "panda_rigid.toml": "(35.0 ms after the first contact)",
    "replay ../shared": "residual floor",
    "model tests/data": "moving mass 16.062 kg",
    "fit ../shared": "58 % lower on average",
    "payload ../shared": "mass   0.0017 ± 0.0031 kg",
}


def blocks(path: Path, lang: str) -> list:
    return re.findall(rf"^```{lang}\n(.*?)^```", path.read_text(), flags=re.S | re.M)


def shell_commands(path: Path) -> list:
    """The commands of the page's ```sh blocks, continuation lines joined, comments dropped."""
    cmds = []
    for block in blocks(path, "sh"):
        text = re.sub(r"\\\n\s*", " ", block)
        for line in text.splitlines():
            line = line.split(" #", 1)[0].strip()
            if line and not line.startswith("#"):
                cmds.append(" ".join(line.split()))
    return cmds


def _strip_comment(line: str) -> str:
    return line.split("//", 1)[0].strip() if "//" in line else line.strip()


# ---- README: the quick start and the Python snippets ------------------------------------------

def test_quick_start_is_exactly_the_two_commands():
    section = README.read_text().split("## Quick start", 1)[1].split("\n## ", 1)[0]
    sh = re.findall(r"```sh\n(.*?)```", section, flags=re.S)
    assert sh == ["bash scripts/quickstart.sh main\nbash scripts/quickstart.sh test\n"]


def test_readme_python_snippets_run_and_their_comments_hold(tmp_path, monkeypatch, capsys):
    for name in ("tests", "examples"):
        (tmp_path / name).symlink_to(ROOT / name)
    monkeypatch.chdir(tmp_path)
    ns = {"__name__": "__readme__"}
    snippets = blocks(README, "python")
    assert len(snippets) >= 5
    for i, code in enumerate(snippets, 1):
        exec(compile(code, f"README.md, python block {i}", "exec"), ns)
    printed = capsys.readouterr().out

    # the closed loop: 15 N m on joint 4 from t = 0.2 s; r_4 rises as 15 (1 - exp(-K_I t)) (14)
    model = ns["model"]
    r_low = 0.1 * model.tau_max[3]
    t_cross = 0.2 - math.log(1 - r_low / 15.0) / 25.0
    assert "'tick': 231" in printed and "'isolated_link': 3" in printed and "'cause': 'collision'" in printed
    assert abs(0.231 - t_cross) < 2e-3   # detected the sample after r_4 crosses r_low
    # the replay of the CSV finds the same episode and reads the contact torque as its peak
    (event,) = ns["res"].detections.events
    assert (event.joint, event.isolated_link) == (3, 3)
    assert event.t_start == pytest.approx(0.231)
    assert event.peak == pytest.approx(15.0 * (1 - math.exp(-25.0 * 0.299)), abs=0.05)
    assert "t = 0.231 s, joint 4, link 4, peak 14.99 N m" in printed
    np.testing.assert_allclose(ns["r"], ns["res"].r, atol=1e-4)   # the CSV round trip only
    assert np.abs(ns["r"][:200]).max() < 0.5      # nothing pushes before 0.2 s
    assert ns["sigma"].shape == (500,)
    # the configuration file run
    assert "0.035 {'index': 4, 'name': 'panda_link5'}" in printed
    # the elastic run: reflex on the push until it is classified intended, then guided, and back to
    # the task when it is released; r_EJ tracks tau_K
    S = _core.OperationState
    steps = [(e["to"], e["cause"]) for e in ns["trace"]["events"]]
    assert steps == [(S.reflex, "collision"), (S.reflex, "classified"), (S.guided, "guided"), (S.normal, "released")]
    assert "['intended']" in printed
    trace, r_EJ = ns["trace"], ns["r_EJ"]
    assert r_EJ.shape == (3000, 7)
    k = int(np.searchsorted(trace["t"], 0.55))
    tau_K = trace["contacts"][0]["tau_K"][k]
    assert abs(r_EJ[k, 1] - tau_K[1]) < 0.15 * abs(tau_K[1])


def test_cpp_and_cmake_snippets_are_excerpts_of_the_built_example():
    example = {_strip_comment(x) for x in (ROOT / "examples" / "embed_in_controller.cpp").read_text().splitlines()}
    (cpp,) = blocks(README, "cpp")
    for line in cpp.splitlines():
        code = _strip_comment(line)
        assert not code or code in example, f"README C++ line not in examples/embed_in_controller.cpp: {line!r}"
    cmake_lines = {x.strip() for x in (ROOT / "examples" / "CMakeLists.txt").read_text().splitlines()}
    for block in blocks(README, "cmake"):
        for line in filter(None, (x.strip() for x in block.splitlines())):
            assert line in cmake_lines, f"README CMake line not in examples/CMakeLists.txt: {line!r}"


# ---- shell commands of the README and the guide -----------------------------------------------

def _all_commands():
    return [(page.name, c) for page in (README, GUIDE) for c in shell_commands(page)]


def test_every_shell_command_is_run_or_accounted_for():
    for page, cmd in _all_commands():
        assert cmd.startswith("safereflex ") or cmd in NOT_RUN, f"{page}: a command this test knows nothing of: {cmd}"


@pytest.mark.parametrize("page, cmd", _all_commands(), ids=lambda x: x if len(x) < 40 else x[:40])
def test_shell_command(page, cmd, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    if not cmd.startswith("safereflex "):
        if cmd.startswith(".venv/bin/python examples/"):
            script = cmd.split()[1]
            done = subprocess.run([sys.executable, script, "--help"], capture_output=True, text=True, cwd=ROOT)
            assert done.returncode == 0 and "--out" in done.stdout, done.stderr
        return
    args = shlex.split(cmd)[1:]
    cli.build_parser().parse_args(args)   # every option exists (argparse exits otherwise)
    if args[0] not in RUN:
        return
    if "../shared" in cmd and not PANDA_LOG.is_dir():
        pytest.skip("the shared Panda log is not beside the project")
    fitted = "results/fit/panda/"
    if args[0] != "fit" and any(fitted in a for a in args):  # the guide's replay of the fitted model: fit it first
        urdf, base, tip = PANDA
        assert cli.main(["fit", str(PANDA_LOG), "--urdf", urdf, "--base", base, "--tip", tip, "--no-plot",
                         "--out", str(tmp_path / "fit")]) == 0
        args = [a.replace(fitted, f"{tmp_path / 'fit'}/") for a in args]
    if "--out" in args:
        args[args.index("--out") + 1] = str(tmp_path / "out")
    elif args[0] != "model":
        args += ["--out", str(tmp_path / "out")]
    if args[0] == "replay":
        args.append("--no-plot")
    assert cli.main(args) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    for part, text in EXPECT.items():
        if part in cmd:
            assert text in out, f"{cmd}: expected {text!r} in its output"


# ---- the guide's numbers ------------------------------------------------------------------------

def _table_row(text: str, label: str) -> list:
    """The numbers of the markdown table row whose first cell is `label` (as written, `\\|` escaped)."""
    line = next(x for x in text.splitlines() if x.startswith(f"| {label} |"))
    return [float(c) for c in line.replace("\\|", "/").strip("|").split("|")[1:]]


@pytest.mark.filterwarnings("ignore::safereflex.logs.LogWarning")
@pytest.mark.skipif(not PANDA_LOG.is_dir(), reason="the shared Panda log is not beside the project")
def test_guide_floor_numbers_are_those_of_a_fresh_replay():
    text = GUIDE.read_text()
    log = logs.load_panda_text(PANDA_LOG)
    urdf, base, tip = PANDA
    plain = safereflex.RobotModel.from_urdf(ROOT / urdf, base_link=base, tip_link=tip)
    rows = {}
    for name, model in (("without", plain), ("with", plain.with_drive_file(FRICTION))):
        floor = replay.replay(log, model).floor
        rows[name] = floor
        assert _table_row(text, f"max \\|r\\| {name} friction, N·m") == [round(f["max_abs_r_Nm"], 3) for f in floor]
        assert _table_row(text, f"rms {name} friction, N·m") == [round(f["rms_r_Nm"], 3) for f in floor]
    # the floor table of step 3: joint, max, at t, rms, threshold, ratio
    for f in rows["without"]:
        j = f["joint_index"] + 1  # the guide numbers joints from 1
        assert _table_row(text, str(j)) == [round(f["max_abs_r_Nm"], 3), round(f["t_max_s"], 3), round(f["rms_r_Nm"], 3),
                                            round(f["threshold_Nm"], 1), round(f["ratio"], 3)]
    # the fitted model's whole-log floor (step 4, "Or fit the model"): lower than both on every joint
    fitted, _ = fit_model(plain, log.t, log.q, log.qd, log.tau, holdout=0.4)
    floor = replay.replay(log, fitted).floor
    assert _table_row(text, "max \\|r\\| fitted model, N·m") == [round(f["max_abs_r_Nm"], 2) for f in floor]
    assert _table_row(text, "rms fitted model, N·m") == [round(f["rms_r_Nm"], 2) for f in floor]
    assert all(f["max_abs_r_Nm"] < w["max_abs_r_Nm"] for f, w in zip(floor, rows["with"]))
    # friction lowers every joint's floor; joint 2 at 3.0 N m is under its floor (step 5)
    assert all(w["max_abs_r_Nm"] < o["max_abs_r_Nm"] for w, o in zip(rows["with"], rows["without"]))
    assert rows["with"][1]["max_abs_r_Nm"] > 3.0


# ---- links and names ----------------------------------------------------------------------------

@pytest.mark.parametrize("page", ["README.md", "docs/validating-on-your-robot.md", "docs/notation.md", "docs/api.md"])
def test_relative_links_resolve(page):
    path = ROOT / page
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", path.read_text()):
        if "://" in target:
            continue
        assert (path.parent / target).exists(), f"{page}: link to {target} does not resolve"


def test_notation_python_names_exist():
    text = (ROOT / "docs" / "notation.md").read_text()
    checked = 0
    for owner, attr in re.findall(r"`(\w+)\.(\w+)", text):
        if owner == "model":
            obj = _core.RobotModel
        elif isinstance(getattr(_core, owner, None), type):
            obj = getattr(_core, owner)
        else:
            continue
        assert hasattr(obj, attr), f"docs/notation.md names {owner}.{attr}, which safereflex does not have"
        checked += 1
    assert checked > 30
