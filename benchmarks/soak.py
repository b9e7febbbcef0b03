"""Soak test: resident memory of a long SDQL run, ``python benchmarks/soak.py``.

Trains one learner of a shipped config (``robot-sdql`` by default) for ``--episodes``
episodes in blocks of ``--every``, and after each block reads the process's resident
set size (RSS) and times the block. The target is an RSS that grows less than 5 % after
warm-up (the first block, which also pays for numba's compilation).

By default the learner keeps one row of learning curves per episode (``SDQL.curves_``:
four int64 or float64 columns, 32 bytes an episode), which is O(episodes) memory by
design. So the script reports the RSS twice: as measured, and net of the exact bytes the
curves hold (``nbytes`` of ``curves_`` and ``dynamics_history_``). Growth in the net
figure would be a leak; growth in the measured figure alone is the curves. With
``--no-curves`` (``learning.record_curves = false``) the learner keeps none, and the
measured figure is the one to hold to the target.

RSS comes from ``VmRSS`` in ``/proc/self/status`` (Linux), else from psutil when it is
installed, else from :func:`resource.getrusage`, which gives only the peak RSS (the
``source`` field of the JSON says which one was read).

Usage::

    python benchmarks/soak.py [--episodes N] [--every N] [--config NAME] [--seed S] [--json]

It prints a table, one row per block, then one JSON line with the summary; ``--json``
prints the JSON line alone.
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import resource
import sys
import time
from pathlib import Path
from typing import Any

from sdql.experiments import config
from sdql.learn import SDQL

#: Largest RSS growth after warm-up, in percent, that counts as no leak.
TARGET_GROWTH_PCT = 5.0

_PROC_STATUS = Path("/proc/self/status")


def _proc_status_bytes(field: str) -> int | None:
    """A ``kB`` field of ``/proc/self/status`` in bytes, or None off Linux."""
    if not _PROC_STATUS.is_file():
        return None
    for line in _PROC_STATUS.read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1]) * 1024
    return None


def _ru_maxrss_bytes() -> int:
    # ru_maxrss is in KiB on Linux and in bytes on macOS.
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)


def rss_bytes() -> tuple[int, str]:
    """Current resident set size in bytes and where it was read from.

    ``/proc`` and psutil give the current RSS; :mod:`resource` only the peak, which can
    hide a fall but never a rise, so it still shows growth.
    """
    current = _proc_status_bytes("VmRSS")
    if current is not None:
        return current, "/proc/self/status VmRSS"
    try:
        import psutil
    except ImportError:
        return _ru_maxrss_bytes(), "resource ru_maxrss (peak)"
    return int(psutil.Process().memory_info().rss), "psutil rss"


def peak_rss_bytes() -> int:
    """Peak RSS of the process so far (VmHWM; ru_maxrss where /proc is missing)."""
    peak = _proc_status_bytes("VmHWM")
    return _ru_maxrss_bytes() if peak is None else peak


def curve_bytes(learner: SDQL) -> int:
    """Bytes held by the per-episode records: the learning curves and V^π history."""
    return sum(a.nbytes for a in learner.curves_.values()) + learner.dynamics_history_.nbytes


def growth_pct(start: float, end: float) -> float:
    return 100.0 * (end - start) / start


def soak(
    name: str, episodes: int, every: int, seed: int, report: bool, record_curves: bool = True
) -> dict[str, Any]:
    """Train ``episodes`` episodes of config ``name`` in blocks of ``every``; measure RSS.

    Returns the JSON summary; prints a table row per block when ``report``.
    """
    overrides = [f"run.seed={seed}", f"learning.record_curves={str(record_curves).lower()}"]
    learner = config.build_learner(config.load(name, overrides))
    rows: list[dict[str, float]] = []
    source = ""
    if report:
        print(
            f"{'episodes':>10} {'ep/s':>8} {'RSS MB':>8} {'curves MB':>9} "
            f"{'net MB':>8} {'growth %':>8} {'net %':>7}"
        )
    began = time.perf_counter()
    while learner.episodes_ < episodes:
        block = min(every, episodes - learner.episodes_)
        start = time.perf_counter()
        learner.learn(block)
        seconds = time.perf_counter() - start
        gc.collect()
        rss, source = rss_bytes()
        curves = curve_bytes(learner)
        row = {
            "episodes": learner.episodes_,
            "seconds": seconds,
            "episodes_per_s": block / seconds,
            "rss_mb": rss / 2**20,
            "curves_mb": curves / 2**20,
            "net_mb": (rss - curves) / 2**20,
        }
        rows.append(row)
        if report:
            first = rows[0]
            print(
                f"{row['episodes']:>10d} {row['episodes_per_s']:>8.0f} {row['rss_mb']:>8.1f} "
                f"{row['curves_mb']:>9.1f} {row['net_mb']:>8.1f} "
                f"{growth_pct(first['rss_mb'], row['rss_mb']):>8.2f} "
                f"{growth_pct(first['net_mb'], row['net_mb']):>7.2f}",
                flush=True,
            )
    total = time.perf_counter() - began
    warm, end = rows[0], rows[-1]
    learning = sum(r["seconds"] for r in rows[1:]) or warm["seconds"]
    after_warmup = end["episodes"] - warm["episodes"] if len(rows) > 1 else warm["episodes"]
    growth = growth_pct(warm["rss_mb"], end["rss_mb"])
    net_growth = growth_pct(warm["net_mb"], end["net_mb"])
    return {
        "config": name,
        "seed": seed,
        "record_curves": record_curves,
        "episodes": end["episodes"],
        "every": every,
        "rss_source": source,
        "rss_warmup_mb": round(warm["rss_mb"], 2),
        "rss_end_mb": round(end["rss_mb"], 2),
        "rss_peak_mb": round(peak_rss_bytes() / 2**20, 2),
        "growth_pct": round(growth, 3),
        "curves_bytes_per_episode": curve_bytes(learner) / max(end["episodes"], 1),
        "curves_end_mb": round(end["curves_mb"], 2),
        "net_warmup_mb": round(warm["net_mb"], 2),
        "net_end_mb": round(end["net_mb"], 2),
        "net_growth_pct": round(net_growth, 3),
        "target_growth_pct": TARGET_GROWTH_PCT,
        "meets_target": growth < TARGET_GROWTH_PCT,
        "meets_target_net_of_curves": net_growth < TARGET_GROWTH_PCT,
        # The warm-up block includes numba's compilation; the rate after it is the steady one.
        "episodes_per_s_after_warmup": round(after_warmup / learning, 1),
        "total_s": round(total, 1),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1_000_000)
    parser.add_argument(
        "--every", type=int, default=50_000, help="episodes per block; the first is warm-up"
    )
    parser.add_argument("--config", default="robot-sdql", help="a shipped config or TOML path")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print only the JSON summary")
    parser.add_argument(
        "--no-curves",
        action="store_true",
        help="learning.record_curves = false: keep no per-episode rows",
    )
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.every < 1:
        parser.error("--episodes and --every must be >= 1")
    summary = soak(
        args.config,
        args.episodes,
        args.every,
        args.seed,
        report=not args.json,
        record_curves=not args.no_curves,
    )
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
