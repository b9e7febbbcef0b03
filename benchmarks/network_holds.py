"""A hold chosen per state on the network against the best fixed hold, from scratch.

    python benchmarks/network_holds.py [--systems a,b] [--seeds 5] [--out docs/network-holds.json]
    python benchmarks/network_holds.py --render docs/network-holds.json   # the doc, no runs

Per system (a ``[network]`` config), one candidate set, ``--seeds`` seeds each:

* **fixed T**: the network at each candidate alone (``sdql.selection = "value"`` with
  one T), from scratch; a candidate is workable when the median over the seeds of the
  one-sided Clopper–Pearson lower bound of its final success reaches the target (the
  range study's criterion, :mod:`sdql.experiments.range_study`). The best fixed hold is
  the largest workable candidate: the fewest decisions a fixed hold makes at the target;
* **adaptive** (``"adaptive"``) over every candidate at each decision cost of the
  system's sweep; the row "adaptive, fewest" is the cost with the fewest mean decisions
  whose final success reaches the target on every seed;
* **TempoRL's t-DQN** (``"temporl"``, :mod:`sdql.learn.network.temporl`) over the same
  candidates.

Every run trains the same way: ``min_episodes`` first (a system's own, else none), then
``check`` episodes at a time, each followed by ``check_rollouts`` greedy rollouts, until
one such check reaches the target or ``episodes`` are spent
(DQN's greedy policy swings from one check to the next; the first check at the target
is where a user would stop it). Then ``rollouts`` greedy rollouts, of seeds other than
the checks', give its success and decisions. The per-state rules (adaptive and
TempoRL) discount per primitive step (the smallest candidate) by the config's γ
(``GAMMA_RULE``), as TempoRL's t-DQN and Dynamic Frame-skip DQN do, and as each fixed T
discounts per its own decision. Earlier measurements raised it to T_min / T*, T* the
best fixed hold, so that a second counted as at T* (adaptive_hold.py's convention); the
page keeps what they found.

Everything is measured here; nothing is copied from elsewhere.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import multiprocessing
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from sdql.experiments.config import build_learner, load
from sdql.learn.evaluation import wilson_interval
from sdql.learn.selection import confidence as conf

TARGET = 0.95
CONFIDENCE = 0.95
#: Seeds of the checks' rollouts: 10_000 + the episodes trained (the final rollouts
#: take the learner's own evaluation stream).
CHECK_SEED = 10_000

#: The per-state runs' γ per primitive step: "primitive", the config's γ (the field's
#: convention); "matched", γ^(T_min / T*), a second discounted as at the best fixed hold
#: T*. Matched, the quadrotor's per-primitive-step horizon was 400 steps (γ 0.9975 per
#: 0.01 s), and its adaptive runs at cost 0 reached the target on 2 of 5 seeds; on seed 0,
#: which failed both ways under it (2.0%, and 2.5% with the distance cost scaled to a
#: second at T*), γ 0.99 per primitive step reached 89% at cost 0 and 90.5% at cost 1.
GAMMA_RULE = "primitive"
#: How the page names each rule.
GAMMA_RULES = {
    "primitive": "the config's γ",
    "matched": "matched: a second discounted as at the best fixed hold",
}

SYSTEMS: dict[str, dict[str, Any]] = {
    "cartpole-v1-network": {
        "times": [0.02, 0.04, 0.08, 0.16],
        # CartPole earns 1 a step: a cost of 1 prices a decision at one step's reward.
        "costs": [0.5, 1.0, 2.0, 4.0],
        # The config's own screening: 20 greedy rollouts every 25 episodes.
        "episodes": 3000,
        "check": 25,
        "check_rollouts": 20,
        "rollouts": 200,
    },
    "quadrotor-network": {
        "times": [0.01, 0.02, 0.04, 0.08],
        # The hover pays 100 at the goal and a small cost per step of distance before it.
        # With checks from the first episodes, 1 reached the target on 3 of 5 seeds and
        # 0.5, 2 and 4 on at most 1; 0.5 and 4 are left out of this sweep for time.
        "costs": [1.0, 2.0],
        # The config's screening: 50 greedy rollouts every 250 episodes, from episode
        # 3,000 on, where ε (1 to 0.05 over the first 3,000) ends. With checks from the
        # first episodes (at 0.01 s its workable rule confirmed after about 1,250:
        # docs/network-q.md), the runs stopped after 1,000 to 4,000 episodes, most
        # with ε still falling (the earlier measurement, on the page).
        "min_episodes": 3000,
        "episodes": 4000,
        "check": 250,
        "check_rollouts": 50,
        "rollouts": 200,
    },
    "acrobot-v1-network": {
        # Holds of 1, 2, 4, 8 and 16 of Acrobot-v1's 0.2 s steps. 16 (3.2 s) was added
        # when 8, the largest candidate then, was the best fixed hold: a hold per state
        # can only make fewer decisions than the best fixed hold with longer ones to
        # choose from, as on LunarLander (at 3.2 s alone, seeds 0 and 1 reached 56% and
        # 20% within 800 episodes).
        "times": [0.2, 0.4, 0.8, 1.6, 3.2],
        # Acrobot pays -1 a step: a cost of 1 prices a decision at one step's reward.
        # Cost 0.5 is left out of this sweep for time (cost 0 runs as everywhere); 8 made
        # more decisions than 4 when first measured (checks from the first episode).
        "costs": [1.0, 2.0, 4.0],
        # The config's own screening: 20 greedy rollouts every 25 episodes, from episode
        # 300 on. With checks from the first episodes, the runs at 1.6 s and per state
        # stopped after 25 to 250 episodes (medians 50 to 100), ε (1 to 0.1 over the
        # first 50) often still falling and the holds not yet shaped by their cost (the
        # earlier measurement, on the page). 300 lies within the 200 to 1,000 episodes of
        # the Zoo's 1e5 steps. At most 800.
        "min_episodes": 300,
        "episodes": 800,
        "check": 25,
        "check_rollouts": 20,
        "rollouts": 200,
    },
    "lunarlander-v3-network": {
        # Holds of 2, 4, 8 and 16 frames: from scratch, 8 frames was the largest hold
        # workable at this target on the grid measured when these were chosen (9, added
        # later, is too; 10 is not: docs/workable-range.md), so the candidates reach past
        # it, where a hold per state may go.
        "times": [0.04, 0.08, 0.16, 0.32],
        # Per frame the shaping moves the return by about one and the main engine costs
        # 0.3 (Gymnasium's LunarLander): a cost of 0.3 prices a decision at a frame of
        # the main engine, 1 at about a frame of the shaping.
        "costs": [0.3, 1.0],
        # A landing on half the episodes, as in docs/workable-range.md (the page gives the
        # reason): at one frame no seed reached 95%.
        "target": 0.5,
        # 550 episodes: the config's, about 3e5 steps at one frame; a check of 50 greedy
        # rollouts every 25.
        "episodes": 550,
        "check": 25,
        "check_rollouts": 50,
        "rollouts": 200,
    },
}


def target_of(spec: dict[str, Any]) -> float:
    """The greedy success a system's runs must reach: its own, else ``TARGET``."""
    return float(spec.get("target", TARGET))


