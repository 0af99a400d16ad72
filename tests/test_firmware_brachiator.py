"""The brachiator reference firmware (firmware/brachiator/): build, C tests, purity, the
in-process API through the shared library (ctypes, bench.firmware), every state-machine
transition, and the POSIX program over a pty.

Control-quality checks against a plant (EKF, PFL, PID, dither) are in
tests/test_firmware_brachiator_control.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import serial

from bench.errors import UserInputError
from bench.firmware import FirmwareCore, FirmwareError, config_fields
from bench.firmware.core import load_library
from bench.sensors import SensorSuite
from bench.transports.pty import LinkedPty
from tests.firmware_builds import SAN_ENV
from protocols import codec, frames
from protocols.serial_framing import PacketDecoder, encode_packet
from tests.test_firmware_brachiator_plant import (P, control_payload, decode, imu_outputs,
                                                  sensor_payload)

REPO = Path(__file__).resolve().parents[1]
STATES = ["INIT", "WAIT_SWITCH", "DELAY", "RELEASE", "DETECT_FALL", "TRACK", "CATCH", "DONE",
          "FAULT"]

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def lib(fw):
    return load_library(fw["libbrachiator.so"])


def core_of(lib, **cfg) -> FirmwareCore:
    return FirmwareCore(library=lib, **cfg)


# -- build, purity, generated tables ------------------------------------------------------------

@pytest.mark.parametrize("which", ["plain", "asan"])
def test_c_unit_tests_pass(fw, fw_asan, which):
    """firmware/brachiator/test_bra_core.c: config table, EKF from a wrong start with a gyro
    bias, PFL exactness, state machine + watchdog, wire API; plain and under ASan + UBSan."""
    exe = (fw if which == "plain" else fw_asan)["test_bra_core"]
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120,
                         env={**os.environ, **SAN_ENV})
    assert res.returncode == 0, res.stdout + res.stderr
    assert "all passed" in res.stdout and "FAIL" not in res.stdout
    print(res.stdout)


def test_core_needs_only_math_and_mem_from_libc(fw):
    """No heap, no stdio: the core's objects call only <math.h> and <string.h> functions."""
    allowed = {"memcpy", "memset", "memmove", "memcmp", "strcmp", "sinf", "cosf", "sincosf",
               "expf", "sqrtf", "fabsf", "floorf", "copysignf", "_GLOBAL_OFFSET_TABLE_"}
    libs = [str(fw[n]) for n in ("libbra_core.a", "libbrp_protocol.a")]

    def symbols(*flags):
        out = subprocess.run(["nm", *flags, *libs], capture_output=True, text=True,
                             check=True).stdout
        return {ln.split()[-1] for ln in out.splitlines() if ln.strip() and not ln.endswith(":")}

    defined = symbols("--defined-only")
    assert {"bra_fw_step", "bra_est_step", "bra_pfl_torque"} <= defined
    external = symbols("-u") - defined
    assert external <= allowed, f"the core calls {sorted(external - allowed)}"
    # No state outside the instance struct: nothing in .data or .bss (tables of pointers sit
    # in .data.rel.ro, read-only after relocation, because the objects are position-independent).
    table = subprocess.run(["objdump", "-t", str(fw["libbra_core.a"])], capture_output=True,
                           text=True, check=True).stdout
    writable = [ln for ln in table.splitlines()
                if len(ln.split()) >= 5 and ln.split()[-3] in (".data", ".bss", "COMMON")]
    assert writable == [], f"the core has writable globals: {writable}"


def test_freestanding_build_is_part_of_the_build(fw):
    """CMake compiles the core and codec with -ffreestanding (object library, not linked)."""
    objs = list((fw["libbra_core.a"].parent / "CMakeFiles" / "bra_core_freestanding.dir")
                .rglob("*.o"))
    assert {o.name.split(".")[0] for o in objs} >= {"bra_fw", "bra_est", "bra_ctrl",
                                                     "bra_config", "brp_messages"}


def test_generated_sensor_tables_are_current():
    """gen/sensor_tables.h = bench.sensors' scales + `bench sensors calibrate` defaults."""
    from firmware.brachiator.gen import make_sensor_tables

    assert make_sensor_tables.main(["--check"]) == 0, \
        "run python -m firmware.brachiator.gen.make_sensor_tables"


