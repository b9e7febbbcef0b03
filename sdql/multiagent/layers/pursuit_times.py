"""The supervisor's pursuit prediction for many (agent, goal) pairs in one compiled loop.

The supervisor predicts an agent's time to a goal by flying the fallback pursuit law on
the agent's learned dynamics (:func:`sdql.multiagent.simulate.simulate` with
:func:`~sdql.multiagent.simulate.pursuit`, ``stop_at_arrival=True`` and the plant as its
own model). :func:`pursuit_times` gives exactly those numbers, bit for bit: the same
compiled plant, hold, heading command, goal box and stop rule, in the same order and the
same float arithmetic, with the sample loop and the controller compiled too.

Why it exists: simulate costs about 2 ms a pair in Python, and the supervisor's matrix
of predicted times at 10⁴ agents has of the order of 10⁶ pairs. The loop is one
template (see :mod:`sdql.compiled`) specialised per plant, so each plant compiles it
once per machine and the disk cache serves every later process. With ``stop="inside"``
most of the time goes to the coasts that predict the rest point (10 τ_V of RK4 steps
each, already compiled in simulate), so the gain there is smaller than with ``"entry"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sdql import _validate, compiled
from sdql.integrate import DEFAULT_STEP, advance_inplace, work_array
from sdql.multiagent.simulate import HEADING_CHANGES, STOPS, _goal_task
from sdql.systems import SpeedHeadingRobotParams
from sdql.tasks.base import BOUNDARY, GOAL, samples_within
from sdql.tasks.navigation import _GX, _GY, goal_evaluate, heading_command, wrap_angle

# Indices of the plant state and parameters the loop reads (the speed-and-heading robot).
_X, _Y, _SPEED, _PSI = 0, 1, 2, 3
_TAU_SPEED = 1


@compiled.template(allocates=False, inline=True)
def pursuit_action(x, y, psi, gx, gy, changes):  # pragma: no cover - compiled
    """The pursuit law: the first change whose heading points nearest the goal.

    The first index wins a tie, and a NaN error is the minimum once met, as in
    ``np.argmin`` over the errors (simulate's controller).
    """
    bearing = math.atan2(gy - y, gx - x)
    best = 0
    best_error = abs(wrap_angle(psi + changes[0] - bearing))
    for j in range(1, changes.shape[0]):
        if math.isnan(best_error):
            break
        error = abs(wrap_angle(psi + changes[j] - bearing))
        if math.isnan(error) or error < best_error:
            best = j
            best_error = error
    return best


@compiled.template(allocates=False, inline=True)
def within_coast(state, gx, gy, goal_tolerance, tau_speed):  # pragma: no cover - compiled
    """simulate's ``_within_coast``: the goal box lies within ``|V|·τ_V`` (with its slack).

    numba's ``math.hypot`` is the C library's and Python's its own, which may differ in
    the last bit; that changes nothing. Only a point within the slack of the bound (1%
    and 1 µm beyond the coasting distance) could be judged differently, and from there
    the coast cannot reach the box, so :func:`rests_inside` is False either way.
    """
    dx = max(abs(state[_X] - gx) - goal_tolerance, 0.0)
    dy = max(abs(state[_Y] - gy) - goal_tolerance, 0.0)
    return math.hypot(dx, dy) <= abs(state[_SPEED]) * tau_speed * 1.01 + 1e-6


@compiled.template(allocates=False, inline=True)
def rests_inside(state, u, params, tp, h, coast, stop_u, work):  # pragma: no cover - compiled
    """simulate's ``rests_inside``: a copy of the state, commanded V_c = 0 and the held
    heading, coasts for 10 τ_V and ends in the goal box."""
    for j in range(state.shape[0]):
        coast[j] = state[j]
    stop_u[0] = 0.0
    stop_u[1] = u[1]
    advance_inplace(coast, stop_u, params, 10.0 * params[_TAU_SPEED], h, work)
    _, status = goal_evaluate(coast, tp)
    return status == GOAL


@compiled.template(allocates=False)
def pursuit_loop(
    starts, goals, changes, n_samples, inside, params, tp, sample_time, h, goal_tolerance,
    arena, state, ctrl, u, coast, stop_u, work, out,
):  # fmt: skip  # pragma: no cover - compiled
    """``out[i]``: simulate's time to goal of pair i (inf if it never arrives).

    The steps follow simulate's loop one for one; with ``stop_at_arrival`` the loop
    ends at the arrival, so the stop simulate commands from the arrival on never
    applies here, and only the ``"inside"`` rule (``inside``) can stop an agent early.
    """
    tau_speed = params[_TAU_SPEED]
    for i in range(starts.shape[0]):
        gx = goals[i, 0]
        gy = goals[i, 1]
        # Only the goal entries of the task array depend on the pair.
        tp[_GX] = gx
        tp[_GY] = gy
        for j in range(state.shape[0]):
            state[j] = 0.0
        state[_X] = starts[i, 0]
        state[_Y] = starts[i, 1]
        state[_PSI] = math.radians(starts[i, 2])
        ctrl[0] = state[_PSI]
        u[0] = 0.0
        u[1] = state[_PSI]
        stopped = False
        arrival = math.inf
        for k in range(n_samples):
            if (
                not stopped
                and inside
                and within_coast(state, gx, gy, goal_tolerance, tau_speed)
                and rests_inside(state, u, params, tp, h, coast, stop_u, work)
            ):
                stopped = True
            if stopped:
                u[0] = 0.0
                u[1] = ctrl[0]
            else:
                psi = wrap_angle(state[_PSI])
                action = pursuit_action(state[_X], state[_Y], psi, gx, gy, changes)
                heading_command(action, state, ctrl, tp, u)
            advance_inplace(state, u, params, sample_time, h, work)
            _, status = goal_evaluate(state, tp)
            if status == GOAL:
                arrival = (k + 1) * sample_time
                break
            if status == BOUNDARY or abs(state[_X]) > arena or abs(state[_Y]) > arena:
                break
        out[i] = arrival


def _loop(plant: SpeedHeadingRobotParams) -> Any:
    """:func:`pursuit_loop` compiled (and cached) for ``plant``'s dynamics."""
    derivative = plant.derivative
    label = f"{type(plant).__name__}_{derivative.__name__}"
    return compiled.specialise([pursuit_loop], {"derivative": derivative}, label)["pursuit_loop"]


def _pairs(name: str, value: Any, columns: int, rows: int | None) -> np.ndarray:
    """``value`` as a C-contiguous float64 array of shape (rows, columns), finite; a
    one-line ValueError naming ``name`` otherwise."""
    array = np.ascontiguousarray(value, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != columns or (rows is not None and len(array) != rows):
        want = f"({'n' if rows is None else rows}, {columns})"
        raise ValueError(f"{name} must have shape {want}, got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite, got a NaN or infinite entry")
    return array


def _check_goals(goals: np.ndarray, goal_tolerance: float, arena: float) -> None:
    """What the navigation task refuses of a goal in simulate, for every goal at once: a
    goal outside the arena, or a box that leaves no start in it."""
    outside = np.flatnonzero((np.abs(goals) > arena).any(axis=1))
    if outside.size:
        i = int(outside[0])
        raise ValueError(f"goals[{i}] must lie inside the arena ±{arena:g} m, got {list(goals[i])}")
    low = np.clip(goals - goal_tolerance, -arena, arena)
    high = np.clip(goals + goal_tolerance, -arena, arena)
    overlap = np.prod(np.maximum(high - low, 0.0), axis=1)
    covered = np.flatnonzero((2.0 * arena) ** 2 - overlap <= 0.0)
    if covered.size:
        i = int(covered[0])
        raise ValueError(
            f"goals[{i}]: its box ±{goal_tolerance:g} m covers the whole arena ±{arena:g} m"
        )


def pursuit_times(
    plant: SpeedHeadingRobotParams,
    starts: np.ndarray,
    goals: np.ndarray,
    sample_time: float,
    time_limit: float = 30.0,
    goal_tolerance: float = 1.0,
    arena: float = 10.0,
    stop: str = "inside",
) -> np.ndarray:
    """Predicted time to goal of each pair (``starts[i]``, ``goals[i]``) under pursuit.

    Parameters
    ----------
    plant : SpeedHeadingRobotParams
        The agent's (learned) dynamics, heading order 1 or 2; also the model that
        predicts the rest point of ``stop="inside"``.
    starts : array_like, shape (n, 3)
        Start of each pair: x m, y m, ψ deg, at rest.
    goals : array_like, shape (n, 2)
        Goal (x, y) in m of each pair, inside the arena.
    sample_time, time_limit, goal_tolerance, arena, stop
        As in :func:`~sdql.multiagent.simulate.simulate`.

    Returns
    -------
    numpy.ndarray, shape (n,)
        ``simulate(plant, starts[i], goals[i], sample_time, pursuit(goals[i]), time_limit,
        goal_tolerance, arena, stop_at_arrival=True, stop=stop).time_to_goal`` for each
        i, bit for bit: the first sample time in the goal box in s, inf if none.
    """
    _validate.one_of("stop", stop, STOPS)
    if not isinstance(plant, SpeedHeadingRobotParams):
        raise ValueError(f"plant must be a SpeedHeadingRobotParams, got {type(plant).__name__}")
    sample_time = _validate.positive("sample_time", sample_time)
    starts = _pairs("starts", starts, 3, None)
    goals = _pairs("goals", goals, 2, len(starts))
    out = np.full(len(starts), math.inf)
    if len(starts) == 0:
        return out
    # The task validates time_limit, goal_tolerance and arena as simulate's does.
    first = (float(goals[0, 0]), float(goals[0, 1]))
    task = _goal_task(plant, first, goal_tolerance, arena, time_limit)
    _check_goals(goals, task.goal_tolerance, task.arena)
    n_states = len(plant.state_names)
    _loop(plant)(
        starts,
        goals,
        np.array(HEADING_CHANGES),
        samples_within(time_limit, sample_time),
        stop == "inside",
        plant.as_array(),
        task.as_array(),
        sample_time,
        DEFAULT_STEP,
        task.goal_tolerance,
        task.arena,
        np.zeros(n_states),
        np.zeros(1),
        np.zeros(2),
        np.zeros(n_states),
        np.zeros(2),
        work_array(n_states),
        out,
    )
    return out
