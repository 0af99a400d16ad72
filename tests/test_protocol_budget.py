"""The full sensor set fits in <= 100 bytes on the serial wire (framing, CRC, COBS and the
delimiter included), so a 1 kHz sensor stream fits a 1 Mbaud link; docs/protocol.md states it."""

from __future__ import annotations

import re
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from protocols import codec, frames, serial_framing, spec

SPEC = spec.load()
SENSORS = SPEC.by_kind("sensors")
DOC = Path(__file__).resolve().parents[1] / "docs" / "protocol.md"
BUDGET = 100
BITS_PER_BYTE_8N1 = 10


def wire_size(raw: dict) -> int:
    values = {s.name: raw[s.name] for m in SENSORS for s in m.signals}
    return len(serial_framing.encode_packet(frames.pack(codec.encode("sensors", values))))


def extreme(which: str) -> dict:
    return {s.name: getattr(s, which) for m in SENSORS for s in m.signals}


def test_worst_case_sensor_frame_fits_the_budget():
    # no zero byte anywhere (all 0x7f.. / 0xff..) is the worst case for COBS
    nonzero = {s.name: (s.raw_max if s.raw_max != 4095 else 0x0F0F) for m in SENSORS
               for s in m.signals}
    sizes = {name: wire_size(raw) for name, raw in
             {"max": extreme("raw_max"), "min": extreme("raw_min"), "nonzero": nonzero}.items()}
    worst = max(sizes.values())
    assert worst <= BUDGET, sizes
    assert worst * BITS_PER_BYTE_8N1 * 1000 <= 1_000_000  # 1 kHz frames on 1 Mbaud 8N1
    # the bound is analytic: COBS adds 1 byte per started 254, the delimiter 1
    data = sum(m.dlc for m in SENSORS)
    payload = frames.HEADER_SIZE + len(SENSORS) * frames.MSG_OVERHEAD + data
    assert worst == serial_framing.max_packet_size(payload)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.fixed_dictionaries({s.name: st.integers(s.raw_min, s.raw_max)
                              for m in SENSORS for s in m.signals}))
def test_every_sensor_frame_fits_the_budget(raw):
    assert wire_size(raw) <= BUDGET


def test_protocol_doc_states_the_computed_budget():
    text = DOC.read_text()
    m = re.search(r"\*\*serial packet, total\*\*\s*\|\s*\*\*(\d+)\*\*", text)
    assert m, "docs/protocol.md lacks the byte-budget total row"
    assert int(m.group(1)) == wire_size(extreme("raw_max"))
