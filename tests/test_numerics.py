"""Numerics at parameter extremes, and diverged integrations that are never silent.

Two halves. Properties of the plants, the RK4 hold and the closed-form responses at the
edges of their parameter ranges (tiny and huge masses, lengths, time constants, ω_n,
ζ = 0, ζ → 1, huge ζ, huge t, long T), beyond the everyday ranges that
``test_systems.py`` and ``test_response.py`` draw from. Then what a diverged
integration does: a long sample time or a huge force on the pendulum can overflow the
state within one hold, and every consumer (the task kernels, the compiled training and
evaluation loops, the Gymnasium environments, the dynamics learners) must end the
episode as a boundary violation instead of comparing NaN (always False) and going on.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import sdql  # noqa: F401 - registers the environments
from sdql.envs import ENV_IDS
from sdql.experiments import config
from sdql.integrate import RK4_STABILITY_LIMIT, advance, check_step
from sdql.learn import rng as _rng
from sdql.learn.dynamics.kernels import SCRATCH_COLUMNS, dynamics_observe, implied_rate
from sdql.learn.gym_loop import GymSDQL
from sdql.learn.qtable import QGrid
from sdql.learn.records import Dynamics
from sdql.response import first_order, second_order
from sdql.systems import (
    CartPoleParams,
    HeadingRobotParams,
    PlanarRobotParams,
    SpeedHeadingRobotParams,
)
from sdql.tasks import BOUNDARY, RUNNING, TIMEOUT, BalanceTask, HeadingGoalTask
from sdql.tasks.balance import balance_evaluate
from sdql.tasks.navigation import goal_evaluate, heading_task_for
from sdql.tasks.shaping import (
    LARGEST_FACTOR,
    SHAPINGS,
    check_sample_times,
    shaped_reward,
    shaping_factor,
)

EPS = np.finfo(float).eps
# Below this a state is far under any physical meaning, and RK4 and the closed forms may
# differ there by a few subnormal units (1.53e-322 against 1.5e-322, found by hypothesis).
SUBNORMAL = 1e-300
FAIL_THETA = math.radians(12.0)  # BalanceTask's default limit

# RK4's stability interval on the negative real axis: |R(z)| < 1 for -2.785... < z < 0,
# R(z) = 1 + z + z²/2 + z³/6 + z⁴/24. First-order plants are only integrated stably
# when dt/τ stays inside it, so the extreme-τ properties draw dt/τ up to 2.5.
RK4_REAL_LIMIT = 2.785293563405282


def _log_uniform(low, high):
    """Floats spread evenly in log10 between ``low`` and ``high`` (> 0)."""
    return st.floats(math.log10(low), math.log10(high)).map(lambda e: 10.0**e)


def _floats(low, high):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


_ZETAS = st.one_of(
    st.sampled_from([0.0, 1e-12, 1.0 - 1e-12, 1.0, 1.0 + 1e-12]),
    _floats(0.0, 2.0),
    _log_uniform(1e-6, 1e6),
)


def _fast_rate(omega, zeta):
    """|λ| of the fastest pole of s̈ + 2ζω ṡ + ω² s = 0 (ω for ζ <= 1)."""
    return omega * (zeta + math.sqrt(zeta * zeta - 1.0)) if zeta > 1.0 else omega


# --------------------------------------------------------------------------------------
# Derivatives: finite for finite inputs anywhere in the valid parameter range
# --------------------------------------------------------------------------------------


@st.composite
def _any_plant(draw):
    """A plant of any kind with every parameter between 1e-6 and 1e6 (ζ from 0)."""
    size = _log_uniform(1e-6, 1e6)
    kind = draw(st.sampled_from(["cartpole", "planar", "heading", "speed_heading"]))
    if kind == "cartpole":
        return CartPoleParams(draw(size), draw(size), draw(size), draw(size))
    if kind == "planar":
        return PlanarRobotParams(tau=draw(size))
    heading = {
        "heading_order": draw(st.sampled_from([1, 2])),
        "tau_heading": draw(size),
        "omega_heading": draw(size),
        "zeta_heading": draw(_ZETAS),
    }
    if kind == "heading":
        return HeadingRobotParams(speed=draw(size), **heading)
    return SpeedHeadingRobotParams(max_speed=draw(size), tau_speed=draw(size), **heading)


@settings(max_examples=300, deadline=None)
@given(plant=_any_plant(), data=st.data())
def test_derivatives_are_finite_at_parameter_extremes(plant, data):
    n, m = len(plant.state_names), len(plant.input_names)
    values = _floats(-1e6, 1e6)
    state = np.array(data.draw(st.lists(values, min_size=n, max_size=n)))
    u = np.array(data.draw(st.lists(values, min_size=m, max_size=m)))
    out = np.full(n, np.nan)
    plant.derivative(state, u, plant.as_array(), out)
    assert np.all(np.isfinite(out)), (plant, state, u, out)


# --------------------------------------------------------------------------------------
# First-order states under RK4: monotone, never past the command, converge, at any τ
# --------------------------------------------------------------------------------------


@st.composite
def _first_order_case(draw, ratio_low):
    """(plant, [(state index, time constant)], state, u) with τ anywhere in 1e-6..1e6."""
    tau = _log_uniform(1e-6, 1e6)
    value = _floats(-1e6, 1e6)
    kind = draw(st.sampled_from(["planar", "heading", "speed_heading"]))
    if kind == "planar":
        plant = PlanarRobotParams(tau=draw(tau))
        channels = [(0, plant.tau), (1, plant.tau)]
        state, u = [draw(value), draw(value)], [draw(value), draw(value)]
    elif kind == "heading":
        plant = HeadingRobotParams(speed=draw(_log_uniform(1e-6, 1e6)), tau_heading=draw(tau))
        channels = [(2, plant.tau_heading)]
        state, u = [draw(value), draw(value), draw(value)], [draw(value)]
    else:
        plant = SpeedHeadingRobotParams(
            max_speed=draw(_log_uniform(1e-6, 1e6)), tau_speed=draw(tau), tau_heading=draw(tau)
        )
        channels = [(2, plant.tau_speed), (3, plant.tau_heading)]
        speed = draw(_floats(0.0, 2.0 * plant.max_speed))
        state, u = [draw(value), draw(value), speed, draw(value)], [draw(value), draw(value)]
    # The step is a fraction of the fastest τ: inside RK4's stability interval.
    h = draw(_floats(ratio_low, 2.5)) * min(t for _, t in channels)
    return plant, channels, np.array(state), np.array(u), h


def _commands(plant, u):
    """The command each first-order state approaches (V_c clipped to [0, V_max])."""
    if isinstance(plant, PlanarRobotParams):
        return [u[0], u[1]]
    if isinstance(plant, HeadingRobotParams):
        return [u[0]]
    return [min(max(u[0], 0.0), plant.max_speed), u[1]]


@settings(max_examples=150, deadline=None)
@given(case=_first_order_case(ratio_low=1e-3), n_steps=st.integers(1, 400))
def test_first_order_states_approach_monotonically_at_extreme_tau(case, n_steps):
    plant, channels, state, u, h = case
    states = [state]
    for _ in range(3):
        states.append(advance(plant, states[-1], u, n_steps * h, h))
    states = np.array(states)
    assert np.all(np.isfinite(states))
    for (index, _), command in zip(channels, _commands(plant, u), strict=True):
        values = states[:, index]
        # A few ulps of the values' size, and never less than a few of the smallest
        # subnormal: below 2.2e-308 rounding is absolute, not relative.
        slack = 4 * EPS * (abs(values[0]) + abs(command)) + 4 * np.finfo(float).smallest_subnormal
        low, high = min(values[0], command) - slack, max(values[0], command) + slack
        assert np.all((values >= low) & (values <= high)), (index, values, command)
        assert np.all(np.diff(np.abs(values - command)) <= slack), (index, values, command)


def _rk4_factor(z):
    """R(z), the factor one RK4 step applies to the error of ẋ = z x / dt."""
    return 1.0 + z + z * z / 2.0 + z**3 / 6.0 + z**4 / 24.0


@settings(max_examples=60, deadline=None)
@given(case=_first_order_case(ratio_low=0.05))
def test_first_order_states_reach_the_command_after_a_long_hold(case):
    # Each step scales the error by R(-dt/τ) exactly, up to the rounding of the state
    # (a few ulps of its size a step, which the contraction sums to at most
    # ulps / (1 - R)): after 3000 steps only that rounding is left of the error.
    plant, channels, state, u, h = case
    n = 3000
    end = advance(plant, state, u, n * h, h)
    for (index, tau), command in zip(channels, _commands(plant, u), strict=True):
        factor = _rk4_factor(-h / tau)
        size = max(abs(state[index]), abs(command))
        rounding = 4 * EPS * size / (1.0 - factor) + 1e-300
        error0 = abs(state[index] - command)
        assert abs(end[index] - command) <= factor**n * error0 * (1.0 + 1e-9) + rounding


@pytest.mark.parametrize(("ratio", "shrinks"), [(2.78, True), (2.79, False)])
def test_rk4_first_order_stability_limit(ratio, shrinks):
    # The limit the extreme-τ properties stay inside: one step of dt = ratio·τ scales the
    # error by R(-ratio), below 1 only for ratio < 2.785. Beyond it the error grows
    # every step and stays finite for many samples, so no NaN check can flag it.
    plant = PlanarRobotParams(tau=1e-4)
    end = advance(plant, [1.0, -1.0], [0.0, 0.0], ratio * plant.tau, ratio * plant.tau)
    assert bool(abs(end[0]) < 1.0) is shrinks
    assert bool(abs(end[1]) < 1.0) is shrinks
    assert end[0] == pytest.approx(_rk4_factor(-ratio), rel=1e-12)
    assert (abs(_rk4_factor(-RK4_REAL_LIMIT)) - 1.0) == pytest.approx(0.0, abs=1e-12)


def test_the_step_check_sits_on_the_stability_limit():
    assert RK4_STABILITY_LIMIT == pytest.approx(RK4_REAL_LIMIT, rel=1e-12)
    plant = PlanarRobotParams(tau=1e-3)
    check_step(plant, [0.00278], 0.01)  # T < h is one step of T: 2.78 τ, stable
    with pytest.raises(ValueError, match=r"learning\.h must be <= 0\.00279 s"):
        check_step(plant, [0.00279], 0.01)
    with pytest.raises(ValueError, match=r"learning\.h"):
        check_step(plant, [0.00278], 0.01, hold="rounded")  # whole steps of h
    # Second order: ω_n while ζ <= 1, the faster real pole beyond.
    assert (
        HeadingRobotParams(heading_order=2, omega_heading=50.0, zeta_heading=0.5).fastest_rate
        == 50.0
    )
    fast = HeadingRobotParams(heading_order=2, omega_heading=50.0, zeta_heading=2.0)
    assert fast.fastest_rate == pytest.approx(50.0 * (2.0 + math.sqrt(3.0)))
    assert SpeedHeadingRobotParams(tau_speed=1e-3).fastest_rate == 1e3


def test_a_stiff_plant_is_refused_where_it_would_be_integrated(tmp_path, capsys):
    from sdql.cli import main

    out = tmp_path / "run"
    assert (
        main(["train", "robot-fodl-tau0.2", "--set", "system.tau_heading=1e-4", "--out", str(out)])
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "learning.h must be <=" in err and not out.exists()
    with pytest.raises(ValueError, match=r"learning\.h"):
        gym.make("sdql/PlanarRobot-v0", params=PlanarRobotParams(tau=1e-4), sample_time=0.05)


# --------------------------------------------------------------------------------------
# Second-order heading under RK4: the closed form's envelope, at extreme ω_n and ζ
# --------------------------------------------------------------------------------------


@st.composite
def _second_order_case(draw):
    """A robot with second-order heading, its ψ and ψ̇ indices, state, input and step."""
    omega = draw(_log_uniform(1e-3, 1e3))
    zeta = draw(_ZETAS.filter(lambda z: z <= 1e3))
    heading = {"heading_order": 2, "omega_heading": omega, "zeta_heading": zeta}
    # A step of 0.02 over the fastest pole: RK4's error is ~1e-11 of the envelope a step.
    h = 0.02 / _fast_rate(omega, zeta)
    if draw(st.booleans()):
        plant = HeadingRobotParams(speed=draw(_log_uniform(1e-3, 1e3)), **heading)
        psi, u = 2, [draw(_floats(-1e3, 1e3))]
        state = [0.0, 0.0, draw(_floats(-1e3, 1e3)), draw(_floats(-1e3, 1e3)) * omega]
    else:
        plant = SpeedHeadingRobotParams(tau_speed=draw(_log_uniform(1e-3, 1e3)), **heading)
        psi, u = 3, [1.0, draw(_floats(-1e3, 1e3))]
        state = [0.0, 0.0, 0.5, draw(_floats(-1e3, 1e3)), draw(_floats(-1e3, 1e3)) * omega]
        # The speed is a first-order state too, so its τ_V bounds the step as well.
        h = min(h, 0.5 * plant.tau_speed)
    return plant, psi, np.array(state), np.array(u), h


def _envelope(e, rate, omega):
    """√(ė² + ω_n² e²)/ω_n, which the exact response never lets grow for ζ >= 0."""
    return math.hypot(rate / omega, e)


@settings(max_examples=150, deadline=None)
@given(case=_second_order_case(), n_steps=st.integers(1, 400))
def test_second_order_heading_follows_the_closed_form_at_extremes(case, n_steps):
    plant, psi, state, u, h = case
    omega, zeta, command = plant.omega_heading, plant.zeta_heading, u[-1]
    sample_time = n_steps * h
    end = advance(plant, state, u, sample_time, h)
    assert np.all(np.isfinite(end))
    s, rate = second_order(state[psi], state[psi + 1], command, sample_time, omega, zeta)
    envelope0 = _envelope(state[psi] - command, state[psi + 1], omega)
    # Each RK4 step rounds ψ by up to half an ulp of its size: with a tiny envelope
    # (ψ = command = 64, ψ̇ = 1e-12) those n_steps roundings are the whole error.
    rounding = (8 + n_steps) * EPS * (abs(state[psi]) + abs(command)) + SUBNORMAL
    assert abs(end[psi] - s) <= 1e-7 * envelope0 + rounding
    assert abs(end[psi + 1] - rate) <= 1e-7 * _fast_rate(omega, zeta) * envelope0 + omega * rounding
    # And the integrated envelope never grows beyond the initial one.
    envelope = _envelope(end[psi] - command, end[psi + 1], omega)
    assert envelope <= envelope0 * (1.0 + 1e-7) + rounding


@settings(max_examples=100, deadline=None)
@given(
    speed=_log_uniform(1e-6, 1e6),
    order=st.sampled_from([1, 2]),
    tau=_log_uniform(1e-6, 1e6),
    omega=_log_uniform(1e-6, 1e6),
    zeta=_ZETAS,
    sample_time=_log_uniform(1e-6, 1e3),
    psi=_floats(-1e6, 1e6),
    command=_floats(-1e6, 1e6),
)
def test_heading_robot_moves_at_most_speed_times_t(
    speed, order, tau, omega, zeta, sample_time, psi, command
):
    # Each RK4 step moves x by dt·(k1 + 2k2 + 2k3 + k4)/6 with |k| <= V: a convex
    # combination, so |Δx|, |Δy| <= V·T however badly the heading itself is resolved.
    plant = HeadingRobotParams(
        speed=speed, heading_order=order, tau_heading=tau, omega_heading=omega, zeta_heading=zeta
    )
    state = np.zeros(len(plant.state_names))
    state[2] = psi
    h = min(sample_time, 0.01) if sample_time / 0.01 < 1e4 else sample_time / 1e4
    end = advance(plant, state, command, sample_time, h)
    if np.all(np.isfinite(end)):
        bound = speed * sample_time * (1.0 + 1e-12)
        assert abs(end[0]) <= bound
        assert abs(end[1]) <= bound


# --------------------------------------------------------------------------------------
# The pendulum at extreme masses and lengths: unforced, it keeps its energy
# --------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    cart_mass=_log_uniform(1e-3, 1e3),
    pole_mass=_log_uniform(1e-3, 1e3),
    pole_length=_log_uniform(1e-3, 1e3),
    gravity=_log_uniform(1e-2, 1e2),
    theta=_floats(-math.pi, math.pi),
)
def test_unforced_pendulum_conserves_energy_at_extremes(
    cart_mass, pole_mass, pole_length, gravity, theta
):
    plant = CartPoleParams(cart_mass, pole_mass, pole_length, gravity)
    # The pendulum's time scale √(L/g), shortened by the cart's recoil √(M/(M + m)).
    period = math.sqrt(pole_length / gravity * cart_mass / (cart_mass + pole_mass))
    h = 0.01 * period
    state = np.array([0.0, 0.0, theta, 0.0])
    end = advance(plant, state, 0.0, 300 * h, h)
    assert np.all(np.isfinite(end))
    scale = pole_mass * gravity * pole_length
    assert abs(plant.energy(end) - plant.energy(state)) <= 1e-6 * scale


# --------------------------------------------------------------------------------------
# Closed-form responses at the extremes
# --------------------------------------------------------------------------------------

_TAUS = _log_uniform(1e-9, 1e9)
_TIMES = st.one_of(st.just(0.0), _log_uniform(1e-9, 1e12))
_LEVELS = _floats(-1e150, 1e150)


@settings(max_examples=200, deadline=None)
@given(s0=_LEVELS, s_c=_LEVELS, t1=_TIMES, t2=_TIMES, tau=_TAUS)
def test_first_order_stays_between_start_and_command_and_decays(s0, s_c, t1, t2, tau):
    t1, t2 = min(t1, t2), max(t1, t2)
    s1, s2 = first_order(s0, s_c, t1, tau), first_order(s0, s_c, t2, tau)
    slack = 4 * EPS * max(abs(s0), abs(s_c))
    for s in (s1, s2):
        assert min(s0, s_c) - slack <= s <= max(s0, s_c) + slack
    # With the command at 0 nothing rounds but e^{-t/τ}, which is monotone: exact decay.
    e1, e2 = first_order(s0 - s_c, 0.0, t1, tau), first_order(s0 - s_c, 0.0, t2, tau)
    assert abs(e2) <= abs(e1)


@settings(max_examples=100, deadline=None)
@given(s0=_LEVELS, s_c=_LEVELS, tau=_TAUS)
def test_first_order_is_at_the_command_after_a_long_time(s0, s_c, tau):
    # e^{-1000} underflows to 0: the state is the command exactly, not approximately.
    assert first_order(s0, s_c, 1000.0 * tau, tau) == s_c


@settings(max_examples=100, deadline=None)
@given(e0=_LEVELS, t=_TIMES, tau=_TAUS, power=st.integers(-30, 30))
def test_first_order_is_odd_and_linear_in_the_error(e0, t, tau, power):
    k = 2.0**power  # a power of two scales without rounding
    assert first_order(-e0, 0.0, t, tau) == -first_order(e0, 0.0, t, tau)
    assert first_order(k * e0, 0.0, t, tau) == pytest.approx(
        k * first_order(e0, 0.0, t, tau), rel=4 * EPS, abs=1e-300
    )


_OMEGAS = _log_uniform(1e-6, 1e6)
_ERRORS = _floats(-1e100, 1e100)


@settings(max_examples=200, deadline=None)
@given(e0=_ERRORS, rate0=_ERRORS, s_c=_floats(-1e6, 1e6), t=_TIMES, omega=_OMEGAS, zeta=_ZETAS)
def test_second_order_is_finite_and_dissipative_at_extremes(e0, rate0, s_c, t, omega, zeta):
    s, rate = second_order(s_c + e0, rate0, s_c, t, omega, zeta)
    assert math.isfinite(s) and math.isfinite(rate)
    # As in test_response's dissipativity check, over ranges a million times wider;
    # the rounding of s_c + e enters ṡ scaled by ω_n.
    before = math.hypot(rate0, omega * e0)
    after = math.hypot(rate, omega * (s - s_c))
    rounding = 8 * EPS * omega * (abs(s_c) + abs(e0)) + 1e-300
    assert after <= before * (1.0 + 1e-12) + rounding


@settings(max_examples=150, deadline=None)
@given(e0=_ERRORS, rate0=_ERRORS, t=_TIMES, omega=_OMEGAS, zeta=_ZETAS, power=st.integers(-30, 30))
def test_second_order_is_odd_and_linear_in_the_initial_error(e0, rate0, t, omega, zeta, power):
    s, rate = second_order(e0, rate0, 0.0, t, omega, zeta)
    assert second_order(-e0, -rate0, 0.0, t, omega, zeta) == (-s, -rate)
    k = 2.0**power
    ks, krate = second_order(k * e0, k * rate0, 0.0, t, omega, zeta)
    # Exact but for products that fall below the normal range (a decayed tail).
    assert ks == pytest.approx(k * s, rel=8 * EPS, abs=1e-290)
    assert krate == pytest.approx(k * rate, rel=8 * EPS, abs=1e-290)


@settings(max_examples=150, deadline=None)
@given(e0=_ERRORS, rate0=_ERRORS, s_c=_floats(-1e6, 1e6), omega=_OMEGAS, zeta=_ZETAS)
def test_second_order_settles_exactly_at_the_command(e0, rate0, s_c, omega, zeta):
    # The slowest pole decays as e^{-ζω t} (ζ <= 1) or e^{-z₁ t}, z₁ = ω/(ζ + √(ζ² − 1));
    # after 1000 of its time constants every term has underflowed to 0. With a tiny ζ
    # that time is huge and ω t overflows (this returned NaN: 0·cos(inf)).
    slow = zeta * omega if zeta <= 1.0 else omega / (zeta + math.sqrt(zeta * zeta - 1.0))
    assume(slow > 0.0 and math.isfinite(1000.0 / slow))  # ζ = 0 never settles (next test)
    assert second_order(s_c + e0, rate0, s_c, 1000.0 / slow, omega, zeta) == (s_c, 0.0)


def test_second_order_settles_when_the_phase_overflows():
    # ζω t = 1000 but ω t = 9e307·1e3 = inf: the decayed response, not cos(inf).
    zeta, omega = 1.1125369292536007e-308, 1000.0
    assert second_order(1.0, 2.0, 0.0, 1000.0 / (zeta * omega), omega, zeta) == (0.0, 0.0)


@settings(max_examples=150, deadline=None)
@given(e0=_ERRORS, rate0=_ERRORS, t=_TIMES, omega=_OMEGAS)
def test_undamped_second_order_keeps_its_energy_at_extremes(e0, rate0, t, omega):
    # ζ = 0 neither grows nor decays, even a billion seconds (and ~1e15 rad) on.
    s, rate = second_order(e0, rate0, 0.0, t, omega, 0.0)
    before = math.hypot(rate0, omega * e0)
    assert math.hypot(rate, omega * s) == pytest.approx(before, rel=1e-12, abs=1e-300)


# --------------------------------------------------------------------------------------
# A non-finite state anywhere is a boundary violation, for every task
# --------------------------------------------------------------------------------------

NON_FINITE = [math.nan, math.inf, -math.inf]


@pytest.mark.parametrize("bad", NON_FINITE, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("index", range(4), ids=CartPoleParams.state_names)
def test_balance_non_finite_entry_is_a_boundary(index, bad):
    # x and ẋ are in no limit, but a NaN there is as diverged as one in θ (before this,
    # an infinite ẋ at θ = 0 scored the goal reward +10).
    state = np.zeros(4)
    state[index] = bad
    assert balance_evaluate(state, BalanceTask().as_array()) == (-10.0, BOUNDARY)


@pytest.mark.parametrize("bad", NON_FINITE, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize(
    ("plant", "index"),
    [
        (HeadingRobotParams(), 2),
        (HeadingRobotParams(heading_order=2), 3),
        (SpeedHeadingRobotParams(), 2),
        (SpeedHeadingRobotParams(heading_order=2), 4),
    ],
    ids=["heading1-psi", "heading2-psi_dot", "speed_heading-speed", "speed_heading2-psi_dot"],
)
def test_goal_non_finite_entry_is_a_boundary(plant, index, bad):
    # x and y finite and inside the arena: only the diverged entry says the episode is over
    # (an infinite ψ used to read as "running", and the next step's x became NaN).
    tp = heading_task_for(HeadingGoalTask(), plant).as_array()
    state = np.zeros(len(plant.state_names))
    state[:2] = [3.0, 3.0]
    assert goal_evaluate(state, tp) == (0.0, RUNNING)
    state[index] = bad
    assert goal_evaluate(state, tp) == (-10.0, BOUNDARY)


# --------------------------------------------------------------------------------------
# The pendulum under long sample times and huge forces
# --------------------------------------------------------------------------------------

LONG_TIMES = (5.0, 30.0)
HUGE_FORCES = (1e4, 1e6, 1e8)


def _pendulum_ends(force, sample_time):
    """Final states of one hold of ``force`` from θ₀ in ±10°, the balance task's starts."""
    plant = CartPoleParams()
    return [
        advance(plant, [0.0, 0.0, math.radians(theta0), 0.0], force, sample_time)
        for theta0 in (-10.0, -3.0, 0.5, 5.0, 10.0)
    ]


