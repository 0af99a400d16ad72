"""Scenarios: one TOML file per test, resolved into the `Scenario` every runner takes.

    from bench.scenario import load
    scn = load("tests/swing.toml").with_overrides(["plant.t_close=0.25"])
    scn.duration, scn.seed, scn.frame_rate, scn.plant_step, scn.plant_parameters, scn.faults ...

The file format and every key: docs/scenarios.md (its key tables come from the section registry
in bench/scenario/sections.py). Every mistake is a ScenarioError `FILE:LINE: section.key: reason`,
or `--set KEY: reason` for an override.
"""

from bench.scenario.args import add_override_arguments, scenario_from_args
from bench.scenario.errors import ScenarioError
from bench.scenario.model import (SET_FLAG, Override, Scenario, from_tables, load,
                                  parse_override, parse_overrides)
from bench.scenario.schema import (REQUIRED, SECTIONS, ArraySection, Key, Section, TableSection,
                                   register_section)

__all__ = ["ArraySection", "Key", "Override", "REQUIRED", "SECTIONS", "SET_FLAG", "Scenario",
           "ScenarioError", "Section", "TableSection", "add_override_arguments", "from_tables",
           "load", "parse_override", "parse_overrides", "register_section", "scenario_from_args"]
