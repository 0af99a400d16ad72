"""CAN transport (python-can): each protocol message is one CAN frame on the bus.

Any python-can interface by name (``interface="virtual" | "socketcan" | "slcan" | "pcan" …`` with
its ``channel``); the receiver regroups frames into whole protocol frames with
``protocols.frames.FrameAssembler``. ``bus_options`` go to ``can.Bus`` unchanged (for slcan:
``sleep_after_open``, ``rtscts``; see docs/transports.md).
"""

from __future__ import annotations

import threading
import time
from typing import Optional

import can

from bench.transports.base import (Frame, Msg, Transport, TransportIOError, TransportOpenError,
                                   close_within)
from bench.transports.options import CanOptions, resolve
from protocols.frames import FrameAssembler

SEND_TIMEOUT_S = 5.0  # a bus that takes no frame for this long is broken: an error, not a hang


class CanTransport(Transport):
    name = "can"
    ordered = False   # a controller may put its queued frames on the bus by id priority

    def __init__(self, role: str, options: Optional[CanOptions] = None, **keywords) -> None:
        super().__init__(role)
        self.options = opts = resolve(CanOptions, options, keywords)
        interface, channel = opts.interface, opts.channel
        try:
            self._bus = can.Bus(interface=interface, channel=channel, **opts.bus_kwargs())
        except (can.CanError, OSError, ValueError, TypeError, ImportError) as exc:
            raise TransportOpenError(f"can: cannot open {interface} channel {channel!r}: "
                                     f"{exc}") from None
        self.interface, self.channel = interface, channel
        self._assembler = FrameAssembler()
        self._read_lock = threading.Lock()

    def _send_frame(self, kind: str, msgs: list[Msg]) -> None:
        for can_id, data in msgs:
            message = can.Message(arbitration_id=can_id, data=data,
                                  is_extended_id=can_id > 0x7FF)
            try:
                self._bus.send(message, timeout=SEND_TIMEOUT_S)
            except can.CanError as exc:
                raise TransportIOError(f"can: send on {self.interface} {self.channel!r} failed: "
                                     f"{exc}") from None
            self._count("bytes_sent", len(data))
        self._count("can_frames_sent", len(msgs))

    def _recv_frame(self, timeout: Optional[float]) -> Optional[Frame]:
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._read_lock:
            while True:
                wait = None if deadline is None else max(0.0, deadline - time.monotonic())
                try:
                    message = self._bus.recv(wait)
                except can.CanError as exc:
                    raise TransportIOError(f"can: receive on {self.interface} {self.channel!r} "
                                         f"failed: {exc}") from None
                if message is None:
                    return None
                if message.is_error_frame or message.is_remote_frame:
                    continue
                self._count("can_frames_received")
                self._count("bytes_received", len(message.data))
                try:
                    done = self._assembler.push((message.arbitration_id, bytes(message.data)))
                except Exception:  # a frame the protocol does not know: count it, keep going
                    self._count("frames_rejected")
                    continue
                if done is not None:  # arrived with its closing message, just now
                    return Frame(done[0], list(done[1]), time.monotonic())

    def _close(self) -> None:
        def shutdown() -> None:
            try:
                self._bus.shutdown()
            except (can.CanError, OSError):
                pass
        close_within(shutdown)   # slcan's shutdown writes to the adapter, which may not read

    def _extra_stats(self) -> dict:
        return {"interface": self.interface, "channel": self.channel,
                "assembler_errors": dict(self._assembler.errors)}
