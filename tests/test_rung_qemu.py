"""The `qemu` rung (docs/pil.md): the reference firmware cross-built for an STM32F4, in QEMU's
netduinoplus2, over its USART in lockstep. Few runs: each boots an emulator."""

from pathlib import Path

import numpy as np
import pytest

from bench.record import load_run
from bench.run import run_scenario
from bench.scenario.builtin import load_scenario
from protocols import spec


def _qemus() -> set[int]:
    """Live QEMU processes on the machine (zombies count: nobody reaped them)."""
    out = set()
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and (d / "comm").read_text().strip() == "qemu-system-arm":
                out.add(int(d.name))
        except OSError:
            pass
    return out


def _lsb() -> dict[str, float]:
    """telemetry.<signal> -> its scale: one step of what the wire can say."""
    return {f"telemetry/{s.name}": float(s.scale) for m in spec.load().messages
            if m.kind == "telemetry" for s in m.signals}


@pytest.fixture(scope="module")
def damper(tmp_path_factory):
    base = tmp_path_factory.mktemp("qemu")
    return {rung: (run_scenario(load_scenario("damper"), rung, base / rung), base / rung)
            for rung in ("qemu", "sil")}


def test_damper_at_qemu_passes_in_lockstep(damper):
    v, _ = damper["qemu"]
    assert v.passed, v.reason
    m = {r["name"]: r for r in v.to_json()["measurements"]}
    assert m["caught"]["value"] is True and m["no_collision"]["value"] is False
    assert m["peak_orthogonal_force"]["value"] < 180.0
    assert v.answers["answered"] == 400 and v.answers["missing"] == 0


def _flat(rec) -> dict[str, np.ndarray]:
    """GROUP/NAME -> values (and GROUP/t) of every group of a run's record."""
    out = {}
    for g in rec.groups():
        t, cols = rec.group(g)
        out[f"{g}/t"] = t
        out.update({f"{g}/{n}": v for n, v in cols.items()})
    return out


def test_damper_at_qemu_records_what_sil_records(damper):
    """The tolerance docs/pil.md states: every channel the plant and the firmware's commands
    make is bit-identical; telemetry (what the firmware reports, never fed back) is within one
    step of its wire scale (a last-bit float difference can round a value the other way)."""
    from bench.record import load_run
    a, b = (_flat(load_run(damper[r][1])) for r in ("qemu", "sil"))
    lsb = _lsb()
    assert set(a) == set(b) and any(k.startswith("telemetry/") for k in a)
    for k in a:
        if k.startswith(("plant/", "sensors/", "actuators/")):
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        elif k in lsb:
            assert np.max(np.abs(a[k] - b[k]), initial=0.0) <= lsb[k] * 1.001, k


@pytest.mark.parametrize("name", ["position-step-10", "dither-2"])
def test_position_step_and_dither_at_qemu_give_sils_record(tmp_path, name):
    got = {rung: run_scenario(load_scenario(name), rung, tmp_path / rung, record=False)
           for rung in ("qemu", "sil")}
    assert got["qemu"].passed, got["qemu"].reason
    assert got["qemu"].extra["record_sha256"] == got["sil"].extra["record_sha256"]


def test_kill_firmware_at_qemu_is_firmware_lost_within_a_frame(tmp_path):
    f = tmp_path / "kill.toml"
    f.write_text('[[faults]]\nkind = "kill_firmware"\nstart = 1.5\n')
    before = _qemus()
    v = run_scenario(load_scenario("position-step-10").add_faults_from(f), "qemu", tmp_path / "run")
    assert v.run_failed and "firmware lost" in v.reason and "SIGKILL" in v.reason
    assert 1.5 <= v.bench_s <= 1.51   # the frame after the kill is the one that finds it gone
    assert (tmp_path / "run" / "firmware.stderr").is_file()   # QEMU's output, kept
    assert not _qemus() - before   # QEMU ended, and reaped by its guard
    assert len(load_run(tmp_path / "run").channel("actuators.motor_duty")[0]) == 150
