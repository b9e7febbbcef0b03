"""The neural Q-function against the table, and against SB3's DQN, in one run each.

For each system, trains the table's config and the network's (``[network]``) with
``sdql train`` over the same seeds, reads each run's ``summary.json`` (the final
evaluation's greedy success and its 95% interval, the T the run reports, episodes,
decisions and training wall time), and renders ``docs/network-q.md`` from the JSON.

``--lunar N`` measures the anchor comparison on LunarLander-v3 at a one-frame hold, on
seeds 0 to N − 1, alternating per seed: sdql's ``lunarlander-v3-network`` and
Stable-Baselines3's DQN with the RL Zoo's hyperparameters (:data:`SB3_DQN`), each to
the same budget of environment steps, each training in a process of its own (PyTorch
at its own thread setting: sdql's ``network.threads``, SB3's default). Both are then
evaluated by the same rule on the same rollouts: :data:`ROLLOUTS` greedy episodes of
the raw ``LunarLander-v3`` from seeds ``EVALUATION_SEED + i``, success by sdql's
``SuccessRule`` (``"auto"``: a terminal reward of at least 100, the lander at rest),
with the Wilson interval, the mean return, environment steps per second and the wall
time of training. ``--lunar-steps`` lists the budgets sdql's first ``--long-seeds``
seeds go on to after every seed has its comparison, evaluated at each along one run
(the learner is not changed by being evaluated; its checkpoint resumes bit for bit).
``--one-thread-seeds K`` runs SB3 once more on the first K seeds with PyTorch at one
thread, as sdql runs it, for reference. SB3 and Box2D are needed for this part only
(``pip install stable-baselines3 "gymnasium[box2d]"``).

Usage::

    nice -n 10 python benchmarks/network_q.py [--seeds 3] [--out runs/network-q]
    nice -n 5 python benchmarks/network_q.py --lunar 5 --lunar-steps 100000,200000,300000 \
        [--long-seeds 5] [--one-thread-seeds 1]
    python benchmarks/network_q.py --render docs/network-q.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from sdql.cli import main as sdql_main

#: system: (what it is, [(learner, config, overrides)]).
SYSTEMS: dict[str, tuple[str, list[tuple[str, str, list[str]]]]] = {
    "quadrotor": (
        "the planar quadrotor (a Crazyflie 2.0) to a hover, T = 0.01 s",
        [("table", "quadrotor-hover", []), ("network", "quadrotor-network", [])],
    ),
    "cartpole-v1": (
        "CartPole-v1 on its compiled twin, T = 0.02 s (one step)",
        [
            ("table", "cartpole-v1", ["--set", "system.compiled=true"]),
            ("network", "cartpole-v1-network", []),
        ],
    ),
}


#: The LunarLander comparison: sdql's config, the environment, the step budget.
LUNAR_CONFIG = "lunarlander-v3-network"
LUNAR_ID = "LunarLander-v3"
LUNAR_STEPS = 100_000
#: sdql's learners: the shipped config, and the config with the Zoo's own network and
#: updates (256 x 256, a gradient step per transition collected).
SDQL_VARIANTS: dict[str, list[str]] = {
    "sdql": [],
    "sdql-zoo": ["network.hidden=[256, 256]", "network.train_every=4", "network.gradient_steps=-1"],
}
#: The seeds whose trial runs chose the shipped config's network and update rate (its
#: comments list them): the doc also compares on the seeds that did not.
TUNING_SEEDS = (0, 1)
#: Greedy rollouts of each trained learner, from seeds EVALUATION_SEED + i.
ROLLOUTS = 100
EVALUATION_SEED = 1_000_000
#: The RL Zoo's DQN on LunarLander (hyperparams/dqn.yml), as SB3's DQN takes them.
SB3_DQN: dict[str, Any] = {
    "learning_rate": 6.3e-4,
    "batch_size": 128,
    "buffer_size": 50_000,
    "learning_starts": 0,
    "gamma": 0.99,
    "target_update_interval": 250,
    "train_freq": 4,
    "gradient_steps": -1,
    "exploration_fraction": 0.12,
    "exploration_final_eps": 0.1,
    "policy_kwargs": {"net_arch": [256, 256]},
}


def greedy_rollouts(policy: Any, episodes: int = ROLLOUTS) -> dict[str, Any]:
    """``episodes`` rollouts of ``policy(obs) -> action`` on the raw environment, episode
    i reset from seed EVALUATION_SEED + i, success by sdql's rule for it (``"auto"``)."""
    import gymnasium as gym

    from sdql.envs.success import with_rule
    from sdql.learn.evaluation import wilson_interval

    env = with_rule(gym.make(LUNAR_ID), "auto")
    returns, successes, lengths = [], [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=EVALUATION_SEED + i)
        total, steps, done = 0.0, 0, False
        info: dict[str, Any] = {}
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += float(reward)
            steps += 1
            done = bool(terminated or truncated)
        returns.append(total)
        successes.append(bool(info["success"]))
        lengths.append(steps)
    env.close()
    landed = sum(successes)
    return {
        "rollouts": episodes,
        "landed": landed,
        "success": landed / episodes,
        "success_ci95": list(wilson_interval(landed, episodes)),
        "mean_return": statistics.fmean(returns),
        "returns": returns,
        "mean_length": statistics.fmean(lengths),
    }