def one_run(system: str, spec: dict[str, Any], seed: int, sets: list[str]) -> dict[str, Any]:
    """Train until a greedy check reaches the target (or the episodes are spent), then
    evaluate."""
    learner = build_learner(load(system, [f"run.seed={seed}", *sets]))
    first_held: int | None = None
    began = time.perf_counter()
    # A system's ``min_episodes`` are trained before the first check (none by default).
    learner.learn(spec.get("min_episodes", 0))
    while learner.episodes_ < spec["episodes"]:
        learner.learn(min(spec["check"], spec["episodes"] - learner.episodes_))
        check = learner.evaluate(spec["check_rollouts"], seed=CHECK_SEED + learner.episodes_)
        if check.success_rate >= target_of(spec):
            first_held = learner.episodes_
            break
    wall = time.perf_counter() - began
    evaluation = learner.evaluate(spec["rollouts"])
    t_min = min(spec["times"])
    primitive = (
        evaluation.primitive_steps
        if evaluation.hold_counts is not None
        else evaluation.steps * round(evaluation.sample_time / t_min)
    )
    return {
        "seed": seed,
        "successes": int(evaluation.successes.sum()),
        "rollouts": evaluation.n,
        "success": evaluation.success_rate,
        "decisions": evaluation.steps.tolist(),
        "primitive": [int(p) for p in primitive],
        "first_held": first_held,
        "episodes": learner.episodes_,
        "wall_s": wall,
        "holds": evaluation.to_dict().get("hold_histogram"),
    }


