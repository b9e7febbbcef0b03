"""What the grid and k did on CartPole-v1: the guide's section 6 ("Choosing the grid").

Runs the sweep of :func:`sweep_argv` (three grids × k = 1, 2 × 5 seeds of the shipped
``cartpole-v1``, on its compiled twin: ``--set system.compiled=true``, the same
equations as Gymnasium's CartPole-v1 stepped in the compiled loop, seconds per run),
or reads a sweep folder it already wrote (``--read``; ``sdql sweep`` run again on a
finished folder also reads its runs back, in seconds). ``--workers 1`` only keeps it to one core: a sweep's rows are the
same on any backend. For each run it reads:

- ``summary.json``: the greedy success of the final evaluation (its rollouts, 95% CI);
- ``curves.csv``: the steps of every training episode, from which the learning speed:
  the number of episodes run when the mean steps of the last :data:`WINDOW` episodes
  first reached :data:`STEPS` (None if it never did).

Stores ``docs/cartpole-grids.json``; :data:`BLOCKS` renders the guide's table
(``cartpole-grids.table``, with the sentence saying what was run and the criteria) and
the paragraph reading it (``cartpole-grids.reading``, every comparison computed).

Usage::

    nice -n 5 python benchmarks/cartpole_grids.py [--out runs/cartpole-grids]
    python benchmarks/cartpole_grids.py --read       # the folder of a finished sweep
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import time
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sdql.reproduction.document import wrap

STORE = "docs/cartpole-grids.json"
#: Learning speed: episodes until the mean steps of the last WINDOW episodes reach STEPS.
WINDOW = 100
STEPS = 400
#: A seed succeeds when its greedy success is at least this.
SUCCESS = 0.9

GRIDS = "learning.grid.bins=[2,2,9,13],[3,3,11,11],[2,2,5,7]"


def sweep_argv(out: Path) -> list[str]:
    """``sdql sweep`` arguments of the guide's command, on the compiled twin."""
    return [
        "sweep",
        "cartpole-v1",
        "--grid",
        GRIDS,
        "--grid",
        "learning.k=1,2",
        "--seeds",
        "5",
        "--set",
        "system.compiled=true",
        "--out",
        str(out),
    ]


def learned_at(steps: np.ndarray, window: int = WINDOW, target: float = STEPS) -> int | None:
    """Episodes run when the last ``window`` first averaged ``target`` steps, or None."""
    if len(steps) < window:
        return None
    sums = np.convolve(steps.astype(np.float64), np.ones(window), mode="valid")
    hit = np.flatnonzero(sums >= target * window)
    return int(hit[0]) + window if hit.size else None


def read_run(folder: Path) -> dict[str, Any]:
    summary = json.loads((folder / "summary.json").read_text("utf-8"))
    with (folder / "curves.csv").open(encoding="utf-8", newline="") as f:
        steps = np.array([int(row["steps"]) for row in csv.DictReader(f)])
    best = summary["evaluation"]["best"]
    return {
        "run_seed": summary["seed"],
        "episodes": summary["episodes"],
        "success": best["success_rate"],
        "success_ci95": best["success_ci95"],
        "rollouts": best["episodes"],
        "learned_at": learned_at(steps),
        "last_window_mean_steps": float(steps[-WINDOW:].mean()),
        "wall_time_s": summary["wall_time_s"],
    }


def read(out: Path, command_s: float | None = None) -> dict[str, Any]:
    """The stored result of the sweep folder ``out``."""
    table = json.loads((out / "sweep.json").read_text("utf-8"))
    points: dict[tuple[tuple[int, ...], int], dict[str, Any]] = {}
    for row in table["runs"]:
        if row["status"] != "ok":
            raise ValueError(f"{out}: run {row['run']} is {row['status']}")
        bins, k = tuple(row["learning.grid.bins"]), row["learning.k"]
        point = points.setdefault(
            (bins, k), {"bins": list(bins), "k": k, "cells": math.prod(bins), "runs": []}
        )
        point["runs"].append({"seed": row["seed"], **read_run(out / row["run"])})
    for point in points.values():
        point["runs"].sort(key=lambda r: r["seed"])
    first = out / table["runs"][0]["run"] / "config.toml"
    config = tomllib.loads(first.read_text("utf-8"))
    import gymnasium

    from sdql.experiments import config as cfg

    shipped = cfg.resolve(cfg.load_raw("cartpole-v1"))["learning"]["grid"]["bins"]
    learning = config["learning"]
    return {
        "command": ["sdql", *sweep_argv(Path("runs/cartpole-grids"))],
        "meta": table["meta"],
        "command_s": command_s,  # the whole sweep, unless meta says runs were skipped
        "sdql_version": json.loads((first.parent / "summary.json").read_text("utf-8"))[
            "sdql_version"
        ],
        "compiled": config["system"].get("compiled", False),
        "sample_time": config["sdql"]["sample_times"][0],
        "episodes": learning["episodes"],
        "epsilon": learning["epsilon"],
        "gamma": learning["gamma"],
        "rollouts": config["evaluation"]["episodes"],
        "seeds": table["meta"]["seeds"],
        "shipped_bins": list(shipped),
        "criterion": {
            "window": WINDOW,
            "steps": STEPS,
            "max_steps": gymnasium.spec("CartPole-v1").max_episode_steps,
            "success": SUCCESS,
        },
        "points": list(points.values()),
    }


