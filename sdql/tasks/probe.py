"""A dry run of a plant's and a task's kernels, in Python, on arrays that check every index.

Compiled code checks no index: a ``reset`` that reads ``uniforms[1]`` of one draw reads
whatever memory follows the array, and the run goes on, with a start distribution
nobody wrote. Before anything compiles, :func:`probe` calls the Python function behind
each kernel (its ``py_func``) once, in the order the loop calls them, on arrays of
exactly the lengths the loop gives (``reset`` several times, on different draws): each
array refuses an index past its end with the array's name, its length and the index,
which :func:`probe` turns into a one-line :class:`~sdql.errors.UserCodeError` naming the
kernel. A ``reset`` whose different draws all give the same start is warned about
(:class:`~sdql.errors.UserCodeWarning`): its start distribution ignores its draws.

What a Python run cannot follow it leaves alone: a kernel that fails in Python for
another reason (a numba-only construct) ends the probe, and the compiled path reports
its own errors; the functions a kernel calls are compiled, so their indexing is not
checked (only what the kernel itself indexes).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from sdql.errors import UserCodeError, UserCodeWarning

#: Draws of ``reset`` the probe makes (and compares, for the warning).
DRAWS = 8
#: Task classes warned about already.
_WARNED: set[type] = set()


class PastTheEnd(IndexError):
    """An index past the end of one of the arrays the loop passes a kernel."""


class Guarded(np.ndarray):
    """A 1-D float64 array that names itself when indexed past its end."""

    label: str

    def __new__(cls, label: str, values: np.ndarray) -> Guarded:
        array = np.array(values, dtype=np.float64).view(cls)
        array.label = label
        return array

    def __array_finalize__(self, obj: Any) -> None:
        self.label = getattr(obj, "label", "array")

    def _check(self, index: Any) -> None:
        for i in index if isinstance(index, tuple) else (index,):
            if isinstance(i, (int, np.integer)) and not isinstance(i, bool):
                n = self.shape[0]
                if not -n <= int(i) < n:
                    entries = "1 entry" if n == 1 else f"{n} entries"
                    raise PastTheEnd(f"{self.label}[{int(i)}], past its end ({entries})")

    def __getitem__(self, index: Any) -> Any:
        self._check(index)
        return super().__getitem__(index)

    def __setitem__(self, index: Any, value: Any) -> None:
        self._check(index)
        super().__setitem__(index, value)


def _run(owner: str, role: str, fn: Any, args: tuple[Any, ...]) -> bool:
    """Call ``fn``'s Python function; False if it cannot run in Python (the probe stops)."""
    py_func = getattr(fn, "py_func", None)
    if py_func is None:
        return False
    try:
        # Compiled integer arithmetic wraps and float arithmetic makes inf silently;
        # numpy's scalars warn about both, which says nothing about the kernel here.
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            py_func(*args)
    except PastTheEnd as error:
        raise UserCodeError(
            f"{owner}: its {role} kernel {fn.__name__} indexes {error}; the compiled loop "
            "would read or write memory that is not the array's"
        ) from None
    except Exception:  # numba-only code, or arithmetic Python refuses: compiled decides
        return False
    return True


def probe(plant: Any, task: Any, sample_time: float, seed: int = 0) -> None:
    """Run the kernels of ``plant`` and ``task`` once in Python (see the module docstring).

    Raises :class:`~sdql.errors.UserCodeError` for an index past an array's end, and
    warns when every draw of ``reset`` gives the same start.
    """
    reset, observe, command, evaluate = task.kernels
    owner = type(task).__name__
    n_states = len(plant.state_names)
    n_uniforms = int(task.n_uniforms)
    # The loop's arrays and their lengths (the controller memory is never empty).
    tp = Guarded("tp", task.as_array())
    params = Guarded("params", plant.as_array())

    def fresh(label: str, n: int) -> Guarded:
        return Guarded(label, np.zeros(n))

    draws = np.random.default_rng(seed).random((DRAWS, n_uniforms))
    starts = []
    state = ctrl = None
    for row in draws:
        state, ctrl = fresh("state", n_states), fresh("ctrl", max(int(task.n_ctrl), 1))
        if not _run(owner, "reset", reset, (Guarded("uniforms", row), tp, state, ctrl)):
            return
        starts.append(np.concatenate([np.asarray(state), np.asarray(ctrl)]))
    assert state is not None and ctrl is not None
    same = all(np.array_equal(starts[0], s, equal_nan=True) for s in starts)
    if n_uniforms > 0 and same and type(task) not in _WARNED:
        _WARNED.add(type(task))  # once per task class and process: the checks run often
        warnings.warn(
            f"{owner}: its reset kernel {reset.__name__} gives the same start for {DRAWS} "
            f"different draws of its {'uniform' if n_uniforms == 1 else f'{n_uniforms} uniforms'}: "
            "its start distribution does not depend on them",
            UserCodeWarning,
            stacklevel=2,
        )
    prev_state = Guarded("prev_state", np.asarray(state))
    obs = fresh("obs", len(task.obs_names))
    if not _run(owner, "observe", observe, (state, prev_state, ctrl, sample_time, tp, obs)):
        return
    inputs = len(plant.input_names)
    for action in range(int(task.n_actions)):
        u = fresh("u", inputs)
        moved = Guarded("state", np.asarray(state))
        if not _run(owner, "command", command, (action, moved, Guarded("ctrl", ctrl), tp, u)):
            return
    if not hasattr(plant, "hold_bindings"):  # a discrete-time twin brings its own hold
        out = fresh("out", n_states)
        arguments = (Guarded("state", np.asarray(state)), u, params, out)
        if not _run(type(plant).__name__, "derivative", plant.derivative, arguments):
            return
    _run(owner, "evaluate", evaluate, (Guarded("state", np.asarray(state)), tp))
