"""New queries from what a run learned: planning on its learned dynamics against from
scratch, a warm start and the true-model planner (issue 38, Recommendation 5).

Per system and seed, a source run learns one query (``robot-fodl-tau1``: the rotating
robot to the goal (0, 0), SDQL over 10 candidate T with FODL learning τ_ψ;
``robot-multistate``: Chapter 5's speed-and-heading robot, FODL on its speed and SODL
on its heading; ``aircraft-pitch``: the 747 to θ = 0.05 rad, its two modes learned).
Each new query (new goals, new starts, obstacles, new target attitudes) is then served
at the run's T from four starting tables
(:func:`sdql.experiments.adapt.adapt`): zeros (*from scratch*), the run's Q (*warm*),
a plan on the plant with the learned dynamics (*plan, learned model*) and with the
true ones (*plan, true model*, the ceiling). The robots' plan is value iteration on the
Q grid; the aircraft's, whose grid point (θ − target, q) is not a state (u and w are
hidden), is Dyna's with every update from the model: Q-learning from the run's Q on
``MODEL_EPISODES`` episodes of the model (the 747's A and B from its learned modes), as
many as from scratch may spend real ones. Each is measured with no real episode (its
greedy success on the true plant over ``ROLLOUTS`` rollouts), then trained on with
real episodes, checked every ``CHECK`` episodes on ``CHECK_ROLLOUTS`` rollouts, until a
check reaches ``TARGET`` or ``BUDGET`` episodes pass.

Usage::

    python benchmarks/reuse.py [--seeds 5] [--out docs/reuse.json]
    python benchmarks/reuse.py --render docs/reuse.json

Writes ``docs/reuse.json``, ``docs/reuse.md`` and ``docs/reuse/paths.png``; every
sentence of the page is computed from the JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import numpy as np

from sdql.cli import main as sdql_main
from sdql.experiments import adapt as adapting
from sdql.progress import plural

SOURCE_EPISODES = 10_000  # the robots' (their 10 candidate T share them)
TARGET = 0.95
ZERO_SHOT = 0.90  # the zero-shot target
ROLLOUTS = 500
CHECK, CHECK_ROLLOUTS, BUDGET = 500, 200, 20_000
#: Where the plan is Q-learning on the model: its episodes, the real budget's.
MODEL_EPISODES = BUDGET
#: How the new query's table starts: (label, adapt's method, its model).
METHODS = [
    ("from scratch", "scratch", "learned"),
    ("warm (the run's Q)", "warm", "learned"),
    ("plan, learned model", "plan", "learned"),
    ("plan, true model", "plan", "true"),
]
PLAN = "plan, learned model"
CEILING = "plan, true model"
WARM = "warm (the run's Q)"
SCRATCH = "from scratch"
#: A planning grid twice as fine as the runs' (0.5 m, 11.25°): what the discretisation
#: costs the planner.
FINE_GRID = (
    "learning.grid={ low = [-10.0, -10.0, -3.14159], high = [10.0, 10.0, 3.14159], "
    "bins = [41, 41, 33] }"
)
THREE_DISCS = "task.obstacles=[[2.0, 0.0, 2.0], [-4.0, 4.0, 1.5], [3.0, -5.0, 1.5]]"
#: The new queries: (kind, name, overrides). The source runs flew to (0, 0) from starts
#: uniform over the arena with any heading.
QUERIES: list[tuple[str, str, list[str]]] = [
    ("new goal", "goal (5, 5)", ["task.goal=[5.0, 5.0]"]),
    ("new goal", "goal (-6, 3)", ["task.goal=[-6.0, 3.0]"]),
    ("new goal", "goal (7, -7)", ["task.goal=[7.0, -7.0]"]),
    ("new goal", "goal (-8, -8)", ["task.goal=[-8.0, -8.0]"]),
    (
        "new starts",
        "starts in (-6..-3, -6..-3), facing away from the goal",
        [
            "task.initial_x=[-6.0, -3.0]",
            "task.initial_y=[-6.0, -3.0]",
            "task.initial_heading_deg=[-180.0, -90.0]",
        ],
    ),
    (
        "new starts",
        "starts in the corner (6..9, 6..9), facing the walls",
        [
            "task.initial_x=[6.0, 9.0]",
            "task.initial_y=[6.0, 9.0]",
            "task.initial_heading_deg=[0.0, 90.0]",
        ],
    ),
    (
        "obstacles",
        "goal (6, 0), 1 disc between",
        ["task.goal=[6.0, 0.0]", "task.obstacles=[[2.0, 0.0, 2.0]]"],
    ),
    ("obstacles", "goal (6, 0), 3 discs", ["task.goal=[6.0, 0.0]", THREE_DISCS]),
    (
        "obstacles",
        "goal (6, 0), 3 discs, 64 starts per cell",
        ["task.goal=[6.0, 0.0]", THREE_DISCS],
    ),
    (
        "obstacles",
        "goal (6, 0), 3 discs, on a grid twice as fine, 32 starts per cell",
        ["task.goal=[6.0, 0.0]", THREE_DISCS, FINE_GRID],
    ),
    (
        "new starts",
        "starts in the corner, on a grid twice as fine, 32 starts per cell",
        [
            "task.initial_x=[6.0, 9.0]",
            "task.initial_y=[6.0, 9.0]",
            "task.initial_heading_deg=[0.0, 90.0]",
            FINE_GRID,
        ],
    ),
    ("new target", "θ = 0.1 rad", ["task.target=0.1"]),
    ("new target", "θ = -0.1 rad", ["task.target=-0.1"]),
    ("new target", "θ = 0.15 rad", ["task.target=0.15"]),
    ("new target", "θ = -0.15 rad", ["task.target=-0.15"]),
    (
        "obstacles",
        "goal (6, 0), 3 discs, on a grid twice as fine",
        ["task.goal=[6.0, 0.0]", THREE_DISCS, FINE_GRID],
    ),
]
#: Per system: its source config and the names of the queries it is asked.
SYSTEMS: dict[str, dict[str, Any]] = {
    "rotating robot": {
        "config": "robot-fodl-tau1",
        "source": "the goal (0, 0)",
        "queries": [q[1] for q in QUERIES if q[0] != "new target"],
    },
    "speed-and-heading robot": {
        "config": "robot-multistate",
        "source": "the goal (0, 0)",
        "queries": [
            "goal (5, 5)",
            "goal (-6, 3)",
            "goal (7, -7)",
            "goal (-8, -8)",
            "starts in (-6..-3, -6..-3), facing away from the goal",
            "goal (6, 0), 1 disc between",
        ],
    },
    "aircraft pitch": {
        "config": "aircraft-pitch",
        "source": "θ = 0.05 rad",
        "source_episodes": 3_000,
        "model_episodes": MODEL_EPISODES,
        "queries": [q[1] for q in QUERIES if q[0] == "new target"],
    },
}


#: Queries whose plan is set otherwise than adapt's default (its other methods are not).
PLAN_OPTIONS: dict[str, dict[str, Any]] = {
    # Eight states a cell (the default) see little of a disc's edge: 8, 32 and 64 on the
    # five seeds' runs gave medians 89.8%, 93.0% and 93.0% zero-shot (500 rollouts),
    # 2/5, 3/5 and 4/5 seeds at 90%; 64, at 8x the planning time, is measured here.
    "goal (6, 0), 3 discs, 64 starts per cell": {"starts_per_cell": 64},
    # Both: seeds 2 and 1 at 94.4% and 95.0% zero-shot (500 rollouts), 28 s a plan.
    "goal (6, 0), 3 discs, on a grid twice as fine, 32 starts per cell": {"starts_per_cell": 32},
    # Whether the corner's shortfall is the planner's resolution or the wall: on seed 0
    # the true model gave 81.8% on the runs' grid and 84.2% so (500 rollouts).
    "starts in the corner, on a grid twice as fine, 32 starts per cell": {"starts_per_cell": 32},
}


def source_run(config: str, seed: int, folder: Path, episodes: int = SOURCE_EPISODES) -> Path:
    out = folder / f"{config}-seed{seed}"
    if not (out / "summary.json").is_file():
        argv = ["train", config, "--set", f"run.seed={seed}", "--set",
                f"learning.episodes={episodes}", "--out", str(out)]  # fmt: skip
        if sdql_main(argv) != 0:
            raise RuntimeError(f"the source run {config} of seed {seed} failed")
    return out


def one(run: Path, seed: int, overrides: list[str], method: str, model: str,
        options: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    """Zero-shot, then real episodes until a check reaches the target; ``options`` go to
    :func:`~sdql.experiments.adapt.adapt`."""
    began = time.perf_counter()
    learner, _config, report = adapting.adapt(
        run, overrides, method, model, episodes=0, seed=seed, evaluation_episodes=ROLLOUTS,
        **options,
    )  # fmt: skip
    planned = time.perf_counter() - began
    zero = report["zero_shot"]
    check_seed = 10_000 * (seed + 1)
    reached = None
    checks = []
    while learner.episodes_ <= BUDGET:
        check = learner.evaluate(CHECK_ROLLOUTS, seed=check_seed + learner.episodes_)
        checks.append([learner.episodes_, check.success_rate])
        if check.success_rate >= TARGET:
            reached = learner.episodes_
            break
        if learner.episodes_ == BUDGET:
            break
        learner.learn(CHECK)
    final = learner.evaluate(ROLLOUTS)
    return {
        "zero_shot": zero["success_rate"],
        "zero_shot_successes": round(zero["success_rate"] * zero["episodes"]),
        "rollouts": zero["episodes"],
        "episodes_to_target": reached,
        "checks": checks,
        "final": final.success_rate,
        "final_episodes": learner.episodes_,
        "start_seconds": planned,
        "start": report["start"],
    }


def measure(seeds: int, folder: Path, out: Path, systems: list[str]) -> dict[str, Any]:
    """Every system, seed, query and method; what ``out`` holds already is kept, and
    ``out`` is written after each query."""
    results = json.loads(out.read_text()) if out.exists() else {"systems": {}}
    queries = {q[1]: q for q in QUERIES}
    for system in systems:
        spec = SYSTEMS[system]
        stored = results["systems"].setdefault(
            system, {"config": spec["config"], "sources": {}, "queries": {}}
        )
        for seed in range(seeds):
            run = source_run(
                spec["config"], seed, folder, spec.get("source_episodes", SOURCE_EPISODES)
            )
            summary = json.loads((run / "summary.json").read_text())
            stored["sources"][str(seed)] = {
                "sample_time": summary["best_sample_time"],
                "dynamics": learned_dynamics(summary["dynamics"]),
                "source_success": summary["evaluation"]["best"]["success_rate"],
            }
            for name in spec["queries"]:
                kind, _, overrides = queries[name]
                row = stored["queries"].setdefault(
                    name, {"kind": kind, "overrides": overrides, "methods": {}}
                )
                for label, method, model in METHODS:
                    per_seed = row["methods"].setdefault(label, {})
                    if str(seed) in per_seed:
                        continue
                    options = {"model_episodes": spec.get("model_episodes")}
                    if method == "plan":
                        options.update(PLAN_OPTIONS.get(name, {}))
                    per_seed[str(seed)] = r = one(run, seed, overrides, method, model, options)
                    print(f"{system} seed {seed} {name} {label}: zero-shot "
                          f"{r['zero_shot']:.3f}, to target {r['episodes_to_target']}",
                          flush=True)  # fmt: skip
                out.write_text(json.dumps(results, indent=1))
    return results


# ------------------------------------------------------------------ the page
def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def _episodes(r: dict[str, Any]) -> str:
    return (
        f"{r['episodes_to_target']:,}" if r["episodes_to_target"] is not None else f"> {BUDGET:,}"
    )


def query_lines(name: str, row: dict[str, Any], seeds: list[str]) -> list[str]:
    methods = row["methods"]
    lines = [
        f"### {name}",
        "",
        f"`{' '.join(row['overrides'])}`"
        + "".join(f"; the plan with `{k} = {v}`" for k, v in PLAN_OPTIONS.get(name, {}).items()),
        "",
        "| start of the table | zero-shot success per seed | median | seeds >= "
        f"{ZERO_SHOT:.0%} | real episodes to {TARGET:.0%} per seed |",
        "|---|---|---|---|---|",
    ]
    for label, _, _ in METHODS:
        runs = [methods[label][s] for s in seeds if s in methods.get(label, {})]
        if not runs:
            continue
        zero = [r["zero_shot"] for r in runs]
        lines.append(
            f"| {label} | {', '.join(_pct(z) for z in zero)} | {_pct(float(np.median(zero)))} "
            f"| {sum(z >= ZERO_SHOT for z in zero)}/{len(runs)} | "
            f"{', '.join(_episodes(r) for r in runs)} |"
        )
    lines += ["", *verdicts(name, row, seeds), ""]
    return lines


def verdicts(name: str, row: dict[str, Any], seeds: list[str]) -> list[str]:
    """The sentences of one query, from its numbers."""
    m = row["methods"]
    if PLAN not in m or SCRATCH not in m:
        return []
    plan = [m[PLAN][s] for s in seeds]
    scratch = [m[SCRATCH][s] for s in seeds]
    out = []
    zero_ok = sum(r["zero_shot"] >= ZERO_SHOT for r in plan)
    out.append(
        f"{name}: planning on the learned dynamics reaches {ZERO_SHOT:.0%} with no real "
        f"episode on {zero_ok}/{len(seeds)} seeds (median {_pct(float(np.median([r['zero_shot'] for r in plan])))})."
    )
    within = 0
    for p, s in zip(plan, scratch, strict=True):
        if p["episodes_to_target"] is None:
            continue
        bound = s["episodes_to_target"] if s["episodes_to_target"] is not None else BUDGET
        within += p["episodes_to_target"] <= 0.1 * bound
    capped = sum(s["episodes_to_target"] is None for s in scratch)
    text = (
        f"{name}: it reaches {TARGET:.0%} in at most 0.1x the real episodes from scratch on "
        f"{within}/{len(seeds)} seeds"
    )
    if capped:
        text += (
            f" (from scratch did not reach it within {BUDGET:,} episodes on "
            f"{plural(capped, 'seed')}; "
            f"those count at {BUDGET:,}, a bound below its true need)"
        )
    out.append(text + ".")
    if CEILING in m:
        ceiling = [m[CEILING][s]["zero_shot"] for s in seeds]
        gap = float(np.median([c - p["zero_shot"] for c, p in zip(ceiling, plan, strict=True)]))
        out.append(
            f"{name}: the true-model planner's zero-shot success is {_pct(float(np.median(ceiling)))} "
            f"(median); the learned model's falls short of it by a median {100 * gap:.1f} points."
        )
    return out


def learned_dynamics(dynamics: dict[str, Any]) -> dict[str, dict[str, float]]:
    """A summary's refined estimates per state, or per mode (``mode 1``, …)."""
    if "modes" in dynamics:
        return {f"mode {i + 1}": m["refined"] for i, m in enumerate(dynamics["modes"])}
    return {k: v["refined"] for k, v in dynamics.items()}


