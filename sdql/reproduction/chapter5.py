"""Chapter 5: the hierarchical supervisor's missions (Tables 5.3–5.20)."""

from __future__ import annotations

import dataclasses
from typing import Any

from sdql.reproduction.document import Report, close, spread
from sdql.reproduction.section import Collecting, Section, nothing_to_plan

SCENARIOS = tuple(f"{k}-sim{i}" for k in ("homogeneous", "heterogeneous") for i in range(1, 5))

ASSIGNMENT = (
    "Predicted times come from sdql's learned sample times and policies (or the pursuit "
    "fallback where a policy fails), which differ from the dissertation's."
)


def diagnosis(name: str) -> str:
    if name.endswith(("sim2", "sim4")) and name.startswith("homogeneous"):
        return (
            "Identical agents at identical starts: every assignment is optimal, so the one "
            "picked is a tie-break (lowest agent index first in sdql)."
        )
    if name == "homogeneous-sim1":
        return (
            "The dissertation's Sim 1 assignment minimises the sum, not the makespan "
            "(reference NOTES item 5): sdql's makespan runs pick the other assignment."
        )
    return ASSIGNMENT


def collect(collecting: Collecting) -> dict[str, Any]:
    """Train each agent type's profiles once (per seed) and allocate every scenario.

    The per-goal training runs go through the sweep machinery on the run's backend
    (:func:`sdql.multiagent.profiles.train_profiles`), into ``profiles/KIND-seedN``.
    """
    from sdql.multiagent import scenario as scen
    from sdql.multiagent.profiles import train_profiles
    from sdql.multiagent.supervisor import allocate

    scenarios = [e for e in collecting.experiments if e in SCENARIOS]
    if not scenarios:
        return {}
    episodes = 1000 if collecting.quick else None
    result: dict[str, Any] = {}
    for seed in range(collecting.seeds):
        trained: dict[str, Any] = {}
        for kind in ("homogeneous", "heterogeneous"):
            if any(s.startswith(kind) for s in scenarios):
                trained[kind] = train_profiles(
                    scen.load(f"{kind}-sim1"),
                    collecting.out / "profiles" / f"{kind}-seed{seed}",
                    episodes=episodes,
                    seed=seed,
                    backend=collecting.backend,
                )
        for name in scenarios:
            scenario = scen.load(name)
            profiles = {
                a.name: dataclasses.replace(trained[name.split("-")[0]][a.name], initial=a.initial)
                for a in scenario.agents
            }
            row = result.setdefault(name, {})
            # The dissertation's stop at entry, then sdql's stop inside the goal box.
            for key, objective, stop in (
                ("makespan", "makespan", "entry"),
                ("sum", "sum", "entry"),
                ("makespan_stop_inside", "makespan", "inside"),
            ):
                allocation = allocate(scenario, profiles, objective=objective, stop=stop)
                row.setdefault(key, []).append(allocation.to_dict())
                if seed == 0 and objective == "makespan":
                    row[f"_figures_{stop}"] = allocation  # drawn by the report, not serialised
    return {"chapter_5": result}


def render(report: Report, results: dict[str, Any]) -> None:
    ch5 = results.get("chapter_5", {})
    if not ch5:
        return
    their = report.ref["chapter_5_multiagent"]
    report.doc.h(2, "Tables 5.3–5.20: multiagent missions")
    rows: list[list[Any]] = []
    rested: list[list[Any]] = []
    for name, row in ch5.items():
        kind, sim = name.split("-")
        reference = their[kind][sim]["assignment"]
        ms, sm = row["makespan"], row["sum"]
        rows.append(
            [
                name,
                reference,
                ms[0]["assignment"],
                sm[0]["assignment"],
                spread([r["makespan_predicted"] for r in ms]),
                spread([r["mission_time_simulated"] for r in ms]),
                their[kind][sim].get("mission_time_s", "—"),
            ]
        )
        match = sum(r["assignment"] == reference for r in ms) + sum(
            r["assignment"] == reference for r in sm
        )
        report.checks.add(
            f"{name}: assignment as the dissertation's (makespan and sum runs)",
            match,
            len(ms) + len(sm),
            diagnosis(name),
        )
        reached = sum(all(t is not None and t <= 30.0 for t in r["arrivals"].values()) for r in ms)
        report.checks.add(
            f"{name}: every goal reached within 30 s",
            reached,
            len(ms),
            "an agent's policy and the pursuit fallback both failed from its start",
        )
        for stop in ("entry", "inside"):
            allocation = row.get(f"_figures_{stop}")
            if allocation is not None:
                figures = allocation.plot()
                paths = figures.pop("paths")
                for unused in figures.values():
                    close(unused)
                suffix = "" if stop == "entry" else "-stop-inside"
                report.figure(
                    paths,
                    f"{name}-paths{suffix}.png",
                    f"{name}: paths (makespan, seed 0, stop at {stop})",
                )
        early = row.get("makespan_stop_inside", [])
        rested.append(
            [
                name,
                _rest_count(ms),
                _rest_count(early),
                spread([r["mission_time_simulated"] for r in early]),
            ]
        )
    report.doc.table(
        [
            "scenario",
            "dissertation",
            "sdql makespan (seed 0)",
            "sdql sum (seed 0)",
            "predicted makespan (s)",
            "simulated mission (s)",
            "dissertation mission (s)",
        ],
        rows,
    )
    report.doc.p(
        "Where the agents come to rest. The dissertation commands V_c = 0 on entering the goal "
        "box, and an agent then coasts on (1 m at 1 m/s with τ_V = 1 s), so it may end outside "
        "the box; sdql's supervisor can instead command the stop once the agent's learned "
        "dynamics predict it will come to rest inside (sdql allocate --stop inside, the "
        "default). The missions above stop at entry; the early-stop missions are flown from "
        "the same profiles and assignment rule."
    )
    report.doc.table(
        [
            "scenario",
            "at rest inside, stop at entry (seeds × agents)",
            "at rest inside, stop inside",
            "mission time, stop inside (s)",
        ],
        rested,
    )


def _rest_count(allocations: list[dict[str, Any]]) -> str:
    """Agents at rest inside their goal box, over every seed's mission."""
    flags = [ok for a in allocations for ok in a.get("came_to_rest_inside", {}).values()]
    return f"{sum(flags)}/{len(flags)}" if flags else "—"


SECTIONS = [
    Section("Tables 5.3–5.20: multiagent missions", SCENARIOS, nothing_to_plan, collect, render)
]
