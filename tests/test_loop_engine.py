"""The lockstep loop's mechanics against a Python firmware on the in-process transport."""

import numpy as np
import pytest

from bench.loop.engine import Loop, LoopConfig
from bench.loop.links import TransportLink
from bench.loop.plant_side import PlantSide
from bench.sensors.suite import SensorSuite
from bench.transports.inproc import inproc_pair
from tests.loop_firmware import PyFirmware


def run_loop(make_plant, behaviour="good", after=0, duration=0.5, seed=0, duty=0.0, version=None,
             realtime=False, delay=0.0, listeners=(), **cfg):
    plant = make_plant(parameters={"theta1_0": 0.3})
    bench_end, fw_end = inproc_pair()
    fw = PyFirmware(fw_end, behaviour, after, duty, version, delay)
    fw.start()
    side = PlantSide(plant, SensorSuite(seed=seed), 0.01)
    config = LoopConfig(duration=duration, realtime=realtime, answer_timeout=cfg.pop("answer_timeout", 0.2),
                        handshake_timeout=cfg.pop("handshake_timeout", 0.5), **cfg)
    with TransportLink("inproc", bench_end) as link:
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
    r = run_loop(make_plant, behaviour, after)
    assert r.lost and match in r.reason, r.reason
    assert r.frames == (0 if behaviour == "silent" else after)


def test_wrong_protocol_version(make_plant):
    r = run_loop(make_plant, version=99)
    assert r.lost and "protocol version 99" in r.reason


def test_duplicates_are_counted_not_fatal(make_plant):
    r = run_loop(make_plant, "duplicate", 40)
    assert not r.lost
    assert r.answers.duplicated == 10


def test_realtime_paces_and_counts(make_plant):
    r = run_loop(make_plant, duration=0.3, realtime=True)
    assert not r.lost and r.answers.answered == 30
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
    """A firmware answering 13 ms late (1.3 frames) is slow, not lost: its answers are held."""
    r = run_loop(make_plant, duty=0.3, duration=0.5, realtime=True, delay=0.013, lost_after=3)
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