def true_dynamics(config: str) -> dict[str, dict[str, float]]:
    """The source config's true plant, in the terms its run learns it."""
    if config == "robot-fodl-tau1":
        return {"heading": {"tau": 1.0}}
    if config == "robot-multistate":
        return {"speed": {"tau": 1.0}, "heading": {"omega_n": 6.0, "zeta": 0.8}}
    from sdql.experiments import config as cfg
    from sdql.learn.dynamics.modes import modes_of_eigenvalues

    modes = modes_of_eigenvalues(np.linalg.eigvals(np.array(cfg.load(config)["system"]["A"])))
    return {
        f"mode {i + 1}": {k: v for k, v in m.items() if k != "kind"} for i, m in enumerate(modes)
    }


def _dynamics(learned: dict[str, dict[str, float]]) -> str:
    symbols = {"tau": "τ", "omega_n": "ω_n", "zeta": "ζ"}
    return "; ".join(
        f"{state}: " + ", ".join(f"{symbols[k]} = {v:.4g}" for k, v in values.items())
        for state, values in learned.items()
    )


def model_error_lines(config: str, stored: dict[str, Any], seeds: list[str]) -> list[str]:
    """For a linear plant: how far the learned A and B are from the truth, per seed."""
    from sdql.experiments import config as cfg

    system = cfg.load(config)["system"]
    if system["kind"] != "linear":
        return []
    a, b = np.array(system["A"]), np.array(system["B"])
    plans = [r for q in stored["queries"].values() for r in _seeds_at(q["methods"], PLAN, seeds)]

    def error(p: dict[str, Any], key: str, truth: np.ndarray) -> float:
        return float(
            np.linalg.norm(np.array(p["start"]["plant"][key]) - truth) / np.linalg.norm(truth)
        )

    # A seed's model is the same for every query (one run, one fit): the worst over all.
    worst_a = max(error(p, "A", a) for p in plans)
    worst_b = max(error(p, "B", b) for p in plans)
    episodes = sorted({p["start"]["model_episodes"] for p in plans})
    return [
        f"The model the plan learns on: A and B from the learned modes; on every seed "
        f"‖Â − A‖/‖A‖ <= {worst_a:.1e} and ‖B̂ − B‖/‖B‖ <= {worst_b:.1e} (Frobenius). "
        f"The plan's price is compute, not real episodes: "
        f"{' or '.join(f'{e:,}' for e in episodes)} episodes of the model took a median "
        f"{float(np.median([p['start']['seconds'] for p in plans])):.1f} s per query and seed "
        f"(at most {max(p['start']['seconds'] for p in plans):.1f} s).",
        "",
    ]


