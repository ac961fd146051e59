"""Result files and folders (safereflex.outputs, docs/outputs.md), and what the commands check
before their work.

- Atomic writes: a write interrupted half-way (a KeyboardInterrupt from inside numpy's NPZ
  writer, from a text or CSV writer) leaves the previous file intact and no temporary file.
- A result folder: the command's own files of an earlier run are removed and reported, files of
  other programs kept, manifest.json lists what this run wrote and how it ended.
- An interrupted `reproduce` (SIGINT in the middle of writing a trace, the folder holding stale and
  truncated files of an earlier run): every file left in the folder loads (NPZ, JSON, PNG, ...),
  none is stale, the manifest says "interrupted" and lists exactly the files there. An interrupted
  `simulate` returns within 2 s and leaves the earlier run's folder as it was.
- Temporary files of a killed writer are removed, those of a process still writing are not.
- Checked before the work, exit code 2 with a message naming the value: an output path that is a
  file, a read-only folder, a rigid duration whose trace cannot fit in memory, an empty or
  truncated NPZ log. A closed stdout (`replay ... | head`) is no traceback: the files are written.
"""

import json
import os
import signal
import stat
import subprocess
import sys
import time
import tomllib

import numpy as np
import pytest

import safereflex
from safereflex import cli, logs, outputs
from safereflex import config as C
from safereflex import simulate as S

import processes
from conftest import ROOT

TUNE = ROOT / "examples" / "configs" / "lwr3_tune.toml"


class Interrupt:
    """An array-like whose conversion raises KeyboardInterrupt: a Ctrl-C in the middle of a write."""

    def __array__(self, dtype=None, copy=None):
        raise KeyboardInterrupt


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if outputs.TMP_MARK in p.name)


# ---- atomic writes ---------------------------------------------------------------------------------

def test_an_interrupted_write_leaves_the_previous_file(tmp_path):
    npz, text, csv = tmp_path / "a.npz", tmp_path / "b.json", tmp_path / "c.csv"
    outputs.save_npz(npz, x=np.arange(5.0))
    outputs.write_json(text, {"run": 1})
    logs.save_csv(csv, np.arange(3.0), {"q": np.ones((3, 2))})
    before = {p: p.read_bytes() for p in (npz, text, csv)}
    with pytest.raises(KeyboardInterrupt):  # numpy has written x into the archive, then y interrupts it
        outputs.save_npz(npz, x=np.arange(1e5), y=Interrupt())
    for path, mode in ((text, "w"), (csv, "w")):
        with pytest.raises(KeyboardInterrupt):
            with outputs.open_replacing(path, mode) as f:
                f.write("t,q_1\n0.0,")
                raise KeyboardInterrupt
    assert {p: p.read_bytes() for p in (npz, text, csv)} == before
    assert _leftovers(tmp_path) == []
    with np.load(npz) as z:
        assert z["x"].tolist() == [0, 1, 2, 3, 4]
    assert np.loadtxt(csv, delimiter=",", skiprows=1).shape == (3, 3)


def test_a_figure_is_written_whole_with_its_format_from_the_name(tmp_path):
    plt = pytest.importorskip("matplotlib.pyplot")
    fig = plt.figure(figsize=(2, 2))
    outputs.save_figure(fig, tmp_path / "f.png", dpi=50)
    plt.close(fig)
    assert _is_png((tmp_path / "f.png").read_bytes()) and _leftovers(tmp_path) == []


# ---- the result folder ----------------------------------------------------------------------------

