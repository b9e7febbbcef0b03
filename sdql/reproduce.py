"""``sdql reproduce``: re-run the dissertation's experiments over seeds and collect
every figure its tables report, for :mod:`sdql.report` to set beside the paper's.

Every number here comes from a run folder written by this command; the dissertation's
values are read only by the report, from the copy shipped in ``sdql/data``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sdql.distribute import Backend, make_backend
from sdql.errors import ConfigError, RunsFailed
from sdql.experiments import config as cfg
from sdql.experiments.sweep import Grid, RunSpec, check_folders, plan, run

#: Experiments by chapter, in report order.
CHAPTER_3 = [
    "pendulum-constant",
    "pendulum-quadratic",
    "robot-sdql",
    "robot-qlearning-0.05",
    "reward-shaping-study",
]
CHAPTER_2 = ["planar-robot-coarse", "planar-robot-fine"]
CHAPTER_4 = [
    "robot-fodl-tau0.2",
    "robot-fodl-tau1",
    "robot-sodl-6-0.8",
    "robot-sodl-10-1.2",
    "robot-multistate",
    "fodl-sample-times",
    "sodl-sample-times",
]
SCENARIOS = [f"{k}-sim{i}" for k in ("homogeneous", "heterogeneous") for i in range(1, 5)]
#: Beyond the dissertation: the value rule and the workable rule against the ground truth.
WORKABLE_RANGE = "workable-range"
WORKABLE_SYSTEMS = {
    "pendulum-constant": [0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2, 0.3],
    "robot-sdql": [0.05, 0.1, 0.2, 0.3, 0.5, 0.8, 1.2, 2.0],
}
EXPERIMENTS = CHAPTER_2 + CHAPTER_3 + CHAPTER_4 + SCENARIOS + [WORKABLE_RANGE]

SHAPINGS = ["none", "linear", "square", "cube", "exp"]
FODL_TABLES = {
    "table_4_7": [round(0.01 * i, 3) for i in range(1, 11)],
    "table_4_8": [round(0.1 + 0.05 * i, 3) for i in range(19)],
    "table_4_9": [round(1.0 + 0.1 * i, 3) for i in range(11)],
    "table_4_10": [round(0.001 * i, 3) for i in range(1, 11)],
}
SODL_TABLES = {
    "table_4_11": [round(0.01 * i, 3) for i in range(1, 11)],
    "table_4_12": [round(0.1 * i, 3) for i in range(1, 11)],
}


def _episodes(name: str, quick: bool) -> list[str]:
    if not quick:
        return []
    episodes = cfg.load(name)["learning"]["episodes"]
    return [f"learning.episodes={max(300, episodes // 10)}"]


def plan_jobs(experiments: list[str], seeds: int, quick: bool, out: Path) -> list[RunSpec]:
    """The training runs behind the named experiments, as sweeps over their seeds.

    The seeds are 0 … seeds − 1 (a grid over ``run.seed``), as in every earlier report.
    """
    specs: list[RunSpec] = []
    seed_grid: tuple[str, list[Any]] = ("run.seed", list(range(seeds)))
    for name in experiments:
        if name in SCENARIOS:
            continue
        if name == WORKABLE_RANGE:
            specs += _workable_jobs(seeds, quick, out)
            continue
        overrides = _episodes(name, quick)
        extra = {"experiment": name}
        if name == "reward-shaping-study":
            grid: Grid = [("sdql.shaping", list(SHAPINGS)), seed_grid]
            specs += plan(
                name, grid, None, overrides, out, f"runs/{name}/", figures=False, extra=extra
            )
        elif name in ("fodl-sample-times", "sodl-sample-times"):
            # The range studies: one sweep per table over its sample times.
            tables = FODL_TABLES if name.startswith("fodl") else SODL_TABLES
            holds = ["exact", "rounded"] if name.startswith("fodl") else ["exact"]
            for hold in holds:
                for table, times in tables.items():
                    if hold == "rounded" and table != "table_4_10":
                        continue
                    chosen = times[:: max(1, len(times) // 3)] if quick else times
                    grid = [
                        ("learning.hold", [hold]),
                        ("sdql.sample_times", [[t] for t in chosen]),
                        seed_grid,
                    ]
                    prefix = f"runs/{name}/{hold}-{table}/"
                    specs += plan(
                        name,
                        grid,
                        None,
                        overrides,
                        out,
                        prefix,
                        figures=False,
                        extra={**extra, "table": table},
                    )
        else:
            specs += plan(
                name, [seed_grid], None, overrides, out, f"runs/{name}/", figures=False, extra=extra
            )
    return specs


def _workable_jobs(seeds: int, quick: bool, out: Path) -> list[RunSpec]:
    """The range study and both rules for each system of the workable-range section."""
    from sdql.experiments.workable_study import plan_study

    specs: list[RunSpec] = []
    for system, times in WORKABLE_SYSTEMS.items():
        folder = out / "runs" / WORKABLE_RANGE / system
        range_specs, rule_specs = plan_study(system, times, seeds, folder, _episodes(system, quick))
        for part, part_specs in (("range", range_specs), ("rules", rule_specs)):
            extra = {"experiment": WORKABLE_RANGE, "system": system, "part": part}
            specs += [dataclasses.replace(s, extra={**s.extra, **extra}) for s in part_specs]
    return specs


def _summary(folder: Path) -> dict[str, Any]:
    return json.loads((folder / "summary.json").read_text())


def collect(
    jobs: list[RunSpec],
    experiments: list[str],
    seeds: int,
    quick: bool,
    out: Path,
    backend: Backend | None = None,
) -> dict[str, Any]:
    """Gather the figures of every run into one JSON-ready structure."""
    results: dict[str, Any] = {}
    workable_jobs = [job for job in jobs if job.extra["experiment"] == WORKABLE_RANGE]
    if workable_jobs:
        from sdql.experiments.workable_study import collect as collect_workable

        results[WORKABLE_RANGE] = {
            system: collect_workable(
                [
                    j
                    for j in workable_jobs
                    if j.extra["system"] == system and j.extra["part"] == "range"
                ],
                [
                    j
                    for j in workable_jobs
                    if j.extra["system"] == system and j.extra["part"] == "rules"
                ],
            )
            for system in WORKABLE_SYSTEMS
        }
    for job in jobs:
        if job.extra["experiment"] == WORKABLE_RANGE:
            continue
        s = _summary(job.folder)
        name = job.extra["experiment"]
        seed = job.labels["run.seed"]
        entry = results.setdefault(name, {})
        if name == "reward-shaping-study":
            row = entry.setdefault(job.labels["sdql.shaping"], {"best_T": [], "success_by_T": {}})
            row["best_T"].append(s["best_sample_time"])
            for t, ev in s["evaluation"]["by_sample_time"].items():
                row["success_by_T"].setdefault(t, []).append(ev["success_rate"])
        elif name in ("fodl-sample-times", "sodl-sample-times"):
            dyn = s["dynamics"]["heading"]
            value = dyn["tau_hat"] if "tau_hat" in dyn else [dyn["omega_n_hat"], dyn["zeta_hat"]]
            table = entry.setdefault(f"{job.labels['learning.hold']}/{job.extra['table']}", {})
            table.setdefault(f"{job.labels['sdql.sample_times'][0]:g}", []).append(value)
        else:
            entry.setdefault("seeds", []).append(
                {
                    "seed": seed,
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
                    "folder": job.name,
                }
            )
    scenarios = [e for e in experiments if e in SCENARIOS]
    if scenarios:
        results["chapter_5"] = multiagent(scenarios, seeds, quick, out, backend)
    return results


def multiagent(
    scenarios: list[str], seeds: int, quick: bool, out: Path, backend: Backend | None = None
) -> dict[str, Any]:
    """Train each agent type's profiles once (per seed) and allocate every scenario."""
    import dataclasses

    from sdql.multiagent import scenario as scen
    from sdql.multiagent.profiles import train_profiles
    from sdql.multiagent.supervisor import allocate

    episodes = 1000 if quick else None
    result: dict[str, Any] = {}
    for seed in range(seeds):
        trained: dict[str, Any] = {}
        for kind in ("homogeneous", "heterogeneous"):
            if any(s.startswith(kind) for s in scenarios):
                trained[kind] = train_profiles(
                    scen.load(f"{kind}-sim1"),
                    out / "profiles" / f"{kind}-seed{seed}",
                    episodes=episodes,
                    seed=seed,
                    backend=backend,
                )
        for name in scenarios:
            scenario = scen.load(name)
            profiles = {
                a.name: dataclasses.replace(trained[name.split("-")[0]][a.name], initial=a.initial)
                for a in scenario.agents
            }
            row = result.setdefault(name, {})
            for objective in ("makespan", "sum"):
                allocation = allocate(scenario, profiles, objective=objective)
                row.setdefault(objective, []).append(allocation.to_dict())
                if seed == 0 and objective == "makespan":
                    row["_figures"] = allocation  # drawn by the report, not serialised
    return result


