"""An installed bench (issue 16) finds the FMUs and the firmware its build hook shipped, without
demanding `make firmware`; `bench c-sources` gives a firmware repository the C it builds against.

The installed layout is imitated here (firmware/dist with a stamp, a plant_fmu without its C
sources); tests/test_example_firmware_repo.py installs the bench for real.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from bench.firmware import build as B
from bench.plant import locate as L
from bench.plant.errors import FmuNotFoundError
from firmware import build as FB

REPO = Path(__file__).resolve().parents[1]
MAIN_C = REPO / "examples" / "firmware-repo" / "src" / "main.c"


@pytest.fixture
def installed_dir(tmp_path, firmware_built, monkeypatch):
    """An installed bench's firmware/dist: the artefacts and a stamp from the build machine,
    whose mtimes the copies in site-packages never match."""
    dist = tmp_path / "site-packages" / "firmware" / "dist"
    FB.ship(Path(firmware_built["libbrachiator.so"]).parent, dist)
    stamp = {k: [size, mtime - 10**9] for k, (size, mtime) in FB.source_files().items()}
    (dist / FB.STAMP).write_text(json.dumps(stamp))
    monkeypatch.setattr(FB, "INSTALLED_DIR", dist)
    monkeypatch.delenv("BRACHIATOR_FIRMWARE_BUILD", raising=False)
    B._cache.clear()
    yield dist
    B._cache.clear()


def test_an_installed_build_is_the_default_and_never_stale(installed_dir):
    assert B.default_build_dir() == installed_dir
    assert B.firmware_paths()["brachiator_fw"] == installed_dir / "brachiator_fw"


def test_the_same_build_outside_the_installed_folder_is_stale(installed_dir, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    shutil.copytree(installed_dir, elsewhere)
    with pytest.raises(B.FirmwareBuildError, match="older than its sources"):
        B.firmware_paths(elsewhere)


def test_a_checkout_without_an_installed_build_keeps_build_firmware(tmp_path, monkeypatch):
    monkeypatch.setattr(FB, "INSTALLED_DIR", tmp_path / "no-such-dist")
    monkeypatch.delenv("BRACHIATOR_FIRMWARE_BUILD", raising=False)
    assert B.default_build_dir() == FB.DEFAULT_BUILD_DIR


def test_an_installed_build_missing_a_file_says_reinstall(installed_dir):
    (installed_dir / "brachiator_fw").unlink()
    with pytest.raises(B.FirmwareBuildError, match="not built.*reinstall") as exc:
        B.firmware_paths()
    assert "make firmware" not in str(exc.value)


def test_an_installed_bench_without_its_fmu_says_reinstall(tmp_path, monkeypatch):
    site = tmp_path / "site-packages"
    (site / "plant_fmu" / "dist").mkdir(parents=True)   # no plant_fmu/c: the sources do not ship
    monkeypatch.setattr(L, "REPO_ROOT", site)
    monkeypatch.setattr(L, "FMU_DIST", site / "plant_fmu" / "dist")
    monkeypatch.delenv(L.FMU_DIR_ENV, raising=False)
    with pytest.raises(FmuNotFoundError, match="installed bench.*reinstall") as exc:
        L.default_fmu_path(3)
    assert "make fmu" not in str(exc.value)
    assert L.checkout() is False


def test_c_sources_build_a_firmware_with_the_example_hal(tmp_path):
    out = tmp_path / "bench-c"
    done = subprocess.run([sys.executable, "-m", "bench", "c-sources", "--out", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [str(out / "protocol"), str(out / "reference")]
    sources = [str(p) for p in sorted(out.rglob("*.c"))]
    program = tmp_path / "my_fw"
    cc = subprocess.run(["gcc", "-std=c11", "-O1", "-Wall", "-Werror", f"-I{out / 'protocol'}",
                         f"-I{out / 'reference'}", "-o", str(program), str(MAIN_C), *sources,
                         "-lm"], capture_output=True, text=True, timeout=120)
    assert cc.returncode == 0, cc.stderr
    bad = subprocess.run([str(program), "--set", "no_such_field=1", "--port", "/dev/null"],
                         capture_output=True, text=True, timeout=10)
    assert bad.returncode == 2 and "no_such_field" in bad.stderr


def test_c_sources_into_a_file_is_a_one_line_error(tmp_path):
    target = tmp_path / "a-file"
    target.write_text("")
    done = subprocess.run([sys.executable, "-m", "bench", "c-sources", "--out", str(target)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [f"bench: error: --out {target}: not a folder"]
