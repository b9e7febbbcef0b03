"""Closed-form step responses: first order (Eq. 4.13) and second order (Eq. 4.40–4.43).

FODL and SODL (Alg. 4.1–4.4) predict the state one sample time ahead with the command
held, from the exact solution of the model ODE rather than by integrating it. This
module holds those solutions twice: as compiled scalar kernels that the learning loops
call from numba code, and as broadcasting NumPy functions that check their inputs.

The dissertation gives the second-order response as four formulas, one per damping
case (Eq. 4.40–4.43, derived in Appendix B). Evaluated as printed they misbehave at
the case boundaries: Eq. 4.41 divides ṡ(0) by ζω_n (undefined at ζ = 0 although the
limit is finite), and Eq. 4.43 divides by z₂ − z₁ = 2ω_n√(ζ² − 1), which goes to zero
as ζ → 1⁺ while the numerator cancels. So :func:`second_order_scalar` evaluates the one
state-transition matrix e^{At} that all four formulas are cases of, written so that it
is continuous in ζ and free of cancellation and overflow (see its Notes).

Printed typo: the e^{−z₂t} coefficient of Eq. 4.43 (and of Eq. B.55–B.58 and B.66)
reads ``(2ζω_n + z₂) s(0)``; it must be ``(2ζω_n − z₂) s(0) = z₁ s(0)``. As printed,
s(0) ≠ s₀ whenever s₀ ≠ 0 (``tests/test_response.py`` checks both forms).
"""

from __future__ import annotations

import math
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike

from sdql import _validate, compiled

__all__ = ["first_order", "first_order_scalar", "second_order", "second_order_scalar"]


# --------------------------------------------------------------------------------------
# Compiled scalar kernels
# --------------------------------------------------------------------------------------


@compiled.kernel(cache=True, inline=True)
def first_order_scalar(s0, s_c, t, tau):  # pragma: no cover - compiled
    """Eq. 4.13: s(t) = s_c + (s0 − s_c) e^{−t/τ}.

    No input checks: callers pass t >= 0 and τ > 0 (see :func:`first_order`).
    """
    return s_c + (s0 - s_c) * math.exp(-t / tau)


@compiled.kernel(cache=True)
def _decay_terms(t, omega_n, zeta):  # pragma: no cover - compiled
    """Return ``(E·C, E·S)``, the two scalars that make up e^{At} (Notes of second_order).

    E = e^{−ζω_n t}; C and S are cos and sin/ω_d (ζ < 1), 1 and t (ζ = 1), or cosh and
    sinh/ω_h (ζ > 1).
    """
    if zeta <= 1.0:
        # (1 − ζ)(1 + ζ) rather than 1 − ζ²: 1 − ζ is exact near ζ = 1, where ζ² would
        # round away most of the digits of a small ω_d.
        omega_d = omega_n * math.sqrt(1.0 - zeta) * math.sqrt(1.0 + zeta)
        decay = math.exp(-zeta * omega_n * t)
        if decay == 0.0:
            # Fully decayed. Return before the phase: ω_d t can overflow where ζω_n t
            # has not (a tiny ζ, a huge t), and 0·cos(inf) would be NaN.
            return 0.0, 0.0
        if omega_d == 0.0:
            # ζ = 1 exactly: the critically damped limit, C = 1 and S = t (Eq. 4.42).
            return decay, decay * t
        phase = omega_d * t
        return decay * math.cos(phase), decay * (math.sin(phase) / omega_d)
    # Overdamped: e^{−ζωt}·cosh(ω_h t) and e^{−ζωt}·sinh(ω_h t)/ω_h written with the two
    # real poles −z₁, −z₂ so that neither cosh overflows at large t (e.g. ω_h t > 710)
    # nor sinh(ω_h t)/ω_h loses its digits as ω_h → 0.
    root = math.sqrt(zeta - 1.0) * math.sqrt(zeta + 1.0)  # √(ζ² − 1) without ζ² overflow
    omega_h = omega_n * root
    # z₁ = ω(ζ − √(ζ² − 1)) cancels for large ζ; the conjugate form keeps every digit.
    z1 = omega_n / (zeta + root)
    z2 = zeta * omega_n + omega_h
    slow = math.exp(-z1 * t)
    if omega_h == 0.0:  # only for a subnormal ω_n; the ζ = 1 limit again
        return slow, slow * t
    ec = 0.5 * (slow + math.exp(-z2 * t))
    # (e^{−z₁t} − e^{−z₂t})/(2ω_h) = e^{−z₁t}(1 − e^{−2ω_h t})/(2ω_h); expm1 keeps the
    # bracket accurate when 2ω_h t is tiny, where it tends to t (the ζ = 1 value).
    es = slow * (-math.expm1(-2.0 * omega_h * t)) / (2.0 * omega_h)
    return ec, es


