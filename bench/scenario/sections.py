"""The built-in scenario sections, in the order a resolved scenario is written.

[scenario] [plant] [start] [sensors] [[faults]] [transport] [firmware] [[measurements]]
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import fields, is_dataclass
from pathlib import Path

from bench.plant_params import is_boolean, plant_value_error
from bench.scenario.errors import ScenarioError, suggest
from bench.scenario.schema import (REQUIRED, ArraySection, Key, TableSection,
                                   register_section)

MAX_DURATION = 86400.0  # s: a day of bench time is the longest run a scenario may ask for


# --- [scenario] -------------------------------------------------------------------------------

class ScenarioSection(TableSection):
    def finish(self, out, ctx):
        out.setdefault("name", ctx.default_name)
        return out


SCENARIO = register_section(ScenarioSection("scenario", "what the run is and how long it lasts", (
    Key("name", "string", doc="the run's name (default: the file's stem)"),
    Key("description", "string", "", doc="free text for the report"),
    Key("duration", "number", 10.0, unit="s", low=0.0, low_open=True, high=MAX_DURATION,
        doc="bench time the run lasts"),
    Key("seed", "integer", 0, low=0, high=2**63 - 1,
        doc="seed of every random stream (sensor noise, faults); written into the run folder"),
    Key("frame_rate", "number", 100.0, unit="Hz", low=0.0, low_open=True, high=1000.0,
        doc="sensor frames per second; a frame period must be a whole number of plant steps"),
    Key("realtime", "bool", False, doc="pace the run on the wall clock instead of lockstep"),
)))


# --- [plant] ----------------------------------------------------------------------------------

POSE_PARAMETERS = {"theta1_0": "theta1", "theta2_0": "theta2",
                   "omega1_0": "omega1", "omega2_0": "omega2"}


def plant_rule_error(values: dict) -> tuple[str, str] | None:
    """(parameter, why) when accepted values could never act together, or None: a setting that is
    accepted must act. Elbow stiction (Fs2 > 0; 0 = off) on a locked elbow, which never slips."""
    if "elbow_locked" not in values and "Fs2" not in values:
        return None
    from bench.plant import parameter_defaults  # the FMU's, which a given name was checked against

    given = {**parameter_defaults(), **values}
    if given["elbow_locked"] and given["Fs2"] > 0.0:
        return "Fs2", (f"elbow stiction {given['Fs2']:g} N.m cannot act while elbow_locked = true "
                       f"(the locked elbow never slips): give Fs2 = 0 or unlock the elbow")
    return None


def _known_parameters(ctx, path) -> frozenset[str]:
    """The plant's parameter names, asked of the built FMU once per resolution (a campaign's
    sample sets a dozen of them)."""
    known = ctx.facts.get("plant_parameters")
    if known is not None:
        return known
    from bench.plant import FmuNotFoundError
    from bench.plant_params import known_parameters

    try:
        known = ctx.facts["plant_parameters"] = known_parameters()
    except FmuNotFoundError as exc:  # the names come from the built FMU
        raise ctx.error(path, f"cannot check plant parameter names: {exc}") from None
    return known


class PlantSection(TableSection):
    """Declared keys, plus any plant parameter by its FMU name; explicit keys win over the file."""

    def extra(self, name, value, ctx):
        path = (self.name, name)
        if name in POSE_PARAMETERS:
            raise ctx.error(path, f"the start pose is set in [start]: use start.{POSE_PARAMETERS[name]}")
        known = _known_parameters(ctx, path)
        if name not in known:
            raise ctx.error(path, "unknown plant parameter" + suggest(name, sorted(known))
                            + " (the FMU's names: docs/plant_fmu.md)")
        if (reason := plant_value_error(name, value)):
            raise ctx.error(path, reason)
        return float(value) if not isinstance(value, bool) else value

    def known_names(self):
        try:
            from bench.plant_params import known_parameters
            return [*self.keys, *sorted(known_parameters())]
        except Exception:  # only for a suggestion
            return list(self.keys)

    def expected(self):
        return " (a plant parameter by its FMU name, or params_file / step)"

    def finish(self, out, ctx):
        merged = self._merge_file(out, ctx)
        if (rule := plant_rule_error(merged)):
            name, reason = rule
            # blame a key of this table, the one a --set changed first
            given = sorted((k for k in (name, "elbow_locked") if k in out),
                           key=lambda k: not ctx.overridden((self.name, k)))
            raise ctx.error((self.name, given[0] if given else "params_file"), reason)
        return merged

    def _merge_file(self, out, ctx):
        file = out.pop("params_file", None)
        if file is None:
            return out
        path = (self.name, "params_file")
        base = Path.cwd() if ctx.overridden(path) or ctx.base_dir is None else ctx.base_dir
        resolved = (base / Path(file).expanduser()).resolve()
        from bench.plant import FmuNotFoundError
        from bench.plant_params import ParameterFileError, load
        from bench.textfiles import InputFileError

        try:
            loaded = load(resolved)
        except (ParameterFileError, InputFileError, FmuNotFoundError) as exc:
            raise ctx.error(path, str(exc)) from None
        for name, value in loaded.items():  # values checked by load(), naming file and line
            if is_boolean(name) and value in (0.0, 1.0):
                loaded[name] = bool(value)  # parameter files hold numbers only
        ctx.notes["plant.params_file"] = resolved
        # the file's pose values are [start]'s business; explicit keys win over the file
        merged = {k: v for k, v in loaded.items() if k not in POSE_PARAMETERS}
        step = out.pop("step")
        merged.update(out)
        return {"step": step, **merged}


PLANT = register_section(PlantSection("plant", "the plant FMU: its step and parameter values", (
    Key("params_file", "string",
        doc="a parameter file (bench sysid writes them), relative to the scenario file; "
            "keys given here win over it"),
    Key("step", "number", 1e-3, unit="s", low=0.0, low_open=True, high=0.1,
        doc="plant communication step"),
), extra_doc="a plant parameter by its FMU name (SI units, docs/plant_fmu.md), "
             "checked against the built FMU's names and each parameter's accepted range"))


# --- [start] ----------------------------------------------------------------------------------

class StartSection(TableSection):
    """The start pose in SI (rad, rad/s); `_deg` / `_dps` alternatives are converted on reading."""

    def finish(self, out, ctx):
        for base, alt, to_si in (("theta1", "theta1_deg", math.radians),
                                 ("theta2", "theta2_deg", math.radians),
                                 ("omega1", "omega1_dps", math.radians),
                                 ("omega2", "omega2_dps", math.radians)):
            key = alt if alt in out else base
            if alt in out:
                out[base] = to_si(out.pop(alt))
            if (reason := plant_value_error(f"{base}_0", out[base])):
                raise ctx.error((self.name, key), reason)
        return {k: out[k] for k in ("theta1", "theta2", "omega1", "omega2")}


def _pose_keys():
    keys = []
    for base, alt, unit, alt_unit, what in (
            ("theta1", "theta1_deg", "rad", "deg", "pivot angle from the downward vertical"),
            ("theta2", "theta2_deg", "rad", "deg", "elbow angle, relative to link 1"),
            ("omega1", "omega1_dps", "rad/s", "deg/s", "rate of theta1"),
            ("omega2", "omega2_dps", "rad/s", "deg/s", "rate of theta2")):
        keys.append(Key(base, "number", 0.0, unit=unit, doc=what, excludes=(alt,)))
        keys.append(Key(alt, "number", unit=alt_unit, doc=f"{base} in {alt_unit} (give one of "
                                                            f"the two)", excludes=(base,)))
    return tuple(keys)


START = register_section(StartSection(
    "start", "the start pose (ROBOT.md §2 angles): the plant's theta*_0 / omega*_0, within "
             "their accepted ranges", _pose_keys()))


# --- [sensors] --------------------------------------------------------------------------------

def _leaves(table: dict, prefix: tuple) -> list[tuple[tuple, object]]:
    out = []
    for k, v in table.items():
        if isinstance(v, dict):
            out.extend(_leaves(v, (*prefix, k)))
        else:
            out.append(((*prefix, k), v))
    return out


def _nest(path: tuple, value) -> dict:
    out = value
    for part in reversed(path):
        out = {part: out}
    return out


class SensorsSection(TableSection):
    """bench.sensors.SuiteParams overrides by name, nested as the dataclasses are."""

    def resolve(self, raw, ctx):
        if not isinstance(raw, dict):
            raise ctx.error((self.name,), "must be a table ([sensors]), not an array")
        from bench.sensors.ranges import SensorParamError
        from bench.sensors.suite import SensorSuite, SuiteParams, override

        self._check_names(raw, SuiteParams(), (self.name,), ctx)
        for path, value in _leaves(raw, ()):
            try:
                override(SuiteParams(), _nest(path, value), self.name)
            except ValueError as exc:
                raise ctx.error((self.name, *path), _strip(str(exc), (self.name, *path))) from None
        try:  # every value in its range, and the rules between them (bench.sensors.ranges)
            SensorSuite.from_scenario({"sensors": raw}, seed=0,
                                      plant_parameters=ctx.resolved.get("plant", {}))
        except SensorParamError as exc:
            raise ctx.error(self._blame(exc, raw, ctx), exc.reason) from None
        return copy.deepcopy(raw)

    doc_rows_intro = ("Every parameter, its default and the values it accepts (the one table, "
                      "bench/sensors/ranges.py; checked before any run, by `bench sensors check` "
                      "too, and by SensorSuite itself). A value outside is an error naming the key "
                      "and its source: `FILE:LINE: sensors.pot.noise_lsb: must be >= 0 LSB, got "
                      "-1` or `--set sensors.encoder.lines_per_rev: must be >= 1, got 0`. A rule "
                      "between two values (noted below) blames the one the scenario gave.")

    def doc_rows(self):
        from bench.sensors.ranges import doc_rows
        from bench.sensors.suite import SuiteParams

        return doc_rows(SuiteParams())

    def _blame(self, exc, raw: dict, ctx) -> tuple:
        """The key to name: of the parameters a broken rule reads, one the scenario gave (an
        override first: the user's latest change), else the parameter itself. `pot.bits = 8`
        leaves the default zero_counts outside the register: the error names pot.bits."""
        given = {p for p, _ in _leaves(raw, ())}
        named = [p for p in exc.involved if p in given]
        named.sort(key=lambda p: not ctx.overridden((self.name, *p)))
        return (self.name, *(named[0] if named else exc.path))

    def _check_names(self, table, params, path, ctx):
        if not isinstance(table, dict):
            raise ctx.error(path, f"must be a table of {type(params).__name__} fields, "
                                  f"got {table!r}")
        known = {f.name: f for f in fields(params)}
        for key, value in table.items():
            if key not in known:
                raise ctx.error((*path, key), "unknown sensor parameter" + suggest(key, known)
                                + f" (here: {', '.join(known)})")
            current = getattr(params, key)
            if is_dataclass(current):
                self._check_names(value, current, (*path, key), ctx)
            elif isinstance(value, dict):
                raise ctx.error((*path, key), "is a value, not a table")


def _strip(text: str, path: tuple) -> str:
    prefix = ".".join(map(str, path)) + ": "
    return text[len(prefix):] if text.startswith(prefix) else text


SENSORS = register_section(SensorsSection(
    "sensors", "sensor model parameters (docs/sensors.md)",
    extra_doc="nested tables as bench.sensors.SuiteParams: imu1, imu2 (gyro, accel, mag, temp), "
              "vibration, encoder, pot, ir, current; e.g. `[sensors.imu1.gyro] full_scale_dps = 500`"))


# --- [[faults]] -------------------------------------------------------------------------------

_FAULT_MSG = r"(?s)^faults\[(\d+)\](?:\.(\w+))?: (.*)$"   # (error paths: compiled on first use)


class FaultsSection(ArraySection):
    """Parsed by bench.faults.parse_faults (docs/faults.md); its messages get file and line."""

    def resolve(self, raw, ctx):
        from bench.faults import parse_faults

        if not isinstance(raw, list):
            raise ctx.error((self.name,), f"must be an array of tables ([[faults]]), got {raw!r}")
        try:
            return tuple(parse_faults(raw))
        except ScenarioError:
            raise
        except ValueError as exc:  # FaultSpecError (a UserInputError, so a ValueError)
            m = re.match(_FAULT_MSG, str(exc))
            if not m:
                raise ctx.error((self.name,), str(exc)) from None
            index, key, reason = int(m.group(1)), m.group(2), m.group(3)
            path = (self.name, index) + ((key,) if key else ())
            raise ctx.error(path, reason) from None

    def dump(self, resolved):
        out = []
        for f in resolved:
            out.append({"kind": f.kind, "target": f.target, "start": f.start,
                        "duration": f.duration, **f.params})
        return out

    def override_path(self, raw, parts, flag):
        raise ScenarioError(f"{flag}: [[faults]] are not set one by one; add a file's faults "
                            "with --faults FILE")


FAULTS = register_section(FaultsSection(
    "faults", "fault injection, one table per fault (docs/faults.md)",
    extra_doc="kind, target, start, duration and the kind's fields: the tables of docs/faults.md"))


# --- [transport] ------------------------------------------------------------------------------

_OPTION_KEY = r"\btransport\.(\w+)"


class TransportSection(TableSection):
    """`name` picks the transport; every other key is one of its options, checked by
    bench.transports.parse_options (the transport's own declaration, docs/transports.md)."""

    def extra(self, name, value, ctx):
        return value  # checked with the others in finish(), once the transport is known

    def expected(self):
        return " (name, or an option of the named transport)"

    def finish(self, out, ctx):
        options = {k: v for k, v in out.items() if k != "name"}
        if not options:   # nothing to check (the name is a choice): the tables stay unbuilt
            return out
        from bench.transports import parse_options

        try:
            parse_options(out["name"], options, self.name)
        except ValueError as exc:  # TransportOptionError, a UserInputError: names transport.KEY
            text = str(exc)
            m = re.match(_OPTION_KEY, text)
            key = m.group(1) if m and m.group(1) in options else "name"
            text = re.sub(rf"^{self.name}(\.\w+)?: ", "", text)
            raise ctx.error((self.name, key), text) from None
        return out


def _transport_names() -> tuple[str, ...]:
    from bench.transports.names import TRANSPORT_NAMES

    return tuple(TRANSPORT_NAMES)


TRANSPORT = register_section(TransportSection("transport", "the medium to the firmware", (
    Key("name", "string", "inproc", choices=_transport_names(), doc="which transport"),
), extra_doc="an option of that transport, checked by "
             "bench.transports.parse_options (docs/transports.md), e.g. `port`, `baud` for serial"))


# --- [firmware] -------------------------------------------------------------------------------

FIRMWARE_MODES = ("brachiate", "position", "idle")

class FirmwareSection(TableSection):
    """Declared keys; `set_point` is the one source of position mode's set-point (the command
    through Scenario.firmware, the requirement through measurements that name it)."""

    def finish(self, out, ctx):
        if "set_point" in out and out["mode"] != "position":  # it would do nothing: refused
            raise ctx.error((self.name, "set_point"), f"only position mode has a set-point "
                                                      f"(mode is {out['mode']})")
        return out


FIRMWARE = register_section(FirmwareSection("firmware", "the firmware under test and its settings", (
    Key("mode", "string", "brachiate", choices=FIRMWARE_MODES,
        doc="brachiate (the Fig 9.3 sequence), position (hold θ2 at `set_point`), "
            "idle (motor off)"),
    Key("set_point", "number", unit="rad",
        doc="position mode: the θ2 set-point the scenario requires (a measurement names it: "
            "`firmware.set_point`); the firmware is commanded it as `pos_theta2_ref` unless "
            "`config` gives that (a set-up that commands something else)"),
    Key("gains", "numbers", {}, doc="PID gains by name: kp, ki, kd, tf, gain (the core's pid_* "
                                   "fields, docs/firmware.md)"),
    Key("pre_actuation", "bool", False,
        doc="close the gripper early, from the estimated height (ROBOT.md §6)"),
    Key("trajectory", "string", "damper", choices=("damper",),
        doc="the reference trajectory compiled into the firmware"),
    Key("config", "numbers", {}, doc="any other field of the core's configuration by name "
                                    "(bra_config_t, docs/firmware.md), SI units"),
)))


# --- [loop] -----------------------------------------------------------------------------------

class LoopSection(TableSection):
    """`rung` is a rung of the ladder (bench.loop.rungs' names), checked here so that a bad one
    is named as the scenario key (or --set loop.rung) it came from, not as a --firmware flag."""

    def finish(self, out, ctx):
        from bench.loop.rungs import parse_rung

        try:
            parse_rung(out["rung"])
        except ValueError as exc:  # RungError, a UserInputError: "--firmware 'x': reason"
            reason = str(exc).partition(": ")[2] or str(exc)
            raise ctx.error((self.name, "rung"), f"{out['rung']!r}: {reason}") from None
        return out


LOOP = register_section(LoopSection("loop", "how the bench drives the firmware (docs/loop.md)", (
    Key("rung", "string", "sil", doc="the default --firmware rung for this scenario, a rung of "
                                    "the ladder (`sil`, `serial:PORT`, ...)"),
    Key("answer_timeout", "number", 0.5, unit="s", low=0.0, low_open=True, high=60.0,
        doc="lockstep, where the bench cannot tell whether the firmware is alive (serial:PORT, "
            "can:, a transport fault active): wall time to wait for each answer"),
    Key("handshake_timeout", "number", 3.0, unit="s", low=0.0, low_open=True, high=60.0,
        doc="wall time to wait for the HELLO of a firmware the bench did not start"),
    Key("stall_limit", "number", 60.0, unit="s", low=0.0, low_open=True, high=3600.0,
        doc="lockstep, a firmware whose liveness the bench knows (sil, process, zenoh, qemu, "
            "exec): wall time an alive firmware may take over one answer before the run ends as "
            "stalled"),
    Key("startup_timeout", "number", 60.0, unit="s", low=0.0, low_open=True, high=3600.0,
        doc="wall time a firmware program the bench started may take to say HELLO while alive"),
    Key("lost_after", "integer", 3, low=1, high=1000,
        doc="real time: frames in a row without an answer before the firmware is lost"),
    Key("allow_duplicates", "bool", False,
        doc="count a second answer or telemetry frame for one frame instead of failing the run"),
    Key("allow_unsent_seq", "bool", False,
        doc="count telemetry for a frame the bench never sent (never stored) instead of failing"),
    Key("allow_unexpected_control", "bool", False,
        doc="count control frames the firmware sends mid-run (RESET, START, ...) instead of failing"),
)))


# --- [[measurements]] -------------------------------------------------------------------------

_MEASUREMENT_MSG = r"(?s)^measurements\[(\d+)\](?:\.(\w+))?: (.*)$"
_NAME = re.compile(r"[A-Za-z0-9_-]+")


class MeasurementsSection(ArraySection):
    """Parsed by bench.verdict.parse_measurement (the verdict's one schema); names made unique."""

    def resolve(self, raw, ctx):
        from bench.verdict import parse_measurement

        if not isinstance(raw, list):
            raise ctx.error((self.name,), "must be an array of tables ([[measurements]]), "
                                          f"got {raw!r}")
        out, seen = [], {}
        for i, table in enumerate(raw):
            if not isinstance(table, dict):
                raise ctx.error((self.name, i), "must be a table")
            self.resolve_item(i, table, ctx)  # declared keys: names, types, finite values
            try:
                m = parse_measurement(table, f"{self.name}[{i}]", ctx.resolved)
            except ValueError as exc:  # MeasurementError (a UserInputError)
                found = re.match(_MEASUREMENT_MSG, str(exc))
                if not found:
                    raise ctx.error((self.name, i), str(exc)) from None
                key = found.group(2)
                raise ctx.error((self.name, i) + ((key,) if key else ()), found.group(3)) from None
            if not _NAME.fullmatch(m.name):
                raise ctx.error((self.name, i, "name"), "must be letters, digits, _ or - (it "
                                                         f"is a --set address), got {m.name!r}")
            if m.name in seen:
                raise ctx.error((self.name, i, "name"),
                                f"{m.name!r} is already measurement {seen[m.name]}")
            seen[m.name] = i
            out.append(m)
        return tuple(out)

    def dump(self, resolved):
        return [m.to_table() for m in resolved]


MEASUREMENTS = register_section(MeasurementsSection(
    "measurements", "what the run measures and the limits that decide its verdict "
                    "(bench.verdict)", (
        Key("name", "string", REQUIRED, doc="unique; letters, digits, _ and -"),
        Key("from", "string", REQUIRED,
            doc="what it is computed from: FUNCTION(group.signal[, numbers]) or group.name, "
                "e.g. `max(plant.F_orthogonal)`"),
        Key("unit", "string", "", doc="the unit it is reported in (SI, or deg, ms, %, mA)"),
        Key("low", "number", doc="lowest passing value"),
        Key("high", "number", doc="highest passing value"),
        Key("equals", "scalar", doc="the one passing value (instead of low/high): a number, "
                                    "true/false, or a state's name"),
        Key("description", "string", "", doc="what it checks, for the report"),
    ), item_key="name"))


__all__ = ["POSE_PARAMETERS", "plant_value_error"]
