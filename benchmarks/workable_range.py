"""Does SDQL find the largest workable sample time? Five systems, 5 seeds, against ground truth.

For each system, over the same seeds: a range study on a grid fine around the boundary
(fixed-T Q-learning from scratch at every grid point; the truth is the largest T whose
median one-sided lower bound of greedy success reaches the target at the stated
confidence), the ladder rule (``sdql.selection = "workable"`` over a ladder), the auto
search (``sdql.sample_times = "auto"``) and, on the compiled plants, the value rule of
Alg. 3.1 (:mod:`sdql.experiments.workable_study`). Writes ``docs/workable-range.md``, its
figures under ``docs/workable-range/`` and ``docs/workable-range.json``; every number in
them comes from the runs under ``--out`` (re-running reads finished runs back).

Also measured (a benchmark, not a timed test): training episodes and wall time of the
auto search against a 10-candidate ladder and against ``sdql range`` over those 10
candidates, on the pendulum (``--bench``).

Usage::

    python benchmarks/workable_range.py [--seeds 5] [--out runs/workable-range]
        [--docs docs] [--workers N] [--systems pendulum,robot,...] [--bench]
        [--finished-only | --render-only | --extend]

Systems not named in ``--systems`` keep the results stored in ``DOCS/workable-range.json``;
``--render-only`` writes the page again from that file, ``--extend`` runs only the grid
points a stored range study lacks (same seeds and settings) and scores the rules again.
"""

from __future__ import annotations

import argparse
import io
import itertools
import json
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from sdql import _io
from sdql.distribute import make_backend
from sdql.experiments import config as cfg
from sdql.experiments import range_study as rs
from sdql.experiments import runner
from sdql.experiments import workable_study as ws
from sdql.progress import plural


def _steps(dt: float, holds: list[int]) -> list[float]:
    return [round(dt * k, 10) for k in holds]


DOCS = Path(__file__).resolve().parents[1] / "docs"


def _lunar_target() -> str:
    """Why LunarLander's target is below 95%: the landing success one frame reached in
    ``docs/network-q.json`` (every seed and budget of sdql's config)."""
    runs = json.loads((DOCS / "network-q.json").read_text("utf-8"))["lunarlander"]["runs"]
    rates = [b["evaluation"]["success"] for r in runs["sdql"] for b in r["budgets"]]
    return (
        f"at one frame per decision, the network's landing success on {len(runs['sdql'])} "
        f"seeds at 1e5 to 3e5 steps was {100 * min(rates):.0f}% to {100 * max(rates):.0f}% "
        "([network-q.md](network-q.md)), so at 95% no hold would be workable"
    )


