"""A hold chosen per state against the best fixed T, the workable rule and TempoRL.

    python benchmarks/adaptive_hold.py [--systems a,b] [--seeds 5] [--out docs/adaptive-hold.json]
    python benchmarks/adaptive_hold.py --render docs/adaptive-hold.json   # the doc, no runs

Per system, one candidate set for every method (it includes holds the fixed-T truth calls
unworkable, where per-state holds can win), ``--seeds`` seeds each:

* **fixed T (truth)**: fixed-T Q-learning from scratch at every candidate, the range
  study's criterion (:mod:`sdql.experiments.range_study`: the median over the seeds of the
  one-sided Clopper–Pearson lower bound of the evaluated success reaches the target); the
  row shows the largest workable candidate's runs;
* **workable rule** over the same candidates (``sdql.selection = "workable"``);
* **TempoRL** (``"temporl"``) and **adaptive** (``"adaptive"``) at ``decision_cost`` 0,
  the default, and at each cost of the system's sweep; the row "adaptive, fewest" is the
  cost with the fewest mean decisions whose evaluated success reaches the target on
  every seed;
* **decision cost auto** (``"adaptive"`` with ``sdql.decision_cost = "auto"``, the
  search of :mod:`sdql.learn.selection.cost`): one run per seed in place of the sweep,
  each cost's probe the per-state rules' training (``learning.episodes`` set to it), its
  own default budget, tolerance and settling; compared with the sweep's fewest at the
  target and with the episodes the sweep trained.

The per-state rules discount per primitive step (the smallest candidate). So that a
second counts the same for every method, their γ is the config's γ per decision of the
fixed-T truth raised to T_min / T*, T* the truth measured in the same run.

Columns: greedy success (Wilson 95% interval over the pooled rollouts), decisions per
episode (mean, median), primitive steps of T_min per episode, training episodes until
the success target first held (a greedy check every ``check_every`` episodes), and wall
time. Everything is measured here; nothing is copied from elsewhere.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from sdql.experiments.config import build_learner, load
from sdql.learn.evaluation import wilson_interval
from sdql.learn.selection import AutoCost
from sdql.learn.selection import confidence as conf
from sdql.learn.selection import cost as cost_search
from sdql.learn.selection.settings import SETTLE_SHARE

TARGET = 0.95
CONFIDENCE = 0.95

#: Candidates (s; Gymnasium holds are whole env steps), the decision costs swept, greedy
#: checks every ``check`` episodes of ``check_rollouts``, final rollouts per run, and
#: settings of every run (``sets``: the Gymnasium systems run their compiled twins,
#: bit for bit the installed environments, see ``tests/test_twins.py``).
SYSTEMS: dict[str, dict[str, Any]] = {
    "pendulum-constant": {
        "budget": 10,
        "times": [0.04, 0.08, 0.12, 0.16, 0.24, 0.32, 0.48],
        "costs": [0.5, 1.0, 2.0, 4.0, 8.0, 12.0, 16.0, 24.0, 32.0],
        # the costs nearest T*'s decisions at budget 10, trained longer
        "longer": {"budgets": [30, 100], "costs": [12.0, 16.0]},
        "check": 1000,
        "check_rollouts": 100,
        "rollouts": 500,
    },
    "robot-sdql": {
        "budget": 3,
        "times": [0.2, 0.4, 0.6, 0.8, 1.2, 1.6, 2.4],
        "costs": [0.5, 1.0, 2.0, 4.0, 8.0, 16.0],
        "check": 1000,
        "check_rollouts": 100,
        "rollouts": 500,
    },
    "mountaincar-v0": {
        "budget": 3,
        # The config's 20 x 20 grid puts every start (-0.6 ... -0.4, at rest) in a few
        # cells, one greedy plan each, while the fewest holds that reach the goal change
        # inside them (see fewest_decisions): measured, the per-state rules' greedy
        # failures were the starts near that change. Every method here runs a 40 x 40
        # grid, with the ten times the episodes (and ε decay) it needs from scratch.
        "sets": [
            "system.compiled=true",
            "learning.grid={ low = [-1.2, -0.07], high = [0.6, 0.07], bins = [40, 40] }",
            "learning.episodes=30000",
            'learning.epsilon={ schedule = "linear", start = 0.1, end = 0.0, episodes = 25000 }',
        ],
        "times": [4.0, 8.0, 16.0, 32.0, 48.0, 64.0, 96.0],
        "costs": [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0],
        "check": 500,
        "check_rollouts": 50,
        "rollouts": 200,
        "floor": True,
        # the default cost, which misses the target at budget 3, trained longer
        "longer": {"budgets": [10], "costs": [0.0]},
    },
    "cartpole-v1": {
        "budget": 3,
        "sets": ["system.compiled=true"],
        "times": [0.02, 0.04, 0.08, 0.16],
        "costs": [0.5, 1.0, 2.0],
        "check": 1000,
        "check_rollouts": 50,
        "rollouts": 200,
    },
    "acrobot-v1": {
        "budget": 3,
        "sets": ["system.compiled=true"],
        "times": [0.2, 0.4, 0.8, 1.6, 2.4, 3.2],
        "costs": [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0],
        "check": 500,
        "check_rollouts": 50,
        "rollouts": 200,
    },
}


def _times(values: list[float]) -> str:
    return "[" + ",".join(f"{t:g}" for t in values) + "]"


def one_run(
    system: str, spec: dict[str, Any], seed: int, sets: list[str], episodes: int
) -> dict[str, Any]:
    """Train one learner, checking its greedy success as it goes, then evaluate it."""
    learner = build_learner(load(system, [f"run.seed={seed}", *spec.get("sets", []), *sets]))
    searching = learner.search_ is not None or learner.cost_search_ is not None
    if searching:  # the workable rule and the decision-cost search spend their own budget
        episodes = learner.episodes_left(episodes)
    first_held: int | None = None
    began = time.perf_counter()
    while learner.episodes_ < episodes and not learner.search_finished_:
        learner.learn(min(spec["check"], episodes - learner.episodes_))
        if first_held is None and not searching:
            check = learner.evaluate(spec["check_rollouts"], seed=10_000 + learner.episodes_)
            if check.success_rate >= TARGET:
                first_held = learner.episodes_
    wall = time.perf_counter() - began
    if learner.search_ is not None:  # the workable rule: episodes of its whole search
        first_held = (
            learner.episodes_ if learner.search_.summary(learner).get("largest_workable") else None
        )
    costs = None
    if learner.cost_search_ is not None:  # the cost search: episodes of its whole search
        costs = learner.selection_summary()["decision_cost_search"]
        first_held = learner.episodes_ if costs["lower_bound"] is not None else None
    evaluation = learner.evaluate(spec["rollouts"])
    summary = evaluation.to_dict()
    t_min = min(spec["times"])
    primitive = (
        evaluation.primitive_steps
        if evaluation.hold_counts is not None
        else evaluation.steps * round(evaluation.sample_time / t_min)
    )
    return {
        "seed": seed,
        "sample_time": evaluation.sample_time,
        "successes": int(evaluation.successes.sum()),
        "rollouts": evaluation.n,
        "success": evaluation.success_rate,
        "decisions": evaluation.steps.tolist(),
        "primitive": [int(p) for p in primitive],
        "first_held": first_held,
        "episodes": learner.episodes_,
        "wall_s": wall,
        "holds": summary.get("hold_histogram"),
        **({} if costs is None else {"cost_search": costs}),
    }


def _method(
    system: str, spec: dict[str, Any], seeds: int, sets: list[str], per_state: bool = False
) -> list[dict[str, Any]]:
    """``seeds`` runs; one fixed-T run trains the config's episodes, the workable rule
    within its default budget of 3 of them, and the per-state rules ``spec["budget"]``
    of them (3, the workable rule's budget, unless a system's sweep showed that more
    training lets a higher decision cost reach the target). A per-state rule's ε
    schedule is stretched by the same factor (:func:`stretched_epsilon`)."""
    episodes = int(learning_of(system)["episodes"]) * (spec["budget"] if per_state else 1)
    if per_state:
        sets = [*sets, *stretched_epsilon(system, spec["budget"])]
    runs = []
    for seed in range(seeds):
        run = one_run(system, spec, seed, sets, episodes)
        print(
            f"  {system} {' '.join(sets)} seed {seed}: success {run['success']:.3f}, "
            f"decisions {np.mean(run['decisions']):.1f}, {run['wall_s']:.1f} s",
            flush=True,
        )
        runs.append(run)
    return runs


def learning_of(system: str) -> dict[str, Any]:
    """The ``[learning]`` section every run of ``system`` starts from: its config with the
    system's ``sets``."""
    return dict(load(system, SYSTEMS[system].get("sets", []))["learning"])


