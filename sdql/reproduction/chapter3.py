"""Chapter 3: SDQL on the pendulum (Tables 3.2, 3.3) and the robot (Table 3.4, §3.4.2),
and the reward-shaping study (Table 3.1)."""

from __future__ import annotations

import itertools
import statistics
from typing import Any

from sdql.experiments.sweep import RunSpec
from sdql.reproduction import calibration, claims, sensitivity
from sdql.reproduction.document import (
    Report,
    candidates_clause,
    on_seeds,
    share,
    spread,
    times,
    workable_criterion,
)
from sdql.reproduction.section import (
    Collecting,
    Planning,
    Section,
    collect_seeds,
    plan_runs,
    plan_seeds,
    summary_of,
)

#: The shapings of Table 3.1, one run each per seed.
SHAPINGS = ["none", "linear", "square", "cube", "exp"]

# Diagnoses, shown only where a claim does not hold on every seed. Each is written from
# the results when the report is rendered: every number it quotes and every comparison
# word ("positive", "every seed", "most") is computed here, and a clause whose condition
# does not hold is left out.


def _sensitivity(results: dict[str, Any], claim: str) -> dict[str, Any]:
    """The sensitivity study's settings for ``claim`` (empty without the study)."""
    return dict(results.get("sensitivity", {}).get(claim, {}).get("settings", {}))


def _longest(picks: list[float], candidates: list[float]) -> str:
    """Where the picks rank among the candidates: "the longest" or "among the k longest"."""
    ordered = sorted(candidates, reverse=True)
    k = max(ordered.index(p) + 1 for p in picks)
    return "the longest" if k == 1 else f"among the {k} longest"


def _names(settings: list[str]) -> str:
    """Setting names, quoted (they contain commas themselves)."""
    return ", ".join(f"«{name}»" for name in settings)


def _candidates(values: dict[str, Any]) -> list[float]:
    return sorted(float(t) for t in values)


def _band_counts(successes: list[float]) -> str:
    lo, hi = claims.BAND
    n = len(successes)
    inside = sum(lo <= s <= hi for s in successes)
    below = sum(s < lo for s in successes)
    return (
        f"inside {lo:g}–{hi:g} on {on_seeds(inside, n)}, below on {on_seeds(below, n)}, "
        f"above on {on_seeds(n - inside - below, n)}"
    )


def constant_diagnosis(results: dict[str, Any]) -> str:
    rows = results["pendulum-constant"]["seeds"]
    shortest = f"{_candidates(rows[0]['V_T'])[0]:g}"
    best = [r["best_T"] for r in rows]
    above = sum(max(r["V_T"].values()) > r["V_T"][shortest] for r in rows)
    return (
        f"SDQL picks {times(best)}; some longer T's V_T exceeds V_T at {shortest} s on "
        f"{on_seeds(above, len(rows))}."
    )


def quadratic_diagnosis(results: dict[str, Any], theirs: dict[str, Any]) -> str:
    rows = results["pendulum-quadratic"]["seeds"]
    n = len(rows)
    cands = _candidates(rows[0]["V_T"])
    key = f"{cands[0]:g}"
    at_shortest = sum(r["best_T"] == cands[0] for r in rows)
    shortest = [r["V_T"][key] for r in rows]
    longer = [max(r["V_T"][f"{t:g}"] for t in cands[1:]) for r in rows]
    positive = sum(v > 0 for v in longer)
    below = sum(v < v0 for v, v0 in zip(longer, shortest, strict=True))
    text = (
        f"Under the default (each T learns in its own Q table) SDQL picks {cands[0]:g} s on "
        f"{on_seeds(at_shortest, n)}. The largest V_T among the longer T ({spread(longer)}) is "
        f"positive on {on_seeds(positive, n)} and below V_T at {cands[0]:g} s "
        f"({spread(shortest)}) on {on_seeds(below, n)}"
    )
    if positive == n and below == n:
        text += ": the longer T lose on the size of their average reward, not its sign"
    text += "."
    settings = _sensitivity(results, "table_3_3")
    if settings:
        every = [k for k, v in settings.items() if v["holds"] == len(v["seeds"])]
        text += (
            f" The claim holds on every seed under {_names(every)} (sensitivity study)."
            if every
            else " No setting of the sensitivity study makes it hold on every seed."
        )
    if all(v > 0 for v in theirs["V_T"]):
        text += (
            " The dissertation's V_T is positive at every T, with magnitudes Eq. 3.1 does "
            "not give (reference NOTES item 1)."
        )
    return text