def test_sensor_tables_follow_bench_sensors(lib):
    """The firmware's defaults convert counts with the bench's scales (one source of truth)."""
    suite = SensorSuite()
    cfg = FirmwareCore(library=lib).config
    assert cfg["gyro_lsb"] == pytest.approx(suite.scales["imu1_gz"].lsb, rel=1e-6)
    assert cfg["acc_lsb"] == pytest.approx(suite.scales["imu2_ax"].lsb, rel=1e-6)
    assert cfg["pot_lsb"] == pytest.approx(suite.scales["pot_adc"].lsb, rel=1e-6)
    assert cfg["pot_zero"] == suite.scales["pot_adc"].zero
    assert cfg["enc_lsb"] == pytest.approx(suite.scales["enc_counts"].lsb, rel=1e-6)
    assert cfg["cur_zero"] == suite.scales["motor_current_adc"].zero
    truth = np.linalg.inv(np.asarray(suite.imu1.p.accel.matrix))
    assert np.allclose(np.reshape(cfg["imu1_acc_corr"], (3, 3)), truth, atol=2e-3)


def test_placeholder_trajectory_format(tmp_path):
    """The placeholder generator writes the traj.h format the optimiser also writes."""
    from firmware.brachiator.gen import make_placeholder

    c_text, h_text = make_placeholder.render_c()
    assert "PLACEHOLDER" in c_text and "const bra_traj_t bra_traj_damper" in c_text
    assert "extern const bra_traj_t bra_traj_damper;" in h_text
    t, th1, th2, *_ = make_placeholder.table()
    assert t[0] == 0 and 1.3 <= t[-1] <= 1.5 and np.all(np.diff(t) > 0)


# -- configuration through the binding ----------------------------------------------------------

def test_config_by_keyword_and_errors(lib):
    fields = config_fields(lib)
    assert fields["m1"]["unit"] == "kg" and fields["imu1_acc_corr"]["count"] == 9
    core = core_of(lib, m1=4.5, mode=1, imu1_acc_bias=[0.1, 0.2, 0.3])
    assert core.config["m1"] == pytest.approx(4.5) and core.config["mode"] == 1
    assert core.config["imu1_acc_bias"] == pytest.approx([0.1, 0.2, 0.3])
    for bad, msg in (({"nope": 1}, "unknown"), ({"mode": 0.5}, "integer"),
                     ({"imu1_acc_bias": [1, 2]}, "3 value"), ({"m1": float("nan")}, "finite"),
                     ({"lc1": 2.0}, "lc1"), ({"mode": 7}, "mode")):
        with pytest.raises(UserInputError, match=msg):
            core_of(lib, **bad)


# -- the wire API and the state machine -------------------------------------------------------

class Driver:
    """Feeds a core static sensor frames at a pose, 10 ms apart, and decodes its replies."""

    def __init__(self, core: FirmwareCore, theta1=0.0, theta2=0.0):
        self.core, self.suite = core, SensorSuite(seed=3)
        self.theta1, self.theta2 = theta1, theta2
        self.rates = (0.0, 0.0, 0.0, 0.0)  # omega1, omega2, alpha1, alpha2: kinematic IMU input
        self.k, self.ir, self.current_adc = 0, None, None
        self.t_offset_us = 0  # frames arrive this much later than seq * 10 ms (a time gap)
        self.pot_override = None

    def step(self, n=1, seq_skip=0, time_skip_us=0):
        for _ in range(n):
            self.k += 1 + seq_skip
            self.t_offset_us += time_skip_us
            t = self.k * 0.01
            w1, w2, a1, a2 = self.rates
            plant = {"theta1": self.theta1, "theta2": self.theta2, "motor_current": 0.0,
                     "gripper_pos": 0.0, "line_dist": 0.5, "line_along": 0.0,
                     **imu_outputs(P, (self.theta1, self.theta2, w1, w2), (a1, a2))}
            counts = self.suite.sample(plant, t)
            if self.ir is not None:
                counts["ir_adc"] = self.ir
            if self.current_adc is not None:
                counts["motor_current_adc"] = self.current_adc
            if self.pot_override is not None:
                counts["pot_adc"] = self.pot_override
            replies = self.core.step(sensor_payload(counts, round(t * 1e6) + self.t_offset_us,
                                                    self.k))
            assert [k for k, _ in replies] == ["actuators", "telemetry"]
            self.act, self.tel = decode(replies[0][1]), decode(replies[1][1])
            assert self.act["seq"] == self.tel["seq"] == self.k
            seq_skip = time_skip_us = 0
        return STATES[self.tel["fsm_state"]]

    def control(self, message, **values):
        return self.core.control(control_payload(message, **values))

    def until(self, state, limit=500):
        for _ in range(limit):
            if self.step() == state:
                return self.k
        raise AssertionError(f"never reached {state}: {self.core.status()}")


