"""Log loading (safereflex.logs): CSV, NPZ, the real Panda text layout, ROS 1 / ROS 2 bags and
MCAP (rosbags), and the checks every loader runs: bad logs are errors that name the row and
column, repaired or odd timing (duplicates, gaps, irregular steps) is a LogWarning with a count.
The fixture logs are written here into tmp_path; the real Panda log is read from ../shared."""

import sys
import warnings

import numpy as np
import pytest

from safereflex import cli
from conftest import SHARED
from safereflex import logs
from safereflex.logs import LogWarning

PANDA_LOG = SHARED / "data" / "panda-exciting-trajectory"


def write_csv(path, header, rows):
    path.write_text(",".join(header) + "\n" + "".join(",".join(str(x) for x in r) + "\n" for r in rows))
    return path


def rigid_table(N=10, n=2, dt=1e-3, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(N) * dt
    return t, rng.normal(size=(N, n)), rng.normal(size=(N, n)), rng.normal(size=(N, n))


def rigid_csv(path, N=10, n=2, dt=1e-3):
    t, q, qd, tau = rigid_table(N, n, dt)
    header = ["t"] + [f"{k}_{j + 1}" for k in ("q", "qd", "tau") for j in range(n)]
    rows = [[repr(float(t[i]))] + [repr(float(x)) for x in np.r_[q[i], qd[i], tau[i]]] for i in range(N)]
    return write_csv(path, header, rows), (t, q, qd, tau)


def no_warnings(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogWarning)
        return fn(*a, **kw)


# ---- reading good logs --------------------------------------------------------------------------

def test_csv_reads_back_every_value(tmp_path):
    path, (t, q, qd, tau) = rigid_csv(tmp_path / "run.csv", N=12, n=3)
    log = no_warnings(logs.load_log, path)
    assert log.format == "csv" and log.samples == 12 and log.dof == 3 and log.channels == ["q", "qd", "tau"]
    assert log.has_rigid and not log.has_elastic and log.names is None
    for a, b in ((log.t, t), (log.q, q), (log.qd, qd), (log.tau, tau)):
        np.testing.assert_array_equal(a, b)  # repr() round-trips float64 exactly


def test_csv_with_comments_other_column_order_and_extra_columns(tmp_path):
    # the convention is by name, not by position; unknown columns are ignored
    text = ("# recorded by a test\n"
            "tau_2; q_1; extra; t; qd_1; q_2; tau_1; qd_2\n"
            "6; 1; 99; 0.0; 3; 2; 5; 4\n"
            "# a comment line inside\n"
            "16; 11; 99; 0.001; 13; 12; 15; 14\n")
    (tmp_path / "a.csv").write_text(text)
    log = logs.load_log(tmp_path / "a.csv")
    np.testing.assert_array_equal(log.q, [[1, 2], [11, 12]])
    np.testing.assert_array_equal(log.qd, [[3, 4], [13, 14]])
    np.testing.assert_array_equal(log.tau, [[5, 6], [15, 16]])


def test_column_mapping_with_zero_based_names_and_nanosecond_time(tmp_path):
    header = ["stamp"] + [f"{k}{i}" for k in ("pos", "vel", "eff") for i in range(2)]
    rows = [[1_700_000_000_000_000_000 + 1_000_000 * k] + list(range(6 * k, 6 * k + 6)) for k in range(4)]
    write_csv(tmp_path / "b.csv", header, rows)
    columns = logs.parse_columns("t=stamp, q=pos{i}, qd=vel{i}, tau=eff{i}")
    log = logs.load_log(tmp_path / "b.csv", columns=columns, time_unit="ns")
    # epoch time is moved to t = 0 (t_origin keeps it); float64 holds epoch nanoseconds to ~0.2 us
    assert log.t[0] == 0.0 and log.t_origin == pytest.approx(1.7e9)
    np.testing.assert_allclose(np.diff(log.t), 1e-3, atol=5e-7)
    np.testing.assert_array_equal(log.q[:, 1], [1, 7, 13, 19])
    np.testing.assert_array_equal(log.tau[:, 0], [4, 10, 16, 22])


def test_npz_matrix_and_column_layouts_agree(tmp_path):
    t, q, qd, tau = rigid_table(N=8, n=3)
    np.savez(tmp_path / "m.npz", t=t, q=q, qd=qd, tau=tau, names=np.array(["a", "b", "c"]))
    cols = {f"{k}_{j + 1}": a[:, j] for k, a in (("q", q), ("qd", qd), ("tau", tau)) for j in range(3)}
    np.savez(tmp_path / "c.npz", t=t, **cols)
    m, c = logs.load_log(tmp_path / "m.npz"), logs.load_log(tmp_path / "c.npz")
    assert m.names == ["a", "b", "c"] and c.names is None and m.format == "npz"
    for k in ("t", "q", "qd", "tau"):
        np.testing.assert_array_equal(getattr(m, k), getattr(c, k))
    np.testing.assert_array_equal(m.select(["c", "a"]).q, q[:, [2, 0]])


def test_elastic_channels(tmp_path):
    t = np.arange(5) * 1e-3
    theta, tau_J = np.ones((5, 2)), 2 * np.ones((5, 2))
    np.savez(tmp_path / "e.npz", t=t, theta=theta, tau_J=tau_J)
    log = logs.load_log(tmp_path / "e.npz")
    assert log.has_elastic and not log.has_rigid and log.channels == ["theta", "tau_J"]


def test_save_csv_is_read_back_by_the_loader(tmp_path):
    t, q, qd, tau = rigid_table(N=6, n=2)
    logs.save_csv(tmp_path / "s.csv", t, {"q": q, "qd": qd, "tau": tau, "extra": t * 2})
    log = logs.load_log(tmp_path / "s.csv")
    np.testing.assert_allclose(log.q, q, rtol=1e-8)
    np.testing.assert_allclose(log.tau, tau, rtol=1e-8)


# ---- bad logs: errors naming what is wrong -------------------------------------------------------

def _bad_cases(tmp_path):
    good_header = ["t", "q_1", "qd_1", "tau_1"]
    cases = {
        "missing column": (write_csv(tmp_path / "m.csv", ["t", "q_1", "q_2", "qd_1", "qd_2"], [[0, 1, 2, 3, 4]]),
                           r"missing column\(s\).*missing tau\).*channels found: q, qd"),
        "ragged row": (write_csv(tmp_path / "r.csv", good_header, [[0, 1, 2, 3], [0.001, 1, 2]]),
                       r"row 2 \(line 3\) has 3 fields, the header has 4"),
        "not a number": (write_csv(tmp_path / "x.csv", good_header, [[0, 1, 2, 3], [0.001, 1, "abc", 3]]),
                         r"row 2 \(line 3\), column qd_1: 'abc' is not a number"),
        "NaN": (write_csv(tmp_path / "n.csv", good_header, [[0, 1, 2, 3], [0.001, 1, 2, 3], [0.002, 1, "nan", 3]]),
                r"row 3 \(line 4\), column qd_1: value nan is not finite"),
        "time backwards": (write_csv(tmp_path / "b.csv", good_header,
                                     [[0, 1, 2, 3], [0.002, 1, 2, 3], [0.001, 1, 2, 3], [0.003, 1, 2, 3]]),
                           r"time goes backwards at row 3 \(line 4\): t = 0.001 s after t = 0.002 s"),
        "empty file": (tmp_path / "e.csv", r"the file is empty"),
        "header only": (write_csv(tmp_path / "h.csv", good_header, []), r"a header and no data rows"),
        "no header": (write_csv(tmp_path / "nh.csv", ["0", "1", "2", "3"], [[0.001, 1, 2, 3]]),
                      r"line 1 should be the header"),
        "unknown extension": (tmp_path / "run.xlsx", r"unknown log format '\.xlsx'"),
        "zero-based numbering": (write_csv(tmp_path / "z.csv", ["t", "q_0", "q_1", "qd_1", "tau_1"], [[0, 1, 2, 3, 4]]),
                                 r"q: columns q_0, q_1 are not numbered 1..n.*columns q=q_\{i\}"),
        "one sample": (write_csv(tmp_path / "o.csv", good_header, [[0, 1, 2, 3]]), r"1 sample\(s\)"),
        "joint counts differ": (write_csv(tmp_path / "d.csv", ["t", "q_1", "q_2", "qd_1", "qd_2", "tau_1"],
                                          [[0, 1, 2, 3, 4, 5]]), r"different joint counts: q 2, qd 2, tau 1"),
        "no time": (write_csv(tmp_path / "nt.csv", ["time", "q_1", "qd_1", "tau_1"], [[0, 1, 2, 3]]),
                    r"missing time column 't'"),
    }
    (tmp_path / "e.csv").write_text("")
    (tmp_path / "run.xlsx").write_text("x")
    return cases


CASES = ["missing column", "ragged row", "not a number", "NaN", "time backwards", "empty file", "header only",
         "no header", "unknown extension", "zero-based numbering", "one sample", "joint counts differ", "no time"]


@pytest.mark.parametrize("case", CASES)
def test_bad_csv_logs_name_the_problem(tmp_path, case):
    path, pattern = _bad_cases(tmp_path)[case]
    with pytest.raises(ValueError, match=pattern) as e:
        logs.load_log(path)
    assert str(path) in str(e.value), "the message names the file"


def test_bad_npz_logs(tmp_path):
    t, q, qd, tau = rigid_table(N=10, n=2)
    np.savez(tmp_path / "len.npz", t=t, q=q[:9], qd=qd, tau=tau)
    with pytest.raises(ValueError, match=r"q has 9 rows but t has 10"):
        logs.load_log(tmp_path / "len.npz")
    np.savez(tmp_path / "empty.npz")
    with pytest.raises(ValueError, match=r"the file is empty"):
        logs.load_log(tmp_path / "empty.npz")
    np.savez(tmp_path / "zero.npz", t=t[:0], q=q[:0], qd=qd[:0], tau=tau[:0])
    with pytest.raises(ValueError, match=r"the log is empty"):
        logs.load_log(tmp_path / "zero.npz")
    q_bad = q.copy()
    q_bad[6, 1] = np.inf
    np.savez(tmp_path / "inf.npz", t=t, q=q_bad, qd=qd, tau=tau)
    with pytest.raises(ValueError, match=r"sample 6, column q\[:, 1\]: value inf is not finite"):
        logs.load_log(tmp_path / "inf.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(ValueError, match=r"not a readable NPZ"):
        logs.load_log(tmp_path / "junk.npz")


def test_missing_file_and_bad_options(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such log file"):
        logs.load_log(tmp_path / "nope.csv")
    with pytest.raises(ValueError, match="unknown quantity 'pos'"):
        logs.parse_columns("pos=x{i}")
    with pytest.raises(ValueError, match="QUANTITY=NAME"):
        logs.parse_columns("q")
    path, _ = rigid_csv(tmp_path / "ok.csv")
    with pytest.raises(ValueError, match="time_unit"):
        logs.load_log(path, time_unit="min")
    with pytest.raises(ValueError, match=r"no column 'pos0' for q"):
        logs.load_log(path, columns={"q": "pos{i}"})


# ---- repaired and odd timing: warnings with counts and times -----------------------------------------

def test_nan_rows_dropped_on_request_with_a_warning(tmp_path):
    header = ["t", "q_1", "qd_1", "tau_1"]
    rows = [[k * 1e-3, k, 0, 0] for k in range(10)]
    rows[4][2] = "nan"
    rows[7][3] = "inf"
    write_csv(tmp_path / "n.csv", header, rows)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = logs.load_log(tmp_path / "n.csv", nan="drop")
    msgs = [str(w.message) for w in caught]
    assert any("dropped 2 row(s) with non-finite values (first: row 5 (line 6), column qd_1; t = 0.004, 0.007 s)"
               in m for m in msgs), msgs
    assert any("irregular sampling" in m and "2 of 7 steps" in m for m in msgs), msgs  # the holes they leave
    assert log.samples == 8 and 4 not in log.q[:, 0] and 7 not in log.q[:, 0]


def test_duplicate_stamps_are_dropped_with_warnings(tmp_path):
    header = ["t", "q_1", "qd_1", "tau_1"]
    rows = [[k * 1e-3, k, 0, 0] for k in range(8)]
    rows.insert(3, list(rows[2]))            # an identical repeated row at t = 0.002
    rows.insert(6, [0.004, 99, 0, 0])         # the same stamp as the row before, other values
    write_csv(tmp_path / "d.csv", header, rows)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = logs.load_log(tmp_path / "d.csv")
    msgs = [str(w.message) for w in caught if issubclass(w.category, LogWarning)]
    assert any("dropped 1 duplicate row(s) (same stamp, same values) at t = 0.002 s" in m for m in msgs), msgs
    assert any("dropped 1 row(s) repeating the previous time stamp with other values (kept the first) at "
               "t = 0.004 s" in m for m in msgs), msgs
    assert log.samples == 8 and np.all(np.diff(log.t) > 0)
    np.testing.assert_array_equal(log.q[:, 0], np.arange(8))  # the first of each repeated stamp kept


def test_gaps_and_irregular_steps_are_warned_and_kept(tmp_path):
    t = np.arange(200) * 1e-3
    t[100:] += 0.02           # one 21 ms gap starting at t = 0.099
    t[150:] += 0.0007         # one step 1.7 ms: irregular, not a gap
    write_csv(tmp_path / "g.csv", ["t", "q_1", "qd_1", "tau_1"], [[repr(float(x)), 0, 0, 0] for x in t])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = logs.load_log(tmp_path / "g.csv")
    msgs = [str(w.message) for w in caught]
    assert any("1 gap(s) longer than 5 x the median step (1 ms), the longest 21 ms, starting at t = 0.099 s" in m
               for m in msgs), msgs
    assert any("irregular sampling" in m and "2 of 199 steps" in m for m in msgs), msgs
    np.testing.assert_array_equal(log.t, t)  # nothing resampled


def test_a_regular_log_gives_no_warning(tmp_path):
    path, _ = rigid_csv(tmp_path / "ok.csv", N=50)
    no_warnings(logs.load_log, path)


# ---- the real Panda log ----------------------------------------------------------------------------

def test_panda_text_layout_is_read_as_the_readme_says():
    if not PANDA_LOG.is_dir():
        pytest.fail(f"the real-robot log is missing: expected it at {PANDA_LOG}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = logs.load_log(PANDA_LOG)
    assert log.format == "panda-text" and log.samples == 20544 and log.dof == 7
    assert log.names == [f"panda_joint{j}" for j in range(1, 8)]
    # independent read: one value a line, 7 per sample, in joint order
    q = np.loadtxt(PANDA_LOG / "exciting_traj_positions.txt").reshape(-1, 7)
    tau = np.loadtxt(PANDA_LOG / "exciting_traj_torques.txt").reshape(-1, 7)
    np.testing.assert_array_equal(log.q, q)
    np.testing.assert_array_equal(log.tau, tau)
    assert log.t[0] == 0.0 and abs(log.t[-1] - 21.0) < 0.01
    msgs = [str(w.message) for w in caught]
    # the README: spacing 0.7 to 8.8 ms around 1 kHz
    assert any("4 gap(s)" in m and "the longest 8.81 ms" in m for m in msgs), msgs
    assert any("irregular sampling: the step runs from 0.7 to 8.81 ms" in m for m in msgs), msgs


def test_panda_text_layout_with_a_short_file(tmp_path):
    for name, lines in (("time", 3), ("positions", 21), ("velocity", 20), ("torques", 21)):
        (tmp_path / f"exciting_traj_{name}.txt").write_text("".join(f"{0.001 * k}\n" for k in range(lines)))
    with pytest.raises(ValueError, match=r"exciting_traj_velocity.txt: 20 lines, expected 7 x 3 = 21"):
        logs.load_log(tmp_path)
    (tmp_path / "exciting_traj_torques.txt").unlink()
    with pytest.raises(FileNotFoundError, match="missing exciting_traj_torques.txt"):
        logs.load_panda_text(tmp_path)


# ---- ROS bags and MCAP ---------------------------------------------------------------------------

def _joint_states(N=40, dt=0.002, t0_ns=1_700_000_000_123_000_000):
    """Joint states of a 3-joint arm plus a gripper finger, the finger listed first in odd messages."""
    arm = ["j1", "j2", "j3"]
    rng = np.random.default_rng(3)
    pos, vel, eff = rng.normal(size=(3, N, 3))
    stamps = t0_ns + np.round(np.arange(N) * dt * 1e9).astype(np.int64)
    msgs = []
    for k in range(N):
        names, p, v, e = arm + ["finger"], list(pos[k]) + [0.04], list(vel[k]) + [0.0], list(eff[k]) + [1.0]
        if k % 2:
            order = [3, 2, 0, 1]
            names, p, v, e = ([x[i] for i in order] for x in (names, p, v, e))
        msgs.append((int(stamps[k]), names, p, v, e))
    return arm, pos, vel, eff, stamps, msgs


def _write_bag(path, kind, msgs, topics=("/joint_states",)):
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    JointState, Header = store.types["sensor_msgs/msg/JointState"], store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]

    def message(stamp, names, p, v, e):
        extra = {"seq": 0} if kind == "ros1" else {}
        header = Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="", **extra)
        return JointState(header=header, name=names, position=np.array(p), velocity=np.array(v), effort=np.array(e))

    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        writer, ser, kw = Writer(path), store.serialize_ros1, {}
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer, ser, kw = Writer(path, version=9, storage_plugin=plugin), store.serialize_cdr, {}
    with writer:
        conns = [writer.add_connection(tp, JointState.__msgtype__, typestore=store, **kw) for tp in topics]
        for stamp, names, p, v, e in msgs:
            for c in conns:
                writer.write(c, stamp + 500_000, ser(message(stamp, names, p, v, e), JointState.__msgtype__))
    return path


@pytest.mark.parametrize("kind", ["ros2", "mcap", "ros1"])
def test_rosbag_joint_states_read_back(tmp_path, kind):
    pytest.importorskip("rosbags", reason="the rosbags extra (pip install 'safereflex[rosbags]')")
    arm, pos, vel, eff, stamps, msgs = _joint_states()
    path = _write_bag(tmp_path / ("run.bag" if kind == "ros1" else "run"), kind, msgs)
    if kind == "mcap":
        path = next(path.glob("*.mcap"))  # the bare MCAP file reads too
    log = no_warnings(logs.load_log, path)
    assert log.format == {"ros2": "ros2-bag", "mcap": "mcap", "ros1": "ros1-bag"}[kind]
    assert log.names == arm + ["finger"] and log.samples == len(msgs)
    arm_log = log.select(arm)  # the messages' varying order is undone by name
    np.testing.assert_array_equal(arm_log.q, pos)
    np.testing.assert_array_equal(arm_log.qd, vel)
    np.testing.assert_array_equal(arm_log.tau, eff)
    np.testing.assert_allclose(log.t, (stamps - stamps[0]) * 1e-9, atol=1e-12)  # header stamps, from 0
    assert log.t_origin == pytest.approx(stamps[0] * 1e-9)
    receive = logs.load_log(path, time_source="receive")  # record time = stamp + 0.5 ms here
    np.testing.assert_allclose(receive.t, log.t, atol=1e-12)


def test_rosbag_topic_choice_and_bad_bags(tmp_path):
    pytest.importorskip("rosbags", reason="the rosbags extra (pip install 'safereflex[rosbags]')")
    _, pos, _, _, _, msgs = _joint_states(N=6)
    path = _write_bag(tmp_path / "two", "ros2", msgs, topics=("/left/joint_states", "/right/joint_states"))
    with pytest.raises(ValueError, match=r"several sensor_msgs/msg/JointState topic\(s\): /left/joint_states, "
                                         r"/right/joint_states \(choose one"):
        logs.load_log(path)
    assert logs.load_log(path, topic="/right/joint_states").samples == 6
    with pytest.raises(ValueError, match=r"no sensor_msgs/msg/JointState messages on topic '/x'"):
        logs.load_log(path, topic="/x")
    # a message that lacks a joint of the first one
    bad = list(msgs)
    stamp, names, p, v, e = bad[3]
    keep = [i for i, n in enumerate(names) if n != "j2"]
    bad[3] = (stamp, [names[i] for i in keep], [p[i] for i in keep], [v[i] for i in keep], [e[i] for i in keep])
    with pytest.raises(ValueError, match=r"message 4 on /joint_states lacks joint\(s\) \['j2'\]"):
        logs.load_log(_write_bag(tmp_path / "lack", "ros2", bad))
    # positions and names of different lengths
    bad = list(msgs)
    stamp, names, p, v, e = bad[2]
    bad[2] = (stamp, names, p[:2], v, e)
    with pytest.raises(ValueError, match=r"message 3 on /joint_states: position has 2 values for 4 joint names"):
        logs.load_log(_write_bag(tmp_path / "short", "ros2", bad))


def test_without_rosbags_the_error_names_the_extra(tmp_path, monkeypatch, capsys):
    (tmp_path / "run.bag").write_bytes(b"#ROSBAG V2.0\n")
    for mod in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags -> ImportError
    with pytest.raises(ImportError, match=r"pip install 'safereflex\[rosbags\]'"):
        logs.load_log(tmp_path / "run.bag")
    code = cli.main(["replay", str(tmp_path / "run.bag"), "--robot", "lwr3", "--out", str(tmp_path / "o")])
    assert code == 2 and "pip install 'safereflex[rosbags]'" in capsys.readouterr().err


def test_progress_bar_only_for_long_work():
    """The shared display (safereflex.progress): nothing for short work, one line for long work."""
    import io

    from safereflex.progress import Progress

    short, long = io.StringIO(), io.StringIO()
    p = Progress("reading", stream=short, after=60.0, enabled=True)  # as on a terminal
    p.update(0.5)
    p.done()
    assert short.getvalue() == ""
    p = Progress("reading", stream=long, after=0.0, every=0.0, enabled=True)
    for k in range(100):
        p.update((k + 1) / 100)
    p.done()
    text = long.getvalue()
    assert "100%" in text and "reading: done in" in text and text.endswith("\n")
