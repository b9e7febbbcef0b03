"""Validating a config: every value checked, every default filled in, nothing built
but the plant and task dataclasses (no learner, no environment, no checkpoint read).

The sections' keys, defaults and checks come from :mod:`sdql.settings`; what the
learners check across settings (the grid against the observation, the Q-table budget,
f(T) overflow, the RK4 step) is their own static check, called with config keys
(:func:`sdql.settings.config_key`) so its messages name what a config user wrote.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

from sdql import settings
from sdql.envs import success as success_rules
from sdql.errors import ConfigError
from sdql.experiments.config.building import (
    build_plant_task,
    check_policy_fits,
    is_gymnasium,
    learner_arguments,
    network_parts,
    plant_candidates,
)
from sdql.learn import checkpoint
from sdql.learn.dynamics import DynamicsLearning
from sdql.learn.sdql import SDQL
from sdql.tasks.kinds import KINDS
from sdql.tasks.kinds import lookup as lookup_kind
from sdql.tasks.shaping import check_sample_times

_TOP_KEYS = ("name", "description", "system", "task", *settings.SECTIONS)
#: The sections a config may leave out entirely (filled with defaults).
_ALWAYS = ("learning", "sdql", "run", "evaluation")


def check_keys(section: str, table: Any, allowed: Any) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ConfigError(f"[{section}] must be a table, got {table!r}")
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ConfigError(
            f"unknown key {section}.{unknown[0]}; allowed: {', '.join(sorted(allowed))}"
        )
    return table


def expand_sample_times(value: Any) -> list[float]:
    """A list of T, or ``{start, stop, step}`` expanded inclusively and rounded to 1e-9 s."""
    try:
        return settings.expand_sample_times("sdql.sample_times", value)
    except ValueError as error:
        raise ConfigError(str(error)) from None


def _fields(cls: type) -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(cls) if f.init}


def _to_python(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def _plant_sections(system_raw: dict[str, Any], task_raw: Any) -> tuple[dict, dict]:
    """``[system]`` and ``[task]`` of a built-in plant, with every default filled in: their
    schema is the kind's plant and task dataclasses."""
    system_raw = dict(system_raw)
    kind = system_raw.pop("kind", None)
    if not isinstance(kind, str):
        kinds = ", ".join([*KINDS, "gymnasium"])
        raise ConfigError(f"system.kind must be one of {kinds}, got {kind!r}")
    found = lookup_kind(kind)
    plant_fields = _fields(found.plant)
    # Keys are checked against this kind's plant, so the message lists only its keys.
    check_keys("system", system_raw, {"kind", *plant_fields})
    system = {"kind": kind, **{k: _to_python(v) for k, v in plant_fields.items()}, **system_raw}
    task_fields = {k: v for k, v in _fields(found.task).items() if k not in found.derived}
    task_raw = check_keys("task", task_raw, task_fields)
    for key, value in task_raw.items():
        default = task_fields[key]
        if isinstance(default, tuple) and not isinstance(value, list):
            raise ConfigError(f"task.{key} must be a list like {list(default)}, got {value!r}")
    task = {**{k: _to_python(v) for k, v in task_fields.items()}, **task_raw}
    return system, task


def _section(name: str, cls: type, raw: Any) -> dict[str, Any]:
    """One schema section: its keys checked, defaults filled in, every value checked."""
    given = check_keys(name, raw, settings.settings(cls))
    return settings.check_section(name, cls, {**settings.defaults(cls), **given})


def _gymnasium_sections(system_raw: dict[str, Any], task_raw: Any) -> tuple[dict, dict]:
    """``[system]`` (id, kwargs, inner_dt) and ``[task]`` (success) of a Gymnasium env."""
    system = _section("system", settings.GymnasiumSystem, system_raw)
    if not isinstance(system["id"], str) or not system["id"]:
        raise ConfigError(
            f'system.id must name a registered Gymnasium environment, e.g. "CartPole-v1", '
            f"got {system['id']!r}"
        )
    return system, _success_rule(_section("task", settings.GymnasiumTask, task_raw))


