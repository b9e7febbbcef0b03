"""Chapter 5: the hierarchical supervisor's missions (Tables 5.3–5.20)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections import Counter
from typing import Any

from sdql.reproduction.document import Report, spread
from sdql.reproduction.section import Collecting, Section, nothing_to_plan

#: The mission time limit of Chapter 5, in seconds (the scenarios' max_time).
LIMIT_S = 30.0
SCENARIOS = tuple(f"{k}-sim{i}" for k in ("homogeneous", "heterogeneous") for i in range(1, 5))


def _cost(allocation: dict[str, Any], assignment: dict[str, str], objective: str) -> float:
    """The predicted makespan or sum of ``assignment`` under this run's predicted times."""
    predicted = allocation["predicted_times"]
    legs = [predicted.get(agent, {}).get(goal) for goal, agent in assignment.items()]
    legs = [math.inf if t is None else t for t in legs]
    return max(legs) if objective == "makespan" else sum(legs)


#: Who flies a leg: the agent's learned policy, a policy planned on its learned dynamics
#: (sdql.multiagent.supervisor.planned_controller), or the pursuit fallback law.
CONTROLLERS = ("policy", "planned", "pursuit")
#: The missions of each scenario, as results.json keys them, and how the report names them.
MISSIONS = {
    "makespan": "makespan, stop at entry",
    "sum": "sum, stop at entry",
    "makespan_stop_inside": "makespan, stop inside",
}


def legs_by_controller(
    results: dict[str, Any], mission: str = "makespan", scope: str | None = None
) -> dict[str, int]:
    """How many mission legs each controller flew, over every scenario and seed.

    A leg is one assigned agent–goal pair of a mission that was flown (an idle agent flies
    none), so a scenario with 3 goals contributes 3 legs per seed. Its controller is
    ``results["chapter_5"][scenario][mission][seed]["controllers"][agent]``: ``"policy"``
    (the agent's learned greedy policy for that goal), ``"planned"`` (a policy planned by
    value iteration on the agent's learned dynamics), which the supervisor flies where the
    agent has no policy for the goal or where the policy, simulated on the agent's learned
    dynamics from its start, does not reach the goal within the time limit, or
    ``"pursuit"`` (:func:`sdql.multiagent.simulate.pursuit`) where the planned one does not
    reach it either (:func:`sdql.multiagent.supervisor.plan`), or ``"unreachable"`` where
    none reaches it in that simulation.

    ``mission`` is a key of :data:`MISSIONS` (the makespan missions that stop at entry by
    default, those of the report's mission table and arrival checks); ``scope``, a
    scenario's name or its family (``"homogeneous"``, ``"heterogeneous"``), counts that
    scenario or family only. The result has a count for each of :data:`CONTROLLERS` (zero
    included) and for any other label the results hold.
    """
    counts: Counter[str] = Counter(dict.fromkeys(CONTROLLERS, 0))
    for name, row in results.get("chapter_5", {}).items():
        if scope is not None and scope not in (name, name.split("-")[0]):
            continue
        for run in row.get(mission, []):
            counts.update(run["controllers"][agent] for agent in run["assignment"].values())
    return dict(counts)


_CONTROLLER_NAMES = {
    "policy": "the learned policy",
    "planned": "a policy planned on the learned dynamics",
    "pursuit": "the pursuit fallback",
    "unreachable": "a pair predicted unreachable (flown on its policy)",
}


def _legs(counts: dict[str, int]) -> str:
    """The counts of :func:`legs_by_controller` in words: "63 on the learned policy, 30
    on a policy planned on the learned dynamics and 7 on the pursuit fallback", and any
    other label that flew a leg."""
    text = (
        f"{counts['policy']} on the learned policy, {counts.get('planned', 0)} on a policy "
        f"planned on the learned dynamics and {counts['pursuit']} on the pursuit fallback"
    )
    others = [f"{n} {label}" for label, n in counts.items() if label not in CONTROLLERS and n]
    return text + "".join(f", and {o}" for o in others)


