"""``sdql/HeadingRobot-v0``: the rotating robot of §3.4.2 (and §4.3.2 at order 2)."""

from __future__ import annotations

import dataclasses

from sdql.envs.base import SampledDataEnv
from sdql.integrate import DEFAULT_STEP
from sdql.systems.heading_robot import HeadingRobotParams
from sdql.tasks.navigation import HeadingGoalTask, heading_task_for


class HeadingRobotEnv(SampledDataEnv):
    """Steer a constant-speed robot into a goal box by changing its commanded heading.

    ## Description
    ẋ = V cos ψ, ẏ = V sin ψ, and ψ follows ψ_c with first-order (Eq. 3.54, τ_ψ) or
    second-order (Eq. 4.51, ω_n, ζ) dynamics.

    ## Action Space
    ``Discrete(3)``: commanded heading changes of −45°, 0°, +45° (Eq. 3.55), taken from
    the measured heading by default (``task.heading_reference``).

    ## Observation Space
    ``Box(-inf, inf, (3,), float64)``: x [m], y [m], ψ wrapped to [−π, π) [rad]. At order
    2, ψ̇ is in ``env.unwrapped.state`` but not in the observation, as in §4.3.2.

    ## Rewards
    +100 on reaching the goal box (goal ± 1 m), −10 on leaving the ±10 m arena, 0 otherwise.

    ## Starting State
    Uniform position in [−9, 9]² m outside the goal box, uniform heading, ψ̇ = 0.

    ## Episode End
    - Termination: the goal box is reached, or the arena is left (also a diverged,
      non-finite state: ``info["diverged"]``, outcome ``"boundary"``).
    - Truncation: ``task.max_time`` (30 s) elapses.

    ## Arguments
    ``params`` (:class:`~sdql.systems.HeadingRobotParams`), ``heading_order`` (1 or 2,
    overrides ``params.heading_order``), ``task`` (:class:`~sdql.tasks.HeadingGoalTask`),
    ``sample_time`` (default 0.07 s, the T chosen in Table 3.4), ``h``.

    ## Version History
    - v0: first version.
    """

    def __init__(
        self,
        params: HeadingRobotParams | None = None,
        task: HeadingGoalTask | None = None,
        sample_time: float = 0.07,
        h: float = DEFAULT_STEP,
        heading_order: int | None = None,
    ):
        plant = params or HeadingRobotParams()
        if heading_order is not None:
            plant = dataclasses.replace(plant, heading_order=heading_order)
        super().__init__(plant, heading_task_for(task or HeadingGoalTask(), plant), sample_time, h)
