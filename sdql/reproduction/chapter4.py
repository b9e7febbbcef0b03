"""Chapter 4: dynamics learning (Tables 4.1–4.6) and its sample-time ranges (4.7–4.12)."""

from __future__ import annotations

import json
from typing import Any

from sdql.experiments.sweep import Grid, RunSpec
from sdql.reproduction.document import Report, mode
from sdql.reproduction.section import (
    Collecting,
    Planning,
    Section,
    collect_seeds,
    plan_runs,
    plan_seeds,
    summary_of,
)

DYNAMICS = (
    "robot-fodl-tau0.2",
    "robot-fodl-tau1",
    "robot-sodl-6-0.8",
    "robot-sodl-10-1.2",
    "robot-multistate",
)
RANGES = ("fodl-sample-times", "sodl-sample-times")

#: The sample times of each range table.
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

DIAGNOSES = {
    "dynamics": "Alg. 4.1 adds each episode's local value divided by its visits, so a candidate "
    "chosen greedily early is penalised little and can stay ahead; noise-free "
    "predictions are exact at the true parameter.",
    "ranges": "sdql holds exactly T with steps ≤ h; the dissertation's failures below T ≈ 0.007 s "
    "reappear with a fixed-step hold of round(T/h) steps of h (learning.hold = 'rounded').",
}


def _cases(ref: dict[str, Any]) -> list[tuple[str, str, str, Any, Any]]:
    """(config, table, state, truth, the dissertation's argmax) of Tables 4.1–4.6."""
    s41 = ref["section_4_3_1_fodl"]
    s42 = ref["section_4_3_2_sodl"]
    s43 = ref["section_4_3_3_multiple_states"]
    return [
        ("robot-fodl-tau0.2", "4.1", "heading", 0.2, s41["table_4_1_tau_0.2"]["argmax_tau"]),
        ("robot-fodl-tau1", "4.2", "heading", 1.0, s41["table_4_2_tau_1.0"]["argmax_tau"]),
        (
            "robot-sodl-6-0.8",
            "4.3",
            "heading",
            [6.0, 0.8],
            s42["table_4_3_omega6_zeta0.8"]["argmax"],
        ),
        (
            "robot-sodl-10-1.2",
            "4.4",
            "heading",
            [10.0, 1.2],
            s42["table_4_4_omega10_zeta1.2"]["argmax"],
        ),
        ("robot-multistate", "4.5", "speed", 1.0, s43["table_4_5_V_1_speed"]["argmax_tau"]),
        ("robot-multistate", "4.6", "heading", [6.0, 0.8], s43["table_4_6_V_2_heading"]["argmax"]),
    ]


def _estimates(seeds: list[dict[str, Any]], state: str) -> tuple[list[Any], list[Any], list[Any]]:
    """Per seed: the grid argmax, the least-squares fit and the refined estimate."""
    ours, ls, refined = [], [], []
    for r in seeds:
        d = r["dynamics"][state]
        if d["order"] == 1:
            ours.append(d["tau_hat"])
            tau_ls = (d["least_squares"] or {}).get("tau_hat")
            ls.append(None if tau_ls is None else round(tau_ls, 6))
            refined.append(round(d["refined"]["tau"], 4))
        else:
            ours.append([d["omega_n_hat"], d["zeta_hat"]])
            lsd = d["least_squares"] or {}
            ls.append(
                [
                    round(lsd.get("omega_n_hat", float("nan")), 4),
                    round(lsd.get("zeta_hat", float("nan")), 4),
                ]
            )
            refined.append([round(d["refined"]["omega_n"], 3), round(d["refined"]["zeta"], 3)])
    return ours, ls, refined