@pytest.mark.parametrize("sample_time", LONG_TIMES)
@pytest.mark.parametrize("force", HUGE_FORCES)
def test_one_long_hold_is_judged_or_failed(force, sample_time):
    tp = BalanceTask(forces=(-force, 0.0, force)).as_array()
    for end in _pendulum_ends(force, sample_time):
        reward, status = balance_evaluate(end, tp)
        if np.all(np.isfinite(end)):
            assert status == (BOUNDARY if abs(end[2]) > FAIL_THETA else RUNNING)
        else:
            assert (reward, status) == (-10.0, BOUNDARY)


@pytest.mark.parametrize("sample_time", LONG_TIMES)
def test_a_force_of_1e8_really_overflows_the_pendulum(sample_time):
    # So the training, evaluation and environment tests below do meet non-finite states.
    assert not any(np.all(np.isfinite(end)) for end in _pendulum_ends(1e8, sample_time))


@pytest.fixture(scope="module", params=HUGE_FORCES, ids=lambda f: f"F={f:g}")
def pendulum_learner(request):
    """SDQL on the pendulum choosing T in {5 s, 30 s} with forces {−F, 0, F} N."""
    force = request.param
    cfg = config.load(
        "pendulum-constant",
        [
            f"sdql.sample_times={list(LONG_TIMES)}",
            f"task.forces=[{-force}, 0.0, {force}]",
            # A hold may not outlast the episode (it would be refused), so the time
            # limit spans two of the longest holds.
            f"task.max_time={2 * max(LONG_TIMES)}",
        ],
    )
    return force, config.build_learner(cfg).learn(300)


