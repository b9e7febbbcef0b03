"""Compiled twins of Gymnasium's classic control: CartPole-v1, MountainCar-v0, Acrobot-v1.

A twin is a discrete-time plant: one step of it is one ``env.step`` of the Gymnasium
environment, the same floating-point operations in the same order, so the compiled
loop runs the environment's own equations without Python in the loop. Its hold of T is
``round(T / h)`` steps of the environment (``h`` is the environment's step: its
``tau`` or ``dt``, or ``inner_dt``), and it ends early as ``SampleTimeWrapper`` does:
at the environment's termination or at its ``max_episode_steps``.

The state is the environment's own (``env.unwrapped.state``) followed by three entries
the hold writes and the twin task reads (:data:`COUNTERS`): the steps since the
reset, the steps of the last hold, and whether the last hold ended at a termination.
The input is the Gymnasium action index.

Whether a twin still matches the installed Gymnasium is checked by
:func:`sdql.envs.twins.compare` (and by the test suite, over 10⁴ random steps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from sdql import compiled

#: The entries after the environment's state: steps since the reset, steps of the last
#: hold, 1.0 if the last hold ended at a termination.
COUNTERS = ("elapsed_steps", "hold_steps", "terminated")

# The step and the termination of one twin, bound per twin by its hold_bindings.
twin_map = compiled.unbound("twin_map")
twin_terminal = compiled.unbound("twin_terminal")


@compiled.template(allocates=False)
def twin_hold(state, u, params, sample_time, h, work):
    """Hold action ``u[0]`` for ``round(T / h)`` steps of the environment, stopping at a
    termination or at the step limit ``params[0]``; returns the steps taken."""  # pragma: no cover
    n = state.shape[0]
    elapsed, held, ended = n - 3, n - 2, n - 1
    k = max(math.floor(sample_time / h + 0.5), 1)
    steps = 0
    state[ended] = 0.0
    for _ in range(k):
        if state[elapsed] >= params[0]:  # gymnasium's TimeLimit truncates the hold
            break
        twin_map(state, u, params, work)
        state[elapsed] += 1.0
        steps += 1
        if twin_terminal(state, params):
            state[ended] = 1.0
            break
    state[held] = float(steps)
    return steps


class TwinPlant:
    """What the three twins share: the step limit first in their parameters, the
    counters after their state, and a hold bound to their step and termination."""

    env_id: ClassVar[str] = ""
    env_state_names: ClassVar[tuple[str, ...]] = ()
    input_names: ClassVar[tuple[str, ...]] = ("action",)
    #: The environment's step in s (its tau or dt); None when it has none.
    env_dt: ClassVar[float | None] = None
    max_steps: int

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.env_state_names + COUNTERS

    @property
    def kernels(self) -> tuple[Any, Any]:
        """The compiled ``(step, terminal)`` of the environment."""
        raise NotImplementedError

    @property
    def hold_bindings(self) -> dict[str, Any]:
        """What replaces the RK4 hold for this plant (see ``problem_bindings``)."""
        step, terminal = self.kernels
        return {"plant_hold": twin_hold, "twin_map": step, "twin_terminal": terminal}

    def constants(self) -> list[float]:
        """The environment's constants, in the order its step reads them after params[0]."""
        raise NotImplementedError

    def as_array(self) -> np.ndarray:
        return np.array([float(self.max_steps), *self.constants()], dtype=np.float64)


