"""What a newcomer reads: one joint numbering, tables that fit their content with units, a
version, help texts without internal references, figures in the base install, progress on long
work.

- Joint numbering: everything printed numbers the joints 1..n (the paper's "joint 4"), so the
  number beside a name is that name's position from 1, in simulate, replay, tune and model; the
  JSON keeps 0-based `index` / `*_index` fields (the programming interfaces).
- Tables: a long joint or contact name widens its column instead of running into the next;
  every numeric column says its unit.
- `safereflex --version` is the package metadata's version, which is pyproject.toml's.
- No help text refers to an issue.
- matplotlib is a base dependency and no command skips its figure for want of it.
- Progress: fraction and time left on a terminal, nothing on a pipe or with --quiet; the
  simulators report their ticks, the batch functions over a log (detect, momentum_residual,
  energy_signal, elastic_residual) their samples, through SimulationProgress.
"""

import io
import json
import re
import subprocess
import sys
import time

import numpy as np
import pytest

import safereflex
from safereflex import cli, logs, progress, replay, text, tune
from safereflex import config as C
from safereflex import simulate as S

from conftest import ROOT

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

RIGID = ROOT / "examples" / "configs" / "lwr3_rigid_push.toml"
BALLOON = ROOT / "examples" / "configs" / "lwr3_balloon_strategy3.toml"
LABELLED = re.compile(r"\b(joint|link) (\d+) \(([^)]+)\)")


class Terminal(io.StringIO):
    """A stream that says it is a terminal (progress lines are drawn only on one)."""

    def isatty(self):
        return True


def run_cli(argv, capsys):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_numbered_from_1(out, model):
    """Every "joint N (name)" / "link N (name)" printed names the N-th joint / link counted from 1."""
    found = LABELLED.findall(out)
    assert found, out
    for what, number, name in found:
        names = model.joint_names if what == "joint" else model.link_names
        assert names[int(number) - 1] == name, (what, number, name)


def table_rows(out, header_start):
    """The lines of the printed table whose header line starts with header_start, split into
    cells at runs of 2+ spaces (header first)."""
    lines = out.splitlines()
    k = next(i for i, x in enumerate(lines) if x.strip().startswith(header_start))
    rows = []
    for line in lines[k:]:
        if not line.strip():
            break
        rows.append(re.split(r"\s{2,}", line.strip()))
    return rows


# ---- joint numbering -----------------------------------------------------------------------------

def test_simulate_prints_joints_from_1_and_writes_0_based_indices(tmp_path, capsys):
    code, out, err = run_cli(["simulate", RIGID, "--out", tmp_path / "o"], capsys)
    assert code == 0, err
    model = C.load_config(RIGID).model
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    # the push is on link 4 (body 3): JSON index 3, printed "link 4"; the detecting joint likewise
    assert s["isolated_link_episode"] == {"index": 3, "name": "lwr3_link_4"} and "link 4 (lwr3_link_4)" in out
    j = s["detection_joint"]["index"]
    assert s["detection_joint"]["name"] == model.joint_names[j] and f"joint {j + 1} ({model.joint_names[j]})" in out
    assert "0-based" not in out
    assert_numbered_from_1(out, model)
    assert s["contacts"][0]["peak_torque_joint_index"] in range(7)


def test_replay_and_tune_print_joints_from_1(tmp_path, capsys):
    model = safereflex.models.lwr3()
    t = np.arange(600) * 1e-3
    q = np.tile(np.radians([0, 30, 0, -60, 0, 30, 0]), (t.size, 1))
    tau = np.tile(safereflex.Dynamics(model).gravity(q[0]), (t.size, 1))
    tau[300:, 3] += 40.0  # an external torque on joint 4 only, seen as a torque the motors did not cause
    path = tmp_path / "run.csv"
    logs.save_csv(path, t, {"q": q, "qd": np.zeros_like(q), "tau": tau})
    code, out, err = run_cli(["replay", path, "--robot", "lwr3", "--out", tmp_path / "o", "--no-plot"], capsys)
    assert code == 0, err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    (event,) = s["events"]
    assert event["joint_index"] == event["isolated_link_index"] == 3 and event["joint_name"] == "lwr3_joint_4"
    events = table_rows(out, "#")
    assert events[0][:5] == ["#", "start [s]", "end [s]", "joint", "isolated link"]
    assert events[1][3] == events[1][4] == "4"  # printed from 1
    floor = table_rows(out, "joint")
    for row in floor[1:]:
        assert model.joint_names[int(row[0]) - 1] == row[1]
    assert [f["joint_index"] for f in s["floor"]] == list(range(7))
    # tune's table: the joint number beside its name
    rep = {"runs": 1, "confidence": 0.95, "allowed_false_alarms": None, "target_false_alarm_rate": 0.05,
           "runs_needed_for_target": 59, "arm": {"false_alarms": 0, "false_alarm_upper": 0.95, "delay": None},
           "joints": [{"index": j, "name": n, "configured_r_low_Nm": 1.0, "configured_false_alarms": 0,
                       "delay_at_configured": None, "free_max_Nm": 0.5, "recommended_r_low_Nm": 0.5,
                       "false_alarms": 0, "false_alarm_upper": 0.95, "delay_at_recommended": None}
                      for j, n in enumerate(model.joint_names)]}
    buf = io.StringIO()
    tune.print_table(rep, buf)
    rows = table_rows(buf.getvalue(), "joint")
    assert [int(r[0]) for r in rows[1:]] == list(range(1, 8))
    assert all(model.joint_names[int(r[0]) - 1] == r[1] for r in rows[1:])


