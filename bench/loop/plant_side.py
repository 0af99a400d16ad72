"""The bench's side of a tick: the plant's truth, the sensor frame it gives, and applying the
firmware's actuator answer before the plant steps on."""

from __future__ import annotations

import numpy as np

from protocols import codec

ACTUATOR_INPUTS = ("motor_duty", "motor_enable", "gripper_cmd")
SENSOR_SIGNALS = tuple(codec.signals("sensors"))


class PlantSide:
    """Plant + sensor suite stepped frame by frame.

    `frame_dt` is the sensor frame period; the plant steps at its own step (1 ms default) inside.
    """

    def __init__(self, plant, suite, frame_dt: float):
        self.plant = plant
        self.suite = suite
        self.frame_dt = frame_dt
        n_sub = frame_dt / plant.step_size
        self.n_sub = int(round(n_sub))
        if self.n_sub < 1 or abs(n_sub - self.n_sub) > 1e-9:
            raise ValueError(f"frame period {frame_dt} s is not a whole number of plant steps "
                             f"({plant.step_size} s)")
        self.output_names = tuple(plant.output_names)
        self._reader = plant.output_reader(self.output_names)
        self._writer = plant.input_writer(ACTUATOR_INPUTS)
        self._idx = {n: i for i, n in enumerate(self.output_names)}
        from bench.sensors.suite import PLANT_OPTIONAL, PLANT_OUTPUTS
        # the sensor models read only these outputs: build the per-frame dict from them alone
        self._sensor_inputs = tuple((n, self._idx[n]) for n in PLANT_OUTPUTS + PLANT_OPTIONAL
                                    if n in self._idx)
        self._last = None

    def truth(self) -> np.ndarray:
        self._last = self._reader.read_new()
        return self._last

    def sensor_values(self, t: float, seq: int) -> dict:
        row = (self._last if self._last is not None else self.truth()).tolist()
        counts = self.suite.sample({n: row[i] for n, i in self._sensor_inputs}, t)
        counts["bench_time_us"] = int(round(t * 1e6)) & 0xFFFFFFFF
        counts["seq"] = seq & 0xFFFFFFFF
        return counts

    def apply(self, act: dict) -> None:
        self._writer.write((float(act["motor_duty"]), bool(act["motor_enable"] > 0.5),
                            bool(act["gripper_cmd"] > 0.5)))

    def advance(self) -> None:
        """One frame period as one communication step: inputs are held over the frame anyway,
        and the FMU sub-steps inside (h_internal), so this is the 1 kHz plant at one call."""
        self.plant.step(1, dt=self.frame_dt)
