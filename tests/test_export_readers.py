"""Exports any reader takes with its defaults: every channel group of a run as CSV and Parquet,
read by pandas and polars without options, has the right dtypes (integers for counts and seq,
booleans for flags, state names as strings, floats for the rest), floats that read back exactly,
and units spelled one way (Parquet field metadata; the CSV's CSVW sidecar). A sysid log is a
header and rows, its metadata beside it."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import polars as pl
import pyarrow.parquet as pq
import pytest

from bench.cli import main
from bench.record.reader import open_run
from bench.units import spell

GROUPS = ("plant", "sensors", "sensors_si", "actuators", "telemetry")
# What each column is, written out here (not read from the exporter)
PLANT_FLAGS = {"caught", "detached", "collided", "stuck1", "stuck2", "holding_a", "holding_b",
               "elbow_stop", "sliding"}
FSM_STATES = {"INIT", "WAIT_SWITCH", "DELAY", "RELEASE", "DETECT_FALL", "TRACK", "CATCH", "DONE",
              "FAULT"}
# units spelled the one way, as a reader meets them
SPELLED = {("plant", "motor_torque"): "N m", ("plant", "imu1_fx"): "m/s^2",
           ("plant", "alpha1"): "rad/s^2", ("telemetry", "ctrl_torque"): "N m",
           ("sensors_si", "imu1_ax"): "m/s^2", ("plant", "gripper_pos"): "",
           ("sensors", "pot_adc"): "count", ("plant", "caught"): ""}


def expected_kind(group: str, name: str) -> str:
    if name == "t":
        return "float"
    if group == "sensors" or (group == "telemetry" and name == "seq"):
        return "int"
    if (group == "plant" and name in PLANT_FLAGS) or \
            (group == "actuators" and name in ("motor_enable", "answered")):
        return "bool"
    if group == "telemetry" and name == "fsm_state":
        return "name"
    return "float"


PANDAS = {"float": lambda d: d == np.float64, "int": lambda d: d == np.int64,
          "bool": lambda d: d == np.bool_,
          "name": lambda d: pd.api.types.is_string_dtype(d) or d == object}
POLARS = {"float": pl.Float64, "int": pl.Int64, "bool": pl.Boolean, "name": pl.String}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A short run at the process rung, every group exported both ways."""
    tmp = tmp_path_factory.mktemp("export")
    run = tmp / "run"
    assert main(["run", "position-step-10", "--firmware", "process", "--set",
                 "scenario.duration=1.5", "--out", str(run)]) in (0, 1)   # cut short: may fail
    for g in GROUPS:
        assert main(["export", str(run), "--channel", g, "--csv", str(tmp / f"{g}.csv")]) == 0
        assert main(["export", str(run), "--channel", g, "--parquet", str(tmp / f"{g}.parquet")]) == 0
    return tmp, open_run(run).record


@pytest.mark.parametrize("group", GROUPS)
def test_pandas_and_polars_defaults_give_the_dtypes(exported, group):
    tmp, record = exported
    t, cols = record.group(group)
    names = ["t", *cols]
    frames = {"pandas csv": pd.read_csv(tmp / f"{group}.csv"),
              "pandas parquet": pd.read_parquet(tmp / f"{group}.parquet"),
              "polars csv": pl.read_csv(tmp / f"{group}.csv"),
              "polars parquet": pl.read_parquet(tmp / f"{group}.parquet")}
    for how, df in frames.items():
        assert list(df.columns) == names, how
        assert len(df) == len(t), how
        for n in names:
            kind = expected_kind(group, n)
            dtype = df[n].dtype
            ok = PANDAS[kind](dtype) if how.startswith("pandas") else dtype == POLARS[kind]
            assert ok, (how, n, kind, dtype)
    df = frames["pandas csv"]
    for n in names:       # the values themselves: floats exact, the rest as recorded
        want = t if n == "t" else cols[n]
        kind = expected_kind(group, n)
        if kind == "float":
            np.testing.assert_array_equal(df[n].to_numpy(), want)      # shortest round trip
        elif kind == "int":
            np.testing.assert_array_equal(df[n].to_numpy(), want.astype(np.int64))
        elif kind == "bool":
            np.testing.assert_array_equal(df[n].to_numpy(), want != 0)
        else:
            assert set(df[n]) <= FSM_STATES and df[n].iloc[0] == "INIT"


