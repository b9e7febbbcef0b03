"""Speedup of a sweep on the local process pool over the same sweep in one process.

``--runs`` equal runs (one config, different seeds, the same episodes each) are swept
twice through :func:`sdql.experiments.sweep.run`, once on the in-process backend and
once on a pool of ``--workers`` processes, in fresh folders; the ratio of the two wall
times is the speedup (target ≥ 1.8× on 2 cores for ≥ 8 runs).

numba's compile cost is kept out of both: the loops are compiled (or loaded) in this
process before either timing (:func:`sdql.experiments.sweep.compile_ahead`), and the
pool's workers find them in numba's disk cache. The two sweeps must give the same table,
and the script checks that they do.

Usage::

    python benchmarks/bench_sweep.py [--config NAME] [--runs N] [--episodes E]
        [--workers W] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from sdql.distribute import Backend, PoolBackend, SerialBackend
from sdql.experiments import sweep


def timed_sweep(specs_for: object, backend: Backend, folder: Path) -> tuple[float, list]:
    specs = specs_for(folder)  # type: ignore[operator]
    began = time.perf_counter()
    rows = sweep.run(specs, folder, backend)
    return time.perf_counter() - began, rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="pendulum-constant")
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--episodes", type=int, default=60_000)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    overrides = [
        f"learning.episodes={args.episodes}",
        f"run.checkpoint_every={max(1, args.episodes // 4)}",
    ]

    def specs_for(folder: Path) -> list[sweep.RunSpec]:
        return sweep.plan(
            args.config, [], args.runs, overrides, folder, evaluate=False, figures=False
        )

    scratch = Path(tempfile.mkdtemp(prefix="sdql-bench-sweep-"))
    try:
        warm = time.perf_counter()
        sweep.compile_ahead([specs_for(scratch / "warm")[0].config])
        compile_s = time.perf_counter() - warm
        serial_s, serial_rows = timed_sweep(specs_for, SerialBackend(), scratch / "serial")
        with PoolBackend(args.workers) as pool:
            pool_s, pool_rows = timed_sweep(specs_for, pool, scratch / "pool")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    if serial_rows != pool_rows:
        raise SystemExit("the pool's table differs from the serial one")
    result = {
        "config": args.config,
        "runs": args.runs,
        "episodes_per_run": args.episodes,
        "workers": args.workers,
        "cpu_count": os.cpu_count(),
        "compile_s": compile_s,
        "serial_s": serial_s,
        "pool_s": pool_s,
        "speedup": serial_s / pool_s,
        "tables_identical": True,
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"{args.runs} runs of {args.config} × {args.episodes} episodes "
            f"(compile {compile_s:.1f} s, kept out)\n"
            f"  in-process : {serial_s:7.2f} s\n"
            f"  pool of {args.workers}  : {pool_s:7.2f} s\n"
            f"  speedup    : {result['speedup']:.2f}× (target ≥ 1.8× on 2 cores)"
        )


if __name__ == "__main__":
    main()
