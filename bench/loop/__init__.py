"""The closed loop: plant + sensors on the bench side, a firmware at some rung on the other.

engine.Loop (lockstep / real time), links.FirmwareLink (what a rung gives), rungs (the ladder by
name), record.RunRecord (what a run keeps). bench.run puts them together with the archive and
the dashboard: run_scenario (scenario -> verdict + run folder).
"""
