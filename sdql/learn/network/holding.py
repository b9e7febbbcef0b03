"""Holds chosen per state on the network's copies: what each copy is holding, and the
transitions every primitive step of a hold gives the replay buffer.

``sdql.selection = "adaptive"`` on the network runs as the table's does
(:mod:`sdql.learn.kernels`): each decision picks a (hold, action) pair, the hold a whole
number ``holds[j]`` of primitive steps (the smallest candidate T), and the copy steps it
one primitive step at a time. After primitive step ``n`` of a hold, every candidate
hold from an earlier state ``i`` of it that ends at this step (``n - i`` primitive
steps long) is a transition observed, and enters the buffer as its own: from the
observation at ``i``, the same action, the reward discounted per primitive step since
``i`` minus the decision cost, to the observation now, ``n - i`` primitive steps later
(its target discounts the bootstrap by γ to that power). At a goal or a boundary every
longer hold from ``i`` would have ended here too, and enters the buffer so; a timeout
ends the hold with no longer transition, as in the table's loop.

Everything is an array, so a checkpoint holds the holds in flight exactly.
"""

from __future__ import annotations

import numpy as np

#: The arrays of :class:`HoldTraces`, in the order a checkpoint names them.
ARRAYS = ("hold", "action", "taken", "trace", "gains")


class HoldTraces:
    """The hold each of ``copies`` copies is in: its candidate ``hold``, its ``action``,
    the primitive steps ``taken`` of it, the observations ``trace[c, i]`` after ``i``
    of them (``trace[c, 0]`` the decision's), and ``gains[c, i] = (discounted reward
    since i, discount since i)``. A copy is at a decision when ``taken`` is 0."""

    def __init__(self, copies: int, holds: np.ndarray, n_obs: int, gamma: float):
        self.holds = np.asarray(holds, dtype=np.int64)
        self.gamma = float(gamma)
        longest = int(self.holds.max())
        self.hold = np.zeros(copies, dtype=np.int64)
        self.action = np.zeros(copies, dtype=np.int64)
        self.taken = np.zeros(copies, dtype=np.int64)
        self.trace = np.zeros((copies, longest + 1, n_obs), dtype=np.float32)
        self.gains = np.zeros((copies, longest, 2))

    def deciding(self, acting: np.ndarray) -> np.ndarray:
        """Which of the ``acting`` copies choose a (hold, action) at this step."""
        return acting & (self.taken == 0)

    def start(
        self, copies: np.ndarray, holds: np.ndarray, actions: np.ndarray, obs: np.ndarray
    ) -> None:
        """The copies ``copies`` begin holding ``actions`` for the candidates ``holds``
        from the observations ``obs`` (their rows)."""
        self.hold[copies] = holds
        self.action[copies] = actions
        self.taken[copies] = 0
        self.trace[copies, 0] = obs

    def after_step(
        self,
        acting: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        cost: float,
    ) -> tuple[np.ndarray, ...]:
        """One primitive step of every ``acting`` copy: the transitions it completes, as
        the replay buffer's fields (obs, actions, rewards, next_obs, terminal, candidate,
        primitive steps), and the holds that ended (their time up, or the episode's) set
        back to a decision."""
        # (copy, start, candidate, reward, terminal, primitive steps)
        rows: list[tuple[int, int, int, float, bool, int]] = []
        for c in np.flatnonzero(acting):
            n = int(self.taken[c]) + 1
            self.taken[c] = n
            gains = self.gains[c]
            gains[n - 1] = (0.0, 1.0)
            gains[:n, 0] += gains[:n, 1] * float(rewards[c])
            gains[:n, 1] *= self.gamma
            self.trace[c, n] = next_obs[c]
            end = bool(terminated[c])
            for i in range(n):
                length = n - i
                for j in np.flatnonzero((self.holds == length) | (end & (self.holds > length))):
                    rows.append((int(c), i, int(j), float(gains[i, 0]) - cost, end, length))
            if end or truncated[c] or n == self.holds[self.hold[c]]:
                self.taken[c] = 0
        if not rows:
            return _no_transitions(self.trace.shape[2])
        columns = np.array(rows, dtype=np.float64)
        copy, start = columns[:, 0].astype(np.int64), columns[:, 1].astype(np.int64)
        return (
            self.trace[copy, start],
            self.action[copy],
            columns[:, 3].astype(np.float32),
            next_obs[copy].astype(np.float32),
            columns[:, 4].astype(np.bool_),
            columns[:, 2].astype(np.int64),  # the candidate hold
            columns[:, 5].astype(np.int64),  # its primitive steps, from state i to now
        )

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in ARRAYS}

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        for name in ARRAYS:
            current = getattr(self, name)
            if arrays[name].shape != current.shape:
                raise ValueError(
                    f"checkpoint holds_{name} has shape {arrays[name].shape}, the config gives "
                    f"{current.shape}"
                )
            current[...] = arrays[name]


def _no_transitions(n_obs: int) -> tuple[np.ndarray, ...]:
    empty = np.zeros(0, dtype=np.int64)
    obs = np.zeros((0, n_obs), dtype=np.float32)
    return obs, empty, np.zeros(0, np.float32), obs, np.zeros(0, np.bool_), empty, empty
