"""Robot with first-order speed and first- or second-order heading (Eq. 4.60–4.63, 5.5–5.9)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdql import _validate, compiled
from sdql.systems.heading import (
    first_order_rate,
    heading_rate,
    second_order_accel,
    validate_heading,
)


@compiled.kernel(cache=True, inline=True)
def _speed_rate(speed, speed_command, max_speed, tau_speed):  # pragma: no cover
    # The commanded speed is limited to [0, V_max]: V_max is the agent's known top speed.
    command = min(max(speed_command, 0.0), max_speed)
    return (command - speed) / tau_speed


@compiled.kernel
def speed_heading_robot_1_derivative(state, u, params, out):  # pragma: no cover
    """Eq. 5.5–5.8: state (x, y, V, ψ), input (V_c, ψ_c), params (V_max, τ_V, τ_ψ, ω_n, ζ)."""
    speed = state[2]
    psi = state[3]
    out[0] = speed * math.cos(psi)
    out[1] = speed * math.sin(psi)
    out[2] = _speed_rate(speed, u[0], params[0], params[1])
    out[3] = first_order_rate(psi, u[1], params[2])


@compiled.kernel
def speed_heading_robot_2_derivative(state, u, params, out):  # pragma: no cover
    """Eq. 4.60–4.63: state (x, y, V, ψ, ψ̇), input (V_c, ψ_c), params (V_max, τ_V, τ_ψ, ω_n, ζ)."""
    speed = state[2]
    psi = state[3]
    out[0] = speed * math.cos(psi)
    out[1] = speed * math.sin(psi)
    out[2] = _speed_rate(speed, u[0], params[0], params[1])
    out[3] = state[4]
    out[4] = second_order_accel(psi, state[4], u[1], params[3], params[4])


@dataclass(frozen=True)
class SpeedHeadingRobotParams:
    """Robot whose speed follows a commanded speed and whose heading follows a command.

    .. math::
        \\dot x = V\\cos\\psi,\\quad \\dot y = V\\sin\\psi,\\quad
        \\dot V = (V_c - V)/\\tau_V,

    with the heading law of :class:`~sdql.systems.HeadingRobotParams`.

    Parameters
    ----------
    max_speed : float
        Known top speed V_max in m/s (> 0); the commanded speed is clipped to [0, V_max].
    tau_speed : float
        Speed time constant τ_V in s (> 0).
    heading_order, tau_heading, omega_heading, zeta_heading
        As in :class:`~sdql.systems.HeadingRobotParams`.

    Notes
    -----
    State ``(x [m], y [m], V [m/s], ψ [rad])`` for order 1 and ``(x, y, V, ψ, ψ̇ [rad/s])``
    for order 2; input ``(V_c [m/s], ψ_c [rad])``.
    """

    max_speed: float = 1.0  # m/s
    tau_speed: float = 1.0  # s
    heading_order: int = 1
    tau_heading: float = 0.2  # s
    omega_heading: float = 6.0  # rad/s
    zeta_heading: float = 0.8  # dimensionless

    input_names = ("speed_command", "heading_command")

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_speed", _validate.positive("max_speed", self.max_speed))
        object.__setattr__(self, "tau_speed", _validate.positive("tau_speed", self.tau_speed))
        order, tau, omega, zeta = validate_heading(
            self.heading_order, self.tau_heading, self.omega_heading, self.zeta_heading
        )
        object.__setattr__(self, "heading_order", order)
        object.__setattr__(self, "tau_heading", tau)
        object.__setattr__(self, "omega_heading", omega)
        object.__setattr__(self, "zeta_heading", zeta)

    @property
    def state_names(self) -> tuple[str, ...]:
        base = ("x", "y", "speed", "psi")
        return base if self.heading_order == 1 else (*base, "psi_dot")

    @property
    def fastest_rate(self) -> float:
        """Fastest eigenvalue magnitude in 1/s (see :func:`sdql.integrate.check_step`)."""
        heading = heading_rate(
            self.heading_order, self.tau_heading, self.omega_heading, self.zeta_heading
        )
        return max(1.0 / self.tau_speed, heading)

    @property
    def derivative(self):
        if self.heading_order == 1:
            return speed_heading_robot_1_derivative
        return speed_heading_robot_2_derivative

    def as_array(self) -> np.ndarray:
        return np.array(
            [
                self.max_speed,
                self.tau_speed,
                self.tau_heading,
                self.omega_heading,
                self.zeta_heading,
            ],
            dtype=np.float64,
        )
