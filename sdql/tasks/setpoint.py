"""Drive one output of a linear plant into a band around a target (the setpoint task).

The output is ``y = C[i] x`` of :class:`~sdql.systems.linear.LinearPlant`, named by
``output``. The learner observes the error ``y − target`` and the rate
``ẏ = C[i] (A x + B u)`` of the input held; each action holds one level per input
(``input_levels``, one list per input; the actions are every combination, the first
input's level varying fastest). Rewards are constant (r_c): ``reward_goal`` once
``|y − target| <= tolerance`` (and ``|ẏ| <= rate_tolerance`` when that is finite), which
ends the episode; ``reward_boundary`` once ``|y − target| > limit``, which ends it too;
``reward_neutral`` otherwise. Starts are uniform in ``initial_state ± initial_spread``.

The plant's process disturbance (``system.disturbance``) is added to the inputs here,
since its draws must come from the episode's seeded uniforms, which only ``reset``
receives: a per-episode bias is drawn at reset; white noise per sample comes from a
counter-based generator (splitmix64) keyed by a seed drawn at reset, so training,
evaluation and the Gymnasium environment all draw it from their own seeded streams.

When is a task one that cannot end? An episode ends only at the goal band, at the
output limit or, as a truncation that bootstraps (not a terminal state), at
``max_time``. If A has an eigenvalue with real part > 0, an episode the policy does not
stabilise diverges; with ``limit = inf`` it then has no terminal state at all, only the
time limit's truncation while the output grows as e^{σt}. That pair (an unstable A and
an infinite ``limit``) is refused.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sdql import _validate, compiled
from sdql.tasks.base import BOUNDARY, GOAL, RUNNING, all_finite

# Scalars of tp, then the arrays (see _offsets).
_TARGET, _TOL, _RATE_TOL, _LIMIT, _R_GOAL, _R_BOUNDARY, _R_NEUTRAL = 0, 1, 2, 3, 4, 5, 6
_N, _M, _DIST = 7, 8, 9
_HEADER = 10
#: Disturbance codes in tp (the order of sdql.systems.linear.DISTURBANCES).
_NONE, _WHITE, _BIAS = 0, 1, 2
_DISTURBANCE_CODES = {"none": _NONE, "white": _WHITE, "bias": _BIAS}
_MASK53 = 9007199254740992.0  # 2**53


# The arrays after the header, in order: C[i], C[i]A (n each), C[i]B (m), start centre,
# spread (n each), σ per input, level count per input (m each), the levels themselves.
_C, _CA, _CB, _XC, _XS, _SD, _NL, _LV = range(8)
_STATES_BEFORE = (0, 1, 2, 2, 3, 4, 4, 4)
_INPUTS_BEFORE = (0, 0, 0, 1, 1, 1, 2, 3)


@compiled.kernel(inline=True)
def _start(tp, array):  # pragma: no cover - compiled
    """Index in ``tp`` where ``array`` (one of _C … _LV) begins."""
    return _HEADER + _STATES_BEFORE[array] * int(tp[_N]) + _INPUTS_BEFORE[array] * int(tp[_M])


@compiled.kernel(inline=True)
def _dot(tp, start, values, count):  # pragma: no cover - compiled
    acc = 0.0
    for j in range(count):
        acc += tp[start + j] * values[j]
    return acc


@compiled.kernel(inline=True)
def _normal(u1, u2):  # pragma: no cover - compiled
    """Box–Muller: a standard normal from two uniforms on [0, 1)."""
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


@compiled.kernel(inline=True)
def _splitmix_uniform(key):  # pragma: no cover - compiled
    """A uniform on [0, 1) from a 64-bit key (splitmix64's finaliser)."""
    z = key + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) / _MASK53