def stretched_epsilon(system: str, factor: int) -> list[str]:
    """The override that stretches a config's decaying ε over ``factor`` times its
    episodes, so that a rule trained ``factor`` times as long decays ε over the same
    share of its training as one fixed-T run (and does not spend the rest at ε = 0); a
    constant ε needs none."""
    epsilon = learning_of(system)["epsilon"]
    if not isinstance(epsilon, dict) or factor == 1:
        return []
    table = {**epsilon, "episodes": int(epsilon["episodes"]) * factor}
    items = ", ".join(
        f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {v!r}" for k, v in table.items()
    )
    return [f"learning.epsilon={{ {items} }}"]


def _gamma(system: str) -> float:
    return float(learning_of(system)["gamma"])


# ------------------------------------------------- the fewest decisions any policy can make
#: MountainCar-v0's reset: position uniform in [-0.6, -0.4], at rest (gymnasium 1.4.0).
MOUNTAINCAR_STARTS = (-0.6, -0.4)


def fewest_decisions(candidates: list[float], n_starts: int = 41, depth: int = 3) -> dict[str, Any]:
    """MountainCar-v0 on its compiled twin: from each of ``n_starts`` evenly spaced
    starts, the fewest holds (any of the 3 actions, any candidate length in env steps)
    that reach the goal within the step limit, searched exhaustively up to ``depth``
    holds; and, for any hold lengths at all, whether one decision (held to the step
    limit) or two decisions (a first hold of 1 … limit - 1 steps, then a second to the
    limit) reach it. A floor for every policy, learned or not: no rule over these
    candidates makes fewer decisions from these starts."""
    import itertools

    from sdql.envs.twins import stepper, twin
    from sdql.integrate import work_array

    plant, _, _ = twin("MountainCar-v0", step=1.0)  # candidates in env steps
    hold, params = stepper(plant), plant.as_array()
    limit = int(params[0])
    work, u = work_array(len(plant.state_names)), np.zeros(1)

    def reaches(x0: float, plan: Any) -> bool:
        state = np.zeros(len(plant.state_names))
        state[0] = x0
        for action, steps in plan:
            u[0] = action
            hold(state, u, params, float(steps), 1.0, work)
            if state[-1] == 1.0:  # the goal (the twin's "ended")
                return True
            if state[-3] >= limit:  # the step limit
                return False
        return False

    starts = np.linspace(*MOUNTAINCAR_STARTS, n_starts)
    pairs = [(a, h) for h in candidates for a in range(3)]
    fewest: list[int | None] = []
    one_any: list[bool] = []
    two_any: list[bool] = []
    for x0 in starts:
        found = None
        for d in range(1, depth + 1):
            if any(reaches(x0, plan) for plan in itertools.product(pairs, repeat=d)):
                found = d
                break
        fewest.append(found)
        one_any.append(any(reaches(x0, [(a, limit)]) for a in range(3)))
        two_any.append(
            any(
                reaches(x0, [(a1, h1), (a2, limit)])
                for a1 in range(3)
                for a2 in range(3)
                for h1 in range(1, limit)
            )
        )
    return {
        "starts": starts.tolist(),
        "depth": depth,
        "fewest": fewest,
        "one_decision_any_hold": one_any,
        "two_decisions_any_hold": two_any,
    }


