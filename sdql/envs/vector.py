"""N copies of a plant under a task as one ``gymnasium.vector.VectorEnv``, stepped in one
compiled call.

:class:`SampledDataVectorEnv` runs ``num_envs`` copies of any compiled plant and task
(a built-in plant, one of your own, or a compiled twin of a Gymnasium environment)
through the pair callbacks of :mod:`sdql.tasks.pair`, the ones the training loop
calls: one call of :func:`vector_step` commands, holds, scores and observes every
copy, and resets the copies that ended on the step before. The function is the same
machine code for every pair (it reaches a pair only through the callbacks' addresses),
compiled once per machine.

It is exactly ``num_envs`` :class:`~sdql.envs.SampledDataEnv` side by side, step for
step, under Gymnasium 1.x's autoreset semantics (``AutoresetMode.NEXT_STEP``, the
default): a copy that terminates or truncates returns its last observation, and the
next ``step`` resets it (its action is ignored there, its reward is 0). With
``autoreset_mode="SameStep"`` (``AutoresetMode.SAME_STEP``) a copy that ends is reset
in the same ``step``, which returns its first observation and puts its last in
``info["final_obs"]`` (mask ``_final_obs``), as ``SyncVectorEnv`` does: the semantics of
Stable-Baselines3's ``VecEnv`` (:class:`sdql.envs.sb3.SB3VecEnv` adapts it). ``reset(seed=s)`` seeds copy
``i`` with ``s + i`` (a list gives each its own), as ``SyncVectorEnv`` does, and each
copy draws its starts from its own generator the way one environment does; a copy's
sample time is ``sample_times[i]``, settable per copy between its episodes
(:meth:`set_sample_times`).

``info`` holds, per copy, ``success`` and ``outcome`` (the outcome's code of
:mod:`sdql.tasks.base`, 0 while running) with the masks ``_success`` and ``_outcome``
true on the copies that ended at this step, and ``rk4_steps``.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from sdql import _validate, compiled
from sdql.integrate import DEFAULT_STEP, check_step, work_array
from sdql.tasks.base import GOAL, RUNNING, TIMEOUT, all_finite, timed_out
from sdql.tasks.kinds import adapted
from sdql.tasks.pair import pair_addresses, sizes_of


@compiled.template(allocates=False)
def vector_step(
    start_fn, step_fn, sizes, actions, resetting, uniforms, states, prev_states, ctrls,
    us, params, tp, sample_times, h, work, out, obs, times, max_time,
    rewards, terminated, truncated, outcomes, rk4_steps,
):  # fmt: skip
    """Every copy one step: copies with ``resetting[i]`` start an episode from
    ``uniforms[i]``, the others hold ``actions[i]`` for ``sample_times[i]``. Writes the
    rewards, ends, outcome codes and RK4 steps; returns the copies that ended."""  # pragma: no cover
    ended = 0
    for i in range(actions.shape[0]):
        t = sample_times[i]
        state, prev_state, ctrl, observed = states[i], prev_states[i], ctrls[i], obs[i]
        if resetting[i]:
            compiled.call_address(start_fn, (sizes, uniforms[i], tp, state, prev_state, ctrl, observed, t))  # fmt: skip
            times[i] = 0.0
            rewards[i], terminated[i], truncated[i], outcomes[i], rk4_steps[i] = 0.0, False, False, RUNNING, 0  # fmt: skip
            continue
        for j in range(observed.shape[0]):
            out[2 + j] = observed[j]  # the observation before, kept if this step diverges
        status = compiled.call_address(step_fn, (actions[i], t, h, sizes, state, prev_state, ctrl, us[i], tp, params, observed, work, out))  # fmt: skip
        if not all_finite(state):  # a diverged state: the last observation stays
            for j in range(observed.shape[0]):
                observed[j] = out[2 + j]
        times[i] += t
        rewards[i] = out[0]
        rk4_steps[i] = int(out[1])
        terminated[i] = status != RUNNING
        truncated[i] = status == RUNNING and timed_out(times[i], max_time)
        outcomes[i] = TIMEOUT if truncated[i] else status
        if terminated[i] or truncated[i]:
            ended += 1
    return ended


@functools.cache
def _vector_kernel() -> Any:
    return compiled.specialise([vector_step], {}, "vector")["vector_step"]


class SampledDataVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of ``plant`` under ``task``, one compiled call per step.

    Parameters
    ----------
    plant, task : dataclasses
        The plant and its task (adapted as a config adapts them).
    sample_time : float or sequence of float
        Sample time T in s, for every copy or one per copy.
    num_envs : int
        Copies (>= 1).
    h : float or None
        Largest RK4 step in s (``learning.h``, 0.01 s by default); for a compiled twin,
        one step of its environment (by default the environment's own ``dt``).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(
        self,
        plant: Any,
        task: Any,
        sample_time: float | Sequence[float],
        num_envs: int = 1,
        h: float | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ):
        self.num_envs = _validate.positive_int("num_envs", num_envs)
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.plant = plant
        self.task = adapted(task, plant)
        if h is None:
            twin = hasattr(plant, "hold_bindings")
            h = getattr(plant, "env_dt", None) if twin else DEFAULT_STEP
            if h is None:
                raise ValueError(f"h must be given: {type(plant).__name__} has no step of its own")
        self.h = _validate.positive("h", h)
        self.sample_times = np.zeros(self.num_envs)
        self.set_sample_times(sample_time)
        n_obs, n_actions = int(self.task.n_obs), int(self.task.n_actions)
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (n_obs,), np.float64)
        self.single_action_space = gym.spaces.Discrete(n_actions)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._start_fn, self._step_fn = pair_addresses(plant, self.task, "exact")
        self._sizes = sizes_of(plant, self.task)
        n, (n_states, n_inputs, n_ctrl, _, n_uniforms) = self.num_envs, self._sizes[:5]
        self._tp, self._params = self.task.as_array(), plant.as_array()
        self.states = np.zeros((n, n_states))
        self._prev = np.zeros((n, n_states))
        self._ctrls = np.zeros((n, n_ctrl))
        self._us = np.zeros((n, n_inputs))
        self._obs = np.zeros((n, n_obs))
        self._uniforms = np.zeros((n, n_uniforms))
        self._work = work_array(int(n_states))
        self._out = np.zeros(2 + n_obs)
        self.times = np.zeros(n)
        self._rewards = np.zeros(n)
        self._terminated = np.zeros(n, dtype=np.bool_)
        self._truncated = np.zeros(n, dtype=np.bool_)
        self._outcomes = np.zeros(n, dtype=np.int64)
        self._rk4 = np.zeros(n, dtype=np.int64)
        self._resetting = np.zeros(n, dtype=np.bool_)
        self._generators = [np.random.default_rng() for _ in range(n)]
        self._success_timeout = bool(getattr(self.task, "success_on_timeout", False))
        self._kernel = _vector_kernel()
        self._started = False

    def set_sample_times(self, sample_time: float | Sequence[float]) -> None:
        """Each copy's T in s from now on (one value for all, or one per copy)."""
        times = np.broadcast_to(np.asarray(sample_time, dtype=np.float64), (self.num_envs,))
        for i, t in enumerate(times):
            _validate.positive(f"sample_time[{i}]" if np.ndim(sample_time) else "sample_time", t)
        check_step(self.plant, sorted(set(times.tolist())), self.h)
        self.sample_times[:] = times

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every copy; ``options`` may set ``sample_time`` (one or one per copy)."""
        options = dict(options or {})
        unknown = sorted(set(options) - {"sample_time"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: sample_time")
        if "sample_time" in options:
            self.set_sample_times(options["sample_time"])
        if seed is not None:
            seeds = (
                [int(seed) + i for i in range(self.num_envs)]
                if isinstance(seed, int | np.integer)
                else [int(s) for s in seed]
            )
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be one int or {self.num_envs} ints, got {seed!r}")
            self._generators = [gym.utils.seeding.np_random(s)[0] for s in seeds]
        self._resetting[:] = True
        self._step(np.zeros(self.num_envs, dtype=np.int64))
        self._resetting[:] = False
        self._started = True
        return self._obs.copy(), {}

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        chosen = np.asarray(actions)
        if chosen.shape != (self.num_envs,) or chosen.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be {self.num_envs} integers in [0, {self.task.n_actions - 1}], "
                f"got {actions!r}"
            )
        if chosen.size and (chosen.min() < 0 or chosen.max() >= self.task.n_actions):
            raise ValueError(
                f"actions must be integers in [0, {self.task.n_actions - 1}], got {chosen.tolist()}"
            )
        resetting = self._resetting.copy()
        self._step(chosen.astype(np.int64, copy=False))
        ended = self._terminated | self._truncated
        success = (self._outcomes == TIMEOUT) & self._success_timeout
        success |= self._terminated & (self._outcomes == GOAL)
        info: dict[str, Any] = {
            "success": success,
            "_success": ended,
            "outcome": self._outcomes.copy(),
            "_outcome": ended,
            "rk4_steps": self._rk4.copy(),
            "_rk4_steps": ~resetting,
        }
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            final = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(ended):
                final[i] = self._obs[i].copy()
            info["final_obs"], info["_final_obs"] = final, ended.copy()
            if ended.any():
                self._restart(np.flatnonzero(ended))
        else:
            self._resetting[:] = ended  # NEXT_STEP: these start again on the next call
        return (
            self._obs.copy(),
            self._rewards.copy(),
            self._terminated.copy(),
            self._truncated.copy(),
            info,
        )

    def _restart(self, copies: np.ndarray) -> None:
        """Start the episodes of ``copies`` now (SAME_STEP), leaving every other copy and
        this step's rewards and ends as they are: one compiled call over those copies'
        rows, copied out and back."""
        rows = [self.states, self._prev, self._ctrls, self._us, self._obs, self.times]
        own = [a[copies].copy() for a in rows]
        uniforms = np.stack([self._generators[i].random(self._uniforms.shape[1]) for i in copies])
        n = copies.size
        scratch = [np.zeros(n), np.zeros(n, np.bool_), np.zeros(n, np.bool_),
                   np.zeros(n, np.int64), np.zeros(n, np.int64)]  # fmt: skip
        self._kernel(
            self._start_fn, self._step_fn, self._sizes, np.zeros(n, np.int64),
            np.ones(n, np.bool_), uniforms, own[0], own[1], own[2], own[3], self._params,
            self._tp, self.sample_times[copies], self.h, self._work, self._out, own[4],
            own[5], float(self.task.max_time), *scratch,
        )  # fmt: skip
        for array, mine in zip(rows, own, strict=True):
            array[copies] = mine

    def _step(self, actions: np.ndarray) -> None:
        for i in np.flatnonzero(self._resetting):
            self._uniforms[i] = self._generators[i].random(self._uniforms.shape[1])
        self._kernel(
            self._start_fn, self._step_fn, self._sizes, actions, self._resetting,
            self._uniforms, self.states, self._prev, self._ctrls, self._us, self._params,
            self._tp, self.sample_times, self.h, self._work, self._out, self._obs,
            self.times, float(self.task.max_time), self._rewards,
            self._terminated, self._truncated, self._outcomes, self._rk4,
        )  # fmt: skip


def _autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    allowed = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    try:
        chosen = AutoresetMode(mode)
    except ValueError:
        chosen = None
    if chosen not in allowed:
        raise ValueError(
            f"autoreset_mode must be one of {', '.join(m.value for m in allowed)}, got {mode!r}"
        )
    assert chosen is not None
    return chosen


def from_single(entry_point: str, num_envs: int = 1, **kwargs: Any) -> SampledDataVectorEnv:
    """The vector env of a registered single environment: ``entry_point`` built with
    ``kwargs`` gives the plant, task, sample time and step (``gymnasium.make_vec``'s
    ``vector_entry_point``)."""
    from gymnasium.envs.registration import load_env_creator

    kwargs.pop("max_episode_steps", None)  # the task's max_time is the limit
    mode = kwargs.pop("autoreset_mode", AutoresetMode.NEXT_STEP)
    single: Any = load_env_creator(entry_point)(**kwargs)
    return SampledDataVectorEnv(
        single.plant, single.task, single.sample_time, num_envs=num_envs, h=single.h,
        autoreset_mode=mode,
    )  # fmt: skip


def twin_vector(
    env_id: str,
    num_envs: int = 1,
    step: float | None = None,
    sample_time: float | None = None,
    **kwargs: Any,
) -> SampledDataVectorEnv:
    """The compiled twin of Gymnasium's ``env_id`` as a vector env (``gymnasium.make_vec``
    of ``sdql/CartPoleTwin-v1`` and the other twins): ``step`` is one environment step
    (its ``dt`` by default), ``sample_time`` the hold (one step by default), ``kwargs``
    those of the environment the twin has (``max_episode_steps``)."""
    from sdql.envs.twins import twin

    mode = kwargs.pop("autoreset_mode", AutoresetMode.NEXT_STEP)
    plant, task, h = twin(env_id, kwargs, step)
    hold = h if sample_time is None else sample_time
    return SampledDataVectorEnv(plant, task, hold, num_envs, h, autoreset_mode=mode)
