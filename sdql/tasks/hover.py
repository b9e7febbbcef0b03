"""Fly a planar quadrotor to a target and come to a hover there.

The quadrotor (:mod:`sdql.systems.quadrotor`) starts at rest, level, at a uniform point
of a start box. Each action sets both sides' thrusts, each to one of
``thrust_levels`` × the hover thrust (m g / 2 a side, which the plant decides: a
derived field filled in by :func:`hover_task_for`): with the default three levels, nine
actions, from both sides low to both high. The observation is the position relative to
the target and the rest of the state, ``(x − x*, z − z*, θ, ẋ, ż, θ̇)``.

Rewards: ``reward_goal`` on entering the hover box (position within
``position_tolerance`` of the target in x and z, speeds below ``speed_tolerance``, tilt
below ``tilt_tolerance_deg``), which ends the episode as a success; ``reward_boundary``
on leaving the arena (``|x − x*| > arena`` or ``|z − z*| > arena``) or tilting past
``tilt_limit_deg``, which ends it as a failure; otherwise ``-distance_cost`` × the
distance to the target in m, so that a policy is paid for closing in before it has ever
hovered (a sparse reward alone is seldom found by random thrusts). Reaching
``max_time`` is a failure.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from sdql import _validate, compiled
from sdql.tasks.base import BOUNDARY, GOAL, RUNNING, all_finite

# Layout of the task array.
_TX, _TZ, _POS_TOL, _SPEED_TOL, _TILT_TOL, _ARENA, _TILT_LIMIT = 0, 1, 2, 3, 4, 5, 6
_R_GOAL, _R_BOUNDARY, _DISTANCE_COST = 7, 8, 9
_X0_LO, _X0_HI, _Z0_LO, _Z0_HI = 10, 11, 12, 13
_HOVER, _N_LEVELS, _LEVELS = 14, 15, 16


@compiled.kernel(cache=True)
def hover_reset(uniforms, tp, state, ctrl):  # pragma: no cover - compiled
    """At rest and level, at a uniform point of the start box."""
    for i in range(state.shape[0]):
        state[i] = 0.0
    state[0] = tp[_X0_LO] + (tp[_X0_HI] - tp[_X0_LO]) * uniforms[0]
    state[1] = tp[_Z0_LO] + (tp[_Z0_HI] - tp[_Z0_LO]) * uniforms[1]
    ctrl[0] = 0.0


@compiled.kernel(cache=True)
def hover_observe(state, prev_state, ctrl, sample_time, tp, obs):  # pragma: no cover
    """(x − x*, z − z*, θ, ẋ, ż, θ̇)."""
    obs[0] = state[0] - tp[_TX]
    obs[1] = state[1] - tp[_TZ]
    for i in range(2, 6):
        obs[i] = state[i]


@compiled.kernel(cache=True)
def hover_command(action, state, ctrl, tp, u):  # pragma: no cover - compiled
    """Action a = i n + j: the −x side at level i, the +x side at level j."""
    n = int(tp[_N_LEVELS])
    u[0] = tp[_HOVER] * tp[_LEVELS + action // n]
    u[1] = tp[_HOVER] * tp[_LEVELS + action % n]
    ctrl[0] = float(action)


@compiled.kernel  # not cached on its own: it reaches all_finite of another module
def hover_evaluate(state, tp):  # pragma: no cover - compiled
    """The hover box (goal), the arena and the tilt limit (boundary), else the distance's cost."""
    if not all_finite(state):
        return tp[_R_BOUNDARY], BOUNDARY
    dx, dz = state[0] - tp[_TX], state[1] - tp[_TZ]
    tilt = abs(state[2])
    if abs(dx) > tp[_ARENA] or abs(dz) > tp[_ARENA] or tilt > tp[_TILT_LIMIT]:
        return tp[_R_BOUNDARY], BOUNDARY
    speed = math.sqrt(state[3] * state[3] + state[4] * state[4])
    if (
        abs(dx) <= tp[_POS_TOL]
        and abs(dz) <= tp[_POS_TOL]
        and speed <= tp[_SPEED_TOL]
        and tilt <= tp[_TILT_TOL]
    ):
        return tp[_R_GOAL], GOAL
    return -tp[_DISTANCE_COST] * math.sqrt(dx * dx + dz * dz), RUNNING


