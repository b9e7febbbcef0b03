"""What every SDQL learner shares, whatever runs its episodes.

:class:`SampledDataLearner` holds the hyper-parameters of Alg. 3.1 and their checks,
the fitted attributes, the choice of T, greedy prediction, Monte Carlo evaluation,
``learn`` (its chunks, callbacks and per-episode records) and persistence. A subclass
says only how episodes run: :class:`~sdql.learn.sdql.SDQL` in the compiled loop,
:class:`~sdql.learn.gym_loop.GymSDQL` through a Gymnasium environment's API.

State layout: T is appended to the RL state (Eq. 3.3) as a separate Q slice per
candidate sample time, ``q_table_[i_T, grid point, action]``. T never changes within
an episode, so a slice per T is exactly a state dimension that no action can move,
and it keeps the k-NN search from mixing policies of different sample times.
"""

from __future__ import annotations

import dataclasses
import inspect
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np

from sdql import _validate, settings
from sdql.learn import callbacks, checkpoint, kernels, streams
from sdql.learn import rng as _rng
from sdql.learn.controller import HoldController, Rng, decision_episode, exploration
from sdql.learn.evaluation import Evaluation
from sdql.learn.holds import check_holds, hold_multiples, q_slices
from sdql.learn.qtable import QGrid, lookup_scratch
from sdql.learn.records import (
    COUNTERS,
    DECISIONS,
    FIXED,
    TEMPORL,
    Curves,
    Hyper,
    Learned,
    Lookup,
)
from sdql.learn.schedules import EpsilonSchedule
from sdql.learn.selection import AutoCost, CostSearch, Search, Workable, hold_rule, parse_cost
from sdql.learn.selection import parse as parse_selection
from sdql.settings import VALUE_RETURNS, Namer, argument_name
from sdql.tasks.shaping import check_sample_times, form_code, shaping_code

#: Called after each chunk of episodes; returning False stops ``learn``.
Callback = Callable[[Any], bool | None]

_CURVES = (
    ("sample_time_index", np.int64),
    ("average_reward", np.float64),
    ("steps", np.int64),
    ("outcome", np.int64),
)


def with_room(rows: np.ndarray, stop: int) -> np.ndarray:
    """``rows`` extended with zeroed rows to ``stop``, its first rows unchanged.

    The per-episode records are leading slices of a buffer that at least doubles when it
    grows, so a run learned in many short calls (a checkpoint every few hundred
    episodes) does not copy its whole history at every call.
    """
    buffer = rows.base
    if (
        isinstance(buffer, np.ndarray)
        and buffer.shape[0] >= stop
        and buffer.shape[1:] == rows.shape[1:]
        and buffer.dtype == rows.dtype
        and buffer.flags.c_contiguous
        and rows.ctypes.data == buffer.ctypes.data
    ):
        buffer[rows.shape[0] : stop] = 0
        return buffer[:stop]
    grown = np.zeros((max(stop, 2 * rows.shape[0]), *rows.shape[1:]), dtype=rows.dtype)
    grown[: rows.shape[0]] = rows
    return grown[:stop]


