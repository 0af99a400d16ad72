"""McapRecorder.block (docs/recording.md): a run's frames handed as bench.loop.block.FrameBlocks
give the archive the per-item calls give — the same record (digest), the same messages on every
topic, chunks closed before the same frames (a block split where the flush policy closes one)."""

from __future__ import annotations

import pytest
from mcap.reader import make_reader

import bench.record.foxglove as FG
import bench.record.recorder as R
import bench.record.schemas as S
from bench.record import McapRecorder, open_archive
from tests.frame_blocks import Capture, blocks_of, feed
from tests.record_helpers import file_message


@pytest.fixture(scope="module")
def damper(tmp_path_factory):
    """The damper scenario's listener calls at sil, lockstep (400 frames, events mid-run)."""
    from bench.run import run_scenario
    from bench.scenario.builtin import load_scenario
    cap = Capture()
    run_scenario(load_scenario("damper"), "sil", tmp_path_factory.mktemp("cap") / "run",
                 record=False, listeners=[cap])
    return cap


def _record(cap, items, path, **kw):
    rec = McapRecorder(path, {"scenario": "damper"}, close_on_end=False, flush_wall_s=1e9, **kw)
    whole = feed(items, rec)
    assert whole == sum(what == "block" for what, _ in items)    # each block went whole
    rec.end(cap.result)
    rec.close()
    return path


def _topics(path) -> dict[str, list]:
    """topic -> [(log_time, publish_time, sequence, content)]: the batches and events decoded
    with the file's own schemas, their wall clock left out; Foxglove's messages as bytes."""
    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        for schema, channel, m in make_reader(fh).iter_messages(log_time_order=False):
            data = m.data
            if channel.topic not in FG.TOPICS:
                data = file_message(schema, channel, data)
                if isinstance(data, dict):
                    data.pop("wall_ns")
                else:
                    data.ClearField("wall_ns")
                    data = data.SerializeToString(deterministic=True)
            out.setdefault(channel.topic, []).append((m.log_time, m.publish_time, m.sequence, data))
    return out


@pytest.mark.parametrize("size", [1, 37, 64, 400])
def test_blocks_give_the_per_item_archive(damper, tmp_path, size):
    items = blocks_of(damper.calls, size)
    assert max(a.n for what, a in items if what == "block") == min(size, 400)
    one = _record(damper, damper.calls, tmp_path / "items.mcap")
    blk = _record(damper, items, tmp_path / "blocks.mcap")
    a, b = open_archive(one), open_archive(blk)
    assert a.to_run_record().digest() == b.to_run_record().digest() == damper.result.record.digest()
    mine, theirs = _topics(one), _topics(blk)
    assert sorted(mine) == sorted(theirs)
    for topic in mine:
        assert mine[topic] == theirs[topic], topic
    assert a.chunks == b.chunks
    # a chunk never holds more than flush_bench_s of frames (a 4 s block was split)
    t_plant = [(t[0], t[-1]) for t, _ in (S.decode_rows(d, b.group_names("plant"))
                                          for d in b._topics["/plant"].data)]
    assert len(t_plant) >= 4.0 / R.FLUSH_BENCH_S
    assert all(t1 - t0 < R.FLUSH_BENCH_S for t0, t1 in t_plant)


def test_blocks_split_at_the_row_bound(damper, tmp_path, monkeypatch):
    """Chunks closed by the rows held (CHUNK_ROWS), not bench time: the same in both."""
    monkeypatch.setattr(R, "CHUNK_ROWS", 30)
    items = blocks_of(damper.calls, 100)
    one = _record(damper, damper.calls, tmp_path / "items.mcap", flush_bench_s=1e9)
    blk = _record(damper, items, tmp_path / "blocks.mcap", flush_bench_s=1e9)
    mine, theirs = _topics(one), _topics(blk)
    assert mine == theirs
    rows = [len(S.decode_rows(d, open_archive(blk).group_names("plant"))[0])
            for d in open_archive(blk)._topics["/plant"].data]
    assert rows == [30] * (400 // 30) + [400 % 30]


def test_a_chunk_the_next_frame_would_close_is_written_with_the_blocks_last_frame(damper,
                                                                                   tmp_path):
    """A block whose frame after it (t_next, the loop's) starts a chunk: the chunk is on disk
    when the block has been heard (while the lane runs the next one), not when that frame
    comes; without t_next (the run's last block) it waits, as a row would."""
    path = tmp_path / "r.mcap"
    rec = McapRecorder(path, {"scenario": "damper"}, close_on_end=False, flush_wall_s=1e9)
    heard = []
    for what, a in blocks_of(damper.calls, 100):
        if what == "block":
            rec.block(a)
            size = path.stat().st_size
            heard.append((a.k0, a.t_next, len(rec.writer._chunk_indexes), size))
        else:
            getattr(rec, what)(*a)
    rec.end(damper.result)
    rec.close()
    # blocks 0-99 .. 300-399: the handshake's chunk closed before frame 0, then one before
    # frames 100, 200 and 300 (a second each), each written by the block before that frame
    assert [h[:3] for h in heard] == [(0, 1.0, 2), (100, 2.0, 3), (200, 3.0, 4), (300, None, 4)]
    assert heard[0][3] < heard[1][3] < heard[2][3] == heard[3][3]     # on disk at once
    assert open_archive(path).to_run_record().digest() == damper.result.record.digest()
