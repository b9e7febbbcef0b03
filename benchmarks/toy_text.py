"""The shipped toy-text configs over seeds, beside their value-iteration optimum.

Trains ``taxi-v4``, ``frozenlake-v1``, ``cliffwalking-v1`` and ``blackjack-v1`` with
``sdql train NAME --seed S`` for each seed, reads each run's greedy evaluation
(success rate and mean return over the config's evaluation rollouts) and computes the
optimum of the environments that publish a transition table (``env.unwrapped.P``) by
finite-horizon value iteration over the episode's time limit
(:mod:`sdql.envs.optimum`): the best expected return from the start distribution,
which for FrozenLake is the largest probability of reaching the goal. Also the optimum
when every action is held for 2 and 3 steps (a sample time of 2 or 3 steps), which is
what the workable rule would weigh, and the largest success probability each hold
allows (the same value iteration with a reward of 1 for a transition the config's
success rule counts), against the config's ``sdql.success_target``. Writes
``toy_text.json`` and prints a Markdown table; with ``--docs docs`` the JSON is also
stored as ``docs/toy-text.json``, from which :data:`BLOCKS` render the guide's
toy-text passages (``python benchmarks/docs.py``).

Usage::

    nice -n 5 python benchmarks/toy_text.py [--seeds 5] [--out runs/toy-text] [--docs docs] [NAME ...]
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from sdql.experiments import config as cfg
from sdql.reproduction.document import wrap

CONFIGS = ("taxi-v4", "frozenlake-v1", "cliffwalking-v1", "blackjack-v1")
HOLDS = (1, 2, 3)
STORED = "docs/toy-text.json"
LABELS = {
    "taxi-v4": "Taxi",
    "frozenlake-v1": "FrozenLake",
    "cliffwalking-v1": "CliffWalking",
    "blackjack-v1": "Blackjack",
}
MINUS = "\u2212"


def _env(name: str) -> Any:
    import gymnasium as gym

    system = cfg.load(name)["system"]
    return gym.make(system["id"], **system["kwargs"])


def optimum(name: str, holds: tuple[int, ...] = HOLDS) -> dict[str, float] | None:
    """``{hold: optimal mean return}`` of a config's env, or None without ``P``."""
    from sdql.envs.optimum import value_iteration

    env = _env(name)
    if not hasattr(env.unwrapped, "P"):
        return None
    horizon = env.spec.max_episode_steps
    return {str(k): value_iteration(env, horizon, hold=k).start_value for k in holds}


def _counts_as_success(task: dict[str, Any], table: Any) -> Callable[[float, bool], bool] | None:
    """Whether a transition ``(reward, terminated)`` ends a successful episode by the
    config's rule, where that is decided by the transition alone (else None)."""
    rule = task["success"]
    if rule == "terminated":
        return lambda r, d: bool(d)
    if rule == "terminal_reward":
        return lambda r, d: bool(d) and r >= task["success_terminal_reward"]
    if rule == "return":
        # The return is the terminal reward only where no other transition pays.
        paid = any(
            r != 0 and not d for row in table.values() for t in row.values() for _, _, r, d in t
        )
        if paid:
            return None
        return lambda r, d: bool(d) and r >= task["success_return"]
    return None


def success_optimum(name: str, holds: tuple[int, ...] = HOLDS) -> dict[str, float] | None:
    """``{hold: largest probability of a successful episode}`` of a config's env: value
    iteration over ``P`` with a reward of 1 for a transition that ends in a success by
    the config's ``[task]`` rule and 0 elsewhere; None without ``P`` or for a rule a
    transition does not decide."""
    from sdql.envs.optimum import value_iteration

    env = _env(name)
    base = env.unwrapped
    if not hasattr(base, "P"):
        return None
    success = _counts_as_success(cfg.load(name)["task"], base.P)
    if success is None:
        return None
    table = {
        s: {a: [(p, s2, float(success(r, d)), d) for p, s2, r, d in t] for a, t in row.items()}
        for s, row in base.P.items()
    }
    start = {
        key: getattr(base, key)
        for key in ("initial_state_distrib", "start_state_index")
        if hasattr(base, key)
    }
    indicator = SimpleNamespace(P=table, **start)
    indicator.unwrapped = indicator
    horizon = env.spec.max_episode_steps
    return {str(k): value_iteration(indicator, horizon, hold=k).start_value for k in holds}


