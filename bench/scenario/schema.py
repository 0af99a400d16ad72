"""The section registry: each scenario section declares its keys (type, default, range, unit) once.

Loading, `--set` overrides, `to_toml()` and the key tables of docs/scenarios.md all read these
declarations. A later part adds a section with `register_section(SomeSection(...))`.

    Key("duration", "number", 10.0, unit="s", low=0, low_open=True, high=86400, doc="...")
    TableSection("scenario", "what the run is", keys=(...))   # [scenario]
    ArraySection("measurements", "...", keys=(...), item_key="name")   # [[measurements]]

A section resolves its raw table (as tomllib gives it) into its resolved value; errors go through
`ctx.error(path, reason)` so they name file, line and key (or the --set flag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from bench.scenario.errors import KeyPath, Locator, ScenarioError, suggest

REQUIRED = object()  # Key default: the key must be given

# numbers: a table of name = number; scalar: a number, true/false or a string
KINDS = ("number", "integer", "bool", "string", "numbers", "scalar")
_KIND_TEXT = {"number": "a number", "integer": "a whole number", "bool": "true or false",
              "string": "a string", "numbers": "a table of name = number",
              "scalar": "a number, true/false or a string"}


@dataclass(frozen=True)
class Key:
    """One declared key. default None: optional and absent unless given; REQUIRED: must be given."""

    name: str
    kind: str
    default: Any = None
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple | None = None
    doc: str = ""
    excludes: tuple[str, ...] = ()  # keys that mean the same thing: give at most one

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"Key {self.name}: unknown kind {self.kind!r}")

    def check(self, value, path: KeyPath, ctx: "Context"):
        """The value converted to its kind (int -> float for numbers), or a located error."""
        if self.kind == "numbers":
            if not isinstance(value, dict):
                raise ctx.error(path, f"must be {_KIND_TEXT['numbers']}, got {_show(value)}")
            return {str(k): self._scalar(v, (*path, k), ctx, "number") for k, v in value.items()}
        return self._scalar(value, path, ctx, self.kind)

    def _scalar(self, value, path, ctx, kind):
        if kind == "scalar":
            if isinstance(value, (bool, str)):
                return value
            if not isinstance(value, (int, float)):
                raise ctx.error(path, f"must be {_KIND_TEXT[kind]}, got {_show(value)}")
            kind = "number"
        if kind == "bool":
            if not isinstance(value, bool):
                raise ctx.error(path, f"must be true or false, got {_show(value)}")
            return value
        if kind == "string":
            if not isinstance(value, str):
                raise ctx.error(path, f"must be a string, got {_show(value)}")
            if self.choices is not None and value not in self.choices:
                raise ctx.error(path, f"must be one of {', '.join(map(str, self.choices))}, "
                                      f"got {value!r}" + suggest(value, self.choices))
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ctx.error(path, f"must be {_KIND_TEXT[kind]}, got {_show(value)}")
        if kind == "integer" and not isinstance(value, int):
            if not (math.isfinite(value) and float(value).is_integer()):
                raise ctx.error(path, f"must be a whole number, got {value!r}")
            value = int(value)
        if not math.isfinite(value):
            raise ctx.error(path, f"must be a finite number, got {value!r}")
        if (reason := self.range_error(value)):
            raise ctx.error(path, reason)
        return float(value) if kind == "number" else value

    def range_error(self, value) -> str | None:
        unit = f" {self.unit}" if self.unit else ""
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return f"must be {'>' if self.low_open else '>='} {self.low:g}{unit}, got {value!r}"
        if self.high is not None and (value >= self.high if self.high_open else value > self.high):
            return f"must be {'<' if self.high_open else '<='} {self.high:g}{unit}, got {value!r}"
        return None

    def range_text(self) -> str:
        """The accepted range, as docs/scenarios.md shows it."""
        if self.choices:
            return " \\| ".join(f"`{c}`" for c in self.choices)
        if self.low is None and self.high is None:
            return ""
        def show(v):
            return str(v) if isinstance(v, int) else f"{v:g}"
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        a = "−∞" if self.low is None else show(self.low)
        b = "∞" if self.high is None else show(self.high)
        return f"{lo}{a}, {b}{hi}"


def _show(value) -> str:
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array"
    return repr(value)


class Context:
    """What a section needs while resolving: errors located in the files, and the scenario's folder."""

    def __init__(self, locator: Locator, base_dir, resolved: dict, default_name: str = "scenario"):
        self.locator = locator
        self.base_dir = base_dir  # relative paths in the file resolve against this
        self.resolved = resolved  # sections resolved so far (registry order), for cross-checks
        self.default_name = default_name  # [scenario] name when not given: the file's stem
        self.notes: dict = {}  # provenance that is not part of the scenario (params_file path)
        self.facts: dict = {}  # what a resolution asks of the world once (the plant's names)

    def error(self, path: KeyPath, reason: str) -> ScenarioError:
        return self.locator.error(path, reason)

    def overridden(self, path: KeyPath) -> bool:
        return self.locator.where(path).startswith("--set ")


class Section:
    """A scenario section. Subclasses: TableSection ([name]) and ArraySection ([[name]])."""

    array = False

    def __init__(self, name: str, doc: str, keys: tuple[Key, ...] = (), *, extra_doc: str = ""):
        self.name = name
        self.doc = doc
        self.keys = {k.name: k for k in keys}
        self.extra_doc = extra_doc  # what undeclared keys mean, if the section takes any

    def add_key(self, key: Key) -> None:
        """Declare one more key (the loop issue extends [firmware] this way)."""
        if key.name in self.keys:
            raise ValueError(f"[{self.name}] already declares {key.name!r}")
        self.keys[key.name] = key

    def header(self) -> str:
        return f"[[{self.name}]]" if self.array else f"[{self.name}]"

    def resolve(self, raw, ctx: Context):
        raise NotImplementedError

    def dump(self, resolved):
        """The resolved value as TOML-ready data (what to_toml writes; loading it gives it back)."""
        return resolved

    def default(self, ctx: Context):
        """The resolved value of an absent section."""
        return self.resolve([] if self.array else {}, ctx)

    def override_path(self, raw, parts: list[str], flag: str):
        """Where `--set NAME.a.b` lands in this section's raw data: (container, key, resolved path)."""
        raise NotImplementedError


