"""Part of a run is never handed on as the whole of it: a cut-short, recovered or unfinished
archive is refused by every reader of a run folder unless --allow-partial; a folder without an
archive, a damaged batch and an archive whose length fields claim 2^40 bytes are one line each,
never a traceback or a MemoryError (issues 13, 15)."""

import os
import shutil
import signal
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from bench.run import run_scenario
from bench.record import PartialDataError, open_archive, open_run, recover
from bench.scenario.builtin import load_scenario

REPO = Path(__file__).resolve().parents[1]
BENCH = [sys.executable, "-m", "bench"]
ROWS = 300          # frames of the recorded run (3 s at 100 Hz)


def bench(*args, timeout=180):
    return subprocess.run([*BENCH, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO)


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "run"
    v = run_scenario(load_scenario("position-step-10"), "sil", out)
    assert v.passed, v.full_reason()
    assert open_archive(out / "run.mcap").partial is None
    return out


def _copy(whole: Path, to: Path) -> Path:
    shutil.copytree(whole, to)
    return to


def _cut(path: Path, fraction=0.5) -> None:
    with open(path, "r+b") as fh:
        fh.truncate(int(path.stat().st_size * fraction))


@pytest.fixture
def half(whole, tmp_path):
    """The issue's folder: half an archive (the run's only record)."""
    run = _copy(whole, tmp_path / "half")
    _cut(run / "run.mcap")
    return run


def _one_line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def test_export_refuses_half_an_archive_unless_allowed(half, tmp_path):
    csv = tmp_path / "plant.csv"
    r = bench("export", half, "--csv", csv)
    assert r.returncode == 1, r.stdout + r.stderr
    line = _one_line(r.stderr)
    assert f"{half / 'run.mcap'} is partial: cut short" in line and "--allow-partial" in line
    assert not csv.exists()
    r = bench("export", half, "--csv", csv, "--allow-partial")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "partial" in r.stderr and "(partial)" in r.stdout
    rows = csv.read_text().splitlines()
    assert 1 < len(rows) - 1 < ROWS          # what there is, and it says so


def test_replay_refuses_half_an_archive_unless_allowed(half):
    r = bench("replay", half, "--firmware", "sil")
    assert r.returncode == 1 and "matches" not in r.stdout, r.stdout + r.stderr
    assert "is partial: cut short" in _one_line(r.stderr)
    r = bench("replay", half, "--firmware", "sil", "--allow-partial")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "replay matches" in r.stdout and "note:" in r.stdout and "is partial" in r.stdout


def test_view_refuses_to_draw_half_an_archive(half):
    # its own session: were it to draw and serve the run, nothing of it outlives the test
    proc = subprocess.Popen([*BENCH, "view", str(half), "--serve", "--regenerate"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 1, stdout + stderr
    assert "is partial: cut short" in _one_line(stderr)


def test_a_run_that_did_not_end_is_partial(whole, tmp_path):
    """Ctrl-C mid-run: the archive is closed (a footer), but the run never reached its end."""
    class CtrlC:
        def frame(self, *args):
            self.n = getattr(self, "n", 0) + 1
            if self.n == 100:
                raise KeyboardInterrupt

    run = tmp_path / "stopped"
    with pytest.raises(KeyboardInterrupt):
        run_scenario(load_scenario("position-step-10"), "sil", run, listeners=[CtrlC()])
    a = open_archive(run / "run.mcap")
    assert a.complete and "did not reach its end" in a.partial
    r = bench("export", run, "--csv", tmp_path / "x.csv")
    assert r.returncode == 1 and "did not reach its end" in _one_line(r.stderr)


def test_a_recovered_cut_short_archive_is_still_partial(half, tmp_path):
    fixed = tmp_path / "fixed"
    fixed.mkdir()
    recover(half / "run.mcap", fixed / "run.mcap")
    assert open_archive(fixed / "run.mcap").complete
    with pytest.raises(PartialDataError, match="recovered from a cut-short archive"):
        open_run(fixed)
    assert open_run(fixed, allow_partial=True).partial
    r = bench("record", "info", fixed / "run.mcap")
    assert r.returncode == 0 and "whole, but PARTIAL: recovered" in r.stdout, r.stdout + r.stderr


def test_a_folder_without_an_archive_is_one_line(whole, tmp_path):
    run = _copy(whole, tmp_path / "bare")
    (run / "run.mcap").unlink()
    for args in (("export", run, "--csv", tmp_path / "x.csv"), ("replay", run, "--firmware", "sil")):
        r = bench(*args)
        assert r.returncode == 2, r.stdout + r.stderr
        assert f"{run}: no run.mcap" in _one_line(r.stderr)


def _chunk_at(data: bytes) -> int:
    pos = 8                                     # after the magic: opcode, u64 length, body
    while data[pos] != 0x06:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    return pos


def test_lengths_of_2_to_the_40_are_damage_not_memory_error(whole, tmp_path):
    data = (whole / "run.mcap").read_bytes()
    chunk = _chunk_at(data)
    body = chunk + 9            # start/end time u64 u64, uncompressed size u64, crc u32, ...
    compression_len = struct.unpack_from("<I", data, body + 28)[0]
    fields = {"the chunk record's length": chunk + 1,
              "the chunk's uncompressed size": body + 16,
              "the chunk's data length": body + 32 + compression_len}
    for what, at in fields.items():
        bad = bytearray(data)
        struct.pack_into("<Q", bad, at, 2 ** 40)
        run = tmp_path / what.replace(" ", "_").replace("'", "")
        run.mkdir()
        (run / "run.mcap").write_bytes(bytes(bad))
        a = open_archive(run / "run.mcap")       # no MemoryError
        assert not a.complete and str(2 ** 40) in a.damage, (what, a.damage)
        r = bench("export", run, "--csv", tmp_path / "x.csv")
        assert r.returncode == 1, (what, r.stdout + r.stderr)
        assert "is partial: cut short" in _one_line(r.stderr), what
        r = bench("record", "info", run / "run.mcap")
        assert r.returncode == 0 and "CUT SHORT" in r.stdout, (what, r.stdout + r.stderr)
