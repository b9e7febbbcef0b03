"""A Gymnasium vector env as a Stable-Baselines3 ``VecEnv``: sdql's compiled copies
for SB3's algorithms.

Stable-Baselines3 (2.x) trains on its own ``VecEnv`` interface, not on
``gymnasium.vector.VectorEnv``. :class:`SB3VecEnv` wraps a vector env that resets a
copy in the step it ends (``autoreset_mode="SameStep"``), which is SB3's semantics: the
observation returned is the next episode's first, the last one is in the copy's
``info["terminal_observation"]``, and ``info["TimeLimit.truncated"]`` says whether the
episode was cut by its time limit. ::

    import gymnasium as gym
    from stable_baselines3 import DQN
    from sdql.envs.sb3 import SB3VecEnv

    venv = SB3VecEnv(gym.make_vec("sdql/CartPoleTwin-v1", num_envs=8, autoreset_mode="SameStep"))
    DQN("MlpPolicy", venv).learn(10_000)

Stable-Baselines3 is not a dependency of sdql: this module imports it when used.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode


def _vec_env_base() -> type:
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError:
        raise ImportError(
            "sdql.envs.sb3 needs Stable-Baselines3: pip install stable-baselines3"
        ) from None
    return VecEnv


def SB3VecEnv(vector_env: Any) -> Any:
    """``vector_env`` (a ``gymnasium.vector.VectorEnv`` in SAME_STEP autoreset mode) as an
    SB3 ``VecEnv``."""
    mode = vector_env.metadata.get("autoreset_mode")
    if mode != AutoresetMode.SAME_STEP:
        raise ValueError(
            "SB3VecEnv needs a vector env that resets in the step a copy ends: make it "
            f"with autoreset_mode='SameStep' (this one's is {mode!r})"
        )
    return _adapter()(vector_env)


def _adapter() -> type:
    base = _vec_env_base()

    class _SB3VecEnv(base):  # type: ignore[misc, valid-type]
        def __init__(self, vector_env: Any) -> None:
            self.venv = vector_env
            super().__init__(
                vector_env.num_envs,
                vector_env.single_observation_space,
                vector_env.single_action_space,
            )
            self._actions: np.ndarray | None = None

        def reset(self) -> np.ndarray:
            seeds = [s for s in self._seeds] if any(s is not None for s in self._seeds) else None
            obs, _ = self.venv.reset(seed=seeds, options=self._options[0] or None)
            self._reset_seeds()
            self._reset_options()
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)

        def step_wait(self) -> Any:
            assert self._actions is not None, "step_async first"
            obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
            dones = terminated | truncated
            infos: list[dict[str, Any]] = []
            for i in range(self.num_envs):
                one = {
                    k: v[i] for k, v in info.items()
                    if not k.startswith("_") and k != "final_obs" and info.get(f"_{k}", np.ones(self.num_envs, bool))[i]
                }  # fmt: skip
                if dones[i]:
                    one["terminal_observation"] = info["final_obs"][i]
                    one["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                infos.append(one)
            return obs, rewards.astype(np.float32), dones, infos

        def close(self) -> None:
            self.venv.close()

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            return [getattr(self.venv, attr_name) for _ in self._indices(indices)]

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            setattr(self.venv, attr_name, value)

        def env_method(
            self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any
        ) -> list[Any]:
            return [
                getattr(self.venv, method_name)(*args, **kwargs) for _ in self._indices(indices)
            ]

        def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
            return [False for _ in self._indices(indices)]

        def _indices(self, indices: Any) -> Sequence[int] | Iterable[int]:
            if indices is None:
                return range(self.num_envs)
            return [indices] if isinstance(indices, int) else indices

    return _SB3VecEnv