def test_csv_floats_are_shortest_round_trip_text(exported):
    tmp, record = exported
    text = (tmp / "plant.csv").read_text().splitlines()
    header = text[0].split(",")
    first = dict(zip(header, text[1].split(",")))
    assert first["t"] == "0.0" and first["theta1"] == repr(float(record.group("plant")[1]["theta1"][0]))
    for line in text[1:]:
        for cell in line.split(","):
            assert not cell.startswith("0.0499999"), cell     # no %.17g noise


def _units_parquet(path):
    return {f.name: f.metadata[b"unit"].decode() for f in pq.read_schema(path)}


def _units_csv(path):
    meta = json.loads(path.with_name(path.name + "-metadata.json").read_text())
    assert meta["url"] == path.name
    return {c["name"]: c["schema:unitText"] for c in meta["tableSchema"]["columns"]}


@pytest.mark.parametrize("group", GROUPS)
def test_units_are_spelled_one_way_in_both_formats(exported, group):
    tmp, _ = exported
    csv_units = _units_csv(tmp / f"{group}.csv")
    assert csv_units == _units_parquet(tmp / f"{group}.parquet")
    for name, unit in csv_units.items():
        assert spell(unit) == unit, (name, unit)
        assert unit not in ("1", "N.m", "m/s2", "counts") and "." not in unit, (name, unit)
    for (g, n), unit in SPELLED.items():
        if g == group:
            assert csv_units[n] == unit, (n, csv_units[n])


def test_csv_sidecar_says_each_column_type(exported):
    tmp, _ = exported
    meta = json.loads((tmp / "telemetry.csv-metadata.json").read_text())
    cols = {c["name"]: c for c in meta["tableSchema"]["columns"]}
    assert cols["seq"]["datatype"] == "integer" and cols["fsm_state"]["datatype"] == "string"
    assert cols["fsm_state"]["schema:valueReference"]["5"] == "TRACK"
    names = json.loads(pq.read_schema(tmp / "telemetry.parquet").field("fsm_state").metadata[b"names"])
    assert names["5"] == "TRACK"


def test_spell_is_one_form():
    assert [spell(u) for u in ("N.m", "N m", "m/s2", "m/s^2", "kg.m2", "1", "", "counts")] == [
        "N m", "N m", "m/s^2", "m/s^2", "kg m^2", "", "", "count"]


@pytest.mark.parametrize("experiment, name, what", [
    ("motor-step", "step.csv", "motor-step simulate"),
    ("double-pendulum-release", "double_release.csv", "double-pendulum-release simulate")])
def test_a_sysid_log_reads_with_defaults(tmp_path, experiment, name, what):
    assert main(["sysid", experiment, "simulate", "--out", str(tmp_path)]) == 0
    path = tmp_path / name
    assert not path.read_text().startswith("#")
    pdf, plf = pd.read_csv(path), pl.read_csv(path)
    assert pdf.columns[0] == "t" and plf.columns[0] == "t"
    assert list(pdf.columns) == plf.columns
    for n in pdf.columns:
        assert pdf[n].dtype in (np.float64, np.int64), (name, n, pdf[n].dtype)
        assert plf[n].dtype in (pl.Float64, pl.Int64), (name, n, plf[n].dtype)
    meta = json.loads((tmp_path / f"{name}-metadata.json").read_text())
    assert what in meta["dc:description"]
    cols = {c["name"]: c for c in meta["tableSchema"]["columns"]}
    assert list(cols) == list(pdf.columns) and cols["t"]["schema:unitText"] == "s"
    for n, c in cols.items():
        assert c["datatype"] == ("integer" if pdf[n].dtype == np.int64 else "double"), n