@compiled.kernel
def setpoint_reset(uniforms, tp, state, ctrl):  # pragma: no cover - compiled
    """Start uniform in centre ± spread; inputs at 0; the episode's disturbance draws.

    ``ctrl = [u applied (m), disturbance (m), noise seed, samples so far]``.
    """
    n, m = int(tp[_N]), int(tp[_M])
    xc0, xs0, sd0 = _start(tp, _XC), _start(tp, _XS), _start(tp, _SD)
    for i in range(n):
        state[i] = tp[xc0 + i] + tp[xs0 + i] * (2.0 * uniforms[i] - 1.0)
    for j in range(m):
        ctrl[j] = 0.0
        ctrl[m + j] = 0.0
        if tp[_DIST] == _BIAS:
            ctrl[m + j] = tp[sd0 + j] * _normal(uniforms[n + 2 * j], uniforms[n + 2 * j + 1])
    ctrl[2 * m] = math.floor(uniforms[n + 2 * m] * _MASK53)
    ctrl[2 * m + 1] = 0.0


@compiled.kernel
def setpoint_observe(state, prev_state, ctrl, sample_time, tp, obs):  # pragma: no cover
    """(y − target, ẏ) with ẏ = C[i] A x + C[i] B u of the input held."""
    n, m = int(tp[_N]), int(tp[_M])
    obs[0] = _dot(tp, _start(tp, _C), state, n) - tp[_TARGET]
    obs[1] = _dot(tp, _start(tp, _CA), state, n) + _dot(tp, _start(tp, _CB), ctrl, m)


@compiled.kernel
def setpoint_command(action, state, ctrl, tp, u):  # pragma: no cover - compiled
    """One level per input (the first input's index varies fastest), plus the disturbance."""
    m = int(tp[_M])
    sd0, nl0 = _start(tp, _SD), _start(tp, _NL)
    rest = action
    first = _start(tp, _LV)
    seed = np.uint64(ctrl[2 * m])
    sample = np.uint64(ctrl[2 * m + 1])
    for j in range(m):
        count = int(tp[nl0 + j])
        level = tp[first + rest % count]
        rest //= count
        first += count
        if tp[_DIST] == _WHITE:
            # Two keyed uniforms per input and sample: the same episode seed gives the
            # same noise sequence wherever the episode runs.
            key = (seed * np.uint64(1000003) + sample) * np.uint64(2 * m) + np.uint64(2 * j)
            ctrl[m + j] = tp[sd0 + j] * _normal(
                _splitmix_uniform(key), _splitmix_uniform(key + np.uint64(1))
            )
        ctrl[j] = level + ctrl[m + j]
        u[j] = level
        if tp[_DIST] != _NONE:
            u[m + j] = ctrl[m + j]
    ctrl[2 * m + 1] += 1.0


@compiled.kernel
def setpoint_evaluate(state, tp):  # pragma: no cover - compiled
    """Non-finite or beyond the limit: boundary; inside the band (and rate band): goal."""
    if not all_finite(state):
        return tp[_R_BOUNDARY], BOUNDARY
    n = int(tp[_N])
    error = _dot(tp, _start(tp, _C), state, n) - tp[_TARGET]
    if abs(error) > tp[_LIMIT]:
        return tp[_R_BOUNDARY], BOUNDARY
    if abs(error) <= tp[_TOL]:
        # rate_tolerance is finite only where C[i] B = 0 (checked), so ẏ = C[i] A x.
        if tp[_RATE_TOL] == math.inf or abs(_dot(tp, _start(tp, _CA), state, n)) <= tp[_RATE_TOL]:
            return tp[_R_GOAL], GOAL
    return tp[_R_NEUTRAL], RUNNING


def _levels(value: Any) -> tuple[tuple[float, ...], ...]:
    if not isinstance(value, list | tuple) or len(value) == 0:
        raise ValueError(
            f"task.input_levels must be a list with one list of levels per input, got {value!r}"
        )
    out = []
    for j, levels in enumerate(value):
        if not isinstance(levels, list | tuple) or len(levels) == 0:
            raise ValueError(
                f"task.input_levels[{j}] must be a non-empty list of input levels, got {levels!r}"
            )
        row = tuple(
            _validate.finite(f"task.input_levels[{j}][{k}]", v) for k, v in enumerate(levels)
        )
        if len(set(row)) != len(row):
            raise ValueError(f"task.input_levels[{j}] must not repeat a level, got {list(row)}")
        out.append(row)
    return tuple(out)


def _floats(name: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, list | tuple):
        raise ValueError(f"{name} must be a list of numbers, got {value!r}")
    return tuple(_validate.finite(f"{name}[{i}]", v) for i, v in enumerate(value))


