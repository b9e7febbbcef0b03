"""The tasks of the Gymnasium twins (:mod:`sdql.systems.gym_twins`): reset, observation,
reward and termination as the Gymnasium environment has them.

* **reset**: the environment's ``np_random.uniform(low, high)`` is ``low + (high − low)
  u``, written from the learner's draws ``u`` (Acrobot-v1 rounds its start to float32).
* **observation**: the environment's float32 observation (Acrobot-v1: cos and sin of
  the angles, and the rates).
* **reward**: the sum of the held steps' rewards, as ``SampleTimeWrapper`` sums them:
  +1 a step for CartPole-v1, −1 for MountainCar-v0 and Acrobot-v1 (0 on Acrobot's
  terminating step).
* **status**: the hold's termination is the env's ``terminated`` (a boundary for
  CartPole-v1, the goal for the others); the step limit is the task's ``max_time``,
  ``max_episode_steps`` of the environment's step, reported by the loop as a timeout.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from sdql import compiled
from sdql.tasks.base import BOUNDARY, GOAL, RUNNING, TaskBase, all_finite

# Layout of the task array: the rewards of a step and of a terminating step, the
# status of a termination, the draws and state entries of a reset, whether a reset
# rounds to float32, then the reset's lows and highs (one per state entry).
_STEP_REWARD, _END_REWARD, _END_STATUS, _N_DRAWS, _N_STATE, _SINGLE = 0, 1, 2, 3, 4, 5
_LOWS = 6


@compiled.kernel(cache=True)
def twin_reset(uniforms, tp, state, ctrl):  # pragma: no cover - compiled
    """The environment's start, then the counters at zero."""
    n = int(tp[_N_STATE])
    for i in range(n):
        low = tp[_LOWS + i]
        high = tp[_LOWS + n + i]
        value = low + (high - low) * uniforms[i] if i < int(tp[_N_DRAWS]) else low
        state[i] = np.float32(value) if tp[_SINGLE] != 0.0 else value
    for i in range(n, state.shape[0]):
        state[i] = 0.0
    ctrl[0] = 0.0


@compiled.kernel(cache=True)
def twin_observe(state, prev_state, ctrl, sample_time, tp, obs):  # pragma: no cover
    """The environment's state as its float32 observation."""
    for i in range(obs.shape[0]):
        obs[i] = np.float32(state[i])


@compiled.kernel(cache=True)
def acrobot_observe(state, prev_state, ctrl, sample_time, tp, obs):  # pragma: no cover
    """AcrobotEnv._get_ob: cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2 as float32."""
    obs[0] = np.float32(math.cos(state[0]))
    obs[1] = np.float32(math.sin(state[0]))
    obs[2] = np.float32(math.cos(state[1]))
    obs[3] = np.float32(math.sin(state[1]))
    obs[4] = np.float32(state[2])
    obs[5] = np.float32(state[3])


@compiled.kernel(cache=True)
def twin_command(action, state, ctrl, tp, u):  # pragma: no cover - compiled
    """The plant's input is the action index itself."""
    u[0] = float(action)


@compiled.kernel  # not cached on its own: it reaches all_finite of another module
def twin_evaluate(state, tp):  # pragma: no cover - compiled
    """The held steps' summed reward, and the termination the hold ended at."""
    n = state.shape[0]
    held, ended = state[n - 2], state[n - 1]
    if not all_finite(state):
        return tp[_END_REWARD], BOUNDARY
    reward = tp[_STEP_REWARD] * (held - ended) + tp[_END_REWARD] * ended
    return reward, (int(tp[_END_STATUS]) if ended != 0.0 else RUNNING)