def test_training_with_long_holds_and_huge_forces_stays_finite(pendulum_learner):
    _, learner = pendulum_learner
    assert np.all(np.isfinite(learner.q_table_))
    assert np.all(np.isfinite(learner.v_sample_time_))
    curves = learner.curves_
    assert np.all(np.isfinite(curves["average_reward"]))
    assert set(np.unique(curves["outcome"])) <= {BOUNDARY, TIMEOUT}
    # Both candidates ran (ε_T = 0.7), so each T's Q slice met these holds.
    assert np.all(learner.sample_time_visits_ > 0)


@pytest.mark.parametrize("sample_time", LONG_TIMES)
def test_greedy_evaluation_with_huge_forces_fails_diverged_rollouts(pendulum_learner, sample_time):
    force, learner = pendulum_learner
    evaluation = learner.evaluate(40, sample_time=sample_time, keep=40)
    assert np.all(np.isfinite(evaluation.returns))
    pushes = 0
    for (states, actions), outcome in zip(
        evaluation.trajectories, evaluation.outcomes, strict=True
    ):
        assert np.all(np.isfinite(states[:-1]))  # only the last hold can diverge
        if not np.all(np.isfinite(states[-1])):
            assert outcome == BOUNDARY
        # Actions index (−F, 0, F): at 1e8 N the last hold diverges exactly when it pushed.
        pushed = bool(actions[-1] != 1)
        pushes += pushed
        if force == 1e8:
            assert bool(np.all(np.isfinite(states[-1]))) is not pushed
    if force == 1e8:
        assert pushes > 0


