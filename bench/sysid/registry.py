"""The sysid experiments by name: `bench sysid <name>` and the docs list them from here."""

from __future__ import annotations

from bench.sysid import current_limits, double_pendulum, gripper_load, motor_step, pendulum_release
from bench.sysid.experiment import Experiment

EXPERIMENTS: dict[str, Experiment] = {m.EXPERIMENT.name: m.EXPERIMENT for m in (
    pendulum_release, double_pendulum, motor_step, current_limits, gripper_load)}
