"""The lockstep loop's mechanics against a Python firmware on the in-process transport."""

import numpy as np
import pytest

from bench.loop.engine import Loop, LoopConfig
from bench.loop.links import TransportLink
from bench.loop.plant_side import PlantSide
from bench.sensors.suite import SensorSuite
from bench.transports.inproc import inproc_pair
from tests.loop_firmware import PyFirmware


class WatchedLink(TransportLink):
    """A link that knows whether its firmware (a thread here) is alive, as the bench knows of a
    process it started: lockstep then waits for a slow firmware instead of timing out."""
    def __init__(self, transport, fw):
        super().__init__("watched", transport)
        self.knows_liveness = True
        self.fw = fw

    def dead(self):
        return None if self.fw.is_alive() else "the firmware thread ended"


def run_loop(make_plant, behaviour="good", after=0, duration=0.5, seed=0, duty=0.0, version=None,
             realtime=False, delay=0.0, listeners=(), watched=False, tel_delay=0.0, beats=True,
             firmware=None, ordered=True, **cfg):
    """firmware: a list that gets the PyFirmware; ordered: the transport's claim (CAN's is False)."""
    plant = make_plant(parameters={"theta1_0": 0.3})
    bench_end, fw_end = inproc_pair()
    bench_end.ordered = ordered
    fw = PyFirmware(fw_end, behaviour, after, duty, version, delay, tel_delay, beats)
    if firmware is not None:
        firmware.append(fw)
    fw.start()
    side = PlantSide(plant, SensorSuite(seed=seed), 0.01)
    config = LoopConfig(duration=duration, realtime=realtime, answer_timeout=cfg.pop("answer_timeout", 0.2),
                        handshake_timeout=cfg.pop("handshake_timeout", 5.0), **cfg)
    link = WatchedLink(bench_end, fw) if watched else TransportLink("inproc", bench_end)
    with link:
        result = Loop(side, link, config, listeners=list(listeners)).run()
    fw.stopped.set()
    fw.join(2)
    return result


def test_good_firmware_runs_to_the_end(make_plant):
    r = run_loop(make_plant, duty=0.2)
    assert not r.lost and r.frames == 50
    a = r.answers.to_json()
    assert a["answered"] == 50 and a["missing"] == a["late"] == a["duplicated"] == 0
    t, duty = r.record.channel("actuators.motor_duty")
    assert len(t) == 50 and np.all(duty == pytest.approx(0.2, abs=1e-4))
    t, cur = r.record.channel("plant.motor_current")
    assert cur[-1] > 0.1  # the answers reached the plant: the motor draws current
    t, tel = r.record.channel("telemetry.fsm_state")
    assert len(t) == 50
    kinds = [d for _, d, _ in r.record.frames()]
    assert kinds.count("to_firmware") == 50 + 3  # HELLO, START, 50 frames, STOP


def test_the_drain_ends_at_the_answer_to_its_heartbeat_which_is_not_recorded(make_plant):
    """After the last telemetry the bench sends one HEARTBEAT on an ordered link and drains up
    to its answer; neither is in the record: a firmware that ignores HEARTBEATs, or a link that
    is not ordered (no HEARTBEAT sent), gives the same record."""
    seen = []
    a = run_loop(make_plant, firmware=seen)
    b = run_loop(make_plant, firmware=seen, beats=False)
    c = run_loop(make_plant, firmware=seen, ordered=False)
    assert not (a.lost or b.lost or c.lost), (a.reason, b.reason, c.reason)
    # (the test stops each firmware thread once the run is over: it may not read the STOP)
    heard = [[c for c in fw.controls if c != "STOP"] for fw in seen]
    assert heard[0] == heard[1] == ["HELLO", "START", "HEARTBEAT"]
    assert heard[2] == ["HELLO", "START"]
    assert a.record.digest() == b.record.digest() == c.record.digest()
    got = [d for _, d, _ in a.record.frames()]
    assert got.count("from_firmware") == 1 + 2 * 50 and got.count("to_firmware") == 3 + 50


def test_same_seed_same_record_different_seed_differs(make_plant):
    a = run_loop(make_plant, seed=3).record.digest()
    b = run_loop(make_plant, seed=3).record.digest()
    c = run_loop(make_plant, seed=4).record.digest()
    assert a == b and a != c


