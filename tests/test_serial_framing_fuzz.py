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

/* Three modes, all run under ASan/UBSan (which abort on any memory fault):
 *   (no argument) stdin is a byte stream fed byte by byte to the packet decoder; prints the
 *       number of good frames and the error counts by kind;
 *   frames: stdin is a list of payloads (u16 little-endian length, bytes); prints one line per
 *       payload: the brp_frame_unpack result, and for an accepted payload its messages
 *       (id:data in hex), for comparison with Python's frames.unpack;
 *   random: random message lists into every kind's decoder and the frame packer (memory
 *       safety only: the results are not checked here). */
static void frames_mode(void)
{
    static uint8_t buf[65536];
    static brp_msg_t msgs[BRP_MAX_MESSAGES];
    uint8_t len_le[2];
    while (fread(len_le, 1, 2, stdin) == 2) {
        size_t len = (size_t)len_le[0] | ((size_t)len_le[1] << 8), m = 0, j, b;
        int rc;
        if (fread(buf, 1, len, stdin) != len)
            exit(3);
        rc = brp_frame_unpack(BRP_PROTOCOL_VERSION, buf, len, msgs, BRP_MAX_MESSAGES, &m);
        if (rc != BRP_OK) {
            printf("%d\n", rc);
            continue;
        }
        printf("0");
        for (j = 0; j < m; j++) {
            printf(" %x:", (unsigned)msgs[j].id);
            for (b = 0; b < msgs[j].dlc; b++)
                printf("%02x", msgs[j].data[b]);
        }
        printf("\n");
    }
}

static void random_mode(void)
{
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
        size_t m, j;
        x ^= x << 13; x ^= x >> 17; x ^= x << 5;
        /* well-formed message lists of known and unknown ids, right and wrong lengths */
        m = x % 12u;
        for (j = 0; j < m; j++) {
            x ^= x << 13; x ^= x >> 17; x ^= x << 5;
            msgs[j].id = (x & 0x100u) ? ids[(x >> 9) % (sizeof ids / sizeof ids[0])]
                                      : (uint16_t)((x >> 9) & 0x7ffu);
            msgs[j].dlc = (uint8_t)((x & 0x3u) ? (x >> 20) % 9u : 8u);
            memcpy(msgs[j].data, &x, 4);
            memcpy(msgs[j].data + 4, &it, 4);
        }
        (void)brp_sensors_decode(&s, msgs, m);
        (void)brp_actuators_decode(&a, msgs, m);
        (void)brp_telemetry_decode(&t, msgs, m);
        (void)brp_control_decode(&c, msgs, m);
        (void)brp_frame_pack(BRP_PROTOCOL_VERSION, msgs, m, buf, sizeof buf);
    }
}

int main(int argc, char **argv)
{
    static uint8_t stream[1 << 22];
    static brp_decoder_t d;
    size_t n, i;
    unsigned long good = 0;
    int k;
    if (argc > 1 && strcmp(argv[1], "frames") == 0) {
        frames_mode();
        return 0;
    }
    if (argc > 1) {
        random_mode();
        return 0;
    }
    n = fread(stream, 1, sizeof stream, stdin);
    brp_decoder_init(&d, 1, BRP_PROTOCOL_VERSION);
    for (i = 0; i < n; i++) {
        if (brp_decoder_push(&d, stream[i]) == 1) {
            brp_msg_t msgs[32];
            size_t m = 0;
            if (brp_frame_unpack(BRP_PROTOCOL_VERSION, d.payload, d.payload_len, msgs, 32,
                                 &m) == BRP_OK)
                good++;
        }
    }
    printf("%lu", good);
    for (k = 0; k < BRP_PKT_NKINDS; k++)
        printf(" %s=%lu", brp_pkt_error_names[k], (unsigned long)d.errors[k]);
    printf("\n");
    return 0;
}
"""

# brp_frame_unpack's codes for the FrameError kinds of protocols.frames.unpack
C_FRAME_ERRORS = {-4: "truncated", -3: "version", -2: "range", -1: "length"}


def random_frame_payloads(rng: random.Random, count: int) -> list[bytes]:
    """Frame payloads near the valid ones: packed random messages, then maybe damaged (a bit
    flip, a cut, extra bytes, another count or version byte), plus some plain random bytes."""
    out = []
    for _ in range(count):
        if rng.random() < 0.15:
            out.append(rng.randbytes(rng.randint(0, 40)))
            continue
        msgs = [(rng.randrange(0x800), rng.randbytes(rng.randint(0, 8)))
                for _ in range(rng.randint(0, 12))]
        p = bytearray(frames.pack(msgs))
        damage = rng.randrange(6)
        if damage == 1 and len(p) > 2:
            i = rng.randrange(len(p))
            p[i] ^= 1 << rng.randrange(8)
        elif damage == 2:
            del p[rng.randrange(len(p) + 1):]
        elif damage == 3:
            p += rng.randbytes(rng.randint(1, 4))
        elif damage == 4:
            p[1] = rng.randrange(256)
        elif damage == 5 and rng.random() < 0.3:
            p[0] = rng.randrange(256)
        out.append(bytes(p))
    return out


def python_frame_verdict(payload: bytes) -> str:
    """What protocols.frames makes of a payload, in the C program's output format."""
    try:
        msgs = frames.unpack(payload)
    except frames.FrameError as e:
        return e.kind
    return " ".join(["ok"] + [f"{cid:x}:{data.hex()}" for cid, data in msgs])


