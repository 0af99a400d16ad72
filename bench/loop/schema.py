"""The record's schema as the loop fills it: its groups and channels with units and named values,
the frame order the digest is computed over, and the run's counters a measurement may name."""

from __future__ import annotations

from protocols import codec

from bench.loop.record import RunRecord

ACTUATOR_FIELDS = ("motor_duty", "drive_cmd", "gripper_cmd", "motor_enable")
# Frames of one seq in the record: control, then the answer, telemetry, the sensor frame.
KIND_RANK = {"control": 0, "actuators": 1, "telemetry": 2, "sensors": 3}

# The run's counters (RunRecord.scalars) a measurement may name, known before the run.
RUN_SCALARS = ("answers.answered", "answers.late", "answers.missing", "answers.duplicated",
               "answers.out_of_order", "answers.unexpected", "run.bench_s", "run.lost",
               "run.max_tick_lateness_s", "run.p99_tick_lateness_s")


def fsm_state_names() -> dict:
    """{value: name} of the firmware's state in TELEM_STATE ({} for a DBC without them)."""
    try:
        return codec.choices("TELEM_STATE", "fsm_state")
    except Exception:  # noqa: BLE001 - an older DBC without value tables
        return {}


def empty_record(output_names, variables) -> RunRecord:
    """A record with every channel declared (and its unit and named values), no rows yet: what
    the loop fills, and what a scenario's measurements are checked against before a run."""
    units = {f"plant.{n}": (getattr(variables.get(n), "unit", "") or "") for n in output_names}
    for name in codec.KIND_MESSAGES["telemetry"]:
        for sig in codec.MESSAGES[name][4]:
            units[f"telemetry.{sig[0]}"] = sig[1].replace("N.m", "N m")
    choices = {}
    if states := fsm_state_names():
        choices["telemetry.fsm_state"] = states
    rec = RunRecord(units, choices)
    rec.declare("plant", output_names)
    rec.declare("sensors", codec.signals("sensors"))
    rec.declare("actuators", (*ACTUATOR_FIELDS, "answered"))
    rec.declare("telemetry", tuple(codec.signals("telemetry")))
    return rec
