"""Building what a resolved config describes: plant, task, environment and learner.

:func:`learner_arguments` reads a learner's arguments off the schema
(:mod:`sdql.settings`): every setting with an ``argument`` goes to it, composite ones
(``grid.k``, ``selection.target``, ``dynamics.alpha``) into the object they are part
of. :func:`build_learner` builds the learner once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sdql import settings
from sdql.envs import spaces
from sdql.envs import success as success_rules
from sdql.errors import ConfigError
from sdql.learn import checkpoint
from sdql.learn.dynamics import DynamicsLearning
from sdql.learn.qtable import QGrid, check_grid
from sdql.learn.sdql import SDQL
from sdql.learn.selection import AutoCost, AutoRange, Workable
from sdql.tasks.kinds import import_env_module
from sdql.tasks.kinds import lookup as lookup_kind


def is_gymnasium(config: dict[str, Any]) -> bool:
    """Whether a resolved config runs a Gymnasium environment (``GymSDQL``)."""
    return bool(config["system"]["kind"] == "gymnasium")


def make_env(config: dict[str, Any], network: bool = False) -> Any:
    """The Gymnasium environment of a resolved ``kind = "gymnasium"`` config, with its
    success rule, its actions binned and its observation as the Q grid reads it (with
    ``network``, as the network reads it: a Box of any shape flattened)."""
    import gymnasium as gym

    system, task = config["system"], config["task"]
    import_env_module(system["id"])
    try:
        env = gym.make(system["id"], **system["kwargs"])
    except gym.error.DependencyNotInstalled as error:
        if "Box2D" in str(error):
            raise ConfigError(
                f"system.id {system['id']!r} needs Box2D, which is not installed: "
                'pip install "gymnasium[box2d]" (not a dependency of sdql)'
            ) from None
        raise ConfigError(f"system.id {system['id']!r}: {error}") from None
    except gym.error.Error as error:
        raise ConfigError(f"system.id {system['id']!r}: {error}") from None
    except TypeError as error:
        raise ConfigError(f"system.kwargs do not fit {system['id']}: {error}") from None
    try:
        success_rules.check_time_limit(env)
        if network:
            from sdql.learn.network.copies import adapt as network_adapt

            env = network_adapt(env, system["action_bins"])
        else:
            env = spaces.adapt(env, system["action_bins"])
        rule = task["success"]
        threshold = task.get(success_rules.THRESHOLD_KEYS.get(rule, ""))
        return success_rules.with_rule(env, rule, threshold)
    except ValueError as error:
        raise ConfigError(str(error)) from None


def stated(config: dict[str, Any], learner: Any) -> dict[str, Any]:
    """``config`` with what it left to its system written in, as the learner built from
    it took it: the task's values as the run uses them (a field the plant filled in
    through its kind's ``adapt``, such as an equilibrium input), and for a Gymnasium
    environment the exact grid of a discrete observation and the rule
    ``task.success = "auto"`` chose."""
    if not is_gymnasium(config):
        return _task_as_used(config, learner.task)
    config = {**config, "learning": dict(config["learning"]), "task": dict(config["task"])}
    if config["system"]["compiled"]:  # a twin states its own rule
        config["task"]["success"] = learner.task.success_rule
        return config
    if config["learning"]["grid"] is None:
        grid = learner.grid
        config["learning"]["grid"] = {
            "low": list(grid.low),
            "high": list(grid.high),
            "bins": list(grid.bins),
        }
    task = config["task"]
    if task["success"] == "auto":
        layer = learner.env
        while not isinstance(layer, success_rules.SuccessRule) and hasattr(layer, "env"):
            layer = layer.env
        if isinstance(layer, success_rules.SuccessRule):
            task["success"] = layer.rule
            if layer.rule in success_rules.THRESHOLD_KEYS:
                task[success_rules.THRESHOLD_KEYS[layer.rule]] = layer.threshold
        else:  # a SampledDataEnv, whose task reports info["success"]
            task["success"] = "info"
    return config


def unstated(stored: dict[str, Any], config: dict[str, Any]) -> dict[str, Any]:
    """A run's ``stored`` config with what :func:`stated` wrote in for a Gymnasium
    environment put back as ``config`` leaves it (``task.success = "auto"`` and its
    threshold, a grid left out): to compare a planned run with a finished one before
    any learner is built. Resuming compares the stated configs themselves."""
    if not is_gymnasium(config):
        return stored
    stored = {**stored, "learning": dict(stored["learning"]), "task": dict(stored["task"])}
    if config["learning"].get("grid") is None:
        stored["learning"]["grid"] = config["learning"].get("grid")
    if config["task"].get("success") == "auto":
        stored["task"]["success"] = "auto"
        for key in success_rules.THRESHOLD_KEYS.values():
            if key in config["task"]:
                stored["task"][key] = config["task"][key]
            else:
                stored["task"].pop(key, None)
    return stored


def _plain(value: Any) -> Any:
    """A task field as TOML holds it: tuples and arrays as lists, all the way down."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def _task_as_used(config: dict[str, Any], task: Any) -> dict[str, Any]:
    """``config`` with each ``[task]`` value replaced by the task's own where they differ."""
    given = config.get("task", {})
    used = {}
    for key, value in given.items():
        if not hasattr(task, key):
            continue
        actual = _plain(getattr(task, key))
        if actual != value:
            used[key] = actual
    return {**config, "task": {**given, **used}} if used else config


