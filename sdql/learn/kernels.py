"""The compiled episode loop shared by Q-learning, SDQL and evaluation.

One loop serves every plant and task, and it is one machine code for all of them:
:func:`run_episode` is a template (see :mod:`sdql.compiled`) that reaches the plant and
the task only through the two C callbacks of :mod:`sdql.tasks.pair`, ``pair_start``
(initial state and observation) and ``pair_step`` (command, hold T, score, observe),
whose addresses the :class:`~sdql.learn.records.Problem` record carries.
:func:`generic_loop` compiles the loop once per machine (Q table, action choice,
update, choice of T; FODL/SODL only in its ``dynamics`` variant, bound to no-ops
otherwise), and :func:`~sdql.tasks.pair.pair_for` compiles the two callbacks per
(plant, task, hold); both are cached on disk. Q-learning at a
fixed T is SDQL with one candidate sample time; Monte Carlo evaluation is the same
episode with learning off and ε = 0.

The small pieces (ε schedule, greedy choice, the lookup ``locate`` in the loop's k = 1
or k > 1 variant, TD update) are compiled functions of their own, so the Gymnasium path
(:mod:`sdql.learn.gym_loop`) runs the very same ones, through :func:`gym_kernels`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sdql import compiled
from sdql.learn import rng as _rng
from sdql.learn.choice import epsilon_greedy, largest
from sdql.learn.dynamics import kernels as _dynamics
from sdql.learn.dynamics.kernels import SCRATCH_COLUMNS
from sdql.learn.qtable import estimate, lookup_scratch, nearest_point, table_rows
from sdql.learn.records import ADAPTIVE, DECISIONS, FIXED, PLANT_STEPS, TEMPORL, Episode
from sdql.learn.schedules import schedule_value
from sdql.tasks.base import (
    BOUNDARY,
    GOAL,
    RUNNING,
    TIMEOUT,
    timed_out,
)
from sdql.tasks.pair import N_SIZES, pair_for
from sdql.tasks.shaping import shaped_reward, shaping_factor

# The loop reaches a plant and a task only through the two C callbacks of
# sdql.tasks.pair, whose addresses the Problem record carries.


# The dynamics channels, bound to FODL/SODL's kernels or, for a run without dynamics
# learning, to the no-ops below, so such a run compiles none of FODL/SODL. The no-ops
# are inlined: compiled on their own, the five took about 0.6 s of a fresh compile.
dyn_basis = compiled.unbound("dyn_basis")
dyn_begin = compiled.unbound("dyn_begin")
dyn_predict = compiled.unbound("dyn_predict")
dyn_observe = compiled.unbound("dyn_observe")
dyn_end = compiled.unbound("dyn_end")


@compiled.kernel(inline=True)
def _no_basis(dyn, sample_time, basis):  # pragma: no cover - compiled
    return None


@compiled.kernel(inline=True)
def _no_begin(dyn, state, scratch):  # pragma: no cover - compiled
    return None


@compiled.kernel(inline=True)
def _no_predict(dyn, state, u, sample_time, epsilon, scratch, choice, basis):  # pragma: no cover
    return None


@compiled.kernel(inline=True)
def _no_observe(dyn, state, u, sample_time, learn, scratch, choice):  # pragma: no cover
    return None


@compiled.kernel(inline=True)
def _no_end(dyn):  # pragma: no cover - compiled
    return None


DYNAMICS_BINDINGS = {
    True: {
        "dyn_basis": _dynamics.transition_basis,
        "dyn_begin": _dynamics.dynamics_begin,
        "dyn_predict": _dynamics.dynamics_predict,
        "dyn_observe": _dynamics.dynamics_observe,
        "dyn_end": _dynamics.dynamics_end,
    },
    False: {
        "dyn_basis": _no_basis,
        "dyn_begin": _no_begin,
        "dyn_predict": _no_predict,
        "dyn_observe": _no_observe,
        "dyn_end": _no_end,
    },
}


@compiled.kernel(cache=True)
def episode_return(total, steps, sample_time, kind):  # pragma: no cover - compiled
    """R of Eq. 3.1: the average shaped reward per decision (Alg. 3.1, ``kind`` 0), the
    episode's total (1), or the total per second of simulated time (2)."""
    if kind == 0:
        return total / steps
    if kind == 1:
        return total
    return total / (steps * sample_time)


