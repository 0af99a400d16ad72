"""The pass rate's confidence interval: Clopper-Pearson (exact binomial).

Chosen over Wilson because it never covers less than its nominal level: a claim such as "at least
99 % of samples pass" should rest on a bound that is conservative, also at 0 or N passes.
"""

from __future__ import annotations

CONFIDENCE = 0.95


def clopper_pearson(passed: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """(low, high) of the two-sided interval for the pass probability after `passed` of `n`."""
    from scipy.special import betaincinv
    if n <= 0 or not 0 <= passed <= n:
        raise ValueError(f"clopper_pearson: {passed} passed of {n}")
    alpha = 1.0 - confidence
    low = 0.0 if passed == 0 else float(betaincinv(passed, n - passed + 1, alpha / 2))
    high = 1.0 if passed == n else float(betaincinv(passed + 1, n - passed, 1 - alpha / 2))
    return low, high


def pass_rate(passed: int, n: int, confidence: float = CONFIDENCE) -> dict:
    low, high = clopper_pearson(passed, n, confidence)
    return {"value": passed / n, "low": low, "high": high, "confidence": confidence,
            "method": "Clopper-Pearson (exact binomial), two-sided"}
