"""Robot at constant speed that steers its heading (Eq. 3.52–3.54 and 4.51)."""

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


@compiled.kernel
def heading_robot_1_derivative(state, u, params, out):  # pragma: no cover - compiled
    """Eq. 3.52–3.54: state (x, y, ψ), input (ψ_c,), params (V, τ_ψ, ω_n, ζ)."""
    speed = params[0]
    psi = state[2]
    out[0] = speed * math.cos(psi)
    out[1] = speed * math.sin(psi)
    out[2] = first_order_rate(psi, u[0], params[1])


@compiled.kernel
def heading_robot_2_derivative(state, u, params, out):  # pragma: no cover - compiled
    """Eq. 3.52–3.53 with 4.51: state (x, y, ψ, ψ̇), input (ψ_c,), params (V, τ_ψ, ω_n, ζ)."""
    speed = params[0]
    psi = state[2]
    out[0] = speed * math.cos(psi)
    out[1] = speed * math.sin(psi)
    out[2] = state[3]
    out[3] = second_order_accel(psi, state[3], u[0], params[2], params[3])


@dataclass(frozen=True)
class HeadingRobotParams:
    """Robot moving at constant speed V whose heading follows a commanded heading ψ_c.

    .. math::
        \\dot x = V\\cos\\psi,\\quad \\dot y = V\\sin\\psi,\\quad
        \\dot\\psi = (\\psi_c-\\psi)/\\tau_\\psi \\;\\text{(order 1)}\\quad\\text{or}\\quad
        \\ddot\\psi = -2\\zeta\\omega_n\\dot\\psi + \\omega_n^2(\\psi_c-\\psi)\\;\\text{(order 2)}

    Parameters
    ----------
    speed : float
        Forward speed V in m/s (> 0). The dissertation does not state it for §3.4.2;
        1 m/s is the speed of its homogeneous agents in Chapter 5.
    heading_order : int
        1 for Eq. 3.54, 2 for Eq. 4.51.
    tau_heading : float
        Heading time constant τ_ψ in s (> 0), used when ``heading_order == 1``.
    omega_heading : float
        Heading natural frequency ω_n in rad/s (> 0), used when ``heading_order == 2``.
    zeta_heading : float
        Heading damping ratio ζ (>= 0), used when ``heading_order == 2``.

    Notes
    -----
    State ``(x [m], y [m], ψ [rad])`` for order 1 and ``(x, y, ψ, ψ̇ [rad/s])`` for
    order 2; input ``(ψ_c [rad],)``. ψ is not wrapped: it is the integrated angle.
    """

    speed: float = 1.0  # m/s
    heading_order: int = 1
    tau_heading: float = 0.2  # s
    omega_heading: float = 6.0  # rad/s
    zeta_heading: float = 0.8  # dimensionless

    input_names = ("heading_command",)

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed", _validate.positive("speed", self.speed))
        order, tau, omega, zeta = validate_heading(
            self.heading_order, self.tau_heading, self.omega_heading, self.zeta_heading
        )
        object.__setattr__(self, "heading_order", order)
        object.__setattr__(self, "tau_heading", tau)
        object.__setattr__(self, "omega_heading", omega)
        object.__setattr__(self, "zeta_heading", zeta)

    @property
    def state_names(self) -> tuple[str, ...]:
        base = ("x", "y", "psi")
        return base if self.heading_order == 1 else (*base, "psi_dot")

    @property
    def fastest_rate(self) -> float:
        """Fastest eigenvalue magnitude in 1/s (see :func:`sdql.integrate.check_step`)."""
        return heading_rate(
            self.heading_order, self.tau_heading, self.omega_heading, self.zeta_heading
        )

    @property
    def derivative(self):
        if self.heading_order == 1:
            return heading_robot_1_derivative
        return heading_robot_2_derivative

    def as_array(self) -> np.ndarray:
        return np.array(
            [self.speed, self.tau_heading, self.omega_heading, self.zeta_heading],
            dtype=np.float64,
        )
