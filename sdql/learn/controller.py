"""A learned policy under Stable-Baselines3's policy protocol, each action held for its hold.

:meth:`SampledDataLearner.predict <sdql.learn.base.SampledDataLearner.predict>` answers
one decision: the action at an observation. Running a learner's policy on an
environment also needs its hold: a decision of a sample time T lasts T, and under
``selection = "adaptive"`` or ``"temporl"`` each decision chooses its own hold. A
:class:`HoldController` (``learner.controller()``) keeps that per environment in the
``state`` of SB3's ``predict(observation, state, episode_start, deterministic) ->
(actions, state)``, so ``stable_baselines3.common.evaluation.evaluate_policy``, a
vector environment or a plain Gymnasium loop run the policy as it was learned, on an
environment that steps its own base step (:meth:`HoldController.make_env`):

========================================  ============================  ==========================
learner                                   environment (``make_env()``)  a decision holds
========================================  ============================  ==========================
SDQL, NetworkSDQL at a fixed T            ``SampledDataEnv`` at T       1 step
SDQL under a hold chosen per state        ``SampledDataEnv`` at the     its chosen multiple
                                          smallest candidate            of that step
a compiled twin (``system.compiled``)     the Gymnasium environment     T / h steps
GymSDQL                                   the environment itself        T / ``inner_dt`` steps
                                                                        (per state: its chosen
                                                                        multiple of the smallest)
========================================  ============================  ==========================

A task computes its command and its observation once per sample: the robot's heading
command ψ_c = ψ + Δ from the heading measured at the decision, the pendulum's
acceleration estimate over the last sample. So a policy learned at T runs on a
``SampledDataEnv`` sampled at T, not on one sampled faster with the action repeated,
which would turn the heading further at every step and estimate over the short one.

The wrapper alternative, for a fixed T: :class:`~sdql.envs.SampleTimeWrapper` with
``k = T / inner_dt`` around a Gymnasium environment (a ``SampledDataEnv`` at T needs
none) makes every step one decision, and ``learner.predict`` is then the whole policy.
A hold chosen per state cannot be a wrapper: the hold is chosen with the action.

:func:`evaluation_pair` gives the environment and controller that replay
``learner.evaluate(seed=...)`` rollout for rollout.
"""

from __future__ import annotations

import numbers
from typing import Any

import gymnasium as gym
import numpy as np

from sdql import _validate
from sdql.learn import rng as _rng
from sdql.learn import streams
from sdql.learn.records import FIXED, Episode
from sdql.learn.schedules import EpsilonSchedule
from sdql.tasks.shaping import form_code, shaping_code, shaping_factor

#: What ``rng`` may be: a seed, a SeedSequence, an xoshiro256** state, or None.
Rng = int | np.random.SeedSequence | np.ndarray | None


def generator(rng: Rng) -> np.ndarray:
    """The xoshiro256** state (:mod:`sdql.learn.rng`) that ε-greedy draws come from.

    A seed or ``SeedSequence`` gives a fresh state; a ``uint64[4]`` state (from
    :func:`sdql.learn.rng.new_state`) is used, and advanced, in place, so calls sharing
    it continue one stream; ``None`` seeds from the operating system's entropy.
    """
    if rng is None:
        return _rng.new_state(np.random.SeedSequence())
    if isinstance(rng, np.ndarray):
        if rng.dtype != np.uint64 or rng.shape != (4,) or not rng.flags.writeable:
            raise TypeError(
                "rng must be a seed, a numpy.random.SeedSequence or a writeable uint64[4] "
                f"state of sdql.learn.rng.new_state, got an array of {rng.dtype} {rng.shape}"
            )
        return rng
    if isinstance(rng, np.random.SeedSequence):
        return _rng.new_state(rng)
    if isinstance(rng, numbers.Integral) and not isinstance(rng, bool) and int(rng) >= 0:
        return _rng.new_state(int(rng))
    raise TypeError(
        "rng must be a seed (int >= 0), a numpy.random.SeedSequence or a uint64[4] state "
        f"of sdql.learn.rng.new_state, got {rng!r}"
    )


def final_epsilon(schedule: EpsilonSchedule) -> float:
    """The last ε of a schedule: ``start`` when constant, else ``end`` (where a linear
    schedule arrives and an exponential one tends)."""
    return float(schedule.start if schedule.schedule == "constant" else schedule.end)


