"""The sampled-data hold: step counts, exact time spans, input checks (Eq. 2.10–2.15)."""

from __future__ import annotations

import math
from decimal import Decimal

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from sdql.integrate import DEFAULT_STEP, advance, hold_for, step_plan, work_array
from sdql.systems import (
    CartPoleParams,
    HeadingRobotParams,
    PlanarRobotParams,
    SpeedHeadingRobotParams,
)

H = 0.01

# T -> number of RK4 steps at h = 0.01; 0.07 / 0.01 is 7.000000000000001 in floating point.
SPANS = {0.001: 1, 0.005: 1, 0.01: 1, 0.015: 2, 0.07: 7, 1.0: 100}

PLANTS = [
    pytest.param(CartPoleParams(), id="cartpole"),
    pytest.param(PlanarRobotParams(), id="planar"),
    pytest.param(HeadingRobotParams(), id="heading1"),
    pytest.param(HeadingRobotParams(heading_order=2), id="heading2"),
    pytest.param(SpeedHeadingRobotParams(), id="speedheading1"),
    pytest.param(SpeedHeadingRobotParams(heading_order=2), id="speedheading2"),
]


def _decimal_ceil(sample_time: float, h: float) -> int:
    """ceil(T/h) on the decimal values the user wrote, free of binary rounding."""
    return math.ceil(Decimal(repr(sample_time)) / Decimal(repr(h)))


# --------------------------------------------------------------------------------------
# step_plan
# --------------------------------------------------------------------------------------


def test_default_step_is_dissertation_value():
    assert DEFAULT_STEP == 0.01


@pytest.mark.parametrize(("sample_time", "n_expected"), SPANS.items())
def test_step_plan_covers_exactly_the_sample_time(sample_time, n_expected):
    n, dt = step_plan(sample_time, H)
    assert isinstance(n, int)
    assert n == n_expected
    assert n == (1 if sample_time < H else _decimal_ceil(sample_time, H))
    assert dt <= H
    assert dt == sample_time / n
    assert abs(n * dt - sample_time) <= 1e-15 * sample_time
    assert step_plan(sample_time) == (n, dt)  # h defaults to 0.01


def test_step_plan_documented_examples():
    assert step_plan(0.07) == (7, 0.01)
    assert step_plan(0.015) == (2, 0.0075)


@pytest.mark.parametrize("h", [0.001, 0.005, 0.01, 0.02, 0.03, 0.1])
def test_step_plan_on_multiples_of_h_counts_exactly(h):
    # T = k·h written in decimal: binary rounding of T/h must never add a step.
    for k in range(1, 301):
        sample_time = float(Decimal(k) * Decimal(repr(h)))
        n, dt = step_plan(sample_time, h)
        assert n == k, (sample_time, h, n)
        assert dt <= h * (1.0 + 4e-16)  # T/k may round one ulp above h
        assert abs(n * dt - sample_time) <= 1e-15 * sample_time


@pytest.mark.parametrize(
    ("sample_time", "h", "n_expected"),
    [(0.0101, 0.01, 2), (0.0199, 0.01, 2), (0.1, 0.03, 4), (0.25, 0.1, 3), (0.07, 0.005, 14)],
)
def test_step_plan_between_multiples_rounds_up(sample_time, h, n_expected):
    n, dt = step_plan(sample_time, h)
    assert n == n_expected == _decimal_ceil(sample_time, h)
    assert dt <= h
    assert abs(n * dt - sample_time) <= 1e-15 * sample_time


@pytest.mark.parametrize(("sample_time", "n_expected"), SPANS.items())
def test_advance_inplace_takes_the_planned_steps(sample_time, n_expected):
    plant = PlanarRobotParams()
    state = np.array([1.0, 2.0])
    n = hold_for(plant)(state, np.zeros(2), plant.as_array(), sample_time, H, work_array(2))
    assert n == n_expected == step_plan(sample_time, H)[0]


@pytest.mark.parametrize("bad", [0, 0.0, -0.01, math.nan, math.inf, -math.inf, None, "0.1", True])
def test_step_plan_rejects_bad_sample_time_and_h(bad):
    with pytest.raises(ValueError, match=r"^sample_time "):
        step_plan(bad, H)
    with pytest.raises(ValueError, match=r"^h "):
        step_plan(0.1, bad)