def floor_lines(result: dict[str, Any]) -> list[str]:
    """Sentences from :func:`fewest_decisions`, against the fixed T*'s decisions."""
    floor = result.get("floor")
    if floor is None:
        return []
    fewest, n = floor["fewest"], len(floor["starts"])
    low, high = MOUNTAINCAR_STARTS
    counts = {d: sum(f == d for f in fewest) for d in sorted({f for f in fewest if f})}
    unreached = sum(f is None for f in fewest)
    lines = [
        f"The fewest decisions any policy can make (every plan of up to {floor['depth']} holds "
        f"over these candidates and the 3 actions, on the compiled twin, from {n} starts "
        f"evenly spaced over the reset's positions {low:g} … {high:g} at rest): "
        + ", ".join(f"{d} from {c} starts" for d, c in counts.items())
        + (f", more than {floor['depth']} from {unreached}" if unreached else "")
        + "."
    ]
    if not unreached:
        mean = float(np.mean(fewest))
        truth = table(result)[1]["truth_row"]
        if truth is not None:
            ratio = mean / truth["decisions_mean"]
            lines[0] += (
                f" Their mean over these starts, {mean:.2f}, is {ratio:.2f}x the fixed T*'s "
                f"{truth['decisions_mean']:.1f} decisions: "
                + (
                    "no policy over these candidates can make 0.7x."
                    if ratio > 0.7
                    else "0.7x is within reach of a policy over these candidates."
                )
            )
    one, two = sum(floor["one_decision_any_hold"]), sum(floor["two_decisions_any_hold"])
    lines.append(
        f"With holds of any length, one decision reaches the goal from {one} of the {n} "
        f"starts and two from {two} ({two / n:.0%})."
    )
    return ["", *lines]


def budget_lines(result: dict[str, Any]) -> list[str]:
    """What the per-state rules reached when trained another number of episodes."""
    lines = []
    truth = table(result)[1]["truth_row"]
    for other in sorted(result.get("other_budgets", []), key=lambda b: b["budget"]):
        rows = {k: row(k, v) for k, v in other["methods"].items()}
        reaching = [r for k, r in rows.items() if k.startswith("adaptive") and r["all_seeds"]]
        best = min(reaching, key=lambda r: r["decisions_mean"]) if reaching else None
        tempo = rows.get("temporl")
        text = (
            "no cost measured reached the target on every seed"
            if best is None
            else f"adaptive's fewest at the target was {best['decisions_mean']:.1f} decisions "
            f"({best['name'].split(', ')[1]}, {best['success']:.1%}"
            + (
                ""
                if truth is None
                else f"; {best['decisions_mean'] / truth['decisions_mean']:.3f}x the fixed T*'s {truth['decisions_mean']:.2f}"
            )
            + ")"
        )
        if tempo is not None:
            text += f", TempoRL's {tempo['decisions_mean']:.1f} ({tempo['success']:.1%})"
        lines.append(
            f"- The per-state rules trained {other['budget']} times the config's episodes instead: "
            f"{text}; by cost: "
            + "; ".join(
                f"{k.split(', ')[1]}: {r['success']:.1%}, {r['seeds_at_target']}/"
                f"{result['seeds']}, {r['decisions_mean']:.1f}"
                for k, r in rows.items()
                if k.startswith("adaptive")
            )
            + "."
        )
    return ["", *lines] if lines else []


def measure(
    system: str, seeds: int, earlier: dict[str, Any] | None = None, again: bool = False
) -> dict[str, Any]:
    """Every method on ``system``; the runs of an ``earlier`` result of the same
    candidates, seeds and settings are kept (so a longer cost sweep adds only its new costs), the
    per-state rules' only if they trained the same budget, and decision cost auto's
    unless ``again`` (its search changed)."""
    spec = SYSTEMS[system]
    times = spec["times"]
    level = 1.0 - CONFIDENCE
    if earlier is not None and (
        earlier["candidates"] != times
        or earlier["seeds"] != seeds
        or earlier["spec"].get("sets") != spec.get("sets")
    ):
        earlier = None
    old = earlier or {"fixed": {}, "methods": {}}
    other_budgets = [] if earlier is None else earlier.get("other_budgets", [])
    if earlier is not None and earlier["spec"]["budget"] != spec["budget"]:
        # the per-state rules trained another budget (kept beside, for the doc); the
        # fixed T and the workable rule (which spends its own) did not
        per_state = {k: v for k, v in old["methods"].items() if k != "workable rule"}
        other_budgets = [
            *(
                b
                for b in other_budgets
                if b["budget"] not in (earlier["spec"]["budget"], spec["budget"])
            ),
            {"budget": earlier["spec"]["budget"], "methods": per_state},
        ]
        old = {**old, "methods": {"workable rule": old["methods"]["workable rule"]}}
    fixed = {}
    for t in times:
        fixed[f"{t:g}"] = old["fixed"].get(f"{t:g}") or _method(
            system, spec, seeds, [f"sdql.sample_times=[{t:g}]"]
        )
    workable = [
        t
        for t in times
        if float(
            np.median(
                [conf.lower_bound(r["successes"], r["rollouts"], level) for r in fixed[f"{t:g}"]]
            )
        )
        >= TARGET
    ]
    truth = max(workable) if workable else None
    t_min = min(times)
    gamma = _gamma(system) ** (t_min / truth) if truth else _gamma(system)
    ladder = [f"sdql.sample_times={_times(times)}"]
    per_state = [*ladder, f"learning.gamma={gamma:.6g}"]
    methods: dict[str, Any] = {
        "workable rule": old["methods"].get("workable rule")
        or _method(system, spec, seeds, [*ladder, "sdql.selection=workable"]),
        "temporl": old["methods"].get("temporl")
        or _method(system, spec, seeds, [*per_state, "sdql.selection=temporl"], True),
    }

    def adaptive(cost: float) -> tuple[str, list[str]]:
        sets = [*per_state, "sdql.selection=adaptive", f"sdql.decision_cost={cost:g}"]
        return f"adaptive, cost {cost:g}", sets

    for cost in [0.0, *spec["costs"]]:
        key, sets = adaptive(cost)
        methods[key] = old["methods"].get(key) or _method(system, spec, seeds, sets, True)
    # decision_cost = "auto": each cost may train what one per-state run trains
    per_run = int(learning_of(system)["episodes"]) * spec["budget"]
    auto_sets = [*per_state, "sdql.selection=adaptive", "sdql.decision_cost=auto",
                 f"learning.episodes={per_run}"]  # fmt: skip
    same_budget = earlier is not None and earlier["spec"]["budget"] == spec["budget"]
    kept_auto = earlier.get("auto") if earlier is not None and same_budget and not again else None
    auto = kept_auto or _method(system, spec, seeds, auto_sets, True)
    for budget in spec.get("longer", {}).get("budgets", []):  # does more training help?
        kept = next((b for b in other_budgets if b["budget"] == budget), None)
        other_budgets = [b for b in other_budgets if b["budget"] != budget]
        longer = {**spec, "budget": budget}
        runs = {}
        for cost in spec["longer"]["costs"]:
            key, sets = adaptive(cost)
            runs[key] = (kept or {"methods": {}})["methods"].get(key) or _method(
                system, longer, seeds, sets, True
            )
        other_budgets.append({"budget": budget, "methods": runs})
    return {
        "system": system,
        "candidates": times,
        "seeds": seeds,
        "target": TARGET,
        "confidence": CONFIDENCE,
        "truth": truth,
        "per_state_gamma": gamma,
        "per_state_sets": stretched_epsilon(system, spec["budget"]),
        "fixed": fixed,
        "methods": methods,
        "spec": spec,
        "floor": fewest_decisions(times) if spec.get("floor") else None,
        "other_budgets": other_budgets,
        "auto": auto,
    }


