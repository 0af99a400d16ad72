"""docs/cli.md is generated from the parsers; every command has --help."""

import subprocess
import sys

import pytest

from bench import cli_docs
from bench.cli import build_parser, main


def test_cli_reference_is_current():
    assert cli_docs.DOC.read_text() == cli_docs.render(), "run: python -m bench.cli_docs"


COMMANDS = [path for path, _ in cli_docs._walk(build_parser(), [])]


@pytest.mark.parametrize("path", COMMANDS, ids=lambda p: " ".join(p) or "bench")
def test_every_command_has_help(path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(path + ["--help"])
    assert exc.value.code == 0
    assert "usage: bench" in capsys.readouterr().out


def test_console_script_runs_and_rejects_unknown_command():
    ok = subprocess.run([sys.executable, "-m", "bench", "--version"], capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.startswith("bench ")
    bad = subprocess.run([sys.executable, "-m", "bench", "no-such-command"], capture_output=True, text=True)
    assert bad.returncode == 2 and "invalid choice" in bad.stderr
