"""Each transport's options, declared once: a frozen dataclass per transport.

From the declaration come the keyword checks of ``open_transport`` and of a scenario's
``[transport]`` table (``parse_options``), the command-line flags of ``bench link test`` and the
echo peer (``add_transport_arguments`` / ``options_from_args`` / ``option_argv``), the loopback
medium ``bench link test`` sets up for its own echo peer (``loopback()``), and the signature line
in docs/transports.md (``signature()``; a test keeps the doc in step). Importing this module
imports no transport library (pyserial, zenoh, python-can are loaded when a transport opens).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Mapping, Optional

from bench.transports.endpoints import DEFAULT_ENDPOINT
from bench.transports.endpoints import free_tcp_port, key_chunk_error as _key_chunk
from bench.transports.endpoints import loopback_endpoint_error as _loopback_endpoint
from bench.transports.errors import TransportOpenError, TransportOptionError
from bench.transports.names import TRANSPORT_NAMES

DEFAULT_BAUD = 1_000_000  # the protocol's byte budget is sized so 1 kHz frames fit 1 Mbaud
ZENOH_MODES = ("listen", "connect")
ZENOH_CONGESTION = ("block", "drop")
MAX_RATE = 100_000_000  # bit/s or baud: above any real UART or CAN bus


@dataclass(frozen=True)
class Spec:
    """How one option is checked and shown. ``kind``: str | int | bool | choice | table."""

    kind: str
    help: str
    flag: Optional[str] = None  # command-line flag; several transports may share one
    low: Optional[float] = None
    high: Optional[float] = None
    choices: tuple = ()
    check: Optional[Callable[[Any], Optional[str]]] = None  # value -> error text or None
    metavar: Optional[str] = None


def option(default: Any, kind: str, help: str, **spec: Any) -> Any:
    return field(default=default, metadata={"spec": Spec(kind, help, **spec)})


def _can_interface(v: str) -> Optional[str]:
    import can  # only when a CAN option is checked

    if v not in can.VALID_INTERFACES:
        return f"unknown python-can interface {v!r}; known: " \
               f"{', '.join(sorted(can.VALID_INTERFACES))}"
    return None


def _check_value(where: str, spec: Spec, value: Any) -> Any:
    """``value`` as the option's type, or TransportOptionError naming ``where``."""
    def bad(text: str) -> TransportOptionError:
        return TransportOptionError(f"{where}: {text}")

    if spec.kind in ("str", "choice"):
        if not isinstance(value, str):
            raise bad(f"must be a string, got {value!r}")
        if not value:
            raise bad("must not be empty")
        if spec.kind == "choice" and value not in spec.choices:
            raise bad(f"must be one of {', '.join(spec.choices)}, got {value!r}")
    elif spec.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad(f"must be a whole number, got {value!r}")
        if spec.low is not None and value < spec.low:
            raise bad(f"must be >= {spec.low:g}, got {value}")
        if spec.high is not None and value > spec.high:
            raise bad(f"must be <= {spec.high:g}, got {value}")
    elif spec.kind == "bool":
        if not isinstance(value, bool):
            raise bad(f"must be true or false, got {value!r}")
    elif spec.kind == "table":
        if not isinstance(value, Mapping):
            raise bad(f"must be a table of keyword options, got {value!r}")
        for k, v in value.items():
            if not isinstance(k, str) or not k.isidentifier():
                raise bad(f"{k!r} is not a keyword name")
            if isinstance(v, float) and not math.isfinite(v):
                raise bad(f"{k} must be finite, got {v!r}")
            if not isinstance(v, (str, int, float, bool)):
                raise bad(f"{k} must be a string, number or boolean, got {v!r}")
        value = dict(value)
    else:  # pragma: no cover - a declaration mistake
        raise AssertionError(spec.kind)
    if spec.check is not None and (msg := spec.check(value)):
        raise bad(msg)
    return value


@dataclass(frozen=True)
class Loopback:
    """A medium set up for a link test: options of our end and of the echo peer's end."""

    bench: "TransportOptions"
    peer: "TransportOptions"
    in_process: bool = False  # the peer must run in this process (inproc, python-can virtual)
    pty: Any = None  # a LinkedPty to close afterwards


