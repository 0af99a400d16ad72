"""Each command imports only what it uses (issue 15): `bench --help` and `bench run` load neither
the optimiser (casadi), nor sysid's fits (scipy), nor the dashboard (rerun), unless asked."""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys

import pytest

from bench import cli

HEAVY = ("scipy", "casadi", "rerun")

PROBE = """
import json, sys
from bench.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
print(json.dumps({"code": code, "loaded": sorted(m for m in %r if m in sys.modules)}))
""" % (HEAVY,)


def _loaded(*argv) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE, *map(str, argv)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_help_imports_no_heavy_library():
    got = _loaded("--help")
    assert got == {"code": 0, "loaded": []}


def test_run_help_imports_no_heavy_library():
    assert _loaded("run", "--help") == {"code": 0, "loaded": []}


def test_a_run_imports_no_heavy_library(tmp_path):
    got = _loaded("run", "damper", "--firmware", "sil", "--set", "scenario.duration=0.3",
                  "--out", tmp_path / "r")
    assert got["loaded"] == [] and got["code"] in (0, 1)
    assert (tmp_path / "r" / "verdict.json").is_file()


def test_the_command_table_names_what_each_module_registers():
    for module in cli.COMMAND_MODULES:
        parser = argparse.ArgumentParser()
        sub = parser.add_subparsers()
        importlib.import_module(module).register(sub)
        assert sorted(sub.choices) == sorted(c for c, m in cli.COMMANDS.items() if m == module)


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_a_command_alone_parses_as_in_the_full_parser(command):
    alone = cli.build_parser([command], full=False)
    full = cli.build_parser()
    sub = next(a for a in alone._actions if isinstance(a, argparse._SubParsersAction))
    whole = next(a for a in full._actions if isinstance(a, argparse._SubParsersAction))
    assert sub.choices[command].format_help() == whole.choices[command].format_help()
