"""The record model's facts, in one place: the run folder's file names, the record's groups and
channels (with units and named values), the order of frames the digest is computed over, and the
run's counters a measurement may name. The loop, the in-memory record (bench.loop.record), the
archive (bench.record) and every reader of a run folder take them from here."""

from __future__ import annotations

from protocols import codec

# -- the run folder -------------------------------------------------------------------------------
SCENARIO_FILE = "scenario.toml"
VERDICT_FILE = "verdict.json"
JUNIT_FILE = "junit.xml"
ARCHIVE_FILE = "run.mcap"          # the run's record: every group, frame, event and timing series
RRD_FILE = "run.rrd"               # rerun's recording, made from the archive when asked
FIRMWARE_STDERR = "firmware.stderr"
FIRMWARE_STDOUT = "firmware.stdout"     # exec:CMD keeps the program's output too
# Files runs before the archive became the only record wrote; a --replace may delete them.
OLD_RUN_FILES = ("record.npz", "timing.npz", "events.jsonl")
# What a run writes into its folder (a command must not write over its own input there).
RUN_FILES = (SCENARIO_FILE, VERDICT_FILE, JUNIT_FILE, ARCHIVE_FILE, RRD_FILE, FIRMWARE_STDERR,
             FIRMWARE_STDOUT, *OLD_RUN_FILES)

# -- the record -------------------------------------------------------------------------------------
GROUPS = ("plant", "sensors", "actuators", "telemetry")
ACTUATOR_FIELDS = ("motor_duty", "drive_cmd", "gripper_cmd", "motor_enable")
DIRECTIONS = {"to_firmware": 0, "from_firmware": 1}
# Frames of one seq in the record: control, then the answer, telemetry, the sensor frame.
KIND_RANK = {"control": 0, "actuators": 1, "telemetry": 2, "sensors": 3}

# The run's counters (RunRecord.scalars) a measurement may name, known before the run.
RUN_SCALARS = ("answers.answered", "answers.late", "answers.missing", "answers.duplicated",
               "answers.out_of_order", "answers.unexpected", "run.bench_s", "run.lost",
               "run.max_tick_lateness_s", "run.p99_tick_lateness_s")


def frame_key(t: float, direction: int, kind: str, arrival: int) -> tuple:
    """The record's order of frames (what the digest is computed over): by bench time (a frame's
    seq / frame rate), then direction, then kind (KIND_RANK), then arrival — never by arrival
    alone, so the digest does not depend on how a link interleaved them."""
    return (t, direction, KIND_RANK.get(kind, 9), arrival)


def kind_ranks(kinds) -> list[int]:
    """Each kind's place among one seq's frames (KIND_RANK; an unknown kind last)."""
    return [KIND_RANK.get(k, 9) for k in kinds]


def ranked_frame_order(t, direction, rank):
    """The indices of frames (bench times, directions as DIRECTIONS' numbers, kinds as
    kind_ranks) in frame_key's order, arrival breaking ties: one numpy sort, not a key per frame."""
    import numpy as np
    return np.lexsort((np.arange(len(rank)), rank, direction, t))


def fsm_state_names() -> dict:
    """{value: name} of the firmware's state in TELEM_STATE ({} for a DBC without them)."""
    try:
        return codec.choices("TELEM_STATE", "fsm_state")
    except Exception:  # noqa: BLE001 - an older DBC without value tables
        return {}


def layout(output_names, variables) -> tuple[dict, dict, dict]:
    """(groups {group: signal names}, units {channel: unit}, choices {channel: {code: name}}) of
    a run's record: what the loop hands its listeners at start."""
    units = {f"plant.{n}": (getattr(variables.get(n), "unit", "") or "") for n in output_names}
    for name in codec.KIND_MESSAGES["telemetry"]:
        for sig in codec.MESSAGES[name][4]:
            units[f"telemetry.{sig[0]}"] = sig[1].replace("N.m", "N m")
    choices = {}
    if states := fsm_state_names():
        choices["telemetry.fsm_state"] = states
    groups = {"plant": tuple(output_names), "sensors": tuple(codec.signals("sensors")),
              "actuators": (*ACTUATOR_FIELDS, "answered"),
              "telemetry": tuple(codec.signals("telemetry"))}
    return groups, units, choices
