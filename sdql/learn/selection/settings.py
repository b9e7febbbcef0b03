"""The settings of the workable search, the candidates of ``sdql.sample_times = "auto"``
and the settings of ``sdql.decision_cost = "auto"``."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from sdql import _validate, settings
from sdql.learn.records import FIXED, HOLD_RULES
from sdql.settings import SELECTIONS

#: Rule names, for configs and messages.

#: The total training budget of a search when ``search_episodes`` is left out, in runs
#: of ``probe_episodes`` (the episodes of one fixed-T run).
DEFAULT_BUDGET_RUNS = 3

#: The factor by which the continuous search grows T until one fails (and the decision
#: cost search its cost).
GROWTH = 2.0

#: The training budget of a decision-cost search when ``decision_cost_episodes`` is left
#: out, in runs of ``probe_episodes``: below a hand sweep of six costs of one run each,
#: and room for the cost-0 policy, a few raises and three costs that fail a whole probe.
DEFAULT_COST_BUDGET_RUNS = 10

#: A raised cost trains 1/SETTLE_SHARE of ``probe_episodes`` before its first check when
#: ``decision_cost_settle`` is left out.
SETTLE_SHARE = 4


@dataclass(frozen=True)
class Workable:
    """Settings of the workable-T search (see :mod:`sdql.learn.selection`).

    Parameters
    ----------
    target : float
        Greedy success a candidate must reach, in (0, 1).
    probe_episodes : int
        Training episodes one candidate may use to be confirmed (the episodes of one
        fixed-T run); a candidate that is not confirmed within them is *unworkable*.
    check_every : int
        Training episodes between two checks of the candidate's greedy policy.
    check_episodes : int
        Rollouts of a screening check (its point estimate must reach ``target``).
    confirm_episodes : int
        Fresh rollouts that confirm a passed screening (0: accept on the screening).
    confidence : float
        In (0, 1). A confirmation accepts when the one-sided Clopper–Pearson lower
        bound of its success rate reaches ``target``; the j-th confirmation of a
        candidate is tested at level (1 − confidence)·6/(π² j²), so the chance that a
        candidate whose true greedy success is below the target is ever confirmed is
        at most 1 − confidence, however many times it is checked.
    search_episodes : int or None
        Total training episodes of the whole search; ``None``: ``DEFAULT_BUDGET_RUNS``
        × ``probe_episodes``. The search ends when they are spent.
    auto : bool
        The candidates are the lattice of ``sdql.sample_times = "auto"``: grow T by
        ``GROWTH`` until one fails, then bisect; else climb a ladder one by one.
    """

    target: float = 0.95
    probe_episodes: int = 10_000
    check_every: int = 250
    check_episodes: int = 100
    confirm_episodes: int = 500
    confidence: float = 0.95
    search_episodes: int | None = None
    auto: bool = False

    def __post_init__(self) -> None:
        # Each field is checked by the schema's setting it comes from (target < 1: a
        # one-sided lower bound of a finite sample never reaches 1).
        for field in dataclasses.fields(self):
            spec = settings.argument_setting(f"selection.{field.name}")
            if spec is not None:
                spec.check(field.name, getattr(self, field.name))
        if not isinstance(self.auto, bool):
            raise ValueError(f"auto must be true or false, got {self.auto!r}")

    @property
    def total_episodes(self) -> int:
        """The search's whole training budget."""
        if self.search_episodes is not None:
            return int(self.search_episodes)
        return DEFAULT_BUDGET_RUNS * self.probe_episodes

    def to_config(self) -> dict[str, Any]:
        return {"rule": "workable", **dataclasses.asdict(self)}


