"""Log reading and validation for sysid: every kind of bad log gets a clear error naming the problem,
and the CLI turns it into exit code 2 with that message (no traceback)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bench.cli import main
from bench.sysid import logs, sensing
from bench import plant_params as params_file
from bench.sysid.errors import SysidError
from bench.sysid.pendulum_release import read as read_release


def swing(n: int = 500, dt: float = 0.01, amp: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * dt
    return t, amp * np.cos(4.67 * t) * np.exp(-0.05 * t)


def write(path, header: str, rows) -> str:
    with open(path, "w") as fh:
        fh.write(header + "\n")
        for r in rows:
            fh.write(",".join(str(v) for v in r) + "\n")
    return str(path)


def good_rows():
    t, th = swing()
    return [(f"{a:.3f}", f"{b:.6f}") for a, b in zip(t, th)]


def test_good_log_reads_in_si(tmp_path):
    log = read_release(write(tmp_path / "ok.csv", "t,theta1", good_rows()))
    assert len(log) == 500
    assert log.columns_used == {"theta1": "theta1"}
    assert log.dt == pytest.approx(0.01)
    t, th = swing()
    np.testing.assert_allclose(log["theta1"], np.round(th, 6))


def test_degrees_column_and_raw_counts_convert_to_radians(tmp_path):
    t, th = swing()
    deg = read_release(write(tmp_path / "deg.csv", "t,theta1_deg",
                             [(f"{a:.3f}", f"{math.degrees(b):.6f}") for a, b in zip(t, th)]))
    np.testing.assert_allclose(deg["theta1"], th, atol=1e-7)
    counts = sensing.measure({"theta1": th}, t, 3, (sensing.POT_COLUMN,))[sensing.POT_COLUMN]
    raw = read_release(write(tmp_path / "raw.csv", "t,pot_adc",
                             [(f"{a:.3f}", int(c)) for a, c in zip(t, counts)]))
    # within the pot's noise (1.5 LSB) plus half a count, at 5 sigma
    assert np.max(np.abs(raw["theta1"] - th)) < 5 * sensing.pot_sigma_rad() + sensing.POT_RAD_PER_COUNT


@pytest.mark.parametrize("case, expect", [
    ("nan", "NaN"),
    ("gap", "gap of"),
    ("backwards", "not increasing"),
    ("degrees", "looks like degrees"),
    ("degrees_small", "looks like degrees"),
    ("missing", "missing column for theta1"),
    ("no_t", "no time column 't'"),
    ("short", "too short"),
    ("short_time", "too short"),
    ("text", "not a number"),
    ("ragged", "fields"),
    ("empty_cell", "is empty"),
    ("millis", "milliseconds"),
    ("duplicate", "given twice"),
])
def test_bad_logs_name_the_problem(tmp_path, case, expect):
    rows = good_rows()
    header = "t,theta1"
    if case == "nan":
        rows[123] = (rows[123][0], "nan")
    elif case == "gap":
        rows = rows[:200] + rows[260:]
    elif case == "backwards":
        rows[300], rows[301] = rows[301], rows[300]
    elif case == "degrees":
        t, th = swing()
        rows = [(f"{a:.3f}", f"{math.degrees(b):.4f}") for a, b in zip(t, th)]
    elif case == "degrees_small":      # a 5° release in degrees: beyond the pot's ±133° range
        t, th = swing(amp=math.radians(5.0))
        rows = [(f"{a:.3f}", f"{math.degrees(b):.4f}") for a, b in zip(t, th)]
    elif case == "missing":
        header = "t,angle"
    elif case == "no_t":
        header = "time,theta1"
    elif case == "short":
        rows = rows[:40]
    elif case == "short_time":
        t, th = swing(n=150, dt=0.01)
        rows = [(f"{a:.3f}", f"{b:.6f}") for a, b in zip(t, th)]
    elif case == "text":
        rows[10] = (rows[10][0], "abc")
    elif case == "ragged":
        rows[10] = (rows[10][0], rows[10][1], "7")
    elif case == "empty_cell":
        rows[10] = (rows[10][0], "")
    elif case == "millis":
        rows = [(f"{i * 10}", v) for i, (_, v) in enumerate(rows)]
    elif case == "duplicate":
        header = "t,theta1,theta1_deg"
        rows = [(a, b, "0") for a, b in rows]
    path = write(tmp_path / f"{case}.csv", header, rows)
    with pytest.raises(SysidError, match=expect):
        read_release(path)


def test_error_names_the_line(tmp_path):
    rows = good_rows()
    rows[123] = (rows[123][0], "nan")
    path = write(tmp_path / "nan.csv", "t,theta1", rows)
    with pytest.raises(SysidError, match=r"line 125"):      # header is line 1
        read_release(path)


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(SysidError, match="no such log file"):
        read_release(tmp_path / "nope.csv")
    p = tmp_path / "log.parquet"
    p.write_text("x")
    with pytest.raises(SysidError, match="unknown log format"):
        read_release(p)
    e = tmp_path / "empty.csv"
    e.write_text("")
    with pytest.raises(SysidError, match="empty"):
        read_release(e)


@pytest.mark.parametrize("case, expect", [("gap", "gap of"), ("degrees", "looks like degrees"),
                                          ("missing", "missing column")])
def test_cli_exit_2_with_message(tmp_path, capsys, case, expect):
    rows = good_rows()
    header = "t,theta1"
    if case == "gap":
        rows = rows[:100] + rows[150:]
    elif case == "degrees":
        rows = [(a, f"{float(b) * 57.3:.4f}") for a, b in rows]
    else:
        header = "t,theta"
    path = write(tmp_path / "bad.csv", header, rows)
    code = main(["sysid", "pendulum-release", "--log", path, "--json-out", str(tmp_path / "o.json")])
    err = capsys.readouterr().err
    assert code == 2
    assert expect in err and "bad.csv" in err
    assert "Traceback" not in err
    assert not (tmp_path / "o.json").exists()


def cli(argv) -> int:
    """bench's exit code, argparse's own refusals (SystemExit 2) included."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def test_cli_usage_errors_exit_2(tmp_path, capsys):
    assert main(["sysid", "pendulum-release"]) == 2
    assert "needs --log" in capsys.readouterr().err
    assert main(["sysid", "motor-step", "simulate"]) == 2
    assert "needs --out" in capsys.readouterr().err
    assert main(["sysid", "pendulum-release", "simulate", "--out", str(tmp_path),
                 "--param", "m9=3"]) == 2
    assert "m9" in capsys.readouterr().err


