"""Packets on a byte stream: COBS(payload + CRC-16) followed by a 0x00 delimiter.

The CRC is CRC-16/IBM-3740 ("CCITT-FALSE", see protocols.crc16) over the payload, appended
big-endian. PacketDecoder.feed() never raises: every bad packet is counted in ``errors`` by kind
and the decoder resynchronises on the next 0x00.

Error kinds, checked in this order:
    oversized  more than max_encoded bytes without a delimiter (the rest up to the next 0x00
               is dropped, counted once), or decoding to more than max_payload + 2 bytes
    cobs       a COBS code byte runs past the delimiter (bytes lost or corrupted)
    truncated  decodes to fewer than 2 + 2 bytes (frame header + CRC)
    crc        CRC mismatch
    version    good CRC but the payload's first byte is not the protocol version
"""

from __future__ import annotations

from protocols import cobs
from protocols.crc16 import crc16
from protocols.frames import HEADER_SIZE, PROTOCOL_VERSION

DELIMITER = 0
CRC_SIZE = 2
MAX_PAYLOAD = 256
ERROR_KINDS = ("oversized", "cobs", "truncated", "crc", "version")


def max_packet_size(payload_size: int) -> int:
    """Worst-case bytes on the wire for a payload, delimiter included."""
    return cobs.max_encoded_size(payload_size + CRC_SIZE) + 1


def encode_packet(payload: bytes) -> bytes:
    """COBS(payload + CRC-16 big-endian) + b"\\x00"."""
    payload = bytes(payload)
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    crc = crc16(payload)
    return cobs.encode(payload + bytes((crc >> 8, crc & 0xFF))) + b"\x00"


class PacketDecoder:
    """Incremental decoder: ``feed(bytes) -> list of payloads``; ``errors`` counts bad packets.

    ``check_version=False`` accepts payloads whatever their first byte (framing only).
    """

    def __init__(self, max_payload: int = MAX_PAYLOAD, check_version: bool = True,
                 version: int = PROTOCOL_VERSION):
        self.max_payload = max_payload
        self.max_encoded = cobs.max_encoded_size(max_payload + CRC_SIZE)
        self.check_version = check_version
        self.version = version
        self.min_decoded = (HEADER_SIZE if check_version else 1) + CRC_SIZE
        self.errors = {k: 0 for k in ERROR_KINDS}
        self.packets = 0
        self._buf = bytearray()
        self._discarding = False

    @property
    def error_count(self) -> int:
        return sum(self.errors.values())

    @property
    def buffered(self) -> int:
        return len(self._buf)

    def reset(self) -> None:
        self._buf.clear()
        self._discarding = False

    def feed(self, data) -> list[bytes]:
        data = bytes(data)
        out: list[bytes] = []
        start = 0
        find = data.find
        while True:
            z = find(b"\x00", start)
            if z < 0:
                if not self._discarding and start < len(data):
                    self._buf += data[start:]
                    if len(self._buf) > self.max_encoded:
                        self.errors["oversized"] += 1
                        self._buf.clear()
                        self._discarding = True
                return out
            chunk = data[start:z]
            start = z + 1
            if self._discarding:  # tail of an oversized packet
                self._discarding = False
                continue
            if self._buf:
                self._buf += chunk
                chunk = bytes(self._buf)
                self._buf.clear()
            if chunk:
                payload = self._packet(chunk)
                if payload is not None:
                    out.append(payload)

    def _packet(self, chunk: bytes):
        if len(chunk) > self.max_encoded:
            self.errors["oversized"] += 1
            return None
        try:
            raw = cobs.decode(chunk)
        except cobs.CobsError:
            self.errors["cobs"] += 1
            return None
        if len(raw) > self.max_payload + CRC_SIZE:
            self.errors["oversized"] += 1
            return None
        if len(raw) < self.min_decoded:
            self.errors["truncated"] += 1
            return None
        if crc16(raw) != 0:  # the CRC of payload + its big-endian CRC is 0
            self.errors["crc"] += 1
            return None
        if self.check_version and raw[0] != self.version:
            self.errors["version"] += 1
            return None
        self.packets += 1
        return raw[:-CRC_SIZE]
