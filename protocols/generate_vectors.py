"""Shared test vectors (protocols/vectors/*.json), rendered from the spec.

Message bytes come from cantools (an implementation independent of protocols.codec), so the
Python codec, the C codec and cantools must all agree on them. Frame and serial vectors come from
the Python framing; the C framing must reproduce them byte for byte, error kinds included.
Everything is seeded: regeneration is deterministic.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import cantools

from protocols import cobs, frames, serial_framing
from protocols.crc16 import crc16
from protocols.spec import KINDS, Message, Spec

VEC_DIR = Path(__file__).resolve().parent / "vectors"
SEED = 20160101


def _phys(s, raw: int):
    return raw if not s.scaled else raw * s.scale + s.offset


def _raw_cases(m: Message, rng: random.Random):
    yield "zero", {s.name: min(max(0, s.raw_min), s.raw_max) for s in m.signals}
    yield "min", {s.name: s.raw_min for s in m.signals}
    yield "max", {s.name: s.raw_max for s in m.signals}
    for i in range(3):
        yield f"random{i}", {s.name: rng.randint(s.raw_min, s.raw_max) for s in m.signals}


def _db(spec: Spec):
    return cantools.database.load_string(spec.dbc_text, database_format="dbc")


def _dumps(obj) -> str:
    return json.dumps(obj, indent=1, sort_keys=False) + "\n"


def render(spec: Spec) -> dict[Path, str]:
    db = _db(spec)
    rng = random.Random(SEED)
    # ---- messages
    vectors, invalid = [], []
    for m in spec.messages:
        cm = db.get_message_by_name(m.name)
        for case, raw in _raw_cases(m, rng):
            data = cm.encode(raw, scaling=False, strict=True)
            vectors.append({"message": m.name, "id": m.frame_id, "kind": m.kind, "case": case,
                            "data": data.hex(), "raw": raw,
                            "values": {s.name: _phys(s, raw[s.name]) for s in m.signals}})
        good = bytes.fromhex(vectors[-1]["data"])
        invalid.append({"message": m.name, "id": m.frame_id, "error": "length",
                        "data": good[:-1].hex()})
        invalid.append({"message": m.name, "id": m.frame_id, "error": "length",
                        "data": (good + b"\x00").hex()})
        for s in m.signals:
            if s.raw_max < s.type_max:
                raw = dict(vectors[-1]["raw"])
                raw[s.name] = s.raw_max + 1
                data = cm.encode(raw, scaling=False, strict=False)
                invalid.append({"message": m.name, "id": m.frame_id, "error": "range",
                                "signal": s.name, "raw": s.raw_max + 1, "data": data.hex()})
            if s.raw_min > s.type_min:
                raw = dict(vectors[-1]["raw"])
                raw[s.name] = s.raw_min - 1
                data = cm.encode(raw, scaling=False, strict=False)
                invalid.append({"message": m.name, "id": m.frame_id, "error": "range",
                                "signal": s.name, "raw": s.raw_min - 1, "data": data.hex()})
    messages = {"about": "bytes <-> values for every message of protocols/brachiator.dbc; "
                         "raw = integers on the wire, values = raw * scale + offset",
                "protocol_version": spec.protocol_version, "vectors": vectors,
                "invalid": invalid}

    # ---- frames
    fvec = []

    def frame(kind, case, raws: dict[str, dict]):
        msgs, raw_all, values = [], {}, {}
        for m in (spec.by_kind(kind) if kind != "control" else [spec.message(case)]):
            raw = raws[m.name]
            msgs.append((m.frame_id, db.get_message_by_name(m.name).encode(
                raw, scaling=False, strict=True)))
            raw_all.update(raw)
            values.update({s.name: _phys(s, raw[s.name]) for s in m.signals})
        if kind == "control":
            values["message"] = case
        payload = frames.pack(msgs)
        fvec.append({"kind": kind, "case": case, "values": values, "raw": raw_all,
                     "msgs": [[cid, d.hex()] for cid, d in msgs], "payload": payload.hex(),
                     "packet": serial_framing.encode_packet(payload).hex()})

    for kind in KINDS:
        ms = spec.by_kind(kind)
        if kind == "control":
            for m in ms:
                frame(kind, m.name, {m.name: {s.name: rng.randint(s.raw_min, s.raw_max)
                                              for s in m.signals}})
            continue
        frame(kind, "max", {m.name: {s.name: s.raw_max for s in m.signals} for m in ms})
        frame(kind, "min", {m.name: {s.name: s.raw_min for s in m.signals} for m in ms})
        for i in range(2):
            frame(kind, f"random{i}", {m.name: {s.name: rng.randint(s.raw_min, s.raw_max)
                                                for s in m.signals} for m in ms})
    good = bytes.fromhex(fvec[0]["payload"])
    finvalid = [
        {"error": "truncated", "payload": good[:1].hex()},
        {"error": "version", "payload": (bytes([good[0] + 1]) + good[1:]).hex()},
        {"error": "truncated", "payload": good[:-1].hex()},
        {"error": "truncated", "payload": good[:3].hex()},
        {"error": "length", "payload": (good + b"\x00").hex()},
        {"error": "length", "payload": bytes([good[0], 1, 0x09, 0x00] + [0] * 9).hex()},
    ]
    for v in finvalid:
        try:
            frames.unpack(bytes.fromhex(v["payload"]))
        except frames.FrameError as exc:
            assert exc.kind == v["error"], (v, exc.kind)
        else:
            raise AssertionError(f"frame vector {v} does not fail")
    frames_json = {"about": "frame payloads (version, count, id<<4|dlc + data per message) and "
                            "their serial packets (COBS(payload + CRC-16/IBM-3740) 0x00)",
                   "vectors": fvec, "invalid": finvalid}

    # ---- serial streams
    streams = []
    pk = [bytes.fromhex(v["packet"]) for v in fvec]
    payloads = [bytes.fromhex(v["payload"]) for v in fvec]

    def stream(name, data: bytes, want_payloads: list[bytes], want_errors: dict[str, int]):
        dec = serial_framing.PacketDecoder()
        got = dec.feed(data)
        errors = {k: want_errors.get(k, 0) for k in serial_framing.ERROR_KINDS}
        assert got == want_payloads and dec.errors == errors, (name, dec.errors, errors)
        streams.append({"name": name, "stream": data.hex(),
                        "payloads": [p.hex() for p in want_payloads], "errors": errors})

    def with_crc(payload: bytes) -> bytes:
        c = crc16(payload)
        return payload + bytes((c >> 8, c & 0xFF))

    p0, p1 = pk[0], pk[1]
    stream("two_frames", p0 + p1, payloads[:2], {})
    stream("all_frames", b"".join(pk), payloads, {})
    stream("idle_delimiters", b"\x00\x00\x00" + p0 + b"\x00\x00", payloads[:1], {})
    # a flipped bit in a data byte (not a COBS code byte, never turning into 0x00)
    enc = bytearray(p0)
    idx, pos = set(), 0
    while pos < len(enc) - 1:
        idx.add(pos)
        pos += enc[pos]
    flip = next(i for i in range(5, len(enc) - 1) if i not in idx and enc[i] ^ 0x10)
    enc[flip] ^= 0x10
    stream("bit_flip", bytes(enc) + p1, payloads[1:2], {"crc": 1})
    # bytes lost from the end of a packet: the last COBS code runs past the delimiter
    stream("lost_tail", p0[:-4] + b"\x00" + p1, payloads[1:2], {"cobs": 1})
    stream("short_fragment", cobs.encode(b"\x01\x05") + b"\x00" + p1, payloads[1:2],
           {"truncated": 1})
    stream("oversized", bytes([0x55] * 300) + b"\x00" + p1, payloads[1:2], {"oversized": 1})
    too_long = bytes([7] * 100) + b"\x00" + bytes([7] * 156)  # 257-byte payload, fits encoded
    stream("decoded_too_long", cobs.encode(with_crc(too_long)) + b"\x00" + p1, payloads[1:2],
           {"oversized": 1})
    wrong = bytes([payloads[0][0] + 1]) + payloads[0][1:]
    stream("wrong_version", cobs.encode(with_crc(wrong)) + b"\x00" + p1, payloads[1:2],
           {"version": 1})
    for n in (252, 253, 254, 256):  # around the 254-byte COBS block
        big = bytes([spec.protocol_version]) + bytes((i % 255) + 1 for i in range(n - 1))
        stream(f"payload_{n}", serial_framing.encode_packet(big) + p1, [big, payloads[1]], {})
    stream("garbage_then_frame", bytes([0x05, 0x41, 0x42, 0x43, 0x44]) + b"\x00" + p1,
           payloads[1:2], {"crc": 1})
    every = (bytes(enc) + p0[:-4] + b"\x00" + cobs.encode(b"\x01\x05") + b"\x00"
             + bytes([0x55] * 300) + b"\x00" + cobs.encode(with_crc(wrong)) + b"\x00" + p1)
    stream("every_error", every, payloads[1:2],
           {"crc": 1, "cobs": 1, "truncated": 1, "oversized": 1, "version": 1})
    serial_json = {"about": "byte streams fed to a fresh PacketDecoder: the payloads it must "
                            "return and the errors it must count, by kind",
                   "max_payload": serial_framing.MAX_PAYLOAD, "streams": streams}
    return {VEC_DIR / "messages.json": _dumps(messages), VEC_DIR / "frames.json":
            _dumps(frames_json), VEC_DIR / "serial.json": _dumps(serial_json)}
