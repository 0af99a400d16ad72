"""The service's control requests, checked before anything runs: every mistake is a
RequestError whose text goes back to the caller as the query's error reply.

    start   {"scenario": NAME|PATH, "rung": "sil", "set": ["plant.t_close=0.25", ...], "realtime": false}
    stop    {}
    status  {}
    set     {"set": "firmware.gains.kp=3"} | {"set": [...]} | {"clear": true}, optional "scenario"

A request's payload is a JSON object (an empty payload is `{}`); `set` items are `--set` items
(SECTION.KEY=VALUE), checked through bench.scenario exactly as `bench run --set` checks them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from bench.errors import BenchError, UserInputError

MAX_PAYLOAD = 64 * 1024
START_KEYS = ("scenario", "rung", "set", "realtime")
SET_KEYS = ("set", "clear", "scenario")


class RequestError(UserInputError):
    """A control request the service refuses (answered with an error reply)."""


def parse_payload(data: bytes | None) -> dict:
    if not data:
        return {}
    if len(data) > MAX_PAYLOAD:
        raise RequestError(f"payload of {len(data)} bytes; at most {MAX_PAYLOAD}")
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise RequestError(f"malformed JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise RequestError(f"expected a JSON object, got {type(doc).__name__}")
    return doc


def _known(doc: dict, keys, request: str) -> None:
    extra = sorted(set(doc) - set(keys))
    if extra:
        raise RequestError(f"{request}: unknown field(s) {', '.join(map(repr, extra))}; fields: "
                           f"{', '.join(keys)}")


def _items(value, where: str) -> list[str]:
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not all(isinstance(i, str) for i in items):
        raise RequestError(f"{where}: expected a SECTION.KEY=VALUE string or a list of them")
    return items


def _key(item: str) -> str:
    """The dotted key of a SECTION.KEY=VALUE item (as bench.scenario reads it)."""
    from bench.scenario import ScenarioError, parse_override
    try:
        return parse_override(item).key
    except ScenarioError as exc:
        raise RequestError(str(exc)) from None


def _load(name, overrides):
    from bench.scenario.builtin import load_scenario
    if not isinstance(name, str) or not name:
        raise RequestError("start: 'scenario' must be a built-in scenario name or a .toml path")
    try:
        return load_scenario(name, overrides)
    except BenchError as exc:
        raise RequestError(str(exc)) from None


@dataclass
class StartRequest:
    scenario: object        # bench.scenario.Scenario, settings and the request's own `set` applied
    rung: str
    realtime: bool | None


def parse_start(doc: dict, settings: list[str]) -> StartRequest:
    """A checked start request; `settings` (from `set` requests) come first, the request's own
    `set` items win over them."""
    from bench.loop.rungs import parse_rung
    _known(doc, START_KEYS, "start")
    if "scenario" not in doc:
        raise RequestError("start: 'scenario' is required (a built-in name or a .toml path)")
    own = _items(doc.get("set", []), "start: 'set'")
    own_keys = {_key(i) for i in own}
    items = [s for s in settings if _key(s) not in own_keys] + own
    scn = _load(doc["scenario"], items)
    realtime = doc.get("realtime")
    if realtime is not None and not isinstance(realtime, bool):
        raise RequestError("start: 'realtime' must be true or false")
    rung = doc.get("rung") or scn["loop"]["rung"]
    if not isinstance(rung, str):
        raise RequestError("start: 'rung' must be a rung name such as 'sil'")
    try:
        rung_def, _ = parse_rung(rung)
    except BenchError as exc:
        raise RequestError(str(exc)) from None
    killed = sorted({f.kind for f in scn.faults if f.layer == "firmware"})
    if killed and not rung_def.owns_process:
        raise RequestError(f"{', '.join(killed)}: the bench can kill or freeze only a firmware "
                           f"whose process it owns (process, zenoh), not {rung}")
    return StartRequest(scn, rung, realtime)


def parse_set(doc: dict, settings: list[str], base_scenario: str | None) -> list[str]:
    """The service's settings after a `set` request, each checked against the request's
    'scenario' (or `base_scenario`, the last one started, or an empty scenario)."""
    from bench.scenario import ScenarioError, from_tables
    _known(doc, SET_KEYS, "set")
    if doc.get("clear") is True:
        if "set" in doc:
            raise RequestError("set: give 'clear' or 'set', not both")
        return []
    if "clear" in doc:
        raise RequestError("set: 'clear' must be true")
    if "set" not in doc:
        raise RequestError("set: 'set' is required (SECTION.KEY=VALUE or a list of them)")
    new = _items(doc["set"], "set: 'set'")
    keys = [_key(i) for i in new]
    if len(set(keys)) != len(keys):
        raise RequestError("set: a key is given twice")
    merged = [s for s in settings if _key(s) not in keys] + new
    name = doc.get("scenario", base_scenario)
    if name is not None:
        _load(name, merged)
    else:
        try:
            from_tables({}, name="service").with_overrides(merged)
        except ScenarioError as exc:
            raise RequestError(str(exc)) from None
    return merged
