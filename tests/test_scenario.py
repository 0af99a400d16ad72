"""bench.scenario: loading, defaults, and every kind of mistake named by file, line and key."""

import math

import pytest

from bench.errors import UserInputError
from bench.scenario import ScenarioError, from_tables, load


def write(tmp_path, text, name="scn.toml"):
    p = tmp_path / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8")
    return p


def error_of(path):
    with pytest.raises(ScenarioError) as info:
        load(path)
    return str(info.value)


def test_an_empty_file_gives_the_seeded_defaults(tmp_path):
    scn = load(write(tmp_path, "", "quiet_swing.toml"))
    assert scn.name == "quiet_swing"
    assert (scn.duration, scn.seed, scn.frame_rate, scn.realtime) == (10.0, 0, 100.0, False)
    assert scn.plant_step == 1e-3 and scn.steps_per_frame == 10
    assert scn.start == {"theta1": 0.0, "theta2": 0.0, "omega1": 0.0, "omega2": 0.0}
    assert scn.faults == [] and scn.measurements == [] and scn.sensors == {}
    assert scn.transport == "inproc"
    assert scn.firmware == {"mode": "brachiate", "gains": {}, "pre_actuation": False,
                            "trajectory": "damper", "config": {}}
    assert scn["loop"] == {"rung": "sil", "answer_timeout": 0.5, "handshake_timeout": 3.0,
                           "stall_limit": 60.0, "startup_timeout": 60.0, "lost_after": 3,
                           "allow_duplicates": False, "allow_unsent_seq": False,
                           "allow_unexpected_control": False}
    assert issubclass(ScenarioError, UserInputError)


def test_values_are_read_and_converted(tmp_path):
    scn = load(write(tmp_path, """
[scenario]
name = "swing"
duration = 2
seed = 7
frame_rate = 50
[plant]
t_close = 0.25
elbow_locked = true
[start]
theta1_deg = 30
omega2_dps = -90
theta2 = 0.1
[sensors.imu1.gyro]
full_scale_dps = 500
[[faults]]
kind = "bias"
target = "pot"
counts = 4
[transport]
name = "serial"
port = "/dev/ttyUSB0"
[firmware]
mode = "position"
gains = {kp = 2, kd = 0.5}
pre_actuation = true
[[measurements]]
name = "peak"
from = "max(plant.F_orthogonal)"
unit = "N"
high = 60
"""))
    assert (scn.name, scn.duration, scn.seed, scn.frame_rate) == ("swing", 2.0, 7, 50.0)
    assert isinstance(scn.duration, float) and scn.steps_per_frame == 20
    assert scn.start["theta1"] == pytest.approx(math.radians(30))
    assert scn.start["omega2"] == pytest.approx(math.radians(-90))
    assert scn.start["theta2"] == 0.1
    params = scn.plant_parameters
    assert params["t_close"] == 0.25 and params["elbow_locked"] is True
    assert params["theta1_0"] == pytest.approx(math.radians(30)) and "step" not in params
    assert scn.sensors == {"imu1": {"gyro": {"full_scale_dps": 500}}}
    (fault,) = scn.faults
    assert (fault.kind, fault.target, fault["counts"]) == ("bias", "pot", 4)
    assert scn.transport == "serial" and scn.transport_options.port == "/dev/ttyUSB0"
    assert scn.firmware == {"mode": "position", "gains": {"kp": 2.0, "kd": 0.5},
                            "pre_actuation": True, "trajectory": "damper", "config": {}}
    (m,) = scn.measurements
    assert (m.name, m.source, m.unit, m.high) == ("peak", "max(plant.F_orthogonal)", "N", 60.0)


def test_the_sensor_suite_follows_the_scenario(tmp_path):
    scn = load(write(tmp_path, '[plant]\nT_ambient = 263.15\n[sensors.pot]\nnoise_lsb = 0\n'
                               '[[faults]]\nkind = "stuck"\ntarget = "pot"\ncounts = 100\n'))
    suite = scn.sensor_suite()
    frame = suite.sample({"theta1": 0.3, "theta2": 0.0, "imu1_fx": 0.0, "imu1_fy": 9.81,
                          "imu1_wz": 0.0, "imu2_fx": 0.0, "imu2_fy": 9.81, "imu2_wz": 0.0,
                          "motor_current": 0.0, "line_dist": 1.0, "gripper_pos": 0.0}, 0.0)
    assert frame["pot_adc"] == 100
    tmp = suite.to_si({"imu1_temp": frame["imu1_temp"]})["imu1_temp"]
    assert tmp < 0  # T_ambient -10 °C reached the IMU's temperature model


