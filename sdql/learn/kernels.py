"""The compiled episode loop shared by Q-learning, SDQL and evaluation.

One loop serves every plant and task: the plant's derivative and the task's four
functions (see :mod:`sdql.tasks.base`) are passed in, and numba compiles one
specialisation per combination. Q-learning at a fixed T is SDQL with one candidate
sample time; Monte Carlo evaluation is the same episode with learning off and ε = 0.

The small pieces (ε schedule, greedy choice, TD update) are compiled functions of
their own, so the Gymnasium path (:mod:`sdql.learn.gym_loop`) uses the very same ones.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numba import njit
from numba.core.errors import NumbaExperimentalFeatureWarning

from sdql.integrate import advance_inplace, advance_rounded_inplace
from sdql.learn import rng as _rng
from sdql.learn.choice import epsilon_greedy
from sdql.learn.dynamics_kernels import (
    SCRATCH_COLUMNS,
    dynamics_begin,
    dynamics_end,
    dynamics_observe,
    dynamics_predict,
    transition_basis,
)
from sdql.learn.qtable import estimate, neighbours
from sdql.tasks.base import BOUNDARY, GOAL, RUNNING, TIMEOUT
from sdql.tasks.shaping import shaped_reward, shaping_factor

# Passing compiled plant and task functions into the loop is the design, not an accident.
warnings.filterwarnings("ignore", category=NumbaExperimentalFeatureWarning)

#: ε schedule kinds, in the order of their compiled codes.
SCHEDULES = ("constant", "linear", "exponential")

# Same slack as the environments: 500 samples of 0.01 s reach t_f = 5 s.
_TIME_SLACK = 1e-9

# Layout of the hyper-parameter array ``hp`` read by :func:`train_episodes`.
HP_ALPHA, HP_GAMMA, HP_ALPHA_T = 0, 1, 2
HP_EPS = 3  # kind, start, end, span for actions
HP_EPS_T = 7  # kind, start, end, span for the sample time
HP_H, HP_MAX_TIME, HP_SHAPING, HP_FORM = 11, 12, 13, 14
HP_DYN_EPS = 15  # kind, start, end, span for the dynamics parameters
HP_DYN_ALPHA, HP_NOISE, HP_LEARN_Q, HP_ROUNDED_HOLD = 19, 20, 21, 22
HP_SIZE = 23


@njit(cache=True)
def epsilon_at(kind, start, end, span, episode):  # pragma: no cover - compiled
    """ε for ``episode``: constant ``start``; linear from start to end over ``span``
    episodes; exponential ``end + (start - end) exp(-episode / span)``."""
    if kind == 0:
        return start
    if kind == 1:
        frac = min(episode / span, 1.0)
        return start + (end - start) * frac
    return end + (start - end) * math.exp(-episode / span)


@njit(cache=True)
def td_update(q_slice, idx, k, action, step):  # pragma: no cover - compiled
    """Move each of the k neighbours of the state by ``step`` = α δ (see qtable)."""
    for j in range(k):
        q_slice[idx[j], action] += step


@njit  # no cache: numba cannot cache functions that take functions
def run_episode(
    derivative,
    params,
    reset,
    observe,
    command,
    evaluate,
    tp,
    low,
    spacing,
    sigma,
    bins,
    strides,
    k,
    q_slice,
    sample_time,
    factor,
    form,
    alpha,
    gamma,
    epsilon,
    learn,
    h,
    max_time,
    rng,
    n_states,
    n_inputs,
    n_ctrl,
    n_obs,
    n_uniforms,
    traj_states,
    traj_actions,
    dyn,
    dyn_epsilon,
    dyn_alpha,
    noise,
    learn_dyn,
    rounded_hold,
):  # pragma: no cover - compiled
    """Run one episode at ``sample_time``; update ``q_slice`` in place when ``learn``.

    Alg. 2.1 inside Alg. 3.1: ε-greedy action on the k-NN estimate, hold it for T,
    reward r = r_c f(T) (or r_c + f(T)), Q-learning update (Eq. 2.3) with no bootstrap
    from a terminal state (goal or boundary; a timeout bootstraps). The first
    ``traj_actions.shape[0]`` steps are recorded (state before each step, last one after).

    The dynamics channels in ``dyn`` (see :mod:`sdql.learn.dynamics_kernels`) predict
    every hold and, when ``learn_dyn``, update their values (Alg. 4.2 and 4.4 when the
    policy learns too, Alg. 4.1 and 4.3 when it is frozen).

    Returns ``(steps, total shaped reward, final status, RK4 steps)``.
    """
    n_actions = q_slice.shape[1]
    state = np.zeros(n_states)
    prev_state = np.zeros(n_states)
    ctrl = np.zeros(max(n_ctrl, 1))
    u = np.zeros(n_inputs)
    obs = np.zeros(n_obs)
    uniforms = np.zeros(n_uniforms)
    work = np.empty((5, n_states))
    q_now = np.zeros(n_actions)
    q_next = np.zeros(n_actions)
    idx = np.zeros(k, dtype=np.int64)
    idx_next = np.zeros(k, dtype=np.int64)
    dist = np.zeros(k)
    pos = np.zeros(bins.shape[0])
    nearest = np.zeros(bins.shape[0], dtype=np.int64)
    odo = np.zeros(bins.shape[0], dtype=np.int64)
    capacity = traj_actions.shape[0]

    _rng.fill_uniform(rng, uniforms)
    reset(uniforms, tp, state, ctrl)
    prev_state[:] = state
    observe(state, prev_state, ctrl, sample_time, tp, obs)
    neighbours(obs, low, spacing, sigma, bins, strides, k, idx, dist, pos, nearest, odo)
    n_channels = dyn[0].shape[0]
    dyn_scratch = np.zeros((n_channels, SCRATCH_COLUMNS))
    dyn_choice = np.zeros(n_channels, dtype=np.int64)
    dyn_basis = np.zeros((n_channels, dyn[1].shape[1], 4))
    if n_channels > 0:
        transition_basis(dyn, sample_time, dyn_basis)
        dynamics_begin(dyn, state, noise, dyn_scratch)

    steps = 0
    rk4_steps = 0
    total = 0.0
    status = RUNNING
    while status == RUNNING:
        estimate(q_slice, idx, k, n_actions, q_now)
        action = epsilon_greedy(q_now, n_actions, epsilon, rng)
        if steps < capacity:
            traj_states[steps, :] = state
            traj_actions[steps] = action
        command(action, state, ctrl, tp, u)
        if n_channels > 0:
            dynamics_predict(
                dyn, state, u, sample_time, dyn_epsilon, dyn_scratch, dyn_choice, dyn_basis
            )
        prev_state[:] = state
        if rounded_hold:
            rk4_steps += advance_rounded_inplace(derivative, state, u, params, sample_time, h, work)
        else:
            rk4_steps += advance_inplace(derivative, state, u, params, sample_time, h, work)
        if n_channels > 0:
            dynamics_observe(
                dyn,
                state,
                u,
                sample_time,
                dyn_alpha,
                noise,
                learn_dyn,
                dyn_scratch,
                dyn_choice,
            )
        steps += 1
        r_c, status = evaluate(state, tp)
        if status == RUNNING and steps * sample_time >= max_time - _TIME_SLACK:
            status = TIMEOUT
        reward = shaped_reward(r_c, factor, form)
        total += reward
        observe(state, prev_state, ctrl, sample_time, tp, obs)
        neighbours(obs, low, spacing, sigma, bins, strides, k, idx_next, dist, pos, nearest, odo)
        if learn:
            target = reward
            if status != GOAL and status != BOUNDARY:
                estimate(q_slice, idx_next, k, n_actions, q_next)
                target += gamma * np.max(q_next)
            td_update(q_slice, idx, k, action, alpha * (target - q_now[action]))
        idx, idx_next = idx_next, idx
    if steps < traj_states.shape[0]:
        traj_states[steps, :] = state
    if n_channels > 0 and learn_dyn:
        dynamics_end(dyn)
    return steps, total, status, rk4_steps


@njit  # no cache: numba cannot cache functions that take functions
def train_episodes(
    derivative,
    params,
    reset,
    observe,
    command,
    evaluate,
    tp,
    low,
    spacing,
    sigma,
    bins,
    strides,
    k,
    q,
    v_t,
    visits,
    sample_times,
    hp,
    rng,
    counters,
    curve_t,
    curve_return,
    curve_steps,
    curve_outcome,
    n_states,
    n_inputs,
    n_ctrl,
    n_obs,
    n_uniforms,
    start,
    stop,
    dyn,
    dyn_history,
):  # pragma: no cover - compiled
    """Alg. 3.1 for episodes ``start`` to ``stop``: choose T by ε-greedy on V_T, run the
    episode, then V_T(T) ← V_T(T) + α_T (R − V_T(T)) with R the average reward (Eq. 3.1).

    With ``hp[HP_LEARN_Q] == 0`` the policy is frozen (Q and V_T unchanged) and only the
    dynamics channels learn: FODL/SODL after SDQL (Alg. 4.1, 4.3). ``dyn_history[e]``
    receives V^π after episode e when it has room.

    Everything the run needs to continue lives in the arrays, so calling this on
    consecutive ranges gives exactly the same result as one call on their union.
    """
    n_t = sample_times.shape[0]
    no_states = np.zeros((0, n_states))
    no_actions = np.zeros(0, dtype=np.int64)
    shaping = int(hp[HP_SHAPING])
    form = int(hp[HP_FORM])
    learn_q = hp[HP_LEARN_Q] != 0.0
    values = dyn[3]
    for episode in range(start, stop):
        eps_d = epsilon_at(
            int(hp[HP_DYN_EPS]), hp[HP_DYN_EPS + 1], hp[HP_DYN_EPS + 2], hp[HP_DYN_EPS + 3], episode
        )
        eps_a = epsilon_at(int(hp[HP_EPS]), hp[HP_EPS + 1], hp[HP_EPS + 2], hp[HP_EPS + 3], episode)
        eps_t = epsilon_at(
            int(hp[HP_EPS_T]), hp[HP_EPS_T + 1], hp[HP_EPS_T + 2], hp[HP_EPS_T + 3], episode
        )
        i_t = epsilon_greedy(v_t, n_t, eps_t, rng) if n_t > 1 else 0
        sample_time = sample_times[i_t]
        factor = shaping_factor(shaping, sample_time)
        steps, total, status, rk4 = run_episode(
            derivative,
            params,
            reset,
            observe,
            command,
            evaluate,
            tp,
            low,
            spacing,
            sigma,
            bins,
            strides,
            k,
            q[i_t],
            sample_time,
            factor,
            form,
            hp[HP_ALPHA],
            hp[HP_GAMMA],
            eps_a,
            learn_q,
            hp[HP_H],
            hp[HP_MAX_TIME],
            rng,
            n_states,
            n_inputs,
            n_ctrl,
            n_obs,
            n_uniforms,
            no_states,
            no_actions,
            dyn,
            eps_d,
            hp[HP_DYN_ALPHA],
            hp[HP_NOISE],
            True,
            hp[HP_ROUNDED_HOLD] != 0.0,
        )
        average = total / steps
        if learn_q:
            v_t[i_t] += hp[HP_ALPHA_T] * (average - v_t[i_t])
        visits[i_t] += 1
        if episode < dyn_history.shape[0]:
            dyn_history[episode] = values
        # Row e, or e mod a shorter ring's length when the learner keeps no curves.
        row = episode % curve_t.shape[0]
        curve_t[row] = i_t
        curve_return[row] = average
        curve_steps[row] = steps
        curve_outcome[row] = status
        counters[0] += steps
        counters[1] += rk4


@njit  # no cache: numba cannot cache functions that take functions
def greedy_rollouts(
    derivative,
    params,
    reset,
    observe,
    command,
    evaluate,
    tp,
    low,
    spacing,
    sigma,
    bins,
    strides,
    k,
    q_slice,
    sample_time,
    factor,
    form,
    h,
    max_time,
    rng,
    n_states,
    n_inputs,
    n_ctrl,
    n_obs,
    n_uniforms,
    outcomes,
    steps_out,
    returns,
    traj_states,
    traj_actions,
    traj_len,
    no_dyn,
):  # pragma: no cover - compiled
    """Greedy (ε = 0) rollouts without learning, one per entry of ``outcomes``.

    The first ``traj_states.shape[0]`` rollouts keep their trajectories.
    """
    no_states = np.zeros((0, n_states))
    no_actions = np.zeros(0, dtype=np.int64)
    n_keep = traj_states.shape[0]
    for i in range(outcomes.shape[0]):
        if i < n_keep:
            ts = traj_states[i]
            ta = traj_actions[i]
        else:
            ts = no_states
            ta = no_actions
        steps, total, status, _ = run_episode(
            derivative,
            params,
            reset,
            observe,
            command,
            evaluate,
            tp,
            low,
            spacing,
            sigma,
            bins,
            strides,
            k,
            q_slice,
            sample_time,
            factor,
            form,
            0.0,
            0.0,
            0.0,
            False,
            h,
            max_time,
            rng,
            n_states,
            n_inputs,
            n_ctrl,
            n_obs,
            n_uniforms,
            ts,
            ta,
            no_dyn,
            0.0,
            0.0,
            0.0,
            False,
            False,
        )
        outcomes[i] = status
        steps_out[i] = steps
        returns[i] = total
        if i < n_keep:
            traj_len[i] = min(steps, ta.shape[0])
