"""Beyond the dissertation: new queries from learned dynamics (its Recommendation 5).

The one-system version of ``benchmarks/reuse.py`` (whose comparison, with real episodes
and a second robot, is ``docs/reuse.md``): runs of the rotating robot that learned τ_ψ
with FODL for the goal (0, 0) serve new goals and obstacles with no real episode, by
value iteration on the Q grid over the plant with the learned τ̂
(:func:`sdql.experiments.adapt.adapt`), against the same planner on the true plant and
the run's own Q as a warm start.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sdql.experiments.sweep import RunSpec
from sdql.plots.queries import path_record, query_paths
from sdql.reproduction.document import Report
from sdql.reproduction.section import Collecting, Planning, Section, plan_runs, summary_of

NEW_QUERIES = "new-queries"
SYSTEM = "robot-fodl-tau1"
#: The zero-shot target of issue 38.
TARGET = 0.90
#: (name, overrides) of each new query; the runs trained for the goal (0, 0).
QUERIES: list[tuple[str, list[str]]] = [
    ("goal (5, 5)", ["task.goal=[5.0, 5.0]"]),
    ("goal (-8, -8)", ["task.goal=[-8.0, -8.0]"]),
    ("goal (6, 0), 1 disc between", ["task.goal=[6.0, 0.0]", "task.obstacles=[[2.0, 0.0, 2.0]]"]),
    (
        "goal (6, 0), 3 discs",
        [
            "task.goal=[6.0, 0.0]",
            "task.obstacles=[[2.0, 0.0, 2.0], [-4.0, 4.0, 1.5], [3.0, -5.0, 1.5]]",
        ],
    ),
]
#: (label, adapt's method, its model).
METHODS = [
    ("plan, learned model", "plan", "learned"),
    ("plan, true model", "plan", "true"),
    ("warm (the run's Q)", "warm", "learned"),
]
PATHS = 12  # greedy paths drawn per query (seed 0)


def plan_queries(planning: Planning) -> list[RunSpec]:
    """The source runs: the rotating robot with FODL, one per seed."""
    if NEW_QUERIES not in planning.experiments:
        return []
    return plan_runs(planning, SYSTEM, prefix=f"runs/{NEW_QUERIES}/",
                     extra={"experiment": NEW_QUERIES})  # fmt: skip


def collect_queries(collecting: Collecting) -> dict[str, Any]:
    if not collecting.specs:
        return {}
    from sdql.experiments import adapt

    rollouts = 100 if collecting.quick else 500
    sources: list[dict[str, Any]] = []
    queries: dict[str, dict[str, list[float]]] = {name: {} for name, _ in QUERIES}
    paths: dict[str, Any] = {}
    for spec in sorted(collecting.specs, key=lambda s: s.labels["run.seed"]):
        seed = spec.labels["run.seed"]
        s = summary_of(spec)
        sources.append({
            "seed": seed,
            "sample_time": s["best_sample_time"],
            "tau_hat": s["dynamics"]["heading"]["refined"]["tau"],
            "success": s["evaluation"]["best"]["success_rate"],
            "episodes": s["episodes"],
        })  # fmt: skip
        for name, overrides in QUERIES:
            for label, method, model in METHODS:
                learner, config, report = adapt.adapt(
                    spec.folder, overrides, method, model, seed=seed, evaluation_episodes=rollouts
                )
                queries[name].setdefault(label, []).append(report["zero_shot"]["success_rate"])
                if seed == sources[0]["seed"] and label == METHODS[0][0]:
                    paths[name] = path_record(learner, config["task"], PATHS)
    return {
        NEW_QUERIES: {
            "system": SYSTEM,
            "rollouts": rollouts,
            "target": TARGET,
            "sources": sources,
            "queries": queries,
            "paths": paths,
        }
    }


def render_queries(report: Report, results: dict[str, Any]) -> None:
    if NEW_QUERIES not in results:
        return
    r = results[NEW_QUERIES]
    doc, sources = report.doc, r["sources"]
    taus = [x["tau_hat"] for x in sources]
    times = sorted({x["sample_time"] for x in sources})
    doc.h(2, "Beyond the dissertation: new queries from learned dynamics")
    doc.p(
        f"Recommendation 5 asks to serve new goals, starts and obstacles from what was "
        f"learned. {len(sources)} runs of {r['system']} ({sources[0]['episodes']:,} episodes "
        f"each, the goal (0, 0), FODL on the heading) learned τ̂ = {min(taus):.3f}–"
        f"{max(taus):.3f} s (true 1 s) and chose T = {', '.join(f'{t:g}' for t in times)} s; "
        f"their own greedy success is {min(x['success'] for x in sources):.1%}–"
        f"{max(x['success'] for x in sources):.1%}. Each new query is served at the run's T "
        "with no real episode (sdql adapt): its Q table by value iteration on the Q grid over "
        "the plant with τ̂, the same on the true plant (the ceiling), or the run's Q as a warm "
        f"start, each evaluated greedily on the true plant over {r['rollouts']} rollouts. With "
        "real episodes, from scratch, and on the speed-and-heading robot: docs/reuse.md."
    )
    rows = []
    for name, methods in r["queries"].items():
        for label, values in methods.items():
            rows.append([
                name, label, ", ".join(f"{v:.1%}" for v in values),
                f"{float(np.median(values)):.1%}",
                f"{sum(v >= r['target'] for v in values)}/{len(values)}",
            ])  # fmt: skip
    doc.table(
        ["new query", "table from", "zero-shot success per seed", "median",
         f"seeds >= {r['target']:.0%}"],
        rows,
    )  # fmt: skip
    plan = {name: m["plan, learned model"] for name, m in r["queries"].items()}
    met = [n for n, v in plan.items() if sum(x >= r["target"] for x in v) >= 0.8 * len(v)]
    doc.p(
        f"Planning on the learned τ̂ reaches {r['target']:.0%} with no real episode on at least "
        f"80% of the seeds for {len(met)} of the {len(plan)} new queries"
        + (f" ({', '.join(met)})" if met else "")
        + "; the largest gap of its median to the true-model planner's is "
        + f"{100 * max(float(np.median(m['plan, true model'])) - float(np.median(m['plan, learned model'])) for m in r['queries'].values()):.1f} points."
    )
    if r["paths"]:
        report.figure(query_paths(r["paths"]), f"{NEW_QUERIES}-paths.png",
                      f"{r['system']}, seed {sources[0]['seed']}: greedy paths planned on τ̂, "
                      "no real episode (blue: the goal reached)")  # fmt: skip


SECTIONS = [
    Section(
        "Beyond the dissertation: new queries from learned dynamics",
        (NEW_QUERIES,),
        plan_queries,
        collect_queries,
        render_queries,
        optional=True,
    )
]
