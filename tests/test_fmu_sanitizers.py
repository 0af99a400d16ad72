"""The plant's C sources under AddressSanitizer + UndefinedBehaviorSanitizer.

plant_fmu/tests/fuzz_driver.c is compiled together with the physics and the FMI 2.0 glue (no FMU,
no fmpy at run time) with -fsanitize=address,undefined,float-cast-overflow and allocation counting
(-Wl,--wrap=malloc,...), then run over random parameter / input / call sequences with fixed seeds.
The driver itself asserts the promises (refusals name the variable, the error state holds, outputs
stay finite, restored states continue bit-identically, doStep allocates nothing); the sanitizers
abort on memory errors, leaks and undefined behaviour. Skipped only if gcc cannot build and run an
ASan program here.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from plant_fmu import build as fmu_build
from plant_fmu import variables as V

REPO = Path(__file__).resolve().parents[1]
C_DIR = REPO / "plant_fmu" / "c"
DRIVER = REPO / "plant_fmu" / "tests" / "fuzz_driver.c"
SOURCES = [C_DIR / n for n in ("fmi2_glue.c", "model.c", "dynamics.c", "geometry.c", "instance.c",
                                  "snapshot.c")]
SAN = ["-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=all",
       "-fno-omit-frame-pointer"]
ENV = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:halt_on_error=1",
       "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}


def _asan_available(tmp: Path) -> str | None:
    """None if gcc builds and runs an ASan+UBSan program, else the reason it does not."""
    gcc = shutil.which("gcc")
    if gcc is None:
        return "gcc is not on PATH"
    src = tmp / "probe.c"
    src.write_text("#include <stdlib.h>\nint main(void){char*p=malloc(4);p[0]=1;int r=p[0]-1;"
                   "free(p);return r;}\n")
    exe = tmp / "probe"
    res = subprocess.run([gcc, *SAN, str(src), "-o", str(exe)], capture_output=True, text=True)
    if res.returncode != 0:
        return f"gcc cannot build with -fsanitize=address,undefined: {res.stderr.strip()[:300]}"
    run = subprocess.run([str(exe)], capture_output=True, text=True, env={**os.environ, **ENV})
    if run.returncode != 0:
        return f"ASan programs do not run here: {run.stderr.strip()[:300]}"
    return None


@pytest.fixture(scope="module")
def fuzz_exe(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("fmu_sanitizers")
    why = _asan_available(tmp)
    if why:
        pytest.skip(why)
    (tmp / "plant_vars.h").write_text(fmu_build.gen_header(V.rows()))
    exe = tmp / "fuzz_driver"
    cmd = ["gcc", "-std=c99", "-g", "-O1", "-ffp-contract=off", "-Wall", "-Wextra",
           "-Wno-unused-parameter", "-Werror", *SAN, "-DCOUNT_ALLOC",
           "-Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc",
           f"-I{tmp}", f"-I{C_DIR}", f"-I{fmu_build.fmi_headers_dir()}",
           str(DRIVER), *map(str, SOURCES), "-lm", "-o", str(exe)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, f"compiling the sanitizer build failed:\n{res.stderr}"
    return exe


def _run(exe: Path, seed: int, runs: int) -> dict[str, int]:
    res = subprocess.run([str(exe), str(seed), str(runs)], capture_output=True, text=True,
                         env={**os.environ, **ENV}, timeout=120)
    assert res.returncode == 0, (f"fuzz driver (seed {seed}) exit {res.returncode}:\n"
                                 f"{res.stdout}\n{res.stderr[-4000:]}")
    assert "ERROR: AddressSanitizer" not in res.stderr and "runtime error" not in res.stderr, \
        res.stderr[-4000:]
    line = next((ln for ln in res.stdout.splitlines() if ln.startswith("fuzz:")), None)
    assert line is not None, res.stdout
    return {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", line)}


def test_random_sequences_run_clean_under_asan_and_ubsan(fuzz_exe):
    stats = _run(fuzz_exe, seed=1, runs=50)
    # the sequences reached what they are meant to reach (else the driver proves nothing)
    assert stats["steps"] > 20_000, stats
    assert stats["ok_runs"] >= 5, stats
    assert stats["refused_values"] >= 3 and stats["refused_calls"] >= 20, stats
    assert stats["refused_init"] >= 1, stats
    assert stats["restores"] >= 10 and stats["serialised"] >= 30, stats
    assert stats["caught"] >= 1 and stats["detached"] >= 1 and stats["collided"] >= 1, stats
    assert stats["stuck"] >= 1, stats
    assert stats["allocs"] > 0 and stats["nan"] == 0, stats
    # randomly corrupted serialised states: refused, or safe to step (ASan watches)
    assert stats["corrupted"] >= 10 and stats["corrupted_refused"] >= 5, stats


def test_the_driver_detects_a_broken_promise(fuzz_exe, tmp_path):
    """The driver's checks bite: a build whose refusal does not name the variable fails."""
    broken_dir = tmp_path / "c"
    shutil.copytree(C_DIR, broken_dir)
    inst = broken_dir / "instance.c"
    text = inst.read_text()
    needle = '"refused %s = %g%s%s (value reference %u): %s%s", vi->name,'
    assert needle in text, "instance.c changed: update this test's needle"
    inst.write_text(text.replace(needle, '"refused <?> = %g%s%s (value reference %u): %s%s",'))
    exe = tmp_path / "broken"
    cmd = ["gcc", "-std=c99", "-O1", "-ffp-contract=off", "-Wno-format-extra-args",
           f"-I{fuzz_exe.parent}", f"-I{broken_dir}", f"-I{fmu_build.fmi_headers_dir()}",
           str(DRIVER), *[str(broken_dir / s.name) for s in SOURCES], "-lm", "-o", str(exe)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    run = subprocess.run([str(exe), "1", "50"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 1 and "does not name it" in run.stderr, (run.stdout, run.stderr[-2000:])
