"""Serial transport (pyserial): COBS + CRC-16 packets, one frame per packet.

Works on anything pyserial opens: /dev/ttyUSB0 with a real board, one end of a pty pair in tests
(bench.transports.pty), or a pyserial URL such as ``socket://127.0.0.1:5000``.
"""

from __future__ import annotations

import collections
import threading
import time
from typing import Optional

import serial

from bench.transports.base import Frame, Msg, PayloadTransport, TransportError
from protocols import frames
from protocols.serial_framing import PacketDecoder, encode_packet

DEFAULT_BAUD = 1_000_000  # the protocol's byte budget is sized so 1 kHz frames fit 1 Mbaud
_POLL_S = 0.01  # pyserial read timeout: bounds how long recv() overruns a short timeout


class SerialTransport(PayloadTransport):
    name = "serial"

    def __init__(self, role: str, port: Optional[str] = None, baud: int = DEFAULT_BAUD, rtscts: bool = False,
                 **unknown) -> None:
        super().__init__(role)
        if unknown:
            raise TransportError(f"serial: unknown option(s) {', '.join(sorted(unknown))}; "
                                 "options are: port, baud, rtscts")
        if not port:
            raise TransportError("serial: a port is required (e.g. port=/dev/ttyUSB0)")
        try:
            baud = int(baud)
        except (TypeError, ValueError):
            raise TransportError(f"serial: baud must be an integer, got {baud!r}") from None
        try:
            self._port = serial.serial_for_url(port, baudrate=baud, rtscts=rtscts,
                                               timeout=_POLL_S, write_timeout=None)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise TransportError(f"serial: cannot open {port!r}: {exc}") from None
        self.port_name = port
        self.baud = baud
        self._decoder = PacketDecoder()
        self._pending: collections.deque[Frame] = collections.deque()
        self._write_lock = threading.Lock()
        self._read_lock = threading.Lock()

    def _send_frame(self, kind: str, msgs: list[Msg]) -> None:
        packet = encode_packet(frames.pack(msgs))
        if self.tx_filter:
            packet = self.tx_filter(packet)
        with self._write_lock:
            try:
                self._port.write(packet)
            except (serial.SerialException, OSError) as exc:
                raise TransportError(f"serial: write to {self.port_name} failed: {exc}") from None
        self._count("bytes_sent", len(packet))

    def _recv_frame(self, timeout: Optional[float]) -> Optional[Frame]:
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._read_lock:
            while True:
                if self._pending:
                    return self._pending.popleft()
                try:
                    data = self._port.read(max(1, self._port.in_waiting))
                    if data and self._port.in_waiting:
                        data += self._port.read(self._port.in_waiting)
                except (serial.SerialException, OSError) as exc:
                    raise TransportError(f"serial: read from {self.port_name} failed: {exc}") \
                        from None
                if data:
                    self._count("bytes_received", len(data))
                    if self.rx_filter:
                        data = self.rx_filter(data)
                    for payload in self._decoder.feed(data):
                        frame = self._unpack(payload)  # stream already filtered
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
