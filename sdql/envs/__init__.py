"""Gymnasium environments for the built-in plants and tasks, and ``SampleTimeWrapper``.

Importing :mod:`sdql` registers ``sdql/CartPole-v0``, ``sdql/PlanarRobot-v0``,
``sdql/HeadingRobot-v0`` and ``sdql/SpeedHeadingRobot-v0``. Their time limits are
in seconds of simulated time (the task's ``max_time``), reported as truncation. Each
is also a compiled vector environment (``gymnasium.make_vec(id, num_envs=N)``, see
:mod:`sdql.envs.vector`), and so are the compiled twins of Gymnasium's classic control,
``sdql/CartPoleTwin-v1``, ``sdql/MountainCarTwin-v0`` and ``sdql/AcrobotTwin-v1``.
"""

from __future__ import annotations

import functools

import gymnasium as gym

from sdql.envs import vector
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


#: The compiled twins of Gymnasium's classic control, as vector environments only (a
#: twin is a plant of the compiled loop, with no single environment of its own): their
#: ids, the environment each twins and its step in s (None: the environment's own dt).
TWIN_VECTOR_IDS = {
    "sdql/CartPoleTwin-v1": ("CartPole-v1", None),
    "sdql/MountainCarTwin-v0": ("MountainCar-v0", 1.0),
    "sdql/AcrobotTwin-v1": ("Acrobot-v1", None),
}


def register_envs() -> None:
    """Register every sdql environment with Gymnasium (idempotent); each built-in one
    also as a compiled vector environment, ``gymnasium.make_vec(id, num_envs=N)``
    (:class:`~sdql.envs.vector.SampledDataVectorEnv`)."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=entry_point,
                vector_entry_point=functools.partial(vector.from_single, entry_point),
            )
    for env_id, (twinned, step) in TWIN_VECTOR_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                vector_entry_point=functools.partial(vector.twin_vector, twinned, step=step),
            )


__all__ = [
    "ENV_IDS",
    "TWIN_VECTOR_IDS",
    "CartPoleEnv",
    "HeadingRobotEnv",
    "PlanarRobotEnv",
    "SampleTimeWrapper",
    "SampledDataEnv",
    "SpeedHeadingRobotEnv",
    "register_envs",
]
