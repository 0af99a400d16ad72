"""Consistent Overhead Byte Stuffing (Cheshire & Baker, 1999).

The encoding holds no 0x00 byte, so 0x00 can delimit packets; overhead is one byte per 254
(at least one). A final block of exactly 254 non-zero bytes is followed by a 0x01 code, as the C
encoder does, so both sides produce identical bytes.
"""

from __future__ import annotations


class CobsError(ValueError):
    pass


def encode(data: bytes) -> bytes:
    out = bytearray()
    for block in bytes(data).split(b"\x00"):
        while len(block) >= 254:
            out.append(0xFF)
            out += block[:254]
            block = block[254:]
        out.append(len(block) + 1)
        out += block
    return bytes(out)


def decode(enc: bytes) -> bytes:
    """Inverse of encode; CobsError if a code byte is 0 or runs past the end."""
    out = bytearray()
    n = len(enc)
    i = 0
    while i < n:
        code = enc[i]
        if code == 0:
            raise CobsError(f"zero byte at offset {i} inside a COBS block")
        j = i + code
        if j > n:
            raise CobsError(f"code {code} at offset {i} runs {j - n} bytes past the end")
        out += enc[i + 1:j]
        i = j
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def max_encoded_size(n: int) -> int:
    """Worst-case COBS size of n bytes (no delimiter)."""
    return n + 1 + n // 254