def build_plant_task(config: dict[str, Any]) -> tuple[Any, Any]:
    """The plant and task dataclasses of a resolved config."""
    system = dict(config["system"])
    kind = lookup_kind(system.pop("kind"))
    plant_cls, task_cls = kind.plant, kind.task
    try:
        plant = plant_cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in system.items()})
    except ValueError as error:
        raise ConfigError(f"system.{error}") from None
    task = task_cls(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in config["task"].items()}
    )
    task = kind.build_task(task, plant)
    return plant, task


def _sections(config: dict[str, Any]) -> dict[str, type]:
    sections = dict(settings.SECTIONS)
    if is_gymnasium(config):
        sections.update(settings.GYMNASIUM_SECTIONS)
    return {name: cls for name, cls in sections.items() if name in config}


def learner_arguments(config: dict[str, Any], groups: tuple[str, ...]) -> dict[str, Any]:
    """``{argument: value}`` of a learner taking the settings of ``groups``, read off a
    resolved config through the schema (values already checked)."""
    arguments: dict[str, Any] = {}
    parts: dict[str, dict[str, Any]] = {"grid": {}, "selection": {}, "dynamics": {}}
    parts["decision_cost"] = {}
    for section, cls in _sections(config).items():
        for key, spec in settings.settings(cls).items():
            if spec.argument is None:
                continue
            value = config[section][key]
            if spec.to_argument is not None:
                value = spec.to_argument(value)
            head, _, part = spec.argument.partition(".")
            if part:
                parts[head][part] = value
            elif spec.learners in groups:
                arguments[head] = value
    arguments["grid"] = grid_of(arguments["grid"], parts["grid"])
    if arguments["selection"] == "workable":
        auto = config["sdql"]["sample_times"] == settings.AUTO
        arguments["selection"] = Workable(**parts["selection"], auto=auto)
    if arguments.get("decision_cost") == settings.AUTO:
        arguments["decision_cost"] = AutoCost.from_parts(parts["selection"], parts["decision_cost"])
    if settings.COMPILED in groups and "dynamics" in config:
        arguments["dynamics"] = DynamicsLearning.from_config(config["dynamics"])
        arguments["learn_policy"] = not config["dynamics"]["policy"]
    return arguments


def auto_candidates(
    config: dict[str, Any],
    low: float | None,
    limit: float | None,
    limit_name: str,
    step: float | None,
) -> tuple[float, ...]:
    """The lattice of ``sdql.sample_times = "auto"`` (see :class:`AutoRange`), between
    ``sample_time_low`` and ``sample_time_high`` or their defaults: ``low`` and the
    episode's time limit ``limit`` (named ``limit_name`` in messages); ``step`` rounds
    the lattice to whole environment steps."""
    sdql = config["sdql"]
    if sdql["sample_time_low"] is not None:
        low = sdql["sample_time_low"]
    if low is None:
        raise ConfigError("sdql.sample_time_low must be given: this system has no step")
    high = sdql["sample_time_high"]
    if high is None:
        if limit is None:
            raise ConfigError(
                "sdql.sample_time_high must be given: this environment has no time limit"
            )
        high = limit
    if limit is not None and high > limit * (1 + 1e-9):
        raise ConfigError(
            f"sdql.sample_time_high = {high:g} s is longer than the task's time limit "
            f"{limit_name} = {limit:g} s"
        )
    try:
        return AutoRange(low, high, sdql["sample_time_tolerance"], step).candidates()
    except ValueError as error:
        raise ConfigError(str(error)) from None