#: Per system: config, ladder, fine grid around the boundary, rules, extra overrides.
SYSTEMS: dict[str, dict[str, Any]] = {
    "pendulum": {
        "config": "pendulum-constant",
        "ladder": [round(0.03 * k, 10) for k in range(1, 11)],
        "grid": [0.18, 0.2, 0.22, 0.24, 0.26, 0.28, 0.3, 0.33],
        "rules": ws.RULES,
    },
    "robot": {
        "config": "robot-sdql",
        "ladder": [0.05, 0.1, 0.2, 0.3, 0.5, 0.8, 1.2, 2.0],
        "grid": [0.72, 0.8, 0.88, 0.96, 1.04, 1.12, 1.2, 1.32],
        "rules": ws.RULES,
    },
    "double-integrator": {
        "config": "examples/double_integrator.toml",
        "ladder": [0.05, 0.1, 0.2, 0.4, 0.8],
        "grid": [0.36, 0.4, 0.44, 0.48, 0.52, 0.56, 0.6, 0.66, 0.72, 0.8],
        "rules": ws.RULES,
    },
    "mountaincar": {
        "config": "mountaincar-v0",
        "ladder": [1.0, 2.0, 4.0, 8.0, 16.0, 32.0],
        # Above 32 steps too, where the warm-started searches confirm holds (45-54); 48
        # keeps the points next to the from-scratch truth (50) within 10%.
        "grid": _steps(1.0, [16, 17, 18, 20, 22, 24, 26, 28, 30, 32, 36, 40, 45, 48, 50, 54, 60]),
        "rules": ("workable", "auto"),
        "earlier_differs": "the same seeds and grid, initial states from another generator",
        # The compiled twin: MountainCar-v0 bit for bit (tests/test_twins.py), ~100× faster.
        "overrides": ["system.compiled=true"],
    },
    "cartpole": {
        "config": "cartpole-v1",
        "ladder": _steps(0.02, list(range(1, 11))),
        "grid": _steps(0.02, [1, 2, 3]),
        "rules": ("workable", "auto"),
    },
    "quadrotor": {
        "config": "quadrotor-network",
        # The auto search alone (its lattice is its own); the ladder is network-holds'.
        "ladder": [0.01, 0.02, 0.04, 0.08],
        # The auto search's own lattice (2^(1/8) apart, 9% steps) from its lowest pick at
        # 4,000 episodes (0.0734 s) past the first T that 12,000 episodes from scratch did
        # not make workable (0.113 s).
        "grid": [0.0733603, 0.08, 0.0872406, 0.0951366, 0.103747, 0.113137, 0.123377],
        "rules": ("auto",),
        # Every run stops at its first confirmed check (range_study._fixed_t_rule). At
        # 4,000 episodes per T (network-holds' budget) the truth came out at 0.053 s while
        # every search confirmed 0.073 s to 0.113 s, and from scratch 12,000 episodes made
        # 0.08 s and 0.095 s workable on every seed: the truth there was short of
        # episodes, not of control. Here one fixed-T run has 12,000 and a search 36,000.
        "overrides": ["learning.episodes=12000"],
        # What the earlier measurement (kept in the JSON) did otherwise.
        "earlier_differs": "the same seeds",
        # Is 12,000 enough? The first two points past the truth from scratch with a whole
        # search's 36,000 episodes (--budget-check).
        "budget_check": {"times": [0.113137, 0.123377], "episodes": 36000},
    },
    "lunarlander": {
        "config": "lunarlander-v3-network",
        "ladder": _steps(0.02, [1, 2, 4, 8]),
        # A trial of the auto search on seed 0 (the overrides below) confirmed 7 frames and
        # not 8; every frame around there, 2 and 10 for the ends (9 added with --extend
        # when the truth came out at 8).
        "grid": _steps(0.02, [2, 4, 5, 6, 7, 8, 9, 10]),
        "rules": ("auto",),
        # A landing (the lander at rest) on half the episodes, not 95% (why: the page says,
        # from docs/network-q.json).
        "target": 0.5,
        "target_reason": _lunar_target,
        # Checks every 25 episodes of the config's 550 (3e5 steps at one frame), on 50
        # rollouts, confirmed on 100; 200 final rollouts (an episode is up to 1,000 frames).
        "overrides": [
            "sdql.check_every=25",
            "sdql.check_episodes=50",
            "sdql.confirm_episodes=100",
            "evaluation.episodes=200",
        ],
    },
}
EVALUATION = ["evaluation.episodes=500"]


def _extra(s: dict[str, Any]) -> list[str]:
    """The overrides of every run of system ``s``: the evaluation, then its own."""
    return [*EVALUATION, *s.get("overrides", [])]


def _rollouts(name: str | None) -> int:
    """The final evaluation's rollouts of system ``name`` (None: the default's)."""
    extra = EVALUATION if name not in SYSTEMS else _extra(SYSTEMS[name])
    asked = [o.split("=", 1)[1] for o in extra if o.startswith("evaluation.episodes=")]
    return int(asked[-1])


def budget_check(name: str, r: dict[str, Any], out: Path, backend: Any) -> dict[str, Any]:
    """Fixed-T runs from scratch at ``SYSTEMS[name]["budget_check"]["times"]`` with its
    episodes (a whole search's budget, not one run's), on the range study's seeds: is
    the from-scratch truth short of the searches' picks for want of episodes?"""
    s, check = SYSTEMS[name], SYSTEMS[name]["budget_check"]
    extra = [*_extra(s), f"sdql.success_target={r['target']}"]
    specs, _ = rs.plan_range(
        s["config"], check["times"], r["range"]["seeds"], check["episodes"], extra,
        out / name / "budget-check",
    )  # fmt: skip
    ws.check_folders(specs)
    ws.run(specs, out / name / "budget-check", backend, None, {"study": "budget check"})
    rows = [rs.row_of(x) for x in specs]
    return {**r, "budget_check": {"episodes": check["episodes"], "runs": rows}}


