"""The recorded side of a replay: a run folder's wire frames, decoded, and its firmware settings.

    rec = load_recording(Path("runs/damper"), ["firmware.gains.kp=30"])
    rec.sensors          # [RecordedFrame] to the firmware, in seq order
    rec.answers[k]       # the recorded ACTUATORS frame answering seq k (and rec.telemetry[k])
    rec.firmware_config  # the core's configuration (bench.firmware.settings.firmware_config)

Frames come from the run's record through bench.record.open_run: its run.mcap when whole, a
partial one (cut short, or a run that did not end) only with allow_partial; in the loop record's
order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from protocols import codec, frames
from protocols.errors import ProtocolError

from bench.errors import UserInputError

SCENARIO_FILE = "scenario.toml"
# the loop's waits may change too: they decide when a firmware is lost, not what it is sent
REPLAY_LOOP_KEYS = ("loop.answer_timeout", "loop.handshake_timeout")


class ReplayInputError(UserInputError):
    """A run folder that cannot be replayed: missing, without frames, or with bad overrides."""


@dataclass(frozen=True)
class RecordedFrame:
    index: int          # position in the recording's frame list (seq order)
    t: float            # bench time, s
    direction: str      # to_firmware | from_firmware
    kind: str           # sensors | actuators | telemetry | control
    values: dict        # decoded signals
    payload: bytes      # the wire payload (frames.pack form)

    @property
    def seq(self) -> int:
        return int(self.values.get("seq", -1))

    @property
    def msgs(self) -> list:
        return frames.unpack(self.payload)


@dataclass
class Recording:
    run_dir: Path
    source: str                                   # the file the frames were read from
    scenario: object                              # bench.scenario.Scenario (overrides applied)
    firmware_config: dict
    control: list[RecordedFrame] = field(default_factory=list)   # to the firmware
    sensors: list[RecordedFrame] = field(default_factory=list)
    answers: dict[int, RecordedFrame] = field(default_factory=dict)
    telemetry: dict[int, RecordedFrame] = field(default_factory=dict)
    undecodable: int = 0
    partial: str | None = None                    # what the recording is missing, if allowed

    def control_frame(self, message: str) -> RecordedFrame | None:
        return next((f for f in self.control if f.values.get("message") == message), None)


def _scenario(run_dir: Path, overrides):
    from bench.scenario import load
    path = run_dir / SCENARIO_FILE
    if not path.is_file():
        raise ReplayInputError(f"{run_dir}: no {SCENARIO_FILE}; the firmware's settings are unknown")
    scn = load(path)
    items = list(overrides or ())
    for item in items:
        key = str(item).partition("=")[0].strip()
        if not (key.startswith("firmware.") or key in REPLAY_LOOP_KEYS):
            raise ReplayInputError(f"--set {key}: a replay feeds recorded frames to the firmware; "
                                   "only firmware.* settings (e.g. --set firmware.gains.kp=30) and "
                                   f"{', '.join(REPLAY_LOOP_KEYS)} can change")
    scn = scn.with_overrides(items) if items else scn
    moved = sorted({f.kind for f in scn.faults if f.layer == "transport"})
    if moved:
        # the recording holds the frames the bench sent, not what the faults made of them
        raise ReplayInputError(f"{path}: the run had transport faults ({', '.join(moved)}); the "
                               "firmware saw other bytes than the recording holds, so it cannot "
                               "be replayed")
    return scn


def load_recording(run_dir, overrides=(), *, allow_partial: bool = False) -> Recording:
    """Read and decode a run folder's frames; `overrides` are --set firmware.KEY=VALUE items."""
    from bench.firmware.settings import firmware_config
    from bench.record import open_run
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ReplayInputError(f"{run_dir}: no such run folder")
    scn = _scenario(run_dir, overrides)
    run = open_run(run_dir, allow_partial=allow_partial)
    source = str(run.path)
    rec = Recording(run_dir, source, scn, firmware_config(scn.firmware), partial=run.partial)
    for i, (t, direction, payload) in enumerate(run.record.frames()):
        try:
            kind, values = codec.decode(frames.unpack(payload))
        except ProtocolError:
            rec.undecodable += 1
            continue
        f = RecordedFrame(i, float(t), direction, kind, values, bytes(payload))
        if direction == "to_firmware":
            if kind == "sensors":
                rec.sensors.append(f)
            elif kind == "control":
                rec.control.append(f)
        elif kind == "actuators":
            rec.answers.setdefault(f.seq, f)     # the first answer is the one the loop applied
        elif kind == "telemetry":
            rec.telemetry[f.seq] = f
    if not rec.sensors:
        raise ReplayInputError(f"{source}: no sensor frames to replay")
    return rec
