"""The archive's own MCAP writer (bench/record/mcap_writer.py) writes the bytes the `mcap`
package's Writer writes for the same calls (so every MCAP reader reads what it wrote as before),
and a run loads neither the `mcap` package nor google.protobuf (issue 15: time to verdict)."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer as PackageWriter

from bench.record.mcap_writer import Writer

COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
               "none": CompressionType.NONE}


def _calls():
    """Every kind of call the recorder makes: schemas and channels (one with metadata), messages
    on several channels whose times go back within a chunk, metadata between chunks and before
    the first, explicit flushes (one with no message held), a chunk that outgrows its bound."""
    yield "start", ("brachiator-bench", "test")
    yield "add_metadata", ("bench.run", {"scenario": "x", "seed": "1"})
    yield "register_schema", ("bench.plant", "jsonschema", b'{"type":"object"}')
    yield "register_channel", ("/plant", "json", 1, {"units": '{"x":"m"}'})
    yield "register_schema", ("foxglove.Log", "protobuf", bytes(range(256)) * 3)
    yield "register_channel", ("/log", "protobuf", 2, {})
    yield "flush", ()
    yield "add_metadata", ("bench.layout", {"groups": "{}", "é": "ü"})
    for k in range(60):
        t = 10_000_000 * k + (5_000_000 if k % 7 == 3 else 0) - (20_000_000 if k % 11 == 5 else 0)
        yield "add_message", (1 + k % 2, max(t, 0), bytes([k % 251]) * (40 + 97 * k), max(t, 0), k)
        if k % 20 == 19:
            yield "flush", ()
    yield "register_channel", ("/late", "json", 0, {})
    yield "add_message", (3, 7, b"{}", 7, 0)
    yield "add_metadata", ("bench.result", {"reason": "done"})
    yield "finish", ()


def _write(writer_of, chunk_size: int) -> bytes:
    out = io.BytesIO()
    w = writer_of(out, chunk_size)
    for name, args in _calls():
        getattr(w, name)(*args)
    return out.getvalue()


@pytest.mark.parametrize("compression", sorted(COMPRESSION))
@pytest.mark.parametrize("chunk_size", [1 << 20, 3000])
def test_the_same_bytes_as_the_mcap_package(compression, chunk_size):
    ours = _write(lambda out, size: Writer(out, chunk_size=size, compression=compression), chunk_size)
    theirs = _write(lambda out, size: PackageWriter(out, chunk_size=size,
                                                    compression=COMPRESSION[compression]), chunk_size)
    assert ours == theirs
    r = make_reader(io.BytesIO(ours))          # and it reads, through its index, as written
    assert r.get_summary().statistics.message_count == 61
    assert [m.log_time for _, _, m in r.iter_messages(log_time_order=False)][:3] == [0, 10_000_000, 20_000_000]


@pytest.mark.parametrize("compression", ["lz4", "zstd"])
def test_a_recorded_run_is_the_package_writers_bytes(tmp_path, monkeypatch, compression):
    """A real run's archive, written again message for message by the package's Writer (the
    chunks closed where the recorder closed them, in the recorder's compression: lz4 by default,
    zstd at the recorder's level when asked), gives the same file."""
    import mcap.writer
    import zstandard
    from mcap.stream_reader import StreamReader, breakup_chunk
    from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema

    import bench.record.recorder as R
    from bench.run import run_scenario
    from bench.scenario.builtin import load_scenario
    monkeypatch.setattr(R, "COMPRESSION", compression)
    run_scenario(load_scenario("damper"), "sil", tmp_path / "run")
    monkeypatch.setattr(mcap.writer.zstandard, "compress",
                        zstandard.ZstdCompressor(level=R.ZSTD_LEVEL).compress)
    data = (tmp_path / "run" / "run.mcap").read_bytes()
    with io.BytesIO(data) as fh:
        used = {rec.compression for rec in StreamReader(fh, emit_chunks=True).records
                if isinstance(rec, Chunk)}
    assert used == {compression}
    out = io.BytesIO()
    w = PackageWriter(out, chunk_size=1 << 20, compression=COMPRESSION[compression])
    with io.BytesIO(data) as fh:
        for rec in StreamReader(fh, emit_chunks=True).records:
            if isinstance(rec, Header):
                w.start(rec.profile, rec.library)
            elif isinstance(rec, Metadata):
                w.add_metadata(rec.name, rec.metadata)
            elif isinstance(rec, Chunk):
                for inner in breakup_chunk(rec, validate_crc=True):
                    if isinstance(inner, Schema):
                        w.register_schema(inner.name, inner.encoding, inner.data)
                    elif isinstance(inner, Channel):
                        w.register_channel(inner.topic, inner.message_encoding, inner.schema_id,
                                           inner.metadata)
                    elif isinstance(inner, Message):
                        w.add_message(inner.channel_id, inner.log_time, inner.data,
                                      inner.publish_time, inner.sequence)
                w.flush()
    w.finish()
    assert out.getvalue() == data


def test_a_run_loads_neither_the_mcap_package_nor_protobuf(tmp_path):
    probe = ("import json, sys\nfrom bench.cli import main\ncode = main(sys.argv[1:])\n"
             "print(json.dumps([m for m in ('mcap', 'google.protobuf', 'foxglove_schemas_protobuf')"
             " if m in sys.modules]))")
    done = subprocess.run([sys.executable, "-c", probe, "run", "damper", "--firmware", "sil",
                           "--set", "scenario.duration=0.3", "--out", str(tmp_path / "r")],
                          capture_output=True, text=True, timeout=300)
    assert (tmp_path / "r" / "run.mcap").is_file(), done.stderr
    assert json.loads(done.stdout.strip().splitlines()[-1]) == []