def _budget_note(r: dict[str, Any], hold: Any) -> list[str]:
    """The budget check's sentence (:func:`budget_check`), from its runs."""
    check = r.get("budget_check")
    if check is None:
        return []
    # The range study's own criterion (median one-sided lower bound) over the check's runs.
    times = sorted({x["sample_time"] for x in check["runs"]})
    study = rs.RangeStudy(r["config"], times, r["range"]["seeds"], r["target"], check["episodes"])
    study.confidence, study.rows = r["confidence"], list(check["runs"])
    parts = []
    for t, ok in zip(times, study.workable, strict=True):
        runs = sorted((x for x in check["runs"] if x["sample_time"] == t), key=lambda x: x["seed"])
        cells = ", ".join(f"{100 * x['success']:.1f}%" for x in runs)
        parts.append(f"at {hold(t)}, {cells} ({'workable' if ok else 'not workable'})")
    return [
        f"Budget check: the same fixed-T runs from scratch with a whole search's "
        f"{check['episodes']:,} episodes instead of one run's {r['episodes_per_run']:,}, on "
        f"the same seeds: {'; '.join(parts)}.{_budget_truth(r, check, hold)}",
        "",
    ]


def _within(rule: str, exact: int, neighbour: int, n: int) -> str:
    """A rule's score in words: within one grid step, and how many of those exact."""
    return f"{rule} within one grid step on {exact + neighbour}/{n} ({exact} exact)"


def _budget_truth(r: dict[str, Any], check: dict[str, Any], hold: Any) -> str:
    """The truth and the rules' scores with the budget check's runs read in place of the
    range study's at the grid points both have (the others keep one run's episodes)."""
    checked = {x["sample_time"] for x in check["runs"]}
    if not checked <= set(r["sample_times"]):
        return ""
    study = ws.study_of(r)
    study.rows = [x for x in study.rows if x["sample_time"] not in checked] + check["runs"]
    chosen = {rule: v["seeds"] for rule, v in r["rules"].items()}
    scored = ws.score(study, chosen, r["ladder"], r["range_wall_time_s"], r["hold_step"])
    truth = scored["largest_workable"]
    if truth is None:
        return " Read in place of the range study's runs there, no grid point is workable."
    scores = [
        _within(rule, v["exact"], v["neighbour"], len(v["seeds"]))
        for rule, v in scored["rules"].items()
    ]
    return (
        f" Read in place of the range study's runs at {', '.join(hold(t) for t in sorted(checked))}"
        f" (the other grid points keep their {r['episodes_per_run']:,} episodes), the largest "
        f"workable T is {hold(truth)}: {'; '.join(scores)}."
    )


def finished_only(name: str, seeds: int, out: Path) -> dict[str, Any] | None:
    """:func:`ws.collect` over the runs of ``name`` that have finished, without running
    any: the grid points every seed finished, and each rule's finished seeds."""
    s = SYSTEMS[name]
    target = s.get("target", rs.DEFAULT_TARGET)
    range_specs, rule_specs = ws.plan_study(
        s["config"], s["ladder"], seeds, out / name, _extra(s), target,
        range_times=s["grid"], rules=s["rules"],
    )  # fmt: skip

    def done(spec: Any) -> bool:
        return runner.finished_summary(spec.config, spec.folder) is not None

    complete = {
        t
        for t in s["grid"]
        if all(done(x) for x in range_specs if x.config["sdql"]["sample_times"][0] == t)
    }
    range_specs = [x for x in range_specs if x.config["sdql"]["sample_times"][0] in complete]
    rule_specs = [x for x in rule_specs if done(x)]
    if not range_specs or not rule_specs:
        return None
    return ws.collect(range_specs, rule_specs, target, ladder=sorted(s["ladder"]))


def bench(out: Path, seeds: int, backend: Any, result: dict[str, Any]) -> dict[str, Any]:
    """Episodes and training wall time per seed: auto, the 10-candidate ladder, and
    ``sdql range`` over the ladder's candidates (on the pendulum)."""
    system = SYSTEMS["pendulum"]
    specs, _ = rs.plan_range(system["config"], system["ladder"], seeds, None, EVALUATION, out)
    ws.check_folders(specs)
    ws.run(specs, out, backend, None, {"study": "bench range"})
    walls = [runner.finished_summary(s.config, s.folder)["wall_time_s"] for s in specs]  # type: ignore[index]
    rows = {
        rule: {
            "episodes": result["rules"][rule]["mean_episodes"],
            "wall_time_s": result["rules"][rule]["mean_wall_time_s"],
        }
        for rule in ("auto", "workable")
    }
    rows["range"] = {
        "episodes": sum(s.config["learning"]["episodes"] for s in specs) / seeds,
        "wall_time_s": sum(walls) / seeds,
    }
    return {"config": system["config"], "ladder": system["ladder"], "per_seed": rows}