def measure(name: str, seeds: int, out: Path) -> dict[str, Any]:
    """One config's runs, its optima and what they are judged against."""
    config = cfg.load(name)
    env = _env(name)
    return {
        "runs": run(name, seeds, out),
        "optimum": optimum(name),
        "success_optimum": success_optimum(name),
        "success_rule": config["task"],
        "success_target": config["sdql"]["success_target"],
        "horizon": env.spec.max_episode_steps,
    }


def run(name: str, seeds: int, out: Path) -> list[dict[str, Any]]:
    from sdql.cli import main as sdql_main

    rows = []
    for seed in range(seeds):
        folder = out / f"{name}-seed{seed}"
        summary_path = folder / "summary.json"
        if not summary_path.is_file():
            code = sdql_main(["train", name, "--seed", str(seed), "--out", str(folder)])
            if code:
                raise SystemExit(f"sdql train {name} --seed {seed} failed with status {code}")
        summary = json.loads(summary_path.read_text("utf-8"))
        best = summary["evaluation"]["best"]
        rows.append(
            {
                "seed": seed,
                "success_rate": best["success_rate"],
                "mean_return": best["mean_return"],
                "episodes": summary["episodes"],
                "evaluation_episodes": best["episodes"],
                "outcomes": best["outcomes"],
                "wall_time_s": summary["wall_time_s"],
            }
        )
    return rows


