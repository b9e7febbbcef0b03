"""The reproduction report: our figures beside the dissertation's, table by table.

Reads ``results`` from :func:`sdql.reproduce.reproduce` and the dissertation's values
from the copy of ``reference/dissertation.json`` shipped in ``sdql/data``; writes
``report.md``, a self-contained ``report.html`` (figures inlined) and the PNG figures.
A claim that does not hold on every seed is said so, with the diagnosis.
"""

from __future__ import annotations

import base64
import html
import io
import json
import statistics
from collections import Counter
from importlib import resources
from pathlib import Path
from typing import Any

from sdql import _io


def dissertation() -> dict[str, Any]:
    """The dissertation's reported parameters and tables (the yardstick, never an output)."""
    text = (resources.files("sdql") / "data" / "dissertation.json").read_text("utf-8")
    data: dict[str, Any] = json.loads(text)
    return data


def _spread(values: list[float]) -> str:
    vals = [v for v in values if v is not None]
    if not vals:
        return "—"
    med = statistics.median(vals)
    if len(vals) == 1:
        return f"{med:.4g}"
    return f"{med:.4g} [{min(vals):.4g}, {max(vals):.4g}]"


def _mode(values: list[Any]) -> tuple[Any, int]:
    counts = Counter(json.dumps(v) for v in values)
    key, n = counts.most_common(1)[0]
    return json.loads(key), n


class _Doc:
    """Blocks rendered to both Markdown and HTML."""

    def __init__(self) -> None:
        self.blocks: list[tuple[str, Any]] = []

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", (level, text)))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, head: list[str], rows: list[list[Any]]) -> None:
        self.blocks.append(("table", (head, rows)))

    def image(self, name: str, png: bytes, caption: str) -> None:
        self.blocks.append(("img", (name, png, caption)))

    def markdown(self) -> str:
        out: list[str] = []
        for kind, data in self.blocks:
            if kind == "h":
                out.append("#" * data[0] + " " + data[1])
            elif kind == "p":
                out.append(data)
            elif kind == "table":
                head, rows = data
                out.append("| " + " | ".join(head) + " |")
                out.append("|" + "---|" * len(head))
                out.extend("| " + " | ".join(str(c) for c in row) + " |" for row in rows)
            else:
                out.append(f"![{data[2]}]({data[0]})")
            out.append("")
        return "\n".join(out)

    def html(self) -> str:
        out = [
            "<!doctype html><meta charset='utf-8'><title>sdql reproduction</title>",
            "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}"
            "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px}"
            "img{max-width:100%}</style>",
        ]
        for kind, data in self.blocks:
            if kind == "h":
                out.append(f"<h{data[0]}>{html.escape(data[1])}</h{data[0]}>")
            elif kind == "p":
                out.append(f"<p>{html.escape(data)}</p>")
            elif kind == "table":
                head, rows = data
                out.append(
                    "<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"
                )
                out.extend(
                    "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>"
                    for row in rows
                )
                out.append("</table>")
            else:
                b64 = base64.b64encode(data[1]).decode()
                out.append(
                    f"<figure><img src='data:image/png;base64,{b64}'>"
                    f"<figcaption>{html.escape(data[2])}</figcaption></figure>"
                )
        return "\n".join(out)


def _png(fig: Any) -> bytes:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    return buffer.getvalue()


def _close(fig: Any) -> None:
    import matplotlib.pyplot as plt

    plt.close(fig)


def _run_figures(doc: _Doc, folder: str, stem: str, out: Path, caption: str) -> None:
    """Greedy rollouts (and dynamics figures) of one run folder, saved and added to ``doc``."""
    from sdql.experiments import runner
    from sdql.plots.runs import dynamics_figures

    learner, _ = runner.load_run(out / folder)
    evaluation = learner.evaluate(20, keep=8)
    figures = {"rollouts": evaluation.plot()}
    for name, fig in dynamics_figures(learner).items():
        if name.endswith("history") or name.endswith(f"_value_{learner.episodes_}"):
            figures[name] = fig
        else:
            _close(fig)
    for name, fig in figures.items():
        png = _png(fig)
        _io.atomic_write_bytes(out / f"{stem}-{name}.png", png)
        doc.image(f"{stem}-{name}.png", png, f"{caption}: {name.replace('_', ' ')} (seed 0)")


