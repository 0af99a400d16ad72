"""Footprint and cost of the brachiator firmware on a Cortex-M4F, measured (docs/PERFORMANCE.md).

    python benchmarks/bench_firmware_m4.py

Cross-builds firmware/stm32/ (python -m firmware.build --stm32), reads the flash and RAM use of
brachiator_fw.elf with arm-none-eabi-size, and runs bench_m4.elf in QEMU's netduinoplus2 with
`-icount shift=0`: one guest instruction is one virtual nanosecond, and QEMU's TIM2 counts
virtual nanoseconds, so the firmware counts the instructions of each bra_fw_step itself
(firmware/stm32/bench_m4.c, the host benchmark's frames). QEMU models no DWT cycle counter and no
pipeline, so cycles are estimated as instructions x 1.0 (lower bound: every instruction a cycle)
to x 1.5 (loads, VDIV/VSQRT, branch refills, flash wait states the ART accelerator misses).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from firmware.build import build_stm32  # noqa: E402

M4_HZ = 168e6
CPI = (1.0, 1.5)
RATES = (100, 1000)


def footprint(elf: Path) -> dict:
    out = subprocess.run(["arm-none-eabi-size", str(elf)], capture_output=True, text=True,
                         check=True).stdout.splitlines()[1].split()
    text, data, bss = map(int, out[:3])
    return {"flash": text + data, "ram": data + bss, "text": text, "data": data, "bss": bss}


def count(elf: Path, timeout: float = 300.0) -> dict:
    """bench_m4.elf's JSON line from its USART (QEMU's second -serial on stdout)."""
    cmd = ["qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
           "-icount", "shift=0,align=off,sleep=on", "-serial", "null", "-serial", "stdio",
           "-kernel", str(elf)]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
    finally:
        proc.kill()
        proc.wait(timeout)
    return json.loads(line)


def main() -> int:
    images = build_stm32()
    fp = footprint(images["brachiator_fw.elf"])
    r = count(images["bench_m4.elf"])
    print("| figure | value |")
    print("|---|---:|")
    print(f"| brachiator_fw.elf flash (text + data) | {fp['flash']:,} B "
          f"({fp['flash'] / 1048576 * 100:.1f} % of 1 MB) |")
    print(f"| brachiator_fw.elf RAM (data + bss, incl. 16 KB stack, 2 KB config slot) | "
          f"{fp['ram']:,} B ({fp['ram'] / 131072 * 100:.1f} % of 128 KB) |")
    print(f"| `bra_fw_step` instructions per frame, QEMU icount, {r['frames']} frames | "
          f"mean {r['step_mean']:,}, median {r['step_median']:,}, max {r['step_max']:,} |")
    print(f"| `bra_fw_step_wire` (decode + step + both replies encoded) | "
          f"mean {r['wire_mean']:,}, max {r['wire_max']:,} |")
    print(f"| state bytes (`bra_fw_t`, Cortex-M4) | {r['state_bytes']:,} |")
    lo, hi = (r["wire_mean"] * c / M4_HZ * 1e6 for c in CPI)
    worst = r["wire_max"] * CPI[1] / M4_HZ * 1e6
    print(f"| time per frame @ 168 MHz, {CPI[0]}-{CPI[1]} cycles/instruction | "
          f"{lo:.0f}-{hi:.0f} µs (worst frame {worst:.0f} µs) |")
    for hz in RATES:
        budget = 1e6 / hz
        print(f"| budget left at {hz} Hz ({budget:.0f} µs a frame) | "
              f"{(1 - hi / budget) * 100:.1f} % ({budget - hi:.0f} µs) |")
    print(json.dumps({"footprint": fp, "counts": r}), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
