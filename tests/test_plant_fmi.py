"""Both FMUs: validation, FMI 2.0 == FMI 3.0, and a second importer (libcosimpy) == fmpy."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from bench.plant import Plant

# the duty drives the elbow round: without its stop (an event there turns the last bit of the
# importers' sub-steps, which differ, into 1e-12 of alpha1)
DRIVEN = {"theta1_0": 0.7, "theta2_0": -0.4, "omega2_0": 1.0, "Fs2": 0.4, "theta2_max": 1e3}
COMPARED = ["theta1", "theta2", "omega1", "omega2", "alpha1", "alpha2", "motor_current",
            "motor_torque", "F_parallel", "F_orthogonal", "ee_x", "ee_y", "E_kin", "E_pot",
            "E_elec", "imu1_fx", "imu1_fy", "imu2_fx", "imu2_fy", "gripper_pos", "line_dist"]


def duty(k: int) -> float:
    """Duty before step k: crosses the current limit and reverses (the whole motor model)."""
    t = k * 1e-3
    return 0.6 * math.sin(2 * math.pi * 0.8 * t) if t < 2.0 else -0.05


def _fmpy_run(path, steps=3000, step=1e-3):
    with Plant(path, step=step, parameters=DRIVEN) as p:
        p.set_inputs({"motor_enable": True})
        return p.simulate(steps * step, outputs=COMPARED,
                          inputs=lambda t, _o: {"motor_duty": duty(round(t / step)),
                                                "gripper_cmd": round(t / step) > 1000})


@pytest.mark.parametrize("fmi", [2, 3])
def test_fmpy_validate_is_clean(fmu_paths, fmi):
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu_paths[fmi]))
    assert problems == []


def test_fmi2_and_fmi3_give_identical_results(fmu_paths):
    r3 = _fmpy_run(fmu_paths[3])
    r2 = _fmpy_run(fmu_paths[2])
    assert np.max(np.abs(r3["motor_current"])) > 3.0  # the drive did something
    for name in ["t"] + COMPARED:
        np.testing.assert_array_equal(r2[name], r3[name], err_msg=name)


def test_libcosimpy_runs_the_fmi2_fmu_to_fmpys_results(fmu2_path):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    steps, step_ns = 1500, 1_000_000
    ref = _fmpy_run(fmu2_path, steps=steps)

    with Plant(fmu2_path) as p:  # value references by name, from the model description
        vr = {n: v.vr for n, v in p.variables.items()}
    execution = CosimExecution.from_step_size(step_size=step_ns)
    slave = CosimLocalSlave(fmu_path=str(fmu2_path), instance_name="plant")
    index = execution.add_local_slave(local_slave=slave)
    assert index >= 0
    for name, value in DRIVEN.items():
        assert execution.real_initial_value(index, vr[name], value)
    assert execution.boolean_initial_value(index, vr["motor_enable"], True)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator=manipulator)
    refs = [vr[n] for n in COMPARED]
    got = np.empty((steps, len(COMPARED)))
    for k in range(steps):
        assert manipulator.slave_real_values(index, [vr["motor_duty"]], [duty(k)])
        assert manipulator.slave_boolean_values(index, [vr["gripper_cmd"]], [k > 1000])
        assert execution.step(), f"libcosim step {k} failed"
        got[k] = observer.last_real_values(index, refs)
    for j, name in enumerate(COMPARED):
        np.testing.assert_allclose(got[:, j], ref[name][1:], rtol=0, atol=1e-12, err_msg=name)


# --- the FMI 3.0 binding's failures (bench.plant.backends binds the C functions itself) ----------

def _extracted_copy(fmu: Path, into: Path) -> Path:
    import zipfile
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(into)
    return into


def test_an_fmu_that_refuses_to_instantiate_is_a_plant_error_in_its_own_words(fmu3_path, tmp_path):
    """A binary that refuses its instantiation token returns NULL: the error names the call and
    carries what the FMU logged (not a bare exception from the binding)."""
    from bench.plant import FmuStatusError
    folder = _extracted_copy(fmu3_path, tmp_path / "fmu")
    md = folder / "modelDescription.xml"
    md.write_text(re.sub(r'instantiationToken="[^"]*"', 'instantiationToken="{not-this-binary}"',
                         md.read_text()))
    with pytest.raises(FmuStatusError) as info:
        Plant(folder)
    assert info.value.function == "fmi3InstantiateCoSimulation"
    assert any("instantiationToken does not match" in line for line in info.value.log)


def test_an_fmu_without_a_binary_for_this_machine_is_a_plant_error(fmu3_path, tmp_path):
    import shutil

    from bench.plant import PlantError
    folder = _extracted_copy(fmu3_path, tmp_path / "fmu")
    shutil.rmtree(folder / "binaries")
    with pytest.raises(PlantError, match=r"no binary for this machine \(binaries/"):
        Plant(folder)

