"""The CLI as a process of its own, for the interruption tests: start it in a new session (as a
terminal starts a foreground job: a Ctrl-C is a SIGINT to the whole group), and find every
process of that session through /proc (Linux), so that a worker left behind is seen even after
its parent has gone."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")


def start_cli(args, cwd=None) -> subprocess.Popen:
    """`python -m safereflex ARGS` in a new session (its pid is the session and group id)."""
    return subprocess.Popen([sys.executable, "-m", "safereflex", *map(str, args)], cwd=cwd, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _stat(pid):
    """(state, ppid, session) of a process, None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()  # after "pid (comm) "
    return fields[0], int(fields[1]), int(fields[3])


def session_processes(sid) -> list:
    """The pids of the session's processes still running (zombies are not running)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            st = _stat(entry.name)
            if st is not None and st[2] == sid and st[0] != "Z":
                found.append(int(entry.name))
    return found


def children(pid) -> list:
    """The running processes whose parent is pid."""
    return [p for p in session_processes(pid) if (_stat(p) or ("Z", 0, 0))[1] == pid]


def wait_until(condition, timeout, step=0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(step)
    return bool(condition())


def kill_session(proc):
    """Clean-up after a failed test: nothing of the session may outlive it."""
    for pid in session_processes(proc.pid):
        try:
            os.kill(pid, 9)
        except OSError:
            pass
    proc.wait(timeout=5)