def robot_diagnosis(results: dict[str, Any]) -> str:
    rows = results["robot-sdql"]["seeds"]
    cands = _candidates(rows[0]["V_T"])
    best = [r["best_T"] for r in rows]
    text = (
        f"SDQL picks {times(best)}, {_longest(best, cands)} of its {len(cands)} candidates, "
        f"on every seed; its success there is {spread([r['success'] for r in rows])}: "
        f"{_band_counts([r['success'] for r in rows])}."
    )
    five = _sensitivity(results, "table_3_4").get("5 × the episodes")
    if five:
        succ = [f["success"]["config"] for f in five["seeds"]]
        text += f" With 5 × the episodes it is {spread(succ)}: {_band_counts(succ)}."
    medians = [statistics.median(r["V_T"][f"{t:g}"] for r in rows) for t in cands]
    ups = sum(b > a for a, b in itertools.pairwise(medians))
    text += f" The median V_T rises with T at {on_seeds(ups, len(cands) - 1, 'step')}"
    if ups == len(cands) - 1:
        text += (
            ", as the average reward per decision does when a longer T reaches the goal's "
            "reward in fewer decisions"
        )
    text += "."
    study = results.get("workable-range", {}).get("robot-sdql")
    if study:
        short = [
            (t, w)
            for t, w in zip(study["sample_times"], study["range"]["workable"], strict=True)
            if t <= cands[-1]
        ]
        ok = [t for t, w in short if w]
        measured = ", ".join(f"{t:g}" for t, _ in short) or "none"
        text += (
            f" Of this plant's T up to {cands[-1]:g} s the range study (workable-range "
            f"section) measured {measured} s, and {len(ok)} of them are workable by its "
            f"criterion ({workable_criterion(study)})."
        )
    return text


def degrade_diagnosis(results: dict[str, Any]) -> str:
    rows = results["robot-qlearning-0.05"]["seeds"]
    at5 = [r["success_by_T"]["0.05"] for r in rows]
    at8 = [r["success_by_T"]["0.08"] for r in rows]
    drops = [a - b for a, b in zip(at5, at8, strict=True)]
    text = (
        f"Under the default success is {spread(at5)} at 0.05 s and {spread(at8)} at 0.08 s; "
        f"the largest drop on a seed is {100 * max(drops):.1f} points (the claim needs more "
        f"than {100 * claims.DROP:g})."
    )
    settings = _sensitivity(results, "section_3_4_2")
    config = results.get("sensitivity", {}).get("section_3_4_2", {}).get("config", "")
    live = {
        k: v
        for k, v in settings.items()
        if k != "default" and sensitivity.same_runs(k, config) is None
    }
    holding = [f"«{k}» ({v['holds']}/{len(v['seeds'])})" for k, v in live.items() if v["holds"]]
    if live:
        worst = max(
            f["by_T"]["config"]["0.05"] - f["by_T"]["config"]["0.08"]
            for v in live.values()
            for f in v["seeds"]
        )
        text += (
            f" Under the {len(live)} other settings of the sensitivity study that change these "
            f"runs it holds on {'some seeds: ' + ', '.join(holding) if holding else 'no seed'}"
            f" (the largest drop there: {100 * worst:.1f} points)."
        )
    cal = results.get("calibration")
    if cal:
        tried = calibration.chosen(cal)
        text += (
            f" With {cal['episodes']:,} episodes, so that the median success at 0.05 s is "
            f"{tried['median_at_0.05']:.3g} (the dissertation's {cal['target']:.2g}), success "
            f"at 0.08 s is {spread([s['0.08'] for s in tried['by_T']])} and the claim holds on "
            f"{on_seeds(cal['holds'], cal['seeds'])}."
        )
    study = results.get("workable-range", {}).get("robot-sdql")
    if study and study["largest_workable"] is not None and study["largest_workable"] > 0.08:
        text += (
            " The range study's largest workable T on this plant, on its candidates "
            f"{candidates_clause(study['sample_times'])}, is {study['largest_workable']:g} "
            "s, so a hold of 0.08 s is inside what it tolerates."
        )
    if (
        not holding
        and not (cal and cal["holds"])
        and not any(a - b > claims.DROP for a, b in zip(at5, at8, strict=True))
    ):
        text += " The dissertation's drop is not reproduced."
    return text


