"""`Scenario`: one test's resolved description, the one input every runner takes.

    scn = load("swing.toml")                              # ScenarioError: FILE:LINE: key: reason
    scn = load("swing.toml", ["plant.t_close=0.25"], ["lossy_link.toml"])  # --set, --faults at once
    scn = scn.with_overrides(["plant.t_close=0.25"])      # --set, checked like the file
    scn = scn.add_faults_from("lossy_link.toml")          # --faults FILE: its [[faults]] appended
    Plant(fmu, step=scn.plant_step, parameters=scn.plant_parameters)
    text = scn.to_toml()                                  # the resolved scenario; loads back equal

A Scenario keeps what it was made from (the file's tables, the --set list, the added fault files)
so each change re-resolves from the source and every error still names file and line.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import bench.scenario.sections as _sections  # noqa: F401  (registers the built-in sections)
from bench.scenario.errors import Locator, ScenarioError, SourceFile, closest, suggest
from bench.scenario.schema import SECTIONS, Context
from bench.scenario.toml_writer import dumps
from bench.textfiles import parse_toml, read_text
from bench.values import ValueTextError, parse_assignment, parse_literal

SET_FLAG = "--set"


@dataclass(frozen=True)
class Override:
    """One `--set section.key=value`: the dotted key, the parsed value, the flag's own key text."""

    key: str
    value: Any


def parse_override(item: str) -> Override:
    """`section.key=value` -> Override; the value is a literal (bench.values.parse_literal)."""
    try:
        name, text = parse_assignment(item, SET_FLAG, example="SECTION.KEY=VALUE")
    except ValueTextError as exc:
        raise ScenarioError(str(exc)) from None
    parts = name.split(".")
    if len(parts) < 2 or not all(parts):
        raise ScenarioError(f"{SET_FLAG} {item!r}: expected SECTION.KEY=VALUE, "
                            "e.g. --set plant.t_close=0.25")
    try:
        value = parse_literal(text, f"{SET_FLAG} {name}")
    except ValueTextError as exc:
        raise ScenarioError(str(exc)) from None
    return Override(name, _typed_text(name, value, text))


def _typed_text(name: str, value, text: str):
    """A string key keeps its text as given (`--set scenario.name=2025`), whatever it looks like."""
    section_name, *parts = name.split(".")
    section = SECTIONS.get(section_name)
    kind = section.key_kind(parts) if section is not None else None
    return text if kind == "string" and not isinstance(value, str) else value


def parse_overrides(items: Iterable[str]) -> list[Override]:
    """Repeated --set flags; a key given twice is an error."""
    out: list[Override] = []
    for item in items or ():
        o = parse_override(item)
        if any(p.key == o.key for p in out):
            raise ScenarioError(f"{SET_FLAG} {o.key} given twice")
        out.append(o)
    return out


@dataclass(frozen=True)
class _Origin:
    """What a Scenario was resolved from; not part of its identity."""

    source: SourceFile | None
    tables: dict
    overrides: tuple[Override, ...] = ()
    fault_files: tuple[SourceFile, ...] = ()
    base_dir: Path | None = None
    default_name: str = "scenario"


