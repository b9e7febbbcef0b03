"""The hierarchical supervisor (Chapter 5): predict, assign, then fly the mission.

1. For every agent and goal, simulate the agent with its *learned* dynamics, at its
   learned sample time for that goal, steered by its policy for that goal (or the
   pursuit law where it has none, or where that policy does not reach the goal in the
   simulation; the pair's reason is kept): a matrix of predicted times to goal.
2. Assign goals to agents for the least makespan (or sum) of predicted times.
3. Fly the mission: each assigned agent with its *true* dynamics and the same
   controller; idle agents stay at rest. Report arrivals and the mission time.

A distance-only baseline (straight-line distance in place of predicted time) is
computed beside it, to show where the learned dynamics change the decision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from sdql.multiagent.assign import Assignment, assign
from sdql.multiagent.profiles import AgentProfile
from sdql.multiagent.scenario import Scenario
from sdql.multiagent.simulate import Controller, Trajectory, pursuit, simulate
from sdql.systems import SpeedHeadingRobotParams


def _stamp(run_dir: str) -> int:
    """The run's checkpoint time, part of the caches' keys: a run trained on for more
    episodes (sdql.multiagent.training) must not be flown on the policy it had before."""
    from sdql.experiments.runner import CHECKPOINT_FILE

    checkpoint = Path(run_dir) / CHECKPOINT_FILE
    return checkpoint.stat().st_mtime_ns if checkpoint.is_file() else 0


def _policy(run_dir: str) -> Any:
    return _load_policy(run_dir, _stamp(run_dir))


@lru_cache(maxsize=128)  # the reproduction flies 90 runs' policies over and over
def _load_policy(run_dir: str, _stamp: int) -> Any:
    from sdql.experiments import runner

    learner, _ = runner.load_run(Path(run_dir))
    return learner


def _policy_controller(
    profile: AgentProfile, goal_name: str, goal: tuple[float, float]
) -> Controller | None:
    if profile.policy_mode == "goal_relative" and profile.policies:
        # One policy for every goal: the first goal's, fed positions shifted so that the
        # goal at hand sits where that policy's goal was.
        run_dir = next(iter(profile.policies.values()))
        learner = _policy(run_dir)
        trained_goal = learner.task.goal
        shift = (trained_goal[0] - goal[0], trained_goal[1] - goal[1])
        sample_time = next(iter(profile.sample_times.values()))
    else:
        run_dir = profile.policies.get(goal_name, "")
        if not run_dir:
            return None
        learner = _policy(run_dir)
        shift = (0.0, 0.0)
        sample_time = profile.sample_times[goal_name]

    def control(x: float, y: float, psi: float) -> int:
        return learner.predict(np.array([x + shift[0], y + shift[1], psi]), sample_time)

    return control


@lru_cache(maxsize=256)
def _planned_policy(run_dir: str, _stamp: int, goal: tuple[float, float], plant: Any) -> Any:
    from sdql.experiments import adapt

    learner, _, _ = adapt.adapt(
        run_dir, [f"task.goal=[{goal[0]!r}, {goal[1]!r}]"], "plan", model_plant=plant,
        evaluate=False,
    )  # fmt: skip
    return learner


def planned_controller(
    profile: AgentProfile, goal: tuple[float, float]
) -> tuple[Controller, float] | None:
    """A policy for ``goal`` planned on the agent's learned dynamics (value iteration on
    the Q grid, :func:`sdql.experiments.adapt.adapt`), and its T: the grid, T and task of
    the agent's first run (by folder name), the plant its profile learned; None for an
    agent without a run (a hand-written profile)."""
    runs = sorted(set(profile.policies.values()))
    if not runs:
        return None
    learner = _planned_policy(runs[0], _stamp(runs[0]), tuple(goal), profile.learned_plant())
    sample_time = float(learner.sample_times[0])

    def control(x: float, y: float, psi: float) -> int:
        return learner.predict(np.array([x, y, psi]), sample_time)

    return control, sample_time


def policy_trial(
    profile: AgentProfile,
    goal_name: str,
    goal: tuple[float, float],
    time_limit: float,
    goal_tolerance: float,
    arena: float,
    stop: str = "inside",
    plant: SpeedHeadingRobotParams | None = None,
) -> Trajectory | None:
    """The supervisor's check of one pair: the agent's policy for ``goal_name`` flown from
    ``profile.initial`` until it arrives, on ``plant`` (the agent's learned dynamics by
    default), at the profile's learned T for that goal; None where it has no policy.

    :func:`plan` sends an agent on its policy only where this trajectory arrives within
    ``time_limit`` s; :func:`sdql.multiagent.training.train_profiles` trains a pair until
    it does from every start the pair will be flown from.
    """
    policy = _policy_controller(profile, goal_name, goal)
    if policy is None:
        return None
    return _trial(profile, goal_name, goal, policy, time_limit, goal_tolerance, arena, stop, plant)


def _trial(
    profile: AgentProfile,
    goal_name: str,
    goal: tuple[float, float],
    controller: Controller,
    time_limit: float,
    goal_tolerance: float,
    arena: float,
    stop: str,
    plant: SpeedHeadingRobotParams | None = None,
    sample_time: float | None = None,
) -> Trajectory:
    return simulate(
        plant or profile.learned_plant(),
        profile.initial,
        goal,
        profile.sample_times[goal_name] if sample_time is None else sample_time,
        controller,
        time_limit,
        goal_tolerance,
        arena,
        stop_at_arrival=True,
        stop=stop,
    )


#: The label of a pair that neither the agent's policy nor the pursuit law reaches in the
#: supervisor's simulation (predicted ``inf``); if assigned it flies its policy.
UNREACHABLE = "unreachable"
#: The label of a pair flown on a policy planned on the agent's learned dynamics.
PLANNED = "planned"


class Choice(NamedTuple):
    """How the supervisor flies one pair: its label (``"policy"``, :data:`PLANNED`,
    ``"pursuit"`` or :data:`UNREACHABLE`), the controller and its sample time in s."""

    label: str
    controller: Controller
    sample_time: float


def plan(
    scenario: Scenario, profiles: dict[str, AgentProfile], stop: str = "inside"
) -> tuple[np.ndarray, dict[tuple[str, str], Choice], dict[tuple[str, str], str]]:
    """Predicted time to goal in s, shape (agents, goals), how each pair is flown
    (:class:`Choice`) and why each pair not on its policy is not.

    Each pair is simulated with the agent's learned dynamics and its greedy policy for
    that goal (:func:`policy_trial`). Where the agent has no policy, or the simulation
    shows that the policy does not reach the goal from this start within the time limit,
    the supervisor plans one on the agent's learned dynamics (:func:`planned_controller`)
    and, where that does not reach either, falls back to the pursuit law
    (:func:`~sdql.multiagent.simulate.pursuit`), predicting with whichever flies: a
    supervisor that can simulate its agents does not send one on a policy it has just
    seen fail. A pair that none reaches is ``inf`` and labelled :data:`UNREACHABLE`
    (flown on its policy, or on pursuit where it has none, if the assignment cannot
    avoid it). ``stop`` is the stop rule the agents will fly with (see
    :mod:`sdql.multiagent.simulate`).
    """
    out = np.full((len(scenario.agents), len(scenario.goals)), math.inf)
    chosen: dict[tuple[str, str], Choice] = {}
    reasons: dict[tuple[str, str], str] = {}
    for i, agent in enumerate(scenario.agents):
        for j, goal_name in enumerate(scenario.goals):
            pair = (agent.name, goal_name)
            out[i, j], chosen[pair], why = choose(scenario, profiles[agent.name], goal_name, stop)
            if why is not None:
                reasons[pair] = why
    return out, chosen, reasons


def choose(
    scenario: Scenario, profile: AgentProfile, goal_name: str, stop: str = "inside"
) -> tuple[float, Choice, str | None]:
    """One pair of :func:`plan`: the predicted time, how it is flown and, where not on
    its policy, why. A layered supervisor (:mod:`sdql.multiagent.layers`) asks for the
    pairs of its own region only."""
    goal = scenario.goals[goal_name]
    limits = (scenario.time_limit, scenario.goal_tolerance, scenario.arena, stop)
    own_t = profile.sample_times[goal_name]
    policy = _policy_controller(profile, goal_name, goal)
    if policy is not None:
        tried = _trial(profile, goal_name, goal, policy, *limits)
        if tried.arrival is not None:
            return tried.time_to_goal, Choice("policy", policy, own_t), None
        why = "its policy, on its learned dynamics, " + tried.outcome(scenario.time_limit)
    else:
        why = "it has no learned policy for this goal"
    planned = planned_controller(profile, goal)
    if planned is not None:
        controller, planned_t = planned
        tried = _trial(profile, goal_name, goal, controller, *limits, sample_time=planned_t)
        if tried.arrival is not None:
            return tried.time_to_goal, Choice(PLANNED, controller, planned_t), why
        why += "; a policy planned on its learned dynamics " + tried.outcome(scenario.time_limit)
    fallback = pursuit(goal)
    chased = _trial(profile, goal_name, goal, fallback, *limits)
    if chased.arrival is not None:
        return chased.time_to_goal, Choice("pursuit", fallback, own_t), why
    why = f"{why}; the pursuit law {chased.outcome(scenario.time_limit)}"
    return chased.time_to_goal, Choice(UNREACHABLE, policy or fallback, own_t), why


def predict_times(
    scenario: Scenario, profiles: dict[str, AgentProfile], stop: str = "inside"
) -> np.ndarray:
    """Predicted time to goal in s, shape (agents, goals); see :func:`plan`."""
    return plan(scenario, profiles, stop)[0]


def distances(scenario: Scenario) -> np.ndarray:
    """Straight-line distance from each agent's start to each goal, in m."""
    return np.array(
        [[math.dist(a.initial[:2], g) for g in scenario.goals.values()] for a in scenario.agents]
    )