@pytest.mark.parametrize("behaviour,after,match", [
    ("silent", 0, "firmware silent"),
    ("mute", 10, "no answer to frame 10"),
    ("dies", 7, "no answer to frame 7"),
    ("wrong_seq", 5, "wrong seq"),
    ("babble", 3, "babbling"),
])
def test_misbehaving_firmware_ends_the_run_with_a_reason(make_plant, behaviour, after, match):
    # the handshake's limit is short only where the firmware stays silent (a loaded machine may
    # keep a firmware thread from its HELLO for longer than that)
    r = run_loop(make_plant, behaviour, after, **({"handshake_timeout": 0.5}
                                                  if behaviour == "silent" else {}))
    assert r.lost and match in r.reason, r.reason
    assert r.frames == (0 if behaviour == "silent" else after)


def test_wrong_protocol_version(make_plant):
    r = run_loop(make_plant, version=99)
    assert r.lost and "protocol version 99" in r.reason


@pytest.mark.parametrize("behaviour,match", [
    ("duplicate", "a second answer to frame 40"),
    ("duplicate_telemetry", "a second telemetry frame for frame 40"),
    ("reset", "an unexpected RESET from the firmware mid-run"),
    ("unsent_telemetry", "telemetry for frame 4000000000, which the bench never sent"),
])
def test_protocol_abuse_fails_the_run_naming_it(make_plant, behaviour, match):
    r = run_loop(make_plant, behaviour, 40)
    assert r.lost and "abuses the protocol" in r.reason and match in r.reason, r.reason
    assert r.frames in (40, 41)   # the answer to frame 40 may come before or after its abuse
    t, _ = r.record.channel("telemetry.fsm_state")
    assert len(t) <= 41 and (len(t) == 0 or t.max() < 0.5)   # nothing of frame 4e9 stored


@pytest.mark.parametrize("behaviour,key,counter", [
    ("duplicate", "allow_duplicates", "duplicated"),
    ("unsent_telemetry", "allow_unsent_seq", None),
    ("reset", "allow_unexpected_control", None),
])
def test_a_scenario_may_tolerate_one_kind_of_abuse(make_plant, behaviour, key, counter):
    r = run_loop(make_plant, behaviour, 40, **{key: True})
    assert not r.lost, r.reason
    assert r.answers.answered == 50
    if counter:
        assert getattr(r.answers, counter) == 10
    t, state = r.record.channel("telemetry.fsm_state")
    assert len(t) == 50 and t.max() < 0.5 and np.all(state == 5)   # the bogus frames are not data


def test_a_watchdog_motor_off_is_a_command_in_real_time_and_abuse_in_lockstep(make_plant):
    """The firmware's wall-clock watchdog repeats the last answer with the motor off (real time
    only): real time applies it as the newest command; in lockstep no watchdog may act."""
    rt = run_loop(make_plant, "watchdog", 10, duration=0.3, realtime=True, lost_after=30)
    assert not rt.lost, rt.reason
    assert rt.answers.duplicated > 0
    ls = run_loop(make_plant, "watchdog", 10, duration=0.3)
    assert ls.lost and "a second answer to frame 10" in ls.reason, ls.reason


def test_lockstep_waits_for_a_slow_firmware_it_knows_is_alive(make_plant):
    """0.3 s per answer, beyond the 0.2 s answer timeout: a firmware whose liveness the bench
    knows is slow, not lost, and the record is the one a fast firmware gives."""
    slow = run_loop(make_plant, "good", duration=0.05, delay=0.3, watched=True, seed=3)
    assert not slow.lost, slow.reason
    fast = run_loop(make_plant, "good", duration=0.05, watched=True, seed=3)
    assert slow.record.digest() == fast.record.digest()
    unwatched = run_loop(make_plant, "good", duration=0.05, delay=0.3)
    assert unwatched.lost and "cannot tell whether" in unwatched.reason, unwatched.reason


def test_lockstep_keeps_the_last_telemetry_of_a_slow_firmware(make_plant):
    """Telemetry 0.15 s after each answer (a loaded machine): the last frame's is still kept."""
    r = run_loop(make_plant, "good", duration=0.05, watched=True, tel_delay=0.15)
    assert not r.lost, r.reason
    t, _ = r.record.channel("telemetry.fsm_state")
    assert len(t) == 5