@compiled.kernel(cache=True, inline=True)
def td_update(q_rows, idx, k, action, step):  # pragma: no cover - compiled
    """Move each of the k neighbours of the state by ``step`` = α δ (see qtable)."""
    for j in range(k):
        q_rows[idx[j], action] += step


# ------------------------------------------------- one decision step, defined once
# The three pieces of a decision step, shared by the compiled episode (run_episode)
# and the Gymnasium path (GymSDQL, through gym_kernels): the rows of an observation,
# the ε-greedy action on their estimate, and the TD update.
#
# ``locate``, the rows of an observation, is bound per loop variant: to the exact k-NN
# search (k > 1) or, for a plain table (k = 1, shared or not), to the nearest grid point
# alone, so a k = 1 run compiles no k-NN search. ``locate(lookup, low, spacing, bins,
# strides, obs, i_t, idx, dist, pos, nearest, odo, near, d)`` writes the flat Q rows of
# ``obs`` at candidate ``i_t`` into ``idx`` (Alg. 2.3). ``low``, ``spacing``, ``bins``
# and ``strides`` are ``lookup``'s arrays, read once by the caller (a read of an array
# field inside the episode loop costs a reference count update numba cannot prune);
# ``dist`` ... ``d`` are :func:`~sdql.learn.qtable.lookup_scratch`'s arrays. Both
# variants are called, not inlined: inlined, binding ``lookup`` reference-counts its
# arrays at every step, measured at 1.33x the CPU time of a pendulum run against 1.07x
# called.
locate = compiled.unbound("locate")


@compiled.kernel
def locate_nearest(
    lookup, low, spacing, bins, strides, obs, i_t, idx, dist, pos, nearest, odo, near, d
):
    """``locate`` for k = 1: candidate ``i_t``'s row of the grid point nearest ``obs``,
    found without the k-NN search."""  # pragma: no cover - compiled
    idx[0] = i_t * lookup.n_cells + nearest_point(obs, low, spacing, bins, strides)


@compiled.kernel
def locate_knn(
    lookup, low, spacing, bins, strides, obs, i_t, idx, dist, pos, nearest, odo, near, d
):
    """``locate`` for k > 1: the k nearest rows (:func:`~sdql.learn.qtable.table_rows`,
    shared or not)."""  # pragma: no cover - compiled
    table_rows(lookup, obs, i_t, idx, dist, pos, nearest, odo, near, d)


#: ``locate`` of a loop variant, by whether it runs the k-NN search (k > 1).
LOCATE_BINDINGS = {True: locate_knn, False: locate_nearest}


@compiled.kernel(inline=True)
def decide(q_rows, idx, epsilon, rng, q_now):
    """The ε-greedy action (Alg. 2.2) on the k-NN estimate at the k rows ``idx``, which
    it leaves in ``q_now``."""  # pragma: no cover - compiled
    n_actions = q_rows.shape[1]
    estimate(q_rows, idx, idx.shape[0], n_actions, q_now)
    return epsilon_greedy(q_now, n_actions, epsilon, rng)


@compiled.kernel(inline=True)
def learn_step(q_rows, idx, idx_next, action, reward, bootstrap, ep, q_now, q_next):
    """Q-learning's update (Eq. 2.3, step size ``ep.alpha``, discount ``ep.gamma``) of
    the held step: no bootstrap from a terminal state (goal or boundary; a timeout
    bootstraps). ``q_now`` is the estimate ``decide`` left."""  # pragma: no cover
    k = idx.shape[0]
    target = reward
    if bootstrap:
        estimate(q_rows, idx_next, k, q_rows.shape[1], q_next)
        target += ep.gamma * largest(q_next)
    td_update(q_rows, idx, k, action, ep.alpha * (target - q_now[action]))


# ------------------------------------------ the hold chosen per state, defined once
# How a decision's hold is chosen (``Hyper.rule``, see records). FIXED: every decision holds the
# episode's one T (the value and workable rules); the pieces above are the whole step.
# ADAPTIVE and TEMPORL choose a hold per decision among the candidates, each a whole
# number ``holds[j]`` of primitive steps (the smallest candidate), and run it one
# primitive step at a time, so every shorter candidate's transition inside a hold is
# observed and learned from (the intra-hold updates). Q's slices then mean:
#   ADAPTIVE: slice j is Q(s, hold j, action), one value over (hold, action) pairs,
#             SMDP Q-learning discounted per primitive step (γ^n for a hold of n);
#   TEMPORL:  slice 0 is TempoRL's action Q(s, a) at the primitive step, slice 1 + j
#             its skip Q(s, hold j | a) (Biedenkapp et al., ICML 2021).
# Candidates share no k-NN estimate here (sdql.share = "none"), so the rows of slice j
# are those of slice 0 shifted by j grid points' worth of rows.


