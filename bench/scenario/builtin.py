"""The built-in scenarios (scenarios/*.toml) by name, and loading one with its overrides."""

from __future__ import annotations

from pathlib import Path

from bench.scenario.errors import ScenarioError

REPO = Path(__file__).resolve().parents[2]
SCENARIO_DIR = REPO / "scenarios"


def builtin_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def resolve_scenario_path(text: str) -> Path:
    """A built-in name (`damper`) or a path to a .toml file."""
    p = Path(text)
    if p.suffix == ".toml" or p.exists() or "/" in text:
        if not p.exists():
            raise ScenarioError(f"{text}: no such scenario file")
        return p
    q = SCENARIO_DIR / f"{text}.toml"
    if q.is_file():
        return q
    import difflib   # only for a suggestion in an error: not at every import
    close = difflib.get_close_matches(text, builtin_scenarios(), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ScenarioError(f"{text}: not a built-in scenario{hint} nor a file; built in: "
                        f"{', '.join(builtin_scenarios())}")


def load_scenario(text: str, overrides=(), faults_files=(), seed=None):
    """Load a built-in or a file with `--faults` files and `--set` overrides (and seed), at once."""
    from bench.scenario.model import load
    items = list(overrides or ())
    if seed is not None:
        items.append(f"scenario.seed={seed}")
    return load(resolve_scenario_path(text), items, faults_files or ())