def shaping_diagnosis(results: dict[str, Any]) -> str:
    none = results["reward-shaping-study"].get("none", {}).get("success_by_T", {})
    if "0.1" not in none or "0.01" not in none:
        return ""
    n = len(none["0.1"])
    higher = sum(none["0.1"][i] > none["0.01"][i] for i in range(n))
    text = (
        f"Under the default success at f = 1 is {spread(none['0.01'])} at 0.01 s and "
        f"{spread(none['0.1'])} at 0.1 s: higher at 0.1 s on {on_seeds(higher, n)}."
    )
    settings = _sensitivity(results, "table_3_1_falls")
    five = settings.get("5 × the episodes")
    if five:
        a = [f["by_T"]["none"]["0.01"] for f in five["seeds"]]
        b = [f["by_T"]["none"]["0.1"] for f in five["seeds"]]
        gaps = [y - x for x, y in zip(a, b, strict=True)]
        up = sum(g > 0 for g in gaps)
        text += (
            f" One SDQL run splits its episodes among the T; with 5 × the episodes success is "
            f"{spread(a)} at 0.01 s and {spread(b)} at 0.1 s (0.1 s less 0.01 s: "
            f"{spread(gaps)}), still higher at 0.1 s on {on_seeds(up, len(gaps))}."
        )
    if settings:
        falls = [k for k, v in settings.items() if v["holds"]]
        text += (
            " No setting of the sensitivity study shows the fall the dissertation reports on "
            "any seed."
            if not falls
            else f" The fall appears on some seeds under {_names(falls)}."
        )
    return text


def grows_diagnosis(results: dict[str, Any]) -> str:
    study = results["reward-shaping-study"]
    if "none" not in study:
        return ""
    flat = study["none"]["best_T"]
    cands = _candidates(study["none"]["success_by_T"])
    text = f"f = 1 already picks {times(flat)}, {_longest(flat, cands)} of {len(cands)} candidates"
    text += (
        " on every seed, which leaves f(T) little room to push T further."
        if max(sorted(cands, reverse=True).index(t) for t in flat) < 2
        else "."
    )
    settings = _sensitivity(results, "table_3_1_grows")
    if settings:
        best = sensitivity.best_setting(settings)
        seeds = settings[best]["seeds"]
        h, m = settings[best]["holds"], len(seeds)
        picks = [f["best_T"]["none"] for f in seeds]
        text += (
            f" Under «{best}» (the sensitivity study's best setting) f = 1 picks {times(picks)} "
            f"and the order appears on {share(h, m)}."
        )
    return text


def value_table(report: Report, table: dict[str, Any], rows: list[dict[str, Any]]) -> None:
    """The dissertation's V_T by T beside ours (median [min, max] over seeds)."""
    report.doc.table(
        ["T (s)", "dissertation V_T", "sdql V_T"],
        [
            [t, v, spread([r["V_T"].get(f"{t:g}") for r in rows])]
            for t, v in zip(table["T"], table["V_T"], strict=True)
        ],
    )


def render_pendulum(report: Report, results: dict[str, Any]) -> None:
    sec = report.ref["section_3_4_1_inverted_pendulum"]
    for name, key, number in (
        ("pendulum-constant", "table_3_2_constant_reward", "3.2"),
        ("pendulum-quadratic", "table_3_3_quadratic_reward", "3.3"),
    ):
        if name not in results:
            continue
        rows = results[name]["seeds"]
        table = sec[key]
        report.doc.h(2, f"Table {number}: {name}")
        value_table(report, table, rows)
        best = [r["best_T"] for r in rows]
        report.doc.p(
            f"Best T: dissertation {table['best_T']} s; sdql {best}. Success at the best T: "
            f"{spread([r['success'] for r in rows])}."
        )
        report.run_figures(rows[0]["folder"], name, f"{name}, greedy at its best T")
        if number == "3.2":
            report.checks.add(
                "Constant reward picks the smallest T (Table 3.2)",
                claims.criterion("table_3_2"),
                sum(b == min(map(float, rows[0]["V_T"])) for b in best),
                len(best),
                constant_diagnosis(results),
            )
        else:
            ok = sum(
                b > 0.01 and r["success"] >= claims.BALANCES
                for b, r in zip(best, rows, strict=True)
            )
            report.checks.add(
                "Quadratic shaping picks a non-minimal T and balances (Table 3.3)",
                claims.criterion("table_3_3"),
                ok,
                len(best),
                quadratic_diagnosis(results, table),
            )


