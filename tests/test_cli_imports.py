"""Each command imports only what it uses (issue 15): `bench --help` and `bench run` load neither
the optimiser (casadi), nor sysid's fits (scipy), nor the dashboard (rerun), unless asked; a run at
`sil` loads neither fmpy (the FMI 3.0 plant is bound through ctypes, its description cached), nor
the transports' option tables, nor the dashboard's listener and viewer."""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys

import pytest

from bench import cli

HEAVY = ("scipy", "casadi", "rerun")
# what a run at sil does not use: the plant's FMI 2.0 path and description reader, the transports'
# option tables, transport-fault parameters, the dashboards package (the archive's scene draws
# with bench.drawing), and subprocess (a sil run starts no process)
SIL_UNUSED = ("fmpy", "attr", "lxml", "bench.transports.options", "bench.faults.link",
              "bench.faults.injector", "dashboards", "dashboards.listener", "dashboards.viewer",
              "dashboards.layout", "socket", "subprocess")

PROBE = """
import json, sys
from bench.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
print(json.dumps({"code": code, "loaded": sorted(m for m in %r if m in sys.modules)}))
""" % (HEAVY + SIL_UNUSED,)


def _loaded(*argv) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE, *map(str, argv)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def _heavy(got: dict) -> list[str]:
    return [m for m in got["loaded"] if m in HEAVY]


def test_help_imports_no_heavy_library():
    got = _loaded("--help")
    assert got["code"] == 0 and _heavy(got) == []


def test_run_help_imports_no_heavy_library():
    got = _loaded("run", "--help")
    assert got["code"] == 0 and _heavy(got) == []


def test_a_run_imports_no_heavy_library(tmp_path):
    got = _loaded("run", "damper", "--firmware", "sil", "--set", "scenario.duration=0.3",
                  "--out", tmp_path / "r")
    assert _heavy(got) == [] and got["code"] in (0, 1)
    assert (tmp_path / "r" / "verdict.json").is_file()


def test_a_sil_run_loads_only_what_sil_uses(tmp_path):
    """fmpy, the transports' option tables and the dashboard's listener stay unloaded at sil
    (the plant's description is cached beside the FMU by the run before: the first run of a
    new build reads it through fmpy)."""
    argv = ("run", "damper", "--firmware", "sil", "--set", "scenario.duration=0.3")
    _loaded(*argv, "--out", tmp_path / "first")
    got = _loaded(*argv, "--out", tmp_path / "r")
    assert got["code"] in (0, 1) and got["loaded"] == []
    assert (tmp_path / "r" / "verdict.json").is_file()


HOST_PROBE = """
import json, sys
from bench.loop import zenoh_firmware
code = zenoh_firmware.main(["--endpoint", sys.argv[1], "--idle-exit", "0"])
print(json.dumps({"code": code, "tables": "bench.transports.options" in sys.modules}))
"""


def test_the_zenoh_host_loads_no_option_table():
    """The zenoh rung's firmware host opens its end (ZenohTransport.between_ours) without the
    transports' option tables: their import was a fifth of its start, which a zenoh run waits
    out before its first frame."""
    from bench.transports.endpoints import free_tcp_port
    done = subprocess.run([sys.executable, "-c", HOST_PROBE, f"tcp/127.0.0.1:{free_tcp_port()}"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.strip().splitlines()[-1]) == {"code": 0, "tables": False}


def test_start_up_is_frozen_for_the_command_and_thawed_after(tmp_path, monkeypatch):
    """main loads the command's module with the cyclic collector paused and freezes what it
    loaded (later passes skip it) while the command runs; on return the collector runs as before
    and nothing stays frozen (main may run many times in one process)."""
    import gc

    from bench import run_cli
    seen = []
    monkeypatch.setattr(run_cli, "cmd_run", lambda args: seen.append(
        (gc.isenabled(), gc.get_freeze_count())) or 0)
    assert gc.isenabled() and gc.get_freeze_count() == 0
    assert cli.main(["run", "damper", "--out", str(tmp_path / "r")]) == 0
    (enabled, frozen), = seen
    assert enabled and frozen > 0
    assert gc.isenabled() and gc.get_freeze_count() == 0
    with pytest.raises(SystemExit):   # a command line argparse refuses: thawed all the same
        cli.main(["run", "--no-such-flag"])
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_the_process_command_line_leaves_start_up_frozen_for_the_exit(tmp_path, monkeypatch):
    """main() on the process's own command line (`bench ...`) returns to end the process: what
    start-up froze stays frozen, so the interpreter's last collection skips it."""
    import gc

    from bench import run_cli
    monkeypatch.setattr(run_cli, "cmd_run", lambda args: 0)
    monkeypatch.setattr(sys, "argv", ["bench", "run", "damper", "--out", str(tmp_path / "r")])
    try:
        assert cli.main() == 0
        assert gc.isenabled() and gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()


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


@pytest.mark.parametrize("given, threads", [(None, "1"), ("2", "2")])
def test_the_bench_command_runs_numpy_on_one_blas_thread_unless_told(given, threads):
    """The CLI asks OpenBLAS for one thread before numpy is imported (its pool would start a thread
    per core at import, for matrices too small to share); the user's own setting wins."""
    import os
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    probe = ("import os, bench.cli, numpy; "
             "print(os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          env=env, timeout=120, check=True)
    setting, tasks = done.stdout.split()
    assert setting == threads
    if given is None:
        assert int(tasks) == 1     # numpy started no thread pool


def test_a_child_that_only_watches_its_lifeline_loads_no_subprocess():
    """The zenoh rung's host imports bench.lifeline to watch the bench (its start-up is inside
    the run's wall_s): subprocess, which only starting a child needs, stays unloaded."""
    done = subprocess.run([sys.executable, "-c", "import sys, bench.lifeline; "
                           "print('subprocess' in sys.modules)"], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"
