"""The replay buffer of the network learner: a ring of transitions in numpy arrays."""

from __future__ import annotations

import numpy as np

#: The buffer's arrays, in the order :meth:`ReplayBuffer.arrays` gives them.
FIELDS = (
    "obs", "actions", "rewards", "next_obs", "terminal", "sample_time_index", "hold_steps",
)  # fmt: skip


class ReplayBuffer:
    """The last ``capacity`` transitions (s, a, r, s', terminal, i_T, n), overwritten
    oldest first. ``terminal`` marks a goal or a boundary (no bootstrap); a timeout is
    not terminal. ``n`` is the power of γ the bootstrap takes: 1 at a fixed T (one
    decision), a hold's primitive steps under a hold chosen per state (see
    :mod:`sdql.learn.network.holding`). Everything is an array, so a checkpoint holds
    the buffer exactly."""

    def __init__(self, capacity: int, n_obs: int):
        self.obs = np.zeros((capacity, n_obs), dtype=np.float32)
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.next_obs = np.zeros((capacity, n_obs), dtype=np.float32)
        self.terminal = np.zeros(capacity, dtype=np.bool_)
        self.sample_time_index = np.zeros(capacity, dtype=np.int64)
        self.hold_steps = np.ones(capacity, dtype=np.int64)
        # [next slot, transitions held]
        self.cursor = np.zeros(2, dtype=np.int64)

    @property
    def capacity(self) -> int:
        return int(self.actions.shape[0])

    @property
    def size(self) -> int:
        return int(self.cursor[1])

    def add(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminal: np.ndarray,
        sample_time_index: np.ndarray,
        hold_steps: np.ndarray | None = None,
    ) -> None:
        """Append a batch of transitions (the rows of each argument; ``hold_steps``
        None: each is one decision at a fixed T)."""
        n = actions.shape[0]
        slots = (self.cursor[0] + np.arange(n)) % self.capacity
        self.obs[slots] = obs
        self.actions[slots] = actions
        self.rewards[slots] = rewards
        self.next_obs[slots] = next_obs
        self.terminal[slots] = terminal
        self.sample_time_index[slots] = sample_time_index
        self.hold_steps[slots] = 1 if hold_steps is None else hold_steps
        self.cursor[0] = (self.cursor[0] + n) % self.capacity
        self.cursor[1] = min(self.cursor[1] + n, self.capacity)

    def sample(self, generator: np.random.Generator, batch: int) -> tuple[np.ndarray, ...]:
        """``batch`` transitions drawn uniformly, with replacement, in FIELDS order."""
        idx = generator.integers(0, self.size, batch)
        return tuple(getattr(self, name)[idx] for name in FIELDS)

    def arrays(self) -> dict[str, np.ndarray]:
        return {**{name: getattr(self, name) for name in FIELDS}, "cursor": self.cursor}

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        """The buffer as :meth:`arrays` gave it (a checkpoint without ``hold_steps``,
        written before holds per state ran on the network, holds fixed-T transitions)."""
        if "hold_steps" not in arrays:
            self.hold_steps[...] = 1
        for name, value in arrays.items():
            current = getattr(self, name)
            if value.shape != current.shape:
                raise ValueError(
                    f"checkpoint replay {name} has shape {value.shape}, the config gives "
                    f"{current.shape}"
                )
            current[...] = value
