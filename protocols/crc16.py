"""CRC-16/IBM-3740, better known as CRC-16/CCITT-FALSE.

Width 16, polynomial 0x1021, init 0xFFFF, no reflection, no final XOR; check value
crc16(b"123456789") == 0x29B1. Appended big-endian, a packet followed by its CRC has CRC 0.
"""

from __future__ import annotations

import binascii

POLY = 0x1021
INIT = 0xFFFF


def _table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ POLY) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


TABLE = _table()


def crc16_reference(data: bytes, crc: int = INIT) -> int:
    """Table-driven reference implementation (the C side does the same)."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ TABLE[(crc >> 8) ^ b]
    return crc


def crc16(data: bytes, crc: int = INIT) -> int:
    """Same CRC via the standard library's C implementation (binascii.crc_hqx computes this
    polynomial, unreflected, from a given initial value); tests hold it equal to the reference."""
    return binascii.crc_hqx(data, crc)
