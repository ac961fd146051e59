"""One progress display for every long job of the package (simulate, tune's runs, replay of large
logs, loading large URDFs, MuJoCo runs, bench): a single stderr line, drawn only once the job
has run for `after` seconds and at most every `every` seconds, finished by done(). Short jobs
print nothing.

With the fraction done known, the line shows a bar, the percentage, the elapsed time and the
time left (ETA, from the rate so far); without it, the elapsed time only. The C++ loops that run
with the GIL released (the simulators, and the batch functions over a log: detect,
momentum_residual, energy_signal, elastic_residual) report it through a SimulationProgress
counter (done of total) that they advance and a helper thread reads; Stages joins the counters
of several such calls made one after the other into one fraction. Nothing is drawn when
the stream is not a terminal (a pipe, a file, CI logs) or when the display is switched off:
`safereflex --quiet ...`, set_enabled(False), or the environment variable SAFEREFLEX_NO_PROGRESS=1.
"""

import contextlib
import math
import os
import sys
import threading
import time

_ENABLED = True  # set_enabled(); the command line's --quiet turns it off
_open_line = None  # the stream on which a progress line is drawn and not finished yet


def end_line():
    """Finish a progress line left open (by an interruption), so that a message starts a line."""
    global _open_line
    if _open_line is not None:
        print(file=_open_line, flush=True)
        _open_line = None


def set_enabled(on: bool) -> None:
    """Switch every progress display of this process on (default) or off."""
    global _ENABLED
    _ENABLED = bool(on)


def _wanted(stream) -> bool:
    if not _ENABLED or os.environ.get("SAFEREFLEX_NO_PROGRESS", "") not in ("", "0"):
        return False
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except (ValueError, OSError):  # a closed stream
        return False


def _duration(s: float) -> str:
    s = max(0.0, s)
    if s < 60:
        return f"{s:.0f} s"
    m, s = divmod(int(round(s)), 60)
    return f"{m} min {s:02d} s" if m < 60 else f"{m // 60} h {m % 60:02d} min"


class Progress:
    def __init__(self, label, stream=None, after=1.0, every=0.5, enabled=None):
        """enabled: None (default) draws only on a terminal and when not switched off (see the
        module's doc); True or False decides alone (tests)."""
        self.label, self.stream, self.after, self.every = label, stream or sys.stderr, after, every
        self.enabled = _wanted(self.stream) if enabled is None else bool(enabled)
        self.start = time.monotonic()
        self.last = -math.inf
        self.shown = False

    def text(self, fraction=None, elapsed=None) -> str:
        """The line for `fraction` done (None: unknown) after `elapsed` seconds."""
        elapsed = time.monotonic() - self.start if elapsed is None else elapsed
        if fraction is None:
            return f"{self.label}: {_duration(elapsed)}"
        f = min(max(float(fraction), 0.0), 1.0)
        filled = int(30 * f)
        eta = f"{_duration(elapsed * (1.0 - f) / f)} left" if f > 0 else "time left unknown"
        return f"{self.label} [{'#' * filled}{'.' * (30 - filled)}] {100 * f:3.0f}%  {_duration(elapsed)}, {eta}"

    def update(self, fraction=None):
        """fraction in [0, 1] of the work done, or None when unknown (elapsed time only)."""
        if not self.enabled:
            return
        now = time.monotonic()
        elapsed = now - self.start
        if elapsed < self.after or now - self.last < self.every:
            return
        self.last, self.shown = now, True
        global _open_line
        print("\r" + self.text(fraction, elapsed), end="", file=self.stream, flush=True)
        _open_line = self.stream

    def done(self):
        global _open_line
        _open_line = None
        if self.shown:
            print(f"\r{self.label}: done in {time.monotonic() - self.start:.1f} s" + " " * 40, file=self.stream,
                  flush=True)


class Stages:
    """One fraction done over `count` C++ calls made one after the other, each advancing its own
    SimulationProgress (a replay: the residual, sigma, then the detection, each over the log):
    counter() gives the next call's counter (pass it as progress=); fraction() is (calls finished
    + the running call's fraction) / count, safe to read from another thread."""

    def __init__(self, count: int):
        self.count = count
        self._state = (-1, None)  # (calls finished before the current one, its counter): one assignment

    def counter(self):
        from . import _core

        finished, _ = self._state
        c = _core.SimulationProgress()
        self._state = (finished + 1, c)
        return c

    def fraction(self) -> float:
        finished, c = self._state
        return 0.0 if c is None else min(1.0, (finished + c.fraction) / self.count)


@contextlib.contextmanager
def while_running(label, fraction=None, **kwargs):
    """A Progress redrawn from a helper thread while the body runs (work that gives no chance to
    call update(), such as loading a large URDF); fraction: a callable giving the fraction done,
    or None (elapsed time only)."""
    progress = Progress(label, **kwargs)
    stop = threading.Event()

    def tick():
        while not stop.wait(0.25):
            progress.update(None if fraction is None else fraction())

    thread = threading.Thread(target=tick, daemon=True) if progress.enabled else None
    if thread:
        thread.start()
    try:
        yield progress
    finally:
        stop.set()
        if thread:
            thread.join()
        progress.done()
