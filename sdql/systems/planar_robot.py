"""Planar robot whose x and y follow their commands with one time constant (Eq. 2.9)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from sdql import _validate, compiled


@compiled.kernel(cache=True)
def planar_robot_derivative(state, u, params, out):  # pragma: no cover - compiled
    """Eq. 2.9: state (x, y), input (x_c, y_c), params (τ,)."""
    inv_tau = 1.0 / params[0]
    out[0] = (u[0] - state[0]) * inv_tau
    out[1] = (u[1] - state[1]) * inv_tau


@dataclass(frozen=True)
class PlanarRobotParams:
    """Bi-directional robot, first order toward its commanded position in x and in y.

    .. math:: \\dot x = (x_c - x)/\\tau, \\qquad \\dot y = (y_c - y)/\\tau

    Parameters
    ----------
    tau : float
        Time constant τ in s shared by both axes (> 0).

    Notes
    -----
    State ``(x [m], y [m])``; input ``(x_c [m], y_c [m])``.
    """

    tau: float = 0.2  # s

    state_names: ClassVar[tuple[str, ...]] = ("x", "y")
    input_names: ClassVar[tuple[str, ...]] = ("x_command", "y_command")

    def __post_init__(self) -> None:
        object.__setattr__(self, "tau", _validate.positive("tau", self.tau))

    @property
    def fastest_rate(self) -> float:
        """Fastest eigenvalue magnitude in 1/s (see :func:`sdql.integrate.check_step`)."""
        return 1.0 / self.tau

    @property
    def derivative(self):
        return planar_robot_derivative

    def as_array(self) -> np.ndarray:
        return np.array([self.tau], dtype=np.float64)
