"""Progress on stderr while a campaign runs: count, pass rate so far, elapsed, ETA.

On a terminal one line is rewritten; otherwise (CI logs, a pipe) a line is printed at most every
`every_s` seconds and at the end, so a log shows the campaign moving without flooding.
"""

from __future__ import annotations

import sys
import time


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    m, s = divmod(seconds, 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    def __init__(self, label: str, total: int, stream=None, every_s: float = 5.0):
        self.label, self.total = label, total
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.every_s = every_s
        self.done = self.passed = 0
        self.t0 = time.monotonic()
        self.last = -float("inf")

    def update(self, rows) -> None:
        self.done += len(rows)
        self.passed += sum(bool(r["passed"]) for r in rows)
        now = time.monotonic()
        if self.tty or now - self.last >= self.every_s or self.done >= self.total:
            self.last = now
            self._show(now)

    def line(self, now: float | None = None) -> str:
        elapsed = (time.monotonic() if now is None else now) - self.t0
        rate = f"{self.passed / self.done:.3f}" if self.done else "-"
        eta = elapsed / self.done * (self.total - self.done) if self.done else float("nan")
        eta_text = _clock(eta) if self.done else "?"
        return (f"{self.label}: {self.done}/{self.total}, pass rate {rate} so far, "
                f"{_clock(elapsed)} elapsed, ETA {eta_text}")

    def _show(self, now: float) -> None:
        text = self.line(now)
        if self.tty:
            end = "\n" if self.done >= self.total else ""
            print(f"\r{text}\x1b[K", end=end, file=self.stream, flush=True)
        else:
            print(text, file=self.stream, flush=True)
