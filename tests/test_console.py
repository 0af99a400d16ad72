"""Progress and verbosity: -q / -v on every command (bench.console.add_verbosity), and long work
shows progress on stderr also when stderr is not a terminal (a pipe, as in CI)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from bench import cli_docs
from bench.cli import build_parser
from bench.console import EVERY_S, NORMAL, QUIET, VERBOSE, Progress


def _leaves():
    for path, parser in cli_docs._walk(build_parser(), []):
        if path and not list(cli_docs._subcommands(parser)):
            yield path, parser


@pytest.mark.parametrize("path, parser", list(_leaves()), ids=lambda x: " ".join(x)
                         if isinstance(x, list) else "")
def test_every_command_takes_q_and_v(path, parser):
    for flag, level in (("-q", QUIET), ("--quiet", QUIET), ("-v", VERBOSE), ("--verbose", VERBOSE)):
        action = parser._option_string_actions.get(flag)
        assert action is not None and action.dest == "verbosity" and action.const == level, \
            (path, flag)
    assert parser.get_default("verbosity") == NORMAL


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_progress_prints_at_once_then_every_few_seconds(capsys):
    clock = Clock()
    show = Progress("job", NORMAL, clock=clock)
    show("a")
    clock.now += EVERY_S[NORMAL] / 2
    assert not show.due()
    show("b")                      # too soon: left out
    clock.now += EVERY_S[NORMAL]
    show("c")
    show("d", force=True)
    assert capsys.readouterr().err.splitlines() == ["bench: job: a", "bench: job: c", "bench: job: d"]


def bench(*args, timeout=600):
    """The bench with stderr a pipe (not a terminal), as in CI."""
    return subprocess.run([sys.executable, "-m", "bench", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def test_run_shows_frames_on_a_pipe_and_q_silences_them(tmp_path):
    r = bench("run", "position-step-10", "--set", "scenario.duration=1", "--out", tmp_path / "a")
    assert r.returncode in (0, 1), r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("bench: run position-step-10 @ sil")]
    assert lines and "frame 0/100" in lines[0], r.stderr
    assert "\r" not in r.stderr
    r = bench("run", "position-step-10", "--set", "scenario.duration=1", "--out", tmp_path / "b", "-q")
    assert r.returncode in (0, 1) and r.stderr == "", r.stderr
    assert "PASSED" in r.stdout or "FAILED" in r.stdout       # the result stays


def test_run_suite_names_its_scenario(tmp_path):
    r = bench("run-suite", "position-step-10", "--set", "scenario.duration=1", "--out", tmp_path)
    assert "bench: run-suite [1/1] position-step-10 @ sil: frame 0/100" in r.stderr, r.stderr


def test_trajectory_shows_the_solver_iteration_and_cost(tmp_path):
    r = bench("trajectory", "damper", "--no-check", "--no-plot", "--out", tmp_path / "a")
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("bench: trajectory damper: ")]
    assert lines and all("iteration" in ln and "cost" in ln for ln in lines), r.stderr
    r = bench("trajectory", "damper", "--no-check", "--no-plot", "--out", tmp_path / "b", "-q")
    assert r.returncode == 0 and "iteration" not in r.stderr


@pytest.mark.parametrize("path, parser", list(_leaves()), ids=lambda x: " ".join(x)
                         if isinstance(x, list) else "")
def test_json_means_the_same_everywhere(path, parser):
    """--json is a flag that prints on stdout; a JSON file is --json-out FILE."""
    action = parser._option_string_actions.get("--json")
    if action is not None:
        assert action.nargs == 0 and not action.required, path
    out = parser._option_string_actions.get("--json-out")
    if out is not None:
        assert out.nargs is None and out.metavar, path


def test_json_prints_only_json_on_stdout(tmp_path):
    import json
    r = bench("sysid", "pendulum-release", "simulate", "--out", tmp_path, "--duration", "2",
              "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert "Fc1" in json.dumps(doc) and "wrote" in r.stderr
