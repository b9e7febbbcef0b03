"""Balancing the inverted pendulum on a cart (§3.4.1, Eq. 3.40–3.43)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sdql import _validate, compiled
from sdql.tasks.base import BOUNDARY, RUNNING, all_finite

# Layout of the task array: thresholds (rad, rad/s), rewards, initial ranges, forces.
_GOAL_THETA, _GOAL_RATE, _FAIL_THETA, _FAIL_RATE = 0, 1, 2, 3
_R_GOAL, _R_FAIL = 4, 5
_THETA0_LO, _THETA0_HI, _RATE0_LO, _RATE0_HI = 6, 7, 8, 9
_N_FORCES = 10
_FORCES = 11


@compiled.kernel(cache=True)
def balance_reset(uniforms, tp, state, ctrl):  # pragma: no cover - compiled
    """Cart at rest at x = 0; θ₀ and θ̇₀ uniform in their configured ranges."""
    state[0] = 0.0
    state[1] = 0.0
    state[2] = tp[_THETA0_LO] + (tp[_THETA0_HI] - tp[_THETA0_LO]) * uniforms[0]
    state[3] = tp[_RATE0_LO] + (tp[_RATE0_HI] - tp[_RATE0_LO]) * uniforms[1]
    ctrl[0] = 0.0


@compiled.kernel(cache=True)
def balance_observe(state, prev_state, ctrl, sample_time, tp, obs):  # pragma: no cover
    """Eq. 3.41 without T: (ẍ_est, θ, θ̇), with ẍ_est = (ẋ_t − ẋ_{t−1})/T (Eq. 3.40)."""
    obs[0] = (state[1] - prev_state[1]) / sample_time
    obs[1] = state[2]
    obs[2] = state[3]


@compiled.kernel(cache=True)
def balance_command(action, state, ctrl, tp, u):  # pragma: no cover - compiled
    """The action indexes the force list (Eq. 3.42)."""
    u[0] = tp[_FORCES + action]
    ctrl[0] = u[0]


@compiled.kernel
def balance_evaluate(state, tp):  # pragma: no cover - compiled
    """Eq. 3.43; only |θ| beyond its limit ends the episode (§3.4.1)."""
    # A diverged integration is a boundary violation, never a silent value: a long
    # sample or a huge force can overflow the state within one hold.
    if not all_finite(state):
        return tp[_R_FAIL], BOUNDARY
    theta = abs(state[2])
    rate = abs(state[3])
    status = BOUNDARY if theta > tp[_FAIL_THETA] else RUNNING
    if theta > tp[_FAIL_THETA] or rate > tp[_FAIL_RATE]:
        return tp[_R_FAIL], status
    if theta < tp[_GOAL_THETA] and rate < tp[_GOAL_RATE]:
        return tp[_R_GOAL], RUNNING
    return 0.0, RUNNING


@dataclass(frozen=True)
class BalanceTask:
    """Keep the pendulum upright: +10 inside the goal box, −10 beyond the limits.

    Parameters
    ----------
    forces : tuple of float
        The actions: forces on the cart in N (Eq. 3.42).
    goal_theta_deg, goal_theta_dot_deg : float
        Goal box |θ| < 1° and |θ̇| < 2°/s (Eq. 3.43).
    fail_theta_deg, fail_theta_dot_deg : float
        Negative reward beyond |θ| > 12° or |θ̇| > 20°/s; only the angle ends the episode.
    reward_goal, reward_fail : float
        Constant rewards r_c.
    initial_theta_deg : tuple of float
        Range of θ₀ in degrees, drawn uniformly. The dissertation shows one start,
        θ₀ = −10°, and does not give its training distribution; ±10° covers that start.
    initial_theta_dot_deg : tuple of float
        Range of θ̇₀ in °/s, drawn uniformly (zero by default: the pendulum at rest).
    max_time : float
        Episode length t_f in s (5 s in §3.4.1); reaching it counts as a success.
    """

    forces: tuple[float, ...] = (-40.0, -20.0, 0.0, 20.0, 40.0)  # N
    goal_theta_deg: float = 1.0
    goal_theta_dot_deg: float = 2.0
    fail_theta_deg: float = 12.0
    fail_theta_dot_deg: float = 20.0
    reward_goal: float = 10.0
    reward_fail: float = -10.0
    initial_theta_deg: tuple[float, float] = (-10.0, 10.0)
    initial_theta_dot_deg: tuple[float, float] = (0.0, 0.0)
    max_time: float = 5.0  # s
    success_on_timeout: bool = field(default=True, init=False)

    def __post_init__(self) -> None:
        if len(self.forces) < 2:
            raise ValueError(f"task.forces must list at least 2 forces, got {list(self.forces)}")
        object.__setattr__(
            self, "forces", tuple(_validate.finite("task.forces", f) for f in self.forces)
        )
        for name in (
            "goal_theta_deg",
            "goal_theta_dot_deg",
            "fail_theta_deg",
            "fail_theta_dot_deg",
            "max_time",
        ):
            object.__setattr__(self, name, _validate.positive(f"task.{name}", getattr(self, name)))
        for name in ("reward_goal", "reward_fail"):
            object.__setattr__(self, name, _validate.finite(f"task.{name}", getattr(self, name)))
        for name in ("initial_theta_deg", "initial_theta_dot_deg"):
            object.__setattr__(self, name, _validate.interval(f"task.{name}", getattr(self, name)))

    @property
    def n_actions(self) -> int:
        return len(self.forces)

    @property
    def n_obs(self) -> int:
        return 3

    @property
    def n_ctrl(self) -> int:
        return 1

    @property
    def n_uniforms(self) -> int:
        return 2

    @property
    def action_labels(self) -> tuple[str, ...]:
        return tuple(f"{f:g} N" for f in self.forces)

    @property
    def obs_names(self) -> tuple[str, ...]:
        return ("x_ddot_est", "theta", "theta_dot")

    @property
    def failure_limits(self) -> tuple[tuple[float, float] | None, ...]:
        """|θ| beyond ``fail_theta_deg`` ends the episode; |θ̇| beyond its limit only costs."""
        theta = math.radians(self.fail_theta_deg)
        return (None, (-theta, theta), None)

    @property
    def kernels(self):
        return balance_reset, balance_observe, balance_command, balance_evaluate

    def as_array(self) -> np.ndarray:
        rad = math.radians
        head = [
            rad(self.goal_theta_deg),
            rad(self.goal_theta_dot_deg),
            rad(self.fail_theta_deg),
            rad(self.fail_theta_dot_deg),
            self.reward_goal,
            self.reward_fail,
            rad(self.initial_theta_deg[0]),
            rad(self.initial_theta_deg[1]),
            rad(self.initial_theta_dot_deg[0]),
            rad(self.initial_theta_dot_deg[1]),
            float(len(self.forces)),
        ]
        return np.array(head + list(self.forces), dtype=np.float64)
