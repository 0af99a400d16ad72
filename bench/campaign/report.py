"""What a campaign concludes: counts, the pass rate with its interval, the worst sample per
measurement (smallest margin; the first sample on a tie) — campaign.json."""

from __future__ import annotations

import math

from bench.campaign.samples import DRAW, MARGIN_SUFFIX, PASSED, REASON, RERUN, SAMPLE
from bench.campaign.stats import pass_rate

CAMPAIGN_FILE = "campaign.json"


def _margin(row: dict, name: str) -> float:
    m = row[name + MARGIN_SUFFIX]
    return -math.inf if m is None or math.isnan(m) else m


def worst_rows(rows: list[dict], measurements) -> dict[str, dict]:
    """Measurement name -> the row with the smallest margin for it."""
    return {m.name: min(rows, key=lambda r: (_margin(r, m.name), r[SAMPLE])) for m in measurements}


def worst_entry(row: dict, m, box, run: str | None) -> dict:
    values = {d.key: row[d.key] for d in box.dimensions}
    return {"sample": row[SAMPLE], "margin": _margin(row, m.name), "value": row[m.name],
            "unit": m.unit, "limits": m.limits_text(), "passed": row[PASSED],
            "reason": row[REASON], "parameters": values,
            "spreads_from_nominal": {d.key: d.spreads_from_nominal(values[d.key])
                                     for d in box.varied()},
            "run": run, "rerun": row[RERUN]}


def _values(rows, name):
    return [r[name] for r in rows if isinstance(r[name], float) and math.isfinite(r[name])]


def measurement_summary(rows: list[dict], m) -> dict:
    vals = _values(rows, m.name)
    margins = [_margin(r, m.name) for r in rows]
    return {"name": m.name, "from": m.source, "unit": m.unit, "limits": m.limits_text(),
            "passed": sum(mg >= 0 for mg in margins),
            "min": min(vals) if vals else None, "max": max(vals) if vals else None,
            "min_margin": min(margins)}


def summary(rows: list[dict], measurements, box, worst_runs: dict[int, str]) -> dict:
    """The campaign's result (everything but the run's own facts: engine, timing, files)."""
    n = len(rows)
    passed = sum(bool(r[PASSED]) for r in rows)
    worst = worst_rows(rows, measurements)
    failing = [r for r in rows if not r[PASSED]]
    return {
        "samples": n, "passed": passed, "failed": n - passed,
        "pass_rate": pass_rate(passed, n),
        "worst": {m.name: worst_entry(worst[m.name], m, box, worst_runs.get(worst[m.name][SAMPLE]))
                  for m in measurements},
        "measurements": [measurement_summary(rows, m) for m in measurements],
        "failure_reasons": failure_reasons(failing, measurements),
        "redrawn": redrawn(rows),
    }


def redrawn(rows: list[dict]) -> dict:
    """How many draws were put back because the plant cannot start from them (the box's
    impossible start poses): the campaign samples the box with those poses left out."""
    draws = [r.get(DRAW) or 0 for r in rows]
    return {"samples": sum(d > 0 for d in draws), "draws_put_back": sum(draws),
            "share_of_draws": sum(draws) / (sum(draws) + len(rows)) if rows else 0.0,
            "why": "start pose the robot cannot be in: gripper B or link 2 through the line or "
                   "the obstacle as the start clamp lets go (the plant's plant_check_start)"}


def failure_reasons(failing: list[dict], measurements) -> list[dict]:
    """The failed samples grouped by which measurements failed (a reason's text carries event
    times, which differ in every sample), most common first: count, one example row."""
    groups: dict[tuple, list[dict]] = {}
    for r in failing:
        names = tuple(m.name for m in measurements if _margin(r, m.name) < 0)
        groups.setdefault(names, []).append(r)
    ordered = sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0]))
    return [{"failed": list(names) or ["(none: the run itself failed)"], "samples": len(rs),
             "example_sample": rs[0][SAMPLE], "reason": rs[0][REASON]}
            for names, rs in ordered[:10]]

