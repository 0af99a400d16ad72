"""The ladder's rungs, by name: each makes the FirmwareLink the loop drives.

    sil                      the reference firmware core (shared library) in this process
    process                  the reference firmware program, started by the bench, over a pty
    zenoh                    the reference firmware as its own process, over Zenoh (loopback)
    qemu                     the reference firmware cross-built for an STM32F4, in QEMU, over its UART
    serial:PORT              any firmware on a serial device; the bench is not its parent
    can:INTERFACE[:CHANNEL]  any firmware on a CAN bus through python-can (slcan included)

`process`, `zenoh` and `qemu` are the rungs whose process the bench owns (kill/freeze faults act there).
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from bench.errors import UserInputError
from bench.loop.links import CoreLink, FirmwareLink, TransportLink


class RungError(UserInputError):
    """An unknown rung or a malformed rung argument."""


@dataclass(frozen=True)
class Rung:
    name: str
    takes_argument: bool
    owns_process: bool
    help: str
    open: Callable  # (argument, firmware_config: dict, workdir: Path, transport_faults) -> FirmwareLink


def _open_sil(arg, config, workdir, faults) -> FirmwareLink:
    from bench.firmware import FirmwareCore
    return CoreLink(FirmwareCore(config))


def _wrap_faults(transport, faults):
    """The scenario's transport faults around the bench's end; `faults` is (list, clock, seed)."""
    if not faults or not faults[0]:
        return transport
    from bench.faults import FaultyTransport
    tf, clock, seed = faults
    return FaultyTransport.from_scenario(transport, tf, seed=seed, clock=clock)


PTY_RELAY = "process"  # the relay off this process's GIL, as a UART driver would be


def _set_args(config: dict) -> list[str]:
    out = []
    for k, v in config.items():
        if isinstance(v, (list, tuple)):
            v = ",".join(repr(float(x)) for x in v)
        elif isinstance(v, bool):
            v = int(v)
        out += ["--set", f"{k}={v}"]
    return out


def _spawn(cmd: list[str], err: Path, env=None) -> subprocess.Popen:
    """A firmware process on the bench's lifeline: it exits when the bench does, however."""
    from bench import lifeline

    with open(err, "wb") as fh:
        return lifeline.spawn(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=fh, env=env)


def _reap(proc: subprocess.Popen | None) -> None:
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait(5)


def _open_process(arg, config, workdir, faults) -> FirmwareLink:
    from bench.firmware import firmware_paths
    from bench.transports import open_transport
    from bench.transports.pty import LinkedPty

    program = firmware_paths()["brachiator_fw"]
    pty = LinkedPty(relay=PTY_RELAY)
    proc = t = None
    try:   # nothing is left running or open if any step fails
        err = Path(workdir) / "firmware.stderr"
        proc = _spawn([str(program), "--port", pty.a_path, *_set_args(config)], err)
        t = open_transport("serial", role="bench", port=pty.b_path)
        link = TransportLink("process", _wrap_faults(t, faults), proc, err)
    except BaseException:
        _reap(proc)
        if t is not None:
            t.close()
        pty.close()
        raise
    _close_also(link, pty)
    return link


def _open_zenoh(arg, config, workdir, faults) -> FirmwareLink:
    from bench.lifeline import python_env
    from bench.transports import open_transport
    from bench.transports.options import free_tcp_port

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    t = open_transport("zenoh", role="bench", endpoint=endpoint, mode="listen")
    proc = None
    try:
        err = Path(workdir) / "firmware.stderr"
        proc = _spawn([sys.executable, "-m", "bench.loop.zenoh_firmware", "--endpoint", endpoint,
                       *_set_args(config)], err, env=python_env())
        return TransportLink("zenoh", _wrap_faults(t, faults), proc, err)
    except BaseException:
        _reap(proc)
        t.close()
        raise


def _open_qemu(arg, config, workdir, faults) -> FirmwareLink:
    from bench.loop.qemu import open_qemu
    return open_qemu(arg, config, workdir, faults, wrap_faults=_wrap_faults, relay=PTY_RELAY)


def _open_serial(arg, config, workdir, faults) -> FirmwareLink:
    from bench.transports import open_transport
    if not arg:
        raise RungError("serial:PORT needs the device, e.g. serial:/dev/ttyUSB0")
    return TransportLink(f"serial:{arg}", _wrap_faults(open_transport("serial", role="bench", port=arg), faults))


def _open_can(arg, config, workdir, faults) -> FirmwareLink:
    from bench.transports import open_transport
    if not arg:
        raise RungError("can:INTERFACE[:CHANNEL] needs the interface, e.g. can:socketcan:can0 or "
                        "can:slcan:/dev/ttyACM0")
    interface, _, channel = arg.partition(":")
    opts = {"interface": interface}
    if channel:
        opts["channel"] = channel
    return TransportLink(f"can:{arg}", _wrap_faults(open_transport("can", role="bench", **opts), faults))


def _close_also(link: TransportLink, resource) -> None:
    inner = link.close

    def close():
        try:
            inner()
        finally:
            resource.close()
    link.close = close


RUNGS: dict[str, Rung] = {r.name: r for r in (
    Rung("sil", False, False, "the reference firmware core in this process (shared library)", _open_sil),
    Rung("process", False, True, "the reference firmware program, started by the bench, over a pty",
         _open_process),
    Rung("zenoh", False, True, "the reference firmware as its own process over Zenoh (loopback)",
         _open_zenoh),
    Rung("qemu", False, True, "the reference firmware on an emulated STM32F4 (QEMU), over its UART",
         _open_qemu),
    Rung("serial", True, False, "serial:PORT - any firmware on a serial device", _open_serial),
    Rung("can", True, False, "can:INTERFACE[:CHANNEL] - any firmware on a CAN bus (python-can)", _open_can),
)}


def parse_rung(spec: str) -> tuple[Rung, str]:
    name, sep, arg = spec.partition(":")
    rung = RUNGS.get(name)
    if rung is None:
        import difflib
        close = difflib.get_close_matches(name, RUNGS, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise RungError(f"--firmware {spec!r}: unknown rung{hint}; rungs are: "
                        + ", ".join(("serial:PORT" if r.name == "serial" else
                                     "can:INTERFACE[:CHANNEL]" if r.name == "can" else r.name)
                                    for r in RUNGS.values()))
    if rung.takes_argument and not arg.strip(":"):
        raise RungError(f"--firmware {spec!r}: {rung.help}")
    if not rung.takes_argument and sep:
        raise RungError(f"--firmware {spec!r}: {name} takes no argument")
    return rung, arg


def open_rung(spec: str, firmware_config: dict, workdir, transport_faults=None, *, clock=None,
              seed: int = 0) -> FirmwareLink:
    """The link to the firmware at rung `spec`; `transport_faults` (parsed) act on its transport
    on their bench-time windows read from `clock`."""
    rung, arg = parse_rung(spec)   # (bench.loop.runner.preflight checks faults against it)
    faults = (list(transport_faults or ()), clock, seed)
    return rung.open(arg, dict(firmware_config), workdir, faults)
