"""bench.scenario: --set overrides, --faults merges, the resolved round trip, the registry."""

import math

import pytest

from bench.scenario import (SECTIONS, Key, ScenarioError, TableSection, load, parse_overrides,
                            register_section)

BASE = """
[scenario]
name = "swing"
duration = 2.0

[plant]
t_close = 0.2

[start]
theta1_deg = 30

[sensors.pot]
noise_lsb = 2.0

[[faults]]
kind = "bias"
target = "pot"
counts = 4

[firmware]
gains = {kp = 2.0}

[[measurements]]
name = "peak"
from = "max(plant.F_orthogonal)"
unit = "N"
high = 60
"""


@pytest.fixture
def base(tmp_path):
    path = tmp_path / "base.toml"
    path.write_text(BASE)
    return load(path)


def test_overrides_change_values_and_are_checked_like_the_file(base):
    scn = base.with_overrides(["plant.t_close=0.25", "firmware.pre_actuation=true",
                               "scenario.seed=12", "sensors.imu1.gyro.full_scale_dps=500",
                               "firmware.gains.kp=3", "measurements.peak.high=80",
                               "transport.name=serial", "transport.port=/dev/ttyUSB0"])
    assert scn.plant_parameters["t_close"] == 0.25
    assert scn.firmware["pre_actuation"] is True and scn.firmware["gains"] == {"kp": 3.0}
    assert scn.seed == 12
    assert scn.sensors == {"pot": {"noise_lsb": 2.0}, "imu1": {"gyro": {"full_scale_dps": 500}}}
    assert scn.measurements[0].high == 80.0
    assert scn.transport_options.port == "/dev/ttyUSB0"
    # the Scenario it came from is unchanged
    assert base.plant_parameters["t_close"] == 0.2 and base.seed == 0


def test_a_string_key_keeps_the_text_as_given(base):
    assert base.with_overrides(["scenario.name=2025"]).name == "2025"
    assert base.with_overrides(["scenario.description=true"]).description == "true"


def test_degrees_and_radians_replace_each_other(base):
    scn = base.with_overrides(["start.theta1=0.1"])  # the file gave theta1_deg
    assert scn.start["theta1"] == 0.1
    back = scn.with_overrides(["start.theta1_deg=45"])
    assert back.start["theta1"] == pytest.approx(math.pi / 4)


def test_later_overrides_win(base):
    scn = base.with_overrides(["plant.t_close=0.3"]).with_overrides(["plant.t_close=0.4"])
    assert scn.plant_parameters["t_close"] == 0.4


OVERRIDE_MISTAKES = [
    ("plant.t_close=-1", "--set plant.t_close: must be > 0 s, got -1"),
    ("plant.t_clsoe=0.2", "--set plant.t_clsoe: unknown plant parameter; did you mean t_close?"),
    ("scenario.duration=abc", "--set scenario.duration: must be a number, got 'abc'"),
    ("scenario.duration=nan", "--set scenario.duration: must be a finite number, got nan"),
    ("scenario.realtime=1", "--set scenario.realtime: must be true or false, got 1"),
    ("scenario.frame_rate=300", "--set scenario.frame_rate: a frame period of 1/300 s"),
    ("plant.step=0.003", "--set plant.step: a frame period"),  # names the key that changed
    ("secnario.seed=1", "--set secnario.seed: unknown section 'secnario'; did you mean scenario?"),
    ("scenario.sede=1", "--set scenario.sede: unknown key in [scenario]; did you mean seed?"),
    ("sensors.pot.noise_lbs=3", "--set sensors.pot.noise_lbs: unknown sensor parameter"),
    ("faults.start=1", "--set faults.start: [[faults]] are not set one by one"),
    ("measurements.paek.high=1", "--set measurements.paek.high: no [[measurements]] with name "
                                 "= 'paek'; did you mean peak?"),
    ("measurements.peak.hihg=1", "--set measurements.peak.hihg: unknown key in "
                                 "[[measurements]]; did you mean high?"),
    ("start.theta1_deg=1e9", "--set start.theta1_deg: must be <= 1000 rad"),
    ("transport.name=seriall", "--set transport.name: must be one of"),
    ("loop.rung=zzz", "--set loop.rung: 'zzz': unknown rung; rungs are: sil"),  # not --firmware
    ("duration=3", "--set 'duration=3': expected SECTION.KEY=VALUE"),
    ("plant.t_close", "--set 'plant.t_close': expected SECTION.KEY=VALUE"),
]


@pytest.mark.parametrize("item, message", OVERRIDE_MISTAKES,
                         ids=[i.partition("=")[0] for i, _ in OVERRIDE_MISTAKES])
def test_override_mistakes_name_the_flag(base, item, message):
    with pytest.raises(ScenarioError) as info:
        base.with_overrides([item])
    assert str(info.value).startswith(message), str(info.value)


def test_a_key_set_twice_in_one_call_is_an_error(base):
    with pytest.raises(ScenarioError, match="--set plant.t_close given twice"):
        base.with_overrides(["plant.t_close=0.3", "plant.t_close=0.4"])
    with pytest.raises(ScenarioError, match="--set plant.t_close given twice"):
        parse_overrides(["plant.t_close=0.3", "plant.t_close=0.4"])


def test_params_file_given_with_set_is_relative_to_the_cwd(base, tmp_path, monkeypatch):
    from bench.plant_params import save

    save(tmp_path / "here" / "p.toml", {"Fc1": 0.11, "t_close": 0.5})
    monkeypatch.chdir(tmp_path / "here")
    scn = base.with_overrides(["plant.params_file=p.toml"])
    assert scn.plant_parameters["Fc1"] == 0.11
    assert scn.plant_parameters["t_close"] == 0.2  # the file's explicit key still wins
    with pytest.raises(ScenarioError, match=r"^--set plant.params_file: .*no such parameter"):
        base.with_overrides(["plant.params_file=nope.toml"])


