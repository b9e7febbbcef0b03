"""Sampled-Data Q-learning (Alg. 3.1) in the compiled loop; Q-learning is its one-T case.

:class:`SDQL` runs whole chunks of episodes in :func:`sdql.learn.kernels.train_episodes`,
compiled (and cached on disk) for its plant and task; everything it shares with the
Gymnasium learner lives in :class:`~sdql.learn.base.SampledDataLearner`.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from sdql import settings
from sdql.integrate import check_step
from sdql.learn import checkpoint, kernels, streams
from sdql.learn import rng as _rng
from sdql.learn.base import SampledDataLearner, with_room
from sdql.learn.dynamics import DynamicsLearning
from sdql.learn.dynamics.kernels import TRANSITION_COLUMNS
from sdql.learn.evaluation import Evaluation
from sdql.learn.qtable import QGrid
from sdql.learn.records import (
    FIXED,
    PLANT_STEPS,
    Curves,
    Dynamics,
    Problem,
    Rollouts,
    greedy_episode,
    no_dynamics,
)
from sdql.learn.schedules import SCHEDULE_COLUMNS, EpsilonSchedule
from sdql.learn.selection import AutoCost, Workable
from sdql.learn.selection import parse as parse_selection
from sdql.settings import Namer, argument_name
from sdql.tasks import is_success
from sdql.tasks.base import check_problem, decisions_to_limit
from sdql.tasks.kinds import adapted
from sdql.tasks.pair import pair_addresses
from sdql.tasks.probe import probe
from sdql.tasks.shaping import form_code, shaping_code, shaping_factor

#: Most RK4 steps one decision may take: more would run for seconds without a sign of
#: life (a hold of 10⁶ s at h = 0.01 s is 10⁸ steps).
MAX_STEPS_PER_DECISION = 10_000_000

#: Rollouts per block of a Monte Carlo evaluation (each block has its own seed stream).
EVALUATION_BLOCK = 1000


@settings.learner_signature(settings.COMMON, settings.COMPILED)
class SDQL(SampledDataLearner):
    """Learn a sample time and a policy together (Alg. 3.1).

    Parameters
    ----------
    plant, task
        A plant dataclass of :mod:`sdql.systems` and a task of :mod:`sdql.tasks` (or
        your own, see :mod:`sdql.systems.base` and :mod:`sdql.tasks.base`).
    grid : QGrid
        Discretization of the observation and the k of the k-NN lookup.
    dynamics : DynamicsLearning or None
        States whose dynamics FODL/SODL learn in the same episodes (Alg. 4.2, 4.4).
    learn_policy : bool
        ``False`` freezes Q and V_T, so only the dynamics learn: FODL/SODL after SDQL
        (Alg. 4.1, 4.3), with ε for actions usually 0 (the greedy policy).

    Notes
    -----
    The other keyword arguments are the settings of :mod:`sdql.settings` (groups
    ``common`` and ``compiled``; ``inspect.signature(SDQL)`` lists them with their
    defaults): those of :class:`~sdql.learn.base.SampledDataLearner`, and ``h``, the
    largest RK4 step in s, and ``hold``, ``exact`` (sdql's integrator: steps of at most h
    summing to T) or ``rounded`` (round(T/h) whole steps of h, a fixed-step simulator's
    hold, for the §4.4 study; training only, evaluation always holds exactly).

    With learning curves kept, V^π is also kept after every episode (``dynamics_history_``).
    """

    h: float  # settings this class reads (see sdql.settings)
    hold: str

    #: The candidate whose policy acts in ``_rollout_block`` (an index of ``q_table_``).
    _acting: int = 0

    _fixed_shapes: ClassVar[tuple[str, ...]] = ("q_table", "dynamics_values", "transitions")
    _extra_state: ClassVar[tuple[str, ...]] = (
        "dynamics_values",
        "dynamics_history",
        "transitions",
        "n_transitions",
        "dynamics_rng_state",
    )

    def _init(
        self,
        plant: Any,
        task: Any,
        grid: QGrid,
        *,
        dynamics: DynamicsLearning | None = None,
        learn_policy: bool = True,
        **values: Any,
    ):
        super().__init__(grid, **values)
        self.plant = plant
        # The task as a config would build it: the fields the plant decides filled in.
        self.task = adapted(task, plant)
        self.dynamics = dynamics
        self.learn_policy = learn_policy
        self._validate()
        self.reset_learning()

    # BEGIN SDQL.__init__: generated from sdql.settings by `python -m sdql._signatures --write`
    if TYPE_CHECKING:

        def __init__(
            self,
            plant: Any,
            task: Any,
            grid: QGrid,
            *,
            dynamics: DynamicsLearning | None = None,
            learn_policy: bool = True,
            alpha: float = 0.1,
            gamma: float = 0.9,
            epsilon: EpsilonSchedule | float = 0.1,
            h: float = 0.01,
            memory_budget: int = 2147483648,
            hold: str = "exact",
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
        ) -> None: ...

    else:
        __init__ = _init
    # END SDQL.__init__

    # ------------------------------------------------------------------ setup
    @property
    def n_actions(self) -> int:
        return int(self.task.n_actions)

    @property
    def obs_names(self) -> tuple[str, ...]:
        return tuple(self.task.obs_names)

    @classmethod
    def check_settings(
        cls,
        plant: Any,
        task: Any,
        values: Mapping[str, Any],
        learn_policy: bool = True,
        name: Namer = argument_name,
    ) -> None:
        """Every check of an SDQL's settings (``values``: argument -> value), without
        building one; ``name`` names the arguments (see ``check_common``)."""
        check_problem(plant, task)  # a user's own plant or task, before any work
        groups = (settings.COMMON, settings.COMPILED)
        cls.check_common(values, groups, int(task.n_actions), tuple(task.obs_names), name)
        check_step(plant, values["sample_times"], values["h"], values["hold"], name("h"))
        cls.check_time_limit(values["sample_times"], float(task.max_time), "task.max_time", name)
        for i, t in enumerate(values["sample_times"]):
            if t / values["h"] > MAX_STEPS_PER_DECISION:
                raise ValueError(
                    f"{name('sample_times')}[{i}] = {t:g} s takes {t / values['h']:.3g} RK4 "
                    f"steps of {name('h')} = {values['h']:g} s per decision, more than "
                    f"{MAX_STEPS_PER_DECISION:,}; use a shorter T or a larger {name('h')}"
                )
        # What the kernels read and write, run once in Python on checked arrays.
        probe(plant, task, float(min(values["sample_times"])))
        if parse_selection(values["selection"]) is not None and not learn_policy:
            raise ValueError(
                f"{name('selection')} = 'workable' needs a policy that learns; a frozen "
                f"policy (dynamics.policy) keeps its own T: use {name('selection')} = 'value'"
            )

    def _validate(self) -> None:
        self.check_settings(self.plant, self.task, self.settings_values(), self.learn_policy)
        self._workable = parse_selection(self.selection)

    def reset_learning(self) -> None:
        super().reset_learning()
        if self.dynamics is None:
            empty = no_dynamics()
            self._dyn_spec, self._dyn_cand, self._dyn_count = (
                empty.spec,
                empty.candidates,
                empty.n_candidates,
            )
            record = 0
        else:
            self._dyn_spec = self.dynamics.spec(self.plant)
            self._dyn_cand, self._dyn_count = self.dynamics.candidate_arrays(self.plant)
            record = self.dynamics.record
        n_ch = self._dyn_spec.shape[0]
        max_c = self._dyn_cand.shape[1]
        self.dynamics_values_ = np.zeros((n_ch, max_c))
        self.dynamics_history_ = np.zeros((0, n_ch, max_c))
        self.transitions_ = np.zeros((n_ch, record, TRANSITION_COLUMNS))
        self.n_transitions_ = np.zeros(n_ch, dtype=np.int64)
        self.dynamics_rng_state_ = _rng.new_state(self._stream(streams.DYNAMICS))

    # ---------------------------------------------------------------- records
    def _learns_policy(self) -> bool:
        return bool(self.learn_policy)

    def problem(self, rounded_hold: bool | None = None) -> Problem:
        """The plant and task as the compiled loop reads them (compiling, or loading,
        the pair's callbacks on first use)."""
        rounded = self.hold == "rounded" if rounded_hold is None else rounded_hold
        start, step = pair_addresses(self.plant, self.task, "rounded" if rounded else "exact")
        return Problem(
            self.plant.as_array(),
            self.task.as_array(),
            len(self.plant.state_names),
            len(self.plant.input_names),
            int(self.task.n_ctrl),
            int(self.task.n_obs),
            int(self.task.n_uniforms),
            float(self.h),
            float(self.task.max_time),
            start,
            step,
        )

    def _dynamics_record(self) -> Dynamics:
        n_ch, max_c = self.dynamics_values_.shape
        dynamics = self.dynamics
        return Dynamics(
            self._dyn_spec,
            self._dyn_cand,
            self._dyn_count,
            self.dynamics_values_,
            np.zeros((n_ch, max_c)),
            np.zeros((n_ch, max_c), dtype=np.int64),
            self.transitions_,
            self.n_transitions_,
            self.dynamics_rng_state_,
            np.zeros(SCHEDULE_COLUMNS) if dynamics is None else dynamics.epsilon.as_array(),
            0.0 if dynamics is None else float(dynamics.alpha),
            0.0 if dynamics is None else float(dynamics.noise),
            self.dynamics_history_,
        )

    def _loop(self) -> dict[str, Any]:
        return kernels.loop_for(
            self.plant,
            self.task,
            self.dynamics is not None,
            self.hold,
            self.grid.k > 1,
            self.hold_rule != FIXED,
        )

    def compiled_functions(self) -> list[Any]:
        return list(self._loop().values())

    # --------------------------------------------------------------- learning
    def _grow_records(self, start: int, stop: int) -> None:
        self.dynamics_history_ = with_room(self.dynamics_history_[:start], stop)

    def _trim_records(self, done: int) -> None:
        self.dynamics_history_ = self.dynamics_history_[:done]

    def _run_episodes(self, start: int, stop: int, curves: Curves, candidate: int) -> None:
        self._loop()["train_episodes"](
            self.problem(),
            self.lookup(),
            self.hyper(),
            self.learned(),
            curves,
            self._dynamics_record(),
            start,
            stop,
            candidate,
        )

    def dynamics_results(self) -> dict[str, Any]:
        """Per learned state: grid argmax, refined estimate, V table, least-squares fit."""
        from sdql.learn.dynamics import results

        if self.dynamics is None:
            return {}
        return results(
            self.dynamics, self.dynamics_values_, self.transitions_, self.n_transitions_, self.plant
        )

    @property
    def rk4_steps_(self) -> int:
        return int(self.counters_[PLANT_STEPS])

    # ------------------------------------------------------------- evaluating
    def _rollouts(
        self, i_t: int, run_t: float, episodes: int, stream: Any, keep: int, backend: Any
    ) -> Evaluation:
        # Rollouts are drawn in blocks of EVALUATION_BLOCK, block 0 from the stream and
        # block b from its b-th spawned child, so the result is the same whether the
        # blocks run here or are shared out by a backend (and evaluations of up to one
        # block are unchanged from before blocks existed).
        n_blocks = -(-episodes // EVALUATION_BLOCK)
        streams = [stream, *stream.spawn(n_blocks - 1)]
        sizes = [min(EVALUATION_BLOCK, episodes - b * EVALUATION_BLOCK) for b in range(n_blocks)]
        keeps = [max(0, min(size, keep - b * EVALUATION_BLOCK)) for b, size in enumerate(sizes)]
        slim = self._for_rollouts(i_t)
        blocks = [
            (slim, size, block_stream, run_t, block_keep)
            for size, block_stream, block_keep in zip(sizes, streams, keeps, strict=True)
        ]
        # Block 0 runs here even with a backend: a forked pool then inherits the
        # compiled rollout kernel.
        parts = [_rollout_block(blocks[0])]
        if backend is None:
            parts.extend(_rollout_block(block) for block in blocks[1:])
        elif n_blocks > 1:
            for b, outcome in enumerate(backend.map(_rollout_block, blocks[1:]), start=1):
                if not outcome.ok:
                    raise RuntimeError(f"evaluation block {b} failed: {outcome.error}")
                parts.append(outcome.value)
        return Evaluation.concatenate(parts)

    def _for_rollouts(self, i_t: int) -> SDQL:
        # What a worker needs for greedy rollouts: the acting Q slice (the whole table
        # when candidates share their k-NN estimates), not the learning curves or the
        # recorded transitions.
        slim = copy.copy(self)
        if self.share == "knn" or self.hold_rule != FIXED:  # every slice may act
            slim._acting = i_t
        else:
            slim.q_table_ = self.q_table_[i_t : i_t + 1]
            slim._acting = 0
        slim.curves_ = {k: v[:0] for k, v in self.curves_.items()}
        slim.transitions_ = self.transitions_[:, :0]
        slim.dynamics_history_ = self.dynamics_history_[:0]
        return slim

    def _rollout_block(self, episodes: int, stream: Any, run_t: float, keep: int) -> Evaluation:
        # ``self`` is the slim copy of ``_for_rollouts``; candidate ``_acting`` acts.
        n_states = len(self.plant.state_names)
        cap = decisions_to_limit(self.task.max_time, run_t) + 1
        rollouts = Rollouts(
            np.zeros(episodes, dtype=np.int64),
            np.zeros(episodes, dtype=np.int64),
            np.zeros(episodes),
            np.zeros((keep, cap + 1, n_states)),
            np.zeros((keep, cap), dtype=np.int64),
            np.zeros(keep, dtype=np.int64),
            np.zeros(episodes, dtype=np.int64),
            np.zeros(len(self.sample_times), dtype=np.int64),
        )
        factor = shaping_factor(shaping_code(self.shaping), run_t)
        ep = greedy_episode(
            run_t, factor, form_code(self.shaping_form), self.hold_rule, self.offered_holds()
        )
        # Ray hands arrays over read-only (zero-copy from its object store), and the loop
        # is compiled for writable tables: a read-only slice acts from a private copy.
        q = self.q_table_ if self.q_table_.flags.writeable else self.q_table_.copy()
        self._loop()["greedy_rollouts"](
            self.problem(rounded_hold=False),
            self.lookup(),
            q,
            self._acting,
            ep,
            _rng.new_state(stream),
            rollouts,
            no_dynamics(),
        )
        outcomes = rollouts.outcomes
        successes = np.array([is_success(self.task, int(o)) for o in outcomes], dtype=bool)
        traj_len = rollouts.traj_len
        trajectories = [
            (
                rollouts.traj_states[i, : traj_len[i] + 1].copy(),
                rollouts.traj_actions[i, : traj_len[i]].copy(),
            )
            for i in range(keep)
        ]
        return Evaluation(
            run_t,
            outcomes,
            successes,
            rollouts.steps,
            rollouts.returns,
            trajectories,
            tuple(self.plant.state_names),
            primitive_steps=rollouts.primitive_steps,
            hold_counts=rollouts.hold_counts if self.hold_rule != FIXED else None,
            holds=self.holds_in_seconds(run_t),
        )

    # ---------------------------------------------------------- persistence
    @classmethod
    def from_params(cls, params: dict[str, Any]) -> SDQL:
        p = dict(params)
        dynamics = p.pop("dynamics", None)
        p["dynamics"] = None if dynamics is None else DynamicsLearning.from_config(dynamics)
        return cls(
            plant=checkpoint.dataclass_from_dict(p.pop("plant")),
            task=checkpoint.dataclass_from_dict(p.pop("task")),
            grid=cls._grid_from_params(p.pop("grid")),
            **p,
        )


def _rollout_block(block: tuple[SDQL, int, Any, float, int]) -> Evaluation:
    """One block of :meth:`SDQL.evaluate` (module level, so workers can run it)."""
    learner, episodes, stream, run_t, keep = block
    return learner._rollout_block(episodes, stream, run_t, keep)