def table(results: dict[str, Any]) -> str:
    lines = [
        "| config | episodes | greedy success per seed | mean return per seed | optimum (VI) | optimum holding 2, 3 steps |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, result in results.items():
        rows, best = result["runs"], result["optimum"]
        success = ", ".join(f"{100 * r['success_rate']:.1f}" for r in rows) + "%"
        returns = ", ".join(f"{r['mean_return']:.3g}" for r in rows)
        if best is None:
            opt = held = "no transition table"
        else:
            unit = "goal rate" if name.startswith("frozenlake") else "mean return"
            opt = f"{best['1']:.4g} ({unit})"
            held = f"{best['2']:.4g}, {best['3']:.4g}"
        lines.append(
            f"| `{name}` | {rows[0]['episodes']:,} | {success} | {returns} | {opt} | {held} |"
        )
    return "\n".join(lines)


def verdicts(results: dict[str, Any]) -> list[str]:
    """The issue's targets, each checked on every seed, as sentences from the results."""
    out = []
    if "taxi-v4" in results:
        rates = [r["success_rate"] for r in results["taxi-v4"]["runs"]]
        ok = sum(rate >= 0.95 for rate in rates)
        out.append(
            f"Taxi-v4: greedy success >= 95% on {ok}/{len(rates)} seeds "
            f"(lowest {100 * min(rates):.1f}%)."
        )
    if "cliffwalking-v1" in results:
        best = results["cliffwalking-v1"]["optimum"]["1"]
        returns = [r["mean_return"] for r in results["cliffwalking-v1"]["runs"]]
        ok = sum(abs(ret - best) < 1e-9 for ret in returns)
        out.append(
            f"CliffWalking-v1: mean greedy return equal to the optimum {best:g} on "
            f"{ok}/{len(returns)} seeds."
        )
    if "frozenlake-v1" in results:
        best = results["frozenlake-v1"]["optimum"]["1"]
        rates = [r["success_rate"] for r in results["frozenlake-v1"]["runs"]]
        gaps = [100 * (best - rate) for rate in rates]
        ok = sum(abs(gap) <= 5 for gap in gaps)
        out.append(
            f"FrozenLake-v1: greedy goal rate within 5 points of the optimum "
            f"{100 * best:.1f}% on {ok}/{len(rates)} seeds (optimum minus measured: "
            + ", ".join(f"{g:+.1f}" for g in gaps)
            + " points)."
        )
    return out


# ------------------------------------------------------------ the guide's blocks
def _pct(x: float) -> str:
    """A rate in percent, one decimal (``100%`` and ``0%`` without it)."""
    text = f"{100 * x:.1f}"
    return text[:-2] if text in ("100.0", "0.0") else text


def _points(x: float) -> str:
    """A rate in percent with no trailing zero: 0.01 -> ``1``, 0.025 -> ``2.5``."""
    return f"{round(100 * x, 1):g}"


def _signed(x: float) -> str:
    return f"{x:,.0f}".replace("-", MINUS)


def _listed(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _stored(root: Path) -> dict[str, Any]:
    return json.loads((root / STORED).read_text("utf-8"))


def measured_on(results: dict[str, Any]) -> str:
    """``seeds 0–4 (greedy success ... 200 for Taxi, ...)``: the seeds and rollouts."""
    seeds = sorted({r["seed"] for result in results.values() for r in result["runs"]})
    span = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {seeds[0]}–{seeds[-1]}"
    rollouts = []
    for name, result in results.items():
        counts = sorted({r["evaluation_episodes"] for r in result["runs"]})
        rollouts.append(f"{'/'.join(f'{n:,}' for n in counts)} for {LABELS.get(name, name)}")
    return (
        f"{span} (greedy success and mean return over each config's evaluation rollouts: "
        f"{', '.join(rollouts)})"
    )


def taxi_loops(results: dict[str, Any]) -> str:
    """The paragraph under the table: Taxi's mean return against its optimum and what its
    failed rollouts cost; the configs without a transition table."""
    taxi = results["taxi-v4"]
    runs, best, horizon = taxi["runs"], taxi["optimum"]["1"], taxi["horizon"]
    below = sum(r["mean_return"] < best for r in runs)
    where = "on every seed" if below == len(runs) else f"on {below}/{len(runs)} seeds"
    rates = [r["success_rate"] for r in runs]
    most = "nearly every episode succeeds" if min(rates) >= 0.95 else "most episodes succeed"
    failed = [1.0 - rate for rate in rates]
    low, high = _points(min(failed)), _points(max(failed))
    share = f"{low}%" if low == high else f"{low}–{high}%"
    timeouts = all(
        r["outcomes"].get("timeout", 0)
        == r["evaluation_episodes"] - round(r["success_rate"] * r["evaluation_episodes"])
        for r in runs
    )
    how = f"loop until the {horizon}-step limit" if timeouts else "fail (not all by the time limit)"
    text = (
        f"Taxi's mean return lies below its optimum ({best:.3g}) {where} although {most}: "
        f"each of the {share} of rollouts that {how} costs between {_signed(-horizon)} "
        f"({MINUS}1 a move) and {_signed(-10 * horizon)} (an illegal pick-up or drop-off, "
        f"{MINUS}10, repeated)."
    )
    if "blackjack-v1" in results and results["blackjack-v1"]["optimum"] is None:
        text += (
            " Blackjack publishes no transition table, so no optimum is computed for it "
            "here; its success is the rate of won hands (draws are not wins)."
        )
    return wrap(text)


def _largest_workable(success: dict[str, float], target: float) -> int | None:
    held = [int(k) for k, p in success.items() if p >= target - 1e-12]
    return max(held) if held else None


def holding(results: dict[str, Any]) -> str:
    """The paragraph "The workable rule here": what holding a move for 2 or 3 steps costs,
    from the optima, and which hold the workable rule would pick on CliffWalking and
    FrozenLake (the best success each hold allows against the success target)."""
    with_table = {n: r for n, r in results.items() if r["optimum"] is not None}
    costs = all(
        r["optimum"][k] < r["optimum"]["1"] for r in with_table.values() for k in ("2", "3")
    )
    lake, cliff = results["frozenlake-v1"], results["cliffwalking-v1"]
    lake_1, lake_2 = lake["optimum"]["1"], lake["optimum"]["2"]
    ruins = "it ruins the task" if lake_2 < 0.5 * lake_1 else "it costs goal rate"
    cliff_best = cliff["optimum"]["1"]
    later = [round(cliff_best - cliff["optimum"][k]) for k in ("2", "3")]
    reached = all(cliff["success_optimum"][k] >= 1 - 1e-9 for k in ("2", "3"))
    cliff_text = (
        f"the goal is still reached, {later[0]} and {later[1]} moves later"
        if reached
        else "the goal is not always reached"
    )
    holds = sorted(int(k) for k in lake["optimum"])
    picks, details = [], []
    for label, result in (("CliffWalking", cliff), ("FrozenLake", lake)):
        success, goal = result["success_optimum"], result["success_target"]
        pick = _largest_workable(success, goal)
        picks.append(f"none on {label}" if pick is None else f"a hold of {pick} on {label}")
        best = [_pct(success[str(k)]) + "%" for k in holds]
        if len(set(best)) == 1:
            at = f"{best[0]} at every hold"
        else:
            at = f"{best[0]} at a hold of {holds[0]}, " + _listed(
                [f"{b} at {k}" for b, k in zip(best[1:], holds[1:], strict=True)]
            )
        reach = [success[str(k)] >= goal - 1e-12 for k in holds]
        verdict = (
            "all below the target"
            if not any(reach)
            else "all reaching the target"
            if all(reach)
            else f"the target reached at holds up to {pick}"
        )
        details.append(f"on {label}, {at} ({verdict})")
    target = {lake["success_target"], cliff["success_target"]}
    goal = (
        f"the {_points(target.pop())}% success target" if len(target) == 1 else "its success target"
    )
    return wrap(
        "**The workable rule here.** These environments have no time: T counts moves, and a "
        "larger T holds a move for several steps, a coarser set of actions rather than a "
        "slower controller. The last column of the table is the optimum when every move is "
        "held 2 or 3 steps, from the same value iteration. "
        + ("Holding costs return everywhere" if costs else "Holding costs return on some of them")
        + f", and on slippery FrozenLake {ruins} (each held move slips again: a goal rate of "
        f"{_pct(lake_2)}% at best holding 2), while on CliffWalking {cliff_text}. So the "
        f"workable rule (the largest T that still reaches {goal}) would pick, of holds "
        f"{holds[0]}–{holds[-1]}, {_listed(picks)}: the best success each hold allows (by "
        "the same value iteration, with a reward of 1 for a success) is, "
        + "; ".join(details)
        + ". Neither answer is a finding about sample time: it means something only where "
        "steps are slices of time, as in CartPole, Acrobot and MountainCar. The toy-text "
        "configs therefore use the one candidate T = 1."
    )


#: The guide's toy-text passages, rendered from ``docs/toy-text.json`` under a root.
BLOCKS: dict[str, Callable[[Path], str]] = {
    "toy-text.measured-on": lambda root: measured_on(_stored(root)),
    "toy-text.table": lambda root: table(_stored(root)),
    "toy-text.verdicts": lambda root: "\n".join(f"- {v}" for v in verdicts(_stored(root))),
    "toy-text.taxi": lambda root: taxi_loops(_stored(root)),
    "toy-text.holding": lambda root: holding(_stored(root)),
}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(CONFIGS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("runs/toy-text"))
    parser.add_argument(
        "--docs", type=Path, help="also store the JSON as DOCS/toy-text.json (the guide's blocks)"
    )
    args = parser.parse_args(argv)
    results = {name: measure(name, args.seeds, args.out) for name in args.names}
    args.out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(results, indent=2) + "\n"
    (args.out / "toy_text.json").write_text(text, "utf-8")
    if args.docs is not None:
        if set(args.names) != set(CONFIGS):
            raise SystemExit(
                f"--docs stores every config's results: leave out the names {args.names}"
            )
        (args.docs / "toy-text.json").write_text(text, "utf-8")
    print(table(results))
    print()
    print("\n".join(verdicts(results)))


if __name__ == "__main__":
    main()
