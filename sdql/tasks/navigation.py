"""Driving a robot into a goal box inside a square arena (§2.4, §3.4.2, §4.3.3).

Rewards are constant (r_c): +100 on reaching the goal box ``goal ± goal_tolerance``
(in x and in y), −10 on leaving the arena ``±arena`` or on touching an obstacle (a
disc, ``task.obstacles``; none in the dissertation), 0 otherwise; either event ends
the episode. The planar robot moves its commanded position (Eq. 2.16–2.19); the
heading robots change their commanded heading (Eq. 3.55), and the speed-and-heading
robot is always commanded to its top speed while it drives to the goal (§4.3.3).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from sdql import _validate, compiled
from sdql.tasks.base import BOUNDARY, GOAL, RUNNING, all_finite

_GX, _GY, _TOL, _ARENA = 0, 1, 2, 3
_R_GOAL, _R_BOUNDARY, _R_NEUTRAL = 4, 5, 6
_X0_LO, _X0_HI, _Y0_LO, _Y0_HI, _PSI0_LO, _PSI0_HI = 7, 8, 9, 10, 11, 12
_PSI_INDEX, _SPEED_INDEX, _HEADING_REF, _SPEED_COMMAND = 13, 14, 15, 16
_N_ACTIONS = 17
_ACTIONS = 18

HEADING_REFERENCES = ("heading", "command")
#: Redraws of a start that lands inside an obstacle (see goal_reset).
START_REDRAWS = 8


@compiled.kernel(cache=True, inline=True)
def wrap_angle(angle):  # pragma: no cover - compiled
    """Angle wrapped to [−π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@compiled.kernel(cache=True, inline=True)
def _in_goal(x, y, tp):  # pragma: no cover - compiled
    return abs(x - tp[_GX]) <= tp[_TOL] and abs(y - tp[_GY]) <= tp[_TOL]


@compiled.kernel(cache=True, inline=True)
def _obstacle_hit(x, y, tp):  # pragma: no cover - compiled
    """The index of the first obstacle disc holding (x, y), or −1. The discs sit at the
    end of the task array: (x, y, radius) each, then their count."""
    last = tp.shape[0] - 1
    n = int(tp[last])
    first = last - 3 * n
    for i in range(n):
        dx = x - tp[first + 3 * i]
        dy = y - tp[first + 3 * i + 1]
        r = tp[first + 3 * i + 2]
        if dx * dx + dy * dy <= r * r:
            return i
    return -1


@compiled.kernel(cache=True, inline=True)
def _strip_point(pick, u, v, strips, areas):  # pragma: no cover - compiled
    """A point uniform over the strips from three uniforms: ``pick`` chooses a strip in
    proportion to its area, ``u`` and ``v`` place the point in it."""
    pick = pick * areas.sum()
    chosen = 3
    for j in range(4):
        if pick < areas[j]:
            chosen = j
            break
        pick -= areas[j]
    while areas[chosen] <= 0.0:  # float slack at the top end: take the last non-empty strip
        chosen -= 1
    s = strips[chosen]
    return s[0] + (s[1] - s[0]) * u, s[2] + (s[3] - s[2]) * v


@compiled.kernel(cache=True, allocates=True)  # the strips array; once per episode
def goal_reset(uniforms, tp, state, ctrl):
    """Position uniform over the start rectangle minus the goal box and the obstacles;
    uniform heading; at rest.

    The rectangle minus the box is split into up to four strips (left, right, below,
    above the box); one uniform picks a strip in proportion to its area and two more
    place the point in it, so the distribution is exact with a fixed number of draws.
    With obstacles, a point inside one is drawn again from the next three uniforms
    (:data:`START_REDRAWS` times at most, a fixed count); should every draw land in
    one, the last moves out along the ray from its disc's centre to just past its edge.
    """  # pragma: no cover - compiled
    for i in range(state.shape[0]):
        state[i] = 0.0
    x0, x1, y0, y1 = tp[_X0_LO], tp[_X0_HI], tp[_Y0_LO], tp[_Y0_HI]
    bx0 = min(max(tp[_GX] - tp[_TOL], x0), x1)
    bx1 = min(max(tp[_GX] + tp[_TOL], x0), x1)
    by0 = min(max(tp[_GY] - tp[_TOL], y0), y1)
    by1 = min(max(tp[_GY] + tp[_TOL], y0), y1)
    strips = np.array(
        [
            [x0, bx0, y0, y1],  # left of the box
            [bx1, x1, y0, y1],  # right of the box
            [bx0, bx1, y0, by0],  # below the box
            [bx0, bx1, by1, y1],  # above the box
        ]
    )
    areas = (strips[:, 1] - strips[:, 0]) * (strips[:, 3] - strips[:, 2])
    x, y = _strip_point(uniforms[0], uniforms[1], uniforms[2], strips, areas)
    hit = _obstacle_hit(x, y, tp)
    redraws = (uniforms.shape[0] - 4) // 3
    for r in range(redraws):
        if hit < 0:
            break
        first = 4 + 3 * r
        x, y = _strip_point(uniforms[first], uniforms[first + 1], uniforms[first + 2],
                            strips, areas)  # fmt: skip
        hit = _obstacle_hit(x, y, tp)
    if hit >= 0:
        last = tp.shape[0] - 1
        base = last - 3 * int(tp[last]) + 3 * hit
        dx, dy, r = x - tp[base], y - tp[base + 1], tp[base + 2]
        d = math.sqrt(dx * dx + dy * dy)
        if d == 0.0:
            dx, dy, d = 1.0, 0.0, 1.0
        x = tp[base] + dx / d * r * (1.0 + 1e-9)
        y = tp[base + 1] + dy / d * r * (1.0 + 1e-9)
    state[0] = x
    state[1] = y
    psi_index = int(tp[_PSI_INDEX])
    if psi_index >= 0:
        psi = tp[_PSI0_LO] + (tp[_PSI0_HI] - tp[_PSI0_LO]) * uniforms[3]
        state[psi_index] = psi
        ctrl[0] = psi
    else:
        # The planar robot's commands live on the lattice of its move step (§2.4's
        # "discretization"), so a goal on that lattice can be commanded exactly.
        step = tp[_ACTIONS]
        ctrl[0] = math.floor(x / step + 0.5) * step
        ctrl[1] = math.floor(y / step + 0.5) * step


@compiled.kernel(cache=True)
def goal_observe(state, prev_state, ctrl, sample_time, tp, obs):  # pragma: no cover
    """(x, y) for the planar robot, (x, y, ψ wrapped to [−π, π)) for the heading robots."""
    obs[0] = state[0]
    obs[1] = state[1]
    psi_index = int(tp[_PSI_INDEX])
    if psi_index >= 0:
        obs[2] = wrap_angle(state[psi_index])


@compiled.kernel(cache=True)
def planar_command(action, state, ctrl, tp, u):  # pragma: no cover - compiled
    """Eq. 2.16–2.19: actions (+y, −y, +x, −x, stay) move the commanded position."""
    step = tp[_ACTIONS]
    if action == 0:
        ctrl[1] += step
    elif action == 1:
        ctrl[1] -= step
    elif action == 2:
        ctrl[0] += step
    elif action == 3:
        ctrl[0] -= step
    u[0] = ctrl[0]
    u[1] = ctrl[1]


@compiled.kernel(cache=True)
def heading_command(action, state, ctrl, tp, u):  # pragma: no cover - compiled
    """Eq. 3.55: a commanded change of heading from the heading or from the last command."""
    if tp[_HEADING_REF] == 0.0:
        reference = state[int(tp[_PSI_INDEX])]
    else:
        reference = ctrl[0]
    ctrl[0] = reference + tp[_ACTIONS + action]
    if tp[_SPEED_INDEX] >= 0.0:
        u[0] = tp[_SPEED_COMMAND]
        u[1] = ctrl[0]
    else:
        u[0] = ctrl[0]


@compiled.kernel
def goal_evaluate(state, tp):  # pragma: no cover - compiled
    """Goal box first, then the arena boundary; a non-finite state is a boundary."""
    if not all_finite(state):
        return tp[_R_BOUNDARY], BOUNDARY
    x = state[0]
    y = state[1]
    if _in_goal(x, y, tp):
        return tp[_R_GOAL], GOAL
    if abs(x) > tp[_ARENA] or abs(y) > tp[_ARENA] or _obstacle_hit(x, y, tp) >= 0:
        return tp[_R_BOUNDARY], BOUNDARY
    return tp[_R_NEUTRAL], RUNNING


@dataclass(frozen=True)
class GoalTask:
    """Shared goal, arena, reward and start settings of the robot tasks.

    Parameters
    ----------
    goal : tuple of float
        Goal position (x, y) in m.
    goal_tolerance : float
        Half-width of the goal box in m (±1 m in the dissertation).
    arena : float
        Half-width of the square arena in m (±10 m).
    reward_goal, reward_boundary, reward_neutral : float
        Constant rewards r_c (+100, −10, 0 in §3.4.2).
    initial_x, initial_y : tuple of float
        Ranges of the initial position in m, uniform over the rectangle minus the goal
        box; a degenerate range (low = high) fixes that coordinate. The dissertation starts "from randomly initialized points"; the
        default keeps 1 m clear of the walls.
    max_time : float
        Episode time limit in s. The dissertation gives none for training; 30 s is its
        Chapter 5 mission limit, enough to cross the arena at 1 m/s.
    obstacles : tuple of (x, y, radius)
        Discs in the arena, in m; touching one ends the episode as leaving the arena
        does (the dissertation's Recommendation 5 names obstacles; it has none). A
        random start inside one is drawn again, up to 8 times, then moved out to its
        edge along the ray from its centre.
    """

    goal: tuple[float, float] = (0.0, 0.0)  # m
    goal_tolerance: float = 1.0  # m
    arena: float = 10.0  # m, half-width
    reward_goal: float = 100.0
    reward_boundary: float = -10.0
    reward_neutral: float = 0.0
    initial_x: tuple[float, float] = (-9.0, 9.0)  # m
    initial_y: tuple[float, float] = (-9.0, 9.0)  # m
    max_time: float = 30.0  # s
    obstacles: tuple[tuple[float, float, float], ...] = ()  # (x, y, radius) in m
    success_on_timeout: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "goal", _validate.point("task.goal", self.goal))
        for name in ("goal_tolerance", "arena", "max_time"):
            object.__setattr__(self, name, _validate.positive(f"task.{name}", getattr(self, name)))
        for name in ("reward_goal", "reward_boundary", "reward_neutral"):
            object.__setattr__(self, name, _validate.finite(f"task.{name}", getattr(self, name)))
        for name in ("initial_x", "initial_y"):
            low, high = _validate.interval(f"task.{name}", getattr(self, name))
            if low < -self.arena or high > self.arena:
                raise ValueError(
                    f"task.{name} must lie inside the arena [-{self.arena:g}, {self.arena:g}], "
                    f"got {[low, high]}"
                )
            object.__setattr__(self, name, (low, high))
        (x0, x1), (y0, y1) = self.initial_x, self.initial_y
        gx, gy, tol = self.goal[0], self.goal[1], self.goal_tolerance
        overlap = max(0.0, min(x1, gx + tol) - max(x0, gx - tol)) * max(
            0.0, min(y1, gy + tol) - max(y0, gy - tol)
        )
        if (x1 - x0) * (y1 - y0) - overlap <= 0.0:
            raise ValueError(
                "task.initial_x and task.initial_y must leave starts outside the goal box, "
                f"got {list(self.initial_x)} x {list(self.initial_y)}"
            )
        if any(abs(g) > self.arena for g in self.goal):
            raise ValueError(
                f"task.goal must lie inside the arena ±{self.arena:g} m, got {list(self.goal)}"
            )
        object.__setattr__(self, "obstacles", self._checked_obstacles())

    def _checked_obstacles(self) -> tuple[tuple[float, float, float], ...]:
        """``obstacles`` as (x, y, radius) discs inside the arena, none covering the goal
        or the whole start rectangle."""
        value = self.obstacles
        if isinstance(value, str) or not hasattr(value, "__len__"):
            raise ValueError(f"task.obstacles must be a list of [x, y, radius], got {value!r}")
        discs = []
        for i, disc in enumerate(value):
            name = f"task.obstacles[{i}]"
            if isinstance(disc, str) or not hasattr(disc, "__len__") or len(disc) != 3:
                raise ValueError(f"{name} must be [x, y, radius] in m, got {disc!r}")
            x, y = _validate.point(name, disc[:2])
            r = _validate.positive(f"{name} radius", disc[2])
            if max(abs(x), abs(y)) > self.arena:
                raise ValueError(
                    f"{name} must have its centre inside the arena ±{self.arena:g} m, got {[x, y]}"
                )
            if math.hypot(self.goal[0] - x, self.goal[1] - y) <= r:
                raise ValueError(f"{name} covers the goal {list(self.goal)}")
            (x0, x1), (y0, y1) = self.initial_x, self.initial_y
            corners = [(cx, cy) for cx in (x0, x1) for cy in (y0, y1)]
            if all(math.hypot(cx - x, cy - y) <= r for cx, cy in corners):
                raise ValueError(
                    f"{name} covers every start (task.initial_x {[x0, x1]}, "
                    f"task.initial_y {[y0, y1]})"
                )
            discs.append((x, y, r))
        return tuple(discs)

    @property
    def n_uniforms(self) -> int:
        """Four (strip, x, y, heading), and three more per redraw of a start inside an
        obstacle where there are obstacles (a fixed count: the episode's draws)."""
        return 4 + (3 * START_REDRAWS if self.obstacles else 0)

    def _obstacle_tail(self) -> list[float]:
        """The end of the task array: each obstacle's (x, y, radius), then their count."""
        return [*(v for disc in self.obstacles for v in disc), float(len(self.obstacles))]

    def _head(
        self,
        psi_index: int,
        speed_index: int,
        heading_ref: int,
        speed_command: float,
        psi0: tuple[float, float],
    ) -> list[float]:
        return [
            self.goal[0],
            self.goal[1],
            self.goal_tolerance,
            self.arena,
            self.reward_goal,
            self.reward_boundary,
            self.reward_neutral,
            self.initial_x[0],
            self.initial_x[1],
            self.initial_y[0],
            self.initial_y[1],
            psi0[0],
            psi0[1],
            float(psi_index),
            float(speed_index),
            float(heading_ref),
            speed_command,
        ]


