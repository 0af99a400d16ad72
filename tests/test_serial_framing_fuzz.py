"""Fuzz the packet decoders (Python, and C under ASan/UBSan) with a fixed seed and a bounded run:
random bytes, bit flips, truncation, oversized and wrong-version packets, interleaved with good
packets. The decoder must never raise or hang, must count every injected error by its kind, and
must deliver every good packet that follows a delimiter."""

from __future__ import annotations

import random
import shutil
import subprocess
from pathlib import Path

import pytest

from protocols import codec, cobs, frames
from protocols.crc16 import crc16
from protocols.serial_framing import ERROR_KINDS, PacketDecoder, encode_packet

SEED = 1234
ROUNDS = 3000
ROOT = Path(__file__).resolve().parents[1]


def good_payload(rng: random.Random, seq: int) -> bytes:
    values = {n: 0 for n in codec.signals("sensors")}
    for name in values:
        lo, hi = codec.signal_range("sensors", name)
        values[name] = rng.randint(int(lo), int(hi))
    values["seq"] = seq
    return frames.pack(codec.encode("sensors", values))


def with_crc(p: bytes) -> bytes:
    c = crc16(p)
    return p + bytes((c >> 8, c & 0xFF))


def nonzero(rng: random.Random, n: int) -> bytes:
    return rng.randbytes(n).replace(b"\x00", b"\x01")


def corrupt(rng: random.Random, pkt: bytes, payload: bytes) -> tuple[bytes, str | None]:
    """A damaged packet (delimiter included) and the error kind it must produce, or None when
    the kind depends on where the damage fell (then only "some error" is asserted)."""
    choice = rng.randrange(6)
    body = bytearray(pkt[:-1])
    codes, pos = set(), 0
    while pos < len(body):
        codes.add(pos)
        pos += body[pos]
    after_last_code = len(body) - 1 - max(codes)
    if choice == 1 and after_last_code == 0:
        choice = 0
    if choice == 0:  # flip one bit of a COBS data byte: the structure holds, the CRC fails
        i = rng.choice([i for i in range(len(body)) if i not in codes])
        bit = rng.choice([b for b in range(8) if body[i] ^ (1 << b)])
        body[i] ^= 1 << bit
        return bytes(body) + b"\x00", "crc"
    if choice == 1:  # lose bytes after the last COBS code: it runs past the delimiter
        return bytes(body[:-rng.randint(1, min(8, after_last_code))]) + b"\x00", "cobs"
    if choice == 2:  # a short, well-formed fragment
        return cobs.encode(bytes(rng.randint(1, 255) for _ in range(rng.randint(0, 2)))) \
            + b"\x00", "truncated"
    if choice == 3:  # runaway: no delimiter for a long time
        return nonzero(rng, rng.randint(300, 2000)) + b"\x00", "oversized"
    if choice == 4:  # a good CRC on a payload of another protocol version
        v = rng.choice([x for x in range(256) if x != frames.PROTOCOL_VERSION])
        return cobs.encode(with_crc(bytes([v]) + payload[1:])) + b"\x00", "version"
    # random noise of any kind, delimited
    noise = nonzero(rng, rng.randint(1, 120))
    return noise + b"\x00", None


def build_stream(seed=SEED, rounds=ROUNDS):
    rng = random.Random(seed)
    parts, want, expect = [], [], {k: 0 for k in ERROR_KINDS}
    unknown = 0
    for seq in range(rounds):
        payload = good_payload(rng, seq)
        pkt = encode_packet(payload)
        if rng.random() < 0.4:
            bad, kind = corrupt(rng, pkt, payload)
            parts.append(bad)
            if kind is None:
                unknown += 1
            else:
                expect[kind] += 1
        parts.append(pkt)
        want.append(payload)
    return b"".join(parts), want, expect, unknown


@pytest.mark.timeout(120)
def test_python_decoder_fuzz():
    stream, want, expect, unknown = build_stream()
    rng = random.Random(SEED + 1)
    dec = PacketDecoder()
    got = []
    pos = 0
    while pos < len(stream):  # random chunk sizes, as a serial port delivers them
        n = rng.randint(1, 300)
        got += dec.feed(stream[pos:pos + n])
        pos += n
    # random noise may, with probability ~2^-16 per packet, pass the CRC; with this seed none do
    assert got == want
    # every deliberate error is counted under its kind; random noise adds at most one error each
    for kind in ERROR_KINDS:
        assert expect[kind] <= dec.errors[kind], kind
    assert sum(dec.errors.values()) - sum(expect.values()) <= unknown
    assert dec.errors["oversized"] == expect["oversized"]  # noise is shorter than the limit
    assert dec.errors["version"] == expect["version"]  # noise passing the CRC: ~2^-16 each
    assert dec.errors["crc"] >= expect["crc"] > 0 and expect["oversized"] > 0
    assert dec.buffered == 0


@pytest.mark.timeout(60)
def test_python_decoder_survives_pure_noise_bounded():
    rng = random.Random(SEED + 2)
    dec = PacketDecoder()
    for _ in range(200):
        dec.feed(rng.randbytes(rng.randint(0, 2000)))
        assert dec.buffered <= dec.max_encoded
    p = frames.pack([])
    assert dec.feed(b"\x00" + encode_packet(p)) == [p]


@pytest.mark.timeout(60)
def test_frames_unpack_random_payloads_only_raise_frame_error():
    rng = random.Random(SEED + 3)
    good = good_payload(rng, 0)
    for _ in range(5000):
        data = bytearray(good) if rng.random() < 0.5 else bytearray(
            rng.randbytes(rng.randint(0, 120)))
        for _ in range(rng.randint(0, 3)):
            if data:
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        if rng.random() < 0.3 and data:
            del data[rng.randrange(len(data)):]
        try:
            msgs = frames.unpack(bytes(data))
            codec.decode(msgs)
        except frames.FrameError:
            pass  # DecodeError is a FrameError: every failure is a clean, named error