@dataclass(frozen=True, eq=False)
class Scenario:
    """A resolved scenario: every section's value, defaults filled in, all checked."""

    values: dict  # section name -> resolved value (dict for tables, tuple for arrays)
    origin: _Origin = field(repr=False)
    notes: dict = field(default_factory=dict, repr=False)  # e.g. "plant.params_file" -> Path

    def __eq__(self, other):
        return isinstance(other, Scenario) and self.values == other.values

    __hash__ = None

    # --- sections, by name --------------------------------------------------------------
    def __getitem__(self, section: str):
        return self.values[section]

    @property
    def path(self) -> Path | None:
        return self.origin.source.path if self.origin.source else None

    @property
    def name(self) -> str:
        return self.values["scenario"]["name"]

    @property
    def description(self) -> str:
        return self.values["scenario"]["description"]

    @property
    def duration(self) -> float:
        return self.values["scenario"]["duration"]

    @property
    def seed(self) -> int:
        return self.values["scenario"]["seed"]

    @property
    def frame_rate(self) -> float:
        return self.values["scenario"]["frame_rate"]

    @property
    def realtime(self) -> bool:
        return self.values["scenario"]["realtime"]

    @property
    def plant_step(self) -> float:
        return self.values["plant"]["step"]

    @property
    def steps_per_frame(self) -> int:
        return round(1.0 / (self.frame_rate * self.plant_step))

    @property
    def start(self) -> dict[str, float]:
        """theta1, theta2 (rad), omega1, omega2 (rad/s)."""
        return dict(self.values["start"])

    @property
    def plant_parameters(self) -> dict[str, Any]:
        """Plant(parameters=...): the [plant] values (file, then explicit keys) and the start pose."""
        out = {k: v for k, v in self.values["plant"].items() if k != "step"}
        out.update({f"{k}_0": v for k, v in self.values["start"].items()})
        return out

    @property
    def sensors(self) -> dict:
        """The [sensors] overrides (nested tables), for bench.sensors.suite.override."""
        return copy.deepcopy(self.values["sensors"])

    @property
    def faults(self) -> list:
        """bench.faults.Fault objects, file order then added files' order."""
        return list(self.values["faults"])

    @property
    def transport(self) -> str:
        return self.values["transport"]["name"]

    @property
    def transport_options(self):
        """The transport's checked options (bench.transports.parse_options), defaults filled:
        `open_transport(scn.transport, role, options=scn.transport_options)`."""
        from bench.transports import parse_options

        given = {k: v for k, v in self.values["transport"].items() if k != "name"}
        return parse_options(self.transport, given, "transport")

    @property
    def firmware(self) -> dict[str, Any]:
        """[firmware], with the set-point the scenario requires as the firmware's command unless
        `config` commands another (the one source of both; docs/scenarios.md)."""
        out = copy.deepcopy(self.values["firmware"])
        if "set_point" in out:
            out["config"].setdefault("pos_theta2_ref", out["set_point"])
        return out

    @property
    def measurements(self) -> list:
        return list(self.values["measurements"])

    def sensor_suite(self, seed: int | None = None):
        """The SensorSuite this scenario declares (its [sensors], [[faults]], the plant's facts).
        Its parameters' ranges are not checked again: resolving the scenario did (its [sensors]
        section builds a suite from the same values and plant facts)."""
        from bench.sensors.suite import SensorSuite

        return SensorSuite.from_scenario(
            {"sensors": self.values["sensors"], "faults": self.dump()["faults"]},
            seed=self.seed if seed is None else seed, plant_parameters=self.plant_parameters,
            checked=True)

    # --- changes ------------------------------------------------------------------------
    def with_overrides(self, items: Iterable[str | Override]) -> "Scenario":
        """A new Scenario with `section.key=value` overrides (later calls win over earlier ones)."""
        return _resolve(_with_overrides(self.origin, items))

    def add_faults_from(self, path) -> "Scenario":
        """A new Scenario with the [[faults]] tables of another file appended (--faults FILE)."""
        return _resolve(_with_fault_file(self.origin, path))

    # --- output -------------------------------------------------------------------------
    def dump(self) -> dict:
        """The resolved scenario as TOML-ready tables (what to_toml writes)."""
        return {name: sec.dump(self.values[name]) for name, sec in SECTIONS.items()}

    def to_toml(self) -> str:
        comments = ["resolved scenario: every value the run used (defaults filled in)"]
        if self.path is not None:
            comments.append(f"from {self.path}")
        if self.origin.overrides:
            comments.append("with " + " ".join(f"--set {o.key}={o.value!r}"
                                               for o in self.origin.overrides))
        for f in self.origin.fault_files:
            comments.append(f"with --faults {f.path}")
        if "plant.params_file" in self.notes:
            comments.append(f"plant parameters include {self.notes['plant.params_file']}")
        return dumps(self.dump(), comments)