def runs(
    system: str, spec: dict[str, Any], seeds: int, sets: list[str], workers: int = 1
) -> list[dict[str, Any]]:
    """One method's runs, ``workers`` seeds at once (each seed's run is the same
    whichever process runs it)."""
    args = [(system, spec, seed, sets) for seed in range(seeds)]
    if workers > 1:
        # Spawned, not forked: every worker imports torch afresh.
        context = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
            done = list(pool.map(one_run, *zip(*args, strict=True)))
    else:
        done = [one_run(*a) for a in args]
    out = []
    for seed, run in enumerate(done):
        print(
            f"  {system} {' '.join(sets)} seed {seed}: success {run['success']:.3f}, "
            f"decisions {np.mean(run['decisions']):.1f}, {run['episodes']} episodes, "
            f"{run['wall_s']:.1f} s",
            flush=True,
        )
        out.append(run)
    return out


def _times(values: list[float]) -> str:
    return "[" + ", ".join(f"{t:g}" for t in values) + "]"


def workable(fixed: list[dict[str, Any]], target: float) -> bool:
    """The range study's criterion over one candidate's seeds."""
    level = 1.0 - CONFIDENCE
    bounds = [conf.lower_bound(r["successes"], r["rollouts"], level) for r in fixed]
    return float(np.median(bounds)) >= target


def measure(
    system: str, seeds: int, earlier: dict[str, Any] | None, save: Any = None, workers: int = 1
) -> dict[str, Any]:
    """Every run of ``system``, ``workers`` seeds at once; an ``earlier`` result's runs
    of the same candidates and seeds are kept (a longer sweep adds only its new costs, a
    killed one resumes after its last method). ``save(partial)``, when given, keeps the
    result so far after each method's runs."""
    spec = SYSTEMS[system]
    times = spec["times"]
    findings = earlier_findings(earlier)
    old = earlier or {"fixed": {}, "adaptive": {}, "temporl": None}
    if earlier is not None and (
        earlier["seeds"] != seeds or protocol(earlier["spec"]) != protocol(spec)
    ):
        findings.append(summary(earlier))  # another protocol: every method runs again
        earlier = None
        old = {"fixed": {}, "adaptive": {}, "temporl": None}
    elif earlier is not None and earlier.get("gamma_rule", "matched") != GAMMA_RULE:
        findings.append(summary(earlier))  # another γ: the per-state methods run again
        old = {**old, "adaptive": {}, "temporl": None}
    result: dict[str, Any] = {
        "system": system,
        "candidates": times,
        "seeds": seeds,
        "target": target_of(spec),
        "confidence": CONFIDENCE,
        "spec": spec,
        "truth": None,
        "gamma_rule": GAMMA_RULE,
        "per_state_gamma": None,
        "fixed": {},
        "adaptive": {},
        "temporl": None,
    }
    if findings:
        result["earlier"] = findings

    def kept(section: str, key: str, sets: list[str]) -> None:
        """``section``'s runs of ``key``: the earlier result's, or measured now."""
        result[section][key] = (old.get(section) or {}).get(key) or runs(
            system, spec, seeds, sets, workers
        )
        if save is not None:
            save(result)

    for t in times:
        kept("fixed", f"{t:g}", ["sdql.selection=value", f"sdql.sample_times=[{t:g}]"])
    fixed = result["fixed"]
    good = [t for t in times if workable(fixed[f"{t:g}"], target_of(spec))]
    truth = max(good) if good else None
    per_state_gamma = float(load(system)["learning"]["gamma"])  # GAMMA_RULE's
    per_state = [
        "sdql.selection=adaptive",
        f"sdql.sample_times={_times(times)}",
        f"learning.gamma={per_state_gamma:.6g}",
    ]
    if earlier is not None and earlier.get("per_state_gamma") != float(f"{per_state_gamma:.6g}"):
        old = {**old, "adaptive": {}, "temporl": None}  # the config's γ changed
    result["truth"] = truth
    result["per_state_gamma"] = float(f"{per_state_gamma:.6g}")
    for c in [0.0, *spec["costs"]]:
        kept("adaptive", f"{c:g}", [*per_state, f"sdql.decision_cost={c:g}"])
    temporl_sets = [*per_state[1:], "sdql.selection=temporl"]
    result["temporl"] = old.get("temporl") or runs(system, spec, seeds, temporl_sets, workers)
    return result