def _cell(x: dict[str, Any]) -> str:
    return f"{100 * x['success']:.1f}% ({100 * x['success_ci95'][0]:.0f}–{100 * x['success_ci95'][1]:.0f})"


def hold_text(step: float | None) -> Any:
    """How a T reads with its unit: in s on a built-in plant (``step`` None), in whole
    environment steps on a Gymnasium env (one step is ``step`` s)."""
    if step is None:
        return lambda t: f"{t:g} s"
    return lambda t: plural(round(t / step), "step")


def _spacing_note(times: list[float], planned: list[float], hold: Any) -> list[str]:
    """A sentence when the grid measured is coarser than planned (runs unfinished)."""
    widest = max((b / a for a, b in itertools.pairwise(times)), default=1.0)
    left_out = [t for t in planned if t not in times]
    if not left_out:
        return []
    return [
        f"Grid points {', '.join(hold(t) for t in left_out)} had not finished for every "
        f"seed and are left out; adjacent grid points are up to {100 * (widest - 1):.0f}% apart.",
        "",
    ]


def _added_note(r: dict[str, Any], hold: Any) -> list[str]:
    """A sentence naming the grid points added to a stored study (``--extend``)."""
    added = r.get("added_later")
    if not added:
        return []
    return [
        f"Grid points {', '.join(hold(t) for t in added)} were added to the stored range "
        "study later (`--extend`: the same seeds, episodes and criterion); the rules' "
        "runs were not repeated, their stored picks are scored against the wider grid.",
        "",
    ]


def _truth_spacing(r: dict[str, Any], hold: Any) -> list[str]:
    """How far apart the grid points next to the truth are (the issue asks for <= 10%),
    and why when whole environment steps cannot be that close."""
    times, truth, step = r["sample_times"], r["largest_workable"], r.get("hold_step")
    if truth is None:
        return []
    i = times.index(truth)
    gaps = [(a, b) for a, b in itertools.pairwise(times[max(i - 1, 0) : i + 2])]
    parts = [f"{hold(a)} to {hold(b)}: {100 * (b / a - 1):.0f}%" for a, b in gaps]
    line = f"Spacing of the grid next to the truth: {'; '.join(parts)}."
    if any(b / a > 1.1 + 1e-9 for a, b in gaps):
        line += " That is more than 10%"
        if step is not None and all(
            round((b - a) / step) == 1 for a, b in gaps if b / a > 1.1 + 1e-9
        ):
            line += (
                ": holds are whole environment steps and these points are one step apart, "
                "the finest grid there is, so 10% spacing cannot hold at so few steps"
            )
        line += "."
    return [line, ""]


def _gaps_below(r: dict[str, Any], hold: Any) -> list[str]:
    """A sentence naming the grid points below the truth that are not workable (success
    is then not monotone in T, and the truth is the largest workable point, not the
    end of a workable range)."""
    truth = r["largest_workable"]
    if truth is None:
        return []
    below = [
        t
        for t, ok in zip(r["sample_times"], r["range"]["workable"], strict=True)
        if t < truth and not ok
    ]
    if not below:
        return []
    return [
        f"Not workable below the truth: {', '.join(hold(t) for t in below)}; from scratch, "
        "success is not monotone in T on this grid.",
        "",
    ]


def _earlier(r: dict[str, Any]) -> dict[str, Any]:
    """What a stored result measured, kept when its system is measured again another way."""
    return {
        "overrides": r.get("overrides", []),
        "grid": r["sample_times"],
        "largest_workable": r["largest_workable"],
        "seeds": r["range"]["seeds"],
        "rules": {
            rule: {"exact": v["exact"], "neighbour": v["neighbour"], "n": len(v["seeds"])}
            for rule, v in r["rules"].items()
        },
    }


def _is_network(name: str) -> bool:
    """Whether system ``name`` runs a ``[network]`` config."""
    return name in SYSTEMS and "network" in cfg.load_raw(SYSTEMS[name]["config"])


def _network_note(network: bool) -> list[str]:
    """On a ``[network]`` config, how its range runs train (range_study._fixed_t_rule)."""
    if not network:
        return []
    return [
        "On the network, each range run trains its T from scratch as the search trains one "
        "candidate: a screening check every `sdql.check_every` episodes, and the first check "
        "its confirmation accepts ends the run with that network (its episodes are spent "
        "otherwise); the final evaluation is of that network.",
        "",
    ]


