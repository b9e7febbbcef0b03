"""The system kinds: what a config's ``system.kind`` names, in one registry.

A kind pairs a plant's parameter dataclass with the task that makes it a control
problem, the fields of that task the plant fills in itself, and the Gymnasium
environment registered for it. The config layer, the environments and the checkpoint
reader all read this table, so a plant is registered once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sdql.systems import (
    CartPoleParams,
    HeadingRobotParams,
    PlanarRobotParams,
    SpeedHeadingRobotParams,
)
from sdql.tasks.balance import BalanceTask
from sdql.tasks.navigation import HeadingGoalTask, PlanarGoalTask, heading_task_for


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
    )
}


def register(kind: Kind) -> None:
    """Add a system kind (a plant of your own, with its task) under ``kind.name``."""
    existing = KINDS.get(kind.name)
    if existing is not None and existing != kind:
        raise ValueError(f"system kind {kind.name!r} is already registered for {existing.plant}")
    KINDS[kind.name] = kind


def class_names() -> dict[str, str]:
    """``{class name: module:QualName}`` of every registered plant and task."""
    out: dict[str, str] = {}
    for kind in KINDS.values():
        for cls in (kind.plant, kind.task):
            out[cls.__name__] = f"{cls.__module__}:{cls.__qualname__}"
    return out
