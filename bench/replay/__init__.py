"""Replay: a recorded run's sensor frames fed to a firmware open-loop, its answers compared with
the recording frame by frame — a firmware regression check for CI (docs/replay.md).

    result = replay(Path("runs/damper"), "process", ["firmware.gains.kp=30"])
    result.matches, result.first.describe(), result.to_json()
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from bench.replay.compare import Difference
from bench.replay.player import Player, differences
from bench.replay.source import Recording, RecordedFrame, ReplayInputError, load_recording

KINDS = ("actuators", "telemetry")


@dataclass
class ReplayResult:
    run_dir: str
    source: str
    rung: str
    kinds: tuple[str, ...]
    frames: int                    # sensor frames in the recording
    replayed: int                  # sensor frames sent to the firmware
    differences: list[Difference] = field(default_factory=list)
    lost: str = ""                 # why the replay stopped early ("" = it ran to the end)
    overrides: tuple[str, ...] = ()
    partial: str | None = None     # what the recording was missing (replayed with allow_partial)
    malformed: int = 0             # frames from the firmware that did not decode

    @property
    def first(self) -> Optional[Difference]:
        return self.differences[0] if self.differences else None

    @property
    def matches(self) -> bool:
        return not self.lost and not self.differences and self.replayed == self.frames

    def summary(self) -> str:
        what = "+".join(self.kinds)
        if self.matches:
            return (f"replay matches: {self.replayed} frames at {self.rung}, {what} identical "
                    f"to {self.source}" + (f"; note: {self.partial}" if self.partial else "")
                    + (f"; {self.malformed} frame(s) from the firmware did not decode"
                       if self.malformed else ""))
        parts = []
        if self.first:
            n = len({d.seq for d in self.differences})
            parts.append(f"replay differs: {self.first.describe()} ({n} of {self.replayed} "
                         f"frames differ)")
        if self.lost:
            parts.append(f"replay stopped: {self.lost}")
        if self.malformed:
            parts.append(f"{self.malformed} frame(s) from the firmware did not decode")
        return "; ".join(parts) or f"replay incomplete: {self.replayed} of {self.frames} frames"

    def to_json(self) -> dict:
        return {"matches": self.matches, "run_dir": self.run_dir, "source": self.source,
                "rung": self.rung, "compared": list(self.kinds), "frames": self.frames,
                "replayed": self.replayed, "overrides": list(self.overrides),
                "lost": self.lost, "malformed": self.malformed, "differing_frames": len({d.seq for d in self.differences}),
                "first_difference": self.first.to_json() if self.first else None,
                "partial": self.partial, "summary": self.summary()}


def replay(run_dir, rung: str, overrides=(), *, kinds=("actuators",),
           allow_partial: bool = False) -> ReplayResult:
    """Replay the run folder `run_dir` against the firmware at `rung` (bench.loop.rungs names)
    with its recorded [firmware] settings changed by `overrides` (firmware.KEY=VALUE). A run
    whose only record is partial is refused (PartialDataError) unless `allow_partial`."""
    from bench.loop.rungs import open_rung, parse_rung
    from bench.run import loop_config
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        raise ReplayInputError(f"compare: {', '.join(bad) or 'nothing'}; choose from {', '.join(KINDS)}")
    parse_rung(rung)
    rec = load_recording(run_dir, overrides, allow_partial=allow_partial)
    # the recorded scenario's [loop] patience and tolerances, as the loop had them
    patience = loop_config(rec.scenario, False, None).patience()
    # a rung may write beside the firmware (firmware.stderr): never into the recorded run folder
    with tempfile.TemporaryDirectory(prefix="bench-replay-") as work:
        link = open_rung(rung, rec.firmware_config, Path(work))
        try:
            out = Player(link, patience).play(rec)
        finally:
            link.close()
    return ReplayResult(str(run_dir), rec.source, rung, tuple(kinds), len(rec.sensors),
                        out.frames_sent, differences(rec, out, kinds), out.lost,
                        tuple(str(o) for o in overrides), rec.partial, out.malformed)


__all__ = ["Difference", "Recording", "RecordedFrame", "ReplayInputError", "ReplayResult",
           "load_recording", "replay"]
