"""A leaf region's supervisor: its own agents, the goals it is given, their times.

It is the only supervisor that simulates: it predicts its own agents' times to the goals
it holds or is offered (:mod:`sdql.multiagent.layers.times`), keeps each, and assigns
its goals to its agents with Chapter 5's exact assignment
(:func:`sdql.multiagent.assign.assign`, least makespan). Everything it does is an answer
to one message (:meth:`RegionSupervisor.handle`), so it runs the same in this process
or as a Ray actor (:mod:`sdql.multiagent.layers.backends`):

* ``plan`` ``{agents: {id: [x, y, ψ deg, departure s]}}``: the agents it holds from now on;
* ``assign`` ``{goals: [id, ...]}``: hold these goals and assign them; replies its score
  (:func:`score_of`), its assignment and its legs' times;
* ``times`` ``{goals: [id, ...], below: s}``: its agents' times to those goals, each pair
  simulated once, those that cannot arrive before ``below`` left out (``inf``);
* ``status`` ``{}``: alive, and how many simulations so far.

A goal set sent again, or times asked again, give the same answer: a request
repeated after a lost reply changes nothing (:mod:`sdql.multiagent.layers.messages`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from sdql.multiagent.assign import assign

#: A score: (goals left unreached, the largest finite time in s). Fewer unreached goals
#: come first, as in :func:`sdql.multiagent.assign.assign`.
Score = tuple[int, float]


def score_of(times: np.ndarray, goal_to_agent: Sequence[int], n_goals: int) -> Score:
    """The score of an assignment of ``times`` (agents × goals) that serves the first
    goals; goals beyond the agents are unreached."""
    assigned = [times[a, g] for g, a in enumerate(goal_to_agent)]
    unreached = sum(1 for t in assigned if not math.isfinite(t)) + n_goals - len(assigned)
    finite = [t for t in assigned if math.isfinite(t)]
    return unreached, float(max(finite, default=0.0))


class RegionSupervisor:
    """The supervisor of one leaf region (see the module docstring)."""

    def __init__(self, name: str, source: Any) -> None:
        self.name = name
        self.source = source  # a times source: predict(agents, starts, goals)
        self.agents: dict[int, tuple[float, float, float, float]] = {}
        self.goals: list[int] = []
        self._columns: dict[int, np.ndarray] = {}  # goal -> time of each agent, id order
        self.simulations = 0
        self._assignment: dict[str, Any] | None = None

    # ------------------------------------------------------------------ messages
    def handle(self, kind: str, content: dict[str, Any]) -> dict[str, Any]:
        if kind == "plan":
            return self._plan(content["agents"])
        if kind == "assign":
            return self._assign([int(g) for g in content["goals"]])
        if kind == "times":
            goals = [int(g) for g in content["goals"]]
            below = float(content.get("below", math.inf))
            return {"agents": sorted(self.agents), "times": self.times(goals, below).tolist()}
        if kind == "status":
            return {"alive": True, "simulations": self.simulations}
        raise ValueError(f"region {self.name}: unknown message kind {kind!r}")

    def _plan(self, agents: dict[Any, Sequence[float]]) -> dict[str, Any]:
        new = {int(a): tuple(float(v) for v in s) for a, s in agents.items()}
        if new != self.agents:
            self._columns = {}  # other agents, or the same from elsewhere: simulate again
        self.agents = new  # type: ignore[assignment]
        self._assignment = None
        return {"agents": len(new)}

    def _assign(self, goals: list[int]) -> dict[str, Any]:
        if self._assignment is None or goals != self.goals:
            self.goals = goals
            self._assignment = self._solve(goals)
        return self._assignment

    # ------------------------------------------------------------------ solving
    def times(self, goals: Sequence[int], below: float = math.inf) -> np.ndarray:
        """This region's agents (in id order) × ``goals``, each pair simulated once, plus
        each agent's departure. A pair that cannot arrive before ``below`` s (its time
        at top speed along the straight line to the goal box is no shorter) is not
        simulated and reads ``inf``: no assignment under ``below`` could use it."""
        agents = sorted(self.agents)
        goals = [int(g) for g in goals]
        for g in goals:
            if g not in self._columns:
                self._columns[g] = np.full(len(agents), np.nan)
        if not agents or not goals:
            return np.empty((len(agents), len(goals)))
        known = np.column_stack([self._columns[g] for g in goals])
        starts = np.array([self.agents[a][:3] for a in agents], dtype=float)
        depart = np.array([self.agents[a][3] for a in agents], dtype=float)
        unknown = np.isnan(known)
        if unknown.any():
            bound = depart[:, None] + self.source.lower_bound(agents, starts, goals)
            todo = unknown & (bound < below)
            rows, cols = np.nonzero(todo)
            if rows.size:
                values = self.source.pairs(
                    [agents[r] for r in rows], starts[rows], [goals[c] for c in cols]
                )
                for r, c, v in zip(rows, cols, values, strict=True):
                    self._columns[goals[c]][r] = depart[r] + v
                    known[r, c] = depart[r] + v
                self.simulations += int(rows.size)
        return np.where(np.isnan(known), np.inf, known)

    def _solve(self, goals: list[int]) -> dict[str, Any]:
        """Assign ``goals`` to the agents; more goals than agents leaves the farthest
        unreached (each goal is kept by one agent at most)."""
        agents = sorted(self.agents)
        times = self.times(goals)
        served = list(range(len(goals)))
        if len(goals) > len(agents):
            # The goals nearest to some agent first; the rest wait for another region.
            order = (
                np.argsort(times.min(axis=0), kind="stable") if agents else np.arange(len(goals))
            )
            served = sorted(int(g) for g in order[: len(agents)])
        sub = times[:, served]
        decision = assign(sub, "makespan")
        score = score_of(sub, decision.goal_to_agent, len(goals))
        return {
            "score": score,
            "assignment": {
                int(goals[served[k]]): int(agents[a]) for k, a in enumerate(decision.goal_to_agent)
            },
            "times": {
                int(goals[served[k]]): float(sub[a, k])
                for k, a in enumerate(decision.goal_to_agent)
            },
            "simulations": self.simulations,
        }
