"""sdql: time-aware reinforcement-learning control.

Sampled-Data Q-learning learns the largest workable sample time with its policy;
first- and second-order dynamics learning identify time constants, natural frequencies
and damping ratios inside the same loop; a hierarchical supervisor assigns goals to
heterogeneous agents from what they learned.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from sdql._version import __version__
from sdql.envs import register_envs

if TYPE_CHECKING:  # what type checkers and IDEs see of _EXPORTS (else __getattr__'s Any)
    from sdql.envs.base import SampledDataEnv as SampledDataEnv
    from sdql.envs.vector import SampledDataVectorEnv as SampledDataVectorEnv
    from sdql.learn.dynamics import DynamicsLearning as DynamicsLearning
    from sdql.learn.evaluation import Evaluation as Evaluation
    from sdql.learn.gym_loop import GymSDQL as GymSDQL
    from sdql.learn.network.learner import NetworkSDQL as NetworkSDQL
    from sdql.learn.qtable import QGrid as QGrid
    from sdql.learn.sdql import SDQL as SDQL
    from sdql.learn.selection import Workable as Workable
    from sdql.systems.base import PlantBase as PlantBase
    from sdql.tasks.base import TaskBase as TaskBase
    from sdql.tasks.kinds import register_system as register_system

register_envs()

#: What ``from sdql import NAME`` gives, and where it lives (imported on first use, so
#: ``import sdql`` stays light: the network learner imports PyTorch, for one).
_EXPORTS = {
    "SDQL": "sdql.learn.sdql",
    "GymSDQL": "sdql.learn.gym_loop",
    "NetworkSDQL": "sdql.learn.network.learner",
    "QGrid": "sdql.learn.qtable",
    "Workable": "sdql.learn.selection",
    "DynamicsLearning": "sdql.learn.dynamics",
    "Evaluation": "sdql.learn.evaluation",
    "SampledDataEnv": "sdql.envs.base",
    "SampledDataVectorEnv": "sdql.envs.vector",
    "PlantBase": "sdql.systems.base",
    "TaskBase": "sdql.tasks.base",
    "register_system": "sdql.tasks.kinds",
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'sdql' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = ["__version__", *_EXPORTS]