def test_a_set_value_replaces_the_files_before_the_file_is_checked(tmp_path):
    """`--set plant.t_close=0.25` over a file's bad t_close is what the run uses: file, --set and
    --faults are resolved once, so the file's value is never checked on its own (and an error
    names the source that holds the value the run would use)."""
    import argparse

    from bench.scenario import scenario_from_args
    from bench.scenario.builtin import load_scenario

    path = tmp_path / "s.toml"
    path.write_text("[plant]\nt_close = -1\nparams_file = 'missing.toml'\n")
    good = tmp_path / "p.toml"
    good.write_text("[parameters]\nFc1 = 0.2\n")
    items = ["plant.t_close=0.25", f"plant.params_file={good}"]
    args = argparse.Namespace(set=items, faults=[])
    for scn in (scenario_from_args(path, args), load_scenario(str(path), items)):
        assert scn.plant_parameters["t_close"] == 0.25 and scn.plant_parameters["Fc1"] == 0.2
    with pytest.raises(ScenarioError, match=r"^--set plant.t_close: must be > 0 s, got -2"):
        scenario_from_args(path, argparse.Namespace(set=["plant.t_close=-2"], faults=[]))


def test_faults_from_another_file_are_appended(base, tmp_path):
    extra = tmp_path / "link.toml"
    extra.write_text('[[faults]]\nkind = "latency"\ntarget = "link"\ndelay = 0.002\n'
                     '[[faults]]\nkind = "drop_messages"\ntarget = "link"\nprobability = 0.1\n')
    scn = base.add_faults_from(extra)
    assert [(f.index, f.kind) for f in scn.faults] == [(0, "bias"), (1, "latency"),
                                                       (2, "drop_messages")]
    assert len(base.faults) == 1
    # overrides made before and after the merge both hold
    scn2 = base.with_overrides(["plant.t_close=0.3"]).add_faults_from(extra) \
        .with_overrides(["scenario.seed=5"])
    assert scn2.plant_parameters["t_close"] == 0.3 and scn2.seed == 5 and len(scn2.faults) == 3


def test_a_mistake_in_an_added_faults_file_names_that_file(base, tmp_path):
    extra = tmp_path / "link.toml"
    extra.write_text('[[faults]]\nkind = "latency"\ntarget = "link"\ndelay = 0.002\n\n'
                     '[[faults]]\nkind = "jitter"\ntarget = "link"\nstd = -1\n')
    with pytest.raises(ScenarioError) as info:
        base.add_faults_from(extra)
    assert str(info.value) == f"{extra}:9: faults[2].std: must be >= 0, got -1"
    extra.write_text('[[faluts]]\nkind = "latency"\ntarget = "link"\ndelay = 0.002\n')
    with pytest.raises(ScenarioError, match=r"link\.toml:1: faluts: unknown table; did you mean"):
        base.add_faults_from(extra)


def test_the_resolved_scenario_loads_back_equal(base, tmp_path):
    from bench.plant_params import save

    save(tmp_path / "p.toml", {"Fc1": 0.11, "elbow_locked": True})
    extra = tmp_path / "link.toml"
    extra.write_text('[[faults]]\nkind = "jitter"\ntarget = "link"\nstd = 0.001\nstart = 1\n'
                     'duration = 2\n')
    scn = base.with_overrides([
        f"plant.params_file={tmp_path / 'p.toml'}", "scenario.description=a \"quoted\" ° text",
        "transport.name=can", "transport.bus_options.sleep_after_open=0",
        "start.omega2_dps=10", "firmware.trajectory=damper"]).add_faults_from(extra)
    out = tmp_path / "run" / "scenario.toml"
    out.parent.mkdir()
    out.write_text(scn.to_toml())
    again = load(out)
    assert again == scn
    assert again.dump() == scn.dump()
    assert again.plant_parameters == scn.plant_parameters
    assert again.plant_parameters["elbow_locked"] is True
    assert [f.duration for f in again.faults] == [math.inf, 2.0]
    assert again.name == "swing"  # the name stays, though the file is now scenario.toml
    # and a changed value is a different scenario
    assert again.with_overrides(["scenario.seed=1"]) != scn


def test_a_registered_section_is_read_checked_and_written(tmp_path):
    section = register_section(TableSection("rungs", "test-only section", (
        Key("timeout", "number", 0.5, unit="s", low=0, low_open=True),)))
    try:
        path = tmp_path / "s.toml"
        path.write_text("[rungs]\ntimeout = 2\n")
        scn = load(path)
        assert scn["rungs"] == {"timeout": 2.0}
        out = tmp_path / "out.toml"
        out.write_text(scn.with_overrides(["rungs.timeout=3"]).to_toml())
        assert load(out)["rungs"] == {"timeout": 3.0}
        path.write_text("[rungs]\n\ntimeout = 0\n")
        with pytest.raises(ScenarioError, match=r"s\.toml:3: rungs.timeout: must be > 0 s"):
            load(path)
        with pytest.raises(ValueError, match="already registered"):
            register_section(TableSection("rungs", "again"))
    finally:
        SECTIONS.pop("rungs")


def test_a_faults_file_that_is_not_an_array_names_its_file_and_line(base, tmp_path):
    extra = tmp_path / "link.toml"
    extra.write_text("# no tables\n\nfaults = 3\n")
    with pytest.raises(ScenarioError) as info:
        base.add_faults_from(extra)
    assert str(info.value) == f"{extra}:3: faults: must be an array of tables ([[faults]])"
