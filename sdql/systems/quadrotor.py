"""A planar quadrotor: a Crazyflie 2.0 in its vertical plane, two sides of rotors.

The standard planar model of a quadrotor in the x–z plane (as in Tedrake's
*Underactuated Robotics*, "the planar quadrotor"), for an X-configured airframe seen
along its pitch axis: the two rotors of each side act as one thrust ``T_1`` (the side
at −x) and ``T_2`` (at +x), at the moment arm ``arm``:

.. math::
    m\\ddot x = (T_1 + T_2)\\sin\\theta,\\qquad
    m\\ddot z = (T_1 + T_2)\\cos\\theta - m g,\\qquad
    I\\ddot\\theta = \\ell\\,(T_1 - T_2)

θ is the tilt from upright, positive toward +x, so a stronger −x side tilts the thrust,
and accelerates the airframe, toward +x. No drag, no rotor dynamics: a thrust changes
when the command does.

The airframe is Bitcraze's Crazyflie 2.0. Its mass (0.030 kg with its markers), roll
and pitch inertia (1.43·10⁻⁵ kg m²) and arm (0.046 m from the centre to a rotor) are
those of B. Landry, *Planning and Control for Quadrotor Flight through Cluttered
Environments*, MIT master's thesis, 2015; a rotor's largest thrust, 14.5 g-force
(0.142 N), is Bitcraze's measurement of its 7 mm motors with the stock propellers
(wiki.bitcraze.io, "misc:investigations:thrust"). In the X configuration the arm about
the pitch axis is 0.046 m / √2, and a side's largest thrust is two rotors'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from sdql import _validate, compiled

#: The Crazyflie 2.0 (see the module docstring).
CRAZYFLIE_MASS = 0.030  # kg
CRAZYFLIE_INERTIA = 1.43e-5  # kg m², about the roll and pitch axes
CRAZYFLIE_ARM = 0.046  # m, centre to a rotor
CRAZYFLIE_ROTOR_THRUST = 14.5e-3 * 9.80665  # N, one rotor's largest
GRAVITY = 9.80665  # m/s²


@compiled.kernel(cache=True)
def quadrotor_derivative(state, u, params, out):  # pragma: no cover - compiled
    """State (x, z, θ, ẋ, ż, θ̇), input (T_1, T_2) clipped to [0, max], params
    (m, I, arm, g, max thrust of a side)."""
    mass, inertia, arm, gravity, largest = params[0], params[1], params[2], params[3], params[4]
    t1 = min(max(u[0], 0.0), largest)
    t2 = min(max(u[1], 0.0), largest)
    theta = state[2]
    thrust = t1 + t2
    out[0] = state[3]
    out[1] = state[4]
    out[2] = state[5]
    out[3] = thrust * math.sin(theta) / mass
    out[4] = thrust * math.cos(theta) / mass - gravity
    out[5] = arm * (t1 - t2) / inertia


@dataclass(frozen=True)
class QuadrotorParams:
    """A planar quadrotor (see the module docstring); the defaults are a Crazyflie 2.0.

    Parameters
    ----------
    mass : float
        m in kg (> 0).
    inertia : float
        I about the pitch axis in kg m² (> 0).
    arm : float
        The moment arm ℓ of a side's thrust about the pitch axis in m (> 0): the
        centre-to-rotor distance over √2 for an X-configured airframe.
    gravity : float
        g in m/s² (>= 0).
    side_thrust : float
        The largest thrust of one side in N (> 0): two rotors' for an X-configured
        airframe. Commands are clipped to [0, side_thrust].

    Notes
    -----
    State ``(x [m], z [m], θ [rad], ẋ [m/s], ż [m/s], θ̇ [rad/s])``; input
    ``(T_1 [N], T_2 [N])``, the thrusts of the −x and the +x side.
    """

    mass: float = CRAZYFLIE_MASS
    inertia: float = CRAZYFLIE_INERTIA
    arm: float = CRAZYFLIE_ARM / math.sqrt(2.0)
    gravity: float = GRAVITY
    side_thrust: float = 2.0 * CRAZYFLIE_ROTOR_THRUST

    state_names: ClassVar[tuple[str, ...]] = ("x", "z", "theta", "x_dot", "z_dot", "theta_dot")
    input_names: ClassVar[tuple[str, ...]] = ("thrust_left", "thrust_right")

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "arm", "side_thrust"):
            object.__setattr__(self, name, _validate.positive(name, getattr(self, name)))
        object.__setattr__(self, "gravity", _validate.non_negative("gravity", self.gravity))
        if 2.0 * self.side_thrust <= self.mass * self.gravity:
            raise ValueError(
                f"side_thrust must lift the airframe: 2 × {self.side_thrust:g} N does not "
                f"exceed its weight m g = {self.mass * self.gravity:g} N"
            )

    @property
    def hover_thrust(self) -> float:
        """Each side's thrust that holds the airframe level in the air, m g / 2, in N."""
        return 0.5 * self.mass * self.gravity

    @property
    def fastest_rate(self) -> float:
        """The pitch rate in 1/s that a side's whole thrust gives in a unit of angle,
        √(ℓ T_max / I) (see :func:`sdql.integrate.check_step`)."""
        return math.sqrt(self.arm * self.side_thrust / self.inertia)

    @property
    def derivative(self):
        return quadrotor_derivative

    def as_array(self) -> np.ndarray:
        return np.array(
            [self.mass, self.inertia, self.arm, self.gravity, self.side_thrust], dtype=np.float64
        )