@compiled.kernel(inline=True)
def slice_estimate(q_rows, idx, offset, out):
    """The k-NN estimate at rows ``idx + offset`` (one slice further on per n_cells),
    as :func:`~sdql.learn.qtable.estimate` computes it."""  # pragma: no cover - compiled
    k = idx.shape[0]
    inv_k = 1.0 / k
    for a in range(q_rows.shape[1]):
        total = 0.0
        for j in range(k):
            total += q_rows[idx[j] + offset, a]
        out[a] = total * inv_k


@compiled.kernel(inline=True)
def decide_hold(rule, q_rows, idx, n_cells, holds, epsilon, rng, q_joint, q_now):
    """The (hold, action) of one decision at the slice-0 rows ``idx``: ε-greedy over
    every pair of Q whose hold is offered (ADAPTIVE), or TempoRL's action from its action
    Q, then its hold from the skip Q of that action, each ε-greedy (TEMPORL)."""  # pragma: no cover
    n_actions = q_rows.shape[1]
    n_holds = holds.shape[0]
    if rule == ADAPTIVE:
        # The offered holds' pairs side by side: every hold, in order, unless the
        # decision-cost search holds one candidate at every decision (a hold of 0 steps
        # is not offered, see SampledDataLearner.offered_holds).
        n = 0
        for j in range(n_holds):
            if holds[j] > 0:
                slice_estimate(q_rows, idx, j * n_cells, q_now)
                for a in range(n_actions):
                    q_joint[n * n_actions + a] = q_now[a]
                n += 1
        choice = epsilon_greedy(q_joint, n * n_actions, epsilon, rng)
        pick = choice // n_actions
        for j in range(n_holds):
            if holds[j] > 0:
                if pick == 0:
                    return j, choice % n_actions
                pick -= 1
        return 0, choice % n_actions  # not reached: pick < n
    slice_estimate(q_rows, idx, 0, q_now)
    action = epsilon_greedy(q_now, n_actions, epsilon, rng)
    for j in range(n_holds):
        slice_estimate(q_rows, idx, (1 + j) * n_cells, q_now)
        q_joint[j] = q_now[action]
    return epsilon_greedy(q_joint, n_holds, epsilon, rng), action


@compiled.kernel(inline=True)
def state_value(rule, q_rows, idx, n_cells, holds, q_now):
    """What a hold ending at rows ``idx`` bootstraps from: the best offered (hold,
    action) of Q (ADAPTIVE), or the best action of TempoRL's action Q (TEMPORL, as its
    skip Q does)."""  # pragma: no cover
    if rule != ADAPTIVE:
        slice_estimate(q_rows, idx, 0, q_now)
        return largest(q_now)
    best = -np.inf
    for j in range(holds.shape[0]):
        if holds[j] > 0:
            slice_estimate(q_rows, idx, j * n_cells, q_now)
            best = max(best, largest(q_now))
    return best


@compiled.kernel(inline=True)
def move_towards(q_rows, idx, offset, action, target, alpha, q_now):
    """Q(rows ``idx + offset``, action) ← Q + α (target − Q), on each of the k rows."""  # pragma: no cover
    slice_estimate(q_rows, idx, offset, q_now)
    step = alpha * (target - q_now[action])
    for j in range(idx.shape[0]):
        q_rows[idx[j] + offset, action] += step


