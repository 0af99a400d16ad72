"""The shared vectors (protocols/vectors/*.json) pass in Python, in cantools and in C."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import cantools
import pytest

from protocols import codec, frames, generate_c, serial_framing, spec
from protocols.errors import DecodeError, FrameError

ROOT = Path(__file__).resolve().parents[1]
VEC = ROOT / "protocols" / "vectors"
C_DIR = ROOT / "protocols" / "c"
MESSAGES = json.loads((VEC / "messages.json").read_text())
FRAMES = json.loads((VEC / "frames.json").read_text())
SERIAL = json.loads((VEC / "serial.json").read_text())
CFLAGS = ["-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion",
          "-Wsign-conversion", "-Wshadow"]


def test_vectors_cover_every_message_and_kind():
    names = {m.name for m in spec.load().messages}
    assert {v["message"] for v in MESSAGES["vectors"]} == names
    assert {v["message"] for v in MESSAGES["invalid"]} == names
    assert {v["kind"] for v in FRAMES["vectors"]} == set(codec.KINDS)
    kinds = {k for s in SERIAL["streams"] for k, n in s["errors"].items() if n}
    assert kinds == set(serial_framing.ERROR_KINDS)


@pytest.mark.parametrize("v", MESSAGES["vectors"], ids=lambda v: f"{v['message']}-{v['case']}")
def test_message_vector_python(v):
    data = bytes.fromhex(v["data"])
    assert codec.decode_message((v["id"], data)) == (v["message"], v["values"])
    assert codec.encode_message(v["message"], v["values"]) == (v["id"], data)


def test_message_vectors_cantools():
    db = cantools.database.load_file(str(spec.DBC_PATH))
    for v in MESSAGES["vectors"]:
        data = bytes.fromhex(v["data"])
        decoded = db.decode_message(v["id"], data, decode_choices=False)
        for name, value in v["values"].items():
            assert decoded[name] == pytest.approx(value, abs=1e-9), (v["message"], name)


@pytest.mark.parametrize("v", MESSAGES["invalid"],
                         ids=lambda v: f"{v['message']}-{v['error']}-{v.get('signal', '')}")
def test_invalid_message_vector_python(v):
    with pytest.raises(DecodeError) as exc:
        codec.decode_message((v["id"], bytes.fromhex(v["data"])))
    assert exc.value.kind == v["error"]
    assert v["message"] in str(exc.value)
    if "signal" in v:
        assert v["signal"] in str(exc.value)


@pytest.mark.parametrize("v", FRAMES["vectors"], ids=lambda v: f"{v['kind']}-{v['case']}")
def test_frame_vector_python(v):
    msgs = [(cid, bytes.fromhex(d)) for cid, d in v["msgs"]]
    payload = bytes.fromhex(v["payload"])
    packet = bytes.fromhex(v["packet"])
    assert codec.encode(v["kind"], v["values"]) == msgs
    assert frames.pack(msgs) == payload
    assert serial_framing.encode_packet(payload) == packet
    dec = serial_framing.PacketDecoder()
    (got,) = dec.feed(packet)
    assert codec.decode(frames.unpack(got)) == (v["kind"], v["values"])


@pytest.mark.parametrize("v", FRAMES["invalid"], ids=lambda v: v["error"])
def test_invalid_frame_vector_python(v):
    with pytest.raises(FrameError) as exc:
        frames.unpack(bytes.fromhex(v["payload"]))
    assert exc.value.kind == v["error"]


@pytest.mark.parametrize("s", SERIAL["streams"], ids=lambda s: s["name"])
@pytest.mark.parametrize("chunk", [1, 7, None])
def test_serial_vector_python(s, chunk):
    data = bytes.fromhex(s["stream"])
    dec = serial_framing.PacketDecoder(max_payload=SERIAL["max_payload"])
    got = []
    step = chunk or len(data)
    for i in range(0, len(data), step):  # the result must not depend on how bytes arrive
        got += dec.feed(data[i:i + step])
    assert [p.hex() for p in got] == s["payloads"]
    assert dec.errors == s["errors"]


def _build(tmp_path: Path, vectors_header: str | None = None) -> Path:
    if shutil.which("gcc") is None:
        pytest.fail("gcc is required (the firmware side of the protocol is C)")
    src = tmp_path / "src"
    shutil.copytree(C_DIR, src)
    if vectors_header is not None:
        (src / "brp_vectors.h").write_text(vectors_header)
    exe = tmp_path / "test_vectors"
    cmd = ["gcc", *CFLAGS, "-I", str(src), str(src / "brp_framing.c"),
           str(src / "brp_messages.c"), str(src / "test_vectors.c"), "-o", str(exe)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return exe


def test_c_vectors_pass(tmp_path):
    exe = _build(tmp_path)
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout
    checks = int(res.stdout.strip().splitlines()[-1].split()[0])
    assert "0 failures" in res.stdout and checks > 1000


def test_c_vector_program_catches_a_wrong_vector(tmp_path):
    """The C checks can fail: one flipped bit in each kind of vector is caught."""
    sp = spec.load()
    files = {p.name: p.read_text() for p in VEC.glob("*.json")}
    msgs = json.loads(files["messages.json"])
    data = bytearray.fromhex(msgs["vectors"][0]["data"])
    data[0] ^= 1
    msgs["vectors"][0]["data"] = data.hex()
    ser = json.loads(files["serial.json"])
    ser["streams"][0]["errors"]["crc"] = 1
    files["messages.json"] = json.dumps(msgs)
    files["serial.json"] = json.dumps(ser)
    header = generate_c.render_vectors(sp, {VEC / n: t for n, t in files.items()})
    exe = _build(tmp_path, next(iter(header.values())))
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 1
    assert "FAIL stream two_frames: crc errors 0, expected 1" in res.stdout
    assert "m.protocol_version ==" in res.stdout or "memcmp(out, bytes" in res.stdout
