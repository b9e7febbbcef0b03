"""The search of ``sdql.decision_cost = "auto"``: the fewest decisions that still work.

Under ``sdql.selection = "adaptive"`` every decision pays a cost c (the target of a hold
is its discounted rewards − c + γ^n max Q), so a larger c makes fewer, longer holds,
until one too large breaks success. The c worth paying depends on the reward's scale,
which a user cannot guess, so it is searched for: the cost whose greedy policy makes the
fewest decisions per episode while its success is confirmed at the target, by the
workable search's criterion and error spending (:mod:`~sdql.learn.selection.confidence`):
a screening of ``check_episodes`` rollouts must reach the target, then the one-sided
Clopper–Pearson bound of ``confirm_episodes`` fresh ones, the j-th confirmation of a
cost tested at (1 − confidence)·6/(π² j²). One cost trains at a time:

1. **Cost 0** trains from scratch, checked every ``check_every`` episodes, until it is
   confirmed; not confirmed within ``probe_episodes`` (one run's training), the search
   ends there: there is no working policy to save decisions from.
2. **Growth.** The first raised cost is ``low`` or, left out, the mean absolute return per
   decision of the cost-0 policy's confirmation rollouts: the reward's own scale, what
   one decision earns, which is what a price of a decision must be compared with (1
   when the returns are all 0). Each next cost is ``GROWTH`` times the last one
   confirmed. A raised cost warm-starts from the last confirmed policy (its Q table as
   confirmed) and trains ``settle`` episodes before its first check (by default a
   quarter of ``probe_episodes``): its greedy policy changes at once, but its decisions
   fall, and its success dips and recovers, over thousands of episodes, so an earlier
   check confirms the last cost's policy under the new price and the search races up
   the costs without saving. It is then checked every ``check_every``, and fails when
   not confirmed within ``probe_episodes``.
3. **Bisection.** Once a cost fails, the next is the geometric mean of the last cost
   confirmed and the first failed above it, again warm-started from the last confirmed
   policy, until the two are at most a factor 1 + ``tolerance`` apart. If the first
   raised cost fails, the cost halves instead until one is confirmed, at most
   ``DESCENT`` times (below 1/2^DESCENT of the first cost a price changes nothing).
4. Growth also ends on a **plateau**: ``PLATEAU`` raises in a row confirmed without a
   saving (a saving is decisions below 1 − ``SAVING`` times the fewest so far): a higher
   price buys nothing more.
5. **The fixed holds.** Once the costs have ended, a hold chosen per state is held
   against the other way of making few decisions: one candidate held at every
   decision. A fixed hold of n primitive steps, over an episode as long as the
   answer's, makes the answer's primitive steps / n decisions; the holds that would so
   make fewer than the answer are tried in ascending order, each with only that hold
   offered (the learner's ``offered_holds``) at cost 0 (a price on each decision of
   one hold changes only what ending an episode early is worth), checked from
   ``check_every`` episodes on, for at most ``settle`` episodes. The first starts from
   the cost-0 policy's table, kept for this (a raised cost's values lie far below a
   fixed hold's, and tuning from them failed where training from scratch held), each
   next from the last fixed hold confirmed; each slice has learned from every
   transition already (the intra-hold updates), so it is tuned, not trained from
   scratch. The first hold not confirmed ends them (a longer one would not hold
   either, the workable search's assumption). Where no decision cost pays for itself,
   as on a plant whose best policy holds one T everywhere, a fixed hold is the answer.
6. The whole search spends at most ``search_episodes`` training episodes: a cost
   stopped by the budget, or a next cost that cannot train to its first check in what
   is left, ends it.

The answer is the confirmed cost (or fixed hold) with the fewest decisions (measured on
the rollouts that confirmed it; the lower cost among equal ones), not the largest confirmed: a higher
cost that confirms with more decisions does not replace it. At the end the learner acts
with the Q table kept when the answer was confirmed. The search assumes that success
falls with the cost above the answer (it does not look above a failed cost), and each
cost's guarantee is the workable search's per candidate: a cost whose greedy success is
below the target is confirmed with probability at most 1 − confidence.

The state is arrays (the costs, the absolute returns measured and the first cost as float64,
the rest as int64, and the three kept Q tables, so a search holds four tables in memory),
saved in checkpoints, so a resumed search continues exactly. The search reaches the
learner only through ``episodes_``, ``seed``, ``greedy_rollouts``, ``policy_snapshot``
and ``restore_policy``; the learner reads the cost in effect from :attr:`CostSearch.cost`
and the hold it offers alone, if any, from :attr:`CostSearch.fixed_hold`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np

from sdql.learn import streams
from sdql.learn.evaluation import wilson_interval
from sdql.learn.selection import confidence as conf
from sdql.learn.selection.settings import GROWTH, AutoCost

#: Most costs one search tries (the arrays' length, fixed so a checkpoint's shapes are).
MAX_COSTS = 64
#: Halvings below a first raised cost that fails before the search gives up on a saving.
DESCENT = 6
#: Confirmed raises in a row without a saving that end the growth, and the saving: at
#: least this share fewer decisions than the fewest confirmed before (above the noise of
#: a confirmation's mean, about 1% at 500 rollouts on the systems measured).
PLATEAU = 3
SAVING = 0.05

#: Status of a cost.
UNTRIED, TRAINING, CONFIRMED, FAILED, STOPPED = 0, 1, 2, 3, 4
STATUS_NAMES = {
    UNTRIED: "untried",
    TRAINING: "training",
    CONFIRMED: "confirmed",
    FAILED: "not confirmed",
    STOPPED: "stopped by the search budget",
}

#: Why a search ended.
RUNNING, BRACKETED, NO_BASELINE, FLOOR, PLATEAUED, BUDGET, FULL = range(7)
ENDED_NAMES = {
    RUNNING: "running",
    BRACKETED: "the last cost confirmed and the first not confirmed above it are within "
    "the tolerance",
    NO_BASELINE: "cost 0 was not confirmed: there is no working policy to save decisions from",
    FLOOR: f"no raised cost was confirmed, down to 1/{2**DESCENT} of the first",
    PLATEAUED: f"{PLATEAU} raises in a row were confirmed without {SAVING:.0%} fewer decisions",
    BUDGET: "the search budget is spent",
    FULL: f"{MAX_COSTS} costs were tried",
}
#: The reasons a search of costs ends on its own, after which the fixed holds are tried.
_COSTS_DONE = (BRACKETED, FLOOR, PLATEAUED)

#: Rows of ``decisions`` and ``returns``: what a screening and a confirmation measured.
_SCREEN, _CONFIRM = 0, 1


class CostSearch:
    """The search of ``decision_cost = "auto"`` (see :mod:`sdql.learn.selection.cost`).

    Parameters
    ----------
    settings : AutoCost
        Its target, checks, probe, first cost, tolerance, settling and budget.
    acting : int
        The candidate whose greedy rollouts are checked (the primitive step's: under a
        hold chosen per state every hold acts, whichever is named).
    holds : array of int
        Each candidate's hold in primitive steps (the learner's ``holds()``); none
        means the fixed holds are not tried.

    Notes
    -----
    Per cost ``k``, in the order tried: ``costs[k]``, ``status[k]``
    (:data:`STATUS_NAMES`), ``begun[k]`` (the learner's episodes when it started),
    ``allowed[k]`` (the episodes it may train: ``probe_episodes``, less where the budget
    ends first), ``episodes[k]`` (trained so far), ``checks[k]``, ``checked_at[k]``
    (episodes trained at its last check, −1 for none), ``screen[k]`` and ``confirm[k]``
    (successes and rollouts of its last screening and confirmation), ``fixed[k]`` (the
    candidate held at every decision, −1 for a cost with holds chosen per state),
    ``confirmations[k]`` (drawn, for the error spending), ``decisions[k, r]`` (decisions
    summed over, and the number of, the rollouts of its last screening, r = 0, and
    confirmation, r = 1), ``primitive[k, r]`` (their primitive steps summed) and
    ``returns[k, r]`` (their absolute return summed). Scalars:
    ``current`` (the cost training, −1 once ended), ``count`` (costs tried),
    ``check_draws``, ``check_rollouts``, ``ended`` (:data:`ENDED_NAMES`), ``best`` (the
    answer so far, −1 for none), ``warm`` (the last cost confirmed) and ``first`` (the
    first raised cost, 0 until cost 0 is confirmed). ``warm_policy``, ``best_policy`` and
    ``zero_policy`` are the Q tables kept when ``warm``, ``best`` and cost 0 were confirmed.
    """

    PREFIX = "cost_search_"
    ARRAYS: tuple[str, ...] = (
        "costs",
        "status",
        "begun",
        "allowed",
        "episodes",
        "checks",
        "checked_at",
        "screen",
        "confirm",
        "confirmations",
        "decisions",
        "returns",
        "fixed",
        "primitive",
    )
    #: Arrays a checkpoint written before the fixed holds lacks, and what they then hold.
    ADDED: ClassVar[dict[str, int]] = {"fixed": -1, "primitive": 0}
    SCALARS = ("current", "count", "check_draws", "check_rollouts", "ended", "best", "warm")
    POLICIES = ("warm_policy", "best_policy", "zero_policy")

    def __init__(self, settings: AutoCost, acting: int = 0, holds: Any = None):
        self.settings = settings
        self.acting = int(acting)
        self.holds = np.zeros(0, np.int64) if holds is None else np.asarray(holds, np.int64)
        n = MAX_COSTS
        self.costs = np.zeros(n, dtype=np.float64)
        self.status = np.zeros(n, dtype=np.int64)
        self.begun = np.zeros(n, dtype=np.int64)
        self.allowed = np.zeros(n, dtype=np.int64)
        self.episodes = np.zeros(n, dtype=np.int64)
        self.checks = np.zeros(n, dtype=np.int64)
        self.checked_at = np.full(n, -1, dtype=np.int64)
        self.screen = np.zeros((n, 2), dtype=np.int64)
        self.confirm = np.zeros((n, 2), dtype=np.int64)
        self.confirmations = np.zeros(n, dtype=np.int64)
        self.decisions = np.zeros((n, 2, 2), dtype=np.int64)
        self.returns = np.zeros((n, 2), dtype=np.float64)
        self.fixed = np.full(n, -1, dtype=np.int64)
        self.primitive = np.zeros((n, 2), dtype=np.int64)
        self.current = -1
        self.count = 0
        self.check_draws = 0
        self.check_rollouts = 0
        self.ended = RUNNING
        self.best = -1
        self.warm = -1
        self.first = 0.0
        self.warm_policy = np.zeros(0)
        self.best_policy = np.zeros(0)
        self.zero_policy = np.zeros(0)
        self._start(0.0, None, 0)

    # ---------------------------------------------------------------- state
    @property
    def finished(self) -> bool:
        return self.current < 0

    @property
    def _acting_entry(self) -> int:
        """The entry in effect: the one training, or once ended the answer (−1: none)."""
        return self.current if self.current >= 0 else self.best

    @property
    def cost(self) -> float:
        """The cost in effect: the one training, or once ended the answer (0 for none)."""
        k = self._acting_entry
        return float(self.costs[k]) if k >= 0 else 0.0

    @property
    def fixed_hold(self) -> int:
        """The candidate offered alone in effect (−1: every candidate, chosen per state)."""
        k = self._acting_entry
        return int(self.fixed[k]) if k >= 0 else -1

    def arrays(self) -> dict[str, np.ndarray]:
        p = self.PREFIX
        out = {f"{p}{name}": getattr(self, name) for name in (*self.ARRAYS, *self.POLICIES)}
        out.update(
            {f"{p}{name}": np.array([getattr(self, name)], np.int64) for name in self.SCALARS}
        )
        out[f"{p}first"] = np.array([self.first], np.float64)
        return out

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        p = self.PREFIX
        if f"{p}costs" not in arrays:
            raise ValueError(
                'checkpoint holds no decision-cost search, the config asks for one (decision_cost = "auto")'
            )
        for name in self.ARRAYS:
            current = getattr(self, name)
            if f"{p}{name}" not in arrays and name in self.ADDED:
                setattr(self, name, np.full_like(current, self.ADDED[name]))
                continue
            saved = arrays[f"{p}{name}"]
            if saved.shape != current.shape:
                raise ValueError(
                    f"checkpoint {p}{name} has shape {saved.shape}, this sdql's has {current.shape}"
                )
            setattr(self, name, np.array(saved, dtype=current.dtype))
        for name in self.POLICIES:
            saved = arrays.get(f"{p}{name}", np.zeros(0))  # zero_policy: since the fixed holds
            setattr(self, name, np.array(saved, dtype=np.float64))
        for name in self.SCALARS:
            setattr(self, name, int(arrays[f"{p}{name}"][0]))
        self.first = float(arrays[f"{p}first"][0])

    # --------------------------------------------------------------- search
    def _settle(self, k: int) -> int:
        # Cost 0 starts from nothing, so its first check is a check like any other; so
        # does a fixed hold, whose policy is tuned from the answer's (step 5).
        if k == 0 or self.fixed[k] >= 0:
            return self.settings.check_every
        return self.settings.settle_episodes

    def _next_check(self, k: int, trained: int) -> int:
        """The training episodes of cost ``k`` at its next check point after ``trained``:
        ``settle``, then every ``check_every``, and ``allowed`` at the latest."""
        settle, every = self._settle(k), self.settings.check_every
        point = settle if trained < settle else settle + ((trained - settle) // every + 1) * every
        return min(point, int(self.allowed[k]))

    def _trained(self, learner: Any, k: int) -> int:
        return int(learner.episodes_) - int(self.begun[k])

    def next_segment(self, learner: Any, first: int, stop: int, chunk: int) -> int:
        """Episodes to train the current cost now: up to its next check, ``stop`` or
        ``chunk``, whichever comes first."""
        k = self.current
        trained = self._trained(learner, k)
        return max(min(self._next_check(k, trained) - trained, stop - first, chunk), 0)

    def after_segment(self, learner: Any) -> None:
        """Check the current cost if it stands at a check point, and move on."""
        k = self.current
        trained = self._trained(learner, k)
        self.episodes[k] = trained
        settle, every = self._settle(k), self.settings.check_every
        due = trained >= self.allowed[k] or (trained >= settle and (trained - settle) % every == 0)
        if due and self.checked_at[k] != trained:
            self._check(learner, k, trained)

    def _check(self, learner: Any, k: int, trained: int) -> None:
        self.checked_at[k] = trained
        self.checks[k] += 1
        if self._passes(learner, k):
            self.status[k] = CONFIRMED
            kept = learner.policy_snapshot()
            self.warm, self.warm_policy = k, kept
            if self.best < 0 or self._fewer(k, self.best):
                self.best, self.best_policy = k, kept
            if k == 0:
                self.first = self._first_cost()
                self.zero_policy = kept
        elif trained >= self.allowed[k]:
            full = self.allowed[k] >= self._allowance(k)
            self.status[k] = FAILED if full else STOPPED
        else:
            return
        self._advance(learner, k)

    def _passes(self, learner: Any, k: int) -> bool:
        """A screening (point estimate >= target) and, if it passes, a confirmation (the
        one-sided bound at this cost's spent level >= target)."""
        s = self.settings
        successes = self._rollouts(learner, k, s.check_episodes, self.screen, _SCREEN)
        if successes < math.ceil(s.target * s.check_episodes - 1e-9):
            return False
        if s.confirm_episodes == 0:
            return True
        self.confirmations[k] += 1
        successes = self._rollouts(learner, k, s.confirm_episodes, self.confirm, _CONFIRM)
        level = conf.spent_level(s.confidence, int(self.confirmations[k]))
        return conf.reaches(successes, s.confirm_episodes, s.target, level)

    def _rollouts(self, learner: Any, k: int, n: int, record: np.ndarray, row: int) -> int:
        stream = np.random.SeedSequence(
            learner.seed, spawn_key=(streams.CHECKS.number, self.check_draws)
        )
        self.check_draws += 1
        self.check_rollouts += n
        evaluation = learner.greedy_rollouts(self.acting, n, stream)
        successes = int(np.sum(evaluation.successes))
        record[k] = (successes, n)
        self.decisions[k, row] = (int(np.sum(evaluation.steps)), n)
        primitive = evaluation.primitive_steps
        self.primitive[k, row] = int(np.sum(evaluation.steps if primitive is None else primitive))
        self.returns[k, row] = float(np.sum(np.abs(evaluation.returns)))
        return successes

    def _row(self, k: int) -> int:
        """Which measurement of cost ``k`` is reported: its confirmation, if it had one."""
        return _CONFIRM if self.confirm[k, 1] > 0 else _SCREEN

    def mean_decisions(self, k: int) -> float:
        total, n = self.decisions[k, self._row(k)]
        return float(total) / float(n) if n else math.nan

    def mean_primitive(self, k: int) -> float:
        total, n = self.primitive[k, self._row(k)], self.decisions[k, self._row(k), 1]
        return float(total) / float(n) if n else math.nan

    def _fewer(self, k: int, j: int) -> bool:
        dk, dj = self.mean_decisions(k), self.mean_decisions(j)
        return dk < dj or (dk == dj and self.costs[k] < self.costs[j])

    def _first_cost(self) -> float:
        if self.settings.low is not None:
            return float(self.settings.low)
        row = self._row(0)
        decisions = float(self.decisions[0, row, 0])
        scale = float(self.returns[0, row]) / decisions if decisions > 0 else 0.0
        return scale if math.isfinite(scale) and scale > 0 else 1.0

    def _advance(self, learner: Any, decided: int) -> None:
        """Start the next cost (or fixed hold) after ``decided``, or end the search."""
        if self.status[decided] == STOPPED:
            self._end(learner, BUDGET)
            return
        if self.fixed[decided] >= 0:  # step 5: the next fixed hold, if this one held
            nxt = self._next_fixed(decided) if self.status[decided] == CONFIRMED else None
            self._start_next(learner, nxt, fixed=True)
            return
        cost, reason = self._next()
        if cost is not None:
            self._start_next(learner, cost, fixed=False)
            return
        if reason not in _COSTS_DONE:
            self._end(learner, reason)
            return
        # The costs are done: the fixed holds, from the cost-0 policy's table (its values
        # are in a fixed hold's price, none; a raised cost's are far below them).
        self.ended = reason
        if self.zero_policy.size:
            self.warm, self.warm_policy = 0, self.zero_policy
        self._start_next(learner, self._next_fixed(None), fixed=True)

    def _start_next(self, learner: Any, nxt: float | None, fixed: bool) -> None:
        """Start ``nxt`` (a cost, or with ``fixed`` a candidate's index) where the
        search's room allows; None ends the search, for the reason the costs ended."""
        first_check = self.settings.check_every if fixed else self.settings.settle_episodes
        if nxt is None:
            self._end(learner, self.ended)
        elif self.count >= MAX_COSTS:
            self._end(learner, FULL)
        elif self.settings.total_episodes - learner.episodes_ < first_check:
            self._end(learner, BUDGET)  # the next could not reach its first check
        elif fixed:
            self._start(0.0, learner, int(learner.episodes_), int(nxt))
        else:
            self._start(nxt, learner, int(learner.episodes_))

    def _next_fixed(self, after: int | None) -> int | None:
        """The next candidate to hold at every decision (step 5): the shortest longer
        than the last one tried whose decisions, over an episode as long as the
        answer's, would be fewer than the answer's; None when there is none."""
        if self.best < 0 or self.holds.size == 0:
            return None
        shortest = 0 if after is None else int(self.holds[self.fixed[after]]) + 1
        steps, fewest = self.mean_primitive(self.best), self.mean_decisions(self.best)
        for m in np.argsort(self.holds, kind="stable"):
            n = int(self.holds[m])
            if n >= shortest and n > 1 and steps / n < fewest:
                return int(m)
        return None

    def _allowance(self, k: int) -> int:
        """The most episodes entry ``k`` may train (before the search budget)."""
        return self.settings.settle_episodes if self.fixed[k] >= 0 else self.settings.probe_episodes

    def _start(self, cost: float, learner: Any, spent: int, fixed: int = -1) -> None:
        # From the last confirmed policy: after a failure the table has trained on at
        # the failed cost, and after a confirmation it is that policy already.
        if learner is not None and self.warm >= 0:
            learner.restore_policy(self.warm_policy)
        k = self.count
        self.costs[k] = cost
        self.fixed[k] = fixed
        self.status[k] = TRAINING
        self.begun[k] = spent
        self.allowed[k] = min(self._allowance(k), self.settings.total_episodes - spent)
        self.current = k
        self.count += 1

    def _end(self, learner: Any, reason: int) -> None:
        self.current = -1
        self.ended = reason
        if self.best >= 0:
            learner.restore_policy(self.best_policy)

    def bracket(self) -> tuple[float | None, float | None]:
        """The largest confirmed cost and the smallest failed above it (None: none)."""
        tried = [k for k in range(self.count) if self.fixed[k] < 0]
        confirmed = [float(self.costs[k]) for k in tried if self.status[k] == CONFIRMED]
        if not confirmed:
            return None, None
        lo = max(confirmed)
        failed = [
            float(self.costs[k])
            for k in tried
            if self.status[k] in (FAILED, STOPPED) and self.costs[k] > lo
        ]
        return lo, (min(failed) if failed else None)

    def _next(self) -> tuple[float | None, int]:
        """The next cost to try, or None and why the search ends."""
        lo, hi = self.bracket()
        if lo is None:
            return None, NO_BASELINE
        if hi is None:  # grow
            if self._plateaued():
                return None, PLATEAUED
            return (self.first if lo == 0.0 else lo * GROWTH), RUNNING
        if lo == 0.0:  # the first raised cost failed: halve it
            nxt = hi / GROWTH
            floor = self.first / GROWTH**DESCENT
            return (None, FLOOR) if nxt < floor * (1 - 1e-9) else (nxt, RUNNING)
        if hi <= lo * (1 + self.settings.tolerance) * (1 + 1e-12):
            return None, BRACKETED
        return math.sqrt(lo * hi), RUNNING

    def _plateaued(self) -> bool:
        """Whether the last ``PLATEAU`` costs confirmed each made no saving on the fewest
        decisions confirmed before them."""
        confirmed = [
            k for k in range(self.count) if self.status[k] == CONFIRMED and self.fixed[k] < 0
        ]
        if len(confirmed) <= PLATEAU:
            return False
        for i, k in enumerate(confirmed[-PLATEAU:], start=len(confirmed) - PLATEAU):
            fewest = min(self.mean_decisions(j) for j in confirmed[:i])
            if self.mean_decisions(k) < (1 - SAVING) * fewest:
                return False
        return True

    # ------------------------------------------------------------- results
    def remaining_bound(self, learner: Any) -> int:
        """The most training episodes the search can still use (0 once it ended)."""
        if self.finished:
            return 0
        return max(self.settings.total_episodes - int(learner.episodes_), 1)

    def record(self, k: int) -> dict[str, Any]:
        """One cost's (or fixed hold's, by its candidate's index) line of the summary."""
        row = self._row(k)
        measured = self.confirm[k] if row == _CONFIRM else self.screen[k]
        successes, n = int(measured[0]), int(measured[1])
        low, high = wilson_interval(successes, n)
        confirmed = row == _CONFIRM
        level = conf.spent_level(self.settings.confidence, max(int(self.confirmations[k]), 1))
        total = float(self.decisions[k, row, 0])
        return {
            "cost": float(self.costs[k]),
            "fixed_hold": None if self.fixed[k] < 0 else int(self.fixed[k]),
            "order": k,
            "status": STATUS_NAMES[int(self.status[k])],
            "episodes": int(self.episodes[k]),
            "checks": int(self.checks[k]),
            "confirmations": int(self.confirmations[k]),
            "success": successes / n if n else None,
            "success_ci95": [low, high] if n else None,
            "rollouts": n,
            "measured_by": "confirmation" if confirmed else "screening",
            "lower_bound": conf.lower_bound(successes, n, level) if confirmed else None,
            "lower_bound_level": level if confirmed else None,
            "decisions": self.mean_decisions(k) if n else None,
            "return_per_decision": float(self.returns[k, row]) / total if total else None,
        }

    def summary(self, learner: Any) -> dict[str, Any]:
        """``summary.json["selection"]["decision_cost_search"]``: the settings, the
        answer beside the cost-0 policy, why the search ended, and every cost tried."""
        tried = [self.record(k) for k in range(self.count)]
        for r in tried:  # the candidate held at every decision, in s
            if r["fixed_hold"] is not None:
                r["fixed_hold"] = float(learner.sample_times[r["fixed_hold"]])
        chosen = tried[self.best] if self.best >= 0 else None
        baseline = tried[0] if self.status[0] == CONFIRMED else None
        lo, hi = self.bracket()
        ratio = None
        if chosen is not None and baseline is not None and baseline["decisions"]:
            ratio = chosen["decisions"] / baseline["decisions"]
        return {
            "rule": "auto",
            **dataclasses.asdict(self.settings),
            "settle_episodes": self.settings.settle_episodes,
            "budget_episodes": self.settings.total_episodes,
            "error_rate": 1.0 - self.settings.confidence,
            "first_cost": self.first if self.status[0] == CONFIRMED else None,
            "first_cost_from": "sdql.decision_cost_low"
            if self.settings.low is not None
            else "the cost-0 policy's mean |return| per decision",
            "finished": self.finished,
            "ended": None if not self.finished else ENDED_NAMES[self.ended],
            "training": None if self.finished else float(self.costs[self.current]),
            "cost": None if chosen is None else chosen["cost"],
            "fixed_hold": None if chosen is None else chosen["fixed_hold"],
            "decisions": None if chosen is None else chosen["decisions"],
            "success": None if chosen is None else chosen["success"],
            "lower_bound": None if chosen is None else chosen["lower_bound"],
            "cost_0_decisions": None if baseline is None else baseline["decisions"],
            "decisions_ratio": ratio,
            "last_confirmed": lo,
            "first_failed_above": hi,
            "training_episodes": int(learner.episodes_),
            "check_rollouts": int(self.check_rollouts),
            "tried": tried,
        }