def protocol(spec: dict[str, Any]) -> dict[str, Any]:
    """What a system's runs depend on: its spec but the costs (a longer sweep adds only
    its new costs), with no minimum episodes stated as none."""
    return {"min_episodes": 0} | {k: v for k, v in spec.items() if k != "costs"}


def earlier_findings(result: dict[str, Any] | None) -> list[dict[str, Any]]:
    """What earlier measurements of a stored ``result``'s system found, oldest first
    (one, unlisted, in results stored before there could be several)."""
    found = (result or {}).get("earlier")
    return [] if not found else [found] if isinstance(found, dict) else list(found)


# ----------------------------------------------------------------------- the doc
def row(name: str, seeds: list[dict[str, Any]], target: float) -> dict[str, Any]:
    """One method's runs pooled: success and its interval, decisions, training."""
    successes = sum(r["successes"] for r in seeds)
    n = sum(r["rollouts"] for r in seeds)
    decisions = np.concatenate([np.asarray(r["decisions"], dtype=float) for r in seeds])
    primitive = np.concatenate([np.asarray(r["primitive"], dtype=float) for r in seeds])
    return {
        "name": name,
        "success": successes / n,
        "successes": successes,
        "rollouts": n,
        "interval": wilson_interval(successes, n),
        "seeds_at_target": sum(r["success"] >= target for r in seeds),
        "seeds": len(seeds),
        "decisions": float(decisions.mean()),
        "primitive": float(primitive.mean()),
        "held": sum(r["first_held"] is not None for r in seeds),
        "episodes": float(np.median([r["episodes"] for r in seeds])),
        "wall_s": float(np.median([r["wall_s"] for r in seeds])),
    }


def rows(result: dict[str, Any]) -> dict[str, Any]:
    """``table``: every row; ``best_fixed``: the best fixed hold's; ``reaching``: the
    adaptive costs at the target on every seed; ``fewest``: the one of them with the
    fewest decisions; ``temporl``."""
    truth, target = result["truth"], result["target"]
    fixed = [
        row(f"fixed T = {t}" + (" (best fixed hold)" if float(t) == truth else ""), r, target)
        for t, r in result["fixed"].items()
    ]
    adaptive = [row(f"adaptive, cost {c}", r, target) for c, r in result["adaptive"].items()]
    temporl = row("TempoRL t-DQN", result["temporl"], target) if result.get("temporl") else None
    best_fixed = next((r for r in fixed if r["name"].endswith("(best fixed hold)")), None)
    reaching = [r for r in adaptive if r["seeds_at_target"] == r["seeds"]]
    fewest = min(reaching, key=lambda r: r["decisions"]) if reaching else None
    table = fixed + adaptive + ([temporl] if temporl else [])
    if fewest is not None:
        table.append(fewest | {"name": f"adaptive, fewest ({fewest['name'].split(', ')[1]})"})
    return {
        "table": table,
        "best_fixed": best_fixed,
        "reaching": reaching,
        "fewest": fewest,
        "temporl": temporl,
    }


def summary(result: dict[str, Any]) -> dict[str, Any]:
    """What a stored result measured, kept when its system is measured another way."""
    found = rows(result)

    def brief(r: dict[str, Any] | None) -> dict[str, Any] | None:
        keys = ("name", "decisions", "success", "seeds_at_target", "seeds")
        return None if r is None else {k: r[k] for k in keys}

    return {
        "candidates": result["candidates"],
        "costs": [float(c) for c in result["adaptive"]],
        "min_episodes": result["spec"].get("min_episodes", 0),
        "episodes": result["spec"]["episodes"],
        "gamma_rule": result.get("gamma_rule", "matched"),
        "per_state_gamma": result["per_state_gamma"],
        "truth": result["truth"],
        "best_fixed": brief(found["best_fixed"]),
        "fewest": brief(found["fewest"]),
        "temporl": brief(found["temporl"]),
        "against_temporl": brief(as_good_as_temporl(found)),
    }


