"""One progress display for every long job of the package (simulate, replay of bags, MuJoCo
runs, bench): a single stderr line, drawn only once the job has run for `after` seconds and
at most every `every` seconds, finished by done(). Short jobs print nothing."""

import math
import sys
import time

_open_line = None  # the stream on which a progress line is drawn and not finished yet


def end_line():
    """Finish a progress line left open (by an interruption), so that a message starts a line."""
    global _open_line
    if _open_line is not None:
        print(file=_open_line, flush=True)
        _open_line = None


class Progress:
    def __init__(self, label, stream=None, after=1.0, every=0.5):
        self.label, self.stream, self.after, self.every = label, stream or sys.stderr, after, every
        self.start = time.monotonic()
        self.last = -math.inf
        self.shown = False

    def update(self, fraction=None):
        """fraction in [0, 1] of the work done, or None when unknown (elapsed time only)."""
        now = time.monotonic()
        elapsed = now - self.start
        if elapsed < self.after or now - self.last < self.every:
            return
        self.last, self.shown = now, True
        if fraction is None:
            text = f"{self.label}: {elapsed:.0f} s"
        else:
            filled = int(30 * min(max(fraction, 0.0), 1.0))
            text = f"{self.label} [{'#' * filled}{'.' * (30 - filled)}] {100 * fraction:3.0f}%  {elapsed:.0f} s"
        global _open_line
        print("\r" + text, end="", file=self.stream, flush=True)
        _open_line = self.stream

    def done(self):
        global _open_line
        _open_line = None
        if self.shown:
            print(f"\r{self.label}: done in {time.monotonic() - self.start:.1f} s" + " " * 30, file=self.stream,
                  flush=True)
