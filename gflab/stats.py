"""The statistics of gflab's reports: Wilson score intervals of rates, Newcombe's interval of a paired difference
and McNemar's exact test (standard library only; checked against scipy in the tests)."""

from __future__ import annotations

import math

Z95 = 1.959963984540054


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a rate of ``k`` successes in ``n`` trials (95 % by default); (0, 1) for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def newcombe_paired_interval(both: int, a_only: int, b_only: int, neither: int,
                             z: float = Z95) -> tuple[float, float]:
    """Newcombe's method-10 interval of the paired difference p_B − p_A (counts of the 2×2 table of pairs)."""
    n = both + a_only + b_only + neither
    if n == 0:
        return -1.0, 1.0
    pa, pb = (both + a_only) / n, (both + b_only) / n
    la, ua = wilson_interval(both + a_only, n, z)
    lb, ub = wilson_interval(both + b_only, n, z)
    den = (both + a_only) * (b_only + neither) * (both + b_only) * (a_only + neither)
    num = both * neither - a_only * b_only
    if num > 0:
        num = max(num - n / 2, 0.0)
    phi = num / math.sqrt(den) if den > 0 else 0.0
    d = pb - pa
    lower = d - math.sqrt(max((pb - lb) ** 2 - 2 * phi * (pb - lb) * (ua - pa) + (ua - pa) ** 2, 0.0))
    upper = d + math.sqrt(max((ub - pb) ** 2 - 2 * phi * (ub - pb) * (pa - la) + (pa - la) ** 2, 0.0))
    return max(-1.0, lower), min(1.0, upper)


def mcnemar_exact_p(a_only: int, b_only: int) -> float:
    """McNemar's exact two-sided p: twice the smaller binomial tail of the discordant pairs at 1/2 (at most 1)."""
    m = a_only + b_only
    if m == 0:
        return 1.0
    k = min(a_only, b_only)
    tail = sum(math.comb(m, i) for i in range(k + 1)) / 2.0 ** m
    return min(1.0, 2.0 * tail)