@pytest.mark.parametrize("sample_time", LONG_TIMES)
@pytest.mark.parametrize("force", HUGE_FORCES)
def test_env_step_with_huge_force_terminates_with_a_finite_observation(force, sample_time):
    env = gym.make(
        "sdql/CartPole-v0", sample_time=sample_time, task=BalanceTask(forces=(-force, 0.0, force))
    )
    obs0, _ = env.reset(seed=0)
    with warnings.catch_warnings():
        # Gymnasium's passive checker warns when an observation is outside the Box (NaN is).
        warnings.simplefilter("error")
        obs, reward, terminated, truncated, info = env.step(2)
    state = env.unwrapped.state
    diverged = not np.all(np.isfinite(state))
    assert info["diverged"] is diverged
    assert diverged is (force == 1e8)
    assert np.all(np.isfinite(obs))
    assert env.observation_space.contains(obs)
    if diverged:
        np.testing.assert_array_equal(obs, obs0)  # the last observation stands
        assert (reward, terminated, truncated, info["outcome"]) == (-10.0, True, False, "boundary")
        assert info["success"] is False
    else:
        assert terminated == (abs(state[2]) > FAIL_THETA)
    obs, _ = env.reset(seed=1)  # a diverged episode leaves nothing behind
    assert np.all(np.isfinite(env.unwrapped.state))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_env_keeps_its_observation_finite_when_the_state_diverges(env_id):
    env = gym.make(env_id)
    obs0, _ = env.reset(seed=0)
    env.unwrapped.state[-1] = math.nan  # as a diverged hold would leave it
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        obs, reward, terminated, _, info = env.step(0)
    assert (terminated, info["outcome"], info["diverged"]) == (True, "boundary", True)
    task = env.unwrapped.task
    assert reward == getattr(task, "reward_boundary", getattr(task, "reward_fail", None))
    np.testing.assert_array_equal(obs, obs0)


