"""What a section of the reproduction is, and the helpers most sections share.

A :class:`Section` plans the runs behind its experiments (as sweep specs), collects
their figures into ``results.json`` and renders its part of the report: tables beside
the dissertation's and the claims it checks. ``sdql reproduce`` plans every requested
section's runs into one sweep, then collects; the report renders the sections in the
order of :mod:`sdql.reproduction.contents`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sdql.distribute import Backend
from sdql.experiments import config as cfg
from sdql.experiments.sweep import Grid, RunSpec, plan
from sdql.reproduction.document import Report


@dataclass(frozen=True)
class Planning:
    """What a section plans for: the requested experiments among its own, and the run."""

    experiments: list[str]
    seeds: int
    quick: bool
    out: Path


@dataclass(frozen=True)
class Collecting:
    """What a section collects with: the runs it planned, and the run's settings."""

    specs: list[RunSpec]
    experiments: list[str]
    seeds: int
    quick: bool
    out: Path
    backend: Backend | None


@dataclass(frozen=True)
class Section:
    """One part of the reproduction: its experiments, runs, figures and report text.

    ``collect`` returns the entries it adds to ``results.json``, by key; ``render``
    reads them back from the whole results (a section renders nothing when its keys
    are missing, e.g. when its experiments were not requested).
    """

    title: str
    experiments: tuple[str, ...]
    plan: Callable[[Planning], list[RunSpec]]
    collect: Callable[[Collecting], dict[str, Any]]
    render: Callable[[Report, dict[str, Any]], None]
    optional: bool = False  # run only when asked for (not by a plain ``sdql reproduce``)


def quick_overrides(name: str, quick: bool) -> list[str]:
    """A tenth of a config's episodes (at least 300) under ``--quick``."""
    if not quick:
        return []
    episodes = cfg.load(name)["learning"]["episodes"]
    return [f"learning.episodes={max(300, episodes // 10)}"]


def seed_grid(seeds: int) -> tuple[str, list[Any]]:
    """Seeds 0 … seeds − 1 as a grid over ``run.seed``, as in every earlier report."""
    return ("run.seed", list(range(seeds)))


def plan_runs(
    planning: Planning,
    name: str,
    grid: Grid | None = None,
    prefix: str | None = None,
    extra: dict[str, Any] | None = None,
    overrides: list[str] | None = None,
) -> list[RunSpec]:
    """Experiment ``name`` over ``grid`` × seeds, under ``runs/NAME/`` (or ``prefix``),
    with ``overrides`` applied after the ``--quick`` ones."""
    return plan(
        name,
        [*(grid or []), seed_grid(planning.seeds)],
        None,
        [*quick_overrides(name, planning.quick), *(overrides or [])],
        planning.out,
        f"runs/{name}/" if prefix is None else prefix,
        figures=False,
        extra={"experiment": name, **(extra or {})},
    )


def plan_seeds(planning: Planning) -> list[RunSpec]:
    """One run per seed of each requested experiment, under ``runs/NAME/``."""
    return [spec for name in planning.experiments for spec in plan_runs(planning, name)]


def summary_of(spec: RunSpec) -> dict[str, Any]:
    summary: dict[str, Any] = json.loads((spec.folder / "summary.json").read_text())
    return summary


def collect_seeds(collecting: Collecting) -> dict[str, Any]:
    """Per experiment, one row per seed: best T, V_T, success, dynamics, episodes."""
    results: dict[str, Any] = {}
    for spec in collecting.specs:
        s = summary_of(spec)
        entry = results.setdefault(spec.extra["experiment"], {})
        entry.setdefault("seeds", []).append(
            {
                "seed": spec.labels["run.seed"],
                "best_T": s["best_sample_time"],
                "V_T": s["sample_time_values"],
                "success": s["evaluation"]["best"]["success_rate"],
                "success_by_T": {
                    t: ev["success_rate"]
                    for t, ev in s["evaluation"].get("by_sample_time", {}).items()
                },
                "dynamics": s.get("dynamics"),
                "episodes": s["episodes"],
                "wall_time_s": s["wall_time_s"],
                # Relative to the output folder, so results.json does not name this machine.
                "folder": spec.name,
            }
        )
    return results


def nothing_to_plan(_: Planning) -> list[RunSpec]:
    return []
