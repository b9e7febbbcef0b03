"""The settings schema (``sdql.settings``) and what derives from it.

Each setting is written once; these tests check that the learners' signatures,
defaults, checks and saved parameters, the config validation and its messages,
``sdql config show`` and the frozen-policy learner all follow from it, so that a
setting added to the schema reaches every one of them with no other edit. No test
here trains: building and validating compile nothing.
"""

from __future__ import annotations

import dataclasses
import inspect

import gymnasium as gym
import numpy as np
import pytest

from sdql import settings
from sdql.errors import ConfigError
from sdql.experiments import config as cfg
from sdql.learn import SDQL, QGrid
from sdql.learn import streams as seed_streams
from sdql.learn.gym_loop import GymSDQL
from sdql.learn.selection import SELECTIONS, Workable
from sdql.systems import PlanarRobotParams
from sdql.tasks import PlanarGoalTask

PLANT = PlanarRobotParams(tau=0.01)
TASK = PlanarGoalTask(step=5.0, goal=(0.0, 0.0))
GRID = QGrid((-10.0, -10.0), (10.0, 10.0), (5, 5))
CARTPOLE_GRID = QGrid((-2.4, -1.0, -0.21, -2.0), (2.4, 1.0, 0.21, 2.0), (2, 2, 9, 13))
LEARNERS = [SDQL, GymSDQL]


def every_setting():
    sections = {**settings.SECTIONS, **settings.GYMNASIUM_SECTIONS}
    for section, cls in sections.items():
        for key, spec in settings.settings(cls).items():
            yield section, key, spec


# ------------------------------------------------------------------ the schema
def test_every_setting_has_a_default_a_check_and_help():
    for section, key, spec in every_setting():
        assert spec.help, f"{section}.{key} has no help"
        assert callable(spec.check) and spec.check.describe(), f"{section}.{key}"
        assert spec.learners in (settings.COMMON, settings.COMPILED, settings.GYM, settings.NETWORK)
        if spec.default is not None:  # None means "left out" (or required)
            spec.check(f"{section}.{key}", spec.default)


def test_each_section_is_a_frozen_dataclass():
    for cls in {**settings.SECTIONS, **settings.GYMNASIUM_SECTIONS}.values():
        instance = cls()
        field = dataclasses.fields(cls)[0].name
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(instance, field, None)


def test_config_keys_and_arguments_map_one_to_one():
    arguments = [spec.argument for _, _, spec in every_setting() if spec.argument]
    assert len(arguments) == len(set(arguments))
    for section, key, spec in every_setting():
        if spec.argument:
            assert settings.config_key(spec.argument) == f"{section}.{key}"
    assert settings.config_key("sample_times[3]") == "sdql.sample_times[3]"
    assert settings.config_key("grid.bins[1]") == "learning.grid.bins[1]"


# ------------------------------------------------------- learners from the schema
@pytest.mark.parametrize("learner", LEARNERS)
def test_learner_signature_defaults_agree_with_the_schema(learner):
    parameters = inspect.signature(learner).parameters
    specs = settings.learner_settings(learner.settings_groups)
    assert specs, "the learner takes no schema settings"
    for argument, spec in specs.items():
        if argument == "grid":  # positional; GymSDQL's None reads a discrete space's grid
            default = None if learner is GymSDQL else inspect.Parameter.empty
            assert parameters["grid"].default is default
            continue
        assert argument in parameters, f"{learner.__name__} lacks {argument}"
        assert parameters[argument].default == settings.argument_default(spec), argument
        assert parameters[argument].kind is inspect.Parameter.KEYWORD_ONLY


def test_workable_defaults_agree_with_the_schema():
    # Workable lives in sdql.learn.selection with its own defaults; they must be the
    # schema's (the config builds it from sdql.success_target, ... and learning.episodes).
    defaults = {f.name: f.default for f in dataclasses.fields(Workable)}
    for section, key, spec in every_setting():
        if spec.argument and spec.argument.startswith("selection."):
            part = spec.argument.split(".", 1)[1]
            if part != "probe_episodes":  # a run's episodes, not a search default
                assert defaults[part] == spec.default, f"{section}.{key}"
    assert settings.SELECTIONS == SELECTIONS


def test_schema_defaults_build_the_default_learner():
    learner = SDQL(PLANT, TASK, GRID)
    for argument, spec in settings.learner_settings(SDQL.settings_groups).items():
        if argument in ("grid", "epsilon", "epsilon_sample_time", "sample_times"):
            continue
        assert getattr(learner, argument) == settings.argument_default(spec), argument
    assert learner.sample_times == (0.01,)
    assert learner.epsilon(0) == 0.1 and learner.epsilon_sample_time(0) == 0.7


def test_unknown_keyword_is_a_type_error():
    with pytest.raises(TypeError, match="colour"):
        SDQL(PLANT, TASK, GRID, colour=3)
    # Settings are keyword-only: a fourth positional argument is refused, not bound to
    # whatever parameter happens to come next.
    with pytest.raises(TypeError, match="positional"):
        SDQL(PLANT, TASK, GRID, (0.05,))