class TwinTask(TaskBase):
    """What the three twin tasks share (a frozen dataclass with a ``max_time`` field)."""

    n_ctrl: ClassVar[int] = 1
    #: The success rule of ``[task] success`` that this task states.
    success_rule: ClassVar[str] = "terminated"
    step_reward: ClassVar[float] = -1.0
    end_reward: ClassVar[float] = -1.0
    end_status: ClassVar[int] = GOAL
    #: The reset: U[low, high] per drawn entry, ``low`` for the rest.
    reset_low: ClassVar[tuple[float, ...]] = ()
    reset_high: ClassVar[tuple[float, ...]] = ()
    single: ClassVar[bool] = False
    max_time: float

    @property
    def kernels(self) -> tuple[Any, Any, Any, Any]:
        return twin_reset, twin_observe, twin_command, twin_evaluate

    def as_array(self) -> np.ndarray:
        head = [self.step_reward, self.end_reward, float(self.end_status)]
        head += [float(self.n_uniforms), float(len(self.reset_low)), float(self.single)]
        return np.array(head + list(self.reset_low) + list(self.reset_high), dtype=np.float64)


@dataclass(frozen=True)
class CartPoleTwinTask(TwinTask):
    """Keep the pole up for ``max_time`` (+1 a step; a fall or the cart off the track ends it)."""

    max_time: float = 10.0
    obs_names: ClassVar[tuple[str, ...]] = ("x", "x_dot", "theta", "theta_dot")
    n_actions: ClassVar[int] = 2
    success_on_timeout: ClassVar[bool] = True
    success_rule: ClassVar[str] = "truncated"
    step_reward: ClassVar[float] = 1.0
    end_reward: ClassVar[float] = 1.0
    end_status: ClassVar[int] = BOUNDARY
    reset_low: ClassVar[tuple[float, ...]] = (-0.05,) * 4
    reset_high: ClassVar[tuple[float, ...]] = (0.05,) * 4
    n_uniforms: ClassVar[int] = 4

    @property
    def action_labels(self) -> tuple[str, ...]:
        return ("push left", "push right")


@dataclass(frozen=True)
class MountainCarTwinTask(TwinTask):
    """Drive up to the flag (position ≥ 0.5) within ``max_time`` (−1 a step)."""

    max_time: float = 200.0
    obs_names: ClassVar[tuple[str, ...]] = ("position", "velocity")
    n_actions: ClassVar[int] = 3
    reset_low: ClassVar[tuple[float, ...]] = (-0.6, 0.0)
    reset_high: ClassVar[tuple[float, ...]] = (-0.4, 0.0)
    n_uniforms: ClassVar[int] = 1

    @property
    def action_labels(self) -> tuple[str, ...]:
        return ("push left", "no push", "push right")


@dataclass(frozen=True)
class AcrobotTwinTask(TwinTask):
    """Swing the free end above the bar within ``max_time`` (−1 a step, 0 at the goal)."""

    max_time: float = 100.0
    obs_names: ClassVar[tuple[str, ...]] = (
        "cos_theta1",
        "sin_theta1",
        "cos_theta2",
        "sin_theta2",
        "theta1_dot",
        "theta2_dot",
    )
    n_actions: ClassVar[int] = 3
    end_reward: ClassVar[float] = 0.0
    reset_low: ClassVar[tuple[float, ...]] = (-0.1,) * 4
    reset_high: ClassVar[tuple[float, ...]] = (0.1,) * 4
    n_uniforms: ClassVar[int] = 4
    single: ClassVar[bool] = True

    @property
    def action_labels(self) -> tuple[str, ...]:
        return ("torque -1", "torque 0", "torque +1")

    @property
    def kernels(self) -> tuple[Any, Any, Any, Any]:
        return twin_reset, acrobot_observe, twin_command, twin_evaluate


#: The twin tasks by Gymnasium id.
TWIN_TASKS: dict[str, Callable[..., TwinTask]] = {
    "CartPole-v1": CartPoleTwinTask,
    "MountainCar-v0": MountainCarTwinTask,
    "Acrobot-v1": AcrobotTwinTask,
}
