"""Binomial confidence intervals (scipy's Wilson score interval)."""

from __future__ import annotations

from scipy.stats import binomtest

from spectrl.errors import LearnError


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (default 95%), as
    ``scipy.stats.binomtest(successes, n).proportion_ci(method="wilson")``; ``(0, 1)`` when
    ``n == 0``."""
    if n < 0 or successes < 0 or successes > n:
        raise LearnError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return 0.0, 1.0
    ci = binomtest(int(successes), int(n)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)
