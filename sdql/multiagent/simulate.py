"""One agent driven to one goal at its own sample time: the supervisor's internal
simulation (with the agent's *learned* plant) and the mission (with its *true* plant).

The agent is commanded to its top speed and steered by a controller at each of its
sample instants, through the navigation task's own compiled kernels (the heading
command, the goal box and the arena), as in training and in the PettingZoo world. How
it stops is the ``stop`` rule:

``"entry"`` (the dissertation, §5.1)
    V_c = 0 from the first sample inside the goal box; the agent then coasts on,
    1 m at 1 m/s with τ_V = 1 s, and may come to rest outside the box.
``"inside"``
    V_c = 0 from the first sample at which the agent, commanded to stop there, would
    come to rest inside the box, by a simulation of its learned dynamics (the speed
    decays with τ_V while the heading settles to its held command). If it enters the
    box before that, it stops at entry.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sdql import _validate
from sdql.integrate import DEFAULT_STEP, hold_for, work_array
from sdql.systems import SpeedHeadingRobotParams
from sdql.tasks.base import BOUNDARY, GOAL, samples_within
from sdql.tasks.navigation import (
    HeadingGoalTask,
    goal_evaluate,
    heading_command,
    heading_task_for,
    wrap_angle,
)

#: Commanded heading changes of the robots' action set, in rad (Eq. 3.55).
HEADING_CHANGES = tuple(math.radians(d) for d in HeadingGoalTask().heading_changes_deg)

#: ``controller(x, y, psi) -> action index`` into :data:`HEADING_CHANGES`.
Controller = Callable[[float, float, float], int]

#: How an agent stops at its goal (see the module docstring).
STOPS = ("entry", "inside")

#: Speeds below this fraction of the top speed count as at rest.
AT_REST = 0.01


def pursuit(goal: tuple[float, float]) -> Controller:
    """The fallback heading law: the action whose commanded heading points nearest the goal.

    The supervisor (:func:`sdql.multiagent.supervisor.plan`) flies it for a pair where the
    agent has no learned policy for the goal (a hand-written profile), or where the policy,
    simulated on the agent's learned dynamics from its start, does not reach the goal
    within the mission's time limit. It is the discrete pursuit the action set allows:
    ψ_c = ψ + Δ with Δ ∈ {−45°, 0°, +45°} closest to the bearing.
    """

    def control(x: float, y: float, psi: float) -> int:
        bearing = math.atan2(goal[1] - y, goal[0] - x)
        errors = [abs(wrap_angle(psi + d - bearing)) for d in HEADING_CHANGES]
        return int(np.argmin(errors))

    return control


@dataclass
class Trajectory:
    """What one agent did: samples at its own sample times.

    ``states`` rows are the plant state (x, y, V, ψ[, ψ̇]) at ``times``; ``commands``
    rows are (V_c, ψ_c) held from that sample on. ``arrival`` is the first sample time
    inside the goal box (None if never); ``left_arena`` tells a failure; ``stopped`` is
    the sample time V_c = 0 was first commanded (None if never); ``rest_inside``
    whether the agent ended at rest (below 1% of its top speed) inside the goal box.
    """

    times: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    arrival: float | None
    left_arena: bool
    stopped: float | None = None
    rest_inside: bool = False

    @property
    def time_to_goal(self) -> float:
        return math.inf if self.arrival is None else self.arrival

    def outcome(self, time_limit: float) -> str:
        """How the flight ended, in words: "reached the goal at 12.30 s", "left the arena
        at 4.10 s" or "did not reach the goal within 30 s"."""
        if self.arrival is not None:
            return f"reached the goal at {self.arrival:.2f} s"
        if self.left_arena:
            return f"left the arena at {self.times[-1]:.2f} s"
        return f"did not reach the goal within {time_limit:g} s"


def _goal_task(
    plant: SpeedHeadingRobotParams,
    reference: tuple[float, float],
    goal_tolerance: float,
    arena: float,
    time_limit: float,
) -> HeadingGoalTask:
    """The navigation task of one agent and goal (its kernels command and score it)."""
    return heading_task_for(
        HeadingGoalTask(
            goal=reference,
            goal_tolerance=goal_tolerance,
            arena=arena,
            initial_x=(-arena, arena),  # unused: the start is the agent's own
            initial_y=(-arena, arena),
            max_time=time_limit,
        ),
        plant,
    )


