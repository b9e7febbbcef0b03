"""``sdql/SpeedHeadingRobot-v0``: the speed-and-heading robot of §4.3.3 and Chapter 5."""

from __future__ import annotations

import dataclasses

from sdql.envs.base import SampledDataEnv
from sdql.integrate import DEFAULT_STEP
from sdql.systems.speed_heading_robot import SpeedHeadingRobotParams
from sdql.tasks.navigation import HeadingGoalTask, heading_task_for


class SpeedHeadingRobotEnv(SampledDataEnv):
    """Steer a robot that accelerates from rest to its top speed into a goal box.

    ## Description
    ẋ = V cos ψ, ẏ = V sin ψ, V̇ = (V_c − V)/τ_V (Eq. 4.60–4.62), and ψ follows ψ_c at
    first order (Eq. 5.8) or second order (Eq. 4.63). V_c is the top speed V_max while
    the robot drives to the goal.

    ## Action Space
    ``Discrete(3)``: commanded heading changes of −45°, 0°, +45°.

    ## Observation Space
    ``Box(-inf, inf, (3,), float64)``: x [m], y [m], ψ wrapped to [−π, π) [rad]. V (and
    ψ̇ at order 2) are in ``env.unwrapped.state``.

    ## Rewards
    +100 on reaching the goal box (goal ± 1 m), −10 on leaving the ±10 m arena, 0 otherwise.

    ## Starting State
    At rest (V = 0), uniform position in [−9, 9]² m outside the goal box, uniform heading.

    ## Episode End
    - Termination: the goal box is reached, or the arena is left (also a diverged,
      non-finite state: ``info["diverged"]``, outcome ``"boundary"``).
    - Truncation: ``task.max_time`` (30 s) elapses.

    ## Arguments
    ``params`` (:class:`~sdql.systems.SpeedHeadingRobotParams`, default V_max = 2 m/s,
    τ_V = 1 s, second-order heading (6, 0.8) as in §4.3.3), ``heading_order``, ``task``,
    ``sample_time`` (default 0.07 s), ``h``.

    ## Version History
    - v0: first version.
    """

    def __init__(
        self,
        params: SpeedHeadingRobotParams | None = None,
        task: HeadingGoalTask | None = None,
        sample_time: float = 0.07,
        h: float = DEFAULT_STEP,
        heading_order: int | None = None,
    ):
        plant = params or SpeedHeadingRobotParams(max_speed=2.0, heading_order=2)
        if heading_order is not None:
            plant = dataclasses.replace(plant, heading_order=heading_order)
        super().__init__(plant, heading_task_for(task or HeadingGoalTask(), plant), sample_time, h)
