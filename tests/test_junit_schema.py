"""JUnit that CI systems show: every junit.xml the bench writes validates against the rules of the
Jenkins/Surefire junit-10.xsd (tests/junit_10.xsd), carries the counts, time and timestamp a CI
system reads, and says in the failure message and system-out what was measured and why it failed;
every outcome writes one, bad input (exit 2) included."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import xmlschema
from junitparser import JUnitXml

from bench.cli import main
from bench.verdict import Verdict, evaluate, parse_measurement
from bench.verdict.report import RunError, junit_text

SCHEMA = xmlschema.XMLSchema(str(Path(__file__).with_name("junit_10.xsd")))
TIMESTAMP = re.compile(r"^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}$")   # Ant's JUnit pattern
KILL = '[[faults]]\nkind = "kill_firmware"\nstart = 1.0\n'


class Src:
    def __init__(self, values):
        self.values = values

    def channel(self, ref):
        return np.arange(len(self.values), dtype=float), np.asarray(self.values, dtype=float)

    def unit(self, ref):
        return "N"

    def scalar(self, ref):
        raise KeyError(ref)


def measured(high: float, values=(1.0, 2.0, 3.0)):
    return evaluate([parse_measurement({"name": "peak", "from": "max(plant.F)", "unit": "N",
                                        "high": high})], Src(values))


def check_report(text: str) -> ET.Element:
    """The rules every report keeps; returns the root."""
    SCHEMA.validate(text)
    root = ET.fromstring(text.split("\n", 1)[1] if text.startswith("<?xml") else text)
    suites = root.findall("testsuite")
    assert suites
    for suite in suites:
        for key in ("tests", "failures", "errors", "skipped", "time", "timestamp"):
            assert suite.get(key) is not None, (suite.get("name"), key)
        assert TIMESTAMP.match(suite.get("timestamp")), suite.get("timestamp")
        cases = suite.findall("testcase")
        assert int(suite.get("tests")) == len(cases)
        for kind, key in (("failure", "failures"), ("error", "errors"), ("skipped", "skipped")):
            assert int(suite.get(key)) == sum(c.find(kind) is not None for c in cases), key
        for c in cases:
            assert c.get("time") is not None and float(c.get("time")) >= 0
            for bad in (*c.findall("failure"), *c.findall("error")):
                assert bad.get("type"), ET.tostring(c)
        assert float(suite.get("time")) == pytest.approx(sum(float(c.get("time")) for c in cases),
                                                         abs=2e-3)
    return root


def test_a_passing_verdict_validates_and_carries_its_time():
    v = Verdict("damper", "process", 3, measured(5.0), bench_s=4.0, wall_s=2.5)
    root = check_report(junit_text([v]))
    suite = root.find("testsuite")
    assert suite.get("name") == "damper@process"          # the rung in the suite name
    assert [c.get("name") for c in suite.findall("testcase")] == ["run", "peak"]
    assert float(suite.find("testcase[@name='run']").get("time")) == pytest.approx(2.5)
    out = suite.find("testcase[@name='peak']/system-out").text
    assert "= 3 N" in out and "[-inf, 5] N" in out and "margin +2 N" in out
    assert "all measurements within limits" in out


def test_junitparser_reads_the_suite_time(tmp_path):
    v = Verdict("damper", "sil", 0, measured(5.0), wall_s=1.25)
    path = tmp_path / "junit.xml"
    path.write_text(junit_text([v]))
    xml = JUnitXml.fromfile(str(path))
    suite = next(iter(xml))
    assert suite.time == pytest.approx(1.25)
    suite.update_statistics()                # from the testcases' own times
    assert suite.time == pytest.approx(1.25) and suite.errors == 0 and suite.tests == 2


def test_a_failure_says_value_limits_margin_and_reason():
    v = Verdict("damper", "sil", 0, measured(2.5), wall_s=1.0, reason="plant: collision at 1.2 s")
    case = check_report(junit_text([v])).find(".//testcase[@name='peak']")
    failure = case.find("failure")
    assert failure.get("type") == "OutOfLimits"
    for text in (failure.get("message"), case.find("system-out").text):
        assert "max(plant.F) = 3 N" in text and "[-inf, 2.5] N" in text
        assert "margin -0.5 N" in text and "plant: collision at 1.2 s" in text


def test_a_lost_firmware_is_an_error_and_its_measurements_are_not_judged():
    v = Verdict("damper", "process", 0, measured(5.0), wall_s=1.0, run_failed=True,
                reason="firmware lost at t = 1.000 s: SIGKILL")
    root = check_report(junit_text([v]))
    run = root.find(".//testcase[@name='run']")
    assert run.find("error").get("type") == "FirmwareLost"
    assert run.find("error").get("message").startswith("firmware lost")
    assert run.find("failure") is None
    peak = root.find(".//testcase[@name='peak']")
    assert peak.find("skipped") is not None and peak.find("failure") is None
    assert "firmware lost" in peak.find("skipped").get("message")
    suite = root.find("testsuite")
    assert (suite.get("errors"), suite.get("failures"), suite.get("skipped")) == ("1", "0", "1")


def test_no_measurements_fails_the_run_case():
    root = check_report(junit_text([Verdict("s", "sil", 0, [], wall_s=0.5)]))
    failure = root.find(".//testcase[@name='run']/failure")
    assert failure.get("type") == "NoMeasurements"


def test_errors_and_interruptions_are_errors_with_their_kind():
    root = check_report(junit_text([Verdict("a", "sil", 0, measured(5.0), wall_s=1.0)], errors=[
        RunError("b", "serial:/dev/x", "TransportOpenError", "serial: cannot open", 0.2),
        RunError("c", "sil", "Interrupted", "interrupted", 0.3)]))
    names = [s.get("name") for s in root.findall("testsuite")]
    assert names == ["a@sil", "b@serial:/dev/x", "c@sil"]
    errors = root.findall(".//error")
    assert [e.get("type") for e in errors] == ["TransportOpenError", "Interrupted"]
    assert root.get("errors") == "2" and root.get("tests") == "4"


# --- every outcome of the CLI writes a report that validates ----------------------------------

def _report(path: Path) -> ET.Element:
    return check_report(path.read_text())


def test_run_suite_passing_and_failing_validate(tmp_path):
    code = main(["run-suite", "position-step-10", "--firmware", "sil", "--out", str(tmp_path / "r"),
                 "--set", "firmware.gains.kv=0", "--junit", str(tmp_path / "fail.xml")])
    assert code == 1
    root = _report(tmp_path / "fail.xml")
    assert root.find(".//failure[@type='OutOfLimits']") is not None
    assert "overshoot" in root.find(".//failure").get("message")
    code = main(["run-suite", "position-step-10", "--firmware", "sil", "--out", str(tmp_path / "p"),
                 "--junit", str(tmp_path / "pass.xml")])
    assert code == 0
    root = _report(tmp_path / "pass.xml")
    suite = root.find("testsuite")
    assert suite.get("name") == "position-step-10@sil" and suite.get("failures") == "0"
    assert float(suite.get("time")) > 0 and JUnitXml.fromfile(str(tmp_path / "pass.xml")).time > 0
    # the run folder's own junit.xml too
    check_report((tmp_path / "p" / "position-step-10" / "junit.xml").read_text())


def test_a_killed_firmware_writes_an_error(tmp_path):
    faults = tmp_path / "kill.toml"
    faults.write_text(KILL)
    code = main(["run", "position-step-10", "--firmware", "process", "--faults", str(faults),
                 "--set", "scenario.duration=1.5", "--out", str(tmp_path / "r"),
                 "--junit", str(tmp_path / "junit.xml")])
    assert code == 1
    for path in (tmp_path / "junit.xml", tmp_path / "r" / "junit.xml"):
        root = _report(path)
        error = root.find(".//testcase[@name='run']/error")
        assert error.get("type") == "FirmwareLost" and "SIGKILL" in error.get("message")
        assert root.find(".//failure") is None


def test_a_missing_port_writes_an_error(tmp_path, capsys):
    code = main(["run", "position-step-10", "--firmware", "serial:/dev/nonexistent",
                 "--out", str(tmp_path / "r"), "--junit", str(tmp_path / "junit.xml")])
    assert code == 2
    assert "/dev/nonexistent" in capsys.readouterr().err
    for path in (tmp_path / "junit.xml", tmp_path / "r" / "junit.xml"):
        error = _report(path).find(".//testcase[@name='run']/error")
        assert error.get("type") and "/dev/nonexistent" in error.get("message")
    code = main(["run-suite", "position-step-10", "--firmware", "serial:/dev/nonexistent",
                 "--out", str(tmp_path / "s"), "--junit", str(tmp_path / "suite.xml")])
    assert code == 2
    assert _report(tmp_path / "suite.xml").find(".//error") is not None


@pytest.mark.parametrize("cmd", ["run", "run-suite"])
def test_a_bad_scenario_writes_an_error(tmp_path, cmd):
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nduration = -1\n")
    code = main([cmd, str(bad), "--out", str(tmp_path / "r"), "--junit", str(tmp_path / "j.xml")])
    assert code == 2
    suite = _report(tmp_path / "j.xml").find("testsuite")
    assert suite.get("name").startswith("bad@") and suite.get("errors") == "1"
    assert not (tmp_path / "r").exists()        # a typo still leaves no run folder


def test_no_report_over_an_input(tmp_path):
    """A --junit that names the scenario file is refused, and the file is left as it was."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nduration = -1\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "r"), "--junit", str(bad)]) == 2
    assert bad.read_text() == "[scenario]\nduration = -1\n"


def test_a_message_with_characters_xml_cannot_hold_still_makes_a_valid_report():
    """A scenario file's name or a firmware's text may hold control characters: they are spelled
    out (\\x01), not a crash of the report (lxml refused them) nor an invalid file."""
    e = RunError("s", "sil", "UserInputError", "bad\x01name.toml: no such scenario file", 0.1)
    root = check_report(junit_text([], errors=[e]))
    assert root.find(".//error").get("message") == "bad\\x01name.toml: no such scenario file"
    assert root.find(".//system-out").text == "bad\\x01name.toml: no such scenario file"
