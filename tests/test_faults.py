"""Faults declared in scenario tables: validation with clear errors, and each kind's effect,
only inside its window."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.cli import UserError
from bench.faults import (FaultSpecError, load_faults, parse_faults, sensor_faults,
                          transport_faults)
from bench.sensors import SensorSuite
from bench.sensors.synthetic import swing

DOCS = Path(__file__).resolve().parents[1] / "docs" / "faults.md"
T = np.arange(1000) * 0.01  # 10 s at 100 Hz
WINDOW = (T >= 4.0) & (T < 6.0)


def plant():
    return swing(T, motor_current=1.0, line_dist=0.5)


def run(*faults, seed=9):
    return SensorSuite(seed=seed, faults=list(faults)).measure(plant(), T)


def fault(kind, target, **fields):
    return {"kind": kind, "target": target, "start": 4.0, "duration": 2.0, **fields}


BASE = run()


def changed(out, name):
    return out[name] != BASE[name]


def assert_only_in_window(out, names):
    for name in out:
        diff = changed(out, name)
        assert not diff[~WINDOW].any(), f"{name} changed outside the window"
        if name not in names:
            assert not diff.any(), f"{name} changed but is not targeted"


def test_noise_scale_multiplies_the_noise_in_its_window():
    out = run(fault("noise_scale", "pot", factor=10.0))
    assert_only_in_window(out, {"pot_adc"})
    quiet = run(fault("noise_scale", "pot", factor=0.0))
    clean = quiet["pot_adc"][WINDOW].astype(float)  # no noise: the quantised truth
    ratio = np.std(out["pot_adc"][WINDOW] - clean) / np.std(BASE["pot_adc"][WINDOW] - clean)
    assert 8 < ratio < 12


def test_bias_in_si_units_and_in_counts():
    out = run(fault("bias", "imu1.gyro", value=0.05))  # rad/s
    assert_only_in_window(out, {"imu1_gx", "imu1_gy", "imu1_gz"})
    lsb = np.radians(0.070)
    d = (out["imu1_gz"] - BASE["imu1_gz"])[WINDOW]
    assert abs(d.mean() - 0.05 / lsb) < 0.2
    out = run(fault("bias", "ir", counts=-300))
    assert_only_in_window(out, {"ir_adc"})
    assert np.all((out["ir_adc"] - BASE["ir_adc"])[WINDOW] == -300)


def test_dropout_holds_the_last_value_or_reads_zero():
    out = run(fault("dropout", "motor_current_adc"))
    assert_only_in_window(out, {"motor_current_adc"})
    before = BASE["motor_current_adc"][np.argmax(WINDOW) - 1]
    assert np.all(out["motor_current_adc"][WINDOW] == before)
    out = run(fault("dropout", "imu2.mag", mode="zero", probability=0.3))
    assert_only_in_window(out, {"imu2_mx", "imu2_my", "imu2_mz"})
    dropped = out["imu2_mx"][WINDOW] == 0
    assert 0.2 < dropped.mean() < 0.4
    assert np.array_equal(out["imu2_my"][WINDOW] == 0, dropped)  # the whole read drops


def test_stuck_at_a_value_and_at_the_reading_when_it_struck():
    out = run(fault("stuck", "encoder", counts=1234))
    assert_only_in_window(out, {"enc_counts"})
    assert np.all(out["enc_counts"][WINDOW] == 1234)
    out = run(fault("stuck", "pot"))
    assert np.all(out["pot_adc"][WINDOW] == BASE["pot_adc"][np.argmax(WINDOW)])
    out = run(fault("stuck", "pot_adc", value=0.0))  # θ1 = 0 rad: mid-scale
    assert np.all(out["pot_adc"][WINDOW] == 2048)


def test_spikes_are_sparse_and_of_the_declared_size():
    out = run(fault("spike", "imu1_ax", counts=900, probability=0.2))
    assert_only_in_window(out, {"imu1_ax"})
    d = (out["imu1_ax"] - BASE["imu1_ax"])[WINDOW]
    assert set(np.unique(d)) == {-900, 0, 900}
    assert 0.1 < np.mean(d != 0) < 0.3
    out = run(fault("spike", "imu1_az", magnitude=3.0, probability=1.0, sign="positive"))
    d = (out["imu1_az"] - BASE["imu1_az"])[WINDOW]
    assert np.all(d == round(3.0 / (0.244e-3 * 9.80665)))


def test_ir_false_positive_drops_the_reading_to_the_blocked_level():
    suite = SensorSuite(seed=9)
    out = run(fault("ir_false_positive", "ir", probability=0.5))
    assert_only_in_window(out, {"ir_adc"})
    hit = out["ir_adc"][WINDOW] == suite.ir.blocked_counts
    assert 0.35 < hit.mean() < 0.65
    assert np.all(BASE["ir_adc"] > 3000)  # the beam was clear all along
    out = run(fault("ir_false_positive", "ir_adc", counts=1000))
    assert np.all(out["ir_adc"][WINDOW] == 1000)


def test_window_default_is_from_start_to_the_end():
    out = run({"kind": "stuck", "target": "pot", "counts": 7, "start": 9.0})
    assert np.all(out["pot_adc"][T >= 9.0] == 7) and np.all(out["pot_adc"][T < 9.0] != 7)


def test_several_faults_compose_and_keep_their_own_windows():
    out = run(fault("bias", "pot", counts=10),
              {"kind": "stuck", "target": "encoder", "counts": 5, "start": 1.0, "duration": 0.5})
    w2 = (T >= 1.0) & (T < 1.5)
    assert np.all(out["enc_counts"][w2] == 5) and np.all(out["enc_counts"][~w2] == BASE["enc_counts"][~w2])
    assert np.all((out["pot_adc"] - BASE["pot_adc"])[WINDOW] == 10)


def test_transport_faults_are_handed_over_as_parameters():
    faults = parse_faults([
        {"kind": "drop_messages", "target": "zenoh", "probability": 0.1},
        {"kind": "drop_messages", "target": "link", "probability": 0.5, "start": 2, "duration": 1},
        {"kind": "corrupt_bytes", "target": "serial", "probability": 1e-3, "direction": "sensors"},
        {"kind": "drop_bytes", "target": "serial", "probability": 2e-4},
        {"kind": "latency", "target": "link", "delay": 0.002},
        {"kind": "latency", "target": "can", "delay": 0.001},
        {"kind": "jitter", "target": "serial", "std": 3e-4},
        {"kind": "jitter", "target": "serial", "std": 4e-4},
        {"kind": "bias", "target": "pot", "counts": 3},
    ])
    assert len(sensor_faults(faults)) == 1
    z = transport_faults(faults, "zenoh", t=0.0)
    assert z == pytest.approx({"drop_messages": 0.1, "corrupt_bytes": 0.0, "drop_bytes": 0.0,
                               "latency": 0.002, "jitter": 0.0})
    assert transport_faults(faults, "zenoh", t=2.5)["drop_messages"] == pytest.approx(0.55)
    s = transport_faults(faults, "serial", t=0.0)
    assert s["corrupt_bytes"] == 1e-3 and s["drop_bytes"] == 2e-4
    assert s["jitter"] == pytest.approx(5e-4) and s["latency"] == 0.002
    assert transport_faults(faults, "serial", direction="actuators")["corrupt_bytes"] == 0.0
    assert transport_faults(faults, "can")["latency"] == pytest.approx(0.003)
    with pytest.raises(ValueError, match="unknown transport"):
        transport_faults(faults, "usb")


BAD = [
    ({"kind": "smoke", "target": "pot"}, r"faults\[0\]\.kind: unknown kind 'smoke'"),
    ({"target": "pot"}, r"faults\[0\]\.kind: missing field"),
    ({"kind": "bias", "counts": 1}, r"faults\[0\]\.target: missing field"),
    ({"kind": "noise_scale", "target": "pot"}, r"faults\[0\]\.factor: missing field"),
    ({"kind": "stuck", "target": "pot", "duration": -1}, r"faults\[0\]\.duration: must be >= 0"),
    ({"kind": "stuck", "target": "pot", "start": -0.5}, r"faults\[0\]\.start: must be >= 0"),
    ({"kind": "stuck", "target": "elbow"}, r"faults\[0\]\.target: unknown sensor target 'elbow'"),
    ({"kind": "drop_messages", "target": "pot", "probability": 0.1},
     r"faults\[0\]\.target: unknown target 'pot' for a drop_messages fault"),
    ({"kind": "corrupt_bytes", "target": "can", "probability": 0.1},
     r"faults\[0\]\.target: unknown target 'can' for a corrupt_bytes fault"),
    ({"kind": "drop_messages", "target": "link", "probability": 1.5},
     r"faults\[0\]\.probability: must be a probability in \[0, 1\]"),
    ({"kind": "ir_false_positive", "target": "pot"}, r"faults\[0\]\.target: .*IR sensor"),
    ({"kind": "stuck", "target": "pot", "valeu": 1}, r"faults\[0\]\.valeu: unknown field"),
    ({"kind": "dropout", "target": "pot", "probability": 1.5}, r"faults\[0\]\.probability: must be a probability"),
    ({"kind": "dropout", "target": "pot", "mode": "freeze"}, r"faults\[0\]\.mode: unknown mode 'freeze'"),
    ({"kind": "latency", "target": "serial", "delay": "2ms"}, r"faults\[0\]\.delay: must be a number"),
    ({"kind": "jitter", "target": "serial", "std": True}, r"faults\[0\]\.std: must be a number"),
    ({"kind": "bias", "target": "pot"}, r"faults\[0\]: a bias fault needs exactly one of `value`"),
    ({"kind": "bias", "target": "pot", "value": 1, "counts": 2}, r"faults\[0\]: a bias fault needs exactly one"),
    ({"kind": "stuck", "target": "pot", "value": 1, "counts": 2}, r"faults\[0\]: give `value` or `counts`"),
    ({"kind": "bias", "target": "imu1", "value": 0.1}, r"faults\[0\]\.value: target 'imu1' mixes quantities"),
    ({"kind": "spike", "target": "pot", "counts": 0}, r"faults\[0\]\.counts: must not be 0"),
    ({"kind": "bias", "target": "pot", "counts": 1.5}, r"faults\[0\]\.counts: must be a whole number"),
    ({"kind": "bias", "target": "pot", "value": math.nan}, r"faults\[0\]\.value: must not be nan"),
    ({"kind": "bias", "target": "pot", "value": math.inf}, r"faults\[0\]\.value: must be finite"),
    ("stuck", r"faults\[0\]: must be a table"),
    ({"kind": "noise_scale", "target": "pot", "factor": 1e300}, r"faults\[0\]\.factor: must be within"),
    ({"kind": "bias", "target": "pot", "value": 1e300}, r"faults\[0\]\.value: must be within"),
    ({"kind": "latency", "target": "link", "delay": 7200}, r"faults\[0\]\.delay: must be under 3600"),
]


@pytest.mark.parametrize("table, message", BAD)
def test_bad_fault_tables_name_the_index_and_field(table, message):
    with pytest.raises(FaultSpecError, match=message):
        parse_faults([table])


def test_byte_faults_go_where_frames_travel_as_bytes():
    """One rule for the scenario and the wrapper: the transports whose frames are bytes."""
    from bench.transports import BYTE_TRANSPORTS, TRANSPORT_NAMES
    from bench.transports.base import PayloadTransport
    from bench.transports.options import OPTIONS
    import importlib

    for name in TRANSPORT_NAMES:
        module, _, cls = OPTIONS[name].factory.partition(":")
        carries_bytes = issubclass(getattr(importlib.import_module(module), cls), PayloadTransport)
        assert (name in BYTE_TRANSPORTS) == carries_bytes, name
        table = {"kind": "drop_bytes", "target": name, "probability": 0.1}
        if carries_bytes:
            assert parse_faults([table])[0].target == name
        else:
            with pytest.raises(FaultSpecError, match="unknown target"):
                parse_faults([table])


def test_units_of_fault_values_are_the_sensor_scales_units():
    from bench.signals import SIGNAL_UNITS

    assert {n: sc.unit for n, sc in SensorSuite().scales.items()} == SIGNAL_UNITS


def test_errors_name_the_right_index_and_are_user_errors():
    good = {"kind": "stuck", "target": "pot"}
    with pytest.raises(UserError, match=re.escape("faults[2].duration")):
        parse_faults([good, good, {**good, "duration": -2}])
    with pytest.raises(FaultSpecError, match="array of tables"):
        parse_faults({"kind": "stuck"})


def test_load_faults_from_a_toml_scenario(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[[faults]]\nkind = "stuck"\ntarget = "pot"\nstart = 1.5\nduration = inf\n'
                    '[[faults]]\nkind = "latency"\ntarget = "link"\ndelay = 0.004\n')
    faults = load_faults(path)
    assert [f.kind for f in faults] == ["stuck", "latency"]
    assert faults[0].start == 1.5 and math.isinf(faults[0].end) and faults[0].active(100.0)
    assert faults[1].index == 1 and faults[1]["direction"] == "both"
    path.write_text('[[faults]]\nkind = "stuck"\ntarget = "pot"\nduration = -1\n')
    with pytest.raises(FaultSpecError, match=r"s\.toml: faults\[0\]\.duration"):
        load_faults(path)
    path.write_text("[[faults]\n")
    with pytest.raises(FaultSpecError, match="not valid TOML"):
        load_faults(path)
    with pytest.raises(FaultSpecError, match="missing.toml: no such scenario file"):
        load_faults(tmp_path / "missing.toml")
    assert load_faults(_write(tmp_path, "[plant]\nFc1 = 0.2\n")) == []


def _write(tmp_path, text):
    p = tmp_path / "other.toml"
    p.write_text(text)
    return p


def test_the_examples_in_docs_faults_md_are_valid(tmp_path):
    blocks = re.findall(r"```toml\n(.*?)```", DOCS.read_text(), re.S)
    assert blocks, "docs/faults.md has no toml example"
    for block in blocks:
        faults = load_faults(_write(tmp_path, block))
        assert faults
        SensorSuite(seed=0, faults=faults).measure(plant(), T)


_values = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True),
                    st.text(max_size=8), st.sampled_from(["pot", "imu1", "serial", "link", "hold",
                                                          "both", "bias", "stuck", "spike"]))
_keys = st.sampled_from(["kind", "target", "start", "duration", "factor", "value", "counts",
                         "probability", "mode", "magnitude", "sign", "delay", "std", "direction",
                         "bogus"])


@settings(max_examples=400, deadline=None)
@given(table=st.dictionaries(_keys, _values, max_size=7),
       kind=st.sampled_from(["noise_scale", "bias", "dropout", "stuck", "spike", "latency",
                             "jitter", "corrupt_bytes", "drop_bytes", "drop_messages",
                             "ir_false_positive"]))
def test_any_table_is_a_fault_or_a_clear_error(table, kind):
    table = {"kind": kind, **table} if "kind" not in table else table
    try:
        (f,) = parse_faults([table])
    except FaultSpecError as exc:
        assert str(exc).startswith("faults[0]")
        return
    assert f.kind == table["kind"] and f.start >= 0 and f.duration >= 0
    if f.layer == "sensor":
        SensorSuite(seed=0, faults=[f]).measure(plant(), T)  # and it runs
    else:
        transport_faults([f])


# --- fault windows against the run (issue 13): a fault that would never act is an error -------

RUN = "[scenario]\nduration = 1.0\nframe_rate = 100\n\n"  # frames at 0, 0.01, ..., 0.99 s


def _scenario(tmp_path, faults: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(RUN + faults)
    return path


WINDOWS = [
    ('kind = "stuck"\ntarget = "pot"\nstart = 0.99\n', True),        # the last frame
    ('kind = "stuck"\ntarget = "pot"\nstart = 0.995\n', False),      # after it, before the end
    ('kind = "stuck"\ntarget = "pot"\nstart = 1.0\n', False),        # at the end
    ('kind = "latency"\ntarget = "link"\ndelay = 0.01\nstart = 7\n', False),
    ('kind = "kill_firmware"\nstart = 0.99\n', True),
    ('kind = "kill_firmware"\nstart = 1.5\n', False),
    ('kind = "freeze_firmware"\nstart = 0.5\nduration = 0.001\n', True),  # wall time: no frame needed
    ('kind = "stuck"\ntarget = "pot"\nstart = 0.5\nduration = 100\n', True),  # outlasts the run
    ('kind = "stuck"\ntarget = "pot"\nstart = 0.501\nduration = 0.008\n', False),  # between frames
    ('kind = "stuck"\ntarget = "pot"\nstart = 0.5\nduration = 0\n', False),
    ('kind = "stuck"\ntarget = "pot"\nstart = 0.501\nduration = 0.009\n', False),  # ends at 0.51
    ('kind = "stuck"\ntarget = "pot"\nstart = 0.501\nduration = 0.0095\n', True),  # holds 0.51
]
WINDOW_IDS = ["last-frame", "after-last-frame", "at-end", "latency-late", "kill-last-frame",
              "kill-late", "freeze-short", "outlasts-run", "between-frames", "zero-length",
              "ends-at-a-frame", "holds-a-frame"]


@pytest.mark.parametrize("table, ok", WINDOWS, ids=WINDOW_IDS)
def test_a_fault_must_act_on_at_least_one_frame(tmp_path, table, ok):
    from bench.scenario import ScenarioError, load

    path = _scenario(tmp_path, "[[faults]]\n" + table)
    if ok:
        assert len(load(path).faults) == 1
        return
    with pytest.raises(ScenarioError) as info:
        load(path)
    key = "duration" if "duration = " in table else "start"
    line = RUN.count("\n") + 1 + table.splitlines().index(next(
        t for t in table.splitlines() if t.startswith(key))) + 1
    assert str(info.value).startswith(f"{path}:{line}: faults[0].{key}: "), str(info.value)
    assert "the fault would never act" in str(info.value)


def test_a_fault_window_error_names_its_file_line_and_the_runs_length(tmp_path):
    from bench.scenario import ScenarioError, load

    scn = _scenario(tmp_path, '[[faults]]\nkind = "stuck"\ntarget = "pot"\nstart = 0.5\n')
    extra = tmp_path / "late.toml"
    extra.write_text('[[faults]]\nkind = "bias"\ntarget = "pot"\ncounts = 3\n\n'
                     '[[faults]]\nkind = "drop_messages"\ntarget = "link"\nprobability = 0.1\n'
                     'start = 3\n')
    with pytest.raises(ScenarioError) as info:
        load(scn, faults=[extra])
    assert str(info.value) == (f"{extra}:10: faults[2].start: 3 s is after the run's last frame "
                               "(t = 0.99 s of a 1 s run, scenario.duration): the fault would "
                               "never act")
    with pytest.raises(ScenarioError) as info:  # the run shortened from the command line
        load(scn, ["scenario.duration=0.4"])
    assert str(info.value).startswith(f"{scn}:8: faults[0].start: 0.5 s is after the run's last "
                                      "frame (t = 0.39 s of a 0.4 s run, --set scenario.duration)")


def test_bench_run_refuses_a_fault_after_the_run_ends(tmp_path):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    late = tmp_path / "late.toml"
    late.write_text('[[faults]]\nkind = "stuck"\ntarget = "pot"\nstart = 60\n')
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "bench", "run", "free-release", "--out", str(out),
                           "--faults", str(late)], cwd=root, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stderr.startswith(f"bench: error: {late}:4: faults[0].start: 60 s is after the "
                                  "run's last frame"), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not out.exists()