def parse(selection: Any) -> Workable | None:
    """The workable search's settings, else ``None`` (the value rule, or a hold chosen
    per state).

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
    return Workable() if selection == "workable" else None


def hold_rule(selection: Any) -> int:
    """How a learner of this ``selection`` chooses a decision's hold
    (:data:`~sdql.learn.records.FIXED`, ``ADAPTIVE`` or ``TEMPORL``)."""
    return HOLD_RULES.get(selection, FIXED) if isinstance(selection, str) else FIXED


@dataclass(frozen=True)
class AutoRange:
    """Where ``sdql.sample_times = "auto"`` searches, and how finely.

    Parameters
    ----------
    low, high : float
        The smallest and the largest T tried, in s (0 < low <= high).
    tolerance : float
        Relative resolution in (0, 1): the answer's bracket (last workable, first
        unworkable T) is at most a factor 1 + tolerance wide, or two adjacent holds.
    step : float or None
        The environment's own step in s when holds must be whole steps (a Gymnasium
        environment); ``None`` for a plant sampled at any T.
    """

    low: float
    high: float
    tolerance: float = 0.1
    step: float | None = None

    @_validate.argument_names(
        {
            "sdql.sample_time_low": "low",
            "sdql.sample_time_high": "high",
            "sdql.sample_time_tolerance": "tolerance",
        }
    )
    def __post_init__(self) -> None:
        _validate.positive("sdql.sample_time_low", self.low)
        _validate.positive("sdql.sample_time_high", self.high)
        _validate.in_range(
            "sdql.sample_time_tolerance", self.tolerance, 0.0, 1.0, low_open=True, high_open=True
        )
        if self.low > self.high:
            raise ValueError(
                f"sdql.sample_time_low = {self.low:g} s must be <= sdql.sample_time_high "
                f"= {self.high:g} s"
            )
        if self.step is not None:
            _validate.positive("inner_dt", self.step)
            if self.high < self.step * (1 - 1e-9):
                raise ValueError(
                    f"sdql.sample_time_high = {self.high:g} s is shorter than one environment "
                    f"step of {self.step:g} s"
                )

    def candidates(self) -> tuple[float, ...]:
        """The lattice the search moves on, increasing, ``low`` first and ``high`` last.

        Geometric with ratio r = 2^(1/m), m the fewest points per doubling that keep
        r <= 1 + tolerance, so growing by ``GROWTH`` is m lattice steps and a bracket of
        adjacent points is within the tolerance. With an environment step the points
        are rounded to whole steps (repeats dropped), so small holds are every step.
        """
        per_doubling = math.ceil(math.log(GROWTH) / math.log1p(self.tolerance) - 1e-12)
        ratio = GROWTH ** (1.0 / per_doubling)
        count = math.floor(math.log(self.high / self.low) / math.log(ratio) + 1e-9)
        points = [self.low * ratio**j for j in range(count + 1)]
        if not points or points[-1] < self.high * (1 - 1e-9):
            points.append(self.high)
        if self.step is None:
            return tuple(round(t, 12) for t in points)
        steps: list[int] = []
        for t in points:
            k = max(1, round(t / self.step))
            if k * self.step > self.high * (1 + 1e-9):
                k -= 1
            if k >= 1 and (not steps or k > steps[-1]):
                steps.append(k)
        return tuple(round(k * self.step, 12) for k in steps)


#: The fields a decision-cost search shares with the workable search (checked, and read
#: from a config, under the same settings).
_SHARED = ("target", "probe_episodes", "check_every", "check_episodes", "confirm_episodes",
           "confidence")  # fmt: skip


@dataclass(frozen=True)
class AutoCost:
    """Settings of ``decision_cost = "auto"`` (see :mod:`sdql.learn.selection.cost`).

    Parameters
    ----------
    target, probe_episodes, check_every, check_episodes, confirm_episodes, confidence
        As for :class:`Workable`, per cost instead of per candidate T: a cost whose
        greedy policy is not confirmed at ``target`` within ``probe_episodes`` training
        episodes fails, and the j-th confirmation of one cost is tested at level
        (1 − confidence)·6/(π² j²).
    low : float or None
        The first cost above 0, in reward units; ``None``: the mean absolute return per
        decision of the cost-0 policy's confirmation rollouts (the reward's own scale;
        1 when that is 0).
    tolerance : float
        In (0, 1): the bisection ends when the last cost confirmed and the first that
        failed above it are at most a factor 1 + tolerance apart.
    settle : int or None
        Training episodes a raised cost runs before its first check: until then the
        warm-started policy is still mostly the last cost's, whose check says little
        about this one. ``None``: a quarter of ``probe_episodes`` (at least
        ``check_every``).
    search_episodes : int or None
        Training episodes of the whole search; ``None``: ``DEFAULT_COST_BUDGET_RUNS`` ×
        ``probe_episodes``.
    """

    target: float = 0.95
    probe_episodes: int = 10_000
    check_every: int = 250
    check_episodes: int = 100
    confirm_episodes: int = 500
    confidence: float = 0.95
    low: float | None = None
    tolerance: float = 0.25
    settle: int | None = None
    search_episodes: int | None = None

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            head = "selection" if field.name in _SHARED else "decision_cost"
            spec = settings.argument_setting(f"{head}.{field.name}")
            if spec is not None:
                spec.check(field.name, getattr(self, field.name))

    @property
    def total_episodes(self) -> int:
        """The search's whole training budget."""
        if self.search_episodes is not None:
            return int(self.search_episodes)
        return DEFAULT_COST_BUDGET_RUNS * self.probe_episodes

    @property
    def settle_episodes(self) -> int:
        """Training episodes of a raised cost before its first check."""
        if self.settle is not None:
            return int(self.settle)
        return max(self.probe_episodes // SETTLE_SHARE, self.check_every)

    def to_config(self) -> dict[str, Any]:
        return {"rule": settings.AUTO, **dataclasses.asdict(self)}

    @classmethod
    def from_parts(cls, selection: dict[str, Any], cost: dict[str, Any]) -> AutoCost:
        """From a config's parts: the workable search's (``selection.*``: target, checks,
        confidence, probe) and its own (``decision_cost.*``)."""
        return cls(**{k: v for k, v in selection.items() if k in _SHARED}, **cost)


def parse_cost(decision_cost: Any) -> AutoCost | None:
    """The decision-cost search's settings, else ``None`` (a fixed cost).

    Accepts a number, ``"auto"`` (default settings), an :class:`AutoCost`, or what
    :meth:`AutoCost.to_config` wrote (a checkpoint's parameters).
    """
    if isinstance(decision_cost, AutoCost):
        return decision_cost
    if isinstance(decision_cost, dict):
        fields = {k: v for k, v in decision_cost.items() if k != "rule"}
        if decision_cost.get("rule", settings.AUTO) != settings.AUTO:
            raise ValueError(
                f'decision_cost must be a number >= 0 or "auto", got {decision_cost!r}'
            )
        return AutoCost(**fields)
    return AutoCost() if decision_cost == settings.AUTO else None
