"""A lean MCAP writer: the bytes `mcap.writer.Writer` (mcap 1.6, the pinned package) writes for
the same calls, at a fraction of its cost and import time.

    w = Writer(sink, chunk_size=1 << 20, compression="zstd")
    w.start(profile, library)
    sid = w.register_schema(name, encoding, data); cid = w.register_channel(topic, enc, sid, meta)
    w.add_message(cid, log_time, data, publish_time, sequence)
    w.add_metadata(name, {k: v}); w.flush(); w.finish()

Why not the package's Writer: it builds each record through a BytesIO with a struct.pack per
field and a dataclass per message (about 15 µs a message, most of the bare writer's cost in
benchmarks/bench_recorder.py), and `mcap.writer` imports importlib.metadata for its version
(≈ 15 ms of every `bench run`). Here a record is one struct.pack into a bytearray.

The file is the package's, byte for byte, in the same options the recorder always used: chunked,
every index (chunk, message, metadata; attachment group empty), schemas and channels repeated in
the summary, statistics, summary offsets, summary CRC on, data-section CRC off (0); lz4 frames
(`lz4.frame.compress`, the recorder's: bench.record.recorder.COMPRESSION), or zstd at zstandard's
default level (one compressor reused: the same bytes as `zstandard.compress`) or at the level given.
tests/test_record_writer.py writes the same calls through both and compares the files.
One difference in how the bytes reach the output: a chunk and its message indexes go in one
write, and DataEnd, the summary, the footer and the closing magic in one, so a failed write
(bench.record.sink) cuts the file at a whole chunk.
"""

from __future__ import annotations

import struct
import zlib

import lz4.frame    # the recorder's compression (imported with the writer: not inside a run's wall_s)

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS = 0x07, 0x08, 0x0B
OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F
OP_ATTACHMENT_INDEX = 0x0A

_MSG = struct.Struct("<BQHIQQ")          # opcode, length, channel, sequence, log, publish time
_MSG_FIXED = 2 + 4 + 8 + 8
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")


def _str(s: str) -> bytes:
    b = s.encode()
    return _U32.pack(len(b)) + b


def _map(d: dict) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in d.items())
    return _U32.pack(len(body)) + body


def record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


def data_end(crc: int = 0) -> bytes:
    return record(OP_DATA_END, _U32.pack(crc))


def footer(summary_start: int = 0, summary_offset_start: int = 0, crc: int = 0) -> bytes:
    return record(OP_FOOTER, struct.pack("<QQI", summary_start, summary_offset_start, crc))


ZSTD_LEVEL = 3     # zstandard's default, the package's (zstandard.compress)


def _compressor(compression: str, level: int | None = None):
    """(the chunk's compression name, bytes -> compressed bytes); `level` zstd's."""
    if compression == "zstd":
        import zstandard
        return "zstd", zstandard.ZstdCompressor(level=ZSTD_LEVEL if level is None else level).compress
    if compression == "lz4":
        return "lz4", lz4.frame.compress
    if compression in ("none", ""):
        return "", bytes
    raise ValueError(f"compression {compression!r}: zstd, lz4 or none")