def rests_inside(
    model: SpeedHeadingRobotParams, state: np.ndarray, u: np.ndarray, tp: np.ndarray, h: float
) -> bool:
    """Whether ``model``, commanded ``u`` with V_c = 0 from ``state``, comes to rest in the box.

    The speed of the speed-and-heading robot decays as e^{−t/τ_V} once V_c = 0, so
    after 10 τ_V it has covered all but e^{−10} of its stopping distance.
    """
    coast = state.copy()
    stop = np.array([0.0, u[1]])
    hold_for(model)(
        coast, stop, model.as_array(), 10.0 * model.tau_speed, h, work_array(coast.shape[0])
    )
    _, status = goal_evaluate(coast, tp)
    return bool(status == GOAL)


def _within_coast(
    state: np.ndarray,
    goal: tuple[float, float],
    goal_tolerance: float,
    model: SpeedHeadingRobotParams,
) -> bool:
    """Whether the goal box lies within the agent's coasting distance, |V|·τ_V.

    With V_c = 0 the speed decays as e^{−t/τ_V}, so the path, whatever the heading does,
    is shorter than |V|·τ_V: farther from the box than that, :func:`rests_inside` is
    False and need not simulate the coast (it is most of the cost of ``stop="inside"``).
    The 1% and 1 µm of slack keep the bound safe against the integrator's rounding.
    """
    dx = max(abs(float(state[0]) - goal[0]) - goal_tolerance, 0.0)
    dy = max(abs(float(state[1]) - goal[1]) - goal_tolerance, 0.0)
    return math.hypot(dx, dy) <= abs(float(state[2])) * model.tau_speed * 1.01 + 1e-6


def simulate(
    plant: SpeedHeadingRobotParams,
    initial: tuple[float, float, float],
    goal: tuple[float, float] | None,
    sample_time: float,
    controller: Controller | None,
    time_limit: float = 30.0,
    goal_tolerance: float = 1.0,
    arena: float = 10.0,
    h: float = DEFAULT_STEP,
    stop_at_arrival: bool = False,
    stop: str = "entry",
    model: SpeedHeadingRobotParams | None = None,
) -> Trajectory:
    """Drive ``plant`` from ``initial`` (x m, y m, ψ deg; at rest) toward ``goal``.

    With ``goal=None`` the agent is idle: commanded to stay at rest where it is.
    ``stop_at_arrival`` ends the simulation at the arrival (the supervisor's prediction);
    otherwise it runs to ``time_limit`` so the stop after arrival is recorded (the mission).
    ``stop`` is the stop rule (see the module docstring); ``"inside"`` predicts the rest
    point with ``model``, the agent's learned dynamics (``plant`` itself by default).
    """
    _validate.one_of("stop", stop, STOPS)
    n_states = len(plant.state_names)
    state = np.zeros(n_states)
    state[0], state[1] = initial[0], initial[1]
    state[3] = math.radians(initial[2])
    reference = goal if goal is not None else (initial[0], initial[1])
    tp = _goal_task(plant, reference, goal_tolerance, arena, time_limit).as_array()
    params = plant.as_array()
    work = work_array(n_states)
    hold = hold_for(plant)
    ctrl = np.array([state[3]])  # the heading command, held while stopped
    u = np.array([0.0, state[3]])
    times = [0.0]
    states = [state.copy()]
    commands = []
    arrival: float | None = None
    stopped: float | None = None
    left = False
    for k in range(samples_within(time_limit, sample_time)):
        t_now = k * sample_time
        if stopped is None and goal is not None and arrival is not None:
            stopped = t_now  # the dissertation's stop, and the fallback of "inside"
        if (
            stopped is None
            and goal is not None
            and stop == "inside"
            and _within_coast(state, goal, goal_tolerance, model or plant)
            and rests_inside(model or plant, state, u, tp, h)
        ):
            stopped = t_now
        if goal is None or stopped is not None:
            u[0] = 0.0
            u[1] = ctrl[0]
        else:
            assert controller is not None
            action = controller(float(state[0]), float(state[1]), wrap_angle(float(state[3])))
            heading_command(action, state, ctrl, tp, u)
        commands.append(u.copy())
        hold(state, u, params, sample_time, h, work)
        t = (k + 1) * sample_time
        times.append(t)
        states.append(state.copy())
        _, status = goal_evaluate(state, tp) if goal is not None else (0.0, 0)
        if status == GOAL and arrival is None:
            arrival = t
            if stop_at_arrival:
                break
        if status == BOUNDARY or abs(state[0]) > arena or abs(state[1]) > arena:
            left = True
            break
    commands.append(u.copy())
    rest_inside = (
        goal is not None
        and abs(state[2]) < AT_REST * plant.max_speed
        and goal_evaluate(state, tp)[1] == GOAL
    )
    return Trajectory(
        np.array(times), np.array(states), np.array(commands), arrival, left, stopped, rest_inside
    )