def earlier_sentence(system: str, e: dict[str, Any]) -> list[str]:
    """One sentence on what an earlier measurement of ``system`` found."""
    how = (
        (
            f"candidates {', '.join(f'{t:g}' for t in e['candidates'])} s, costs "
            f"{', '.join(f'{c:g}' for c in e['costs'])}"
        )
        + (
            f", at least {e['min_episodes']:,} episodes before the first check"
            if e["min_episodes"]
            else ", checks from the first episodes on"
        )
        + ", per-state γ "
        + (f"{e['per_state_gamma']:g} per primitive step " if e.get("per_state_gamma") else "")
        + f"({GAMMA_RULES[e.get('gamma_rule', 'matched')]})"
    )
    best, fewest = e["best_fixed"], e["fewest"]
    found = (
        "no best fixed hold"
        if best is None
        else f"the best fixed hold T = {e['truth']:g} with {best['decisions']:.1f} decisions "
        f"per episode at {_percent(best['success'])}"
    )
    if fewest is None:
        found += ", and no decision cost at the target on every seed"
    else:
        found += (
            f", and {fewest['name']} with {fewest['decisions']:.1f} at "
            f"{_percent(fewest['success'])}"
        )
        if best is not None:
            found += f": {fewest['decisions'] / best['decisions']:.2f}x"
    temporl, rival = e.get("temporl"), e.get("against_temporl")
    if temporl is not None:
        found += (
            f"; TempoRL's t-DQN made {temporl['decisions']:.1f} at "
            f"{_percent(temporl['success'])}, "
            + (
                "no decision cost reaching that success"
                if rival is None
                else f"and of the costs at least as successful, {rival['name']} the fewest, "
                f"{rival['decisions']:.1f} at {_percent(rival['success'])}"
            )
        )
    return [f"{system}: an earlier measurement ({how}) found {found}."]


def _percent(x: float) -> str:
    return f"{100 * x:.1f}%"


def verdict(result: dict[str, Any]) -> list[str]:
    """The comparison's sentences, from the rows."""
    system, found = result["system"], rows(result)
    best_fixed, fewest, temporl = found["best_fixed"], found["fewest"], found["temporl"]
    lines = []
    if not result["adaptive"]:
        return [
            f"{system}: only the fixed holds are measured so far; adaptive and TempoRL are not."
        ]
    if best_fixed is None:
        lines.append(
            f"{system}: no fixed candidate is workable: no best fixed hold to compare with."
        )
    elif fewest is None:
        lines.append(
            f"{system}: no decision cost reached the target on every seed; the best fixed "
            f"hold, T = {result['truth']:g}, makes {best_fixed['decisions']:.1f} decisions."
        )
    else:
        ratio = fewest["decisions"] / best_fixed["decisions"]
        as_good = fewest["success"] >= best_fixed["success"]
        lines.append(
            f"{system}: {fewest['name']} makes {fewest['decisions']:.1f} decisions per episode "
            f"against {best_fixed['decisions']:.1f} at the best fixed hold, T = "
            f"{result['truth']:g}: {ratio:.2f}x ({'meets' if ratio <= 0.7 else 'misses'} the "
            f"0.7x target), at a pooled success of {_percent(fewest['success'])} against "
            f"{_percent(best_fixed['success'])} ("
            + (
                "no lower"
                if as_good
                else f"lower: {fewest['successes']:,} of {fewest['rollouts']:,} rollouts "
                f"against {best_fixed['successes']:,} of {best_fixed['rollouts']:,}"
            )
            + ")."
        )
        if not as_good:
            lines += fewest_no_lower(system, found)
    if fewest is not None and temporl is not None and temporl["seeds_at_target"] < temporl["seeds"]:
        lines.append(
            f"{system}: TempoRL's t-DQN reaches the target on {temporl['seeds_at_target']}/"
            f"{temporl['seeds']} seeds (pooled success {_percent(temporl['success'])}, "
            f"{temporl['decisions']:.1f} decisions per episode over {temporl['primitive']:.1f} "
            f"primitive steps), {fewest['name']} on {fewest['seeds_at_target']}/"
            f"{fewest['seeds']} ({_percent(fewest['success'])}): by this page's rule (both at "
            "the target on every seed) the two are not compared on decisions; the looser "
            "reading below compares them."
        )
    elif fewest is not None and temporl is not None:
        fewer = fewest["decisions"] <= temporl["decisions"]
        no_lower = fewest["success"] >= temporl["success"]
        lines.append(
            f"{system}: against TempoRL's t-DQN ({temporl['decisions']:.1f} decisions, "
            f"success {_percent(temporl['success'])}, {temporl['seeds_at_target']}/"
            f"{temporl['seeds']} seeds at the target), adaptive makes "
            f"{'no more' if fewer else 'more'} decisions at "
            f"{'equal or better' if no_lower else 'lower'} success "
            f"({_percent(fewest['success'])})."
        )
    lines += against_temporl(system, found)
    lines += ended_early(system, result, found)
    for finding in earlier_findings(result):
        lines += earlier_sentence(system, finding)
    return lines


