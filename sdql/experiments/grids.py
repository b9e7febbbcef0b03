"""``sdql grid suggest``: a Q grid proposed from what the system's observations do.

Choosing a grid by trial and error is slow: too narrow a range folds distinct states
into its edge cells, too wide a one spends most cells where the system never goes,
and an observation bounded by ±inf gives no hint. This rolls the config's system out
under a uniformly random policy (at its smallest candidate T) and proposes, per
observation dimension, the range that holds the middle 99% of what it saw, widened by
a tenth on each side, with the number of bins asked for (two for a dimension that
hardly moved). A random policy explores near the starts; a system that a good policy
drives far from them (a cart that travels) needs a wider range than proposed, which
the summary shows beside the extremes seen.

A dimension whose range the task declares as a failure limit (``failure_limits``:
leaving it ends the episode, as the pendulum's angle or a robot's arena) gets exactly
that range instead. On an unstable plant random rollouts fail within a few steps and fly
far past the limit before the episode ends, so their range would spend the grid's cells
on states no episode continues from (on a user's maglev plant it halved the largest
workable T). Each row says which of the two its range came from.

Integer-valued dimensions get their exact values instead, one grid point per value:
a discrete part of the observation space (``Discrete``, ``MultiDiscrete``, see
:mod:`sdql.envs.spaces`) over all its values, and a ``Box`` dimension that only took
whole numbers over the integer bounds of its space (a 0/1 leg-contact flag: two bins),
or over the values seen, when those span at most :data:`MAX_EXACT_VALUES` values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sdql import _validate
from sdql.envs import spaces
from sdql.experiments import config as cfg
from sdql.learn.gym_loop import GymSDQL

#: Quantiles of the observed values the proposed range holds.
QUANTILES = (0.005, 0.995)
#: Widening of the quantile range, as a fraction of it, on each side.
MARGIN = 0.1
#: Most values an integer-valued Box dimension may span to get one grid point per value.
MAX_EXACT_VALUES = 64
#: Where a dimension's proposed range came from.
FROM_LIMIT = "task's failure limit"
FROM_ROLLOUTS = "random rollouts"
FROM_VALUES = "its whole values"


@dataclass
class GridSuggestion:
    """A proposed grid and what it was proposed from."""

    names: tuple[str, ...]
    low: list[float]
    high: list[float]
    bins: list[int]
    observed_min: list[float]
    observed_max: list[float]
    samples: int
    #: Per dimension, where its range came from (:data:`FROM_LIMIT` or :data:`FROM_ROLLOUTS`).
    sources: list[str]

    def toml(self) -> str:
        """The ``[learning]`` line that sets this grid."""

        def values(v: list[Any]) -> str:
            return "[" + ", ".join(f"{x + 0.0:.4g}" for x in v) + "]"  # + 0.0: no "-0"

        return (
            f"grid = {{ low = {values(self.low)}, high = {values(self.high)}, "
            f"bins = [{', '.join(str(b) for b in self.bins)}] }}"
        )

    def table(self) -> str:
        head = (
            f"{'observation':<14} {'min seen':>10} {'max seen':>10} {'low':>10} {'high':>10} "
            f"{'bins':>5}  range from"
        )
        rows = [head]
        for i, name in enumerate(self.names):
            rows.append(
                f"{name:<14} {self.observed_min[i] + 0.0:>10.4g} "
                f"{self.observed_max[i] + 0.0:>10.4g} "
                f"{self.low[i] + 0.0:>10.4g} {self.high[i] + 0.0:>10.4g} {self.bins[i]:>5}  "
                f"{self.sources[i]}"
            )
        return "\n".join(rows)

    def assumptions(self) -> str:
        """What the proposal assumed, in one line."""
        by_limit = [n for n, s in zip(self.names, self.sources, strict=True) if s == FROM_LIMIT]
        rolled = [n for n, s in zip(self.names, self.sources, strict=True) if s == FROM_ROLLOUTS]
        parts = []
        if by_limit:
            parts.append(f"{', '.join(by_limit)}: the task's failure limits")
        if rolled:
            parts.append(
                f"{', '.join(rolled)}: the middle 99% of {self.samples} random-policy "
                f"observations, widened by {MARGIN:.0%} on each side (the task declares no "
                "failure limit there; a good policy may go further)"
            )
        return "; ".join(parts)


def _environment(config: dict[str, Any]) -> Any:
    """The config's system as a Gymnasium environment at its smallest candidate T."""
    from sdql.envs import SampledDataEnv, SampleTimeWrapper

    if cfg.is_gymnasium(config) and config["system"]["compiled"]:
        # A compiled twin is its environment bit for bit: roll the environment itself.
        config = {**config, "system": {**config["system"], "compiled": False}}
    learner = cfg.build_learner(config)
    t = min(learner.sample_times)
    if isinstance(learner, GymSDQL):
        if learner.inner_steps_ is None:  # a SampledDataEnv: it holds T itself
            return learner.env
        k = learner.inner_steps_[learner.sample_times.index(t)]
        return SampleTimeWrapper(learner.env, k)
    return SampledDataEnv(learner.plant, learner.task, t, learner.h)


