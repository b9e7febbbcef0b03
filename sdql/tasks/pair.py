"""The layer compiled per plant and task: one reset and one step, as two C callbacks.

A plant under a task takes two functions: :func:`pair_start` (an initial state from
the task's draws, and its observation) and :func:`pair_step` (command, hold T, score,
observe). :func:`pair_for` compiles them for one (plant, task, hold) as C callbacks
(:class:`~sdql.compiled.Callback`), and :func:`pair_addresses` gives their addresses.
Every compiled driver of a pair calls them by address
(:func:`~sdql.compiled.call_address`): the training loop
(:mod:`sdql.learn.kernels`) and the vector environment (:mod:`sdql.envs.vector`) are
then one machine code for every pair, compiled once per machine, and a new pair
compiles only these two small functions.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numba import carray
from numba import types as nbtypes

from sdql import compiled
from sdql.integrate import advance_inplace, advance_rounded_inplace
from sdql.tasks.base import (
    compile_failure,
    problem_bindings,
    task_command,
    task_evaluate,
    task_observe,
    task_reset,
)

# The loop reaches a plant and a task only through two C callbacks, whose addresses
# the Problem record carries (see sdql.compiled.call_address): the loop itself is then
# the same machine code for every pair, compiled once per machine, and only these two
# small functions are compiled per pair. ``sizes`` holds the array lengths they need:
#: Entries of ``sizes``: states, inputs, controller memory (>= 1), observations,
#: initial-state draws, task parameters, plant parameters.
N_SIZES = 7

# The hold of T the step callback runs: advance_inplace, or the rounded hold.
plant_hold = compiled.unbound("plant_hold")
# The plant's number of states, bound per pair to a constant (:func:`state_count`), so
# the step callback's state arrays have a length known when it compiles: the RK4 loops
# over the states are then unrolled, with no checks of the length at run time.
pair_n_states = compiled.unbound("pair_n_states")


@functools.cache
def state_count(n_states: int) -> Any:
    """A compiled function of no arguments that returns ``n_states`` (one per count, so
    a pair's specialisation is made once per process)."""

    def n_states_constant():  # pragma: no cover - compiled
        return n_states

    return compiled.kernel(inline=True)(n_states_constant)


_F = nbtypes.float64[::1]
_I = nbtypes.int64[::1]
#: ``pair_start(sizes, uniforms, tp, state, prev_state, ctrl, obs, T)``.
PAIR_START_SIGNATURE = compiled.c_signature(_I, _F, _F, _F, _F, _F, _F, nbtypes.float64)
#: ``pair_step(action, T, h, sizes, state, prev_state, ctrl, u, tp, params, obs, work, out)``.
PAIR_STEP_SIGNATURE = compiled.c_signature(
    nbtypes.int64,
    nbtypes.float64,
    nbtypes.float64,
    _I,
    _F,
    _F,
    _F,
    _F,
    _F,
    _F,
    _F,
    nbtypes.float64[:, ::1],
    _F,
)


@compiled.template(allocates=False)
def pair_start(sizes_p, uniforms_p, tp_p, state_p, prev_p, ctrl_p, obs_p, sample_time):
    """An episode's initial state (``task_reset``) and its observation; returns 0."""  # pragma: no cover
    sizes = carray(sizes_p, N_SIZES)
    state = carray(state_p, sizes[0])
    prev_state = carray(prev_p, sizes[0])
    ctrl = carray(ctrl_p, sizes[2])
    obs = carray(obs_p, sizes[3])
    uniforms = carray(uniforms_p, sizes[4])
    tp = carray(tp_p, sizes[5])
    task_reset(uniforms, tp, state, ctrl)
    for i in range(sizes[0]):
        prev_state[i] = state[i]
    task_observe(state, prev_state, ctrl, sample_time, tp, obs)
    return 0


@compiled.template(allocates=False)
def pair_step(
    action,
    sample_time,
    h,
    sizes_p,
    state_p,
    prev_p,
    ctrl_p,
    u_p,
    tp_p,
    params_p,
    obs_p,
    work_p,
    out_p,
):
    """One decision: command, hold T, score and observe. ``prev_state`` receives the
    state before the hold, ``out`` the constant reward r_c and the RK4 steps; returns
    the status."""  # pragma: no cover - compiled
    sizes = carray(sizes_p, N_SIZES)
    n_states = pair_n_states()  # = sizes[0], known when the pair compiles
    state = carray(state_p, n_states)
    prev_state = carray(prev_p, n_states)
    ctrl = carray(ctrl_p, sizes[2])
    u = carray(u_p, sizes[1])
    obs = carray(obs_p, sizes[3])
    tp = carray(tp_p, sizes[5])
    params = carray(params_p, sizes[6])
    work = carray(work_p, (5, n_states))
    out = carray(out_p, 2)
    task_command(action, state, ctrl, tp, u)
    for i in range(n_states):
        prev_state[i] = state[i]
    out[1] = plant_hold(state, u, params, sample_time, h, work)
    r_c, status = task_evaluate(state, tp)
    out[0] = r_c
    task_observe(state, prev_state, ctrl, sample_time, tp, obs)
    return status


#: The hold of T by ``learning.hold`` (see :mod:`sdql.integrate`).
HOLD_TEMPLATES = {"exact": advance_inplace, "rounded": advance_rounded_inplace}


def pair_for(plant: Any, task: Any, hold: str = "exact") -> dict[str, compiled.Callback]:
    """``pair_start`` and ``pair_step`` compiled for one plant, task and hold, as C
    callbacks whose addresses go into the :class:`~sdql.learn.records.Problem` record."""
    label, bindings = problem_bindings(plant, task)
    return compiled.specialise(
        [pair_start, pair_step],
        {
            "plant_hold": HOLD_TEMPLATES[hold],
            "pair_n_states": state_count(len(plant.state_names)),
            **bindings,  # a twin's own hold wins
        },
        f"{label}_{hold}",
        signatures={"pair_start": PAIR_START_SIGNATURE, "pair_step": PAIR_STEP_SIGNATURE},
    )


def sizes_of(plant: Any, task: Any) -> np.ndarray:
    """The ``sizes`` the callbacks read (see :data:`N_SIZES`), for ``plant`` and ``task``."""
    return np.array(
        [
            len(plant.state_names),
            len(plant.input_names),
            max(int(task.n_ctrl), 1),
            int(task.n_obs),
            int(task.n_uniforms),
            task.as_array().shape[0],
            plant.as_array().shape[0],
        ],
        dtype=np.int64,
    )


def pair_addresses(plant: Any, task: Any, hold: str = "exact") -> tuple[int, int]:
    """The addresses of :func:`pair_for`'s callbacks, compiled or loaded on first use; a
    numba failure names the user function it came from
    (:func:`~sdql.tasks.base.compile_failure`)."""
    from numba.core.errors import NumbaError

    pair = pair_for(plant, task, hold)
    try:
        return pair["pair_start"].address, pair["pair_step"].address
    except NumbaError as error:
        raise compile_failure(plant, task, error) from error
