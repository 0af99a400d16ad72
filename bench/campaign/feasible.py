"""Which points of a box the robot can start from: the plant's own rule, asked of the plant.

A start clamp (`start_held`) holds the robot at its start pose, off the line if need be; but a
Table 7.1 start angle of +-5 deg about the damper's release pose, whose free jaw is 3 mm from the
line, puts the jaw up to 0.2 m above the line in about a third of the box: link 2 through the
conductor, a pose the robot cannot be clamped in. The plant refuses such a start
(`plant_check_start`, plant_fmu/c/model.c); a campaign draws that sample again instead of
counting a run that never swung (bench.campaign.sampling: the redraw's stream).

    check = StartCheck()                # one per worker: it keeps a plant instance
    check.refusal(scenario_at_point)    # None, or the plant's reason
"""

from __future__ import annotations

MAX_DRAWS = 1000        # a sample's draws before it is reported as unrunnable


class StartCheck:
    """One plant instance, reset at each point (a reset costs ~0.1 ms, a new instance ~5 ms)."""

    def __init__(self):
        self._plant = None
        self._keys: set[str] = set()

    def refusal(self, scn) -> str | None:
        """The plant's reason when it refuses `scn`'s start pose, else None (any other refusal
        is not the sample's: it is raised, as a run would)."""
        from bench.plant import InitializationRefused, Plant, default_fmu_path
        from bench.loop.runner import INITIAL_INPUTS
        values = scn.plant_parameters
        try:
            if self._plant is None:
                self._keys = set(values)
                self._plant = Plant(default_fmu_path(), step=scn.plant_step, parameters=values,
                                    inputs=INITIAL_INPUTS)
            else:       # the last point's keys back to their defaults, then this point's
                self._plant.set_parameters({**dict.fromkeys(self._keys - set(values)), **values})
                self._keys = set(values)
                self._plant.reset()     # also from FAILED, after a refusal
        except InitializationRefused as exc:
            if exc.start_pose:
                return exc.reason
            raise
        return None

    def close(self) -> None:
        if self._plant is not None:
            self._plant.close()
            self._plant = None
