"""``sdql/PlanarRobot-v0``: the bi-directional robot of §2.4."""

from __future__ import annotations

from sdql.envs.base import SampledDataEnv
from sdql.integrate import DEFAULT_STEP
from sdql.systems.planar_robot import PlanarRobotParams
from sdql.tasks.navigation import PlanarGoalTask


class PlanarRobotEnv(SampledDataEnv):
    """Drive a robot into a goal box by moving its commanded position.

    ## Description
    x and y each follow their commanded value with time constant τ (Eq. 2.9). Every
    sample, the action moves the commanded position by one step (Eq. 2.16–2.19).

    ## Action Space
    ``Discrete(5)``: +y, −y, +x, −x, stay, each moving the command by ``task.step`` m.

    ## Observation Space
    ``Box(-inf, inf, (2,), float64)``: x and y in m. The command is in ``info["command"]``.

    ## Rewards
    +100 on reaching the goal box (goal ± 1 m), −10 on leaving the ±10 m arena, 0 otherwise.

    ## Starting State
    Uniform in [−9, 9]² m outside the goal box; the command starts at the nearest point
    of the lattice of `task.step` (so a goal on that lattice can be commanded exactly).

    ## Episode End
    - Termination: the goal box is reached, or the arena is left (also a diverged,
      non-finite state: ``info["diverged"]``, outcome ``"boundary"``).
    - Truncation: ``task.max_time`` (30 s) elapses.

    ## Arguments
    ``params`` (:class:`~sdql.systems.PlanarRobotParams`), ``task``
    (:class:`~sdql.tasks.PlanarGoalTask`: ``step`` 1 or 5 m, ``goal``), ``sample_time``
    (default 0.05 s, as in §2.4), ``h``. ``reset(options={"goal": [x, y]})`` moves the goal.

    ## Version History
    - v0: first version.
    """

    def __init__(
        self,
        params: PlanarRobotParams | None = None,
        task: PlanarGoalTask | None = None,
        sample_time: float = 0.05,
        h: float = DEFAULT_STEP,
    ):
        super().__init__(params or PlanarRobotParams(), task or PlanarGoalTask(), sample_time, h)