@dataclass
class Allocation:
    """The supervisor's decision and the mission that followed it."""

    scenario: Scenario
    objective: str
    predicted: np.ndarray
    assignment: Assignment
    distance_assignment: Assignment
    trajectories: dict[str, Trajectory]
    controllers: dict[str, str]
    controller_table: dict[str, str]
    stop: str = "inside"
    #: Per pair not on its policy (``"A1-G2"``): why, as the supervisor's simulation found.
    reasons: dict[str, str] = field(default_factory=dict)
    #: Per pair (``"A1-G2"``): how its policy was trained (``AgentProfile.training``),
    #: where the profile says.
    training: dict[str, dict[str, Any]] = field(default_factory=dict)

    def goal_to_agent(self, assignment: Assignment | None = None) -> dict[str, str]:
        a = self.assignment if assignment is None else assignment
        names = [agent.name for agent in self.scenario.agents]
        return {g: names[i] for g, i in zip(self.scenario.goals, a.goal_to_agent, strict=True)}

    @property
    def arrivals(self) -> dict[str, float | None]:
        return {
            name: t.arrival
            for name, t in self.trajectories.items()
            if name in self.goal_to_agent().values()
        }

    @property
    def rest_inside(self) -> dict[str, bool]:
        """Per assigned agent: whether it came to rest inside its goal box."""
        assigned = self.goal_to_agent().values()
        return {name: t.rest_inside for name, t in self.trajectories.items() if name in assigned}

    @property
    def mission_time(self) -> float:
        arrivals = [math.inf if a is None else a for a in self.arrivals.values()]
        return max(arrivals, default=0.0)

    def to_dict(self) -> dict[str, Any]:
        names = [a.name for a in self.scenario.agents]
        return {
            "scenario": self.scenario.name,
            "objective": self.objective,
            "assignment": self.goal_to_agent(),
            "idle": [names[i] for i in self.assignment.idle],
            "predicted_times": {
                names[i]: {
                    g: _finite(self.predicted[i, j]) for j, g in enumerate(self.scenario.goals)
                }
                for i in range(len(names))
            },
            "makespan_predicted": _finite(self.assignment.makespan),
            "total_predicted": _finite(self.assignment.total),
            "mission_time_simulated": _finite(self.mission_time),
            "arrivals": self.arrivals,
            "stop": self.stop,
            "came_to_rest_inside": self.rest_inside,
            "controllers": self.controllers,
            "controllers_by_pair": self.controller_table,
            "fallbacks": {
                pair: {"controller": self.controller_table[pair], "reason": reason}
                for pair, reason in self.reasons.items()
            },
            "training": self.training,
            "distance_baseline": {
                "assignment": self.goal_to_agent(self.distance_assignment),
                "makespan_m": _finite(self.distance_assignment.makespan),
            },
        }

    def plot(self) -> dict[str, Any]:
        """Figures of the dissertation's kinds: paths, states, commands, speeds."""
        from sdql.plots.missions import mission_figures

        return mission_figures(self)


