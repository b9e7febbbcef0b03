"""Inverted pendulum on a cart (dissertation Eq. 3.39 and Appendix A, Eq. A.39)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from sdql import _validate, compiled


@compiled.kernel(cache=True)
def cartpole_derivative(state, u, params, out):  # pragma: no cover - compiled
    """Eq. 3.39: state (x, ẋ, θ, θ̇), input (F,), params (M, m, L, g)."""
    cart_mass = params[0]
    pole_mass = params[1]
    pole_length = params[2]
    gravity = params[3]
    theta = state[2]
    theta_dot = state[3]
    sin_t = math.sin(theta)
    cos_t = math.cos(theta)
    x_ddot = (
        u[0]
        + pole_mass * pole_length * theta_dot * theta_dot * sin_t
        - pole_mass * gravity * sin_t * cos_t
    ) / (cart_mass + pole_mass * sin_t * sin_t)
    out[0] = state[1]
    out[1] = x_ddot
    out[2] = theta_dot
    out[3] = (gravity * sin_t - x_ddot * cos_t) / pole_length


@dataclass(frozen=True)
class CartPoleParams:
    """Cart with a massless rod of length L and a point mass m at its tip.

    θ is measured from the upward vertical, positive in the direction that a positive
    cart displacement would tilt the rod back toward (Appendix A, Figure A.1).

    .. math::
        \\ddot x = \\frac{F + m L \\dot\\theta^2 \\sin\\theta - m g \\sin\\theta\\cos\\theta}
                          {M + m \\sin^2\\theta}, \\qquad
        \\ddot\\theta = \\frac{g \\sin\\theta - \\ddot x \\cos\\theta}{L}

    Parameters
    ----------
    cart_mass : float
        Cart mass M in kg (> 0).
    pole_mass : float
        Tip mass m in kg (> 0).
    pole_length : float
        Rod length L in m (> 0).
    gravity : float
        Gravitational acceleration g in m/s² (> 0).

    Notes
    -----
    State ``(x [m], ẋ [m/s], θ [rad], θ̇ [rad/s])``; input ``(F [N],)``.
    """

    cart_mass: float = 5.0  # kg
    pole_mass: float = 1.0  # kg
    pole_length: float = 2.0  # m
    gravity: float = 9.81  # m/s²

    state_names: ClassVar[tuple[str, ...]] = ("x", "x_dot", "theta", "theta_dot")
    input_names: ClassVar[tuple[str, ...]] = ("force",)

    def __post_init__(self) -> None:
        for name in ("cart_mass", "pole_mass", "pole_length", "gravity"):
            object.__setattr__(self, name, _validate.positive(name, getattr(self, name)))

    @property
    def derivative(self):
        return cartpole_derivative

    def as_array(self) -> np.ndarray:
        return np.array(
            [self.cart_mass, self.pole_mass, self.pole_length, self.gravity], dtype=np.float64
        )

    def energy(self, state: np.ndarray) -> np.ndarray:
        """Total mechanical energy in J (Eq. A.15 + A.16), conserved when F = 0."""
        s = np.asarray(state, dtype=np.float64)
        x_dot, theta, theta_dot = s[..., 1], s[..., 2], s[..., 3]
        m, big_m, length, g = self.pole_mass, self.cart_mass, self.pole_length, self.gravity
        kinetic = 0.5 * (big_m + m) * x_dot**2 + 0.5 * m * length**2 * theta_dot**2
        kinetic = kinetic + m * length * x_dot * theta_dot * np.cos(theta)
        return kinetic + m * g * length * np.cos(theta)