_TABLE: dict = {}


def _table() -> dict:
    """The table compiled into the firmware (the optimiser's, or the placeholder)."""
    if not _TABLE:
        _TABLE.update(FirmwareCore().trajectory())
    return _TABLE


def _table_state(t_s: float):
    """theta1, theta2, omega1, omega2, alpha1, alpha2 of the firmware's table at t_s."""
    tb = _table()
    t = tb["t"]
    a1, a2 = np.gradient(tb["omega1"], t), np.gradient(tb["omega2"], t)
    return tuple(float(np.interp(t_s, t, v))
                 for v in (tb["theta1"], tb["theta2"], tb["omega1"], tb["omega2"], a1, a2))


def _table_pose(t_s: float):
    return _table_state(t_s)[:2]


def follow_table(d: "Driver", t_s: float) -> None:
    """The robot is where the table says at t_s, moving as it says (consistent IMU input)."""
    th1, th2, *rates = _table_state(t_s)
    d.theta1, d.theta2, d.rates = th1, th2, tuple(rates)


def fall_into_track(d: "Driver", limit=100) -> int:
    """Released: the robot falls along the table until the firmware sees it (TRACK)."""
    d.until("DETECT_FALL")
    for k in range(limit):
        follow_table(d, 0.01 * k)
        if d.step() == "TRACK":
            return k
    raise AssertionError(f"the fall was never seen: {d.core.status()}")


def test_motor_stays_off_from_the_release_until_the_fall_is_seen(lib):
    """Ch. 9: the fall detection exists so that no torque swings the robot before the gripper
    has let go; the motor is driven from TRACK on, never in RELEASE or DETECT_FALL."""
    d = start_pose_driver(lib, init_frames=2, op_delay_s=0.0, fall_threshold_m=0.02)
    d.until("WAIT_SWITCH")
    d.control("START", start_mode=0)
    d.until("RELEASE")
    seen = [(STATES[d.tel["fsm_state"]], d.act["motor_enable"], d.act["motor_duty"])]
    for _ in range(20):  # still held (friction): the fall is not seen
        d.step()
        seen.append((STATES[d.tel["fsm_state"]], d.act["motor_enable"], d.act["motor_duty"]))
    assert {s for s, _, _ in seen} == {"RELEASE", "DETECT_FALL"}
    assert all(on == 0 and duty == 0.0 for _, on, duty in seen), seen
    k = 0
    for k in range(60):
        follow_table(d, 0.01 * k)
        state = d.step()
        if state == "TRACK":
            break
        assert d.act["motor_enable"] == 0 and d.act["motor_duty"] == 0.0, (state, d.act)
    assert state == "TRACK" and d.act["motor_enable"] == 1


def start_pose_driver(lib, **cfg):
    th1, th2 = _table_pose(0.0)
    return Driver(core_of(lib, dither_amp=0.0, **cfg), th1, th2)


