"""The choice of T judged against the ground truth: range study, value rule, ladder, auto.

For one config, over the same seeds:

* the **range study** (:mod:`sdql.experiments.range_study`): fixed-T Q-learning at every
  point of a grid (fine around the boundary), ``learning.episodes`` each, trained from
  scratch, and the largest T workable by the stated confidence criterion;
* the **value rule** (Alg. 3.1): one SDQL run per seed over a ladder, with the same
  episodes, reporting argmax V_T;
* the **ladder rule** (``sdql.selection = "workable"`` over the ladder) and the **auto
  search** (``sdql.sample_times = "auto"``): one run per seed each, every T allowed the
  episodes of one fixed-T run, each T warm-started from a smaller T's policy.

A choice is scored against the truth on the range study's grid: *exact* when it lies in
the truth's grid cell (at or above the truth, below the next grid point), a *neighbour*
when it lies in the cell just below or just above; the two are counted apart. Every run
goes through the sweep machinery (any backend, resumable).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sdql.distribute import Backend
from sdql.errors import RunsFailed
from sdql.experiments import range_study as rs
from sdql.experiments import runner
from sdql.experiments.config import building
from sdql.experiments.sweep import RunSpec, check_folders, plan, run
from sdql.learn.gym_loop import env_step

RULES = ("value", "workable", "auto")
#: How each rule is asked for, beside the ladder (``{times}``) of the study.
_RULE_OVERRIDES = {
    "value": ["sdql.sample_times={times}", "sdql.selection=value"],
    "workable": ["sdql.sample_times={times}", "sdql.selection=workable"],
    "auto": ["sdql.sample_times=auto", "sdql.selection=workable"],
}


def plan_rules(
    source: str,
    sample_times: Sequence[float],
    seeds: int,
    overrides: list[str],
    out: Path,
    prefix: str = "",
    rules: Sequence[str] = RULES,
    auto_overrides: Sequence[str] = (),
) -> list[RunSpec]:
    """One run per rule and seed (the seeds of the range study)."""
    times = "[" + ", ".join(repr(float(t)) for t in sample_times) + "]"
    specs: list[RunSpec] = []
    for rule in rules:
        asked = [o.format(times=times) for o in _RULE_OVERRIDES[rule]]
        if rule == "auto":
            asked += list(auto_overrides)
        specs += plan(
            source,
            [],
            seeds,
            [*overrides, *asked],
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
    range_times: Sequence[float] | None = None,
    rules: Sequence[str] = RULES,
    auto_overrides: Sequence[str] = (),
) -> tuple[list[RunSpec], list[RunSpec]]:
    """The range study's runs (under ``out/range``, on ``range_times``, by default the
    ladder) and the rules' (under ``out/rules``)."""
    extra = [*(overrides or []), f"sdql.success_target={target}"]
    grid = sample_times if range_times is None else range_times
    range_specs, _ = rs.plan_range(source, grid, seeds, None, extra, out / "range")
    rule_specs = plan_rules(
        source, sorted(sample_times), seeds, extra, out / "rules", "", rules, auto_overrides
    )
    return range_specs, rule_specs


def compare(
    source: str,
    sample_times: Sequence[float],
    seeds: int,
    out: Path,
    backend: Backend,
    overrides: list[str] | None = None,
    target: float = rs.DEFAULT_TARGET,
    range_times: Sequence[float] | None = None,
    rules: Sequence[str] = RULES,
    auto_overrides: Sequence[str] = (),
) -> dict[str, Any]:
    """Run the range study and the rules into ``out``; return :func:`collect`'s figures."""
    range_specs, rule_specs = plan_study(
        source, sample_times, seeds, out, overrides, target, range_times, rules, auto_overrides
    )
    check_folders([*range_specs, *rule_specs])
    # One sweep table per part, so each resumes and reads back on its own.
    for part, part_specs in (("range", range_specs), ("rules", rule_specs)):
        folder = out / part
        rows = run(part_specs, folder, backend, None, {"study": f"workable {part}"})
        failed = [row for row in rows if row["status"] != "ok"]
        if failed:
            first = f"{failed[0]['run']}: {failed[0]['error']}"
            raise RunsFailed(len(failed), len(rows), first, str(folder / "sweep.csv"))
    result = collect(range_specs, rule_specs, target, ladder=sorted(sample_times))
    rs.write(study_of(result), out / "range")
    return result