def plant_candidates(config: dict[str, Any], plant: Any, task: Any) -> Any:
    """``sdql.sample_times`` of a built-in plant's config as a learner takes them: the
    list, or the ``"auto"`` lattice from ``learning.h`` or 0.1 / the plant's fastest
    rate (whichever is larger) up to ``task.max_time``."""
    if config["sdql"]["sample_times"] != settings.AUTO:
        return tuple(config["sdql"]["sample_times"])
    rate = getattr(plant, "fastest_rate", None)
    h = config["learning"]["h"]
    low = h if rate is None else max(h, 0.1 / rate)
    return auto_candidates(config, low, float(task.max_time), "task.max_time", None)


def grid_of(
    table: dict[str, Any], parts: dict[str, Any], name: settings.Namer = settings.config_key
) -> QGrid:
    """The QGrid of ``learning.grid`` (low, high, bins) and its other parts (k, widths),
    checked with messages naming config keys."""
    low, high, bins = (tuple(table[key]) for key in ("low", "high", "bins"))
    values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in parts.items()}
    check_grid(low, high, bins, name=name, **values)
    return QGrid(low, high, bins, **values)


def build_learner(config: dict[str, Any]) -> Any:
    """An untrained learner from a resolved config: :class:`~sdql.learn.SDQL` for a
    built-in plant, :class:`~sdql.learn.GymSDQL` for ``system.kind = "gymnasium"``.

    The config is already checked (:func:`~.validation.resolve`); what needs the
    environment is checked here, naming config keys, before the learner is built once.
    """
    if "network" in config:
        return network_learner(config)
    if is_gymnasium(config) and config["system"]["compiled"]:
        return _twin_learner(config)
    if is_gymnasium(config):
        from sdql.learn.gym_loop import GymSDQL, env_step, time_limit

        env = make_env(config)
        try:
            table = spaces.grid_for(spaces.layout_of(env), config["learning"]["grid"])
        except ValueError as error:
            raise ConfigError(str(error)) from None
        config = {**config, "learning": {**config["learning"], "grid": table}}
        arguments = learner_arguments(config, GymSDQL.settings_groups)
        if config["sdql"]["sample_times"] == settings.AUTO:  # holds of whole env steps
            inner_dt = config["system"]["inner_dt"]
            step = env_step(env, inner_dt)
            limit_name = "max_episode_steps × inner_dt"
            arguments["sample_times"] = auto_candidates(
                config, step, time_limit(env, inner_dt), limit_name, step
            )
        # The config's success rule is applied by the env make_env wrapped, which
        # reports it in info["success"].
        arguments["success"] = "info"
        try:
            GymSDQL.check_settings(env, arguments, settings.config_key)
        except ValueError as error:
            raise ConfigError(str(error)) from None
        grid = arguments.pop("grid")
        return GymSDQL(env, grid, **arguments)
    plant, task = build_plant_task(config)
    policy = config.get("dynamics", {}).get("policy", "")
    trained = None
    if policy:
        trained = _trained_run(Path(policy))
        config = with_frozen_policy(config, trained)
    arguments = learner_arguments(config, SDQL.settings_groups)
    arguments["sample_times"] = plant_candidates(config, plant, task)
    grid = arguments.pop("grid")
    if trained is not None:
        check_policy_fits(Path(policy), trained.grid, trained.task.n_actions, grid, task)
    learner = SDQL(plant, task, grid, **arguments)
    if trained is not None:
        best = trained.sample_time_index(None)
        learner.q_table_[0] = trained.q_table_[best]
        learner.v_sample_time_[0] = trained.v_sample_time_[best]
    return learner


