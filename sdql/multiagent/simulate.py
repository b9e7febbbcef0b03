"""One agent driven to one goal at its own sample time: the supervisor's internal
simulation (with the agent's *learned* plant) and the mission (with its *true* plant).

The agent is commanded to its top speed and steered by a controller at each of its
sample instants; once inside the goal box it is commanded to stop (V_c = 0, §5.1).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sdql.integrate import DEFAULT_STEP, hold_for, work_array
from sdql.systems import SpeedHeadingRobotParams

#: Commanded heading changes of the robots' action set, in rad (Eq. 3.55).
HEADING_CHANGES = tuple(math.radians(d) for d in (-45.0, 0.0, 45.0))

#: ``controller(x, y, psi) -> action index`` into :data:`HEADING_CHANGES`.
Controller = Callable[[float, float, float], int]


def wrap(angle: float) -> float:
    """Angle wrapped to [−π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def pursuit(goal: tuple[float, float]) -> Controller:
    """The fallback heading law: the action whose commanded heading points nearest the goal.

    Used wherever an agent has no learned policy for a goal. It is the discrete pursuit
    the action set allows: ψ_c = ψ + Δ with Δ ∈ {−45°, 0°, +45°} closest to the bearing.
    """

    def control(x: float, y: float, psi: float) -> int:
        bearing = math.atan2(goal[1] - y, goal[0] - x)
        errors = [abs(wrap(psi + d - bearing)) for d in HEADING_CHANGES]
        return int(np.argmin(errors))

    return control


@dataclass
class Trajectory:
    """What one agent did: samples at its own sample times.

    ``states`` rows are the plant state (x, y, V, ψ[, ψ̇]) at ``times``; ``commands``
    rows are (V_c, ψ_c) held from that sample on. ``arrival`` is the first sample time
    inside the goal box (None if never); ``left_arena`` tells a failure.
    """

    times: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    arrival: float | None
    left_arena: bool

    @property
    def time_to_goal(self) -> float:
        return math.inf if self.arrival is None else self.arrival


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
) -> Trajectory:
    """Drive ``plant`` from ``initial`` (x m, y m, ψ deg; at rest) toward ``goal``.

    With ``goal=None`` the agent is idle: commanded to stay at rest where it is.
    ``stop_at_arrival`` ends the simulation at the arrival (the supervisor's prediction);
    otherwise it runs to ``time_limit`` so the stop after arrival is recorded (the mission).
    """
    n_states = len(plant.state_names)
    state = np.zeros(n_states)
    state[0], state[1] = initial[0], initial[1]
    state[3] = math.radians(initial[2])
    params = plant.as_array()
    work = work_array(n_states)
    hold = hold_for(plant)
    u = np.zeros(2)
    psi_command = state[3]
    steps = math.floor(time_limit / sample_time + 1e-9)
    times = [0.0]
    states = [state.copy()]
    commands = []
    arrival: float | None = None
    left = False
    for k in range(steps):
        arrived = arrival is not None
        if goal is None or arrived:
            u[0] = 0.0
        else:
            assert controller is not None
            action = controller(float(state[0]), float(state[1]), wrap(float(state[3])))
            psi_command = state[3] + HEADING_CHANGES[action]
            u[0] = plant.max_speed
        u[1] = psi_command
        commands.append(u.copy())
        hold(state, u, params, sample_time, h, work)
        t = (k + 1) * sample_time
        times.append(t)
        states.append(state.copy())
        if (
            goal is not None
            and arrival is None
            and (
                abs(state[0] - goal[0]) <= goal_tolerance
                and abs(state[1] - goal[1]) <= goal_tolerance
            )
        ):
            arrival = t
            if stop_at_arrival:
                break
        if abs(state[0]) > arena or abs(state[1]) > arena:
            left = True
            break
    commands.append(u.copy())
    return Trajectory(np.array(times), np.array(states), np.array(commands), arrival, left)