def study_of(result: dict[str, Any]) -> rs.RangeStudy:
    """The range study inside a :func:`collect` result."""
    r = result["range"]
    study = rs.RangeStudy(r["config"], r["sample_times"], r["seeds"], r["target"], r["episodes"])
    study.confidence = r["confidence"]
    study.rows = list(r["runs"])
    return study


def grid_cell(grid: Sequence[float], t: float) -> int:
    """The index of the largest grid point at or below ``t``; beyond either end the grid
    goes on geometrically with its end ratio (so a T far above the top is cells away)."""
    points = np.asarray(grid, dtype=np.float64)
    # A grid point written to 6 significant digits (0.123377) is the search's T there
    # (0.12337686...; rounding moves it by up to 5e-6 relative): within this slack a T
    # is at the point, not below it. Distinct grid points lie percents apart.
    slack = 1 + 1e-5
    if len(points) > 1 and t > points[-1] * slack:
        ratio = points[-1] / points[-2]
        return len(points) - 1 + int(np.floor(np.log(t / points[-1]) / np.log(ratio) + 1e-9))
    if len(points) > 1 and t * slack < points[0]:
        ratio = points[1] / points[0]
        return int(np.floor(np.log(t / points[0]) / np.log(ratio) + 1e-9))
    return int(np.searchsorted(points, t * slack, side="right")) - 1


def _chosen(spec: RunSpec) -> dict[str, Any]:
    """What one rule's run chose, the success measured there, and what it cost."""
    summary = runner.finished_summary(spec.config, spec.folder)
    if summary is None:
        raise ValueError(f"{spec.folder} holds no finished run")
    best = summary["evaluation"]["best"]
    selection = summary["selection"]
    confirmed = None
    workable = selection.get("largest_workable")
    if workable is not None:
        record = selection["candidates"][f"{workable:g}"]
        confirmed = {k: record[k] for k in ("success", "success_ci95", "rollouts", "lower_bound")}
    return {
        "seed": spec.labels["seed"],
        "chosen": summary["best_sample_time"],
        "success": best["success_rate"],
        "success_ci95": best["success_ci95"],
        "confirmed": confirmed,
        "episodes": summary["episodes"],
        "wall_time_s": summary["wall_time_s"],
        "check_rollouts": selection.get("check_rollouts", 0),
        "finished": selection.get("finished", True),
        "ended": selection.get("ended"),
        "tried": selection.get("tried_in_order"),
    }


def hold_step(config: dict[str, Any]) -> float | None:
    """The length in s of one environment step of a Gymnasium config, whose holds are
    whole steps; None for a built-in plant, which holds any T."""
    if not building.is_gymnasium(config):
        return None
    env = building.make_env(config)
    try:
        return env_step(env, config["system"]["inner_dt"])
    finally:
        env.close()


def collect(
    range_specs: list[RunSpec],
    rule_specs: list[RunSpec],
    target: float = rs.DEFAULT_TARGET,
    ladder: Sequence[float] | None = None,
) -> dict[str, Any]:
    """Per seed: the ground truth, what each rule chose, its success and its episodes."""
    first = range_specs[0].config
    times = sorted({spec.config["sdql"]["sample_times"][0] for spec in range_specs})
    seeds = len({spec.labels["seed"] for spec in range_specs})
    study = rs.RangeStudy(first["name"], times, seeds, target, first["learning"]["episodes"])
    study.confidence = first["sdql"]["confidence"]
    study.rows = [rs.row_of(spec) for spec in range_specs]
    rules = [r for r in RULES if any(s.extra["rule"] == r for s in rule_specs)]
    chosen: dict[str, list[dict[str, Any]]] = {rule: [] for rule in rules}
    for spec in rule_specs:
        chosen[spec.extra["rule"]].append(_chosen(spec))
    range_wall = sum(
        runner.finished_summary(s.config, s.folder)["wall_time_s"]  # type: ignore[index]
        for s in range_specs
    )
    ladder = list(ladder) if ladder is not None else times
    return score(study, chosen, ladder, range_wall, hold_step(first))