@compiled.kernel(inline=True)
def learn_sub_step(rule, q_rows, starts, n, action, reward, bootstrap, ep, n_cells, gains, q_now):
    """The updates after primitive step ``n`` (1-based) of a hold of ``action``:
    ``starts[i]`` holds the slice-0 rows of the state after step i (``starts[0]`` the
    decision's), ``gains[i, 0]`` the discounted reward since state i and
    ``gains[i, 1]`` the discount since it.

    Every candidate hold from an earlier state i that ends at this step, n − i primitive
    steps long, is a transition observed: its Q moves towards its discounted reward,
    minus the decision cost, plus the discounted value here (no bootstrap from a goal
    or a boundary). At a goal or a boundary every longer hold from i would have ended
    here too, and learns so. TEMPORL first moves its action Q one step, as TempoRL does
    before its skip updates.
    """  # pragma: no cover - compiled
    n_holds = ep.holds.shape[0]
    gamma = ep.gamma
    if rule == TEMPORL:
        target = reward
        if bootstrap:
            slice_estimate(q_rows, starts[n], 0, q_now)
            target += gamma * largest(q_now)
        move_towards(q_rows, starts[n - 1], 0, action, target, ep.alpha, q_now)
    value = state_value(rule, q_rows, starts[n], n_cells, ep.holds, q_now) if bootstrap else 0.0
    gains[n - 1, 0] = 0.0
    gains[n - 1, 1] = 1.0
    first = 1 if rule == TEMPORL else 0
    for i in range(n):
        gains[i, 0] += gains[i, 1] * reward
        gains[i, 1] *= gamma
        length = n - i
        for j in range(n_holds):
            if ep.holds[j] == length or (not bootstrap and ep.holds[j] > length):
                target = gains[i, 0] - ep.cost
                if bootstrap:
                    target += gains[i, 1] * value
                move_towards(
                    q_rows, starts[i], (first + j) * n_cells, action, target, ep.alpha, q_now
                )


@compiled.kernel(inline=True)
def choose_hold(rule, q_rows, idx, i_t, ep, n_cells, rng, q_joint, q_now, starts):
    """One decision, either rule: ``(hold, action, primitive steps)``. FIXED holds the
    episode's candidate ``i_t`` for one step of its T; a hold chosen per state also
    notes its first state in ``starts[0]``."""  # pragma: no cover - compiled
    if rule == FIXED:
        return choose_fixed(rule, q_rows, idx, i_t, ep, n_cells, rng, q_joint, q_now, starts)
    hold, action = decide_hold(
        rule, q_rows, idx, n_cells, ep.holds, ep.epsilon, rng, q_joint, q_now
    )
    for j in range(idx.shape[0]):
        starts[0, j] = idx[j]
    return hold, action, ep.holds[hold]


@compiled.kernel(inline=True)
def learn_fixed(
    rule,
    q_rows,
    idx,
    idx_next,
    starts,
    n,
    action,
    reward,
    bootstrap,
    ep,
    n_cells,
    gains,
    q_now,
    q_next,
):
    """:func:`learn_primitive` in a loop that holds one T per episode, where ``rule`` is
    always FIXED: :func:`learn_step` alone, when ``ep.learn``."""  # pragma: no cover
    if ep.learn:
        learn_step(q_rows, idx, idx_next, action, reward, bootstrap, ep, q_now, q_next)


@compiled.kernel(inline=True)
def learn_primitive(
    rule,
    q_rows,
    idx,
    idx_next,
    starts,
    n,
    action,
    reward,
    bootstrap,
    ep,
    n_cells,
    gains,
    q_now,
    q_next,
):
    """After primitive step ``n`` of a hold, either rule: :func:`learn_step` (FIXED), or
    the state noted in ``starts[n]`` and :func:`learn_sub_step`; no update unless
    ``ep.learn``."""  # pragma: no cover - compiled
    if rule == FIXED:
        learn_fixed(
            rule, q_rows, idx, idx_next, starts, n, action, reward, bootstrap, ep, n_cells, gains, q_now, q_next
        )  # fmt: skip
        return
    for j in range(idx_next.shape[0]):
        starts[n, j] = idx_next[j]
    if ep.learn:
        learn_sub_step(
            rule, q_rows, starts, n, action, reward, bootstrap, ep, n_cells, gains, q_now
        )


@compiled.kernel(inline=True)
def choose_fixed(rule, q_rows, idx, i_t, ep, n_cells, rng, q_joint, q_now, starts):
    """:func:`choose_hold` in a loop that holds one T per episode: one primitive step, so
    the compiled hold loop is the straight one-step body."""  # pragma: no cover - compiled
    return i_t, decide(q_rows, idx, ep.epsilon, rng, q_now), 1


# The decision and its update, bound per loop variant: in a loop that holds one T per
# episode (the value and workable rules) its hold is the constant one step, so the inner
# loop of primitive steps compiles to the straight one-step body; left general, that
# loop cost a fixed-T run about 10% of its CPU time. Its update is the one-step TD
# update alone, so such a loop compiles none of the per-state updates (learn_sub_step
# and what it inlines took about a fifth of a fresh compile of run_episode).
hold_choice = compiled.unbound("hold_choice")
hold_learn = compiled.unbound("hold_learn")