def exploration(
    learner: Any, deterministic: bool, rng: Rng, epsilon: float | None
) -> tuple[np.ndarray | None, float]:
    """``(generator or None, ε)`` of a ``predict`` call: no generator when deterministic;
    ε by default the learner's :func:`final_epsilon`."""
    if not isinstance(deterministic, bool | np.bool_):
        raise TypeError(f"deterministic must be True or False, got {deterministic!r}")
    if epsilon is None:
        eps = final_epsilon(learner.epsilon)
    else:
        eps = float(_validate.in_range("epsilon", epsilon, 0, 1))
    return (None if deterministic else generator(rng)), eps


def decision_episode(learner: Any, epsilon: float) -> Episode:
    """The record one decision of the compiled choice reads (ε, the hold rule, the holds);
    nothing is learned."""
    t = learner.best_sample_time_
    return Episode(
        sample_time=t,
        factor=shaping_factor(shaping_code(learner.shaping), t),
        form=form_code(learner.shaping_form),
        alpha=float(learner.alpha),
        gamma=float(learner.gamma),
        epsilon=float(epsilon),
        learn=False,
        dyn_epsilon=0.0,
        learn_dyn=False,
        rule=learner.hold_rule,
        cost=learner.decision_cost_,
        holds=learner.offered_holds(),
    )