def test_joint_label_is_the_one_rule():
    assert text.joint_label(3, ["a", "b", "c", "d"]) == "joint 4 (d)"
    assert text.joint_label(0, what="link") == "link 1"
    assert text.joint_label(-1) == text.joint_label(None) == "–"


# ---- tables --------------------------------------------------------------------------------------

def long_named_urdf(tmp_path):
    """planar_2r with joint and link names far longer than any fixed column width."""
    src = (safereflex.models.MODEL_DIR / "planar_2r.urdf").read_text()
    for old in ("joint_1", "joint_2", "link_1", "link_2"):
        src = src.replace(f'"{old}"', f'"a_very_long_name_for_the_{old}_of_this_arm"')
    path = tmp_path / "long.urdf"
    path.write_text(src)
    return path


def test_model_table_columns_fit_long_names_and_carry_units(tmp_path, capsys):
    code, out, err = run_cli(["model", long_named_urdf(tmp_path), "--base", "base", "--tip", "tip"], capsys)
    assert code == 0, err
    rows = table_rows(out, "joint")[:3]  # the header and the two joints
    head = rows[0]
    assert all(len(r) == len(head) for r in rows), rows
    assert rows[1][1] == "a_very_long_name_for_the_joint_1_of_this_arm" and rows[1][0] == "1"
    # every numeric column has its unit: in its header, or (the limits, deg or m by joint type) in
    # the units column
    assert head[:5] == ["joint", "name", "type", "link", "mass [kg]"] and head[9] == "units", head
    for h in head[10:]:
        assert re.search(r"\[.+\]", h), h
    assert all(r[9] == "deg, deg/s, N m" for r in rows[1:]), rows
    # the columns line up: each cell ends (right-aligned numbers) where its header ends
    lines = [x for x in out.splitlines() if x.strip()][1:4]
    ends = lambda line: [m.end() for m in re.finditer(r"\S+(?: \S+)*", line)]
    assert ends(lines[0])[4:] == ends(lines[1])[4:] == ends(lines[2])[4:]  # after joint, name, type, link


def test_simulate_contact_table_keeps_a_long_label_whole(tmp_path, capsys):
    label = "a downward push on the fourth link, from above"
    path = tmp_path / "push.toml"
    path.write_text(RIGID.read_text().replace('label = "push on link 4"', f'label = "{label}"'))
    code, out, err = run_cli(["simulate", path, "--out", tmp_path / "o"], capsys)
    assert code == 0, err
    j = json.loads((tmp_path / "o" / "summary.json").read_text())["contacts"][0]["peak_torque_joint_index"]
    rows = table_rows(out, "contact")
    assert rows[0] == ["contact", "kind", "first touch [s]", "peak |F| [N]", "final |F| [N]", "peak |tau_K| [N m]", "on"]
    assert rows[1][0] == label and len(rows[1]) == len(rows[0]) and rows[1][-1] == f"joint {j + 1}"


def test_table_widths_come_from_the_content():
    out = text.table(("a", "b [N]"), [("x" * 30, 1.5), ("y", 22.25)])
    lines = out.splitlines()
    assert len({len(x) for x in lines}) == 1  # right-aligned last column: every line as long
    assert lines[1].startswith("  " + "x" * 30 + "  ")
    with pytest.raises(ValueError, match="expected 2 cells"):
        text.table(("a", "b"), [("only one",)])


# ---- version, help, figures -------------------------------------------------------------------------