def _target_note(name: str, r: dict[str, Any]) -> list[str]:
    """A sentence when a system's target is not the page's, with its reason."""
    if r["target"] == rs.DEFAULT_TARGET:
        return []
    reason = SYSTEMS.get(name, {}).get("target_reason")
    why = f": {reason()}" if reason is not None else ""
    return [f"The target here is greedy success >= {r['target']:g}{why}.", ""]


def _overrides_note(name: str, r: dict[str, Any], hold: Any) -> list[str]:
    lines = []
    if r.get("overrides"):
        lines.append(f"Every run here with `{'`, `'.join(r['overrides'])}`.")
    e = r.get("earlier")
    if e is not None:
        how = f"`{'`, `'.join(e['overrides'])}`" if e["overrides"] else "the config as shipped"
        truth = "none" if e["largest_workable"] is None else hold(e["largest_workable"])
        scores = "; ".join(
            _within(rule, v["exact"], v["neighbour"], v["n"]) for rule, v in e["rules"].items()
        )
        # Stored before the grid was kept: the system's own words say whether it differed.
        grid = e.get("grid", r["sample_times"])
        about = [f"{e['seeds']} seeds", SYSTEMS.get(name, {}).get("earlier_differs", "")]
        if grid != r["sample_times"]:
            about.append(f"grid {hold(grid[0])} to {hold(grid[-1])}")
        lines.append(
            f"An earlier measurement with {how} ({', '.join(a for a in about if a)}) found "
            f"the truth at {truth}; {scores}."
        )
    return [*lines, ""] if lines else []


def system_markdown(name: str, r: dict[str, Any]) -> list[str]:
    times, seeds, step = r["sample_times"], r["range"]["seeds"], r.get("hold_step")
    network = _is_network(name)
    hold = hold_text(step)
    bare = rs.hold_label(step)
    unit = "s" if step is None else "steps"
    truth = "none" if r["largest_workable"] is None else hold(r["largest_workable"])
    per_run = r["episodes_per_run"]
    where = (
        ""
        if step is None
        else f" Holds are whole environment steps; one step is {step:g} s of the config's T."
    )
    lines = [
        f"## {name}: `{r['config']}`",
        "",
        (
            f"Ladder {', '.join(bare(t) for t in r['ladder'])} {unit}; "
            if set(r["rules"]) - {"auto"}
            else "The auto search alone (no ladder); "
        )
        + "ground-truth grid "
        f"{', '.join(bare(t) for t in times)} {unit}; {per_run:,} episodes per "
        f"fixed-T run.{where} Largest workable T (ground truth, trained from scratch): "
        f"**{truth}**.",
        "",
        *_network_note(network),
        *_target_note(name, r),
        *_overrides_note(name, r, hold),
        *_spacing_note(times, SYSTEMS.get(name, {}).get("grid", times), hold),
        *_added_note(r, hold),
        *_truth_spacing(r, hold),
        *_gaps_below(r, hold),
        *_budget_note(r, hold),
        "Range study (greedy success of fixed-T Q-learning from scratch, per seed; ✔ workable):",
        "",
        f"| T [{unit}] | " + " | ".join(f"seed {s}" for s in range(seeds)) + " | median |",
        "|---" * (seeds + 2) + "|",
    ]
    for t, per_seed, median, ok in zip(
        times,
        r["range"]["success"],
        r["range"]["median_success"],
        r["range"]["workable"],
        strict=True,
    ):
        cells = " | ".join(f"{100 * s:.1f}%" for s in per_seed)
        lines.append(f"| {bare(t)} | {cells} | {100 * median:.1f}%{' ✔' if ok else ''} |")
    lines += [
        "",
        "Per seed and rule: the T chosen, the success the search confirmed there (its",
        f"confirmation rollouts, 95% Wilson interval), the final evaluation ({_rollouts(name)} "
        "rollouts)",
        "and the training episodes used, also as a multiple of one fixed-T run's:",
        "",
        f"| rule | seed | T chosen [{unit}] | confirmed | final evaluation | episodes (× one fixed-T run) | T tried, in order [{unit}] |",
        "|---|---|---|---|---|---|---|",
    ]
    for rule, picks in r["rules"].items():
        for p in picks["seeds"]:
            confirmed = "–" if p["confirmed"] is None else _cell(p["confirmed"])
            tried = "" if not p["tried"] else ", ".join(bare(t) for t in p["tried"])
            chosen = f"{p['chosen']:.4g}" if step is None else bare(p["chosen"])
            lines.append(
                f"| {rule} | {p['seed']} | {chosen} | {confirmed} | {_cell(p)} | "
                f"{p['episodes']:,} ({p['episodes'] / per_run:.2f}×) | {tried} |"
            )
    lines += ["", "| rule | found a confirmed workable T | exact | neighbour | within one grid step (exact + neighbour) | final evaluation >= target less its interval half-width | episodes per seed (× one fixed-T run) |",
              "|---|---|---|---|---|---|---|"]  # fmt: skip
    for rule, picks in r["rules"].items():
        n = len(picks["seeds"])
        mean = picks["mean_episodes"]
        found = sum(p["confirmed"] is not None for p in picks["seeds"])
        found_cell = f"{found}/{n}" if rule != "value" else "–"
        lines.append(
            f"| {rule} | {found_cell} | {picks['exact']}/{n} | {picks['neighbour']}/{n} | "
            f"{picks['exact'] + picks['neighbour']}/{n} | "
            f"{picks['meeting_target']}/{n} | {mean:,.0f} ({mean / per_run:.2f}×) |"
        )
    lines += [
        "",
        (
            f"The range study used {r['range_episodes'] // seeds:,} episodes per seed "
            f"({len(times)} runs of {per_run:,})."
            if not network
            else f"The range study allowed {r['range_episodes'] // seeds:,} episodes per "
            f"seed ({len(times)} runs of up to {per_run:,}, each stopping at its first "
            "confirmed check)."
        ),
        "",
        f"![{name}: success against T](workable-range/{name}.png)",
        "",
    ]
    return lines


