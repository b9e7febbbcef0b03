"""The plants: compiled equations against independent references, closed forms and checks.

Every reference derivative here is written from the dissertation's equations with NumPy
and never calls the compiled code, so a match checks both the RK4 integrator and the
equations (and the order in which ``as_array`` packs the parameters). The cart-pole
reference solves the Euler–Lagrange equations A.27 and A.29 as a 2×2 linear system
rather than reusing the eliminated form of Eq. 3.39.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_less
from scipy.integrate import solve_ivp

from sdql.integrate import advance
from sdql.systems import (
    CartPoleParams,
    HeadingRobotParams,
    PlanarRobotParams,
    SpeedHeadingRobotParams,
)

SAMPLE = 0.1  # s, sample time of the piecewise-constant input
DURATION = 10.0  # s
H = 0.01  # s, RK4 step
TOL = 1e-6  # absolute, on every state at every sample


# --------------------------------------------------------------------------------------
# Independent NumPy references: f(t, state, u) -> d(state)/dt
# --------------------------------------------------------------------------------------


def _cartpole_reference(p: CartPoleParams) -> Callable:
    big_m, m, length, g = p.cart_mass, p.pole_mass, p.pole_length, p.gravity

    def f(_t, s, u):
        _x, x_dot, theta, theta_dot = s
        c, sn = np.cos(theta), np.sin(theta)
        # A.27: (M+m) ẍ + m L cosθ θ̈ = F + m L θ̇² sinθ ;  A.29: cosθ ẍ + L θ̈ = g sinθ
        lhs = np.array([[big_m + m, m * length * c], [c, length]])
        rhs = np.array([u[0] + m * length * theta_dot**2 * sn, g * sn])
        x_ddot, theta_ddot = np.linalg.solve(lhs, rhs)
        return np.array([x_dot, x_ddot, theta_dot, theta_ddot])

    return f


def _planar_reference(p: PlanarRobotParams) -> Callable:
    def f(_t, s, u):
        return (np.asarray(u) - s) / p.tau  # Eq. 2.9

    return f


def _heading_law(p, psi, psi_dot, psi_c):
    """Return the heading rows of the derivative: Eq. 3.54 or Eq. 4.51."""
    if p.heading_order == 1:
        return [(psi_c - psi) / p.tau_heading]
    w, z = p.omega_heading, p.zeta_heading
    return [psi_dot, w**2 * (psi_c - psi) - 2.0 * z * w * psi_dot]


def _heading_robot_reference(p: HeadingRobotParams) -> Callable:
    def f(_t, s, u):
        psi = s[2]
        psi_dot = s[3] if p.heading_order == 2 else 0.0
        rows = [p.speed * np.cos(psi), p.speed * np.sin(psi)]  # Eq. 3.52-3.53
        return np.array(rows + _heading_law(p, psi, psi_dot, u[0]))

    return f


def _speed_heading_reference(p: SpeedHeadingRobotParams) -> Callable:
    def f(_t, s, u):
        speed, psi = s[2], s[3]
        psi_dot = s[4] if p.heading_order == 2 else 0.0
        v_command = np.clip(u[0], 0.0, p.max_speed)
        rows = [
            speed * np.cos(psi),  # Eq. 4.60
            speed * np.sin(psi),  # Eq. 4.61
            (v_command - speed) / p.tau_speed,  # Eq. 4.62
        ]
        return np.array(rows + _heading_law(p, psi, psi_dot, u[1]))

    return f


def reference(plant) -> Callable:
    if isinstance(plant, CartPoleParams):
        return _cartpole_reference(plant)
    if isinstance(plant, PlanarRobotParams):
        return _planar_reference(plant)
    if isinstance(plant, HeadingRobotParams):
        return _heading_robot_reference(plant)
    if isinstance(plant, SpeedHeadingRobotParams):
        return _speed_heading_reference(plant)
    raise TypeError(plant)


def solve_reference(plant, state, u, span: float) -> np.ndarray:
    sol = solve_ivp(
        reference(plant),
        (0.0, span),
        np.asarray(state, dtype=float),
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        args=(np.asarray(u, dtype=float),),
    )
    assert sol.success, sol.message
    return sol.y[:, -1]


# --------------------------------------------------------------------------------------
# Cases: plant, initial state, and a sampler of held inputs
# --------------------------------------------------------------------------------------


# Input amplitudes: each held input jumps every 0.1 s, and the RK4 error at h = 0.01 grows
# with the jumps (fourth order: halving h divides it by 16). Forces of ±10 N and heading
# commands within ±45° (the range of Eq. 3.55) keep it below 1e-6 over the 10 s run.
def _force(rng):
    return np.array([rng.uniform(-10.0, 10.0)])


def _position_command(rng):
    return rng.uniform(-10.0, 10.0, size=2)


def _heading_command(rng):
    return np.array([rng.uniform(-math.pi / 4, math.pi / 4)])


def _speed_heading_command(max_speed):
    def sample(rng):
        # Beyond [0, V_max] on both sides so the clipping is exercised.
        v_command = rng.uniform(-0.5, max_speed + 0.5)
        return np.array([v_command, rng.uniform(-math.pi / 4, math.pi / 4)])

    return sample


CASES = [
    pytest.param(CartPoleParams(), [0.0, 0.0, 0.3, 0.0], _force, id="cartpole-default"),
    pytest.param(
        # Mars gravity, long light pole. (A short pole, L = 0.8 m, whirls under ±10 N
        # and the RK4 error at h = 0.01 reaches 1e-4: sensitivity, not a wrong equation.)
        CartPoleParams(cart_mass=2.0, pole_mass=0.4, pole_length=2.5, gravity=3.7),
        [0.5, -0.4, -0.2, 0.6],
        _force,
        id="cartpole-custom",
    ),
    pytest.param(PlanarRobotParams(), [1.0, -2.0], _position_command, id="planar-default"),
    pytest.param(PlanarRobotParams(tau=0.7), [-3.0, 4.0], _position_command, id="planar-custom"),
    pytest.param(HeadingRobotParams(), [0.0, 0.0, 0.1], _heading_command, id="heading1-default"),
    pytest.param(
        HeadingRobotParams(speed=2.5, tau_heading=0.35),
        [1.0, -1.0, -0.4],
        _heading_command,
        id="heading1-custom",
    ),
    pytest.param(
        HeadingRobotParams(heading_order=2),
        [0.0, 0.0, 0.1, 0.0],
        _heading_command,
        id="heading2-default",
    ),
    pytest.param(
        HeadingRobotParams(speed=1.5, heading_order=2, omega_heading=3.0, zeta_heading=0.0),
        [2.0, 1.0, 0.5, -0.3],
        _heading_command,
        id="heading2-undamped",
    ),
    pytest.param(
        HeadingRobotParams(speed=0.8, heading_order=2, omega_heading=3.0, zeta_heading=1.3),
        [0.0, 0.0, 0.0, 1.0],
        _heading_command,
        id="heading2-overdamped",
    ),
    pytest.param(
        SpeedHeadingRobotParams(),
        [0.0, 0.0, 0.0, 0.2],
        _speed_heading_command(1.0),
        id="speedheading1-default",
    ),
    pytest.param(
        SpeedHeadingRobotParams(max_speed=2.0, tau_speed=0.5, tau_heading=0.3),
        [1.0, 2.0, 0.5, -0.2],
        _speed_heading_command(2.0),
        id="speedheading1-custom",
    ),
    pytest.param(
        SpeedHeadingRobotParams(heading_order=2),
        [0.0, 0.0, 0.0, 0.2, 0.0],
        _speed_heading_command(1.0),
        id="speedheading2-default",
    ),
    pytest.param(
        # The §4.3.3 robot: V_max = 2 m/s, τ_V = 1 s, ω_n = 6 rad/s, ζ = 0.8.
        SpeedHeadingRobotParams(max_speed=2.0, heading_order=2, omega_heading=6.0),
        [-1.0, 0.5, 1.0, 0.3, -0.5],
        _speed_heading_command(2.0),
        id="speedheading2-sec433",
    ),
    pytest.param(
        SpeedHeadingRobotParams(
            max_speed=1.5, tau_speed=0.4, heading_order=2, omega_heading=2.5, zeta_heading=0.3
        ),
        [0.0, 0.0, 1.2, 0.0, 0.4],
        _speed_heading_command(1.5),
        id="speedheading2-custom",
    ),
]


@pytest.mark.parametrize(("plant", "state0", "command"), CASES)
def test_piecewise_constant_input_matches_solve_ivp(plant, state0, command):
    rng = np.random.default_rng(20240607)
    n_samples = round(DURATION / SAMPLE)
    ours = np.asarray(state0, dtype=float)
    theirs = ours.copy()
    for _ in range(n_samples):
        u = command(rng)
        ours = advance(plant, ours, u, SAMPLE, h=H)
        theirs = solve_reference(plant, theirs, u, SAMPLE)
        assert_allclose(ours, theirs, rtol=0.0, atol=TOL)


@pytest.mark.parametrize("sample_time", [0.001, 0.005, 0.015, 0.07, 1.0])
@pytest.mark.parametrize(("plant", "state0", "command"), CASES[::2])
def test_one_advance_spans_exactly_the_sample_time(plant, state0, command, sample_time):
    # Moving initial states, so that a span off by one step h shifts the state by > 1e-4.
    rng = np.random.default_rng(7)
    state = np.asarray(state0, dtype=float) + rng.uniform(0.5, 1.0, size=len(state0))
    u = command(rng)
    expected = solve_reference(plant, state, u, sample_time)
    assert_allclose(advance(plant, state, u, sample_time, h=H), expected, rtol=0.0, atol=1e-6)
    for wrong in (sample_time + H, sample_time - H):
        wrong_state = solve_reference(plant, state, u, wrong) if wrong > 0 else state
        assert np.max(np.abs(wrong_state - expected)) > 1e-4  # so atol=1e-6 would catch it


# --------------------------------------------------------------------------------------
# Closed forms of the first-order plants
# --------------------------------------------------------------------------------------


def _first_order(initial, command, tau, t):
    return command + (initial - command) * np.exp(-t / tau)


def _run(plant, state, u, n_samples, sample_time):
    states = [np.asarray(state, dtype=float)]
    for _ in range(n_samples):
        states.append(advance(plant, states[-1], u, sample_time, h=H))
    return np.array(states)


@pytest.mark.parametrize("tau", [0.2, 0.5, 3.0])
@pytest.mark.parametrize("sample_time", [0.03, 0.1, 0.25])
def test_planar_robot_closed_form(tau, sample_time):
    plant = PlanarRobotParams(tau=tau)
    x0, command = np.array([4.0, -7.0]), np.array([-6.0, 2.5])
    traj = _run(plant, x0, command, 40, sample_time)
    t = sample_time * np.arange(41)[:, None]
    assert_allclose(traj, _first_order(x0, command, tau, t), rtol=0.0, atol=1e-6)
    # RK4 on a linear plant is exactly x_c + (x0 − x_c) R(−dt/τ)^n with R the degree-4
    # Taylor polynomial of exp, so n and dt are checked to rounding.
    n_steps = math.ceil(round(sample_time / H, 9))
    z = sample_time / n_steps / tau
    growth = (1.0 - z + z**2 / 2 - z**3 / 6 + z**4 / 24) ** n_steps
    exact_rk4 = command + (x0 - command) * growth ** np.arange(41)[:, None]
    assert_allclose(traj, exact_rk4, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize(
    "plant",
    [
        HeadingRobotParams(),
        HeadingRobotParams(speed=3.0, tau_heading=0.6),
        SpeedHeadingRobotParams(tau_heading=0.45, max_speed=2.0),
    ],
)
def test_first_order_heading_closed_form(plant):
    state = np.zeros(len(plant.state_names))
    psi_index = plant.state_names.index("psi")
    state[psi_index] = 1.2
    u = np.zeros(len(plant.input_names))
    u[-1] = -0.7
    traj = _run(plant, state, u, 50, 0.1)
    t = 0.1 * np.arange(51)
    expected = _first_order(1.2, -0.7, plant.tau_heading, t)
    assert_allclose(traj[:, psi_index], expected, rtol=0.0, atol=1e-6)


@pytest.mark.parametrize("heading_order", [1, 2])
@pytest.mark.parametrize(
    ("v0", "v_command", "held"),
    [
        (0.0, 1.5, 1.5),  # inside [0, V_max]
        (0.3, 5.0, 2.0),  # above V_max: clipped to V_max
        (1.8, -1.0, 0.0),  # below 0: clipped to 0
        (2.0, 2.0, 2.0),  # at the limit
    ],
)
@pytest.mark.parametrize("tau_speed", [0.4, 1.0])
def test_speed_closed_form_with_clipped_command(heading_order, v0, v_command, held, tau_speed):
    plant = SpeedHeadingRobotParams(max_speed=2.0, tau_speed=tau_speed, heading_order=heading_order)
    state = np.zeros(len(plant.state_names))
    state[2] = v0
    traj = _run(plant, state, np.array([v_command, 0.5]), 60, 0.1)
    expected = _first_order(v0, held, tau_speed, 0.1 * np.arange(61))
    assert_allclose(traj[:, 2], expected, rtol=0.0, atol=1e-6)


@pytest.mark.parametrize(
    "plant",
    [
        HeadingRobotParams(),
        HeadingRobotParams(speed=2.2, tau_heading=0.5),
        HeadingRobotParams(heading_order=2),
        HeadingRobotParams(speed=0.7, heading_order=2, omega_heading=2.0, zeta_heading=0.0),
    ],
)
@pytest.mark.parametrize("psi", [0.0, 0.4, -2.5])
def test_constant_heading_is_a_straight_line(plant, psi):
    state = np.array([1.0, -2.0, psi, 0.0][: len(plant.state_names)])
    traj = _run(plant, state, np.array([psi]), 30, 0.1)
    t = 0.1 * np.arange(31)
    assert_allclose(traj[:, 0], 1.0 + plant.speed * t * np.cos(psi), rtol=0.0, atol=1e-12)
    assert_allclose(traj[:, 1], -2.0 + plant.speed * t * np.sin(psi), rtol=0.0, atol=1e-12)
    assert_allclose(traj[:, 2], psi, rtol=0.0, atol=0.0)


def test_speed_heading_robot_at_constant_speed_and_heading_is_a_straight_line():
    plant = SpeedHeadingRobotParams(max_speed=2.0, heading_order=2)
    traj = _run(plant, np.array([0.0, 1.0, 1.3, 0.9, 0.0]), np.array([1.3, 0.9]), 30, 0.1)
    t = 0.1 * np.arange(31)
    assert_allclose(traj[:, 0], 1.3 * t * np.cos(0.9), rtol=0.0, atol=1e-12)
    assert_allclose(traj[:, 1], 1.0 + 1.3 * t * np.sin(0.9), rtol=0.0, atol=1e-12)


# --------------------------------------------------------------------------------------
# Conservation in the unforced pendulum
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "plant",
    [
        CartPoleParams(),
        CartPoleParams(cart_mass=1.5, pole_mass=0.3, pole_length=0.8, gravity=9.0),
        CartPoleParams(cart_mass=0.8, pole_mass=2.0, pole_length=3.0, gravity=1.62),
    ],
)
@pytest.mark.parametrize(("x_dot", "theta_dot"), [(0.0, 0.0), (0.4, -0.7), (-1.0, 1.5)])
def test_unforced_pendulum_conserves_energy_and_momentum(plant, x_dot, theta_dot):
    traj = _run(plant, np.array([0.0, x_dot, 0.3, theta_dot]), np.array([0.0]), 1000, 0.01)
    energy = plant.energy(traj)
    assert energy.shape == (1001,)
    drift = np.abs(energy - energy[0]) / abs(energy[0])
    assert_array_less(drift, 1e-6)
    # No horizontal external force: ∂L/∂ẋ (Eq. A.21) is conserved too.
    m, big_m, length = plant.pole_mass, plant.cart_mass, plant.pole_length
    momentum = (big_m + m) * traj[:, 1] + m * length * traj[:, 3] * np.cos(traj[:, 2])
    assert_allclose(momentum, momentum[0], rtol=0.0, atol=1e-6)


def test_energy_matches_lagrangian_terms():
    plant = CartPoleParams(cart_mass=2.0, pole_mass=0.5, pole_length=1.5, gravity=9.0)
    x_dot, theta, theta_dot = 0.7, -0.4, 1.1
    # Cart and tip-mass kinetic energy from their velocities (Eq. A.10–A.12) plus U (A.16).
    tip_vx = x_dot + 1.5 * theta_dot * math.cos(theta)
    tip_vy = -1.5 * theta_dot * math.sin(theta)
    expected = 0.5 * 2.0 * x_dot**2 + 0.5 * 0.5 * (tip_vx**2 + tip_vy**2)
    expected += 0.5 * 9.0 * 1.5 * math.cos(theta)
    assert_allclose(plant.energy([3.0, x_dot, theta, theta_dot]), expected, rtol=1e-14)


# --------------------------------------------------------------------------------------
# Parameter validation
# --------------------------------------------------------------------------------------

NOT_POSITIVE = [0.0, -0.0, -1.0, -1e-300, math.nan, math.inf, -math.inf, "1.0", None, True]

POSITIVE_PARAMETERS = [
    (CartPoleParams, {}, "cart_mass"),
    (CartPoleParams, {}, "pole_mass"),
    (CartPoleParams, {}, "pole_length"),
    (CartPoleParams, {}, "gravity"),
    (PlanarRobotParams, {}, "tau"),
    (HeadingRobotParams, {}, "speed"),
    (SpeedHeadingRobotParams, {}, "max_speed"),
    (SpeedHeadingRobotParams, {}, "tau_speed"),
]
# The heading parameters are checked whatever the order.
for _cls in (HeadingRobotParams, SpeedHeadingRobotParams):
    for _order in (1, 2):
        for _name in ("tau_heading", "omega_heading"):
            POSITIVE_PARAMETERS.append((_cls, {"heading_order": _order}, _name))


@pytest.mark.parametrize("value", NOT_POSITIVE, ids=repr)
@pytest.mark.parametrize(
    ("cls", "extra", "name"),
    POSITIVE_PARAMETERS,
    ids=[f"{c.__name__}-{e}-{n}" for c, e, n in POSITIVE_PARAMETERS],
)
def test_non_positive_parameter_is_rejected(cls, extra, name, value):
    with pytest.raises(ValueError, match=rf"^{name} "):
        cls(**extra, **{name: value})


@pytest.mark.parametrize("value", [3, 3.0, np.int64(3), np.float32(3.0)], ids=repr)
@pytest.mark.parametrize(("cls", "extra", "name"), POSITIVE_PARAMETERS)
def test_valid_parameter_is_kept_as_float(cls, extra, name, value):
    plant = cls(**extra, **{name: value})
    assert getattr(plant, name) == 3.0
    assert type(getattr(plant, name)) is float


@pytest.mark.parametrize("cls", [HeadingRobotParams, SpeedHeadingRobotParams])
@pytest.mark.parametrize("heading_order", [1, 2])
@pytest.mark.parametrize("zeta", [-1e-9, -0.5, math.nan, math.inf, "0.8", None])
def test_bad_damping_ratio_is_rejected(cls, heading_order, zeta):
    with pytest.raises(ValueError, match=r"^zeta_heading "):
        cls(heading_order=heading_order, zeta_heading=zeta)


@pytest.mark.parametrize("cls", [HeadingRobotParams, SpeedHeadingRobotParams])
def test_zero_damping_is_allowed(cls):
    plant = cls(heading_order=2, zeta_heading=0)
    assert plant.zeta_heading == 0.0
    state = np.zeros(len(plant.state_names))
    assert np.all(np.isfinite(advance(plant, state, np.ones(len(plant.input_names)), 1.0)))


@pytest.mark.parametrize("cls", [HeadingRobotParams, SpeedHeadingRobotParams])
@pytest.mark.parametrize("order", [3, 0, -1, 1.5, "1", "2", True, False, None])
def test_bad_heading_order_is_rejected(cls, order):
    with pytest.raises(ValueError, match=r"^heading_order "):
        cls(heading_order=order)


@pytest.mark.parametrize("cls", [HeadingRobotParams, SpeedHeadingRobotParams])
@pytest.mark.parametrize(("order", "n_extra"), [(1, 0), (2, 1)])
def test_heading_order_sets_state_size(cls, order, n_extra):
    plant = cls(heading_order=order)
    assert plant.heading_order == order
    base = 3 if cls is HeadingRobotParams else 4
    assert len(plant.state_names) == base + n_extra


# --------------------------------------------------------------------------------------
# Property: finite results, first-order states approach their command monotonically
# --------------------------------------------------------------------------------------


def _floats(low, high):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


@st.composite
def _heading_params(draw, order):
    return {
        "heading_order": order,
        "tau_heading": draw(_floats(0.05, 5.0)),
        "omega_heading": draw(_floats(0.5, 20.0)),
        "zeta_heading": draw(_floats(0.0, 3.0)),
    }


@st.composite
def _cartpole_case(draw):
    plant = CartPoleParams(
        cart_mass=draw(_floats(0.5, 10.0)),
        pole_mass=draw(_floats(0.1, 5.0)),
        pole_length=draw(_floats(0.5, 5.0)),
        gravity=draw(_floats(1.0, 20.0)),
    )
    state = [draw(_floats(-10, 10)), draw(_floats(-5, 5))]
    state += [draw(_floats(-math.pi, math.pi)), draw(_floats(-5, 5))]
    return plant, np.array(state), np.array([draw(_floats(-50, 50))])


@st.composite
def _planar_case(draw):
    plant = PlanarRobotParams(tau=draw(_floats(0.05, 5.0)))
    state = np.array([draw(_floats(-10, 10)), draw(_floats(-10, 10))])
    return plant, state, np.array([draw(_floats(-10, 10)), draw(_floats(-10, 10))])


@st.composite
def _heading_case(draw, order):
    plant = HeadingRobotParams(speed=draw(_floats(0.1, 5.0)), **draw(_heading_params(order)))
    state = [draw(_floats(-10, 10)), draw(_floats(-10, 10)), draw(_floats(-4, 4))]
    if order == 2:
        state.append(draw(_floats(-3, 3)))
    return plant, np.array(state), np.array([draw(_floats(-4, 4))])


@st.composite
def _speed_heading_case(draw, order):
    max_speed = draw(_floats(0.1, 5.0))
    plant = SpeedHeadingRobotParams(
        max_speed=max_speed, tau_speed=draw(_floats(0.05, 5.0)), **draw(_heading_params(order))
    )
    state = [draw(_floats(-10, 10)), draw(_floats(-10, 10))]
    state += [draw(_floats(0.0, 1.5 * max_speed)), draw(_floats(-4, 4))]
    if order == 2:
        state.append(draw(_floats(-3, 3)))
    u = np.array([draw(_floats(-1.0, 2.0 * max_speed)), draw(_floats(-4, 4))])
    return plant, np.array(state), u


def _first_order_channels(plant, u):
    """(state index, command) of every first-order state that should approach its command."""
    if isinstance(plant, PlanarRobotParams):
        return [(0, u[0]), (1, u[1])]
    channels = []
    if isinstance(plant, SpeedHeadingRobotParams):
        channels.append((2, min(max(u[0], 0.0), plant.max_speed)))
    if getattr(plant, "heading_order", None) == 1:
        channels.append((plant.state_names.index("psi"), u[-1]))
    return channels


PROPERTY_CASES = {
    "cartpole": _cartpole_case(),
    "planar": _planar_case(),
    "heading1": _heading_case(1),
    "heading2": _heading_case(2),
    "speedheading1": _speed_heading_case(1),
    "speedheading2": _speed_heading_case(2),
}


@pytest.mark.parametrize("kind", list(PROPERTY_CASES))
@settings(max_examples=40, deadline=None)
@given(data=st.data(), sample_time=_floats(0.001, 1.0))
def test_property_finite_and_monotone_approach(kind, data, sample_time):
    plant, state, u = data.draw(PROPERTY_CASES[kind])
    channels = _first_order_channels(plant, u)
    states = [state]
    for _ in range(3):
        states.append(advance(plant, states[-1], u, sample_time))
    states = np.array(states)
    assert np.all(np.isfinite(states))
    for index, command in channels:
        values = states[:, index]
        slack = 1e-9 * (1.0 + abs(values[0]) + abs(command))
        low, high = min(values[0], command) - slack, max(values[0], command) + slack
        assert np.all((values >= low) & (values <= high)), (index, values, command)
        distance = np.abs(values - command)
        assert np.all(np.diff(distance) <= slack), (index, values, command)
