"""Which candidate sample time a learner reports, and how it spends its episodes on them.

Two rules:

``value`` (Alg. 3.1, the default)
    Every episode picks T ε-greedily on V_T, and V_T(T) tracks f(T) times the average
    reward per decision (Eq. 3.1); the reported T is argmax V_T. That is what the
    dissertation optimises, and it is *not* "the largest T that still works": the
    average reward per decision falls with T on the pendulum even where balance holds
    (the rule undershoots), and it rises with T wherever fewer decisions per episode
    raise the average, as on the robot or any task paying a constant reward per step,
    and wherever multiplicative shaping scales negative rewards (it overshoots).

``workable``
    Finds, in one training run, the largest candidate whose greedy success reaches a
    target. Workability falls with T on the plants sdql knows (a longer hold only
    loses control authority), so the search climbs the candidates from the smallest:

    1. Train the current candidate alone, checking its greedy policy every
       ``check_every`` episodes: ``check_episodes`` rollouts, and if their success
       reaches the target, ``confirm_episodes`` fresh ones, which must reach it too.
       The confirmation keeps a lucky screening (the checks repeat) from accepting a
       candidate short of the target.
    2. A confirmed candidate is *workable*; the next larger one starts from a copy of
       its Q table (a policy for T is a good start for the next T) and is checked at
       once, before any training.
    3. A candidate that has trained ``probe_episodes`` without a confirmed check is
       *unworkable*, and the search ends: the answer is the largest workable one.

    Only the last candidate tried can fail, so the search costs one failed probe plus
    the (mostly short) climbs, instead of a full run per candidate as the range study
    (``sdql range``) does. Each check's rollouts come from their own seed stream (child
    3 of the root seed, then the check's number), apart from training.

The search state is a handful of integer arrays, saved in checkpoints, so a resumed
search continues exactly where it stopped.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sdql import _validate
from sdql.learn.evaluation import wilson_interval

#: Rule names, for configs and messages.
SELECTIONS = ("value", "workable")

#: Status of a candidate under the workable search.
UNTRIED, PROBING, WORKABLE, UNWORKABLE = 0, 1, 2, 3
STATUS_NAMES = {
    UNTRIED: "untried",
    PROBING: "probing",
    WORKABLE: "workable",
    UNWORKABLE: "unworkable",
}

# Child 3 of SeedSequence(seed) seeds the checks (0, 1, 2: training, evaluation,
# dynamics or the environment's first reset).
_CHECK_STREAM = 3


@dataclass(frozen=True)
class Workable:
    """Settings of the workable-T search (see the module docstring).

    Parameters
    ----------
    target : float
        Greedy success a candidate must reach, in (0, 1].
    probe_episodes : int
        Training episodes a candidate gets to reach it before it is declared
        unworkable (the episodes of one fixed-T run).
    check_every : int
        Training episodes between two checks of the candidate's greedy policy.
    check_episodes : int
        Rollouts of a screening check.
    confirm_episodes : int
        Fresh rollouts that confirm a passed screening (0: accept on the screening).
    """

    target: float = 0.95
    probe_episodes: int = 10_000
    check_every: int = 250
    check_episodes: int = 100
    confirm_episodes: int = 500

    @_validate.argument_names(
        {
            "sdql.success_target": "target",
            "sdql.probe_episodes": "probe_episodes",
            "sdql.check_every": "check_every",
            "sdql.check_episodes": "check_episodes",
            "sdql.confirm_episodes": "confirm_episodes",
        }
    )
    def __post_init__(self) -> None:
        _validate.in_range("sdql.success_target", self.target, 0.0, 1.0, low_open=True)
        _validate.positive_int("sdql.probe_episodes", self.probe_episodes)
        _validate.positive_int("sdql.check_every", self.check_every)
        _validate.positive_int("sdql.check_episodes", self.check_episodes)
        _validate.positive_int("sdql.confirm_episodes", self.confirm_episodes, minimum=0)

    def to_config(self) -> dict[str, Any]:
        return {"rule": "workable", **dataclasses.asdict(self)}


def parse(selection: Any) -> Workable | None:
    """``None`` for the value rule, else the workable search's settings.

    Accepts ``"value"``, ``"workable"`` (default settings), a :class:`Workable`, or what
    :meth:`Workable.to_config` wrote.
    """
    if isinstance(selection, Workable):
        return selection
    if isinstance(selection, dict):
        fields = {k: v for k, v in selection.items() if k != "rule"}
        if selection.get("rule", "workable") != "workable":
            raise ValueError(
                f"sdql.selection must be one of {', '.join(SELECTIONS)}, got {selection!r}"
            )
        return Workable(**fields)
    _validate.one_of("sdql.selection", selection, SELECTIONS)
    return None if selection == "value" else Workable()


class Search:
    """The workable search's state over ``n`` candidates, as arrays.

    ``status[i]`` (:data:`STATUS_NAMES`), ``checks[i]`` (checks run),
    ``checked_at[i]`` (the candidate's training episodes at its last check, −1 for
    none), ``screen[i]`` and ``confirm[i]`` (successes and rollouts of its last
    screening and confirmation) and ``meta`` = (the candidate being probed, −1 once
    the search ended; checks drawn so far; rollouts so far).
    """

    ARRAYS = ("status", "checks", "checked_at", "screen", "confirm", "meta")

    def __init__(self, settings: Workable, sample_times: tuple[float, ...]):
        self.settings = settings
        n = len(sample_times)
        # The climb order: increasing T (the candidates may be listed in any order).
        self.order = np.argsort(np.asarray(sample_times), kind="stable")
        self.status = np.zeros(n, dtype=np.int64)
        self.checks = np.zeros(n, dtype=np.int64)
        self.checked_at = np.full(n, -1, dtype=np.int64)
        self.screen = np.zeros((n, 2), dtype=np.int64)
        self.confirm = np.zeros((n, 2), dtype=np.int64)
        first = int(self.order[0])
        self.status[first] = PROBING
        self.meta = np.array([first, 0, 0], dtype=np.int64)

    # ---------------------------------------------------------------- state
    @property
    def current(self) -> int:
        return int(self.meta[0])

    @property
    def finished(self) -> bool:
        return self.current < 0

    def arrays(self) -> dict[str, np.ndarray]:
        return {f"search_{name}": getattr(self, name) for name in self.ARRAYS}

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        for name in self.ARRAYS:
            saved = arrays[f"search_{name}"]
            if saved.shape != getattr(self, name).shape:
                raise ValueError(
                    f"checkpoint search_{name} has shape {saved.shape}, the config gives "
                    f"{getattr(self, name).shape}"
                )
            setattr(self, name, np.array(saved, dtype=np.int64))

    # --------------------------------------------------------------- search
    def next_segment(self, learner: Any, first: int, stop: int, chunk: int) -> int:
        """Episodes to train the current candidate now: up to its next check, ``stop``
        or ``chunk``, whichever comes first."""
        trained = int(learner.sample_time_visits_[self.current])
        every = self.settings.check_every
        next_check = min((trained // every + 1) * every, self.settings.probe_episodes)
        return min(next_check - trained, stop - first, chunk)

    def after_segment(self, learner: Any) -> None:
        """Check the current candidate if it stands at a check point, and climb on."""
        i = self.current
        trained = int(learner.sample_time_visits_[i])
        at_check = trained % self.settings.check_every == 0
        if (at_check or trained >= self.settings.probe_episodes) and self.checked_at[i] != trained:
            self._check(learner, i)

    def _check(self, learner: Any, i: int) -> None:
        while True:
            trained = int(learner.sample_time_visits_[i])
            self.checked_at[i] = trained
            self.checks[i] += 1
            passed = self._passes(learner, i, self.settings.check_episodes, self.screen)
            if passed and self.settings.confirm_episodes > 0:
                passed = self._passes(learner, i, self.settings.confirm_episodes, self.confirm)
            if not passed:
                if trained >= self.settings.probe_episodes:
                    self.status[i] = UNWORKABLE
                    self.meta[0] = -1
                return
            self.status[i] = WORKABLE
            position = int(np.flatnonzero(self.order == i)[0]) + 1
            if position == len(self.order):
                self.meta[0] = -1
                return
            # The next larger T starts from this policy, checked before any training.
            nxt = int(self.order[position])
            learner.q_table_[nxt] = learner.q_table_[i]
            self.status[nxt] = PROBING
            self.meta[0] = nxt
            i = nxt

    def _passes(self, learner: Any, i: int, rollouts: int, record: np.ndarray) -> bool:
        stream = np.random.SeedSequence(learner.seed, spawn_key=(_CHECK_STREAM, int(self.meta[1])))
        self.meta[1] += 1
        self.meta[2] += rollouts
        t = learner.sample_times[i]
        evaluation = learner._rollouts(i, t, rollouts, stream, 0, None)
        successes = int(evaluation.successes.sum())
        record[i] = (successes, rollouts)
        # success / rollouts >= target, without float noise in target * rollouts
        return successes >= math.ceil(self.settings.target * rollouts - 1e-9)

    # ------------------------------------------------------------- results
    def best_index(self) -> int | None:
        """The largest workable candidate, or None while there is none."""
        workable = [int(i) for i in self.order if self.status[i] == WORKABLE]
        return workable[-1] if workable else None

    def reported_index(self) -> int:
        """What the learner reports: the largest workable candidate; with none, the one
        measured best (the smaller T among ties), or the smallest T before any check."""
        best = self.best_index()
        if best is not None:
            return best
        rates = []
        for i in self.order:
            measured = self.confirm[i] if self.confirm[i, 1] > 0 else self.screen[i]
            if measured[1] > 0:
                rates.append((-measured[0] / measured[1], int(np.flatnonzero(self.order == i)[0])))
        return int(self.order[min(rates)[1]]) if rates else int(self.order[0])

    def remaining_bound(self, learner: Any) -> int:
        """The most training episodes the search can still use (0 once it ended)."""
        if self.finished:
            return 0
        left = 0
        for i in self.order:
            if self.status[i] in (UNTRIED, PROBING):
                left += self.settings.probe_episodes - int(learner.sample_time_visits_[i])
        return max(left, 1)

    def summary(self, learner: Any) -> dict[str, Any]:
        """``summary.json["selection"]``: the rule, its outcome and every candidate's record."""
        best = self.best_index()
        candidates: dict[str, Any] = {}
        for i in self.order:
            i = int(i)
            measured = self.confirm[i] if self.confirm[i, 1] > 0 else self.screen[i]
            successes, n = int(measured[0]), int(measured[1])
            low, high = wilson_interval(successes, n)
            candidates[f"{learner.sample_times[i]:g}"] = {
                "status": STATUS_NAMES[int(self.status[i])],
                "episodes": int(learner.sample_time_visits_[i]),
                "checks": int(self.checks[i]),
                "success": successes / n if n else None,
                "success_ci95": [low, high] if n else None,
                "rollouts": n,
                "measured_by": "confirmation" if self.confirm[i, 1] > 0 else "screening",
            }
        return {
            "rule": "workable",
            **dataclasses.asdict(self.settings),
            "finished": self.finished,
            "largest_workable": None if best is None else learner.sample_times[best],
            "training_episodes": int(learner.episodes_),
            "check_rollouts": int(self.meta[2]),
            "candidates": candidates,
        }