@pytest.mark.parametrize(
    ("argument", "value", "key"),
    [
        ("alpha", 1.5, "learning.alpha"),
        ("gamma", 1.0, "learning.gamma"),
        ("share", "all", "sdql.share"),
        ("value_return", "median", "sdql.value_return"),
        ("sample_time_width", -1.0, "sdql.sample_time_width"),
        ("record_curves", 1, "learning.record_curves"),
        ("alpha_sample_time", 0.0, "sdql.alpha"),
        ("hold", "zoh", "learning.hold"),
    ],
)
def test_one_check_two_audiences(argument, value, key):
    """The Python API names the argument; a config names its key; same check, no rewriting."""
    with pytest.raises(ValueError) as python:
        SDQL(PLANT, TASK, GRID, **{argument: value})
    assert str(python.value).startswith(f"{argument} must"), python.value
    section, name = key.split(".")
    raw = cfg.load_raw("planar-robot-coarse")
    raw.setdefault(section, {})[name] = value
    with pytest.raises(ConfigError) as config:
        cfg.resolve(raw)
    assert str(config.value).startswith(f"{key} must"), config.value
    # The rest of the message (what is allowed, what was given) is the same text.
    assert str(python.value)[len(argument) :] == str(config.value)[len(key) :]


# ---------------------------------------------------------------- persistence
@pytest.mark.parametrize("learner", LEARNERS)
def test_get_params_holds_every_argument_but_the_exclusions(learner):
    if learner is SDQL:
        made = SDQL(PLANT, TASK, GRID, share="knn", value_return="total", sample_time_width=0.5)
    else:
        made = GymSDQL(gym.make("CartPole-v1"), CARTPOLE_GRID, sample_times=(0.02, 0.04))
    names = [n for n in inspect.signature(learner).parameters if n not in learner._unsaved_params]
    params = made.get_params()
    assert set(names) <= set(params)
    assert set(params) - set(names) <= {"env"}  # GymSDQL saves its env as a spec
    rebuilt = learner.from_params(params)
    assert rebuilt.get_params() == params


def test_every_learned_attribute_is_saved(tmp_path):
    learner = SDQL(PLANT, TASK, GRID)
    learner.extra_table_ = np.arange(3.0)  # a new learned array needs no edit to be saved
    arrays = learner.state_arrays()
    assert np.array_equal(arrays["extra_table"], np.arange(3.0))
    for name in ("q_table", "v_sample_time", "rng_state", "counters", "dynamics_values"):
        assert name in arrays
    assert "compile_time_s" not in arrays  # excluded: this process's compile time
    learner.save(tmp_path / "c.npz")
    loaded = SDQL.load(tmp_path / "c.npz")
    assert loaded.get_params() == learner.get_params()


# ------------------------------------------------------------ config building
def test_validation_builds_no_learner(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("validation built a learner or an environment")

    monkeypatch.setattr(SDQL, "__init__", refuse)
    monkeypatch.setattr(GymSDQL, "__init__", refuse)
    monkeypatch.setattr(gym, "make", refuse)
    for name in cfg.builtin_names():
        cfg.load(name)


def test_a_frozen_policy_keeps_every_setting_of_its_config(tmp_path):
    """dynamics.policy = RUN: the learner takes the run's T, shaping and Q slice, and
    acts greedily; every other setting of its config is kept."""
    settings_here = [
        "sdql.share=knn",
        "sdql.sample_time_width=0.05",
        "sdql.value_return=total",
        "sdql.alpha=0.3",
        "learning.record_curves=false",
        "learning.memory_budget_mb=512",
        "learning.k=2",
        "learning.alpha=0.2",
        "learning.h=0.005",
        "run.seed=7",
        "dynamics.noise=0.01",
    ]
    run = tmp_path / "run"
    run.mkdir()
    trained = cfg.build_learner(cfg.load("robot-sdql", ["learning.k=2"]))
    trained.v_sample_time_[3] = 1.0  # its best T: 0.04 s
    trained.q_table_[3] = 5.0
    trained.save(run / "checkpoint.npz")
    plain = cfg.build_learner(cfg.load("robot-fodl-tau0.2", settings_here))
    frozen = cfg.build_learner(
        cfg.load("robot-fodl-tau0.2", [*settings_here, f"dynamics.policy={run}"])
    )
    a, b = plain.get_params(), frozen.get_params()
    taken_from_the_run = {"sample_times", "shaping", "shaping_form"}
    greedy = {"epsilon", "epsilon_sample_time", "learn_policy"}
    assert {k for k in a if a[k] != b[k]} <= taken_from_the_run | greedy
    assert b["sample_times"] == [0.04] and b["learn_policy"] is False
    assert b["epsilon"] == 0.0 and b["epsilon_sample_time"] == 0.0
    for key in ("share", "sample_time_width", "value_return", "alpha_sample_time", "record_curves"):
        assert b[key] == a[key] != settings.argument_default(
            settings.learner_settings(SDQL.settings_groups)[key]
        ), key
    assert np.all(frozen.q_table_[0] == 5.0) and frozen.v_sample_time_[0] == 1.0


def test_config_show_explains_every_setting(capsys):
    from sdql.cli import main

    for name in ("pendulum-constant", "cartpole-v1", "robot-fodl-tau0.2"):
        assert main(["config", "show", name]) == 0
        out = capsys.readouterr().out
        resolved = cfg.load(name)
        gymnasium = resolved["system"]["kind"] == "gymnasium"
        for section, key, spec in every_setting():
            if section not in resolved or (section in ("system", "task") and not gymnasium):
                continue
            assert f"#   {key} = " in out and settings.describe(spec) in out, (name, key)


def test_seed_streams_are_registered_once():
    numbers = {s.number for s in seed_streams.STREAMS.values()}
    # ENVIRONMENT shares DYNAMICS' child on purpose (a GymSDQL has no dynamics); every
    # other stream has a child of its own.
    assert len(numbers) == len(seed_streams.STREAMS) - 1
    assert seed_streams.ENVIRONMENT.number == seed_streams.DYNAMICS.number
    import inspect

    from sdql.learn.selection import search

    # The checks draw from the registry's stream, not a number of their own.
    assert "streams.CHECKS.number" in inspect.getsource(search)
