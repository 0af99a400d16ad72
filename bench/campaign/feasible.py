"""Which points of a box the robot can start from: the plant's own rule, asked of the plant.

A start clamp (`start_held`) holds the robot at its start pose, off the line if need be; but a
Table 7.1 start angle of +-5 deg about the damper's release pose, whose free jaw is 3 mm from the
line, puts the jaw up to 0.2 m above the line in about a third of the box: link 2 through the
conductor, a pose the robot cannot be clamped in. The plant refuses such a start
(`plant_check_start`, plant_fmu/c/model.c); a campaign draws that sample again instead of
counting a run that never swung (bench.campaign.sampling: the redraw's stream).

    check = StartCheck()                # one per worker: it keeps a plant instance
    check.refusal(scenario_at_point)    # None, or the plant's reason
    check.plant_at(scenario_at_point)   # that instance at the point's start, for its run
"""

from __future__ import annotations

MAX_DRAWS = 1000        # a sample's draws before it is reported as unrunnable


class StartCheck:
    """One plant instance, restarted at each point (a restart costs ~0.1 ms, a new instance
    ~10 ms); the sample then runs on it (bench.run.run_sample)."""

    def __init__(self):
        self._plant = None

    def refusal(self, scn) -> str | None:
        """The plant's reason when it refuses `scn`'s start pose, else None (any other refusal
        is not the sample's: it is raised, as a run would)."""
        from bench.plant import InitializationRefused
        try:
            self.plant_at(scn)
        except InitializationRefused as exc:
            if exc.start_pose:
                return exc.reason
            raise
        return None

    def plant_at(self, scn):
        """The plant at `scn`'s start, as a run's new instance would be (bench.run.
        new_plant; Plant.restart): it raises what that would."""
        from bench.run import new_plant
        if self._plant is not None and self._plant.step_size == scn.plant_step:
            self._plant.restart(scn.plant_parameters)    # also from FAILED, after a refusal
            return self._plant
        self.close()
        self._plant = new_plant(scn)
        return self._plant

    def close(self) -> None:
        if self._plant is not None:
            self._plant.close()
            self._plant = None
