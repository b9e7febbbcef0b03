"""Gymnasium environments for the built-in plants and tasks, and ``SampleTimeWrapper``.

Importing :mod:`sdql` registers ``sdql/CartPole-v0``, ``sdql/PlanarRobot-v0``,
``sdql/HeadingRobot-v0`` and ``sdql/SpeedHeadingRobot-v0``. Their time limits are
in seconds of simulated time (the task's ``max_time``), reported as truncation.
"""

from __future__ import annotations

import gymnasium as gym

from sdql.envs.base import SampledDataEnv
from sdql.envs.cartpole import CartPoleEnv
from sdql.envs.heading_robot import HeadingRobotEnv
from sdql.envs.planar_robot import PlanarRobotEnv
from sdql.envs.speed_heading_robot import SpeedHeadingRobotEnv
from sdql.envs.wrappers import SampleTimeWrapper
from sdql.tasks.kinds import KINDS

#: Registered ids and their entry points (from the system kinds' registry).
ENV_IDS = {
    kind.env_id: kind.env_entry_point
    for kind in KINDS.values()
    if kind.env_id is not None and kind.env_entry_point is not None
}


def register_envs() -> None:
    """Register every sdql environment with Gymnasium (idempotent)."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


__all__ = [
    "ENV_IDS",
    "CartPoleEnv",
    "HeadingRobotEnv",
    "PlanarRobotEnv",
    "SampleTimeWrapper",
    "SampledDataEnv",
    "SpeedHeadingRobotEnv",
    "register_envs",
]