@compiled.kernel(inline=True, allocates=True, cache=True)
def decision_arrays(k, n_actions, ep):
    """The scratch of the decisions: estimates, rows, and a hold's states and gains
    (for the compiled loop and, called from Python, the Gymnasium path)."""  # pragma: no cover
    # The longest hold by a loop: ``ep.holds.max()`` compiles numba's reduction, about
    # 0.8 s of a fresh compile of the loop.
    longest = 1
    if ep.rule != FIXED:
        for j in range(ep.holds.shape[0]):
            longest = max(longest, ep.holds[j])
    return (
        np.zeros(n_actions),
        np.zeros(n_actions),
        np.zeros(k, dtype=np.int64),
        np.zeros(k, dtype=np.int64),
        np.zeros((longest + 1, k), dtype=np.int64),
        np.zeros((longest, 2)),
        np.zeros(ep.holds.shape[0] * n_actions),
    )


@compiled.kernel(inline=True)
def record_sample(traj_states, traj_actions, row, state, action):
    """Row ``row`` of a kept trajectory, while it has room (a loop: a slice copy
    compiles numba's shape checks)."""  # pragma: no cover - compiled
    if row < traj_actions.shape[0]:
        for i in range(state.shape[0]):
            traj_states[row, i] = state[i]
        traj_actions[row] = action


@compiled.template
def pair_sizes(problem, n_ctrl):
    """The ``sizes`` the pair callbacks read (see :data:`N_SIZES`)."""  # pragma: no cover
    sizes = np.empty(N_SIZES, dtype=np.int64)
    sizes[0] = problem.n_states
    sizes[1] = problem.n_inputs
    sizes[2] = n_ctrl
    sizes[3] = problem.n_obs
    sizes[4] = problem.n_uniforms
    sizes[5] = problem.task.shape[0]
    sizes[6] = problem.params.shape[0]
    return sizes


@compiled.template
def run_episode(problem, lookup, q, i_t, ep, rng, traj_states, traj_actions, dyn, hold_counts):
    """Run one episode at ``ep.sample_time`` (candidate ``i_t`` of the Q table ``q``);
    update ``q`` in place when ``ep.learn``.

    Alg. 2.1 inside Alg. 3.1: each decision (:func:`choose_hold`: the ε-greedy action at
    T, or a hold and action chosen per state) runs its hold as primitive steps of
    ``ep.sample_time`` (one, at a fixed T), each command held by ``pair_step``, rewarded
    r = r_c f(T) (or r_c + f(T)) and learned from (:func:`learn_primitive`), on rows of
    ``q.reshape(n_T * cells, actions)`` found by ``locate``. The first
    ``traj_actions.shape[0]`` primitive steps are recorded (state before each, last one
    after); ``hold_counts[j]`` counts the decisions that held candidate j. The dynamics
    channels predict every primitive step and, when ``ep.learn_dyn``, learn (Alg. 4.1-4.4).

    This makes the episode's arrays; :func:`episode_loop` runs it on them.
    Returns ``(decisions, primitive steps, total shaped reward, final status, RK4 steps)``.
    """  # pragma: no cover - compiled
    n_actions = q.shape[2]
    q_rows = q.reshape((q.shape[0] * q.shape[1], n_actions))  # the rows of every candidate
    n_states = problem.n_states
    k = lookup.k
    state, prev_state = np.zeros(n_states), np.zeros(n_states)
    ctrl, u = np.zeros(max(problem.n_ctrl, 1)), np.zeros(problem.n_inputs)
    obs, uniforms = np.zeros(problem.n_obs), np.zeros(problem.n_uniforms)
    work, out = np.empty((5, n_states)), np.zeros(2)
    sizes = pair_sizes(problem, ctrl.shape[0])
    q_now, q_next, idx, idx_next, starts, gains, q_joint = decision_arrays(k, n_actions, ep)
    dist, pos, cell, odo, near, d = lookup_scratch(k, lookup.bins.shape[0])
    n_channels = dyn.spec.shape[0]
    dyn_scratch = np.zeros((n_channels, SCRATCH_COLUMNS))
    dyn_choice = np.zeros(n_channels, dtype=np.int64)
    dyn_basis_ = np.zeros((n_channels, dyn.candidates.shape[1], 4))
    return episode_loop(
        problem, lookup, q_rows, i_t, ep, rng, traj_states, traj_actions, dyn, hold_counts,
        state, prev_state, ctrl, u, obs, uniforms, work, out, sizes,
        q_now, q_next, idx, idx_next, starts, gains, q_joint,
        dist, pos, cell, odo, near, d, dyn_scratch, dyn_choice, dyn_basis_,
    )  # fmt: skip


