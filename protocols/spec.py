"""The message database (brachiator.dbc) read with cantools into a plain model.

Only the generator and the tests use this module; the runtime codecs (Python and C) are generated
from it, so importing ``protocols.codec`` never parses the DBC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cantools

DBC_PATH = Path(__file__).with_name("brachiator.dbc")
KINDS = ("sensors", "actuators", "telemetry", "control")
MAX_DLC = 8  # classic CAN

_STRUCT = {(8, False): "B", (8, True): "b", (16, False): "H", (16, True): "h",
           (32, False): "I", (32, True): "i"}
_CTYPE = {(8, False): "uint8_t", (8, True): "int8_t", (16, False): "uint16_t",
          (16, True): "int16_t", (32, False): "uint32_t", (32, True): "int32_t"}


class SpecError(Exception):
    """The DBC breaks a rule the fast codecs rely on."""


@dataclass(frozen=True)
class Signal:
    name: str
    start_byte: int
    bits: int
    signed: bool
    scale: float
    offset: float
    minimum: float  # physical
    maximum: float
    unit: str
    comment: str
    choices: dict[int, str]

    @property
    def scaled(self) -> bool:
        return not (self.scale == 1 and self.offset == 0)

    @property
    def type_min(self) -> int:
        return -(1 << (self.bits - 1)) if self.signed else 0

    @property
    def type_max(self) -> int:
        return (1 << (self.bits - 1)) - 1 if self.signed else (1 << self.bits) - 1

    @property
    def raw_min(self) -> int:
        return max(self.type_min, math.ceil((self.minimum - self.offset) / self.scale - 1e-9))

    @property
    def raw_max(self) -> int:
        return min(self.type_max, math.floor((self.maximum - self.offset) / self.scale + 1e-9))

    @property
    def full_range(self) -> bool:
        """The DBC range is the whole integer type: the packer alone enforces it."""
        return self.raw_min == self.type_min and self.raw_max == self.type_max

    @property
    def struct_char(self) -> str:
        return _STRUCT[(self.bits, self.signed)]

    @property
    def ctype(self) -> str:
        return _CTYPE[(self.bits, self.signed)]


@dataclass(frozen=True)
class Message:
    name: str
    frame_id: int
    dlc: int
    kind: str
    closing: bool
    comment: str
    signals: tuple[Signal, ...] = field(default_factory=tuple)

    @property
    def struct_format(self) -> str:
        fmt, pos = "<", 0
        for s in self.signals:
            if s.start_byte > pos:
                fmt += f"{s.start_byte - pos}x"
            fmt += s.struct_char
            pos = s.start_byte + s.bits // 8
        if pos < self.dlc:
            fmt += f"{self.dlc - pos}x"
        return fmt


@dataclass(frozen=True)
class Spec:
    protocol_version: int
    messages: tuple[Message, ...]
    dbc_text: str

    def by_kind(self, kind: str) -> list[Message]:
        return [m for m in self.messages if m.kind == kind]

    def message(self, name: str) -> Message:
        for m in self.messages:
            if m.name == name:
                return m
        raise KeyError(name)


def _attr(obj, definitions, name):
    attrs = obj.dbc.attributes if obj.dbc else {}
    if name in attrs:
        return attrs[name].value
    return definitions[name].default_value


def load(path: Path = DBC_PATH) -> Spec:
    return load_text(Path(path).read_text(), str(path))


def load_text(text: str, path: str = "brachiator.dbc") -> Spec:
    db = cantools.database.load_string(text, database_format="dbc", strict=True)
    defs = db.dbc.attribute_definitions
    kinds = defs["FrameKind"].choices
    version = int(_attr(db, db.dbc.attribute_definitions, "ProtocolVersion"))
    messages = []
    for m in sorted(db.messages, key=lambda m: m.frame_id):
        where = f"{Path(path).name}: message {m.name}"
        if m.is_extended_frame or m.frame_id > 0x7FF:
            raise SpecError(f"{where}: only standard 11-bit ids are allowed")
        if m.length > MAX_DLC or m.is_fd:
            raise SpecError(f"{where}: classic CAN carries at most {MAX_DLC} bytes")
        kind_value = _attr(m, defs, "FrameKind")
        kind = kinds[kind_value] if isinstance(kind_value, int) else kind_value
        if kind not in KINDS:
            raise SpecError(f"{where}: FrameKind {kind!r} is not one of {KINDS}")
        sigs = []
        for s in sorted(m.signals, key=lambda s: s.start):
            sw = f"{where} signal {s.name}"
            aligned = s.start % 8 == 0 and (s.length, s.is_signed) in _STRUCT
            if s.byte_order != "little_endian" or not aligned:
                raise SpecError(f"{sw}: signals must be byte-aligned little-endian 8/16/32-bit")
            if s.is_float or s.is_multiplexer or s.multiplexer_ids:
                raise SpecError(f"{sw}: floats and multiplexing are not supported")
            if s.minimum is None or s.maximum is None:
                raise SpecError(f"{sw}: every signal needs a [min|max] range")
            sigs.append(Signal(
                name=s.name, start_byte=s.start // 8, bits=s.length, signed=s.is_signed,
                scale=float(s.scale) if s.scale != int(s.scale) else int(s.scale),
                offset=float(s.offset) if s.offset != int(s.offset) else int(s.offset),
                minimum=s.minimum, maximum=s.maximum, unit=s.unit or "",
                comment=s.comment or "",
                choices={int(k): str(v) for k, v in (s.choices or {}).items()}))
        for a, b in zip(sigs, sigs[1:]):
            if a.start_byte + a.bits // 8 > b.start_byte:
                raise SpecError(f"{where}: signals {a.name} and {b.name} overlap")
        messages.append(Message(name=m.name, frame_id=m.frame_id, dlc=m.length, kind=kind,
                                closing=bool(_attr(m, defs, "FrameClose")),
                                comment=m.comment or "", signals=tuple(sigs)))
    spec = Spec(protocol_version=version, messages=tuple(messages), dbc_text=text)
    _check_groups(spec)
    return spec


def _check_groups(spec: Spec) -> None:
    for kind in KINDS:
        msgs = spec.by_kind(kind)
        if not msgs:
            raise SpecError(f"no messages of kind {kind}")
        if kind == "control":
            if not all(m.closing for m in msgs):
                raise SpecError("every control message stands alone (FrameClose 1)")
            continue
        closing = [m.name for m in msgs if m.closing]
        if len(closing) != 1:
            raise SpecError(f"kind {kind} needs exactly one closing message, has {closing}")
        names: set[str] = set()
        for m in msgs:
            for s in m.signals:
                if s.name in names:
                    raise SpecError(f"kind {kind}: signal name {s.name} is used twice")
                names.add(s.name)
