"""`bench campaign` end to end, as a user runs it (subprocess): the files and their columns, the
table the same for any worker count and for Ray, a row rerun alone, the search on toys, and bad
input refused before any work."""

import csv
import json
import math
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH = [sys.executable, "-m", "bench"]

# A 1 s position step: the campaign's subject in these tests (cheap, and it passes nominally).
STEP = """\
[scenario]
name = "step1"
duration = 1.0

[firmware]
mode = "position"
config = { pos_theta2_ref = 0.17453292519943295 }

[[measurements]]
name = "steady_state_error"
from = "settled_error(plant.theta2, 0.17453292519943295, 0.5)"
unit = "deg"
high = 2.0

[[measurements]]
name = "overshoot"
from = "overshoot(plant.theta2, 0.1, 0.17453292519943295)"
unit = "%"
high = 40.0

[[measurements]]
name = "answers_missing"
from = "answers.missing"
equals = 0

[[measurements]]
name = "holding"
from = "final(telemetry.fsm_state)"
equals = "TRACK"
"""

# A toy for the search: only the start angle varies (+-5 deg); LIMIT decides whether it can fail.
TOY = """\
[scenario]
name = "toy"
duration = 0.1

[firmware]
mode = "idle"

[[measurements]]
name = "start_angle"
from = "max(plant.theta1, 0.0, 0.02)"
unit = "deg"
high = LIMIT
"""
TOY_BOX = "[theta1]\nabsolute_deg = 5.0\n\n[masses]\nrelative = 0.02\n"