class _Checklist:
    def __init__(self) -> None:
        self.rows: list[list[Any]] = []

    def add(self, claim: str, agree: int, total: int, diagnosis: str) -> None:
        verdict = "holds" if total and agree == total else ("partly" if agree else "does not hold")
        self.rows.append([claim, f"{agree}/{total}", verdict, "" if agree == total else diagnosis])


# Diagnoses, shown only where a claim does not hold on every seed; see the closing notes.
_DIAG = {
    "constant": "V_T is an average of per-step rewards; with ε_T = 0.7 over 100 candidates the "
    "others get few episodes.",
    "quadratic": "Multiplicative f(T) only rescales V_T: it favours a longer T only where that T's "
    "average reward is already positive; with 100 candidates each T > 0.01 gets ~70 "
    "of 10,000 episodes and stays negative. The dissertation's positive V_T at every "
    "T exceed what Eq. 3.1 allows (reference NOTES item 1).",
    "robot": "With τ_ψ = 0.2 s and 1 m/s every T ≤ 0.1 s is workable; longer T only shortens the "
    "episode in decisions, so the average reward +100/steps and V_T rise with T.",
    "degrade": "The heading command is taken from the measured heading, so a policy learned at "
    "0.05 s steers as well at 0.08 s; the dissertation's 61% is not reproduced.",
    "shaping": "Success rises with T here (more episodes' worth of learning per decision) rather "
    "than falling; see the robot diagnosis.",
    "dynamics": "Alg. 4.1 adds each episode's local value divided by its visits, so a candidate "
    "chosen greedily early is penalised little and can stay ahead; noise-free "
    "predictions are exact at the true parameter.",
    "ranges": "sdql holds exactly T with steps ≤ h; the dissertation's failures below T ≈ 0.007 s "
    "reappear with a fixed-step hold of round(T/h) steps of h (learning.hold = 'rounded').",
    "assignment": "Predicted times come from sdql's learned sample times and policies (or the "
    "pursuit fallback where a policy fails), which differ from the dissertation's.",
}


def _value_table(doc: _Doc, table: dict[str, Any], rows: list[dict[str, Any]]) -> None:
    """The dissertation's V_T by T beside ours (median [min, max] over seeds)."""
    doc.table(
        ["T (s)", "dissertation V_T", "sdql V_T"],
        [
            [t, v, _spread([r["V_T"].get(f"{t:g}") for r in rows])]
            for t, v in zip(table["T"], table["V_T"], strict=True)
        ],
    )


def _assignment_diagnosis(name: str) -> str:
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
    return _DIAG["assignment"]


