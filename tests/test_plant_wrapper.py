"""bench.plant: names, types, batches, reset, instances, clean-up."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from bench.plant import (FmuNotFoundError, FmuStatusError, Plant, PlantError,
                         UnknownVariableError, default_fmu_path)

SOME_OUTPUTS = ["theta1", "theta2", "omega1", "omega2", "F_orthogonal", "E_kin", "E_pot"]


def test_default_fmu_path_points_at_the_build(fmu_paths):
    assert default_fmu_path(3) == fmu_paths[3]
    assert default_fmu_path(fmi=2) == fmu_paths[2]
    with pytest.raises(ValueError):
        default_fmu_path(4)


def test_missing_fmu_says_how_to_build(tmp_path):
    with pytest.raises(FmuNotFoundError, match="plant_fmu.build"):
        Plant(tmp_path / "nope.fmu")


@pytest.mark.parametrize("fmi", [2, 3])
def test_contract_variables_exist(make_plant, fmi):
    p = make_plant(fmi)
    contract_params = ("m1 m2 l1 l2 lc1 lc2 I1 I2 g Fc1 Fc2 fv1 fv2 Fs1 Fs2 k_m R_m N_gear eta_gear "
                       "V_supply I_peak I_cont theta1_0 theta2_0 omega1_0 omega2_0 line_y "
                       "F_hold_max omega_th line_slope t_close jaw_opening obstacle_x "
                       "obstacle_length obstacle_height elbow_locked").split()
    contract_outputs = ("theta1 theta2 omega1 omega2 alpha1 alpha2 motor_current motor_torque "
                        "F_parallel F_orthogonal ee_x ee_y caught detached collided E_kin E_pot "
                        "E_elec imu1_fx imu1_fy imu1_wz imu2_fx imu2_fy imu2_wz gripper_pos "
                        "line_dist line_along").split()
    assert set(contract_params) <= set(p.parameter_names)
    assert {"motor_duty", "motor_enable", "gripper_cmd"} <= set(p.input_names)
    assert set(contract_outputs) <= set(p.output_names)
    assert p.fmi_version == fmi


def test_unknown_names_list_close_matches(make_plant):
    p = make_plant()
    with pytest.raises(UnknownVariableError, match=r"Fc1"):
        p.set_parameters({"Fc11": 0.2})
    with pytest.raises(UnknownVariableError, match=r"theta1"):
        p.get(["theta_1"])
    with pytest.raises(UnknownVariableError, match=r"motor_duty"):
        p.set_inputs({"motor_dty": 0.1})
    # right name, wrong causality
    with pytest.raises(UnknownVariableError, match=r"is a output|is a parameter|not a"):
        p.set_inputs({"m1": 1.0})
    with pytest.raises(UnknownVariableError):
        p.set_parameters({"motor_duty": 0.1})


def test_values_are_converted_per_type(make_plant):
    p = make_plant()
    p.set_parameters({"elbow_locked": "true", "m1": "4.5"})
    assert p.parameters["elbow_locked"] is True and p.parameters["m1"] == 4.5
    p.set_parameters({"elbow_locked": 0})
    assert p.parameters["elbow_locked"] is False
    with pytest.raises(PlantError, match="elbow_locked"):
        p.set_parameters({"elbow_locked": "maybe"})
    with pytest.raises(PlantError, match="m1"):
        p.set_parameters({"m1": "heavy"})
    with pytest.raises(PlantError, match="motor_enable"):
        p.set_inputs({"motor_enable": 0.5})
    p.set_parameters({"m1": None})  # back to the default
    assert p.parameters["m1"] == p.variables["m1"].default()
    p.set_inputs({"motor_enable": 1, "gripper_cmd": False, "motor_duty": 1})
    got = p.get(["motor_enable", "gripper_cmd", "motor_duty"])
    assert got == {"motor_enable": True, "gripper_cmd": False, "motor_duty": 1.0}
    assert type(got["motor_enable"]) is bool and type(got["motor_duty"]) is float


def test_parameters_apply_from_reset(make_plant):
    p = make_plant(parameters={"theta1_0": 0.3})
    assert p.get("theta1")["theta1"] == pytest.approx(0.3, abs=1e-15)
    p.set_parameters({"theta1_0": -0.2})
    assert p.get("theta1")["theta1"] == pytest.approx(0.3, abs=1e-15)  # not yet
    p.reset()
    assert p.get("theta1")["theta1"] == pytest.approx(-0.2, abs=1e-15)
    assert p.get("theta1_0")["theta1_0"] == -0.2


def test_batched_reads_match_single_reads(make_plant):
    p = make_plant(parameters={"theta1_0": 0.5, "theta2_0": -0.4})
    p.step(n=123)
    batch = p.get(SOME_OUTPUTS + ["caught"])
    for name in SOME_OUTPUTS:
        assert p.get([name])[name] == batch[name]
    arr = p.values(SOME_OUTPUTS)
    assert arr.dtype == np.float64 and list(arr) == [batch[n] for n in SOME_OUTPUTS]
    mixed = p.values(["caught", "theta1", "detached"])
    assert list(mixed) == [0.0, batch["theta1"], 0.0]
    # cached per name list: the same reader object, one FMI call per type
    assert p.output_reader(tuple(SOME_OUTPUTS)) is p.output_reader(SOME_OUTPUTS)


@pytest.mark.parametrize("fmi", [2, 3])
def test_reset_returns_to_the_initial_state(make_plant, fmi):
    names = None
    p = make_plant(fmi, parameters={"theta1_0": 0.6, "theta2_0": 0.3, "omega1_0": -0.5})
    names = p.output_names
    first = p.simulate(1.0, inputs={"motor_enable": True, "motor_duty": 0.3}, every=50)
    assert p.time == pytest.approx(1.0)
    p.reset()
    assert p.time == 0.0
    # inputs are back at their start values
    assert p.get(["motor_enable", "motor_duty"]) == {"motor_enable": False, "motor_duty": 0.0}
    p.set_inputs({"motor_enable": True, "motor_duty": 0.3})
    second = p.simulate(1.0, every=50)
    for name in ["t"] + names:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)


def test_two_instances_do_not_interfere(fmu3_path, tmp_path):
    from fmpy import extract

    shared = extract(str(fmu3_path), unzipdir=str(tmp_path / "x"))  # one extraction, one library
    with Plant(shared, parameters={"theta1_0": 0.4}, instance_name="a") as a, \
            Plant(shared, parameters={"theta1_0": -0.1, "theta2_0": 0.8},
                  instance_name="b") as b:
        a.set_inputs({"motor_enable": True, "motor_duty": 0.2})
        ra, rb = [], []
        for _ in range(300):  # interleaved steps
            a.step()
            b.step(n=2)
            ra.append(a.values(SOME_OUTPUTS).copy())
            rb.append(b.values(SOME_OUTPUTS).copy())
    with Plant(fmu3_path, parameters={"theta1_0": 0.4}) as alone_a:
        alone_a.set_inputs({"motor_enable": True, "motor_duty": 0.2})
        ref_a = []
        for _ in range(300):
            alone_a.step()
            ref_a.append(alone_a.values(SOME_OUTPUTS).copy())
    with Plant(fmu3_path, parameters={"theta1_0": -0.1, "theta2_0": 0.8}) as alone_b:
        ref_b = []
        for _ in range(300):
            alone_b.step(n=2)
            ref_b.append(alone_b.values(SOME_OUTPUTS).copy())
    np.testing.assert_array_equal(np.array(ra), np.array(ref_a))
    np.testing.assert_array_equal(np.array(rb), np.array(ref_b))


def test_close_is_idempotent(fmu3_path):
    p = Plant(fmu3_path)
    p.step()
    p.close()
    p.close()
    with pytest.raises(PlantError, match="closed"):
        p.step()
    with pytest.raises(PlantError, match="closed"):
        p.get("theta1")


def test_instances_share_one_extraction_kept_beside_the_fmu(fmu3_path, tmp_path):
    """A campaign makes a Plant per sample, a CI job a process per run: one extraction per FMU
    version, kept beside the FMU (as its description is) and found again by the next process;
    two live instances step independently in it; a new version of the file gets its own, and
    the old one goes. No temporary folder is left behind, also after an error inside a `with`."""
    import os
    import shutil
    import subprocess
    import sys
    fmu = tmp_path / "dist" / "plant.fmu"
    fmu.parent.mkdir()
    shutil.copy2(fmu3_path, fmu)
    temp = tmp_path / "tmp"
    temp.mkdir()
    code = f"""