@compiled.template(allocates=False)
def episode_loop(
    problem, lookup, q_rows, i_t, ep, rng, traj_states, traj_actions, dyn, hold_counts,
    state, prev_state, ctrl, u, obs, uniforms, work, out, sizes,
    q_now, q_next, idx, idx_next, starts, gains, q_joint,
    dist, pos, cell, odo, near, d, dyn_scratch, dyn_choice, dyn_basis_,
):  # fmt: skip
    """The episode of :func:`run_episode`, on the arrays it made (passed one by one:
    passed as tuples, they took seconds more of numba's compile time).

    Compiled without reference counting: in the loop, every array passed or swapped
    would otherwise cost atomic count updates that numba cannot prune.
    """  # pragma: no cover - compiled
    n_states = problem.n_states
    tp, params, h, max_time = problem.task, problem.params, problem.h, problem.max_time
    low, spacing, bins, strides = lookup.low, lookup.spacing, lookup.bins, lookup.strides
    sample_time, rule, n_cells = ep.sample_time, ep.rule, lookup.n_cells
    i_locate = i_t if rule == FIXED else 0  # per state: slice j's rows are slice 0's, shifted

    _rng.fill_uniform(rng, uniforms)
    compiled.call_address(
        problem.start_fn, (sizes, uniforms, tp, state, prev_state, ctrl, obs, sample_time)
    )
    locate(lookup, low, spacing, bins, strides, obs, i_locate, idx, dist, pos, cell, odo, near, d)
    n_channels = dyn.spec.shape[0]
    if n_channels > 0:
        dyn_basis(dyn, sample_time, dyn_basis_)
        dyn_begin(dyn, state, dyn_scratch)

    steps = primitive = rk4_steps = 0
    total = 0.0
    status = RUNNING
    while status == RUNNING:
        hold, action, length = hold_choice(
            rule, q_rows, idx, i_t, ep, n_cells, rng, q_joint, q_now, starts
        )
        hold_counts[hold] += 1
        steps += 1
        for n in range(1, length + 1):
            record_sample(traj_states, traj_actions, primitive, state, action)
            # Command, hold, score and observe, bound per plant and task; ``prev_state``
            # then holds the state before the hold.
            status = compiled.call_address(problem.step_fn, (action, sample_time, h, sizes, state, prev_state, ctrl, u, tp, params, obs, work, out))  # fmt: skip
            rk4_steps += int(out[1])
            if n_channels > 0:
                dyn_predict(dyn, prev_state, u, sample_time, ep.dyn_epsilon, dyn_scratch, dyn_choice, dyn_basis_)  # fmt: skip
                dyn_observe(dyn, state, u, sample_time, ep.learn_dyn, dyn_scratch, dyn_choice)
            primitive += 1
            if status == RUNNING and timed_out(primitive * sample_time, max_time):
                status = TIMEOUT
            reward = shaped_reward(out[0], ep.factor, ep.form)
            total += reward
            locate(lookup, low, spacing, bins, strides, obs, i_locate, idx_next, dist, pos, cell, odo, near, d)  # fmt: skip
            bootstrap = status != GOAL and status != BOUNDARY  # a timeout bootstraps
            hold_learn(rule, q_rows, idx, idx_next, starts, n, action, reward, bootstrap, ep, n_cells, gains, q_now, q_next)  # fmt: skip
            idx, idx_next = idx_next, idx
            if status != RUNNING:
                break
    if primitive < traj_states.shape[0]:
        for i in range(n_states):
            traj_states[primitive, i] = state[i]
    if n_channels > 0 and ep.learn_dyn:
        dyn_end(dyn)
    return steps, primitive, total, status, rk4_steps