def c_frame_verdict(line: str) -> str:
    code, *rest = line.split()
    if int(code) != 0:
        return C_FRAME_ERRORS.get(int(code), f"code {code}")
    return " ".join(["ok", *rest])


@pytest.fixture(scope="module")
def c_fuzz(tmp_path_factory):
    """The fuzz program, built with the framing and message sources under ASan/UBSan."""
    if shutil.which("gcc") is None:
        pytest.fail("gcc is required")
    tmp = tmp_path_factory.mktemp("fuzz")
    src = tmp / "fuzz.c"
    src.write_text(C_FUZZ)
    exe = tmp / "fuzz"
    c_dir = ROOT / "protocols" / "c"
    res = subprocess.run(
        ["gcc", "-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-Werror",
         "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-I", str(c_dir),
         str(c_dir / "brp_framing.c"), str(c_dir / "brp_messages.c"), str(src),
         "-o", str(exe)],
        capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return exe


@pytest.mark.timeout(240)
def test_c_decoder_fuzz_under_sanitizers(c_fuzz):
    stream, want, expect, _unknown = build_stream(seed=SEED + 4, rounds=1500)
    py = PacketDecoder()
    py_good = py.feed(stream)
    assert py_good == want
    res = subprocess.run([str(c_fuzz), "random"], input=b"", capture_output=True, timeout=120)
    assert res.returncode == 0, res.stderr.decode()[-2000:]  # sanitizers abort on any fault
    res = subprocess.run([str(c_fuzz)], input=stream, capture_output=True, timeout=120)
    assert res.returncode == 0, res.stderr.decode()[-2000:]
    fields = res.stdout.decode().split()
    assert int(fields[0]) == len(want)
    c_errors = dict(f.split("=") for f in fields[1:])
    assert {k: int(v) for k, v in c_errors.items()} == py.errors  # same counts, kind by kind
    for kind in ERROR_KINDS:
        assert py.errors[kind] >= expect[kind]


@pytest.mark.timeout(240)
def test_c_frame_unpack_agrees_with_python_on_damaged_payloads(c_fuzz):
    """Payload by payload, C and Python accept the same frames, with the same messages, and
    refuse the rest for the same reason."""
    payloads = random_frame_payloads(random.Random(SEED + 5), 6000)
    data = b"".join(len(p).to_bytes(2, "little") + p for p in payloads)
    res = subprocess.run([str(c_fuzz), "frames"], input=data, capture_output=True, timeout=120)
    assert res.returncode == 0, res.stderr.decode()[-2000:]
    c_lines = res.stdout.decode().splitlines()
    assert len(c_lines) == len(payloads)
    py = [python_frame_verdict(p) for p in payloads]
    disagree = [(p.hex(), a, c_frame_verdict(b)) for p, a, b in zip(payloads, py, c_lines)
                if a != c_frame_verdict(b)]
    assert disagree == []
    # the payloads reach every verdict, so the agreement above covers each path
    kinds = {v.split()[0] for v in py}
    assert kinds == {"ok", "truncated", "version", "length", "range"}, kinds
