"""``sdql/Quadrotor-v0``: a planar quadrotor (a Crazyflie 2.0) flying to a hover."""

from __future__ import annotations

from sdql.envs.base import SampledDataEnv
from sdql.integrate import DEFAULT_STEP
from sdql.systems.quadrotor import QuadrotorParams
from sdql.tasks.hover import HoverTask


class QuadrotorEnv(SampledDataEnv):
    """Fly a planar quadrotor to a target and come to a hover there.

    ## Description
    A Crazyflie 2.0 in its vertical plane (:mod:`sdql.systems.quadrotor`): each side's
    thrust tilts and lifts the airframe, m ẍ = (T₁ + T₂) sin θ, m z̈ = (T₁ + T₂) cos θ − m g,
    I θ̈ = ℓ (T₁ − T₂).

    ## Action Space
    ``Discrete(9)``: each side's thrust at 0.8, 1 or 1.2 times the hover thrust m g / 2
    (``task.thrust_levels``), the −x side's level varying slowest.

    ## Observation Space
    ``Box(-inf, inf, (6,), float64)``: x − x* [m], z − z* [m], θ [rad], ẋ [m/s],
    ż [m/s], θ̇ [rad/s].

    ## Rewards
    +100 on entering the hover box (within 0.1 m of the target, slower than 0.2 m/s,
    tilted less than 10°), −100 on leaving the ±1.5 m arena around it or tilting past
    60°, otherwise minus the distance to the target in m.

    ## Starting State
    At rest and level at a uniform point of [−1, 1] × [0.5, 1.5] m; the target is (0, 1).

    ## Episode End
    - Termination: the hover box is entered, or the arena or the tilt limit is left.
    - Truncation: ``task.max_time`` (5 s) elapses.

    ## Arguments
    ``params`` (:class:`~sdql.systems.quadrotor.QuadrotorParams`), ``task``
    (:class:`~sdql.tasks.hover.HoverTask`), ``sample_time`` (default 0.01 s), ``h``.

    ## Version History
    - v0: first version.
    """

    def __init__(
        self,
        params: QuadrotorParams | None = None,
        task: HoverTask | None = None,
        sample_time: float = 0.01,
        h: float = DEFAULT_STEP,
    ):
        super().__init__(params or QuadrotorParams(), task or HoverTask(), sample_time, h)
