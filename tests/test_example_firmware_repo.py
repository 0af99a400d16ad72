"""The example firmware repository's CI steps, run as written (issue 16).

examples/firmware-repo is copied to a temporary folder outside the checkout and its CI script
(.gitlab-ci.yml's, which .github/workflows/hil.yml repeats line for line) runs there step by step,
with BENCH_SPEC pointing at this checkout: a fresh venv gets the bench without extras (no root,
no apt), the repository's own firmware passes the built-in scenarios through exec: in lockstep,
and its deliberately broken build fails them. Both JUnit reports validate against junit-10.xsd.
The install takes about a minute with pip's cache warm (docs/install.md has the figures).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import xmlschema
import yaml

from bench.scenario.builtin import builtin_scenarios

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "firmware-repo"
SCHEMA = xmlschema.XMLSchema(str(Path(__file__).with_name("junit_10.xsd")))
# what a CI runner would not have: this checkout's venv, paths and build overrides
NOT_IN_CI = ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "BRACHIATOR_FIRMWARE_BUILD",
             "BENCH_PLANT_FMU_DIR")


def gitlab_job() -> dict:
    return yaml.safe_load((EXAMPLE / ".gitlab-ci.yml").read_text())["hil"]


def github_workflow() -> dict:
    return yaml.safe_load((EXAMPLE / ".github" / "workflows" / "hil.yml").read_text())


def test_github_and_gitlab_run_the_same_steps():
    job, flow = gitlab_job(), github_workflow()
    runs = [s["run"] for s in flow["jobs"]["hil"]["steps"] if "run" in s]
    assert runs == job["script"]
    # the same variables; only where the bench comes from differs (a GitHub or a GitLab URL)
    assert flow["env"].keys() == job["variables"].keys()
    assert {k: v for k, v in flow["env"].items() if k != "BENCH_SPEC"} == \
        {k: v for k, v in job["variables"].items() if k != "BENCH_SPEC"}
    assert job["artifacts"]["reports"]["junit"] == "junit.xml"
    assert any("junit" in s.get("uses", "") for s in flow["jobs"]["hil"]["steps"])


def _suites(path: Path) -> list[ET.Element]:
    assert SCHEMA.is_valid(str(path)), SCHEMA.validate(str(path))
    return ET.parse(path).getroot().findall("testsuite")


@pytest.mark.timeout(1200)
def test_the_ci_steps_pass_the_firmware_and_fail_its_broken_build(tmp_path):
    work = tmp_path / "firmware-repo"
    shutil.copytree(EXAMPLE, work, ignore=shutil.ignore_patterns("build", "runs", ".venv",
                                                                 "junit*.xml"))
    assert not work.resolve().is_relative_to(REPO)
    job = gitlab_job()
    env = {k: v for k, v in os.environ.items() if k not in NOT_IN_CI}
    env.update({k: str(v) for k, v in job["variables"].items()}, BENCH_SPEC=str(REPO))
    for step in job["script"]:
        done = subprocess.run(["bash", "-eo", "pipefail", "-c", step], cwd=work, env=env,
                              capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, f"{step}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"

    # the bench ran from the fresh venv (not this checkout), without the test extras
    probe = subprocess.run([str(work / ".venv/bin/python"), "-c",
                            "import bench, firmware.build as f; print(bench.__file__); "
                            "print(f.installed())"],
                           cwd=work, env=env, capture_output=True, text=True, timeout=60)
    where, installed = probe.stdout.split()
    assert Path(where).is_relative_to(work / ".venv") and installed == "True", probe.stderr
    assert not list((work / ".venv").glob("lib/python*/site-packages/pytest"))

    scenarios = job["variables"]["SCENARIOS"].split()
    good = _suites(work / "junit.xml")
    assert [s.get("name").split("@")[0] for s in good] == scenarios
    assert all(s.get("failures") == "0" and s.get("errors") == "0" and int(s.get("tests")) > 1
               for s in good)
    assert all("exec:./build/my_fw " in s.get("name") for s in good)
    broken = _suites(work / "junit-broken.xml")
    assert all(int(s.get("failures")) > 0 and s.get("errors") == "0" for s in broken)
    # each run was the team's program (its stderr kept in the run folder), not the reference's
    broken_scenarios = job["variables"]["BROKEN_SCENARIOS"].split()
    assert [s.get("name").split("@")[0] for s in broken] == broken_scenarios
    assert set(scenarios) >= set(builtin_scenarios())      # the whole built-in suite passes
    stderrs = sorted((work / "runs").rglob("firmware.stderr"))
    assert len(stderrs) == len(scenarios) + len(broken_scenarios)
    assert all(p.read_text().startswith("my_fw: ready on /dev/pts/") for p in stderrs)
