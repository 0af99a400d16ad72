"""The Verdict panel: verdict.json's measurements as a markdown table (rerun TextDocument)."""

from __future__ import annotations

import math


def _num(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4g}"
    return str(v)


def _limits(m: dict) -> str:
    if m.get("equals") is not None:
        return f"= {_num(m['equals'])}"
    lo, hi = m.get("low"), m.get("high")
    if lo is not None and hi is not None:
        return f"{_num(lo)} … {_num(hi)}"
    if lo is not None:
        return f"≥ {_num(lo)}"
    if hi is not None:
        return f"≤ {_num(hi)}"
    return "—"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def verdict_markdown(verdict: dict) -> str:
    passed = bool(verdict.get("passed"))
    lines = [f"## {'PASSED' if passed else 'FAILED'}: {_cell(verdict.get('scenario', '?'))} "
             f"@ {_cell(verdict.get('firmware', '?'))}",
             "", _cell(verdict.get("reason", "")), "",
             "| measurement | value | unit | limits | |", "|---|---|---|---|---|"]
    for m in verdict.get("measurements", []):
        lines.append(f"| {_cell(m.get('name', ''))} | {_num(m.get('value'))} | {_cell(m.get('unit') or '')} "
                     f"| {_limits(m)} | {'✔' if m.get('passed') else '✘'} |")
    ans = verdict.get("answers") or {}
    lines += ["", f"seed {verdict.get('seed', '?')}, bench {_num(verdict.get('bench_s'))} s, "
                  f"wall {_num(verdict.get('wall_s'))} s, {verdict.get('mode', '')}; answers: "
                  + ", ".join(f"{k} {v}" for k, v in ans.items())]
    return "\n".join(lines) + "\n"
