"""A run never builds the firmware (issue 15): it checks the build's stamp against the sources,
and a build older than its sources is a one-line error naming the rebuild command (exit 2)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from bench.firmware import build as B
from firmware import build as FB

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def copy_build(tmp_path, firmware_built):
    """A copy of the current default build (artefacts + stamp), and a cache-free lookup."""
    src = Path(firmware_built["libbrachiator.so"]).parent
    dst = tmp_path / "fw"
    dst.mkdir()
    for name in (*FB.PROGRAMS, *FB.LIBRARIES, FB.STAMP):
        shutil.copy2(src / name, dst / name)
    B._cache.clear()
    yield dst
    B._cache.clear()


def test_a_current_build_is_found_without_building(copy_build, monkeypatch):
    monkeypatch.setattr(FB, "build", lambda *a, **k: pytest.fail("a run built the firmware"))
    assert B.firmware_paths(copy_build)["brachiator_fw"] == copy_build / "brachiator_fw"


def test_a_changed_source_asks_for_a_rebuild(copy_build, monkeypatch):
    stamp = FB.source_files()
    name = "firmware/brachiator/bra_fw.c"
    stamp[name] = [stamp[name][0], stamp[name][1] - 10**9]   # built from an older bra_fw.c
    (copy_build / FB.STAMP).write_text(__import__("json").dumps(stamp))
    with pytest.raises(B.FirmwareBuildError, match=f"older than its sources \\({name}\\).*make firmware"):
        B.firmware_paths(copy_build)


def test_a_new_source_and_a_missing_stamp_ask_for_a_rebuild(copy_build):
    stamp = FB.source_files()
    stamp.pop("protocols/c/brp_framing.c")         # built before that file existed
    (copy_build / FB.STAMP).write_text(__import__("json").dumps(stamp))
    with pytest.raises(B.FirmwareBuildError, match="brp_framing.c"):
        B.firmware_paths(copy_build)
    B._cache.clear()
    (copy_build / FB.STAMP).unlink()
    with pytest.raises(B.FirmwareBuildError, match="no stamp"):
        B.firmware_paths(copy_build)


def test_a_missing_build_says_how_to_build(tmp_path):
    B._cache.clear()
    with pytest.raises(B.FirmwareBuildError, match="not built.*python -m firmware.build --build-dir"):
        B.firmware_paths(tmp_path / "nothing")


def test_bench_run_on_a_stale_build_is_exit_2_before_any_work(copy_build, tmp_path):
    stamp = FB.source_files()
    stamp["firmware/CMakeLists.txt"] = [0, 0]
    (copy_build / FB.STAMP).write_text(__import__("json").dumps(stamp))
    env = {**os.environ, "BRACHIATOR_FIRMWARE_BUILD": str(copy_build)}
    done = subprocess.run([sys.executable, "-m", "bench", "run", "damper", "--firmware", "sil",
                           "--out", str(tmp_path / "r")], capture_output=True, text=True,
                          env=env, timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "firmware/CMakeLists.txt" in lines[0] and "rebuild" in lines[0]
    assert not (tmp_path / "r").exists()