def markdown(
    results: dict[str, Any], timing: dict[str, Any] | None, missing: list[str] | None = None
) -> str:
    first = next(iter(results.values()))
    lines = [
        "# Does SDQL find the largest workable sample time?",
        "",
        "Generated by `python benchmarks/workable_range.py`; every number comes from runs",
        "made by that script (the same seeds for every column; each table counts the seeds",
        "whose runs had finished when it was written).",
        "",
        f"*Workable* means greedy success >= {rs.DEFAULT_TARGET:g} (where a system says "
        f"otherwise, its own target) at {first['confidence']:g} "
        "confidence: the one-sided Clopper–Pearson lower bound of the measured success reaches "
        "the target. The *ground truth* is a range study: fixed-T Q-learning **from scratch** at "
        "every point of a grid fine around the boundary (at most about 10% apart there, or "
        f"every whole step), `learning.episodes` each, evaluated on {_rollouts(None)} rollouts "
        "(where a system says otherwise, its own number); the largest "
        "T whose median lower bound over the seeds reaches the target. The *ladder rule* "
        '(`sdql.selection = "workable"`) and the *auto search* (`sdql.sample_times = "auto"`) '
        "**warm-start** each T from a smaller T's policy, and may confirm a T that learning "
        "from scratch does not reach within the same episodes: a pick above the truth is not "
        "necessarily wrong, and its confirmed success says whether it works. The *value rule* "
        "is Alg. 3.1 (argmax V_T over the ladder in one run). A pick is *exact* when it lies in "
        "the truth's grid cell (at or above the truth, below the next grid point) and a "
        "*neighbour* when it lies in the cell just below or above; the two are counted apart. "
        "Each search may spend 3 × the episodes of one fixed-T run in all.",
        "",
    ]
    for name, r in results.items():
        lines += system_markdown(name, r)
    for name in missing or []:
        config = SYSTEMS[name]["config"]
        lines += [f"## {name}: `{config}`", "", "Not measured in this version: its runs had not "
                  "finished when this page was written.", ""]  # fmt: skip
    if timing:
        rows = timing["per_seed"]
        ladder = ", ".join(f"{t:g}" for t in timing["ladder"])
        lines += [
            "## Cost: auto against a 10-candidate ladder and `sdql range`",
            "",
            f"`{timing['config']}`, per seed (mean of the seeds above), training episodes and "
            f"training wall time (checks included) on this machine; the ladder is {ladder} s and "
            "`sdql range` runs fixed-T learning at each of its 10 candidates. The runs shared "
            "two cores with other work, so the wall times are indicative; the episodes are exact.",
            "",
            "| method | episodes | wall time [s] | episodes ÷ auto's | wall time ÷ auto's |",
            "|---|---|---|---|---|",
        ]
        base = rows["auto"]
        for method, label in (
            ("auto", "auto search"),
            ("workable", "ladder rule"),
            ("range", "sdql range"),
        ):
            x = rows[method]
            lines.append(
                f"| {label} | {x['episodes']:,.0f} | {x['wall_time_s']:.1f} | "
                f"{x['episodes'] / base['episodes']:.2f} | {x['wall_time_s'] / base['wall_time_s']:.2f} |"
            )
        lines.append("")
    return "\n".join(lines)