class SampledDataLearner:
    """Alg. 3.1's hyper-parameters, learned state, choice of T, evaluation and persistence.

    Parameters
    ----------
    grid : QGrid
        Discretization of the observation and the k of the k-NN lookup.
    sample_times : sequence of float
        Candidate sample times T in s (> 0). One candidate is plain Q-learning.
    shaping : str
        f(T): ``none``, ``linear``, ``square``, ``cube``, ``exp`` or ``quadratic``.
    shaping_form : str
        ``multiplicative`` (r = r_c f(T), Eq. 3.27) or ``additive`` (r = r_c + f(T)).
    alpha : float
        Q-learning step size α in (0, 1].
    gamma : float
        Discount γ in [0, 1).
    alpha_sample_time : float or None
        Step size of the V_T update (Eq. 3.1); ``None`` uses ``alpha`` as Alg. 3.1 does.
    epsilon : EpsilonSchedule or float
        ε for actions.
    epsilon_sample_time : EpsilonSchedule or float
        ε for the choice of T at the start of each episode (0.7 in §3.4.1).
    seed : int
        Root seed; training and evaluation draw from independent child streams.
    memory_budget : int
        Largest Q table allowed, in bytes.
    record_curves : bool
        Keep one row of learning curves per episode (``curves_``, 32 bytes an episode).
        ``False`` keeps memory flat over runs of millions of episodes; everything
        learned, and the run's result, is the same either way.
    share : str
        How the candidate sample times enter the k-NN estimate: ``none`` (each T has
        its own Q slice and its own neighbours) or ``knn`` (T is a k-NN dimension, Eq.
        3.3 read literally with Alg. 2.3: for k > 1 the neighbours of (s, T) can lie in
        adjacent candidates' slices, which share what they learn). With k = 1 both are
        the same, bit for bit.
    sample_time_width : float or None
        The width w_T of the T dimension under ``share = "knn"``, in s; ``None`` uses the
        smallest gap between candidates (adjacent candidates one unit apart).
    value_return : str
        The return R of an episode in the V_T update (Eq. 3.1): ``average`` (the average
        reward per decision, Alg. 3.1), ``total`` (the sum of the episode's rewards) or
        ``per_second`` (the sum over the episode's simulated time).
    selection : str or Workable
        Which T the learner reports, and so how it trains (:mod:`sdql.learn.selection`):
        ``"value"``, Alg. 3.1's argmax of V_T = f(T) × the average reward per
        decision, which is not the largest T that still works (it undershoots where
        the average reward falls with T while control holds, as on the pendulum, and
        overshoots where fewer decisions raise it, as with constant per-step rewards or
        negative rewards under multiplicative shaping); or ``"workable"`` (or a
        :class:`~sdql.learn.selection.Workable` with its settings), the largest
        candidate whose greedy success reaches the target, found in one run.

    Attributes
    ----------
    q_table_ : numpy.ndarray
        ``(n_T, grid points, actions)``, one Q slice per candidate T.
    v_sample_time_ : numpy.ndarray
        V_T of Eq. 3.1 per candidate.
    sample_time_visits_ : numpy.ndarray
        Training episodes run at each candidate.
    rng_state_ : numpy.ndarray
        The xoshiro256** state of the training draws.
    counters_ : numpy.ndarray
        ``[decisions, plant steps]`` (RK4 steps, or environment steps).
    curves_ : dict of numpy.ndarray
        Per episode: ``sample_time_index``, ``average_reward``, ``steps``, ``outcome``.
    search_ : Search or None
        The workable search's state (``selection = "workable"``).
    cost_search_ : CostSearch or None
        The decision-cost search's state (``decision_cost = "auto"``).
    """

    #: Arrays a subclass adds to the checkpoint, restored by ``set_state_arrays``.
    _extra_state: ClassVar[tuple[str, ...]] = ()

    # The settings this class reads, stored by __init__ under their argument names
    # (declared for the type checker; defaults and checks are in sdql.settings).
    sample_times: tuple[float, ...]
    shaping: str
    shaping_form: str
    alpha: float
    gamma: float
    alpha_sample_time: float | None
    epsilon: EpsilonSchedule
    epsilon_sample_time: EpsilonSchedule
    seed: int
    memory_budget: int
    record_curves: bool
    selection: str | Workable
    share: str
    sample_time_width: float | None
    value_return: str
    decision_cost: float | str | AutoCost

    # The decision-cost search (``decision_cost = "auto"``, documented above); a learner
    # that never searches (the network learner) keeps this None.
    cost_search_: CostSearch | None = None

    #: The schema's learner groups whose settings this class takes (see sdql.settings).
    settings_groups: ClassVar[tuple[str, ...]] = (settings.COMMON,)
    #: Whether the learner steps a Gymnasium environment of the user's (GymSDQL: ``env``,
    #: ``inner_steps_``, ``env_step_``, ``env_again``) rather than a compiled plant.
    steps_gymnasium: ClassVar[bool] = False
    #: Whether :func:`sdql.learn.controller.evaluation_pair` can replay its evaluation
    #: rollout for rollout (not the network learner's, whose copies step together).
    replays_evaluation: ClassVar[bool] = True

    #: Constructor arguments :meth:`get_params` leaves out (saved another way, or not at
    #: all); every other argument is saved, SB3's habit, so a new one needs no edit there.
    _unsaved_params: ClassVar[tuple[str, ...]] = ()
    #: Learned attributes (``name_``) a checkpoint leaves out; every other array or
    #: number ending in ``_`` is saved and restored by name.
    _unsaved_state: ClassVar[tuple[str, ...]] = ("compile_time_s_",)

    def __init__(self, grid: QGrid, **values: Any) -> None:
        # Every setting of the schema is stored unchanged under its argument name
        # (a subclass's signature lists them, see settings.learner_signature).
        self.grid = grid
        for name, value in values.items():
            setattr(self, name, value)
        self.sample_times = tuple(float(t) for t in self.sample_times)
        self.epsilon = EpsilonSchedule.parse(self.epsilon, "epsilon")
        self.epsilon_sample_time = EpsilonSchedule.parse(
            self.epsilon_sample_time, "epsilon_sample_time"
        )

    def shared_settings(self) -> dict[str, Any]:
        """``{argument: value}`` of the settings every learner takes (the ``common``
        group), e.g. to build a GymSDQL that learns as this learner does."""
        return {name: getattr(self, name) for name in settings.learner_settings((settings.COMMON,))}

    def settings_values(self) -> dict[str, Any]:
        """``{argument: value}`` of every schema setting this learner takes, and its grid."""
        names = settings.learner_settings(self.settings_groups)
        return {"grid": self.grid, **{name: getattr(self, name) for name in names}}

    # ------------------------------------------------------------ subclass hooks
    @property
    def n_actions(self) -> int:
        raise NotImplementedError

    @property
    def obs_names(self) -> tuple[str, ...]:
        raise NotImplementedError

    def _run_episodes(self, start: int, stop: int, curves: Curves, candidate: int) -> None:
        """Train episodes ``start`` to ``stop`` (see ``train_episodes``) into ``curves``."""
        raise NotImplementedError

    def _rollouts(
        self, i_t: int, run_t: float, episodes: int, stream: Any, keep: int, backend: Any
    ) -> Evaluation:
        """Greedy rollouts of Q slice ``i_t`` with the plant sampled at ``run_t``."""
        raise NotImplementedError

    def compiled_functions(self) -> list[Any]:
        """The compiled entry points this learner runs (for cache statistics)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ setup
    @staticmethod
    def check_common(
        values: Mapping[str, Any],
        groups: tuple[str, ...],
        n_actions: int,
        obs_names: tuple[str, ...],
        name: Namer = argument_name,
    ) -> None:
        """The checks every learner applies, compiled loop or Gymnasium loop alike.

        ``values`` maps argument names to values (:meth:`settings_values`); ``name``
        says how a message names an argument: by itself (the Python API) or by its
        config key (:func:`sdql.settings.config_key`, config validation), so the
        config is checked without building a learner.
        """
        if values["sample_times"] == settings.AUTO:
            raise ValueError(
                f'{name("sample_times")} = "auto" is a config\'s search; a learner takes its '
                "candidates: sdql.learn.selection.AutoRange(low, high, tolerance).candidates()"
            )
        settings.check_arguments(groups, values, name)
        times = values["sample_times"]
        # f(T) must not overflow
        check_sample_times(values["shaping"], times, name("sample_times"), name("shaping"))
        grid = values["grid"]
        if not isinstance(grid, QGrid):
            raise ValueError(f"{name('grid')} must be a QGrid, got {grid!r}")
        if grid.ndim != len(obs_names):
            raise ValueError(
                f"{name('grid')} must have {len(obs_names)} dimensions "
                f"({', '.join(obs_names)}), got {grid.ndim}"
            )
        rule = hold_rule(values["selection"])
        grid.check_budget(
            q_slices(rule, len(times)), n_actions, values["memory_budget"], name("grid")
        )
        parse_selection(values["selection"])
        check_holds(rule, values, name)

    def _validate_common(self) -> None:
        self.check_common(
            self.settings_values(), self.settings_groups, self.n_actions, self.obs_names
        )
        self._workable = parse_selection(self.selection)

    @property
    def hold_rule(self) -> int:
        """How a decision's hold is chosen: FIXED (one T per episode), ADAPTIVE or
        TEMPORL (per state, see :mod:`sdql.learn.kernels`)."""
        return hold_rule(self.selection)

    @property
    def primitive_index(self) -> int:
        """The candidate whose T is the primitive step of a hold chosen per state."""
        return int(np.argmin(self.sample_times))

    def holds_in_seconds(self, primitive: float) -> tuple[float, ...] | None:
        """Each candidate's hold in s when the primitive step is ``primitive`` (None for
        a fixed T: the hold is the sample time)."""
        if self.hold_rule == FIXED:
            return None
        return tuple(float(m) * primitive for m in self.holds())

    def holds(self) -> np.ndarray:
        """Each candidate's hold in primitive steps (all 1 for a fixed T)."""
        if self.hold_rule == FIXED:
            return np.ones(len(self.sample_times), dtype=np.int64)
        return hold_multiples(self.sample_times)

    def offered_holds(self) -> np.ndarray:
        """``Hyper.holds`` as the loops run them: :meth:`holds`, with 0 for a candidate
        not offered. Every candidate is offered, except while the decision-cost search
        holds one at every decision, or chose to (``CostSearch.fixed_hold``)."""
        holds = self.holds()
        only = -1 if self.cost_search_ is None else self.cost_search_.fixed_hold
        if only >= 0:
            holds = np.where(np.arange(holds.shape[0]) == only, holds, 0)
        return holds

    def reset_learning(self) -> None:
        """Forget everything learned: Q = 0, V_T = 0, fresh generator, no episodes."""
        n_t = len(self.sample_times)
        slices = q_slices(self.hold_rule, n_t)
        self.q_table_ = np.zeros((slices, self.grid.n_cells, self.n_actions))
        self.v_sample_time_ = np.zeros(n_t)
        self.sample_time_visits_ = np.zeros(n_t, dtype=np.int64)
        self.rng_state_ = _rng.new_state(self._stream(streams.TRAIN))
        self.counters_ = np.zeros(COUNTERS, dtype=np.int64)
        self.curves_ = {name: np.zeros(0, dtype=dtype) for name, dtype in _CURVES}
        self.wall_time_s_ = 0.0
        self.compile_time_s_ = 0.0
        self._episodes_done = 0
        self.search_: Search | None = (
            None if self._workable is None else Search(self._workable, self.sample_times)
        )
        auto_cost = parse_cost(self.decision_cost)
        self.cost_search_ = (
            None if auto_cost is None else CostSearch(auto_cost, self.primitive_index, self.holds())
        )

    def _stream(self, stream: streams.Stream) -> np.random.SeedSequence:
        """This learner's child of ``SeedSequence(seed)`` for ``stream``."""
        return streams.child(self.seed, stream)

    # ---------------------------------------------------------------- records
    def hyper(self) -> Hyper:
        """The hyper-parameters as the compiled loop reads them."""
        return Hyper(
            np.asarray(self.sample_times, dtype=np.float64),
            float(self.alpha),
            float(self.gamma),
            float(self.alpha if self.alpha_sample_time is None else self.alpha_sample_time),
            self.epsilon.as_array(),
            self.epsilon_sample_time.as_array(),
            shaping_code(self.shaping),
            form_code(self.shaping_form),
            self._learns_policy(),
            VALUE_RETURNS.index(self.value_return),
            self.hold_rule,
            self.decision_cost_,
            self.offered_holds(),
        )

    def _learns_policy(self) -> bool:
        return True

    def lookup(self) -> Lookup:
        # Made once per grid and candidates: a mission asks for it at every decision.
        key = (self.grid, tuple(self.sample_times), self.share, self.sample_time_width)
        cached = self.__dict__.get("_lookup_made")
        if cached is not None and cached[0] == key:
            made: Lookup = cached[1]
            return made
        times = np.asarray(self.sample_times, dtype=np.float64)
        made = Lookup(
            *self.grid.arrays(),
            self.grid.k,
            self.grid.n_cells,
            self.share == "knn",
            times / self.resolved_sample_time_width(),
        )
        self._lookup_made = (key, made)
        return made

    def resolved_sample_time_width(self) -> float:
        """w_T: ``sample_time_width``, or the smallest gap between candidates (1 s for one)."""
        if self.sample_time_width is not None:
            return float(self.sample_time_width)
        gaps = np.diff(np.sort(np.asarray(self.sample_times)))
        return float(gaps.min()) if gaps.size else 1.0

    def rows(self, observation: np.ndarray, i_t: int) -> np.ndarray:
        """The flat Q-table rows (``q_table_.reshape(-1, actions)``) whose average
        estimates Q(observation, T_i, ·): the k nearest grid points in T_i's slice, or the
        nearest (grid point, candidate) pairs with ``share = "knn"``.

        ``ValueError`` unless the observation has exactly the grid's dimensions: the
        compiled lookup would read past a shorter one."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.shape != (self.grid.ndim,):
            names = ", ".join(self.obs_names)
            raise ValueError(
                f"observation must be {self.grid.ndim} numbers ({names}), got an array of "
                f"shape {obs.shape}"
            )
        idx = np.zeros(self.grid.k, dtype=np.int64)
        scratch = lookup_scratch(self.grid.k, self.grid.ndim)
        # The compiled loop's own lookup (the k = 1 shortcut included).
        kernels.gym_kernels(self.grid.k > 1)["gym_observe"](self.lookup(), obs, i_t, idx, scratch)
        return idx

    def learned(self) -> Learned:
        return Learned(
            self.q_table_,
            self.v_sample_time_,
            self.sample_time_visits_,
            self.rng_state_,
            self.counters_,
        )

    # --------------------------------------------------------------- learning
    @property
    def episodes_(self) -> int:
        """Episodes learned so far (also inside a ``learn`` callback)."""
        return self._episodes_done

    @property
    def decisions_(self) -> int:
        return int(self.counters_[DECISIONS])

    def learn(
        self,
        episodes: int,
        callback: callbacks.CallbackLike = None,
        chunk: int = 250,
        progress_bar: bool = False,
        verbose: int = 0,
    ) -> Self:
        """Run up to ``episodes`` more episodes, calling ``callback(self)`` after every ``chunk``.

        With ``selection = "workable"`` the episodes go to one candidate at a time and
        learning stops early once the search has decided (see :attr:`search_finished_`).
        The result does not depend on ``chunk``: the loop keeps all its state in arrays.

        Parameters
        ----------
        episodes : int
            Episodes to learn at most.
        callback : callable, list of callables or None
            ``callback(self) -> bool | None`` after every chunk (``False`` stops), or
            the callbacks of :mod:`sdql.learn.callbacks` (``EvalCallback``, ...), which
            may ask for chunks to end at their own episode counts.
        chunk : int
            Episodes between two calls of the callbacks, at most.
        progress_bar : bool
            Draw a bar of the episodes done of ``episodes``, with its rate and ETA, on
            stderr (:class:`sdql.progress.Reporter`).
        verbose : int
            0: nothing; 1: one line per chunk on stderr (the episodes, the T trained,
            the workable search's last check).

        Bars, lines and callbacks that only observe change nothing learned.
        """
        _validate.positive_int("episodes", episodes, minimum=0)
        _validate.positive_int("chunk", chunk)
        run = callbacks.Training(callback, progress_bar, verbose)
        start = self.episodes_
        stop = start + episodes
        if self.record_curves:
            for name in self.curves_:
                self.curves_[name] = with_room(self.curves_[name], stop)
            self._grow_records(start, stop)
            rows = self.curves_
        else:
            # The loop writes episode e's row at e mod the length: a chunk-sized ring
            # that is thrown away.
            ring = max(1, min(chunk, episodes))
            rows = {name: np.zeros(ring, dtype=dtype) for name, dtype in _CURVES}
        curves = Curves(**rows)
        # An empty range compiles the loop (on a process's first call) and changes
        # nothing, so wall_time_s_ measures learning and compile_time_s_ the compiler.
        began = time.perf_counter()
        self._run_episodes(start, start, curves, -1)
        self.compile_time_s_ += time.perf_counter() - began
        # The workable search, or the decision-cost search (whose costs all train the
        # holds chosen per state, in primitive steps of the smallest T).
        search = self.search_ if self.search_ is not None else self.cost_search_
        try:
            run.start(self, episodes)  # a callback's refusal still trims the records
            while self.episodes_ < stop and not self.search_finished_:
                first = self.episodes_
                size = run.chunk(first, chunk)  # chunk, or to where a callback is due
                if search is None:  # Alg. 3.1: every episode chooses its T; or the
                    # holds are chosen per state, in primitive steps of the smallest T
                    upto = min(first + size, stop)
                    candidate = -1 if self.hold_rule == FIXED else self.primitive_index
                else:
                    upto = first + search.next_segment(self, first, stop, size)
                    candidate = search.current if search is self.search_ else self.primitive_index
                began = time.perf_counter()
                try:
                    self._run_episodes(first, upto, curves, candidate)
                    self._episodes_done = upto
                    if search is not None:
                        search.after_segment(self)
                finally:
                    self.wall_time_s_ += time.perf_counter() - began
                if not self._after_chunk(run):
                    break
            run.end(self)
        finally:
            # The records list exactly the episodes run, also after a callback stopped
            # early or an environment raised.
            if self.record_curves:
                for name in self.curves_:
                    self.curves_[name] = self.curves_[name][: self.episodes_]
                self._trim_records(self.episodes_)
            run.close(self)
        return self

    def _after_chunk(self, run: callbacks.Training) -> bool:
        """``run.after_chunk`` (False: stop) with the per-episode records cut to the
        episodes learned, as a checkpoint holds them (a callback may save or copy the
        learner), then put back to the buffers the loop writes: views of the same
        memory both ways, nothing copied."""
        if run.hooks is None or not self.record_curves:
            return run.after_chunk(self)
        before, curves = dict(vars(self)), self.curves_
        full = dict(curves)
        for name in curves:
            curves[name] = full[name][: self.episodes_]
        self._trim_records(self.episodes_)
        cut = {n: v for n, v in vars(self).items() if n in before and v is not before[n]}
        try:
            return run.after_chunk(self)
        finally:
            if self.curves_ is curves:  # unless a callback put another state in
                curves.update(full)
            for name, value in cut.items():
                if getattr(self, name) is value:
                    setattr(self, name, before[name])

    @property
    def search_finished_(self) -> bool:
        """Whether the workable search, or the decision-cost search, has decided (always
        False without one)."""
        if self.cost_search_ is not None:
            return self.cost_search_.finished
        return self.search_ is not None and self.search_.finished

    @property
    def decision_cost_(self) -> float:
        """The decision cost in effect: ``decision_cost``, or under ``"auto"`` the cost
        its search trains (once ended, the cost it chose)."""
        if self.cost_search_ is not None:
            return self.cost_search_.cost
        return float(self.decision_cost)  # type: ignore[arg-type]  # a number unless "auto"

    def policy_snapshot(self) -> np.ndarray:
        """A copy of the whole policy as it is now (the decision-cost search keeps the
        policy it confirmed at a cost): the Q table."""
        return np.array(self.q_table_, copy=True)

    def restore_policy(self, snapshot: np.ndarray) -> None:
        """Act and train on from a :meth:`policy_snapshot` (copied in, not shared)."""
        self.q_table_[...] = snapshot

    def episodes_left(self, budget: int) -> int:
        """Episodes a run of ``budget`` episodes still has to learn.

        The value rule learns ``budget`` episodes in all. The workable search gives
        each candidate at most ``probe_episodes`` and ends on its own, so it has
        episodes left until it has decided, whatever ``budget`` says; so does the
        decision-cost search, within its own budget.
        """
        if self.search_ is not None:
            return self.search_.remaining_bound(self)
        if self.cost_search_ is not None:
            return self.cost_search_.remaining_bound(self)
        return max(budget - self.episodes_, 0)

    def _grow_records(self, start: int, stop: int) -> None:
        """Room for more per-episode records beyond the curves (dynamics history)."""

    def _trim_records(self, done: int) -> None:
        """Cut the per-episode records beyond the curves to ``done`` episodes."""

    # ------------------------------------------------------------ choosing T
    @property
    def best_sample_time_(self) -> float:
        """The chosen T: argmax V_T (the lowest T among equal values) under the value
        rule; the largest workable T under the workable search (with none found, the
        candidate measured best)."""
        if self.search_ is not None:
            return self.sample_times[self.search_.reported_index()]
        if self.hold_rule != FIXED:  # the holds are whole numbers of the smallest
            return self.sample_times[self.primitive_index]
        return self.sample_times[int(np.argmax(self.v_sample_time_))]

    def selection_summary(self) -> dict[str, Any]:
        """``summary.json["selection"]``: the rule and, for the workable search, its
        outcome and each candidate's measured success and training episodes."""
        if self.search_ is None and self.hold_rule != FIXED:
            searched = self.cost_search_
            return {
                "rule": self.selection,
                "primitive_sample_time": self.best_sample_time_,
                "holds": [int(m) for m in self.holds()],
                "decision_cost": self.decision_cost_,
                **({} if searched is None else {"decision_cost_search": searched.summary(self)}),
            }
        if self.search_ is None:
            return {"rule": "value"}
        return self.search_.summary(self)

    def sample_time_index(self, sample_time: float | None) -> int:
        """Index of a candidate T (the best one when ``None``)."""
        if sample_time is None:
            return self.sample_times.index(self.best_sample_time_)
        if sample_time in self.sample_times:  # the common case, without numpy
            return self.sample_times.index(sample_time)
        matches = np.flatnonzero(np.isclose(self.sample_times, sample_time, rtol=0, atol=1e-12))
        if matches.size == 0:
            listed = ", ".join(f"{t:g}" for t in self.sample_times)
            raise ValueError(
                f"sample_time must be one of the candidates {listed}, got {sample_time!r}"
            )
        return int(matches[0])

    @staticmethod
    def check_time_limit(
        sample_times: Any, limit: float | None, limit_name: str, name: Namer = argument_name
    ) -> None:
        """Refuse a candidate longer than the episode: its one decision would end it."""
        if limit is None:
            return
        for i, t in enumerate(sample_times):
            if t > limit * (1 + 1e-9):
                raise ValueError(
                    f"{name('sample_times')}[{i}] = {t:g} s is longer than the task's time "
                    f"limit {limit_name} = {limit:g} s"
                )

    # ------------------------------------------------------------- evaluating
    def greedy_rollouts(self, i_t: int, episodes: int, stream: Any) -> Evaluation:
        """``episodes`` greedy rollouts of candidate ``i_t``'s policy at its own T, drawn
        from ``stream`` (a ``numpy.random.SeedSequence``), no trajectories kept."""
        return self._rollouts(i_t, self.sample_times[i_t], episodes, stream, 0, None)

    def copy_policy(self, source: int, target: int) -> None:
        """Start candidate ``target`` from candidate ``source``'s Q slice (a warm start)."""
        self.q_table_[target] = self.q_table_[source]

    def keep_policy(self, i: int) -> None:
        """Keep candidate ``i``'s policy as it is now (the workable search confirmed it):
        nothing to do for a table, whose slice of ``i`` no other candidate's training
        changes."""

    def evaluate(
        self,
        episodes: int = 100,
        sample_time: float | None = None,
        policy_sample_time: float | None = None,
        seed: int | None = None,
        keep: int = 10,
        backend: Any = None,
    ) -> Evaluation:
        """Monte Carlo greedy (ε = 0, no learning) rollouts from sampled initial states.

        Parameters
        ----------
        episodes : int
            Rollouts.
        sample_time : float or None
            T at which the plant is sampled; the learned best T by default. Any T > 0
            works on a built-in plant, e.g. to run a policy learned at 0.05 s at 0.08 s
            (§3.4.2).
        policy_sample_time : float or None
            Which learned Q slice acts; by default the one of ``sample_time`` if it is a
            candidate, else the best T's (``Evaluation.policy_sample_time`` says which).
        seed : int or None
            Seed of the rollouts; by default a stream independent of training.
        keep : int
            Number of rollouts whose trajectories are kept.
        backend : sdql.distribute.Backend or None
            Shares blocks of rollouts out, e.g. ``sdql.distribute.PoolBackend()``, where
            the learner supports it; the result is the same either way.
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
        stream = self._stream(streams.EVALUATION) if seed is None else np.random.SeedSequence(seed)
        evaluation = self._rollouts(i_t, run_t, episodes, stream, keep, backend)
        evaluation.policy_sample_time = self.sample_times[i_t]
        return evaluation

    def predict(
        self,
        observation: Any,
        sample_time: float | None = None,
        deterministic: bool = True,
        rng: Rng = None,
        epsilon: float | None = None,
    ) -> Any:
        """The action for one observation, or an array of actions for a batch.

        Parameters
        ----------
        observation : array_like
            One observation (``len(obs_names)`` numbers; for a GymSDQL, an observation
            of ``env.observation_space``, e.g. an int for ``Discrete``) or a batch of
            them with a leading axis of n, as a vector environment stacks them. Another
            shape, a NaN or an infinite value is a ``ValueError``, a value that is not
            a number a ``TypeError``, each in one line naming the observation's parts.
        sample_time : float or None
            The candidate T whose Q slice (or head) acts; the best T by default. Under
            a hold chosen per state the action is :meth:`predict_hold`'s.
        deterministic : bool
            ``True``: the greedy action, the lowest among equal values, as SB3's
            ``predict`` does (no draw). ``False``: the learner's exploration, ε-greedy
            (Alg. 2.2) with ties broken at random, the training loop's own compiled
            choice, drawn from ``rng``.
        rng : int, numpy.random.SeedSequence, numpy.ndarray or None
            The generator of ``deterministic=False``: a seed (every call starts from
            it afresh), or an xoshiro256** state of :func:`sdql.learn.rng.new_state`,
            advanced in place, so that calls sharing it continue one stream; ``None``
            seeds from the operating system's entropy.
        epsilon : float or None
            ε of ``deterministic=False``; by default the last ε of the learner's
            ``epsilon`` schedule (its ``start`` when constant, else its ``end``), the
            exploration its training ended with. ``epsilon=0`` is the greedy policy
            that :meth:`evaluate` runs, ties broken at random.

        Returns
        -------
        int or numpy.ndarray
            An action of the environment's action space for one observation (an int
            for a ``Discrete`` one); an array of n of them for a batch.

        Notes
        -----
        The action itself, not SB3's ``(action, state)`` pair: a table or a network
        lookup keeps no state between observations, and every caller of sdql takes
        ``learner.predict(obs)`` as the action. SB3's protocol, whose state holds an
        action for its hold, is :meth:`controller`'s.

        A batch gives exactly the actions of one call per observation, in order (with
        ``deterministic=False``, of calls that share one generator state).
        """
        rows, batched = self._observation_rows(observation)
        i_t = self.sample_time_index(sample_time) if self.hold_rule == FIXED else 0
        draws, eps = exploration(self, deterministic, rng, epsilon)
        chosen = [self._decide(row, i_t, draws, eps)[1] for row in rows]
        return self._env_actions(np.array(chosen, dtype=np.int64), batched)

    def predict_hold(
        self,
        observation: Any,
        deterministic: bool = True,
        rng: Rng = None,
        epsilon: float | None = None,
    ) -> tuple[Any, Any]:
        """Under a hold chosen per state: ``(hold in s, action)`` for one observation, or
        two arrays for a batch (see :meth:`predict` for the arguments). Greedy as the
        learner's greedy rollouts choose (adaptive: the best pair of Q; TempoRL: the
        best action, then its best skip), the lowest among ties where the rollouts
        break ties at random."""
        if self.hold_rule == FIXED:
            raise ValueError(
                f"predict_hold needs sdql.selection = 'adaptive' or 'temporl', got {self.selection!r}"
            )
        rows, batched = self._observation_rows(observation)
        draws, eps = exploration(self, deterministic, rng, epsilon)
        chosen = np.array([self._decide(row, 0, draws, eps) for row in rows], dtype=np.int64)
        chosen = chosen.reshape(-1, 2)  # an empty batch too
        holds = np.asarray(self.holds(), dtype=np.float64)[chosen[:, 0]] * self.best_sample_time_
        actions = self._env_actions(chosen[:, 1], batched)
        return (holds, actions) if batched else (float(holds[0]), actions)

    def controller(
        self, sample_time: float | None = None, epsilon: float | None = None, rng: Rng = None
    ) -> HoldController:
        """This learner's policy under Stable-Baselines3's policy protocol, each action
        held for its hold: a :class:`~sdql.learn.controller.HoldController` (its
        ``make_env()`` is the environment it runs on)."""
        return HoldController(self, sample_time, epsilon, rng)

    def _observation_rows(self, observation: Any) -> tuple[np.ndarray, bool]:
        """``(rows, batched)``: ``observation`` checked, as float rows ``(n, dims)``."""
        from sdql.envs.spaces import observation_rows

        return observation_rows(self._observation_space(), observation, self.obs_names)

    def _observation_space(self) -> Any:
        # Made once: a mission asks at every decision.
        space = self.__dict__.get("_observation_box")
        if space is None or space.shape != (len(self.obs_names),):
            import gymnasium as gym

            space = gym.spaces.Box(-np.inf, np.inf, (len(self.obs_names),), np.float64)
            self._observation_box = space
        return space

    def _decide(
        self, obs: np.ndarray, i_t: int, draws: np.ndarray | None, epsilon: float
    ) -> tuple[int, int]:
        """One decision at one checked observation: ``(hold index, action index)`` (the
        hold index is ``i_t`` at a fixed T). Greedy with the lowest among ties when
        ``draws`` is None, else the loops' compiled ε-greedy choice drawn from ``draws``."""
        rule = self.hold_rule
        idx = self.rows(obs, i_t if rule == FIXED else 0)
        if draws is not None:
            ep = decision_episode(self, epsilon)
            fns = kernels.gym_kernels(self.grid.k > 1)
            q_now, _, _, _, starts, _, q_joint = kernels.decision_arrays(
                self.grid.k, self.n_actions, ep
            )
            q_rows = self.q_table_.reshape(-1, self.n_actions)
            hold, action, _ = fns["gym_choose"](
                ep.rule, q_rows, idx, i_t, ep, self.grid.n_cells, draws, q_joint, q_now, starts
            )
            return int(hold), int(action)
        # The loop's k-NN estimate bit for bit: the rows summed in order, times 1/k.
        inv_k = 1.0 / idx.shape[0]
        if rule == FIXED:
            rows = self.q_table_.reshape(-1, self.n_actions)
            values = rows[idx[0]] if idx.shape[0] == 1 else rows[idx].sum(axis=0) * inv_k
            return i_t, int(np.argmax(values))
        values = self.q_table_[:, idx].sum(axis=1) * inv_k  # (slices, actions)
        if rule == TEMPORL:
            action = int(np.argmax(values[0]))
            return int(np.argmax(values[1:, action])), action
        best_hold, best_action = np.unravel_index(int(np.argmax(values)), values.shape)
        return int(best_hold), int(best_action)

    def _env_actions(self, indices: np.ndarray, batched: bool) -> Any:
        """Action indices as the environment takes them: an int, or the array of a batch."""
        return indices if batched else int(indices[0])

    # ---------------------------------------------------------- persistence
    def get_params(self) -> dict[str, Any]:
        """Every constructor argument, JSON-ready, enough to rebuild an identical learner
        (all but ``_unsaved_params``, each encoded by its type)."""
        names = [n for n in inspect.signature(type(self)).parameters if n != "self"]
        params = {
            n: self._param(n, getattr(self, n)) for n in names if n not in self._unsaved_params
        }
        params["selection"] = (
            self._workable.to_config()
            if self._workable is not None
            else (self.selection if isinstance(self.selection, str) else "value")
        )
        return params

    def _param(self, name: str, value: Any) -> Any:
        """One argument as JSON: a grid, schedule or settings object by its own form, a
        plant or task dataclass by its import path and fields."""
        if isinstance(value, QGrid):
            return {
                "low": list(value.low),
                "high": list(value.high),
                "bins": list(value.bins),
                "k": value.k,
                "widths": None if value.widths is None else list(value.widths),
            }
        if hasattr(value, "to_config"):  # EpsilonSchedule, Workable, DynamicsLearning
            return value.to_config()
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return checkpoint.dataclass_to_dict(value)
        return list(value) if isinstance(value, tuple) else value

    @staticmethod
    def _grid_from_params(grid: dict[str, Any]) -> QGrid:
        return QGrid(
            tuple(grid["low"]),
            tuple(grid["high"]),
            tuple(grid["bins"]),
            grid["k"],
            None if grid["widths"] is None else tuple(grid["widths"]),
        )

    def _saved_state(self) -> list[str]:
        """The learned attributes a checkpoint holds: every array or number whose name
        ends in ``_``, but ``_unsaved_state``."""
        return [
            name
            for name, value in vars(self).items()
            if name.endswith("_")
            and not name.startswith("_")
            and isinstance(value, np.ndarray | float)
            and name not in self._unsaved_state
        ]

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Everything learned, as arrays (what a checkpoint holds)."""
        arrays = {name[:-1]: np.asarray(getattr(self, name)) for name in self._saved_state()}
        arrays["episodes"] = np.array(self._episodes_done)
        arrays.update({f"curve_{name}": arr for name, arr in self.curves_.items()})
        if self.search_ is not None:
            arrays.update(self.search_.arrays())
        if self.cost_search_ is not None:
            arrays.update(self.cost_search_.arrays())
        return arrays

    #: Arrays whose shape the settings fix: a checkpoint of another shape is refused.
    _fixed_shapes: ClassVar[tuple[str, ...]] = ("q_table",)

    def set_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`state_arrays` returned; shapes must match. An array this
        learner has and an older checkpoint lacks keeps its fresh value."""
        for key in self._fixed_shapes:
            expected = getattr(self, f"{key}_").shape
            if arrays[key].shape != expected:
                label = "Q table" if key == "q_table" else key
                raise ValueError(
                    f"checkpoint {label} has shape {arrays[key].shape}, the config gives {expected}"
                )
        for name in self._saved_state():
            if name[:-1] not in arrays:
                continue
            current = getattr(self, name)
            if isinstance(current, float):
                setattr(self, name, float(arrays[name[:-1]]))
            else:
                setattr(self, name, np.array(arrays[name[:-1]], dtype=current.dtype))
        self.curves_ = {name: np.array(arrays[f"curve_{name}"]) for name in self.curves_}
        # Checkpoints before record_curves counted episodes by their curves.
        self._episodes_done = int(arrays.get("episodes", self.curves_["steps"].shape[0]))
        if self.search_ is not None:
            self.search_.restore(arrays)
        if self.cost_search_ is not None:
            self.cost_search_.restore(arrays)

    def save(self, path: str | Path) -> None:
        """Save hyper-parameters and learned state to one ``.npz`` file, atomically."""
        checkpoint.write(path, self)

    @classmethod
    def load(cls, path: str | Path, **context: Any) -> Self:
        """Rebuild a learner saved by :meth:`save` (of this class or a subclass)."""
        learner = checkpoint.load(path, **context)
        if not isinstance(learner, cls):
            raise ValueError(
                f"checkpoint {path} holds a {type(learner).__name__}, not a {cls.__name__}"
            )
        return learner
