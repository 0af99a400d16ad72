"""Every accepted range docs/plant_fmu.md states is what the FMUs enforce, and the doc's table is
the one plant_fmu/variables.py generates.

The doc's "accepted" column says which bounds are open or closed; each bound is tried at the
bound and one ulp beyond it, through both FMUs' setters (a refused value is an error status with
a message naming the variable; an accepted one is stored)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from tests.fmu_raw import FMICallException, RawPlant

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "plant_fmu.md"


def doc_rows() -> dict[str, dict]:
    """The variables table of docs/plant_fmu.md: name -> its columns."""
    rows = {}
    for line in DOC.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 8 and cells[1].startswith("`"):
            vr, name, caus, typ, unit, default, accepted, desc = cells
            rows[name.strip("`")] = dict(vr=int(vr), causality=caus, type=typ, unit=unit,
                                         default=default, accepted=accepted, description=desc)
    return rows


def test_the_doc_table_is_the_one_variables_py_generates():
    from plant_fmu import build
    from plant_fmu.variables import rows

    text = DOC.read_text()
    assert build.doc_with_table(text, rows()) == text, \
        "docs/plant_fmu.md is out of date: python -m plant_fmu.build --update-docs"
    assert len(doc_rows()) == len(rows())


_INTERVAL = re.compile(r"^([\[(])(\S+), (\S+)([\])])$")


def bounds_of(name: str, accepted: str):
    """(lo, lo_open, hi, hi_open) from the doc's column, numbers from variables.py (the doc
    prints 4 digits); None for "finite"."""
    from plant_fmu.variables import VARIABLES

    exact = next(b for n, *_rest in VARIABLES for b in [_rest[4]] if n == name)
    if accepted == "finite":
        return None
    m = _INTERVAL.match(accepted)
    assert m, f"{name}: cannot read the accepted range {accepted!r}"
    lo_s, hi_s = float(m.group(2)), float(m.group(3))
    lo, hi, _ = exact
    assert lo == pytest.approx(lo_s, rel=1e-3, abs=1e-12) and hi == pytest.approx(hi_s, rel=1e-3)
    return lo, m.group(1) == "(", hi, m.group(4) == ")"


def cases():
    out = []
    for name, row in doc_rows().items():
        if row["type"] != "Float64" or row["causality"] not in ("parameter", "input"):
            continue
        out.append((name, row["accepted"]))
    return out


def _try(p: RawPlant, name: str, value: float) -> bool:
    """True if the setter accepts ``value``; a refusal must name the variable."""
    p.log.clear()
    try:
        p.set({name: value})
    except FMICallException:
        assert any(name in line for line in p.log), (name, value, p.log)
        p.reset()
        return False
    return True


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def raw(request, fmu_paths):
    p = RawPlant(fmu_paths[request.param], request.param, "ranges")
    yield p
    p.close()


@pytest.mark.parametrize("name, accepted", cases())
def test_every_documented_range_is_enforced(raw, name, accepted):
    for bad in (math.nan, math.inf, -math.inf):
        assert not _try(raw, name, bad), (name, bad)
    b = bounds_of(name, accepted)
    if b is None:
        assert _try(raw, name, 1.0) and _try(raw, name, -1e300)
        return
    lo, lo_open, hi, hi_open = b
    assert _try(raw, name, lo) is (not lo_open), (name, "at", lo)
    assert not _try(raw, name, math.nextafter(lo, -math.inf)), (name, "below", lo)
    if lo_open:
        assert _try(raw, name, math.nextafter(lo, math.inf)), (name, "just above", lo)
    if math.isfinite(hi):
        assert _try(raw, name, hi) is (not hi_open), (name, "at", hi)
        assert not _try(raw, name, math.nextafter(hi, math.inf)), (name, "above", hi)
        if hi_open:
            assert _try(raw, name, math.nextafter(hi, -math.inf)), (name, "just below", hi)


def test_the_ranges_the_doc_names_in_words(raw):
    """docs/plant_fmu.md: "η ∉ (0, 1]", "line_slope ∉ (−π/2, π/2)" are refused."""
    for value, ok in ((0.0, False), (1e-9, True), (1.0, True), (1.0 + 1e-9, False), (1.5, False)):
        assert _try(raw, "eta_gear", value) is ok, ("eta_gear", value)
    half = math.pi / 2
    for value, ok in ((half, False), (-half, False), (half - 1e-9, True), (-half + 1e-9, True),
                      (2.0, False)):
        assert _try(raw, "line_slope", value) is ok, ("line_slope", value)