# ------------------------------------------------------------------ rendering
def _stored(root: Path) -> dict[str, Any]:
    return json.loads((root / STORE).read_text("utf-8"))


def _n(x: float) -> str:
    return f"{x:,.0f}" if float(x).is_integer() else f"{x:,.1f}"


def _succeeded(point: dict[str, Any], success: float) -> int:
    return sum(r["success"] >= success for r in point["runs"])


def _reached(point: dict[str, Any]) -> list[int]:
    return [r["learned_at"] for r in point["runs"] if r["learned_at"] is not None]


def _median(point: dict[str, Any]) -> float | None:
    reached = _reached(point)
    return statistics.median(reached) if reached else None


def _speed(point: dict[str, Any]) -> str:
    median, reached, seeds = _median(point), len(_reached(point)), len(point["runs"])
    if median is None:
        return f"never (0/{seeds} seeds)"
    return _n(median) + ("" if reached == seeds else f" ({reached}/{seeds} seeds)")


def _over(point: dict[str, Any]) -> str:
    """Which seeds a median is over, where some never got there."""
    reached, seeds = len(_reached(point)), len(point["runs"])
    return "" if reached == seeds else f" over the {reached} of {seeds} seeds that got there"


def _slowness(point: dict[str, Any]) -> tuple[int, float]:
    """Sorts slowest last: fewer seeds reaching the average, then a larger median."""
    median = _median(point)
    return (-len(_reached(point)), math.inf if median is None else median)


def table(root: Path) -> str:
    """The sentence of what was run, the criteria, and the table."""
    r = _stored(root)
    c, eps = r["criterion"], r["epsilon"]
    twin = "its compiled twin, " if r["compiled"] else ""
    lines = [
        f"What the grid and k did on CartPole-v1 ({twin}T = {r['sample_time']:g} s, "
        f"{_n(r['episodes'])} episodes, ε from {eps['start']:g} to {eps['end']:g} over "
        f"{_n(eps['episodes'])}, γ = {r['gamma']:g}; on the {r['seeds']} seeds of the sweep "
        f"below). Greedy success is that of {_n(r['rollouts'])} rollouts per seed after "
        f'training, and a seed counts in "seeds ≥ {100 * c["success"]:.0f}%" when its '
        f"greedy success is at least {100 * c['success']:.0f}%. Learning speed is the "
        "median, over the seeds that got there, of the number of episodes run when the "
        f"last {c['window']} "
        f"episodes first averaged {c['steps']} of the {c['max_steps']} steps, read from "
        "each run's `curves.csv`:",
        "",
        "| bins | k | cells | greedy success per seed | "
        f"seeds ≥ {100 * c['success']:.0f}% | episodes until the last {c['window']} "
        f"averaged {c['steps']} steps (median) |",
        "|---|---|---|---|---|---|",
    ]
    for p in sorted(r["points"], key=lambda p: (p["cells"], p["k"])):
        per_seed = ", ".join(f"{100 * run['success']:.1f}" for run in p["runs"]) + "%"
        lines.append(
            f"| {'×'.join(map(str, p['bins']))} | {p['k']} | {_n(p['cells'])} | {per_seed} | "
            f"{_succeeded(p, c['success'])}/{len(p['runs'])} | {_speed(p)} |"
        )
    return wrap(lines[0]) + "\n" + "\n".join(lines[1:])


