"""`simulate`: a run of communication steps from the plant's present state, written on top of
`Plant.step()` (the one stepping path), sampling outputs into numpy arrays."""

from __future__ import annotations

from typing import Callable, Mapping, Sequence

import numpy as np

from bench.plant.errors import PlantError

Inputs = Mapping[str, object] | Callable[[float, dict], Mapping[str, object] | None] | None


def simulate(plant, duration: float, inputs: Inputs = None,
             outputs: Sequence[str] | None = None, every: int = 1,
             progress: Callable[[float], None] | None = None) -> dict:
    """Step ``duration`` seconds (whole steps) of ``plant`` (a bench.plant.Plant: not imported
    here, since the facade imports this module) from its present state.

    ``inputs``: a dict (set once) or ``callable(t, outputs_dict) -> dict`` called before every
    step with the outputs of the state it starts from. Returns name -> np.ndarray plus ``"t"``,
    sampled every ``every`` steps, the first row being the state before the first step.
    """
    plant.require_stepping("simulate")
    n_steps = int(round(duration / plant.step_size)) if duration > 0 else 0
    if not duration > 0 or n_steps < 1:
        raise PlantError(f"duration must be at least one step ({plant.step_size} s), "
                         f"not {duration!r}")
    if not (isinstance(every, int) and every >= 1):
        raise PlantError(f"every must be a positive integer, not {every!r}")
    names = tuple(plant.output_names if outputs is None else outputs)
    reader = plant.output_reader(names)
    n_rows = n_steps // every + 1
    data = np.empty((n_rows, len(names)))
    times = np.empty(n_rows)
    call = inputs if callable(inputs) else None
    if inputs is not None and call is None:
        plant.set_inputs(inputs)
    writer = None
    data[0] = reader.read()
    times[0] = plant.time
    row = 1
    tick = max(1, n_steps // 100)
    step = plant.step
    for k in range(1, n_steps + 1):
        if call is not None:
            u = call(plant.time, reader.read_dict())
            if u:
                if writer is None or writer.names != tuple(u):
                    writer = plant.input_writer(tuple(u))
                writer.write(tuple(u.values()))
        step()
        if k % every == 0:
            data[row] = reader.read()
            times[row] = plant.time
            row += 1
        if progress is not None and k % tick == 0:
            progress(k / n_steps)
    result = {"t": times[:row].copy()}
    for i, name in enumerate(names):
        result[name] = data[:row, i].copy()
    return result