@dataclass(frozen=True)
class HoverTask:
    """Fly to ``target`` and hover there (see the module docstring).

    Parameters
    ----------
    target : tuple of float
        (x*, z*) in m.
    position_tolerance : float
        Half-width of the hover box in x and in z, m (> 0).
    speed_tolerance : float
        Largest speed in the hover box, m/s (> 0).
    tilt_tolerance_deg : float
        Largest tilt in the hover box, degrees (> 0).
    arena : float
        Largest distance from the target in x or z before the episode fails, m (> 0).
    tilt_limit_deg : float
        Tilt beyond which the episode fails, degrees (> 0, below 90).
    reward_goal, reward_boundary : float
        r_c on entering the hover box and on failing.
    distance_cost : float
        Cost per m of distance to the target at every other sample (>= 0).
    initial_x, initial_z : tuple of float
        The start box, absolute m.
    thrust_levels : tuple of float
        Each side's thrust levels as multiples of the hover thrust (>= 0, at least 2).
    max_time : float
        Episode time limit in s.
    hover_thrust : float
        m g / 2 of the plant in N, filled in from it (:func:`hover_task_for`).
    """

    target: tuple[float, float] = (0.0, 1.0)
    position_tolerance: float = 0.1
    speed_tolerance: float = 0.2
    tilt_tolerance_deg: float = 10.0
    arena: float = 1.5
    tilt_limit_deg: float = 60.0
    reward_goal: float = 100.0
    reward_boundary: float = -100.0
    distance_cost: float = 1.0
    initial_x: tuple[float, float] = (-1.0, 1.0)
    initial_z: tuple[float, float] = (0.5, 1.5)
    thrust_levels: tuple[float, ...] = (0.8, 1.0, 1.2)
    max_time: float = 5.0
    hover_thrust: float = field(default=0.0)

    def __post_init__(self) -> None:
        if len(self.target) != 2:
            raise ValueError(f"task.target must be [x, z], got {list(self.target)}")
        object.__setattr__(
            self, "target", tuple(_validate.finite("task.target", v) for v in self.target)
        )
        for name in (
            "position_tolerance",
            "speed_tolerance",
            "tilt_tolerance_deg",
            "arena",
            "max_time",
        ):
            object.__setattr__(self, name, _validate.positive(f"task.{name}", getattr(self, name)))
        object.__setattr__(
            self,
            "tilt_limit_deg",
            _validate.in_range(
                "task.tilt_limit_deg", self.tilt_limit_deg, 0.0, 90.0, low_open=True, high_open=True
            ),
        )
        for name in ("reward_goal", "reward_boundary"):
            object.__setattr__(self, name, _validate.finite(f"task.{name}", getattr(self, name)))
        object.__setattr__(
            self, "distance_cost", _validate.non_negative("task.distance_cost", self.distance_cost)
        )
        for name in ("initial_x", "initial_z"):
            object.__setattr__(self, name, _validate.interval(f"task.{name}", getattr(self, name)))
        if len(self.thrust_levels) < 2:
            raise ValueError(
                f"task.thrust_levels must list at least 2 levels, got {list(self.thrust_levels)}"
            )
        object.__setattr__(
            self,
            "thrust_levels",
            tuple(_validate.non_negative("task.thrust_levels", v) for v in self.thrust_levels),
        )
        object.__setattr__(
            self, "hover_thrust", _validate.non_negative("task.hover_thrust", self.hover_thrust)
        )

    success_on_timeout: ClassVar[bool] = False
    obs_names: ClassVar[tuple[str, ...]] = (
        "x_error", "z_error", "theta", "x_dot", "z_dot", "theta_dot",
    )  # fmt: skip
    n_obs: ClassVar[int] = 6
    n_ctrl: ClassVar[int] = 1  # the last action
    n_uniforms: ClassVar[int] = 2  # the start's x and z

    @property
    def n_actions(self) -> int:
        return len(self.thrust_levels) ** 2

    @property
    def action_labels(self) -> tuple[str, ...]:
        levels = self.thrust_levels
        return tuple(f"{a:g}/{b:g} hover" for a in levels for b in levels)

    @property
    def failure_limits(self) -> tuple[tuple[float, float] | None, ...]:
        """Leaving the arena around the target, or tilting past the limit, fails."""
        tilt = math.radians(self.tilt_limit_deg)
        return (
            (-self.arena, self.arena),
            (-self.arena, self.arena),
            (-tilt, tilt),
            None,
            None,
            None,
        )

    @property
    def kernels(self) -> tuple[Any, Any, Any, Any]:
        return hover_reset, hover_observe, hover_command, hover_evaluate

    def as_array(self) -> np.ndarray:
        rad = math.radians
        head = [
            self.target[0],
            self.target[1],
            self.position_tolerance,
            self.speed_tolerance,
            rad(self.tilt_tolerance_deg),
            self.arena,
            rad(self.tilt_limit_deg),
            self.reward_goal,
            self.reward_boundary,
            self.distance_cost,
            self.initial_x[0],
            self.initial_x[1],
            self.initial_z[0],
            self.initial_z[1],
            self.hover_thrust,
            float(len(self.thrust_levels)),
        ]
        return np.array(head + list(self.thrust_levels), dtype=np.float64)


#: The fields of :class:`HoverTask` the plant fills in.
HOVER_DERIVED = frozenset({"hover_thrust"})


def hover_task_for(task: HoverTask, plant: Any) -> HoverTask:
    """``task`` with the plant's hover thrust (m g / 2 a side) filled in."""
    return dataclasses.replace(task, hover_thrust=float(plant.hover_thrust))
