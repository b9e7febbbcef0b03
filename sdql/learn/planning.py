"""Planning on a model of the plant (Recommendation 5): value iteration on the Q grid
where a grid point is a state, Q-learning on episodes of the model where it is not.

A learner's Q table lives on a grid of observations, and its greedy policy acts on the
nearest grid point: from anywhere in a cell it repeats that cell's action, sample after
sample, until the state reaches another cell, a goal or a boundary. So a model of the
plant gives the table's own transitions, one per (cell, action), with no real episode:

* **A transition** starts at a state of the cell, repeats the action every sample
  time T on the model (the compiled step of :class:`~sdql.envs.base.SampledDataEnv`,
  RK4 as in training, in one compiled loop over every start) until the nearest grid
  point changes, the task ends the episode or ``max_samples`` pass, and records the
  discounted shaped reward of those samples,
  γ^n and the cell reached (none at a goal or boundary: no bootstrap, as in training).
  Each (cell, action) runs from ``samples_per_cell`` states: the grid point, and
  points drawn uniformly over the cell, the same offsets in every cell (from ``seed``).
* **Value iteration** then solves Q(c, a) = mean over those starts of R + γ^n max_a'
  Q(c', a') by repeated sweeps until no value moves by more than ``tolerance``: the
  semi-Markov Bellman equation of the table's policy class on the model, a cell's
  starts standing for the states the policy meets in it. Its greedy policy is what the
  model alone can give; on the true plant it is the ceiling the learned model is
  measured against.

Why several starts per cell: a trajectory enters a cell at its edge, not at its grid
point, and one start at the point hides what lies half a cell away (an obstacle's
edge, the wall); from the grid points alone, a plan around a disc between the starts
and the goal of the rotating robot lost several times more starts than from eight
(measured in issue 38's closing note). The episode's time limit is left out (a
timeout bootstraps in training too). The start state of a grid point comes from
the task: the heading robots' tasks observe (x, y, ψ), their state is (x, y, ψ[, ψ̇])
with ψ̇ = 0 (and the speed at its command), and the command starts at ψ.

**Where a grid point is not a state** (the aircraft's pitch task observes θ − target and
q; the airspeed u and the vertical speed w are hidden, and along a pitch manoeuvre w is far
from any value a grid point could assume), the cell's transitions depend on what the cell
does not show. There the plan is Dyna's with every update from the model
(:func:`model_episodes`): the learner's own Q-learning, run on episodes of the model
instead of the plant, whose hidden states are the ones the policy itself drives the model
through, its updates (as Dyna's) to the table the agent has, here the source run's. No
real episode is spent; the model episodes are the plan's price in compute.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sdql import compiled
from sdql.envs.base import SampledDataEnv, env_step
from sdql.learn.qtable import QGrid, nearest_point
from sdql.tasks.base import RUNNING, problem_bindings
from sdql.tasks.navigation import HeadingGoalTask
from sdql.tasks.shaping import shaped_reward

#: Most samples one transition may repeat its action before it counts as staying put.
MAX_SAMPLES = 1000
#: States per cell each (cell, action) starts from (the grid point and random points).
SAMPLES_PER_CELL = 8


@dataclass(frozen=True)
class Transitions:
    """The table's transitions on a model, each ``(n_cells, n_actions, starts)``.

    ``reward`` is the discounted shaped reward until the hold leaves its cell,
    ``discount`` γ^n after its n samples, ``next_cell`` the flat index of the cell
    reached (−1 at a goal or boundary: no bootstrap) and ``samples`` n, per start.
    """

    reward: np.ndarray
    discount: np.ndarray
    next_cell: np.ndarray
    samples: np.ndarray


def has_state_per_point(task: Any) -> bool:
    """Whether a grid point of ``task``'s observation gives a plant state (then the plan
    is value iteration, else episodes of the model)."""
    return isinstance(task, HeadingGoalTask)


def start_states(
    task: Any, points: np.ndarray, n_states: int, n_ctrl: int
) -> tuple[np.ndarray, np.ndarray]:
    """The plant states and the task's command memory of grid points ``points``
    (one per row)."""
    if not isinstance(task, HeadingGoalTask):
        raise ValueError(
            f"planning needs a task whose grid point gives a state; {type(task).__name__} "
            "is not one yet (the heading robots' tasks are)"
        )
    states = np.zeros((points.shape[0], n_states))
    states[:, 0], states[:, 1] = points[:, 0], points[:, 1]
    states[:, task.psi_index] = points[:, 2]
    if task.speed_index >= 0:  # a robot with a speed state flies at its command
        states[:, task.speed_index] = task.speed_command
    ctrl = np.zeros((points.shape[0], n_ctrl))
    ctrl[:, 0] = points[:, 2]
    return states, ctrl


@compiled.template(allocates=False)
def hold_transitions(
    starts, ctrl_starts, cells, n_actions, state, prev_state, ctrl, u, params, tp,
    sample_time, h, work, obs, gamma, factor, form, low, spacing, bins, strides,
    max_samples, reward, discount, next_cell, samples,
):  # fmt: skip  # pragma: no cover - compiled
    """Row i of the outputs: every action held from start ``i`` (in cell ``cells[i]``)
    until its nearest grid point changes, the episode ends or ``max_samples`` pass."""
    for i in range(starts.shape[0]):
        c = cells[i]
        for a in range(n_actions):
            for k in range(state.shape[0]):
                state[k] = starts[i, k]
            for k in range(ctrl.shape[0]):
                ctrl[k] = ctrl_starts[i, k]
            total = 0.0
            disc = 1.0
            reached = c
            n = 0
            while n < max_samples:
                r, status, _, diverged = env_step(
                    a, state, prev_state, ctrl, u, params, tp, sample_time, h, work, obs
                )
                total += disc * shaped_reward(r, factor, form)
                disc *= gamma
                n += 1
                if status != RUNNING or diverged:
                    reached = -1
                    break
                reached = nearest_point(obs, low, spacing, bins, strides)
                if reached != c:
                    break
            reward[i, a] = total
            discount[i, a] = disc
            next_cell[i, a] = reached
            samples[i, a] = n


def _kernel(plant: Any, task: Any) -> Any:
    label, bindings = problem_bindings(plant, task)
    return compiled.specialise([hold_transitions], bindings, label)["hold_transitions"]


def cell_transitions(
    plant: Any,
    task: Any,
    grid: QGrid,
    sample_time: float,
    gamma: float,
    factor: float,
    form: int,
    h: float,
    samples_per_cell: int = SAMPLES_PER_CELL,
    seed: int = 0,
    max_samples: int = MAX_SAMPLES,
) -> Transitions:
    """Every (cell, action)'s transitions on the model ``plant`` under ``task`` (see the
    module docstring); ``factor`` and ``form`` shape the reward as training does."""
    if samples_per_cell < 1:
        raise ValueError(f"samples_per_cell must be >= 1, got {samples_per_cell}")
    env = SampledDataEnv(plant, task, sample_time, h)  # its task adapted to the plant
    task = env.task
    low, spacing, _, bins, strides = grid.arrays()
    n_cells, n_actions, k = grid.n_cells, task.n_actions, samples_per_cell
    offsets = (np.random.default_rng(seed).random((k, grid.ndim)) - 0.5) * spacing
    offsets[0] = 0.0  # the grid point itself
    points = (grid.points()[:, None, :] + offsets[None, :, :]).reshape(n_cells * k, grid.ndim)
    starts, ctrl_starts = start_states(task, points, env.state.shape[0], env._ctrl.shape[0])
    shape = (n_cells * k, n_actions)
    reward, discount = np.zeros(shape), np.ones(shape)
    next_cell = np.full(shape, -1, dtype=np.int64)
    samples = np.zeros(shape, dtype=np.int64)
    _kernel(plant, task)(
        starts, ctrl_starts, np.repeat(np.arange(n_cells, dtype=np.int64), k), n_actions,
        env.state, env._prev_state, env._ctrl, env._u, env._params, env._tp,
        float(sample_time), float(h), env._work, env._obs, float(gamma), float(factor),
        int(form), low, spacing, bins, strides, int(max_samples),
        reward, discount, next_cell, samples,
    )  # fmt: skip

    def per_cell(a: np.ndarray) -> np.ndarray:  # (cell, start, action) -> (cell, action, start)
        return a.reshape(n_cells, k, n_actions).transpose(0, 2, 1).copy()

    return Transitions(per_cell(reward), per_cell(discount), per_cell(next_cell), per_cell(samples))


def value_iteration(
    transitions: Transitions, tolerance: float = 1e-9, max_sweeps: int = 100_000
) -> tuple[np.ndarray, int]:
    """Q of the semi-Markov Bellman equation on ``transitions``, from Q = 0, and the
    sweeps it took; raises ``RuntimeError`` if it has not converged in ``max_sweeps``."""
    t = transitions
    terminal = t.next_cell < 0
    rows = np.where(terminal, 0, t.next_cell)
    bootstrap = np.where(terminal, 0.0, t.discount)
    q = np.zeros(t.reward.shape[:2])
    for sweep in range(1, max_sweeps + 1):
        updated = (t.reward + bootstrap * q.max(axis=1)[rows]).mean(axis=2)
        moved = float(np.max(np.abs(updated - q))) if q.size else 0.0
        q = updated
        if moved <= tolerance:
            return q, sweep
    raise RuntimeError(f"value iteration did not converge in {max_sweeps} sweeps")


def model_episodes(learner: Any, plant: Any, episodes: int, start: np.ndarray) -> np.ndarray:
    """Q after ``episodes`` episodes of ``learner``'s Q-learning on ``plant`` (the model)
    in place of its own, from the table ``start`` (one sample time, ``(n_cells,
    n_actions)``): a learner of the same task, grid, settings and seed. On the true plant
    this is ``episodes`` real episodes from ``start``, bit for bit."""
    model = type(learner)(plant, learner.task, **learner.settings_values())
    model.q_table_[0] = start
    model.learn(episodes)
    return model.q_table_[0].copy()
