"""N copies of a Python Gymnasium environment for the network learner, in a vector env.

:class:`GymCopies` steps ``n`` copies of any registered Gymnasium environment (Box2D,
MuJoCo, your own) through Gymnasium's own ``gymnasium.vector.SyncVectorEnv`` (the
default) or ``AsyncVectorEnv`` (``network.vector = "async"``, a process per copy), in
Gymnasium 1.x's autoreset mode ``NEXT_STEP``: a copy that terminates or truncates
returns its last observation, and the next step resets it (its action ignored, its
reward 0). That is the contract of :class:`~sdql.envs.vector.SampledDataVectorEnv`,
the compiled plants' vector env, so the network learner's loop runs on either.

Each copy is the environment as a config makes it (``gymnasium.make``, a ``Box`` action
binned by ``system.action_bins``, the observation flattened to one dimension, the
success rule directly around it), made again from its spec in every copy, and wrapped in
:class:`HeldCopy`: the :class:`~sdql.envs.SampleTimeWrapper` that holds each action for
k = T / ``inner_dt`` of the environment's steps, as GymSDQL holds it, and that records
its episode in flight: the seed or the generator state its episode started from, and
the actions since. A checkpoint holds those records, and a resumed run replays each
copy's episode from them (:meth:`GymCopies.restore`), which puts the environment back
exactly where it was for any environment whose randomness comes from its ``np_random``
(Gymnasium's contract) and whose steps are deterministic. The replay is checked: a copy
that does not come back to the observation it was saved at refuses the resume.

Why ``SyncVectorEnv`` by default: a step of LunarLander-v3 costs tens of microseconds
in this process, less than sending it to a worker process and back, and on a machine of
few cores worker processes take the cores the gradient steps need. Measured on this
machine's 2 shared cores, 8 copies under random actions: 13,400 environment steps/s
with ``SyncVectorEnv``, 4,400 with ``AsyncVectorEnv``. ``AsyncVectorEnv`` pays where
one step of the environment is slow (a large physics scene) and cores are free.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from sdql.envs import spaces
from sdql.envs.wrappers import SampleTimeWrapper

#: ``network.vector``: the Gymnasium vector env that steps the copies.
VECTORS = {"sync": gym.vector.SyncVectorEnv, "async": gym.vector.AsyncVectorEnv}


def adapt(
    env: gym.Env,
    action_bins: int | list[int] | tuple[int, ...] | None = None,
    name: str = "system.action_bins",
) -> gym.Env:
    """``env`` as the network takes it: :func:`sdql.envs.spaces.adapt`'s (binned
    actions, a discrete observation as its values), and a ``Box`` observation of any
    shape flattened to one dimension (``gymnasium.wrappers.FlattenObservation``)."""
    spaces.refuse_vector(env)
    env = spaces.discretize_actions(env, action_bins, name)
    space = env.observation_space
    if isinstance(space, gym.spaces.Box) and len(space.shape) != 1:
        env = gym.wrappers.FlattenObservation(env)
    return spaces.adapt(env)


class HeldCopy(SampleTimeWrapper):
    """One copy: each action held for ``k`` steps (:class:`~sdql.envs.SampleTimeWrapper`),
    the end of an episode decided by ``rule`` (``info["sdql_outcome"]``, an outcome code
    of :mod:`sdql.tasks.base`, and ``info["sdql_success"]``), and the episode in flight
    recorded in :attr:`record` for :meth:`replay`."""

    def __init__(self, env: gym.Env, k: int, rule: str):
        super().__init__(env, k)
        self.rule = rule
        self.record: dict[str, Any] | None = None
        #: A record to replay, set by ``GymCopies.restore`` (``set_attr`` reaches a
        #: worker process with it, then ``call("replay")`` replays it there).
        self.replay_record: dict[str, Any] | None = None
        self._restart = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        generator = None
        if seed is None:  # the episode continues the environment's own stream
            generator = self.env.unwrapped.np_random.bit_generator.state
        self._restart = False
        obs, info = super().reset(seed=seed, options=options)
        self.record = {"seed": seed, "generator": generator, "k": self.k, "actions": []}
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._restart:  # replayed to its end: this step starts the next, as autoreset does
            obs, info = self.reset()
            return obs, 0.0, False, False, info
        if self.record is not None:
            self.record["actions"].append(int(action))
        obs, reward, terminated, truncated, info = super().step(action)
        if terminated or truncated:
            from sdql.learn.gym_loop import _episode_end

            outcome, success = _episode_end(terminated, truncated, info, self.rule)
            info = {**info, "sdql_outcome": int(outcome), "sdql_success": bool(success)}
        return obs, reward, terminated, truncated, info

    def replay(self) -> Any:
        """Replay :attr:`replay_record` (an episode :attr:`record` held): its reset from
        the same seed or generator state, then its actions. Returns the observation it
        ends at; an episode that had ended starts the next at the next step."""
        record = self.replay_record
        self.replay_record = None
        if record is None:
            return None
        self.k = int(record["k"])
        state = record["generator"]
        if state is not None:
            generator = np.random.Generator(getattr(np.random, state["bit_generator"])())
            generator.bit_generator.state = state
            self.env.unwrapped.np_random = generator
        obs, _ = self.reset(seed=record["seed"])
        ended = False
        for action in record["actions"]:
            obs, _, terminated, truncated, _ = self.step(action)
            ended = bool(terminated or truncated)
        self._restart = ended
        return obs


def make_copy(spec: dict[str, Any], k: int, rule: str) -> gym.Env:
    """One copy made again from ``spec`` (:func:`sdql.learn.gym_loop.rebuild_spec` of the
    adapted environment), held for ``k`` steps; module level, so a worker process of
    ``AsyncVectorEnv`` can make it."""
    env = spaces.remake(spec["id"], dict(spec["kwargs"]), spec["wrappers"])
    return HeldCopy(env, k, rule)


def _masked(info: dict[str, Any], key: str, n: int, dtype: Any) -> np.ndarray:
    """``info[key]`` of a vector step where its mask ``_key`` is set, else zeros."""
    out = np.zeros(n, dtype=dtype)
    if key in info:
        mask = np.asarray(info[f"_{key}"], dtype=bool)
        out[mask] = np.asarray(info[key])[mask].astype(dtype)
    return out


class GymCopies:
    """``n`` copies of a Python Gymnasium environment in a Gymnasium vector env, read as
    :class:`~sdql.envs.vector.SampledDataVectorEnv` is read (module docstring).

    Parameters
    ----------
    spec : dict
        ``{"id", "kwargs", "wrappers"}`` of the adapted environment (its spec, with
        ``max_episode_steps``), from which every copy is made again.
    n : int
        Copies.
    sample_time : float
        T of every copy in s, until :attr:`sample_times` says otherwise.
    inner_dt : float
        One step of the environment in s.
    rule : str
        The success rule of GymSDQL's ``success`` (``"info"`` for an environment that
        a :class:`~sdql.envs.success.SuccessRule` wraps).
    action_start : int
        The start of the adapted ``Discrete`` action space.
    vector : str
        ``"sync"`` or ``"async"`` (:data:`VECTORS`).
    """

    def __init__(
        self,
        spec: dict[str, Any],
        n: int,
        sample_time: float,
        inner_dt: float,
        rule: str,
        action_start: int = 0,
        vector: str = "sync",
    ):
        self.num_envs = int(n)
        self.inner_dt = float(inner_dt)
        self.sample_times = np.full(self.num_envs, float(sample_time))
        self._holds = self._holds_of(self.sample_times)
        factory = functools.partial(make_copy, spec, int(self._holds[0]), rule)
        self.vector = vector
        self._vec = VECTORS[vector](
            [factory] * self.num_envs, autoreset_mode=AutoresetMode.NEXT_STEP
        )
        n_obs = int(np.prod(self._vec.single_observation_space.shape))
        self._obs = np.zeros((self.num_envs, n_obs))
        self._resetting = np.zeros(self.num_envs, dtype=np.bool_)
        self._action_start = int(action_start)
        self._pending: list[int] | None = None  # seeds of a reset at the next step

    @property
    def states(self) -> np.ndarray:
        """What a kept rollout records per step: the observations (the environment's
        state is its own)."""
        return self._obs

    def _holds_of(self, sample_times: np.ndarray) -> np.ndarray:
        return np.rint(sample_times / self.inner_dt).astype(np.int64)

    def _sync_holds(self) -> None:
        """Each copy's k from :attr:`sample_times`, sent where it changed (an episode's k
        is read only by its steps, so a copy starting at this step takes its own)."""
        holds = self._holds_of(self.sample_times)
        if not np.array_equal(holds, self._holds):
            self._vec.set_attr("k", [int(k) for k in holds])
            self._holds = holds

    def reset(self, *, seed: Sequence[int] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every copy now, copy ``i`` from ``seed[i]``."""
        self._sync_holds()
        obs, _ = self._vec.reset(seed=None if seed is None else [int(s) for s in seed])
        self._obs[:] = np.asarray(obs, dtype=np.float64).reshape(self._obs.shape)
        self._resetting[:] = False
        self._pending = None
        return self._obs.copy(), {}

    def reset_at_next_step(self, seed: Sequence[int]) -> None:
        """Start every copy at the next :meth:`step` (its action ignored, its reward 0),
        copy ``i`` from ``seed[i]``: the learner chooses each copy's T first."""
        self._pending = [int(s) for s in seed]
        self._resetting[:] = True

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Every copy one step (a copy that ended at the last step starts again)."""
        self._sync_holds()
        n = self.num_envs
        if self._pending is not None:
            obs, _ = self._vec.reset(seed=self._pending)
            self._pending = None
            rewards = np.zeros(n)
            terminated, truncated = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
            info: dict[str, Any] = {}
        else:
            obs, rewards, terminated, truncated, info = self._vec.step(
                np.asarray(actions, dtype=np.int64) + self._action_start
            )
        self._obs[:] = np.asarray(obs, dtype=np.float64).reshape(self._obs.shape)
        ended = np.asarray(terminated | truncated, dtype=bool)
        self._resetting[:] = ended
        out = {
            "outcome": _masked(info, "sdql_outcome", n, np.int64),
            "success": _masked(info, "sdql_success", n, np.bool_),
            "rk4_steps": _masked(info, "inner_steps", n, np.int64),
        }
        return (
            self._obs.copy(),
            np.asarray(rewards, dtype=np.float64),
            np.asarray(terminated, dtype=bool),
            np.asarray(truncated, dtype=bool),
            out,
        )

    # ------------------------------------------------------------ checkpoints
    def arrays(self) -> dict[str, np.ndarray]:
        """What a checkpoint holds of the copies: the observations, the ends, the T, and
        each copy's episode in flight (JSON: its seed or generator state, its k, its
        actions), or the seeds of a start still to come."""
        records = None if self._pending is not None else list(self._vec.get_attr("record"))
        episodes = {"pending": self._pending, "records": records}
        return {
            "env_obs": self._obs,
            "env_sample_times": self.sample_times,
            "env_resetting": self._resetting,
            "env_episodes": np.array(json.dumps(episodes)),
        }

    def restore(self, arrays: dict[str, np.ndarray], name: str) -> None:
        """The copies as :meth:`arrays` saved them, each episode replayed from its start;
        ValueError if a copy does not replay to the observation it was saved at (the
        environment ``name`` is then not deterministic under its seed)."""
        for key, target in (
            ("env_obs", self._obs),
            ("env_sample_times", self.sample_times),
            ("env_resetting", self._resetting),
        ):
            if key not in arrays:
                raise ValueError(
                    f"checkpoint lacks {key}: it is not of a Python environment's copies"
                )
            if arrays[key].shape != target.shape:
                raise ValueError(
                    f"checkpoint {key} has shape {arrays[key].shape}, the config gives "
                    f"{target.shape} (network.copies)"
                )
            target[...] = arrays[key]
        episodes = json.loads(str(arrays["env_episodes"]))
        if episodes["pending"] is not None:
            self._pending = [int(s) for s in episodes["pending"]]
            return
        self._pending = None
        self._vec.set_attr("replay_record", list(episodes["records"]))
        replayed = self._vec.call("replay")
        self._holds = self._holds_of(self.sample_times)
        self._holds[:] = [int(r["k"]) for r in episodes["records"]]
        for i, obs in enumerate(replayed):
            again = np.asarray(obs, dtype=np.float64).reshape(-1)
            if not np.array_equal(again, self._obs[i]):
                raise ValueError(
                    f"copy {i} of {name} did not replay its episode to the observation it "
                    "was saved at: the environment is not deterministic under its seed, so "
                    "the run cannot resume from this checkpoint"
                )

    def close(self) -> None:
        self._vec.close()
