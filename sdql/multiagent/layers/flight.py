"""A layered mission flown, with a region supervisor lost on the way if asked.

The layers decide (:class:`~sdql.multiagent.layers.layered.LayeredSupervisor`) on the
flat supervisor's own predictions per pair (:class:`~sdql.multiagent.layers.times.
ScenarioTimes`), and each assigned agent flies its true plant with the controller and T
the supervisor chose for the pair, as in :func:`sdql.multiagent.supervisor.allocate`.

A fault (``kill = "R2"``, at ``kill_at`` × the predicted makespan): the leaf supervisor
is gone (a killed Ray actor, or a local one marked dead). Its agents no longer hear it,
so each that has not reached its goal commands a stop and comes to rest (5 τ_V of its
true plant). The next heartbeat finds the supervisor gone; its parent gives its agents
and goals to the live regions touching it; the layers then assign the goals it held and
that are not reached yet to the agents that are free (its own, at rest where they
stopped, and every idle agent), while every other agent flies on. A goal reached before
the fault is done and not given again; so every goal is reached once, or the result
says which is not.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sdql import _validate
from sdql.integrate import DEFAULT_STEP, hold_for, work_array
from sdql.multiagent.layers.layered import LayeredSupervisor, Places
from sdql.multiagent.layers.regions import Region
from sdql.multiagent.layers.times import ScenarioTimes
from sdql.multiagent.scenario import Scenario
from sdql.multiagent.simulate import Trajectory, simulate
from sdql.multiagent.supervisor import choose

#: Time constants of the speed an agent that lost its supervisor takes to come to rest
#: (its speed is then below 1% of where it was: e^-5).
REST_TAUS = 5.0


@dataclass
class Leg:
    """One agent's flight to one goal: from ``depart`` s on, its trajectory."""

    agent: str
    goal: str
    depart: float
    trajectory: Trajectory
    controller: str
    region: str  # the leaf whose supervisor sent it
    cut_at: float | None = None  # the fault stopped it here (s, mission time)

    @property
    def arrival(self) -> float | None:
        if self.trajectory.arrival is None:
            return None
        arrival = self.depart + self.trajectory.arrival
        return None if self.cut_at is not None and arrival > self.cut_at else arrival


@dataclass
class LayeredMission:
    """What the layers decided and how the mission went."""

    scenario: Scenario
    root: Region
    backend: str
    legs: list[Leg]
    predicted: dict[str, float]  # goal -> predicted arrival, s (the last decision's)
    simulations: int
    messages: dict[str, Any]
    log: list[dict[str, Any]]
    exchanges: list[dict[str, Any]]
    takeovers: list[dict[str, Any]]
    fault: dict[str, Any] | None = None
    home: dict[str, str] = field(default_factory=dict)  # goal -> leaf whose region holds it

    @property
    def reached(self) -> dict[str, list[tuple[str, float]]]:
        """Per goal: who reached it and when (one entry each, if all went well)."""
        out: dict[str, list[tuple[str, float]]] = {g: [] for g in self.scenario.goals}
        for leg in self.legs:
            if leg.arrival is not None:
                out[leg.goal].append((leg.agent, leg.arrival))
        return out

    @property
    def mission_time(self) -> float:
        firsts = [min(t for _, t in v) if v else math.inf for v in self.reached.values()]
        return max(firsts, default=0.0)

    @property
    def makespan_predicted(self) -> float:
        return max(self.predicted.values(), default=0.0)

    def busiest_region(self) -> str:
        """The leaf whose agents fly the most legs (the first such, by name)."""
        sent = [leg.region for leg in self.legs]
        return max(sorted(set(sent)), key=sent.count)

    def handovers(self) -> list[dict[str, str]]:
        """Legs whose goal lies in another region than the one that sent the agent."""
        return [
            {"goal": leg.goal, "agent": leg.agent, "from": self.home[leg.goal], "to": leg.region}
            for leg in self.legs
            if self.home.get(leg.goal) not in (None, leg.region)
        ]

    def to_dict(self) -> dict[str, Any]:
        reached = self.reached
        flown = {leg.goal: leg.agent for leg in self.legs if leg.cut_at is None}
        return {
            "scenario": self.scenario.name,
            "backend": self.backend,
            "regions": [
                {"name": r.name, "bounds": list(r.bounds), "leaf": r.is_leaf}
                for r in self.root.walk()
            ],
            "assignment": {g: flown[g] for g in self.scenario.goals if g in flown},
            "legs": [
                {
                    "agent": leg.agent,
                    "goal": leg.goal,
                    "depart": leg.depart,
                    "arrival": leg.arrival,
                    "controller": leg.controller,
                    "region": leg.region,
                    "cut_at": leg.cut_at,
                }
                for leg in self.legs
            ],
            "reached": {g: [{"agent": a, "time": t} for a, t in v] for g, v in reached.items()},
            "every_goal_reached_once": all(len(v) == 1 for v in reached.values()),
            "makespan_predicted": _finite(self.makespan_predicted),
            "mission_time_simulated": _finite(self.mission_time),
            "simulations": self.simulations,
            "messages": self.messages,
            "exchanges": self.exchanges,
            "handovers": self.handovers(),
            "takeovers": self.takeovers,
            "fault": self.fault,
        }

    def plot(self) -> Any:
        from sdql.plots.layers import layered_mission_figure

        return layered_mission_figure(self)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _come_to_rest(scenario: Scenario, agent: int, leg: Leg, at: float) -> tuple[list[float], float]:
    """Where the agent of ``leg``, told nothing from ``at`` s on, comes to rest and when:
    from its last sample before ``at``, V_c = 0 with its heading command held."""
    plant = scenario.agents[agent].plant
    traj = leg.trajectory
    k = int(np.searchsorted(leg.depart + traj.times, at, side="right")) - 1
    k = max(k, 0)
    state = traj.states[k].copy()
    u = np.array([0.0, traj.commands[k][1]])
    seconds = REST_TAUS * plant.tau_speed
    hold_for(plant)(state, u, plant.as_array(), seconds, DEFAULT_STEP, work_array(state.shape[0]))
    return [float(state[0]), float(state[1]), math.degrees(float(state[3]))], at + seconds


