"""Build hook: a built bench (`pip install .`, a git URL, a wheel) carries its plant FMUs and the
reference firmware, compiled here with cmake + gcc at install (docs/install.md).

Everything else is declared in pyproject.toml. An editable install (`make setup`) builds nothing
here: a checkout builds its own with `make fmu firmware` into plant_fmu/dist and build/firmware.
"""

import sys
import tempfile
from pathlib import Path

from setuptools import setup
from setuptools.command.bdist_wheel import bdist_wheel
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


class BuildWithArtefacts(build_py):
    """build_py, then the FMUs into plant_fmu/dist/ and the firmware into firmware/dist/ of the
    build tree (package data of the wheel; bench.plant.locate and bench.firmware find them)."""

    def run(self):
        super().run()
        if self.editable_mode:
            return
        sys.path.insert(0, str(HERE))   # the builders are this tree's own modules
        from firmware import build as firmware_build
        from plant_fmu import build as fmu_build

        lib = Path(self.build_lib).resolve()
        # cmake trees of their own each time: a cache left in build/ by an earlier install names
        # that install's (deleted) build environment, e.g. its fmpy's FMI headers
        with tempfile.TemporaryDirectory(prefix="bench-install-") as temp:
            fmu_build.build(Path(temp) / "plant_fmu", dist=lib / "plant_fmu" / "dist")
            built = firmware_build.build(Path(temp) / "firmware")
            firmware_build.ship(built["brachiator_fw"].parent, lib / "firmware" / "dist")


class PlatformWheel(bdist_wheel):
    """The wheel holds x86-64 Linux binaries (no Python extension): py3-none-<platform>."""

    def finalize_options(self):
        super().finalize_options()
        self.root_is_pure = False

    def get_tag(self):
        return ("py3", "none", super().get_tag()[2])


setup(cmdclass={"build_py": BuildWithArtefacts, "bdist_wheel": PlatformWheel})
