"""The `qemu` rung: the reference firmware cross-built for an STM32F4 (firmware/stm32/), run by
QEMU's netduinoplus2 (an STM32F405) with its USART2 on a pty, in lockstep like `process`
(docs/pil.md).

The bench owns QEMU as it owns brachiator_fw: QEMU knows no lifeline, so it runs under the
lifeline's guard (bench.lifeline) in a process group of its own, and every signal (the
kill_firmware and freeze_firmware faults, the close) goes to the group: QEMU and its guard
together. The scenario's firmware configuration reaches the firmware as a blob that QEMU's loader
puts in RAM at `bra_config_slot` before the first instruction (bra_config_blob.h).
"""

from __future__ import annotations

import os
import shutil
import signal
import struct
import subprocess
import tempfile
import threading
from pathlib import Path

from bench.errors import RunFailure

QEMU = "qemu-system-arm"
MACHINE = "netduinoplus2"
# shift=0: one guest instruction is one virtual ns (the cycle benchmark's unit); align=off:
# virtual time is not slowed to match the host's; sleep=on: an idle firmware (WFI) lets virtual
# time follow real time rather than racing through timer ticks on a host core. The firmware's
# answers depend only on the frames (lockstep frames carry the bench's clock), so none of these
# changes a record; they keep QEMU off the host's cores while it waits.
ICOUNT = "shift=0,align=off,sleep=on"
BLOB_MAGIC = 0x43415242   # "BRAC", bra_config_blob.h
SLOT_SYMBOL = "bra_config_slot"
GUARD_FOLLOWS_S = 2.0   # the guard polls its child every 0.2 s, then dies of the same signal

_lock = threading.Lock()
_images: dict[str, Path] = {}
_slots: dict[str, int] = {}


def firmware_image() -> Path:
    """brachiator_fw.elf after an incremental cross build (cheap when current). RunFailure when the
    toolchain or QEMU is missing (make setup installs them) or the build fails."""
    from firmware.build import BuildError, build_stm32

    if shutil.which(QEMU) is None:
        raise RunFailure(f"{QEMU} not found on PATH: the qemu rung needs Debian's qemu-system-arm "
                         "(make setup installs it)")
    with _lock:
        if "fw" not in _images:
            try:
                _images.update(build_stm32())
            except BuildError as exc:
                raise RunFailure(str(exc)) from None
            _images["fw"] = _images["brachiator_fw.elf"]
        return _images["fw"]


def config_slot(elf: Path) -> int:
    """The RAM address of the firmware's configuration slot, from the ELF's symbols."""
    key = f"{elf}:{elf.stat().st_mtime_ns}"
    with _lock:
        if key not in _slots:
            out = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True,
                                 check=True).stdout
            found = [int(ln.split()[0], 16) for ln in out.splitlines()
                     if ln.split()[-1:] == [SLOT_SYMBOL]]
            if not found:
                raise RunFailure(f"{elf}: no {SLOT_SYMBOL} symbol (not the brachiator firmware?)")
            _slots[key] = found[0]
        return _slots[key]


def _crc16(data: bytes) -> int:
    from protocols.crc16 import crc16
    return crc16(data)


def config_blob(config: dict) -> bytes:
    """The configuration fields (bra_config_t names, as `--set` takes them) as the firmware's
    blob: u32 magic, u16 body length, u16 CRC-16, then {u8 len, name, u8 index, f64 value}."""
    body = bytearray()
    for name, value in config.items():
        values = value if isinstance(value, (list, tuple)) else [value]
        key = name.encode()
        for i, v in enumerate(values):
            body += struct.pack("<B", len(key)) + key + struct.pack("<Bd", i, float(v))
    return struct.pack("<IHH", BLOB_MAGIC, len(body), _crc16(bytes(body))) + bytes(body)


def qemu_command(elf: Path, pty_path: str, blob: Path, slot: int) -> list[str]:
    return [QEMU, "-M", MACHINE, "-nographic", "-monitor", "none",
            "-icount", ICOUNT,
            # the n-th -serial is the SoC's n-th USART: USART1 unused, USART2 the bench's
            # (firmware/stm32/bra_board.h); a tty chardev opens the pty slave as a serial port
            "-serial", "null", "-chardev", f"serial,id=bench,path={pty_path}",
            "-serial", "chardev:bench",
            "-kernel", str(elf),
            "-device", f"loader,file={blob},addr={slot:#x},force-raw=on"]


class ProcessGroup:
    """A Popen's process group as a Popen: signals reach QEMU and its guard alike; poll and
    wait are the guard's, which dies of the signal that ended QEMU. SIGKILL goes to QEMU first,
    so the guard reaps it before it follows (no zombie for init to find)."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.pid = proc.pid

    @property
    def returncode(self):
        return self.proc.returncode

    def poll(self):
        return self.proc.poll()

    def wait(self, timeout=None):
        return self.proc.wait(timeout)

    def _children(self) -> list[int]:
        try:
            return [int(p) for p in Path(f"/proc/{self.pid}/task/{self.pid}/children")
                    .read_text().split()]
        except (OSError, ValueError):
            return []

    def send_signal(self, sig: int) -> None:
        if sig == signal.SIGKILL and self.proc.poll() is None:
            for pid in self._children():
                os.kill(pid, sig)
            try:
                self.proc.wait(GUARD_FOLLOWS_S)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.pid, sig)
        except ProcessLookupError:   # the group is gone already
            pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def open_qemu(arg, config, workdir, faults, *, wrap_faults, relay: str):
    """The FirmwareLink of the `qemu` rung (rungs.py calls it; `wrap_faults` and `relay` are the
    rungs' own, shared with `process`)."""
    from bench import lifeline
    from bench.loop.links import TransportLink
    from bench.transports import open_transport
    from bench.transports.pty import LinkedPty

    elf = firmware_image()
    slot = config_slot(elf)
    tmp = tempfile.TemporaryDirectory(prefix="bench-qemu-")
    pty = proc = t = None
    try:   # nothing is left running or open if any step fails
        blob = Path(tmp.name) / "firmware_config.bin"
        blob.write_bytes(config_blob(config))
        pty = LinkedPty(relay=relay)
        out = Path(workdir) / "firmware.stderr"   # QEMU's own output, kept with the run
        with open(out, "wb") as fh:
            proc = ProcessGroup(lifeline.spawn(qemu_command(elf, pty.a_path, blob, slot),
                                               guard=True, stdin=subprocess.DEVNULL, stdout=fh,
                                               stderr=subprocess.STDOUT, start_new_session=True))
        t = open_transport("serial", role="bench", port=pty.b_path)
        link = TransportLink("qemu", wrap_faults(t, faults), proc, out)
    except BaseException:
        if proc is not None:
            proc.kill()
            proc.wait(5)
        if t is not None:
            t.close()
        if pty is not None:
            pty.close()
        tmp.cleanup()
        raise
    inner = link.close

    def close():
        try:
            inner()
        finally:
            pty.close()
            tmp.cleanup()
    link.close = close
    return link