# (file text, line, key, reason) for every kind of mistake a scenario file can hold
MISTAKES = [
    ("[[fault]]\nkind = 'bias'\n", 1, "fault", "unknown table; did you mean [[faults]]?"),
    ("[scenario]\n\n[[faluts]]\nkind = 'bias'\n", 3, "faluts",
     "unknown table; did you mean [[faults]]?"),
    ("[senors.pot]\nnoise_lsb = 1\n", 1, "senors", "unknown table; did you mean [sensors]?"),
    ("[measurement]\nname = 'x'\n", 1, "measurement",
     "unknown table; did you mean [[measurements]]?"),
    ("# top\nduration = 3\n", 2, "duration",
     "a key outside any table; did you mean [scenario] duration?"),
    ("[scenario]\ndurashun = 3\n", 2, "scenario.durashun",
     "unknown key in [scenario]; did you mean duration?"),
    ("[scenario]\nduration = '5'\n", 2, "scenario.duration", "must be a number, got '5'"),
    ("[scenario]\nrealtime = 1\n", 2, "scenario.realtime", "must be true or false, got 1"),
    ("[scenario]\nseed = 1.5\n", 2, "scenario.seed", "must be a whole number, got 1.5"),
    ("[scenario]\nseed = -1\n", 2, "scenario.seed", "must be >= 0, got -1"),
    ("[scenario]\nduration = -1\n", 2, "scenario.duration", "must be > 0 s, got -1"),
    ("[scenario]\nduration = inf\n", 2, "scenario.duration", "must be a finite number, got inf"),
    ("[scenario]\n\nframe_rate = 2000\n", 3, "scenario.frame_rate", "must be <= 1000 Hz"),
    ("[scenario]\nframe_rate = 300\n", 2, "scenario.frame_rate",
     "a frame period of 1/300 s is not a whole number of plant steps"),
    ("[scenario]\nname = 3\n", 2, "scenario.name", "must be a string, got 3"),
    ("[[scenario]]\nname = 'x'\n", 1, "scenario", "must be a table ([scenario]), not an array"),
    ("[plant]\nt_clsoe = 0.2\n", 2, "plant.t_clsoe",
     "unknown plant parameter; did you mean t_close?"),
    ("[plant]\nt_close = -0.2\n", 2, "plant.t_close", "must be > 0 s, got -0.2"),
    ("[plant]\nFc1 = nan\n", 2, "plant.Fc1", "must be a finite number, got nan"),
    ("[plant]\nelbow_locked = 1\n", 2, "plant.elbow_locked", "must be true or false, got 1"),
    ("[plant]\ntheta1_0 = 0.5\n", 2, "plant.theta1_0",
     "the start pose is set in [start]: use start.theta1"),
    ("[plant]\nstep = 0\n", 2, "plant.step", "must be > 0 s, got 0"),
    ("[plant]\nparams_file = 'missing.toml'\n", 2, "plant.params_file", "no such parameter file"),
    ("[start]\ntheta1 = 0.5\ntheta1_deg = 30\n", 3, "start.theta1_deg",
     "give one of theta1, theta1_deg, not both"),
    ("[start]\ntheta2_deg = 1e9\n", 2, "start.theta2_deg", "must be <= 1000 rad"),
    ("[start]\nomega1 = 'fast'\n", 2, "start.omega1", "must be a number, got 'fast'"),
    ("[start]\nphi = 1\n", 2, "start.phi", "unknown key in [start]"),
    ("[sensors.imu1.gyr]\nfull_scale_dps = 500\n", 1, "sensors.imu1.gyr",
     "unknown sensor parameter; did you mean gyro?"),
    ("[sensors.pot]\nnoise_lsb = 'x'\n", 2, "sensors.pot.noise_lsb", "must be a number"),
    ("[sensors.imu1.gyro]\n\nfull_scale_dps = 300\n", 3, "sensors.imu1.gyro.full_scale_dps",
     "must be one of 125, 250, 500, 1000, 2000, got 300"),
    ("[[faults]]\nkind = 'bias'\ntarget = 'pot'\ncounts = 1\n\n[[faults]]\nkind = 'jitter'\n"
     "target = 'serial'\nstd = -1\n", 9, "faults[1].std", "must be >= 0, got -1"),
    ("[[faults]]\nkind = 'bias'\ntarget = 'pot'\n", 1, "faults[0]",
     "a bias fault needs exactly one of"),
    ("faults = 3\n", 1, "faults", "must be an array of tables ([[faults]])"),
    ("[transport]\nname = 'seriall'\n", 2, "transport.name",
     "must be one of serial, zenoh, can, inproc, got 'seriall'; did you mean serial?"),
    ("[transport]\nname = 'serial'\nport = '/dev/x'\nbaud = 'fast'\n", 4, "transport.baud",
     "must be a whole number, got 'fast'"),
    ("[transport]\nname = 'serial'\nprot = '/dev/x'\n", 3, "transport.prot",
     "unknown option for serial"),
    ("[firmware]\ngains = {kp = 'high'}\n", 2, "firmware.gains.kp", "must be a number"),
    ("[firmware]\npre_actuation = 'yes'\n", 2, "firmware.pre_actuation", "must be true or false"),
    ("[firmware]\ngain = 1\n", 2, "firmware.gain", "unknown key in [firmware]; did you mean gains?"),
    ("[loop]\n\nrung = 'procss'\n", 3, "loop.rung",
     "'procss': unknown rung (did you mean 'process'?); rungs are: sil, process"),
    ("[[measurements]]\nname = 'a'\nunit = 'N'\nhigh = 1\n", 1, "measurements[0].from",
     "missing (required)"),
    ("[[measurements]]\nname = 'a'\nfrom = 'max(plant.F_x)'\nhihg = 1\n", 4,
     "measurements[0].hihg", "unknown key in [[measurements]]; did you mean high?"),
    ("[[measurements]]\nname = 'a'\nfrom = 'max(plant.F_x)'\nhigh = nan\n", 4,
     "measurements[0].high", "must be a finite number, got nan"),
    ("[[measurements]]\nname = 'a'\nfrom = 'max(plant.F_x)'\nhigh = 1\n[[measurements]]\n"
     "name = 'a'\nfrom = 'min(plant.F_x)'\nlow = 0\n", 6, "measurements[1].name",
     "'a' is already measurement 0"),
    ("[[measurements]]\nname = 'a.b'\nfrom = 'max(plant.F_x)'\nhigh = 1\n", 2,
     "measurements[0].name", "must be letters, digits, _ or -"),
    ("[[measurements]]\nname = 'a'\nfrom = 'theta1'\nhigh = 1\n", 3, "measurements[0].from",
     "is neither FUNCTION(group.signal[, numbers]) nor group.name"),
]