def fewest_no_lower(system: str, found: dict[str, Any]) -> list[str]:
    """Where the fewest decisions come at a lower success than the best fixed hold's:
    the cost with the fewest among those at the target on every seed and at a pooled
    success no lower."""
    best = found["best_fixed"]
    level = [r for r in found["reaching"] if r["success"] >= best["success"]]
    if not level:
        return [
            f"{system}: no decision cost at the target on every seed has a pooled success "
            f"as high as the best fixed hold's {_percent(best['success'])}."
        ]
    r = min(level, key=lambda r: r["decisions"])
    ratio = r["decisions"] / best["decisions"]
    return [
        f"{system}: at a pooled success no lower, the fewest decisions are {r['name']}'s, "
        f"{r['decisions']:.1f} per episode at {_percent(r['success'])}: {ratio:.2f}x "
        f"({'meets' if ratio <= 0.7 else 'misses'} the 0.7x target)."
    ]


def targets(results: list[dict[str, Any]]) -> list[str]:
    """Over the systems: where a hold per state makes at most 0.7x the best fixed hold's
    decisions at a success no lower (a cost at the target on every seed), and where no
    more than TempoRL's t-DQN at an equal or better success, by this page's rule (the
    fewest cost and TempoRL both at the target on every seed) and by the looser
    reading."""
    fewer, strict, compared, loose = [], [], [], []
    for result in results:
        system, found = result["system"], rows(result)
        best, temporl = found["best_fixed"], found["temporl"]
        if best is not None and any(
            r["decisions"] <= 0.7 * best["decisions"] and r["success"] >= best["success"]
            for r in found["reaching"]
        ):
            fewer.append(system)
        fewest = found["fewest"]
        if fewest is not None and temporl is not None:
            if temporl["seeds_at_target"] == temporl["seeds"]:
                compared.append(system)
                if (
                    fewest["decisions"] <= temporl["decisions"]
                    and fewest["success"] >= temporl["success"]
                ):
                    strict.append(system)
        rival = as_good_as_temporl(found)
        if temporl is not None and rival is not None and rival["decisions"] <= temporl["decisions"]:
            loose.append(system)
    n = len(results)

    def named(systems: list[str]) -> str:
        return f" ({', '.join(systems)})" if systems else ""

    return [
        "Over the systems, a hold per state makes at most 0.7x the decisions per episode of "
        "the best fixed hold, at a pooled success no lower, by a cost at the target on "
        f"every seed, on {len(fewer)} of {n}{named(fewer)}. It makes no more decisions "
        "than TempoRL's t-DQN at an equal or better pooled success by the looser reading "
        f"on {len(loose)} of {n}{named(loose)}; this page's rule compares the two only "
        "where both reach the target on every seed, "
        + (
            "which they do on none here."
            if not compared
            else f"which they do on {len(compared)}{named(compared)}, and there it holds "
            f"on {len(strict)}{named(strict)}."
        ),
        "",
    ]