def bench(*args, timeout=600, cwd=REPO):
    return subprocess.run([*BENCH, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def _table(path: Path):
    import pyarrow.parquet as pq
    return pq.read_table(path)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    (d / "step1.toml").write_text(STEP)
    (d / "toy_box.toml").write_text(TOY_BOX)
    for name, limit in (("toy_breakable", "2.0"), ("toy_unbreakable", "1e9")):
        (d / f"{name}.toml").write_text(TOY.replace("LIMIT", limit))
    return d


@pytest.fixture(scope="module")
def campaign(files, tmp_path_factory):
    """8 samples of the step with 2 workers: (process, its folder)."""
    out = tmp_path_factory.mktemp("campaign") / "c"
    proc = bench("campaign", files / "step1.toml", "--samples", 8, "--seed", 3, "--workers", 2,
                 "--out", out)
    return proc, out


def test_a_small_campaign_writes_its_files(campaign, files):
    proc, out = campaign
    assert proc.returncode in (0, 1), proc.stderr
    assert "Traceback" not in proc.stderr
    result = json.loads((out / "campaign.json").read_text())
    assert result["samples"] == 8 and result["seed"] == 3
    rate = result["pass_rate"]
    assert rate["value"] == result["passed"] / 8
    assert rate["low"] <= rate["value"] <= rate["high"] and "Clopper-Pearson" in rate["method"]
    assert proc.returncode == (0 if result["passed"] == 8 else 1)
    # the table, in both formats, with every column
    table = _table(out / "samples.parquet")
    keys = [d["key"] for d in result["uncertainty"]["box"]]
    ms = ["steady_state_error", "overshoot", "answers_missing", "holding"]
    assert table.column_names == ["sample", "draw", *keys, *[c for m in ms for c in (m, m + ".margin")],
                                  "passed", "reason", "rerun"]
    rows = table.to_pylist()
    assert [r["sample"] for r in rows] == list(range(8))
    assert all(r["draw"] == 0 for r in rows)     # a hanging robot: every start pose possible
    assert result["redrawn"]["draws_put_back"] == 0
    with open(out / "samples.csv", newline="") as fh:
        text = list(csv.DictReader(fh))
    assert list(text[0]) == table.column_names
    for r, t in zip(rows, text):
        for k in keys + [m + ".margin" for m in ms]:
            assert float(t[k]) == r[k]                               # the same numbers, exactly
        assert t["passed"] == ("true" if r["passed"] else "false") and t["rerun"] == r["rerun"]
    # every row: inside the box, passed exactly when every margin is >= 0
    box = {d["key"]: d for d in result["uncertainty"]["box"]}
    for r in rows:
        assert all(box[k]["low"] <= r[k] <= box[k]["high"] for k in keys)
        assert r["passed"] == all(r[m + ".margin"] >= 0 for m in ms)
        assert r["holding"] in ("TRACK", "WAIT_SWITCH", "INIT", "FAULT", None)
    # the worst sample per measurement, with its parameters and margin, and its run folder
    for m in ms:
        w = result["worst"][m]
        assert w["margin"] == min(r[m + ".margin"] for r in rows)
        assert w["parameters"] == {k: rows[w["sample"]][k] for k in keys}
        run = out / w["run"]
        assert (run / "run.mcap").is_file() and (run / "verdict.json").is_file()
    assert result["worst_reproduced"] is True
    for png in ("pass_fail.png", "worst_cases.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # progress on stderr although it is no terminal
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("campaign step1: ")]
    assert lines and lines[-1].startswith("campaign step1: 8/8, pass rate") and "ETA" in lines[-1]


def test_sample_i_is_seeded_by_seed_and_i_alone(campaign, files):
    """The rows' points are sample_point(box, seed, i): nothing of the run (workers, order)."""
    from bench.campaign.sampling import sample_point
    from bench.campaign.uncertainty import load_uncertainty, resolve_box
    from bench.scenario.builtin import load_scenario
    _, out = campaign
    box = resolve_box(load_uncertainty("table-7.1"), load_scenario(str(files / "step1.toml"), seed=3))
    for r in _table(out / "samples.parquet").to_pylist():
        assert {k: r[k] for k in box.keys()} == sample_point(box, 3, r["sample"], r["draw"])


def test_the_worker_count_changes_no_row(campaign, files, tmp_path):
    _, out = campaign
    proc = bench("campaign", files / "step1.toml", "--samples", 8, "--seed", 3, "--workers", 1,
                 "--out", tmp_path / "one")
    assert proc.returncode in (0, 1), proc.stderr
    assert _table(tmp_path / "one" / "samples.parquet").equals(_table(out / "samples.parquet"))


def test_ray_gives_the_same_table(campaign, files, tmp_path):
    pytest.importorskip("ray")       # make setup installs the [ray] extra; skipped only without it
    _, out = campaign
    proc = bench("campaign", files / "step1.toml", "--samples", 8, "--seed", 3, "--workers", 2,
                 "--engine", "ray", "--out", tmp_path / "ray")
    assert proc.returncode in (0, 1), proc.stderr
    assert _table(tmp_path / "ray" / "samples.parquet").equals(_table(out / "samples.parquet"))


def test_a_row_reruns_alone_with_its_measurements(campaign, tmp_path):
    _, out = campaign
    rows = _table(out / "samples.parquet").to_pylist()
    row = max(rows, key=lambda r: r["overshoot"])           # any row: take an interesting one
    args = shlex.split(row["rerun"])
    assert args[:2] == ["bench", "run"] and args[-2] == "--out"
    sets = dict(args[i + 1].split("=", 1) for i, a in enumerate(args) if a == "--set")
    keys = [d["key"] for d in json.loads((out / "campaign.json").read_text())["uncertainty"]["box"]]
    assert keys and all(float(sets[k]) == row[k] for k in keys), (sets, row)   # that point, exactly
    proc = bench(*args[1:-1], tmp_path / "again")
    assert proc.returncode == (0 if row["passed"] else 1), proc.stderr
    verdict = json.loads((tmp_path / "again" / "verdict.json").read_text())
    for m in verdict["measurements"]:
        assert m["value"] == row[m["name"]] and m["margin"] == row[m["name"] + ".margin"], m["name"]


def _search(files, out, name, budget):
    return bench("campaign", files / f"{name}.toml", "--search", "--samples", budget,
                 "--uncertainty", files / "toy_box.toml", "--workers", 2, "--out", out)


def test_search_finds_a_failing_point_in_the_box_that_fails_when_replayed(files, tmp_path):
    proc = _search(files, tmp_path / "s", "toy_breakable", 16)
    assert proc.returncode == 1, proc.stderr                  # documented: a failure found
    result = json.loads((tmp_path / "s" / "search.json").read_text())
    assert result["found"] is True
    point = result["point"]
    box = {d["key"]: d for d in result["uncertainty"]["box"]}
    assert all(box[k]["low"] <= v <= box[k]["high"] for k, v in point["parameters"].items())
    x = point["spreads_from_nominal"]["start.theta1"]
    assert math.degrees(point["parameters"]["start.theta1"]) > 2.0 and 0.4 < x <= 1.0
    assert point["distance"] == pytest.approx(math.hypot(*point["spreads_from_nominal"].values()))
    assert point["failed"] == ["start_angle"] and result["replayed_fails"] is True
    # every evaluation lay in the box; the nominal (evaluation 0) passes
    evals = _table(tmp_path / "s" / "search.parquet").to_pylist()
    assert evals[0]["passed"] and len(evals) <= 16
    assert all(box[k]["low"] <= e[k] <= box[k]["high"] for e in evals for k in box)
    # the scenario file anyone replays: it fails
    replay = bench("run", tmp_path / "s" / "falsified.toml", "--out", tmp_path / "replay")
    assert replay.returncode == 1, replay.stderr
    assert json.loads((tmp_path / "s" / "falsified" / "verdict.json").read_text())["passed"] is False


def test_search_on_an_unbreakable_scenario_reports_no_failure(files, tmp_path):
    proc = _search(files, tmp_path / "s", "toy_unbreakable", 8)
    assert proc.returncode == 0, proc.stderr                  # documented: none found
    result = json.loads((tmp_path / "s" / "search.json").read_text())
    assert result["found"] is False and result["closest"]["passed"] is True
    assert "no failing point" in proc.stdout
    assert not (tmp_path / "s" / "falsified.toml").exists()


@pytest.mark.parametrize("case", ["samples0", "unknown", "negative", "malformed", "out_holds_input",
                                  "address_without_ray", "out_is_a_file", "foreign_out"])
def test_bad_input_is_one_line_exit_2_before_any_work(files, tmp_path, case):
    out = tmp_path / "out"
    unc = tmp_path / "unc.toml"
    unc.write_text({"unknown": "[mases]\nrelative = 0.02\n",
                    "negative": "[friction]\nrelative = -0.3\n",
                    "malformed": "[friction\nrelative = 0.3\n"}.get(case, TOY_BOX))
    args = ["campaign", files / "step1.toml", "--samples", 0 if case == "samples0" else 4,
            "--uncertainty", unc, "--out", out]
    if case == "out_holds_input":
        out.mkdir()
        inside = out / "unc.toml"
        inside.write_text(TOY_BOX)
        args[args.index(unc)] = inside
    if case == "address_without_ray":
        args += ["--address", "127.0.0.1:6379"]
    if case == "out_is_a_file":
        out.write_text("x")
    if case == "foreign_out":
        out.mkdir()
        (out / "notes.txt").write_text("mine")
    proc = bench(*args, timeout=120)
    assert proc.returncode == 2, (case, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    error = [ln for ln in proc.stderr.splitlines() if "error:" in ln]
    assert len(error) == 1, proc.stderr
    expect = {"samples0": "--samples", "unknown": "did you mean masses", "negative": "must be >= 0",
              "malformed": "not valid TOML", "out_holds_input": "holds an input",
              "address_without_ray": "--address is for --engine ray", "out_is_a_file": "is a file",
              "foreign_out": "not a campaign's"}[case]
    assert expect in error[0], error[0]
    if case not in ("out_holds_input", "out_is_a_file", "foreign_out"):
        assert not out.exists()                                 # nothing written
    assert "campaign step1:" not in proc.stderr                 # no sample ran


def _children(pid: int) -> set[int]:
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.add(int(stat.parent.name))
    return out


def _descendants(pid: int) -> set[int]:
    out, todo = set(), [pid]
    while todo:
        kids = _children(todo.pop())
        out |= kids
        todo += kids
    return out


def _cmdline(pid: int) -> str:
    """A process's command line; "" once it has gone (it may end between listing and reading)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return ""


def _alive(pids) -> set[int]:
    live = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            live.add(p)
    return live


def test_a_killed_campaign_takes_its_workers_with_it(files, tmp_path):
    """SIGKILL leaves the bench no chance to clean up: each worker's lifeline ends it (and
    removes the scratch folder) instead of letting it run its chunk of samples for nobody."""
    import os
    import signal
    import time
    long = files / "step_long.toml"
    # long in wall time whatever the bench's speed: at the native lane's 200-300x a 600 s sample
    # takes 2-3 s, so a worker's chunk of samples lasts far longer than the 5 s the test waits
    # (with 60 s samples a chunk ended within it, and a worker without its lifeline exited then)
    long.write_text(STEP.replace("duration = 1.0", "duration = 600.0"))
    args = ["campaign", long, "--samples", 256, "--workers", 2, "--out", tmp_path / "c"]
    proc = subprocess.Popen([*BENCH, *map(str, args)], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    workers = set()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(workers) < 2:
            workers = {p for p in _descendants(proc.pid)
                       if "forkserver" in _cmdline(p) and _children(p) == set()}
            time.sleep(0.2)
        assert len(workers) >= 2, "the campaign started no workers"
        scratch = [d for d in Path("/dev/shm").glob("bench-campaign-*")
                   if any((d / f"worker-{w}").exists() for w in workers)]
        time.sleep(1.0)                                   # into a chunk of samples
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        end = time.monotonic() + 5.0                      # a chunk of 16 samples takes longer
        while _alive(workers) and time.monotonic() < end:
            time.sleep(0.1)
        assert not _alive(workers), f"workers still running after the bench was killed: {_alive(workers)}"
        time.sleep(0.5)
        assert not any(d.exists() for d in scratch)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for p in _alive(workers):                         # only when the test failed
            os.kill(p, signal.SIGKILL)
