"""Where a region supervisor's predicted times come from: each one a simulation.

A source answers ``pairs(agents, starts, goals)``: the predicted time in s of pair i,
agent ``agents[i]`` from ``starts[i]`` (x m, y m, ψ deg, at rest) to goal ``goals[i]``;
and ``lower_bound(agents, starts, goals)``, a matrix (agents × goals) of times no
prediction can be below: the straight line to the goal box at the agent's top speed
(its speed never exceeds it). A region supervisor asks only for its own agents and the
goals it holds or is shown, keeps every answer and counts each pair it asked for as
one simulation (the flat supervisor asks for every pair: :func:`predict`).

* :class:`ScenarioTimes`: the flat supervisor's own choice per pair
  (:func:`sdql.multiagent.supervisor.plan`: the agent's policy, a policy planned on its
  learned dynamics, or the pursuit law), for the dissertation's missions;
* :class:`PursuitTimes`: the pursuit law on each agent's learned dynamics, compiled
  (:mod:`sdql.multiagent.layers.pursuit_times`), for missions of 10^2 to 10^4 agents
  whose goals no agent trained for;
* :class:`MatrixTimes`: a given matrix, for missions built by hand.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sdql.systems import SpeedHeadingRobotParams


@dataclass(frozen=True)
class MatrixTimes:
    """Predicted times given as a matrix (agents × goals); starts are ignored."""

    matrix: np.ndarray

    def pairs(self, agents: Sequence[int], starts: np.ndarray, goals: Sequence[int]) -> np.ndarray:
        return self.matrix[list(agents), list(goals)].astype(float)

    def lower_bound(
        self, agents: Sequence[int], starts: np.ndarray, goals: Sequence[int]
    ) -> np.ndarray:
        return np.zeros((len(agents), len(goals)))  # a matrix knows no speeds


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

    def pairs(self, agents: Sequence[int], starts: np.ndarray, goals: Sequence[int]) -> np.ndarray:
        from sdql.multiagent.layers.pursuit_times import pursuit_times

        out = np.empty(len(agents))
        # Pairs of one plant and T go to the compiled loop together.
        kinds: dict[tuple[Any, float], list[int]] = {}
        for i, agent in enumerate(agents):
            kinds.setdefault((self.plants[agent], self.sample_times[agent]), []).append(i)
        targets = self.goals[list(goals)].reshape(-1, 2)
        for (plant, sample_time), rows in kinds.items():
            out[rows] = pursuit_times(
                plant, starts[rows], targets[rows], sample_time, self.time_limit,
                self.goal_tolerance, self.arena, self.stop,
            )  # fmt: skip
        return out

    def lower_bound(
        self, agents: Sequence[int], starts: np.ndarray, goals: Sequence[int]
    ) -> np.ndarray:
        speeds = np.array([self.plants[a].max_speed for a in agents])
        where = self.goals[list(goals)].reshape(-1, 2)
        return box_distance(starts, where, self.goal_tolerance) / speeds[:, None]


@dataclass(frozen=True)
class ScenarioTimes:
    """The flat supervisor's prediction per pair, from its profiles (see :func:`plan`).

    A start other than the profile's own (an agent re-planned after a fault) is flown
    from there: the profile is copied with that start.
    """

    scenario: Any  # sdql.multiagent.scenario.Scenario
    profiles: dict[str, Any]  # agent name -> AgentProfile
    stop: str = "inside"

    def pairs(self, agents: Sequence[int], starts: np.ndarray, goals: Sequence[int]) -> np.ndarray:
        from sdql.multiagent.supervisor import choose

        names = [a.name for a in self.scenario.agents]
        goal_names = list(self.scenario.goals)
        out = np.empty(len(agents))
        for i, (agent, goal) in enumerate(zip(agents, goals, strict=True)):
            profile = self.profiles[names[agent]]
            start = tuple(float(v) for v in starts[i])
            if start != tuple(profile.initial):
                profile = replace(profile, initial=start)
            out[i] = choose(self.scenario, profile, goal_names[goal], self.stop)[0]
        return out

    def lower_bound(
        self, agents: Sequence[int], starts: np.ndarray, goals: Sequence[int]
    ) -> np.ndarray:
        names = [a.name for a in self.scenario.agents]
        speeds = np.array([self.profiles[names[a]].max_speed for a in agents])
        where = np.array(list(self.scenario.goals.values()), dtype=float)[list(goals)]
        return (
            box_distance(starts, where.reshape(-1, 2), self.scenario.goal_tolerance)
            / speeds[:, None]
        )


def predict(
    source: Any, agents: Sequence[int], starts: np.ndarray, goals: Sequence[int]
) -> np.ndarray:
    """Every agent × every goal from a source's ``pairs``: the flat supervisor's matrix."""
    agents, goals = list(agents), list(goals)
    rows = np.repeat(np.arange(len(agents)), len(goals))
    cols = np.tile(np.arange(len(goals)), len(agents))
    values = source.pairs(
        [agents[r] for r in rows], np.asarray(starts)[rows], [goals[c] for c in cols]
    )
    return np.asarray(values, dtype=float).reshape(len(agents), len(goals))


def box_distance(starts: np.ndarray, goals: np.ndarray, tolerance: float) -> np.ndarray:
    """Distance in m from each start (rows) to each goal's box (columns, ± ``tolerance``)."""
    dx = np.maximum(np.abs(starts[:, None, 0] - goals[None, :, 0]) - tolerance, 0.0)
    dy = np.maximum(np.abs(starts[:, None, 1] - goals[None, :, 1]) - tolerance, 0.0)
    return np.hypot(dx, dy)