def _replace(origin: _Origin, **changes) -> _Origin:
    from dataclasses import replace

    return replace(origin, **changes)


def _read(path) -> tuple[SourceFile, dict]:
    """The file's text (for line numbers) and its tables, through bench.textfiles' checks."""
    path = Path(path)
    text = read_text(path, "scenario file")  # once: the tables and the line numbers agree
    return SourceFile(path, text), parse_toml(path, text)


def load(path, overrides: Iterable[str | Override] = (), faults: Iterable = ()) -> Scenario:
    """Read and check a scenario file with its --set overrides and --faults files, resolved once:
    an overridden value is never checked as the file wrote it, and every mistake is a
    ScenarioError naming its source (file, line and key, or the --set flag)."""
    source, tables = _read(path)
    origin = _Origin(source=source, tables=tables, base_dir=source.path.resolve().parent,
                     default_name=source.path.stem)
    for extra in faults or ():
        origin = _with_fault_file(origin, extra)
    return _resolve(_with_overrides(origin, overrides or ()))


def _with_overrides(origin: _Origin, items) -> _Origin:
    given = [i if isinstance(i, Override) else parse_override(i) for i in items]
    keys = [o.key for o in given]
    if len(set(keys)) != len(keys):
        twice = next(k for k in keys if keys.count(k) > 1)
        raise ScenarioError(f"{SET_FLAG} {twice} given twice")
    merged = [o for o in origin.overrides if o.key not in keys] + given
    return _replace(origin, overrides=tuple(merged))


def _with_fault_file(origin: _Origin, path) -> _Origin:
    source, tables = _read(path)
    _check_top_level(tables, Locator(source=source))  # a misspelt [[fault]] is no silent no-op
    return _replace(origin, fault_files=(*origin.fault_files, source))


def from_tables(tables: dict, *, base_dir=None, name: str = "scenario") -> Scenario:
    """A Scenario from tables already in memory (tests, generated batches); errors name the key."""
    return _resolve(_Origin(source=None, tables=copy.deepcopy(tables),
                            base_dir=Path(base_dir) if base_dir else None, default_name=name))


def _resolve(origin: _Origin) -> Scenario:
    raw = copy.deepcopy(origin.tables)
    locator = Locator(source=origin.source)
    _check_top_level(raw, locator)
    for o in origin.overrides:
        _apply_override(raw, o, locator)
    _merge_fault_files(raw, origin, locator)
    ctx = Context(locator, origin.base_dir, {}, origin.default_name)
    for name, section in SECTIONS.items():
        ctx.resolved[name] = (section.resolve(raw[name], ctx) if name in raw
                              else section.default(ctx))
    _check_frame_rate(ctx, raw)
    _check_duration_and_name(ctx)
    _check_fault_windows(ctx)
    return Scenario(values=ctx.resolved, origin=origin, notes=ctx.notes)


_RUN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")
_EPS = 1e-9  # s: a frame time, a fault's start or end this close count as equal


def frame_count(duration: float, frame_rate: float) -> int:
    """Frames in a run: at t = k / frame_rate for k = 0 .. n - 1 (the loop's LoopConfig.n_frames)."""
    return int(math.floor(duration * frame_rate + _EPS))


def _check_fault_windows(ctx: Context) -> None:
    """Every fault acts on at least one frame: it starts no later than the run's last frame and
    (sensor and transport kinds) its window holds a frame time. A window may outlast the run (the
    default duration, inf, is "to the end"): it is cut at the run's end."""
    sc = ctx.resolved["scenario"]
    rate, duration = sc["frame_rate"], sc["duration"]
    last = (frame_count(duration, rate) - 1) / rate
    for f in ctx.resolved["faults"]:
        if f.start > last + _EPS:
            length = "--set scenario.duration" if ctx.overridden(("scenario", "duration")) \
                else "scenario.duration"   # (where the duration came from: found only here)
            raise ctx.error(("faults", f.index, "start"),
                            f"{f.start:g} s is after the run's last frame (t = {last:g} s of a "
                            f"{duration:g} s run, {length}): the fault would never act")
        first = math.ceil(f.start * rate - _EPS) / rate  # the first frame at or after start
        if f.layer != "firmware" and not first < f.end - _EPS:  # firmware kinds act at start
            raise ctx.error(("faults", f.index, "duration"),
                            f"the window {f.start:g} .. {f.end:g} s holds no frame (one every "
                            f"{1 / rate:g} s, the next at {first:g} s): the fault would never act")