@compiled.kernel(cache=True)
def second_order_scalar(s0, sdot0, s_c, t, omega_n, zeta):  # pragma: no cover - compiled
    """Step response of Eq. 4.15 after t: ``(s(t), ṡ(t))`` for every ζ >= 0.

    Solves s̈ + 2ζω_n ṡ + ω_n² s = ω_n² s_c from s(0) = s0, ṡ(0) = sdot0 with s_c held.
    No input checks: callers pass t >= 0, ω_n > 0 and ζ >= 0, all finite (see
    :func:`second_order`, whose Notes give the formulation).
    """
    e0 = s0 - s_c
    ec, es = _decay_terms(t, omega_n, zeta)
    zeta_omega = zeta * omega_n
    e = ec * e0 + es * (sdot0 + zeta_omega * e0)
    edot = ec * sdot0 - es * (omega_n * omega_n * e0 + zeta_omega * sdot0)
    return s_c + e, edot


# --------------------------------------------------------------------------------------
# NumPy-facing loops (no checks; the public functions check and broadcast first)
# --------------------------------------------------------------------------------------
# Plain compiled loops over flat arrays, not numba (g)ufuncs: a ``guvectorize`` with
# ``cache=True`` files its loop wrapper in a cache entry of its own that calls the
# kernel's entry by a symbol name numbered per process. A process that compiled the
# kernel itself while another process cached the wrapper (two pool workers building it
# at once) looked the wrapper up under its own number, got a null address and
# crashed with SIGSEGV; having saved its kernel beside the other's wrapper, it left
# that pair to crash every later process too (numba issue #10128). Each function
# here is one self-contained cache entry, which no other entry calls by name.


@compiled.kernel(cache=True)
def _first_order_flat(s0, s_c, t, tau, s):  # pragma: no cover - compiled
    for i in range(s.shape[0]):
        s[i] = first_order_scalar(s0[i], s_c[i], t[i], tau[i])


@compiled.kernel(cache=True)
def _second_order_flat(s0, sdot0, s_c, t, omega_n, zeta, s, sdot):  # pragma: no cover
    # s and ṡ come out of the same e^{At}: computing them together halves the work.
    for i in range(s.shape[0]):
        s[i], sdot[i] = second_order_scalar(s0[i], sdot0[i], s_c[i], t[i], omega_n[i], zeta[i])


def _flat(arrays: tuple[np.ndarray, ...]) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """The broadcast shape of ``arrays`` and each of them broadcast to it, flat and
    C-contiguous (``ValueError`` when the shapes do not broadcast)."""
    broadcast = np.broadcast_arrays(*arrays)
    shape = broadcast[0].shape
    return shape, [np.ascontiguousarray(a).reshape(-1) for a in broadcast]


# --------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------

_SCALAR_CHECKS = {
    "finite": _validate.finite,
    "non_negative": _validate.non_negative,
    "positive": _validate.positive,
}


