"""The ladder's rungs, by name: each makes the FirmwareLink the loop drives.

    sil                      the reference firmware core (shared library) in this process
    process                  the reference firmware program, started by the bench, over a pty
    zenoh                    the reference firmware as its own process, over Zenoh (loopback)
    qemu                     the reference firmware cross-built for an STM32F4, in QEMU, over its UART
    exec:CMD                 your firmware program, started by the bench with `{port}` in CMD
                             replaced by a pty it serves the protocol on (docs/exec.md)
    serial:PORT              any firmware on a serial device; the bench is not its parent
    can:INTERFACE[:CHANNEL]  any firmware on a CAN bus through python-can (slcan included)

`process`, `zenoh`, `qemu` and `exec` are the rungs whose process the bench owns (kill/freeze
faults act there, and its death is seen within a poll).
"""

from __future__ import annotations

import signal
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
    """One rung of the ladder: its name and what it can do."""

    name: str
    takes_argument: bool
    owns_process: bool
    help: str
    open: Callable  # (argument, firmware_config: dict, workdir: Path, transport_faults) -> FirmwareLink
    reference: bool = False   # runs the reference firmware: its build must be current (preflight)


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


PTY_RELAY = "process"  # qemu's pty pair: its relay off this process's GIL, as a UART's driver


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
    import subprocess   # here, not at import: a sil run starts no process

    from bench import lifeline

    with open(err, "wb") as fh:
        return lifeline.spawn(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=fh, env=env)


def _reap(proc: subprocess.Popen | None, group: bool = False) -> None:
    """A program that did not make it into a link, ended (with its process group)."""
    if proc is not None and proc.poll() is None:
        if group:
            import signal
            from bench.lifeline import signal_group
            signal_group(proc, signal.SIGKILL)
        else:
            proc.kill()
        proc.wait(5)


def _over_pty(rung: str, spawn: Callable, faults, *, group: bool = False) -> FirmwareLink:
    """The link to a program the bench starts on a pty it makes (`process`, `exec`):
    `spawn(port)` starts it on the pty's far end and returns (Popen, its stderr path). The bench
    reads and writes the pty's master itself: no relay between (bench.transports.pty.DirectPty).
    The link owns the pty from then on; nothing is left running or open if any step fails."""
    from bench.transports.pty import DirectPty
    from bench.transports.serialport import SerialTransport

    pty = DirectPty()
    proc = t = None
    try:
        proc, err = spawn(pty.path)
        t = SerialTransport.on_descriptor("bench", pty.fd, pty.path)
        link = TransportLink(rung, _wrap_faults(t, faults), proc, err, group=group)
    except BaseException:
        _reap(proc, group)
        if t is not None:
            t.close()
        pty.close()
        raise
    _close_also(link, pty)
    return link


READY_WAIT = 10.0   # s a program that said it would may take to say its port is open


def _spawn_ready(cmd: list[str], err: Path) -> subprocess.Popen:
    """`cmd` started with `--ready-fd FD`, returned once it has written there (its port is open:
    the handshake's first HELLO is not flushed away by its open) or closed it (it exited: the
    handshake says why), or after READY_WAIT s (then the handshake waits on as it would)."""
    import os
    import select
    import subprocess
    r, w = os.pipe()
    try:
        from bench import lifeline
        with open(err, "wb") as fh:
            proc = lifeline.spawn([*cmd, "--ready-fd", str(w)], stdin=subprocess.DEVNULL,
                                  stdout=subprocess.DEVNULL, stderr=fh, pass_fds=(w,))
        os.close(w)
        w = -1
        select.select([r], [], [], READY_WAIT)
        return proc
    finally:
        for fd in (r, w):
            if fd >= 0:
                os.close(fd)


def _open_process(arg, config, workdir, faults) -> FirmwareLink:
    from bench.firmware import firmware_paths
    program = firmware_paths()["brachiator_fw"]
    err = Path(workdir) / "firmware.stderr"
    return _over_pty("process", lambda port: (
        _spawn_ready([str(program), "--port", port, *_set_args(config)], err), err), faults)


def _open_zenoh(arg, config, workdir, faults) -> FirmwareLink:
    """The host and the bench on zenoh's low-latency transport (both sessions are ours); the
    link is handed over once the host hears the bench, so the first HELLO is not lost."""
    from bench.lifeline import python_env
    from bench.transports.endpoints import free_tcp_port

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    err = Path(workdir) / "firmware.stderr"
    # the host first: its interpreter, imports and core (≈ 0.1 s) start while this end imports
    # zenoh and listens, which is done long before the host connects (and if not, the host's
    # session retries: make_config's connect/retry)
    proc = _spawn([sys.executable, "-m", "bench.loop.zenoh_firmware", "--endpoint", endpoint,
                   *_set_args(config)], err, env=python_env())
    t = None
    try:
        from bench.transports.zenohlink import ZenohTransport
        t = ZenohTransport.between_ours("bench", endpoint, "listen")
        t.wait_heard("control", READY_WAIT, lambda: proc.poll() is None)
        # ended at once at close: the host reports nothing on its way out, and its session's
        # peer (ours) is closed first; a graceful exit (its own session's close, the
        # interpreter's teardown) took 30-140 ms of the run's wall time
        return TransportLink("zenoh", _wrap_faults(t, faults), proc, err,
                             end_signal=signal.SIGKILL)
    except BaseException:
        _reap(proc)
        if t is not None:
            t.close()
        raise


