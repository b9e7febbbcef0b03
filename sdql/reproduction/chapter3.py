"""Chapter 3: SDQL on the pendulum (Tables 3.2, 3.3) and the robot (Table 3.4, §3.4.2),
and the reward-shaping study (Table 3.1)."""

from __future__ import annotations

from typing import Any

from sdql.experiments.sweep import RunSpec
from sdql.reproduction.document import Report, spread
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

# Diagnoses, shown only where a claim does not hold on every seed.
DIAGNOSES = {
    "constant": "V_T is an average of per-step rewards, and a longer T holds each decision "
    "longer through the states that earn the negative reward.",
    "quadratic": "Under the default each T learns in its own table, and SDQL stays at 0.01 s: "
    "a multiplicative f(T) only rescales V_T, so it favours a longer T only where that T's "
    "average reward is already positive, and at T > 0.01 s it is not. Training the longer T "
    "more makes the claim hold: with T in the k-NN state (k >= 4) or 5 x the episodes, "
    "quadratic shaping picks a longer T and balances (sensitivity study). The "
    "dissertation's positive V_T at every T exceed what Eq. 3.1 allows (reference NOTES "
    "item 1).",
    "robot": "SDQL picks one of the longest candidates on every seed, as the dissertation's "
    "non-minimal T; what varies is the success at it, which depends on how many episodes "
    "ε_T left that T (below the ≈ 85% band on some seeds under the default, above it with "
    "5 x the episodes). With τ_ψ = 0.2 s and 1 m/s every T ≤ 0.1 s is workable (see "
    "the workable-range section), and a longer T only shortens the episode in decisions, so the "
    "average reward +100/steps and V_T rise with T.",
    "degrade": "A policy learned at 0.05 s keeps its success at 0.08 s under every setting "
    "of the sensitivity study, the heading command taken from the last command included: "
    "a hold of 0.08 s is well inside what this plant tolerates (its largest workable T is "
    "far longer, see the workable-range section). The dissertation's drop is not "
    "reproduced.",
    "shaping": "Success at f = 1 rises with T under the default because one SDQL run gives "
    "every T a similar share of its episodes, and a short T needs the most of them to carry "
    "the goal's reward back over its many decisions. With 5 x the episodes the short T "
    "catch up to within a few points of the long ones but do not pass them (sensitivity "
    "study), so no setting shows the fall the dissertation reports.",
    "grows": "f = 1 already picks one of the longest T: V_T averages the reward per "
    "decision, which fewer decisions per +100 raise, so f(T) has no room to push T "
    "further. With R the total per second of episode (sensitivity study) that bias is "
    "gone and the order appears on most seeds.",
}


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
                sum(b == min(map(float, rows[0]["V_T"])) for b in best),
                len(best),
                DIAGNOSES["constant"],
            )
        else:
            ok = sum(b > 0.01 and r["success"] >= 0.8 for b, r in zip(best, rows, strict=True))
            report.checks.add(
                "Quadratic shaping picks a non-minimal T and balances (Table 3.3)",
                ok,
                len(best),
                DIAGNOSES["quadratic"],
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
        ok = sum(r["best_T"] > 0.01 and 0.75 <= r["success"] <= 0.95 for r in rows)
        report.checks.add(
            "Robot SDQL picks a non-minimal T with ≈ 85% success (Table 3.4)",
            ok,
            len(rows),
            DIAGNOSES["robot"],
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
        ok = sum(b < a - 0.05 for a, b in zip(at5, at8, strict=True))
        report.checks.add(
            "Fixed-T Q-learning degrades at a longer T (§3.4.2)",
            ok,
            len(rows),
            DIAGNOSES["degrade"],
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
        "Success falls with T under f = 1 (Table 3.1)", falls, n, DIAGNOSES["shaping"]
    )
    grows = [
        [study[s]["best_T"][i] for s in ("none", "linear", "square", "cube") if s in study]
        for i in range(n)
    ]
    report.checks.add(
        "The chosen T grows from f = 1 to T³ (Table 3.1)",
        sum(len(c) == 4 and c == sorted(c) and c[-1] > c[0] for c in grows),
        n,
        DIAGNOSES["grows"],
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