def test_version_is_the_package_metadata():
    from importlib import metadata

    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    run = subprocess.run([sys.executable, "-m", "safereflex", "--version"], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == f"safereflex {metadata.version('safereflex')}" == f"safereflex {pyproject}"
    assert safereflex.__version__ == pyproject


@pytest.mark.parametrize("argv", [["--help"]] + [[name, "--help"] for name in
                                                 ("reproduce", "demo", "model", "simulate", "replay", "tune", "bench")])
def test_help_texts_do_not_refer_to_issues(argv, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 0
    help_text = capsys.readouterr().out
    assert not re.search(r"\bissues?\b|#\d", help_text, re.IGNORECASE), help_text


def test_matplotlib_is_a_base_dependency_and_figures_are_never_skipped():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert any(re.match(r"matplotlib\b", d) for d in project["dependencies"])
    quickstart = (ROOT / "scripts" / "quickstart.sh").read_text()
    base = next(x for x in quickstart.splitlines() if x.strip().startswith("local want=("))
    assert "matplotlib" in base  # the base list, not only the test job's
    for path in (ROOT / "python" / "safereflex").glob("*.py"):
        assert "matplotlib is not installed" not in path.read_text(), path.name


# ---- progress ------------------------------------------------------------------------------------

def test_progress_shows_fraction_and_time_left_on_a_terminal_only(monkeypatch):
    p = progress.Progress("  work", stream=Terminal())
    assert p.text(0.25, elapsed=10.0).endswith("25%  10 s, 30 s left")
    assert "left" not in p.text(None, elapsed=10.0) and p.text(None, elapsed=90.0) == "  work: 1 min 30 s"
    for stream, expect in ((Terminal(), True), (io.StringIO(), False)):
        p = progress.Progress("  work", stream=stream, after=0.0, every=0.0)
        p.update(0.5)
        p.done()
        assert ("50%" in stream.getvalue()) == expect
    monkeypatch.setenv("SAFEREFLEX_NO_PROGRESS", "1")
    assert not progress.Progress("  work", stream=Terminal()).enabled
    monkeypatch.delenv("SAFEREFLEX_NO_PROGRESS")
    progress.set_enabled(False)
    try:
        assert not progress.Progress("  work", stream=Terminal()).enabled
    finally:
        progress.set_enabled(True)
    assert progress.Progress("  work", stream=Terminal()).enabled


def test_while_running_draws_from_a_helper_thread():
    stream = Terminal()
    with progress.while_running("  loading", stream=stream, after=0.0, every=0.0):
        time.sleep(0.8)
    assert "  loading: " in stream.getvalue() and "done in" in stream.getvalue()


def test_the_simulators_report_their_ticks():
    cfg = C.load_config(RIGID)
    counter = safereflex.SimulationProgress()
    assert (counter.done, counter.total, counter.fraction) == (0, 0, 0.0)
    trace = safereflex.simulate_rigid(cfg.model, cfg.rigid_simulation_config(), progress=counter)
    ticks = int(round(cfg["simulation.duration"] * cfg["simulation.rate_hz"]))
    assert counter.done == counter.total == ticks == len(trace["t"]) and counter.fraction == 1.0


def _log(N, n=7, seed=0):
    rng = np.random.default_rng(seed)
    return np.arange(N) * 1e-3, rng.normal(0, 0.1, (N, n)), rng.normal(0, 0.1, (N, n)), rng.normal(0, 1, (N, n))


def _watched(run, counter):
    """run() in a worker thread while this one reads counter.done: (result, the values read)."""
    import threading

    result, seen = {}, []
    worker = threading.Thread(target=lambda: result.setdefault("out", run()))
    worker.start()
    while worker.is_alive():
        seen.append((counter.done, counter.total))
    worker.join()
    seen.append((counter.done, counter.total))
    return result["out"], seen


def test_the_batch_functions_count_their_samples_for_another_thread():
    model = safereflex.models.lwr3()
    N = 20000
    t, q, qd, tau = _log(N)
    r_low = safereflex.DetectionConfig.from_torque_limits(model)
    calls = {
        "momentum_residual": lambda c: safereflex.momentum_residual(model, q, qd, tau, t=t, progress=c),
        "energy_signal": lambda c: safereflex.energy_signal(model, q, qd, tau, t=t, progress=c),
        "elastic_residual": lambda c: safereflex.elastic_residual(model, q, tau, t=t, progress=c),
        "detect": lambda c: safereflex.detect(t, tau, r_low, progress=c),
    }
    for name, call in calls.items():
        counter = safereflex.SimulationProgress()
        out, seen = _watched(lambda: call(counter), counter)
        done = [d for d, total in seen if total]
        assert all(total in (0, N) for _, total in seen), (name, set(seen))
        assert done == sorted(done) and done[-1] == N, (name, done[:5], done[-5:])  # monotone, to the end
        assert counter.fraction == 1.0 and len(out["over"] if name == "detect" else out) == N
        # a used counter starts again from 0: after the last run's N, monotone up to N again
        _, again = _watched(lambda: call(counter), counter)
        d = [x for x, _ in again]
        k = next((i for i, x in enumerate(d) if x < N), len(d))
        assert d[k:] == sorted(d[k:]) and again[-1] == (N, N), (name, d[:5], d[-5:])


def test_replay_shows_the_fraction_done_of_its_three_calls(tmp_path):
    model = safereflex.models.lwr3()
    stages = progress.Stages(replay.REPLAY_STAGES)
    assert stages.fraction() == 0.0
    t, q, qd, tau = _log(500)
    safereflex.momentum_residual(model, q, qd, tau, t=t, progress=stages.counter())
    assert stages.fraction() == pytest.approx(1 / 3)
    safereflex.energy_signal(model, q, qd, tau, t=t, progress=stages.counter())
    assert stages.fraction() == pytest.approx(2 / 3)
    p = progress.Progress("  computing the residual", stream=Terminal(), after=0.0, every=0.0)
    p.update(stages.fraction())
    assert " 67%" in p.stream.getvalue() and "left" in p.stream.getvalue()
    # replay() through while_running, as the command line does: the line carries a fraction
    N = 300_000
    t, q, qd, tau = _log(N)
    log = logs.JointLog(t=t, q=q, qd=qd, tau=tau, names=list(model.joint_names), source="synthetic")
    stages = progress.Stages(replay.REPLAY_STAGES)
    stream = Terminal()
    with progress.while_running("  computing", fraction=stages.fraction, stream=stream, after=0.0, every=0.0):
        res = replay.replay(log, model, stages=stages)
    assert stages.fraction() == 1.0 and len(res.r) == N
    shown = [int(x) for x in re.findall(r"(\d+)%", stream.getvalue())]
    assert shown and shown == sorted(shown), stream.getvalue()


def test_elastic_simulate_shows_the_fraction_done_unless_quiet(tmp_path, monkeypatch, capsys):
    stream = Terminal()
    cfg = C.load_config(BALLOON)
    S.simulate_elastic(cfg, progress=progress.Progress("  simulating", stream=stream, after=0.0, every=0.0))
    shown = [float(x) for x in re.findall(r"(\d+)%", stream.getvalue())]
    assert shown and max(shown) > 0 and "left" in stream.getvalue(), stream.getvalue()
    # the command line on a terminal: progress on stderr, none with --quiet (drawn from the first
    # update, so that the test does not depend on how fast the machine is)
    init = progress.Progress.__init__
    monkeypatch.setattr(progress.Progress, "__init__", lambda self, label, stream=None, after=1.0, every=0.5,
                        enabled=None: init(self, label, stream, 0.0, 0.0, enabled))
    for quiet, expect in ((False, True), (True, False)):
        err = Terminal()
        monkeypatch.setattr(sys, "stderr", err)
        argv = (["--quiet"] if quiet else []) + ["simulate", BALLOON, "--out", tmp_path / f"q{quiet}"]
        try:
            assert cli.main([str(a) for a in argv]) == 0
        finally:
            progress.set_enabled(True)
        assert ("%" in err.getvalue() and "left" in err.getvalue()) == expect, err.getvalue()


def test_a_large_urdf_loads_with_the_gil_released(tmp_path):
    """RobotModel.from_urdf releases the GIL: another Python thread (the progress display of
    models.from_urdf) runs while a long chain loads."""
    import threading

    n = 1500
    parts = ['<robot name="long"><link name="l0"/>']
    for i in range(1, n + 1):
        parts.append(f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="1"/><inertia ixx="0.01" '
                     f'iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link><joint name="j{i}" '
                     f'type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/><origin xyz="0 0 0.1"/><axis '
                     f'xyz="0 {i % 2} {1 - i % 2}"/><limit lower="-1" upper="1" velocity="1" effort="10"/></joint>')
    path = tmp_path / "long.urdf"
    path.write_text("".join(parts) + "</robot>")
    ticks, stop = [0], threading.Event()

    def count():
        while not stop.is_set():
            ticks[0] += 1

    thread = threading.Thread(target=count)
    thread.start()
    try:
        time.sleep(0.05)
        before = ticks[0]
        start = time.monotonic()
        model = safereflex.models.from_urdf(path, base_link="l0", tip_link=f"l{n}")
        during, took = ticks[0] - before, time.monotonic() - start
    finally:
        stop.set()
        thread.join()
    assert model.dof == n
    print(f"{n} links loaded in {took:.2f} s; the other thread counted {during} meanwhile")
    assert during > 1000