def _finite(value: float) -> float | None:
    return None if not math.isfinite(value) else float(value)


def allocate(
    scenario: Scenario,
    profiles: dict[str, AgentProfile],
    objective: str = "makespan",
    stop: str = "inside",
) -> Allocation:
    """Predict, assign and simulate one scenario.

    ``stop`` is how the agents stop at their goals: ``"inside"`` (the default) commands
    V_c = 0 once an agent's learned dynamics predict it comes to rest inside its goal box;
    ``"entry"`` stops it on entering the box, as the dissertation does (it may coast out).
    """
    predicted, chosen, reasons = plan(scenario, profiles, stop)
    decision = assign(predicted, objective=objective)
    baseline = assign(distances(scenario), objective=objective)
    trajectories: dict[str, Trajectory] = {}
    controllers: dict[str, str] = {}
    goal_names = list(scenario.goals)
    assigned = {agent: goal_names[g] for g, agent in enumerate(decision.goal_to_agent)}
    for i, agent in enumerate(scenario.agents):
        goal_name = assigned.get(i)
        if goal_name is None:
            trajectories[agent.name] = simulate(
                agent.plant, agent.initial, None, 0.1, None, scenario.time_limit
            )
            continue
        goal = scenario.goals[goal_name]
        choice = chosen[agent.name, goal_name]
        controllers[agent.name] = choice.label
        trajectories[agent.name] = simulate(
            agent.plant,
            agent.initial,
            goal,
            choice.sample_time,
            choice.controller,
            scenario.time_limit,
            scenario.goal_tolerance,
            scenario.arena,
            stop=stop,
            # The supervisor decides when to stop from what it knows: the learned dynamics.
            model=profiles[agent.name].learned_plant(),
        )
    controller_table = {f"{a}-{g}": choice.label for (a, g), choice in chosen.items()}
    training = {f"{a}-{g}": profiles[a].training[g] for a, g in chosen if g in profiles[a].training}
    return Allocation(
        scenario,
        objective,
        predicted,
        decision,
        baseline,
        trajectories,
        controllers,
        controller_table,
        stop,
        {f"{a}-{g}": why for (a, g), why in reasons.items()},
        training,
    )