class HoldController:
    """A learner's policy under SB3's policy protocol, each action held for its hold.

    Parameters
    ----------
    learner : SDQL, GymSDQL or NetworkSDQL
        The learner whose policy acts (read at every decision, not copied).
    sample_time : float or None
        The candidate T whose policy acts and whose T a decision holds; the learned best
        T by default. Under a hold chosen per state only ``None`` (or the smallest
        candidate, the primitive step): each decision chooses its hold.
    epsilon : float or None
        ε of ``deterministic=False`` (see :meth:`SampledDataLearner.predict
        <sdql.learn.base.SampledDataLearner.predict>`); the learner's last ε by default.
    rng : int, numpy.random.SeedSequence, numpy.ndarray or None
        The generator of ``deterministic=False`` (see :func:`generator`), made once
        and advanced over every call.

    Attributes
    ----------
    sample_time_ : float
        The T held at a fixed T; the primitive step under a hold chosen per state, in s.
    env_step_ : float or None
        The step of :meth:`make_env`'s environment in s (None: unknown).
    hold_steps_ : numpy.ndarray
        Environment steps a decision holds, per hold index (each candidate under a hold
        chosen per state; every entry the same at a fixed T).

    Notes
    -----
    ``state`` is an ``int64`` array of shape ``(n_envs, 2)``: per environment, the steps
    still to hold after this one and the held action's index. ``None`` (the first call)
    and ``episode_start[i]`` (SB3 passes the ``done`` of the last step) make environment
    ``i`` decide afresh; so does a hold run out. An episode that ends inside a hold ends
    the hold, as in the learner's loops. A plain Gymnasium loop passes the returned
    state back, and ``episode_start=True`` (or ``state=None``) at a new episode.

    Examples
    --------
    >>> env = learner.controller().make_env()                      # doctest: +SKIP
    >>> from stable_baselines3.common.evaluation import evaluate_policy
    >>> evaluate_policy(learner.controller(), env, n_eval_episodes=20)  # doctest: +SKIP
    """

    def __init__(
        self,
        learner: Any,
        sample_time: float | None = None,
        epsilon: float | None = None,
        rng: Rng = None,
    ) -> None:
        self.learner = learner
        self.sample_time = sample_time
        self.epsilon = epsilon
        if epsilon is not None:
            _validate.in_range("epsilon", epsilon, 0, 1)
        if learner.hold_rule == FIXED:
            self._policy = learner.sample_time_index(sample_time)
        else:
            self._policy = learner.primitive_index
            if sample_time is not None and learner.sample_time_index(sample_time) != self._policy:
                raise ValueError(
                    f"sample_time under selection = {learner.selection!r} must be None or the "
                    f"primitive step {learner.sample_times[self._policy]:g} s: each decision "
                    f"chooses its hold, got {sample_time!r}"
                )
        self.sample_time_ = float(learner.sample_times[self._policy])
        per_decision = self._env_steps_per_sample()
        if learner.hold_rule == FIXED:
            self.hold_steps_ = np.full(len(learner.sample_times), per_decision, dtype=np.int64)
        else:
            self.hold_steps_ = np.asarray(learner.holds(), dtype=np.int64) * per_decision
        self._draws = generator(rng)
        # GymSDQL on a SampledDataEnv draws the task's uniforms before each episode to
        # keep its stream aligned with SDQL's (see evaluation_pair).
        self._uniforms_per_episode = 0

    # -------------------------------------------------------------- the environment
    def _gym(self) -> Any:
        return self.learner if self.learner.steps_gymnasium else None

    def _twin(self) -> Any:
        """The plant of a compiled twin of a Gymnasium environment (which runs as that
        environment), else None."""
        plant = getattr(self.learner, "plant", None)
        return plant if hasattr(plant, "hold_bindings") else None

    def _env_steps_per_sample(self) -> int:
        """Steps of :meth:`make_env`'s environment in one sample of ``sample_time_``."""
        gym_learner = self._gym()
        if self._twin() is not None:  # its T is a whole number of steps of h (checked)
            return round(self.sample_time_ / float(self.learner.h))
        if gym_learner is None or gym_learner.inner_steps_ is None:
            return 1  # a SampledDataEnv sampled at sample_time_
        return int(gym_learner.inner_steps_[self._policy])

    @property
    def env_step_(self) -> float | None:
        gym_learner = self._gym()
        if self._twin() is not None:
            learner: Any = self.learner
            return float(learner.h)
        if gym_learner is None or gym_learner.inner_steps_ is None:
            return self.sample_time_
        step: float | None = gym_learner.env_step_
        return step

    def make_env(self) -> gym.Env:
        """An environment this controller runs on, stepping its own base step.

        For a built-in plant (SDQL, NetworkSDQL, or a GymSDQL on a ``SampledDataEnv``):
        a new ``SampledDataEnv(plant, task, sample_time_, h)``. For the compiled twin of
        a Gymnasium environment (``system.compiled = true``): that environment,
        ``gymnasium.make(id, max_episode_steps=...)``, stepping its own step ``h``. For
        a GymSDQL on another environment: the environment made again with
        ``gymnasium.make`` from its spec (id, arguments, ``max_episode_steps`` and
        recorded wrappers), or, when it cannot be made again, ``learner.env`` itself,
        whose generator stepping it then moves.
        """
        from sdql.envs.base import SampledDataEnv

        gym_learner = self._gym()
        twin = self._twin()
        if twin is not None:
            return gym.make(twin.env_id, max_episode_steps=int(twin.max_steps))
        if gym_learner is None:
            learner: Any = self.learner
            return SampledDataEnv(learner.plant, learner.task, self.sample_time_, learner.h)
        base = gym_learner.env.unwrapped
        if isinstance(base, SampledDataEnv):
            return SampledDataEnv(base.plant, base.task, self.sample_time_, base.h)
        again: gym.Env | None = gym_learner.env_again()
        return gym_learner.env if again is None else again

    # ------------------------------------------------------------------ deciding
    def _held(self, state: Any, n: int) -> np.ndarray:
        if state is None:
            return np.zeros((n, 2), dtype=np.int64)
        held = np.asarray(state)
        if held.shape != (n, 2) or held.dtype.kind not in "iu":
            raise ValueError(
                f"state must be the (n_envs, 2) integer array the last predict returned, for "
                f"{n} observation(s), got {type(state).__name__} of shape {np.shape(state)}"
            )
        return held.astype(np.int64, copy=True)

    @staticmethod
    def _starts(episode_start: Any, n: int) -> np.ndarray:
        if episode_start is None:
            return np.zeros(n, dtype=bool)
        starts = np.asarray(episode_start).reshape(-1)
        if starts.shape != (n,) or starts.dtype.kind not in "biu":
            raise ValueError(
                f"episode_start must be {n} booleans, one per observation, got "
                f"{np.shape(episode_start)}"
            )
        return starts.astype(bool)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, np.ndarray]:
        """SB3's ``predict``: the actions for one observation or a batch, and the state.

        Parameters
        ----------
        observation : array_like
            One observation, or a batch of one per environment (what a vector
            environment returns), checked as :meth:`SampledDataLearner.predict
            <sdql.learn.base.SampledDataLearner.predict>` checks it.
        state : numpy.ndarray or None
            What the last call returned (see the class Notes); ``None`` at the start.
        episode_start : array_like of bool or None
            Per environment, whether its episode starts at this observation.
        deterministic : bool
            ``True``: greedy, the lowest action among equal values. ``False``: ε-greedy
            with the controller's ε and generator, ties broken at random.

        Returns
        -------
        actions : int, numpy.ndarray
            The environment's action for one observation, an array for a batch.
        state : numpy.ndarray
            The holds in progress, to pass to the next call.
        """
        learner = self.learner
        rows, batched = learner._observation_rows(observation)
        n = rows.shape[0]
        held = self._held(state, n)
        fresh = self._starts(episode_start, n) | (state is None)
        held[fresh, 0] = 0
        draws, eps = exploration(learner, deterministic, self._draws, self.epsilon)
        for i in range(n):
            if held[i, 0] <= 0:
                if fresh[i] and draws is not None and self._uniforms_per_episode:
                    _rng.fill_uniform(draws, np.empty(self._uniforms_per_episode))
                hold, action = learner._decide(rows[i], self._policy, draws, eps)
                held[i] = (self.hold_steps_[hold], action)
            held[i, 0] -= 1
        return learner._env_actions(held[:, 1].copy(), batched), held


