"""A PettingZoo world of speed-and-heading robots, each sampling at its own rate (Chapter 5).

Every agent is one robot of :class:`~sdql.systems.SpeedHeadingRobotParams` driving to
the goal its supervisor assigned, with its own sample time T (§5.2–5.3: the agents of a
mission sample at 0.04, 0.06, 0.08 s, …). The world runs on a common clock of ``tick``
seconds, and **each** :meth:`MultiRobotWorld.step` **advances the world by one tick**.

Timeline of agent *i* with ``n_i = T_i / tick`` ticks per sample:

- Its *sample instants* are the ticks ``k`` with ``k % n_i == 0`` (t = 0, T_i, 2T_i, …).
  In the step that starts at a sample instant the agent's action is taken (its info
  ``"acting"`` is True); in the other steps its action is ignored and may be omitted,
  and its command is held (zero-order hold).
- The task is evaluated at the end of each of its sample intervals, that is in the step
  that ends at a sample instant, exactly as the single-agent
  :class:`~sdql.envs.SampledDataEnv` evaluates at the end of each step: goal box first
  (``goal ± goal_tolerance`` in x and y), then the arena ``±arena``. Arrival times are
  therefore multiples of T_i, and a mission agent and a single-agent episode with the
  same plant, start, T and policy arrive at the same instant.
- Each tick is one RK4 step of ``tick`` of the plant's compiled derivative through
  :func:`sdql.integrate.hold_for`; holding a command for T_i is therefore the
  single-agent hold ``advance(plant, state, u, T_i, h=tick)``.

Commands (the speed-and-heading task of §4.3.3 and Chapter 5): an action is a commanded
heading change of −45°, 0°, +45° from the measured heading (Eq. 3.55), and the agent is
commanded to its top speed, V_c = V_max. At the first sample instant after it has
reached its goal box it is commanded to stop: V_c = 0 with its heading command held, and
its further actions are ignored; its dynamics keep running, so its speed decays to 0 at
τ_V. An *idle* agent (``goal=None``, no assignment) is commanded to stay where it
starts, (V_c, ψ_c) = (0, ψ_0); it ignores its actions and stays at rest.

Rewards: +100 at the evaluation that first finds the agent in its goal box, −10 at the
one that finds it outside the arena, 0 otherwise (the constant rewards r_c of §3.4.2).

Episode end:

- An agent found outside the arena *terminates* (a failure) and leaves ``agents``; the
  others go on. This holds after an arrival too (its ``"arrived"`` stays True).
- An agent that arrived keeps running (not terminated) until every agent with a goal is
  done, arrived or failed: the mission is then complete and all remaining agents,
  arrived and idle, terminate in that step. A world without goals runs to the limit.
- All remaining agents are *truncated* when the time reaches ``time_limit`` (30 s, the
  Chapter 5 mission limit), unless they terminate in that step.

Observation of an agent: ``Box(-inf, inf, (5,), float64)``: ``(x − g_x [m], y − g_y
[m], ψ wrapped to [−π, π) [rad], V [m/s], time to its next sample instant [s])``, with
g its goal (its start for an idle agent). The last entry is 0 exactly when the agent's
next step is a sample instant. ``infos[agent]`` holds ``"time"`` (s), ``"arrived"``,
``"arrival_time"`` (s or None), ``"acting"`` and ``"command"`` (the held (V_c [m/s],
ψ_c [rad])). :meth:`MultiRobotWorld.state` is the concatenated plant states.

The world is deterministic: ``reset(seed=...)`` seeds the agents' action spaces (so
``action_space(agent).sample()`` is reproducible); reset options are accepted and
ignored (PettingZoo's API test passes some).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

try:
    from pettingzoo import ParallelEnv
except ModuleNotFoundError as missing:  # an extra: the missions themselves do not need it
    raise ModuleNotFoundError(
        'sdql.multiagent.world is a PettingZoo environment: python -m pip install "sdql[pettingzoo]"'
    ) from missing

from sdql import _validate
from sdql.integrate import DEFAULT_STEP, hold_for, work_array
from sdql.systems.speed_heading_robot import SpeedHeadingRobotParams
from sdql.tasks.base import BOUNDARY, GOAL, timed_out
from sdql.tasks.navigation import (
    HeadingGoalTask,
    goal_evaluate,
    heading_command,
    heading_task_for,
    wrap_angle,
)

#: Slack when checking that a sample time is a whole number of ticks (relative to a tick).
_MULTIPLE_SLACK = 1e-9

#: Names of the observation entries.
OBS_NAMES = ("dx", "dy", "psi", "speed", "time_to_sample")


@dataclass(frozen=True)
class AgentSpec:
    """One robot of a mission.

    Parameters
    ----------
    name : str
        The agent's id (non-empty, unique in a world).
    plant : SpeedHeadingRobotParams
        Its true plant.
    sample_time : float
        Its sample time T in s (> 0; the world requires a whole number of ticks).
    goal : tuple of float or None
        Its assigned goal (x, y) in m, or None for an idle agent.
    initial_state : tuple of float
        Its start (x [m], y [m], ψ [deg]), at rest (V = 0, ψ̇ = 0).
    """

    name: str
    plant: SpeedHeadingRobotParams
    sample_time: float
    goal: tuple[float, float] | None
    initial_state: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        label = f"agent {self.name!r}"
        if not isinstance(self.plant, SpeedHeadingRobotParams):
            raise ValueError(
                f"plant of {label} must be a SpeedHeadingRobotParams, "
                f"got {type(self.plant).__name__}"
            )
        object.__setattr__(
            self, "sample_time", _validate.positive(f"sample_time of {label}", self.sample_time)
        )
        if self.goal is not None:
            object.__setattr__(self, "goal", _validate.point(f"goal of {label}", self.goal))
        start = self.initial_state
        if isinstance(start, str) or not hasattr(start, "__len__") or len(start) != 3:
            raise ValueError(f"initial_state of {label} must be [x m, y m, psi deg], got {start!r}")
        x, y, psi = (_validate.finite(f"initial_state of {label}", v) for v in start)
        object.__setattr__(self, "initial_state", (x, y, psi))


class MultiRobotWorld(ParallelEnv[str, np.ndarray, np.integer]):
    """Several speed-and-heading robots, each acting at its own sample time.

    See the module docstring for the timeline, commands, rewards and episode end.
    ``step`` advances the world by one ``tick``.

    Parameters
    ----------
    agents : sequence of AgentSpec
        The robots (at least one), in ``possible_agents`` order.
    tick : float
        The world's clock step in s (> 0); also the RK4 step. Every sample time must
        be a whole multiple of it (to a relative 1e-9).
    time_limit : float
        Mission time limit in s (> 0).
    arena : float
        Half-width of the square arena in m (> 0); goals and starts must lie inside.
    goal_tolerance : float
        Half-width of the goal boxes in m (> 0, < ``arena``).
    render_mode : None
        No rendering is offered.
    """

    metadata: dict[str, Any] = {"name": "sdql_multirobot_v0", "render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        agents: Sequence[AgentSpec],
        tick: float = DEFAULT_STEP,
        time_limit: float = 30.0,
        arena: float = 10.0,
        goal_tolerance: float = 1.0,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (no rendering), got {render_mode!r}")
        self.render_mode = None
        self.tick = _validate.positive("tick", tick)
        self.time_limit = _validate.positive("time_limit", time_limit)
        self.arena = _validate.positive("arena", arena)
        self.goal_tolerance = _validate.positive("goal_tolerance", goal_tolerance)
        if self.goal_tolerance >= self.arena:
            raise ValueError(
                f"goal_tolerance must be < arena {self.arena:g} m, got {goal_tolerance!r}"
            )
        if isinstance(agents, str | AgentSpec) or not isinstance(agents, Sequence):
            raise ValueError(f"agents must be a sequence of AgentSpec, got {agents!r}")
        if not agents:
            raise ValueError("agents must list at least one AgentSpec, got none")
        names: list[str] = []
        for i, spec in enumerate(agents):
            if not isinstance(spec, AgentSpec):
                raise ValueError(f"agents[{i}] must be an AgentSpec, got {type(spec).__name__}")
            if spec.name in names:
                raise ValueError(f"name of agents[{i}] must be unique, got {spec.name!r} twice")
            names.append(spec.name)
        self.specs: dict[str, AgentSpec] = {spec.name: spec for spec in agents}
        self.possible_agents: list[str] = names
        self.agents: list[str] = []

        self._ticks_per_sample: dict[str, int] = {}
        self._tp: dict[str, np.ndarray] = {}
        self._params: dict[str, np.ndarray] = {}
        self._reference: dict[str, tuple[float, float]] = {}
        for spec in agents:
            label = f"agent {spec.name!r}"
            ratio = spec.sample_time / self.tick
            n = round(ratio)
            if n < 1 or abs(ratio - n) > _MULTIPLE_SLACK * max(1.0, ratio):
                raise ValueError(
                    f"sample_time of {label} must be a whole multiple of tick {self.tick:g} s, "
                    f"got {spec.sample_time!r}"
                )
            self._ticks_per_sample[spec.name] = n
            x0, y0, _ = spec.initial_state
            if abs(x0) > self.arena or abs(y0) > self.arena:
                raise ValueError(
                    f"initial_state of {label} must lie inside the arena ±{self.arena:g} m, "
                    f"got {list(spec.initial_state)}"
                )
            if spec.goal is not None and any(abs(g) > self.arena for g in spec.goal):
                raise ValueError(
                    f"goal of {label} must lie inside the arena ±{self.arena:g} m, "
                    f"got {list(spec.goal)}"
                )
            reference = spec.goal if spec.goal is not None else (x0, y0)
            task = heading_task_for(
                HeadingGoalTask(
                    goal=reference,
                    goal_tolerance=self.goal_tolerance,
                    arena=self.arena,
                    initial_x=(-self.arena, self.arena),  # unused: starts are the specs'
                    initial_y=(-self.arena, self.arena),
                    max_time=self.time_limit,
                ),
                spec.plant,
            )
            self._tp[spec.name] = task.as_array()
            self._params[spec.name] = spec.plant.as_array()
            self._reference[spec.name] = reference

        self.observation_spaces: dict[str, gym.spaces.Space[Any]] = {
            name: gym.spaces.Box(-np.inf, np.inf, shape=(len(OBS_NAMES),), dtype=np.float64)
            for name in names
        }
        self.action_spaces: dict[str, gym.spaces.Space[Any]] = {
            name: gym.spaces.Discrete(3) for name in names
        }

        self._states = {
            name: np.zeros(len(spec.plant.state_names), dtype=np.float64)
            for name, spec in self.specs.items()
        }
        self._work = {name: work_array(len(s)) for name, s in self._states.items()}
        self._u = {name: np.zeros(2, dtype=np.float64) for name in names}
        self._ctrl = {name: np.zeros(1, dtype=np.float64) for name in names}
        self._arrival: dict[str, float | None] = dict.fromkeys(names)
        self._failed: dict[str, bool] = dict.fromkeys(names, False)
        self._ticks = 0

    # ----------------------------------------------------------------- spaces

    def observation_space(self, agent: str) -> gym.spaces.Space[Any]:
        """The agent's observation space; the same object on every call."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gym.spaces.Space[Any]:
        """The agent's action space, ``Discrete(3)``; the same object on every call."""
        return self.action_spaces[agent]

    # ------------------------------------------------------------- properties

    @property
    def time(self) -> float:
        """Elapsed mission time in s (ticks × tick, so it never drifts)."""
        return self._ticks * self.tick

    def sample_ticks(self, agent: str) -> int:
        """Number of ticks in one sample time of ``agent``."""
        return self._ticks_per_sample[agent]

    def agent_state(self, agent: str) -> np.ndarray:
        """A copy of the agent's plant state, in ``plant.state_names`` order."""
        return self._states[agent].copy()

    def state(self) -> np.ndarray:
        """The plant states of all ``possible_agents``, concatenated in that order."""
        return np.concatenate([self._states[name] for name in self.possible_agents])

    # ----------------------------------------------------------------- episode

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Put every agent at its start, at rest; ``seed`` seeds the action spaces."""
        if seed is not None:
            for i, name in enumerate(self.possible_agents):
                self.action_spaces[name].seed(int(seed) + i)
        for name, spec in self.specs.items():
            x0, y0, psi0_deg = spec.initial_state
            psi0 = math.radians(psi0_deg)
            state = self._states[name]
            state[:] = 0.0
            state[0], state[1], state[3] = x0, y0, psi0
            self._ctrl[name][0] = psi0
            self._u[name][:] = (0.0, psi0)
            self._arrival[name] = None
            self._failed[name] = False
        self._ticks = 0
        self.agents = list(self.possible_agents)
        observations = {name: self._observe(name) for name in self.agents}
        infos = {name: self._info(name, acting=False) for name in self.agents}
        return observations, infos

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Advance the world by one tick.

        ``actions`` maps live agents to action indices; an agent's action is used only
        at its sample instants (and only while it drives to its goal), so it may be
        omitted otherwise.
        """
        if not self.agents:
            raise RuntimeError("no live agents: call reset() to start an episode")
        unknown = sorted(set(actions) - set(self.agents))
        if unknown:
            raise ValueError(f"actions given for agents that are not live: {unknown}")
        k = self._ticks
        live = list(self.agents)
        # Every action is checked before anything moves, so a bad one leaves the world as it was.
        chosen = {name: self._check_action(name, action) for name, action in actions.items()}
        acting = {name: k % self._ticks_per_sample[name] == 0 for name in live}
        for name in live:
            if acting[name] and self._steering(name) and name not in chosen:
                raise ValueError(f"action missing for agent {name!r} at its sample instant")
        for name in live:
            u = self._u[name]
            if acting[name]:
                if self._steering(name):
                    heading_command(
                        chosen[name], self._states[name], self._ctrl[name], self._tp[name], u
                    )
                else:
                    u[0] = 0.0  # arrived or idle: commanded to stop, heading command held
            hold_for(self.specs[name].plant)(
                self._states[name],
                u,
                self._params[name],
                self.tick,
                self.tick,
                self._work[name],
            )
        self._ticks = k + 1
        now = self.time

        rewards = dict.fromkeys(live, 0.0)
        terminations = dict.fromkeys(live, False)
        for name in live:
            if self._ticks % self._ticks_per_sample[name] != 0 or self.specs[name].goal is None:
                continue
            reward, status = goal_evaluate(self._states[name], self._tp[name])
            if status == GOAL and self._arrival[name] is None:
                self._arrival[name] = now
                rewards[name] = float(reward)
            elif status == BOUNDARY:
                self._failed[name] = True
                rewards[name] = float(reward)
                terminations[name] = True
        assigned = [name for name, spec in self.specs.items() if spec.goal is not None]
        if assigned and all(self._arrival[n] is not None or self._failed[n] for n in assigned):
            terminations = dict.fromkeys(live, True)  # the mission is complete
        limit = timed_out(now, self.time_limit)
        truncations = {name: limit and not terminations[name] for name in live}

        observations = {name: self._observe(name) for name in live}
        infos = {name: self._info(name, acting=acting[name]) for name in live}
        self.agents = [n for n in live if not (terminations[n] or truncations[n])]
        return observations, rewards, terminations, truncations, infos

    def render(self) -> None:
        """No rendering (``render_mode`` is always None)."""
        return None

    def close(self) -> None:
        """Nothing to release."""

    # ----------------------------------------------------------------- helpers

    def _steering(self, name: str) -> bool:
        """Whether the agent's actions steer it: it has a goal and has not reached it."""
        return self.specs[name].goal is not None and self._arrival[name] is None

    def _check_action(self, name: str, action: Any) -> int:
        if isinstance(action, bool | np.bool_) or not isinstance(
            action, numbers.Integral | np.integer
        ):
            raise ValueError(
                f"action of agent {name!r} must be an integer in [0, 2], got {action!r}"
            )
        a = int(action)
        if not 0 <= a <= 2:
            raise ValueError(f"action of agent {name!r} must be an integer in [0, 2], got {a}")
        return a

    def _observe(self, name: str) -> np.ndarray:
        state = self._states[name]
        gx, gy = self._reference[name]
        n = self._ticks_per_sample[name]
        return np.array(
            [
                state[0] - gx,
                state[1] - gy,
                wrap_angle(state[3]),
                state[2],
                ((-self._ticks) % n) * self.tick,
            ],
            dtype=np.float64,
        )

    def _info(self, name: str, *, acting: bool) -> dict[str, Any]:
        return {
            "time": self.time,
            "arrived": self._arrival[name] is not None,
            "arrival_time": self._arrival[name],
            "acting": acting,
            "command": self._u[name].copy(),
        }