def fly(
    scenario: Scenario,
    profiles: dict[str, Any],
    root: Region,
    backend: str = "local",
    stop: str = "inside",
    kill: str | None = None,
    kill_at: float = 0.5,
    loss: float = 0.0,
    late: float = 0.0,
    seed: int = 0,
) -> LayeredMission:
    """Decide with the layers over ``root``, fly the mission, and lose the leaf ``kill``
    at ``kill_at`` × the predicted makespan if given (see the module docstring)."""
    leaves = [r.name for r in root.leaves()]
    if kill is not None and kill not in leaves:
        raise ValueError(f"kill must be a leaf region, one of {', '.join(leaves)}; got {kill!r}")
    _validate.in_range("kill_at", kill_at, 0.0, 1.0)
    goal_names = list(scenario.goals)
    places = Places(
        np.array([a.initial for a in scenario.agents], dtype=float),
        np.array([scenario.goals[g] for g in goal_names], dtype=float).reshape(-1, 2),
    )
    supervisor = LayeredSupervisor(
        root, places, ScenarioTimes(scenario, profiles, stop), backend, loss, late, seed
    )
    try:
        answer = supervisor.decide()
        sender = supervisor.leaf_of_agent()
        legs = [
            _leg(scenario, profiles, stop, int(a), goal_names[int(g)], places.starts[int(a)], 0.0, sender[int(a)])
            for g, a in sorted(answer["assignment"].items(), key=lambda kv: int(kv[0]))
        ]  # fmt: skip
        predicted = {goal_names[int(g)]: float(t) for g, t in answer["times"].items()}
        fault = None
        simulations = int(answer["simulations"])
        if kill is not None:
            legs, predicted, fault, simulations = _lose(
                scenario, profiles, stop, supervisor, legs, predicted, kill, kill_at, sender,
                simulations,
            )  # fmt: skip
        messages = supervisor.postbox.summary()
        log = [m.to_dict() for m in supervisor.postbox.log]
        home = {g: root.leaf_for(*scenario.goals[g]).name for g in goal_names}
        return LayeredMission(
            scenario, root, backend, legs, predicted, simulations, messages, log,
            supervisor.exchanges, supervisor.takeovers, fault, home,
        )  # fmt: skip
    finally:
        supervisor.close()


def _leg(
    scenario: Scenario,
    profiles: dict[str, Any],
    stop: str,
    agent: int,
    goal: str,
    start: Any,
    depart: float,
    region: str,
) -> Leg:
    import dataclasses

    spec = scenario.agents[agent]
    profile = profiles[spec.name]
    initial = (float(start[0]), float(start[1]), float(start[2]))
    if initial != tuple(profile.initial):
        profile = dataclasses.replace(profile, initial=initial)
    _, choice, _ = choose(scenario, profile, goal, stop)
    trajectory = simulate(
        spec.plant, initial, scenario.goals[goal], choice.sample_time, choice.controller,
        scenario.time_limit, scenario.goal_tolerance, scenario.arena, stop=stop,
        model=profile.learned_plant(),
    )  # fmt: skip
    return Leg(spec.name, goal, depart, trajectory, choice.label, region)


