"""sdql: time-aware reinforcement-learning control.

Sampled-Data Q-learning learns the largest workable sample time with its policy;
first- and second-order dynamics learning identify time constants, natural frequencies
and damping ratios inside the same loop; a hierarchical supervisor assigns goals to
heterogeneous agents from what they learned.
"""

from __future__ import annotations

import importlib
from typing import Any

from sdql._version import __version__
from sdql.envs import register_envs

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
