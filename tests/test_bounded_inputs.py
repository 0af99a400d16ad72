"""Bounded inputs (issue 13): every text input the bench reads is a regular file of bounded size.

A scenario, a --faults file, a plant parameter file or a sysid log that is a device (/dev/zero),
a FIFO without a writer, a socket or a huge (sparse) file is refused in one line naming the file
and why, exit 2: without reading it whole and without blocking. The CLI runs in a subprocess with
its address space capped, so a regression fails (MemoryError, or the timeout) instead of eating
the runner's memory.
"""

from __future__ import annotations

import os
import resource
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from bench import textfiles
from bench.textfiles import InputFileError

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "free-release.toml"
TIMEOUT = 60  # s: generous for a loaded runner; a refusal takes well under one
MEMORY_CAP = 3 << 30  # bytes of address space: reading /dev/zero whole hits it in seconds
SPARSE = 100 * 1024 * 1024  # over the 16 MiB bound of TOML/JSON inputs
SPARSE_LOG = 1 << 30  # over the 512 MiB bound of a sysid log


def _cap_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def bench(*args) -> subprocess.CompletedProcess:
    try:
        return subprocess.run([sys.executable, "-m", "bench", *map(str, args)], cwd=ROOT,
                              capture_output=True, text=True, timeout=TIMEOUT,
                              stdin=subprocess.DEVNULL, preexec_fn=_cap_memory)
    except subprocess.TimeoutExpired:
        pytest.fail(f"bench {' '.join(map(str, args))}: still running after {TIMEOUT} s "
                    "(blocked on, or reading, an input)")


def refused(proc: subprocess.CompletedProcess, *words: str) -> str:
    """Exit 2 with one error line holding every word, no traceback."""
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.fixture
def fifo(tmp_path):
    """A FIFO nobody writes to, with a name each reader accepts by its suffix."""
    def make(name: str) -> Path:
        path = tmp_path / name
        os.mkfifo(path)
        return path
    return make


@pytest.fixture
def sparse(tmp_path):
    def make(name: str, size: int) -> Path:
        path = tmp_path / name
        with open(path, "wb") as fh:
            fh.truncate(size)  # bytes that occupy no disk
        return path
    return make


def test_bench_run_dev_zero_exits_2_at_once(tmp_path):
    out = tmp_path / "D"
    refused(bench("run", "/dev/zero", "--out", out), "/dev/zero", "character device")
    assert not out.exists()  # refused before any run


def test_a_fifo_scenario_without_a_writer_exits_2_without_hanging(fifo, tmp_path):
    path = fifo("scenario.toml")
    refused(bench("run", path, "--out", tmp_path / "D"), str(path), "FIFO")


@pytest.mark.parametrize("argv,name", [
    (("sensors", "check", SCENARIO, "--faults", "{}"), "faults.toml"),
    (("sensors", "check", SCENARIO, "--set", "plant.params_file={}"), "params.toml"),
    (("plant", "swing", "--params", "{}", "--out", "{out}"), "params.toml"),
    (("sysid", "pendulum-release", "--log", "{}"), "release.csv"),
    (("sysid", "pendulum-release", "--log", "{}"), "run.mcap"),  # a binary log: its own reader
])
def test_every_text_input_refuses_a_fifo(fifo, tmp_path, argv, name):
    path = fifo(name)
    args = [str(a).replace("{}", str(path)).replace("{out}", str(tmp_path / "o")) for a in argv]
    refused(bench(*args), str(path), "is a FIFO")


@pytest.mark.parametrize("argv,name,size", [
    (("run", "{}", "--out", "{out}"), "scenario.toml", SPARSE),
    (("sensors", "check", SCENARIO, "--faults", "{}"), "faults.toml", SPARSE),
    (("plant", "swing", "--params", "{}", "--out", "{out}"), "params.toml", SPARSE),
    (("sysid", "pendulum-release", "--log", "{}"), "release.csv", SPARSE_LOG),
])
def test_a_huge_sparse_input_exits_2_naming_its_size(sparse, tmp_path, argv, name, size):
    path = sparse(name, size)
    args = [str(a).replace("{}", str(path)).replace("{out}", str(tmp_path / "o")) for a in argv]
    refused(bench(*args), str(path), f"{size} bytes is too large")


def test_a_socket_or_a_folder_is_refused_by_name(tmp_path):
    sock_path = tmp_path / "s.toml"
    sock = socket.socket(socket.AF_UNIX)
    try:
        sock.bind(str(sock_path))
        with pytest.raises(InputFileError, match=r"s\.toml: is a socket"):
            textfiles.read_text(sock_path, "scenario file")
    finally:
        sock.close()
    with pytest.raises(InputFileError, match="is a folder, not a scenario file"):
        textfiles.read_text(tmp_path, "scenario file")
    with pytest.raises(InputFileError, match="is a character device"):
        textfiles.check_regular("/dev/null", "log file")


def test_a_file_that_grows_after_the_check_is_still_read_only_to_the_bound(tmp_path, monkeypatch):
    """fstat says small (the file grew since, or a /proc-like file reports 0): read_bytes reads
    at most the bound plus one byte and refuses, instead of reading on."""
    path = tmp_path / "grows.toml"
    path.write_bytes(b"#" * 5000)
    real_fstat = os.fstat

    class Small:
        def __init__(self, st):
            self.st_mode, self.st_size = st.st_mode, 0

    monkeypatch.setattr(textfiles.os, "fstat", lambda fd: Small(real_fstat(fd)))
    with pytest.raises(InputFileError, match="1001 bytes is too large"):
        textfiles.read_bytes(path, "scenario file", max_bytes=1000)
    assert textfiles.read_bytes(path, "scenario file", max_bytes=5000) == b"#" * 5000
