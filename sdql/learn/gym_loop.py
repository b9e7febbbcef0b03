"""Sampled-Data Q-learning (Alg. 3.1) on any Gymnasium environment, through its public API.

:class:`GymSDQL` is :class:`~sdql.learn.sdql.SDQL` with the episode loop written in
Python around ``env.reset`` and ``env.step``. Every numerical piece of the loop is the
compiled function the compiled loop (:func:`sdql.learn.kernels.run_episode` and
:func:`~sdql.learn.kernels.train_episodes`) calls: the ε schedule
(:func:`~sdql.learn.kernels.epsilon_at`, through :class:`EpsilonSchedule`), the ε-greedy
choice and its random tie-breaking, the k-NN lookup and estimate, the TD update, the
sample-time shaping and the xoshiro generator. The draws happen in the same order, so
on a :class:`~sdql.envs.SampledDataEnv` a GymSDQL run is step for step the compiled SDQL
run with the same seed, except for the initial states: those come from the
environment's ``np_random`` instead of the learner's xoshiro stream.

How the sample time T reaches the environment:

* ``env.unwrapped`` is a :class:`~sdql.envs.SampledDataEnv`: every episode starts with
  ``env.reset(options={"sample_time": T})``; ``inner_dt`` is ignored.
* any other environment is wrapped in :class:`~sdql.envs.SampleTimeWrapper`, which
  holds each action for k = T / ``inner_dt`` of the environment's own steps (set per
  episode with ``reset(options={"k": k})``). ``inner_dt`` defaults to
  ``env.unwrapped.dt``, else ``env.unwrapped.tau`` (``CartPole-v1``: 0.02 s). Every
  candidate T must be a whole multiple (>= 1) of ``inner_dt``. The reward of a held
  step is the sum of the inner rewards, and it is shaped as r = r_c f(T) (or
  r_c + f(T)) like the built-in plants' constant rewards.

The environment must end its episodes (terminate or truncate, e.g. through the
``TimeLimit`` of ``gymnasium.make``). A terminated transition does not bootstrap, a
truncated one does, as in the compiled loop (goal and boundary versus timeout).

Success, for :meth:`GymSDQL.evaluate` and the ``outcome`` curve: an episode succeeds if
the last step's ``info["success"]`` says so (a :class:`~sdql.envs.SampledDataEnv` always
reports it, following its task). Without that key it succeeds when it was truncated
rather than terminated, i.e. it survived to the time limit, the right reading for
balancing tasks such as ``CartPole-v1``; an environment whose termination means reaching
a goal should report ``info["success"]``. Outcome codes are those of
:mod:`sdql.tasks.base`: ``info["outcome"]`` when the environment names one, else
GOAL (terminated, success), BOUNDARY (terminated, no success) or TIMEOUT (truncated).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, cast

import gymnasium as gym
import numpy as np

from sdql import _validate
from sdql.envs.base import SampledDataEnv
from sdql.envs.wrappers import SampleTimeWrapper
from sdql.learn import kernels
from sdql.learn import rng as _rng
from sdql.learn.evaluation import Evaluation
from sdql.learn.qtable import DEFAULT_MEMORY_BUDGET, QGrid, estimate, neighbours
from sdql.learn.schedules import EpsilonSchedule
from sdql.learn.sdql import SDQL, validate_learning
from sdql.tasks.base import BOUNDARY, GOAL, OUTCOME_NAMES, TIMEOUT
from sdql.tasks.shaping import form_code, shaped_reward, shaping_code, shaping_factor

#: Called after each chunk of episodes; returning False stops :meth:`GymSDQL.learn`.
GymCallback = Callable[["GymSDQL"], bool | None]

#: Largest distance in s between a sample time and its multiple of ``inner_dt``.
_MULTIPLE_TOLERANCE = 1e-9

_OUTCOME_CODES = {name: code for code, name in OUTCOME_NAMES.items()}

# Children of SeedSequence(seed): 0 is the training xoshiro stream and 1 the evaluation
# stream, exactly as in SDQL; 2 seeds the environment's first training reset.
_TRAIN_STREAM, _EVAL_STREAM, _ENV_STREAM = 0, 1, 2


def _seed_int(sequence: np.random.SeedSequence) -> int:
    """An integer environment seed from a child of ``sequence`` (not its own words)."""
    return int(sequence.spawn(1)[0].generate_state(1, np.uint32)[0])


def _episode_end(terminated: bool, truncated: bool, info: dict[str, Any]) -> tuple[int, bool]:
    """Outcome code and success of an episode from its last step (see the module doc)."""
    success = bool(info["success"]) if "success" in info else (truncated and not terminated)
    outcome = info.get("outcome")
    if isinstance(outcome, str) and outcome in _OUTCOME_CODES and outcome != "running":
        return _OUTCOME_CODES[outcome], success
    if terminated:
        return (GOAL if success else BOUNDARY), success
    return TIMEOUT, success


class GymSDQL:
    """Learn a sample time and a policy together (Alg. 3.1) on a Gymnasium environment.

    Parameters
    ----------
    env : gymnasium.Env
        An environment with a ``Discrete`` action space and a 1-D ``Box`` observation.
    grid : QGrid
        Discretization of the observation and the k of the k-NN lookup.
    sample_times : sequence of float
        Candidate sample times T in s (> 0). One candidate is plain Q-learning.
    shaping, shaping_form, alpha, gamma, alpha_sample_time, epsilon, epsilon_sample_time
        As in :class:`~sdql.learn.sdql.SDQL`, with the same checks and messages.
    seed : int
        Root seed. The training generator is seeded exactly as SDQL's; the first
        training reset of the environment gets an integer seed from a third child
        stream, later resets pass ``seed=None`` and continue the environment's stream.
    inner_dt : float or None
        The wrapped environment's own step in s, for environments that are not a
        :class:`~sdql.envs.SampledDataEnv` (checked, then ignored, for one); ``None``
        reads ``env.unwrapped.dt`` or ``env.unwrapped.tau``.
    memory_budget : int
        Largest Q table allowed, in bytes.

    Attributes
    ----------
    q_table_ : numpy.ndarray
        ``(n_T, grid points, actions)``, one Q slice per candidate T.
    v_sample_time_, sample_time_visits_ : numpy.ndarray
        V_T of Eq. 3.1 and how many episodes ran at each T.
    rng_state_ : numpy.ndarray
        The xoshiro256** state of the learner's draws (ε-greedy choices, ties).
    counters_ : numpy.ndarray
        ``[decisions, environment steps]``; an environment step is one inner step of
        the wrapped environment (k per decision), or one sample of a SampledDataEnv.
    curves_ : dict of numpy.ndarray
        Per episode: ``sample_time_index``, ``average_reward``, ``steps``, ``outcome``.
    inner_steps_ : tuple of int or None
        k for each candidate T when the environment is wrapped, ``None`` otherwise.
    """

    def __init__(
        self,
        env: gym.Env,
        grid: QGrid,
        sample_times: Sequence[float] = (0.01,),
        shaping: str = "none",
        shaping_form: str = "multiplicative",
        alpha: float = 0.1,
        gamma: float = 0.9,
        alpha_sample_time: float | None = None,
        epsilon: EpsilonSchedule | float = 0.1,
        epsilon_sample_time: EpsilonSchedule | float = 0.7,
        seed: int = 0,
        inner_dt: float | None = None,
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
    ):
        self.env = env
        self.grid = grid
        self.sample_times = tuple(float(t) for t in sample_times)
        self.shaping = shaping
        self.shaping_form = shaping_form
        self.alpha = alpha
        self.gamma = gamma
        self.alpha_sample_time = alpha_sample_time
        self.epsilon = EpsilonSchedule.parse(epsilon, "learning.epsilon")
        self.epsilon_sample_time = EpsilonSchedule.parse(epsilon_sample_time, "sdql.epsilon")
        self.seed = seed
        self.inner_dt = inner_dt
        self.memory_budget = memory_budget
        self._validate()
        self.reset_learning()

    # ------------------------------------------------------------------ setup
    def _validate(self) -> None:
        env = self.env
        action_space = getattr(env, "action_space", None)
        if not isinstance(action_space, gym.spaces.Discrete):
            raise ValueError(
                f"env.action_space must be gymnasium.spaces.Discrete, got {action_space!r}"
            )
        obs_space = getattr(env, "observation_space", None)
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError(
                f"env.observation_space must be a 1-D gymnasium.spaces.Box, got {obs_space!r}"
            )
        self._sampled_data = isinstance(env.unwrapped, SampledDataEnv)
        self._n_actions = int(action_space.n)
        self._action_start = int(action_space.start)
        n_obs = int(obs_space.shape[0])
        if self._sampled_data:
            task = cast(SampledDataEnv, env.unwrapped).task
            obs_names = tuple(task.obs_names)
            self._n_uniforms = int(task.n_uniforms)
        else:
            obs_names = tuple(f"obs[{i}]" for i in range(n_obs))
            self._n_uniforms = 0
        # The sample times, shaping, step sizes, grid dimensions and memory budget get
        # SDQL's own checks (and messages), applied to this learner's settings.
        validate_learning(
            self.sample_times,
            self.shaping,
            self.shaping_form,
            self.alpha,
            self.gamma,
            self.alpha_sample_time,
            self.grid,
            obs_names,
            self._n_actions,
            self.memory_budget,
        )
        if self.inner_dt is not None:
            _validate.positive("inner_dt", self.inner_dt)
        if self._sampled_data:
            self.inner_steps_: tuple[int, ...] | None = None
            self._runner: gym.Env = env
        else:
            self.inner_steps_ = tuple(
                self._inner_steps(t, f"sdql.sample_times[{i}]")
                for i, t in enumerate(self.sample_times)
            )
            self._runner = SampleTimeWrapper(env, self.inner_steps_[0])

    def _resolved_inner_dt(self) -> float:
        if self.inner_dt is not None:
            return _validate.positive("inner_dt", self.inner_dt)
        base = self.env.unwrapped
        for name in ("dt", "tau"):
            value = getattr(base, name, None)
            if isinstance(value, int | float) and not isinstance(value, bool) and value > 0:
                return float(value)
        raise ValueError(
            f"inner_dt must be given: {type(base).__name__} has no positive dt or tau attribute "
            "giving the length of one of its steps in s"
        )

    def _inner_steps(self, sample_time: float, name: str) -> int:
        """k = T / inner_dt, or ``ValueError`` naming ``name`` unless a whole k >= 1."""
        dt = self._resolved_inner_dt()
        k = round(sample_time / dt)
        if k < 1 or abs(sample_time - k * dt) > _MULTIPLE_TOLERANCE:
            raise ValueError(
                f"{name} must be a whole multiple (>= 1) of the environment step "
                f"inner_dt = {dt:g} s, got {sample_time:g}"
            )
        return int(k)

    def reset_learning(self) -> None:
        """Forget everything learned: Q = 0, V_T = 0, fresh generators, no episodes."""
        n_t = len(self.sample_times)
        self.q_table_ = np.zeros((n_t, self.grid.n_cells, self._n_actions))
        self.v_sample_time_ = np.zeros(n_t)
        self.sample_time_visits_ = np.zeros(n_t, dtype=np.int64)
        streams = np.random.SeedSequence(self.seed).spawn(3)
        self.rng_state_ = _rng.new_state(streams[_TRAIN_STREAM])  # == SDQL's
        self._env_seed: int | None = _seed_int(streams[_ENV_STREAM])
        self.counters_ = np.zeros(2, dtype=np.int64)  # decisions, environment steps
        self.curves_ = {
            "sample_time_index": np.zeros(0, dtype=np.int64),
            "average_reward": np.zeros(0),
            "steps": np.zeros(0, dtype=np.int64),
            "outcome": np.zeros(0, dtype=np.int64),
        }
        self.wall_time_s_ = 0.0

    def _reset_options(self, sample_time: float, name: str) -> dict[str, Any]:
        if self._sampled_data:
            return {"sample_time": sample_time}
        return {"k": self._inner_steps(sample_time, name)}

    # -------------------------------------------------------------- episodes
    def _episode(
        self,
        q_slice: np.ndarray,
        sample_time: float,
        options: dict[str, Any],
        seed: int | None,
        epsilon: float,
        learn: bool,
        rng: np.ndarray,
        trajectory: list[np.ndarray] | None = None,
        actions: list[int] | None = None,
    ) -> tuple[int, float, int, bool, int]:
        """One episode, step for step :func:`kernels.run_episode`.

        Returns ``(steps, total shaped reward, outcome, success, environment steps)``.
        """
        grid = self.grid
        lookup = grid.arrays()  # low, spacing, sigma, bins, strides
        k = grid.k
        n_actions = self._n_actions
        ndim = grid.ndim
        idx = np.zeros(k, dtype=np.int64)
        idx_next = np.zeros(k, dtype=np.int64)
        # dist, pos, nearest, odo: the lookup's scratch arrays.
        scratch = (
            np.zeros(k),
            np.zeros(ndim),
            np.zeros(ndim, dtype=np.int64),
            np.zeros(ndim, dtype=np.int64),
        )
        q_now = np.zeros(n_actions)
        q_next = np.zeros(n_actions)
        factor = shaping_factor(shaping_code(self.shaping), sample_time)
        form = form_code(self.shaping_form)
        alpha = float(self.alpha)
        gamma = float(self.gamma)
        start = self._action_start
        base = self.env.unwrapped if self._sampled_data else None

        # The compiled loop draws the task's initial-state uniforms from the learner's
        # stream (fill_uniform) before its first action; here the environment draws them
        # from its own np_random. Drawing and discarding as many keeps the learner's
        # stream aligned, so every later choice sees the very same random numbers.
        if self._n_uniforms:
            _rng.fill_uniform(rng, np.empty(self._n_uniforms))
        obs, info = self._runner.reset(seed=seed, options=options)
        neighbours(self._as_obs(obs), *lookup, k, idx, *scratch)

        steps = 0
        env_steps = 0
        total = 0.0
        terminated = truncated = False
        while not (terminated or truncated):
            estimate(q_slice, idx, k, n_actions, q_now)
            action = int(kernels.epsilon_greedy(q_now, n_actions, epsilon, rng))
            if trajectory is not None and actions is not None:
                trajectory.append(self._snapshot(base, obs))
                actions.append(action + start)
            obs, r_c, terminated, truncated, info = self._runner.step(action + start)
            terminated = bool(terminated)
            truncated = bool(truncated)
            steps += 1
            env_steps += int(info.get("inner_steps", 1))
            reward = shaped_reward(float(r_c), factor, form)
            total += reward
            neighbours(self._as_obs(obs), *lookup, k, idx_next, *scratch)
            if learn:
                target = reward
                if not terminated:  # a truncation (timeout) bootstraps, a termination not
                    estimate(q_slice, idx_next, k, n_actions, q_next)
                    target += gamma * q_next.max()
                kernels.td_update(q_slice, idx, k, action, alpha * (target - q_now[action]))
            idx, idx_next = idx_next, idx
        if trajectory is not None:
            trajectory.append(self._snapshot(base, obs))
        outcome, success = _episode_end(terminated, truncated, info)
        return steps, total, outcome, success, env_steps

    def _as_obs(self, obs: Any) -> np.ndarray:
        arr = np.asarray(obs, dtype=np.float64)
        if arr.shape != (self.grid.ndim,):
            raise ValueError(
                f"env returned an observation of shape {arr.shape}, the grid needs "
                f"({self.grid.ndim},)"
            )
        return arr

    @staticmethod
    def _snapshot(base: Any, obs: Any) -> np.ndarray:
        """The plant state of a SampledDataEnv (as SDQL records it), else the observation."""
        if base is not None:
            return np.array(base.state, dtype=np.float64)
        return np.array(obs, dtype=np.float64)

    # --------------------------------------------------------------- learning
    @property
    def episodes_(self) -> int:
        """Episodes learned so far."""
        return int(self.curves_["steps"].shape[0])

    def learn(
        self, episodes: int, callback: GymCallback | None = None, chunk: int = 250
    ) -> GymSDQL:
        """Run ``episodes`` more episodes of Alg. 3.1, calling ``callback(self)`` every ``chunk``.

        Per episode, as :func:`kernels.train_episodes`: T by ε-greedy on V_T (only with
        more than one candidate), the episode with ε-greedy actions and Q updates, then
        V_T(T) ← V_T(T) + α_T (R − V_T(T)) with R the average shaped reward per decision.
        The result does not depend on ``chunk`` or on evaluations in between.
        """
        _validate.positive_int("learning.episodes", episodes, minimum=0)
        _validate.positive_int("chunk", chunk)
        start = self.episodes_
        stop = start + episodes
        curves = {}
        for name, arr in self.curves_.items():
            curves[name] = np.zeros(stop, dtype=arr.dtype)
            curves[name][:start] = arr
        n_t = len(self.sample_times)
        alpha_t = float(self.alpha if self.alpha_sample_time is None else self.alpha_sample_time)
        rng = self.rng_state_
        done = start
        began = time.perf_counter()
        try:
            for episode in range(start, stop):
                eps_a = self.epsilon(episode)
                eps_t = self.epsilon_sample_time(episode)
                i_t = (
                    int(kernels.epsilon_greedy(self.v_sample_time_, n_t, eps_t, rng))
                    if n_t > 1
                    else 0
                )
                sample_time = self.sample_times[i_t]
                options = self._reset_options(sample_time, f"sdql.sample_times[{i_t}]")
                seed, self._env_seed = self._env_seed, None
                steps, total, outcome, _, env_steps = self._episode(
                    self.q_table_[i_t],
                    sample_time,
                    options,
                    seed,
                    eps_a,
                    True,
                    rng,
                )
                average = total / steps
                self.v_sample_time_[i_t] += alpha_t * (average - self.v_sample_time_[i_t])
                self.sample_time_visits_[i_t] += 1
                curves["sample_time_index"][episode] = i_t
                curves["average_reward"][episode] = average
                curves["steps"][episode] = steps
                curves["outcome"][episode] = outcome
                self.counters_[0] += steps
                self.counters_[1] += env_steps
                done = episode + 1
                if callback is not None and ((done - start) % chunk == 0 or done == stop):
                    # The callback sees the episodes run so far in episodes_ and curves_.
                    self.curves_ = {name: arr[:done] for name, arr in curves.items()}
                    self.wall_time_s_ += time.perf_counter() - began
                    stopped = callback(self) is False
                    began = time.perf_counter()
                    if stopped:
                        break
        finally:
            # Also after an exception from the environment: the curves list exactly the
            # completed episodes (an interrupted episode's Q updates stay in q_table_).
            self.wall_time_s_ += time.perf_counter() - began
            self.curves_ = {name: arr[:done] for name, arr in curves.items()}
        return self

    @property
    def best_sample_time_(self) -> float:
        """argmax V_T (the lowest T among equal values)."""
        return self.sample_times[int(np.argmax(self.v_sample_time_))]

    @property
    def decisions_(self) -> int:
        return int(self.counters_[0])

    @property
    def env_steps_(self) -> int:
        return int(self.counters_[1])

    def sample_time_index(self, sample_time: float | None) -> int:
        """Index of a candidate T (the best one when ``None``)."""
        return SDQL.sample_time_index(cast(SDQL, self), sample_time)

    # ------------------------------------------------------------- evaluating
    def evaluate(
        self,
        episodes: int = 100,
        sample_time: float | None = None,
        seed: int | None = None,
        policy_sample_time: float | None = None,
        keep: int = 10,
    ) -> Evaluation:
        """Greedy (ε = 0, no learning) rollouts, as :meth:`SDQL.evaluate`.

        Parameters
        ----------
        sample_time : float or None
            T at which the environment is sampled; the learned best T by default. Any
            T > 0 on a SampledDataEnv, a whole multiple of ``inner_dt`` otherwise.
        seed : int or None
            Seeds the tie-breaking stream (as SDQL's evaluation stream) and, through a
            child of it, the environment's first reset; by default a stream independent
            of training. The environment's generator is restored afterwards, so
            evaluating between calls of :meth:`learn` does not change the training.
        policy_sample_time : float or None
            Which Q slice acts; by default that of ``sample_time`` if it is a candidate,
            else the best T's.
        keep : int
            Rollouts whose trajectories are kept: the plant state of a SampledDataEnv
            (as SDQL records it), else the observation, before each step and at the end.

        Success follows the rule of the module docstring.
        """
        _validate.positive_int("episodes", episodes)
        _validate.positive_int("keep", keep, minimum=0)
        run_t = (
            self.best_sample_time_
            if sample_time is None
            else _validate.positive("sample_time", sample_time)
        )
        if policy_sample_time is None:
            candidates = np.isclose(self.sample_times, run_t, rtol=0, atol=1e-12)
            i_t = (
                int(np.flatnonzero(candidates)[0])
                if candidates.any()
                else self.sample_time_index(None)
            )
        else:
            i_t = self.sample_time_index(policy_sample_time)
        options = self._reset_options(run_t, "sample_time")
        sequence = (
            np.random.SeedSequence(self.seed).spawn(2)[_EVAL_STREAM]
            if seed is None
            else np.random.SeedSequence(seed)
        )
        rng = _rng.new_state(sequence)
        env_seed: int | None = _seed_int(sequence)
        keep = min(keep, episodes)
        outcomes = np.zeros(episodes, dtype=np.int64)
        successes = np.zeros(episodes, dtype=bool)
        steps = np.zeros(episodes, dtype=np.int64)
        returns = np.zeros(episodes)
        trajectories: list[tuple[np.ndarray, np.ndarray]] = []
        base = self.env.unwrapped
        saved_generator = base.np_random
        try:
            for i in range(episodes):
                states: list[np.ndarray] | None = [] if i < keep else None
                acts: list[int] | None = [] if i < keep else None
                n, total, outcome, success, _ = self._episode(
                    self.q_table_[i_t],
                    run_t,
                    options,
                    env_seed,
                    0.0,
                    False,
                    rng,
                    states,
                    acts,
                )
                env_seed = None
                outcomes[i], successes[i], steps[i], returns[i] = outcome, success, n, total
                if states is not None and acts is not None:
                    trajectories.append((np.array(states), np.array(acts, dtype=np.int64)))
        finally:
            base.np_random = saved_generator
        if self._sampled_data:
            state_names = tuple(cast(SampledDataEnv, base).plant.state_names)
        else:
            state_names = tuple(f"obs[{c}]" for c in range(self.grid.ndim))
        return Evaluation(run_t, outcomes, successes, steps, returns, trajectories, state_names)

    def predict(self, observation: Any, sample_time: float | None = None) -> int:
        """Greedy action (lowest among ties) for one observation under the Q slice of
        ``sample_time`` (the best T by default), as an action of ``env.action_space``."""
        q_slice = self.q_table_[self.sample_time_index(sample_time)]
        idx = self.grid.lookup(self._as_obs(observation))
        return self._action_start + int(np.argmax(q_slice[idx].mean(axis=0)))
