"""A task built from Python is the task a config builds: its kind's ``adapt`` runs in
the learner too, and the run folder's ``config.toml`` records the values the run used.

The case of a user's maglev plant, made small: the task's hold force, like the maglev's
equilibrium current, is a field the plant decides (``adapt``). Before, ``SDQL(plant,
Task(), ...)`` left it at 0, and every episode fell (0% success, no error), while the
same system from a config trained; and ``config.toml`` recorded the 0.
"""

from __future__ import annotations

import importlib
import json
import sys
import textwrap
import tomllib

import numpy as np
import pytest

from sdql import cli
from sdql.errors import UserCodeError

MODULE = textwrap.dedent(
    """
    import dataclasses
    from dataclasses import dataclass
    from typing import ClassVar

    from numba import njit

    from sdql.systems import PlantBase
    from sdql.tasks import BOUNDARY, RUNNING, TaskBase, register_system


    @njit
    def fall(state, u, params, out):
        out[0] = state[1]
        out[1] = u[0] / params[0] - params[1]


    @dataclass(frozen=True)
    class Weight(PlantBase):
        mass: float = 2.0
        gravity: float = 9.81
        state_names: ClassVar[tuple] = ("x", "v")
        input_names: ClassVar[tuple] = ("force",)

        @property
        def derivative(self):
            return fall


    @njit
    def reset(uniforms, tp, state, ctrl):
        state[0] = 0.4 * uniforms[0] - 0.2
        state[1] = 0.0


    @njit
    def observe(state, prev_state, ctrl, sample_time, tp, obs):
        obs[0] = state[0]
        obs[1] = state[1]


    @njit
    def command(action, state, ctrl, tp, u):
        u[0] = tp[1] + (action - 1.0) * tp[2]  # the hold force, plus or minus a step


    @njit
    def evaluate(state, tp):
        if abs(state[0]) > 1.0:
            return -10.0, BOUNDARY
        return 1.0, RUNNING


    @dataclass(frozen=True)
    class Hold(TaskBase):
        max_time: float = 2.0
        hold_force: float = 0.0  # filled in from the plant: mass * gravity
        step: float = 4.0
        obs_names: ClassVar[tuple] = ("x", "v")
        n_actions: ClassVar[int] = 3
        n_uniforms: ClassVar[int] = 1
        success_on_timeout: ClassVar[bool] = True

        @property
        def kernels(self):
            return reset, observe, command, evaluate


    def hold_for(task, plant):
        return dataclasses.replace(task, hold_force=plant.mass * plant.gravity)


    KIND = register_system("{name}", Weight, Hold, adapt=hold_for)
    """
)

GRID = {"low": [-1.0, -3.0], "high": [1.0, 3.0], "bins": [9, 9]}
SETTINGS = {"sample_times": (0.1,), "alpha": 0.2, "gamma": 0.95, "epsilon": 0.1, "seed": 3}


def _module(tmp_path, monkeypatch, name="onepath", text=MODULE):
    (tmp_path / f"{name}.py").write_text(text.replace("{name}", name), "utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop(name, None)
    return importlib.import_module(name)


def _config(tmp_path, name="onepath", episodes=300):
    path = tmp_path / "hold.toml"
    path.write_text(
        textwrap.dedent(
            f"""
            name = "hold"
            [system]
            kind = "{name}:KIND"
            [learning]
            episodes = {episodes}
            alpha = 0.2
            gamma = 0.95
            epsilon = 0.1
            grid = {{ low = {GRID["low"]}, high = {GRID["high"]}, bins = {GRID["bins"]} }}
            [sdql]
            sample_times = [0.1]
            [run]
            seed = 3
            [evaluation]
            episodes = 50
            """
        ),
        "utf-8",
    )
    return str(path)


def _python_learner(module):
    from sdql.learn import SDQL, QGrid

    grid = QGrid(tuple(GRID["low"]), tuple(GRID["high"]), tuple(GRID["bins"]))
    return SDQL(module.Weight(), module.Hold(), grid, **SETTINGS)


def test_a_task_built_from_python_is_adapted_as_a_config_adapts_it(tmp_path, monkeypatch):
    module = _module(tmp_path, monkeypatch)
    learner = _python_learner(module)
    assert learner.task.hold_force == pytest.approx(2.0 * 9.81)
    learner.learn(300)
    assert learner.evaluate(50).success_rate > 0.5  # unadapted, every episode fell


def test_python_and_the_cli_learn_the_same_for_the_same_seed(tmp_path, monkeypatch):
    module = _module(tmp_path, monkeypatch)
    learner = _python_learner(module).learn(300)
    out = tmp_path / "run"
    assert cli.main(["train", _config(tmp_path), "--out", str(out)]) == 0
    from sdql.experiments import runner

    loaded, _ = runner.load_run(out)
    assert np.array_equal(loaded.q_table_, learner.q_table_)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["evaluation"]["best"]["success_rate"] == learner.evaluate(50).success_rate


def test_the_saved_config_records_the_value_the_run_used(tmp_path, monkeypatch):
    _module(tmp_path, monkeypatch)
    out = tmp_path / "run"
    assert cli.main(["train", _config(tmp_path, episodes=5), "--out", str(out), "--no-eval"]) == 0
    saved = tomllib.loads((out / "config.toml").read_text())
    assert saved["task"]["hold_force"] == pytest.approx(2.0 * 9.81)
    # The saved config builds the same task, and resuming from it is accepted.
    assert cli.main(["train", _config(tmp_path, episodes=10), "--out", str(out), "--resume"]) == 0


def test_an_adapt_that_is_not_a_function_of_the_plant_is_refused(tmp_path, monkeypatch):
    growing = MODULE.replace(
        "hold_force=plant.mass * plant.gravity", "hold_force=task.hold_force + plant.mass"
    )
    module = _module(tmp_path, monkeypatch, "growing", growing)
    with pytest.raises(UserCodeError) as caught:
        _python_learner(module)
    message = str(caught.value)
    assert "\n" not in message and "changes a task it has already adapted" in message