def test_a_result_folder_removes_its_own_earlier_files_and_says_what_it_wrote(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "traces").mkdir(parents=True)
    dead, alive = 4194305, os.getppid()  # above any pid_max; a process writing its file right now
    for name in ("summary.json", "traces/old_run.npz", "notes.txt", f".summary.json.tmp-{dead}",
                 f".plot.png.tmp-{alive}"):
        (out / name).write_text("from before")
    with outputs.ResultFolder(out, "demo", ("summary.json", "plot.png", "traces/*.npz")):
        assert sorted(p.name for p in out.rglob("*")) == [f".plot.png.tmp-{alive}", "manifest.json", "notes.txt",
                                                           "traces"]
        assert json.loads((out / "manifest.json").read_text())["status"] == "running"
        outputs.write_json(out / "summary.json", {"new": True})
    err = capsys.readouterr().err
    assert "removed 2 file(s) of an earlier run" in err and "traces/old_run.npz" in err, err
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "complete" and m["files"] == ["summary.json"]
    assert m["removed_from_an_earlier_run"] == ["summary.json", "traces/old_run.npz"]
    assert (out / "notes.txt").read_text() == "from before"  # not the command's: left alone
    with pytest.raises(KeyboardInterrupt):
        with outputs.ResultFolder(out, "demo", ("summary.json",)):
            outputs.write_json(out / "summary.json", {"partial": True})
            raise KeyboardInterrupt
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "interrupted" and m["files"] == ["summary.json"]
    with pytest.raises(RuntimeError):
        with outputs.ResultFolder(out, "demo", ("summary.json",)):
            raise RuntimeError("boom")
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "failed" and "boom" in m["reason"] and m["files"] == []


def _is_png(data):
    return data.startswith(b"\x89PNG\r\n\x1a\n") and data[-12:-4] == b"\x00\x00\x00\x00IEND"


def load_every_file(folder):
    """Load each file of the folder by its kind; fails on any that does not load. Returns the names."""
    names = []
    for p in sorted(folder.rglob("*")):
        if p.is_dir():
            continue
        name = p.relative_to(folder).as_posix()
        names.append(name)
        if p.suffix == ".npz":
            with np.load(p) as z:
                assert z.files, name
                for k in z.files:
                    z[k]
        elif p.suffix == ".json":
            json.loads(p.read_text())
        elif p.suffix == ".toml":
            tomllib.loads(p.read_text())
        elif p.suffix == ".csv":
            np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
        elif p.suffix == ".png":
            assert _is_png(p.read_bytes()), name
        else:
            p.read_text(encoding="utf-8")
    return names


@processes.needs_proc
def test_an_interrupted_reproduce_leaves_only_files_that_load(tmp_path):
    """SIGINT (a terminal's Ctrl-C, to the group) as the second trace is being written, in a
    folder holding a truncated trace and summary of an earlier run and a file of the user's."""
    out = tmp_path / "r"
    (out / "traces").mkdir(parents=True)
    (out / "traces" / "human_arm_40.npz").write_bytes(b"PK\x03\x04 truncated")
    (out / "summary.json").write_text('[{"speed": "slow"')
    (out / "notes.txt").write_text("mine")
    proc = processes.start_cli(["reproduce", "--quick", "--out", out])
    try:
        traces = out / "traces"
        assert processes.wait_until(lambda: [p for p in traces.iterdir() if p.name.startswith("balloon")], 120, 0.01)
        first = {p.name for p in traces.iterdir()}
        # the next entry to appear is the second trace being written (its temporary name)
        assert processes.wait_until(lambda: {p.name for p in traces.iterdir()} - first, 120, 0.002)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        processes.kill_session(proc)
    assert proc.returncode == 130, err
    assert err.rstrip().splitlines()[-1] == "safereflex: interrupted" and "Traceback" not in err, err
    assert "removed 2 file(s) of an earlier run" in err, err
    names = load_every_file(out)
    assert "notes.txt" in names and "traces/human_arm_40.npz" not in names and "summary.json" not in names
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "interrupted"
    assert m["files"] == sorted(set(names) - {"manifest.json", "notes.txt"})
    assert m["files"] and all(f.startswith("traces/balloon_") for f in m["files"]), m["files"]


