"""Shared pieces of the network learner's tests: a small CartPole-twin network whose
runs test the machinery (not the learning) in seconds, and a state comparison."""

from __future__ import annotations

from typing import Any

import numpy as np

CONFIG = "cartpole-v1-network"
#: A network of 16 units learning after 64 transitions, a few gradient steps at a time.
SMALL = [
    "network.hidden=[16]",
    "network.learning_starts=64",
    "network.batch_size=32",
    "network.train_every=16",
    "network.gradient_steps=4",
    "network.buffer_size=2000",
]
#: SMALL under the value rule (the config's own is the workable search).
SMALL_VALUE = ["sdql.selection=value", *SMALL]


def small_learner(seed: int = 0, *extra: str, base: list[str] = SMALL_VALUE) -> Any:
    from sdql.experiments import config as cfg

    return cfg.build_learner(cfg.load(CONFIG, [*base, f"run.seed={seed}", *extra]))


def assert_same_state(a: Any, b: Any) -> None:
    """Every learned array of ``a`` and ``b`` equal (the wall time aside)."""
    left, right = a.state_arrays(), b.state_arrays()
    assert set(left) == set(right)
    for key in left:
        if key != "wall_time_s":
            assert np.array_equal(left[key], right[key]), key