def reproduce(
    experiments: list[str] | None,
    seeds: int,
    quick: bool,
    out: Path,
    address: str | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Run, collect and write ``results.json``; return the results.

    The runs go through :func:`sdql.experiments.sweep.run` on the backend of
    ``address`` and ``workers`` (a local pool by default), so a reproduction resumes
    like any sweep and its folder holds ``sweep.csv`` with one row per run.
    """
    from sdql import _io

    names = experiments or EXPERIMENTS
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        raise ConfigError(
            f"unknown experiment {unknown[0]!r}; choose from {', '.join(EXPERIMENTS)}"
        )
    if seeds < 1:
        raise ConfigError(f"--seeds must be an integer >= 1, got {seeds}")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder path")
    began = time.perf_counter()
    jobs = plan_jobs(names, seeds, quick, out)
    check_folders(jobs)
    with make_backend(address, workers) as backend:
        rows = run(jobs, out, backend, progress, {"experiments": names, "quick": quick})
        failed = [row for row in rows if row["status"] != "ok"]
        if failed:
            first = f"{failed[0]['run']}: {failed[0]['error']}"
            raise RunsFailed(len(failed), len(rows), first, str(out / "sweep.csv"))
        results = collect(jobs, names, seeds, quick, out, backend)
    results["meta"] = {
        "experiments": names,
        "seeds": seeds,
        "quick": quick,
        "runs": len(jobs),
        "wall_time_s": time.perf_counter() - began,
    }
    serialisable = {k: v for k, v in results.items() if k != "chapter_5"}
    if "chapter_5" in results:
        serialisable["chapter_5"] = {
            n: {k: v for k, v in row.items() if not k.startswith("_")}
            for n, row in results["chapter_5"].items()
        }
    _io.atomic_write_json(out / "results.json", serialisable)
    return results