@dataclass(frozen=True)
class SetpointTask:
    """Drive output ``output`` of a linear plant to ``target ± tolerance``.

    Parameters
    ----------
    output : str
        Name of the output (``system.output_names``; the state names when C is left
        out); "" is the first output.
    target : float
        Setpoint of the output, in its units.
    tolerance : float
        Half-width of the goal band (> 0).
    rate_tolerance : float
        Largest |ẏ| at the goal (> 0); ``inf`` (the default) does not check the rate.
        Finite only for an output whose rate the input does not reach directly
        (C[i] B = 0), so the goal is a property of the state.
    input_levels : tuple of tuple of float
        One list of levels per input; the actions are their combinations.
    limit : float
        Largest |y − target| before the episode ends as a boundary (> 0; ``inf``: none,
        refused for an unstable A, see the module docstring).
    max_time : float
        Episode time limit in s (> 0, finite).
    reward_goal, reward_boundary, reward_neutral : float
        Constant rewards r_c.
    initial_state, initial_spread : tuple of float
        Starts uniform in ``initial_state ± initial_spread`` per state; () is zeros.

    The remaining fields are filled in from the plant by :func:`setpoint_task_for`.
    """

    output: str = ""
    target: float = 0.0
    tolerance: float = 0.05
    rate_tolerance: float = math.inf
    input_levels: tuple[tuple[float, ...], ...] = ()
    limit: float = math.inf
    max_time: float = 10.0  # s
    reward_goal: float = 100.0
    reward_boundary: float = -10.0
    reward_neutral: float = 0.0
    initial_state: tuple[float, ...] = ()
    initial_spread: tuple[float, ...] = ()
    # Filled in from the plant (derived, not set in a config).
    output_row: tuple[float, ...] = ()
    output_rate_row: tuple[float, ...] = ()
    output_input_row: tuple[float, ...] = ()
    disturbance: str = "none"
    disturbance_std: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.output, str):
            raise ValueError(f"task.output must be an output name, got {self.output!r}")
        set_(self, "target", _validate.finite("task.target", self.target))
        set_(self, "tolerance", _validate.positive("task.tolerance", self.tolerance))
        for name in ("rate_tolerance", "limit"):
            value = getattr(self, name)
            if value != math.inf:
                value = _validate.positive(f"task.{name}", value)
            set_(self, name, float(value))
        set_(self, "max_time", _validate.positive("task.max_time", self.max_time))
        if not math.isfinite(self.max_time):
            raise ValueError(f"task.max_time must be a finite number of s > 0, got {self.max_time}")
        for name in ("reward_goal", "reward_boundary", "reward_neutral"):
            set_(self, name, _validate.finite(f"task.{name}", getattr(self, name)))
        set_(self, "input_levels", _levels(self.input_levels))
        set_(self, "initial_state", _floats("task.initial_state", self.initial_state))
        set_(self, "initial_spread", _floats("task.initial_spread", self.initial_spread))
        if any(s < 0 for s in self.initial_spread):
            raise ValueError(f"task.initial_spread must be >= 0, got {list(self.initial_spread)}")
        for name in ("output_row", "output_rate_row", "output_input_row", "disturbance_std"):
            set_(self, name, tuple(float(v) for v in getattr(self, name)))

    # ------------------------------------------------------------- sizes
    @property
    def n_states(self) -> int:
        return len(self.output_row)

    @property
    def n_inputs(self) -> int:
        return len(self.input_levels)

    @property
    def n_actions(self) -> int:
        return math.prod(len(levels) for levels in self.input_levels)

    @property
    def n_obs(self) -> int:
        return 2

    @property
    def n_ctrl(self) -> int:
        return 2 * self.n_inputs + 2

    @property
    def n_uniforms(self) -> int:
        return self.n_states + 2 * self.n_inputs + 1

    @property
    def success_on_timeout(self) -> bool:
        return False

    @property
    def obs_names(self) -> tuple[str, ...]:
        name = self.output or "y"
        return (f"{name}_error", f"{name}_rate")

    @property
    def failure_limits(self) -> tuple[tuple[float, float] | None, ...]:
        """An error beyond ``limit`` ends the episode (none where the limit is infinite)."""
        error = None if self.limit == math.inf else (-self.limit, self.limit)
        return (error, None)

    @property
    def action_labels(self) -> tuple[str, ...]:
        labels = []
        for a in range(self.n_actions):
            rest, parts = a, []
            for levels in self.input_levels:
                parts.append(f"{levels[rest % len(levels)]:g}")
                rest //= len(levels)
            labels.append(",".join(parts))
        return tuple(labels)

    def input_of(self, action: int) -> np.ndarray:
        """The levels action ``action`` holds, one per input (without the disturbance)."""
        rest, out = int(action), []
        for levels in self.input_levels:
            out.append(levels[rest % len(levels)])
            rest //= len(levels)
        return np.array(out)

    @property
    def kernels(self) -> tuple[Any, Any, Any, Any]:
        return setpoint_reset, setpoint_observe, setpoint_command, setpoint_evaluate

    def as_array(self) -> np.ndarray:
        if self.n_states == 0:
            raise ValueError("SetpointTask needs its plant: build it with setpoint_task_for")
        n, m = self.n_states, self.n_inputs
        header = [
            self.target,
            self.tolerance,
            self.rate_tolerance,
            self.limit,
            self.reward_goal,
            self.reward_boundary,
            self.reward_neutral,
            float(n),
            float(m),
            float(_DISTURBANCE_CODES[self.disturbance]),
        ]
        centre = self.initial_state or (0.0,) * n
        spread = self.initial_spread or (0.0,) * n
        std = self.disturbance_std or (0.0,) * m
        counts = [float(len(levels)) for levels in self.input_levels]
        flat = [v for levels in self.input_levels for v in levels]
        parts = [
            header,
            self.output_row,
            self.output_rate_row,
            self.output_input_row,
            centre,
            spread,
            std,
            counts,
            flat,
        ]
        return np.concatenate([np.asarray(p, dtype=np.float64) for p in parts])