# --------------------------------------------------------------------------------------
# advance covers exactly T
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("sample_time", [*SPANS, 0.03, 0.1, 2.5])
def test_advance_matches_closed_form_at_exactly_the_sample_time(sample_time):
    tau = 1.0
    plant = PlanarRobotParams(tau=tau)
    x0, command = np.array([1.0, -2.0]), np.array([0.0, 0.5])

    def closed_form(t):
        return command + (x0 - command) * math.exp(-t / tau)

    tol = 1e-9  # RK4 error here is below 1e-10 (h/τ = 0.01)
    result = advance(plant, x0, command, sample_time, h=H)
    assert_allclose(result, closed_form(sample_time), rtol=0.0, atol=tol)
    # A span one step h too long or too short would be off by far more than tol.
    for wrong in (sample_time + H, max(sample_time - H, 0.0)):
        assert np.max(np.abs(closed_form(wrong) - closed_form(sample_time))) > 100 * tol


@pytest.mark.parametrize("sample_time", [*SPANS, 0.003, 0.1234, 3.0])
@pytest.mark.parametrize("h", [0.01, 0.004, 0.05])
def test_advance_is_n_equal_rk4_steps(sample_time, h):
    # RK4 on ẋ = (x_c − x)/τ multiplies x − x_c by the degree-4 Taylor polynomial of
    # exp(−dt/τ) each step, so the result pins both the step count and the step length.
    tau = 0.3
    plant = PlanarRobotParams(tau=tau)
    x0, command = np.array([2.0, -1.0]), np.array([-0.5, 0.25])
    n, dt = step_plan(sample_time, h)
    z = dt / tau
    growth = (1.0 - z + z**2 / 2 - z**3 / 6 + z**4 / 24) ** n
    expected = command + (x0 - command) * growth
    assert_allclose(advance(plant, x0, command, sample_time, h=h), expected, rtol=0, atol=1e-14)


def test_many_short_samples_equal_their_total_time():
    # Ten holds of 0.007 s (one step each, since T < h) move the robot for exactly 0.07 s.
    plant = HeadingRobotParams(speed=2.0)
    state = np.array([0.0, 0.0, 0.0])
    for _ in range(10):
        state = advance(plant, state, 0.0, 0.007)
    # Constant heading: straight line at V for exactly 10 × 0.007 s.
    assert_allclose(state, [2.0 * 0.07, 0.0, 0.0], rtol=0.0, atol=1e-14)


# --------------------------------------------------------------------------------------
# advance: inputs
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("plant", PLANTS)
def test_advance_does_not_modify_its_inputs(plant):
    n_x, n_u = len(plant.state_names), len(plant.input_names)
    state = np.linspace(0.1, 0.5, n_x)
    action = np.linspace(0.3, 0.9, n_u)
    state_copy, action_copy = state.copy(), action.copy()
    result = advance(plant, state, action, 0.1)
    assert_array_equal(state, state_copy)
    assert_array_equal(action, action_copy)
    assert result is not state
    assert result.dtype == np.float64
    assert result.shape == (n_x,)
    assert not np.array_equal(result, state)
    # Lists and integer arrays give the same result as float arrays.
    assert_array_equal(advance(plant, state.tolist(), action.tolist(), 0.1), result)


def test_advance_accepts_scalar_action_for_single_input_plants():
    plant = CartPoleParams()
    state = np.array([0.0, 0.0, 0.2, 0.0])
    assert_array_equal(advance(plant, state, 3.0, 0.05), advance(plant, state, [3.0], 0.05))
    assert_array_equal(advance(plant, state, 3, 0.05), advance(plant, state, [3.0], 0.05))


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("delta", [-1, 1])
def test_advance_rejects_wrong_state_size(plant, delta):
    n_x, n_u = len(plant.state_names), len(plant.input_names)
    with pytest.raises(ValueError, match=r"^state must have"):
        advance(plant, np.zeros(n_x + delta), np.zeros(n_u), 0.1)


@pytest.mark.parametrize("plant", PLANTS)
def test_advance_rejects_empty_state(plant):
    with pytest.raises(ValueError, match=r"^state must have"):
        advance(plant, [], np.zeros(len(plant.input_names)), 0.1)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("delta", [-1, 1, 2])
def test_advance_rejects_wrong_action_size(plant, delta):
    n_x, n_u = len(plant.state_names), len(plant.input_names)
    if n_u + delta < 0:
        pytest.skip("no negative sizes")
    with pytest.raises(ValueError, match=r"^action must have"):
        advance(plant, np.zeros(n_x), np.zeros(n_u + delta), 0.1)


@pytest.mark.parametrize("bad", [0, 0.0, -0.1, math.nan, math.inf, -math.inf, None, "0.1", True])
def test_advance_rejects_bad_sample_time_and_h(bad):
    plant = PlanarRobotParams()
    with pytest.raises(ValueError, match=r"^sample_time "):
        advance(plant, [0.0, 0.0], [1.0, 1.0], bad)
    with pytest.raises(ValueError, match=r"^h "):
        advance(plant, [0.0, 0.0], [1.0, 1.0], 0.1, h=bad)
