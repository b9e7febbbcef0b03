"""LunarLander-v3 on a Q table: how little of it one run visits (the guide's "When a table
is too small").

Trains the guide's config (:data:`CONFIG`, 2,000 episodes, ε linear from 0.2 to 0 over
1,800) with ``sdql train CONFIG --episodes 500 --no-eval``: ``--episodes`` overrides
``learning.episodes`` only, which under the value rule sets nothing but where training
stops (the ε schedule has its own span of 1,800 episodes, and a run's result does not
depend on where it stops), so these 500 episodes are the first 500 of the 2,000-episode
run, and the run folder's checkpoint is that run's checkpoint at episode 500. Then
``sdql evaluate RUN --episodes 40 --json`` (40 greedy rollouts). ``--compare-full`` also
trains all 2,000 episodes and checks that their first 500 rows of ``curves.csv`` are the
run's. Reads:

- the cells of the Q table ever updated: cells (grid points) with any action's entry
  different from its initial 0 in ``checkpoint.npz`` (sdql keeps no visit count; an
  update that left an entry at exactly 0.0 would go uncounted);
- the training outcomes of the 500 episodes from ``curves.csv`` (``goal`` = landed,
  ``boundary`` = crashed or left the screen, ``timeout`` = the 1,000-frame limit);
- decisions and the training loop's wall time from ``summary.json``, and each
  command's wall time.

Stores ``docs/lunar-table.json``; :data:`BLOCKS` renders the guide's table from it.

Usage (``pip install "gymnasium[box2d]"`` first: a benchmark-only install)::

    nice -n 5 python benchmarks/lunar_table.py [--out runs/lunar-table] [--compare-full]
    python benchmarks/lunar_table.py --out runs/lunar-table --read   # a finished folder
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import os
import platform
import time
import tomllib
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sdql.reproduction.document import wrap

STORE = "docs/lunar-table.json"
EPISODES = 500
ROLLOUTS = 40

#: The guide's config, verbatim (docs/your-own-system.md, "When a table is too small").
CONFIG = """\
[system]
kind = "gymnasium"
id = "LunarLander-v3"
inner_dt = 0.02   # no dt attribute: one frame is 1/50 s

[learning]
episodes = 2000
gamma = 0.99
epsilon = { schedule = "linear", start = 0.2, end = 0.0, episodes = 1800 }
grid = { low = [-1.11, -0.2986, -1.815, -1.817, -2.338, -2.584, 0, 0], high = [1.13, 1.909, 1.807, 0.6365, 2.029, 2.539, 1, 1], bins = [5, 5, 5, 5, 5, 5, 2, 2] }