def test_hello_heartbeat_and_unknown_frames(lib):
    d = Driver(core_of(lib))
    (kind, reply), = d.control("HELLO", protocol_version=codec.PROTOCOL_VERSION, role=0)
    v = decode(reply)
    assert kind == "control" and v["message"] == "HELLO"
    assert v["protocol_version"] == codec.PROTOCOL_VERSION and v["role"] == 1
    counters = [decode(d.control("HEARTBEAT", hb_counter=7, role=0)[0][1])["hb_counter"]
                for _ in range(3)]
    assert counters == [0, 1, 2]
    assert d.control("START", start_mode=0) == []
    with pytest.raises(FirmwareError):
        d.core.step(b"\x01\x00")  # a frame of no messages
    with pytest.raises(FirmwareError):  # a sensor frame missing a message
        msgs = codec.encode("sensors", {s: 0 for s in codec.signals("sensors")})
        d.core.step(frames.pack(msgs[:-2] + msgs[-1:]))
    with pytest.raises(FirmwareError):  # an actuator frame is not a control frame
        d.core.control(frames.pack(codec.encode("actuators", {
            "motor_duty": 0.0, "drive_cmd": 0.0, "gripper_cmd": 0.0, "motor_enable": 0,
            "seq": 1})))


def test_brachiation_sequence_every_transition(lib):
    """Fig 9.3: INIT -> WAIT_SWITCH -> (START) DELAY -> RELEASE (gripper opens) -> DETECT_FALL
    -> (height drops past the threshold) TRACK, fast-forwarded -> (IR edge) CATCH (gripper
    closes) -> DONE (motor off)."""
    d = start_pose_driver(lib, init_frames=10, op_delay_s=0.5, fall_threshold_m=0.05)
    assert d.step() == "INIT" and d.act["motor_enable"] == 0 and d.act["gripper_cmd"] == 1.0
    k_wait = d.until("WAIT_SWITCH")
    assert k_wait == 10
    d.step(20)
    assert STATES[d.tel["fsm_state"]] == "WAIT_SWITCH", "no START, no run"
    d.control("START", start_mode=0)
    k_delay = d.until("DELAY")
    assert d.act["motor_enable"] == 0 and d.act["gripper_cmd"] == 1.0
    k_release = d.until("RELEASE")
    assert (k_release - k_delay) * 0.01 == pytest.approx(0.5, abs=0.011)
    assert d.act["gripper_cmd"] == 0.0 and d.act["motor_enable"] == 0  # no torque until it falls
    assert d.step() == "DETECT_FALL"
    for _ in range(30):  # held by friction: no fall, the reference waits at the table start
        assert d.step() == "DETECT_FALL" and d.act["motor_enable"] == 0
    assert d.core.status()["t_ref"] == 0.0
    # released late (friction): the robot falls along the table 0.3 s after the release
    k = 0
    for k in range(60):
        follow_table(d, 0.01 * k)
        if d.step() == "TRACK":
            break
    assert d.act["motor_enable"] == 1, "the fall is seen: the motor takes over"
    t_fall, t_ref = 0.01 * k, d.core.status()["t_ref"]
    assert 0.06 < t_fall < 0.4 and abs(t_ref - t_fall) < 0.03, \
        f"fall seen at table time {t_fall:.2f} s, reference fast-forwarded to {t_ref:.3f} s"
    d.ir = 372  # blocked before the IR is armed (a damper beside the beam): ignored
    d.step(5)
    assert STATES[d.tel["fsm_state"]] == "TRACK"
    d.ir = 3475
    while d.core.status()["t_ref"] < 0.75:
        k += 1
        follow_table(d, 0.01 * k)
        assert d.step() == "TRACK"
    d.ir = 372
    assert d.step() == "CATCH" and d.act["gripper_cmd"] == 1.0
    k_catch = d.k
    d.rates = (0.0, 0.0, 0.0, 0.0)  # caught: the robot stops where it is
    k_done = d.until("DONE")
    assert (k_done - k_catch) * 0.01 == pytest.approx(0.2, abs=0.011)
    assert d.act["motor_enable"] == 0 and d.act["gripper_cmd"] == 1.0


def test_pre_actuation_closes_before_the_ir_edge(lib):
    """Option: close when the estimated time to the line drops below preact_lead_s."""
    d = start_pose_driver(lib, init_frames=2, op_delay_s=0.0, preact_enable=1,
                          preact_lead_s=0.133, ir_arm_s=0.5)
    d.until("WAIT_SWITCH")
    d.control("START", start_mode=0)
    d.until("DETECT_FALL")
    k = 0
    # move along the table at its own pace: the gripper rises toward the line at the end
    for k in range(150):
        follow_table(d, 0.01 * k)
        if d.step() == "CATCH":
            break
    st = d.core.status()
    assert STATES[d.tel["fsm_state"]] == "CATCH" and d.ir is None, "closed without the IR"
    assert st["ee_vy"] > 0 and 0.0 < (0.05 - st["ee_y"]) / st["ee_vy"] < 0.133 + 0.02


