"""The archive survives its recorder: SIGKILL mid-run, a full disk, a file-size limit. Each leaves
an archive that reads up to its last whole chunk, and `recover` makes it whole and indexed."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from bench.record.schemas import decode_rows
from bench.record import McapRecorder, open_archive, recover
from bench.record.recorder import FLUSH_BENCH_S
from bench.record.reader import scan
from bench.record.sink import ballast_path
from tests.record_helpers import recorded_run

REPO = Path(__file__).resolve().parents[1]
DT = 0.01


def _child(out: Path, duration: float, *extra):
    return subprocess.Popen([sys.executable, "-m", "tests.record_child", str(out), str(duration),
                             *extra], cwd=REPO, stdout=subprocess.PIPE, text=True)


def _rows_are_whole_frames(a):
    t, _ = a.channel("plant.theta1")
    assert len(t) > 0
    assert np.array_equal(t, np.arange(len(t)) * DT)     # frame after frame from 0, none missing
    for g in ("sensors", "actuators"):
        tg, _ = a.group(g)
        assert np.array_equal(tg, t[:len(tg)]) and len(t) - len(tg) <= 1, g
    return t


def _recovered_matches(broken: Path, out: Path):
    info = recover(broken, out)
    with open(out, "rb") as fh:           # the mcap package opens it through its index
        r = make_reader(fh)
        assert r.get_summary() is not None and r.get_summary().chunk_indexes
        n = sum(1 for _ in r.iter_messages())
    a, b = open_archive(broken), open_archive(out)
    assert n == a.message_count == b.message_count == info["messages"]
    assert b.complete and b.indexed
    for ref in ("plant.theta1", "sensors.pot_adc", "telemetry.fsm_state"):
        assert all(np.array_equal(x, y) for x, y in zip(a.channel(ref), b.channel(ref))), ref
    assert b.frames() == a.frames()
    return b


def test_sigkill_mid_run_reads_up_to_the_last_chunk(tmp_path):
    out = tmp_path / "run.mcap"
    p = _child(out, 120.0)
    last_k = 0
    try:
        for line in p.stdout:
            if line.startswith("k "):
                last_k = int(line.split()[1])
                if last_k >= 800:
                    break
    finally:
        p.send_signal(signal.SIGKILL)
        rest, _ = p.communicate(timeout=30)
    assert p.returncode == -signal.SIGKILL, "the child ended before it was killed"
    for line in rest.splitlines():
        if line.startswith("k "):
            last_k = int(line.split()[1])
    a = open_archive(out)
    assert not a.complete                      # no footer: it really was cut short
    t = _rows_are_whole_frames(a)
    # the flush policy's bound: at most FLUSH_BENCH_S of bench time (+ the frame in progress)
    assert t[-1] >= last_k * DT - FLUSH_BENCH_S - 2 * DT, (t[-1], last_k)
    assert a.metadata == {"test": "record_child"}
    with pytest.raises(Exception):               # the mcap package alone cannot open it...
        with open(out, "rb") as fh:
            list(make_reader(fh).iter_messages())
    b = _recovered_matches(out, tmp_path / "fixed.mcap")   # ... until it is recovered
    assert b._scan["metadata"]["bench.recovered"]["was_complete"] == "false"


def test_chunks_reach_the_disk_every_flush_bench_s_of_bench_time(tmp_path):
    path = tmp_path / "live.mcap"
    rec = McapRecorder(path, {}, flush_wall_s=1e9)         # the bench-time rule alone
    rec.start({"plant": ("x",)}, {}, {})
    per = round(FLUSH_BENCH_S / DT)                        # frames a chunk spans
    for k in range(2 * per + 21):
        rec.row("plant", k * DT, [float(k)])
    live = scan(path)                                      # read while the recorder still writes
    t_rows = [t for d in live["topics"]["/plant"].data for t in decode_rows(d, ("x",))[0].tolist()]
    # flushes at t = 0, FLUSH_BENCH_S, 2 FLUSH_BENCH_S (each before that frame's row): the rows
    # before the last are on disk, in chunks of `per` rows
    assert t_rows == [k * DT for k in range(2 * per)]
    assert [len(decode_rows(d, ("x",))[0]) for d in live["topics"]["/plant"].data] == [per, per]
    rec.close()
    assert len(open_archive(path).channel("plant.x")[0]) == 2 * per + 21


def _mount_tmpfs(where: Path, size: str):
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {r.stderr.strip()}")


def test_full_disk_ends_the_run_with_a_readable_archive(make_plant, tmp_path):
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "256k")
    try:
        path = disk / "run.mcap"
        r, _ = recorded_run(make_plant, path, duration=20.0, duty=0.1)
        assert r.lost and "recorder failed: cannot write" in r.reason, r.reason
        assert "No space left on device" in r.reason and str(path) in r.reason
        assert 0 < r.frames < 2000
        assert not ballast_path(path).exists()
        a = open_archive(path)
        assert a.complete and a.damage is None      # closed cleanly, if without an index
        t = _rows_are_whole_frames(a)
        t0, c0 = r.record.group("plant")
        _, c1 = a.group("plant")
        assert all(np.array_equal(c0[n][:len(t)], c1[n]) for n in c0)   # a prefix of the run
        assert len(t) >= r.frames - FLUSH_BENCH_S / DT - 2
        with open(path, "rb") as fh:                # the mcap package reads it as it is
            assert sum(1 for _ in make_reader(fh).iter_messages()) == a.message_count
        _recovered_matches(path, tmp_path / "fixed.mcap")
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_file_size_limit_ends_the_run_with_a_readable_archive(tmp_path):
    out = tmp_path / "run.mcap"
    p = _child(out, 30.0, "--fsize", "150000")
    text, _ = p.communicate(timeout=300)
    assert p.returncode == 0
    res = json.loads(text.splitlines()[-1])
    assert res["lost"] and "recorder failed: cannot write" in res["reason"], res
    assert "File too large" in res["reason"]
    assert os.path.getsize(out) <= 150000
    a = open_archive(out)
    assert a.complete
    t = _rows_are_whole_frames(a)
    assert len(t) >= res["frames"] - FLUSH_BENCH_S / DT - 2
    _recovered_matches(out, tmp_path / "fixed.mcap")
