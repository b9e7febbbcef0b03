"""Least-squares identification baselines for FODL and SODL (sdql.learn.dynamics.identify).

Transitions are generated from the exact responses (:mod:`sdql.response`) with the
dissertation's plants: τ = 0.2 s and 1 s (§4.3.1), (ω_n, ζ) = (6, 0.8) and (10, 1.2)
(§4.3.2), and T drawn from {0.05, 0.07} s. Without noise the fits recover the
parameters to 1e-6; with Gaussian measurement noise on s0 and s1 the error grows with σ.
Measured over 50 seeds of 200 transitions (RMS error of the estimate, T ∈ {0.05, 0.07}):

=========  ==========  ==========  ===============  ===============
σ          τ = 0.2     τ = 1       (6, 0.8) ω / ζ   (10, 1.2) ω / ζ
=========  ==========  ==========  ===============  ===============
0          < 1e-14     < 1e-14     < 1e-14          < 1e-14
0.01       1.0e-3      2.2e-2      0.074 / 0.036    0.077 / 0.031
0.05       5.8e-3      0.116       0.38 / 0.18      0.41 / 0.16
=========  ==========  ==========  ===============  ===============

Noise on s0 is errors-in-variables, so the first-order fit is biased towards a faster
decay (τ_hat low), the more so the closer a = e^{-T/τ} is to 1 (τ = 1 s).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sdql.learn.dynamics.identify import COLUMNS, fit_first_order, fit_second_order
from sdql.response import first_order, second_order

SAMPLE_TIMES = (0.05, 0.07)
FIRST_ORDER_TAUS = (0.2, 1.0)
SECOND_ORDER_PARAMS = ((6.0, 0.8), (10.0, 1.2))


def first_order_transitions(
    tau: float,
    n: int,
    *,
    seed: int,
    sigma: float = 0.0,
    sample_times: tuple[float, ...] = SAMPLE_TIMES,
) -> np.ndarray:
    """Transitions of Eq. 4.13 with optional Gaussian noise on the measured s0 and s1."""
    rng = np.random.default_rng(seed)
    s0 = rng.uniform(-1.0, 1.0, n)
    s_c = rng.uniform(-1.0, 1.0, n)
    t = rng.choice(sample_times, n)
    s1 = first_order(s0, s_c, t, tau)
    return np.column_stack(
        [
            s0 + rng.normal(0.0, sigma, n),
            np.full(n, np.nan),  # first order carries no rate
            s_c,
            t,
            s1 + rng.normal(0.0, sigma, n),
        ]
    )


def second_order_transitions(
    omega_n: float, zeta: float, n: int, *, seed: int, sigma: float = 0.0
) -> np.ndarray:
    """Transitions of Eq. 4.15 with optional Gaussian noise on the measured s0 and s1."""
    rng = np.random.default_rng(seed)
    s0 = rng.uniform(-1.0, 1.0, n)
    sdot0 = rng.uniform(-3.0, 3.0, n)
    s_c = rng.uniform(-1.0, 1.0, n)
    t = rng.choice(SAMPLE_TIMES, n)
    s1, _ = second_order(s0, sdot0, s_c, t, omega_n, zeta)
    return np.column_stack(
        [s0 + rng.normal(0.0, sigma, n), sdot0, s_c, t, s1 + rng.normal(0.0, sigma, n)]
    )


# ---------------------------------------------------------------------------------------
# First order
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("tau", FIRST_ORDER_TAUS)
@pytest.mark.parametrize("sample_times", [SAMPLE_TIMES, (0.05,)], ids=["two-T", "one-T"])
def test_first_order_recovers_tau_without_noise(tau, sample_times):
    data = first_order_transitions(tau, 200, seed=1, sample_times=sample_times)
    fit = fit_first_order(data)
    assert fit["tau_hat"] == pytest.approx(tau, abs=1e-6)
    assert fit["residual_rms"] < 1e-12
    assert fit["n"] == 200
    assert fit["warning"] == ""
    assert 0.0 <= fit["seconds"] < 1.0
    # The closed form reports its a; the 1-D fit over several T has none.
    assert ("a_hat" in fit) == (len(sample_times) == 1)
    if len(sample_times) == 1:
        assert fit["a_hat"] == pytest.approx(math.exp(-0.05 / tau), abs=1e-12)


def test_first_order_one_t_closed_form_is_the_least_squares_a():
    data = first_order_transitions(0.3, 50, seed=2, sigma=0.02, sample_times=(0.05,))
    x = data[:, 0] - data[:, 2]
    y = data[:, 4] - data[:, 2]
    a_lstsq = np.linalg.lstsq(x[:, None], y, rcond=None)[0][0]
    fit = fit_first_order(data)
    assert fit["a_hat"] == pytest.approx(a_lstsq, rel=1e-12)
    assert fit["tau_hat"] == pytest.approx(-0.05 / math.log(a_lstsq), rel=1e-12)
    assert fit["residual_rms"] == pytest.approx(np.sqrt(np.mean((y - a_lstsq * x) ** 2)))


def test_first_order_two_t_fit_minimises_the_squared_error():
    # The 1-D fit of θ = 1/τ must sit at the minimum of Σ (y - x e^{-θT})² over θ.
    data = first_order_transitions(0.5, 100, seed=3, sigma=0.02)
    x = data[:, 0] - data[:, 2]
    y = data[:, 4] - data[:, 2]
    t = data[:, 3]

    def cost(tau: float) -> float:
        return float(np.sum((y - x * np.exp(-t / tau)) ** 2))

    tau_hat = fit_first_order(data)["tau_hat"]
    for step in (1e-4, 1e-3, 1e-2):
        assert cost(tau_hat) <= cost(tau_hat * (1 + step))
        assert cost(tau_hat) <= cost(tau_hat * (1 - step))


def test_first_order_ignores_the_rate_column():
    data = first_order_transitions(0.2, 40, seed=4)
    with_rates = data.copy()
    with_rates[:, 1] = np.random.default_rng(0).normal(size=40)
    assert fit_first_order(with_rates)["tau_hat"] == fit_first_order(data)["tau_hat"]


@pytest.mark.parametrize("tau", FIRST_ORDER_TAUS)
def test_first_order_error_grows_with_noise(tau):
    errors = {}
    for sigma in (0.0, 0.01, 0.05):
        estimates = [
            fit_first_order(first_order_transitions(tau, 200, seed=s, sigma=sigma))["tau_hat"]
            for s in range(20)
        ]
        errors[sigma] = float(np.sqrt(np.mean((np.array(estimates) - tau) ** 2)))
    assert errors[0.0] < 1e-9
    assert errors[0.0] < errors[0.01] < errors[0.05]
    # Still a usable estimate at the larger noise: within 20 % of τ.
    assert errors[0.05] < 0.2 * tau


@pytest.mark.parametrize(
    ("scale", "reason"),
    [(1.5, "growth"), (-0.5, "sign flip")],
)
@pytest.mark.parametrize("sample_times", [SAMPLE_TIMES, (0.05,)], ids=["two-T", "one-T"])
def test_first_order_guard_for_no_time_constant(scale, reason, sample_times):
    # s1 - s_c = scale (s0 - s_c): a >= 1 or a <= 0, which no τ > 0 produces.
    data = first_order_transitions(0.2, 30, seed=5, sample_times=sample_times)
    data[:, 4] = data[:, 2] + scale * (data[:, 0] - data[:, 2])
    fit = fit_first_order(data)
    assert math.isnan(fit["tau_hat"]), reason
    assert fit["warning"]
    assert math.isfinite(fit["residual_rms"])


def test_first_order_unobservable_when_every_sample_starts_on_its_command():
    data = first_order_transitions(0.2, 10, seed=6)
    data[:, 0] = data[:, 2]
    data[:, 4] = data[:, 2]
    fit = fit_first_order(data)
    assert math.isnan(fit["tau_hat"])
    assert "not observable" in fit["warning"]


def test_first_order_single_transition():
    fit = fit_first_order([[1.0, math.nan, 0.0, 0.05, math.exp(-0.25)]])
    assert fit["tau_hat"] == pytest.approx(0.2, abs=1e-12)
    assert fit["n"] == 1


# ---------------------------------------------------------------------------------------
# Second order
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(("omega_n", "zeta"), SECOND_ORDER_PARAMS)
def test_second_order_recovers_parameters_without_noise(omega_n, zeta):
    fit = fit_second_order(second_order_transitions(omega_n, zeta, 200, seed=7))
    assert fit["omega_n_hat"] == pytest.approx(omega_n, abs=1e-6)
    assert fit["zeta_hat"] == pytest.approx(zeta, abs=1e-6)
    assert fit["residual_rms"] < 1e-12
    assert fit["n"] == 200
    assert fit["warning"] == ""
    assert 0.0 <= fit["seconds"] < 5.0


@pytest.mark.parametrize(("omega0", "zeta0"), [(2.0, 0.4), (10.0, 2.0), (5.0, 0.0)])
def test_second_order_from_other_starts(omega0, zeta0):
    # Starting on the corners of the dissertation's grid, and on the ζ = 0 bound.
    data = second_order_transitions(6.0, 0.8, 100, seed=8)
    fit = fit_second_order(data, omega0=omega0, zeta0=zeta0)
    assert fit["omega_n_hat"] == pytest.approx(6.0, abs=1e-6)
    assert fit["zeta_hat"] == pytest.approx(0.8, abs=1e-6)


@pytest.mark.parametrize(("omega_n", "zeta"), SECOND_ORDER_PARAMS)
def test_second_order_error_grows_with_noise(omega_n, zeta):
    errors = {}
    for sigma in (0.0, 0.01, 0.05):
        fits = [
            fit_second_order(second_order_transitions(omega_n, zeta, 200, seed=s, sigma=sigma))
            for s in range(10)
        ]
        omega_err = np.array([f["omega_n_hat"] for f in fits]) - omega_n
        zeta_err = np.array([f["zeta_hat"] for f in fits]) - zeta
        # Relative errors, so ω_n (rad/s) and ζ (1) add on one scale.
        errors[sigma] = float(np.sqrt(np.mean((omega_err / omega_n) ** 2 + (zeta_err / zeta) ** 2)))
    assert errors[0.0] < 1e-9
    assert errors[0.0] < errors[0.01] < errors[0.05]
    assert errors[0.05] < 0.5


def test_second_order_fit_result_is_json_ready():
    fit = fit_second_order(second_order_transitions(6.0, 0.8, 20, seed=9))
    assert set(fit) == {"omega_n_hat", "zeta_hat", "residual_rms", "n", "seconds", "warning"}
    assert json.loads(json.dumps(fit)) == fit
    first = fit_first_order(first_order_transitions(0.2, 20, seed=9))
    assert {"tau_hat", "residual_rms", "n", "seconds", "warning"} <= set(first)
    assert json.loads(json.dumps(first)) == first


# ---------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------

BAD_SHAPES = [
    np.zeros(5),
    np.zeros((4, 4)),
    np.zeros((3, 6)),
    np.zeros((2, 5, 1)),
    np.zeros((0, 5)),
    [[1.0, 2.0, 3.0, 4.0]],
    "transitions",
    [[1.0, 0.0, "a", 0.05, 1.0]],
]


@pytest.mark.parametrize("fit", [fit_first_order, fit_second_order])
@pytest.mark.parametrize("bad", BAD_SHAPES, ids=range(len(BAD_SHAPES)))
def test_bad_shapes_raise_naming_transitions(fit, bad):
    with pytest.raises(ValueError, match="transitions"):
        fit(bad)


@pytest.mark.parametrize("fit", [fit_first_order, fit_second_order])
@pytest.mark.parametrize("column", ["s0", "s_c", "T", "s1"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_measurements_raise(fit, column, bad):
    data = second_order_transitions(6.0, 0.8, 5, seed=10)
    data[2, COLUMNS.index(column)] = bad
    with pytest.raises(ValueError, match=rf"transitions.*{column}"):
        fit(data)


def test_second_order_needs_rates_and_two_rows():
    data = second_order_transitions(6.0, 0.8, 5, seed=11)
    data[0, 1] = math.nan
    with pytest.raises(ValueError, match=r"transitions.*sdot0"):
        fit_second_order(data)
    with pytest.raises(ValueError, match="transitions must have at least 2"):
        fit_second_order(second_order_transitions(6.0, 0.8, 1, seed=11))


@pytest.mark.parametrize("fit", [fit_first_order, fit_second_order])
@pytest.mark.parametrize("t", [0.0, -0.05])
def test_non_positive_sample_time_raises(fit, t):
    data = second_order_transitions(6.0, 0.8, 5, seed=12)
    data[3, 3] = t
    with pytest.raises(ValueError, match="transitions column T must be > 0"):
        fit(data)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"omega0": 0.0}, "omega0"), ({"omega0": math.nan}, "omega0"), ({"zeta0": -0.1}, "zeta0")],
)
def test_second_order_bad_start_raises(kwargs, name):
    with pytest.raises(ValueError, match=name):
        fit_second_order(second_order_transitions(6.0, 0.8, 5, seed=13), **kwargs)
