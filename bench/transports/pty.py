"""A linked pair of pseudo-terminals: what one side writes, the other side reads.

Two ``openpty()`` pairs and a relay thread per direction between their masters. The slave paths
(``a_path``, ``b_path``) behave like the two ends of a null-modem cable, so two processes can each
open one with pyserial. The slaves stay open here too, so either process may close and re-open its
end without the other end seeing an error.

``mode="slcan"`` makes the relay act as two slcan (Lawicel) CAN adapters on one bus: each side's
frame lines (``t…``, ``T…``, ``r…``, ``R…``, ``d…``, ``b…``) become the other side's received frames,
while adapter commands (``O`` open, ``C`` close, ``S6`` bitrate, ``L`` listen-only, ``V`` version …)
are answered like an adapter would and not forwarded. As on a real bus, frames reach a side only
while its channel is open (python-can's slcan sends ``O`` when the bus is created, ``C`` on shutdown).
"""

from __future__ import annotations

import errno
import os
import select
import threading
import tty

_FRAME_LINES = b"tTrRdDbBx"
_CHUNK = 65536


class LinkedPty:
    def __init__(self, mode: str = "raw") -> None:
        if mode not in ("raw", "slcan"):
            raise ValueError(f"LinkedPty mode must be 'raw' or 'slcan', got {mode!r}")
        self.mode = mode
        self._fds: list[int] = []
        self._masters: list[int] = []
        self._slaves: list[int] = []
        paths = []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave)  # no echo, no CR/LF translation before a client configures it
            os.set_blocking(master, False)
            self._masters.append(master)
            self._slaves.append(slave)
            self._fds += [master, slave]
            paths.append(os.ttyname(slave))
        self.a_path, self.b_path = paths
        self._stop_r, self._stop_w = os.pipe()
        self._open = [mode == "raw", mode == "raw"]  # slcan: channel state per side
        self._partial = [bytearray(), bytearray()]
        self._threads = [threading.Thread(target=self._relay, args=(src,), daemon=True,
                                          name=f"pty-relay-{'ab'[src]}") for src in (0, 1)]
        for th in self._threads:
            th.start()

    def __enter__(self) -> "LinkedPty":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._stop_w < 0:
            return
        os.write(self._stop_w, b"x")
        for th in self._threads:
            th.join(timeout=2)
        for fd in self._fds + [self._stop_r, self._stop_w]:
            try:
                os.close(fd)
            except OSError:
                pass
        self._stop_w = -1

    # -- relay ----------------------------------------------------------------------------------
    def _relay(self, src: int) -> None:
        src_fd, dst_fd = self._masters[src], self._masters[1 - src]
        while True:
            ready, _, _ = select.select([src_fd, self._stop_r], [], [])
            if self._stop_r in ready:
                return
            try:
                data = os.read(src_fd, _CHUNK)
            except BlockingIOError:
                continue
            except OSError as exc:  # EIO: no slave open (cannot happen while we hold them)
                if exc.errno == errno.EIO:
                    continue
                return
            if self.mode == "raw":
                out, reply = data, b""
            else:
                out, reply = self._slcan(src, data)
            if reply and not self._write_all(src_fd, reply):
                return
            if out and not self._write_all(dst_fd, out):
                return

    def _slcan(self, src: int, data: bytes) -> tuple[bytes, bytes]:
        buf = self._partial[src]
        buf += data
        out, reply = bytearray(), bytearray()
        while True:
            end = buf.find(b"\r")
            if end < 0:
                break
            line = bytes(buf[:end])
            del buf[:end + 1]
            if line[:1] and line[0] in _FRAME_LINES:
                if self._open[src] and self._open[1 - src]:
                    out += line + b"\r"
                continue
            cmd = line[:1]
            if cmd in (b"O", b"L"):
                self._open[src] = True
            elif cmd == b"C":
                self._open[src] = False
            if cmd == b"V":
                reply += b"V0101\r"
            elif cmd == b"N":
                reply += b"NPTY" + b"AB"[src:src + 1] + b"\r"
            else:
                reply += b"\r"  # OK to every other command, bitrate and empty lines included
        return bytes(out), bytes(reply)

    def _write_all(self, fd: int, data: bytes) -> bool:
        view = memoryview(data)
        while view:
            try:
                n = os.write(fd, view)
                view = view[n:]
            except BlockingIOError:
                ready, _, _ = select.select([self._stop_r], [fd], [])
                if self._stop_r in ready:
                    return False
            except OSError:
                return False
        return True
