"""ε-greedy choice among values (Alg. 2.2), shared by actions, sample times and dynamics."""

from __future__ import annotations

import math

from sdql import compiled
from sdql.learn import rng as _rng


@compiled.kernel(cache=True, inline=True)
def largest(values):  # pragma: no cover - compiled
    """``np.max(values)`` (NaN if any entry is NaN) without creating an iterator."""
    best = values[0]
    if math.isnan(best):
        return best
    for i in range(1, values.shape[0]):
        v = values[i]
        if math.isnan(v):
            return v
        if v > best:
            best = v
    return best


@compiled.kernel
def greedy(values, n, rng):  # pragma: no cover - compiled
    """Index of the largest of ``values[:n]``, ties broken uniformly at random."""
    best = values[0]
    ties = 1
    choice = 0
    for i in range(1, n):
        v = values[i]
        if v > best:
            best = v
            ties = 1
            choice = i
        elif v == best:
            ties += 1
            # Reservoir sampling keeps each tied index with probability 1/ties.
            if _rng.integer(rng, ties) == 0:
                choice = i
    return choice


@compiled.kernel
def epsilon_greedy(values, n, epsilon, rng):  # pragma: no cover - compiled
    """Alg. 2.2: a uniformly random index with probability ε, else :func:`greedy`."""
    if epsilon > 0.0 and _rng.uniform(rng) < epsilon:
        return _rng.integer(rng, n)
    return greedy(values, n, rng)