def _open_qemu(arg, config, workdir, faults) -> FirmwareLink:
    from bench.loop.qemu import open_qemu
    return open_qemu(arg, config, workdir, faults, wrap_faults=_wrap_faults, relay=PTY_RELAY)


PORT_FIELD, SET_FIELD = "{port}", "{set}"


def exec_command(arg: str, port: str = PORT_FIELD, config: dict | None = None) -> list[str]:
    """exec:CMD's argument vector: CMD split as a POSIX shell would (no shell runs it), `{port}`
    replaced by the pty's path in every word, a word `{set}` by the firmware configuration as
    `--set NAME=VALUE` pairs (the reference firmware's flags), or dropped without one."""
    import shlex
    try:
        words = shlex.split(arg)
    except ValueError as exc:
        raise RungError(f"--firmware exec:{arg}: cannot split the command ({exc})") from None
    if not words:
        raise RungError("exec:CMD needs the command, e.g. exec:'./build/my_fw --port {port}'")
    if not any(PORT_FIELD in w for w in words):
        raise RungError(f"--firmware exec:{arg}: the command must name the port as {PORT_FIELD} "
                        f"(the bench's pty, e.g. --port {PORT_FIELD})")
    out = []
    for w in words:
        if w == SET_FIELD:
            out += _set_args(config or {})
        else:
            out.append(w.replace(PORT_FIELD, port))
    return out


def check_exec(arg: str) -> None:
    """Before any work: the command splits, names {port}, and its program can be started."""
    import os
    import shutil
    program = exec_command(arg)[0]
    found = shutil.which(program) if os.sep not in program else (
        program if os.path.isfile(program) and os.access(program, os.X_OK) else None)
    if found is None:
        where = "on PATH" if os.sep not in program else "an executable file"
        raise RungError(f"--firmware exec:{arg}: {program} is not {where}")


def _open_exec(arg, config, workdir, faults) -> FirmwareLink:
    from bench.lifeline import spawn_watched
    check_exec(arg)
    out, err = Path(workdir) / "firmware.stdout", Path(workdir) / "firmware.stderr"

    def spawn(port):
        import subprocess
        with open(out, "wb") as fo, open(err, "wb") as fe:
            try:
                return spawn_watched(exec_command(arg, port, config), stdin=subprocess.DEVNULL,
                                     stdout=fo, stderr=fe), err
            except OSError as exc:
                raise RungError(f"--firmware exec:{arg}: cannot start it: "
                                f"{exc.strerror or exc}") from None
    return _over_pty("exec", spawn, faults, group=True)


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
    Rung("sil", False, False, "the reference firmware core in this process (shared library)", _open_sil,
         reference=True),
    Rung("process", False, True, "the reference firmware program, started by the bench, over a pty",
         _open_process, reference=True),
    Rung("zenoh", False, True, "the reference firmware as its own process over Zenoh (loopback)",
         _open_zenoh, reference=True),
    Rung("qemu", False, True, "the reference firmware on an emulated STM32F4 (QEMU), over its UART",
         _open_qemu, reference=True),
    Rung("exec", True, True, "exec:CMD - your firmware program, started by the bench with {port} "
                             "in CMD replaced by the pty it serves the protocol on", _open_exec),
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
                                     "can:INTERFACE[:CHANNEL]" if r.name == "can" else
                                     "exec:CMD" if r.name == "exec" else r.name)
                                    for r in RUNGS.values()))
    if rung.takes_argument and not arg.strip(":"):
        raise RungError(f"--firmware {spec!r}: {rung.help}")
    if not rung.takes_argument and sep:
        raise RungError(f"--firmware {spec!r}: {name} takes no argument")
    if rung.name == "exec":
        check_exec(arg)
    return rung, arg


def open_rung(spec: str, firmware_config: dict, workdir, transport_faults=None, *, clock=None,
              seed: int = 0) -> FirmwareLink:
    """The link to the firmware at rung `spec`; `transport_faults` (parsed) act on its transport
    on their bench-time windows read from `clock`."""
    rung, arg = parse_rung(spec)   # (bench.run.preflight checks faults against it)
    faults = (list(transport_faults or ()), clock, seed)
    return rung.open(arg, dict(firmware_config), workdir, faults)
