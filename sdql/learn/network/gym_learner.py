"""SDQL with DQN on any Python Gymnasium environment: :class:`GymNetworkSDQL`.

:class:`~sdql.learn.network.learner.NetworkSDQL` with its copies made of a Python
Gymnasium environment (Box2D, MuJoCo, your own) instead of a compiled plant: a
``gymnasium.vector.SyncVectorEnv`` (or ``AsyncVectorEnv``) of ``copies`` copies, each
held for T / ``inner_dt`` of the environment's steps as GymSDQL holds it, its episodes
ended and judged by the success rule as GymSDQL judges them
(:mod:`sdql.learn.network.copies`). The network, its updates, the replay buffer, the
choice of T, the workable search and the checkpoint of everything learned are
NetworkSDQL's.

The observation may be a ``Box`` of any shape (flattened), or any space
:mod:`sdql.envs.spaces` reads; the actions ``Discrete``, or a ``Box`` binned by
``action_bins``. ``grid``'s ``low`` and ``high`` scale the network's input to [−1, 1]
as for a compiled plant (its ``bins`` are unused); left out, the observation space's
own bounds do, when they are all finite (LunarLander-v3's are; CartPole-v1's
velocities are not, and need a grid, e.g. from ``sdql grid suggest``).

Seeds: copy i of the training copies starts from an integer seed of child i of the
network's stream (:data:`~sdql.learn.network.learner.NETWORK`), and continues its own
``np_random`` from there; evaluations seed their copies from the evaluation stream. The
same seed and settings give the same run. A checkpoint holds, besides what NetworkSDQL
holds, each copy's episode in flight (the seed or generator state it started from and
its actions), and a resumed run replays it (:meth:`GymCopies.restore
<sdql.learn.network.copies.GymCopies.restore>`), so it continues bit for bit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import gymnasium as gym
import numpy as np

from sdql import settings
from sdql.envs import spaces
from sdql.envs.base import SampledDataEnv
from sdql.envs.success import THRESHOLD_KEYS
from sdql.learn.base import SampledDataLearner
from sdql.learn.gym_loop import (
    _env_spec,
    _inner_steps,
    _resolved_inner_dt,
    rebuild_spec,
    time_limit,
)
from sdql.learn.network.copies import GymCopies, adapt
from sdql.learn.network.learner import NetworkSDQL
from sdql.learn.network.torch_setup import torch
from sdql.learn.qtable import QGrid
from sdql.learn.schedules import EpsilonSchedule
from sdql.learn.selection import AutoCost, Workable
from sdql.settings import Namer, argument_name

#: Copies of the environment a greedy evaluation steps together, at most (each a
#: Python environment of its own, kept between evaluations and seeded afresh).
EVALUATION_COPIES = 64


class EnvFacts(NamedTuple):
    """What :meth:`GymNetworkSDQL.check_env_settings` reads off the adapted environment."""

    n_actions: int
    action_start: int
    obs_names: tuple[str, ...]
    inner_dt: float
    inner_steps: tuple[int, ...]
    spec: dict[str, Any]


def scale_of(env: gym.Env, name: str = "grid") -> QGrid:
    """The input scale of an adapted environment whose grid is left out: its observation
    space's bounds (two grid points per dimension, unused by the network); ValueError
    in one line naming the dimensions without finite bounds."""
    layout = spaces.layout_of(env)
    low, high = np.asarray(layout.low), np.asarray(layout.high)
    unbounded = [
        n
        for n, lo, hi in zip(layout.names, low, high, strict=True)
        if not np.isfinite([lo, hi]).all()
    ]
    if unbounded:
        raise ValueError(
            f"{name} is required: {', '.join(unbounded)} of {layout.ndim} observation "
            "dimensions have no finite bounds to scale the network's input by; give low "
            "and high per dimension (bins are unused), e.g. from `sdql grid suggest`"
        )
    flat = [c for c in range(layout.ndim) if not high[c] > low[c]]
    if flat:
        raise ValueError(f"{name} is required: observation dimension(s) {flat} have low == high")
    return QGrid(tuple(float(v) for v in low), tuple(float(v) for v in high), (2,) * layout.ndim)


@settings.learner_signature(settings.COMMON, settings.GYM, settings.NETWORK)
class GymNetworkSDQL(NetworkSDQL):
    """SDQL on a neural Q-function, on copies of a Python Gymnasium environment (see the
    module docstring).

    Parameters
    ----------
    env : gymnasium.Env
        One environment made by ``gymnasium.make`` (its copies are made again from its
        spec), not a vector env, nor a :class:`~sdql.envs.SampledDataEnv` (whose plant
        and task :class:`NetworkSDQL` takes).
    grid : QGrid or None
        Each observation's scale (``low`` and ``high`` map to −1 and 1 at the input);
        ``None``: the observation space's bounds, which must then be finite.
    action_bins : int, list of int or None
        Bins per dimension of a ``Box`` action space (``system.action_bins``).

    Notes
    -----
    The other keyword arguments are the settings of :mod:`sdql.settings`, groups
    ``common``, ``gym`` (``inner_dt``, ``success``) and ``network``.
    """

    inner_dt: float | None
    success: str
    action_bins: int | list[int] | tuple[int, ...] | None
    vector: str
    threads: int
    double_q: bool

    settings_groups = (settings.COMMON, settings.GYM, settings.NETWORK)
    #: The environment is saved as its Gymnasium spec (see ``get_params``).
    _unsaved_params = ("env",)
    _extra_state = (*NetworkSDQL._extra_state, "env_episodes")

    # The constructor's body: its arguments differ from the parent's as __init__'s may.
    def _init(  # type: ignore[override]
        self,
        env: gym.Env,
        grid: QGrid | None = None,
        *,
        action_bins: int | list[int] | tuple[int, ...] | None = None,
        **values: Any,
    ):
        torch()  # the extra, or one line naming it
        adapted = adapt(env, action_bins, "action_bins")
        SampledDataLearner.__init__(self, scale_of(adapted) if grid is None else grid, **values)
        self.hidden = tuple(int(w) for w in self.hidden)
        self.env = env
        self.action_bins = action_bins
        facts = self.check_env_settings(adapted, self.settings_values())
        self._facts = facts
        self._adapted = adapted
        #: k = T / inner_dt for each candidate T, as GymSDQL's ``inner_steps_``.
        self.inner_steps_ = facts.inner_steps
        self._evaluators: dict[int, GymCopies] = {}
        # The wrapper binning a Box action space, to give predict's actions in env's space.
        self._binned: gym.wrappers.DiscretizeAction | None = None
        layer: Any = adapted
        while layer is not env and isinstance(layer, gym.Wrapper):
            if isinstance(layer, gym.wrappers.DiscretizeAction):
                self._binned = layer
            layer = layer.env
        from sdql.learn.selection import parse as parse_selection

        self._workable = parse_selection(self.selection)
        low = np.asarray(self.grid.low, dtype=np.float64)
        high = np.asarray(self.grid.high, dtype=np.float64)
        self._center, self._half = (high + low) / 2.0, (high - low) / 2.0
        self.reset_learning()

    # BEGIN GymNetworkSDQL.__init__: generated from sdql.settings by `python -m sdql._signatures --write`
    if TYPE_CHECKING:

        def __init__(
            self,
            env: gym.Env,
            grid: QGrid | None = None,
            *,
            action_bins: int | list[int] | tuple[int, ...] | None = None,
            alpha: float = 0.1,
            gamma: float = 0.9,
            epsilon: EpsilonSchedule | float = 0.1,
            memory_budget: int = 2147483648,
            record_curves: bool = True,
            sample_times: Sequence[float] = (0.01,),
            shaping: str = "none",
            shaping_form: str = "multiplicative",
            epsilon_sample_time: EpsilonSchedule | float = 0.7,
            alpha_sample_time: float | None = None,
            selection: str | Workable = "value",
            share: str = "none",
            sample_time_width: float | None = None,
            decision_cost: float | str | AutoCost = 0.0,
            value_return: str = "average",
            seed: int = 0,
            hidden: Sequence[int] = (256, 256),
            learning_rate: float = 0.00063,
            batch_size: int = 128,
            buffer_size: int = 50000,
            learning_starts: int = 0,
            train_every: int = 4,
            gradient_steps: int = -1,
            target_update: int = 250,
            max_grad_norm: float = 10.0,
            copies: int = 8,
            double_q: bool = False,
            vector: str = "sync",
            threads: int = 1,
            inner_dt: float | None = None,
            success: str = "auto",
        ) -> None: ...

    else:
        __init__ = _init
    # END GymNetworkSDQL.__init__

    # ------------------------------------------------------------------ setup
    @property
    def n_actions(self) -> int:
        return self._facts.n_actions

    @property
    def obs_names(self) -> tuple[str, ...]:
        return self._facts.obs_names

    @classmethod
    def check_env_settings(
        cls, env: gym.Env, values: Mapping[str, Any], name: Namer = argument_name
    ) -> EnvFacts:
        """Every check of the settings ``values`` on the adapted environment ``env``
        (:func:`sdql.learn.network.copies.adapt`), without building a learner."""
        if isinstance(env.unwrapped, SampledDataEnv):
            raise ValueError(
                f"env is a SampledDataEnv ({type(env.unwrapped).__name__}): NetworkSDQL takes "
                "its plant and task, and steps its copies in one compiled call"
            )
        action_space = env.action_space
        if not isinstance(action_space, gym.spaces.Discrete):
            raise ValueError(
                f"env.action_space must be gymnasium.spaces.Discrete, got {action_space!r} "
                "(bin a Box one with action_bins = N)"
            )
        obs_space = env.observation_space
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError(f"env.observation_space must be a Box, got {obs_space!r}")
        if values["success"] in THRESHOLD_KEYS:
            raise ValueError(
                f"{name('success')} = {values['success']!r} needs its threshold: wrap the env "
                f"in sdql.envs.success.SuccessRule(env, {values['success']!r}, X) and pass "
                f"{name('success')}='info'"
            )
        obs_names = spaces.layout_of(env).names
        cls.check_network(dict(values), int(action_space.n), obs_names, name)
        dt = _resolved_inner_dt(env, values["inner_dt"], name("inner_dt"))
        times = name("sample_times")
        steps = tuple(
            _inner_steps(t, dt, f"{times}[{i}]") for i, t in enumerate(values["sample_times"])
        )
        limit = time_limit(env, values["inner_dt"])
        cls.check_time_limit(
            values["sample_times"], limit, "the environment's max_episode_steps × inner_dt", name
        )
        spec = rebuild_spec(env)
        if spec is None:
            raise ValueError(
                "env cannot be made again from its spec (made without gymnasium.make, with "
                "arguments JSON cannot hold, or wrapped in a wrapper that does not record "
                "its arguments): the network's copies are each made with gymnasium.make"
            )
        return EnvFacts(int(action_space.n), int(action_space.start), obs_names, dt, steps, spec)

    # ------------------------------------------------------------ the copies
    def _copies(self, n: int, sample_time: float, vector: str) -> GymCopies:
        facts = self._facts
        return GymCopies(
            facts.spec, n, sample_time, facts.inner_dt, self.success, facts.action_start, vector
        )

    def _start_copies(self, seeds: list[int]) -> Any:
        old = self.__dict__.get("_env")
        if isinstance(old, GymCopies):
            old.close()
        env = self._copies(self.copies, self.sample_times[0], self.vector)
        env.reset_at_next_step(seeds)
        return env

    def _evaluation_copies(self, n: int, run_t: float) -> Any:
        # Kept between evaluations (making a Python environment costs), in this
        # process, and seeded afresh by every evaluation's reset.
        _inner_steps(run_t, self._facts.inner_dt, "sample_time")
        env = self._evaluators.get(n)
        if env is None:
            env = self._evaluators[n] = self._copies(n, run_t, "sync")
        env.sample_times[:] = run_t
        return env

    @property
    def _state_names(self) -> tuple[str, ...]:
        return self.obs_names  # a Python environment's state is its own: its observations

    def _success(self, outcome: int, info: dict[str, Any], i: int) -> bool:
        return bool(info["success"][i])

    def _copies_arrays(self) -> dict[str, np.ndarray]:
        return self._env.arrays()

    def _restore_copies(self, arrays: dict[str, np.ndarray]) -> None:
        self._env.restore(arrays, self._facts.spec["id"])

    def compiled_functions(self) -> list[Any]:
        return []  # a Python environment: nothing compiled

    def close(self) -> None:
        """Close every copy (the worker processes of ``vector = "async"``)."""
        for env in (self._env, *self._evaluators.values()):
            env.close()
        self._evaluators = {}

    # --------------------------------------------------------------- acting
    def controller(
        self, sample_time: float | None = None, epsilon: float | None = None, rng: Any = None
    ) -> Any:
        """Not yet for a Python environment's network: ``NotImplementedError`` in one line
        saying what is its policy instead."""
        raise NotImplementedError(
            "controller() does not run on a GymNetworkSDQL yet: its policy is "
            "learner.predict(obs) at every step of sdql.envs.SampleTimeWrapper(env, k), "
            "k = T / inner_dt (learner.inner_steps_)"
        )

    def _observation_rows(self, observation: Any) -> tuple[np.ndarray, bool]:
        """Rows of the network's input from an observation of ``env`` (a Box of any shape
        as the environment gives it, before a config's flattening, or flattened), one
        or a batch."""
        raw: Any = None  # a Box of more than one dimension, before it is flattened
        layer: Any = self.env
        while raw is None and isinstance(layer, gym.Wrapper):
            if isinstance(layer, gym.wrappers.FlattenObservation):
                raw = layer.env.observation_space
            layer = layer.env
        if raw is None and len(self.env.observation_space.shape or ()) > 1:
            raw = self.env.observation_space
        if raw is not None:
            arr = np.asarray(observation)
            shape = tuple(raw.shape)
            if arr.dtype.kind in "biuf" and (arr.shape == shape or arr.shape[1:] == shape):
                rows = arr.astype(np.float64).reshape(-1, int(np.prod(shape)))
                if not np.isfinite(rows).all():
                    raise ValueError(
                        f"observation must be finite numbers of shape {shape}, got a NaN or "
                        "an infinite value"
                    )
                return rows, arr.shape != shape
        if raw is self.env.observation_space:
            raise ValueError(
                f"observation must be numbers of shape {raw.shape} (env.observation_space), "
                f"or a batch of them, got {np.shape(observation)}"
            )
        return spaces.observation_rows(self.env.observation_space, observation, self.obs_names)

    def _env_actions(self, indices: np.ndarray, batched: bool) -> Any:
        """Actions of ``env.action_space``: the index plus the space's start, or the
        centre of its bin for a Box space binned by ``action_bins``."""
        actions = indices + self._facts.action_start
        if self._binned is None:
            return actions if batched else int(actions[0])
        binned = self._binned
        shape = binned.env.action_space.shape
        centres = [binned.action(int(a)) for a in actions]
        stacked = np.stack(centres) if centres else np.zeros((0, *(shape or ())))
        return stacked if batched else centres[0]

    # ---------------------------------------------------------- persistence
    def get_params(self) -> dict[str, Any]:
        return {**super().get_params(), "env": _env_spec(self.env)}

    @classmethod
    def from_params(cls, params: dict[str, Any], env: gym.Env | None = None) -> GymNetworkSDQL:
        p = dict(params)
        spec = p.pop("env", None)
        if env is None:
            if spec is None:
                raise ValueError(
                    "this GymNetworkSDQL was saved with an environment gymnasium.make cannot "
                    "rebuild; pass env= to load"
                )
            env = spaces.remake(spec["id"], spec["kwargs"], spec.get("wrappers", []))
        grid = p.pop("grid")
        return cls(env=env, grid=None if grid is None else cls._grid_from_params(grid), **p)