def _success_rule(task: dict[str, Any]) -> dict[str, Any]:
    """``[task]`` with its one success rule checked: a threshold set alone is the rule."""
    keys = success_rules.THRESHOLD_KEYS
    given = [rule for rule, key in keys.items() if task[key] is not None]
    if len(given) > 1 or (given and task["success"] not in ("auto", given[0])):
        raise ConfigError(
            "task states more than one success rule; set one of task.success, "
            + " and ".join(f"task.{k}" for k in keys.values())
        )
    if given:
        task["success"] = given[0]
    elif task["success"] in keys:
        raise ConfigError(
            f'task.success = "{task["success"]}" needs task.{keys[task["success"]]} = X'
        )
    return task


def resolve(raw: dict[str, Any]) -> dict[str, Any]:
    """Validate a parsed config and fill in every default; raise :class:`ConfigError`."""
    try:
        return _resolve(copy.deepcopy(raw))
    except ConfigError:
        raise
    except ValueError as error:
        raise ConfigError(str(error)) from None


def _header(raw: dict[str, Any]) -> tuple[str, str]:
    check_keys("config", raw, _TOP_KEYS)
    name = raw.get("name", "experiment")
    # The name becomes the default run folder runs/NAME-seedSEED: no separators, no
    # leading dot (a hidden folder, or "..", would put the run somewhere unexpected).
    if (
        not isinstance(name, str)
        or not name
        or name.startswith(".")
        or any(c in name for c in "/\\")
    ):
        raise ConfigError(
            f"name must be a non-empty string without / or \\ and not starting with '.', got {name!r}"
        )
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"description must be a string, got {description!r}")
    return name, description


def _resolve(raw: dict[str, Any]) -> dict[str, Any]:
    name, description = _header(raw)
    system_raw = raw.get("system", {})
    if not isinstance(system_raw, dict):
        raise ConfigError(f"[system] must be a table, got {system_raw!r}")
    if system_raw.get("kind") == "gymnasium":
        system, task = _gymnasium_sections(system_raw, raw.get("task", {}))
    else:
        system, task = _plant_sections(system_raw, raw.get("task", {}))
    resolved: dict[str, Any] = {
        "name": name,
        "description": description,
        "system": system,
        "task": task,
    }
    sections = [s for s in settings.SECTIONS if s in _ALWAYS or s in raw]
    for section in sections:
        resolved[section] = _section(section, settings.SECTIONS[section], raw.get(section, {}))
    if "network" in resolved:
        # A neural Q-function (sdql[network]): its plant or twin, and its own checks. A
        # Python Gymnasium environment's finite observation bounds may stand for the grid.
        python_env = is_gymnasium(resolved) and not resolved["system"]["compiled"]
        if resolved["learning"]["grid"] is not None or not python_env:
            _check_grid_table(resolved["learning"]["grid"])
        _check_learner(resolved, None, None, sample_times_only=True)
        network_parts(resolved)
        return resolved
    if is_gymnasium(resolved):
        # A purely discrete observation's exact grid is stated when the env is made.
        if resolved["learning"]["grid"] is not None:
            _check_grid_table(resolved["learning"]["grid"])
        if "dynamics" in resolved:
            raise ConfigError(
                "[dynamics] needs a built-in plant (FODL/SODL read its states); "
                "a gymnasium system learns T and the policy only"
            )
        # What needs the environment (its spaces, its step) is checked when it is made.
        _check_learner(resolved, None, None)
    else:
        _check_grid_table(resolved["learning"]["grid"])
        plant, task_obj = build_plant_task(resolved)
        _check_grid_size(resolved["learning"]["grid"], tuple(task_obj.obs_names))
        _check_learner(resolved, plant, task_obj)
        if "dynamics" in resolved:
            _check_dynamics(resolved, plant, task_obj)
    return resolved