@dataclass(frozen=True)
class TransportOptions:
    """Base of every transport's options. Subclasses set the class variables."""

    transport: ClassVar[str]
    factory: ClassVar[str]  # "module:Class", imported when the transport opens
    carries_bytes: ClassVar[bool]  # frames travel as bytes: byte faults apply
    summary: ClassVar[str]

    @classmethod
    def specs(cls) -> dict[str, Spec]:
        return {f.name: f.metadata["spec"] for f in dataclasses.fields(cls)}

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], where: Optional[str] = None
                     ) -> "TransportOptions":
        """Checked options from ``mapping``; an unknown or bad key is named as ``where.key``."""
        where = where or cls.transport
        if not isinstance(mapping, Mapping):
            raise TransportOptionError(f"{where}: must be a table of options, got {mapping!r}")
        specs = cls.specs()
        values = {}
        for key, value in mapping.items():
            if key not in specs:
                raise TransportOptionError(
                    f"{where}.{key}: unknown option for {cls.transport}; its options are "
                    f"{', '.join(specs)}")
            values[key] = None if value is None else _check_value(f"{where}.{key}", specs[key],
                                                                 value)
        return cls(**{k: v for k, v in values.items() if v is not None})

    def kwargs(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def signature(cls) -> str:
        """The docs line: ``open_transport("serial", role, port=None, baud=1000000, ...)``."""
        parts = [f"{f.name}={f.default!r}" if f.default is not dataclasses.MISSING
                 else f"{f.name}={{}}" for f in dataclasses.fields(cls)]
        return f'open_transport("{cls.transport}", role, {", ".join(parts)})'

    def loopback(self) -> Loopback:
        raise NotImplementedError


@dataclass(frozen=True)
class SerialOptions(TransportOptions):
    """A serial line (or a pyserial URL): COBS + CRC-16 packets."""

    transport: ClassVar[str] = "serial"
    factory: ClassVar[str] = "bench.transports.serialport:SerialTransport"
    carries_bytes: ClassVar[bool] = True
    summary: ClassVar[str] = "pyserial: COBS + CRC-16 packets, one frame per packet"

    port: Optional[str] = option(None, "str", "the device (e.g. /dev/ttyUSB0) or a pyserial URL; "
                                 "required", flag="--port", metavar="DEV")
    baud: int = option(DEFAULT_BAUD, "int", "line rate in baud", flag="--baud", low=1,
                       high=MAX_RATE, metavar="N")
    rtscts: bool = option(False, "bool", "hardware flow control", flag="--rtscts")

    def loopback(self) -> Loopback:
        from bench.transports.pty import LinkedPty

        pty = LinkedPty("raw", relay="process")
        return Loopback(dataclasses.replace(self, port=pty.a_path),
                        dataclasses.replace(self, port=pty.b_path), pty=pty)


@dataclass(frozen=True)
class ZenohOptions(TransportOptions):
    """A Zenoh session on loopback: one frame per sample."""

    transport: ClassVar[str] = "zenoh"
    factory: ClassVar[str] = "bench.transports.zenohlink:ZenohTransport"
    carries_bytes: ClassVar[bool] = True
    summary: ClassVar[str] = "eclipse-zenoh: one frame per sample, peer mode, scouting off"

    endpoint: Optional[str] = option(
        None, "str", f"the endpoint one side listens on and the other connects to (default "
        f"{DEFAULT_ENDPOINT}, or a free loopback port for a started peer)", flag="--endpoint",
        check=_loopback_endpoint, metavar="tcp/HOST:PORT")
    mode: Optional[str] = option(None, "choice", "whether this side listens or connects "
                                 "(default: the bench listens, the firmware connects)",
                                 flag="--zenoh-mode", choices=ZENOH_MODES)
    bench_id: str = option("default", "str", "the <bench_id> chunk of the key space",
                           flag="--bench-id", check=_key_chunk)
    congestion: str = option("block", "choice", "block (no frame dropped) or drop (freshest "
                             "first)", flag="--zenoh-congestion", choices=ZENOH_CONGESTION)

    def loopback(self) -> Loopback:
        endpoint = self.endpoint or f"tcp/127.0.0.1:{free_tcp_port()}"
        mode = self.mode or "listen"
        other = "connect" if mode == "listen" else "listen"
        return Loopback(dataclasses.replace(self, endpoint=endpoint, mode=mode),
                        dataclasses.replace(self, endpoint=endpoint, mode=other))


@dataclass(frozen=True)
class CanOptions(TransportOptions):
    """A CAN bus through python-can: one protocol message per CAN frame."""

    transport: ClassVar[str] = "can"
    factory: ClassVar[str] = "bench.transports.canbus:CanTransport"
    carries_bytes: ClassVar[bool] = False  # a CAN controller's CRC drops a damaged frame itself
    summary: ClassVar[str] = "python-can: each protocol message one CAN frame"

    interface: str = option("slcan", "str", "any python-can interface (virtual, socketcan, "
                            "slcan, pcan, ...)", flag="--interface", check=_can_interface)
    channel: Optional[str] = option(None, "str", "the interface's channel (e.g. /dev/ttyACM0 for "
                                    "slcan, can0 for socketcan; --port is the same)",
                                    flag="--channel")
    bitrate: Optional[int] = option(None, "int", "bus bitrate in bit/s", flag="--bitrate", low=1,
                                    high=MAX_RATE, metavar="BIT/S")
    tty_baudrate: int = option(DEFAULT_BAUD, "int", "slcan: the adapter's tty baud rate",
                                flag="--baud", low=1, high=MAX_RATE)
    bus_options: dict = field(default_factory=dict, metadata={"spec": Spec(
        "table", "extra keyword options for can.Bus, e.g. sleep_after_open=0",
        flag="--can-option")})

    def bus_kwargs(self) -> dict:
        """Keywords for ``can.Bus`` besides interface and channel."""
        out = dict(self.bus_options)
        if self.bitrate is not None:
            out["bitrate"] = self.bitrate
        if self.interface == "slcan":
            out["tty_baudrate"] = self.tty_baudrate
        return out

    def loopback(self) -> Loopback:
        if self.interface == "slcan":
            if self.channel:
                raise TransportOpenError(
                    f"can: slcan channel {self.channel!r} is an adapter on a real bus; its echo "
                    "peer is a board on that bus (use --port / --external-peer)")
            from bench.transports.pty import LinkedPty

            pty = LinkedPty("slcan", relay="process")
            bus = {"sleep_after_open": 0, **self.bus_options}  # a pty needs no settling time
            return Loopback(dataclasses.replace(self, channel=pty.a_path, bus_options=bus),
                            dataclasses.replace(self, channel=pty.b_path, bus_options=bus),
                            pty=pty)
        if self.interface == "virtual":  # python-can's virtual bus lives inside one process
            ch = self.channel or f"link-test-{os.getpid()}-{time.monotonic_ns()}"
            same = dataclasses.replace(self, channel=ch)
            return Loopback(same, same, in_process=True)
        return Loopback(self, self)  # e.g. socketcan on vcan0: a peer on the same channel


@dataclass(frozen=True)
class InprocOptions(TransportOptions):
    """Two queues in one process (tests, link checks)."""

    transport: ClassVar[str] = "inproc"
    factory: ClassVar[str] = "bench.transports.inproc:InprocTransport"
    carries_bytes: ClassVar[bool] = True
    summary: ClassVar[str] = "a pair of queues inside one process, frames still packed"

    channel: str = option("default", "str", "the name both ends meet by")

    def loopback(self) -> Loopback:
        same = dataclasses.replace(self, channel=f"link-test-{time.monotonic_ns()}")
        return Loopback(same, same, in_process=True)


OPTIONS: dict[str, type[TransportOptions]] = {
    o.transport: o for o in (SerialOptions, ZenohOptions, CanOptions, InprocOptions)}
if tuple(OPTIONS) != TRANSPORT_NAMES:   # pragma: no cover - a declaration out of step
    raise AssertionError(f"bench.transports.names lists {TRANSPORT_NAMES}, the options declare "
                         f"{tuple(OPTIONS)}")
BYTE_TRANSPORTS: tuple[str, ...] = tuple(n for n, o in OPTIONS.items() if o.carries_bytes)


def options_class(name: str) -> type[TransportOptions]:
    try:
        return OPTIONS[name]
    except KeyError:
        raise TransportOpenError(f"unknown transport {name!r}; known transports: "
                                 f"{', '.join(TRANSPORT_NAMES)}") from None


def parse_options(name: str, mapping: Mapping[str, Any], where: str = "transport"
                  ) -> TransportOptions:
    """A scenario's transport table -> that transport's options (TransportOptionError, a
    UserInputError, names ``where.key`` for an unknown or bad key)."""
    return options_class(name).from_mapping(mapping, where)


def resolve(cls: type[TransportOptions], options: Optional[TransportOptions],
            keywords: Mapping[str, Any]) -> TransportOptions:
    """A transport constructor's options: an options object, or keywords checked into one."""
    if options is None:
        return cls.from_mapping(keywords)
    if not isinstance(options, cls):
        raise TransportOptionError(f"{cls.transport}: options are a {type(options).__name__}, "
                                   f"expected {cls.__name__}")
    if keywords:
        raise TransportOptionError(f"{cls.transport}: give options or keywords "
                                   f"({', '.join(keywords)}), not both")
    return options


# -- command line --------------------------------------------------------------------------------
def _dest(flag: str) -> str:
    return flag.lstrip("-").replace("-", "_")


def _flags() -> dict[str, list[tuple[str, str, Spec]]]:
    """flag -> [(transport, option name, spec)] in declaration order."""
    out: dict[str, list[tuple[str, str, Spec]]] = {}
    for name, cls in OPTIONS.items():
        for key, spec in cls.specs().items():
            if spec.flag:
                out.setdefault(spec.flag, []).append((name, key, spec))
    return out


def _arg_type(flag: str, spec: Spec):
    from bench.values import ValueTextError, parse_int

    def convert(text: str):
        try:
            value = parse_int(text, flag) if spec.kind == "int" else text
            return _check_value(flag, spec, value)
        except (ValueTextError, TransportOptionError) as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix(f"{flag}: ")) from None
    convert.__name__ = "integer" if spec.kind == "int" else "value"
    return convert


