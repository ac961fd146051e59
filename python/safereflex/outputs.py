"""Writing result files and folders: one piece of code for every command that writes files
(reproduce, simulate, tune, replay, bench --json). See docs/outputs.md.

- Every file is written atomically: into a temporary file in the same folder
  (.<name>.tmp-<pid>), flushed and fsync'ed, then renamed over the target with os.replace. An
  interrupted or failed write leaves the previous file (or none), never a truncated one; the
  temporary file is removed on the way out (a killed process may leave one: the next run in
  that folder removes it).
- Before the long work, check_folder(out) finds what would fail at the end: a file in the
  way, a folder (or parent) that is not writable.
- The writing happens in a ResultFolder: the folder is created, the command's own files of an
  earlier run (the names it writes, nothing else) are removed and the removal is printed, and
  manifest.json says what this run wrote and how it ended: status "running" while it writes,
  then "complete", "interrupted" (Ctrl-C, SIGTERM) or "failed" (an error), with the list of
  files. Files of other programs in the folder are left alone. A command interrupted before it
  writes leaves the earlier run's files as they were.

    out = outputs.check_folder(out)                               # before the work
    result = ...                                                  # the long work
    with outputs.ResultFolder(out, "simulate", simulate.FILES):   # cleans, then the manifest
        outputs.write_text(out / "summary.json", text)            # each file atomically
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import sys
from pathlib import Path

TMP_MARK = ".tmp-"       # temporary files: .<name>.tmp-<pid> beside their target
MANIFEST = "manifest.json"


def _tmp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}{TMP_MARK}{os.getpid()}")


@contextlib.contextmanager
def open_replacing(path, mode: str = "w", **kwargs):
    """open() for writing `path` atomically: the caller writes into a temporary file in the same
    folder, which replaces `path` only when the block ends without an exception (flushed and
    fsync'ed first); on an exception (KeyboardInterrupt too) it is removed and `path` is untouched.
    mode: "w" (text, UTF-8 unless encoding is given) or "wb"."""
    if mode not in ("w", "wb"):
        raise ValueError(f"mode: expected 'w' or 'wb', got {mode!r}")
    path = Path(path)
    tmp = _tmp_path(path)
    if mode == "w":
        kwargs.setdefault("encoding", "utf-8")
    try:
        with open(tmp, mode, **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path, text: str) -> None:
    """Write `text` (UTF-8) to `path` atomically."""
    with open_replacing(path, "w") as f:
        f.write(text)


def write_json(path, data, indent=2) -> None:
    """json.dumps(data, indent=indent) and a newline, written atomically."""
    write_text(path, json.dumps(data, indent=indent) + "\n")


def save_npz(path, **arrays) -> None:
    """numpy.savez_compressed(path, **arrays), atomically (the name is kept as given)."""
    import numpy as np

    with open_replacing(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def save_figure(fig, path, **kwargs) -> None:
    """fig.savefig(path, **kwargs), atomically; the format from the file's suffix."""
    path = Path(path)
    with open_replacing(path, "wb") as f:
        fig.savefig(f, format=kwargs.pop("format", path.suffix.lstrip(".") or "png"), **kwargs)


# ---- checks that can be made before the work -----------------------------------------------------

def check_folder(path, what: str = "--out") -> Path:
    """The output folder `path` as an absolute Path, checked without creating it: not a file, and
    it (or, when it does not exist yet, its nearest existing parent) takes a new file (a probe
    file is written and removed: this holds for root and read-only mounts too). Raises ValueError
    (a file is in the way) or PermissionError (not writable), naming `what` and the path, so that
    a command fails before its work rather than after it."""
    path = Path(path).resolve()
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path}: is a file, expected a folder (or a path that does not exist yet)")
    existing = next(p for p in (path, *path.parents) if p.exists())
    if not existing.is_dir():
        raise ValueError(f"{what} {path}: {existing} is a file, expected a folder")
    probe = _tmp_path(existing / "write-probe")
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        where = "the folder" if existing == path else f"{existing}, where it would be created,"
        raise PermissionError(f"{what} {path}: {where} is not writable ({e.strerror or e}); expected a "
                              "writable folder") from None
    return path


def check_file_target(path, what: str) -> Path:
    """A file to be written later: not a folder, and its folder writable (check_folder)."""
    path = Path(path).resolve()
    if path.is_dir():
        raise IsADirectoryError(f"{what} {path}: is a folder, expected a file name")
    check_folder(path.parent, what)
    return path


# ---- a command's result folder --------------------------------------------------------------------

def _writing(tmp: Path) -> bool:
    """Whether the process named by a temporary file's suffix is alive (and not this one)."""
    pid = tmp.name.rpartition(TMP_MARK)[2]
    if not pid.isdigit() or int(pid) == os.getpid():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


class ResultFolder:
    """The output folder of one command run (see the module docstring). patterns: the names
    (glob patterns relative to the folder, e.g. "traces/*.npz") of every file the command may
    write; those are what an earlier run left and what this run's manifest lists."""

    def __init__(self, path, command: str, patterns, what: str = "--out", stream=None):
        """Nothing happens on the disk until the block is entered."""
        self.path, self.command, self.what = Path(path), command, what
        self.patterns = tuple(patterns) + (MANIFEST,)
        self.stream = stream
        self.started = None
        self.removed: list[str] = []

    def files(self) -> list[str]:
        """The command's files now in the folder (relative paths, sorted)."""
        found = {p.relative_to(self.path).as_posix() for pat in self.patterns for p in self.path.glob(pat)
                 if p.is_file()}
        return sorted(found)

    def _leftovers(self) -> list[Path]:
        """Temporary files that a killed process left (not those of a process still writing)."""
        dirs = {self.path} | {(self.path / p).parent for p in self.patterns}
        return [p for d in dirs if d.is_dir() for p in d.glob(f".*{TMP_MARK}*") if p.is_file() and not _writing(p)]

    def __enter__(self) -> "ResultFolder":
        self.path = check_folder(self.path, self.what)
        self.path.mkdir(parents=True, exist_ok=True)
        self.started = _now()
        earlier = self.files()
        for name in earlier:
            (self.path / name).unlink()
        self.removed = [f for f in earlier if f != MANIFEST]
        for p in self._leftovers():
            p.unlink()
        if self.removed:
            shown = ", ".join(self.removed[:6]) + (f" and {len(self.removed) - 6} more" if len(self.removed) > 6 else "")
            print(f"safereflex: removed {len(self.removed)} file(s) of an earlier run from {self.path}: {shown}",
                  file=self.stream or sys.stderr)
        self._manifest("running")
        return self

    def __exit__(self, kind, exc, tb):
        if kind is None:
            status = "complete"
        elif not issubclass(kind, Exception):  # KeyboardInterrupt, SIGTERM (cli.Terminated), SystemExit
            status = "interrupted"
        else:
            status = "failed"
        try:
            self._manifest(status, None if kind is None else f"{kind.__name__}: {exc}")
        except OSError:
            if kind is None:
                raise
        return False

    def _manifest(self, status: str, reason=None):
        from . import __version__

        data = {"command": self.command, "status": status, "started": self.started,
                "finished": None if status == "running" else _now(), "safereflex": __version__,
                "reason": reason, "removed_from_an_earlier_run": self.removed,
                "files": [f for f in self.files() if f != MANIFEST]}
        write_json(self.path / MANIFEST, data)
