"""When a measured success rate says "workable": a one-sided bound and its error spending.

A candidate T is *workable* when its greedy success p reaches the target p*. From n
rollouts with s successes the one-sided Clopper–Pearson lower bound at level α,

.. math:: L_\\alpha(s, n) = B^{-1}(\\alpha;\\ s,\\ n - s + 1) \\qquad (L = 0 \\text{ for } s = 0),

B the Beta distribution, satisfies P(L_α >= p) <= α for every true p. So accepting T when
L_α >= p* accepts a T whose true success is below p* with probability at most α.

The workable search confirms a candidate possibly many times (at every check, each
time on fresh rollouts). Its j-th confirmation of one candidate is tested at
α_j = (1 − c)·6/(π² j²), c the confidence; since Σ 6/(π² j²) = 1, the chance that a
candidate below the target is *ever* confirmed is at most 1 − c (a union bound, whatever
the checks' outcomes depend on). ``sdql range`` tests each fixed-T run once, at α = 1 − c.
"""

from __future__ import annotations

import math


def lower_bound(successes: int, n: int, level: float) -> float:
    """The one-sided Clopper–Pearson lower bound L_level(successes, n) (0 for no rollouts)."""
    if n <= 0 or successes <= 0:
        return 0.0
    from scipy.stats import beta  # imported here: scipy.stats adds about 1 s to every command

    return float(beta.ppf(level, successes, n - successes + 1))


def spent_level(confidence: float, j: int) -> float:
    """α_j of the j-th (1-based) confirmation of one candidate."""
    return (1.0 - confidence) * 6.0 / (math.pi**2 * j * j)


def reaches(successes: int, n: int, target: float, level: float) -> bool:
    """Whether ``successes`` of ``n`` show a success rate >= ``target`` at ``level``."""
    return n > 0 and lower_bound(successes, n, level) >= target


def fewest_successes(n: int, target: float, level: float) -> int | None:
    """The fewest successes of ``n`` that :func:`reaches` the target (None: none can)."""
    if not reaches(n, n, target, level):
        return None
    low, high = 0, n  # reaches(high) holds; the bound grows with the successes
    while high - low > 1:
        mid = (low + high) // 2
        if reaches(mid, n, target, level):
            high = mid
        else:
            low = mid
    return high