#: Task fields the plant fills in (not set in a config).
SETPOINT_DERIVED = frozenset(
    {"output_row", "output_rate_row", "output_input_row", "disturbance", "disturbance_std"}
)


def setpoint_task_for(task: SetpointTask, plant: Any) -> SetpointTask:
    """``task`` with the rows of ``plant`` it reads filled in; ValueError naming the key.

    Checks the output name, one level list per input, the start's length, a finite
    ``rate_tolerance`` only where C[i] B = 0, and refuses an unstable A with
    ``limit = inf`` (see the module docstring).
    """
    outputs = tuple(plant.output_names)
    name = task.output or outputs[0]
    if name not in outputs:
        raise ValueError(f"task.output must be one of {', '.join(outputs)}, got {task.output!r}")
    i = outputs.index(name)
    m = len(plant.controls)
    n = plant.order
    if len(task.input_levels) != m:
        raise ValueError(
            f"task.input_levels must hold {m} lists, one per input ({', '.join(plant.controls)}), "
            f"got {len(task.input_levels)}"
        )
    for field in ("initial_state", "initial_spread"):
        given = getattr(task, field)
        if given and len(given) != n:
            raise ValueError(
                f"task.{field} must have {n} entries, one per state ({', '.join(plant.state_names)}), "
                f"got {len(given)}"
            )
    c_row = plant.c_matrix[i]
    ca_row = c_row @ plant.a_matrix
    cb_row = c_row @ plant.b_matrix
    if task.rate_tolerance != math.inf and np.any(cb_row != 0.0):
        raise ValueError(
            f"task.rate_tolerance needs an output whose rate the input does not reach "
            f"directly (C B = 0), but {name} has C B = {cb_row.tolist()}; leave it out (inf)"
        )
    sigma = float(np.max(plant.eigenvalues.real))
    if sigma > 0.0 and task.limit == math.inf:
        raise ValueError(
            f"task.limit must be finite for an unstable A (an eigenvalue has real part "
            f"{sigma:.4g} > 0): without it an episode that diverges has no terminal state "
            "and only the time limit stops it"
        )
    return dataclasses.replace(
        task,
        output=name,
        output_row=tuple(c_row),
        output_rate_row=tuple(ca_row),
        output_input_row=tuple(cb_row),
        disturbance=plant.disturbance,
        disturbance_std=tuple(plant.noise_std),
    )