def training_records(results: dict[str, Any]) -> dict[tuple[str, int, str], dict[str, Any]]:
    """How each agent–goal pair was trained, by (family, seed, ``"A1-G2"``): the
    ``training`` records the makespan missions carry (one profile serves a family's four
    scenarios, so each pair is counted once)."""
    out: dict[tuple[str, int, str], dict[str, Any]] = {}
    for name, row in results.get("chapter_5", {}).items():
        for seed, run in enumerate(row.get("makespan", [])):
            for pair, record in run.get("training", {}).items():
                out.setdefault((name.split("-")[0], seed, pair), record)
    return out


def _thousands(n: int) -> str:
    return f"{n:,}"


def training_sentence(results: dict[str, Any]) -> str:
    """How far the pairs were trained past their first round, and how many still fail a
    leg at the cap; empty when the results do not say (an older results.json)."""
    records = training_records(results)
    if not records:
        return ""
    settings = {
        (
            r["episodes"] - r["extra_chunks"] * r["chunk_episodes"],
            r["chunk_episodes"],
            r["max_chunks"],
        )
        for r in records.values()
    }
    chunks = Counter(r["extra_chunks"] for r in records.values())
    capped = [k for k, r in records.items() if not r["flown"]]
    if len(settings) == 1:
        first, chunk, cap = next(iter(settings))
        how = (
            f"each pair first trains {_thousands(first)} episodes, then, while its greedy "
            f"policy fails a leg, {_thousands(chunk)} more at a time (the dissertation's "
            f"remedy for a looping agent), at most {cap} time{'' if cap == 1 else 's'}"
        )
    else:
        how = "the pairs were trained with several budgets (see each record's settings)"
    spread_of = ", ".join(
        f"{n} with {k} extra chunk{'s' if k != 1 else ''}" for k, n in sorted(chunks.items())
    )
    served = Counter(len(r.get("scenarios_checked", [])) for r in records.values())
    stops = [
        _STOP_WORDS.get(stop, stop)
        for stop in sorted({st for r in records.values() for st in r.get("stops", [])})
    ]
    text = (
        f"Training until flown (sdql.multiagent.training.train_profiles): {how}. A pair's "
        "legs are the starts it is flown from in the scenarios of its family that hold its "
        f"goal ({' or '.join(str(n) for n in sorted(served))}), each flown as the "
        "supervisor checks it, on the learned dynamics and on the true plant, "
        f"{' and '.join(stops)}, within the scenario's time limit. Of the "
        f"{len(records)} pairs trained (families × seeds × agents × goals): {spread_of}; "
    )
    if not capped:
        return text + "every one flew all its legs by the end."
    named = []
    for family, seed, pair in capped:
        record = records[family, seed, pair]
        legs = record["failing_legs"]
        more = f" (and {len(legs) - 1} more)" if len(legs) > 1 else ""
        success = record.get("success_rate")
        named.append(
            f"{family} seed {seed}, {pair.replace('-', ' to ')}: {legs[0] if legs else '?'}{more}"
            + (
                f", greedy success {success:.3g} from the training's uniform starts"
                if success is not None
                else ""
            )
        )
    shown = "; ".join(named[:NAMED_LEGS])
    if len(named) > NAMED_LEGS:
        shown += f"; and {len(named) - NAMED_LEGS} more (results.json, each pair's training)"
    return text + f"{len(capped)} still failed a leg at the cap: {shown}."


_STOP_WORDS = {"entry": "stopping at entry", "inside": "stopping inside"}


#: The legs off their policy that the report names one by one (results.json has all).
NAMED_LEGS = 12


