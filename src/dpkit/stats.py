"""Statistics for success rates and latencies: Wilson intervals, paired McNemar tests,
latency summaries. Pure functions of counts and samples, used by every stage."""

from __future__ import annotations

import math

import numpy as np


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95 % by default).

    Unlike the normal approximation it stays inside [0, 1] and behaves at 0 % and
    100 %, where short evaluations of good or broken policies land.
    """
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes <= 0 else max(0.0, centre - half)      # exact ends: centre - half rounds to ~1e-17
    hi = 1.0 if successes >= n else min(1.0, centre + half)
    return (lo, hi)


def latency_summary(samples_s) -> dict[str, float]:
    """mean / median / p95 / max of latencies, in milliseconds."""
    a = np.asarray(list(samples_s), dtype=np.float64) * 1000.0
    if a.size == 0:
        return {"mean": float("nan"), "median": float("nan"), "p95": float("nan"), "max": float("nan"), "n": 0}
    return {"mean": float(a.mean()), "median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max()), "n": int(a.size)}


def paired_comparison(a: dict, b: dict) -> dict:
    """Two policies on the same seeded episodes (episode key -> success): the
    discordant counts and the exact two-sided McNemar p-value.

    Only episodes one policy wins and the other loses carry information about which is
    better; under "equally good" each such episode is a fair coin, so p is a binomial
    tail of the smaller count. Episodes present in only one of the two are an error.
    """
    if set(a) != set(b):
        raise ValueError(f"the evaluations differ in their episodes ({len(set(a) ^ set(b))} not shared)")
    a_only = sum(1 for k in a if a[k] and not b[k])
    b_only = sum(1 for k in a if b[k] and not a[k])
    return {"episodes": len(a), "a_only": a_only, "b_only": b_only, "both": sum(1 for k in a if a[k] and b[k]),
            "p_value": mcnemar_p(a_only, b_only)}


def mcnemar_p(a_only: int, b_only: int) -> float:
    """Exact two-sided McNemar p-value of the discordant counts of a paired comparison."""
    n = a_only + b_only
    tail = sum(math.comb(n, i) for i in range(min(a_only, b_only) + 1)) / 2 ** n if n else 1.0     # exact ints: no overflow
    return min(1.0, 2.0 * tail)