def _checked(name: str, value: Any, rule: str = "finite") -> np.ndarray:
    """Return ``value`` as a float64 array, or raise ValueError naming ``name``.

    ``rule`` is ``"finite"``, ``"non_negative"`` (finite, >= 0) or ``"positive"``
    (finite, > 0); NaN and ±inf always fail. A scalar goes through :mod:`sdql._validate`,
    so its message is the one every other parameter check gives; an array reports its
    first bad entry and where it is.
    """
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":  # bools, complex, strings and objects are not reals
        raise ValueError(f"{name} must be a real number or an array of them, got {value!r}")
    array = array.astype(np.float64, copy=False)
    if array.ndim == 0:
        _SCALAR_CHECKS[rule](name, float(array))
        return array
    if not np.all(np.isfinite(array)):
        _raise_at(name, "be finite", array, ~np.isfinite(array))
    if rule == "positive" and not np.all(array > 0.0):
        _raise_at(name, "be > 0", array, ~(array > 0.0))
    if rule == "non_negative" and not np.all(array >= 0.0):
        _raise_at(name, "be >= 0", array, ~(array >= 0.0))
    return array


def _raise_at(name: str, requirement: str, array: np.ndarray, bad: np.ndarray) -> NoReturn:
    index = tuple(int(i) for i in np.argwhere(bad)[0])
    raise ValueError(f"{name} must {requirement}, got {float(array[index])!r} at index {index}")


def _as_result(value: np.ndarray) -> Any:
    """A Python float for scalar inputs, the float64 array otherwise."""
    return float(value) if np.ndim(value) == 0 else value


# --------------------------------------------------------------------------------------
# Public functions
# --------------------------------------------------------------------------------------


def first_order(s0: ArrayLike, s_c: ArrayLike, t: ArrayLike, tau: ArrayLike) -> Any:
    r"""First-order step response after a hold of ``t`` (Eq. 4.13).

    Parameters
    ----------
    s0 : array_like
        State at the start of the hold, finite.
    s_c : array_like
        Commanded state, held constant, finite.
    t : array_like
        Time since the start of the hold in s, finite and >= 0 (the sample time T for
        an FODL prediction).
    tau : array_like
        Time constant τ in s, finite and > 0.

    Returns
    -------
    float or numpy.ndarray
        s(t), broadcast over the inputs: a float if every input is a scalar, else a
        float64 array of the broadcast shape.

    Raises
    ------
    ValueError
        If an input is not real, any entry is NaN or infinite, t < 0 or τ <= 0 (the
        message names the parameter), or the shapes do not broadcast.

    Notes
    -----
    The solution of τ ṡ + s = s_c from s(0) = s₀ (Eq. 4.11–4.13):

    .. math::

        s(t) = s_c + (s_0 - s_c)\, e^{-t/\tau}
             = s_0 e^{-t/\tau} + \left(1 - e^{-t/\tau}\right) s_c

    The first form is evaluated: a state at its command stays there exactly, and s(0)
    is s₀ up to the rounding of s_c + (s₀ − s_c). The compiled kernel :func:`first_order_scalar` computes one value without checks, for
    numba code.
    """
    args = (
        _checked("s0", s0),
        _checked("s_c", s_c),
        _checked("t", t, "non_negative"),
        _checked("tau", tau, "positive"),
    )
    shape, flat = _flat(args)
    s = np.empty(flat[0].shape[0])
    _first_order_flat(*flat, s)
    return _as_result(s.reshape(shape))


