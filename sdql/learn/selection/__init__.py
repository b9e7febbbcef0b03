"""Which candidate sample time a learner reports, and how it spends its episodes on them.

Two rules choose one T (``sdql.selection = "adaptive"`` and ``"temporl"`` instead choose
a hold per state among the candidates: see :mod:`sdql.learn.holds`):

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
    target at a stated confidence. One candidate trains at a time:

    1. The candidate's greedy policy is checked at a fixed interval of episodes (the
       check settings of :class:`Workable`): a screening whose success must reach the
       target, then a confirmation on fresh rollouts whose one-sided lower confidence
       bound must reach it (:mod:`~sdql.learn.selection.confidence`: a candidate whose true
       success is below the target is confirmed with probability at most
       1 − ``confidence``, however often it is checked).
    2. A confirmed candidate is *workable*; one not confirmed within ``probe_episodes``
       (the episodes of one fixed-T run) is *unworkable*.
    3. The next candidate starts from a copy of the nearest workable Q table below it
       (with none yet, from the largest T tried below it) and is checked at once,
       before any training.

    Over a ladder (``sdql.sample_times = [...]``) the search climbs the candidates in
    increasing order and goes on past a failure while its budget lasts, so a slow
    start (a small T that cannot learn within its probe, as a one-step hold on
    MountainCar-v0) does not end it. With ``sdql.sample_times = "auto"`` the
    candidates are a geometric lattice between ``sample_time_low`` and
    ``sample_time_high`` (:class:`AutoRange`), and T grows by a factor 2 from the
    lowest until one fails (past failures while none is workable yet), then bisects
    (in log T) between the last workable and the first unworkable T until they are
    adjacent on the lattice, at most a factor 1 + ``sample_time_tolerance`` apart.

    Either way the search ends when that bracket is found, when no larger candidate
    is left, or when ``search_episodes`` training episodes (by default 3 × one
    fixed-T run) are spent; the answer is the largest T confirmed workable. The
    search assumes workability falls with T above the answer (a longer hold only
    loses control authority) and that a T confirmed workable warm-started from a
    smaller T's policy is workable: the answer is a T where a greedy policy was
    confirmed, whatever came before. Each check's rollouts come from their own seed
    stream (child 3 of the root seed, then the check's number), apart from training.

Under ``adaptive``, ``sdql.decision_cost = "auto"`` searches the price of a decision the
same way (:mod:`~sdql.learn.selection.cost`): the cost of the fewest greedy decisions
per episode whose success is confirmed at the target, by the same bound and error
spending, per cost.
"""

from sdql.learn.selection import confidence
from sdql.learn.selection.cost import CostSearch
from sdql.learn.selection.search import ENDED_NAMES, STATUS_NAMES, Search
from sdql.learn.selection.settings import (
    DEFAULT_BUDGET_RUNS,
    DEFAULT_COST_BUDGET_RUNS,
    GROWTH,
    SELECTIONS,
    AutoCost,
    AutoRange,
    Workable,
    hold_rule,
    parse,
    parse_cost,
)

__all__ = [
    "DEFAULT_BUDGET_RUNS",
    "DEFAULT_COST_BUDGET_RUNS",
    "ENDED_NAMES",
    "GROWTH",
    "SELECTIONS",
    "STATUS_NAMES",
    "AutoCost",
    "AutoRange",
    "CostSearch",
    "Search",
    "Workable",
    "confidence",
    "hold_rule",
    "parse",
    "parse_cost",
]
