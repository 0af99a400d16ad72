"""Time per frame of the brachiator firmware core in C, against the 10 ms budget, with an estimate
of its cycles on a 168 MHz Cortex-M4F (the thesis's STM32F4).

    python benchmarks/bench_firmware_core.py [--frames 20000] [--repeats 7] [--no-valgrind]

Runs build/firmware/bench_bra_core (firmware/brachiator/bench_bra_core.c): a swing's sensor frames
pre-built, the core in position mode with the motor on, so every frame runs the EKF (8 states,
8 scalar updates), PFL, PID, dither and motor inversion. Reports the median ns per frame of
bra_fw_step (codec structs) and bra_fw_step_wire (payload decode + step + reply encode).

The Cortex-M4F figure is an estimate, not a measurement (no arm-none-eabi toolchain or board
here): x86-64 instructions per frame counted by valgrind (callgrind, inclusive cost of
bra_fw_step), times 1.5 for Thumb-2's separate loads/stores (x86 has memory operands), times
1.2 cycles per instruction (single-cycle FPU MAC, 2-cycle loads, 14-cycle VDIV, no cache on the
F4's flash accelerator path), plus ~120 cycles per sinf/cosf call (newlib's single-precision
routines) beyond what glibc's count includes. The range printed uses 1.0-2.0 for the
instruction factor.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from firmware.build import build  # noqa: E402

BUDGET_S = 0.010
M4_HZ = 168e6
TRIG_CALLS = 14  # sinf/cosf per frame: EKF accel model 6, PFL model 3, height 2-3, dither 1


def timed(exe: Path, frames: int, repeats: int) -> dict:
    out = subprocess.run([str(exe), str(frames), str(repeats)], capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out)


def instructions_per_frame(exe: Path) -> float | None:
    """Inclusive x86 instructions of bra_fw_step per call, by callgrind (two runs, differenced)."""
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        return None
    counts = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (1000, 3000):
            out = Path(tmp) / f"cg.{n}"
            subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                            str(exe), str(n), "1"], capture_output=True, check=True)
            ann = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)],
                                 capture_output=True, text=True, check=True).stdout
            m = re.search(r"^\s*([\d,]+) .*:bra_fw_step \[", ann, re.M)
            if not m:
                return None
            counts.append(int(m.group(1).replace(",", "")))
    # bra_fw_step runs 2n times per run: n directly, n inside bra_fw_step_wire
    return (counts[1] - counts[0]) / 4000.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-valgrind", action="store_true", help="skip the instruction count")
    args = ap.parse_args(argv)
    exe = build()["bench_bra_core"]
    r = timed(exe, args.frames, args.repeats)
    ipf = None if args.no_valgrind else instructions_per_frame(exe)
    print("| figure | value |")
    print("|---|---:|")
    print(f"| bra_fw_step, host (x86-64, gcc -O2), median of {r['repeats']} x {r['frames']} frames "
          f"| {r['step_ns'] / 1e3:.2f} µs ({r['step_ns'] * 1e-9 / BUDGET_S * 100:.3f} % of 10 ms) |")
    print(f"| bra_fw_step_wire (payload decode + step + 2 replies encoded) "
          f"| {r['step_wire_ns'] / 1e3:.2f} µs |")
    print(f"| state bytes (bra_fw_t) / configuration bytes | {r['state_bytes']} / {r['config_bytes']} |")
    if ipf is not None:
        mid = ipf * 1.5 * 1.2 + TRIG_CALLS * 120
        lo, hi = ipf * 1.0 * 1.2 + TRIG_CALLS * 120, ipf * 2.0 * 1.2 + TRIG_CALLS * 120
        print(f"| x86-64 instructions per bra_fw_step (callgrind) | {ipf:,.0f} |")
        print(f"| Cortex-M4F @ 168 MHz, estimated cycles per frame | {mid:,.0f} "
              f"({lo:,.0f}-{hi:,.0f}) |")
        print(f"| Cortex-M4F @ 168 MHz, estimated time per frame | {mid / M4_HZ * 1e6:.0f} µs "
              f"({lo / M4_HZ * 1e6:.0f}-{hi / M4_HZ * 1e6:.0f} µs) = "
              f"{mid / M4_HZ / BUDGET_S * 100:.1f} % of the 10 ms budget |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