def _point(r: dict[str, Any], cells: int, k: int) -> dict[str, Any]:
    return next(p for p in r["points"] if p["cells"] == cells and p["k"] == k)


def reading(root: Path) -> str:
    """The paragraph after the table: each comparison computed from the stored JSON, a
    clause left out where its condition does not hold; wrapped, so that its markers
    stand on lines of their own and the paragraph is Markdown, not an HTML line."""
    r = _stored(root)
    success = r["criterion"]["success"]
    cells = sorted({p["cells"] for p in r["points"]})
    finest, coarsest = cells[-1], cells[0]
    shipped = math.prod(r["shipped_bins"])
    sentences = []

    # Which grid learned slowest with k = 1, and where it failed.
    at_k1 = [_point(r, c, 1) for c in cells]
    slowest = max(at_k1, key=_slowness)
    slow1, slow2 = slowest, _point(r, slowest["cells"], 2)
    seeds = len(slow1["runs"])
    failed = seeds - _succeeded(slow1, success)
    if slowest["cells"] == finest:
        head = f"With k = 1 the finest grid ({_n(finest)} cells) learned slowest"
    else:
        head = (
            f"With k = 1 the {_n(slowest['cells'])}-cell grid (not the finest, "
            f"{_n(finest)} cells) learned slowest"
        )
    if failed:
        head += (
            f" and failed (greedy success below {100 * success:.0f}%) on {failed} of {seeds} seeds"
        )
    # What averaging two neighbours did to that grid.
    ok1, ok2 = _succeeded(slow1, success), _succeeded(slow2, success)
    m1, m2 = _median(slow1), _median(slow2)
    gained = ok2 > ok1
    sooner = m2 is not None and (m1 is None or m2 < m1)
    when = ""
    if sooner:
        against = "" if m1 is None else f" against {_n(m1)}{_over(slow1)}"
        when = f" (medians: {_n(m2)} episodes{_over(slow2)}{against})"
    if gained and sooner:
        effect = f"made it succeed on {ok2}/{seeds}, sooner{when}"
    elif gained:
        effect = f"made it succeed on {ok2}/{seeds}"
    elif sooner:
        effect = f"made it reach the average sooner{when}"
    else:
        effect = "did not help it"
    sentences.append(f"{head}; averaging two neighbours (k = 2) {effect}.")

    # k = 2 on the grid that ships.
    s1, s2 = _median(_point(r, shipped, 1)), _median(_point(r, shipped, 2))
    if s1 is not None and s2 is not None:
        where = f"On the {_n(shipped)}-cell grid that ships"
        if s2 < s1:
            sentences.append(
                f"{where}, k = 2 reached the {r['criterion']['steps']}-step average "
                f"after {100 * s2 / s1:.0f}% of the episodes k = 1 needed (medians: "
                f"{_n(s2)} against {_n(s1)})."
            )
        else:
            sentences.append(
                f"{where}, k = 2 did not reach the {r['criterion']['steps']}-step average "
                f"sooner (medians: {_n(s2)} episodes against {_n(s1)})."
            )

    # The coarsest grid.
    coarse1 = _point(r, coarsest, 1)
    if _succeeded(coarse1, success) == len(coarse1["runs"]):
        sentences.append(
            f"The coarsest grid, {_n(coarsest)} cells, already balances on every seed "
            "with k = 1: CartPole-v1 needs little resolution."
        )
    sentences.append("Each k > 1 costs k table reads and updates per step.")
    return wrap(" ".join(sentences))


BLOCKS: dict[str, Callable[[Path], str]] = {
    "cartpole-grids.table": table,
    "cartpole-grids.reading": reading,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/cartpole-grids"))
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument("--read", action="store_true", help="read a finished sweep folder")
    args = parser.parse_args()
    store = args.root / STORE
    if args.read:  # keep the sweep's time as measured when it ran
        command_s = json.loads(store.read_text("utf-8"))["command_s"] if store.is_file() else None
    else:
        from sdql.cli import main as sdql_main

        began = time.perf_counter()
        code = sdql_main([*sweep_argv(args.out), "--workers", "1"])
        if code:
            raise SystemExit(f"sdql sweep failed with status {code}")
        command_s = time.perf_counter() - began
    result = read(args.out, command_s)
    store.write_text(json.dumps(result, indent=1) + "\n", "utf-8")
    print(table(args.root), reading(args.root), sep="\n\n")


if __name__ == "__main__":
    main()