# ----------------------------------------------------------------------- the doc
def row(name: str, runs: list[dict[str, Any]]) -> dict[str, Any]:
    successes = sum(r["successes"] for r in runs)
    n = sum(r["rollouts"] for r in runs)
    decisions = np.concatenate([np.asarray(r["decisions"]) for r in runs])
    primitive = np.concatenate([np.asarray(r["primitive"]) for r in runs])
    held = [r["first_held"] for r in runs]
    return {
        "name": name,
        "success": successes / n,
        "interval": wilson_interval(successes, n),
        "all_seeds": all(r["success"] >= TARGET for r in runs),
        "seeds_at_target": sum(r["success"] >= TARGET for r in runs),
        "decisions_mean": float(decisions.mean()),
        "decisions_median": float(np.median(decisions)),
        "primitive_mean": float(primitive.mean()),
        "first_held": None if any(h is None for h in held) else float(np.median(held)),
        "first_held_seeds": sum(h is not None for h in held),
        "wall_s": float(np.median([r["wall_s"] for r in runs])),
    }


def table(result: dict[str, Any]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    truth = result["truth"]
    rows = []
    if truth is not None:
        rows.append(row(f"fixed T* = {truth:g} (range truth)", result["fixed"][f"{truth:g}"]))
    methods = result["methods"]
    rows.append(row("workable rule", methods["workable rule"]))
    rows.append(row("TempoRL", methods["temporl"]))
    adaptive = {k: row(k, v) for k, v in methods.items() if k.startswith("adaptive")}
    rows.append(adaptive["adaptive, cost 0"] | {"name": "adaptive, default cost 0"})
    reaching = [r for r in adaptive.values() if r["all_seeds"]]
    best = min(reaching, key=lambda r: r["decisions_mean"]) if reaching else None
    if best is not None:
        rows.append(best | {"name": f"adaptive, fewest ({best['name'].split(', ')[1]})"})
    if result.get("auto"):
        rows.append(row(AUTO_NAME, result["auto"]))
    return rows, {
        "truth_row": rows[0] if truth is not None else None,
        "best": best,
        "temporl": rows[2],
    }


def pooled_holds(result: dict[str, Any], key: str) -> dict[str, int]:
    """Decisions per hold in a method's final evaluations, pooled over the seeds."""
    pooled: dict[str, int] = {}
    for run in result["methods"][key]:
        for hold, count in (run["holds"] or {}).items():
            pooled[hold] = pooled.get(hold, 0) + count
    return pooled


def _longer_share(result: dict[str, Any], cost: str, truth: float) -> float:
    """The share of an adaptive run's evaluated decisions that hold longer than ``truth``."""
    pooled = pooled_holds(result, f"adaptive, {cost}")
    total = sum(pooled.values())
    longer = sum(c for h, c in pooled.items() if float(h) > truth * (1 + 1e-9))
    return longer / total if total else 0.0


def verdicts(result: dict[str, Any]) -> list[str]:
    _, key = table(result)
    system = result["system"]
    best, truth, temporl = key["best"], key["truth_row"], key["temporl"]
    lines = []
    if best is None:
        lines.append(
            f"{system}: no decision cost reached the target on all {result['seeds']} seeds."
        )
        return lines
    if truth is None:
        lines.append(
            f"{system}: no fixed candidate is workable, so there is no ratio to the truth."
        )
    else:
        ratio = best["decisions_mean"] / truth["decisions_mean"]
        lines.append(
            f"{system}: adaptive ({best['name']}) makes {best['decisions_mean']:.1f} decisions per "
            f"episode against {truth['decisions_mean']:.1f} at the fixed T* = {result['truth']:g}, "
            f"{ratio:.2f}x ({'meets' if ratio <= 0.7 else 'misses'} the 0.7x target"
            f"{'' if truth['all_seeds'] else '; the fixed T* itself reaches the target on ' + str(truth['seeds_at_target']) + ' of ' + str(result['seeds']) + ' seeds'})."
        )
        # decisions per episode are the episode's time over the mean hold
        t_min = min(result["candidates"])
        held = best["primitive_mean"] * t_min / best["decisions_mean"]
        truth_held = truth["primitive_mean"] * t_min / truth["decisions_mean"]
        longer = _longer_share(result, best["name"].split(", ")[1], result["truth"])
        lines.append(
            f"{system}: its mean hold is {held:.3g} against the fixed T*'s {truth_held:.3g}, "
            f"over {best['primitive_mean']:.1f} primitive steps per episode against "
            f"{truth['primitive_mean']:.1f}; {longer:.0%} of its decisions hold longer than T*."
        )
    fewer = best["decisions_mean"] <= temporl["decisions_mean"]
    lines.append(
        f"{system}: against TempoRL ({temporl['decisions_mean']:.1f} decisions, success "
        f"{temporl['success']:.1%}, {temporl['seeds_at_target']}/{result['seeds']} seeds at the target), "
        f"adaptive makes {'no more' if fewer else 'more'} decisions at success {best['success']:.1%}."
    )
    return lines


def _times_that(budget: int) -> str:
    return "as many" if budget == 1 else f"{budget} times that"


def _best_name(result: dict[str, Any]) -> str | None:
    best = table(result)[1]["best"]
    return None if best is None else best["name"].split(", ")[1]


def _histogram_line(result: dict[str, Any], name: str | None) -> str:
    """The holds a method chose in its final evaluations, pooled over the seeds."""
    if name is None:
        return ""
    key = name if name == "temporl" else f"adaptive, {name}"
    pooled = pooled_holds(result, key)
    total = sum(pooled.values()) or 1
    shares = ", ".join(f"{h} {c / total:.0%}" for h, c in pooled.items())
    return f"- Holds chosen by {key} (share of decisions, all seeds): {shares}."


def summary(results: list[dict[str, Any]]) -> list[str]:
    """The targets, per system and counted: adaptive's fewest decisions at the target
    against the fixed T* (<= 0.7x, and never more) and against TempoRL (no more
    decisions; "equal or better success" is a pooled success at least TempoRL's, and
    "both at the target on every seed" is counted apart, never as equal)."""
    lines = [
        "## Summary",
        "",
        "| system | seeds | fixed T*: decisions | adaptive, fewest at the target: decisions "
        "(cost), success | ratio to T* | TempoRL: decisions, success, seeds at target "
        "| <= 0.7x T* | no more decisions than TempoRL | success >= TempoRL's |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    met_ratio = met_temporl = never_more = fewer = both_on_every_seed = 0
    for result in results:
        _, key = table(result)
        best, truth, temporl = key["best"], key["truth_row"], key["temporl"]
        seeds = result["seeds"]
        t_text = "—" if truth is None else f"{truth['decisions_mean']:.1f}"
        tempo = (
            f"{temporl['decisions_mean']:.1f}, {temporl['success']:.1%}, "
            f"{temporl['seeds_at_target']}/{seeds}"
        )
        if best is None:
            lines.append(
                f"| {result['system']} | {seeds} | {t_text} | none reached the target | — "
                f"| {tempo} | no | no | no |"
            )
            continue
        ratio = None if truth is None else best["decisions_mean"] / truth["decisions_mean"]
        ok_ratio = ratio is not None and ratio <= 0.7
        never_more += ratio is not None and ratio <= 1.0
        no_more = best["decisions_mean"] <= temporl["decisions_mean"]
        as_good = best["success"] >= temporl["success"]
        met_ratio += ok_ratio
        fewer += no_more
        met_temporl += no_more and as_good
        both_on_every_seed += no_more and not as_good and temporl["all_seeds"]
        lines.append(
            f"| {result['system']} | {seeds} | {t_text} | {best['decisions_mean']:.1f} "
            f"({best['name'].split(', ')[1]}), {best['success']:.1%} "
            f"| {'—' if ratio is None else f'{ratio:.2f}x'} | {tempo} "
            f"| {'yes' if ok_ratio else 'no'} | {'yes' if no_more else 'no'} "
            f"| {'yes' if as_good else 'no'} |"
        )
    n = len(results)
    lines += [
        "",
        f"Adaptive makes at most 0.7x the fixed T*'s decisions on {met_ratio} of the {n} "
        f"systems measured and no more than the fixed T* on {never_more} of {n}. It makes no "
        f"more decisions than TempoRL on {fewer} of {n}, and does so at equal or better "
        f"success (a pooled greedy success at least TempoRL's) on {met_temporl} of {n}"
        + (
            f"; on {both_on_every_seed} more, both reach the success target on every seed "
            "but adaptive's pooled success is below TempoRL's"
            if both_on_every_seed
            else ""
        )
        + ".",
        "",
    ]
    return lines


#: The row of ``decision_cost = "auto"`` in a system's table.
AUTO_NAME = 'adaptive, decision cost "auto"'
#: How close to the hand sweep's fewest decisions at the target auto must come (issue 40).
WITHIN = 1.10


def sweep_episodes(result: dict[str, Any]) -> list[int]:
    """Training episodes of the hand sweep (every cost at the system's budget), per seed."""
    runs = [v for k, v in result["methods"].items() if k.startswith("adaptive, cost ")]
    return [sum(r[seed]["episodes"] for r in runs) for seed in range(result["seeds"])]


def auto_seeds(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Per seed: auto's cost, its final evaluation's decisions and success, whether its
    answer was confirmed at the target, and whether it is within ``WITHIN`` of the hand
    sweep's fewest at the target."""
    best = table(result)[1]["best"]
    out = []
    for run in result["auto"]:
        search = run["cost_search"]
        decisions = float(np.mean(run["decisions"]))
        bound = search["lower_bound"]
        out.append({
            "seed": run["seed"],
            "cost": search["cost"],
            "fixed_hold": search.get("fixed_hold"),
            "decisions": decisions,
            "success": run["success"],
            "confirmed": bound is not None and bound >= result["target"],
            "within": best is not None and decisions <= WITHIN * best["decisions_mean"],
            "episodes": run["episodes"],
            "ended": search["ended"],
        })  # fmt: skip
    return out


def answer_text(p: dict[str, Any]) -> str:
    """A seed's answer: its cost, or the hold it holds at every decision (step 5 of the
    search: no cost paid for itself)."""
    if p["cost"] is None:
        return "none"
    return f"{p['cost']:.3g}" if p["fixed_hold"] is None else f"hold {p['fixed_hold']:g} s"


def _pooled(runs: list[dict[str, Any]]) -> tuple[float, float]:
    """Mean decisions over every rollout of ``runs`` and its standard error."""
    d = np.concatenate([np.asarray(r["decisions"], dtype=float) for r in runs])
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size))


def auto_lines(result: dict[str, Any]) -> list[str]:
    """What ``decision_cost = "auto"`` found on one system, against the hand sweep and the
    fixed T*, and the episodes it trained against the sweep's."""
    if not result.get("auto"):
        return []
    system, seeds = result["system"], result["seeds"]
    _, key = table(result)
    best, truth = key["best"], key["truth_row"]
    per_seed = auto_seeds(result)
    auto = row(AUTO_NAME, result["auto"])
    answers = ", ".join(answer_text(p) for p in per_seed)
    lines = [
        f'{system}: decision_cost = "auto" chose {answers} (seeds 0 … {seeds - 1}) and '
        f"makes {auto['decisions_mean']:.1f} decisions per episode (success {auto['success']:.1%}, "
        f"{auto['seeds_at_target']}/{seeds} seeds at the target)."
    ]
    held = [
        p["fixed_hold"] for p in per_seed if p["cost"] is not None and p["fixed_hold"] is not None
    ]
    if held:
        holds = sorted(set(held))
        lines.append(
            f"{system}: on {len(held)}/{seeds} seeds no decision cost paid for itself, and the "
            f"answer is one candidate held at every decision ({', '.join(f'{h:g} s' for h in holds)}"
            + ("" if result["truth"] is None else f"; the fixed T* is {result['truth']:g} s")
            + ")."
        )
    if best is not None:
        both = sum(p["within"] and p["confirmed"] for p in per_seed)
        ratio = auto["decisions_mean"] / best["decisions_mean"]
        lines.append(
            f"{system}: against the hand sweep's fewest at the target, {best['decisions_mean']:.1f} "
            f"({best['name'].split(', ')[1]}), that is {ratio:.2f}x; {both}/{seeds} seeds make at "
            f"most {WITHIN:.2f}x its decisions with their answer confirmed at the target (the "
            f"one-sided bound at {result['confidence']:g} confidence >= {result['target']:g})."
        )
    if truth is not None:
        ratio = auto["decisions_mean"] / truth["decisions_mean"]
        more = "no more" if ratio <= 1.0 else "more"
        helped = best is not None and best["decisions_mean"] < truth["decisions_mean"]
        (a_mean, a_se), (t_mean, t_se) = (
            _pooled(result["auto"]),
            _pooled(result["fixed"][f"{result['truth']:g}"]),
        )
        gap = (a_mean - t_mean) / float(np.hypot(a_se, t_se))
        lines.append(
            f"{system}: against the fixed T* = {result['truth']:g}, {truth['decisions_mean']:.1f} "
            f"decisions, auto makes {ratio:.2f}x: {more} than the fixed T*"
            + ("" if helped else " (no swept cost made fewer decisions than the fixed T*)")
            + f"; the difference, {a_mean - t_mean:+.2f} decisions per episode, is {abs(gap):.1f} "
            "standard errors of the two means over every rollout of every seed."
        )
    sweep = sweep_episodes(result)
    spent = [p["episodes"] for p in per_seed]
    n_costs = sum(k.startswith("adaptive, cost ") for k in result["methods"])
    lines.append(
        f"{system}: auto trained {np.mean(spent):,.0f} episodes per seed (mean; "
        f"{min(spent):,} … {max(spent):,}) against the sweep's {np.mean(sweep):,.0f} ({n_costs} "
        f"costs), {np.mean(spent) / np.mean(sweep):.2f}x; fewer on {sum(a < b for a, b in zip(spent, sweep, strict=True))}/{seeds} seeds."
    )
    ends: dict[str, int] = {}
    for p in per_seed:
        ends[p["ended"]] = ends.get(p["ended"], 0) + 1
    lines.append(
        f"{system}: the searches ended because "
        + "; ".join(f"{why} ({n} of {seeds})" for why, n in ends.items())
        + "."
    )
    return ["", *lines]


def auto_summary(results: list[dict[str, Any]]) -> list[str]:
    """The table of ``decision_cost = "auto"`` against the hand sweep, per system."""
    measured = [r for r in results if r.get("auto")]
    if not measured:
        return []
    lines = [
        '## decision_cost = "auto" against the hand sweep',
        "",
        'One run per seed of `sdql.decision_cost = "auto"` (the search of',
        "`sdql.learn.selection.cost`: cost 0, then the cost-0 policy's mean |return| per",
        "decision, doubled while confirmed, then bisected to its tolerance; then each",
        "candidate held at every decision that would make fewer decisions than the best",
        "cost, tuned from the cost-0 policy, until one is not confirmed; each cost's",
        "probe the per-state rules' training episodes, everything else its defaults)",
        "against the hand sweep's fewest decisions at the target. A seed counts when its",
        f"final evaluation makes at most {WITHIN:.2f}x the sweep's fewest decisions and its",
        "answer was confirmed at the target.",
        "",
        "| system | hand sweep, fewest at the target: decisions (cost) | auto: decisions, "
        "answer (median cost; a hold held throughout) | auto / sweep | seeds within and confirmed | fixed T*: decisions "
        "| auto's episodes per seed | the sweep's | auto / sweep |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for result in measured:
        _, key = table(result)
        best, truth = key["best"], key["truth_row"]
        per_seed = auto_seeds(result)
        auto = row(AUTO_NAME, result["auto"])
        chosen = [p["cost"] for p in per_seed if p["cost"] is not None and p["fixed_hold"] is None]
        held = [
            p["fixed_hold"]
            for p in per_seed
            if p["cost"] is not None and p["fixed_hold"] is not None
        ]
        parts = [f"{float(np.median(chosen)):.3g}"] if chosen else []
        if held:
            parts.append(f"hold {float(np.median(held)):g} s on {len(held)}/{result['seeds']}")
        median = "; ".join(parts) or "none"
        swept = (
            "—" if best is None else f"{best['decisions_mean']:.1f} ({best['name'].split(', ')[1]})"
        )
        ratio = "—" if best is None else f"{auto['decisions_mean'] / best['decisions_mean']:.2f}x"
        both = sum(p["within"] and p["confirmed"] for p in per_seed)
        spent = float(np.mean([p["episodes"] for p in per_seed]))
        sweep = float(np.mean(sweep_episodes(result)))
        t_text = "—" if truth is None else f"{truth['decisions_mean']:.1f}"
        lines.append(
            f"| {result['system']} | {swept} | {auto['decisions_mean']:.1f}, {median} | {ratio} "
            f"| {both}/{result['seeds']} | {t_text} | {spent:,.0f} | {sweep:,.0f} "
            f"| {spent / sweep:.2f}x |"
        )
    return [*lines, ""]


def render(results: list[dict[str, Any]]) -> str:
    out = [
        "# A hold chosen per state: adaptive against the best fixed T and TempoRL",
        "",
        "Generated by `python benchmarks/adaptive_hold.py --render docs/adaptive-hold.json` from",
        "the measurements in `docs/adaptive-hold.json`; every sentence below is computed from them.",
        "The fixed-T truth T* trains from scratch at each candidate and is the largest one",
        "whose median over the seeds of the one-sided Clopper–Pearson lower bound of greedy",
        f"success, at {CONFIDENCE:g} confidence, reaches {TARGET:g} (the range study's",
        "criterion); the per-state rules and the workable rule use the same candidates and",
        "seeds. A seed is *at the target* when its final greedy success (measured, not its",
        f"bound) is at least {TARGET:g}.",
        "",
        "## The rules",
        "",
        "Both per-state rules need every candidate to be a whole multiple of the smallest,",
        "T_min, and run a hold of T_j as T_j / T_min primitive steps of T_min, in the same",
        "compiled loop (and the same Gymnasium driver) as a fixed T: so every shorter",
        "candidate's transition inside a long hold starts and ends on a primitive step and is",
        "learned from exactly. A goal or a boundary ends a hold at once; a longer hold from an",
        "earlier state learns that it would have ended there too.",
        "",
        '- **adaptive** (`sdql.selection = "adaptive"`): one Q over (hold, action) per',
        "  state, ε-greedy over all pairs. SMDP Q-learning discounted per primitive step (γ^n",
        "  for a hold of n, Tallec et al. 2019's time-consistent discount), with the target",
        "  r_1 + γ r_2 + … + γ^(n−1) r_n − c + γ^n max Q(s', ·, ·), c = `sdql.decision_cost`",
        "  (TaCoS/TARC's price of an interaction; default 0). Each primitive step updates every",
        "  candidate hold that ends there from every earlier state of the hold (the",
        "  intra-hold updates, TempoRL's skip transitions applied to the joint Q).",
        '- **TempoRL** (`"temporl"`): a port of the tabular agent of Biedenkapp et al.,',
        "  *TempoRL: Learning When to Act*, ICML 2021 (code: github.com/automl/TempoRL,",
        "  `run_tabular_experiments.py`), on sdql's k-NN state. An action Q at the primitive",
        "  step picks the action ε-greedily; a skip Q conditioned on that action picks the",
        "  hold ε-greedily (J = the number of candidates). After each primitive step the",
        "  action Q makes a one-step Q-learning update, then every skip from an earlier state",
        "  of the hold that ends here makes an n-step update bootstrapping from the action",
        "  Q's max. Where the port differs, and why: the skips are the candidate holds, not",
        "  1 … J steps (the same candidates as every other method); the bootstrap discount",
        "  is γ^n for a skip of n (the repository's code uses γ^(steps so far − 1), which",
        "  equals it only at γ = 1, its gridworlds' setting); a hold ends at a terminal state",
        "  (the repository repeats the last reward to the skip's end); greedy ties are broken",
        "  at random like every sdql choice (the repository prefers the longer skip).",
        '- **decision cost "auto"** (`sdql.decision_cost = "auto"` with `"adaptive"`): the',
        "  fewest greedy decisions per episode whose success is confirmed at the target, by",
        "  the workable search's one-sided Clopper–Pearson bound and error spending, per cost.",
        "  Cost 0 trains from scratch; the first raised cost is the cost-0 policy's mean",
        "  |return| per decision, and each next one doubles the last confirmed, warm-started",
        f"  from its Q table, trained 1/{SETTLE_SHARE} of a run before its first check; once one",
        "  fails (not confirmed within one run's episodes), the cost is bisected between the",
        f"  last confirmed and the first failed down to a factor {1 + AutoCost().tolerance:g}; growth also ends after",
        f"  {cost_search.PLATEAU} confirmed raises without {cost_search.SAVING:.0%} fewer decisions. The answer is the confirmed",
        "  cost with the fewest decisions, acting with the Q table it was confirmed with.",
        "  Then each candidate held at every decision whose decisions, over an episode as long",
        "  as the answer's, would be fewer (its primitive steps / the hold's) is trained with",
        f"  only that hold offered, from the cost-0 policy's Q table, for at most 1/{SETTLE_SHARE} of a run,",
        "  in ascending order until one is not confirmed; a confirmed one with fewer decisions",
        "  becomes the answer (no cost paid for itself).",
        "",
    ]
    out += summary(results)
    out += auto_summary(results)
    for result in results:
        rows, _ = table(result)
        out += [
            f"## {result['system']}",
            "",
            f"Candidates {', '.join(f'{t:g}' for t in result['candidates'])}; {result['seeds']} seeds; "
            f"training episodes: a fixed-T run the config's, the workable rule up to 3 times "
            f"that, the per-state rules {_times_that(result['spec']['budget'])}; per-state γ {result['per_state_gamma']:.4g} "
            f"per primitive step of {min(result['candidates']):g}"
            + "".join(
                f"; the per-state rules with `{item}`" for item in result.get("per_state_sets", [])
            )
            + (
                f"; every run with `{'`, `'.join(result['spec']['sets'])}`."
                if result["spec"].get("sets")
                else "."
            ),
            "",
            "| method | greedy success (95% interval) | seeds at target | decisions mean / median "
            "| primitive steps | episodes until target held (median) | wall s (median) |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            low, high = r["interval"]
            held = "never on some seed" if r["first_held"] is None else f"{r['first_held']:.0f}"
            out.append(
                f"| {r['name']} | {r['success']:.1%} ({low:.1%}–{high:.1%}) | {r['seeds_at_target']}/{result['seeds']} "
                f"| {r['decisions_mean']:.1f} / {r['decisions_median']:.0f} | {r['primitive_mean']:.1f} "
                f"| {held} | {r['wall_s']:.1f} |"
            )
        out += ["", *verdicts(result), ""]
        sweep = [row(k, v) for k, v in result["methods"].items() if k.startswith("adaptive")]
        out += [
            "- Adaptive by cost (pooled success, seeds at the target, mean decisions): "
            + "; ".join(
                f"{r['name'].split(', ')[1]}: {r['success']:.1%}, {r['seeds_at_target']}/"
                f"{result['seeds']}, {r['decisions_mean']:.1f}"
                for r in sweep
            )
            + "."
        ]
        out += [_histogram_line(result, name) for name in ("temporl", _best_name(result))]
        out += [""]
        for stem, caption in (
            ("decisions", "decisions against success, per cost"),
            ("hold-map", "the greedy hold of the fewest-decisions adaptive run, seed 0"),
        ):
            if (FIGURES / f"{result['system']}-{stem}.png").is_file():
                out += [
                    f"![{result['system']}: {caption}](adaptive-hold/{result['system']}-{stem}.png)",
                    "",
                ]
        fixed = result["fixed"]
        out += [
            "Fixed-T truth by candidate (median success over seeds): "
            + ", ".join(
                f"{t} → {np.median([r['success'] for r in runs]):.1%}" for t, runs in fixed.items()
            )
            + ".",
            *floor_lines(result),
            *budget_lines(result),
            *auto_lines(result),
            "",
        ]
    missing = [system for system in SYSTEMS if system not in {r["system"] for r in results}]
    if missing:
        out += ["## Not measured", "", f"{', '.join(missing)}: not in the measurements above.", ""]
    return "\n".join(out) + "\n"


FIGURES = Path("docs/adaptive-hold")


def decisions_figure(result: dict[str, Any]) -> None:
    """Decisions against success over the cost sweep, drawn from the measurements."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdql.plots.holds import decisions_against_success

    FIGURES.mkdir(parents=True, exist_ok=True)
    _, key = table(result)
    system = result["system"]
    points: list[dict[str, Any]] = []
    for name, runs in result["methods"].items():
        r = row(name, runs)
        if name.startswith("adaptive"):
            points.append({"cost": float(name.split("cost ")[1]), **_point(r)})
        else:
            points.append({"label": name, **_point(r)})
    if key["truth_row"] is not None:
        points.append({"label": key["truth_row"]["name"], **_point(key["truth_row"])})
    if result.get("auto"):
        points.append({"label": AUTO_NAME, **_point(row(AUTO_NAME, result["auto"]))})
    fig = decisions_against_success(
        points, f"{system}: decisions against success", result["target"]
    )
    fig.savefig(FIGURES / f"{system}-decisions.png", dpi=100)
    plt.close(fig)


def hold_map_figure(result: dict[str, Any]) -> None:
    """The hold map of the fewest-decisions adaptive run's seed 0, trained again (the
    same seed and settings give the same learner)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdql.plots.holds import hold_map

    best = table(result)[1]["best"]
    if best is None:
        return
    system = result["system"]
    sets = [
        f"sdql.sample_times={_times(result['candidates'])}",
        f"learning.gamma={result['per_state_gamma']:.6g}",
        "sdql.selection=adaptive",
        f"sdql.decision_cost={best['name'].split('cost ')[1]}",
        "run.seed=0",
        *result["spec"].get("sets", []),
        *result.get("per_state_sets", []),
    ]
    learner = build_learner(load(system, sets))
    learner.learn(int(learning_of(system)["episodes"]) * result["spec"]["budget"])
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig = hold_map(learner)
    fig.savefig(FIGURES / f"{system}-hold-map.png", dpi=90, bbox_inches="tight")
    plt.close(fig)


def _point(r: dict[str, Any]) -> dict[str, float]:
    return {"decisions": r["decisions_mean"], "success": r["success"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", default=",".join(SYSTEMS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--out", default="docs/adaptive-hold.json")
    parser.add_argument("--render", default=None, help="render the doc from this JSON, no runs")
    parser.add_argument(
        "--figures",
        action="store_true",
        help="with --render: also draw the hold maps (trains each system's seed 0 again)",
    )
    parser.add_argument(
        "--auto-again",
        action="store_true",
        help="run decision cost auto again on --systems, keeping every other stored run",
    )
    args = parser.parse_args(argv)
    if args.render:
        results = json.loads(Path(args.render).read_text())
        for result in results:
            decisions_figure(result)
            if args.figures and result["system"] in args.systems.split(","):
                hold_map_figure(result)
        Path(args.render).with_suffix(".md").write_text(render(results))
        return 0
    out = Path(args.out)
    results = json.loads(out.read_text()) if out.exists() else []
    for system in args.systems.split(","):
        if system not in SYSTEMS:
            print(
                f"--systems: unknown system {system!r}, one of {', '.join(SYSTEMS)}",
                file=sys.stderr,
            )
            return 2
        earlier = next((r for r in results if r["system"] == system), None)
        results = [r for r in results if r["system"] != system]
        results.append(measure(system, args.seeds, earlier, args.auto_again))
        order = list(SYSTEMS)
        results.sort(key=lambda r: order.index(r["system"]) if r["system"] in order else len(order))
        out.write_text(json.dumps(results, indent=1, default=float))  # after each system
        out.with_suffix(".md").write_text(render(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