def test_gym_sdql_on_diverging_pendulum_stays_finite():
    task = BalanceTask(forces=(-1e8, 0.0, 1e8), max_time=2 * max(LONG_TIMES))
    env = gym.make("sdql/CartPole-v0", task=task)
    grid = QGrid(low=(-10.0, -0.2, -0.5), high=(10.0, 0.2, 0.5), bins=(3, 5, 5))
    learner = GymSDQL(env, grid, sample_times=LONG_TIMES, seed=0).learn(60)
    assert np.all(np.isfinite(learner.q_table_))
    assert np.all(np.isfinite(learner.v_sample_time_))
    assert np.all(np.isfinite(learner.curves_["average_reward"]))
    assert np.count_nonzero(learner.curves_["outcome"] == BOUNDARY) > 0


# --------------------------------------------------------------------------------------
# Dynamics learning: a diverged hold or a fully decayed candidate measures nothing
# --------------------------------------------------------------------------------------


def _first_order_dyn():
    """One FODL channel on the heading ψ (state 2, command 0) with two candidate τ."""
    spec = np.array([[1, 2, -1, 0, 0]], dtype=np.int64)
    candidates = np.array([[[0.2, 0.0], [0.5, 0.0]]])
    return Dynamics(
        spec,
        candidates,
        np.array([2], dtype=np.int64),
        np.zeros((1, 2)),  # V^π
        np.zeros((1, 2)),  # local V
        np.zeros((1, 2), dtype=np.int64),  # visits
        np.zeros((1, 4, 8)),  # transitions
        np.zeros(1, dtype=np.int64),
        _rng.new_state(np.random.SeedSequence(0)),
        np.zeros(4),  # ε schedule
        0.1,  # α
        0.0,  # noise
        np.zeros((0, 1, 2)),  # history
    )