def _close_time(lib, aim):
    """Table time at which pre-actuation closes the gripper, following the table exactly."""
    d = start_pose_driver(lib, init_frames=2, op_delay_s=0.0, preact_enable=1,
                          preact_lead_s=0.133, ir_arm_s=0.5, preact_aim_m=aim,
                          preact_window_m=0.6)  # open early enough for both aims
    d.until("WAIT_SWITCH")
    d.control("START", start_mode=0)
    d.until("DETECT_FALL")
    for k in range(150):
        follow_table(d, 0.01 * k)
        if d.step() == "CATCH":
            return d.core.status()["t_ref"]
    raise AssertionError("never closed")


def test_pre_actuation_aims_below_the_line(lib):
    """preact_aim_m: the close comes when the table's time left to the point that far below the
    line drops under the lead, so the jaw meets the conductor there, not at the axis."""
    tb = _table()
    y = -(P["l1"] * np.cos(tb["theta1"]) + P["l2"] * np.cos(tb["theta1"] + tb["theta2"]))
    catch_y = tb["catch"][1]

    def t_below(aim):  # the table's last crossing of catch_y - aim on the way up
        i = np.flatnonzero(y <= catch_y - aim)[-1]
        return float(np.interp(catch_y - aim, y[i:i + 2], tb["t"][i:i + 2]))

    t0, t30 = _close_time(lib, 0.0), _close_time(lib, 0.03)
    for aim, t in ((0.0, t0), (0.03, t30)):
        # the first frame (10 ms) at which the time left is below the lead
        assert t_below(aim) - 0.133 - 0.001 <= t <= t_below(aim) - 0.133 + 0.011, (aim, t)
    assert t0 - t30 > 0.02  # 30 mm below the line is reached that much earlier on the table


def test_fault_no_catch_by_the_deadline(lib):
    d = start_pose_driver(lib, init_frames=2, op_delay_s=0.0, catch_deadline_s=0.8)
    d.until("WAIT_SWITCH")
    d.control("START", start_mode=0)
    k_rel = d.until("RELEASE")
    k_fault = d.until("FAULT")
    assert (k_fault - k_rel) * 0.01 == pytest.approx(0.8, abs=0.02)
    assert d.core.status()["fault_name"] == "no_catch" and d.act["motor_enable"] == 0


@pytest.mark.parametrize("gap", ["seq", "time"])
def test_watchdog_turns_the_motor_off(lib, gap):
    """Frames missing for wd_periods periods while running: FAULT watchdog, motor off."""
    d = start_pose_driver(lib, init_frames=2, op_delay_s=0.0, wd_periods=5)
    d.until("WAIT_SWITCH")
    d.control("START", start_mode=0)
    fall_into_track(d)
    assert d.act["motor_enable"] == 1
    d.step(seq_skip=4) if gap == "seq" else d.step(time_skip_us=40000)  # 4 missing: tolerated
    assert STATES[d.tel["fsm_state"]] == "TRACK" and d.act["motor_enable"] == 1
    d.step(seq_skip=6) if gap == "seq" else d.step(time_skip_us=60000)
    assert STATES[d.tel["fsm_state"]] == "FAULT" and d.act["motor_enable"] == 0
    assert d.act["motor_duty"] == 0.0 and d.core.status()["fault_name"] == "watchdog"
    d.step(10)
    assert d.act["motor_enable"] == 0, "the fault is latched"
    d.control("RESET", reset_flags=0)
    assert d.step() == "INIT" and d.core.status()["fault_name"] == "none"


