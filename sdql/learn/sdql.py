"""Sampled-Data Q-learning (Alg. 3.1) as an estimator; Q-learning is its one-T case.

State layout: T is appended to the RL state (Eq. 3.3) as a separate Q slice per
candidate sample time, ``q_table_[i_T, grid point, action]``. T never changes within
an episode, so a slice per T is exactly a state dimension that no action can move,
and it keeps the k-NN search from mixing policies of different sample times.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sdql import _io, _validate
from sdql.integrate import DEFAULT_STEP, check_step
from sdql.learn import kernels
from sdql.learn import rng as _rng
from sdql.learn.dynamics import DynamicsLearning, empty_dyn
from sdql.learn.dynamics_kernels import TRANSITION_COLUMNS
from sdql.learn.evaluation import Evaluation
from sdql.learn.qtable import DEFAULT_MEMORY_BUDGET, QGrid
from sdql.learn.schedules import EpsilonSchedule
from sdql.systems import (
    CartPoleParams,
    HeadingRobotParams,
    PlanarRobotParams,
    SpeedHeadingRobotParams,
)
from sdql.tasks import BalanceTask, HeadingGoalTask, PlanarGoalTask, is_success
from sdql.tasks.shaping import check_sample_times, form_code, shaping_code, shaping_factor

#: How the plant is held over a sample time during training (see ``SDQL(hold=...)``).
HOLDS = ("exact", "rounded")

#: Version of the checkpoint layout; a different one is refused on load.
FORMAT_VERSION = 2

#: Rollouts per block of a Monte Carlo evaluation (each block has its own seed stream).
EVALUATION_BLOCK = 1000

_DATACLASSES: dict[str, Any] = {
    cls.__name__: cls
    for cls in (
        CartPoleParams,
        PlanarRobotParams,
        HeadingRobotParams,
        SpeedHeadingRobotParams,
        BalanceTask,
        PlanarGoalTask,
        HeadingGoalTask,
    )
}

#: Called after each chunk of episodes; returning False stops :meth:`SDQL.learn`.
Callback = Callable[["SDQL"], bool | None]


def _dataclass_to_dict(obj: Any) -> dict[str, Any]:
    fields = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}
    return {
        "type": type(obj).__name__,
        "fields": {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()},
    }


def _dataclass_from_dict(data: dict[str, Any]) -> Any:
    cls = _DATACLASSES[data["type"]]
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in data["fields"].items()}
    return cls(**fields)


def validate_learning(
    sample_times: Sequence[float],
    shaping: str,
    shaping_form: str,
    alpha: float,
    gamma: float,
    alpha_sample_time: float | None,
    grid: QGrid,
    obs_names: Sequence[str],
    n_actions: int,
    memory_budget: int,
) -> None:
    """The checks every SDQL learner applies, compiled loop or Gymnasium loop alike."""
    if not sample_times:
        raise ValueError("sdql.sample_times must list at least one sample time, got []")
    for i, t in enumerate(sample_times):
        _validate.positive(f"sdql.sample_times[{i}]", t)
    check_sample_times(shaping, sample_times)  # f(T) must not overflow into NaN rewards
    form_code(shaping_form)
    _validate.in_range("learning.alpha", alpha, 0.0, 1.0, low_open=True)
    _validate.in_range("learning.gamma", gamma, 0.0, 1.0, high_open=True)
    if alpha_sample_time is not None:
        _validate.in_range("sdql.alpha", alpha_sample_time, 0.0, 1.0, low_open=True)
    if grid.ndim != len(obs_names):
        raise ValueError(
            f"learning.grid must have {len(obs_names)} dimensions "
            f"({', '.join(obs_names)}), got {grid.ndim}"
        )
    grid.check_budget(len(sample_times), n_actions, memory_budget)


class SDQL:
    """Learn a sample time and a policy together (Alg. 3.1).

    Parameters
    ----------
    plant, task
        A plant dataclass of :mod:`sdql.systems` and a task of :mod:`sdql.tasks`.
    grid : QGrid
        Discretization of the task's observation and the k of the k-NN lookup.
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
    h : float
        Largest RK4 step in s.
    seed : int
        Root seed; training and evaluation draw from independent child streams.
    memory_budget : int
        Largest Q table allowed, in bytes.
    dynamics : DynamicsLearning or None
        States whose dynamics FODL/SODL learn in the same episodes (Alg. 4.2, 4.4).
    learn_policy : bool
        ``False`` freezes Q and V_T, so only the dynamics learn: FODL/SODL after SDQL
        (Alg. 4.1, 4.3), with ε for actions usually 0 (the greedy policy).
    hold : str
        ``exact`` (sdql's integrator: steps of at most h summing to T) or ``rounded``
        (round(T/h) whole steps of h, a fixed-step simulator's hold, for the §4.4 study);
        training only, evaluation always holds exactly.
    record_curves : bool
        Keep one row of learning curves per episode (``curves_``, 32 bytes an episode)
        and, with dynamics, V^π after every episode (``dynamics_history_``). ``False``
        keeps memory flat over runs of millions of episodes; everything learned, and
        the run's result, is the same either way.
    """

    def __init__(
        self,
        plant: Any,
        task: Any,
        grid: QGrid,
        sample_times: Sequence[float] = (0.01,),
        shaping: str = "none",
        shaping_form: str = "multiplicative",
        alpha: float = 0.1,
        gamma: float = 0.9,
        alpha_sample_time: float | None = None,
        epsilon: EpsilonSchedule | float = 0.1,
        epsilon_sample_time: EpsilonSchedule | float = 0.7,
        h: float = DEFAULT_STEP,
        seed: int = 0,
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
        dynamics: DynamicsLearning | None = None,
        learn_policy: bool = True,
        hold: str = "exact",
        record_curves: bool = True,
    ):
        self.plant = plant
        self.task = task
        self.grid = grid
        self.sample_times = tuple(float(t) for t in sample_times)
        self.shaping = shaping
        self.shaping_form = shaping_form
        self.alpha = alpha
        self.gamma = gamma
        self.alpha_sample_time = alpha_sample_time
        self.epsilon = EpsilonSchedule.parse(epsilon, "learning.epsilon")
        self.epsilon_sample_time = EpsilonSchedule.parse(epsilon_sample_time, "sdql.epsilon")
        self.h = h
        self.seed = seed
        self.memory_budget = memory_budget
        self.dynamics = dynamics
        self.learn_policy = learn_policy
        self.hold = hold
        self.record_curves = record_curves
        self._validate()
        self.reset_learning()

    # ------------------------------------------------------------------ setup
    def _validate(self) -> None:
        validate_learning(
            self.sample_times,
            self.shaping,
            self.shaping_form,
            self.alpha,
            self.gamma,
            self.alpha_sample_time,
            self.grid,
            self.task.obs_names,
            self.task.n_actions,
            self.memory_budget,
        )
        _validate.positive("learning.h", self.h)
        _validate.one_of("learning.hold", self.hold, HOLDS)
        check_step(self.plant, self.sample_times, self.h, self.hold)
        if not isinstance(self.record_curves, bool):
            raise ValueError(
                f"learning.record_curves must be true or false, got {self.record_curves!r}"
            )

    def reset_learning(self) -> None:
        """Forget everything learned: Q = 0, V_T = 0, fresh generator, no episodes."""
        n_t = len(self.sample_times)
        self.q_table_ = np.zeros((n_t, self.grid.n_cells, self.task.n_actions))
        self.v_sample_time_ = np.zeros(n_t)
        self.sample_time_visits_ = np.zeros(n_t, dtype=np.int64)
        train_seed, _ = np.random.SeedSequence(self.seed).spawn(2)
        self.rng_state_ = _rng.new_state(train_seed)
        self.counters_ = np.zeros(2, dtype=np.int64)  # decisions, RK4 steps
        self.curves_ = {
            "sample_time_index": np.zeros(0, dtype=np.int64),
            "average_reward": np.zeros(0),
            "steps": np.zeros(0, dtype=np.int64),
            "outcome": np.zeros(0, dtype=np.int64),
        }
        self.wall_time_s_ = 0.0
        self.compile_time_s_ = 0.0
        self._episodes_done = 0
        n_ch = 0 if self.dynamics is None else len(self.dynamics.states)
        if self.dynamics is None:
            self._dyn_spec, self._dyn_cand, self._dyn_count = empty_dyn()[:3]
            record = 0
        else:
            self._dyn_spec = self.dynamics.spec(self.plant)
            self._dyn_cand, self._dyn_count = self.dynamics.candidate_arrays()
            record = self.dynamics.record
        max_c = self._dyn_cand.shape[1]
        self.dynamics_values_ = np.zeros((n_ch, max_c))
        self.dynamics_history_ = np.zeros((0, n_ch, max_c))
        self.transitions_ = np.zeros((n_ch, record, TRANSITION_COLUMNS))
        self.n_transitions_ = np.zeros(n_ch, dtype=np.int64)
        # Child 2 of the root seed: the dynamics draw apart from the policy (children 0, 1).
        self.dynamics_rng_state_ = _rng.new_state(np.random.SeedSequence(self.seed).spawn(3)[2])

    def hyper_array(self) -> np.ndarray:
        hp = np.zeros(kernels.HP_SIZE)
        hp[kernels.HP_ALPHA] = self.alpha
        hp[kernels.HP_GAMMA] = self.gamma
        hp[kernels.HP_ALPHA_T] = (
            self.alpha if self.alpha_sample_time is None else self.alpha_sample_time
        )
        hp[kernels.HP_EPS : kernels.HP_EPS + 4] = self.epsilon.as_array()
        hp[kernels.HP_EPS_T : kernels.HP_EPS_T + 4] = self.epsilon_sample_time.as_array()
        hp[kernels.HP_H] = self.h
        hp[kernels.HP_MAX_TIME] = self.task.max_time
        hp[kernels.HP_SHAPING] = shaping_code(self.shaping)
        hp[kernels.HP_FORM] = form_code(self.shaping_form)
        if self.dynamics is not None:
            hp[kernels.HP_DYN_EPS : kernels.HP_DYN_EPS + 4] = self.dynamics.epsilon.as_array()
            hp[kernels.HP_DYN_ALPHA] = self.dynamics.alpha
            hp[kernels.HP_NOISE] = self.dynamics.noise
        hp[kernels.HP_LEARN_Q] = 1.0 if self.learn_policy else 0.0
        hp[kernels.HP_ROUNDED_HOLD] = 1.0 if self.hold == "rounded" else 0.0
        return hp

    def _dyn(self) -> tuple[np.ndarray, ...]:
        n_ch, max_c = self.dynamics_values_.shape
        return (
            self._dyn_spec,
            self._dyn_cand,
            self._dyn_count,
            self.dynamics_values_,
            np.zeros((n_ch, max_c)),
            np.zeros((n_ch, max_c), dtype=np.int64),
            self.transitions_,
            self.n_transitions_,
            self.dynamics_rng_state_,
        )

    def _problem_args(self) -> tuple[Any, ...]:
        reset, observe, command, evaluate = self.task.kernels
        low, spacing, sigma, bins, strides = self.grid.arrays()
        return (
            self.plant.derivative,
            self.plant.as_array(),
            reset,
            observe,
            command,
            evaluate,
            self.task.as_array(),
            low,
            spacing,
            sigma,
            bins,
            strides,
            self.grid.k,
        )

    def _sizes(self) -> tuple[int, int, int, int, int]:
        return (
            len(self.plant.state_names),
            len(self.plant.input_names),
            self.task.n_ctrl,
            self.task.n_obs,
            self.task.n_uniforms,
        )

    # --------------------------------------------------------------- learning
    @property
    def episodes_(self) -> int:
        """Episodes learned so far (also inside a :meth:`learn` callback)."""
        return self._episodes_done

    def learn(self, episodes: int, callback: Callback | None = None, chunk: int = 250) -> SDQL:
        """Run ``episodes`` more episodes, calling ``callback(self)`` after every ``chunk``.

        The result does not depend on ``chunk``: the loop keeps all its state in arrays.
        """
        _validate.positive_int("learning.episodes", episodes, minimum=0)
        _validate.positive_int("chunk", chunk)
        start = self.episodes_
        stop = start + episodes
        if self.record_curves:
            for name, arr in self.curves_.items():
                self.curves_[name] = _with_room(arr, stop)
            self.dynamics_history_ = _with_room(self.dynamics_history_[:start], stop)
            curves = self.curves_
        else:
            # The loop writes episode e's row at e mod the length: a chunk-sized ring
            # that is thrown away (the history has no room, so it is not written).
            ring = max(1, min(chunk, episodes))
            curves = {name: np.zeros(ring, dtype=arr.dtype) for name, arr in self.curves_.items()}
        dyn = self._dyn()
        args = self._problem_args()
        hp = self.hyper_array()
        sample_times = np.asarray(self.sample_times)

        def run(first: int, last: int) -> None:
            kernels.train_episodes(
                *args,
                self.q_table_,
                self.v_sample_time_,
                self.sample_time_visits_,
                sample_times,
                hp,
                self.rng_state_,
                self.counters_,
                curves["sample_time_index"],
                curves["average_reward"],
                curves["steps"],
                curves["outcome"],
                *self._sizes(),
                first,
                last,
                dyn,
                self.dynamics_history_,
            )

        # An empty range compiles the loop (on a process's first call) and changes
        # nothing, so wall_time_s_ measures learning and compile_time_s_ the compiler.
        began = time.perf_counter()
        run(start, start)
        self.compile_time_s_ += time.perf_counter() - began
        done = start
        while done < stop:
            upto = min(done + chunk, stop)
            began = time.perf_counter()
            run(done, upto)
            self.wall_time_s_ += time.perf_counter() - began
            done = upto
            self._episodes_done = done
            if callback is not None and callback(self) is False:
                break
        if self.record_curves:
            # The curves were grown to the requested length; keep the episodes actually run.
            for name in curves:
                curves[name] = curves[name][:done]
            self.dynamics_history_ = self.dynamics_history_[:done]
        return self

    def dynamics_results(self) -> dict[str, Any]:
        """Per learned state: grid argmax, refined estimate, V table, least-squares fit."""
        from sdql.learn.dynamics import results

        if self.dynamics is None:
            return {}
        return results(self.dynamics, self.dynamics_values_, self.transitions_, self.n_transitions_)

    @property
    def best_sample_time_(self) -> float:
        """argmax V_T (the lowest T among equal values)."""
        return self.sample_times[int(np.argmax(self.v_sample_time_))]

    @property
    def decisions_(self) -> int:
        return int(self.counters_[0])

    @property
    def rk4_steps_(self) -> int:
        return int(self.counters_[1])

    def sample_time_index(self, sample_time: float | None) -> int:
        """Index of a candidate T (the best one when ``None``)."""
        if sample_time is None:
            return int(np.argmax(self.v_sample_time_))
        matches = np.flatnonzero(np.isclose(self.sample_times, sample_time, rtol=0, atol=1e-12))
        if matches.size == 0:
            listed = ", ".join(f"{t:g}" for t in self.sample_times)
            raise ValueError(
                f"sample_time must be one of the candidates {listed}, got {sample_time!r}"
            )
        return int(matches[0])

    # ------------------------------------------------------------- evaluating
    def evaluate(
        self,
        episodes: int = 100,
        sample_time: float | None = None,
        policy_sample_time: float | None = None,
        seed: int | None = None,
        keep: int = 10,
        backend: Any = None,
    ) -> Evaluation:
        """Monte Carlo greedy rollouts from ``episodes`` sampled initial states.

        Rollouts are drawn in blocks of :data:`EVALUATION_BLOCK`, block 0 from the
        evaluation stream and block ``b`` from its ``b``-th spawned child, so the result
        is the same whether the blocks run here or are shared out by a backend.

        Parameters
        ----------
        sample_time : float or None
            T at which the plant is sampled; the learned best T by default. Any T > 0
            works, e.g. to run a policy learned at 0.05 s at 0.08 s (§3.4.2).
        policy_sample_time : float or None
            Which learned Q slice acts; by default the one of ``sample_time`` if it is a
            candidate, else the best T's.
        seed : int or None
            Seed of the initial states; by default a stream independent of training.
        keep : int
            Number of rollouts whose trajectories are kept.
        backend : sdql.distribute.Backend or None
            Runs the blocks in parallel, e.g. ``sdql.distribute.PoolBackend()``.
        """
        _validate.positive_int("episodes", episodes)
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
        stream = (
            np.random.SeedSequence(self.seed).spawn(2)[1]
            if seed is None
            else np.random.SeedSequence(seed)
        )
        n_blocks = -(-episodes // EVALUATION_BLOCK)
        # Block 0 is the stream itself, so evaluations of up to one block are unchanged
        # from before blocks existed.
        streams = [stream, *stream.spawn(n_blocks - 1)]
        sizes = [min(EVALUATION_BLOCK, episodes - b * EVALUATION_BLOCK) for b in range(n_blocks)]
        keeps = [max(0, min(size, keep - b * EVALUATION_BLOCK)) for b, size in enumerate(sizes)]
        slim = self._for_rollouts(i_t)
        blocks = [
            (slim, size, block_stream, run_t, block_keep)
            for size, block_stream, block_keep in zip(sizes, streams, keeps, strict=True)
        ]
        # Block 0 runs here even with a backend: it compiles the rollout kernel in this
        # process, which a forked pool then inherits.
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
        # What a worker needs for greedy rollouts: the acting Q slice, not the rest of
        # the table, the learning curves or the recorded transitions.
        slim = copy.copy(self)
        slim.q_table_ = self.q_table_[i_t : i_t + 1]
        slim.curves_ = {k: v[:0] for k, v in self.curves_.items()}
        slim.transitions_ = self.transitions_[:, :0]
        slim.dynamics_history_ = self.dynamics_history_[:0]
        return slim

    def _rollouts(self, episodes: int, stream: Any, run_t: float, keep: int) -> Evaluation:
        # ``self`` holds the acting slice only (see ``_for_rollouts``).
        rng = _rng.new_state(stream)
        n_states = len(self.plant.state_names)
        cap = int(np.ceil(self.task.max_time / run_t - 1e-9)) + 1
        traj_states = np.zeros((keep, cap + 1, n_states))
        traj_actions = np.zeros((keep, cap), dtype=np.int64)
        traj_len = np.zeros(keep, dtype=np.int64)
        outcomes = np.zeros(episodes, dtype=np.int64)
        steps = np.zeros(episodes, dtype=np.int64)
        returns = np.zeros(episodes)
        args = self._problem_args()
        factor = shaping_factor(shaping_code(self.shaping), run_t)
        kernels.greedy_rollouts(
            *args,
            self.q_table_[0],
            run_t,
            factor,
            form_code(self.shaping_form),
            self.h,
            self.task.max_time,
            rng,
            *self._sizes(),
            outcomes,
            steps,
            returns,
            traj_states,
            traj_actions,
            traj_len,
            empty_dyn(),
        )
        successes = np.array([is_success(self.task, int(o)) for o in outcomes], dtype=bool)
        trajectories = [
            (traj_states[i, : traj_len[i] + 1].copy(), traj_actions[i, : traj_len[i]].copy())
            for i in range(keep)
        ]
        return Evaluation(
            run_t, outcomes, successes, steps, returns, trajectories, tuple(self.plant.state_names)
        )

    def predict(self, observation: np.ndarray, sample_time: float | None = None) -> int:
        """Greedy action for one observation under the Q slice of ``sample_time``."""
        q_slice = self.q_table_[self.sample_time_index(sample_time)]
        idx = self.grid.lookup(observation)
        return int(np.argmax(q_slice[idx].mean(axis=0)))

    # ---------------------------------------------------------- persistence
    def get_params(self) -> dict[str, Any]:
        """Hyper-parameters, JSON-ready, enough to rebuild an identical learner."""
        return {
            "plant": _dataclass_to_dict(self.plant),
            "task": _dataclass_to_dict(self.task),
            "grid": {
                "low": list(self.grid.low),
                "high": list(self.grid.high),
                "bins": list(self.grid.bins),
                "k": self.grid.k,
                "widths": None if self.grid.widths is None else list(self.grid.widths),
            },
            "sample_times": list(self.sample_times),
            "shaping": self.shaping,
            "shaping_form": self.shaping_form,
            "alpha": self.alpha,
            "gamma": self.gamma,
            "alpha_sample_time": self.alpha_sample_time,
            "epsilon": self.epsilon.to_config(),
            "epsilon_sample_time": self.epsilon_sample_time.to_config(),
            "h": self.h,
            "seed": self.seed,
            "memory_budget": self.memory_budget,
            "dynamics": None if self.dynamics is None else self.dynamics.to_config(),
            "learn_policy": self.learn_policy,
            "hold": self.hold,
            "record_curves": self.record_curves,
        }

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> SDQL:
        p = dict(params)
        grid = p.pop("grid")
        dynamics = p.pop("dynamics", None)
        p["dynamics"] = None if dynamics is None else DynamicsLearning.from_config(dynamics)
        return cls(
            plant=_dataclass_from_dict(p.pop("plant")),
            task=_dataclass_from_dict(p.pop("task")),
            grid=QGrid(
                tuple(grid["low"]),
                tuple(grid["high"]),
                tuple(grid["bins"]),
                grid["k"],
                None if grid["widths"] is None else tuple(grid["widths"]),
            ),
            **p,
        )

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Everything learned, as arrays (what a checkpoint holds)."""
        arrays = {
            "q_table": self.q_table_,
            "v_sample_time": self.v_sample_time_,
            "sample_time_visits": self.sample_time_visits_,
            "rng_state": self.rng_state_,
            "counters": self.counters_,
            "wall_time_s": np.array(self.wall_time_s_),
            "episodes": np.array(self._episodes_done),
        }
        arrays.update({f"curve_{name}": arr for name, arr in self.curves_.items()})
        arrays.update(
            dynamics_values=self.dynamics_values_,
            dynamics_history=self.dynamics_history_,
            transitions=self.transitions_,
            n_transitions=self.n_transitions_,
            dynamics_rng_state=self.dynamics_rng_state_,
        )
        return arrays

    def set_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`state_arrays` returned; shapes must match."""
        expected = self.q_table_.shape
        if arrays["q_table"].shape != expected:
            raise ValueError(
                f"checkpoint Q table has shape {arrays['q_table'].shape}, the config gives {expected}"
            )
        self.q_table_ = np.array(arrays["q_table"], dtype=np.float64)
        self.v_sample_time_ = np.array(arrays["v_sample_time"], dtype=np.float64)
        self.sample_time_visits_ = np.array(arrays["sample_time_visits"], dtype=np.int64)
        self.rng_state_ = np.array(arrays["rng_state"], dtype=np.uint64)
        self.counters_ = np.array(arrays["counters"], dtype=np.int64)
        self.wall_time_s_ = float(arrays["wall_time_s"])
        self.curves_ = {name: np.array(arrays[f"curve_{name}"]) for name in self.curves_}
        # Checkpoints before record_curves counted episodes by their curves.
        self._episodes_done = int(arrays.get("episodes", self.curves_["steps"].shape[0]))
        for name in ("dynamics_values", "transitions"):
            if arrays[name].shape != getattr(self, f"{name}_").shape:
                raise ValueError(
                    f"checkpoint {name} has shape {arrays[name].shape}, the config gives "
                    f"{getattr(self, f'{name}_').shape}"
                )
        self.dynamics_values_ = np.array(arrays["dynamics_values"], dtype=np.float64)
        self.dynamics_history_ = np.array(arrays["dynamics_history"], dtype=np.float64)
        self.transitions_ = np.array(arrays["transitions"], dtype=np.float64)
        self.n_transitions_ = np.array(arrays["n_transitions"], dtype=np.int64)
        self.dynamics_rng_state_ = np.array(arrays["dynamics_rng_state"], dtype=np.uint64)

    def save(self, path: str | Path) -> None:
        """Save hyper-parameters and learned state to one ``.npz`` file, atomically."""
        meta = {"format_version": FORMAT_VERSION, "params": self.get_params()}
        _io.atomic_savez(path, meta=np.array(json.dumps(meta)), **self.state_arrays())

    @classmethod
    def load(cls, path: str | Path) -> SDQL:
        """Rebuild a learner saved by :meth:`save`."""
        arrays, meta = read_checkpoint(path)
        learner = cls.from_params(meta["params"])
        learner.set_state_arrays(arrays)
        return learner


def _with_room(rows: np.ndarray, stop: int) -> np.ndarray:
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


def _rollout_block(block: tuple[SDQL, int, Any, float, int]) -> Evaluation:
    """One block of :meth:`SDQL.evaluate` (module level, so workers can run it)."""
    learner, episodes, stream, run_t, keep = block
    return learner._rollouts(episodes, stream, run_t, keep)


def read_checkpoint(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Arrays and metadata of a saved learner; ``ValueError`` if unreadable or incompatible.

    Every refusal is one line naming the file and what was expected: a readable ``.npz``
    with a JSON ``meta`` object, ``format_version`` equal to :data:`FORMAT_VERSION` and
    every array of that layout (a KeyError deep in a resume would name neither).
    """
    from sdql._version import __version__

    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception as error:  # OSError, ValueError, EOFError, zipfile.BadZipFile, ...
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ValueError(
            f"checkpoint {path} is unreadable or truncated ({reason}); "
            "expected an .npz written by sdql train"
        ) from None
    if "meta" not in arrays:
        raise ValueError(f"checkpoint {path} has no meta entry; it was not written by sdql")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except ValueError:
        meta = None
    if not isinstance(meta, dict):
        raise ValueError(f"checkpoint {path} has a corrupt meta entry; expected a JSON object")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        written = f" (written by sdql {meta['sdql_version']})" if "sdql_version" in meta else ""
        found = "no format version" if version is None else f"format version {version!r}"
        raise ValueError(
            f"checkpoint {path} has {found}{written}; sdql {__version__} "
            f"reads only format version {FORMAT_VERSION}: train the run again, or use the "
            "sdql that wrote it"
        )
    layout = (
        "q_table",
        "v_sample_time",
        "sample_time_visits",
        "rng_state",
        "counters",
        "wall_time_s",
        "curve_sample_time_index",
        "curve_average_reward",
        "curve_steps",
        "curve_outcome",
        "dynamics_values",
        "dynamics_history",
        "transitions",
        "n_transitions",
        "dynamics_rng_state",
    )
    missing = [name for name in layout if name not in arrays]
    if missing:
        raise ValueError(
            f"checkpoint {path} lacks {', '.join(missing)}; it is not a complete "
            f"format-{FORMAT_VERSION} sdql checkpoint"
        )
    return arrays, meta