def render_dynamics(report: Report, results: dict[str, Any]) -> None:
    cases = _cases(report.ref)
    rows_out = []
    for name, table, state, truth, theirs in cases:
        if name not in results:
            continue
        ours, ls, refined = _estimates(results[name]["seeds"], state)
        found, n = mode(ours)
        rows_out.append(
            [
                f"Table {table}",
                state,
                truth,
                theirs,
                f"{found} ({n}/{len(ours)})",
                refined[0],
                ls[0],
            ]
        )
        report.checks.add(
            f"Dynamics recovered: {name}, {state} (Table {table})",
            sum(json.dumps(o) == json.dumps(truth) for o in ours),
            len(ours),
            DIAGNOSES["dynamics"],
        )
    if not rows_out:
        return
    report.doc.h(2, "Tables 4.1–4.6: dynamics learning")
    report.doc.table(
        [
            "table",
            "state",
            "true",
            "dissertation argmax",
            "sdql argmax (seeds)",
            "sdql refined (seed 0)",
            "least squares (seed 0)",
        ],
        rows_out,
    )
    for name in dict.fromkeys(case[0] for case in cases):
        if name in results:
            report.run_figures(results[name]["seeds"][0]["folder"], name, name)


def plan_ranges(planning: Planning) -> list[RunSpec]:
    """One sweep per range table over its sample times (a third of them with --quick)."""
    specs: list[RunSpec] = []
    for name in (n for n in RANGES if n in planning.experiments):
        tables = FODL_TABLES if name.startswith("fodl") else SODL_TABLES
        holds = ["exact", "rounded"] if name.startswith("fodl") else ["exact"]
        for hold in holds:
            for table, times in tables.items():
                if hold == "rounded" and table != "table_4_10":
                    continue
                chosen = times[:: max(1, len(times) // 3)] if planning.quick else times
                grid: Grid = [
                    ("learning.hold", [hold]),
                    ("sdql.sample_times", [[t] for t in chosen]),
                ]
                prefix = f"runs/{name}/{hold}-{table}/"
                specs += plan_runs(planning, name, grid, prefix, {"table": table})
    return specs


def collect_ranges(collecting: Collecting) -> dict[str, Any]:
    """Per range study, hold and table: the learned argmax at each T, per seed."""
    results: dict[str, Any] = {}
    for spec in collecting.specs:
        dyn = summary_of(spec)["dynamics"]["heading"]
        value = dyn["tau_hat"] if "tau_hat" in dyn else [dyn["omega_n_hat"], dyn["zeta_hat"]]
        entry = results.setdefault(spec.extra["experiment"], {})
        table = entry.setdefault(f"{spec.labels['learning.hold']}/{spec.extra['table']}", {})
        table.setdefault(f"{spec.labels['sdql.sample_times'][0]:g}", []).append(value)
    return results


def render_ranges(report: Report, results: dict[str, Any]) -> None:
    ranges = report.ref["section_4_4_sample_time_ranges"]
    for name, tables, truth in (
        (
            "fodl-sample-times",
            ("table_4_7_short", "table_4_8_medium", "table_4_9_long", "table_4_10_tiny"),
            0.2,
        ),
        ("sodl-sample-times", ("table_4_11_short", "table_4_12_long"), [6.0, 1.2]),
    ):
        if name not in results:
            continue
        report.doc.h(2, f"Tables 4.7–4.12: {name}")
        agree = total = 0
        for tname in tables:
            key = "_".join(tname.split("_")[:3])
            argmax = "argmax_tau" if truth == 0.2 else "argmax_omega_zeta"
            theirs = dict(
                zip((f"{t:g}" for t in ranges[tname]["T"]), ranges[tname][argmax], strict=True)
            )
            for hold in ("exact", "rounded"):
                ours = results[name].get(f"{hold}/{key}")
                if not ours:
                    continue
                rows = []
                for t, values in ours.items():
                    found, n = mode(values)
                    rows.append([t, theirs.get(t, "—"), f"{found} ({n}/{len(values)})"])
                    if hold == "exact":
                        agree += sum(json.dumps(v) == json.dumps(truth) for v in values)
                        total += len(values)
                number = key.split("_", 1)[1].replace("_", ".")
                report.doc.h(3, f"Table {number} ({hold} hold)")
                report.doc.table(["T (s)", "dissertation argmax", "sdql argmax (seeds)"], rows)
        report.checks.add(
            f"Accurate over the sample-time range ({name}, exact hold)",
            agree,
            total,
            DIAGNOSES["ranges"],
        )


SECTIONS = [
    Section(
        "Tables 4.1–4.6: dynamics learning", DYNAMICS, plan_seeds, collect_seeds, render_dynamics
    ),
    Section(
        "Tables 4.7–4.12: sample-time ranges", RANGES, plan_ranges, collect_ranges, render_ranges
    ),
]
