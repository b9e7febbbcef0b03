"""Heading dynamics shared by the robots: first order (Eq. 3.54) or second order (Eq. 4.51).

Both robots steer with the same heading law, so its parameters and their checks live
here once and the two robot modules only add how the robot translates.
"""

from __future__ import annotations

import math

import numpy as np

from sdql import _validate, compiled

HEADING_ORDERS = (1, 2)


@compiled.kernel(cache=True, inline=True)
def first_order_rate(psi, psi_command, tau):  # pragma: no cover - compiled
    """Eq. 3.54: ψ̇ = (ψ_c − ψ)/τ_ψ."""
    return (psi_command - psi) / tau


@compiled.kernel(cache=True, inline=True)
def second_order_accel(psi, psi_dot, psi_command, omega_n, zeta):  # pragma: no cover
    """Eq. 4.51: ψ̈ = −2ζω_n ψ̇ + ω_n² (ψ_c − ψ)."""
    return -2.0 * zeta * omega_n * psi_dot + omega_n * omega_n * (psi_command - psi)


def heading_rate(order: int, tau: float, omega_n: float, zeta: float) -> float:
    """Magnitude of the fastest eigenvalue of the heading loop, in 1/s.

    1/τ at order 1; at order 2 ω_n while ζ <= 1 (complex or double poles of modulus ω_n)
    and ω_n(ζ + √(ζ² − 1)) beyond, the faster real pole.
    """
    if order == 1:
        return 1.0 / tau
    if zeta <= 1.0:
        return omega_n
    return omega_n * (zeta + math.sqrt(zeta * zeta - 1.0))


def validate_heading(
    heading_order: int, tau_heading: float, omega_heading: float, zeta_heading: float
) -> tuple[int, float, float, float]:
    """Check the heading parameters; return them as (int, float, float, float).

    All three dynamic parameters are checked whatever the order, so a config that
    switches ``heading_order`` later never carries a silently invalid value.
    """
    if not isinstance(heading_order, int | np.integer) or isinstance(heading_order, bool):
        raise ValueError(f"heading_order must be one of 1, 2, got {heading_order!r}")
    order = _validate.one_of("heading_order", int(heading_order), HEADING_ORDERS)
    return (
        int(order),
        _validate.positive("tau_heading", tau_heading),
        _validate.positive("omega_heading", omega_heading),
        _validate.non_negative("zeta_heading", zeta_heading),
    )