def _assignment(text: str):
    from bench.values import ValueTextError, parse_assignment, parse_literal

    try:
        key, value = parse_assignment(text, "--can-option", example="KEY=VALUE")
        return key, parse_literal(value, f"--can-option {key}")
    except ValueTextError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_transport_arguments(parser: argparse.ArgumentParser) -> None:
    """--transport and every transport's flags (one flag may serve several transports)."""
    g = parser.add_argument_group("transport")
    g.add_argument("--transport", required=True, choices=TRANSPORT_NAMES,
                   help="the medium to test")
    for flag, users in _flags().items():
        spec = users[0][2]
        if any(s.kind != spec.kind for _, _, s in users):  # pragma: no cover - declaration bug
            raise AssertionError(f"{flag}: options of different kinds share it")
        defaults = {n: OPTIONS[n].__dataclass_fields__[k].default for n, k, _ in users}
        text = "; ".join(
            f"{n}: {s.help}" + (f" (default {defaults[n]})" if defaults[n] not in
                                (None, dataclasses.MISSING) else "") for n, _, s in users)
        if flag == _PORT_ALIAS[0]:
            text += f"; {_PORT_ALIAS[1]}: same as --{_PORT_ALIAS[2]}"
        text = text.replace("%", "%%")
        if spec.kind == "bool":
            g.add_argument(flag, action="store_true", default=None, help=text)
        elif spec.kind == "table":
            g.add_argument(flag, action="append", type=_assignment, default=[],
                           metavar="KEY=VALUE", help=text + " (repeatable)")
        else:
            g.add_argument(flag, type=_arg_type(flag, spec), default=None,
                           choices=spec.choices or None, help=text, metavar=spec.metavar)