def second_order(
    s0: ArrayLike,
    sdot0: ArrayLike,
    s_c: ArrayLike,
    t: ArrayLike,
    omega_n: ArrayLike,
    zeta: ArrayLike,
) -> tuple[Any, Any]:
    r"""Second-order step response ``(s(t), ṡ(t))`` for every ζ >= 0 (Eq. 4.15, 4.40–4.43).

    Parameters
    ----------
    s0 : array_like
        State at the start of the hold, finite.
    sdot0 : array_like
        Its rate ṡ(0), finite.
    s_c : array_like
        Commanded state, held constant, finite.
    t : array_like
        Time since the start of the hold in s, finite and >= 0.
    omega_n : array_like
        Natural frequency ω_n in rad/s, finite and > 0.
    zeta : array_like
        Damping ratio ζ, finite and >= 0: 0 undamped, below 1 underdamped, 1 critically
        damped, above 1 overdamped, all by the same formula.

    Returns
    -------
    s, sdot : float or numpy.ndarray
        The state and its rate at ``t``, broadcast over the inputs: floats if every
        input is a scalar, else float64 arrays of the broadcast shape.

    Raises
    ------
    ValueError
        If an input is not real, any entry is NaN or infinite, t < 0, ω_n <= 0 or
        ζ < 0 (the message names the parameter), or the shapes do not broadcast.

    Notes
    -----
    With the error e = s − s_c the ODE s̈ + 2ζω_n ṡ + ω_n² s = ω_n² s_c (Eq. 4.15) is
    ẋ = A x for x = (e, ė), the state-space form of Eq. 4.18–4.25 shifted by the command:

    .. math::

        A = \begin{bmatrix} 0 & 1 \\ -\omega_n^2 & -2\zeta\omega_n \end{bmatrix}
          = -\zeta\omega_n I + N, \qquad
        N^2 = \omega_n^2 (\zeta^2 - 1)\, I .

    Because N² is a multiple of I, e^{Nt} = C(t) I + S(t) N, so
    e^{At} = E(t) [C(t) I + S(t) N] with E = e^{−ζω_n t}:

    .. math::

        e(t) &= E \left[ e_0\, C + (\dot e_0 + \zeta\omega_n e_0)\, S \right] \\
        \dot e(t) &= E \left[ \dot e_0\, C - (\omega_n^2 e_0 + \zeta\omega_n \dot e_0)\, S \right]

    where, with ω_d = ω_n√(1 − ζ²) and ω_h = ω_n√(ζ² − 1),

    .. math::

        (C, S) = \begin{cases}
            \left(\cos \omega_d t,\ \sin(\omega_d t)/\omega_d\right) & 0 \le \zeta < 1 \\
            (1,\ t) & \zeta = 1 \\
            \left(\cosh \omega_h t,\ \sinh(\omega_h t)/\omega_h\right) & \zeta > 1 .
        \end{cases}

    The three rows are one analytic function of ζ (C and S are power series in
    ω_n²(ζ² − 1) t²), so the response is continuous across ζ = 1 and ζ = 0. ζ = 0 gives
    Eq. 4.40, 0 < ζ < 1 Eq. 4.41, ζ = 1 Eq. 4.42 and ζ > 1 Eq. 4.43 (Appendix B, Eq.
    B.15, B.29, B.47 and B.66), the last with its typo corrected (see the module
    docstring).

    For ζ > 1 the products E·C and E·S are formed from the real poles −z₁ and −z₂,
    z₁ = ω_n/(ζ + √(ζ² − 1)) and z₂ = ζω_n + ω_h, so no cosh overflows and nothing
    cancels as ω_h → 0:

    .. math::

        E C = \tfrac12 \left(e^{-z_1 t} + e^{-z_2 t}\right), \qquad
        E S = e^{-z_1 t}\, \frac{-\operatorname{expm1}(-2\omega_h t)}{2\omega_h} .

    The compiled kernel :func:`second_order_scalar` computes one pair without checks,
    for numba code.
    """
    args = (
        _checked("s0", s0),
        _checked("sdot0", sdot0),
        _checked("s_c", s_c),
        _checked("t", t, "non_negative"),
        _checked("omega_n", omega_n, "positive"),
        _checked("zeta", zeta, "non_negative"),
    )
    shape, flat = _flat(args)
    s, sdot = np.empty(flat[0].shape[0]), np.empty(flat[0].shape[0])
    _second_order_flat(*flat, s, sdot)
    return _as_result(s.reshape(shape)), _as_result(sdot.reshape(shape))