def test_write_csv_reads_back(tmp_path):
    t, th = swing()
    p = logs.write_csv(tmp_path / "w.csv", t, {"theta1": th}, comment="made by a test")
    assert p.read_text().startswith("t,theta1\n")       # the header first: what made it goes beside
    meta = json.loads(p.with_name("w.csv-metadata.json").read_text())
    assert meta["dc:description"] == "made by a test" and meta["url"] == "w.csv"
    assert [(c["name"], c["schema:unitText"]) for c in meta["tableSchema"]["columns"]] == [
        ("t", "s"), ("theta1", "rad")]
    log = read_release(p)
    np.testing.assert_allclose(log["theta1"], th, rtol=1e-8, atol=1e-12)


from hypothesis import given, settings, strategies as st  # noqa: E402

_cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.integers(-10 ** 6, 10 ** 6).map(str),
                  st.sampled_from(["", "abc", "1e999", "-", " ", "0x10", "nan", "1,5"]))


@settings(max_examples=150, deadline=None)
@given(header=st.lists(st.sampled_from(["t", "theta1", "theta1_deg", "pot_adc", "x", "", "t "]),
                       min_size=0, max_size=4),
       rows=st.lists(st.lists(_cell, min_size=0, max_size=5), min_size=0, max_size=120),
       tail=st.booleans())
def test_arbitrary_csv_gives_a_log_or_a_sysid_error(tmp_path_factory, header, rows, tail):
    """Whatever the file holds, the reader returns a valid log or raises SysidError: never an
    uncaught exception (which the CLI would show as a traceback)."""
    path = tmp_path_factory.mktemp("fuzz") / "f.csv"
    lines = [",".join(header)] + [",".join(r) for r in rows]
    if tail:      # a good block after the noise, so that valid logs are reached sometimes
        lines += [f"{i * 0.01:.2f},{0.3 * math.cos(i * 0.05):.5f}" for i in range(300)]
    path.write_text("\n".join(lines) + "\n")
    try:
        log = read_release(path)
    except SysidError as exc:
        assert str(exc).startswith(str(path))
        return
    assert np.all(np.diff(log.t) > 0) and np.all(np.isfinite(log["theta1"]))


@pytest.mark.parametrize("argv, expect", [
    (["pendulum-release", "simulate", "--duration", "-1"], "argument --duration: -1.0: must be > 0"),
    (["double-pendulum-release", "simulate", "--hold", "-1"], "argument --hold: -1.0: must be >= 0"),
    (["pendulum-release", "simulate", "--theta1", "nan"], "argument --theta1"),
    (["motor-step", "simulate", "--volts", "1000"], "--volts 1000.0 is outside ±V_supply"),
    (["current-limits", "simulate", "--volts", "60"], "--volts 60.0 is outside ±V_supply"),
    (["gripper-load", "simulate", "--capacity", "-5"], "must exceed the hanging mass's weight"),
    (["pendulum-release", "--log", "x.csv", "--starts", "0"], "argument --starts: must be >= 1"),
    (["pendulum-release", "--log", "x.csv", "--starts", "100000"], "argument --starts: must be <= 50"),
    (["pendulum-release", "simulate", "--seed", "-1"], "argument --seed: must be >= 0"),
])
def test_cli_bad_numbers_exit_2_before_any_work(tmp_path, capsys, argv, expect):
    out = tmp_path / "out"
    assert cli(["sysid", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err
    assert not out.exists()
