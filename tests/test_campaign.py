"""bench.campaign in-process: the uncertainty box (table-7.1, files, bad files), seeded sampling,
the pass rate's interval, and the margins the verdict reports."""

import math

import numpy as np
import pytest

from bench.campaign.sampling import chunks, sample_point
from bench.campaign.stats import clopper_pearson
from bench.errors import UserInputError
from bench.campaign.uncertainty import (UncertaintyError, load_uncertainty,
                                        resolve_box)
from bench.scenario.builtin import load_scenario
from bench.verdict.measurements import equals_margin, limit_margin, parse_measurement


@pytest.fixture(scope="module")
def damper():
    return load_scenario("damper")


@pytest.fixture(scope="module")
def box(damper):
    return resolve_box(load_uncertainty("table-7.1"), damper)


def _file(tmp_path, text, name="unc.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# --- the box --------------------------------------------------------------------------------

def test_table_7_1_is_the_thesis_box_about_the_scenario(damper, box):
    """eq 7.20/7.21: parameter x (1 +- uncertainty); the start angle +-5 deg about [start]."""
    from bench.plant import parameter_defaults
    dims = {d.key: d for d in box.dimensions}
    defaults = parameter_defaults()
    for name, rel in (("m1", 0.02), ("m2", 0.02), ("lc1", 0.15), ("lc2", 0.15), ("I1", 0.15),
                      ("I2", 0.15), ("Fc1", 0.30), ("Fc2", 0.30), ("fv1", 0.30), ("fv2", 0.30)):
        d = dims[f"plant.{name}"]
        assert d.nominal == defaults[name]
        assert math.isclose(d.low, defaults[name] * (1 - rel)) and math.isclose(d.high, defaults[name] * (1 + rel))
        assert d.distribution == "uniform"
    for k in ("theta1", "theta2"):
        d = dims[f"start.{k}"]
        assert d.nominal == damper.start[k] != 0.0          # the pose at release, not zero
        assert math.isclose(d.high - d.nominal, math.radians(5.0))
        assert math.isclose(d.nominal - d.low, math.radians(5.0))


def test_box_follows_the_scenarios_own_values():
    scn = load_scenario("damper", ["plant.m1=5.0"])
    d = {d.key: d for d in resolve_box(load_uncertainty("table-7.1"), scn).dimensions}["plant.m1"]
    assert (d.nominal, d.low, d.high) == (5.0, 5.0 * 0.98, 5.0 * 1.02)


def test_a_keys_own_table_wins_over_its_group(tmp_path, damper):
    unc = load_uncertainty(str(_file(tmp_path, "[Fc1]\nabsolute = 0.01\n\n[friction]\nrelative = 0.3\n"
                                               "[theta2]\nabsolute_deg = 1\ndistribution = 'normal'\nsigma = 0.5\n")))
    spreads = {s.key: s for s in unc.spreads}
    assert (spreads["plant.Fc1"].kind, spreads["plant.Fc1"].amount) == ("absolute", 0.01)
    assert (spreads["plant.Fc2"].kind, spreads["plant.Fc2"].amount) == ("relative", 0.3)
    assert spreads["start.theta2"].distribution == "normal"
    assert math.isclose(spreads["start.theta2"].sigma, math.radians(0.5))
    assert "plant.m1" not in spreads


@pytest.mark.parametrize("text, says", [
    ("[masses\nrelative = 0.02\n", "not valid TOML"),
    ("[mases]\nrelative = 0.02\n", "masses"),                      # the closest name
    ("[m7]\nrelative = 0.02\n", "unknown parameter or group"),
    ("[masses]\nrelative = -0.02\n", "must be >= 0"),
    ("[masses]\nrelative = 0.02\nabsolute = 0.1\n", "not relative and absolute"),
    ("[masses]\n", "give one of relative"),
    ("[masses]\nrelative = 0.02\ndistribution = 'gauss'\n", "is not one of"),
    ("[masses]\nrelative = 0.02\ndistribution = 'normal'\n", "needs sigma"),
    ("[masses]\nrelative = 0.02\nsigma = 0.01\n", "only for distribution"),
    ("[masses]\nabsolute_deg = 2\n", "only for start angles"),
    ("[masses]\nrelative = 0.02\nspread = 1\n", "unknown key"),
    ("[theta1_0]\nabsolute = 0.1\n", "varied as theta1"),
    ("description = 'nothing'\n", "declares no spread"),
])
def test_bad_uncertainty_files_are_one_line_errors(tmp_path, text, says):
    path = _file(tmp_path, text)
    with pytest.raises(UserInputError) as e:
        load_uncertainty(str(path))
    assert says in str(e.value) and str(path) in str(e.value) and "\n" not in str(e.value)


def test_a_limit_the_plant_refuses_is_an_error_before_work(tmp_path, damper):
    unc = load_uncertainty(str(_file(tmp_path, "[eta_gear]\nrelative = 0.5\n")))   # 0.72 x 1.5 > 1
    with pytest.raises(UncertaintyError, match=r"plant.eta_gear: the box's upper limit 1\.08"):
        resolve_box(unc, damper)
    with pytest.raises(UncertaintyError, match="neither table-7.1 nor an existing file"):
        load_uncertainty(str(tmp_path / "missing.toml"))


# --- sampling -------------------------------------------------------------------------------

def test_sample_i_depends_only_on_seed_and_i(box):
    forwards = [sample_point(box, 7, i) for i in range(20)]
    backwards = [sample_point(box, 7, i) for i in reversed(range(20))][::-1]
    assert forwards == backwards                                   # order of drawing: no effect
    assert sample_point(box, 7, 3) == forwards[3]
    assert sample_point(box, 8, 3) != forwards[3]                   # the seed matters
    assert len({tuple(p.values()) for p in forwards}) == 20         # and the index
    for workers in (1, 2, 5):                                       # chunks cover every index once
        assert sorted(i for c in chunks(range(37), workers) for i in c) == list(range(37))


def _jaw_above_line(scn, point) -> float:
    """The free jaw's height above the line at a point's start pose (m), from the geometry."""
    from bench.plant import parameter_defaults
    p = {**parameter_defaults(), **scn.plant_parameters}
    t1, t2 = point["start.theta1"], point["start.theta2"]
    return -(p["l1"] * math.cos(t1) + p["l2"] * math.cos(t1 + t2)) - p["line_y"]


def test_impossible_start_poses_are_drawn_again_seeded_by_seed_and_i(damper):
    """Table 7.1's +-5 deg about the damper's release pose puts the jaw up to 0.2 m above the
    line in about a third of the box: those draws are put back. Each sample's accepted draw is
    one the plant starts from, depends on (seed, i) alone, and the box is otherwise sampled
    as drawn (a first draw the plant accepts is kept)."""
    from bench.campaign.samples import CampaignSpec, SampleRunner
    spec = CampaignSpec("damper", (), (), 5, "sil", load_uncertainty("table-7.1"), scratch="")
    a, b = SampleRunner(spec), SampleRunner(spec)
    got = [a.point(i) for i in range(40)]
    assert [b.point(i) for i in reversed(range(40))][::-1] == got     # order and runner: no effect
    draws = [d for _, d in got]
    assert 0 < sum(d > 0 for d in draws) < 30                         # some, not most, redrawn
    capture = 0.5 * (0.108 - 0.0386)                                  # the jaw's reach to the line
    for i, (point, draw) in enumerate(got):
        assert a.start_check.refusal(a.scenario_at(point)) is None
        first = sample_point(a.box, 5, i)
        assert (point == first) == (draw == 0)
        if draw:
            assert a.start_check.refusal(a.scenario_at(first)) is not None
            assert _jaw_above_line(damper, first) > capture            # refused: link 2 in the line
        assert _jaw_above_line(damper, point) < 0.5 * 0.108 + 0.01     # kept: jaw at most near it


@pytest.mark.parametrize("dist", ["uniform", "normal", "triangular"])
def test_samples_lie_within_the_box_and_fill_it(tmp_path, damper, dist):
    sigma = "\nsigma = 0.05" if dist == "normal" else ""     # half the spread: truncated at 2 sigma
    unc = load_uncertainty(str(_file(tmp_path, f"[masses]\nrelative = 0.1\ndistribution = '{dist}'{sigma}\n")))
    b = resolve_box(unc, damper)
    pts = np.array([[p[k] for k in b.keys()] for p in (sample_point(b, 1, i) for i in range(1500))])
    for j, d in enumerate(b.dimensions):
        assert d.low <= pts[:, j].min() and pts[:, j].max() <= d.high
        near = 0.1 * d.half
        assert pts[:, j].min() < d.low + near and pts[:, j].max() > d.high - near   # reaches the edges
        assert abs(np.median(pts[:, j]) - d.nominal) < 0.1 * d.half                  # symmetric
    # the share within half the spread: 1/2 (uniform), 0.683/0.954 (normal), 3/4 (triangular)
    inner = np.mean(np.abs(pts[:, 0] - b.dimensions[0].nominal) < 0.5 * b.dimensions[0].half)
    low, high = {"uniform": (0.45, 0.55), "normal": (0.66, 0.77), "triangular": (0.7, 0.8)}[dist]
    assert low < inner < high


# --- the interval ---------------------------------------------------------------------------

def test_clopper_pearson_interval():
    assert clopper_pearson(10, 10) == (pytest.approx(0.025 ** 0.1), 1.0)
    assert clopper_pearson(0, 10) == (0.0, pytest.approx(1 - 0.025 ** 0.1))
    lo, hi = clopper_pearson(5, 10)
    assert lo == pytest.approx(0.18709, abs=1e-4) and hi == pytest.approx(0.81291, abs=1e-4)
    lo, hi = clopper_pearson(990, 1000)
    assert lo == pytest.approx(0.98166, abs=1e-4) and hi == pytest.approx(0.99519, abs=1e-4)
    for n in (1, 7, 100):
        for k in range(n + 1):
            lo, hi = clopper_pearson(k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0


# --- margins --------------------------------------------------------------------------------

def test_margin_is_the_signed_distance_to_the_nearest_limit():
    both = parse_measurement({"name": "t", "from": "max(plant.theta1)", "low": 0.0, "high": 8.0})
    assert limit_margin(both, 5.0) == 3.0 and limit_margin(both, 1.0) == 1.0
    assert limit_margin(both, 9.5) == -1.5 and limit_margin(both, -2.0) == -2.0
    assert limit_margin(both, 8.0) == 0.0                       # on the limit: passes, margin 0
    assert limit_margin(both, math.nan) == -math.inf
    high = parse_measurement({"name": "f", "from": "max(plant.F_orthogonal)", "high": 180.0})
    assert limit_margin(high, 130.0) == 50.0 and limit_margin(high, 200.0) == -20.0
    flag = parse_measurement({"name": "c", "from": "final(plant.holding_b)", "equals": True})
    assert equals_margin(flag, True, 1.0, 1.0) == 0.0 and equals_margin(flag, False, 0.0, 1.0) == -1.0
    count = parse_measurement({"name": "n", "from": "answers.missing", "equals": 0})
    assert equals_margin(count, False, 3.0, 0.0) == -3.0


def test_verdict_json_carries_each_margin(tmp_path):
    import json
    from bench.run import run_scenario
    scn = load_scenario("position-step-10", ["scenario.duration=2.5",
                                              "measurements.steady_state_error.high=0.001"])
    v = run_scenario(scn, "sil", tmp_path / "run", record=False)
    got = {m["name"]: m for m in json.loads((tmp_path / "run" / "verdict.json").read_text())["measurements"]}
    for mv in v.measurements:
        m = mv.measurement
        j = got[m.name]
        assert j["passed"] == (j["margin"] is not None and j["margin"] >= 0)
        if m.equals is None and j["value"] is not None:
            assert j["margin"] == pytest.approx(min(x for x in (
                None if m.low is None else j["value"] - m.low,
                None if m.high is None else m.high - j["value"]) if x is not None))
    assert got["steady_state_error"]["margin"] < 0 and got["answers_missing"]["margin"] == 0.0


def test_a_sample_without_its_wire_frames_measures_the_same(tmp_path):
    """A campaign sample keeps no wire frames (keep_frames=False: no digest either); every
    measurement and margin is the one a recorded run of the same point gives."""
    from bench.run import run_scenario
    scn = load_scenario("damper")
    lean = run_scenario(scn, "sil", tmp_path / "lean", record=False,
                        loop_options={"keep_frames": False})
    full = run_scenario(scn, "sil", tmp_path / "full")
    assert lean.extra["record_sha256"] is None and full.extra["record_sha256"]
    assert lean.passed and full.passed
    assert [(m.measurement.name, m.value, m.margin) for m in lean.measurements] == \
        [(m.measurement.name, m.value, m.margin) for m in full.measurements]
    assert lean.answers == full.answers


def test_samples_on_one_restarted_plant_give_the_rows_of_new_instances(tmp_path, monkeypatch):
    """A worker runs every sample on one plant instance (restarted at each point) and writes
    no file; each row, reasons included, is the one a run on a new instance into a run folder
    gives (failed samples too: the obstacle in the way)."""
    import bench.files
    from bench.campaign.samples import CampaignSpec, SampleRunner
    from bench.plant import Plant
    made, written = [], []
    init, write = Plant.__init__, bench.files._atomic_write
    monkeypatch.setattr(Plant, "__init__", lambda self, *a, **k: made.append(1) or
                        init(self, *a, **k))
    monkeypatch.setattr(bench.files, "_atomic_write", lambda path, w: written.append(path) or
                        write(path, w))
    spec = CampaignSpec("damper", ("plant.obstacle_x=0.35", "plant.obstacle_height=0.4"), (), 1,
                        "sil", load_uncertainty("table-7.1"), str(tmp_path / "scratch"))
    runner = SampleRunner(spec)
    rows = [runner.run(i) for i in range(4)]
    assert len(made) == 1 and written == []
    assert any(not r["passed"] for r in rows), "the obstacle should fail some samples"
    for i, row in enumerate(rows):
        keys = runner.box.keys()
        again = SampleRunner(spec).run(i, {k: row[k] for k in keys}, out_dir=tmp_path / f"s{i}")
        assert (tmp_path / f"s{i}" / "verdict.json").is_file()
        assert {k: v for k, v in again.items() if k != "draw"} == \
            {k: v for k, v in row.items() if k != "draw"}