@compiled.template
def train_episodes(problem, lookup, hyper, learned, curves, dyn, start, stop, candidate):
    """Alg. 3.1 for episodes ``start`` to ``stop``: choose T by ε-greedy on V_T, run the
    episode, then V_T(T) ← V_T(T) + α_T (R − V_T(T)) with R the average reward (Eq. 3.1).

    ``candidate >= 0`` runs every episode at that candidate instead of choosing (the
    workable-T search trains one candidate at a time); no draw is then taken for T.
    With ``hyper.learn_q`` false the policy is frozen (Q and V_T unchanged) and only the
    dynamics channels learn: FODL/SODL after SDQL (Alg. 4.1, 4.3). ``dyn.history[e]``
    receives V^π after episode e when it has room.

    Everything the run needs to continue lives in the records, so calling this on
    consecutive ranges gives exactly the same result as one call on their union.
    """  # pragma: no cover - compiled
    no_states = np.zeros((0, problem.n_states))
    no_actions = np.zeros(0, dtype=np.int64)
    # Decisions per hold are counted in evaluations, not in training.
    hold_counts = np.zeros(hyper.holds.shape[0], dtype=np.int64)
    for episode in range(start, stop):
        i_t = choose_sample_time(hyper, learned, episode, candidate)
        sample_time = hyper.sample_times[i_t]
        ep = Episode(
            sample_time=sample_time,
            factor=shaping_factor(hyper.shaping, sample_time),
            form=hyper.form,
            alpha=hyper.alpha,
            gamma=hyper.gamma,
            epsilon=schedule_value(hyper.epsilon, episode),
            learn=hyper.learn_q,
            dyn_epsilon=schedule_value(dyn.epsilon, episode),
            learn_dyn=True,
            rule=hyper.rule,
            cost=hyper.decision_cost,
            holds=hyper.holds,
        )
        steps, _, total, status, rk4 = run_episode(
            problem,
            lookup,
            learned.q,
            i_t,
            ep,
            learned.rng,
            no_states,
            no_actions,
            dyn,
            hold_counts,
        )
        end_episode(hyper, learned, curves, episode, i_t, total, steps, status, rk4)
        if episode < dyn.history.shape[0]:  # loops: a slice copy compiles shape checks
            for ch in range(dyn.values.shape[0]):
                for c in range(dyn.values.shape[1]):
                    dyn.history[episode, ch, c] = dyn.values[ch, c]


@compiled.template(allocates=False)
def choose_sample_time(hyper, learned, episode, candidate):
    """The candidate of ``episode``: ``candidate`` when >= 0 (no draw), else ε-greedy on
    V_T (Alg. 3.1), which one candidate needs no draw for either."""  # pragma: no cover
    n_t = learned.v_t.shape[0]
    if candidate >= 0:
        return candidate
    if n_t > 1:
        return epsilon_greedy(
            learned.v_t, n_t, schedule_value(hyper.epsilon_t, episode), learned.rng
        )
    return 0


@compiled.template(allocates=False)
def end_episode(hyper, learned, curves, episode, i_t, total, steps, status, plant_steps):
    """After an episode at candidate ``i_t``: V_T(T) ← V_T(T) + α_T (R − V_T(T)) (Eq. 3.1,
    unless the policy is frozen), its visit, its row of the curves (row e, or e mod a
    shorter ring's length when the learner keeps no curves) and the counters."""  # pragma: no cover
    if hyper.learn_q:
        v_t = learned.v_t
        sample_time = hyper.sample_times[i_t]
        v_t[i_t] += hyper.alpha_t * (
            episode_return(total, steps, sample_time, hyper.return_code) - v_t[i_t]
        )
    learned.visits[i_t] += 1
    row = episode % curves.steps.shape[0]
    curves.sample_time_index[row] = i_t
    curves.average_reward[row] = total / steps
    curves.steps[row] = steps
    curves.outcome[row] = status
    learned.counters[DECISIONS] += steps
    learned.counters[PLANT_STEPS] += plant_steps


@compiled.template
def greedy_rollouts(problem, lookup, q, i_t, ep, rng, rollouts, dyn):
    """Rollouts without learning (``ep`` has ε = 0) of candidate ``i_t``'s policy, one per
    entry of ``rollouts.outcomes``.

    The first ``rollouts.traj_states.shape[0]`` rollouts keep their trajectories.
    """  # pragma: no cover - compiled
    no_states = np.zeros((0, problem.n_states))
    no_actions = np.zeros(0, dtype=np.int64)
    n_keep = rollouts.traj_states.shape[0]
    for i in range(rollouts.outcomes.shape[0]):
        if i < n_keep:
            ts = rollouts.traj_states[i]
            ta = rollouts.traj_actions[i]
        else:
            ts = no_states
            ta = no_actions
        steps, primitive, total, status, _ = run_episode(
            problem, lookup, q, i_t, ep, rng, ts, ta, dyn, rollouts.hold_counts
        )
        rollouts.outcomes[i] = status
        rollouts.steps[i] = steps
        rollouts.primitive_steps[i] = primitive
        rollouts.returns[i] = total
        if i < n_keep:
            rollouts.traj_len[i] = min(primitive, ta.shape[0])