def extend(
    result: dict[str, Any],
    rows: Sequence[dict[str, Any]],
    walls: Sequence[float],
    episodes: int,
) -> dict[str, Any]:
    """``result`` (a :func:`collect` result, read back from its JSON) with more fixed-T
    runs added to its range study (``rows`` as :func:`rs.row_of` gives them, trained
    ``episodes`` each in ``walls`` s), and the truth and every rule's score worked out
    again on the wider grid. The rules' picks are kept as they were.

    The added runs must have the study's episodes and run seeds (the same seeds, so a
    grid point differs from the others by its T alone), at grid points not in it yet;
    anything else is refused with ``ValueError``."""
    study = study_of(result)
    run_seeds = {r["seed"]: r["run_seed"] for r in study.rows}
    if episodes != study.episodes:
        raise ValueError(
            f"the added runs trained {episodes} episodes, the study's {study.episodes}"
        )
    for row in rows:
        t, seed = row["sample_time"], row["seed"]
        if t in study.sample_times:
            raise ValueError(f"T = {t:g} is in the range study already")
        if run_seeds.get(seed) != row["run_seed"]:
            raise ValueError(
                f"T = {t:g}, seed {seed}: run seed {row['run_seed']} is not the study's"
            )
    added = sorted({r["sample_time"] for r in rows})
    for t in added:
        if sorted(r["seed"] for r in rows if r["sample_time"] == t) != list(range(study.seeds)):
            raise ValueError(f"T = {t:g} needs one run per seed 0-{study.seeds - 1}")
    study.rows += list(rows)
    study.sample_times = sorted([*study.sample_times, *added])
    chosen = {rule: picks["seeds"] for rule, picks in result["rules"].items()}
    wall = result["range_wall_time_s"] + sum(walls)
    wider = score(study, chosen, result["ladder"], wall, result.get("hold_step"))
    # Said on the page: these points were run after the rules, whose picks are stored.
    wider["added_later"] = sorted([*result.get("added_later", []), *added])
    return wider


def score(
    study: rs.RangeStudy,
    chosen: dict[str, list[dict[str, Any]]],
    ladder: Sequence[float],
    range_wall: float,
    step: float | None,
) -> dict[str, Any]:
    """The truth of ``study`` and each rule's picks ``chosen`` scored against it."""
    times, target = study.sample_times, study.target
    truth = study.largest_workable
    truth_cell = None if truth is None else times.index(truth)

    def distance(t: float) -> int | None:
        return None if truth_cell is None else abs(grid_cell(times, t) - truth_cell)

    def meets(row: dict[str, Any]) -> bool:
        # Greedy success at the chosen T at least the target less its interval's half-width.
        low, high = row["success_ci95"]
        return bool(row["success"] >= target - (high - low) / 2)

    return {
        "config": study.config,
        "sample_times": times,
        "ladder": list(ladder),
        "target": target,
        "confidence": study.confidence,
        "episodes_per_run": study.episodes,
        # One environment step in s (holds are whole steps), None for a built-in plant.
        "hold_step": step,
        "range": study.to_dict(),
        "largest_workable": truth,
        "range_episodes": study.episodes * len(times) * study.seeds,
        "range_wall_time_s": range_wall,
        "rules": {
            rule: {
                "seeds": rows,
                "exact": sum(distance(r["chosen"]) == 0 for r in rows),
                "neighbour": sum(distance(r["chosen"]) == 1 for r in rows),
                "meeting_target": sum(meets(r) for r in rows),
                "mean_episodes": sum(r["episodes"] for r in rows) / len(rows),
                "mean_wall_time_s": sum(r["wall_time_s"] for r in rows) / len(rows),
            }
            for rule, rows in chosen.items()
        },
    }


_MARKS = {
    "value": ("x", "tab:purple"),
    "workable": ("o", "tab:green"),
    "auto": ("s", "tab:blue"),
}


def plot(result: dict[str, Any]) -> Any:
    """The range study's figure with each rule's choice per seed marked on it."""
    fig = study_of(result).plot(step=result.get("hold_step"))
    ax = fig.axes[0]
    for rule, picks in result["rules"].items():
        marker, colour = _MARKS[rule]
        rows = picks["seeds"]
        style = {"color": colour} if marker == "x" else {"facecolors": "none", "edgecolors": colour}
        ax.scatter(
            [r["chosen"] for r in rows],
            [r["success"] for r in rows],
            marker=marker,
            s=60,
            zorder=5,
            label=f"{rule}'s choice",
            **style,
        )
    ax.legend(fontsize=7, loc="lower left")
    return fig