def build(results: dict[str, Any], out: Path) -> _Doc:
    """The report document (also writes its figures as PNG files in ``out``)."""
    ref = dissertation()
    doc = _Doc()
    checks = _Checklist()
    meta = results.get("meta", {})
    doc.h(1, "sdql reproduction of the dissertation")
    doc.p(
        f"Seeds: {meta.get('seeds')}; quick: {meta.get('quick')}; runs: {meta.get('runs')}; "
        f"this invocation took {meta.get('wall_time_s', 0):.0f} s (runs already in the output folder are "
        "reused, not re-run). Values are the median [min, max] over "
        "seeds. The dissertation's values are read from its reported tables; V magnitudes are "
        "not comparable (reference NOTES items 1 and 2), their order and argmax are."
    )

    # ---------------- Chapter 2
    for name in ("planar-robot-coarse", "planar-robot-fine"):
        if name in results:
            rows = results[name]["seeds"]
            doc.h(2, f"§2.4 {name}")
            doc.p(
                f"Greedy success at T = 0.05 s: {_spread([r['success'] for r in rows])} "
                "(the dissertation shows example paths only)."
            )

    # ---------------- Chapter 3
    sec = ref["section_3_4_1_inverted_pendulum"]
    for name, key, claim_key in (
        ("pendulum-constant", "table_3_2_constant_reward", "constant"),
        ("pendulum-quadratic", "table_3_3_quadratic_reward", "quadratic"),
    ):
        if name not in results:
            continue
        rows = results[name]["seeds"]
        table = sec[key]
        doc.h(2, f"Table {'3.2' if 'constant' in key else '3.3'}: {name}")
        _value_table(doc, table, rows)
        best = [r["best_T"] for r in rows]
        doc.p(
            f"Best T: dissertation {table['best_T']} s; sdql {best}. Success at the best T: "
            f"{_spread([r['success'] for r in rows])}."
        )
        _run_figures(doc, rows[0]["folder"], name, out, f"{name}, greedy at its best T")
        if claim_key == "constant":
            checks.add(
                "Constant reward picks the smallest T (Table 3.2)",
                sum(b == min(map(float, rows[0]["V_T"])) for b in best),
                len(best),
                _DIAG["constant"],
            )
        else:
            ok = sum(b > 0.01 and r["success"] >= 0.8 for b, r in zip(best, rows, strict=True))
            checks.add(
                "Quadratic shaping picks a non-minimal T and balances (Table 3.3)",
                ok,
                len(best),
                _DIAG["quadratic"],
            )
    robot = ref["section_3_4_2_rotating_robot"]
    if "robot-sdql" in results:
        rows = results["robot-sdql"]["seeds"]
        table = robot["table_3_4_V_T"]
        doc.h(2, "Table 3.4: robot-sdql")
        _value_table(doc, table, rows)
        succ = [r["success"] for r in rows]
        doc.p(
            f"Best T: dissertation {table['best_T']} s, sdql {[r['best_T'] for r in rows]}; "
            f"Monte Carlo success: dissertation {robot['monte_carlo_success_pct']['SDQL_at_best_T']}%, "
            f"sdql {_spread(succ)}."
        )
        _run_figures(doc, rows[0]["folder"], "robot-sdql", out, "robot-sdql, greedy at its best T")
        ok = sum(r["best_T"] > 0.01 and 0.75 <= r["success"] <= 0.95 for r in rows)
        checks.add(
            "Robot SDQL picks a non-minimal T with ≈ 85% success (Table 3.4)",
            ok,
            len(rows),
            _DIAG["robot"],
        )
    if "robot-qlearning-0.05" in results:
        rows = results["robot-qlearning-0.05"]["seeds"]
        at5 = [r["success_by_T"].get("0.05") for r in rows]
        at8 = [r["success_by_T"].get("0.08") for r in rows]
        mc = robot["monte_carlo_success_pct"]
        doc.h(2, "§3.4.2: Q-learning at a fixed T = 0.05 s")
        doc.table(
            ["run at", "dissertation", "sdql"],
            [
                ["0.05 s", f"{mc['Q_learning_trained_T0.05_run_at_0.05']}%", _spread(at5)],
                ["0.08 s", f"{mc['Q_learning_trained_T0.05_run_at_0.08']}%", _spread(at8)],
            ],
        )
        ok = sum(b < a - 0.05 for a, b in zip(at5, at8, strict=True))
        checks.add(
            "Fixed-T Q-learning degrades at a longer T (§3.4.2)", ok, len(rows), _DIAG["degrade"]
        )
    if "reward-shaping-study" in results:
        study = results["reward-shaping-study"]
        t31 = ref["section_3_3_reward_shaping"]
        doc.h(2, "Table 3.1: reward shaping")
        none = study.get("none", {}).get("success_by_T", {})
        doc.table(
            ["T (s)", "dissertation success", "sdql success (f = 1)"],
            [
                [t, f"{s}%", _spread(none.get(f"{t:g}", []))]
                for t, s in zip(
                    t31["table_3_1_success_by_T_2d_robot"]["T"],
                    t31["table_3_1_success_by_T_2d_robot"]["success_pct"],
                    strict=True,
                )
            ],
        )
        labels = {"none": "1", "linear": "T", "square": "T^2", "cube": "T^3", "exp": "e^T"}
        doc.table(
            ["f(T)", "dissertation T", "sdql T per seed"],
            [
                [labels[k], t31["table_3_1_T_chosen_by_f"][labels[k]], v["best_T"]]
                for k, v in study.items()
            ],
        )
        n = len(study.get("none", {}).get("best_T", []))
        falls = (
            sum(none["0.1"][i] < none["0.01"][i] for i in range(n))
            if "0.1" in none and "0.01" in none
            else 0
        )
        checks.add(
            "Success falls with T and the chosen T grows from f = 1 to T³ (Table 3.1)",
            falls,
            n,
            _DIAG["shaping"],
        )

    # ---------------- Chapter 4
    s41 = ref["section_4_3_1_fodl"]
    s42 = ref["section_4_3_2_sodl"]
    s43 = ref["section_4_3_3_multiple_states"]
    dyn_cases = [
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
    rows_out = []
    for name, table, state, truth, theirs in dyn_cases:
        if name not in results:
            continue
        seeds = results[name]["seeds"]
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
        mode, n = _mode(ours)
        rows_out.append(
            [f"Table {table}", state, truth, theirs, f"{mode} ({n}/{len(ours)})", refined[0], ls[0]]
        )
        checks.add(
            f"Dynamics recovered: {name}, {state} (Table {table})",
            sum(json.dumps(o) == json.dumps(truth) for o in ours),
            len(ours),
            _DIAG["dynamics"],
        )
    if rows_out:
        doc.h(2, "Tables 4.1–4.6: dynamics learning")
        doc.table(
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
        for name in dict.fromkeys(case[0] for case in dyn_cases):
            if name in results:
                _run_figures(doc, results[name]["seeds"][0]["folder"], name, out, name)
    ranges = ref["section_4_4_sample_time_ranges"]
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
        doc.h(2, f"Tables 4.7–4.12: {name}")
        agree = total = 0
        for tname in tables:
            key = "_".join(tname.split("_")[:3])
            theirs = dict(
                zip(
                    (f"{t:g}" for t in ranges[tname]["T"]),
                    ranges[tname]["argmax_tau" if truth == 0.2 else "argmax_omega_zeta"],
                    strict=True,
                )
            )
            for hold in ("exact", "rounded"):
                ours = results[name].get(f"{hold}/{key}")
                if not ours:
                    continue
                rows = []
                for t, values in ours.items():
                    mode, n = _mode(values)
                    rows.append([t, theirs.get(t, "—"), f"{mode} ({n}/{len(values)})"])
                    if hold == "exact":
                        agree += sum(json.dumps(v) == json.dumps(truth) for v in values)
                        total += len(values)
                number = key.split("_", 1)[1].replace("_", ".")
                doc.h(3, f"Table {number} ({hold} hold)")
                doc.table(["T (s)", "dissertation argmax", "sdql argmax (seeds)"], rows)
        checks.add(
            f"Accurate over the sample-time range ({name}, exact hold)",
            agree,
            total,
            _DIAG["ranges"],
        )

    # ---------------- Chapter 5
    ch5 = results.get("chapter_5", {})
    if ch5:
        their = ref["chapter_5_multiagent"]
        doc.h(2, "Tables 5.3–5.20: multiagent missions")
        rows = []
        for name, row in ch5.items():
            kind, sim = name.split("-")
            reference = their[kind][sim]["assignment"]
            ms = row["makespan"]
            sm = row["sum"]
            rows.append(
                [
                    name,
                    reference,
                    ms[0]["assignment"],
                    sm[0]["assignment"],
                    _spread([r["makespan_predicted"] for r in ms]),
                    _spread([r["mission_time_simulated"] for r in ms]),
                    their[kind][sim].get("mission_time_s", "—"),
                ]
            )
            match = sum(r["assignment"] == reference for r in ms) + sum(
                r["assignment"] == reference for r in sm
            )
            checks.add(
                f"{name}: assignment as the dissertation's (makespan and sum runs)",
                match,
                len(ms) + len(sm),
                _assignment_diagnosis(name),
            )
            reached = sum(
                all(t is not None and t <= 30.0 for t in r["arrivals"].values()) for r in ms
            )
            checks.add(
                f"{name}: every goal reached within 30 s",
                reached,
                len(ms),
                "an agent's policy and the pursuit fallback both failed from its start",
            )
            allocation = row.get("_figures")
            if allocation is not None:
                figures = allocation.plot()
                png = _png(figures.pop("paths"))
                for unused in figures.values():
                    _close(unused)
                _io.atomic_write_bytes(out / f"{name}-paths.png", png)
                doc.image(f"{name}-paths.png", png, f"{name}: paths (makespan, seed 0)")
        doc.table(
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

    # ---------------- Beyond the dissertation: the choice of T against ground truth
    if "workable-range" in results:
        _workable_section(doc, results["workable-range"], out)

    # The summary goes first: what reproduces and what does not, from the checklist.
    held = [r[0] for r in checks.rows if r[2] == "holds"]
    not_held = [r for r in checks.rows if r[2] != "holds"]
    summary = _Doc()
    summary.h(2, "Summary")
    summary.p(f"{len(held)} of {len(checks.rows)} checked claims hold on every seed.")
    if not_held:
        summary.table(
            ["does not hold on every seed", "seeds agreeing", "why"],
            [[r[0], r[1], r[3]] for r in not_held],
        )
    doc.blocks[2:2] = summary.blocks
    doc.h(2, "Checklist of the dissertation's claims")
    doc.table(
        ["claim", "seeds agreeing", "verdict", "diagnosis where it does not hold"], checks.rows
    )
    return doc


def _workable_section(doc: _Doc, systems: dict[str, Any], out: Path) -> None:
    """Range study, value rule and workable rule side by side, per system."""
    from sdql.experiments.workable_study import plot

    doc.h(2, "Beyond the dissertation: the workable range of T")
    doc.p(
        "Alg. 3.1 reports argmax V_T, f(T) times the average reward per decision, which is not "
        "the largest T that still controls the system. Here the ground truth is fixed-T "
        "Q-learning at each candidate (its greedy success per seed; the largest T whose median "
        "reaches 0.95 is the largest workable one), beside the T the value rule (Alg. 3.1) and "
        "sdql's workable rule (sdql.selection = 'workable') pick on the same seeds; a pick "
        "meets the target when its greedy success is at least 0.95 less its interval's "
        "half-width."
    )
    for system, r in systems.items():
        largest = r["largest_workable"]
        doc.h(3, f"{system}")
        median = r["range"]["median_success"]
        doc.table(
            ["T (s)", "fixed-T success, median [min, max]", "workable"],
            [
                [t, _spread(per_seed), "yes" if m >= r["target"] else ""]
                for t, per_seed, m in zip(
                    r["sample_times"], r["range"]["success"], median, strict=True
                )
            ],
        )
        rows = []
        for rule in ("value", "workable"):
            picks = r["rules"][rule]
            rows.append(
                [
                    rule,
                    [p["chosen"] for p in picks["seeds"]],
                    _spread([p["success"] for p in picks["seeds"]]),
                    f"{picks['at_or_next_to_largest_workable']}/{len(picks['seeds'])}",
                    f"{picks['both']}/{len(picks['seeds'])}",
                    f"{picks['mean_episodes']:,.0f}",
                ]
            )
        doc.table(
            [
                "rule",
                "T chosen per seed",
                "success at it",
                "at or next to the largest workable T",
                "and meeting the target",
                "training episodes per seed",
            ],
            rows,
        )
        doc.p(
            f"Largest workable T: {'none' if largest is None else f'{largest:g} s'}; the range "
            f"study used {r['range_episodes'] // max(1, r['range']['seeds']):,} episodes per seed."
        )
        fig = plot(r)
        png = _png(fig)
        _io.atomic_write_bytes(out / f"{system}-workable-range.png", png)
        doc.image(
            f"{system}-workable-range.png",
            png,
            f"{system}: success against T, and each rule's pick",
        )


def write(results: dict[str, Any], out: Path) -> dict[str, Path]:
    """Write ``report.md`` and ``report.html`` (and the figures) into ``out``, the folder
    :func:`sdql.reproduce.reproduce` wrote (run folders are read relative to it)."""
    out.mkdir(parents=True, exist_ok=True)
    doc = build(results, out)
    _io.atomic_write_text(out / "report.md", doc.markdown())
    _io.atomic_write_text(out / "report.html", doc.html())
    return {"markdown": out / "report.md", "html": out / "report.html"}