def _lose(
    scenario: Scenario,
    profiles: dict[str, Any],
    stop: str,
    supervisor: LayeredSupervisor,
    legs: list[Leg],
    predicted: dict[str, float],
    kill: str,
    kill_at: float,
    sender: dict[int, str],
    simulations: int,
) -> tuple[list[Leg], dict[str, float], dict[str, Any], int]:
    """The fault, the takeover and the flights that follow it."""
    names = [a.name for a in scenario.agents]
    goal_names = list(scenario.goals)
    at = kill_at * max(predicted.values(), default=0.0)
    supervisor.kill(kill)
    found = supervisor.heartbeat()
    free: dict[int, list[float]] = {}
    orphans: list[int] = []
    busy = {names.index(leg.agent) for leg in legs}
    for leg in legs:
        agent = names.index(leg.agent)
        if sender[agent] != kill or (leg.arrival is not None and leg.arrival <= at):
            continue
        leg.cut_at = at
        rest, depart = _come_to_rest(scenario, agent, leg, at)
        free[agent] = [*rest, depart]
        orphans.append(goal_names.index(leg.goal))
    for agent, start in enumerate(supervisor.places.starts):
        if agent not in busy:
            free[agent] = [*map(float, start), at]  # idle: at rest where it began
    fault = {
        "region": kill, "at": at, "found_gone": found,
        "goals_to_reassign": [goal_names[g] for g in orphans],
        "agents_freed": [names[a] for a in sorted(free)],
    }  # fmt: skip
    if not orphans:
        return legs, predicted, fault, simulations
    answer = supervisor.decide(free, orphans)
    now_sender = supervisor.leaf_of_agent()
    for g, a in sorted(answer["assignment"].items(), key=lambda kv: int(kv[0])):
        a = int(a)
        x, y, psi, depart = free[a]
        legs.append(
            _leg(
                scenario, profiles, stop, a, goal_names[int(g)], (x, y, psi), depart, now_sender[a]
            )
        )
        predicted[goal_names[int(g)]] = float(answer["times"][g])
    # Every leaf counts from its start: the lost one's count is its last report.
    return legs, predicted, fault, int(answer["simulations"])


def fly_and_write(
    scenario: Scenario, profiles: dict[str, Any], out: Path, **options: Any
) -> dict[str, Any]:
    """``sdql allocate`` of a layered scenario: the layers' mission (:func:`fly` with
    ``options``) and the flat supervisor's beside it, into ``out`` (``layered.json``,
    every message in ``messages.jsonl``, the figure ``layered.png``)."""
    from sdql import _io
    from sdql.multiagent.supervisor import allocate

    mission = fly(scenario, profiles, scenario.extra["layers"], **options)
    flat = allocate(scenario, profiles, "makespan", options.get("stop", "inside"))
    layered = mission.to_dict()
    result = {
        "layered": layered,
        "flat": {
            "assignment": flat.goal_to_agent(),
            "makespan_predicted": _finite(flat.assignment.makespan),
            "mission_time_simulated": _finite(flat.mission_time),
            "simulations": int(np.size(flat.predicted)),
        },
    }
    out.mkdir(parents=True, exist_ok=True)
    _io.atomic_write_json(out / "layered.json", result)
    lines = "".join(json.dumps(m) + "\n" for m in mission.log)
    _io.atomic_write_bytes(out / "messages.jsonl", lines.encode("utf-8"))
    buffer = io.BytesIO()
    mission.plot().savefig(buffer, format="png", dpi=100)
    _io.atomic_write_bytes(out / "layered.png", buffer.getvalue())
    return result


def describe(result: dict[str, Any], out: Path) -> str:
    """The layered decision beside the flat one, in a few lines."""
    lay, flat = result["layered"], result["flat"]
    messages = lay["messages"]
    lines = [
        f"{lay['scenario']} on {len([r for r in lay['regions'] if r['leaf']])} regions "
        f"({lay['backend']}): {lay['assignment']}; predicted makespan "
        f"{lay['makespan_predicted']} s, simulated mission {lay['mission_time_simulated']} s; "
        f"{lay['simulations']} simulations, {messages['messages']} messages, "
        f"{len(lay['handovers'])} hand-overs",
        f"flat supervisor: {flat['assignment']}; predicted makespan "
        f"{flat['makespan_predicted']} s; {flat['simulations']} simulations",
    ]
    if lay["fault"]:
        fault = lay["fault"]
        once = (
            "every goal reached once"
            if lay["every_goal_reached_once"]
            else ("NOT every goal reached once: " + json.dumps(lay["reached"]))
        )
        lines.append(
            f"fault: {fault['region']} lost at {fault['at']:.2f} s; goals given again: "
            f"{', '.join(fault['goals_to_reassign']) or 'none'}; {once}"
        )
    lines.append(f"output folder: {out}")
    return "\n".join(lines)
