"""Where a decision's time goes: the physics ceiling and the loop's parts, measured.

The *ceiling* is Eq. 3.39 integrated by a scalar RK4 with no arrays and no learning:
four scalars, four evaluations of the derivative per step, all in registers. Nothing
the training loop does can run its RK4 steps faster than that, so the ratio
``train_to_ceiling`` says how much of the loop's time is physics.

The *breakdown* times each part of one decision of the pendulum loop in a compiled
micro-loop of its own, on inputs like the loop's (the trained run's own mix of sample
times, observations spread over the grid, a Q slice of random values): the hold of T,
the k-NN lookup of the next state, the ε-greedy
choice, the TD update and the task's command, score and observation. The parts are
templates specialised for the pendulum like the loop itself; their sum next to the
measured time per decision shows what the loop adds around them.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numba import njit

from sdql import compiled
from sdql.integrate import advance_inplace
from sdql.learn import rng as _rng
from sdql.learn.choice import epsilon_greedy, largest
from sdql.learn.kernels import td_update
from sdql.learn.qtable import estimate, neighbours
from sdql.tasks.base import problem_bindings, task_command, task_evaluate, task_observe
from sdql.tasks.shaping import shaped_reward


@njit(cache=True, inline="always")
def _cartpole(x_dot, theta, theta_dot, force, cart_mass, pole_mass, length, gravity):
    """Eq. 3.39 on scalars: (ẍ, θ̈)."""  # pragma: no cover - compiled
    sin_t = math.sin(theta)
    cos_t = math.cos(theta)
    x_ddot = (
        force
        + pole_mass * length * theta_dot * theta_dot * sin_t
        - pole_mass * gravity * sin_t * cos_t
    ) / (cart_mass + pole_mass * sin_t * sin_t)
    return x_ddot, (gravity * sin_t - x_ddot * cos_t) / length


@njit(cache=True)
def scalar_rk4(steps, h, force, cart_mass, pole_mass, length, gravity):  # pragma: no cover
    """``steps`` RK4 steps of Eq. 3.39 from θ = 0.1 rad, on scalars; returns the state sum."""
    x, v, th, w = 0.0, 0.0, 0.1, 0.0
    m_c, m_p, ln, g = cart_mass, pole_mass, length, gravity
    for _ in range(steps):
        a1, b1 = _cartpole(v, th, w, force, m_c, m_p, ln, g)
        a2, b2 = _cartpole(
            v + 0.5 * h * a1, th + 0.5 * h * w, w + 0.5 * h * b1, force, m_c, m_p, ln, g
        )
        v2, w2 = v + 0.5 * h * a1, w + 0.5 * h * b1
        a3, b3 = _cartpole(
            v + 0.5 * h * a2, th + 0.5 * h * w2, w + 0.5 * h * b2, force, m_c, m_p, ln, g
        )
        v3, w3 = v + 0.5 * h * a2, w + 0.5 * h * b2
        a4, b4 = _cartpole(v + h * a3, th + h * w3, w + h * b3, force, m_c, m_p, ln, g)
        v4, w4 = v + h * a3, w + h * b3
        x += h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        th += h / 6.0 * (w + 2.0 * w2 + 2.0 * w3 + w4)
        v += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        w += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        # Keep the pendulum near upright so the trigonometry stays in its usual range.
        if abs(th) > 1.0:
            th = 0.1
            w = 0.0
    return x + v + th + w


def ceiling(params: np.ndarray, steps: int, h: float = 0.01) -> float:
    """RK4 steps per second of the scalar ceiling (best of three)."""
    scalar_rk4(10, h, 0.0, *params)
    best = math.inf
    for _ in range(3):
        began = time.perf_counter()
        scalar_rk4(steps, h, 0.0, *params)
        best = min(best, time.perf_counter() - began)
    return steps / best


@compiled.template
def _hold_part(problem, sample_times):
    """One hold of each T in ``sample_times`` from a pendulum near upright."""  # pragma: no cover
    state = np.zeros(problem.n_states)
    u = np.zeros(problem.n_inputs)
    work = np.empty((5, problem.n_states))
    sink = 0.0
    for i in range(sample_times.shape[0]):
        state[:] = 0.0
        state[2] = 0.05
        advance_inplace(state, u, problem.params, sample_times[i], problem.h, work)
        sink += state[2]
    return sink


@compiled.template
def _lookup_part(lookup, obs):
    """The k-NN lookup of every row of ``obs``."""  # pragma: no cover - compiled
    ndim = lookup.bins.shape[0]
    k = lookup.k
    low, spacing, sigma, bins, strides = (
        lookup.low,
        lookup.spacing,
        lookup.sigma,
        lookup.bins,
        lookup.strides,
    )
    idx = np.zeros(k, dtype=np.int64)
    dist = np.zeros(k)
    pos = np.zeros(ndim)
    nearest = np.zeros(ndim, dtype=np.int64)
    odo = np.zeros(ndim, dtype=np.int64)
    sink = 0
    for i in range(obs.shape[0]):
        neighbours(obs[i], low, spacing, sigma, bins, strides, k, idx, dist, pos, nearest, odo)
        sink += idx[0]
    return sink


@compiled.template
def _choose_part(q_slice, k, n, rng):
    """``n`` k-NN estimates and ε-greedy choices at scattered table rows."""  # pragma: no cover
    n_actions = q_slice.shape[1]
    idx = np.zeros(k, dtype=np.int64)
    q_now = np.zeros(n_actions)
    sink = 0
    for i in range(n):
        for j in range(k):
            idx[j] = (i * 7919 + j) % q_slice.shape[0]
        estimate(q_slice, idx, k, n_actions, q_now)
        sink += epsilon_greedy(q_now, n_actions, 0.1, rng)
    return sink


@compiled.template
def _update_part(q_slice, k, n):
    """``n`` TD updates: the estimate at the next state, its max, the k-row update."""  # pragma: no cover
    n_actions = q_slice.shape[1]
    idx = np.zeros(k, dtype=np.int64)
    idx_next = np.zeros(k, dtype=np.int64)
    q_next = np.zeros(n_actions)
    for i in range(n):
        for j in range(k):
            idx[j] = (i * 7919 + j) % q_slice.shape[0]
            idx_next[j] = (i * 104729 + j) % q_slice.shape[0]
        estimate(q_slice, idx_next, k, n_actions, q_next)
        a = i % n_actions
        target = 1.0 + 0.9 * largest(q_next)
        td_update(q_slice, idx, k, a, 1e-9 * (target - q_slice[idx[0], a]))


@compiled.template
def _task_part(problem, sample_time, n):
    """``n`` commands, scores and observations of the task, and the shaped reward."""  # pragma: no cover
    state = np.zeros(problem.n_states)
    state[2] = 0.05
    prev = state.copy()
    ctrl = np.zeros(max(problem.n_ctrl, 1))
    u = np.zeros(problem.n_inputs)
    obs = np.zeros(problem.n_obs)
    sink = 0.0
    for i in range(n):
        task_command(i % 5, state, ctrl, problem.task, u)
        r_c, status = task_evaluate(state, problem.task)
        task_observe(state, prev, ctrl, sample_time, problem.task, obs)
        sink += shaped_reward(r_c, 1.0, 0) + status + obs[0]
    return sink


#: The parts of a decision, in the order of :func:`breakdown`.
PARTS = ("hold", "lookup", "choose", "update", "task")


def breakdown(learner: Any, n: int = 300_000) -> dict[str, float]:
    """Nanoseconds per decision of each part of one decision (see the module docstring).

    ``learner`` is a trained learner: its holds are timed on its own mix of sample times,
    the T of each decision it took (from its curves).
    """
    label, bindings = problem_bindings(learner.plant, learner.task)
    parts = compiled.specialise(
        [_hold_part, _lookup_part, _choose_part, _update_part, _task_part],
        bindings,
        f"profile_{label}",
    )
    problem = learner.problem()
    lookup = learner.lookup()
    draws = np.random.default_rng(0)
    q_slice = draws.normal(size=learner.q_table_.shape[1:])
    span = lookup.spacing * (lookup.bins - 1)
    obs = lookup.low + span * draws.random((n, lookup.bins.shape[0]))
    curves = learner.curves_
    decided = np.repeat(
        np.asarray(learner.sample_times)[curves["sample_time_index"]], curves["steps"]
    )
    mix = draws.permutation(decided)[:n] if decided.size else np.full(n, learner.sample_times[0])
    mix = np.resize(mix, n)
    sample_time = float(mix[0])
    rng = _rng.new_state(0)
    calls = {
        "hold": lambda m: parts["_hold_part"](problem, mix[:m]),
        "lookup": lambda m: parts["_lookup_part"](lookup, obs[:m]),
        "choose": lambda m: parts["_choose_part"](q_slice, lookup.k, m, rng),
        "update": lambda m: parts["_update_part"](q_slice, lookup.k, m),
        "task": lambda m: parts["_task_part"](problem, sample_time, m),
    }
    out = {}
    for name in PARTS:
        calls[name](10)  # load or compile
        best = math.inf
        for _ in range(3):
            began = time.perf_counter()
            calls[name](n)
            best = min(best, time.perf_counter() - began)
        out[name] = 1e9 * best / n
    return out
