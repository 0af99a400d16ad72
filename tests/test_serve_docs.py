"""docs/serve.md stays true: its Zenoh configs parse, name the service's keys, and its key table
lists exactly the keys the service declares."""

import re
from pathlib import Path

import zenoh

from bench.serve import REQUESTS, STREAMS, request_key, stream_key

DOC = (Path(__file__).resolve().parents[1] / "docs" / "serve.md").read_text()


def test_the_json5_examples_are_zenoh_configs():
    blocks = re.findall(r"```json5\n(.*?)```", DOC, re.S)
    assert len(blocks) == 2
    modes = [zenoh.Config.from_json5(b).get_json("mode") for b in blocks]
    assert modes == ['"client"', '"router"']
    router = zenoh.Config.from_json5(blocks[1])
    assert router.get_json("access_control/enabled") == "true"
    assert router.get_json("access_control/default_permission") == '"deny"'
    for s in STREAMS:
        assert stream_key("bench-1", s) in blocks[1]


def test_the_key_table_is_the_service_s():
    table = set(re.findall(r"^\| `(brachiator/<bench_id>/service/[^`]+)`", DOC, re.M))
    keys = {stream_key("<bench_id>", s) for s in STREAMS} | {request_key("<bench_id>", r) for r in REQUESTS}
    assert table == keys
