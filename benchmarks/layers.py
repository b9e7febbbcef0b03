"""Layers of supervisors against the flat supervisor, on the same predicted times.

    python benchmarks/layers.py [--missions 40,10] [--out docs/layers.json]
    python benchmarks/layers.py --render docs/layers.json   # the doc, no runs

* **The dissertation's eight missions**, layered with 2 regions (side by side, or one
  above the other where that leaves a region without an agent), against the flat
  supervisor (:func:`sdql.multiagent.supervisor.allocate`) on the same profiles: the
  agent types' dynamics as the committed reproduction learned them, no policy runs, so
  every pair flies the pursuit law; stop at entry.
* **Random missions** of 10^2, 10^3 and 10^4 agents and as many goals, uniform in the
  arena, each agent one of the three Chapter 5 types at random; each type's profile is
  what the committed reproduction learned (``docs/reproduction/results.json``, seed 0:
  the FODL run of τ_ψ = 0.2 s, the SODL runs of (6, 0.8) and (10, 1.2), τ_V from the
  multistate run) and its T that run's learned T. Predicted times are the pursuit law
  on those learned dynamics, compiled (:mod:`sdql.multiagent.layers.pursuit_times`,
  equal to the supervisor's own simulation). The layers are a grid of about 25 to 100
  agents a region. Per mission: the layered makespan against the flat optimum
  (:func:`sdql.multiagent.assign.assign` on the full matrix, where it can be filled),
  the simulations and messages, and wall time including the simulations. At 10^4 the
  flat matrix (10^8 simulations) is not filled: its fill time is its measured rate of
  simulations, on a sample of pairs in the same run, times the pairs.
* **A fault**: one 10^2 mission flown, with the leaf whose agents fly the most legs
  killed halfway through the predicted makespan.

Everything is measured here; nothing is copied from elsewhere.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from sdql.errors import ConfigError
from sdql.multiagent import scenario as sc
from sdql.multiagent.assign import assign
from sdql.multiagent.layers import flight, regions
from sdql.multiagent.layers.layered import LayeredSupervisor, Places
from sdql.multiagent.layers.times import PursuitTimes, predict
from sdql.multiagent.profiles import AgentProfile
from sdql.multiagent.scenario import AgentSpec, Scenario
from sdql.multiagent.supervisor import allocate
from sdql.systems import SpeedHeadingRobotParams

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "reproduction" / "results.json"
STOP = "entry"
#: Agents and goals per size, and the grid of its layers (about 25 to 100 agents a region).
SIZES = {100: [(2, 2)], 1000: [(4, 4)], 10000: [(10, 10)]}
#: Within this fraction of the flat optimum counts as near it (the issue's 5%).
NEAR = 0.05
#: Starts and goals are uniform in ± these (m), inside the ±10 m arena.
START_SPAN = 9.5
#: Pairs the flat supervisor's rate is measured on at 10^4.
RATE_SAMPLE = 20_000

#: The Chapter 5 agent types: the true plant, and the reproduction run that learned it.
TYPES = {
    "first-order, 1 m/s": (
        SpeedHeadingRobotParams(1.0, 1.0, 1, 0.2), "robot-fodl-tau0.2",
    ),
    "second-order (6, 0.8), 2 m/s": (
        SpeedHeadingRobotParams(2.0, 1.0, 2, omega_heading=6.0, zeta_heading=0.8), "robot-sodl-6-0.8",
    ),
    "second-order (10, 1.2), 0.5 m/s": (
        SpeedHeadingRobotParams(0.5, 1.0, 2, omega_heading=10.0, zeta_heading=1.2), "robot-sodl-10-1.2",
    ),
}  # fmt: skip


def learned_types() -> list[dict[str, Any]]:
    """Each type's learned dynamics and T, from the committed reproduction (seed 0)."""
    results = json.loads(RESULTS.read_text("utf-8"))
    tau_speed = float(
        results["robot-multistate"]["seeds"][0]["dynamics"]["speed"]["refined"]["tau"]
    )
    out = []
    for name, (truth, run) in TYPES.items():
        seed = results[run]["seeds"][0]
        heading = {k: float(v) for k, v in seed["dynamics"]["heading"]["refined"].items()}
        if truth.heading_order == 1:
            learned = SpeedHeadingRobotParams(truth.max_speed, tau_speed, 1, heading["tau"])
        else:
            learned = SpeedHeadingRobotParams(
                truth.max_speed, tau_speed, 2,
                omega_heading=heading["omega_n"], zeta_heading=heading["zeta"],
            )  # fmt: skip
        out.append(
            {"name": name, "run": run, "truth": truth, "learned": learned,
             "tau_speed": tau_speed, "heading": heading, "T": float(seed["best_T"])}
        )  # fmt: skip
    return out


