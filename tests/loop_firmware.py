"""A small Python firmware for the loop's own tests: it speaks the protocol over any transport and
can misbehave on purpose (silent, wrong seq, duplicates, wrong version, dies, babbles)."""

from __future__ import annotations

import threading

from protocols import codec


class PyFirmware(threading.Thread):
    def __init__(self, transport, behaviour: str = "good", after: int = 0, duty: float = 0.0,
                 version: int | None = None, delay: float = 0.0):
        super().__init__(daemon=True)
        self.t, self.behaviour, self.after, self.duty = transport, behaviour, after, duty
        self.version = codec.PROTOCOL_VERSION if version is None else version
        self.stopped = threading.Event()
        self.delay = delay   # s before each answer (a slow firmware)
        self.frames = 0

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
                    if b == "babble":
                        for _ in range(100):
                            self._send("control", {"message": "RESET", "reset_flags": 0})
                        continue
                if self.delay:
                    import time
                    time.sleep(self.delay)
                act = {"motor_duty": self.duty, "drive_cmd": 0.0, "gripper_cmd": 1.0,
                       "motor_enable": 1, "seq": seq}
                self._send("actuators", act)
                if self.behaviour == "duplicate" and self.frames > self.after:
                    self._send("actuators", act)
                tel = {n: 0.0 for n in codec.signals("telemetry")}
                tel.update(seq=seq, fsm_state=5, ctrl_duty=self.duty)
                self._send("telemetry", tel)
        finally:
            self.t.close()
