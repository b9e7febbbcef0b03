"""Sampled-Data Q-learning (Alg. 3.1) on any Gymnasium environment, through its public API.

:class:`GymSDQL` is :class:`~sdql.learn.sdql.SDQL` with the episode loop written in
Python around ``env.reset`` and ``env.step``. Every numerical piece of the loop is the
compiled function the compiled loop (:func:`sdql.learn.kernels.run_episode` and
:func:`~sdql.learn.kernels.train_episodes`) calls: the ε schedule
(:func:`~sdql.learn.schedules.epsilon_at`, through :class:`EpsilonSchedule`), the ε-greedy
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

Success, for :meth:`GymSDQL.evaluate`, the ``outcome`` curve and the workable search, by
the ``success`` rule: ``"auto"`` (the default) takes the last step's ``info["success"]``
when the environment reports it (a :class:`~sdql.envs.SampledDataEnv` always does,
following its task), else counts an episode truncated rather than terminated, i.e. one
that survived to the time limit, the right reading for balancing tasks such as
``CartPole-v1``. ``"truncated"`` and ``"info"`` force one of those readings;
``"terminated"`` counts an episode the environment ended itself, for goal tasks such as
``MountainCar-v0`` whose termination means the goal was reached. Outcome codes are those of
:mod:`sdql.tasks.base`: ``info["outcome"]`` when the environment names one, else
GOAL (terminated, success), BOUNDARY (terminated, no success) or TIMEOUT (truncated).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple, cast

import gymnasium as gym
import numpy as np

from sdql import _validate, settings
from sdql.distribute import SerialBackend
from sdql.envs import spaces
from sdql.envs.base import SampledDataEnv
from sdql.envs.spaces import remake
from sdql.envs.success import THRESHOLD_KEYS
from sdql.envs.wrappers import SampleTimeWrapper
from sdql.learn import kernels, streams
from sdql.learn import rng as _rng
from sdql.learn.base import SampledDataLearner
from sdql.learn.evaluation import Evaluation
from sdql.learn.qtable import QGrid, lookup_scratch
from sdql.learn.records import FIXED, PLANT_STEPS, Curves, Episode
from sdql.learn.schedules import EpsilonSchedule
from sdql.learn.sdql import EVALUATION_BLOCK
from sdql.learn.selection import AutoCost, Workable
from sdql.learn.selection import parse as parse_selection
from sdql.settings import Namer, argument_name
from sdql.tasks.base import BOUNDARY, GOAL, OUTCOME_NAMES, TIMEOUT
from sdql.tasks.shaping import form_code, shaped_reward, shaping_code, shaping_factor

#: Largest distance in s between a sample time and its multiple of ``inner_dt``.
_MULTIPLE_TOLERANCE = 1e-9

_OUTCOME_CODES = {name: code for code, name in OUTCOME_NAMES.items()}


def _episode_end(
    terminated: bool, truncated: bool, info: dict[str, Any], rule: str = "auto"
) -> tuple[int, bool]:
    """Outcome code and success of an episode from its last step (see the module doc)."""
    if rule == "truncated":  # survived to the time limit (balancing)
        success = truncated and not terminated
    elif rule == "terminated":  # ended by the task itself (reaching a goal)
        success = terminated
    elif rule == "info":
        success = bool(info.get("success", False))
    else:
        success = bool(info["success"]) if "success" in info else (truncated and not terminated)
    outcome = info.get("outcome")
    if isinstance(outcome, str) and outcome in _OUTCOME_CODES and outcome != "running":
        return _OUTCOME_CODES[outcome], success
    if terminated:
        return (GOAL if success else BOUNDARY), success
    return TIMEOUT, success


def _env_spec(env: gym.Env) -> dict[str, Any] | None:
    """``{"id", "kwargs"}`` of an environment made by ``gymnasium.make``, if JSON can hold it."""
    spec = getattr(env, "spec", None)
    if spec is None or not getattr(spec, "id", None):
        return None
    out = {
        "id": spec.id,
        "kwargs": dict(spec.kwargs or {}),
        # Wrappers applied after gymnasium.make (binned actions, an index observation).
        "wrappers": [[w.entry_point, w.kwargs] for w in spec.additional_wrappers],
    }
    try:
        json.dumps(out)
    except (TypeError, ValueError):
        return None
    return out


def env_step(env: gym.Env, inner_dt: float | None) -> float | None:
    """The length in s of one step of ``env`` (``inner_dt``, else its ``dt`` or ``tau``);
    None for a :class:`~sdql.envs.SampledDataEnv`, which holds any T."""
    if isinstance(env.unwrapped, SampledDataEnv):
        return None
    if inner_dt is not None:
        return float(inner_dt)
    for name in ("dt", "tau"):
        value = getattr(env.unwrapped, name, None)
        if isinstance(value, int | float) and not isinstance(value, bool) and value > 0:
            return float(value)
    return None


def time_limit(env: gym.Env, inner_dt: float | None) -> float | None:
    """An episode's time limit in s: the ``max_episode_steps`` of ``gymnasium.make`` times
    the step (a SampledDataEnv: its task's ``max_time``); None when unknown."""
    if isinstance(env.unwrapped, SampledDataEnv):
        return float(cast(SampledDataEnv, env.unwrapped).task.max_time)
    spec = getattr(env, "spec", None)
    steps = getattr(spec, "max_episode_steps", None)
    step = env_step(env, inner_dt)
    if not steps or step is None:
        return None
    return float(steps) * step


class EnvFacts(NamedTuple):
    """What a learner reads off its environment (see :meth:`GymSDQL.check_settings`)."""

    sampled_data: bool  # env.unwrapped is a SampledDataEnv
    n_actions: int
    action_start: int
    obs_names: tuple[str, ...]
    n_uniforms: int  # the task's initial-state uniforms (a SampledDataEnv's)
    inner_steps: tuple[int, ...] | None  # k per candidate T, for a wrapped env


def _resolved_inner_dt(env: gym.Env, inner_dt: float | None, name: str) -> float:
    if inner_dt is not None:
        return _validate.positive(name, inner_dt)
    base = env.unwrapped
    for attribute in ("dt", "tau"):
        value = getattr(base, attribute, None)
        if isinstance(value, int | float) and not isinstance(value, bool) and value > 0:
            return float(value)
    raise ValueError(
        f"{name} must be given: {type(base).__name__} has no positive dt or tau attribute "
        "giving the length of one of its steps in s"
    )


def _inner_steps(sample_time: float, dt: float, name: str) -> int:
    """k = T / inner_dt, or ``ValueError`` naming ``name`` unless a whole k >= 1."""
    k = round(sample_time / dt)
    if k < 1 or abs(sample_time - k * dt) > _MULTIPLE_TOLERANCE:
        raise ValueError(
            f"{name} must be a whole multiple (>= 1) of the environment step "
            f"inner_dt = {dt:g} s, got {sample_time:g}"
        )
    return int(k)


@settings.learner_signature(settings.COMMON, settings.GYM)
class GymSDQL(SampledDataLearner):
    """Learn a sample time and a policy together (Alg. 3.1) on a Gymnasium environment.

    Parameters
    ----------
    env : gymnasium.Env
        One environment (not a ``gymnasium.vector.VectorEnv``) with a ``Discrete``
        action space, or a ``Box`` one binned by ``action_bins``, and an observation
        space of :mod:`sdql.envs.spaces`: a 1-D ``Box``, ``Discrete``, 1-D
        ``MultiDiscrete``, or a ``Tuple`` or ``Dict`` of those. GymSDQL adapts it as a
        config does (:func:`sdql.envs.spaces.adapt`); ``env`` itself is kept, and
        :meth:`predict` takes its observations and returns its actions.
    grid : QGrid or None
        Discretization of the observation and the k of the k-NN lookup. ``None`` for
        an observation that is all discrete: one cell per value
        (:func:`sdql.envs.spaces.grid_for`), which a given grid must match on every
        discrete dimension. Stored as resolved.
    action_bins : int, list of int or None
        Bins per dimension of a ``Box`` action space (one count for all), each action
        the centre of its bin (``gymnasium.wrappers.DiscretizeAction``, the config's
        ``system.action_bins``); ``None`` for a ``Discrete`` one.

    Other Parameters
    ----------------
    **settings
        The settings of :mod:`sdql.settings` (groups ``common`` and ``gym``;
        ``inspect.signature(GymSDQL)`` lists them with their defaults): those of
        :class:`~sdql.learn.base.SampledDataLearner`, with the same checks and messages
        as :class:`~sdql.learn.sdql.SDQL`, and the following.
    seed : int
        Root seed. The training generator is seeded exactly as SDQL's; the first
        training reset of the environment gets an integer seed from a third child
        stream, later resets pass ``seed=None`` and continue the environment's stream.
    inner_dt : float or None
        The wrapped environment's own step in s, for environments that are not a
        :class:`~sdql.envs.SampledDataEnv` (checked, then ignored, for one); ``None``
        reads ``env.unwrapped.dt`` or ``env.unwrapped.tau``.
    success : str
        What makes an episode a success: ``auto``, ``truncated``, ``terminated`` or
        ``info`` (see the module docstring).

    Attributes
    ----------
    counters_ : numpy.ndarray
        ``[decisions, environment steps]``; an environment step is one inner step of
        the wrapped environment (k per decision), or one sample of a SampledDataEnv.
    inner_steps_ : tuple of int or None
        k for each candidate T when the environment is wrapped, ``None`` otherwise.

    The other fitted attributes are those of
    :class:`~sdql.learn.base.SampledDataLearner`. :meth:`save` stores the environment's
    generator, so a learner loaded and trained on continues exactly; :meth:`load` makes
    the environment again from its Gymnasium id, or takes ``env=``.

    :meth:`evaluate` draws its rollouts in blocks of
    :data:`~sdql.learn.sdql.EVALUATION_BLOCK`, each with its own seeds, and a ``backend``
    shares them out as it does SDQL's: each worker makes the environment again with
    ``gymnasium.make`` from its spec (id, arguments, ``max_episode_steps`` and the
    wrappers recorded in ``env.spec``), so the same seed gives the same evaluation with
    or without a backend. An environment ``gymnasium.make`` cannot rebuild (made
    without it, with arguments JSON cannot hold, or wrapped afterwards in a wrapper that
    does not record its arguments) is evaluated in this process, block after block,
    whatever the backend; so is an evaluation of one block.
    """

    steps_gymnasium = True

    inner_dt: float | None  # settings this class reads (see sdql.settings)
    success: str
    action_bins: int | list[int] | tuple[int, ...] | None

    #: The environment is saved as its Gymnasium spec (see ``get_params``), not as itself.
    _unsaved_params = ("env",)

    def _init(
        self,
        env: gym.Env,
        grid: QGrid | None = None,
        *,
        action_bins: int | list[int] | tuple[int, ...] | None = None,
        **values: Any,
    ):
        adapted = spaces.adapt(env, action_bins, "action_bins")
        super().__init__(self._resolved_grid(adapted, grid), **values)
        self.env = env
        self.action_bins = action_bins
        self._validate()
        self.reset_learning()

    # BEGIN GymSDQL.__init__: generated from sdql.settings by `python -m sdql._signatures --write`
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
            inner_dt: float | None = None,
            success: str = "auto",
        ) -> None: ...

    else:
        __init__ = _init
    # END GymSDQL.__init__

    @staticmethod
    def _resolved_grid(adapted: gym.Env, grid: QGrid | None) -> Any:
        """The grid as the config path resolves it (:func:`sdql.envs.spaces.grid_for`):
        one cell per value of a discrete space when ``None``, a given grid checked on
        every discrete dimension; any other mismatch is ``check_common``'s to report."""
        layout = spaces.layout_of(adapted)
        if grid is None:
            table = spaces.grid_for(layout, None, "grid")
            return QGrid(tuple(table["low"]), tuple(table["high"]), tuple(table["bins"]))
        if isinstance(grid, QGrid) and grid.ndim == layout.ndim:
            given: dict[str, list[Any]] = {
                "low": list(grid.low),
                "high": list(grid.high),
                "bins": list(grid.bins),
            }
            spaces.grid_for(layout, given, "grid")
        return grid

    # ------------------------------------------------------------------ setup
    @property
    def n_actions(self) -> int:
        return self._n_actions

    @property
    def obs_names(self) -> tuple[str, ...]:
        return self._obs_names

    @classmethod
    def check_settings(
        cls, env: gym.Env, values: Mapping[str, Any], name: Namer = argument_name
    ) -> EnvFacts:
        """Every check of a GymSDQL's settings (``values``: argument -> value) on ``env``,
        without building one; ``name`` names the arguments (see ``check_common``).
        ``env`` is the environment as adapted (:func:`sdql.envs.spaces.adapt`)."""
        spaces.refuse_vector(env)
        action_space = getattr(env, "action_space", None)
        if not isinstance(action_space, gym.spaces.Discrete):
            raise ValueError(
                f"env.action_space must be gymnasium.spaces.Discrete, got {action_space!r} "
                "(bin a Box one with action_bins = N)"
            )
        obs_space = getattr(env, "observation_space", None)
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError(
                f"env.observation_space must be a 1-D gymnasium.spaces.Box, got {obs_space!r} "
                "(wrap a discrete one in sdql.envs.spaces.IndexObservation)"
            )
        if values["success"] in THRESHOLD_KEYS:
            raise ValueError(
                f"{name('success')} = {values['success']!r} needs its threshold: wrap the env "
                f"in sdql.envs.success.SuccessRule(env, {values['success']!r}, X) and pass "
                f"{name('success')}='info'"
            )
        sampled_data = isinstance(env.unwrapped, SampledDataEnv)
        if sampled_data:
            task = cast(SampledDataEnv, env.unwrapped).task
            obs_names, n_uniforms = tuple(task.obs_names), int(task.n_uniforms)
        else:
            obs_names, n_uniforms = spaces.layout_of(env).names, 0
        # The sample times, shaping, step sizes, grid dimensions and memory budget get
        # SDQL's own checks (and messages), applied to this learner's settings.
        groups = (settings.COMMON, settings.GYM)
        cls.check_common(values, groups, int(action_space.n), obs_names, name)
        inner_steps = None
        if not sampled_data:
            dt = _resolved_inner_dt(env, values["inner_dt"], name("inner_dt"))
            times = name("sample_times")
            inner_steps = tuple(
                _inner_steps(t, dt, f"{times}[{i}]") for i, t in enumerate(values["sample_times"])
            )
        limit = time_limit(env, values["inner_dt"])
        cls.check_time_limit(
            values["sample_times"], limit, "the environment's max_episode_steps × inner_dt", name
        )
        return EnvFacts(
            sampled_data,
            int(action_space.n),
            int(action_space.start),
            obs_names,
            n_uniforms,
            inner_steps,
        )

    def _validate(self) -> None:
        adapted = spaces.adapt(self.env, self.action_bins, "action_bins")
        facts = self.check_settings(adapted, self.settings_values())
        self._workable = parse_selection(self.selection)
        self._sampled_data = facts.sampled_data
        self._n_actions = facts.n_actions
        self._action_start = facts.action_start
        self._obs_names = facts.obs_names
        self._n_uniforms = facts.n_uniforms
        self.inner_steps_ = facts.inner_steps
        self._runner: gym.Env = (
            adapted
            if facts.inner_steps is None
            else SampleTimeWrapper(adapted, facts.inner_steps[0])
        )
        # The wrapper binning a Box action space, to give predict's actions in env's space.
        self._binned: gym.wrappers.DiscretizeAction | None = None
        layer: Any = adapted
        while layer is not self.env and isinstance(layer, gym.Wrapper):
            if isinstance(layer, gym.wrappers.DiscretizeAction):
                self._binned = layer
            layer = layer.env

    def reset_learning(self) -> None:
        super().reset_learning()
        self._env_seed: int | None = streams.seed_int(self._stream(streams.ENVIRONMENT))

    def _reset_options(self, sample_time: float, name: str) -> dict[str, Any]:
        if self._sampled_data:
            return {"sample_time": sample_time}
        dt = _resolved_inner_dt(self.env, self.inner_dt, "inner_dt")
        return {"k": _inner_steps(sample_time, dt, name)}

    # -------------------------------------------------------------- episodes
    def _episode(
        self,
        i_t: int,
        ep: Episode,
        options: dict[str, Any],
        seed: int | None,
        rng: np.ndarray,
        trajectory: list[np.ndarray] | None = None,
        actions: list[int] | None = None,
        hold_counts: np.ndarray | None = None,
        primitive: list[int] | None = None,
    ) -> tuple[int, float, int, bool, int]:
        """One episode, step for step :func:`kernels.run_episode`: the same record of
        what it runs with (``ep``), and the same compiled step pieces (``locate``,
        ``decide``, ``learn_step``; ``decide_hold`` and ``learn_sub_step`` under a hold
        chosen per state), around ``env.reset`` and ``env.step``. ``hold_counts``
        receives the decisions per candidate hold, ``primitive[0]`` the primitive steps.

        Returns ``(decisions, total shaped reward, outcome, success, environment steps)``.
        """
        primitive = [0] if primitive is None else primitive
        fns = kernels.gym_kernels(self.grid.k > 1)
        choose, observe, learn = fns["gym_choose"], fns["gym_observe"], fns["gym_learn_primitive"]
        lookup = self.lookup()
        q_rows = self.q_table_.reshape(-1, self._n_actions)  # a view: updates land in Q
        q_now, q_next, idx, idx_next, starts, gains, q_joint = kernels.decision_arrays(
            lookup.k, self._n_actions, ep
        )
        scratch = lookup_scratch(lookup.k, self.grid.ndim)
        start = self._action_start
        base = self.env.unwrapped if self._sampled_data else None
        i_locate = i_t if ep.rule == FIXED else 0  # per state: slice 0's rows, shifted

        # Why uniforms are drawn and not used: the compiled loop draws the task's
        # initial-state uniforms from the learner's stream (fill_uniform) before its
        # first action, while a SampledDataEnv draws its initial state from its own
        # np_random (Gymnasium's contract). Drawing as many here keeps the learner's
        # stream aligned with the compiled loop's, so every later choice sees the very
        # same random numbers and the two paths agree step for step.
        if self._n_uniforms:
            _rng.fill_uniform(rng, np.empty(self._n_uniforms))
        obs, info = self._runner.reset(seed=seed, options=options)
        observe(lookup, self._as_obs(obs), i_locate, idx, scratch)

        steps = env_steps = 0
        total = 0.0
        terminated = truncated = False
        while not (terminated or truncated):
            hold, action, length = (
                int(v)
                for v in choose(
                    ep.rule, q_rows, idx, i_t, ep, lookup.n_cells, rng, q_joint, q_now, starts
                )
            )
            if hold_counts is not None:
                hold_counts[hold] += 1
            steps += 1
            for n in range(1, length + 1):
                if trajectory is not None and actions is not None:
                    trajectory.append(self._snapshot(base, obs))
                    actions.append(action + start)
                obs, r_c, terminated, truncated, info = self._runner.step(action + start)
                terminated, truncated = bool(terminated), bool(truncated)
                primitive[0] += 1
                env_steps += int(info.get("inner_steps", 1))
                reward = shaped_reward(float(r_c), ep.factor, ep.form)
                total += reward
                observe(lookup, self._as_obs(obs), i_locate, idx_next, scratch)
                # A truncation (timeout) bootstraps, a termination does not.
                rows, estimates = (idx, idx_next, starts), (gains, q_now, q_next)
                learn(
                    ep.rule,
                    q_rows,
                    rows,
                    n,
                    action,
                    reward,
                    not terminated,
                    ep,
                    lookup.n_cells,
                    estimates,
                )
                idx, idx_next = idx_next, idx
                if terminated or truncated:
                    break
        if trajectory is not None:
            trajectory.append(self._snapshot(base, obs))
        outcome, success = _episode_end(terminated, truncated, info, self.success)
        return steps, total, outcome, success, env_steps

    def _episode_record(self, sample_time: float, epsilon: float, learn: bool) -> Episode:
        """What an episode runs with, the compiled loop's record (no dynamics here)."""
        return Episode(
            sample_time=sample_time,
            factor=shaping_factor(shaping_code(self.shaping), sample_time),
            form=form_code(self.shaping_form),
            alpha=float(self.alpha),
            gamma=float(self.gamma),
            epsilon=float(epsilon),
            learn=learn,
            dyn_epsilon=0.0,
            learn_dyn=False,
            rule=self.hold_rule,
            cost=self.decision_cost_,
            holds=self.offered_holds(),
        )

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
    def _run_episodes(self, start: int, stop: int, curves: Curves, candidate: int) -> None:
        """Per episode, as :func:`kernels.train_episodes`: T by ε-greedy on V_T (only with
        more than one candidate), the episode with ε-greedy actions and Q updates, then
        V_T(T) ← V_T(T) + α_T (R − V_T(T)) with R the average shaped reward per decision.
        """
        fns = kernels.gym_kernels(self.grid.k > 1)
        choose, end = fns["choose_sample_time"], fns["end_episode"]
        hyper = self.hyper()
        learned = self.learned()
        for episode in range(start, stop):
            i_t = int(choose(hyper, learned, episode, candidate))
            sample_time = self.sample_times[i_t]
            options = self._reset_options(sample_time, f"sdql.sample_times[{i_t}]")
            seed, self._env_seed = self._env_seed, None
            ep = self._episode_record(sample_time, self.epsilon(episode), True)
            steps, total, outcome, _, env_steps = self._episode(
                i_t, ep, options, seed, self.rng_state_
            )
            end(hyper, learned, curves, episode, i_t, total, steps, outcome, env_steps)
            # An environment that raises mid-chunk leaves exactly the episodes done.
            self._episodes_done = episode + 1

    def compiled_functions(self) -> list[Any]:
        return list(kernels.gym_kernels(self.grid.k > 1).values())

    @property
    def env_steps_(self) -> int:
        return int(self.counters_[PLANT_STEPS])

    @property
    def env_step_(self) -> float | None:
        """One step of ``env`` in s (None for a SampledDataEnv, which holds any T)."""
        return env_step(self.env, self.inner_dt)

    def env_again(self) -> gym.Env | None:
        """``env`` made again by ``gymnasium.make`` from its spec (id, arguments,
        ``max_episode_steps``, recorded wrappers); None where it cannot be."""
        spec = rebuild_spec(self.env)
        return None if spec is None else remake(spec["id"], dict(spec["kwargs"]), spec["wrappers"])

    # ------------------------------------------------------------- evaluating
    def _rollouts(
        self, i_t: int, run_t: float, episodes: int, stream: Any, keep: int, backend: Any
    ) -> Evaluation:
        # Rollouts are drawn in blocks of EVALUATION_BLOCK as SDQL draws them: block 0
        # from the stream, block b from its b-th spawned child; each block seeds its
        # tie-breaking and, through a child of its own stream, its environment's first
        # reset. So the result is the same whether the blocks run here or in workers
        # (which make the environment again from its spec), and evaluations of up to
        # one block are unchanged from before blocks existed. ``sample_time`` must be a
        # whole multiple of inner_dt when the environment is wrapped.
        self._reset_options(run_t, "sample_time")  # checked here, before any worker
        n_blocks = -(-episodes // EVALUATION_BLOCK)
        streams = [stream, *stream.spawn(n_blocks - 1)]
        sizes = [min(EVALUATION_BLOCK, episodes - b * EVALUATION_BLOCK) for b in range(n_blocks)]
        keeps = [max(0, min(size, keep - b * EVALUATION_BLOCK)) for b, size in enumerate(sizes)]
        spec = None
        if backend is not None and not isinstance(backend, SerialBackend) and n_blocks > 1:
            spec = rebuild_spec(self.env)
        if spec is None:  # in this process, on this learner's own environment
            base = self.env.unwrapped
            saved_generator = base.np_random  # evaluating must not change the training
            try:
                parts = [
                    self._rollout_block(i_t, run_t, size, block_stream, block_keep)
                    for size, block_stream, block_keep in zip(sizes, streams, keeps, strict=True)
                ]
            finally:
                base.np_random = saved_generator
            return Evaluation.concatenate(parts)
        slim = self._for_rollouts()
        blocks = [
            (slim, spec, i_t, run_t, size, block_stream, block_keep)
            for size, block_stream, block_keep in zip(sizes, streams, keeps, strict=True)
        ]
        parts = []
        for b, outcome in enumerate(backend.map(_rollout_block, blocks)):
            if not outcome.ok:
                raise RuntimeError(f"evaluation block {b} failed: {outcome.error}")
            parts.append(outcome.value)
        return Evaluation.concatenate(parts)

    def _for_rollouts(self) -> GymSDQL:
        # What a worker needs for greedy rollouts: the tables and settings, not the
        # environment (it makes its own from the spec) or the learning curves.
        slim = copy.copy(self)
        slim.env = cast(gym.Env, None)
        slim._runner = cast(gym.Env, None)
        slim._binned = None
        slim.curves_ = {k: v[:0] for k, v in self.curves_.items()}
        return slim

    def _rollout_block(
        self, i_t: int, run_t: float, episodes: int, stream: Any, keep: int
    ) -> Evaluation:
        """``episodes`` greedy rollouts on this learner's environment, seeded by ``stream``."""
        options = self._reset_options(run_t, "sample_time")
        greedy = self._episode_record(run_t, 0.0, False)
        rng = _rng.new_state(stream)
        env_seed: int | None = streams.seed_int(stream)
        outcomes = np.zeros(episodes, dtype=np.int64)
        successes = np.zeros(episodes, dtype=bool)
        steps = np.zeros(episodes, dtype=np.int64)
        returns = np.zeros(episodes)
        primitive_steps = np.zeros(episodes, dtype=np.int64)
        hold_counts = np.zeros(len(self.sample_times), dtype=np.int64)
        trajectories: list[tuple[np.ndarray, np.ndarray]] = []
        for i in range(episodes):
            states: list[np.ndarray] | None = [] if i < keep else None
            acts: list[int] | None = [] if i < keep else None
            primitive = [0]
            n, total, outcome, success, _ = self._episode(
                i_t, greedy, options, env_seed, rng, states, acts, hold_counts, primitive
            )
            primitive_steps[i] = primitive[0]
            env_seed = None
            outcomes[i], successes[i], steps[i], returns[i] = outcome, success, n, total
            if states is not None and acts is not None:
                trajectories.append((np.array(states), np.array(acts, dtype=np.int64)))
        base = self.env.unwrapped
        if self._sampled_data:
            state_names = tuple(cast(SampledDataEnv, base).plant.state_names)
        else:
            state_names = tuple(f"obs[{c}]" for c in range(self.grid.ndim))
        return Evaluation(
            run_t,
            outcomes,
            successes,
            steps,
            returns,
            trajectories,
            state_names,
            primitive_steps=primitive_steps,
            hold_counts=hold_counts if self.hold_rule != FIXED else None,
            holds=self.holds_in_seconds(run_t),
        )

    def _observation_rows(self, observation: Any) -> tuple[np.ndarray, bool]:
        # An observation of env as given (an int of a Discrete space, a tuple, a dict),
        # one or a batch, as grid coordinates.
        return spaces.observation_rows(self.env.observation_space, observation, self.obs_names)

    def _env_actions(self, indices: np.ndarray, batched: bool) -> Any:
        """Actions of ``env.action_space``: the index plus the space's start, or the
        centre of its bin for a Box space binned by ``action_bins``."""
        actions = indices + self._action_start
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
    def from_params(cls, params: dict[str, Any], env: gym.Env | None = None) -> GymSDQL:
        p = dict(params)
        spec = p.pop("env", None)
        if env is None:
            if spec is None:
                raise ValueError(
                    "this GymSDQL was saved with an environment gymnasium.make cannot "
                    "rebuild; pass env= to load"
                )
            env = remake(spec["id"], spec["kwargs"], spec.get("wrappers", []))
        return cls(env=env, grid=cls._grid_from_params(p.pop("grid")), **p)

    def state_arrays(self) -> dict[str, np.ndarray]:
        arrays = super().state_arrays()
        # The environment's generator, so a loaded learner resets exactly as this one
        # would next (its episodes start from reset, which draws only from np_random).
        generator = getattr(self.env.unwrapped, "_np_random", None)
        state = None if generator is None else generator.bit_generator.state
        arrays["env_generator"] = np.array(
            json.dumps({"first_seed": self._env_seed, "bit_generator": state})
        )
        return arrays

    def set_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        super().set_state_arrays(arrays)
        if "env_generator" in arrays:
            saved = json.loads(str(arrays["env_generator"]))
            self._env_seed = saved["first_seed"]
            if saved["bit_generator"] is not None:
                generator = np.random.Generator(
                    getattr(np.random, saved["bit_generator"]["bit_generator"])()
                )
                generator.bit_generator.state = saved["bit_generator"]
                self.env.unwrapped.np_random = generator


def rebuild_spec(env: gym.Env) -> dict[str, Any] | None:
    """What a worker needs to make ``env`` again (``_env_spec`` plus its
    ``max_episode_steps``), or None when ``gymnasium.make`` cannot rebuild it: an
    environment made without ``gymnasium.make``, with arguments JSON cannot hold, or
    wrapped afterwards in a wrapper that does not record its arguments."""
    spec = _env_spec(env)
    if spec is None or any(kwargs is None for _, kwargs in spec["wrappers"]):
        return None
    steps = getattr(env.spec, "max_episode_steps", None)
    if steps is not None:
        spec["kwargs"]["max_episode_steps"] = int(steps)
    return spec


def _rollout_block(
    block: tuple[GymSDQL, dict[str, Any], int, float, int, Any, int],
) -> Evaluation:
    """One block of :meth:`GymSDQL.evaluate` in a worker (module level, so workers can
    run it), on an environment made again from its spec."""
    slim, spec, i_t, run_t, episodes, stream, keep = block
    learner = copy.copy(slim)
    learner.env = remake(spec["id"], dict(spec["kwargs"]), spec["wrappers"])
    learner._validate()
    return learner._rollout_block(i_t, run_t, episodes, stream, keep)