def _profile(name: str, kind: dict[str, Any], initial: Any, goals: list[str]) -> AgentProfile:
    return AgentProfile(
        name, tuple(initial), kind["truth"].max_speed, kind["truth"].heading_order,
        kind["tau_speed"], kind["heading"], dict.fromkeys(goals, kind["T"]),
    )  # fmt: skip


# ------------------------------------------------------------- dissertation missions
def dissertation(types: list[dict[str, Any]]) -> list[dict[str, Any]]:
    by_truth = {(t["truth"].max_speed, t["truth"].heading_order): t for t in types}
    rows = []
    for name in [
        n for n in sc.builtin_names() if n.split("-")[0] in ("homogeneous", "heterogeneous")
    ]:
        scenario = sc.load(name)
        goals = list(scenario.goals)
        profiles = {
            a.name: _profile(a.name, by_truth[(a.plant.max_speed, a.plant.heading_order)],
                             a.initial, goals)
            for a in scenario.agents
        }  # fmt: skip
        for split in ([(2, 1)], [(1, 2)]):
            root = regions.grid(split)
            try:
                regions.check(
                    root, {a.name: a.initial[:2] for a in scenario.agents}, scenario.goals
                )
                break
            except ConfigError:
                continue
        flat = allocate(scenario, profiles, "makespan", STOP)
        mission = flight.fly(scenario, profiles, root, stop=STOP).to_dict()
        rows.append(
            {
                "scenario": name,
                "split": [list(s) for s in split],
                "flat": {"assignment": flat.goal_to_agent(),
                         "makespan": _finite(flat.assignment.makespan),
                         "mission": _finite(flat.mission_time),
                         "simulations": int(flat.predicted.size)},
                "layered": {"assignment": mission["assignment"],
                            "makespan": mission["makespan_predicted"],
                            "mission": mission["mission_time_simulated"],
                            "simulations": mission["simulations"],
                            "messages": mission["messages"]["messages"],
                            "reached_once": mission["every_goal_reached_once"],
                            "handovers": len(mission["handovers"])},
            }
        )  # fmt: skip
        print(
            f"  {name}: flat {rows[-1]['flat']['makespan']} s, layered {rows[-1]['layered']['makespan']} s",
            flush=True,
        )
    return rows


