"""Pseudo-terminals for a program the bench talks to as over a serial cable.

``DirectPty``: one pty; a program opens its slave path, this process reads and writes the master
(bench.transports.serialport.SerialTransport.on_descriptor): the kernel's tty layer is all there
is between them, as a UART driver is for a real port. The `process` and `exec` rungs use it.

``LinkedPty``: a linked pair of pseudo-terminals, what one side writes the other side reads, for
two programs that each open a path (tests, `bench link test`, the `qemu` rung).

Two ``openpty()`` pairs and a relay between their masters. The slave paths (``a_path``,
``b_path``) behave like the two ends of a null-modem cable, so two processes can each open one
with pyserial. The slaves stay open here too, so either process may close and re-open its end
without the other end seeing an error.

``relay="thread"`` (default) relays in two threads of this process; ``relay="process"`` in a child
process (``python -m bench.transports.pty``), which keeps the relay's work off this process's GIL,
as a kernel driver would be for a real port; the child exits when this process closes the link or
dies.

``mode="slcan"`` makes the relay act as two slcan (Lawicel) CAN adapters on one bus: each side's
frame lines (``t…``, ``T…``, ``r…``, ``R…``, ``d…``, ``b…``) become the other side's received frames,
while adapter commands (``O`` open, ``C`` close, ``S6`` bitrate, ``L`` listen-only, ``V`` version …)
are answered like an adapter would (``\r`` OK) and not forwarded. Frames are forwarded whatever
the receiving side's channel state: gating them on its ``O`` would race with the relay thread of
the other direction, and pyserial flushes a port's input when it opens it anyway, so frames sent
before the far end opened its port are lost, as on a bus with the far adapter unplugged.
"""

from __future__ import annotations

import errno
import os
import select
import signal
import subprocess
import sys
import threading
import tty

_FRAME_LINES = b"tTrRdDbBx"
_CHUNK = 65536
MODES = ("raw", "slcan")


class _Relay:
    """Copies master a <-> master b until ``stop_fd`` is readable (a byte, or EOF)."""

    def __init__(self, masters: list[int], mode: str, stop_fd: int) -> None:
        self.masters, self.mode, self.stop_fd = masters, mode, stop_fd
        self._partial = [bytearray(), bytearray()]
        for fd in masters:
            os.set_blocking(fd, False)
        self.threads = [threading.Thread(target=self._run, args=(src,), daemon=True,
                                         name=f"pty-relay-{'ab'[src]}") for src in (0, 1)]

    def start(self) -> "_Relay":
        for th in self.threads:
            th.start()
        return self

    def join(self, timeout=None) -> None:
        for th in self.threads:
            th.join(timeout)

    def _run(self, src: int) -> None:
        src_fd, dst_fd = self.masters[src], self.masters[1 - src]
        while True:
            ready, _, _ = select.select([src_fd, self.stop_fd], [], [])
            if self.stop_fd in ready:
                return
            try:
                data = os.read(src_fd, _CHUNK)
            except BlockingIOError:
                continue
            except OSError as exc:  # EIO: no slave open (cannot happen while the parent holds them)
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
                out += line + b"\r"
                continue
            cmd = line[:1]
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
                ready, _, _ = select.select([self.stop_fd], [fd], [])
                if self.stop_fd in ready:
                    return False
            except OSError:
                return False
        return True


class DirectPty:
    """One pty: ``path`` (the slave) for a program to open, ``fd`` (the master, non-blocking) for
    this process. A slave descriptor stays open here too, so the program may close and re-open its
    end, or die, without the master seeing a hang-up (EIO) — as a UART's driver does not."""

    def __init__(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no CR/LF translation before the program configures it
        os.set_blocking(master, False)
        self.fd, self._slave = master, slave
        self.path = os.ttyname(slave)

    def __enter__(self) -> "DirectPty":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for fd in (self.fd, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.fd = self._slave = -1


class LinkedPty:
    def __init__(self, mode: str = "raw", relay: str = "thread") -> None:
        if mode not in MODES:
            raise ValueError(f"LinkedPty mode must be 'raw' or 'slcan', got {mode!r}")
        if relay not in ("thread", "process"):
            raise ValueError(f"LinkedPty relay must be 'thread' or 'process', got {relay!r}")
        self.mode = mode
        self._fds: list[int] = []
        masters, paths = [], []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave)  # no echo, no CR/LF translation before a client configures it
            masters.append(master)
            self._fds += [master, slave]
            paths.append(os.ttyname(slave))
        self.a_path, self.b_path = paths
        self._stop_r, self._stop_w = os.pipe()
        self._relay = None
        self._proc = None
        if relay == "thread":
            self._relay = _Relay(masters, mode, self._stop_r).start()
        else:
            from bench.lifeline import python_env

            self._proc = subprocess.Popen(
                [sys.executable, "-m", "bench.transports.pty", mode, str(masters[0]),
                 str(masters[1]), str(self._stop_r)],
                pass_fds=(*masters, self._stop_r), stdin=subprocess.DEVNULL, env=python_env())

    def __enter__(self) -> "LinkedPty":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._stop_w < 0:
            return
        os.write(self._stop_w, b"x")
        if self._relay is not None:
            self._relay.join(timeout=2)
        if self._proc is not None:
            try:
                self._proc.wait(timeout=2)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        for fd in self._fds + [self._stop_r, self._stop_w]:
            try:
                os.close(fd)
            except OSError:
                pass
        self._stop_w = -1


def _main(argv: list[str]) -> int:
    """Child-process relay: ``MODE MASTER_A MASTER_B STOP_FD`` (inherited descriptors). The
    stop descriptor is its lifeline: it ends when the parent closes the link or dies, never on a
    Ctrl-C meant for the parent (its terminal's SIGINT reaches the whole process group)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    mode, a, b, stop = argv[0], int(argv[1]), int(argv[2]), int(argv[3])
    relay = _Relay([a, b], mode, stop).start()
    relay.join()
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