# can: --port names the adapter's channel too (one flag for "the thing plugged in")
_PORT_ALIAS = ("--port", "can", "channel")


def options_from_args(args: argparse.Namespace) -> TransportOptions:
    """The chosen transport's options from parsed arguments (flags not given keep defaults)."""
    cls = OPTIONS[args.transport]
    values: dict[str, Any] = {}
    for key, spec in cls.specs().items():
        if not spec.flag:
            continue
        value = getattr(args, _dest(spec.flag), None)
        if spec.kind == "table":
            table: dict = {}
            for k, v in value or ():
                if k in table:
                    raise TransportOptionError(f"{spec.flag} {k} given twice")
                table[k] = v
            value = table or None
        if value is not None:
            values[key] = value
    flag, name, key = _PORT_ALIAS
    if name == args.transport and key not in values and getattr(args, _dest(flag), None):
        values[key] = getattr(args, _dest(flag))
    return cls.from_mapping(values, args.transport)


def option_argv(opts: TransportOptions) -> list[str]:
    """Command-line flags giving ``opts`` (the inverse of options_from_args), for a child peer."""
    argv = ["--transport", opts.transport]
    for f in dataclasses.fields(opts):
        spec = f.metadata["spec"]
        value = getattr(opts, f.name)
        if value is None or value == f.default or (f.default_factory is not dataclasses.MISSING
                                                    and value == f.default_factory()):
            continue
        if not spec.flag:
            raise TransportOpenError(f"{opts.transport}.{f.name} has no command-line flag")
        if spec.kind == "bool":
            argv += [spec.flag] if value else []
        elif spec.kind == "table":
            for k, v in value.items():
                argv += [spec.flag, f"{k}={str(v).lower() if isinstance(v, bool) else v}"]
        else:
            argv += [spec.flag, str(value)]
    return argv
