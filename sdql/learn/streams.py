"""The registry of random streams: every child of ``SeedSequence(seed)`` a learner uses.

Each consumer draws from its own child of the root seed, so adding draws to one never
shifts another (a run learns the same policy with or without dynamics learning, and
an evaluation never moves the training stream). A child index is given out once here,
with its purpose; :func:`child` is the one way to reach it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Stream(NamedTuple):
    number: int  # which child of SeedSequence(seed)
    purpose: str


#: Training: the choice of T and of actions, random tie-breaks, the compiled loop's
#: initial states (xoshiro256**, saved in ``rng_state_``).
TRAIN = Stream(0, "training draws of the compiled loop and the Gymnasium loop")
#: Monte Carlo evaluation (``evaluate`` without a seed); block b of rollouts uses its
#: b-th spawned child.
EVALUATION = Stream(1, "greedy evaluation rollouts")
#: FODL/SODL candidate choices and measurement noise (SDQL with ``dynamics``).
DYNAMICS = Stream(2, "the dynamics learners' candidate choices and noise")
#: The integer seed of a Gymnasium environment's first training reset. It shares
#: index 2 with DYNAMICS on purpose: a Gymnasium learner has no dynamics learning,
#: and giving it another index would change every GymSDQL run learned so far.
ENVIRONMENT = Stream(2, "the seed of a Gymnasium environment's first training reset")
#: The workable search's checks (``sdql.learn.selection``, child (3, check)).
CHECKS = Stream(3, "the workable search's screening and confirmation rollouts")
#: The greedy evaluations of ``learn``'s callbacks (``sdql.learn.callbacks``): the one
#: after episode e draws from child (5, e). Child 4 is the network learner's
#: (``sdql.learn.network.learner.NETWORK``).
CALLBACKS = Stream(5, "the evaluations of learn's callbacks (EvalCallback and its kind)")

STREAMS = {
    "train": TRAIN,
    "evaluation": EVALUATION,
    "dynamics": DYNAMICS,
    "environment": ENVIRONMENT,
    "checks": CHECKS,
    "callbacks": CALLBACKS,
}


def child(seed: int, stream: Stream) -> np.random.SeedSequence:
    """Child ``stream.number`` of ``SeedSequence(seed)``."""
    return np.random.SeedSequence(seed).spawn(stream.number + 1)[stream.number]


def seed_int(sequence: np.random.SeedSequence) -> int:
    """An integer environment seed from a child of ``sequence`` (not its own words)."""
    return int(sequence.spawn(1)[0].generate_state(1, np.uint32)[0])
