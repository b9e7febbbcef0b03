"""Beyond the dissertation: the choice of T against ground truth (the workable range), and
the modes of coupled linear plants (:mod:`sdql.reproduction.beyond_modes`)."""

from __future__ import annotations

import dataclasses
from typing import Any

from sdql.experiments.sweep import RunSpec
from sdql.reproduction import beyond_modes, modes_render
from sdql.reproduction.document import Report, candidates_clause, spread, workable_criterion
from sdql.reproduction.section import Collecting, Planning, Section, quick_overrides

WORKABLE_RANGE = "workable-range"
#: The systems of the workable-range section and their candidates.
WORKABLE_SYSTEMS = {
    "pendulum-constant": [0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2, 0.3],
    "robot-sdql": [0.05, 0.1, 0.2, 0.3, 0.5, 0.8, 1.2, 2.0],
}


def plan_workable(planning: Planning) -> list[RunSpec]:
    """The range study and both rules for each system (the same seeds for all)."""
    from sdql.experiments.workable_study import plan_study

    if WORKABLE_RANGE not in planning.experiments:
        return []
    specs: list[RunSpec] = []
    for system, times in WORKABLE_SYSTEMS.items():
        folder = planning.out / "runs" / WORKABLE_RANGE / system
        range_specs, rule_specs = plan_study(
            system, times, planning.seeds, folder, quick_overrides(system, planning.quick)
        )
        for part, part_specs in (("range", range_specs), ("rules", rule_specs)):
            extra = {"experiment": WORKABLE_RANGE, "system": system, "part": part}
            specs += [dataclasses.replace(s, extra={**s.extra, **extra}) for s in part_specs]
    return specs


def collect_workable(collecting: Collecting) -> dict[str, Any]:
    from sdql.experiments.workable_study import collect

    if not collecting.specs:
        return {}

    def part(system: str, name: str) -> list[RunSpec]:
        return [
            s for s in collecting.specs if s.extra["system"] == system and s.extra["part"] == name
        ]

    return {
        WORKABLE_RANGE: {
            system: collect(part(system, "range"), part(system, "rules"))
            for system in WORKABLE_SYSTEMS
        }
    }


def render_workable(report: Report, results: dict[str, Any]) -> None:
    """Range study, value rule, ladder rule and auto search side by side, per system."""
    from sdql.experiments.workable_study import plot

    if WORKABLE_RANGE not in results:
        return
    doc = report.doc
    doc.h(2, "Beyond the dissertation: the workable range of T")
    first = next(iter(results[WORKABLE_RANGE].values()))
    doc.p(
        "Alg. 3.1 reports argmax V_T, f(T) times the average reward per decision, which is not "
        "the largest T that still controls the system. Here the ground truth is fixed-T "
        "Q-learning at each candidate, trained from scratch (a T is workable when "
        f"{workable_criterion(first)}), beside the T the "
        "value rule (Alg. 3.1), sdql's ladder rule (sdql.selection = 'workable' over the "
        "candidates) and the auto search (sdql.sample_times = 'auto') pick on the same seeds. "
        "The ladder and the auto search warm-start each T from a smaller T's policy, which the "
        "ground truth does not. A pick is exact when it lies in the truth's grid cell (at or "
        "above the largest workable candidate, below the next), a neighbour when it lies in "
        "the cell below or above; the two are counted apart. A pick meets the target when "
        f"its final greedy success is at least {first['target']:g} less the half-width of "
        "its 95% confidence interval."
    )
    for system, r in results[WORKABLE_RANGE].items():
        largest = r["largest_workable"]
        doc.h(3, system)
        doc.table(
            ["T (s)", "fixed-T success, median [min, max]", "workable"],
            [
                [t, spread(per_seed), "yes" if w else ""]
                for t, per_seed, w in zip(
                    r["sample_times"], r["range"]["success"], r["range"]["workable"], strict=True
                )
            ],
        )
        rows = []
        for rule, picks in r["rules"].items():
            n = len(picks["seeds"])
            rows.append(
                [
                    rule,
                    [float(f"{p['chosen']:.4g}") for p in picks["seeds"]],
                    spread([p["success"] for p in picks["seeds"]]),
                    f"{picks['exact']}/{n}",
                    f"{picks['neighbour']}/{n}",
                    f"{picks['meeting_target']}/{n}",
                    f"{picks['mean_episodes']:,.0f}",
                ]
            )
        doc.table(
            [
                "rule",
                "T chosen per seed",
                "final evaluation there",
                "exact",
                "neighbour",
                "meeting the target",
                "training episodes per seed",
            ],
            rows,
        )
        doc.p(
            f"Largest workable T on the candidates {candidates_clause(r['sample_times'])}: "
            f"{'none' if largest is None else f'{largest:g} s'}; the range "
            f"study used {r['range_episodes'] // max(1, r['range']['seeds']):,} episodes per seed."
        )
        report.figure(
            plot(r),
            f"{system}-workable-range.png",
            f"{system}: success against T, and each rule's pick",
        )


SECTIONS = [
    Section(
        "Beyond the dissertation: the workable range of T",
        (WORKABLE_RANGE,),
        plan_workable,
        collect_workable,
        render_workable,
    ),
    Section(
        "Beyond the dissertation: the modes of coupled linear plants",
        (beyond_modes.MODES,),
        beyond_modes.plan_modes,
        beyond_modes.collect_modes,
        modes_render.render_modes,
        # About 100 runs of its own small settings (it ignores --quick): asked for by
        # name (`sdql reproduce modes --add`), so --quick stays quick.
        optional=True,
    ),
]
