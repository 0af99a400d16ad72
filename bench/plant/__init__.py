"""The robot plant FMU, through its FMI C functions (FMI 3.0 bound here with ctypes, FMI 2.0
through fmpy's FMU2Slave; fmpy reads a model description the cache beside the FMU lacks).

Loads either plant FMU (FMI 3.0 ``brachiator_plant.fmu`` or FMI 2.0 ``brachiator_plant_fmi2.fmu``),
extracts it once, instantiates it, and steps it with a fixed communication step. Names, not value
references, are the interface; the variables are those of docs/CONTRACTS.md, SI units.

    from bench.plant import Plant, default_fmu_path
    with Plant(default_fmu_path(fmi=3), step=1e-3, parameters={"Fc1": 0.2}) as p:
        p.set_inputs({"motor_duty": 0.1, "motor_enable": True})   # held until changed
        p.step()                                   # one communication step (or p.step(n=10))
        out = p.get(["theta1", "omega1"])          # dict name -> float (bool for Booleans)
        p.set_parameters({"Fc1": 0.3}); p.reset()  # parameters apply from the next reset
        run = p.simulate(2.0, inputs=lambda t, out: {"motor_duty": 0.2}, outputs=["theta2"])
        run["t"], run["theta2"]                    # numpy arrays

Modules
- ``locate``     where the FMUs are: an explicit path, ``$BENCH_PLANT_FMU_DIR``, or plant_fmu/dist
- ``variables``  the variable table read from the built FMU (names, defaults, types, units)
- ``backends``   raw FMI 3.0 / 2.0 calls (3.0 bound through ctypes) and the FMU's log; ``batch`` the cached batch reads/writes
- ``lifecycle``  ``Phase`` (new, stepping, failed, terminated, closed) and its legal moves
- ``facade``     ``Plant``; ``simulation`` a run written on ``Plant.step()``; ``swing`` the
                 `bench plant swing` job (run, CSV, plot, summary)
- ``errors``     PlantError (a bench.errors.BenchError) and its subclasses

API summary
- ``Plant(fmu, step=1e-3, parameters=None, start_time=0.0, instance_name="plant", inputs=None)``:
  ``fmu`` is a ``.fmu`` file (extracted once per file version into ``.NAME.extracted/`` beside
  it and kept there for the next process, as its description is; where that folder cannot be
  written, once per process into a temporary directory removed at exit; shared by the
  instances) or an already extracted directory (left alone; several Plants may share one). The constructor
  initialises the FMU with ``parameters`` applied; a refused value raises FmuStatusError.
- ``set_parameters(dict)``: stored overrides (``None`` drops one back to the FMU default), applied
  by the next ``reset()``. Unknown or non-parameter names raise UnknownVariableError.
- ``set_inputs(dict)``: applied immediately, held (zero-order) over the following steps.
- ``inputs=`` / ``set_initial_inputs(dict)``: inputs set during initialisation (from the next
  reset), for initial states that depend on them (``gripper_cmd`` true: start gripped).
- ``step(n=1, dt=None, at=None)``; ``get(names)`` -> dict; ``values(names)`` -> numpy array (a
  reused buffer); ``input_writer(names)`` / ``output_reader(names)``: the cached fast paths.
- ``reset()``: back to the start time, parameters and initial inputs re-applied, every other
  input back to its start value.
- ``simulate(duration, inputs=None, outputs=None, every=1, progress=None)``: steps from the
  current state; ``inputs`` a dict (applied once) or ``callable(t, outputs_dict) -> dict``
  called before every step; returns dict name -> np.ndarray plus ``"t"``.
- ``phase`` (a ``Phase``), ``variables`` (name -> Variable), ``parameter_names``,
  ``input_names``, ``output_names``, ``log``, ``time``, ``fmi_version``, ``close()``.

Errors: a non-OK FMI status raises FmuStatusError (its message carries the FMU's log of that
call; the instance is then FAILED until ``reset()``).
"""

from bench.plant.errors import (BadValueError, FmuNotFoundError, FmuStatusError,
                                InitializationRefused, PlantError,
                                UnknownVariableError)
from bench.plant.facade import Plant
from bench.plant.lifecycle import Phase
from bench.plant.locate import (BUILD_HINT, FMU_DIR_ENV, FMU_DIST, FMU_NAMES, REPO_ROOT,
                                default_fmu_path)
from bench.plant.batch import InputWriter, OutputReader
from bench.plant.simulation import simulate
from bench.plant.variables import (Variable, lookup, parameter_defaults, parameter_names,
                                   plant_variables, read_variables)

__all__ = [
    "BUILD_HINT", "BadValueError", "FMU_DIR_ENV", "FMU_DIST", "FMU_NAMES", "FmuNotFoundError",
    "FmuStatusError", "InputWriter", "OutputReader", "Phase", "Plant", "PlantError", "REPO_ROOT",
    "UnknownVariableError", "Variable", "default_fmu_path", "lookup", "parameter_defaults",
    "parameter_names", "plant_variables", "read_variables", "simulate",
]