#: ``hold_choice`` and ``hold_learn`` of a loop variant, by whether holds are chosen per state.
HOLD_BINDINGS = {
    False: {"hold_choice": choose_fixed, "hold_learn": learn_fixed},
    True: {"hold_choice": choose_hold, "hold_learn": learn_primitive},
}


def generic_loop(
    dynamics: bool = False, knn: bool = True, per_state: bool = False
) -> dict[str, Any]:
    """``train_episodes`` and ``greedy_rollouts``, the same for every plant and task:
    compiled once per machine (with FODL/SODL only when ``dynamics``, with the k-NN
    search only when ``knn``, k > 1, with a hold chosen per state only when ``per_state``)."""
    label = f"{'dynamics' if dynamics else 'no_dynamics'}_{'knn' if knn else 'nearest'}"
    label += "_per_state" if per_state else ""
    bindings = {
        **DYNAMICS_BINDINGS[bool(dynamics)],
        "locate": LOCATE_BINDINGS[bool(knn)],
        **HOLD_BINDINGS[bool(per_state)],
    }
    return compiled.specialise([train_episodes, greedy_rollouts], bindings, label)


def loop_for(
    plant: Any,
    task: Any,
    dynamics: bool = False,
    hold: str = "exact",
    knn: bool = True,
    per_state: bool = False,
) -> dict[str, Any]:
    """Everything the loop runs for one plant and task: the generic ``train_episodes``
    and ``greedy_rollouts`` (variants by ``dynamics``, ``knn`` and ``per_state``) and the
    pair's ``pair_start`` and ``pair_step``."""
    return {**generic_loop(dynamics, knn, per_state), **pair_for(plant, task, hold)}


# --------------------------------------------------------- the Gymnasium path
# Thin entry points, so GymSDQL calls the very step pieces run_episode calls (the same
# ``locate`` variants; compiled once, cached on disk, through specialise).
@compiled.template(allocates=False)
def gym_observe(lookup, obs, i_t, idx, scratch):
    """:func:`locate` for one observation of a Gymnasium episode."""  # pragma: no cover
    dist, pos, nearest, odo, near, d = scratch
    low, spacing, bins, strides = lookup.low, lookup.spacing, lookup.bins, lookup.strides
    locate(lookup, low, spacing, bins, strides, obs, i_t, idx, dist, pos, nearest, odo, near, d)


@compiled.template(allocates=False)
def gym_choose(rule, q_rows, idx, i_t, ep, n_cells, rng, q_joint, q_now, starts):
    """:func:`choose_hold` for one decision of a Gymnasium episode."""  # pragma: no cover
    return choose_hold(rule, q_rows, idx, i_t, ep, n_cells, rng, q_joint, q_now, starts)


@compiled.template(allocates=False)
def gym_learn_primitive(rule, q_rows, rows, n, action, reward, bootstrap, ep, n_cells, scratch):
    """:func:`learn_primitive` for one primitive step of a Gymnasium episode; ``rows`` is
    ``(idx, idx_next, starts)``, ``scratch`` ``(gains, q_now, q_next)``."""  # pragma: no cover
    idx, idx_next, starts = rows
    gains, q_now, q_next = scratch
    learn_primitive(
        rule, q_rows, idx, idx_next, starts, n, action, reward, bootstrap, ep, n_cells, gains, q_now, q_next
    )  # fmt: skip


def gym_kernels(knn: bool) -> dict[str, Any]:
    """The compiled pieces of the Gymnasium loop (they depend on no plant), with the
    ``locate`` of the compiled loop's variant: the k-NN search only when ``knn``, k > 1."""
    return compiled.specialise(
        [
            choose_sample_time,
            end_episode,
            gym_observe,
            gym_choose,
            gym_learn_primitive,
        ],
        {"locate": LOCATE_BINDINGS[bool(knn)]},
        f"gym_{'knn' if knn else 'nearest'}",
    )
