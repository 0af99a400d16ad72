"""Bad input to `bench sysid`: each ends in exit 2 with one line naming the input (before any
work), or in the right handling; a fit that fails its own quality check exits 1."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bench.cli import main
from bench.sysid import estimator, logs, run, sensing
from bench.sysid import pendulum_release as pr


def cli(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:          # argparse's own refusals
        return exc.code


@pytest.fixture(scope="module")
def release(tmp_path_factory, fmu_paths):
    out = tmp_path_factory.mktemp("bad_rel")
    info = pr.simulate(out, seed=5, theta0_deg=30.0, duration=6.0, hold=0.2)
    return out, info["log"]


def one_line_error(capsys, *words) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("bench")]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def test_json_over_its_own_log_is_refused_and_the_log_kept(release, capsys):
    out, log = release
    before = log.read_bytes()
    assert cli(["sysid", "pendulum-release", "--log", str(log), "--json-out", str(log)]) == 2
    one_line_error(capsys, "--json-out", "is an input")
    assert log.read_bytes() == before


def test_out_folder_holding_the_params_input_is_refused(release, tmp_path, capsys):
    out, log = release
    est = tmp_path / "est"
    est.mkdir()
    (est / "params.toml").write_text("[parameters]\nm1 = 4.071\n")
    assert cli(["sysid", "pendulum-release", "--log", str(log), "--params",
                str(est / "params.toml"), "--out", str(est)]) == 2
    one_line_error(capsys, "is an input")
    assert (est / "params.toml").read_text() == "[parameters]\nm1 = 4.071\n"


@pytest.mark.parametrize("case", ["json_dir", "out_file", "json_under_file"])
def test_output_paths_are_checked_before_the_fit(release, tmp_path, capsys, monkeypatch, case):
    out, log = release
    (tmp_path / "d").mkdir()
    (tmp_path / "f").write_text("x")
    flag = {"json_dir": ["--json-out", str(tmp_path / "d")],
            "out_file": ["--out", str(tmp_path / "f")],
            "json_under_file": ["--json-out", str(tmp_path / "f" / "e.json")]}[case]

    def no_fit(*a, **k):
        raise AssertionError("the fit ran before the output paths were checked")
    monkeypatch.setattr(pr.EXPERIMENT, "estimate", no_fit)
    assert cli(["sysid", "pendulum-release", "--log", str(log), *flag]) == 2
    one_line_error(capsys, flag[0])


def test_json_in_a_missing_folder_is_made(release, tmp_path, capsys):
    out, log = release
    target = tmp_path / "new" / "deeper" / "est.json"
    assert cli(["sysid", "pendulum-release", "--log", str(log), "--json-out", str(target),
                "--starts", "1", "--quiet"]) == 0
    assert json.loads(target.read_text())["quality"]["passed"] is True


def edited(log, tmp_path, name, row, value, header=None):
    lines = log.read_text().splitlines()
    body = [ln for ln in lines if not ln.startswith("#")]
    if header:
        body[0] = header
    t = body[row].split(",")[0]
    body[row] = f"{t},{value}"
    p = tmp_path / name
    p.write_text("\n".join(body) + "\n")
    return p


@pytest.mark.parametrize("value, expect", [
    ("1_0", "not a number: '1_0'"),
    ("\uff10.\uff15", "not a number"),                    # full-width digits
    ("1" * 3000, "3000 characters is not a number"),
    ("0." + "1" * 10_000_000, "field larger than field limit"),
])
def test_strange_numbers_in_a_log_exit_2_naming_the_line(release, tmp_path, capsys, value, expect):
    out, log = release
    bad = edited(log, tmp_path, "bad.csv", 100, value)
    assert cli(["sysid", "pendulum-release", "--log", str(bad)]) == 2
    one_line_error(capsys, "bad.csv", "line 101", expect)


def test_pot_counts_outside_the_register_are_refused(release, tmp_path, capsys):
    out, log = release
    t, th = np.arange(500) * 0.01, 0.4 * np.cos(4.67 * np.arange(500) * 0.01)
    counts = sensing.measure({"theta1": th}, t, 1, (sensing.POT_COLUMN,))[sensing.POT_COLUMN]
    p = logs.write_csv(tmp_path / "pot.csv", t, {"pot_adc": counts * 3})
    assert cli(["sysid", "pendulum-release", "--log", str(p)]) == 2
    one_line_error(capsys, "pot.csv", "'pot_adc'", "outside the sensor's register 0..4095")
    q = logs.write_csv(tmp_path / "potf.csv", t, {"pot_adc": counts + 0.5})
    assert cli(["sysid", "pendulum-release", "--log", str(q)]) == 2
    one_line_error(capsys, "potf.csv", "not a whole number")


def test_small_swing_in_degrees_under_a_radian_header_is_refused(tmp_path, fmu_paths, capsys):
    """A 2° release written in degrees stays within the pot's ±2.3 rad: only the fit sees it."""
    info = pr.simulate(tmp_path, seed=8, theta0_deg=2.0, duration=8.0, hold=0.3)
    log = pr.read(info["log"])
    deg = logs.write_csv(tmp_path / "deg.csv", log.t, {"theta1": np.degrees(log["theta1"])})
    assert np.max(np.abs(np.degrees(log["theta1"]))) < sensing.POT_RANGE_RAD
    assert cli(["sysid", "pendulum-release", "--log", str(deg), "--starts", "1", "--quiet"]) == 2
    one_line_error(capsys, "deg.csv", "looks like degrees")
    # the same numbers under their right name fit
    ok = logs.write_csv(tmp_path / "ok.csv", log.t, {"theta1_deg": np.degrees(log["theta1"])})
    assert cli(["sysid", "pendulum-release", "--log", str(ok), "--starts", "1", "--quiet"]) == 0