def fallback_sentence(results: dict[str, Any]) -> str:
    """Each makespan leg flown off its policy, with the supervisor's reason and how the
    pair was trained; empty when every leg flew its policy."""
    records = training_records(results)
    named = []
    for name, row in results.get("chapter_5", {}).items():
        for seed, run in enumerate(row.get("makespan", [])):
            for goal, agent in run["assignment"].items():
                label = run["controllers"][agent]
                if label == "policy":
                    continue
                pair = f"{agent}-{goal}"
                if pair not in run.get("fallbacks", {}):
                    continue  # an older results.json: no reason recorded
                why = run["fallbacks"][pair]["reason"]
                text = f"{name} seed {seed}, {agent} to {goal} ({label}): {why}"
                record = records.get((name.split("-")[0], seed, pair))
                if record is not None:
                    text += _training_clause(record)
                named.append(text)
    unassigned = sorted(
        f"{name} seed {seed}, {pair.replace('-', ' to ')} ({fallback['controller']})"
        for name, row in results.get("chapter_5", {}).items()
        for seed, run in enumerate(row.get("makespan", []))
        for pair, fallback in run.get("fallbacks", {}).items()
        if run["assignment"].get(pair.split("-", 1)[1]) != pair.split("-", 1)[0]
    )
    text = ""
    if named:
        text = f"The legs off their policy ({len(named)}): " + "; ".join(named[:NAMED_LEGS])
        if len(named) > NAMED_LEGS:
            text += f"; and {len(named) - NAMED_LEGS} more (results.json, each run's fallbacks)"
        text += ". "
    elif not any(
        run["controllers"][agent] != "policy"
        for row in results.get("chapter_5", {}).values()
        for run in row.get("makespan", [])
        for agent in run["assignment"].values()
    ):
        text = "Every leg of these missions flew on its learned policy. "
    if unassigned:
        shown = "; ".join(unassigned[:NAMED_LEGS])
        if len(unassigned) > NAMED_LEGS:
            shown += f"; and {len(unassigned) - NAMED_LEGS} more"
        text += f"The pairs off their policy that were not assigned a leg: {shown}."
    return text.strip()


def _training_clause(record: dict[str, Any]) -> str:
    """How a pair was trained, as a clause: "; trained 110,000 episodes, 10 extra chunks
    (the cap), greedy success 0.62 from the training's uniform starts"."""
    text = f"; trained {_thousands(record['episodes'])} episodes, {record['extra_chunks']} extra"
    text += " chunk" if record["extra_chunks"] == 1 else " chunks"
    if record["extra_chunks"] >= record["max_chunks"]:
        text += " (the cap)"
    success = record.get("success_rate")
    if success is not None:
        text += f", greedy success {success:.3g} from the training's uniform starts"
    return text


def controller_paragraph(results: dict[str, Any]) -> str:
    """Who flew the missions' legs, counted by :func:`legs_by_controller`, and why a leg
    falls back to the pursuit law."""
    ch5 = results.get("chapter_5", {})
    legs = legs_by_controller(results)
    seeds = sorted({len(row.get("makespan", [])) for row in ch5.values()})
    families = [f for f in ("homogeneous", "heterogeneous") if any(n.startswith(f) for n in ch5)]
    pairs = Counter(
        label
        for row in ch5.values()
        for run in row.get("makespan", [])
        for label in run["controllers_by_pair"].values()
    )
    text = (
        f"Who flies each leg. The makespan missions above (stop at entry; {len(ch5)} "
        f"scenarios × {'/'.join(str(n) for n in seeds)} seeds) fly {sum(legs.values())} "
        f"legs, one per assigned goal: {_legs(legs)} (sdql.multiagent.simulate.pursuit: at "
        "each sample, the heading change whose command points nearest the goal)"
    )
    if len(families) > 1:
        split = [(f, legs_by_controller(results, scope=f)) for f in families]
        text += (
            "; by family, "
            + ", ".join(
                f"{f} {c['policy']}, {c.get('planned', 0)} and {c['pursuit']}" for f, c in split
            )
            + "; per scenario, the table's last column"
        )
    text += (
        ". The reproduction trains every agent a policy for every goal (one SDQL run per "
        "agent and goal), so no leg falls back for want of a policy: the supervisor first "
        "simulates each agent–goal pair on the agent's learned dynamics under its policy for "
        f"that goal, and where that simulation does not reach the goal within the {LIMIT_S:g} s "
        "limit (it times out or leaves the arena) it predicts and flies the pair with a policy "
        "planned on the agent's learned dynamics (value iteration on the Q grid, no real "
        "episode), and where that does not reach it either with the pursuit law "
        f"(sdql.multiagent.supervisor.plan). Of the {sum(pairs.values())} "
        "agent–goal pairs it predicted for these missions, assigned or not, "
        f"{sum(n for label, n in pairs.items() if label != 'policy')} fell back."
    )
    for extra in (training_sentence(results), fallback_sentence(results)):
        if extra:
            text += " " + extra
    others = [
        f"{label}, {_legs(legs_by_controller(results, key))}"
        for key, label in MISSIONS.items()
        if key != "makespan" and any(key in row for row in ch5.values())
    ]
    if others:
        text += f" The other missions' legs: {'; '.join(others)}."
    return text