@pytest.mark.parametrize("psi", [0.3, math.nan, math.inf])
def test_dynamics_observe_skips_a_diverged_measurement(psi):
    dyn = _first_order_dyn()
    scratch = np.zeros((1, SCRATCH_COLUMNS))
    choice = np.zeros(1, dtype=np.int64)
    state = np.array([0.0, 0.0, psi])
    dynamics_observe(dyn, state, np.array([0.5]), 0.05, True, scratch, choice)
    local, visits, n_transitions = dyn.local, dyn.visits, dyn.n_transitions
    assert np.all(np.isfinite(local))
    measured = math.isfinite(psi)
    assert visits[0, 0] == int(measured)
    assert n_transitions[0] == int(measured)


@pytest.mark.parametrize("b", [0.0, 5e-324])
def test_implied_rate_of_a_fully_decayed_candidate_is_finite(b):
    # A candidate with e^{-ζω_n T} below the double range has a = b = c = d = 0 (or
    # subnormal); numba raised ZeroDivisionError on b = 0 and 0·inf is NaN.
    rate = implied_rate(0.4, 0.1, 0.0, 0.0, b, 0.0, 0.0)
    assert rate == 0.0
    # An ordinary candidate is untouched: e_now = a e + b ė, ė_now = c e + d ė.
    a, bb, c, d, e, rate0 = 0.5, 0.1, -2.0, 0.3, 0.4, 1.5
    assert implied_rate(e, a * e + bb * rate0, 0.0, a, bb, c, d) == pytest.approx(
        c * e + d * rate0, rel=1e-14
    )


