"""``sdql range``: the ground truth for a choice of sample time.

Fixed-T Q-learning at each candidate T, over seeds, each run evaluated by Monte Carlo:
the success of the best policy that T allows (within the episodes given). A run is
*workable* by the criterion of the workable search (:mod:`sdql.learn.selection.confidence`):
the one-sided Clopper–Pearson lower bound of its evaluated success, at the confidence
``sdql.confidence``, reaches the target. The largest workable T is the largest candidate
whose median lower bound over the seeds reaches the target (at least half the seeds
workable). This is what ``sdql.selection = "workable"`` should find in one run, and what
the value rule of Alg. 3.1 is judged against. Each run here trains from scratch; the
workable search warm-starts each T from a smaller T's policy, so it can confirm a T that
fixed-T learning from scratch does not reach within the same episodes. A table's run
trains all its episodes; a network's (a ``[network]`` config) trains as the search
trains one candidate, until a check is confirmed or its episodes are spent, since a
network's greedy policy at the end of a fixed budget need not be its best.

The runs are one sweep (:mod:`sdql.experiments.sweep`) over ``sdql.sample_times = [T]``
× seeds, so they run on the local pool or on Ray, resume when interrupted, and keep
their run folders under ``OUT/runs``. The study writes ``range.csv`` (a row per T and
seed), ``range.json`` and ``range.png``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sdql import _io, _validate
from sdql._figure import subplots
from sdql.distribute import Progress
from sdql.errors import ConfigError, RunsFailed
from sdql.experiments import config as cfg
from sdql.experiments import runner
from sdql.experiments.sweep import RunSpec, check_folders, plan, run
from sdql.learn.selection import confidence as conf

RANGE_CSV = "range.csv"
RANGE_JSON = "range.json"
RANGE_PNG = "range.png"
DEFAULT_TARGET = 0.95
DEFAULT_CONFIDENCE = 0.95
DEFAULT_SEEDS = 3
_COLUMNS = (
    "sample_time",
    "seed",
    "run_seed",
    "success",
    "success_ci95_low",
    "success_ci95_high",
    "mean_return",
    "decisions_per_episode",
    "rollouts",
)


@dataclass
class RangeStudy:
    """Success by candidate T and seed, and the largest workable T.

    ``success[i][j]`` is the greedy success of seed ``j`` at ``sample_times[i]``; the
    other per-run figures are in ``rows`` (one per T and seed, :data:`_COLUMNS`).
    """

    config: str
    sample_times: list[float]
    seeds: int
    target: float
    episodes: int
    rows: list[dict[str, Any]] = field(default_factory=list)
    confidence: float = DEFAULT_CONFIDENCE

    @property
    def success(self) -> list[list[float]]:
        return [
            [r["success"] for r in self.rows if r["sample_time"] == t] for t in self.sample_times
        ]

    @property
    def median_success(self) -> list[float]:
        return [float(np.median(s)) for s in self.success]

    @property
    def lower_bounds(self) -> list[list[float]]:
        """Per T and seed: the one-sided lower bound of the success at the confidence."""
        level = 1.0 - self.confidence
        return [
            [
                conf.lower_bound(round(r["success"] * r["rollouts"]), r["rollouts"], level)
                for r in self.rows
                if r["sample_time"] == t
            ]
            for t in self.sample_times
        ]

    @property
    def workable(self) -> list[bool]:
        """Per T: whether the median lower bound over the seeds reaches the target."""
        return [float(np.median(b)) >= self.target for b in self.lower_bounds]

    @property
    def largest_workable(self) -> float | None:
        """The largest workable candidate (see :attr:`workable`)."""
        workable = [t for t, w in zip(self.sample_times, self.workable, strict=True) if w]
        return max(workable) if workable else None

    def to_dict(self) -> dict[str, Any]:
        return {
            "config": self.config,
            "sample_times": self.sample_times,
            "success": self.success,
            "median_success": self.median_success,
            "largest_workable": self.largest_workable,
            "workable": self.workable,
            "lower_bounds": self.lower_bounds,
            "target": self.target,
            "confidence": self.confidence,
            "seeds": self.seeds,
            "episodes": self.episodes,
            "runs": self.rows,
        }

    def table(self) -> str:
        """An aligned text table: T, median success, success per seed."""
        lines = [f"{'T [s]':>8}  {'median':>7}  per seed"]
        for t, median, per_seed in zip(
            self.sample_times, self.median_success, self.success, strict=True
        ):
            mark = " <- largest workable" if t == self.largest_workable else ""
            seeds = " ".join(f"{100 * s:5.1f}" for s in per_seed)
            lines.append(f"{t:>8g}  {100 * median:6.1f}%  {seeds}{mark}")
        return "\n".join(lines)

    def plot(self, ax: Any = None, step: float | None = None) -> Any:
        """Success with its Wilson interval against T: a line per seed, the median, the
        target. With ``step`` (one environment step in s) T is labelled in whole steps."""
        fig = None
        if ax is None:
            fig, ax = subplots(figsize=(6.4, 4.0))
        times = np.asarray(self.sample_times)
        for seed in range(self.seeds):
            rows = [
                next(r for r in self.rows if r["sample_time"] == t and r["seed"] == seed)
                for t in self.sample_times
            ]
            rate = np.array([r["success"] for r in rows])
            low = rate - np.array([r["success_ci95_low"] for r in rows])
            high = np.array([r["success_ci95_high"] for r in rows]) - rate
            ax.errorbar(
                times, rate, yerr=[low, high], lw=0.8, alpha=0.6, capsize=2, label=f"seed {seed}"
            )
        ax.plot(times, self.median_success, "k-o", lw=2, label="median")
        ax.axhline(self.target, color="tab:red", ls="--", lw=1, label=f"target {self.target:g}")
        if self.largest_workable is not None:
            ax.axvline(self.largest_workable, color="tab:green", ls=":", lw=1.5)
        if times.max() / times.min() > 10:
            ax.set_xscale("log")
        hold = hold_label(step)
        if len(times) <= 12:  # label the candidates themselves, in their unit
            ax.set_xticks(times)
            ax.set_xticklabels([hold(t) for t in times], fontsize=8)
            ax.minorticks_off()
        ax.set_xlabel("sample time T [s]" if step is None else "hold T [environment steps]")
        ax.set_ylabel("greedy success")
        ax.set_ylim(-0.02, 1.02)
        workable = "none"
        if self.largest_workable is not None:
            steps = step is not None and hold(self.largest_workable) != "1"
            unit = " s" if step is None else " steps" if steps else " step"
            workable = hold(self.largest_workable) + unit
        ax.set_title(f"{self.config}: fixed-T Q-learning, largest workable T = {workable}")
        ax.legend(fontsize=7, loc="lower left")
        return fig if fig is not None else ax.figure


def hold_label(step: float | None) -> Any:
    """How a T reads without its unit: in s (``step`` None), else in whole environment
    steps of ``step`` s each (a Gymnasium env's holds)."""
    if step is None:
        return lambda t: f"{t:g}"
    return lambda t: f"{round(t / step):d}"


def parse_sample_times(text: str) -> list[float]:
    """``0.02,0.04,...`` as a list of distinct sample times in s (> 0)."""
    parts = [p.strip() for p in text.split(",")]
    if not text.strip() or any(not p for p in parts):
        raise ConfigError(f"--sample-times takes a list like 0.02,0.05,0.1, got {text!r}")
    times = []
    for p in parts:
        try:
            value = float(p)
        except ValueError:
            raise ConfigError(f"--sample-times entries must be numbers in s, got {p!r}") from None
        times.append(_validate.positive("--sample-times", value))
    if len(set(times)) != len(times):
        raise ConfigError(f"--sample-times must not repeat a value, got {text}")
    return sorted(times)


def _fixed_t_rule(config: dict[str, Any]) -> str:
    """How a range run trains its one T. A table trains every episode and is judged at
    the end, where its greedy policy has settled. A network's greedy policy swings from
    one check to the next (docs/network-holds.md), so it trains as the workable search
    trains each of its candidates, from scratch: until a screening check is confirmed,
    keeping that network, or its episodes are spent."""
    return "workable" if "network" in config else "value"


def plan_range(
    source: str,
    sample_times: Sequence[float] | None,
    seeds: int,
    episodes: int | None,
    overrides: list[str],
    out: Path,
) -> tuple[list[RunSpec], list[float]]:
    """The fixed-T runs of a range study, and its candidates (the config's by default)."""
    base_overrides = list(overrides)
    if episodes is not None:
        _validate.positive_int("--episodes", episodes)
        base_overrides.append(f"learning.episodes={episodes}")
    # One candidate per run is fixed-T Q-learning whatever the config's rule (and
    # whatever its candidates: "auto" too, which each run's own T replaces).
    if sample_times is not None:
        base_overrides.append(f"sdql.sample_times=[{float(min(sample_times))!r}]")
    base_overrides.append(f"sdql.selection={_fixed_t_rule(cfg.load(source, base_overrides))}")
    base = cfg.load(source, base_overrides)
    if sample_times is None and base["sdql"]["sample_times"] == cfg.AUTO:
        raise ConfigError('--sample-times is required: the config\'s sample times are "auto"')
    times = sorted(base["sdql"]["sample_times"]) if sample_times is None else list(sample_times)
    grid = [("sdql.sample_times", [[t] for t in times])]
    specs = plan(source, grid, seeds, base_overrides, out, "runs/", figures=False)
    return specs, times


def range_study(
    source: str,
    sample_times: Sequence[float] | None = None,
    seeds: int = DEFAULT_SEEDS,
    episodes: int | None = None,
    target: float = DEFAULT_TARGET,
    overrides: list[str] | None = None,
    out: Path = Path("runs/range"),
    confidence: float | None = None,
    address: str | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
) -> RangeStudy:
    """Run (or finish) a range study into ``out`` and write its table and figure."""
    from sdql.distribute import make_backend

    _validate.in_range("--target", target, 0.0, 1.0, low_open=True, high_open=True)
    if confidence is not None:
        _validate.in_range("--confidence", confidence, 0.0, 1.0, low_open=True, high_open=True)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder path")
    specs, times = plan_range(source, sample_times, seeds, episodes, list(overrides or []), out)
    check_folders(specs)
    with make_backend(address, workers) as backend:
        rows = run(specs, out, backend, progress, {"study": "range", "target": target})
    failed = [row for row in rows if row["status"] != "ok"]
    if failed:
        first = f"{failed[0]['run']}: {failed[0]['error']}"
        raise RunsFailed(len(failed), len(rows), first, str(out / "sweep.csv"))
    study = RangeStudy(
        specs[0].config["name"],
        times,
        seeds,
        target,
        specs[0].config["learning"]["episodes"],
        confidence=specs[0].config["sdql"]["confidence"] if confidence is None else confidence,
    )
    study.rows.extend(row_of(spec) for spec in specs)
    write(study, out)
    return study


def row_of(spec: RunSpec) -> dict[str, Any]:
    """The range table's row of one finished fixed-T run."""
    summary = runner.finished_summary(spec.config, spec.folder)
    if summary is None:
        raise ConfigError(f"{spec.folder} holds no finished run")
    best = summary["evaluation"]["best"]
    return {
        "sample_time": spec.config["sdql"]["sample_times"][0],
        "seed": spec.labels["seed"],
        "run_seed": spec.config["run"]["seed"],
        "success": best["success_rate"],
        "success_ci95_low": best["success_ci95"][0],
        "success_ci95_high": best["success_ci95"][1],
        "mean_return": best.get("mean_return", math.nan),
        "decisions_per_episode": best["mean_steps"],
        "rollouts": best["episodes"],
    }


def write(study: RangeStudy, out: Path) -> None:
    """``range.csv``, ``range.json`` and ``range.png`` into ``out``, atomically."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, _COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in study.rows:
        writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
    _io.atomic_write_text(out / RANGE_CSV, buffer.getvalue())
    _io.atomic_write_json(out / RANGE_JSON, study.to_dict())
    fig = study.plot()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=110, bbox_inches="tight")
    _io.atomic_write_bytes(out / RANGE_PNG, png.getvalue())