def diagnosis(name: str, row: dict[str, Any], reference: dict[str, str]) -> str:
    """Why a scenario's runs pick another assignment, from their own predicted times."""
    parts = []
    for objective in ("makespan", "sum"):
        runs = row[objective]
        other = [r for r in runs if r["assignment"] != reference]
        if not other:
            parts.append(f"every {objective} run picks the dissertation's assignment")
            continue
        gaps = [
            _cost(r, reference, objective) - _cost(r, r["assignment"], objective) for r in other
        ]
        slower = sum(g > 1e-9 for g in gaps)
        picks = len({json.dumps(r["assignment"], sort_keys=True) for r in runs})
        text = (
            f"{len(other)}/{len(runs)} {objective} runs pick another assignment "
            f"({picks} distinct over the seeds); under each run's own predicted times the "
            f"dissertation's is slower in the {objective} on {slower} of them"
        )
        if slower:
            text += f" (by {spread([g for g in gaps if g > 1e-9])} s)"
        if slower < len(other):
            text += f" and tied on {len(other) - slower} (the tie rules of NOTES decide)"
        parts.append(text)
    text = "; ".join(parts) + "."
    agree = {o: sum(r["assignment"] == reference for r in row[o]) for o in ("makespan", "sum")}
    if name == "homogeneous-sim1" and agree["sum"] > agree["makespan"]:
        text += (
            f" The dissertation's assignment agrees with {agree['sum']} sum runs and "
            f"{agree['makespan']} makespan runs: it is closer to the sum's optimum than the "
            "makespan's (reference NOTES item 5)."
        )
    if name.startswith("homogeneous"):
        text += (
            " The agents are of one type, but each trains its own policies on its own seed, "
            "so their predicted times differ."
        )
    return text[0].upper() + text[1:]


#: Under ``--quick``: each pair's first round and each extra chunk, in episodes, and the
#: chunks a pair may get: a tenth of the full budget's episodes, and one chunk, a smoke
#: test of the loop rather than its full cap (CI runs ``sdql reproduce --quick``; at
#: 1,000 episodes a chunk no pair flies its legs within a few chunks, and each round
#: re-checks every pair).
QUICK_EPISODES = 1000
QUICK_CHUNK_EPISODES = 1000
QUICK_MAX_CHUNKS = 1