class Writer:
    """MCAP to `out` (anything with write(bytes)); the same records as mcap.writer.Writer."""

    def __init__(self, out, chunk_size: int = 1 << 20, compression: str = "zstd",
                 level: int | None = None):
        self._out = out
        self._pos = 0                      # bytes written so far
        self._chunk_size = chunk_size
        self._compression, self._compress = _compressor(compression, level)
        self._chunk = bytearray()          # the chunk in progress (uncompressed records)
        self._chunk_n = 0
        self._chunk_t0 = self._chunk_t1 = 0
        self._chunk_index: dict[int, list] = {}   # channel -> [log_time, offset, ...] this chunk
        self._schemas: list[bytes] = []    # records, for the summary
        self._channels: list[bytes] = []
        self._counts: dict[int, int] = {}  # channel -> messages (in order of its first)
        self._n = 0                        # messages and their time span in closed chunks:
        self._t0 = self._t1 = 0            # every message is in one, closed before the summary
        self._metadata = 0
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []

    def _write(self, data) -> None:
        self._out.write(data)
        self._pos += len(data)

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MAGIC)
        self._write(record(OP_HEADER, _str(profile) + _str(library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        rec = record(OP_SCHEMA, struct.pack("<H", sid) + _str(name) + _str(encoding)
                     + _U32.pack(len(data)) + bytes(data))
        self._schemas.append(rec)
        self._chunk += rec
        self._maybe_finalize()
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict | None = None) -> int:
        cid = len(self._channels) + 1
        rec = record(OP_CHANNEL, struct.pack("<HH", cid, schema_id) + _str(topic)
                     + _str(message_encoding) + _map(metadata or {}))
        self._channels.append(rec)
        self._chunk += rec
        self._maybe_finalize()
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        self._counts[channel_id] = self._counts.get(channel_id, 0) + 1
        chunk = self._chunk
        if self._chunk_n == 0:
            self._chunk_t0 = log_time
        elif log_time < self._chunk_t0:
            self._chunk_t0 = log_time
        if log_time > self._chunk_t1:
            self._chunk_t1 = log_time
        index = self._chunk_index.get(channel_id)
        if index is None:
            index = self._chunk_index[channel_id] = []
        index += (log_time, len(chunk))
        self._chunk_n += 1
        chunk += _MSG.pack(OP_MESSAGE, _MSG_FIXED + len(data), channel_id, sequence, log_time,
                           publish_time)
        chunk += data
        if len(chunk) > self._chunk_size:
            self._finalize()

    def add_many(self, channel_id: int, log_times: list, data: list, sequence: int) -> None:
        """add_message(channel_id, log_times[i], data[i], log_times[i], sequence + i) for each i
        (the same bytes, in one loop: a chunk's /robot)."""
        if not data:
            return
        chunk = self._chunk
        if len(chunk) + sum(map(len, data)) + _MSG.size * len(data) > self._chunk_size:
            for i, (log_time, d) in enumerate(zip(log_times, data)):   # a chunk closes between
                self.add_message(channel_id, log_time, d, log_time, sequence + i)
            return
        self._counts[channel_id] = self._counts.get(channel_id, 0) + len(data)
        lo, hi = min(log_times), max(log_times)
        self._chunk_t0 = lo if self._chunk_n == 0 else min(self._chunk_t0, lo)
        self._chunk_t1 = max(self._chunk_t1, hi)
        index = self._chunk_index.setdefault(channel_id, [])
        pack, op, fixed = _MSG.pack, OP_MESSAGE, _MSG_FIXED
        for seq, log_time, d in zip(range(sequence, sequence + len(data)), log_times, data):
            index += (log_time, len(chunk))
            chunk += pack(op, fixed + len(d), channel_id, seq, log_time, log_time)
            chunk += d
        self._chunk_n += len(data)

    def add_records(self, channel_id: int, records: bytes, offsets: list, log_times: list) -> None:
        """Message records on channel_id made elsewhere (bench.record.foxglove.Scene.records:
        the bytes add_message would write for each), each at its offset in `records`."""
        n = len(offsets)
        if not n:
            return
        chunk = self._chunk
        if len(chunk) + len(records) > self._chunk_size:     # a chunk closes between them
            ends = [*offsets[1:], len(records)]
            for at, end, log_time in zip(offsets, ends, log_times):
                head = _MSG.unpack_from(records, at)
                self.add_message(channel_id, log_time, records[at + _MSG.size:end], head[5],
                                 head[3])
            return
        self._counts[channel_id] = self._counts.get(channel_id, 0) + n
        lo, hi = min(log_times), max(log_times)
        self._chunk_t0 = lo if self._chunk_n == 0 else min(self._chunk_t0, lo)
        self._chunk_t1 = max(self._chunk_t1, hi)
        base = len(chunk)
        index = self._chunk_index.setdefault(channel_id, [])
        for log_time, at in zip(log_times, offsets):
            index += (log_time, base + at)
        chunk += records
        self._chunk_n += n

    def add_metadata(self, name: str, data: dict) -> None:
        rec = record(OP_METADATA, _str(name) + _map(data))
        self._metadata_indexes.append(record(OP_METADATA_INDEX, struct.pack("<QQ", self._pos, len(rec))
                                             + _str(name)))
        self._metadata += 1
        self._write(rec)

    def flush(self) -> None:
        """Close the chunk in progress (if it holds a message) and write it."""
        self._finalize()

    def _maybe_finalize(self) -> None:
        if len(self._chunk) > self._chunk_size:
            self._finalize()

    def _finalize(self) -> None:
        if self._chunk_n == 0:
            return
        raw = self._chunk
        packed = self._compress(raw)
        comp = _str(self._compression)
        chunk = record(OP_CHUNK, struct.pack("<QQQI", self._chunk_t0, self._chunk_t1, len(raw),
                                             zlib.crc32(raw)) + comp + _U64.pack(len(packed)) + packed)
        at = self._pos + len(chunk)
        indexes, offsets = [], []
        for cid, flat in self._chunk_index.items():
            offsets.append(struct.pack("<HQ", cid, at))
            rec = record(OP_MESSAGE_INDEX, struct.pack(f"<HI{len(flat)}Q", cid, len(flat) * 8, *flat))
            indexes.append(rec)
            at += len(rec)
        index_bytes = b"".join(indexes)
        self._chunk_indexes.append(record(OP_CHUNK_INDEX, b"".join((
            struct.pack("<QQQQI", self._chunk_t0, self._chunk_t1, self._pos, len(chunk),
                        10 * len(offsets)), *offsets, _U64.pack(len(index_bytes)), comp,
            struct.pack("<QQ", len(packed), len(raw))))))
        self._write(chunk + index_bytes)
        if self._n == 0:
            self._t0, self._t1 = self._chunk_t0, self._chunk_t1
        else:
            self._t0, self._t1 = min(self._t0, self._chunk_t0), max(self._t1, self._chunk_t1)
        self._n += self._chunk_n
        self._chunk = bytearray()
        self._chunk_n = 0
        self._chunk_t0 = self._chunk_t1 = 0
        self._chunk_index = {}

    def finish(self) -> None:
        """The last chunk, DataEnd, the summary (schemas, channels, statistics, indexes, their
        offsets), the footer and the closing magic."""
        self._finalize()
        end = data_end()
        start = self._pos + len(end)
        stats = record(OP_STATISTICS, b"".join((
            struct.pack("<QHIIIIQQI", self._n, len(self._schemas), len(self._channels), 0,
                        self._metadata, len(self._chunk_indexes), self._t0, self._t1,
                        10 * len(self._counts)),
            *(struct.pack("<HQ", c, n) for c, n in self._counts.items()))))
        groups = ((OP_SCHEMA, self._schemas), (OP_CHANNEL, self._channels),
                  (OP_STATISTICS, [stats]), (OP_CHUNK_INDEX, self._chunk_indexes),
                  (OP_ATTACHMENT_INDEX, []), (OP_METADATA_INDEX, self._metadata_indexes))
        parts, offsets, at = [], [], start
        for op, recs in groups:
            body = b"".join(recs)
            parts.append(body)
            offsets.append(record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, at, len(body))))
            at += len(body)
        summary = b"".join(parts + offsets)
        offset_start = at
        head = struct.pack("<BQQQ", OP_FOOTER, 8 + 8 + 4, start if summary else 0, offset_start)
        crc = zlib.crc32(head, zlib.crc32(summary))
        self._write(end + summary + footer(start if summary else 0, offset_start, crc) + MAGIC)
