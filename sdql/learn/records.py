"""The records the compiled loop reads and writes, in place of long argument lists.

Each is a :class:`typing.NamedTuple` of arrays and scalars, which numba passes as one
typed value and caches like any other argument type. Arrays in a record are shared
with the learner that built it, so what the loop writes lands in the learner's state.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sdql.learn.dynamics.kernels import SPEC_COLUMNS, TRANSITION_COLUMNS
from sdql.learn.schedules import SCHEDULE_COLUMNS

#: Columns of ``Learned.counters``: decisions, and plant steps (RK4 steps, or
#: environment steps for a Gymnasium learner).
DECISIONS, PLANT_STEPS = 0, 1
COUNTERS = 2

#: How a decision's hold is chosen (``Hyper.rule``, see :mod:`sdql.learn.kernels`): the
#: episode's one T, with the action from one Q over (hold, action), or TempoRL's skip Q.
FIXED, ADAPTIVE, TEMPORL = 0, 1, 2
#: The ``sdql.selection`` of each per-state rule.
HOLD_RULES = {"adaptive": ADAPTIVE, "temporl": TEMPORL}


class Problem(NamedTuple):
    """The plant and the task as the loop sees them."""

    params: np.ndarray  # the plant's parameters (its ``as_array``)
    task: np.ndarray  # the task's parameters (its ``as_array``)
    n_states: int
    n_inputs: int
    n_ctrl: int
    n_obs: int
    n_uniforms: int
    h: float  # largest RK4 step, s
    max_time: float  # episode time limit, s
    start_fn: int  # address of the pair's reset callback (sdql.tasks.pair.pair_start)
    step_fn: int  # address of the pair's step callback (pair_step, with the run's hold)


class Lookup(NamedTuple):
    """A :class:`~sdql.learn.qtable.QGrid` as arrays for the k-NN search, and how the
    candidate sample times enter it (see :func:`~sdql.learn.qtable.table_rows`)."""

    low: np.ndarray
    spacing: np.ndarray
    sigma: np.ndarray  # spacing / width: grid cells to scaled distance
    bins: np.ndarray
    strides: np.ndarray
    k: int
    n_cells: int  # grid points: the rows of one candidate's slice
    share: bool  # T is a k-NN dimension (sdql.share = "knn")
    t_scaled: np.ndarray  # candidate T / w_T, the width of the T dimension


class Hyper(NamedTuple):
    """The candidate sample times, step sizes, discount, ε schedules and shaping of Alg. 3.1."""

    sample_times: np.ndarray  # candidate T in s
    alpha: float  # Q-learning step size
    gamma: float  # discount
    alpha_t: float  # step size of the V_T update (Eq. 3.1)
    epsilon: np.ndarray  # actions: [kind, start, end, span] (see schedules)
    epsilon_t: np.ndarray  # the sample time, same layout
    shaping: int  # f(T), an index of tasks.shaping.SHAPINGS
    form: int  # multiplicative (0) or additive (1)
    learn_q: bool  # False freezes Q and V_T (dynamics learning under a fixed policy)
    return_code: int  # R in Eq. 3.1 (the setting's code): average per decision (0), total (1), per second (2)
    rule: int  # how a decision's hold is chosen: FIXED, ADAPTIVE or TEMPORL
    decision_cost: float  # subtracted from the return of every decision (adaptive)
    holds: np.ndarray  # each candidate's hold in primitive steps (1 under FIXED)


class Learned(NamedTuple):
    """Everything Alg. 3.1 learns, and the generator that continues it."""

    q: np.ndarray  # (n_T, grid points, actions)
    v_t: np.ndarray  # V_T per candidate
    visits: np.ndarray  # episodes per candidate
    rng: np.ndarray  # xoshiro256** state
    counters: np.ndarray  # [DECISIONS, PLANT_STEPS]


class Curves(NamedTuple):
    """One row per episode (a ring of rows when the learner keeps no curves)."""

    sample_time_index: np.ndarray
    average_reward: np.ndarray
    steps: np.ndarray
    outcome: np.ndarray


class Dynamics(NamedTuple):
    """The FODL/SODL channels (see :mod:`sdql.learn.dynamics.kernels`)."""

    spec: np.ndarray  # (channels, SPEC_COLUMNS): see dynamics.kernels.SPEC_ORDER ...
    candidates: np.ndarray  # (channels, candidates, 2): (τ, 0) or (ω_n, ζ)
    n_candidates: np.ndarray
    values: np.ndarray  # V^π
    local: np.ndarray  # this episode's local V
    visits: np.ndarray  # this episode's visits
    transitions: np.ndarray  # recorded transitions (least squares)
    n_transitions: np.ndarray
    rng: np.ndarray  # the dynamics' own generator
    epsilon: np.ndarray  # candidate choice: [kind, start, end, span]
    alpha: float
    noise: float  # σ of the measurement noise
    history: np.ndarray  # V^π after each episode, while it has room


class Episode(NamedTuple):
    """What one episode runs with (built per episode inside the loop)."""

    sample_time: float
    factor: float  # f(T)
    form: int
    alpha: float
    gamma: float
    epsilon: float
    learn: bool
    dyn_epsilon: float
    learn_dyn: bool
    rule: int  # FIXED (``sample_time`` is the hold), ADAPTIVE or TEMPORL
    cost: float  # the decision cost (adaptive)
    holds: np.ndarray  # Hyper.holds


class Rollouts(NamedTuple):
    """Outcomes of greedy rollouts, and the kept trajectories."""

    outcomes: np.ndarray
    steps: np.ndarray
    returns: np.ndarray  # total shaped reward
    traj_states: np.ndarray  # (kept, samples + 1, states)
    traj_actions: np.ndarray  # (kept, samples)
    traj_len: np.ndarray
    primitive_steps: np.ndarray  # primitive steps (holds of the smallest candidate) per rollout
    hold_counts: np.ndarray  # decisions per candidate hold, over all rollouts


#: One hold of one primitive step: what a fixed-T episode runs (``Hyper.holds``).
ONE_HOLD = np.ones(1, dtype=np.int64)


def greedy_episode(
    sample_time: float,
    factor: float,
    form: int,
    rule: int = 0,
    holds: np.ndarray = ONE_HOLD,
) -> Episode:
    """An episode of greedy rollouts: ε = 0, nothing learned (no Q, no dynamics);
    ``sample_time`` is the primitive step of the hold ``rule`` (see ``Hyper``)."""
    return Episode(
        sample_time=sample_time,
        factor=factor,
        form=form,
        alpha=0.0,
        gamma=0.0,
        epsilon=0.0,
        learn=False,
        dyn_epsilon=0.0,
        learn_dyn=False,
        rule=rule,
        cost=0.0,
        holds=holds,
    )


def no_dynamics() -> Dynamics:
    """Zero channels: the loop then skips every dynamics step."""
    return Dynamics(
        spec=np.zeros((0, SPEC_COLUMNS), dtype=np.int64),
        candidates=np.zeros((0, 1, 2)),
        n_candidates=np.zeros(0, dtype=np.int64),
        values=np.zeros((0, 1)),
        local=np.zeros((0, 1)),
        visits=np.zeros((0, 1), dtype=np.int64),
        transitions=np.zeros((0, 0, TRANSITION_COLUMNS)),
        n_transitions=np.zeros(0, dtype=np.int64),
        # xoshiro256** must not start from the all-zero state, even unused.
        rng=np.ones(4, dtype=np.uint64),
        epsilon=np.zeros(SCHEDULE_COLUMNS),
        alpha=0.0,
        noise=0.0,
        history=np.zeros((0, 0, 1)),
    )