def _check_duration_and_name(ctx: Context) -> None:
    """At least one frame; a name that is one folder name (run-suite makes a folder of it)."""
    sc = ctx.resolved["scenario"]
    if frame_count(sc["duration"], sc["frame_rate"]) < 1:
        raise ctx.error(("scenario", "duration"), f"{sc['duration']:g} s is shorter than one frame "
                                                  f"({1 / sc['frame_rate']:g} s at {sc['frame_rate']:g} Hz)")
    if not _RUN_NAME.fullmatch(sc["name"]) or ".." in sc["name"]:
        raise ctx.error(("scenario", "name"), f"{sc['name']!r}: letters, digits and _ . + - only "
                                              f"(it names the run's folder)")


def _check_top_level(raw: dict, locator: Locator) -> None:
    for name, value in raw.items():
        if name in SECTIONS:
            continue
        section_names = [s.header() for s in SECTIONS.values()]
        if isinstance(value, (dict, list)):
            close = closest(name, list(SECTIONS))
            hint = f"; did you mean {SECTIONS[close].header()}?" if close else ""
            raise locator.error((name,), "unknown table" + hint
                                + f" (the sections: {' '.join(section_names)})")
        owners = [s.header() for s in SECTIONS.values() if name in s.keys]
        hint = f"; did you mean {owners[0]} {name}?" if owners else ""
        raise locator.error((name,), "a key outside any table" + hint
                            + f" (the sections: {' '.join(section_names)})")


def _apply_override(raw: dict, o: Override, locator: Locator) -> None:
    flag = f"{SET_FLAG} {o.key}"
    section_name, *parts = o.key.split(".")
    section = SECTIONS.get(section_name)
    if section is None:
        raise ScenarioError(f"{flag}: unknown section {section_name!r}"
                            + suggest(section_name, list(SECTIONS)))
    table = raw.setdefault(section_name, [] if section.array else {})
    container, key, path = section.override_path(table, parts, flag)
    container[key] = o.value
    locator.overrides[".".join(map(str, path))] = o.key


def _merge_fault_files(raw: dict, origin: _Origin, locator: Locator) -> None:
    own = raw.get("faults", [])
    if not isinstance(own, list) or not origin.fault_files:
        return
    for source in origin.fault_files:
        tables = tomllib.loads(source.text).get("faults", [])
        if not isinstance(tables, list):
            raise Locator(source=source).error(("faults",), "must be an array of tables "
                                                            "([[faults]])")
        for i, table in enumerate(tables):
            locator.items[("faults", len(own))] = (source, i)
            own.append(table)
    raw["faults"] = own


def _check_frame_rate(ctx: Context, raw: dict) -> None:
    """A frame period is a whole number of plant steps; blame the key the user last touched."""
    rate, step = ctx.resolved["scenario"]["frame_rate"], ctx.resolved["plant"]["step"]
    n = 1.0 / (rate * step)
    if n >= 1 - 1e-9 and math.isclose(n, round(n), rel_tol=1e-9):
        return
    rate_key, step_key = ("scenario", "frame_rate"), ("plant", "step")
    if ctx.overridden(rate_key):
        blame = rate_key
    elif ctx.overridden(step_key):
        blame = step_key
    else:
        blame = rate_key if "frame_rate" in raw.get("scenario", {}) else step_key
    if n < 1 - 1e-9:
        raise ctx.error(blame, f"{rate:g} Hz frames are faster than the plant steps "
                               f"(plant.step = {step:g} s)")
    raise ctx.error(blame, f"a frame period of 1/{rate:g} s is not a whole number of plant "
                           f"steps (plant.step = {step:g} s)")
