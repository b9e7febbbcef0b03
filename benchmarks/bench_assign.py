"""Time of :func:`sdql.multiagent.assign` against plain ``linear_sum_assignment``.

A seeded random matrix of predicted times (1,000 agents × 500 goals by default, uniform
in [1, 100) s) is assigned with both objectives and, for reference, solved by
:func:`scipy.optimize.linear_sum_assignment` alone, which minimises the sum with no
makespan stage and no tie-break. Each timing is the best of ``--repeat`` runs; the
script checks that the "sum" objective reaches the same minimum sum as SciPy, so the two
timings measure the same optimum. The target for ``assign`` is under 1 s at this size.

Usage::

    python benchmarks/bench_assign.py [--agents N] [--goals M] [--seed S] [--repeat R]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

from sdql.multiagent import assign


def best_time(run: Callable[[], object], repeat: int) -> float:
    """Shortest wall time of ``repeat`` calls of ``run``, in s."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=1000)
    parser.add_argument("--goals", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)

    times = np.random.default_rng(args.seed).uniform(1.0, 100.0, (args.agents, args.goals))

    by_makespan = assign(times, "makespan")
    by_sum = assign(times, "sum")
    rows, cols = linear_sum_assignment(times)
    scipy_sum = float(times[rows, cols].sum())
    if not np.isclose(by_sum.total, scipy_sum, rtol=1e-12, atol=0.0):
        raise SystemExit(f"sum objective total {by_sum.total} != SciPy's {scipy_sum}")

    t_makespan = best_time(lambda: assign(times, "makespan"), args.repeat)
    t_sum = best_time(lambda: assign(times, "sum"), args.repeat)
    t_scipy = best_time(lambda: linear_sum_assignment(times), args.repeat)

    print(f"{args.agents} agents × {args.goals} goals, seed {args.seed}, best of {args.repeat}")
    print(f"{'':28s}{'time (s)':>10s}{'× SciPy':>9s}{'makespan':>10s}{'total':>10s}")
    rows_out = [
        ('assign(..., "makespan")', t_makespan, by_makespan.makespan, by_makespan.total),
        ('assign(..., "sum")', t_sum, by_sum.makespan, by_sum.total),
        ("linear_sum_assignment", t_scipy, float(times[rows, cols].max()), scipy_sum),
    ]
    for name, seconds, makespan, total in rows_out:
        print(f"{name:28s}{seconds:10.4f}{seconds / t_scipy:9.1f}{makespan:10.3f}{total:10.1f}")
    print(f"target: assign < 1 s -> {'met' if max(t_makespan, t_sum) < 1.0 else 'MISSED'}")


if __name__ == "__main__":
    main()
