"""The host firmware builds the tests run (session fixtures `fw` and `fw_asan` in conftest.py):
each built once per session, from clean, into a temporary folder, with -Werror."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from firmware.build import BuildError, build

SAN_ENV = {"ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}


def plain_build(tmp: Path) -> dict[str, Path]:
    try:
        return build(tmp)
    except BuildError as exc:
        pytest.fail(str(exc), pytrace=False)


def sanitized_build(probe_dir: Path, tmp: Path) -> dict[str, Path]:
    """The same firmware under ASan + UBSan; skipped only if gcc has no sanitizer runtime."""
    (probe_dir / "p.c").write_text("int main(void){return 0;}\n")
    probe = subprocess.run(["gcc", "-fsanitize=address,undefined", str(probe_dir / "p.c"), "-o",
                            str(probe_dir / "p")], capture_output=True, text=True)
    if probe.returncode != 0 or subprocess.run([str(probe_dir / "p")]).returncode != 0:
        pytest.skip(f"gcc cannot build ASan programs here: {probe.stderr.strip()[:200]}")
    try:
        return build(tmp, sanitize=True)
    except BuildError as exc:
        pytest.fail(str(exc), pytrace=False)