def render_robot(report: Report, results: dict[str, Any]) -> None:
    robot = report.ref["section_3_4_2_rotating_robot"]
    if "robot-sdql" in results:
        rows = results["robot-sdql"]["seeds"]
        table = robot["table_3_4_V_T"]
        report.doc.h(2, "Table 3.4: robot-sdql")
        value_table(report, table, rows)
        succ = [r["success"] for r in rows]
        report.doc.p(
            f"Best T: dissertation {table['best_T']} s, sdql {[r['best_T'] for r in rows]}; "
            f"Monte Carlo success: dissertation {robot['monte_carlo_success_pct']['SDQL_at_best_T']}%, "
            f"sdql {spread(succ)}."
        )
        report.run_figures(rows[0]["folder"], "robot-sdql", "robot-sdql, greedy at its best T")
        ok = sum(r["best_T"] > 0.01 and claims.in_band(r["success"]) for r in rows)
        report.checks.add(
            "Robot SDQL picks a non-minimal T with ≈ 85% success (Table 3.4)",
            claims.criterion("table_3_4"),
            ok,
            len(rows),
            robot_diagnosis(results),
        )
    if "robot-qlearning-0.05" in results:
        rows = results["robot-qlearning-0.05"]["seeds"]
        at5 = [r["success_by_T"].get("0.05") for r in rows]
        at8 = [r["success_by_T"].get("0.08") for r in rows]
        mc = robot["monte_carlo_success_pct"]
        report.doc.h(2, "§3.4.2: Q-learning at a fixed T = 0.05 s")
        report.doc.table(
            ["run at", "dissertation", "sdql"],
            [
                ["0.05 s", f"{mc['Q_learning_trained_T0.05_run_at_0.05']}%", spread(at5)],
                ["0.08 s", f"{mc['Q_learning_trained_T0.05_run_at_0.08']}%", spread(at8)],
            ],
        )
        ok = sum(b < a - claims.DROP for a, b in zip(at5, at8, strict=True))
        report.checks.add(
            "Fixed-T Q-learning degrades at a longer T (§3.4.2)",
            claims.criterion("section_3_4_2"),
            ok,
            len(rows),
            degrade_diagnosis(results),
        )


def plan_shaping(planning: Planning) -> list[RunSpec]:
    name = "reward-shaping-study"
    if name not in planning.experiments:
        return []
    return plan_runs(planning, name, [("sdql.shaping", list(SHAPINGS))])


def collect_shaping(collecting: Collecting) -> dict[str, Any]:
    """Per shaping: the T chosen per seed and the success at every T."""
    study: dict[str, Any] = {}
    for spec in collecting.specs:
        s = summary_of(spec)
        row = study.setdefault(spec.labels["sdql.shaping"], {"best_T": [], "success_by_T": {}})
        row["best_T"].append(s["best_sample_time"])
        for t, ev in s["evaluation"]["by_sample_time"].items():
            row["success_by_T"].setdefault(t, []).append(ev["success_rate"])
    return {"reward-shaping-study": study} if collecting.specs else {}


def shaping_holds(study: dict[str, Any]) -> tuple[int, int]:
    """Seeds on which success at f = 1 is lower at T = 0.1 s than at 0.01 s (Table 3.1)."""
    none = study.get("none", {}).get("success_by_T", {})
    n = len(study.get("none", {}).get("best_T", []))
    if "0.1" not in none or "0.01" not in none:
        return 0, n
    return sum(none["0.1"][i] < none["0.01"][i] for i in range(n)), n


def render_shaping(report: Report, results: dict[str, Any]) -> None:
    if "reward-shaping-study" not in results:
        return
    study = results["reward-shaping-study"]
    t31 = report.ref["section_3_3_reward_shaping"]
    report.doc.h(2, "Table 3.1: reward shaping")
    none = study.get("none", {}).get("success_by_T", {})
    by_t = t31["table_3_1_success_by_T_2d_robot"]
    report.doc.table(
        ["T (s)", "dissertation success", "sdql success (f = 1)"],
        [
            [t, f"{s}%", spread(none.get(f"{t:g}", []))]
            for t, s in zip(by_t["T"], by_t["success_pct"], strict=True)
        ],
    )
    labels = {"none": "1", "linear": "T", "square": "T^2", "cube": "T^3", "exp": "e^T"}
    report.doc.table(
        ["f(T)", "dissertation T", "sdql T per seed"],
        [
            [labels[k], t31["table_3_1_T_chosen_by_f"][labels[k]], v["best_T"]]
            for k, v in study.items()
        ],
    )
    falls, n = shaping_holds(study)
    report.checks.add(
        "Success falls with T under f = 1 (Table 3.1)",
        claims.criterion("table_3_1_falls"),
        falls,
        n,
        shaping_diagnosis(results),
    )
    grows = [
        [study[s]["best_T"][i] for s in ("none", "linear", "square", "cube") if s in study]
        for i in range(n)
    ]
    report.checks.add(
        "The chosen T grows from f = 1 to T³ (Table 3.1)",
        claims.criterion("table_3_1_grows"),
        sum(len(c) == 4 and c == sorted(c) and c[-1] > c[0] for c in grows),
        n,
        grows_diagnosis(results),
    )


SECTIONS = [
    Section(
        "Tables 3.2 and 3.3: the pendulum",
        ("pendulum-constant", "pendulum-quadratic"),
        plan_seeds,
        collect_seeds,
        render_pendulum,
    ),
    Section(
        "Table 3.4 and §3.4.2: the rotating robot",
        ("robot-sdql", "robot-qlearning-0.05"),
        plan_seeds,
        collect_seeds,
        render_robot,
    ),
    Section(
        "Table 3.1: reward shaping",
        ("reward-shaping-study",),
        plan_shaping,
        collect_shaping,
        render_shaping,
    ),
]
