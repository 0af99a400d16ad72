"""What every command says while it works: -q / -v, and progress on stderr.

Each command's parser calls `add_verbosity(p)`; `Progress` prints one line at most every few
seconds on stderr, a terminal or not (a CI log, a pipe), so long work is never silent:

    show = progress(args, "trajectory swing-up")      # None with -q
    show and show(f"iteration {i}, cost {cost:.6g}")

stdout keeps the command's result (and with `--json` nothing but its JSON); progress never goes
there. Levels: -q 0 (no progress, no notes), default 1, -v 2 (progress more often, details).
"""

from __future__ import annotations

import sys
import time
from typing import Callable

QUIET, NORMAL, VERBOSE = 0, 1, 2
EVERY_S = {NORMAL: 3.0, VERBOSE: 0.5}     # seconds between two progress lines


def add_verbosity(p) -> None:
    """-q / --quiet and -v / --verbose (one of them) on the parser `p`: args.verbosity."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", dest="verbosity", action="store_const", const=QUIET,
                   help="no progress lines or notes on stderr (errors and the result stay)")
    g.add_argument("-v", "--verbose", dest="verbosity", action="store_const", const=VERBOSE,
                   help="progress more often, and details")
    p.set_defaults(verbosity=NORMAL)


def verbosity(args) -> int:
    return getattr(args, "verbosity", NORMAL)


class Progress:
    """`show(text)` prints `bench: WHAT: text` on stderr when the last line is EVERY_S old (the
    first at once); `due()` says whether the next would print, so a caller skips costly text."""

    def __init__(self, what: str, level: int = NORMAL, stream=None, clock=time.monotonic):
        self.what, self.every = what, EVERY_S.get(level, EVERY_S[NORMAL])
        self.stream, self.clock = stream, clock
        self._last: float | None = None

    def due(self) -> bool:
        return self._last is None or self.clock() - self._last >= self.every

    def __call__(self, text: str, *, force: bool = False) -> None:
        if not (force or self.due()):
            return
        self._last = self.clock()
        print(f"bench: {self.what}: {text}", file=self.stream or sys.stderr, flush=True)


def progress(args, what: str) -> Progress | None:
    """The command's progress line printer, or None when it is quiet (-q)."""
    level = verbosity(args)
    return None if level <= QUIET else Progress(what, level)


def note(args, text: str) -> None:
    """A note on stderr (not the result): left out with -q."""
    if verbosity(args) > QUIET:
        print(f"bench: {text}", file=sys.stderr, flush=True)


def frame_progress(show: Progress | None) -> Callable[[int, int], None] | None:
    """The loop's progress(k, n) callback as lines: frame k of n."""
    if show is None:
        return None

    def on_frame(k: int, n: int) -> None:
        if show.due():
            show(f"frame {k}/{n}")
    return on_frame