def extend(name: str, r: dict[str, Any], out: Path, backend: Any) -> dict[str, Any]:
    """``r`` (read from the JSON) with the grid points of ``SYSTEMS[name]`` it lacks run
    now, on the same seeds and settings, and the truth and scores worked out again."""
    s = SYSTEMS[name]
    new = [t for t in s["grid"] if t not in r["sample_times"]]
    if not new:
        return r
    extra = [*_extra(s), f"sdql.success_target={r['target']}"]
    specs, _ = rs.plan_range(
        s["config"], new, r["range"]["seeds"], None, extra, out / name / "range"
    )
    ws.check_folders(specs)
    ws.run(specs, out / name / "range-added", backend, None, {"study": "workable range, added"})
    walls = [runner.finished_summary(x.config, x.folder)["wall_time_s"] for x in specs]  # type: ignore[index]
    rows = [rs.row_of(x) for x in specs]
    return ws.extend(r, rows, walls, specs[0].config["learning"]["episodes"])


def stored_hold_step(source: str) -> float | None:
    """:func:`ws.hold_step` of a config, for results stored before it was recorded (a
    built-in plant's config is not resolved: only a Gymnasium env has a step)."""
    if cfg.load_raw(source)["system"].get("kind") != "gymnasium":
        return None
    return ws.hold_step(cfg.load(source))


def page(stored: dict[str, Any]) -> str:
    """``workable-range.md`` from its stored JSON alone (what ``--render-only`` writes)."""
    results = {name: stored["systems"][name] for name in SYSTEMS if name in stored["systems"]}
    missing = [name for name in SYSTEMS if name not in results]
    return markdown(results, stored.get("cost"), missing)