def collect(collecting: Collecting) -> dict[str, Any]:
    """Train each agent type's profiles once (per seed) and allocate every scenario.

    The per-goal training runs go through the sweep machinery on the run's backend
    (:func:`sdql.multiagent.training.train_profiles`), into ``profiles/KIND-seedN``; each
    pair is trained until its policy flies its legs in all four scenarios of its kind
    (whichever of them were asked for, so a scenario's result does not depend on which
    others ran), in chunks of :data:`sdql.multiagent.training.CHUNK_EPISODES` up to
    :data:`sdql.multiagent.training.MAX_CHUNKS`.
    """
    from sdql.multiagent import scenario as scen
    from sdql.multiagent import training
    from sdql.multiagent.supervisor import allocate

    scenarios = [e for e in collecting.experiments if e in SCENARIOS]
    if not scenarios:
        return {}
    if collecting.quick:
        episodes, chunk, cap = QUICK_EPISODES, QUICK_CHUNK_EPISODES, QUICK_MAX_CHUNKS
    else:
        episodes, chunk, cap = None, training.CHUNK_EPISODES, training.MAX_CHUNKS
    result: dict[str, Any] = {}
    for seed in range(collecting.seeds):
        trained: dict[str, Any] = {}
        for kind in ("homogeneous", "heterogeneous"):
            if any(s.startswith(kind) for s in scenarios):
                trained[kind] = training.train_profiles(
                    scen.load(f"{kind}-sim1"),
                    collecting.out / "profiles" / f"{kind}-seed{seed}",
                    seed=seed,
                    backend=collecting.backend,
                    figures=False,  # the report draws the missions, not each run
                    episodes=episodes,
                    chunk_episodes=chunk,
                    max_chunks=cap,
                    fly_in=[scen.load(n) for n in SCENARIOS if n.startswith(kind)],
                )
        for name in scenarios:
            scenario = scen.load(name)
            profiles = {
                a.name: dataclasses.replace(trained[name.split("-")[0]][a.name], initial=a.initial)
                for a in scenario.agents
            }
            row = result.setdefault(name, {})
            # The dissertation's stop at entry, then sdql's stop inside the goal box.
            for key, objective, stop in (
                ("makespan", "makespan", "entry"),
                ("sum", "sum", "entry"),
                ("makespan_stop_inside", "makespan", "inside"),
            ):
                allocation = allocate(scenario, profiles, objective=objective, stop=stop)
                row.setdefault(key, []).append(allocation.to_dict())
                if seed == 0 and objective == "makespan":
                    row[f"_figures_{stop}"] = allocation  # drawn by the report, not serialised
    return {"chapter_5": result}


