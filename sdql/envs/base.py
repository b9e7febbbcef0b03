"""One Gymnasium environment class for every built-in plant and task.

The environment steps the same compiled plant, integrator and task functions as the
training loops, so a policy learned by the compiled loop behaves identically here. Its
reset and step are templates specialised (and cached) per plant and task like the
training loop (see :mod:`sdql.compiled`), so a step is one compiled call.
"""

from __future__ import annotations

import dataclasses
import numbers
from typing import Any

import gymnasium as gym
import numpy as np

from sdql import _validate, compiled
from sdql.integrate import DEFAULT_STEP, advance_inplace, check_step, work_array
from sdql.systems.base import Plant
from sdql.tasks.base import (
    OUTCOME_NAMES,
    RUNNING,
    TIMEOUT,
    Task,
    all_finite,
    is_success,
    problem_bindings,
    task_command,
    task_evaluate,
    task_observe,
    task_reset,
    timed_out,
)
from sdql.tasks.kinds import adapted


# A task's reset may allocate (the robots' start strips), once per episode.
@compiled.template(allocates=True)
def env_reset(uniforms, tp, state, prev_state, ctrl, sample_time, obs):
    """A new initial state from ``uniforms`` and its observation."""  # pragma: no cover
    task_reset(uniforms, tp, state, ctrl)
    for i in range(state.shape[0]):
        prev_state[i] = state[i]
    task_observe(state, prev_state, ctrl, sample_time, tp, obs)


@compiled.template(allocates=False)
def env_step(action, state, prev_state, ctrl, u, params, tp, sample_time, h, work, obs):
    """One sample: command, hold, score and (unless diverged) observe.

    Returns ``(r_c, status, RK4 steps, diverged)``.
    """  # pragma: no cover - compiled
    task_command(action, state, ctrl, tp, u)
    for i in range(state.shape[0]):
        prev_state[i] = state[i]
    rk4_steps = advance_inplace(state, u, params, sample_time, h, work)
    reward, status = task_evaluate(state, tp)
    diverged = not all_finite(state)
    if not diverged:
        task_observe(state, prev_state, ctrl, sample_time, tp, obs)
    return reward, status, rk4_steps, diverged


def _kernels(plant: Plant, task: Task) -> dict[str, Any]:
    label, bindings = problem_bindings(plant, task)
    return compiled.specialise([env_reset, env_step], bindings, label)


class SampledDataEnv(gym.Env[np.ndarray, np.integer]):
    """A plant under a task, sampled every ``sample_time`` seconds.

    Each step holds the input chosen by the action for one sample time T, integrating
    with RK4 steps of at most ``h``. The reward is the task's constant reward r_c;
    sample-time shaping belongs to the learner, not the environment.

    A step whose integration diverges (a NaN or infinite state, e.g. a huge force or a
    long T) terminates as a boundary violation with the boundary reward and
    ``info["diverged"] = True``; its observation is the previous one, so every
    observation returned is finite, and ``state`` keeps the diverged values.

    Parameters
    ----------
    plant : Plant
        The plant's parameter dataclass.
    task : Task
        The task's dataclass.
    sample_time : float
        Sample time T in s (> 0). Also settable per episode with
        ``reset(options={"sample_time": T})``.
    h : float
        Largest RK4 step in s (> 0).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - Gymnasium's convention

    def __init__(self, plant: Plant, task: Task, sample_time: float, h: float = DEFAULT_STEP):
        super().__init__()
        self.plant = plant
        self.task: Task = adapted(task, plant)  # as a config builds it (see sdql.tasks.kinds)
        self.sample_time = _validate.positive("sample_time", sample_time)
        self.h = _validate.positive("h", h)
        check_step(plant, [self.sample_time], self.h)
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(task.n_obs,), dtype=np.float64
        )
        self.action_space = gym.spaces.Discrete(task.n_actions)
        n_states = len(plant.state_names)
        self.state = np.zeros(n_states, dtype=np.float64)
        self.time = 0.0
        self._prev_state = np.zeros(n_states, dtype=np.float64)
        self._ctrl = np.zeros(task.n_ctrl, dtype=np.float64)
        self._u = np.zeros(len(plant.input_names), dtype=np.float64)
        self._obs = np.zeros(task.n_obs, dtype=np.float64)
        self._work = work_array(n_states)
        self._configure(self.task)

    def _configure(self, task: Task) -> None:
        self.task = task
        self._tp = task.as_array()
        self._params = self.plant.as_array()
        fns = _kernels(self.plant, task)
        self._reset_fn, self._step_fn = fns["env_reset"], fns["env_step"]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options`` may set ``sample_time`` (s) and ``goal`` ([x, y] m)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"sample_time", "goal"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: sample_time, goal")
        # Everything is checked before anything changes, so a bad option leaves the env as it was.
        sample_time = self.sample_time
        if "sample_time" in options:
            sample_time = _validate.positive("sample_time", options["sample_time"])
            check_step(self.plant, [sample_time], self.h)
        task = self.task
        if "goal" in options:
            if not hasattr(self.task, "goal"):
                raise ValueError(f"goal is not an option of {type(self.task).__name__}")
            task = dataclasses.replace(self.task, goal=tuple(options["goal"]))  # type: ignore[type-var]
        self.sample_time = sample_time
        if task is not self.task:
            self._configure(task)
        uniforms = self.np_random.random(self.task.n_uniforms)
        self._reset_fn(
            uniforms,
            self._tp,
            self.state,
            self._prev_state,
            self._ctrl,
            self.sample_time,
            self._obs,
        )
        self.time = 0.0
        return self._obs.copy(), {"time": 0.0, "sample_time": self.sample_time}

    def step(
        self, action: np.integer | int
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if isinstance(action, bool | np.bool_) or not isinstance(
            action, numbers.Integral | np.integer
        ):
            raise ValueError(
                f"action must be an integer in [0, {self.task.n_actions - 1}], got {action!r}"
            )
        a = int(action)
        if not 0 <= a < self.task.n_actions:
            raise ValueError(
                f"action must be an integer in [0, {self.task.n_actions - 1}], got {a}"
            )
        reward, status, rk4_steps, diverged = self._step_fn(
            a,
            self.state,
            self._prev_state,
            self._ctrl,
            self._u,
            self._params,
            self._tp,
            self.sample_time,
            self.h,
            self._work,
            self._obs,
        )
        self.time += self.sample_time
        # A diverged step leaves the last observation standing: one of a NaN state is
        # outside the Box, and a learner that masks the bootstrap of a terminal step by
        # multiplying it with (1 − terminated) would still get 0·NaN = NaN. The state
        # keeps the NaN to inspect.
        terminated = status != RUNNING
        truncated = not terminated and timed_out(self.time, self.task.max_time)
        if truncated:
            status = TIMEOUT
        info = {
            "time": self.time,
            "outcome": OUTCOME_NAMES[int(status)],
            "success": is_success(self.task, int(status)),
            "rk4_steps": int(rk4_steps),
            "command": self._u.copy(),
            "diverged": diverged,
        }
        return self._obs.copy(), float(reward), terminated, truncated, info