def ended_early(system: str, result: dict[str, Any], found: dict[str, Any]) -> list[str]:
    """A sentence per decision cost below the target whose episodes last at most half the
    best fixed hold's primitive steps: its greedy policy fails early (a failure ends an
    episode), which its decision count alone would not show."""
    best = found["best_fixed"]
    if best is None:
        return []
    costs = [
        row(f"adaptive, cost {c}", runs, result["target"])
        for c, runs in result["adaptive"].items()
        if float(c) > 0
    ]
    short = [
        r
        for r in costs
        if r["success"] < result["target"] and r["primitive"] <= 0.5 * best["primitive"]
    ]
    return [
        f"{system}: {r['name']}'s episodes last {r['primitive']:.1f} primitive steps on "
        f"average ({r['decisions']:.1f} decisions), against {best['primitive']:.1f} at the best "
        f"fixed hold, at a pooled success of {_percent(r['success'])}: its greedy policy "
        "fails early (a failure ends the episode), so its few decisions are no saving."
        for r in short
    ]


def as_good_as_temporl(found: dict[str, Any]) -> dict[str, Any] | None:
    """The decision cost with the fewest decisions among those whose pooled success is
    at least TempoRL's (no rule on seeds), or None."""
    temporl = found["temporl"]
    adaptive = [r for r in found["table"] if r["name"].startswith("adaptive, cost")]
    as_good = [r for r in adaptive if temporl is not None and r["success"] >= temporl["success"]]
    return min(as_good, key=lambda r: r["decisions"]) if as_good else None


def against_temporl(system: str, found: dict[str, Any]) -> list[str]:
    """The issue's reading of "no more decisions than TempoRL at equal or better
    success": any decision cost whose pooled success is at least TempoRL's (no rule on
    seeds), the fewest decisions among them; per 100 primitive steps beside it, since an
    episode that fails early is short."""
    temporl = found["temporl"]
    adaptive = [r for r in found["table"] if r["name"].startswith("adaptive, cost")]
    if temporl is None or not adaptive:
        return []
    best = as_good_as_temporl(found)
    if best is None:
        return [
            f"{system}, any cost against TempoRL's t-DQN: no decision cost reaches its "
            f"pooled success of {_percent(temporl['success'])}."
        ]

    def rate(r: dict[str, Any]) -> float:
        return 100 * r["decisions"] / r["primitive"]

    fewer = best["decisions"] <= temporl["decisions"]
    return [
        f"{system}, any cost against TempoRL's t-DQN (pooled success at least its "
        f"{_percent(temporl['success'])}, no rule on seeds): {best['name']} makes "
        f"{best['decisions']:.1f} decisions per episode at {_percent(best['success'])}, "
        f"TempoRL {temporl['decisions']:.1f}: {'no more' if fewer else 'more'} per episode; "
        f"per 100 primitive steps {rate(best):.1f} against {rate(temporl):.1f}."
    ]


