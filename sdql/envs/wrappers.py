"""Sampled-data view of any Gymnasium environment with a fixed internal step."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from sdql import _validate


class SampleTimeWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Hold each action for ``k`` steps of the wrapped environment.

    The wrapped environment's own step (e.g. ``CartPole-v1``'s 0.02 s) becomes the
    integration step, and the sample time is ``k`` of them. Rewards of the held steps
    are summed; the step ends early, and reports it, as soon as the inner environment
    terminates or truncates. ``info`` is the last inner step's, plus ``inner_steps``.

    Parameters
    ----------
    env : gymnasium.Env
        Any environment; its action space is unchanged.
    k : int
        Inner steps per sample (>= 1). Changeable per episode with
        ``reset(options={"k": k})``; other options pass through to the inner reset.
    """

    def __init__(self, env: gym.Env, k: int):
        self.k = _validate.positive_int("k", k)
        gym.utils.RecordConstructorArgs.__init__(self, k=k)
        gym.Wrapper.__init__(self, env)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        options = dict(options or {})
        if "k" in options:
            self.k = _validate.positive_int("k", options.pop("k"))
        return self.env.reset(seed=seed, options=options or None)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        total = 0.0
        terminated = truncated = False
        obs: Any = None
        info: dict[str, Any] = {}
        inner = 0
        for inner in range(1, self.k + 1):  # noqa: B007 - the count is reported
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        info = {**info, "inner_steps": inner}
        return obs, total, terminated, truncated, info
