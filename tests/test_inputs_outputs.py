"""The shared input/output rules: strict numbers, NAME=VALUE, bounded input files, safe outputs."""

import json
import math
import os

import numpy as np
import pytest

from bench.files import OutputPathError, check_output_dir, check_output_file, write_csv, write_json
from bench.textfiles import InputFileError, key_line, read_json, read_toml
from bench.values import ValueTextError, parse_assignments, parse_int, parse_literal, parse_number


@pytest.mark.parametrize("text", ["1_0", "１２", "9" * 5000, "nan", "inf", "0x10", "", "1e999", " ", "1.2.3"])
def test_parse_number_refuses(text):
    with pytest.raises(ValueTextError):
        parse_number(text, "--x")


@pytest.mark.parametrize("text,value", [("1.5", 1.5), ("-2e-3", -2e-3), (".5", 0.5), ("+3", 3.0),
                                        ("7.", 7.0)])
def test_parse_number_accepts(text, value):
    assert parse_number(text) == value


def test_nonfinite_only_when_allowed():
    assert math.isinf(parse_number("-inf", allow_nonfinite=True))
    assert parse_int("-12") == -12
    with pytest.raises(ValueTextError):
        parse_int("1_000")


def test_assignments():
    got = parse_assignments(["plant.t_close=0.25", "firmware.pre_actuation=true", "name=damper"])
    assert got == {"plant.t_close": 0.25, "firmware.pre_actuation": True, "name": "damper"}
    assert parse_literal("3") == 3 and isinstance(parse_literal("3"), int)
    for bad in (["x"], ["=1"], ["x="], ["a=1", "a=2"]):
        with pytest.raises(ValueTextError):
            parse_assignments(bad)


def test_output_file_checks(tmp_path):
    src = tmp_path / "log.csv"
    src.write_text("t\n0\n")
    with pytest.raises(OutputPathError, match="input"):
        check_output_file(src, flag="--json", inputs=[src])
    link = tmp_path / "alias.csv"
    os.symlink(src, link)
    with pytest.raises(OutputPathError, match="input"):
        check_output_file(link, flag="--json", inputs=[src])
    with pytest.raises(OutputPathError, match="folder"):
        check_output_file(tmp_path, flag="--json")
    with pytest.raises(OutputPathError, match="is a file"):
        check_output_file(src / "x.json", flag="--json")
    assert check_output_file(tmp_path / "new" / "deeper" / "x.json") == tmp_path / "new" / "deeper" / "x.json"
    with pytest.raises(OutputPathError, match="is a file"):
        check_output_dir(src)
    check_output_dir(tmp_path / "fresh")
    assert not (tmp_path / "fresh").exists()  # checking makes nothing


def test_writers_round_trip(tmp_path):
    p = write_json(tmp_path / "a.json", {"x": np.float64("nan"), "y": np.arange(3), "z": np.int64(4)})
    assert json.loads(p.read_text()) == {"x": None, "y": [0, 1, 2], "z": 4}
    p = write_csv(tmp_path / "a.csv", {"t": np.array([0.0, 0.5]), "n": np.array([1, -2])})
    assert p.read_text() == "t,n\n0,1\n0.5,-2\n"
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


def test_input_files_refuse_hostile_shapes(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    big = tmp_path / "big.toml"
    big.write_text("x = " + "9" * 5000 + "\n")
    bad_utf8 = tmp_path / "b.toml"
    bad_utf8.write_bytes(b"a = 1\nb = '\xff'\n")
    for path, what in ((deep, "nested"), (big, "digits"), (bad_utf8, ":2: not UTF-8")):
        with pytest.raises(InputFileError, match=what):
            read_toml(path)
    jdeep = tmp_path / "deep.json"
    jdeep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputFileError, match="nested"):
        read_json(jdeep)
    with pytest.raises(InputFileError, match="no such"):
        read_toml(tmp_path / "missing.toml")


def test_key_line():
    text = "# c\n[plant]\nm1 = 2\n\n[[faults]]\nkind = 'bias'\n[scenario]\nseed = 3\n"
    assert key_line(text, "plant.m1") == 3
    assert key_line(text, "faults") == 5
    assert key_line(text, "faults.kind") == 6
    assert key_line(text, "scenario.seed") == 8
    assert key_line(text, "scenario.nope") is None


def test_outputs_are_ordinary_files(tmp_path):
    mask = os.umask(0o022)
    try:
        p = write_json(tmp_path / "v.json", {"a": 1})
    finally:
        os.umask(mask)
    assert p.stat().st_mode & 0o777 == 0o644