def _twin_learner(config: dict[str, Any]) -> SDQL:
    """The SDQL of ``system.compiled = true``: the environment's compiled twin
    (:mod:`sdql.envs.twins`), its steps the integration step ``h`` and the holds whole
    multiples of them, checked here with messages naming config keys."""
    from sdql.envs import twins
    from sdql.learn.gym_loop import _inner_steps

    system, task_config = config["system"], config["task"]
    try:
        twins.check_version()
        if system["action_bins"] is not None:
            raise ValueError("system.action_bins: a compiled twin's actions are discrete already")
        plant, task, step = twins.twin(system["id"], system["kwargs"], system["inner_dt"])
        rule = task_config["success"]
        if rule not in ("auto", task.success_rule):
            raise ValueError(
                f"task.success = {rule!r} has no compiled twin: the twin of {system['id']} "
                f"states success as {task.success_rule!r}; set system.compiled = false for "
                "another rule"
            )
    except ValueError as error:
        raise ConfigError(str(error)) from None
    if config["learning"]["grid"] is None:
        raise ConfigError(
            "learning.grid is required: a table of low, high and bins per observation "
            f"dimension ({', '.join(task.obs_names)})"
        )
    arguments = learner_arguments(config, SDQL.settings_groups)
    arguments["h"] = step  # one step of the environment
    if config["sdql"]["sample_times"] == settings.AUTO:
        limit_name = "max_episode_steps × inner_dt"
        arguments["sample_times"] = auto_candidates(
            config, step, float(task.max_time), limit_name, step
        )
    try:
        for i, sample_time in enumerate(arguments["sample_times"]):
            _inner_steps(sample_time, step, f"sdql.sample_times[{i}]")
        SDQL.check_settings(plant, task, arguments, name=settings.config_key)
    except ValueError as error:
        raise ConfigError(str(error)) from None
    grid = arguments.pop("grid")
    return SDQL(plant, task, grid, **arguments)


def network_parts(config: dict[str, Any]) -> tuple[Any, Any, dict[str, Any]]:
    """The plant, task and learner arguments of a ``[network]`` config, checked, naming
    config keys: a built-in plant or a compiled twin (``system.compiled = true``). For a
    Python Gymnasium environment, only what needs no environment is checked, and the
    plant and task are None: :func:`gym_network_parts` makes it and checks the rest."""
    from sdql.learn.network.learner import NetworkSDQL

    if "dynamics" in config:
        raise ConfigError("[dynamics] does not run on [network] yet; leave one of them out")
    if is_gymnasium(config) and not config["system"]["compiled"]:
        # What needs the environment (its spaces, its step) is checked when it is made
        # (gym_network_parts), as for the table: validation makes none.
        if config["learning"]["grid"] is not None:
            learner_arguments(config, (settings.COMMON,))  # the grid's own checks
        network, sdql = config["network"], config["sdql"]
        values = {
            **{k: network[k] for k in ("hidden", "gradient_steps", "batch_size", "buffer_size")},
            "share": sdql["share"],
            "selection": sdql["selection"],
            "decision_cost": sdql["decision_cost"],
        }
        try:
            NetworkSDQL.check_network_values(values, settings.config_key)
        except ValueError as error:
            raise ConfigError(str(error)) from None
        return None, None, values
    arguments = learner_arguments(config, NetworkSDQL.settings_groups)
    if is_gymnasium(config):
        from sdql.envs import twins

        try:
            twins.check_version()
            plant, task, step = twins.twin(
                config["system"]["id"], config["system"]["kwargs"], config["system"]["inner_dt"]
            )
        except ValueError as error:
            raise ConfigError(str(error)) from None
        arguments["h"] = step
        if config["sdql"]["sample_times"] == settings.AUTO:
            arguments["sample_times"] = auto_candidates(
                config, step, float(task.max_time), "max_episode_steps × inner_dt", step
            )
    else:
        plant, task = build_plant_task(config)
        arguments["sample_times"] = plant_candidates(config, plant, task)
    try:
        NetworkSDQL.check_settings(plant, task, arguments, settings.config_key)
    except ValueError as error:
        raise ConfigError(str(error)) from None
    return plant, task, arguments