from bench.plant import Plant
a = Plant({str(fmu)!r}, parameters={{"theta1_0": 0.3}})
b = Plant({str(fmu)!r})
a.step(n=50); b.step(n=50)
ta, tb = a.get("theta1")["theta1"], b.get("theta1")["theta1"]
assert ta != tb and abs(tb) < 1e-12, (ta, tb)
a.close()
b.step()                                          # the other instance lives on
try:
    with Plant({str(fmu)!r}) as c:
        raise RuntimeError("boom")
except RuntimeError:
    pass
"""
    env = {**os.environ, "TMPDIR": str(temp)}

    def run():
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              env=env, timeout=120)
        assert proc.returncode == 0, proc.stderr
        assert not list(temp.iterdir())                      # nothing in the temporary folder
        return sorted((tmp_path / "dist" / ".plant.fmu.extracted").iterdir())

    first = run()
    assert len(first) == 1 and (first[0] / "modelDescription.xml").is_file()
    inode = first[0].stat().st_ino
    again = run()                                            # the next process: found, not made
    assert again == first and again[0].stat().st_ino == inode
    os.utime(fmu, ns=(fmu.stat().st_atime_ns, fmu.stat().st_mtime_ns + 10**9))   # a new build
    newer = run()
    assert len(newer) == 1 and newer != first                # its own, the old one removed


def test_an_fmu_beside_no_writable_folder_is_extracted_for_the_process(fmu3_path, tmp_path,
                                                                       monkeypatch):
    """Where the extraction cannot be kept beside the FMU, it is made in a temporary folder, one
    per process: the instances share it."""
    from bench.plant import Plant, facade
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    monkeypatch.setattr(facade, "kept_extraction_dir", lambda fmu: blocked / "kept")
    monkeypatch.setattr(facade, "_EXTRACTED", {})
    monkeypatch.setattr(facade, "_TEMPORARY", [])
    with Plant(fmu3_path) as p, Plant(fmu3_path) as q:
        p.step(n=3)
        q.step(n=3)
    (folder,) = facade._EXTRACTED.values()
    assert facade._TEMPORARY == [folder] and not str(folder).startswith(str(blocked))
    shutil.rmtree(folder)

def test_simulate_with_callable_inputs_and_decimation(make_plant):
    p = make_plant(parameters={"elbow_locked": True, "theta1_0": 0.2})
    seen = []

    def inputs(t, out):
        seen.append((t, out["theta1"]))
        return {"motor_duty": 0.1 if t >= 0.05 else 0.0, "motor_enable": True}

    run = p.simulate(0.1, inputs=inputs, outputs=["theta1", "motor_current"], every=10)
    assert len(seen) == 100 and seen[0] == (0.0, pytest.approx(0.2, abs=1e-15))
    assert set(run) == {"t", "theta1", "motor_current"}
    np.testing.assert_allclose(run["t"], np.arange(11) * 0.01, atol=1e-12)
    assert run["motor_current"][0] == 0.0 and run["motor_current"][-1] > 0.0
    # the callable saw the state before each step: its first theta1 is the first sample
    assert seen[0][1] == run["theta1"][0]
    with pytest.raises(PlantError, match="duration"):
        p.simulate(0.0)
    with pytest.raises(PlantError, match="every"):
        p.simulate(0.1, every=0)


def test_fmu_errors_carry_the_log_and_need_reset(make_plant):
    p = make_plant()
    p.set_parameters({"m1": -1.0})
    with pytest.raises(FmuStatusError) as info:
        p.reset()
    assert "m1" in str(info.value) and any("m1" in line for line in info.value.log)
    with pytest.raises(PlantError, match="reset"):
        p.step()
    p.set_parameters({"m1": None})
    p.reset()
    p.step(n=10)
    assert all(math.isfinite(v) for v in p.values(SOME_OUTPUTS))


def test_initial_inputs_apply_at_every_initialisation(make_plant):
    p = make_plant(inputs={"motor_enable": True, "motor_duty": 0.05},
                   parameters={"elbow_locked": True})
    assert p.get(["motor_enable", "motor_duty"]) == {"motor_enable": True, "motor_duty": 0.05}
    assert p.get("motor_current")["motor_current"] > 0  # outputs at t = 0 already follow them
    p.set_inputs({"motor_duty": -0.3})
    p.reset()
    assert p.get("motor_duty")["motor_duty"] == 0.05
    p.set_initial_inputs({"motor_duty": None})
    p.reset()
    assert p.get(["motor_enable", "motor_duty"]) == {"motor_enable": True, "motor_duty": 0.0}
    with pytest.raises(UnknownVariableError):
        p.set_initial_inputs({"theta1": 0.1})


def _fresh_description_caches():
    from bench.plant import variables
    variables._described.cache_clear()
    variables._parameter_defaults.cache_clear()


def test_the_description_is_kept_beside_the_fmu_and_read_without_the_xml(fmu3_path, tmp_path,
                                                                          monkeypatch):
    """A run reads the plant's names and defaults (and a Plant its guid) from the cache a first
    use wrote beside the FMU, not from modelDescription.xml through fmpy (~30 ms a process)."""
    import shutil

    import fmpy

    from bench.plant import variables
    fmu = tmp_path / "plant.fmu"
    shutil.copy2(fmu3_path, fmu)
    parsed = variables.read_description(fmu)
    _fresh_description_caches()
    assert variables.describe(fmu) == parsed and variables.cache_path(fmu).is_file()
    _fresh_description_caches()                      # a new process, as far as caches go

    def no_parse(*args, **kwargs):
        raise AssertionError("modelDescription.xml read again")
    monkeypatch.setattr(fmpy, "read_model_description", no_parse)
    assert variables.describe(fmu) == parsed
    assert variables.parameter_defaults(path=fmu)["m1"] == parsed.variables["m1"].default()
    with Plant(fmu, parameters={"theta1_0": 0.2}) as p:
        p.step(n=3)
        assert p.get("theta1")["theta1"] != 0.0 and p.fmi_version == 3
    _fresh_description_caches()


def test_a_rebuilt_fmu_is_read_again_not_taken_from_its_cache(fmu3_path, fmu2_path, tmp_path):
    """The cache holds one version of the file (path, mtime, size): an FMU replaced in place (a
    rebuild, here the FMI 2.0 one under the same name) is read again; a broken cache is ignored."""
    import shutil

    from bench.plant import variables
    fmu = tmp_path / "plant.fmu"
    shutil.copy(fmu3_path, fmu)
    assert variables.describe(fmu).fmiVersion.startswith("3")
    shutil.copy(fmu2_path, fmu)
    _fresh_description_caches()
    assert variables.describe(fmu).fmiVersion.startswith("2")
    with Plant(fmu) as p:
        assert p.fmi_version == 2
    variables.cache_path(fmu).write_text('{"format": 1, "key": [')
    _fresh_description_caches()
    assert variables.describe(fmu) == variables.read_description(fmu)
    _fresh_description_caches()


def test_a_restarted_instance_runs_as_a_new_one(make_plant):
    """Plant.restart(parameters), also after a failure: the state, the parameters (only these
    overrides) and the log of a new instance with them; a campaign runs every sample on one."""
    names = ["theta1", "theta2", "omega1", "F_orthogonal", "caught"]
    used = make_plant(3, parameters={"Fc1": 0.4, "m2": 2.3}, inputs={"gripper_cmd": True})
    used.set_inputs({"motor_duty": 0.4, "motor_enable": True})
    used.step(n=200)
    with pytest.raises(FmuStatusError):          # a failed step: logged, the instance FAILED
        used.step(dt=-1.0)
    assert used.log
    used.restart({"theta1_0": -0.9, "fv1": 0.2})
    new = make_plant(3, parameters={"theta1_0": -0.9, "fv1": 0.2}, inputs={"gripper_cmd": True})
    assert used.parameters == new.parameters and used.time == new.time == 0.0
    assert used.log == new.log
    for p in (used, new):
        p.set_inputs({"motor_duty": -0.3, "motor_enable": True})
        p.step(n=150)
    assert used.get(names) == new.get(names)
    with pytest.raises(UnknownVariableError):
        used.restart({"no_such": 1.0})
    assert used.parameters == new.parameters          # all or nothing


def test_read_new_is_read_in_a_new_array(make_plant):
    """OutputReader.read_new (what the loop keeps as a frame's truth): the values read() gives,
    in the caller's order whatever their types, in an array the next read does not touch."""
    p = make_plant(parameters={"theta1_0": 0.5, "theta2_0": -0.4})
    names = ("caught", "theta1", "detached", "theta2", "holding_b")
    reader = p.output_reader(names)
    first = reader.read_new()
    assert list(first) == list(reader.read())
    kept = first.copy()
    p.step(n=50)
    second = reader.read_new()
    assert second is not first and list(first) == list(kept)
    assert list(second) == [float(p.get([n])[n]) for n in names] and second[1] != kept[1]