@processes.needs_proc
def test_an_interrupted_simulate_leaves_the_earlier_run_as_it_was(tmp_path):
    """Ctrl-C during the simulation (the C++ loop in a worker thread): exit 130 within 2 s, and the
    folder still holds the earlier run's files, complete and loadable (simulate writes at the end)."""
    out = tmp_path / "o"
    short = tmp_path / "short.toml"
    short.write_text(TUNE.read_text().replace("duration = 0.8", "duration = 0.6"))  # the push starts at 0.5 s
    assert cli.main(["simulate", str(short), "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    long = tmp_path / "long.toml"
    long.write_text(TUNE.read_text().replace("duration = 0.8", "duration = 500"))
    proc = processes.start_cli(["simulate", long, "--out", out])
    try:
        time.sleep(3.0)  # imported, validated, simulating
        assert proc.poll() is None
        os.killpg(proc.pid, signal.SIGINT)
        start = time.monotonic()
        _, err = proc.communicate(timeout=20)
        elapsed = time.monotonic() - start
    finally:
        processes.kill_session(proc)
    assert proc.returncode == 130 and elapsed < 2.0, (elapsed, err)
    assert err.rstrip().splitlines()[-1] == "safereflex: interrupted", err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert json.loads(before["manifest.json"])["status"] == "complete"
    load_every_file(out)


# ---- checked before the work ------------------------------------------------------------------------

def run_cli(argv, capsys):
    start = time.monotonic()
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err, time.monotonic() - start


@pytest.fixture
def replay_log(tmp_path):
    """A short lwr3 log: a slow swing, tau = g(q)."""
    model = safereflex.models.lwr3()
    t = np.arange(0.0, 0.5, 1e-3)
    q = np.radians(safereflex.reproduce.THETA_IN_DEG) + 0.1 * np.sin(t)[:, None]
    qd = 0.1 * np.cos(t)[:, None] * np.ones(7)
    dyn = safereflex.Dynamics(model)
    tau = np.array([dyn.gravity(x) for x in q])
    path = tmp_path / "log.csv"
    logs.save_csv(path, t, {"q": q, "qd": qd, "tau": tau})
    return path


def commands(tmp_path, replay_log, out):
    no_plot = tmp_path / "tune.toml"
    no_plot.write_text(TUNE.read_text() + "\n[output]\nplot = false\n")
    return {
        "simulate": ["simulate", no_plot, "--out", out],
        "tune": ["tune", no_plot, "--out", out, "--runs", "2", "--workers", "1"],
        "replay": ["replay", replay_log, "--robot", "lwr3", "--out", out],
        "reproduce": ["reproduce", "--quick", "--out", out],
    }


@pytest.mark.parametrize("command", ["simulate", "tune", "replay", "reproduce"])
def test_an_output_path_that_is_a_file_is_refused_before_the_work(command, tmp_path, replay_log, capsys):
    out = tmp_path / "taken"
    out.write_text("a file")
    code, stdout, err, wall = run_cli(commands(tmp_path, replay_log, out)[command], capsys)
    assert code == 2, err
    assert f"{out}: is a file, expected a folder" in err and "Traceback" not in err, err
    assert wall < 5 and "simulated" not in stdout and "recommended" not in stdout and "balloon" not in stdout
    assert out.read_text() == "a file"
    inside = out / "sub"  # a file in the way further up
    code, _, err, _ = run_cli(commands(tmp_path, replay_log, inside)[command], capsys)
    assert code == 2 and f"{out} is a file, expected a folder" in err, err


@pytest.fixture
def read_only(tmp_path):
    """A folder nobody may write to: mode 0o555, and for root (who ignores the mode) the immutable
    attribute; skipped where neither holds."""
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(stat.S_IRUSR | stat.S_IXUSR | stat.S_IRGRP | stat.S_IXGRP | stat.S_IROTH | stat.S_IXOTH)
    immutable = os.geteuid() == 0 and subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0
    try:
        (folder / "probe").write_text("")
    except OSError:
        pass
    else:
        folder.chmod(0o755)
        (folder / "probe").unlink()
        pytest.skip("cannot make a read-only folder here")
    yield folder
    if immutable:
        subprocess.run(["chattr", "-i", str(folder)], check=True)
    folder.chmod(0o755)


@pytest.mark.parametrize("command", ["simulate", "tune", "replay", "reproduce"])
def test_a_read_only_output_folder_is_refused_before_the_work(command, tmp_path, replay_log, read_only, capsys):
    for out in (read_only, read_only / "new" / "deeper"):
        code, stdout, err, wall = run_cli(commands(tmp_path, replay_log, out)[command], capsys)
        assert code == 2, err
        assert str(out) in err and "not writable" in err and "Traceback" not in err, err
        assert wall < 5 and "simulated" not in stdout and "recommended" not in stdout and "balloon" not in stdout


def test_bench_checks_its_json_path_before_the_timing(tmp_path, capsys):
    (tmp_path / "dir.json").mkdir()
    code, _, err, wall = run_cli(["bench", "--python", "--json", tmp_path / "dir.json"], capsys)
    assert code == 2 and "dir.json: is a folder, expected a file name" in err and wall < 5, err


def test_a_trace_that_cannot_fit_in_memory_is_refused_before_the_simulation(tmp_path, capsys):
    """An over-long rigid duration: 9e5 s at 1 kHz would record 9e8 samples (hundreds of GB); it
    used to end in std::bad_alloc (exit 1, traceback) after the allocation was tried. tune checks
    the same for its runs."""
    path = tmp_path / "long.toml"
    path.write_text(TUNE.read_text().replace("duration = 0.8", "duration = 9e5"))
    for argv, fix in ((["simulate", path, "--out", tmp_path / "o"], "or a larger simulation.record_every"),
                      (["tune", path, "--out", tmp_path / "o", "--runs", "2"], "or fewer --workers")):
        code, _, err, wall = run_cli(argv, capsys)
        assert code == 2, err
        assert "simulation.duration = 900000 s" in err and "900000000 samples" in err and "GB" in err, err
        assert "expected a shorter simulation.duration " + fix in err, err
        assert wall < 10 and not (tmp_path / "o").exists()
    cfg = C.load_config(TUNE)
    samples, need = S.trace_bytes(cfg)
    trace = S.simulate(cfg)
    assert samples == len(trace["t"])
    held = sum(np.asarray(v).nbytes for k, v in trace.items() if k not in ("contacts", "events"))
    held += sum(np.asarray(v).nbytes for c in trace["contacts"] for v in c.values())
    assert need / 2 == pytest.approx(held, rel=0.02)  # the bytes of this trace (and of its copy)


@pytest.mark.parametrize("content, expected", [
    (b"", "not a readable NPZ file"),
    (b"PK\x03\x04\x14\x00\x00\x00", "not a readable NPZ file"),
    (None, "the file is empty (no arrays)"),
])
def test_an_empty_or_truncated_npz_log_is_bad_input(content, expected, tmp_path, capsys):
    path = tmp_path / "log.npz"
    if content is None:
        np.savez(path)
    else:
        path.write_bytes(content)
    code, _, err, _ = run_cli(["replay", path, "--robot", "lwr3", "--out", tmp_path / "o"], capsys)
    assert code == 2 and f"{path}: {expected}" in err and "Traceback" not in err, err


def test_a_closed_stdout_is_not_an_error(tmp_path, replay_log):
    """`safereflex replay LOG | head -1`: the reader leaves; no traceback, the files are written."""
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "safereflex", "replay", str(replay_log), "--robot", "lwr3",
                             "--out", str(out), "--no-plot"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # before the first line: every write meets a closed pipe
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err and "Exception ignored" not in err, err
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    assert json.loads((out / "summary.json").read_text())["log"]["samples"] == 500
