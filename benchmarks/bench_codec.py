"""Codec throughput: a full sensor frame encoded and decoded per second, Python and C.

    python benchmarks/bench_codec.py [--seconds 0.5]

Baselines in the same run: cantools encode/decode of the same 9 messages (a generic DBC codec),
a bare struct pack/unpack of the same bytes (the floor for any Python codec), and, for C, a
memcpy of the frame struct. Prints a markdown table (the figures in docs/PERFORMANCE.md).
"""

from __future__ import annotations

import argparse
import random
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cantools  # noqa: E402

from protocols import codec, frames, serial_framing, spec  # noqa: E402


def rates(cases: dict, seconds: float, rounds: int = 5) -> dict[str, float]:
    """Calls per second of each case: best of `rounds`, the cases interleaved round by round so
    that load from other processes hits the figure and its baseline alike."""
    counts = {}
    for name, fn in cases.items():  # calibrate each case to about seconds / rounds
        n = 1
        while True:
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            dt = time.perf_counter() - t0
            if dt > 0.02:
                break
            n *= 4
        counts[name] = max(1, int(n * seconds / rounds / dt))
    best = dict.fromkeys(cases, 0.0)
    for _ in range(rounds):
        for name, fn in cases.items():
            n = counts[name]
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            best[name] = max(best[name], n / (time.perf_counter() - t0))
    return best


def sensor_values(seed=1) -> dict:
    rng = random.Random(seed)
    out = {}
    for name in codec.signals("sensors"):
        lo, hi = codec.signal_range("sensors", name)
        out[name] = rng.randint(int(lo), int(hi))
    return out


def python_cases(seconds: float) -> dict[str, float]:
    values = sensor_values()
    sp = spec.load()
    msgs_spec = sp.by_kind("sensors")
    db = cantools.database.load_file(str(spec.DBC_PATH))
    cmsgs = [db.get_message_by_name(m.name) for m in msgs_spec]
    per_msg = [{s.name: values[s.name] for s in m.signals} for m in msgs_spec]

    def ours():
        codec.decode(codec.encode("sensors", values))

    def ours_wire():
        dec = decoder
        pkt = serial_framing.encode_packet(frames.pack(codec.encode("sensors", values)))
        (payload,) = dec.feed(pkt)
        codec.decode(frames.unpack(payload))

    decoder = serial_framing.PacketDecoder()

    def with_cantools():
        out = {}
        for cm, vals in zip(cmsgs, per_msg):
            out.update(cm.decode(cm.encode(vals, scaling=True, strict=True),
                                 decode_choices=False))

    structs = [struct.Struct(m.struct_format) for m in msgs_spec]
    tuples = [tuple(values[s.name] for s in m.signals) for m in msgs_spec]
    pairs = list(zip(structs, tuples))

    def bare_struct():
        for st, tup in pairs:
            st.unpack(st.pack(*tup))

    # sanity: same bytes as cantools before timing anything
    ours_bytes = [d for _, d in codec.encode("sensors", values)]
    assert ours_bytes == [cm.encode(v) for cm, v in zip(cmsgs, per_msg)]
    assert ours_bytes == [st.pack(*t) for st, t in pairs]
    return rates({"python_codec": ours, "python_wire": ours_wire, "cantools": with_cantools,
                  "bare_struct": bare_struct}, seconds)


def c_cases(seconds: float) -> dict[str, float]:
    gcc = shutil.which("gcc")
    if gcc is None:
        raise SystemExit("bench_codec: gcc is needed for the C figures")
    c_dir = ROOT / "protocols" / "c"
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "bench_codec"
        subprocess.run([gcc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                        "-D_POSIX_C_SOURCE=199309L", "-I", str(c_dir),
                        str(c_dir / "brp_framing.c"), str(c_dir / "brp_messages.c"),
                        str(c_dir / "bench_codec.c"), "-o", str(exe)], check=True)
        iters = max(100_000, int(2_000_000 * seconds))
        out = subprocess.run([str(exe), str(iters)], check=True, capture_output=True,
                             text=True).stdout
    return {k: float(v) for k, v in (line.split() for line in out.splitlines())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.5, help="time per case (default 0.5)")
    args = ap.parse_args(argv)
    print("measuring Python cases ...", file=sys.stderr)
    py = python_cases(args.seconds)
    print("measuring C cases ...", file=sys.stderr)
    c = c_cases(args.seconds)
    base = py["cantools"]
    rows = [
        ("Python codec (protocols.codec) encode+decode", py["python_codec"]),
        ("Python full serial path (codec + frame + CRC/COBS + decoder)", py["python_wire"]),
        ("baseline: cantools encode+decode, same 9 messages", py["cantools"]),
        ("baseline: bare struct pack+unpack, same bytes", py["bare_struct"]),
        ("C codec (brp_sensors_encode + _decode)", c["c_codec"]),
        ("C full serial path (byte-wise decoder)", c["c_wire"]),
        ("C baseline: memcpy of the frame struct", c["c_memcpy"]),
    ]
    print("| case (one full sensor frame: 9 messages, 27 signals) | frames/s | vs cantools |")
    print("|---|---:|---:|")
    for name, r in rows:
        print(f"| {name} | {r:,.0f} | {r / base:.1f}x |")
    print(f"\nPython codec / bare struct: {py['python_codec'] / py['bare_struct']:.2f}; "
          f"C codec / Python codec: {c['c_codec'] / py['python_codec']:.0f}x; "
          f"1 kHz loop budget used by the Python serial path: "
          f"{100 * 1000 / py['python_wire']:.1f} %")
    print("(C memcpy moves the struct without any range check or byte order; the optimiser "
          "inlines parts of both C loops, so read C figures as orders of magnitude)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