def test_hal_idle_watchdog_sends_motor_off(lib):
    d = start_pose_driver(lib, init_frames=2, op_delay_s=0.0, wd_periods=5)
    assert d.core.idle(10_000_000) == [], "not running: nothing to stop"
    d.until("WAIT_SWITCH")
    d.control("START", start_mode=1)
    d.until("DETECT_FALL")
    assert d.core.idle(54_000) == []
    (kind, payload), = d.core.idle(56_000)
    act = decode(payload)
    assert kind == "actuators" and act["motor_enable"] == 0 and act["seq"] == d.k
    assert d.core.status()["fault_name"] == "watchdog"


def test_fault_estimator_divergence(lib):
    """The pot disagrees with the estimate by more than est_diverge_rad for N frames."""
    d = start_pose_driver(lib, init_frames=2, est_diverge_frames=10, est_diverge_rad=0.2,
                          est_r_pot=0.5)  # a pot the EKF trusts little: the jump persists
    d.until("WAIT_SWITCH")
    d.pot_override = 4000  # ~ +110 deg, a broken wiper
    states = [d.step() for _ in range(12)]
    assert "FAULT" in states and d.core.status()["fault_name"] == "estimator"
    assert states.index("FAULT") >= 9, "not on the first bad frame"


def test_fault_overcurrent(lib):
    d = start_pose_driver(lib, init_frames=2, op_delay_s=0.0, oc_frames=5, oc_limit_a=14.5)
    d.until("WAIT_SWITCH")
    d.control("START", start_mode=0)
    fall_into_track(d)
    d.current_adc = 4095  # +15 A, the monitor's ceiling
    states = [d.step() for _ in range(6)]
    assert states[:4] == ["TRACK"] * 4 and states[4] == "FAULT"
    assert d.core.status()["fault_name"] == "overcurrent" and d.act["motor_enable"] == 0


def test_stop_returns_to_wait_switch_and_position_mode(lib):
    d = Driver(core_of(lib, mode=1, pos_theta2_ref=0.2, init_frames=2))
    d.until("WAIT_SWITCH")
    d.control("START", start_mode=0)
    assert d.step() == "TRACK" and d.act["motor_enable"] == 1
    assert d.tel["ref_theta2"] == pytest.approx(0.2, abs=1e-4)
    d.control("STOP", stop_reason=3)
    assert d.step() == "WAIT_SWITCH" and d.act["motor_enable"] == 0


def test_lockstep_run_is_deterministic(lib):
    """Same frames in, same bytes out: the only clock is bench_time_us."""
    def run():
        core = core_of(lib, init_frames=2, op_delay_s=0.1)
        suite = SensorSuite(seed=11)
        th1, th2 = _table_pose(0.0)
        out = []
        from bench.sensors.synthetic import static
        for k in range(80):
            if k == 5:
                core.control(control_payload("START", start_mode=0))
            t = k * 0.01
            th1, th2 = _table_pose(max(0.0, t - 0.3))
            plant = {n: v[0] for n, v in static([t], th1, th2).items()}
            out += [p for _, p in core.step(sensor_payload(suite.sample(plant, t), k * 10000, k))]
        return out

    a, b = run(), run()
    assert a == b and len(a) == 160


# -- the POSIX program ---------------------------------------------------------------------------

class Program:
    def __init__(self, exe: Path, *args: str):
        self.proc = subprocess.Popen([str(exe), *args], stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True, env={**os.environ, **SAN_ENV})
        self.lines: list[str] = []
        ready = threading.Event()

        def reader():
            for line in self.proc.stderr:
                self.lines.append(line.rstrip("\n"))
                if "ready on" in line:
                    ready.set()
            ready.set()

        self._t = threading.Thread(target=reader, daemon=True)
        self._t.start()
        if not ready.wait(10) or self.proc.poll() is not None:
            self.proc.kill()
            pytest.fail(f"brachiator_fw did not start: {self.lines}", pytrace=False)

    def stop(self) -> dict:
        self.proc.terminate()
        rc = self.proc.wait(timeout=5)
        self._t.join(timeout=5)
        assert rc == 0, self.lines
        return json.loads(self.lines[-1])


def _exchange(port, dec, payload: bytes, n_replies: int, limit=5.0) -> list[bytes]:
    port.write(encode_packet(payload))
    got, end = [], time.monotonic() + limit
    while len(got) < n_replies and time.monotonic() < end:
        got += dec.feed(port.read(max(1, port.in_waiting)))
    return got