def _seeds_at(m: dict[str, Any], label: str, seeds: list[str]) -> list[dict[str, Any]]:
    return [m[label][s] for s in seeds if s in m.get(label, {})]


def _fast(m: dict[str, Any], seeds: list[str]) -> int:
    """Seeds where the plan reaches the target within 0.1x from scratch's episodes (its
    cap where it never did)."""
    fast = 0
    for s in seeds:
        p, sc = m[PLAN][s], m[SCRATCH][s]
        bound = sc["episodes_to_target"] if sc["episodes_to_target"] is not None else BUDGET
        fast += p["episodes_to_target"] is not None and p["episodes_to_target"] <= 0.1 * bound
    return fast


def system_lines(system: str, stored: dict[str, Any]) -> list[str]:
    sources = stored["sources"]
    seeds = sorted(
        (s for s in sources
         if all(s in m for q in stored["queries"].values() for m in q["methods"].values())),
        key=int,
    )  # fmt: skip
    config = stored["config"]
    spec = SYSTEMS[system]
    out = [
        f"## {system}: `{config}`",
        "",
        f"Source runs: {spec.get('source_episodes', SOURCE_EPISODES):,} episodes each, "
        f"{spec['source']}; true dynamics {_dynamics(true_dynamics(config))}.",
        "",
        "| seed | T of the run [s] | learned dynamics | the run's own greedy success |",
        "|---|---|---|---|",
        *(
            f"| {s} | {sources[s]['sample_time']:g} | {_dynamics(sources[s]['dynamics'])} | "
            f"{_pct(sources[s]['source_success'])} |"
            for s in seeds
        ),
        "",
        *model_error_lines(config, stored, seeds),
        "| query | kind | plan, learned: zero-shot median, seeds >= "
        f"{ZERO_SHOT:.0%} | plan, true: zero-shot median | warm: zero-shot median | from "
        "scratch: zero-shot median | plan at the target within 0.1x scratch's episodes |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, row in stored["queries"].items():
        m = row["methods"]

        def med(label: str, m: dict[str, Any] = m) -> str:
            runs = _seeds_at(m, label, seeds)
            return _pct(float(np.median([r["zero_shot"] for r in runs]))) if runs else "–"

        ok = sum(r["zero_shot"] >= ZERO_SHOT for r in _seeds_at(m, PLAN, seeds))
        out.append(
            f"| {name} | {row['kind']} | {med(PLAN)}, {ok}/{len(seeds)} | {med(CEILING)} | "
            f"{med(WARM)} | {med(SCRATCH)} | {_fast(m, seeds)}/{len(seeds)} |"
        )
    out.append("")
    for name, row in stored["queries"].items():
        out += query_lines(name, row, seeds)
    return out


def render(results: dict[str, Any]) -> str:
    out = [
        "# New queries from learned dynamics",
        "",
        "Generated by `python benchmarks/reuse.py --render docs/reuse.json` from the",
        "measurements in `docs/reuse.json`; every sentence below is computed from them.",
        "",
        "Per system and seed, a source run (for the robots SDQL over 10 candidate T with",
        "its dynamics learned: FODL on the rotating robot's heading; FODL on the speed and",
        "SODL on the heading of Chapter 5's speed-and-heading robot; for the 747 its two",
        "modes, at its one T) learned its T, its Q table and its dynamics for one query.",
        "Each new query below is served at the run's T (`sdql adapt RUN --set …`) from four",
        "starting tables: zeros (from scratch), the run's Q (warm), a plan on the plant with",
        "the learned dynamics (plan, learned model) and with the true ones (plan, true",
        "model: the ceiling of the planner). The robots' plan is value iteration on the Q",
        "grid. The 747's grid point (θ − target, q) is not a state (the airspeed u and the",
        "vertical speed w are hidden), so its plan is Dyna's with every update from the",
        f"model: Q-learning from the run's Q on {MODEL_EPISODES:,} episodes of the model (A and",
        "B from the learned modes in the plant's coordinates), as many as from scratch may",
        "spend real ones; on the true plant that plan is the warm start trained on as many",
        "real episodes.",
        f"Zero-shot success is greedy on the true plant over {ROLLOUTS}",
        "rollouts with no real episode; then Q-learning runs on real episodes, checked every",
        f"{CHECK} on {CHECK_ROLLOUTS} rollouts, until a check reaches {TARGET:.0%} or {BUDGET:,} "
        "episodes pass (from scratch counts at that cap where it never reached it: a bound",
        "below its true need).",
        "",
        "![Greedy paths of the planned policy, rotating robot, seed 0](reuse/paths.png)",
        "",
    ]
    for system, stored in results["systems"].items():
        out += system_lines(system, stored)
    return "\n".join(out).rstrip() + "\n"


def paths_figure(folder: Path, out: Path) -> None:
    """Greedy paths of the plan on the learned model, rotating robot seed 0, for the
    obstacle queries and a far goal."""
    from sdql.plots.queries import path_record, query_paths

    run = folder / "robot-fodl-tau1-seed0"
    names = ["goal (-8, -8)", "goal (6, 0), 1 disc between", "goal (6, 0), 3 discs"]
    records = {}
    for _, name, overrides in (q for q in QUERIES if q[1] in names):
        learner, config, _ = adapting.adapt(run, overrides, "plan", "learned", evaluate=False)
        records[name] = path_record(learner, config["task"], 12)
    fig = query_paths(records, "planned on the learned τ̂, no real episode (blue: goal reached)")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--systems", default=",".join(SYSTEMS))
    parser.add_argument("--out", default="docs/reuse.json")
    parser.add_argument("--runs", default="runs/reuse", help="the source runs' folder")
    parser.add_argument("--render", default=None, help="render the page from this JSON, no runs")
    args = parser.parse_args(argv)
    if args.render:
        results = json.loads(Path(args.render).read_text())
        Path(args.render).with_suffix(".md").write_text(render(results))
        return 0
    out, folder = Path(args.out), Path(args.runs)
    results = measure(args.seeds, folder, out, args.systems.split(","))
    out.with_suffix(".md").write_text(render(results))
    if "rotating robot" in args.systems.split(","):
        paths_figure(folder, out.with_suffix("") / "paths.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
