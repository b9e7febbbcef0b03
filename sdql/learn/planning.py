"""Planning on a model of the plant: value iteration on the Q grid (Recommendation 5).

A learner's Q table lives on a grid of observations, and its greedy policy acts on the
nearest grid point: from anywhere in a cell it repeats that cell's action, sample after
sample, until the state reaches another cell, a goal or a boundary. So a model of the
plant gives the table's own transitions, one per (cell, action), with no real episode:

* **A transition** starts at the cell's grid point, repeats the action every sample
  time T on the model (the compiled step of :class:`~sdql.envs.base.SampledDataEnv`,
  RK4 as in training) until the nearest grid point changes, the task ends the episode
  or ``max_samples`` pass, and records the discounted shaped reward of those samples,
  γ^n and the cell reached (none at a goal or boundary: no bootstrap, as in training).
* **Value iteration** then solves Q(c, a) = R(c, a) + γ^n(c, a) max_a' Q(c', a') by
  repeated sweeps until no value moves by more than ``tolerance``: the semi-Markov
  Bellman equation of the table's policy class on the model. Its greedy policy is what
  the model alone can give; on the true plant it is the ceiling the learned model is
  measured against.

A cell's transition starts at its grid point, so it stands for every state of the cell
(the discretisation error, the same on the learned and the true model); the episode's
time limit is left out (a timeout bootstraps in training too). The start state of a
grid point comes from the task: the heading robots' tasks observe (x, y, ψ), their
state is (x, y, ψ[, ψ̇]) with ψ̇ = 0 at a grid point, and the command starts at ψ.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sdql.envs.base import SampledDataEnv
from sdql.learn.qtable import QGrid, nearest_point
from sdql.tasks.base import RUNNING
from sdql.tasks.navigation import HeadingGoalTask
from sdql.tasks.shaping import shaped_reward

#: Most samples one transition may repeat its action before it counts as staying put.
MAX_SAMPLES = 1000


@dataclass(frozen=True)
class Transitions:
    """The table's transitions on a model, each ``(n_cells, n_actions)``.

    ``reward`` is the discounted shaped reward until the hold leaves its cell,
    ``discount`` γ^n after its n samples, ``next_cell`` the flat index of the cell
    reached (−1 at a goal or boundary: no bootstrap) and ``samples`` n.
    """

    reward: np.ndarray
    discount: np.ndarray
    next_cell: np.ndarray
    samples: np.ndarray


def start_state(task: Any, point: np.ndarray, state: np.ndarray, ctrl: np.ndarray) -> None:
    """Set the plant state and the task's command memory of a grid point."""
    if not isinstance(task, HeadingGoalTask):
        raise ValueError(
            f"planning needs a task whose grid point gives a state; {type(task).__name__} "
            "is not one yet (the heading robots' tasks are)"
        )
    state[:] = 0.0
    state[0], state[1] = point[0], point[1]
    state[task.psi_index] = point[2]
    if task.speed_index >= 0:  # a robot with a speed state flies at its command
        state[task.speed_index] = task.speed_command
    ctrl[:] = 0.0
    ctrl[0] = point[2]


def cell_transitions(
    plant: Any,
    task: Any,
    grid: QGrid,
    sample_time: float,
    gamma: float,
    factor: float,
    form: int,
    h: float,
    max_samples: int = MAX_SAMPLES,
) -> Transitions:
    """Every (cell, action)'s transition on the model ``plant`` under ``task`` (see the
    module docstring); ``factor`` and ``form`` shape the reward as training does."""
    env = SampledDataEnv(plant, task, sample_time, h)
    low, spacing, _, bins, strides = grid.arrays()
    n_cells, n_actions = grid.n_cells, task.n_actions
    reward = np.zeros((n_cells, n_actions))
    discount = np.ones((n_cells, n_actions))
    next_cell = np.full((n_cells, n_actions), -1, dtype=np.int64)
    samples = np.zeros((n_cells, n_actions), dtype=np.int64)
    step = env._step_fn
    for c, point in enumerate(grid.points()):
        for a in range(n_actions):
            start_state(task, point, env.state, env._ctrl)
            total, disc, reached = 0.0, 1.0, c
            n = 0
            while n < max_samples:
                r, status, _, diverged = step(
                    a, env.state, env._prev_state, env._ctrl, env._u, env._params,
                    env._tp, sample_time, h, env._work, env._obs,
                )  # fmt: skip
                total += disc * shaped_reward(r, factor, form)
                disc *= gamma
                n += 1
                if status != RUNNING or diverged:
                    reached = -1
                    break
                reached = nearest_point(env._obs, low, spacing, bins, strides)
                if reached != c:
                    break
            reward[c, a], discount[c, a], next_cell[c, a], samples[c, a] = total, disc, reached, n
    return Transitions(reward, discount, next_cell, samples)


def value_iteration(
    transitions: Transitions, tolerance: float = 1e-9, max_sweeps: int = 100_000
) -> tuple[np.ndarray, int]:
    """Q of the semi-Markov Bellman equation on ``transitions``, from Q = 0, and the
    sweeps it took; raises ``RuntimeError`` if it has not converged in ``max_sweeps``."""
    t = transitions
    terminal = t.next_cell < 0
    rows = np.where(terminal, 0, t.next_cell)
    bootstrap = np.where(terminal, 0.0, t.discount)
    q = np.zeros_like(t.reward)
    for sweep in range(1, max_sweeps + 1):
        updated = t.reward + bootstrap * q.max(axis=1)[rows]
        moved = float(np.max(np.abs(updated - q))) if q.size else 0.0
        q = updated
        if moved <= tolerance:
            return q, sweep
    raise RuntimeError(f"value iteration did not converge in {max_sweeps} sweeps")
