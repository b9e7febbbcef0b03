"""Beyond the dissertation: a hold chosen per state against the best fixed T and TempoRL.

The one-system version of ``benchmarks/adaptive_hold.py`` (whose table, over more
systems, is ``docs/adaptive-hold.md``): on the rotating robot, fixed-T Q-learning from
scratch at every candidate gives the ground truth, and the workable rule, TempoRL and
the adaptive rule (at its default cost and a sweep of decision costs) run on the same
candidates and seeds. The per-state rules discount per primitive step (the smallest
candidate); their γ is the config's γ per decision raised to T_min / T_ref, so a second
counts as it does for a fixed T of T_ref.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sdql.experiments.sweep import RunSpec
from sdql.learn.selection import confidence as conf
from sdql.reproduction.document import Report, candidates_clause, on_seeds, workable_criterion
from sdql.reproduction.section import Collecting, Planning, Section, plan_runs, summary_of

ADAPTIVE_HOLD = "adaptive-hold"
SYSTEM = "robot-sdql"
CANDIDATES = [0.2, 0.4, 0.6, 0.8, 1.2, 1.6, 2.4]
COSTS = [0.0, 2.0, 4.0]
#: T_ref of the per-state rules' discount (see the module docstring), in s.
DISCOUNT_REFERENCE = 0.8
TARGET = 0.95
CONFIDENCE = 0.95


def _times(values: list[float]) -> str:
    return "[" + ",".join(f"{t:g}" for t in values) + "]"


def plan_holds(planning: Planning) -> list[RunSpec]:
    """Fixed T at each candidate, the workable rule, TempoRL and adaptive per cost."""
    if ADAPTIVE_HOLD not in planning.experiments:
        return []
    from sdql.experiments import config as cfg

    base = cfg.load(SYSTEM)["learning"]
    gamma = float(base["gamma"]) ** (min(CANDIDATES) / DISCOUNT_REFERENCE)
    per_state = [
        f"sdql.sample_times={_times(CANDIDATES)}",
        f"learning.gamma={gamma:.6g}",
        f"learning.episodes={3 * int(base['episodes'])}",  # the workable rule's budget
    ]
    methods: list[tuple[str, list[str]]] = [
        (f"fixed {t:g}", [f"sdql.sample_times=[{t:g}]"]) for t in CANDIDATES
    ]
    methods.append(
        ("workable rule", [f"sdql.sample_times={_times(CANDIDATES)}", "sdql.selection=workable"])
    )
    methods.append(("TempoRL", [*per_state, "sdql.selection=temporl"]))
    methods += [
        (
            f"adaptive, cost {c:g}",
            [*per_state, "sdql.selection=adaptive", f"sdql.decision_cost={c:g}"],
        )
        for c in COSTS
    ]
    specs: list[RunSpec] = []
    for i, (method, overrides) in enumerate(methods):
        specs += plan_runs(
            planning,
            SYSTEM,
            prefix=f"runs/{ADAPTIVE_HOLD}/{i:02d}/",
            extra={"experiment": ADAPTIVE_HOLD, "method": method},
            overrides=overrides,
        )
    return specs


def collect_holds(collecting: Collecting) -> dict[str, Any]:
    if not collecting.specs:
        return {}
    methods: dict[str, list[dict[str, Any]]] = {}
    t_min = min(CANDIDATES)
    for spec in collecting.specs:
        s = summary_of(spec)
        best = s["evaluation"]["best"]
        per_decision = round(best["sample_time"] / t_min)
        methods.setdefault(spec.extra["method"], []).append(
            {
                "seed": spec.labels["run.seed"],
                "sample_time": best["sample_time"],
                "successes": round(best["success_rate"] * best["episodes"]),
                "rollouts": best["episodes"],
                "success": best["success_rate"],
                "decisions": best["mean_steps"],
                "primitive": best.get("mean_primitive_steps", best["mean_steps"] * per_decision),
                "holds": best.get("hold_histogram"),
                "episodes": s["episodes"],
                "wall_s": s["wall_time_s"],
                "folder": str(spec.folder.relative_to(collecting.out)),
            }
        )
    level = 1.0 - CONFIDENCE
    workable = [
        t
        for t in CANDIDATES
        if np.median(
            [
                conf.lower_bound(r["successes"], r["rollouts"], level)
                for r in methods[f"fixed {t:g}"]
            ]
        )
        >= TARGET
    ]
    return {
        ADAPTIVE_HOLD: {
            "system": SYSTEM,
            "candidates": CANDIDATES,
            "target": TARGET,
            "confidence": CONFIDENCE,
            "truth": max(workable) if workable else None,
            "methods": methods,
        }
    }


def _row(name: str, runs: list[dict[str, Any]], target: float) -> dict[str, Any]:
    successes = sum(r["successes"] for r in runs)
    n = sum(r["rollouts"] for r in runs)
    return {
        "name": name,
        "success": successes / n,
        "at_target": sum(r["success"] >= target for r in runs),
        "seeds": len(runs),
        "decisions": float(np.mean([r["decisions"] for r in runs])),
        "primitive": float(np.mean([r["primitive"] for r in runs])),
        "episodes": float(np.median([r["episodes"] for r in runs])),
        "wall_s": float(np.median([r["wall_s"] for r in runs])),
    }


def _values(values: list[Any], unit: str = "") -> str:
    """One value ("500") or the distinct values ("300–500") of a setting over runs."""
    distinct = sorted(set(values))
    text = f"{distinct[0]:,}" if len(distinct) == 1 else f"{distinct[0]:,}–{distinct[-1]:,}"
    return text + unit


def settings_sentence(methods: dict[str, list[dict[str, Any]]]) -> str:
    """The settings the runs recorded: seeds, training episodes per kind of method and
    greedy evaluation rollouts."""
    runs = [run for group in methods.values() for run in group]
    seeds = sorted({run["seed"] for run in runs})
    fixed = [
        run["episodes"] for k, group in methods.items() if k.startswith("fixed") for run in group
    ]
    rules = [
        run["episodes"]
        for k, group in methods.items()
        if not k.startswith("fixed")
        for run in group
    ]
    parts = []
    if fixed:
        parts.append(f"{_values(fixed)} episodes at each fixed T")
    if rules:
        parts.append(f"{_values(rules)} for the workable and per-state rules")
    seed_text = (
        f"{len(seeds)} seeds ({seeds[0]}–{seeds[-1]})" if len(seeds) > 1 else f"seed {seeds[0]}"
    )
    return (
        f"Every method runs on {seed_text}, trained for {' and '.join(parts)}, and is "
        f"evaluated greedily on {_values([run['rollouts'] for run in runs])} episodes per seed."
    )


def render_holds(report: Report, results: dict[str, Any]) -> None:
    if ADAPTIVE_HOLD not in results:
        return
    r = results[ADAPTIVE_HOLD]
    methods, truth = r["methods"], r["truth"]
    doc = report.doc
    doc.h(2, "Beyond the dissertation: a hold chosen per state")
    doc.p(
        f"On {r['system']}, candidates {candidates_clause(r['candidates'])}. The ground truth "
        "is fixed-T Q-learning from scratch at each candidate (workable: "
        f"{workable_criterion(r)}); T* is the largest workable candidate. The per-state "
        "rules (sdql.selection = 'temporl', TempoRL's skip Q on the action Q; 'adaptive', one "
        "Q over hold and action with intra-hold updates and a cost per decision) run each "
        f"hold as primitive steps of {min(r['candidates']):g} s. {settings_sentence(methods)} "
        f"A seed is at the target when its greedy success is at least {r['target']:g}. The "
        "comparison over more systems is docs/adaptive-hold.md."
    )
    rows = []
    if truth is not None:
        rows.append(
            _row(f"fixed T* = {truth:g} s (truth)", methods[f"fixed {truth:g}"], r["target"])
        )
    rows += [_row(k, methods[k], r["target"]) for k in ("workable rule", "TempoRL")]
    adaptive = [_row(k, v, r["target"]) for k, v in methods.items() if k.startswith("adaptive")]
    rows += adaptive
    doc.table(
        [
            "method",
            "greedy success (pooled)",
            "seeds at the target",
            "decisions per episode",
            "primitive steps",
            "training episodes",
            "wall s",
        ],
        [
            [
                x["name"],
                f"{x['success']:.1%}",
                f"{x['at_target']}/{x['seeds']}",
                f"{x['decisions']:.1f}",
                f"{x['primitive']:.1f}",
                f"{x['episodes']:,.0f}",
                f"{x['wall_s']:.1f}",
            ]
            for x in rows
        ],
    )
    reaching = [x for x in adaptive if x["at_target"] == x["seeds"]]
    if not reaching:
        doc.p("No decision cost reached the target on every seed.")
        return
    best = min(reaching, key=lambda x: x["decisions"])
    temporl = rows[-len(adaptive) - 1]
    sentence = f"The fewest decisions at the target on {on_seeds(best['seeds'], best['seeds'])} "
    sentence += f"come from {best['name']}: {best['decisions']:.1f} per episode"
    if truth is not None:
        ratio = best["decisions"] / rows[0]["decisions"]
        sentence += f", {ratio:.2f} times the fixed T*'s {rows[0]['decisions']:.1f}"
    sentence += f"; TempoRL makes {temporl['decisions']:.1f} at {temporl['success']:.1%}."
    doc.p(sentence)
    seed0 = next(run for run in methods[best["name"]] if run["seed"] == 0)
    _hold_map(report, seed0["folder"], best["name"])


def _hold_map(report: Report, folder: str, name: str) -> None:
    """The greedy hold of one run over x and y, redrawn from its run folder when it is
    there (else the figure of an earlier render)."""
    stem = f"{ADAPTIVE_HOLD}-{SYSTEM}-hold-map.png"
    caption = f"{SYSTEM}, {name}, seed 0: the greedy hold over x and y at four headings"
    path = report.out / folder
    if not path.is_dir():
        report.existing(stem, caption)
        return
    from sdql.experiments import runner
    from sdql.plots.holds import hold_map

    learner, _ = runner.load_run(path)
    report.figure(hold_map(learner), stem, caption)


SECTIONS = [
    Section(
        "Beyond the dissertation: a hold chosen per state",
        (ADAPTIVE_HOLD,),
        plan_holds,
        collect_holds,
        render_holds,
        optional=True,
    )
]