C_FUZZ = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "brp_framing.h"
#include "brp_messages.h"

/* stdin: a stream fed byte by byte to the decoder; prints the good frames and the error counts
 * by kind. With any argument, first also fuzzes brp_frame_unpack and every kind's decoder with
 * random payloads (only memory safety is checked there: ASan/UBSan abort on a fault). */
int main(int argc, char **argv)
{
    static uint8_t stream[1 << 22];
    static brp_decoder_t d;
    size_t n = fread(stream, 1, sizeof stream, stdin), i;
    int random_phase = argc > 1;
    unsigned long good = 0;
    int k;
    (void)argv;
    brp_decoder_init(&d, 1, BRP_PROTOCOL_VERSION);
    for (i = 0; i < n && !random_phase; i++) {
        if (brp_decoder_push(&d, stream[i]) == 1) {
            brp_msg_t msgs[32];
            size_t m = 0;
            if (brp_frame_unpack(BRP_PROTOCOL_VERSION, d.payload, d.payload_len, msgs, 32,
                                 &m) == BRP_OK)
                good++;
        }
    }
    /* then (with an argument) random payloads straight into the frame and message decoders */
    if (random_phase) {
        uint32_t x = 2463534242u;
        uint8_t buf[160];
        long it;
        brp_sensors_t s;
        brp_actuators_t a;
        brp_telemetry_t t;
        brp_control_t c;
        static const uint16_t ids[] = {0x010, 0x011, 0x012, 0x013, 0x014, 0x100, 0x101, 0x200,
                                       0x201, 0x202, 0x203, 0x204, 0x205, 0x206, 0x207, 0x20f,
                                       0x300, 0x301, 0x30f};
        for (it = 0; it < 200000L; it++) {
            brp_msg_t msgs[32];
            size_t m = 0, len, j;
            int packed;
            x ^= x << 13; x ^= x >> 17; x ^= x << 5;
            len = x % sizeof buf;
            for (j = 0; j < len; j++) {
                x ^= x << 13; x ^= x >> 17; x ^= x << 5;
                buf[j] = (uint8_t)x;
            }
            if (len >= 2) {
                buf[0] = BRP_PROTOCOL_VERSION;
                buf[1] = (uint8_t)(buf[1] % 12u);
            }
            (void)brp_frame_unpack(BRP_PROTOCOL_VERSION, buf, len, msgs, 32, &m);
            /* well-formed message lists of known and unknown ids, right and wrong lengths */
            m = x % 12u;
            for (j = 0; j < m; j++) {
                x ^= x << 13; x ^= x >> 17; x ^= x << 5;
                msgs[j].id = (x & 0x100u) ? ids[(x >> 9) % (sizeof ids / sizeof ids[0])]
                                          : (uint16_t)((x >> 9) & 0x7ffu);
                msgs[j].dlc = (uint8_t)((x & 0x3u) ? (x >> 20) % 9u : 8u);
                memcpy(msgs[j].data, &x, 4);
                memcpy(msgs[j].data + 4, buf, 4);
            }
            good += (brp_sensors_decode(&s, msgs, m) == BRP_OK);
            good += (brp_actuators_decode(&a, msgs, m) == BRP_OK);
            good += (brp_telemetry_decode(&t, msgs, m) == BRP_OK);
            good += (brp_control_decode(&c, msgs, m) == BRP_OK);
            packed = brp_frame_pack(BRP_PROTOCOL_VERSION, msgs, m, buf, sizeof buf);
            if (packed > 0)
                good += (brp_frame_unpack(BRP_PROTOCOL_VERSION, buf, (size_t)packed, msgs, 32,
                                          &m) == BRP_OK);
        }
        printf("random-ok=%lu\n", good);
        return 0;
    }
    printf("%lu", good);
    for (k = 0; k < BRP_PKT_NKINDS; k++)
        printf(" %s=%lu", brp_pkt_error_names[k], (unsigned long)d.errors[k]);
    printf("\n");
    return 0;
}
"""


@pytest.mark.timeout(240)
def test_c_decoder_fuzz_under_sanitizers(tmp_path):
    if shutil.which("gcc") is None:
        pytest.fail("gcc is required")
    src = tmp_path / "fuzz.c"
    src.write_text(C_FUZZ)
    exe = tmp_path / "fuzz"
    c_dir = ROOT / "protocols" / "c"
    res = subprocess.run(
        ["gcc", "-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-Werror",
         "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-I", str(c_dir),
         str(c_dir / "brp_framing.c"), str(c_dir / "brp_messages.c"), str(src),
         "-o", str(exe)],
        capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    stream, want, expect, _unknown = build_stream(seed=SEED + 4, rounds=1500)
    py = PacketDecoder()
    py_good = py.feed(stream)
    assert py_good == want
    res = subprocess.run([str(exe), "random"], input=b"", capture_output=True, timeout=120)
    assert res.returncode == 0, res.stderr.decode()[-2000:]  # sanitizers abort on any fault
    assert int(res.stdout.decode().split("=")[1]) > 0  # some random lists did decode
    res = subprocess.run([str(exe)], input=stream, capture_output=True, timeout=120)
    assert res.returncode == 0, res.stderr.decode()[-2000:]
    fields = res.stdout.decode().split()
    assert int(fields[0]) == len(want)
    c_errors = dict(f.split("=") for f in fields[1:])
    assert {k: int(v) for k, v in c_errors.items()} == py.errors  # same counts, kind by kind
    for kind in ERROR_KINDS:
        assert py.errors[kind] >= expect[kind]