# --------------------------------------------------------------------------------------
# Sample-time shaping: an overflowing f(T) is refused before it can make V_T NaN
# --------------------------------------------------------------------------------------


def test_an_infinite_shaping_factor_would_make_rewards_nan():
    factor = shaping_factor(SHAPINGS.index("exp"), 710.0)
    assert factor == math.inf
    assert math.isnan(shaped_reward(0.0, factor, 0))  # the neutral reward: 0·inf


@pytest.mark.parametrize(
    ("shaping", "largest_ok", "too_long"),
    [
        ("exp", 690.0, 691.0),
        ("cube", 1e99, 1e101),
        ("square", 1e149, 1e151),
        ("quadratic", 1e149, 1e151),
        ("linear", 1e299, 1e301),
    ],
)
def test_check_sample_times_refuses_an_overflowing_factor(shaping, largest_ok, too_long):
    check_sample_times(shaping, [0.01, largest_ok])
    assert shaping_factor(SHAPINGS.index(shaping), largest_ok) <= LARGEST_FACTOR
    with pytest.raises(ValueError, match=r"^sdql\.sample_times\[1\] must keep f\(T\) <= 1e\+300"):
        check_sample_times(shaping, [0.01, too_long])


def test_check_sample_times_accepts_any_t_without_shaping():
    check_sample_times("none", [1e-300, 1e300])
