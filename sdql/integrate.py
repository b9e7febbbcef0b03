"""Fixed-step RK4 and the sampled-data hold (Eq. 2.10–2.15).

A sampled-data controller holds its input for one sample time T. :func:`advance`
integrates the plant over exactly T with equal RK4 steps no longer than h
(to a relative 1e-9, the slack that keeps float round-off from adding a step):
``n = ceil(T/h)`` steps of ``T/n``. A T shorter than h is one step of T, and a T that
is not a multiple of h is split into equal steps that sum to T, so the simulated time
never drifts from the sample clock.

The compiled functions are templates (see :mod:`sdql.compiled`) that call the plant
through the global ``derivative``; :func:`hold_for` specialises them for one plant, and
the training loop compiles them into its own specialisation, so every plant shares this
one integrator. They write into a caller-owned ``work`` array of shape
``(5, n_states)`` and allocate nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from sdql import _validate, compiled
from sdql.systems.base import Plant

#: Default integration step h in s (dissertation §3.4.1).
DEFAULT_STEP = 0.01

# Relative slack when counting steps, so T = 0.07 with h = 0.01 is 7 steps and not 8
# because 0.07 / 0.01 evaluates to 7.000000000000001 in floating point.
_STEP_SLACK = 1e-9


#: RK4 is stable for a real eigenvalue λ while h|λ| is below this: the real root of
#: |1 + z + z²/2 + z³/6 + z⁴/24| = 1 on the negative axis.
RK4_STABILITY_LIMIT = 2.785293563405282

# The plant's compiled ``f(state, u, params, out)``, bound per plant by specialisation.
derivative = compiled.unbound("derivative")


def check_step(
    plant: Plant,
    sample_times: Sequence[float],
    h: float,
    hold: str = "exact",
    name: str = "learning.h",
) -> None:
    """Refuse an RK4 step that the plant's fastest mode makes unstable.

    Past the limit the integration does not fail: it grows by orders of magnitude each
    step and gives finite, meaningless states (a heading of 10⁶ rad within one sample),
    which no boundary check would flag. Plants without a ``fastest_rate`` (the
    cart-pole, whose rate depends on the force) are not checked.
    """
    rate = getattr(plant, "fastest_rate", None)
    if rate is None:
        return
    step = h if hold == "rounded" else max(t / substeps(t, h) for t in sample_times)
    if step * rate > RK4_STABILITY_LIMIT:
        raise ValueError(
            f"{name} must be <= {RK4_STABILITY_LIMIT / rate:.3g} s for this plant, got "
            f"RK4 steps of {step:g} s: its fastest mode has rate {rate:g} 1/s and RK4 "
            f"diverges once step × rate > {RK4_STABILITY_LIMIT:.4g}"
        )


@compiled.kernel(cache=True, inline=True)
def substeps(sample_time, h):  # pragma: no cover - compiled
    """Number of equal RK4 steps of at most ``h`` covering ``sample_time``."""
    n = math.ceil(sample_time / h * (1.0 - _STEP_SLACK))
    return max(n, 1)


@compiled.template(allocates=False, inline=True)
def rk4_step(state, u, params, dt, work):
    """One classical RK4 step of length ``dt`` in place (Eq. 2.11–2.15)."""  # pragma: no cover
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    probe = work[4]
    n = state.shape[0]
    derivative(state, u, params, k1)
    half = 0.5 * dt
    for i in range(n):
        probe[i] = state[i] + half * k1[i]
    derivative(probe, u, params, k2)
    for i in range(n):
        probe[i] = state[i] + half * k2[i]
    derivative(probe, u, params, k3)
    for i in range(n):
        probe[i] = state[i] + dt * k3[i]
    derivative(probe, u, params, k4)
    sixth = dt / 6.0
    for i in range(n):
        state[i] += sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@compiled.template(allocates=False, inline=True)
def advance_inplace(state, u, params, sample_time, h, work):
    """Hold ``u`` for ``sample_time`` seconds, integrating ``state`` in place.

    Returns the number of RK4 steps taken.
    """  # pragma: no cover - compiled
    n = substeps(sample_time, h)
    dt = sample_time / n
    for _ in range(n):
        rk4_step(state, u, params, dt, work)
    return n


@compiled.template(allocates=False)
def advance_rounded_inplace(state, u, params, sample_time, h, work):
    """A fixed-step simulator's hold: ``round(T/h)`` whole steps of ``h``, none when T < h/2.

    Not sdql's integrator: it reproduces how a simulation with a fixed step h treats a
    sample time that is not a multiple of h, to test whether that explains the failures
    of FODL below T ≈ 0.007 s reported in the dissertation (§4.4, Table 4.10).
    Returns the number of steps taken.
    """  # pragma: no cover - compiled
    n = math.floor(sample_time / h + 0.5)
    for _ in range(n):
        rk4_step(state, u, params, h, work)
    return n


def plant_kernels(plant: Plant) -> dict[str, Any]:
    """:func:`rk4_step`, :func:`advance_inplace` and :func:`advance_rounded_inplace`
    compiled (and cached) for ``plant``, by name."""
    return compiled.specialise(
        [rk4_step, advance_inplace, advance_rounded_inplace],
        {"derivative": plant.derivative},
        type(plant).__name__,
    )


def hold_for(plant: Plant) -> Any:
    """:func:`advance_inplace` compiled for ``plant``: ``(state, u, params, T, h, work) -> n``."""
    return plant_kernels(plant)["advance_inplace"]


def work_array(n_states: int) -> np.ndarray:
    """Scratch space for :func:`advance_inplace`: five rows of ``n_states``."""
    return np.empty((5, n_states), dtype=np.float64)


def step_plan(sample_time: float, h: float = DEFAULT_STEP) -> tuple[int, float]:
    """Return ``(n, dt)``: the number and length of the RK4 steps covering ``sample_time``.

    >>> step_plan(0.07)
    (7, 0.01)
    >>> step_plan(0.015)
    (2, 0.0075)
    """
    t = _validate.positive("sample_time", sample_time)
    step = _validate.positive("h", h)
    n = int(substeps(t, step))
    return n, t / n


def advance(
    plant: Plant,
    state: np.ndarray,
    action: np.ndarray | float,
    sample_time: float,
    h: float = DEFAULT_STEP,
) -> np.ndarray:
    """Return the plant state after holding ``action`` for ``sample_time`` seconds.

    Parameters
    ----------
    plant : Plant
        Any parameter dataclass of :mod:`sdql.systems`.
    state : array_like
        Current state, in ``plant.state_names`` order.
    action : array_like or float
        Plant input held constant over the sample, in ``plant.input_names`` order.
    sample_time : float
        Sample time T in s (> 0).
    h : float
        Largest RK4 step in s (> 0), 0.01 by default.

    Returns
    -------
    numpy.ndarray
        The new state; the input ``state`` is not modified.
    """
    _validate.positive("sample_time", sample_time)
    _validate.positive("h", h)
    x = np.array(state, dtype=np.float64, copy=True)
    u = np.atleast_1d(np.array(action, dtype=np.float64))
    if x.ndim != 1 or u.ndim != 1:
        raise ValueError(
            f"state and action must be one-dimensional, got shapes {x.shape} and {u.shape}"
        )
    expected = len(plant.state_names)
    if x.shape[0] != expected:
        raise ValueError(
            f"state must have {expected} entries {plant.state_names}, got {x.shape[0]}"
        )
    if u.shape[0] != len(plant.input_names):
        raise ValueError(
            f"action must have {len(plant.input_names)} entries {plant.input_names}, "
            f"got {u.shape[0]}"
        )
    hold_for(plant)(x, u, plant.as_array(), float(sample_time), float(h), work_array(expected))
    return x