def test_a_stalled_firmware_ends_the_run_at_the_stall_limit(make_plant):
    r = run_loop(make_plant, "good", duration=0.1, delay=1.0, watched=True, stall_limit=0.3)
    assert r.lost and "firmware stalled" in r.reason and "loop.stall_limit" in r.reason, r.reason
    assert r.frames == 0


def test_a_dead_firmware_is_lost_at_once_without_a_timeout(make_plant):
    r = run_loop(make_plant, "dies", 7, duration=0.5, watched=True, stall_limit=10)
    assert r.lost and "the firmware thread ended" in r.reason and r.frames == 7, r.reason


def test_realtime_paces_and_counts(make_plant):
    r = run_loop(make_plant, duration=0.3, realtime=True)
    assert not r.lost, r.reason
    a = r.answers
    assert a.answered + a.missing == 30   # every frame answered in its period, or not
    assert a.answered + a.late <= 30 and a.duplicated == a.out_of_order == 0
    lat = np.asarray(r.record.timing["tick_lateness_s"])
    assert len(lat) == 30 and np.all(lat >= 0)
    assert r.wall_s >= 0.29   # it did not run faster than the clock


def test_realtime_mute_firmware_is_lost_after_a_few_frames(make_plant):
    r = run_loop(make_plant, "mute", 10, duration=1.0, realtime=True, lost_after=3)
    assert r.lost and "no answer for 3 frames" in r.reason
    assert r.frames == 13


class FailingListener:
    name = "recorder"

    def __init__(self, fail_at):
        self.rows, self.fail_at, self.frames, self.events = 0, fail_at, 0, []

    def row(self, group, t, row):
        if group == "plant":
            self.rows += 1
            if self.rows == self.fail_at:
                raise OSError(28, "No space left on device")

    def frame(self, t, direction, kind, payload):
        self.frames += 1

    def event(self, t, kind, info):
        self.events.append(kind)


def test_a_failing_listener_ends_the_run_cleanly(make_plant):
    plant = make_plant(parameters={"theta1_0": 0.3})
    bench_end, fw_end = inproc_pair()
    fw = PyFirmware(fw_end)
    fw.start()
    lst = FailingListener(fail_at=20)
    with TransportLink("inproc", bench_end) as link:
        r = Loop(PlantSide(plant, SensorSuite(seed=0), 0.01), link, LoopConfig(duration=1.0),
                 listeners=[lst]).run()
    fw.stopped.set()
    assert r.lost and "recorder failed" in r.reason and "No space left" in r.reason
    assert r.frames == 20  # stopped at the frame after the failure, the record up to it kept
    assert len(r.record.channel("plant.theta1")[0]) == 20
    assert lst.frames > 0


def test_realtime_late_answers_still_drive_the_plant(make_plant):
    """A firmware answering 13 ms late (1.3 frames) is slow, not lost: its answers are held.
    lost_after = 10 frames (100 ms): wide enough for a loaded runner's scheduling stalls, and a
    loop that did not count a late answer as heard would still be lost at the 10th frame."""
    r = run_loop(make_plant, duty=0.3, duration=0.5, realtime=True, delay=0.013, lost_after=10)
    assert not r.lost, r.reason
    assert r.answers.late > 20
    t, duty = r.record.channel("actuators.motor_duty")
    assert duty.max() == pytest.approx(0.3, abs=1e-3)
    _, cur = r.record.channel("plant.motor_current")
    assert abs(cur).max() > 0.1


def test_a_listener_failing_in_the_last_frame_fails_the_run(make_plant):
    class FailsLate:
        name = "recorder"

        def __init__(self):
            self.rows = 0

        def row(self, group, t, row):
            if group == "actuators":
                self.rows += 1
                if self.rows == 50:   # the last frame's answer
                    raise OSError(28, "No space left on device")

    r = run_loop(make_plant, duration=0.5, listeners=[FailsLate()])
    assert r.lost and "recorder failed" in r.reason


def test_realtime_records_how_late_the_bench_ran(make_plant):
    r = run_loop(make_plant, duration=0.3, realtime=True)
    assert 0 <= r.record.scalar("run.max_tick_lateness_s") < 0.5