class TableSection(Section):
    """[name]: declared keys; undeclared keys go to `extra()` (an error unless a subclass takes them)."""

    def resolve(self, raw, ctx: Context) -> dict:
        if not isinstance(raw, dict):
            raise ctx.error((self.name,), f"must be a table ({self.header()}), not an array")
        out = {}
        for name, value in raw.items():
            key = self.keys.get(name)
            if key is None:
                out[name] = self.extra(name, value, ctx)
            else:
                out[name] = key.check(value, (self.name, name), ctx)
        for key in self.keys.values():
            given = [n for n in (key.name, *key.excludes) if n in raw]
            if len(given) > 1 and key.excludes:
                raise ctx.error((self.name, given[-1]), f"give one of {', '.join(given)}, "
                                                        "not both (they set the same value)")
            if key.name not in out and not set(key.excludes) & set(raw):
                if key.default is REQUIRED:
                    raise ctx.error((self.name, key.name), "missing (required)")
                if key.default is not None:
                    out[key.name] = key.check(key.default, (self.name, key.name), ctx)
        ordered = {k: out[k] for k in self.keys if k in out}  # declared order, then the rest
        ordered.update((k, v) for k, v in out.items() if k not in ordered)
        return self.finish(ordered, ctx)

    def extra(self, name: str, value, ctx: Context):
        raise ctx.error((self.name, name), f"unknown key in {self.header()}"
                        + suggest(name, self.known_names()) + self.expected())

    def known_names(self) -> list[str]:
        return list(self.keys)

    def expected(self) -> str:
        return f" (its keys: {', '.join(self.keys)})" if self.keys else ""

    def finish(self, out: dict, ctx: Context) -> dict:
        """Cross-key rules and conversions after every key is checked."""
        return out

    def override_path(self, raw, parts, flag):
        container = raw
        for part in parts[:-1]:
            nxt = container.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ScenarioError(f"{flag}: {part} is not a table")
            container = nxt
        key = self.keys.get(parts[0])
        if key is not None and len(parts) == 1:
            for other in key.excludes:  # setting theta1 replaces a theta1_deg from the file
                container.pop(other, None)
        for other in self.keys.values():
            if parts[0] in other.excludes and len(parts) == 1:
                container.pop(other.name, None)
        return container, parts[-1], (self.name, *parts)

    def key_kind(self, parts: list[str]) -> str | None:
        key = self.keys.get(parts[0])
        if key is None:
            return None
        return "number" if key.kind == "numbers" and len(parts) == 2 else key.kind


class ArraySection(Section):
    """[[name]]: a list of tables with declared keys; `item_key` names an item for --set."""

    array = True

    def __init__(self, name, doc, keys=(), *, item_key: str | None = None, extra_doc: str = ""):
        super().__init__(name, doc, keys, extra_doc=extra_doc)
        self.item_key = item_key

    def resolve(self, raw, ctx: Context):
        if not isinstance(raw, list):
            raise ctx.error((self.name,), f"must be an array of tables ({self.header()}), "
                                          f"got {_show(raw)}")
        items = []
        for i, table in enumerate(raw):
            if not isinstance(table, dict):
                raise ctx.error((self.name, i), f"must be a table, got {_show(table)}")
            items.append(self.resolve_item(i, table, ctx))
        return self.finish(tuple(items), ctx)

    def resolve_item(self, index: int, table: dict, ctx: Context):
        out = {}
        for name, value in table.items():
            key = self.keys.get(name)
            if key is None:
                raise ctx.error((self.name, index, name), f"unknown key in {self.header()}"
                                + suggest(name, self.keys)
                                + f" (its keys: {', '.join(self.keys)})")
            out[name] = key.check(value, (self.name, index, name), ctx)
        for key in self.keys.values():
            if key.name not in out:
                if key.default is REQUIRED:
                    raise ctx.error((self.name, index, key.name), "missing (required)")
                if key.default is not None:
                    out[key.name] = key.default
        return out

    def finish(self, items: tuple, ctx: Context):
        return items

    def override_path(self, raw, parts, flag):
        if self.item_key is None or len(parts) != 2:
            how = (f"{self.name}.<{self.item_key}>.<key>" if self.item_key
                   else "nothing: it is an array")
            raise ScenarioError(f"{flag}: {self.header()} items are addressed as {how}")
        for i, table in enumerate(raw):
            if isinstance(table, dict) and table.get(self.item_key) == parts[0]:
                return table, parts[1], (self.name, i, parts[1])
        names = [t.get(self.item_key) for t in raw if isinstance(t, dict)]
        raise ScenarioError(f"{flag}: no {self.header()} with {self.item_key} = {parts[0]!r}"
                            + suggest(parts[0], [n for n in names if isinstance(n, str)]))

    def key_kind(self, parts: list[str]) -> str | None:
        key = self.keys.get(parts[-1])
        return key.kind if key else None


SECTIONS: dict[str, Section] = {}  # name -> Section, in the order files are written


def register_section(section: Section) -> Section:
    """Add a section (the loop issue's [rungs], ...); its name must be new."""
    if section.name in SECTIONS:
        raise ValueError(f"scenario section {section.name!r} is already registered")
    SECTIONS[section.name] = section
    return section