# ------------------------------------------------------------- random missions
def random_mission(types: list[dict[str, Any]], n: int, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng([n, seed])
    kinds = rng.integers(0, len(types), n)
    starts = np.c_[rng.uniform(-START_SPAN, START_SPAN, (n, 2)), rng.uniform(-180.0, 180.0, n)]
    goals = rng.uniform(-9.0, 9.0, (n, 2))
    return {"kinds": kinds, "starts": starts, "goals": goals}


def _source(types: list[dict[str, Any]], mission: dict[str, Any]) -> PursuitTimes:
    kinds = mission["kinds"]
    return PursuitTimes(
        tuple(types[k]["learned"] for k in kinds), tuple(types[k]["T"] for k in kinds),
        mission["goals"], stop=STOP,
    )  # fmt: skip


def one_random(
    types: list[dict[str, Any]], n: int, seed: int, flat: dict[str, Any] | None = None
) -> dict[str, Any]:
    """One random mission: the layers' decision, and the flat one's (``flat``, when given,
    is a stored flat result of the same mission, kept: the flat optimum does not depend
    on the layers)."""
    mission = random_mission(types, n, seed)
    source = _source(types, mission)
    places = Places(mission["starts"], mission["goals"])
    start = time.perf_counter()
    supervisor = LayeredSupervisor(regions.grid(SIZES[n]), places, source, keep_log=False)
    answer = supervisor.decide()
    layered_s = time.perf_counter() - start
    row: dict[str, Any] = {
        "n": n, "seed": seed, "grid": [list(s) for s in SIZES[n]],
        "layered": {"unreached": int(answer["score"][0]), "makespan": float(answer["score"][1]),
                    "simulations": int(answer["simulations"]),
                    "messages": supervisor.postbox.total,
                    "exchanges": len(supervisor.exchanges), "wall_s": layered_s},
    }  # fmt: skip
    pairs = n * n
    if flat is not None:
        row["flat"] = {**flat, "kept": True}
    elif n <= 1000:
        start = time.perf_counter()
        matrix = predict(source, list(range(n)), mission["starts"], list(range(n)))
        fill_s = time.perf_counter() - start
        flat = assign(matrix)
        row["flat"] = {"makespan": _finite(flat.makespan), "simulations": pairs, "fill_s": fill_s,
                       "wall_s": time.perf_counter() - start, "measured": True}  # fmt: skip
    else:
        rng = np.random.default_rng(seed)
        agents = rng.integers(0, n, RATE_SAMPLE)
        goals = rng.integers(0, n, RATE_SAMPLE)
        # The flat supervisor's own source on a sample of its pairs: its rate.
        start = time.perf_counter()
        source.pairs(list(agents), mission["starts"][agents], list(goals))
        sample_s = time.perf_counter() - start
        rate = RATE_SAMPLE / sample_s
        row["flat"] = {"makespan": None, "simulations": pairs, "fill_s": pairs / rate,
                       "rate": rate, "sample": RATE_SAMPLE, "measured": False}  # fmt: skip
    print(f"  {n} seed {seed}: {row}", flush=True)
    return row


# ------------------------------------------------------------- a fault
def fault_mission(types: list[dict[str, Any]], n: int = 100, seed: int = 0) -> tuple[Any, Any]:
    """The fault run's mission flown whole, and flown losing its busiest region halfway."""
    mission = random_mission(types, n, seed)
    goal_names = [f"G{i + 1}" for i in range(n)]
    goals = {
        g: (float(x), float(y)) for g, (x, y) in zip(goal_names, mission["goals"], strict=True)
    }
    agents = tuple(
        AgentSpec(f"A{i + 1}", types[k]["truth"], tuple(float(v) for v in mission["starts"][i]))
        for i, k in enumerate(mission["kinds"])
    )
    scenario = Scenario(f"random-{n}-seed{seed}", "a random mission", goals, agents, 30.0)
    profiles = {
        a.name: _profile(a.name, types[k], a.initial, goal_names)
        for a, k in zip(agents, mission["kinds"], strict=True)
    }
    root = regions.grid(SIZES[n])
    whole = flight.fly(scenario, profiles, root, stop=STOP)
    lost = whole.busiest_region()
    return whole, flight.fly(scenario, profiles, root, stop=STOP, kill=lost, kill_at=0.5)


def fault(types: list[dict[str, Any]], n: int = 100, seed: int = 0) -> dict[str, Any]:
    whole, flown = fault_mission(types, n, seed)
    hit, base, lost = flown.to_dict(), whole.to_dict(), flown.fault["region"]
    reached = hit["reached"]
    return {
        "n": n, "seed": seed, "lost": lost, "at": hit["fault"]["at"],
        "goals_reassigned": len(hit["fault"]["goals_to_reassign"]),
        "agents_freed": len(hit["fault"]["agents_freed"]),
        "goals_reached": sum(1 for v in reached.values() if v),
        "goals_reached_twice": sum(1 for v in reached.values() if len(v) > 1),
        "goals": n, "every_goal_reached_once": hit["every_goal_reached_once"],
        "mission_without_fault": base["mission_time_simulated"],
        "mission_with_fault": hit["mission_time_simulated"],
        "messages": hit["messages"]["messages"],
    }  # fmt: skip


def _finite(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def measure(missions: dict[int, int], out: Path, layers_again: bool = False) -> dict[str, Any]:
    types = learned_types()
    result: dict[str, Any] = json.loads(out.read_text("utf-8")) if out.exists() else {}
    result["types"] = [
        {"name": t["name"], "run": t["run"], "T": t["T"], "tau_speed": t["tau_speed"],
         "heading": t["heading"]}
        for t in types
    ]  # fmt: skip
    result["stop"] = STOP
    result["near"] = NEAR

    def save() -> None:
        out.write_text(json.dumps(result, indent=1) + "\n", "utf-8")

    if "dissertation" not in result or layers_again:
        print("dissertation missions", flush=True)
        result["dissertation"] = dissertation(types)
        save()
    result.setdefault("random", [])
    if layers_again:
        # The layers changed: their decisions again, the stored flat ones kept.
        result["random"] = [
            one_random(types, r["n"], r["seed"], r["flat"]) for r in result["random"]
        ]
        save()
    for n, count in missions.items():
        for seed in range(count):
            if any(r["n"] == n and r["seed"] == seed for r in result["random"]):
                continue
            result["random"].append(one_random(types, n, seed))
            save()
    if "fault" not in result or layers_again:
        print("fault", flush=True)
        result["fault"] = fault(types)
        save()
    return result


# ------------------------------------------------------------- the doc
def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def render(result: dict[str, Any]) -> str:
    lines = [
        "# Layers of supervisors against the flat supervisor",
        "",
        "Generated by `python benchmarks/layers.py --render docs/layers.json` from the "
        "measurements in `docs/layers.json` (`python benchmarks/layers.py` measures them). "
        "The layers (`sdql.multiagent.layers`) and the flat supervisor decide on the same "
        "predicted times: each a simulation of an agent's learned dynamics, stopping at "
        f"{'entry to' if result['stop'] == 'entry' else 'rest inside'} the goal box. "
        "Makespans are predicted (the largest assigned time to goal).",
        "",
        "The agent types and their learned profiles (from the committed reproduction, "
        "`docs/reproduction/results.json`, seed 0):",
        "",
        "| type | learned in | learned heading | learned τ_V (s) | learned T (s) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for t in result["types"]:
        heading = ", ".join(f"{k} {v:.3g}" for k, v in t["heading"].items())
        lines.append(
            f"| {t['name']} | `{t['run']}` | {heading} | {t['tau_speed']:.3g} | {t['T']:g} |"
        )
    lines += ["", "## The dissertation's eight missions, layered with 2 regions", ""]
    lines += [
        "| scenario | regions | flat assignment | layered assignment | flat makespan (s) | layered makespan (s) | every goal reached | simulations flat / layered | messages |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    same = 0
    for r in result["dissertation"]:
        f, lay = r["flat"], r["layered"]
        same += f["assignment"] == lay["assignment"] or f["makespan"] == lay["makespan"]
        split = "side by side" if r["split"] == [[2, 1]] else "one above the other"
        lines.append(
            f"| {r['scenario']} | {split} | {f['assignment']} | {lay['assignment']} | "
            f"{f['makespan']:.2f} | {lay['makespan']:.2f} | {'yes' if lay['reached_once'] else 'no'} | "
            f"{f['simulations']} / {lay['simulations']} | {lay['messages']} |"
        )
    total = len(result["dissertation"])
    reached = sum(r["layered"]["reached_once"] for r in result["dissertation"])
    lines += [
        "",
        f"Layered with 2 regions, {same} of the {total} missions get the flat supervisor's "
        f"assignment or its makespan, and {reached} of {total} reach every goal once in "
        "their simulated missions.",
        "",
        "## Random missions",
        "",
        "| agents and goals | regions | missions | within 5% of the flat optimum | at the flat optimum | layered / flat makespan (median, worst) | simulations, flat / layered (median) | messages (median) | wall s, flat / layered (median) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    verdicts = []
    for n in sorted({r["n"] for r in result["random"]}):
        rows = [r for r in result["random"] if r["n"] == n]
        cells = int(np.prod(rows[0]["grid"][0]))
        sims = np.median([r["flat"]["simulations"] / r["layered"]["simulations"] for r in rows])
        flat_s = np.median(
            [
                r["flat"]["fill_s"] if not r["flat"]["measured"] else r["flat"]["wall_s"]
                for r in rows
            ]
        )
        lay_s = np.median([r["layered"]["wall_s"] for r in rows])
        msgs = np.median([r["layered"]["messages"] for r in rows])
        measured = [r for r in rows if r["flat"]["makespan"] is not None]
        if measured:
            ratio = np.array(
                [
                    r["layered"]["makespan"] / r["flat"]["makespan"]
                    if r["layered"]["unreached"] == 0
                    else math.inf
                    for r in measured
                ]
            )
            near = float(np.mean(ratio <= 1 + result["near"] + 1e-12))
            exact = int(np.sum(ratio <= 1 + 1e-12))
            ratio_cell = f"{np.median(ratio):.3f}, {ratio.max():.3f}"
            near_cell = f"{_pct(near)} ({round(near * len(measured))}/{len(measured)})"
            far = [
                f"seed {r['seed']}, {r['layered']['makespan']:.2f} s against {r['flat']['makespan']:.2f} s"
                for r, q in zip(measured, ratio, strict=True)
                if q > 1 + result["near"] + 1e-12
            ]
            verdicts.append(
                f"At {n:,} agents and goals, the layered makespan is within 5% of the flat "
                f"optimum on {near_cell} of the missions ({'meets' if near >= 0.95 else 'misses'} "
                f"the 95% target), and equal to it on {exact}"
                + (f"; beyond 5%: {'; '.join(far)}." if far else ".")
            )
        else:
            ratio_cell, near_cell, exact = "flat not filled", "—", "—"
        flat_cell = f"{flat_s:,.1f}" + (
            "" if rows[0]["flat"]["measured"] else " (its fill, estimated)"
        )
        lines.append(
            f"| {n:,} | {cells} | {len(rows)} | {near_cell} | {exact} | {ratio_cell} | "
            f"{rows[0]['flat']['simulations']:,} / {np.median([r['layered']['simulations'] for r in rows]):,.0f} "
            f"({sims:.1f}x fewer) | {msgs:,.0f} | {flat_cell} / {lay_s:,.1f} |"
        )
        if not rows[0]["flat"]["measured"]:
            r = rows[0]
            verdicts.append(
                f"At {n:,} agents and goals the layers decided with {r['layered']['simulations']:,} "
                f"simulations, {r['flat']['simulations'] / r['layered']['simulations']:.1f}x fewer "
                f"than the flat supervisor's {r['flat']['simulations']:,} "
                f"({'meets' if r['flat']['simulations'] >= 10 * r['layered']['simulations'] else 'misses'} the 10x target), "
                f"in {r['layered']['wall_s']:,.0f} s including its simulations, against "
                f"{r['flat']['fill_s']:,.0f} s the flat supervisor needs to fill its matrix "
                f"(its rate, measured by the benchmark on {r['flat']['sample']:,} pairs: "
                f"{r['flat']['rate']:,.0f} simulations a second; the flat assignment after that is not counted) "
                f"({'less' if r['layered']['wall_s'] < r['flat']['fill_s'] else 'not less'} wall time). "
                f"Its layered makespan is {r['layered']['makespan']:.2f} s: {n:,} starts drawn "
                f"in ±{START_SPAN:g} m stand {n / (2 * START_SPAN) ** 2:.0f} to a square metre, "
                f"about {4 * n / (2 * START_SPAN) ** 2:.0f} inside each 2 m goal box."
            )
    kept = [r for r in result["random"] if r["flat"].get("kept")]
    if kept:
        verdicts.append(
            f"The flat results (optimum, simulations, fill and wall times, the rate at 10^4) "
            f"of {len(kept)} of the {len(result['random'])} random missions are from an "
            "earlier run of these same missions, with the same predictions; the layers were "
            "run again after a change to them (`--layers-again`), so those rows' wall times "
            "come from two runs on this machine (the other missions' from one)."
        )
    lines += ["", *verdicts, ""]
    f = result["fault"]
    lines += [
        "## A region supervisor lost halfway",
        "",
        f"One mission of {f['n']} agents and goals (seed {f['seed']}), flown on the agents' true "
        f"plants; the leaf {f['lost']}, whose agents fly the most legs, is killed at {f['at']:.2f} s "
        f"(half the predicted makespan). {f['agents_freed']} agents were free after it (its agents "
        f"not yet arrived, at rest, and the idle ones), {f['goals_reassigned']} of its goals not yet "
        f"reached were given again, and {f['goals_reached']} of {f['goals']} goals were reached, "
        f"{f['goals_reached_twice']} of them twice. The simulated mission took "
        f"{f['mission_with_fault']:.2f} s, against {f['mission_without_fault']:.2f} s without the fault, "
        f"with {f['messages']:,} messages.",
        "",
        "![The fault run: regions, paths in the colour of the region that sent each agent "
        "(dashed: a goal in another region), the lost region hatched, × where its agents "
        "stopped](layers/fault.png)",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", default="40,10,1", help="missions at 10^2, 10^3, 10^4")
    parser.add_argument("--out", default="docs/layers.json")
    parser.add_argument("--render", default=None, help="render the doc from this JSON, no runs")
    parser.add_argument(
        "--figure", action="store_true", help="only fly the fault run again and draw it"
    )
    parser.add_argument(
        "--layers-again", action="store_true",
        help="decide every stored mission with the layers again, keeping the flat results",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.figure:
        _, flown = fault_mission(learned_types())
        folder = Path(args.out).with_suffix("")
        folder.mkdir(parents=True, exist_ok=True)
        flown.plot().savefig(folder / "fault.png", dpi=90)
        return 0
    if args.render:
        result = json.loads(Path(args.render).read_text("utf-8"))
        Path(args.render).with_suffix(".md").write_text(render(result), "utf-8")
        return 0
    counts = [int(c) for c in args.missions.split(",")]
    if len(counts) != 3 or min(counts) < 0:
        print("--missions: three counts >= 0, at 10^2, 10^3 and 10^4", file=sys.stderr)
        return 2
    out = Path(args.out)
    result = measure(dict(zip(SIZES, counts, strict=True)), out, args.layers_again)
    out.with_suffix(".md").write_text(render(result), "utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
