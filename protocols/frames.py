"""Frame payloads for byte transports, and regrouping of a CAN message stream.

Payload layout (little-endian)::

    version:u8  count:u8  { id_dlc:u16  data[dlc] } * count      id_dlc = can_id << 4 | dlc

``can_id`` is a standard 11-bit CAN id, ``dlc`` 0..8: a message costs 2 + dlc bytes. On CAN
each message is its own CAN frame; FrameAssembler regroups them, closing a group on its kind's
closing message (SENSOR_SYNC, ACTUATOR_SYNC, TELEM_STATE; every control message stands alone).
"""

from __future__ import annotations

import struct

from protocols import codec
from protocols.errors import DecodeError, FrameError

Msg = tuple[int, bytes]
PROTOCOL_VERSION: int = codec.PROTOCOL_VERSION
HEADER_SIZE = 2
MSG_OVERHEAD = 2
MAX_DLC = 8
MAX_MESSAGES = 255
MAX_ID = 0x7FF

_H = struct.Struct("<H")
_HDR = struct.Struct("<BB")


def pack(msgs) -> bytes:
    """One payload holding ``msgs`` (a sequence of (can_id, data))."""
    parts = [b""]
    n = 0
    append = parts.append
    hpack = _H.pack
    for cid, data in msgs:
        dlc = len(data)
        if dlc > MAX_DLC or not 0 <= cid <= MAX_ID:
            raise FrameError(f"message {cid!r}: id must be 0..0x7ff and data at most 8 bytes "
                             f"(got {dlc})", "length")
        append(hpack((cid << 4) | dlc))
        append(bytes(data))
        n += 1
    if n > MAX_MESSAGES:
        raise FrameError(f"{n} messages in one frame, at most {MAX_MESSAGES}", "length")
    parts[0] = _HDR.pack(PROTOCOL_VERSION, n)
    return b"".join(parts)


def _kind_layouts() -> dict:
    """kind -> (header, ((id_dlc bytes, encoder), ...), payload size) of every grouped kind: a
    frame of it always holds the same messages, in id order, each of its DBC length."""
    out = {}
    for kind, names in codec.KIND_MESSAGES.items():
        if kind == "control":
            continue
        parts = tuple((_H.pack(codec.MESSAGES[n][0] << 4 | codec.MESSAGES[n][1]), codec._ENC[n])
                      for n in names)
        size = HEADER_SIZE + sum(MSG_OVERHEAD + codec.MESSAGES[n][1] for n in names)
        out[kind] = (_HDR.pack(PROTOCOL_VERSION, len(names)), parts, size)
    return out


def encode(kind: str, values: dict) -> bytes:
    """``pack(codec.encode(kind, values))``, the same bytes, in one step: the message headers of
    the grouped kinds are fixed, so only the signals are packed. Anything unusual (a control
    frame, a value that does not encode) takes the two-step path and its errors."""
    layout = _LAYOUTS.get(kind)
    if layout is not None:
        header, parts, size = layout
        try:
            out = b"".join([header, *[x for head, enc in parts for x in (head, enc(values))]])
        except Exception:  # noqa: BLE001 - the two-step path below raises the right error
            out = b""
        if len(out) == size:
            return out
    return pack(codec.encode(kind, values))


def unpack(payload) -> list[Msg]:
    """The messages of one payload; raises FrameError (``.kind`` says why)."""
    n = len(payload)
    if n < HEADER_SIZE:
        raise FrameError(f"frame of {n} bytes is shorter than its {HEADER_SIZE}-byte header",
                         "truncated")
    if payload[0] != PROTOCOL_VERSION:
        raise FrameError(f"frame protocol version {payload[0]}, expected {PROTOCOL_VERSION}",
                         "version")
    count = payload[1]
    payload = bytes(payload)
    out = []
    pos = HEADER_SIZE
    for i in range(count):
        if pos + MSG_OVERHEAD > n:
            raise FrameError(f"frame truncated in the header of message {i} of {count}",
                             "truncated")
        hd = payload[pos] | (payload[pos + 1] << 8)
        dlc = hd & 0xF
        if hd >> 4 > MAX_ID:  # 12 bits hold 0..0xfff; an 11-bit CAN id is what pack() takes
            raise FrameError(f"message {i} has id {hd >> 4:#x}, beyond the 11-bit 0x7ff", "range")
        if dlc > MAX_DLC:
            raise FrameError(f"message {i} (id {hd >> 4:#x}) has dlc {dlc} > 8", "length")
        end = pos + MSG_OVERHEAD + dlc
        if end > n:
            raise FrameError(f"frame truncated in the data of message {i} (id {hd >> 4:#x})",
                             "truncated")
        out.append((hd >> 4, payload[pos + MSG_OVERHEAD:end]))
        pos = end
    if pos != n:
        raise FrameError(f"{n - pos} bytes after the last of {count} messages", "length")
    return out


def kind_of(can_id: int) -> str:
    """"sensors" | "actuators" | "telemetry" | "control"; DecodeError for an unknown id."""
    return codec.kind_of(can_id)


def is_closing(can_id: int) -> bool:
    return can_id in _CLOSING


_LAYOUTS = _kind_layouts()
_CLOSING = set(codec.CLOSING_ID.values()) | {
    codec.message_id(n) for n in codec.KIND_MESSAGES["control"]}
_GROUP_SIZE = {k: len(v) for k, v in codec.KIND_MESSAGES.items()}
_KIND = {cid: codec.kind_of(cid) for cid in (codec.message_id(n) for n in codec.MESSAGES)}


class FrameAssembler:
    """Regroups a stream of CAN messages into frames.

    ``push(msg)`` returns ``(kind, msgs)`` when ``msg`` completes a frame, else None. A group
    that never sees all its messages before its closing one (a message lost on the bus), or that
    sees a message twice (its closing one lost), is dropped and counted in ``errors``;
    unknown ids are counted and ignored (a shared bus carries other traffic).
    """

    def __init__(self):
        self._pending: dict[str, dict[int, Msg]] = {k: {} for k in _GROUP_SIZE if k != "control"}
        self.errors = {"incomplete": 0, "unknown_id": 0}
        self.frames = 0

    def push(self, msg: Msg):
        cid = msg[0]
        kind = _KIND.get(cid)
        if kind is None:
            self.errors["unknown_id"] += 1
            return None
        if kind == "control":
            self.frames += 1
            return ("control", [msg])
        pending = self._pending[kind]
        if cid in pending:
            self.errors["incomplete"] += 1
            pending.clear()
        pending[cid] = msg
        if cid not in _CLOSING:
            return None
        group = list(pending.values())
        pending.clear()
        if len(group) != _GROUP_SIZE[kind]:
            self.errors["incomplete"] += 1
            return None
        self.frames += 1
        return (kind, group)

    def reset(self) -> None:
        for p in self._pending.values():
            p.clear()


__all__ = ["pack", "encode", "unpack", "kind_of", "is_closing", "FrameAssembler", "FrameError",
           "DecodeError", "PROTOCOL_VERSION"]
