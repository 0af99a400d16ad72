"""A small Python firmware for the loop's own tests: it speaks the protocol over any transport and
can misbehave on purpose (silent, wrong seq, duplicates, RESETs, telemetry for frames never sent,
wrong version, dies, babbles, slow). It answers the
bench's HEARTBEATs as the reference firmware does, unless `beats` is False."""

from __future__ import annotations

import threading
import time

from protocols import codec


class PyFirmware(threading.Thread):
    def __init__(self, transport, behaviour: str = "good", after: int = 0, duty: float = 0.0,
                 version: int | None = None, delay: float = 0.0, tel_delay: float = 0.0,
                 beats: bool = True):
        super().__init__(daemon=True)
        self.t, self.behaviour, self.after, self.duty = transport, behaviour, after, duty
        self.version = codec.PROTOCOL_VERSION if version is None else version
        self.stopped = threading.Event()
        self.delay = delay   # s before each answer (a slow firmware)
        self.tel_delay = tel_delay   # s between an answer and its telemetry
        self.frames = 0
        self.beats = beats
        self.controls: list[str] = []   # the control messages the bench sent, in order

    def _send(self, kind, values):
        self.t.send(kind, codec.encode(kind, values))

    def run(self):
        try:
            while not self.stopped.is_set():
                f = self.t.recv(0.05)
                if f is None:
                    continue
                kind, v = codec.decode(f.msgs)
                if kind == "control":
                    self.controls.append(v["message"])
                    if v["message"] == "HEARTBEAT" and self.beats:
                        self._send("control", {"message": "HEARTBEAT", "hb_counter": self.frames,
                                               "role": 1})
                    if v["message"] == "HELLO" and self.behaviour != "silent":
                        self._send("control", {"message": "HELLO", "protocol_version": self.version,
                                               "role": 1})
                    if v["message"] == "STOP":
                        return
                    continue
                if kind != "sensors":
                    continue
                self.frames += 1
                seq = v["seq"]
                if self.frames > self.after:
                    b = self.behaviour
                    if b == "dies":
                        return
                    if b == "mute":
                        continue
                    if b == "wrong_seq":
                        seq += 5
                    if b == "babble":   # HEARTBEATs are legal; a hundred instead of an answer are not
                        for i in range(100):
                            self._send("control", {"message": "HEARTBEAT", "hb_counter": i,
                                                   "role": 1})
                        continue
                if self.delay:
                    time.sleep(self.delay)
                act = {"motor_duty": self.duty, "drive_cmd": 0.0, "gripper_cmd": 1.0,
                       "motor_enable": 1, "seq": seq}
                self._send("actuators", act)
                late = self.frames > self.after
                if self.behaviour == "duplicate" and late:
                    self._send("actuators", act)
                if self.behaviour == "watchdog" and late:   # as bra_fw_idle's motor-off frame
                    self._send("actuators", {**act, "motor_enable": 0})
                if self.behaviour == "reset" and late:
                    self._send("control", {"message": "RESET", "reset_flags": 0})
                tel = {n: 0.0 for n in codec.signals("telemetry")}
                tel.update(seq=seq, fsm_state=5, ctrl_duty=self.duty)
                if self.tel_delay:
                    time.sleep(self.tel_delay)
                self._send("telemetry", tel)
                if self.behaviour == "unsent_telemetry" and late:
                    self._send("telemetry", {**tel, "seq": 4_000_000_000, "fsm_state": 7})
                if self.behaviour == "duplicate_telemetry" and late:
                    self._send("telemetry", tel)
        finally:
            self.t.close()