# ------------------------------------------------------------------ CartPole-v1
@compiled.kernel(cache=True)
def cartpole_step(state, u, params, work):  # pragma: no cover - compiled
    """CartPoleEnv.step, Euler: params (limit, g, m_cart, m_pole, total, half length,
    m_pole·half length, force, tau)."""
    gravity, masspole, total_mass = params[1], params[3], params[4]
    length, polemass_length, force_mag, tau = params[5], params[6], params[7], params[8]
    x, x_dot, theta, theta_dot = state[0], state[1], state[2], state[3]
    force = force_mag if u[0] == 1.0 else -force_mag
    costheta = math.cos(theta)
    sintheta = math.sin(theta)
    temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass
    thetaacc = (gravity * sintheta - costheta * temp) / (
        length * (4.0 / 3.0 - masspole * (costheta * costheta) / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    state[0] = x + tau * x_dot
    state[1] = x_dot + tau * xacc
    state[2] = theta + tau * theta_dot
    state[3] = theta_dot + tau * thetaacc


@compiled.kernel(cache=True)
def cartpole_terminal(state, params):  # pragma: no cover - compiled
    """|x| beyond 2.4 m or |θ| beyond 12°: params[9], params[10]."""
    x, theta = state[0], state[2]
    return x < -params[9] or x > params[9] or theta < -params[10] or theta > params[10]


@dataclass(frozen=True)
class CartPoleTwin(TwinPlant):
    """Gymnasium's ``CartPole-v1`` (its ``CartPoleEnv`` defaults; state x, ẋ, θ, θ̇)."""

    max_steps: int = 500
    env_id: ClassVar[str] = "CartPole-v1"
    env_state_names: ClassVar[tuple[str, ...]] = ("x", "x_dot", "theta", "theta_dot")
    env_dt: ClassVar[float | None] = 0.02

    @property
    def kernels(self) -> tuple[Any, Any]:
        return cartpole_step, cartpole_terminal

    def constants(self) -> list[float]:
        gravity, masscart, masspole, length = 9.8, 1.0, 0.1, 0.5
        total_mass = masspole + masscart
        return [
            gravity,
            masscart,
            masspole,
            total_mass,
            length,
            masspole * length,
            10.0,  # force_mag
            0.02,  # tau
            2.4,  # x_threshold
            12 * 2 * math.pi / 360,  # theta_threshold_radians
        ]


# --------------------------------------------------------------- MountainCar-v0
@compiled.kernel(cache=True)
def mountaincar_step(state, u, params, work):  # pragma: no cover - compiled
    """MountainCarEnv.step: params (limit, min and max position, max speed, force,
    gravity, goal position, goal velocity)."""
    min_position, max_position, max_speed = params[1], params[2], params[3]
    force, gravity = params[4], params[5]
    position, velocity = state[0], state[1]
    velocity += (u[0] - 1.0) * force + math.cos(3.0 * position) * (-gravity)
    velocity = min(max(velocity, -max_speed), max_speed)
    position += velocity
    position = min(max(position, min_position), max_position)
    if position == min_position and velocity < 0.0:
        velocity = 0.0
    state[0] = position
    state[1] = velocity


@compiled.kernel(cache=True)
def mountaincar_terminal(state, params):  # pragma: no cover - compiled
    return state[0] >= params[6] and state[1] >= params[7]


@dataclass(frozen=True)
class MountainCarTwin(TwinPlant):
    """Gymnasium's ``MountainCar-v0`` (state position, velocity); it has no dt."""

    max_steps: int = 200
    env_id: ClassVar[str] = "MountainCar-v0"
    env_state_names: ClassVar[tuple[str, ...]] = ("position", "velocity")

    @property
    def kernels(self) -> tuple[Any, Any]:
        return mountaincar_step, mountaincar_terminal

    def constants(self) -> list[float]:
        return [-1.2, 0.6, 0.07, 0.001, 0.0025, 0.5, 0.0]


# ------------------------------------------------------------------- Acrobot-v1
# params: limit, m1, m2, l1, lc1, lc2, I1, I2, g, dt, max |θ̇1|, max |θ̇2|, 2.0.
# The last is the exponent of AcrobotEnv's squares: numpy's ``x**2`` of a float64 calls
# libm's pow, which differs from x*x in the last bit about once in 1,000 calls, and the
# double pendulum is chaotic enough to make such a bit a different episode. An exponent
# known at compile time would let LLVM rewrite pow(x, 2) as x*x; one read from params
# keeps the call to pow.
@compiled.kernel(cache=True)
def acrobot_derivative(s, torque, params, out):  # pragma: no cover - compiled
    """AcrobotEnv._dsdt ("book" dynamics) at ``s`` (θ1, θ2, θ̇1, θ̇2), written to ``out``."""
    m1, m2, l1, lc1, lc2 = params[1], params[2], params[3], params[4], params[5]
    i1, i2, g, two = params[6], params[7], params[8], params[12]
    theta1, theta2, dtheta1, dtheta2 = s[0], s[1], s[2], s[3]
    d1 = m1 * lc1**two + m2 * (l1**two + lc2**two + 2.0 * l1 * lc2 * math.cos(theta2)) + i1 + i2
    d2 = m2 * (lc2**two + l1 * lc2 * math.cos(theta2)) + i2
    phi2 = m2 * lc2 * g * math.cos(theta1 + theta2 - math.pi / 2.0)
    phi1 = (
        -m2 * l1 * lc2 * dtheta2**two * math.sin(theta2)
        - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * math.sin(theta2)
        + (m1 * lc1 + m2 * l1) * g * math.cos(theta1 - math.pi / 2.0)
        + phi2
    )
    ddtheta2 = (
        torque + d2 / d1 * phi1 - m2 * l1 * lc2 * dtheta1**two * math.sin(theta2) - phi2
    ) / (m2 * lc2**two + i2 - d2**two / d1)
    ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
    out[0] = dtheta1
    out[1] = dtheta2
    out[2] = ddtheta1
    out[3] = ddtheta2


@compiled.kernel(cache=True)
def acrobot_step(state, u, params, work):  # pragma: no cover - compiled
    """AcrobotEnv.step: one RK4 step of dt (acrobot.rk4), then the angles wrapped to
    [−π, π] and the rates bounded."""
    torque = u[0] - 1.0
    dt = params[9]
    dt2 = dt / 2.0
    k1, k2, k3, k4, probe = work[0], work[1], work[2], work[3], work[4]
    acrobot_derivative(state, torque, params, k1)
    for i in range(4):
        probe[i] = state[i] + dt2 * k1[i]
    acrobot_derivative(probe, torque, params, k2)
    for i in range(4):
        probe[i] = state[i] + dt2 * k2[i]
    acrobot_derivative(probe, torque, params, k3)
    for i in range(4):
        probe[i] = state[i] + dt * k3[i]
    acrobot_derivative(probe, torque, params, k4)
    sixth = dt / 6.0
    for i in range(4):
        state[i] = state[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    for i in range(2):
        while state[i] > math.pi:
            state[i] = state[i] - 2.0 * math.pi
        while state[i] < -math.pi:
            state[i] = state[i] + 2.0 * math.pi
    state[2] = min(max(state[2], -params[10]), params[10])
    state[3] = min(max(state[3], -params[11]), params[11])


@compiled.kernel(cache=True)
def acrobot_terminal(state, params):  # pragma: no cover - compiled
    """The free end above the bar by one link length."""
    return -math.cos(state[0]) - math.cos(state[1] + state[0]) > 1.0


@dataclass(frozen=True)
class AcrobotTwin(TwinPlant):
    """Gymnasium's ``Acrobot-v1`` (state θ1, θ2, θ̇1, θ̇2; no torque noise)."""

    max_steps: int = 500
    env_id: ClassVar[str] = "Acrobot-v1"
    env_state_names: ClassVar[tuple[str, ...]] = ("theta1", "theta2", "theta1_dot", "theta2_dot")
    env_dt: ClassVar[float | None] = 0.2

    @property
    def kernels(self) -> tuple[Any, Any]:
        return acrobot_step, acrobot_terminal

    def constants(self) -> list[float]:
        return [1.0, 1.0, 1.0, 0.5, 0.5, 1.0, 1.0, 9.8, 0.2, 4 * math.pi, 9 * math.pi, 2.0]


#: The twins by Gymnasium id.
TWINS: dict[str, type[TwinPlant]] = {
    cls.env_id: cls for cls in (CartPoleTwin, MountainCarTwin, AcrobotTwin)
}