@pytest.mark.parametrize("which", ["plain", "asan"])
def test_posix_program_speaks_the_protocol(fw, fw_asan, which, tmp_path):
    exe = (fw if which == "plain" else fw_asan)["brachiator_fw"]
    cfg = tmp_path / "fw.conf"
    cfg.write_text("# position mode\nmode = 1\npos_theta2_ref = 0.1\ninit_frames = 2\n"
                   "imu1_acc_bias = 0.08, -0.05, 0.12\n")
    suite = SensorSuite(seed=5)
    from bench.sensors.synthetic import static
    with LinkedPty() as link:
        prog = Program(exe, "--port", link.a_path, "--config", str(cfg), "--set",
                       "pos_theta2_ref=0.2")
        with serial.Serial(link.b_path, timeout=0.05) as port:
            dec = PacketDecoder()
            (hello,) = _exchange(port, dec, control_payload(
                "HELLO", protocol_version=codec.PROTOCOL_VERSION, role=0), 1)
            assert decode(hello) == {"message": "HELLO", "protocol_version":
                                     codec.PROTOCOL_VERSION, "role": 1}
            states = []
            for k in range(20):
                if k == 5:
                    assert _exchange(port, dec, control_payload("START", start_mode=0), 0,
                                     limit=0.05) == []
                plant = {n: v[0] for n, v in static([k * 0.01]).items()}
                replies = _exchange(port, dec, sensor_payload(suite.sample(plant, k * 0.01),
                                                              k * 10000, 100 + k), 2)
                act, tel = (codec.decode(frames.unpack(r)) for r in replies)
                assert act[0] == "actuators" and tel[0] == "telemetry"
                assert act[1]["seq"] == tel[1]["seq"] == 100 + k
                states.append(STATES[tel[1]["fsm_state"]])
            assert states[0] == "INIT" and states[-1] == "TRACK"
            assert tel[1]["ref_theta2"] == pytest.approx(0.2, abs=1e-4), "--set after --config"
        stats = prog.stop()
    assert stats["sensor_frames"] == 20 and stats["control_frames"] == 2
    assert stats["bad_frames"] == 0 and stats["state"] == "TRACK"


def test_posix_program_arguments(fw, tmp_path):
    exe = str(fw["brachiator_fw"])
    res = subprocess.run([exe, "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "--config FILE" in res.stdout
    res = subprocess.run([exe, "--print-config", "--set", "m1=5"], capture_output=True, text=True)
    assert res.returncode == 0
    printed = dict(ln.split("  #")[0].split(" = ") for ln in res.stdout.splitlines())
    assert set(printed) == set(config_fields(load_library(fw["libbrachiator.so"])))
    assert float(printed["m1"]) == 5.0
    bad = tmp_path / "bad.conf"
    bad.write_text("m1 = 4\nnot_a_field = 3\n")
    cases = [(["--set", "m1=abc"], "not a finite number"), (["--set", "zz=1"], "unknown"),
             (["--set", "mode=0.5"], "integer"), (["--config", str(bad)], "bad.conf:2"),
             (["--set", "imu1_acc_bias=1,2"], "3 value"), (["--set", "lc1=5"], "lc1"),
             ([], "--port"), (["--port", str(tmp_path / "nope")], "cannot open"),
             (["--bogus"], "unknown argument")]
    for args, msg in cases:
        res = subprocess.run([exe, *args], capture_output=True, text=True)
        assert res.returncode == 2 and msg in res.stderr, (args, res.stderr)


def test_docs_list_every_configuration_field(lib):
    """docs/firmware.md's configuration table names every bra_config_t field with its default."""
    text = (REPO / "docs" / "firmware.md").read_text()
    core = core_of(lib)
    for name, fld in config_fields(lib).items():
        rows = [ln for ln in text.splitlines() if ln.startswith(f"| `{name}` |")]
        assert rows, f"docs/firmware.md does not list {name}"
        if fld["count"] == 1:
            documented = float(rows[0].split("|")[2])
            assert documented == pytest.approx(core.config[name], rel=1e-5), name
