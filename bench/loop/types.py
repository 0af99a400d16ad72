"""The loop's plain types: its configuration, its result, bench time, the firmware faults it does."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from bench.loop.answers import AnswerCounts
from bench.loop.conversation import ABUSE_KEYS, Patience
from bench.loop.record import RunRecord

# Held until the firmware's first answer: motor off, gripper closed (as the robot starts).
SAFE_ACTUATORS = {"motor_duty": 0.0, "drive_cmd": 0.0, "gripper_cmd": 1.0, "motor_enable": 0.0}


class BenchClock:
    """Bench time as the loop advances it, for parts built before the loop (the fault wrapper
    of a transport, whose windows are in bench seconds)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@dataclass
class LoopConfig:
    """How a loop runs: frame rate, duration, lockstep or real time, timeouts."""

    frame_rate: float = 100.0
    duration: float = 5.0
    realtime: bool = False
    answer_timeout: float = 0.5      # lockstep, liveness unknown: wall s to wait for each answer
    handshake_timeout: float = 3.0   # liveness unknown: wall s for the firmware's HELLO
    stall_limit: float = 60.0        # lockstep, liveness known: wall s an alive firmware may take
    startup_timeout: float = 60.0    # liveness known: wall s a starting program may take to HELLO
    lost_after: int = 3              # real time: frames in a row without an answer
    babble_limit: int = 50           # frames from the firmware per bench frame before "babbling"
    allow_duplicates: bool = False          # abuse counted, not fatal (bench/loop/conversation.py)
    allow_unsent_seq: bool = False
    allow_unexpected_control: bool = False
    initial_actuators: dict = field(default_factory=lambda: dict(SAFE_ACTUATORS))
    # the wire's frames in the in-memory record (and so its digest); listeners get them anyway.
    # A campaign sample without an archive judges rows and counts only: it keeps none.
    keep_frames: bool = True

    def patience(self) -> Patience:
        return Patience(self.answer_timeout, self.handshake_timeout, self.stall_limit,
                        self.startup_timeout, self.babble_limit,
                        frozenset(k for k, key in ABUSE_KEYS.items() if getattr(self, key)))

    @property
    def frame_dt(self) -> float:
        return 1.0 / self.frame_rate

    @property
    def n_frames(self) -> int:
        return int(math.floor(self.duration * self.frame_rate + 1e-9))


@dataclass
class LoopResult:
    """What a loop's run gave: its record, answers, why it ended."""

    record: RunRecord
    answers: AnswerCounts
    reason: str = ""            # why the run ended early ("" = ran to the end)
    lost: bool = False          # the firmware was lost (verdict fails whatever the measurements)
    bench_s: float = 0.0
    wall_s: float = 0.0
    frames: int = 0
    profile: dict = field(default_factory=dict)   # wall s per phase (plant, sensors, codec, ...;
                                                  # lane: the main thread's, its blocks'
                                                  # C beyond the listeners' hearing)
    loop_s: float = 0.0                            # wall s of the frames alone
    lane_frames: int = 0                           # of `frames`, those the native lane ran

    @property
    def realtime_factor(self) -> float:
        return self.bench_s / self.loop_s if self.loop_s > 0 else math.nan


@dataclass
class FirmwareFault:
    """A firmware fault the loop applies (kill or freeze) over a window of bench time."""

    kind: str        # kill_firmware | freeze_firmware
    start: float
    duration: float = 0.0
