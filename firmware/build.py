"""Build the reference firmware for the host: `python -m firmware.build [--build-dir DIR] [--clean]`.

Runs cmake + gcc on firmware/CMakeLists.txt (which compiles protocols/c from its own sources) into
build/firmware/: the echo firmware, and the brachiator firmware (its shared library
libbrachiator.so for in-process use, the POSIX program brachiator_fw, its C tests and timing
benchmark), and prints the path of each program and of the shared library. Nothing is downloaded. cmake rebuilds only
what changed, so calling it again is cheap.

`--stm32` cross-builds firmware/stm32/ instead (arm-none-eabi, Cortex-M4F hard float; docs/pil.md)
into build/firmware-stm32/: brachiator_fw.elf (the qemu rung's firmware, and a board's) and
bench_m4.elf (the cycle count), and prints their paths.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DEFAULT_BUILD_DIR = REPO / "build" / "firmware"
# An installed bench's build: setup.py's build hook compiles the firmware at install and ships its
# artefacts and stamp here, as package data (a checkout never has this folder).
INSTALLED_DIR = HERE / "dist"
PROGRAMS = ("echo_posix", "test_echo_core", "brachiator_fw", "test_bra_core", "bench_bra_core")
LIBRARIES = ("libecho_core.a", "libbrp_protocol.a", "libbra_core.a", "libbrachiator.so",
             "libbench_lane.so")
STM32_BUILD_DIR = REPO / "build" / "firmware-stm32"
STM32_IMAGES = ("brachiator_fw.elf", "bench_m4.elf")
STM32_TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-size", "arm-none-eabi-nm")


STAMP = "sources.stamp"   # beside the artefacts: the sources they were built from
# What the build compiles (firmware/CMakeLists.txt): C sources and headers here and in protocols/c,
# and the CMake files. A run compares these against the stamp; it never builds (bench.firmware.build).
SOURCE_DIRS = (HERE, REPO / "protocols" / "c")
SOURCE_SUFFIXES = (".c", ".h", ".txt", ".cmake")


class BuildError(Exception):
    pass


def source_files() -> dict[str, list[int]]:
    """{path relative to the repository: [size, mtime_ns]} of every source the build reads."""
    out = {}
    for top in SOURCE_DIRS:
        for dirpath, dirnames, names in os.walk(top):
            dirnames[:] = sorted(d for d in dirnames if d != "__pycache__")
            for name in names:
                if name.endswith(SOURCE_SUFFIXES):
                    st = os.stat(os.path.join(dirpath, name))
                    out[os.path.relpath(os.path.join(dirpath, name), REPO)] = [st.st_size, st.st_mtime_ns]
    return out


def installed() -> bool:
    """True in an installed bench: its firmware was built at install (INSTALLED_DIR has a stamp)."""
    return (INSTALLED_DIR / STAMP).is_file()


def stale_sources(build_dir: Path | str = DEFAULT_BUILD_DIR) -> list[str] | None:
    """None when build_dir's stamp matches the sources; else the sources added, changed or
    removed since (["(no stamp)"] for a folder never built by `build`). The installed build is
    never stale: it was built from the sources at install, pip writes the copies it ships with new
    mtimes, and nothing rebuilds site-packages (reinstalling does)."""
    try:
        built = json.loads((Path(build_dir) / STAMP).read_text())
    except (OSError, ValueError):
        return ["(no stamp)"]
    if Path(build_dir).resolve() == INSTALLED_DIR.resolve():
        return None
    now = source_files()
    changed = sorted(k for k in now.keys() | built.keys() if now.get(k) != built.get(k))
    return changed or None


def _run(cmd: list[str], what: str, quiet: bool) -> None:
    import subprocess   # here: a run imports this module for its stamp check, and builds nothing
    res = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if res.returncode != 0:
        raise BuildError(f"firmware {what} failed ({' '.join(cmd)}):\n{res.stdout.strip()}")
    if not quiet and res.stdout.strip():
        print(res.stdout.rstrip(), file=sys.stderr, flush=True)


def build(build_dir: Path | str = DEFAULT_BUILD_DIR, clean: bool = False, quiet: bool = True,
          sanitize: bool = False) -> dict[str, Path]:
    """Configure and compile; returns {program or library name: path}. Raises BuildError.

    ``sanitize`` builds with ASan + UBSan (use its own build_dir)."""
    for tool in ("cmake", "gcc"):
        if shutil.which(tool) is None:
            raise BuildError(f"{tool} not found on PATH: the firmware build needs gcc and cmake")
    build_dir = Path(build_dir).resolve()
    if clean and build_dir.exists():
        shutil.rmtree(build_dir)
    sources = source_files()   # as read before compiling: an edit during the build is stale
    _run(["cmake", "-S", str(HERE), "-B", str(build_dir), "-DCMAKE_BUILD_TYPE=Release",
          "-DCMAKE_C_COMPILER=gcc", f"-DFIRMWARE_SANITIZE={'ON' if sanitize else 'OFF'}"],
         "configure", quiet)
    _run(["cmake", "--build", str(build_dir), "--", f"-j{min(2, os.cpu_count() or 1)}"],
         "compile", quiet)
    out = {name: build_dir / name for name in PROGRAMS + LIBRARIES}
    missing = [str(p) for p in out.values() if not p.is_file()]
    if missing:
        raise BuildError(f"the firmware build finished without producing {', '.join(missing)}")
    (build_dir / STAMP).write_text(json.dumps(sources, sort_keys=True))
    return out


def build_stm32(build_dir: Path | str = STM32_BUILD_DIR, clean: bool = False,
                quiet: bool = True) -> dict[str, Path]:
    """Cross-compile firmware/stm32/; returns {image name: path}. Raises BuildError (one that
    names `make setup` when the toolchain is missing: it is never skipped)."""
    missing = [t for t in ("cmake", *STM32_TOOLS) if shutil.which(t) is None]
    if missing:
        raise BuildError(f"{', '.join(missing)} not found on PATH: the STM32 build needs Debian's "
                         "gcc-arm-none-eabi and libnewlib-arm-none-eabi (make setup installs them)")
    build_dir = Path(build_dir).resolve()
    if clean and build_dir.exists():
        shutil.rmtree(build_dir)
    _run(["cmake", "-S", str(HERE / "stm32"), "-B", str(build_dir), "-DCMAKE_BUILD_TYPE=Release",
          f"-DCMAKE_TOOLCHAIN_FILE={HERE / 'stm32' / 'arm-none-eabi.cmake'}"], "configure", quiet)
    _run(["cmake", "--build", str(build_dir), "--", f"-j{min(2, os.cpu_count() or 1)}"],
         "compile", quiet)
    out = {name: build_dir / name for name in STM32_IMAGES}
    missing = [str(p) for p in out.values() if not p.is_file()]
    if missing:
        raise BuildError(f"the STM32 build finished without producing {', '.join(missing)}")
    return out


def ship(build_dir: Path | str, dest: Path | str = INSTALLED_DIR) -> None:
    """Copy a finished build's artefacts and stamp to dest (setup.py: into the wheel's
    firmware/dist/), without cmake's tree. Every artefact: firmware_paths() checks them all."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for name in PROGRAMS + LIBRARIES + (STAMP,):
        shutil.copy2(Path(build_dir) / name, dest / name)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m firmware.build", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build-dir", default=str(DEFAULT_BUILD_DIR), metavar="DIR",
                        help="cmake build directory (default: build/firmware)")
    parser.add_argument("--clean", action="store_true", help="delete the build directory first")
    parser.add_argument("--sanitize", action="store_true",
                        help="build with ASan + UBSan (default build dir: build/firmware-asan)")
    parser.add_argument("--stm32", action="store_true",
                        help="cross-build firmware/stm32/ (default build dir: build/firmware-stm32)")
    args = parser.parse_args(argv)
    if args.stm32:
        build_dir = STM32_BUILD_DIR if args.build_dir == str(DEFAULT_BUILD_DIR) else args.build_dir
        print(f"[firmware.build] cross-building into {build_dir}", file=sys.stderr, flush=True)
        try:
            images = build_stm32(build_dir, clean=args.clean, quiet=False)
        except BuildError as exc:
            print(f"firmware.build: error: {exc}", file=sys.stderr)
            return 1
        for path in images.values():
            print(path)
        return 0
    if args.sanitize and args.build_dir == str(DEFAULT_BUILD_DIR):
        args.build_dir = str(DEFAULT_BUILD_DIR.with_name("firmware-asan"))
    print(f"[firmware.build] building into {args.build_dir}", file=sys.stderr, flush=True)
    try:
        paths = build(args.build_dir, clean=args.clean, quiet=False, sanitize=args.sanitize)
    except BuildError as exc:
        print(f"firmware.build: error: {exc}", file=sys.stderr)
        return 1
    for name in PROGRAMS + ("libbrachiator.so",):
        print(paths[name])
    return 0


if __name__ == "__main__":
    sys.exit(main())