def lunar_sdql(seed: int, budgets: list[int], path: Path, variant: str = "sdql") -> dict[str, Any]:
    """sdql's config (with the overrides of ``variant``, :data:`SDQL_VARIANTS`) trained
    on ``seed`` to each budget of environment steps in turn (one run), evaluated at
    each; the wall time is the whole of ``learn``. The result
    is written to ``path`` and the learner to ``path`` with ``.npz`` after each budget,
    so a later call with more budgets continues the same run (a checkpoint resumes bit
    for bit), its wall time added to the one stored."""
    from sdql.experiments import config as cfg
    from sdql.learn.network import GymNetworkSDQL

    saved = path.with_suffix(".npz")
    if path.is_file() and saved.is_file():
        result = json.loads(path.read_text("utf-8"))
        learner = GymNetworkSDQL.load(saved)
    else:
        overrides = [*SDQL_VARIANTS[variant], f"run.seed={seed}"]
        learner = cfg.build_learner(cfg.load(LUNAR_CONFIG, overrides))
        result = {
            "learner": variant,
            "seed": seed,
            "threads": learner.threads,
            "copies": learner.copies,
            "load_average": os.getloadavg()[0],
            "budgets": [],
        }
    done = {b["budget"] for b in result["budgets"]}
    wall = result["budgets"][-1]["wall_s"] if result["budgets"] else 0.0
    for budget in sorted(set(budgets) - done):
        began = time.perf_counter()
        # An episode a call: learning stops at the first episode to end at or after the
        # budget (the copies' episodes in flight carry over, so the calls learn what one
        # call would).
        while learner.decisions_ < budget:
            learner.learn(1)
        wall += time.perf_counter() - began
        steps = int(learner.counters_[1])
        result["budgets"].append(
            {
                "budget": budget,
                "env_steps": steps,
                "episodes": learner.episodes_,
                "wall_s": wall,
                "steps_per_s": steps / wall,
                "load_average": os.getloadavg()[0],
                "evaluation": greedy_rollouts(lambda obs: learner.predict(obs)),
            }
        )
        learner.save(saved)
        path.write_text(json.dumps(result, indent=2) + "\n", "utf-8")
        summary = {**result["budgets"][-1]["evaluation"], "returns": None}
        print(json.dumps({"sdql": seed, "budget": budget, "wall_s": wall, **summary}), flush=True)
    learner.close()
    return result


