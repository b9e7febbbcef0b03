"""The compiled task interface shared by environments and training loops.

A task turns a plant into a control problem. It is four compiled functions over a
float64 parameter array ``tp`` (built by the task dataclass's ``as_array``):

``reset(uniforms, tp, state, ctrl)``
    Write an initial plant state and the controller's memory (``ctrl``, e.g. the last
    commanded heading) from ``uniforms``, draws from U[0, 1). The caller supplies the
    draws, so a Gymnasium environment (``self.np_random``) and a compiled training loop
    (its own generator) share one initial-state distribution.
``observe(state, prev_state, ctrl, sample_time, tp, obs)``
    Write the learner's observation (the RL state without T).
``command(action, state, ctrl, tp, u)``
    Map a discrete action index to the plant input ``u``, updating ``ctrl``.
``evaluate(state, tp) -> (r_c, status)``
    The constant reward r_c of the state just reached and its status. A state with a
    NaN or infinite entry (a diverged integration, see :func:`all_finite`) is a
    :data:`BOUNDARY` with the task's boundary reward, never a silent value.

The episode time limit is the task's ``max_time`` and is applied by the caller, which
reports it as :data:`TIMEOUT`, through :func:`timed_out` (every loop, environment and
simulation uses it, so they all end an episode at the same sample).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, Protocol

import numpy as np

from sdql import compiled
from sdql.errors import UserCodeError
from sdql.systems.base import DERIVATIVE_ARGUMENTS, check_plant

#: The episode goes on.
RUNNING = 0
#: The goal was reached; the episode ends.
GOAL = 1
#: A boundary was crossed; the episode ends.
BOUNDARY = 2
#: The time limit was reached (set by the caller, never by ``evaluate``).
TIMEOUT = 3

OUTCOME_NAMES = {RUNNING: "running", GOAL: "goal", BOUNDARY: "boundary", TIMEOUT: "timeout"}

#: Float slack of the time limit: 500 samples of 0.01 s reach t_f = 5 s although their
#: float sum is 4.999999999999, and 0.07 / 0.01 counts 7 steps.
TIME_SLACK = 1e-9


@compiled.kernel(cache=True, inline=True)
def timed_out(elapsed, limit):  # pragma: no cover - compiled
    """Whether ``elapsed`` seconds of simulated time have reached the time limit."""
    return elapsed >= limit - TIME_SLACK


def samples_within(limit: float, sample_time: float) -> int:
    """How many whole samples of ``sample_time`` fit in ``limit`` seconds."""
    return math.floor(limit / sample_time + TIME_SLACK)


def decisions_to_limit(limit: float, sample_time: float) -> int:
    """How many decisions an episode of ``limit`` seconds takes before it times out."""
    return math.ceil(limit / sample_time - TIME_SLACK)


@compiled.kernel(cache=True, inline=True)
def all_finite(values):  # pragma: no cover - compiled
    """Whether every entry of ``values`` is finite.

    Every entry is checked, not only those a reward reads: comparisons with NaN are
    False, so a NaN that a task's limits never look at would otherwise ride on into the
    next observation and the next bootstrap (an infinite ψ makes the next x NaN only a
    step later).
    """
    for i in range(values.shape[0]):
        if not math.isfinite(values[i]):
            return False
    return True


class Task(Protocol):
    """What a task dataclass provides."""

    @property
    def max_time(self) -> float:
        """Episode time limit in s."""
        ...

    @property
    def success_on_timeout(self) -> bool:
        """Whether reaching the time limit counts as a success."""
        ...

    @property
    def n_actions(self) -> int: ...

    @property
    def n_obs(self) -> int: ...

    @property
    def n_ctrl(self) -> int: ...

    @property
    def n_uniforms(self) -> int: ...

    @property
    def action_labels(self) -> tuple[str, ...]: ...

    @property
    def obs_names(self) -> tuple[str, ...]: ...

    @property
    def kernels(self) -> tuple[Any, Any, Any, Any]:
        """The compiled ``(reset, observe, command, evaluate)``."""
        ...

    @property
    def failure_limits(self) -> tuple[tuple[float, float] | None, ...]:
        """Per observation, the ``(low, high)`` outside which the episode ends as a
        failure, or ``None`` where leaving no range ends it (``sdql grid suggest``
        bounds the grid by them)."""
        ...

    def as_array(self) -> np.ndarray: ...


class TaskBase:
    """A base for a task of your own: subclass it as a frozen dataclass.

    Give the class ``obs_names`` (one name per observation entry), ``n_actions``,
    ``n_uniforms`` (initial-state draws per reset) and, when the controller keeps a
    memory between decisions, ``n_ctrl`` (class variables), optionally
    ``failure_limits`` (the range of each observation beyond which an episode fails), a ``max_time`` field (s),
    a ``kernels`` property returning your four compiled functions ``(reset, observe,
    command, evaluate)`` (see the module docstring), and, unless the task's numbers
    are exactly its fields in order, an ``as_array`` of them. Reaching ``max_time``
    is a failure unless ``success_on_timeout`` is true (a balancing task).
    """

    obs_names: ClassVar[tuple[str, ...]] = ()
    n_actions: ClassVar[int] = 0
    n_uniforms: ClassVar[int] = 0
    n_ctrl: ClassVar[int] = 0
    success_on_timeout: ClassVar[bool] = False

    @property
    def n_obs(self) -> int:
        return len(self.obs_names)

    @property
    def action_labels(self) -> tuple[str, ...]:
        return tuple(str(a) for a in range(self.n_actions))

    @property
    def kernels(self) -> tuple[Any, Any, Any, Any]:
        raise NotImplementedError(f"{type(self).__name__} must define its four kernels")

    @property
    def failure_limits(self) -> tuple[tuple[float, float] | None, ...]:
        """Per observation, ``(low, high)`` if leaving that range ends the episode as a
        failure (a boundary), else ``None``: none, unless a subclass says. Declared,
        they bound the grid ``sdql grid suggest`` proposes."""
        return (None,) * self.n_obs

    def as_array(self) -> np.ndarray:
        if not dataclasses.is_dataclass(self):
            raise TypeError(f"{type(self).__name__} must be a dataclass to pack its fields")
        values = [getattr(self, f.name) for f in dataclasses.fields(self) if f.init]
        return np.array(values, dtype=np.float64)


# The names templates call a task's kernels by (see sdql.compiled): a template module
# imports these, and problem_bindings binds them for one plant and task.
task_reset = compiled.unbound("task_reset")
task_observe = compiled.unbound("task_observe")
task_command = compiled.unbound("task_command")
task_evaluate = compiled.unbound("task_evaluate")


#: The task's kernels in the order of ``kernels``, with the arguments sdql calls them with.
TASK_KERNELS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("reset", ("uniforms", "tp", "state", "ctrl")),
    ("observe", ("state", "prev_state", "ctrl", "sample_time", "tp", "obs")),
    ("command", ("action", "state", "ctrl", "tp", "u")),
    ("evaluate", ("state", "tp")),
)

# What the loop reads of a task besides its kernels: (attribute, what it is, smallest).
_TASK_FIELDS = (
    ("max_time", "the episode time limit in s, a field", None),
    ("n_actions", "the number of actions, a class variable", 1),
    ("n_obs", "the observation's length (len(obs_names))", 1),
    ("n_ctrl", "the controller memory's length, a class variable", 0),
    ("n_uniforms", "the initial-state draws per reset, a class variable", 0),
)


def _read(owner: Any, name: str, what: str) -> Any:
    try:
        return getattr(owner, name)
    except AttributeError:
        raise UserCodeError(
            f"{type(owner).__name__} has no {name} ({what}); see docs/your-own-system.md"
        ) from None
    except NotImplementedError as error:
        raise UserCodeError(f"{type(owner).__name__}.{name}: {error}") from None


def check_task(task: Any) -> None:
    """Refuse a task that lacks what the loop reads, or whose kernels do not fit
    (:func:`sdql.compiled.check_kernel`), with a :class:`~sdql.errors.UserCodeError`
    naming the class and the field or function."""
    owner = type(task).__name__
    for name, what, smallest in _TASK_FIELDS:
        value = _read(task, name, what)
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if smallest is None:
            if not number or not value > 0:
                raise UserCodeError(f"{owner}.{name} must be a number > 0 ({what}), got {value!r}")
        elif not isinstance(value, int) or isinstance(value, bool) or value < smallest:
            raise UserCodeError(
                f"{owner}.{name} must be an int >= {smallest} ({what}), got {value!r}"
            )
    kernels = _read(task, "kernels", "a property returning (reset, observe, command, evaluate)")
    if not isinstance(kernels, tuple) or len(kernels) != len(TASK_KERNELS):
        raise UserCodeError(
            f"{owner}.kernels must be the tuple (reset, observe, command, evaluate), "
            f"got {kernels!r}"
        )
    for (role, arguments), fn in zip(TASK_KERNELS, kernels, strict=True):
        compiled.check_kernel(owner, role, fn, arguments)
    values = np.asarray(task.as_array())
    if values.ndim != 1 or values.dtype != np.float64:
        raise UserCodeError(
            f"{owner}.as_array() must return a 1-D float64 array, got {values.dtype} of "
            f"shape {values.shape}"
        )


def check_problem(plant: Any, task: Any) -> None:
    """:func:`~sdql.systems.base.check_plant` and :func:`check_task`, before compiling."""
    check_plant(plant)
    check_task(task)


def compile_failure(plant: Any, task: Any, error: Exception) -> UserCodeError:
    """What to raise when numba failed to compile the layer bound to ``plant`` and
    ``task``: each user function is compiled alone for the arguments the loop passes,
    and the first that fails (or an ``evaluate`` that does not return ``(r_c, status)``)
    is named with numba's message shortened; the whole message stays on ``__cause__``.
    """
    from numba import types
    from numba.core.errors import NumbaError

    vector = types.float64[::1]
    number, index = types.float64, types.int64
    loop_types = {
        "derivative": (vector,) * 4,
        "reset": (vector,) * 4,
        "observe": (vector, vector, vector, number, vector, vector),
        "command": (index, vector, vector, vector, vector),
        "evaluate": (vector, vector),
    }
    roles = (
        []
        if hasattr(plant, "hold_bindings")
        else [(type(plant).__name__, "derivative", plant.derivative)]
    )
    roles += [
        (type(task).__name__, role, fn)
        for (role, _), fn in zip(TASK_KERNELS, task.kernels, strict=True)
    ]
    for owner, role, fn in roles:
        arg_types = loop_types[role]
        try:
            fn.compile(arg_types)
        except NumbaError as failure:
            names = DERIVATIVE_ARGUMENTS if role == "derivative" else dict(TASK_KERNELS)[role]
            call = ", ".join(
                f"{n}: {'array' if isinstance(t, types.Array) else t}"
                for n, t in zip(names, arg_types, strict=True)
            )
            return UserCodeError(
                f"{owner}: its {role} kernel {fn.__name__} does not compile as sdql calls it, "
                f"{role}({call}): {compiled.short_error(failure)}"
            )
        returned = fn.overloads[arg_types].signature.return_type
        if role == "evaluate" and not (
            isinstance(returned, types.BaseTuple) and len(returned) == 2
        ):
            return UserCodeError(
                f"{owner}: its evaluate kernel {fn.__name__} must return (r_c, status), returns {returned}"
            )
    return UserCodeError(
        f"compiling sdql's loop for {type(plant).__name__} and {type(task).__name__} failed: "
        f"{compiled.short_error(error)}"
    )


def problem_bindings(plant: Any, task: Task) -> tuple[str, dict[str, Any]]:
    """A label and the compiled functions that specialise the loop for ``plant`` and ``task``.

    The names are the placeholders of the templates (:mod:`sdql.compiled`): the plant's
    ``derivative`` and the task's four kernels.
    """
    reset, observe, command, evaluate = task.kernels
    # A discrete-time plant (a Gymnasium twin) brings its own hold in place of RK4's.
    plant_bindings = getattr(plant, "hold_bindings", None)
    bindings = {
        **(plant_bindings if plant_bindings is not None else {"derivative": plant.derivative}),
        "task_reset": reset,
        "task_observe": observe,
        "task_command": command,
        "task_evaluate": evaluate,
    }
    return f"{type(plant).__name__}_{type(task).__name__}", bindings


def is_success(task: Task, status: int) -> bool:
    """Whether an episode that ended with ``status`` counts as a success for ``task``."""
    return status == GOAL or (status == TIMEOUT and task.success_on_timeout)
