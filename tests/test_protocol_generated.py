"""Generated files (Python packers, C codec, vectors) are up to date with brachiator.dbc, and the
staleness check notices a change to the DBC."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from protocols import generate, spec

ROOT = Path(__file__).resolve().parents[1]


def test_generated_files_are_up_to_date():
    stale = generate.stale_files()
    assert not stale, ("stale generated files (run `python -m protocols.generate`): "
                       + ", ".join(str(p.relative_to(ROOT)) for p in stale))


def test_check_command_exits_zero_when_fresh():
    res = subprocess.run([sys.executable, "-m", "protocols.generate", "--check"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_a_changed_dbc_makes_the_files_stale():
    sp = spec.load()
    text = sp.dbc_text.replace('SG_ pot_adc : 32|16@1+ (1,0) [0|4095]',
                               'SG_ pot_adc : 32|16@1+ (1,0) [0|1023]')
    assert text != sp.dbc_text
    changed = spec.load_text(text)
    files = generate.render_all(changed)
    stale = {p.name for p in generate.stale_files(files)}
    assert {"messages_gen.py", "brp_messages.h", "brp_messages.c", "messages.json",
            "brp_vectors.h"} <= stale
    assert "if not 0 <= r1 <= 1023:" in files[generate.PY_OUT]


def test_dbc_rules_are_enforced():
    sp = spec.load()
    bad = sp.dbc_text.replace(" SG_ pot_adc : 32|16@1+", " SG_ pot_adc : 33|15@1+")
    with pytest.raises(spec.SpecError, match="JOINTS signal pot_adc: signals must be byte-aligned"):
        spec.load_text(bad)
    bad = sp.dbc_text.replace('BA_ "FrameClose" BO_ 519 0;', "")
    with pytest.raises(spec.SpecError, match="kind sensors needs exactly one closing message"):
        spec.load_text(bad)
    assert dataclasses.is_dataclass(sp)