def gym_network_parts(config: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    """The environment and learner arguments of a ``[network]`` config on a Python
    Gymnasium environment, checked, naming config keys. ``learning.grid`` left out
    scales the input by the observation space's bounds, when they are finite."""
    from sdql.learn.gym_loop import env_step, time_limit
    from sdql.learn.network.gym_learner import GymNetworkSDQL, scale_of

    env = make_env(config, network=True)
    learning = dict(config["learning"])
    if learning["grid"] is None:
        try:
            scale = scale_of(env, "learning.grid")
        except ValueError as error:
            raise ConfigError(str(error)) from None
        learning["grid"] = {
            "low": list(scale.low),
            "high": list(scale.high),
            "bins": list(scale.bins),
        }
    config = {**config, "learning": learning}
    arguments = learner_arguments(config, GymNetworkSDQL.settings_groups)
    if config["sdql"]["sample_times"] == settings.AUTO:  # holds of whole env steps
        step = env_step(env, config["system"]["inner_dt"])
        arguments["sample_times"] = auto_candidates(
            config,
            step,
            time_limit(env, config["system"]["inner_dt"]),
            "max_episode_steps × inner_dt",
            step,
        )
    # make_env applied the config's success rule; it reports it in info["success"].
    arguments["success"] = "info"
    try:
        GymNetworkSDQL.check_env_settings(env, arguments, settings.config_key)
    except ValueError as error:
        raise ConfigError(str(error)) from None
    return env, arguments


def network_learner(config: dict[str, Any]) -> Any:
    """The :class:`~sdql.learn.network.learner.NetworkSDQL` of a ``[network]`` config
    (a :class:`~sdql.learn.network.gym_learner.GymNetworkSDQL` on a Python Gymnasium
    environment)."""
    from sdql.learn.network.learner import NetworkSDQL

    if is_gymnasium(config) and not config["system"]["compiled"]:
        from sdql.learn.network.gym_learner import GymNetworkSDQL

        env, gym_arguments = gym_network_parts(config)
        return GymNetworkSDQL(env, gym_arguments.pop("grid"), **gym_arguments)
    plant, task, arguments = network_parts(config)
    grid = arguments.pop("grid")
    return NetworkSDQL(plant, task, grid, **arguments)


def with_frozen_policy(config: dict[str, Any], trained: SDQL) -> dict[str, Any]:
    """The config of FODL/SODL after SDQL (Alg. 4.1, 4.3): the greedy policy of the
    ``trained`` run at its best T.

    Every setting of the config is kept (its plant, so ``--set system.*`` changes the
    true dynamics) but these: the run's best sample time and its shaping, and ε = 0 for
    actions and for T (the greedy policy). The run's Q slice of that T is then copied in.
    """
    best = trained.sample_time_index(None)
    frozen = {**config, "learning": dict(config["learning"]), "sdql": dict(config["sdql"])}
    frozen["learning"]["epsilon"] = 0.0
    frozen["sdql"].update(
        sample_times=[trained.sample_times[best]],
        shaping=trained.shaping,
        shaping_form=trained.shaping_form,
        epsilon=0.0,
    )
    return frozen


def check_policy_fits(
    run_dir: Path, trained_grid: QGrid, trained_actions: int, grid: QGrid, task: Any
) -> None:
    """A frozen policy must have been learned on the config's grid and action set."""
    if trained_grid != grid or trained_actions != task.n_actions:
        raise ConfigError(
            f"dynamics.policy {run_dir} was trained on another grid or action set than learning.grid"
        )


def _trained_run(run_dir: Path) -> SDQL:
    checkpoint_path = run_dir / "checkpoint.npz"
    if not run_dir.is_dir():
        raise ConfigError(
            f'dynamics.policy {run_dir} does not exist; give the folder of a finished SDQL run or ""'
        )
    if not checkpoint_path.is_file():
        raise ConfigError(
            f"dynamics.policy {run_dir} holds no checkpoint.npz; give the folder of a finished "
            'SDQL run or ""'
        )
    try:
        # A checkpoint describes itself (its learner, plant, task and grid), so the run
        # is loaded without its config: the config layer never reaches the runner.
        trained = checkpoint.load(checkpoint_path)
    except ValueError as error:
        raise ConfigError(f"dynamics.policy {run_dir}: {error}") from None
    if not isinstance(trained, SDQL):
        raise ConfigError(f"dynamics.policy {run_dir} is not a run of a built-in plant")
    return trained
