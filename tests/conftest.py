"""Shared fixtures: the plant FMUs (built on demand) and plants that are always closed."""

from __future__ import annotations

import fcntl
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DIST = REPO / "plant_fmu" / "dist"
FMU3 = DIST / "brachiator_plant.fmu"
FMU2 = DIST / "brachiator_plant_fmi2.fmu"


def _build_fmus() -> None:
    """Run the FMU build once, serialised across concurrent pytest sessions by a file lock."""
    lock_dir = REPO / "build"
    lock_dir.mkdir(exist_ok=True)
    with open(lock_dir / ".plant_fmu_build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if FMU3.is_file() and FMU2.is_file():
            return
        proc = subprocess.run([sys.executable, "-m", "plant_fmu.build"], cwd=REPO,
                              capture_output=True, text=True, timeout=600)
        if proc.returncode != 0 or not (FMU3.is_file() and FMU2.is_file()):
            pytest.fail("building the plant FMUs failed (python -m plant_fmu.build, exit "
                        f"{proc.returncode}):\n{proc.stdout}\n{proc.stderr}", pytrace=False)


@pytest.fixture(scope="session", autouse=True)
def firmware_built():
    """The reference firmware in its default build folder, current: runs check its stamp and
    never build (bench.firmware.build), so the session builds once (incremental, serialised
    across concurrent sessions like the FMUs)."""
    from bench.firmware.build import default_build_dir
    from firmware.build import BuildError, build
    (REPO / "build").mkdir(exist_ok=True)
    with open(REPO / "build" / ".firmware_build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            return build(default_build_dir())
        except BuildError as exc:
            pytest.fail(f"building the firmware failed: {exc}", pytrace=False)


@pytest.fixture(scope="session")
def fmu_paths() -> dict[int, Path]:
    """{3: FMI 3.0 FMU, 2: FMI 2.0 FMU}, built if missing."""
    if not (FMU3.is_file() and FMU2.is_file()):
        _build_fmus()
    return {3: FMU3, 2: FMU2}


@pytest.fixture(scope="session")
def fmu3_path(fmu_paths) -> Path:
    return fmu_paths[3]


@pytest.fixture(scope="session")
def fmu2_path(fmu_paths) -> Path:
    return fmu_paths[2]


@pytest.fixture
def make_plant(fmu_paths):
    """Factory: make_plant(fmi=3, **Plant kwargs) -> bench.plant.Plant, closed after the test."""
    from bench.plant import Plant

    made = []

    def make(fmi: int = 3, **kwargs):
        plant = Plant(fmu_paths[fmi], **kwargs)
        made.append(plant)
        return plant

    yield make
    for plant in made:
        plant.close()


@pytest.fixture(scope="session")
def fw(tmp_path_factory):
    """The host firmwares (echo and brachiator), built once per session from clean."""
    from tests.firmware_builds import plain_build
    return plain_build(tmp_path_factory.mktemp("firmware-build"))


@pytest.fixture(scope="session")
def fw_asan(tmp_path_factory):
    """The same under ASan + UBSan."""
    from tests.firmware_builds import sanitized_build
    return sanitized_build(tmp_path_factory.mktemp("asan-probe"),
                           tmp_path_factory.mktemp("firmware-asan"))


def pytest_addoption(parser):
    parser.addoption("--reverse", action="store_true",
                     help="run the tests in reverse order (no test may depend on the order)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--reverse"):
        items.reverse()


# -- the end of the session ----------------------------------------------------------------------
# Once pytest has reported, the process ends with pytest's own status without the interpreter's
# shutdown: there, a daemon thread of a C++ extension (seen about once in three full runs, as
# "FATAL: exception not rethrown" and SIGABRT) is unwound by Python's thread exit through a
# catch(...) that does not rethrow, and the run exits 134 with every test passed. The status is
# pytest's: a failed test, or no test run, still exits non-zero.
_EXIT_STATUS: list[int] = []


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if _EXIT_STATUS and not hasattr(config, "workerinput"):
        import os
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1])
