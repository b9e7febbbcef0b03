"""Where a region supervisor's predicted times come from: each one a simulation.

A source answers ``predict(agents, starts, goals)``: the predicted time in s of each
agent, from its start (x m, y m, ψ deg, at rest), to each goal, as a matrix. A region
supervisor asks only for its own agents and the goals it holds or is offered, keeps
every answer and counts each pair it asked for as one simulation (the flat supervisor
asks for every pair).

* :class:`ScenarioTimes`: the flat supervisor's own choice per pair
  (:func:`sdql.multiagent.supervisor.plan`: the agent's policy, a policy planned on its
  learned dynamics, or the pursuit law), for the dissertation's missions;
* :class:`PursuitTimes`: the pursuit law on each agent's learned dynamics, compiled
  (:mod:`sdql.multiagent.layers.pursuit_times`), for missions of 10^2 to 10^4 agents
  whose goals no agent trained for;
* :class:`MatrixTimes`: a given matrix, for missions built by hand.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sdql.systems import SpeedHeadingRobotParams


@dataclass(frozen=True)
class MatrixTimes:
    """Predicted times given as a matrix (agents × goals); starts are ignored."""

    matrix: np.ndarray

    def predict(
        self, agents: Sequence[int], starts: np.ndarray, goals: Sequence[int]
    ) -> np.ndarray:
        return self.matrix[np.ix_(list(agents), list(goals))].astype(float)


@dataclass(frozen=True)
class PursuitTimes:
    """The pursuit law on each agent's learned plant, at its T, to each goal."""

    plants: tuple[SpeedHeadingRobotParams, ...]  # per agent: its learned dynamics
    sample_times: tuple[float, ...]  # per agent, s
    goals: np.ndarray  # (n_goals, 2) m
    time_limit: float = 30.0
    goal_tolerance: float = 1.0
    arena: float = 10.0
    stop: str = "inside"

    def predict(
        self, agents: Sequence[int], starts: np.ndarray, goals: Sequence[int]
    ) -> np.ndarray:
        from sdql.multiagent.layers.pursuit_times import pursuit_times

        out = np.empty((len(agents), len(goals)))
        if not len(agents) or not len(goals):
            return out
        # Agents of one plant and T go to the compiled loop together.
        kinds: dict[tuple[Any, float], list[int]] = {}
        for row, agent in enumerate(agents):
            kinds.setdefault((self.plants[agent], self.sample_times[agent]), []).append(row)
        targets = self.goals[list(goals)]
        for (plant, sample_time), rows in kinds.items():
            pair_starts = np.repeat(starts[rows], len(goals), axis=0)
            pair_goals = np.tile(targets, (len(rows), 1))
            values = pursuit_times(
                plant, pair_starts, pair_goals, sample_time, self.time_limit,
                self.goal_tolerance, self.arena, self.stop,
            )  # fmt: skip
            out[rows] = values.reshape(len(rows), len(goals))
        return out


@dataclass(frozen=True)
class ScenarioTimes:
    """The flat supervisor's prediction per pair, from its profiles (see :func:`plan`).

    A start other than the profile's own (an agent re-planned after a fault) is flown
    from there: the profile is copied with that start.
    """

    scenario: Any  # sdql.multiagent.scenario.Scenario
    profiles: dict[str, Any]  # agent name -> AgentProfile
    stop: str = "inside"

    def predict(
        self, agents: Sequence[int], starts: np.ndarray, goals: Sequence[int]
    ) -> np.ndarray:
        from sdql.multiagent.supervisor import choose

        names = [a.name for a in self.scenario.agents]
        goal_names = list(self.scenario.goals)
        out = np.empty((len(agents), len(goals)))
        for r, agent in enumerate(agents):
            profile = self.profiles[names[agent]]
            start = tuple(float(v) for v in starts[r])
            if start != tuple(profile.initial):
                profile = replace(profile, initial=start)
            for c, goal in enumerate(goals):
                name = goal_names[goal]
                out[r, c] = choose(self.scenario, profile, name, self.stop)[0]
        return out


def finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