def test_a_fit_that_explains_nothing_exits_1_and_writes_no_parameters(tmp_path, fmu_paths, capsys):
    """Noise around a constant angle with one kick: no pendulum explains it."""
    rng = np.random.default_rng(3)
    t = np.arange(800) * 0.01
    theta = np.where(t > 1.0, 0.3, 0.0) + rng.normal(0, 0.02, t.size)
    p = logs.write_csv(tmp_path / "junk.csv", t, {"theta1": theta})
    est = tmp_path / "est"
    code = cli(["sysid", "pendulum-release", "--log", str(p), "--out", str(est),
                "--json-out", str(tmp_path / "e.json"), "--starts", "1", "--quiet"])
    assert code == 1
    one_line_error(capsys, "quality check", "theta1")
    doc = json.loads((tmp_path / "e.json").read_text())
    assert doc["quality"]["passed"] is False
    assert (est / "report.md").exists() and "FAILED" in (est / "report.md").read_text()
    assert not (est / "params.toml").exists()
    # accepted explicitly: exit 0, parameters written, the failure still said
    code = cli(["sysid", "pendulum-release", "--log", str(p), "--out", str(est), "--starts", "1",
                "--quiet", "--accept-poor-fit"])
    assert code == 0
    assert "quality check FAILED" in capsys.readouterr().out
    assert (est / "params.toml").exists()


def test_extra_columns_are_ignored_and_named(release, tmp_path, capsys):
    out, log = release
    body = [ln for ln in log.read_text().splitlines() if not ln.startswith("#")]
    rows = [body[0] + ",note,temp"] + [f"{ln},ok,{i}" for i, ln in enumerate(body[1:])]
    p = tmp_path / "extra.csv"
    p.write_text("\n".join(rows) + "\n")
    assert pr.read(p).columns_ignored == ["note", "temp"]
    target = tmp_path / "e.json"
    assert cli(["sysid", "pendulum-release", "--log", str(p), "--json-out", str(target),
                "--starts", "1", "--quiet"]) == 0
    assert "columns not used: note, temp" in capsys.readouterr().out
    assert json.loads(target.read_text())["columns_ignored"] == ["note", "temp"]


def test_slow_requests_are_announced_and_long_fits_show_progress(release, capsys, monkeypatch):
    out, log = release
    monkeypatch.setattr(run, "SLOW_SECONDS", 0.0)
    monkeypatch.setattr(estimator, "PROGRESS_SECONDS", 0.0)
    assert cli(["sysid", "pendulum-release", "--log", str(log), "--starts", "1"]) == 0
    err = capsys.readouterr().err
    assert "this will take about" in err.splitlines()[0]
    assert "evaluations in" in err


def test_predicted_time_grows_with_the_log(release):
    out, log = release
    short = pr.read(log)
    long_ = logs.Log(np.arange(10 ** 6) * 0.01, {"theta1": np.zeros(10 ** 6)}, "long")

    class Opts:
        starts = 3
    assert pr.EXPERIMENT.predicted_seconds(Opts, {"log": long_}) > run.SLOW_SECONDS
    assert pr.EXPERIMENT.predicted_seconds(Opts, {"log": short}) < run.SLOW_SECONDS
    assert math.isfinite(pr.EXPERIMENT.predicted_seconds(Opts, {"log": long_}))
