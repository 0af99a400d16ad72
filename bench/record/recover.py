"""`bench record recover`: an archive cut short (SIGKILL, power loss, a full disk) made whole.

Reads every whole record of the input (up to its last intact chunk) and writes them to a new,
indexed MCAP file with a summary, so any MCAP tool opens it. The input is never written to.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from mcap.writer import CompressionType, Writer

from bench.files import check_output_file, ordinary_mode
from bench.record.reader import scan
from bench.record.recorder import RECOVERED


def recover(in_path, out_path) -> dict:
    """Write the readable part of `in_path` to `out_path`; returns what was kept and lost."""
    in_path, out_path = Path(in_path), Path(out_path)
    check_output_file(out_path, flag="--out", inputs=[in_path])
    s = scan(in_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out_path.name}.", suffix=".tmp", dir=out_path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            w = Writer(fh, compression=CompressionType.ZSTD)
            w.start(profile="brachiator-bench", library="bench record recover")
            schema_ids = {sid: w.register_schema(sc.name, sc.encoding, sc.data)
                          for sid, sc in s["schemas"].items()}
            channel_ids = {cid: w.register_channel(ch.topic, ch.message_encoding,
                                                   schema_ids.get(ch.schema_id, 0), dict(ch.metadata))
                           for cid, ch in s["channels"].items()}
            for m in s["metadata_order"]:
                w.add_metadata(m.name, dict(m.metadata))
            for m in s["order"]:
                w.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
            info = {"source": str(in_path), "was_complete": str(s["complete"]).lower(),
                    "damage": s["damage"] or "", "chunks": str(s["chunks"]),
                    "messages": str(s["messages"])}
            w.add_metadata(RECOVERED, info)
            w.finish()
            fh.flush()
            os.fsync(fh.fileno())
        ordinary_mode(tmp)
        os.replace(tmp, out_path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return {"in": str(in_path), "out": str(out_path), "complete": s["complete"],
            "damage": s["damage"], "chunks": s["chunks"], "messages": s["messages"]}
