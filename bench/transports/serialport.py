"""Serial transport (pyserial): COBS + CRC-16 packets, one frame per packet.

Works on anything pyserial opens: /dev/ttyUSB0 with a real board, one end of a pty pair in tests
(bench.transports.pty), or a pyserial URL such as ``socket://127.0.0.1:5000``. The byte-fault
hooks see the packets as they go onto and come off the line (delimiters and CRC included).
"""

from __future__ import annotations

import collections
import os
import select
import threading
import time
from typing import Optional

import serial

from bench.transports.base import (Frame, Msg, PayloadTransport, TransportIOError,
                                   TransportOpenError)
from bench.transports.options import DEFAULT_BAUD, SerialOptions, resolve
from protocols import frames
from protocols.serial_framing import PacketDecoder, encode_packet

__all__ = ["DEFAULT_BAUD", "SerialTransport"]

_POLL_S = 0.01  # pyserial read timeout: bounds how long recv() overruns a short timeout
_CHUNK = 65536  # bytes one read may take


class _DescriptorPort:
    """What SerialTransport asks of a pyserial port, over a non-blocking descriptor it does not
    own: a write of what the descriptor did not take at once waits until it does, or until
    close() (so a close frees a writer stuck on a stopped reader, as pyserial's close does)."""

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self.is_open = True

    def fileno(self) -> int:
        return self._fd

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            if not self.is_open:
                raise serial.SerialException("the port was closed during a write")
            select.select([], [self._fd], [], _POLL_S)
            try:
                view = view[os.write(self._fd, view):]
            except BlockingIOError:
                pass

    def close(self) -> None:
        self.is_open = False   # the descriptor is its owner's to close


class SerialTransport(PayloadTransport):
    name = "serial"

    def __init__(self, role: str, options: Optional[SerialOptions] = None, **keywords) -> None:
        super().__init__(role)
        self.options = opts = resolve(SerialOptions, options, keywords)
        if not opts.port:
            raise TransportOpenError("serial: a port is required (e.g. port=/dev/ttyUSB0)")
        try:
            self._port = serial.serial_for_url(opts.port, baudrate=opts.baud, rtscts=opts.rtscts,
                                               timeout=_POLL_S, write_timeout=None)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise TransportOpenError(f"serial: cannot open {opts.port!r}: {exc}") from None
        self._attach(opts.port, opts.baud)

    @classmethod
    def on_descriptor(cls, role: str, fd: int, name: str) -> "SerialTransport":
        """The transport over a descriptor the caller owns and closes after it (a pty's master:
        bench.transports.pty.DirectPty), without pyserial; `name` is what errors call it."""
        self = cls.__new__(cls)
        PayloadTransport.__init__(self, role)
        self.options = SerialOptions(port=name)
        self._port = _DescriptorPort(fd)
        self._attach(name, None)   # a pty has no line rate
        return self

    def _attach(self, name: str, baud: Optional[int]) -> None:
        self.port_name = name
        self.baud = baud
        self._decoder = PacketDecoder()
        self._pending: collections.deque[Frame] = collections.deque()
        self._write_lock = threading.Lock()
        self._read_lock = threading.Lock()
        try:
            self._fd = self._port.fileno()
        except (AttributeError, OSError, ValueError, serial.SerialException):
            self._fd = None   # a pyserial URL without a file descriptor

    def _send_packed(self, kind: str, payload: bytes) -> None:
        packet = self._wire_out(encode_packet(payload))
        with self._write_lock:
            try:
                self._write(packet)
            except (serial.SerialException, OSError) as exc:
                raise TransportIOError(f"serial: write to {self.port_name} failed: {exc}") \
                    from None

    def _write(self, packet: bytes) -> None:
        """One os.write where the port takes the packet whole (a frame is far below a pty's
        or a UART driver's buffer); pyserial's write, which waits on a full port (and is freed
        by its close), for whatever is left."""
        if self._fd is not None and self._port.is_open:
            try:
                n = os.write(self._fd, packet)
            except BlockingIOError:
                n = 0
            if n == len(packet):
                return
            packet = packet[n:]
        self._port.write(packet)

    def _read_now(self, wait: float) -> bytes:
        """Whatever the port holds, after waiting at most `wait` s for its first byte: one
        select and one read of all of it (pyserial's read of an empty port takes one byte, then
        asks how many follow). pyserial's own read for a port without a descriptor."""
        if self._fd is None:
            data = self._port.read(max(1, self._port.in_waiting))
            if data and self._port.in_waiting:
                data += self._port.read(self._port.in_waiting)
            return data
        if not self._port.is_open:
            raise serial.SerialException("the port is closed")
        ready, _, _ = select.select([self._fd], [], [], wait)
        if not ready:
            return b""
        try:
            data = os.read(self._fd, _CHUNK)
        except BlockingIOError:
            return b""
        if not data:   # ready, yet nothing: as pyserial says, a device that went away
            raise serial.SerialException("device reports readiness to read but returned no data")
        return data

    def _recv_frame(self, timeout: Optional[float]) -> Optional[Frame]:
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._read_lock:
            while True:
                if self._pending:
                    return self._pending.popleft()
                try:
                    # at most _POLL_S a wait, so a close is seen; no longer than the deadline,
                    # so recv(1 ms) takes 1 ms (the real-time loop relies on it)
                    wait = _POLL_S if deadline is None else \
                        min(_POLL_S, max(0.0, deadline - time.monotonic()))
                    data = self._read_now(wait)
                except (serial.SerialException, OSError) as exc:
                    raise TransportIOError(f"serial: read from {self.port_name} failed: "
                                           f"{exc}") from None
                if data:
                    t_recv = time.monotonic()
                    for payload in self._decoder.feed(self._wire_in(data)):
                        frame = self._unpack(payload, t_recv)
                        if frame is not None:
                            self._pending.append(frame)
                    continue
                if deadline is not None and time.monotonic() >= deadline:
                    return None

    def _close(self) -> None:
        try:
            self._port.close()
        except (serial.SerialException, OSError):
            pass

    def _extra_stats(self) -> dict:
        return {"port": self.port_name, "baud": self.baud,
                "decoder_errors": dict(self._decoder.errors)}