def _check_grid_table(grid: Any) -> None:
    if grid is None:
        raise ConfigError(
            "learning.grid is required: a table of low, high and bins per observation dimension"
        )
    check_keys("learning.grid", grid, {"low", "high", "bins"})
    for key in ("low", "high", "bins"):
        if not isinstance(grid.get(key), list):
            raise ConfigError(
                f"learning.grid.{key} must be a list with one entry per observation dimension, "
                f"got {grid.get(key)!r}"
            )


def _check_grid_size(grid: dict[str, Any], names: tuple[str, ...]) -> None:
    sizes = [len(grid[key]) for key in ("low", "high", "bins")]
    if sizes != [len(names)] * 3:
        raise ConfigError(
            f"learning.grid low, high and bins must each have {len(names)} entries, one per "
            f"observation dimension ({', '.join(names)}), got {sizes[0]}, {sizes[1]} and {sizes[2]}"
        )


def _check_dynamics(config: dict[str, Any], plant: Any, task: Any) -> None:
    """[dynamics]: its states against the plant, and a frozen policy's run folder: it
    exists and holds an SDQL checkpoint of the config's grid and action set (read from
    the checkpoint's parameters; nothing is built from it)."""
    dynamics = config["dynamics"]
    DynamicsLearning.from_config(dynamics).spec(plant)
    policy = dynamics["policy"]
    if not policy:
        return
    run_dir = Path(policy)
    if not run_dir.is_dir():
        raise ConfigError(
            f'dynamics.policy {run_dir} does not exist; give the folder of a finished SDQL run or ""'
        )
    if not (run_dir / "checkpoint.npz").is_file():
        raise ConfigError(
            f"dynamics.policy {run_dir} holds no checkpoint.npz; give the folder of a "
            'finished SDQL run or ""'
        )
    try:
        _, meta = checkpoint.read(run_dir / "checkpoint.npz")
        params = meta["params"]
        learner = checkpoint.import_class(meta.get("learner", "SDQL"), "learner")
    except (KeyError, TypeError, ValueError) as error:
        raise ConfigError(f"dynamics.policy {run_dir}: {error}") from None
    if learner is not SDQL:
        raise ConfigError(f"dynamics.policy {run_dir} is not a run of a built-in plant")
    try:
        trained_grid = SDQL._grid_from_params(params["grid"])
        trained_actions = int(checkpoint.dataclass_from_dict(params["task"]).n_actions)
    except (KeyError, TypeError, ValueError) as error:
        raise ConfigError(f"dynamics.policy {run_dir}: {error}") from None
    grid = learner_arguments(config, SDQL.settings_groups)["grid"]
    check_policy_fits(run_dir, trained_grid, trained_actions, grid, task)


def _check_learner(
    config: dict[str, Any], plant: Any, task: Any, sample_times_only: bool = False
) -> None:
    """The learners' own checks across settings, naming config keys (with
    ``sample_times_only``, those of the search's sample times alone)."""
    sdql = config["sdql"]
    auto = sdql["sample_times"] == settings.AUTO
    if auto and sdql["selection"] != "workable":
        raise ConfigError(
            'sdql.sample_times = "auto" searches for the largest workable T: it needs '
            f'sdql.selection = "workable", got {sdql["selection"]!r}'
        )
    low, high = sdql["sample_time_low"], sdql["sample_time_high"]
    if low is not None and high is not None and low > high:
        raise ConfigError(
            f"sdql.sample_time_low = {low:g} s must be <= sdql.sample_time_high = {high:g} s"
        )
    if sample_times_only:
        return
    if plant is None:  # Gymnasium: the rest needs the environment (see build_learner)
        if config["learning"]["grid"] is not None:
            learner_arguments(config, (settings.COMMON,))  # the grid's own checks
        if not auto:  # the lattice needs the environment's step (see build_learner)
            check_sample_times(sdql["shaping"], sdql["sample_times"])
        return
    arguments = learner_arguments(config, SDQL.settings_groups)
    arguments["sample_times"] = plant_candidates(config, plant, task)
    SDQL.check_settings(
        plant, task, arguments, arguments.get("learn_policy", True), settings.config_key
    )