def lunar_sb3(seed: int, steps: int, threads: int | None = None) -> dict[str, Any]:
    """SB3's DQN with the Zoo's hyperparameters trained on ``seed`` for ``steps``, with
    PyTorch at its default threads or at ``threads``."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import DQN

    if threads is not None:
        torch.set_num_threads(threads)

    model = DQN("MlpPolicy", gym.make(LUNAR_ID), seed=seed, device="cpu", verbose=0, **SB3_DQN)
    load = os.getloadavg()[0]
    began = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - began
    evaluation = greedy_rollouts(lambda obs: int(model.predict(obs, deterministic=True)[0]))
    return {
        "learner": "sb3-dqn" if threads is None else f"sb3-dqn-threads{threads}",
        "seed": seed,
        "threads": torch.get_num_threads(),
        "load_average": load,
        "budgets": [
            {
                "budget": steps,
                "env_steps": int(model.num_timesteps),
                "episodes": len(model.get_env().env_method("get_episode_lengths")[0]),
                "wall_s": wall,
                "steps_per_s": model.num_timesteps / wall,
                "evaluation": evaluation,
            }
        ],
    }


def lunar_run(learner: str, seed: int, budgets: list[int], out: Path) -> dict[str, Any]:
    """One learner on one seed, in a process of its own, its result kept in ``out``
    (a killed measurement resumes from the runs it has; sdql's continues its run to
    budgets it has not reached)."""
    path = out / f"lunar-{learner}-seed{seed}.json"
    have = json.loads(path.read_text("utf-8")) if path.is_file() else {"budgets": []}
    if not set(budgets) <= {b["budget"] for b in have["budgets"]}:
        out.mkdir(parents=True, exist_ok=True)
        argv = [sys.executable, __file__, "--lunar-one", learner, "--seed", str(seed)]
        argv += ["--lunar-steps", ",".join(map(str, budgets)), "--json", str(path)]
        subprocess.run(argv, check=True)
    return json.loads(path.read_text("utf-8"))


def measure_lunar(
    seeds: int,
    sdql_budgets: list[int],
    long_seeds: int,
    one_thread_seeds: int,
    zoo_seeds: int,
    out: Path,
) -> dict[str, Any]:
    """Per seed, sdql (and on the first ``zoo_seeds`` seeds sdql with the Zoo's network
    and updates) then SB3 (alternating, so both see the machine's load alike); sdql on
    the first ``long_seeds`` seeds continues to every budget of ``sdql_budgets``, after
    every seed has its comparison; then SB3 on the first ``one_thread_seeds`` seeds
    again with PyTorch at one thread, as sdql runs it (a reference)."""
    runs: dict[str, list[dict[str, Any]]] = {"sdql": [], "sdql-zoo": [], "sb3-dqn": []}
    for seed in range(seeds):
        runs["sdql"].append(lunar_run("sdql", seed, [LUNAR_STEPS], out))
        if seed < zoo_seeds:
            runs["sdql-zoo"].append(lunar_run("sdql-zoo", seed, [LUNAR_STEPS], out))
        runs["sb3-dqn"].append(lunar_run("sb3-dqn", seed, [LUNAR_STEPS], out))
    for seed in range(min(long_seeds, seeds)):
        runs["sdql"][seed] = lunar_run("sdql", seed, sdql_budgets, out)
    if one_thread_seeds:
        runs["sb3-dqn-threads1"] = [
            lunar_run("sb3-dqn-threads1", seed, [LUNAR_STEPS], out)
            for seed in range(min(one_thread_seeds, seeds))
        ]
    from sdql.experiments import config as cfg

    config = cfg.load(LUNAR_CONFIG)
    return {
        "config": LUNAR_CONFIG,
        "sdql_settings": {"epsilon": config["learning"]["epsilon"], **config["network"]},
        "zoo_overrides": SDQL_VARIANTS["sdql-zoo"],
        "zoo_settings": cfg.load(LUNAR_CONFIG, SDQL_VARIANTS["sdql-zoo"])["network"],
        "env": LUNAR_ID,
        "steps": LUNAR_STEPS,
        "rollouts": ROLLOUTS,
        "evaluation_seed": EVALUATION_SEED,
        "sb3_hyperparameters": SB3_DQN,
        "runs": runs,
    }


def train(config: str, overrides: list[str], seed: int, folder: Path) -> dict[str, Any]:
    summary_path = folder / "summary.json"
    if not summary_path.is_file():
        argv = ["train", config, "--seed", str(seed), "--out", str(folder), *overrides]
        code = sdql_main(argv)
        if code:
            raise SystemExit(f"sdql {' '.join(argv)} failed with status {code}")
    summary = json.loads(summary_path.read_text("utf-8"))
    best = summary["evaluation"]["best"]
    return {
        "seed": seed,
        "sample_time": summary["best_sample_time"],
        "episodes": summary["episodes"],
        "decisions": summary["decisions"],
        "wall_time_s": summary["wall_time_s"],
        "success": best["success_rate"],
        "success_ci95": best["success_ci95"],
        "rollouts": best["episodes"],
    }


def measure(seeds: int, out: Path) -> dict[str, Any]:
    results: dict[str, Any] = {"seeds": seeds, "systems": {}}
    for system, (what, learners) in SYSTEMS.items():
        entry: dict[str, Any] = {"what": what, "learners": {}}
        for learner, config, overrides in learners:
            runs = [
                train(config, overrides, seed, out / f"{system}-{learner}-seed{seed}")
                for seed in range(seeds)
            ]
            entry["learners"][learner] = {"config": config, "overrides": overrides, "runs": runs}
            print(json.dumps({system: {learner: runs}}))
        results["systems"][system] = entry
    return results


def _percent(x: float) -> str:
    from sdql.progress import percent

    return percent(x)


def render(results: dict[str, Any]) -> str:
    """The doc, every figure and sentence from ``results``."""
    rollouts = sorted(
        {
            r["rollouts"]
            for entry in results["systems"].values()
            for data in entry["learners"].values()
            for r in data["runs"]
        }
    )
    lines = [
        "# The neural Q-function against the table",
        "",
        "Generated by `python benchmarks/network_q.py --render docs/network-q.json` from the",
        "measurements in `docs/network-q.json`. Each run is `sdql train CONFIG --seed S` on",
        f"seeds 0 to {results['seeds'] - 1}; success is the final evaluation's greedy success",
        f"over {' or '.join(str(n) for n in rollouts)} rollouts, a seed at the target when its",
        "95% Wilson interval's lower end reaches 0.95, and wall time the training's",
        "(compiling excluded) on this machine while the runs shared it.",
        "",
        "| system | learner | config | greedy success per seed | median | seeds at the target | T reported | episodes (median) | training s (median) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    sentences = []
    for system, entry in results["systems"].items():
        medians = {}
        for learner, data in entry["learners"].items():
            runs = data["runs"]
            success = [r["success"] for r in runs]
            medians[learner] = statistics.median(success)
            times = sorted({r["sample_time"] for r in runs})
            lines.append(
                f"| {system} | {learner} | `{data['config']}` "
                f"| {', '.join(_percent(s) for s in success)} "
                f"| {_percent(medians[learner])} "
                f"| {sum(r['success_ci95'][0] >= 0.95 for r in runs)}/{len(runs)} "
                f"| {', '.join(f'{t:g} s' for t in times)} "
                f"| {statistics.median(r['episodes'] for r in runs):,.0f} "
                f"| {statistics.median(r['wall_time_s'] for r in runs):.1f} |"
            )
        if {"table", "network"} <= set(medians):
            table, network = medians["table"], medians["network"]
            relation = "above" if network > table else "equal to" if network == table else "below"
            sentences.append(
                f"On {entry['what']}, the network's median greedy success, "
                f"{_percent(network)}, is {relation} the table's, {_percent(table)}."
            )
    lines += ["", *sentences, ""]
    if "lunarlander" in results:
        lines += render_lunar(results["lunarlander"])
    return "\n".join(lines)


def _compare(a: float, b: float) -> str:
    return "above" if a > b else "equal to" if a == b else "below"


def _per_steps(budget: dict[str, Any], steps: int) -> float:
    """Wall time scaled to ``steps`` environment steps."""
    return float(budget["wall_s"]) * steps / float(budget["env_steps"])


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _seeds(seeds: list[int]) -> str:
    return f"{_plural(len(seeds), 'seed')} ({', '.join(map(str, seeds))})"


LEARNER_NAMES = {
    "sdql": "sdql",
    "sdql-zoo": "sdql, the Zoo's network and updates",
    "sb3-dqn": "SB3 DQN",
}


def render_lunar(lunar: dict[str, Any]) -> list[str]:
    """The LunarLander section, every figure and sentence from ``lunar``."""
    steps, rollouts = lunar["steps"], lunar["rollouts"]
    runs = lunar["runs"]
    by_seed = {name: {r["seed"]: r for r in runs.get(name, [])} for name in LEARNER_NAMES}
    seeds = sorted(set(by_seed["sdql"]) & set(by_seed["sb3-dqn"]))
    hyper, mine = lunar["sb3_hyperparameters"], lunar["sdql_settings"]
    eps = mine["epsilon"]

    def at(run: dict[str, Any], budget: int) -> dict[str, Any]:
        return next(b for b in run["budgets"] if b["budget"] == budget)

    def update_rate(settings: dict[str, Any]) -> str:
        if settings["gradient_steps"] == -1:
            return "one gradient step per transition collected"
        return (
            f"{settings['gradient_steps']} gradient steps every {settings['train_every']} "
            "transitions"
        )

    lines = [
        "## LunarLander-v3: sdql's network against SB3's DQN",
        "",
        f"Measured by `nice -n 5 python benchmarks/network_q.py --lunar {len(seeds)}` on "
        f"{_seeds(seeds)}, LunarLander-v3 at one frame (0.02 s) per decision. Per seed, in "
        f"turn and each in a process of its own: sdql's `{lunar['config']}` and "
        "Stable-Baselines3's DQN with the RL Zoo's hyperparameters (learning rate "
        f"{hyper['learning_rate']:g}, batch {hyper['batch_size']}, buffer "
        f"{hyper['buffer_size']:,}, learning_starts {hyper['learning_starts']}, target "
        f"update every {hyper['target_update_interval']} steps, train_freq "
        f"{hyper['train_freq']}, gradient_steps {hyper['gradient_steps']} (one gradient "
        f"step per step), ε from 1 to {hyper['exploration_final_eps']:g} over the first "
        f"{hyper['exploration_fraction']:.0%} of the steps, hidden layers "
        f"{' × '.join(map(str, hyper['policy_kwargs']['net_arch']))}), each trained for "
        f"{steps:,} environment steps. sdql's config takes the Zoo's learning rate, batch, "
        f"buffer and target updates, with hidden layers {' × '.join(map(str, mine['hidden']))}, "
        f"{update_rate(mine)}, double Q {'on' if mine['double_q'] else 'off'}, "
        f"{mine['copies']} copies in a SyncVectorEnv and ε from {eps['start']:g} to "
        f"{eps['end']:g} over its first {eps['episodes']:g} episodes; it stops at the first "
        "episode to end at or after the budget. Each trained learner is evaluated on the "
        f"same {rollouts} greedy episodes of the raw environment (episode i from seed "
        f"{lunar['evaluation_seed']:,} + i), a landing a success when its last reward is at "
        'least 100 (the lander at rest, sdql\'s `success = "auto"`). Wall time is '
        "training's, on this machine's 2 cores shared with other work: the load average "
        "as each run began is in the table.",
        "",
        "| seed | learner | environment steps | landing success (95% CI) | mean return "
        "| environment steps/s | training s | PyTorch threads | load average |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for seed in sorted(set().union(*(set(v) for v in by_seed.values()))):
        for name, label in LEARNER_NAMES.items():
            run = by_seed[name].get(seed)
            if run is None:
                continue
            budget = at(run, steps)
            ev = budget["evaluation"]
            low, high = ev["success_ci95"]
            lines.append(
                f"| {seed} | {label} | {budget['env_steps']:,} | {_percent(ev['success'])} "
                f"({_percent(low)}–{_percent(high)}) | {ev['mean_return']:.1f} "
                f"| {budget['steps_per_s']:.0f} | {budget['wall_s']:.0f} | {run['threads']} "
                f"| {run['load_average']:.1f} |"
            )

    def medians(name: str, over: list[int]) -> dict[str, float]:
        budgets = [at(by_seed[name][s], steps) for s in over]
        return {
            "success": statistics.median(b["evaluation"]["success"] for b in budgets),
            "return": statistics.median(b["evaluation"]["mean_return"] for b in budgets),
            "wall": statistics.median(_per_steps(b, steps) for b in budgets),
        }

    a, b = medians("sdql", seeds), medians("sb3-dqn", seeds)
    worst = max(
        _per_steps(at(by_seed["sdql"][s], steps), steps)
        / _per_steps(at(by_seed["sb3-dqn"][s], steps), steps)
        for s in seeds
    )
    lines += [
        "",
        f"At {steps:,} steps, over {_seeds(seeds)}: sdql's median landing success, "
        f"{_percent(a['success'])}, is {_compare(a['success'], b['success'])} SB3 DQN's, "
        f"{_percent(b['success'])}, and its median mean return, {a['return']:.1f}, is "
        f"{_compare(a['return'], b['return'])} SB3 DQN's, {b['return']:.1f}. Training wall "
        f"time per {steps:,} environment steps (medians): sdql {a['wall']:.0f} s, SB3 DQN "
        f"{b['wall']:.0f} s, so sdql took {a['wall'] / b['wall']:.0%} of SB3's time; on the "
        f"seed where the ratio was largest, {worst:.0%}.",
    ]
    unseen = [s for s in seeds if s not in TUNING_SEEDS]
    if unseen and len(unseen) < len(seeds):
        u, ub = medians("sdql", unseen), medians("sb3-dqn", unseen)
        lines.append(
            f"The config's hidden layers and update rate were chosen from trial runs on "
            f"{_plural(len(TUNING_SEEDS), 'seed')} ({', '.join(map(str, TUNING_SEEDS))}); on "
            f"the {_seeds(unseen)} not used to choose them, sdql's median landing success "
            f"is {_percent(u['success'])} against SB3 DQN's {_percent(ub['success'])} and "
            f"its median mean return {u['return']:.1f} against {ub['return']:.1f}."
        )
    zoo_seeds = sorted(set(by_seed["sdql-zoo"]) & set(by_seed["sb3-dqn"]))
    if zoo_seeds:
        zoo = lunar["zoo_settings"]
        z, zb = medians("sdql-zoo", zoo_seeds), medians("sb3-dqn", zoo_seeds)
        lines.append(
            f"With the Zoo's own network and updates instead (hidden layers "
            f"{' × '.join(map(str, zoo['hidden']))}, {update_rate(zoo)}; the rest as the "
            f"config), over {_seeds(zoo_seeds)}: median landing success "
            f"{_percent(z['success'])} and mean return {z['return']:.1f} against SB3 DQN's "
            f"{_percent(zb['success'])} and {zb['return']:.1f} on those seeds, in "
            f"{z['wall']:.0f} s per {steps:,} steps against SB3's {zb['wall']:.0f} s "
            f"({z['wall'] / zb['wall']:.0%})."
        )
    for run in runs.get("sb3-dqn-threads1", []):
        budget = at(run, steps)
        ours = _per_steps(at(by_seed["sdql"][run["seed"]], steps), steps)
        ev = budget["evaluation"]
        lines.append(
            f"For reference, SB3 DQN on seed {run['seed']} again with PyTorch at "
            f"{_plural(run['threads'], 'thread')}, as sdql runs it: {budget['wall_s']:.0f} s "
            f"of training ({budget['steps_per_s']:.0f} environment steps/s, load average "
            f"{run['load_average']:.1f}), landing success {_percent(ev['success'])}, mean "
            f"return {ev['mean_return']:.1f}; sdql's {ours:.0f} s per {steps:,} steps on "
            f"that seed were {ours / _per_steps(budget, steps):.0%} of it."
        )
    for name in ("sdql", "sdql-zoo"):
        longer = [r for r in runs.get(name, []) if any(x["budget"] > steps for x in r["budgets"])]
        if not longer:
            continue
        reached = []
        for run in longer:
            first = next(
                (
                    x
                    for x in run["budgets"]
                    if x["evaluation"]["mean_return"] >= 200 and x["evaluation"]["success"] >= 0.8
                ),
                None,
            )
            reached.append(first is not None)
            parts = "; ".join(
                f"{x['env_steps']:,} steps: mean return {x['evaluation']['mean_return']:.1f}, "
                f"landing success {_percent(x['evaluation']['success'])}"
                for x in run["budgets"]
            )
            lines.append(
                f"On seed {run['seed']}, {LEARNER_NAMES[name]}, evaluated along one run at {parts}."
            )
        top = max(x["budget"] for r in longer for x in r["budgets"])
        lines.append(
            f"Within {top:,} steps, {LEARNER_NAMES[name]} reached a greedy mean return of at "
            f"least 200 with at least 80% landing success on {sum(reached)} of the "
            f"{_plural(len(longer), 'seed')} run that far ({', '.join(str(r['seed']) for r in longer)})."
        )
    lines.append("")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("runs/network-q"))
    parser.add_argument("--json", type=Path, default=Path("docs/network-q.json"))
    parser.add_argument("--render", type=Path, help="render this JSON to the .md beside it")
    parser.add_argument("--lunar", type=int, help="seeds of the LunarLander comparison")
    parser.add_argument(
        "--lunar-steps",
        default=str(LUNAR_STEPS),
        help="sdql's budgets on seed 0, comma-separated (the first must be the comparison's)",
    )
    parser.add_argument(
        "--long-seeds", type=int, default=1, help="seeds whose sdql run goes to every budget"
    )
    parser.add_argument(
        "--zoo-seeds",
        type=int,
        default=0,
        help="seeds on which sdql also runs with the Zoo's network and updates",
    )
    parser.add_argument(
        "--one-thread-seeds",
        type=int,
        default=0,
        help="seeds on which SB3 also runs with PyTorch at one thread (a reference)",
    )
    parser.add_argument(
        "--lunar-one",
        choices=(*SDQL_VARIANTS, "sb3-dqn", "sb3-dqn-threads1"),
        help=argparse.SUPPRESS,
    )
    parser.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    budgets = [int(b) for b in args.lunar_steps.split(",")]
    if args.lunar_one is not None:  # one run, in its own process (see lunar_run)
        if args.lunar_one in SDQL_VARIANTS:
            lunar_sdql(args.seed, budgets, args.json, args.lunar_one)
        else:
            threads = 1 if args.lunar_one == "sb3-dqn-threads1" else None
            result = lunar_sb3(args.seed, budgets[0], threads)
            args.json.write_text(json.dumps(result, indent=2) + "\n", "utf-8")
        return
    if args.render is not None:
        results = json.loads(args.render.read_text("utf-8"))
        args.render.with_suffix(".md").write_text(render(results), "utf-8")
        return
    if args.lunar is not None:
        if budgets[0] != LUNAR_STEPS:
            raise SystemExit(f"--lunar-steps must start with {LUNAR_STEPS}")
        results = json.loads(args.json.read_text("utf-8"))
        results["lunarlander"] = measure_lunar(
            args.lunar, budgets, args.long_seeds, args.one_thread_seeds, args.zoo_seeds, args.out
        )
        args.json.write_text(json.dumps(results, indent=2) + "\n", "utf-8")
        args.json.with_suffix(".md").write_text(render(results), "utf-8")
        return
    results = measure(args.seeds, args.out)
    if args.json.is_file():  # the LunarLander comparison is measured on its own (--lunar)
        kept = json.loads(args.json.read_text("utf-8")).get("lunarlander")
        if kept is not None:
            results["lunarlander"] = kept
    args.json.write_text(json.dumps(results, indent=2) + "\n", "utf-8")
    args.json.with_suffix(".md").write_text(render(results), "utf-8")


if __name__ == "__main__":
    main()