def render(results: list[dict[str, Any]]) -> str:
    lines = [
        "# A hold chosen per state on the network, against the best fixed hold",
        "",
        "Generated by `python benchmarks/network_holds.py --render docs/network-holds.json` "
        "from the measurements in `docs/network-holds.json` (`python "
        "benchmarks/network_holds.py` measures them). Each run is the system's `[network]` "
        "config from scratch, trained (past a system's minimum episodes, where it states "
        "one) until a greedy check reaches the target of "
        f"{TARGET:.0%}, or a system's own where it states one, or until its episodes are "
        "spent, then evaluated on its final greedy "
        "rollouts; a fixed T is workable when the median over the seeds of the one-sided "
        f"Clopper–Pearson lower bound at {CONFIDENCE:.0%} confidence reaches the target, "
        "and the best fixed hold is the largest workable T. The adaptive rows hold per "
        "state over the same candidates, discounted per primitive step as each section "
        'states; "adaptive, fewest" is the cost with the fewest decisions whose final '
        "success reaches the target on every seed; TempoRL's "
        "t-DQN holds per state over the same candidates. Success is pooled over the seeds "
        "with its Wilson 95% interval; a comparison at equal or better success (a pooled "
        "success at least the other's) is made only where both reach the target on every "
        "seed. Against TempoRL a looser reading is given as well: the cost with the fewest "
        "decisions among those whose pooled success is at least TempoRL's, seeds aside, "
        "with decisions per 100 primitive steps beside decisions per episode (an episode "
        "that fails early is short, and makes few decisions for that).",
        "",
        *targets([r for r in results if r["adaptive"]]),
    ]
    for result in results:
        spec = result["spec"]
        table = rows(result)["table"]
        lines += [
            f"## {result['system']}",
            "",
            f"Candidates {', '.join(f'{t:g}' for t in result['candidates'])} s; "
            f"{result['seeds']} seeds; a check of {spec['check_rollouts']} greedy rollouts "
            f"every {spec['check']} episodes"
            + (f" from episode {spec['min_episodes']:,} on" if spec.get("min_episodes") else "")
            + f", at most {spec['episodes']:,}; "
            f"{spec['rollouts']} final rollouts per run"
            + (
                ""  # a result saved before its fixed holds were all measured
                if result["per_state_gamma"] is None
                else f"; per-state γ {result['per_state_gamma']:g} per primitive step of "
                f"{min(result['candidates']):g} s "
                f"({GAMMA_RULES[result.get('gamma_rule', 'matched')]})"
            )
            + "."
            + (
                ""
                if result["target"] == TARGET
                else f" The target here is greedy success >= {result['target']:g}"
                + (
                    f": {TARGET_REASONS[result['system']]()}"
                    if result["system"] in TARGET_REASONS
                    else ""
                )
                + "."
            ),
            "",
            "| method | final success (95% interval) | seeds at target | decisions per "
            "episode (mean) | primitive steps | checks at the target | episodes (median) "
            "| training s (median) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in table:
            low, high = r["interval"]
            lines.append(
                f"| {r['name']} | {_percent(r['success'])} ({_percent(low)}–{_percent(high)}) "
                f"| {r['seeds_at_target']}/{r['seeds']} | {r['decisions']:.1f} "
                f"| {r['primitive']:.1f} | {r['held']}/{r['seeds']} | {r['episodes']:,.0f} "
                f"| {r['wall_s']:.0f} |"
            )
        lines += ["", *verdict(result), ""]
    return "\n".join(lines)


def _lunar_reason() -> str:
    """Why LunarLander's target is below 95%, from docs/network-q.json (the reason the
    workable-range page gives, from the same function)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from workable_range import _lunar_target

    return _lunar_target()


#: Why a system's target is not ``TARGET``, where the page says so (kept apart from
#: ``SYSTEMS``, whose entries are stored in the JSON).
TARGET_REASONS = {"lunarlander-v3-network": _lunar_reason}


def _order(result: dict[str, Any]) -> int:
    return list(SYSTEMS).index(result["system"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", default=",".join(SYSTEMS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--out", default="docs/network-holds.json")
    parser.add_argument("--render", default=None, help="render the doc from this JSON, no runs")
    parser.add_argument("--workers", type=int, default=1, help="processes running seeds at once")
    args = parser.parse_args(argv)
    if args.render:
        results = json.loads(Path(args.render).read_text("utf-8"))
        Path(args.render).with_suffix(".md").write_text(render(results), "utf-8")
        return 0
    out = Path(args.out)
    results = json.loads(out.read_text("utf-8")) if out.exists() else []
    for system in args.systems.split(","):
        if system not in SYSTEMS:
            print(
                f"--systems: unknown system {system!r}, one of {', '.join(SYSTEMS)}",
                file=sys.stderr,
            )
            return 2
        earlier = next((r for r in results if r["system"] == system), None)
        results = [r for r in results if r["system"] != system]
        others = list(results)

        def save(partial: dict[str, Any], others: list[dict[str, Any]] = others) -> None:
            done = sorted([*others, partial], key=_order)
            out.write_text(json.dumps(done, indent=1, default=float) + "\n", "utf-8")

        results.append(measure(system, args.seeds, earlier, save, args.workers))
        results.sort(key=_order)
        out.write_text(json.dumps(results, indent=1, default=float) + "\n", "utf-8")
        out.with_suffix(".md").write_text(render(results), "utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
