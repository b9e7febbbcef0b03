"""The workable search's state and moves: a climb over a ladder, or grow-and-bisect.

The state is a handful of integer arrays, saved in checkpoints, so a resumed search
continues exactly where it stopped. The search reaches the learner only through its
public interface: ``sample_times``, ``sample_time_visits_``, ``seed``,
``greedy_rollouts``, ``copy_policy`` and ``keep_policy``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from sdql.learn import streams
from sdql.learn.evaluation import wilson_interval
from sdql.learn.selection import confidence as conf
from sdql.learn.selection.settings import GROWTH, Workable

#: Status of a candidate.
UNTRIED, PROBING, WORKABLE, UNWORKABLE, STOPPED = 0, 1, 2, 3, 4
STATUS_NAMES = {
    UNTRIED: "untried",
    PROBING: "probing",
    WORKABLE: "workable",
    UNWORKABLE: "unworkable",
    STOPPED: "stopped by the search budget",
}

#: Why a search ended.
RUNNING, BRACKETED, TOP_WORKABLE, EXHAUSTED, BUDGET = 0, 1, 2, 3, 4
ENDED_NAMES = {
    RUNNING: "running",
    BRACKETED: "the last workable and the first unworkable T are adjacent candidates",
    TOP_WORKABLE: "the largest candidate is workable",
    EXHAUSTED: "every candidate above the last one tried was tried",
    BUDGET: "the search budget is spent",
}


class Search:
    """The workable search over ``n`` candidates (see :mod:`sdql.learn.selection`).

    Per candidate ``i``: ``status[i]`` (:data:`STATUS_NAMES`), ``checks[i]``,
    ``checked_at[i]`` (its training episodes at its last check, −1 for none),
    ``screen[i]`` and ``confirm[i]`` (successes and rollouts of its last screening and
    confirmation), ``confirmations[i]`` (confirmations drawn, for the error spending),
    ``tried[i]`` (its place in the order of trial, −1 untried) and ``allowed[i]`` (the
    training episodes it may use: ``probe_episodes``, less where the total budget
    ends first). Scalars: ``current`` (the candidate probed, −1 once ended),
    ``check_draws`` and ``check_rollouts`` (checks and rollouts so far) and ``ended``
    (:data:`ENDED_NAMES`).
    """

    ARRAYS: tuple[str, ...] = (
        "status",
        "checks",
        "checked_at",
        "screen",
        "confirm",
        "confirmations",
        "tried",
        "allowed",
    )
    SCALARS = ("current", "check_draws", "check_rollouts", "ended")

    def __init__(self, settings: Workable, sample_times: tuple[float, ...]):
        self.settings = settings
        self.times = np.asarray(sample_times, dtype=np.float64)
        n = len(sample_times)
        # The order of the climb: increasing T (a ladder may list them in any order).
        self.order = np.argsort(self.times, kind="stable")
        self.status = np.zeros(n, dtype=np.int64)
        self.checks = np.zeros(n, dtype=np.int64)
        self.checked_at = np.full(n, -1, dtype=np.int64)
        self.screen = np.zeros((n, 2), dtype=np.int64)
        self.confirm = np.zeros((n, 2), dtype=np.int64)
        self.confirmations = np.zeros(n, dtype=np.int64)
        self.tried = np.full(n, -1, dtype=np.int64)
        self.allowed = np.zeros(n, dtype=np.int64)
        self.check_draws = 0
        self.check_rollouts = 0
        self.ended = RUNNING
        self.current = -1
        self._start(int(self.order[0]), None, spent=0)

    # ---------------------------------------------------------------- state
    @property
    def finished(self) -> bool:
        return self.current < 0

    def arrays(self) -> dict[str, np.ndarray]:
        out = {f"search_{name}": getattr(self, name) for name in self.ARRAYS}
        out.update(
            {f"search_{name}": np.array([getattr(self, name)], np.int64) for name in self.SCALARS}
        )
        return out

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        if "search_status" not in arrays:
            raise ValueError("checkpoint holds no workable search, the config asks for one")
        if "search_current" not in arrays:
            raise ValueError(
                "checkpoint holds a workable search of an older sdql; start the run afresh"
            )
        for name in self.ARRAYS:
            saved = arrays[f"search_{name}"]
            if saved.shape != getattr(self, name).shape:
                raise ValueError(
                    f"checkpoint search_{name} has shape {saved.shape}, the config gives "
                    f"{getattr(self, name).shape}"
                )
            setattr(self, name, np.array(saved, dtype=np.int64))
        for name in self.SCALARS:
            setattr(self, name, int(arrays[f"search_{name}"][0]))

    # --------------------------------------------------------------- search
    def next_segment(self, learner: Any, first: int, stop: int, chunk: int) -> int:
        """Episodes to train the current candidate now: up to its next check, ``stop``
        or ``chunk``, whichever comes first."""
        i = self.current
        trained = int(learner.sample_time_visits_[i])
        every = self.settings.check_every
        next_check = min((trained // every + 1) * every, int(self.allowed[i]))
        return max(min(next_check - trained, stop - first, chunk), 0)

    def after_segment(self, learner: Any) -> None:
        """Check the current candidate if it stands at a check point, and move on."""
        i = self.current
        trained = int(learner.sample_time_visits_[i])
        at_check = trained % self.settings.check_every == 0 or trained >= self.allowed[i]
        if at_check and self.checked_at[i] != trained:
            self._check(learner)

    def _check(self, learner: Any) -> None:
        """Check the current candidate; while one is decided, start the next and check it
        at once (a warm start may already be workable, before any training)."""
        while not self.finished:
            i = self.current
            trained = int(learner.sample_time_visits_[i])
            self.checked_at[i] = trained
            self.checks[i] += 1
            if self._passes(learner, i):
                self.status[i] = WORKABLE
                learner.keep_policy(i)  # the policy confirmed is the one reported
            elif trained >= self.allowed[i]:
                full = self.allowed[i] >= self.settings.probe_episodes
                self.status[i] = UNWORKABLE if full else STOPPED
            else:
                return
            self._advance(learner, i)

    def _passes(self, learner: Any, i: int) -> bool:
        """A screening (point estimate >= target) and, if it passes, a confirmation (the
        one-sided bound at this confirmation's spent level >= target)."""
        s = self.settings
        successes = self._rollouts(learner, i, s.check_episodes, self.screen)
        if successes < math.ceil(s.target * s.check_episodes - 1e-9):
            return False
        if s.confirm_episodes == 0:
            return True
        self.confirmations[i] += 1
        successes = self._rollouts(learner, i, s.confirm_episodes, self.confirm)
        level = conf.spent_level(s.confidence, int(self.confirmations[i]))
        return conf.reaches(successes, s.confirm_episodes, s.target, level)

    def _rollouts(self, learner: Any, i: int, rollouts: int, record: np.ndarray) -> int:
        stream = np.random.SeedSequence(
            learner.seed, spawn_key=(streams.CHECKS.number, self.check_draws)
        )
        self.check_draws += 1
        self.check_rollouts += rollouts
        successes = int(learner.greedy_rollouts(i, rollouts, stream).successes.sum())
        record[i] = (successes, rollouts)
        return successes

    def _advance(self, learner: Any, decided: int) -> None:
        """Start the next candidate after ``decided``, or end the search."""
        nxt, reason = self._next(decided)
        spent = int(np.sum(learner.sample_time_visits_))
        stopped = self.status[decided] == STOPPED
        if stopped or (nxt is not None and spent >= self.settings.total_episodes):
            nxt, reason = None, BUDGET
        if nxt is None:
            self.current = -1
            self.ended = reason
            return
        self._start(nxt, learner, spent)

    def _start(self, i: int, learner: Any, spent: int) -> None:
        # A new T starts from the nearest workable policy below it; with none yet (a
        # slow start), from the largest T tried below it, which has learned something.
        below = [int(j) for j in self.order if self.times[j] < self.times[i]]
        workable = [j for j in below if self.status[j] == WORKABLE]
        tried = [j for j in below if self.tried[j] >= 0]
        source = workable[-1] if workable else (tried[-1] if tried else None)
        if learner is not None and source is not None:
            learner.copy_policy(source, i)
        self.status[i] = PROBING
        self.tried[i] = int(self.tried.max()) + 1
        left = self.settings.total_episodes - spent
        self.allowed[i] = min(self.settings.probe_episodes, left)
        self.current = i

    def _next(self, decided: int) -> tuple[int | None, int]:
        """The candidate to try after ``decided``, or None and why the search ends."""
        position = {int(j): p for p, j in enumerate(self.order)}
        ranked = [int(j) for j in self.order]
        top = max(position[j] for j in ranked if self.tried[j] >= 0)
        if not self.settings.auto:  # a ladder: the next larger candidate, pass or fail
            if position[decided] + 1 < len(ranked):
                return ranked[position[decided] + 1], RUNNING
            return None, TOP_WORKABLE if self.status[decided] == WORKABLE else EXHAUSTED
        workable = [position[j] for j in ranked if self.status[j] == WORKABLE]
        lo = max(workable) if workable else None
        failed = [
            position[j]
            for j in ranked
            if self.status[j] in (UNWORKABLE, STOPPED) and (lo is None or position[j] > lo)
        ]
        if lo is not None and failed:  # bisect between them, in log T
            hi = min(failed)
            if hi - lo <= 1:
                return None, BRACKETED
            middle = math.sqrt(self.times[ranked[lo]] * self.times[ranked[hi]])
            inside = range(lo + 1, hi)
            best = min(inside, key=lambda p: abs(math.log(self.times[ranked[p]] / middle)))
            return ranked[best], RUNNING
        # Grow from the largest T tried (workable, or failed on a slow start).
        if top + 1 >= len(ranked):
            return None, TOP_WORKABLE if self.status[ranked[top]] == WORKABLE else EXHAUSTED
        goal = GROWTH * self.times[ranked[top]] * (1 - 1e-9)
        above = [p for p in range(top + 1, len(ranked)) if self.times[ranked[p]] >= goal]
        return ranked[above[0] if above else len(ranked) - 1], RUNNING

    # ------------------------------------------------------------- results
    def best_index(self) -> int | None:
        """The largest workable candidate, or None while there is none."""
        workable = [int(i) for i in self.order if self.status[i] == WORKABLE]
        return workable[-1] if workable else None

    def first_unworkable_above(self) -> int | None:
        """The smallest T above the largest workable one that was not confirmed."""
        best = self.best_index()
        low = -math.inf if best is None else self.times[best]
        failed = [
            int(i)
            for i in self.order
            if self.status[i] in (UNWORKABLE, STOPPED) and self.times[i] > low
        ]
        return failed[0] if failed else None

    def _measured(self, i: int) -> np.ndarray:
        return self.confirm[i] if self.confirm[i, 1] > 0 else self.screen[i]

    def reported_index(self) -> int:
        """What the learner reports: the largest workable candidate; with none, the one
        measured best (the smaller T among ties), or the smallest T before any check."""
        best = self.best_index()
        if best is not None:
            return best
        rates = []
        for p, i in enumerate(self.order):
            measured = self._measured(int(i))
            if measured[1] > 0:
                rates.append((-measured[0] / measured[1], p))
        return int(self.order[min(rates)[1]]) if rates else int(self.order[0])

    def remaining_bound(self, learner: Any) -> int:
        """The most training episodes the search can still use (0 once it ended)."""
        if self.finished:
            return 0
        spent = int(np.sum(learner.sample_time_visits_))
        return max(self.settings.total_episodes - spent, 1)

    def candidate_record(self, learner: Any, i: int) -> dict[str, Any]:
        """One candidate's line of the summary."""
        measured = self._measured(i)
        successes, n = int(measured[0]), int(measured[1])
        low, high = wilson_interval(successes, n)
        confirmed = self.confirm[i, 1] > 0
        level = conf.spent_level(self.settings.confidence, max(int(self.confirmations[i]), 1))
        return {
            "status": STATUS_NAMES[int(self.status[i])],
            "tried": int(self.tried[i]) if self.tried[i] >= 0 else None,
            "episodes": int(learner.sample_time_visits_[i]),
            "checks": int(self.checks[i]),
            "confirmations": int(self.confirmations[i]),
            "success": successes / n if n else None,
            "success_ci95": [low, high] if n else None,
            "rollouts": n,
            "measured_by": "confirmation" if confirmed else "screening",
            # The bound the last confirmation was tested with (at its spent level).
            "lower_bound": conf.lower_bound(successes, n, level) if confirmed else None,
            "lower_bound_level": level if confirmed else None,
        }

    def summary(self, learner: Any) -> dict[str, Any]:
        """``summary.json["selection"]``: the rule, its outcome and each candidate's record
        (every candidate of a ladder; the candidates tried, for ``auto``)."""
        best, above = self.best_index(), self.first_unworkable_above()
        shown = [int(i) for i in self.order if not self.settings.auto or self.tried[i] >= 0]
        candidates = {f"{self.times[i]:g}": self.candidate_record(learner, i) for i in shown}
        tried = sorted((int(self.tried[i]), int(i)) for i in shown if self.tried[i] >= 0)
        return {
            "rule": "workable",
            **dataclasses.asdict(self.settings),
            "search": "auto" if self.settings.auto else "ladder",
            "budget_episodes": self.settings.total_episodes,
            "error_rate": 1.0 - self.settings.confidence,
            "finished": self.finished,
            "ended": None if self.finished is False else ENDED_NAMES[self.ended],
            "largest_workable": None if best is None else float(self.times[best]),
            "first_unworkable_above": None if above is None else float(self.times[above]),
            "largest_candidate": float(self.times[self.order[-1]]),
            "training_episodes": int(learner.episodes_),
            "check_rollouts": int(self.check_rollouts),
            "tried_in_order": [float(self.times[i]) for _, i in tried],
            "candidates": candidates,
        }