def render(docs: Path, results: dict[str, Any], timing: Any, missing: list[str]) -> None:
    """``docs/workable-range.md``, its figures and ``docs/workable-range.json``."""
    (docs / "workable-range").mkdir(parents=True, exist_ok=True)
    for name, result in results.items():
        fig = ws.plot(result)
        png = io.BytesIO()
        fig.savefig(png, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        _io.atomic_write_bytes(docs / "workable-range" / f"{name}.png", png.getvalue())
    _io.atomic_write_text(docs / "workable-range.md", markdown(results, timing, missing))
    _io.atomic_write_json(docs / "workable-range.json", {"systems": results, "cost": timing})


def _stored(root: Path) -> dict[str, Any]:
    return json.loads((root / "docs" / "workable-range.json").read_text("utf-8"))["systems"]


def hits(root: Path) -> str:
    """The README's sentence: how often each search rule's pick is the truth, per system."""
    systems = _stored(root)

    def counts(rule: str) -> str:
        parts = []
        for name, r in systems.items():
            if rule in r["rules"]:
                x, n = r["rules"][rule], len(r["rules"][rule]["seeds"])
                parts.append(f"{name} {x['exact']}/{n} exact and {x['neighbour']}/{n} neighbour")
        return ", ".join(parts)

    return (
        f"on the ladder it is {counts('workable')}; the auto search is {counts('auto')} "
        "(*exact*: in the truth's cell of the fine grid; *neighbour*: the cell just below or "
        "above; the truth trains from scratch at every point of that grid)"
    )


def mountaincar(root: Path) -> str:
    """The guide's check of MountainCar-v0's answer against the from-scratch truth."""
    r = _stored(root)["mountaincar"]
    step = r["hold_step"]
    steps = [round(t / step) for t in r["sample_times"]]
    truth = r["largest_workable"]
    picks = [s["chosen"] for s in r["rules"]["workable"]["seeds"]]
    largest = max(r["ladder"])
    at_top = sum(p == largest for p in picks)
    n, seeds = len(picks), r["range"]["seeds"]
    text = (
        f"Check the answer with `sdql range`: [`workable-range.md`](workable-range.md) trains "
        f"MountainCar-v0 from scratch at every hold of {steps[0]}–{steps[-1]} steps "
        f"({seeds} seeds, {r['episodes_per_run']:,} episodes each), and the largest hold "
        f"whose median one-sided lower bound of greedy success over the seeds reaches "
        f"{r['target']:g} (at {r['confidence']:g} confidence) is "
        + ("none" if truth is None else plural(round(truth / step), "step"))
        + f". The ladder's search of {', '.join(f'{t / step:g}' for t in r['ladder'])} steps "
        f"chose {plural(round(largest / step), 'step')}, its largest candidate, on {at_top} of "
        f"{n} seeds"
    )
    if truth is not None and truth > largest:
        text += ", so the truth lies above the ladder: a longer hold works too"
    return text + "."


#: Blocks of the hand-written docs (``benchmarks/docs.py``), from ``docs/workable-range.json``.
BLOCKS = {"workable-range.hits": hits, "workable-range.mountaincar": mountaincar}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("runs/workable-range"))
    parser.add_argument("--docs", type=Path, default=Path("docs"))
    parser.add_argument("--workers", type=int)
    parser.add_argument("--address")
    parser.add_argument("--systems", default=",".join(SYSTEMS))
    parser.add_argument("--bench", action="store_true", help="also the cost comparison")
    parser.add_argument("--episodes", type=int, help="override learning.episodes (a smoke run)")
    parser.add_argument(
        "--finished-only",
        action="store_true",
        help="run nothing: write the docs from the runs that have finished (partial results)",
    )
    parser.add_argument(
        "--render-only",
        action="store_true",
        help="run nothing: write the docs again from DOCS/workable-range.json",
    )
    parser.add_argument(
        "--budget-check",
        action="store_true",
        help="run only each system's budget check (SYSTEMS) against its stored result",
    )
    parser.add_argument(
        "--extend",
        action="store_true",
        help="run only the grid points SYSTEMS lists that DOCS/workable-range.json lacks, "
        "add them to its range studies and score the rules again",
    )
    args = parser.parse_args()
    names = args.systems.split(",")
    stored_path = args.docs / "workable-range.json"
    stored = json.loads(stored_path.read_text()) if stored_path.exists() else {}
    # Systems not run this time keep their stored results (the page says how each was made).
    results: dict[str, Any] = dict(stored.get("systems", {}))
    timing = stored.get("cost")
    began = time.perf_counter()
    for name, r in results.items():
        if "hold_step" not in r:  # written before the unit was stored
            r["hold_step"] = stored_hold_step(SYSTEMS[name]["config"])
    with make_backend(args.address, args.workers) as backend:
        for name in [] if args.render_only else names:
            if args.budget_check:
                if "budget_check" not in SYSTEMS[name]:
                    print(f"{name}: no budget check in SYSTEMS, skipped", flush=True)
                    continue
                results[name] = budget_check(name, results[name], args.out, backend)
            elif args.extend:
                results[name] = extend(name, results[name], args.out, backend)
            elif args.finished_only:
                partial = finished_only(name, args.seeds, args.out)
                if partial is not None:
                    results[name] = partial
            else:
                s = SYSTEMS[name]
                if name in results and results[name].get("overrides", []) != s.get("overrides", []):
                    results[name] = {**results[name], "earlier": _earlier(results[name])}
                extra = _extra(s) + (
                    [] if args.episodes is None else [f"learning.episodes={args.episodes}"]
                )
                earlier = results.get(name, {}).get("earlier")
                results[name] = ws.compare(
                    s["config"], s["ladder"], args.seeds, args.out / name, backend, extra,
                    target=s.get("target", rs.DEFAULT_TARGET), range_times=s["grid"],
                    rules=s["rules"],
                )  # fmt: skip
                results[name]["overrides"] = s.get("overrides", [])
                if earlier is not None:
                    results[name]["earlier"] = earlier
            print(f"{name}: done after {time.perf_counter() - began:.0f} s", flush=True)
        if args.bench and "pendulum" in results and not args.render_only:
            timing = bench(args.out / "bench-range", args.seeds, backend, results["pendulum"])
    results = {name: results[name] for name in SYSTEMS if name in results}
    missing = [name for name in SYSTEMS if name not in results]
    render(args.docs, results, timing, missing)
    summary = {k: {r: (v["rules"][r]["exact"], v["rules"][r]["neighbour"]) for r in v["rules"]}
               for k, v in results.items()}  # fmt: skip
    print(json.dumps(summary))
    print(f"wall time {time.perf_counter() - began:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