def suggest(
    config: dict[str, Any], episodes: int = 200, bins: int = 9, seed: int = 0
) -> GridSuggestion:
    """Roll out ``episodes`` random-policy episodes and propose a grid (module docstring)."""
    _validate.positive_int("--episodes", episodes)
    _validate.positive_int("--bins", bins, minimum=2)
    env = _environment(config)
    env.action_space.seed(seed)
    seen: list[np.ndarray] = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        seen.append(np.asarray(obs, dtype=np.float64))
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
            seen.append(np.asarray(obs, dtype=np.float64))
            done = bool(terminated or truncated)
    data = np.array(seen)
    data = data[np.all(np.isfinite(data), axis=1)]
    lo, hi = np.quantile(data, QUANTILES, axis=0)
    span = hi - lo
    low = lo - MARGIN * span
    high = hi + MARGIN * span
    space = getattr(env, "observation_space", None)
    if space is not None and hasattr(space, "low"):
        low = np.maximum(low, np.where(np.isfinite(space.low), space.low, -np.inf))
        high = np.minimum(high, np.where(np.isfinite(space.high), space.high, np.inf))
    flat = span <= 1e-9 * np.maximum(1.0, np.abs(hi))
    # A dimension that did not move: a small range around its value, two bins.
    low = np.where(flat, lo - 0.5, low)
    high = np.where(flat, hi + 0.5, high)
    counts = np.where(flat, 2, bins)
    learner = cfg.build_learner(config)
    layout = spaces.layout_of(env)
    limits = getattr(getattr(learner, "task", None), "failure_limits", None)
    limits = limits or (None,) * data.shape[1]
    sources = [FROM_ROLLOUTS] * data.shape[1]
    for c in range(data.shape[1]):
        exact = layout.exact[c] or _integer_values(data[:, c], layout.low[c], layout.high[c])
        if exact is not None:
            low[c], high[c], counts[c] = exact
            sources[c] = FROM_VALUES
        elif limits[c] is not None:
            low[c], high[c] = limits[c]
            counts[c] = bins
            sources[c] = FROM_LIMIT
    return GridSuggestion(
        tuple(learner.obs_names),
        [float(v) + 0.0 for v in low],  # + 0.0 turns -0.0 (LunarLander's bounds) into 0
        [float(v) + 0.0 for v in high],
        [int(b) for b in counts],
        [float(v) for v in data.min(axis=0)],
        [float(v) for v in data.max(axis=0)],
        int(data.shape[0]),
        sources,
    )


def _integer_values(seen: np.ndarray, low: float, high: float) -> spaces.Exact:
    """The exact grid of a dimension that only took whole numbers, else ``None``: its
    space's bounds where they are whole and finite, else the values seen, with at most
    :data:`MAX_EXACT_VALUES` points."""
    if seen.size == 0 or not np.all(seen == np.round(seen)):
        return None
    lo, hi = float(seen.min()), float(seen.max())
    if all(np.isfinite(b) and b == round(b) for b in (low, high)) and low <= lo and hi <= high:
        lo, hi = float(low), float(high)
    count = round(hi - lo) + 1
    if count > MAX_EXACT_VALUES or count == 1:  # one value: left to the flat rule
        return None
    return (lo, max(hi, lo + 1.0), max(count, 2))
