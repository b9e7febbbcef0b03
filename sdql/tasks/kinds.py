"""The system kinds: what a config's ``system.kind`` names, in one registry.

A kind pairs a plant's parameter dataclass with the task that makes it a control
problem, the fields of that task the plant fills in itself, and the Gymnasium
environment registered for it. The config layer, the environments and the checkpoint
reader all read this table, so a plant is registered once.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sdql.errors import UserCodeError
from sdql.systems import (
    CartPoleParams,
    HeadingRobotParams,
    PlanarRobotParams,
    SpeedHeadingRobotParams,
)
from sdql.systems.linear import LinearPlant
from sdql.systems.quadrotor import QuadrotorParams
from sdql.tasks.balance import BalanceTask
from sdql.tasks.hover import HOVER_DERIVED, HoverTask, hover_task_for
from sdql.tasks.navigation import HeadingGoalTask, PlanarGoalTask, heading_task_for
from sdql.tasks.setpoint import SETPOINT_DERIVED, SetpointTask, setpoint_task_for


@dataclass(frozen=True)
class Kind:
    """One system kind.

    Parameters
    ----------
    name : str
        The ``system.kind`` of configs.
    plant, task : type
        The plant's parameter dataclass and the task's dataclass.
    derived : frozenset of str
        Task fields the plant fills in (not set in a config), through ``adapt``.
    adapt : callable or None
        ``adapt(task, plant) -> task`` with the derived fields filled in.
    env_id, env_entry_point : str or None
        The Gymnasium id registered for the kind and its entry point.
    """

    name: str
    plant: type
    task: type
    derived: frozenset[str] = field(default_factory=frozenset)
    adapt: Callable[[Any, Any], Any] | None = None
    env_id: str | None = None
    env_entry_point: str | None = None

    def build_task(self, task: Any, plant: Any) -> Any:
        return task if self.adapt is None else self.adapt(task, plant)


_HEADING_DERIVED = frozenset({"psi_index", "speed_index", "speed_command"})

KINDS: dict[str, Kind] = {
    kind.name: kind
    for kind in (
        Kind(
            "cartpole",
            CartPoleParams,
            BalanceTask,
            env_id="sdql/CartPole-v0",
            env_entry_point="sdql.envs.cartpole:CartPoleEnv",
        ),
        Kind(
            "planar_robot",
            PlanarRobotParams,
            PlanarGoalTask,
            env_id="sdql/PlanarRobot-v0",
            env_entry_point="sdql.envs.planar_robot:PlanarRobotEnv",
        ),
        Kind(
            "heading_robot",
            HeadingRobotParams,
            HeadingGoalTask,
            _HEADING_DERIVED,
            heading_task_for,
            "sdql/HeadingRobot-v0",
            "sdql.envs.heading_robot:HeadingRobotEnv",
        ),
        Kind(
            "speed_heading_robot",
            SpeedHeadingRobotParams,
            HeadingGoalTask,
            _HEADING_DERIVED,
            heading_task_for,
            "sdql/SpeedHeadingRobot-v0",
            "sdql.envs.speed_heading_robot:SpeedHeadingRobotEnv",
        ),
        Kind(
            "quadrotor",
            QuadrotorParams,
            HoverTask,
            HOVER_DERIVED,
            hover_task_for,
            "sdql/Quadrotor-v0",
            "sdql.envs.quadrotor:QuadrotorEnv",
        ),
        # Any ẋ = A x + B u from a config (system.A, system.B, ...), with a setpoint task.
        Kind("linear", LinearPlant, SetpointTask, SETPOINT_DERIVED, setpoint_task_for),
    )
}


def kind_of(plant: Any, task: Any) -> Kind | None:
    """The registered kind whose plant and task classes these are, if any."""
    for kind in KINDS.values():
        if type(plant) is kind.plant and type(task) is kind.task:
            return kind
    return None


def adapted(task: Any, plant: Any) -> Any:
    """``task`` as a config builds it for ``plant``: with the fields its kind's ``adapt``
    fills in from the plant (a task of no registered kind, or of one without ``adapt``,
    as it is). The learners and environments call it, so a task built from Python runs
    as the same task from a config does.

    ``adapt`` must fill in those fields from the plant alone: applied to a task it has
    adapted, it must change nothing (the config path adapts first, and the learner
    again). :class:`~sdql.errors.UserCodeError` in one line when it does not.
    """
    kind = kind_of(plant, task)
    if kind is None or kind.adapt is None:
        return task
    once = kind.adapt(task, plant)
    twice = kind.adapt(once, plant)
    if repr(twice) != repr(once):
        name = getattr(kind.adapt, "__name__", "adapt")
        raise UserCodeError(
            f"system kind {kind.name!r}: its adapt {name} changes a task it has already "
            f"adapted ({once!r}, then {twice!r}); it must fill in the task's fields from "
            "the plant alone"
        )
    return once


def register(kind: Kind) -> Kind:
    """Add a system kind (a plant of your own, with its task) under ``kind.name``."""
    existing = KINDS.get(kind.name)
    if existing is not None and existing != kind and not _same_source(existing, kind):
        raise ValueError(f"system kind {kind.name!r} is already registered for {existing.plant}")
    KINDS[kind.name] = kind
    return kind


def _same_source(a: Kind, b: Kind) -> bool:
    """Whether two kinds are one definition loaded twice: a script run as ``__main__``
    and then imported by name (a checkpoint names its classes by module), or a module
    reloaded. The later registration replaces the earlier one."""

    def source(cls: type) -> tuple[str, str | None]:
        file = getattr(sys.modules.get(cls.__module__), "__file__", None)
        return cls.__qualname__, None if file is None else os.path.realpath(file)

    return all(
        source(x) == source(y) and source(x)[1] is not None
        for x, y in ((a.plant, b.plant), (a.task, b.task))
    )


def register_system(
    name: str, plant: type, task: type, adapt: Callable[[Any, Any], Any] | None = None
) -> Kind:
    """Register a plant class and its task class as system kind ``name``.

    Configs then name it ``system.kind = "NAME"`` in a process that has registered it,
    or ``system.kind = "package.module:OBJECT"`` anywhere, with OBJECT the
    :class:`Kind` this returns, or the plant class if it has a ``task_class``
    attribute; an installed package can also offer it under the ``sdql.plants`` entry
    point group. ``adapt(task, plant)`` fills in task fields the plant decides.
    """
    return register(Kind(name, plant, task, adapt=adapt))


def lookup(name: str) -> Kind:
    """The kind a config's ``system.kind`` names; ValueError listing the known ones.

    A registered name, a ``package.module:OBJECT`` import path (a :class:`Kind`, or a
    plant class with a ``task_class`` attribute), or the name of an ``sdql.plants``
    entry point.
    """
    if name in KINDS:
        return KINDS[name]
    if ":" in name:
        return register(_kind_of(import_object(name, "system.kind"), name))
    from importlib.metadata import entry_points

    for point in entry_points(group="sdql.plants"):
        if point.name == name:
            return register(_kind_of(point.load(), name))
    known = ", ".join([*KINDS, "gymnasium"])
    raise ValueError(
        f"system.kind must be one of {known}, a package.module:Kind import path or an "
        f"sdql.plants entry point, got {name!r}"
    )


def import_object(path: str, what: str) -> Any:
    """The object a ``package.module:Qual.Name`` path names; ValueError naming ``what``."""
    import importlib

    module_name, _, qualname = path.partition(":")
    if not module_name or not qualname:
        raise ValueError(f"{what} {path!r} is not a package.module:Name import path")
    try:
        obj: Any = importlib.import_module(module_name)
        for part in qualname.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as error:
        raise ValueError(
            f"{what} {path!r} cannot be imported ({error}); put the module on "
            "sys.path or install the package that defines it"
        ) from None
    return obj


def import_env_module(env_id: str, what: str = "system.id") -> None:
    """Import the module of a Gymnasium id ``module:EnvId`` (which registers the id), so
    that a module that cannot be imported is one ValueError naming it, not a traceback.

    ``gymnasium.make`` imports it too, but reports a missing module as a
    ``ModuleNotFoundError`` of its own; an id without ``:`` is left to ``gymnasium.make``.
    """
    import importlib

    module_name, sep, _ = env_id.partition(":")
    if not sep or not module_name:
        return
    try:
        importlib.import_module(module_name)
    except ImportError as error:
        raise ValueError(
            f"{what} {env_id!r}: module {module_name!r} cannot be imported ({error}); put it "
            "on sys.path (e.g. PYTHONPATH) or install the package that defines it"
        ) from None


def _kind_of(obj: Any, name: str) -> Kind:
    if isinstance(obj, Kind):
        return obj if obj.name == name else Kind(name, obj.plant, obj.task, obj.derived, obj.adapt)
    task = getattr(obj, "task_class", None)
    if isinstance(obj, type) and isinstance(task, type):
        return Kind(name, obj, task)
    raise ValueError(
        f"system.kind {name!r} must name a sdql.tasks.kinds.Kind or a plant class with a "
        f"task_class attribute, got {obj!r}"
    )


def class_names() -> dict[str, str]:
    """``{class name: module:QualName}`` of every registered plant and task."""
    out: dict[str, str] = {}
    for kind in KINDS.values():
        for cls in (kind.plant, kind.task):
            out[cls.__name__] = f"{cls.__module__}:{cls.__qualname__}"
    return out