@pytest.mark.parametrize("text, line, key, reason", MISTAKES,
                         ids=[f"{k}-{i}" for i, (_, _, k, _) in enumerate(MISTAKES)])
def test_every_mistake_names_file_line_key_and_reason(tmp_path, text, line, key, reason):
    path = write(tmp_path, text)
    message = error_of(path)
    assert message.startswith(f"{path}:{line}: {key}: "), message
    assert reason in message
    assert "\n" not in message


def test_misspelt_tables_are_not_silently_ignored(tmp_path):
    """The old reader gave "0 fault(s)" for these; each is now an error with the suggestion."""
    for table in ("fault", "faluts", "Faults"):
        path = write(tmp_path, f"[[{table}]]\nkind = 'bias'\ntarget = 'pot'\ncounts = 4\n")
        assert "did you mean [[faults]]?" in error_of(path)


def test_unreadable_files_are_input_errors(tmp_path):
    with pytest.raises(UserInputError, match="no such scenario file"):
        load(tmp_path / "nope.toml")
    with pytest.raises(UserInputError, match=r"bad\.toml: not valid TOML"):
        load(write(tmp_path, "[scenario\n", "bad.toml"))


def test_params_file_is_relative_to_the_scenario_and_explicit_keys_win(tmp_path, monkeypatch):
    from bench.plant_params import save

    save(tmp_path / "tests" / "id" / "params.toml",
         {"Fc1": 0.105, "fv1": 0.05, "t_close": 0.2, "theta1_0": 1.0})
    path = write(tmp_path, "[plant]\nparams_file = 'id/params.toml'\nfv1 = 0.07\n"
                           "[start]\ntheta1 = 0.3\n", "tests/scn.toml")
    monkeypatch.chdir(tmp_path)  # not the scenario's folder: the path must not follow the cwd
    scn = load(path)
    params = scn.plant_parameters
    assert params["Fc1"] == 0.105 and params["t_close"] == 0.2
    assert params["fv1"] == 0.07  # the scenario's own key wins over the file
    assert params["theta1_0"] == 0.3  # the pose is [start]'s, never the file's
    assert scn.notes["plant.params_file"] == (tmp_path / "tests" / "id" / "params.toml").resolve()


def test_a_bad_parameter_file_is_named_at_its_key(tmp_path):
    (tmp_path / "p.toml").write_text("[parameters]\nFc9 = 1\n")
    path = write(tmp_path, "[scenario]\n[plant]\nparams_file = 'p.toml'\n")
    message = error_of(path)
    assert message.startswith(f"{path}:3: plant.params_file: ") and "Fc9" in message
    (tmp_path / "p.toml").write_text("[parameters]\nt_close = -1\n")
    message = error_of(path)
    assert message.startswith(f"{path}:3: plant.params_file: ")
    assert "t_close must be > 0" in message


def test_from_tables_names_the_key_without_a_file():
    with pytest.raises(ScenarioError, match=r"^scenario\.duration: must be > 0"):
        from_tables({"scenario": {"duration": 0}})
    assert from_tables({}, name="batch_3").name == "batch_3"