[sdql]
sample_times = [0.02]
"""


def _sdql(argv: list[str]) -> tuple[str, float]:
    """Run ``sdql ARGV`` in this process: its stdout and its wall time in seconds."""
    from sdql.cli import main as sdql_main

    out = io.StringIO()
    began = time.perf_counter()
    with contextlib.redirect_stdout(out):
        code = sdql_main(argv)
    seconds = time.perf_counter() - began
    if code:
        raise SystemExit(f"sdql {' '.join(argv)} failed with status {code}")
    return out.getvalue(), seconds


def run(out: Path) -> dict[str, float]:
    """Train and evaluate into ``out``; each command's wall time, and the machine's load."""
    load = os.getloadavg()[0]
    config = out.with_suffix(".toml")
    config.parent.mkdir(parents=True, exist_ok=True)
    config.write_text(CONFIG, "utf-8")
    _, train_s = _sdql(
        ["train", str(config), "--episodes", str(EPISODES), "--no-eval", "--out", str(out)]
    )
    printed, evaluate_s = _sdql(["evaluate", str(out), "--episodes", str(ROLLOUTS), "--json"])
    (out / "evaluation.json").write_text(printed, "utf-8")
    return {
        "train_command_s": train_s,
        "evaluate_command_s": evaluate_s,
        "load_average_1min": {"before": load, "after": os.getloadavg()[0]},
    }


def compare_full(out: Path) -> dict[str, Any]:
    """Train the whole 2,000-episode config into ``OUT-2000`` and compare its first 500
    episodes with the run's, row for row of ``curves.csv`` (episode, T, average reward,
    steps, outcome): equal rows say the 500-episode run is that run stopped at its
    500-episode checkpoint."""
    full = out.with_name(out.name + "-2000")
    _, seconds = _sdql(["train", str(out.with_suffix(".toml")), "--no-eval", "--out", str(full)])
    lines = (out / "curves.csv").read_text("utf-8").splitlines()
    whole = (full / "curves.csv").read_text("utf-8").splitlines()
    return {
        "episodes": len(whole) - 1,
        "train_command_s": seconds,
        "first_episodes_equal": whole[: len(lines)] == lines,
    }


def read(out: Path, commands: dict[str, float] | None = None) -> dict[str, Any]:
    """The stored result of the run folder ``out``."""
    summary = json.loads((out / "summary.json").read_text("utf-8"))
    evaluation = json.loads((out / "evaluation.json").read_text("utf-8"))
    with np.load(out / "checkpoint.npz") as arrays:
        q = arrays["q_table"]  # (slices, cells, actions), all 0 at the start
    updated = int(np.any(q != 0.0, axis=(0, 2)).sum())
    with (out / "curves.csv").open(encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    outcomes = Counter(row["outcome"] for row in rows)
    if len(rows) != summary["episodes"]:
        raise ValueError(f"{out}: curves.csv has {len(rows)} rows, {summary['episodes']} episodes")
    return {
        "config": CONFIG,
        "seed": summary["seed"],
        "sample_time": summary["best_sample_time"],
        "episodes": summary["episodes"],
        "decisions": summary["decisions"],
        "env_steps": summary.get("env_steps"),
        "wall_time_s": summary["wall_time_s"],
        **(commands or {}),
        "sdql_version": summary["sdql_version"],
        "cells": int(q.shape[1]),
        "cells_updated": updated,
        "cells_counted_by": "entries of checkpoint.npz's q_table different from their initial 0",
        "training_outcomes": {
            name: outcomes.get(name, 0) for name in ("goal", "boundary", "timeout")
        },
        "evaluation": evaluation,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
    }


def _n(x: int) -> str:
    return f"{x:,}"


def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def _load(r: dict[str, Any]) -> str:
    load = r.get("load_average_1min")
    if not load:
        return ""
    return f", shared with other work: load average {load['before']:.1f} as it began"


def table(root: Path) -> str:
    """The guide's table of the run, with its sentence of what was run (the block opens at
    the end of the paragraph's line before that sentence; docs.py puts the rendered
    text on lines of its own)."""
    r = json.loads((root / STORE).read_text("utf-8"))
    outcomes = r["training_outcomes"]
    e = r["evaluation"]
    low, high = e["success_ci95"]
    landed = e["outcomes"].get("goal", 0)
    rollouts = e["episodes"]
    plural = "" if landed == 1 else "s"
    others = [
        f"{_n(count)} {what}"
        for count, what in (
            (outcomes["boundary"], "crashed or left the screen"),
            (outcomes["timeout"], "timed out"),
        )
        if count
    ]
    learning = tomllib.loads(r["config"])["learning"]
    sentence = wrap(
        f"One run (seed {r['seed']}, T = {r['sample_time']:g} s, one frame per decision, "
        f"γ = {learning['gamma']:g}, ε from {learning['epsilon']['start']:g} down, success by "
        '`"auto"`: a terminal reward of at least 100, coming to rest) measured after '
        f"{_n(r['episodes'])} episodes ({_n(r['decisions'])} decisions, "
        f"{r['wall_time_s']:.0f} s of training on this machine's {r['machine']['cpus']} "
        f"cores{_load(r)}):"
    )
    return (
        f"{sentence}\n"
        "\n"
        f"| after {_n(r['episodes'])} episodes | measured |\n"
        "| --- | --- |\n"
        f"| cells of the Q table ever updated | {_n(r['cells_updated'])} of {_n(r['cells'])} "
        f"({_pct(r['cells_updated'] / r['cells'])}) |\n"
        f"| training episodes that landed | {_n(outcomes['goal'])} of {_n(r['episodes'])}"
        + (f" ({', '.join(others)})" if others else "")
        + " |\n"
        f"| greedy success | {_pct(e['success_rate'])} ({landed} of {rollouts} rollout{plural} "
        f"landed; 95% CI {100 * low:.1f}–{100 * high:.1f}%) |"
    )


BLOCKS: dict[str, Callable[[Path], str]] = {"lunar-table.table": table}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/lunar-table"))
    parser.add_argument("--read", action="store_true", help="read a finished run folder")
    parser.add_argument(
        "--compare-full", action="store_true", help="also train all 2,000 episodes and compare"
    )
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1])
    args = parser.parse_args()
    commands = None if args.read else run(args.out)
    if args.read and (args.root / STORE).is_file():  # keep the command times measured
        stored = json.loads((args.root / STORE).read_text("utf-8"))
        keep = ("train_command_s", "evaluate_command_s", "load_average_1min")
        commands = {k: stored[k] for k in keep if k in stored}
    result = read(args.out, commands)
    if args.compare_full:
        result["full_run"] = compare_full(args.out)
    elif args.read and (args.root / STORE).is_file():
        stored = json.loads((args.root / STORE).read_text("utf-8"))
        if "full_run" in stored:
            result["full_run"] = stored["full_run"]
    (args.root / STORE).write_text(json.dumps(result, indent=1) + "\n", "utf-8")
    print(table(args.root), end="")


if __name__ == "__main__":
    main()