def render(report: Report, results: dict[str, Any]) -> None:
    ch5 = results.get("chapter_5", {})
    if not ch5:
        return
    their = report.ref["chapter_5_multiagent"]
    report.doc.h(2, "Tables 5.3–5.20: multiagent missions")
    rows: list[list[Any]] = []
    rested: list[list[Any]] = []
    for name, row in ch5.items():
        kind, sim = name.split("-")
        reference = their[kind][sim]["assignment"]
        ms, sm = row["makespan"], row["sum"]
        rows.append(
            [
                name,
                reference,
                ms[0]["assignment"],
                sm[0]["assignment"],
                spread([r["makespan_predicted"] for r in ms]),
                spread([r["mission_time_simulated"] for r in ms]),
                their[kind][sim].get("mission_time_s", "—"),
                _legs_cell(legs_by_controller(results, scope=name)),
            ]
        )
        match = sum(r["assignment"] == reference for r in ms) + sum(
            r["assignment"] == reference for r in sm
        )
        report.checks.add(
            f"{name}: assignment as the dissertation's (makespan and sum runs)",
            "the assignment equals the dissertation's, per seed and objective",
            match,
            len(ms) + len(sm),
            diagnosis(name, row, reference),
        )
        late_by = Counter(
            r["controllers"][agent]
            for r in ms
            for agent, t in r["arrivals"].items()
            if t is None or t > LIMIT_S
        )
        late = [sum(t is None or t > LIMIT_S for t in r["arrivals"].values()) for r in ms]
        report.checks.add(
            f"{name}: every goal reached within {LIMIT_S:g} s",
            f"every agent's arrival ≤ {LIMIT_S:g} s, per seed (makespan runs; their legs: "
            f"{_legs(legs_by_controller(results, scope=name))})",
            sum(n == 0 for n in late),
            len(ms),
            f"late or missing arrivals over all seeds: {sum(late)}; "
            + ", ".join(f"{n} flown on {_CONTROLLER_NAMES.get(c, c)}" for c, n in late_by.items()),
        )
        for stop in ("entry", "inside"):
            allocation = row.get(f"_figures_{stop}")
            suffix = "" if stop == "entry" else "-stop-inside"
            caption = f"{name}: paths (makespan, seed 0, stop at {stop})"
            if allocation is None:  # rendered from results.json: an earlier render's figure
                report.existing(f"{name}-paths{suffix}.png", caption)
            else:
                paths = allocation.plot()["paths"]  # the others are freed with the dict
                report.figure(paths, f"{name}-paths{suffix}.png", caption)
        early = row.get("makespan_stop_inside", [])
        rested.append(
            [
                name,
                _rest_count(ms),
                _rest_count(early),
                spread([r["mission_time_simulated"] for r in early]),
            ]
        )
    report.doc.table(
        [
            "scenario",
            "dissertation",
            "sdql makespan (seed 0)",
            "sdql sum (seed 0)",
            "predicted makespan (s)",
            "simulated mission (s)",
            "dissertation mission (s)",
            "legs: learned policy / planned / pursuit",
        ],
        rows,
    )
    report.doc.p(controller_paragraph(results))
    report.doc.p(
        "Where the agents come to rest. The dissertation commands V_c = 0 on entering the goal "
        f"box, and an agent then coasts on up to {coast_clause(list(ch5))}, so it may end outside "
        "the box; sdql's supervisor can instead command the stop once the agent's learned "
        "dynamics predict it will come to rest inside (sdql allocate --stop inside, the "
        "default). The missions above stop at entry; the early-stop missions are flown from "
        "the same profiles and assignment rule."
    )
    report.doc.table(
        [
            "scenario",
            "at rest inside, stop at entry (seeds × agents)",
            "at rest inside, stop inside",
            "mission time, stop inside (s)",
        ],
        rested,
    )


def _legs_cell(counts: dict[str, int]) -> str:
    """The table's legs column: "policy / planned / pursuit", and any other label with its
    name."""
    cell = f"{counts['policy']} / {counts.get('planned', 0)} / {counts['pursuit']}"
    return cell + "".join(
        f" / {n} {label}" for label, n in counts.items() if label not in CONTROLLERS and n
    )


def coast_clause(names: list[str]) -> str:
    """How far the scenarios' agents coast after V_c = 0 at top speed: V_max·τ_V, from
    their true plants (the speed decays as e^{−t/τ_V})."""
    from sdql.multiagent import scenario as scen

    plants = {(a.plant.max_speed, a.plant.tau_speed) for n in names for a in scen.load(n).agents}
    if not plants:
        return "V_max·τ_V"
    coasts = sorted(v * tau for v, tau in plants)
    speeds = sorted(v for v, _ in plants)
    taus = sorted(tau for _, tau in plants)

    def span(values: list[float], unit: str) -> str:
        lo, hi = values[0], values[-1]
        return f"{lo:g} {unit}" if lo == hi else f"{lo:g}–{hi:g} {unit}"

    return (
        f"V_max·τ_V ({span(coasts, 'm')} here: top speeds of {span(speeds, 'm/s')}, "
        f"τ_V = {span(taus, 's')})"
    )


def _rest_count(allocations: list[dict[str, Any]]) -> str:
    """Agents at rest inside their goal box, over every seed's mission."""
    flags = [ok for a in allocations for ok in a.get("came_to_rest_inside", {}).values()]
    return f"{sum(flags)}/{len(flags)}" if flags else "—"


SECTIONS = [
    Section("Tables 5.3–5.20: multiagent missions", SCENARIOS, nothing_to_plan, collect, render)
]
