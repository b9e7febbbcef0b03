"""Mistakes in a user's own plant or task code give one short message naming the function.

Covers the three mistakes a newcomer made (an ``observe`` of the wrong signature,
``@njit`` left off ``command``, a task without ``max_time``), each from Python (a
TypeError that is also a ValueError) and from the command line (exit status 2, at most
five lines, nothing written); and a kernel that numba fails to compile inside the
loop, named with numba's message shortened and its whole text kept on ``__cause__``.
"""

from __future__ import annotations

import importlib
import sys
import textwrap

import pytest

from sdql import cli
from sdql.errors import UserCodeError

# The double integrator of examples/, with one function replaced per case.
MODULE = textwrap.dedent(
    """
    from dataclasses import dataclass
    from typing import ClassVar

    from numba import njit

    from sdql.systems import PlantBase
    from sdql.tasks import BOUNDARY, GOAL, RUNNING, TaskBase, register_system


    @njit
    def push(state, u, params, out):
        out[0] = state[1]
        out[1] = u[0] / params[0]


    @dataclass(frozen=True)
    class Mass(PlantBase):
        mass: float = 1.0
        state_names: ClassVar[tuple] = ("x", "v")
        input_names: ClassVar[tuple] = ("force",)

        @property
        def derivative(self):
            return push


    @njit
    def reset(uniforms, tp, state, ctrl):
        state[0] = 2.0 * uniforms[0] - 1.0
        state[1] = 0.0


    @njit
    def observe(state, prev_state, ctrl, sample_time, tp, obs):
        obs[0] = state[0]
        obs[1] = state[1]


    @njit
    def command(action, state, ctrl, tp, u):
        u[0] = action - 1.0


    @njit
    def evaluate(state, tp):
        if abs(state[0]) > 2.0:
            return -10.0, BOUNDARY
        if abs(state[0]) < 0.1 and abs(state[1]) < 0.2:
            return 100.0, GOAL
        return 0.0, RUNNING

    {replace}

    @dataclass(frozen=True)
    class {task}(TaskBase):
        {fields}
        obs_names: ClassVar[tuple] = ("x", "v")
        n_actions: ClassVar[int] = 3
        n_uniforms: ClassVar[int] = 1

        @property
        def kernels(self):
            return reset, observe, command, evaluate


    KIND = register_system("{name}", Mass, {task})
    """
)

CASES = {
    # An observe that forgot prev_state, ctrl and sample_time.
    "observe": (
        "@njit\ndef observe(state, tp, obs):\n    obs[0] = state[0]\n    obs[1] = state[1]\n",
        "max_time: float = 5.0",
        ["observe", "observe(state, tp, obs)", "observe(state, prev_state, ctrl, sample_time"],
    ),
    # @njit left off command.
    "command": (
        "def command(action, state, ctrl, tp, u):\n    u[0] = action - 1.0\n",
        "max_time: float = 5.0",
        ["command", "not compiled", "@numba.njit"],
    ),
    # No max_time field.
    "max_time": ("", "start: float = 1.0", ["max_time", "time limit"]),
}


def _module(tmp_path, monkeypatch, case, replace, fields):
    name = f"usercode_{case}"
    task = f"Task{case.title().replace('_', '')}"
    text = MODULE.format(replace=replace, fields=fields, task=task, name=name)
    (tmp_path / f"{name}.py").write_text(text, "utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop(name, None)
    return importlib.import_module(name), name


def user_config(tmp_path, name: str) -> str:
    """A config of five episodes on the module ``name``'s kind; its path."""
    config = tmp_path / "mine.toml"
    config.write_text(
        textwrap.dedent(
            f"""
            name = "mine"
            [system]
            kind = "{name}:KIND"
            [learning]
            episodes = 5
            grid = {{ low = [-2.0, -2.0], high = [2.0, 2.0], bins = [5, 5] }}
            [sdql]
            sample_times = [0.1]
            """
        ),
        "utf-8",
    )
    return str(config)


def _learner(module):
    from sdql.learn import SDQL, QGrid

    return SDQL(
        module.Mass(),
        module.KIND.task(),
        QGrid((-2.0, -2.0), (2.0, 2.0), (5, 5)),
        sample_times=(0.1,),
    )


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_mistake_in_user_code_is_one_short_message_from_python(tmp_path, monkeypatch, case):
    replace, fields, words = CASES[case]
    module, _ = _module(tmp_path, monkeypatch, case, replace, fields)
    with pytest.raises(UserCodeError) as caught:
        _learner(module)
    message = str(caught.value)
    assert isinstance(caught.value, TypeError) and isinstance(caught.value, ValueError)
    assert len(message.splitlines()) <= 5
    for word in words:
        assert word in message


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_mistake_in_user_code_exits_2_in_a_few_lines_from_the_cli(
    tmp_path, monkeypatch, capsys, case
):
    replace, fields, words = CASES[case]
    _, name = _module(tmp_path, monkeypatch, case, replace, fields)
    out = tmp_path / "run"
    assert cli.main(["train", user_config(tmp_path, name), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sdql: error:") and len(err.splitlines()) <= 5
    assert words[0] in err
    assert not out.exists()  # nothing written


def test_a_kernel_numba_cannot_compile_in_the_loop_is_named(tmp_path, monkeypatch):
    # evaluate returns one number instead of (r_c, status): it compiles alone, and the
    # loop's ``r_c, status = evaluate(...)`` fails inside numba.
    replace = "@njit\ndef evaluate(state, tp):\n    return -abs(state[0])\n"
    module, _ = _module(tmp_path, monkeypatch, "evaluate", replace, "max_time: float = 5.0")
    learner = _learner(module)
    with pytest.raises(UserCodeError) as caught:
        learner.learn(1)
    message = str(caught.value)
    assert "evaluate" in message and "(r_c, status)" in message
    assert len(message.splitlines()) <= 5
    assert caught.value.__cause__ is not None  # numba's whole message, for --debug


def test_a_kernel_with_a_typing_error_is_named_with_numbas_message(tmp_path, monkeypatch):
    replace = (
        "@njit\ndef command(action, state, ctrl, tp, u):\n    u[0] = undefined_gain * action\n"
    )
    module, _ = _module(tmp_path, monkeypatch, "typing", replace, "max_time: float = 5.0")
    learner = _learner(module)
    with pytest.raises(UserCodeError) as caught:
        learner.learn(1)
    message = str(caught.value)
    assert "TaskTyping: its command kernel command does not compile" in message
    assert "undefined_gain" in message
    assert len(message.splitlines()) <= 5