class _StreamUniforms:
    """Stands in for a ``SampledDataEnv``'s ``np_random``: its reset draws the task's
    initial-state uniforms from an xoshiro256** state, as the compiled rollouts of
    ``SDQL.evaluate`` do, from the one stream they share with the tie-breaks."""

    def __init__(self, state: np.ndarray) -> None:
        self._state = state

    def random(self, size: int | None = None) -> Any:
        out = np.empty(1 if size is None else size)
        _rng.fill_uniform(self._state, out)
        return out if size is not None else float(out[0])


class _FirstResetSeed(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Seed the first reset that passes none (SB3's ``DummyVecEnv`` passes none unless
    ``seed()`` was called), as ``GymSDQL.evaluate`` seeds its first rollout."""

    def __init__(self, env: gym.Env, seed: int) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, seed=seed)
        gym.Wrapper.__init__(self, env)
        self._pending: int | None = int(seed)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if seed is None:
            seed, self._pending = self._pending, None
        else:
            self._pending = None
        return self.env.reset(seed=seed, options=options)


def evaluation_pair(
    learner: Any, seed: int | None = None, sample_time: float | None = None
) -> tuple[gym.Env, HoldController]:
    """An environment and a controller that replay ``learner.evaluate(n, seed=seed,
    sample_time=sample_time)`` rollout for rollout, for n up to
    :data:`~sdql.learn.sdql.EVALUATION_BLOCK` (one block of the evaluation's streams).

    Run them with ``deterministic=False``: the learner's evaluation is greedy with ties
    broken at random (ε = 0 of the compiled ε-greedy choice), which draws. The
    controller's generator is the evaluation's, and the environment starts its
    episodes where the evaluation's start:

    * SDQL: the compiled rollouts draw each episode's initial-state uniforms and the
      tie-breaks from one xoshiro256** stream; the environment's reset draws its
      uniforms from that same stream (a stand-in for its ``np_random``), so the draws
      come in the same order. Stepping the environment by other means, or seeding its
      reset, breaks the replay.
    * GymSDQL: the evaluation seeds the environment's first reset from its stream, and
      the later resets continue the environment's generator; the environment's first
      reset that passes no seed gets that seed.

    Refused, with the reason, where no replay is possible; compare success rates
    within their binomial intervals (:func:`sdql.learn.wilson_interval`) instead:
    NetworkSDQL, whose evaluation steps up to 64 copies together and keeps the first n
    episodes to end, an order no loop over one environment replays; and a compiled
    twin (``system.compiled = true``), whose evaluation draws its starts from sdql's
    stream where the Gymnasium environment it runs as draws them from its own
    ``np_random``.
    """
    if not learner.replays_evaluation:
        raise ValueError(
            f"evaluation_pair replays the evaluations of SDQL and GymSDQL, not of a "
            f"{type(learner).__name__}: its copies step together and the first episodes to "
            "end are kept; compare success rates within their binomial intervals"
        )
    if hasattr(getattr(learner, "plant", None), "hold_bindings"):
        raise ValueError(
            "evaluation_pair cannot replay a compiled twin's evaluation: it starts from "
            "uniforms of sdql's stream, the Gymnasium environment from its own np_random; "
            "compare success rates within their binomial intervals"
        )
    stream = learner._stream(streams.EVALUATION) if seed is None else np.random.SeedSequence(seed)
    draws = _rng.new_state(stream)
    controller = HoldController(learner, sample_time, epsilon=0.0, rng=draws)
    env = controller.make_env()
    if learner.steps_gymnasium:
        env = _FirstResetSeed(env, streams.seed_int(stream))
        controller._uniforms_per_episode = learner._n_uniforms
    else:
        env.unwrapped.np_random = _StreamUniforms(draws)  # type: ignore[assignment]
    return env, controller
