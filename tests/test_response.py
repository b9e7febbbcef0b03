"""Closed-form step responses against numerical references (Eq. 4.13, 4.40–4.43).

Two references: :func:`scipy.integrate.solve_ivp` (DOP853, rtol 1e-12, atol 1e-14) on
the ODE itself, and :func:`scipy.linalg.expm` of the augmented 3×3 matrix
[[A, B s_c], [0, 0]], which is exact up to round-off and about fifty times faster, so
the property tests use it.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit
from numpy.testing import assert_allclose, assert_array_equal
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from sdql.response import first_order, first_order_scalar, second_order, second_order_scalar

# Tolerances of the solve_ivp reference; the brief's bar for agreement is 1e-8.
IVP = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-14}
TOL = 1e-8

# The damping ratios where the dissertation's formulas change case (Eq. 4.39).
SPECIAL_ZETAS = (0.0, 1.0 - 1e-12, 1.0, 1.0 + 1e-12)


def _ivp_second(s0, sdot0, s_c, t, omega_n, zeta):
    """(s, ṡ) after t by integrating Eq. 4.18–4.19."""
    if t == 0.0:
        return s0, sdot0
    damping, stiffness = 2.0 * zeta * omega_n, omega_n * omega_n

    def rhs(_, x):
        return (x[1], -damping * x[1] - stiffness * (x[0] - s_c))

    sol = solve_ivp(rhs, (0.0, t), (s0, sdot0), **IVP)
    assert sol.success
    return sol.y[0, -1], sol.y[1, -1]


def _ivp_first(s0, s_c, t, tau):
    if t == 0.0:
        return s0
    sol = solve_ivp(lambda _, x: ((s_c - x[0]) / tau,), (0.0, t), (s0,), **IVP)
    assert sol.success
    return sol.y[0, -1]


def _expm_second(s0, sdot0, s_c, t, omega_n, zeta):
    """(s, ṡ) from e^{Mt} with M = [[A, B s_c], [0, 0]] acting on (s, ṡ, s_c)."""
    w2 = omega_n * omega_n
    m = np.array([[0.0, 1.0, 0.0], [-w2, -2.0 * zeta * omega_n, w2], [0.0, 0.0, 0.0]])
    x = expm(m * t) @ np.array([s0, sdot0, s_c])
    return x[0], x[1]


def _random_cases(n, seed, zeta=None):
    """n rows of (s0, ṡ0, s_c, t, ω_n, ζ): states in [−3, 3], t in [0, 2], ω_n in
    [0.5, 20], ζ in [0, 3] unless fixed."""
    rng = np.random.default_rng(seed)
    cases = np.empty((n, 6))
    cases[:, 0:3] = rng.uniform(-3.0, 3.0, (n, 3))
    cases[:, 3] = rng.uniform(0.0, 2.0, n)
    cases[:, 4] = rng.uniform(0.5, 20.0, n)
    cases[:, 5] = rng.uniform(0.0, 3.0, n) if zeta is None else zeta
    return cases


def _errors(cases, reference):
    """Largest |Δs| and |Δṡ| of the vectorised response against ``reference``."""
    s, sdot = second_order(*cases.T)
    ref = np.array([reference(*row) for row in cases])
    return np.max(np.abs(s - ref[:, 0])), np.max(np.abs(sdot - ref[:, 1]))


# --------------------------------------------------------------------------------------
# Second order against the numerical references
# --------------------------------------------------------------------------------------


def test_second_order_matches_solve_ivp_on_2000_random_cases():
    err_s, err_sdot = _errors(_random_cases(2000, seed=0), _ivp_second)
    assert err_s < TOL
    assert err_sdot < TOL


@pytest.mark.parametrize("zeta", SPECIAL_ZETAS, ids=["0", "1-1e-12", "1", "1+1e-12"])
def test_second_order_matches_solve_ivp_at_case_boundaries(zeta):
    err_s, err_sdot = _errors(_random_cases(100, seed=1, zeta=zeta), _ivp_second)
    assert err_s < TOL
    assert err_sdot < TOL


def test_second_order_matches_expm_on_2000_random_cases():
    cases = _random_cases(2000, seed=2)
    # A quarter at the case boundaries and their neighbours, the rest spread over [0, 3].
    cases[:500, 5] = np.resize([*SPECIAL_ZETAS, 1e-12, 1 - 1e-6, 1 + 1e-6, 1e-6], 500)
    err_s, err_sdot = _errors(cases, _expm_second)
    assert err_s < 1e-10
    assert err_sdot < 1e-10


@settings(max_examples=200, deadline=None)
@given(
    s0=st.floats(-10.0, 10.0),
    sdot0=st.floats(-10.0, 10.0),
    s_c=st.floats(-10.0, 10.0),
    t=st.floats(0.0, 5.0),
    omega_n=st.floats(0.05, 30.0),
    zeta=st.one_of(
        st.floats(0.0, 5.0),
        st.sampled_from(SPECIAL_ZETAS),
        st.floats(1.0 - 1e-6, 1.0 + 1e-6),
    ),
)
def test_second_order_matches_expm_property(s0, sdot0, s_c, t, omega_n, zeta):
    s, sdot = second_order(s0, sdot0, s_c, t, omega_n, zeta)
    ref_s, ref_sdot = _expm_second(s0, sdot0, s_c, t, omega_n, zeta)
    # Both sides round at the size of the initial error and rate, scaled by ω_n for ṡ.
    size = 1.0 + abs(s0 - s_c) + abs(sdot0) / omega_n
    assert abs(s - ref_s) <= 1e-10 * size
    assert abs(sdot - ref_sdot) <= 1e-10 * size * omega_n


@settings(max_examples=200, deadline=None)
@given(
    e0=st.floats(-1e3, 1e3),
    sdot0=st.floats(-1e3, 1e3),
    s_c=st.floats(-1e3, 1e3),
    t=st.one_of(st.floats(0.0, 1e3), st.sampled_from([0.0, 1e3])),
    omega_n=st.one_of(st.floats(1e-3, 1e3), st.sampled_from([1e-3, 1e3])),
    zeta=st.one_of(st.floats(0.0, 1e3), st.sampled_from([*SPECIAL_ZETAS, 1e3])),
)
def test_second_order_extreme_parameters_stay_finite_and_dissipative(
    e0, sdot0, s_c, t, omega_n, zeta
):
    s, sdot = second_order(s_c + e0, sdot0, s_c, t, omega_n, zeta)
    assert math.isfinite(s)
    assert math.isfinite(sdot)
    # d/dt (ė² + ω_n² e²) = −4ζω_n ė² <= 0: the energy can never grow, for any ζ >= 0.
    # The slack is the rounding of s_c + e (a few ulps of |s_c| + |e| in e, times ω_n)
    # and, for hypothesis's subnormal e0, the spacing of subnormals.
    amplitude0 = math.hypot(sdot0, omega_n * e0)
    amplitude = math.hypot(sdot, omega_n * (s - s_c))
    rounding = 8.0 * np.finfo(float).eps * omega_n * (abs(s_c) + abs(e0)) + 1e-300
    assert amplitude <= amplitude0 * (1.0 + 1e-12) + rounding


def test_overdamped_large_time_does_not_overflow():
    # ω_h t ≈ 1e7: e^{−ζωt}·cosh(ω_h t) evaluated as written is 0·inf = nan.
    s0, sdot0, s_c, t, omega_n, zeta = 1.0, 2.0, 0.0, 10.0, 1e3, 1e3
    omega_h = omega_n * math.sqrt(zeta**2 - 1.0)
    with np.errstate(over="ignore", invalid="ignore"):
        assert np.isnan(np.exp(-zeta * omega_n * t) * np.cosh(omega_h * t))
    s, sdot = second_order(s0, sdot0, s_c, t, omega_n, zeta)
    # Only the slow pole is left: e = A e^{−z₁t} with A = (ė₀ + z₂e₀)/(z₂ − z₁).
    z1 = omega_n / (zeta + math.sqrt(zeta**2 - 1.0))
    z2 = zeta * omega_n + omega_h
    amplitude = (sdot0 + z2 * (s0 - s_c)) / (z2 - z1)
    assert s == pytest.approx(s_c + amplitude * math.exp(-z1 * t), rel=1e-12)
    assert sdot == pytest.approx(-z1 * amplitude * math.exp(-z1 * t), rel=1e-9)


def test_second_order_at_zero_time_is_the_initial_state():
    for zeta in (*SPECIAL_ZETAS, 0.3, 2.0, 1e3):
        assert second_order(1.25, -0.5, 0.75, 0.0, 7.0, zeta) == (1.25, -0.5)


def test_command_at_rest_is_an_equilibrium():
    for zeta in (*SPECIAL_ZETAS, 0.3, 2.0):
        assert second_order(0.4, 0.0, 0.4, 1.7, 6.0, zeta) == (0.4, 0.0)


# --------------------------------------------------------------------------------------
# Continuity across ζ = 1 and ζ = 0
# --------------------------------------------------------------------------------------


def _at_zeta(cases, zeta):
    """Stacked (s, ṡ) of ``cases`` with their ζ column replaced by ``zeta``."""
    shifted = cases.copy()
    shifted[:, 5] = zeta
    return np.array(second_order(*shifted.T))


def _expm_at_zeta(cases, zeta):
    shifted = cases.copy()
    shifted[:, 5] = zeta
    return np.array([_expm_second(*row) for row in shifted]).T


@pytest.mark.parametrize("delta", [1e-12, 1e-9, 1e-6])
def test_continuous_across_critical_damping(delta):
    cases = _random_cases(500, seed=3)
    below, at, above = (_at_zeta(cases, zeta) for zeta in (1.0 - delta, 1.0, 1.0 + delta))
    scale = 1.0 + np.abs(at)
    # The response itself moves by O(δ) (times ω_n t-sized factors), so values 1e-6 apart
    # in ζ cannot agree to 1e-9. What continuity demands is that both branches leave ζ = 1
    # at the same rate: a jump or kink in either would leave a second difference of
    # order δ, where a smooth function leaves δ².
    assert np.max(np.abs(below - 2.0 * at + above) / scale) < 1e-9
    assert np.max(np.abs(above - at) / scale) < 100.0 * delta + 1e-12
    assert np.max(np.abs(below - at) / scale) < 100.0 * delta + 1e-12
    if delta <= 1e-12:
        assert np.max(np.abs(above - at) / scale) < 1e-9
        assert np.max(np.abs(below - at) / scale) < 1e-9
    # And each side is the right value, not merely close to its neighbour.
    for zeta in (1.0 - delta, 1.0 + delta):
        assert_allclose(_at_zeta(cases[:100], zeta), _expm_at_zeta(cases[:100], zeta), atol=1e-10)


def test_continuous_at_zero_damping():
    cases = _random_cases(500, seed=4)
    undamped = _at_zeta(cases, 0.0)
    barely = _at_zeta(cases, 1e-12)
    # Relative to the size of s and ṡ: ṡ reaches ~70 here, and ζ = 1e-12 really does move
    # it by ~ζω_n t·|ṡ| ≈ 3e-9 through e^{−ζω_n t}.
    assert np.max(np.abs(barely - undamped) / (1.0 + np.abs(undamped))) < 1e-9
    for zeta in (0.0, 1e-12, 1e-9, 1e-6):
        assert_allclose(_at_zeta(cases[:100], zeta), _expm_at_zeta(cases[:100], zeta), atol=1e-10)


# --------------------------------------------------------------------------------------
# The dissertation's four formulas (Eq. 4.40–4.43, Appendix B)
# --------------------------------------------------------------------------------------


def _eq_4_40(s0, sdot0, s_c, t, w):
    return s_c + sdot0 / w * np.sin(w * t) + (s0 - s_c) * np.cos(w * t)


def _eq_4_41(s0, sdot0, s_c, t, w, z):
    root = np.sqrt(1.0 - z * z)
    decay = np.exp(-z * w * t)
    return (
        s_c
        + z / root * decay * (s0 - s_c + sdot0 / (z * w)) * np.sin(w * t * root)
        + decay * (s0 - s_c) * np.cos(w * t * root)
    )


def _eq_4_42(s0, sdot0, s_c, t, w):
    return s_c + (s0 - s_c) * np.exp(-w * t) + (sdot0 + w * s0 - w * s_c) * t * np.exp(-w * t)


def _eq_4_43(s0, sdot0, s_c, t, w, z, *, as_printed=False):
    """Eq. 4.43; ``as_printed`` keeps the typo (2ζω_n + z₂) in the e^{−z₂t} term."""
    z1 = w * (z - np.sqrt(z * z - 1.0))
    z2 = w * (z + np.sqrt(z * z - 1.0))
    second = 2.0 * z * w + z2 if as_printed else 2.0 * z * w - z2
    return (
        s_c
        + (sdot0 + (2.0 * z * w - z1) * s0 - s_c * z2) / (z2 - z1) * np.exp(-z1 * t)
        - (sdot0 + second * s0 - s_c * z1) / (z2 - z1) * np.exp(-z2 * t)
    )


def test_undamped_is_eq_4_40():
    s0, sdot0, s_c, t, w, _ = _random_cases(1000, seed=5).T
    assert_allclose(
        second_order(s0, sdot0, s_c, t, w, 0.0)[0], _eq_4_40(s0, sdot0, s_c, t, w), atol=1e-13
    )


def test_underdamped_is_eq_4_41():
    s0, sdot0, s_c, t, w, _ = _random_cases(1000, seed=6).T
    z = np.random.default_rng(6).uniform(0.01, 0.99, t.size)
    assert_allclose(
        second_order(s0, sdot0, s_c, t, w, z)[0], _eq_4_41(s0, sdot0, s_c, t, w, z), atol=1e-12
    )


def test_critically_damped_is_eq_4_42():
    s0, sdot0, s_c, t, w, _ = _random_cases(1000, seed=7).T
    assert_allclose(
        second_order(s0, sdot0, s_c, t, w, 1.0)[0], _eq_4_42(s0, sdot0, s_c, t, w), atol=1e-14
    )


def test_overdamped_is_corrected_eq_4_43():
    s0, sdot0, s_c, t, w, _ = _random_cases(1000, seed=8).T
    z = np.random.default_rng(8).uniform(1.01, 3.0, t.size)
    assert_allclose(
        second_order(s0, sdot0, s_c, t, w, z)[0], _eq_4_43(s0, sdot0, s_c, t, w, z), atol=1e-12
    )


def test_printed_eq_4_43_misses_the_initial_state():
    # With (2ζω_n + z₂) the two coefficients sum to −2ζω_n s₀/(z₂ − z₁) − s_c, not s₀ − s_c.
    w, z = 10.0, 1.2
    assert _eq_4_43(1.0, 0.0, 0.0, 0.0, w, z, as_printed=True) != pytest.approx(1.0)
    assert _eq_4_43(1.0, 0.0, 0.0, 0.0, w, z) == pytest.approx(1.0)
    # The typo multiplies s₀, so the printed form is right when s₀ = 0.
    assert _eq_4_43(0.0, 0.5, 1.0, 0.3, w, z, as_printed=True) == pytest.approx(
        second_order(0.0, 0.5, 1.0, 0.3, w, z)[0], abs=1e-14
    )


# --------------------------------------------------------------------------------------
# First order (Eq. 4.13)
# --------------------------------------------------------------------------------------


def test_first_order_is_eq_4_13():
    rng = np.random.default_rng(9)
    s0, s_c = rng.uniform(-3.0, 3.0, (2, 1000))
    t = rng.uniform(0.0, 2.0, 1000)
    tau = rng.uniform(0.01, 5.0, 1000)
    decay = np.exp(-t / tau)
    assert_allclose(first_order(s0, s_c, t, tau), s0 * decay + (1.0 - decay) * s_c, atol=1e-14)
    # s_c + (s0 − s_c) at t = 0 is s0 up to the rounding of the subtraction and addition.
    assert first_order(0.3, -1.2, 0.0, 0.5) == pytest.approx(0.3, abs=1e-15)
    assert first_order(0.25, -1.5, 0.0, 0.5) == 0.25
    assert first_order(0.7, 0.7, 3.0, 0.5) == 0.7
    assert first_order(1.0, 0.0, 0.2, 0.2) == pytest.approx(math.exp(-1.0), rel=1e-15)


def test_first_order_matches_solve_ivp():
    rng = np.random.default_rng(10)
    s0, s_c = rng.uniform(-3.0, 3.0, (2, 300))
    t = rng.uniform(0.0, 2.0, 300)
    tau = rng.uniform(0.05, 5.0, 300)
    reference = np.array([_ivp_first(*row) for row in zip(s0, s_c, t, tau, strict=True)])
    assert np.max(np.abs(first_order(s0, s_c, t, tau) - reference)) < TOL


# --------------------------------------------------------------------------------------
# Broadcasting, return types and the compiled kernels
# --------------------------------------------------------------------------------------


def test_scalars_return_python_floats():
    assert type(first_order(1.0, 0.0, 0.5, 0.2)) is float
    s, sdot = second_order(1.0, 0.0, 0.0, 0.5, 6.0, 0.8)
    assert type(s) is float
    assert type(sdot) is float
    # Integers and zero-dimensional arrays count as scalars too.
    assert type(first_order(1, 0, 1, 1)) is float
    assert type(second_order(np.float64(1), 0, 0, np.array(0.5), 6, 1)[0]) is float


def test_arrays_broadcast():
    s0 = np.linspace(-1.0, 1.0, 3).reshape(3, 1)
    t = np.linspace(0.0, 1.0, 4)
    zeta = np.array([[0.0], [1.0], [2.5]])
    s, sdot = second_order(s0, 0.5, 0.25, t, [6.0, 7.0, 8.0, 9.0], zeta)
    assert s.shape == sdot.shape == (3, 4)
    assert s.dtype == sdot.dtype == np.float64
    for i in range(3):
        for j in range(4):
            expected = second_order(s0[i, 0], 0.5, 0.25, t[j], 6.0 + j, zeta[i, 0])
            assert (s[i, j], sdot[i, j]) == expected
    first = first_order(s0, 0.0, t, np.array([0.5, 1.0, 2.0, 4.0], dtype=np.float32))
    assert first.shape == (3, 4)
    assert first.dtype == np.float64
    assert first[2, 3] == first_order(1.0, 0.0, 1.0, 4.0)


def test_shapes_that_do_not_broadcast_raise():
    with pytest.raises(ValueError):
        first_order(np.zeros(3), 0.0, np.ones(4), 1.0)
    with pytest.raises(ValueError):
        second_order(np.zeros(3), 0.0, 0.0, np.ones(2), 1.0, 0.5)


def test_inputs_are_not_modified():
    s0 = np.array([1.0, 2.0])
    t = np.array([0.1, 0.2])
    second_order(s0, 0.0, 0.0, t, 3.0, 0.5)
    first_order(s0, 0.0, t, 0.5)
    assert_array_equal(s0, [1.0, 2.0])
    assert_array_equal(t, [0.1, 0.2])


@njit
def _predict_in_numba(cases, tau):
    out = np.empty((cases.shape[0], 3))
    for i in range(cases.shape[0]):
        s0, sdot0, s_c, t, omega_n, zeta = cases[i]
        out[i, 0], out[i, 1] = second_order_scalar(s0, sdot0, s_c, t, omega_n, zeta)
        out[i, 2] = first_order_scalar(s0, s_c, t, tau)
    return out


def test_scalar_kernels_run_inside_numba_code():
    cases = _random_cases(200, seed=11)
    cases[:8, 5] = [*SPECIAL_ZETAS, 0.5, 2.0, 1e-12, 1e3]
    out = _predict_in_numba(cases, 0.4)
    s, sdot = second_order(*cases.T)
    assert_array_equal(out[:, 0], s)
    assert_array_equal(out[:, 1], sdot)
    assert_array_equal(out[:, 2], first_order(cases[:, 0], cases[:, 2], cases[:, 3], 0.4))


# --------------------------------------------------------------------------------------
# Bad inputs
# --------------------------------------------------------------------------------------

_GOOD_FIRST = {"s0": 1.0, "s_c": 0.0, "t": 0.5, "tau": 0.2}
_GOOD_SECOND = {"s0": 1.0, "sdot0": 0.0, "s_c": 0.0, "t": 0.5, "omega_n": 6.0, "zeta": 0.8}


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("tau", 0.0, "tau must be > 0, got 0.0"),
        ("tau", -1.0, "tau must be > 0"),
        ("tau", math.nan, "tau must be finite"),
        ("tau", math.inf, "tau must be finite"),
        ("tau", np.array([0.2, 0.0]), "tau must be > 0, got 0.0 at index (1,)"),
        ("t", -0.1, "t must be >= 0, got -0.1"),
        ("t", math.nan, "t must be finite"),
        ("t", np.array([[0.1], [-1.0]]), "t must be >= 0, got -1.0 at index (1, 0)"),
        ("s0", math.nan, "s0 must be finite"),
        ("s_c", np.array([0.0, math.inf]), "s_c must be finite, got inf at index (1,)"),
        ("s0", True, "s0 must be a real number"),
        ("tau", "0.2", "tau must be a real number"),
    ],
)
def test_first_order_rejects_bad_inputs(name, value, message):
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        first_order(**{**_GOOD_FIRST, name: value})


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("omega_n", 0.0, "omega_n must be > 0, got 0.0"),
        ("omega_n", -6.0, "omega_n must be > 0"),
        ("omega_n", math.nan, "omega_n must be finite"),
        ("omega_n", math.inf, "omega_n must be finite"),
        ("omega_n", np.array([6.0, -1.0]), "omega_n must be > 0, got -1.0 at index (1,)"),
        ("zeta", -0.1, "zeta must be >= 0, got -0.1"),
        ("zeta", math.nan, "zeta must be finite"),
        ("zeta", math.inf, "zeta must be finite"),
        ("zeta", np.array([0.5, math.nan]), "zeta must be finite, got nan at index (1,)"),
        ("t", -1e-9, "t must be >= 0"),
        ("t", math.inf, "t must be finite"),
        ("sdot0", math.nan, "sdot0 must be finite"),
        ("s_c", -math.inf, "s_c must be finite"),
        ("zeta", 1 + 0.5j, "zeta must be a real number"),
    ],
)
def test_second_order_rejects_bad_inputs(name, value, message):
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        second_order(**{**_GOOD_SECOND, name: value})
