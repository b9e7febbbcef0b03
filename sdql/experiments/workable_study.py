"""The choice of T judged against the ground truth: range study, value rule, workable rule.

For one config and one candidate set, over the same seeds:

* the **range study** (:mod:`sdql.experiments.range_study`): fixed-T Q-learning at every
  candidate, ``learning.episodes`` each, and the largest T whose median greedy success
  reaches the target;
* the **value rule** (Alg. 3.1): one SDQL run per seed over all candidates, with the
  same episodes, reporting argmax V_T;
* the **workable rule** (``sdql.selection = "workable"``): one run per seed, each
  candidate allowed the same episodes, reporting the largest workable T.

Every run goes through the sweep machinery (any backend, resumable) and the result
says per seed what each rule chose, the greedy success there, and the episodes used.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sdql.distribute import Backend
from sdql.errors import RunsFailed
from sdql.experiments import range_study as rs
from sdql.experiments import runner
from sdql.experiments.sweep import RunSpec, check_folders, plan, run

RULES = ("value", "workable")


def plan_rules(
    source: str,
    sample_times: Sequence[float],
    seeds: int,
    overrides: list[str],
    out: Path,
    prefix: str = "",
) -> list[RunSpec]:
    """One run per rule and seed over all the candidates (the seeds of the range study)."""
    times = "[" + ", ".join(repr(float(t)) for t in sample_times) + "]"
    specs: list[RunSpec] = []
    for rule in RULES:
        specs += plan(
            source,
            [],
            seeds,
            [*overrides, f"sdql.sample_times={times}", f"sdql.selection={rule}"],
            out,
            f"{prefix}{rule}/",
            figures=False,
            extra={"rule": rule},
        )
    return specs


def plan_study(
    source: str,
    sample_times: Sequence[float],
    seeds: int,
    out: Path,
    overrides: list[str] | None = None,
    target: float = rs.DEFAULT_TARGET,
) -> tuple[list[RunSpec], list[RunSpec]]:
    """The range study's runs (under ``out/range``) and the rules' (under ``out/rules``)."""
    extra = [*(overrides or []), f"sdql.success_target={target}"]
    range_specs, times = rs.plan_range(source, sample_times, seeds, None, extra, out / "range")
    rule_specs = plan_rules(source, times, seeds, extra, out / "rules")
    return range_specs, rule_specs


def compare(
    source: str,
    sample_times: Sequence[float],
    seeds: int,
    out: Path,
    backend: Backend,
    overrides: list[str] | None = None,
    target: float = rs.DEFAULT_TARGET,
) -> dict[str, Any]:
    """Run the range study and both rules into ``out``; return :func:`collect`'s figures."""
    range_specs, rule_specs = plan_study(source, sample_times, seeds, out, overrides, target)
    check_folders([*range_specs, *rule_specs])
    # One sweep table per part, so each resumes and reads back on its own.
    for part, part_specs in (("range", range_specs), ("rules", rule_specs)):
        folder = out / part
        rows = run(part_specs, folder, backend, None, {"study": f"workable {part}"})
        failed = [row for row in rows if row["status"] != "ok"]
        if failed:
            first = f"{failed[0]['run']}: {failed[0]['error']}"
            raise RunsFailed(len(failed), len(rows), first, str(folder / "sweep.csv"))
    result = collect(range_specs, rule_specs, target)
    rs.write(study_of(result), out / "range")
    return result


def study_of(result: dict[str, Any]) -> rs.RangeStudy:
    """The range study inside a :func:`collect` result."""
    r = result["range"]
    study = rs.RangeStudy(r["config"], r["sample_times"], r["seeds"], r["target"], r["episodes"])
    study.rows = list(r["runs"])
    return study


def collect(
    range_specs: list[RunSpec], rule_specs: list[RunSpec], target: float = rs.DEFAULT_TARGET
) -> dict[str, Any]:
    """Per seed: the ground truth, what each rule chose, its success and its episodes."""
    first = range_specs[0].config
    times = sorted({spec.config["sdql"]["sample_times"][0] for spec in range_specs})
    seeds = len({spec.labels["seed"] for spec in range_specs})
    study = rs.RangeStudy(first["name"], times, seeds, target, first["learning"]["episodes"])
    study.rows = [rs.row_of(spec) for spec in range_specs]
    chosen: dict[str, list[dict[str, Any]]] = {rule: [] for rule in RULES}
    for spec in rule_specs:
        summary = runner.finished_summary(spec.config, spec.folder)
        if summary is None:
            raise ValueError(f"{spec.folder} holds no finished run")
        best = summary["evaluation"]["best"]
        selection = summary["selection"]
        chosen[spec.extra["rule"]].append(
            {
                "seed": spec.labels["seed"],
                "chosen": summary["best_sample_time"],
                "success": best["success_rate"],
                "success_ci95": best["success_ci95"],
                "episodes": summary["episodes"],
                "check_rollouts": selection.get("check_rollouts", 0),
                "finished": selection.get("finished", True),
            }
        )
    workable = study.largest_workable

    def hit(t: float) -> bool:
        # The largest workable T, or a neighbour of it among the candidates.
        if workable is None:
            return False
        i = times.index(workable)
        return t in times[max(0, i - 1) : i + 2]

    def meets(row: dict[str, Any]) -> bool:
        # Greedy success at the chosen T at least the target less its interval's half-width.
        low, high = row["success_ci95"]
        return bool(row["success"] >= target - (high - low) / 2)

    return {
        "config": study.config,
        "sample_times": times,
        "target": target,
        "episodes_per_run": study.episodes,
        "range": study.to_dict(),
        "largest_workable": workable,
        "range_episodes": study.episodes * len(times) * seeds,
        "rules": {
            rule: {
                "seeds": rows,
                "at_or_next_to_largest_workable": sum(hit(r["chosen"]) for r in rows),
                "meeting_target": sum(meets(r) for r in rows),
                "both": sum(hit(r["chosen"]) and meets(r) for r in rows),
                "mean_episodes": sum(r["episodes"] for r in rows) / len(rows),
            }
            for rule, rows in chosen.items()
        },
    }


def plot(result: dict[str, Any]) -> Any:
    """The range study's figure with each rule's choice per seed marked on it."""
    fig = study_of(result).plot()
    ax = fig.axes[0]
    for rule, marker, colour in (("value", "x", "tab:purple"), ("workable", "o", "tab:green")):
        rows = result["rules"][rule]["seeds"]
        style = {"color": colour} if marker == "x" else {"facecolors": "none", "edgecolors": colour}
        ax.scatter(
            [r["chosen"] for r in rows],
            [r["success"] for r in rows],
            marker=marker,
            s=60,
            zorder=5,
            label=f"{rule} rule's choice",
            **style,
        )
    ax.legend(fontsize=7, loc="lower left")
    return fig