@dataclass(frozen=True)
class PlanarGoalTask(GoalTask):
    """Planar robot task of §2.4: move the commanded position by ``step`` metres.

    Parameters
    ----------
    step : float
        Size of one move in m (5 m for the coarse case, 1 m for the fine one).
    """

    step: float = 1.0  # m

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "step", _validate.positive("task.step", self.step))

    @property
    def n_actions(self) -> int:
        return 5

    @property
    def n_obs(self) -> int:
        return 2

    @property
    def n_ctrl(self) -> int:
        return 2

    @property
    def action_labels(self) -> tuple[str, ...]:
        return ("+y", "-y", "+x", "-x", "stay")

    @property
    def obs_names(self) -> tuple[str, ...]:
        return ("x", "y")

    @property
    def failure_limits(self) -> tuple[tuple[float, float] | None, ...]:
        """Leaving the arena ends the episode."""
        return ((-self.arena, self.arena),) * 2

    @property
    def kernels(self):
        return goal_reset, goal_observe, planar_command, goal_evaluate

    def as_array(self) -> np.ndarray:
        head = self._head(-1, -1, 0, 0.0, (0.0, 0.0))
        return np.array([*head, 5.0, self.step, *self._obstacle_tail()], dtype=np.float64)


@dataclass(frozen=True)
class HeadingGoalTask(GoalTask):
    """Heading robot task of §3.4.2 (and §4.3.3 with a speed state).

    Parameters
    ----------
    heading_changes_deg : tuple of float
        The actions: commanded heading changes in degrees (−45°, 0°, +45°).
    heading_reference : str
        ``"heading"``: ψ_c = ψ + Δ, the change is taken from the measured heading;
        ``"command"``: ψ_c = ψ_c,prev + Δ, from the last command. The dissertation does
        not say; ``"heading"`` keeps ψ_c within 45° of ψ, so a command never winds up.
    initial_heading_deg : tuple of float
        Range of the uniform initial heading in degrees.
    psi_index, speed_index : int
        Where ψ and V sit in the plant state (set by the environment from the plant;
        ``speed_index = -1`` for a robot without a speed state).
    speed_command : float
        Commanded speed V_c in m/s for a robot with a speed state (its V_max).
    """

    heading_changes_deg: tuple[float, ...] = (-45.0, 0.0, 45.0)
    heading_reference: str = "heading"
    initial_heading_deg: tuple[float, float] = (-180.0, 180.0)
    psi_index: int = 2
    speed_index: int = -1
    speed_command: float = 0.0  # m/s

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.heading_changes_deg) < 2:
            raise ValueError(
                "task.heading_changes_deg must list at least 2 changes, "
                f"got {list(self.heading_changes_deg)}"
            )
        changes = tuple(
            _validate.finite("task.heading_changes_deg", c) for c in self.heading_changes_deg
        )
        object.__setattr__(self, "heading_changes_deg", changes)
        _validate.one_of("task.heading_reference", self.heading_reference, HEADING_REFERENCES)
        object.__setattr__(
            self,
            "initial_heading_deg",
            _validate.interval("task.initial_heading_deg", self.initial_heading_deg),
        )
        object.__setattr__(
            self, "speed_command", _validate.non_negative("task.speed_command", self.speed_command)
        )

    @property
    def n_actions(self) -> int:
        return len(self.heading_changes_deg)

    @property
    def n_obs(self) -> int:
        return 3

    @property
    def n_ctrl(self) -> int:
        return 1

    @property
    def action_labels(self) -> tuple[str, ...]:
        return tuple(f"{c:+g}°" for c in self.heading_changes_deg)

    @property
    def obs_names(self) -> tuple[str, ...]:
        return ("x", "y", "psi")

    @property
    def failure_limits(self) -> tuple[tuple[float, float] | None, ...]:
        """Leaving the arena ends the episode; any heading may be held."""
        return ((-self.arena, self.arena), (-self.arena, self.arena), None)

    @property
    def kernels(self):
        return goal_reset, goal_observe, heading_command, goal_evaluate

    def as_array(self) -> np.ndarray:
        psi0 = (
            math.radians(self.initial_heading_deg[0]),
            math.radians(self.initial_heading_deg[1]),
        )
        head = self._head(
            self.psi_index,
            self.speed_index,
            HEADING_REFERENCES.index(self.heading_reference),
            self.speed_command,
            psi0,
        )
        changes = [math.radians(c) for c in self.heading_changes_deg]
        return np.array(
            [*head, float(len(changes)), *changes, *self._obstacle_tail()], dtype=np.float64
        )


def heading_task_for(task: HeadingGoalTask, plant: object) -> HeadingGoalTask:
    """``task`` with the state layout and speed command of ``plant`` filled in.

    The heading robot keeps ψ at index 2 and has no speed; the speed-and-heading robot
    keeps V at 2 and ψ at 3 and is commanded to its ``max_speed``.
    """
    names = tuple(getattr(plant, "state_names", ()))
    if "psi" not in names:
        raise ValueError(f"a heading task needs a plant with a heading state, got {names}")
    speed_index = names.index("speed") if "speed" in names else -1
    speed_command = float(getattr(plant, "max_speed", 0.0)) if speed_index >= 0 else 0.0
    return dataclasses.replace(
        task, psi_index=names.index("psi"), speed_index=speed_index, speed_command=speed_command
    )
