"""Goal assignment for the supervisor of Chapter 5: which agent goes to which goal.

The supervisor predicts, from each agent's learned dynamics, the time ``times[a, g]``
agent ``a`` needs to reach goal ``g``, then sends every goal its own agent. The
dissertation says it minimises the "total time to achieve all goals" yet reports the
mission time as the slowest arrival, and its homogeneous Sim 1 assignment minimises the
sum (NOTES.md item 5), so both objectives exist here:

``"makespan"``
    The time at which every goal is reached (the largest assigned time), then the sum of
    the assigned times among makespan-optimal assignments.
``"sum"``
    The sum of the assigned times, then the makespan among sum-optimal assignments.

Every remaining tie goes to the lexicographically smallest ``goal_to_agent`` tuple: goal 0
gets the lowest-numbered agent any optimal assignment gives it, then goal 1, and so on.

Unreachable pairs (``times[a, g] == inf``) do not make the problem infeasible, and no
error is raised when every assignment leaves some goal unreachable. The number of goals
given an agent that cannot reach them comes first: an assignment that reaches more goals
wins, whatever its times. Among those that reach the most, the objective applies to the
finite times alone, then the tie-break, which also picks the agents that get the
unreachable goals. The reported ``makespan`` and ``total`` are then ``inf``; compare
``times[goal_to_agent[g], g]`` with ``inf`` to see which goals those are.

Method
------
All of it is exact at any size; nothing is searched by brute force.

1. The largest number of goals that can get a finite time is a maximum bipartite matching
   on the finite pairs; the rest, ``k``, must take an unreachable agent.
2. ``"makespan"`` finds the bottleneck value: the smallest finite time ``t`` for which the
   pairs with time <= ``t`` still match as many goals (a matching per probe, galloping
   then bisecting over the sorted distinct times). Then a minimum-sum assignment over
   those pairs. ``"sum"`` runs the minimum-sum assignment over all finite pairs.
   The minimum-sum assignment is :func:`scipy.optimize.linear_sum_assignment` with ``k``
   extra zero-cost columns (a goal placed there takes an unreachable agent); forbidden
   pairs are ``inf``, which SciPy treats as excluded, so no large finite cost can be
   mistaken for a real time and nothing overflows. The chosen pairs are checked.
3. Dual prices for that assignment come from shortest alternating paths (Bellman-Ford),
   and give by complementary slackness the set of *every* optimal assignment at once:
   the matchings that use only zero-reduced-cost ("tight") pairs and keep busy each agent
   whose price is negative. ``"sum"`` then finds, within those tight pairs, the smallest
   makespan the same way as in step 2, with matchings as probes.
4. The tie-break fixes goals in order. A goal keeps its current agent unless a tight
   pair (or, for a goal that may go unreached, an unreachable pair) offers a
   lower-numbered one. Then a two-goal exchange is tried for the lowest candidate, and
   failing that a strongly-connected-components test on the alternating-path graph says
   exactly which candidates some optimal assignment (with the earlier goals fixed)
   allows; an alternating cycle moves the goal to the lowest. When the optimum is unique,
   as for generic real-valued times, step 4 costs almost nothing; in the worst case it
   costs one search of the tight graph per goal.

Sums are compared with a tolerance: a pair is tight when its reduced cost is at most
``RTOL`` times the largest finite time in play (the bottleneck for ``"makespan"``), so an
assignment whose sum is within that much of the minimum counts as minimal, and one more
than ``n_goals`` times that above it never does. Makespans compare exactly (they are
entries of ``times``). Integer-valued or otherwise well-separated times are therefore
decided exactly, and the same input always gives the same output.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import (
    breadth_first_order,
    connected_components,
    maximum_bipartite_matching,
)

from sdql import _validate

OBJECTIVES = ("makespan", "sum")

RTOL = 1e-9
"""Relative tolerance, against the largest finite time in play, for ties between sums."""

# ``match[g] == _UNREACHABLE``: goal g takes one of the zero-cost extra columns, i.e. an
# agent it cannot reach. ``holder[a] == _NOBODY``: no goal holds agent a yet.
_UNREACHABLE = -1
_NOBODY = -1


@dataclass(frozen=True)
class Assignment:
    """Which agent each goal gets, and what that costs.

    Attributes
    ----------
    goal_to_agent : tuple of int
        Agent index for each goal, in goal order; no agent appears twice.
    makespan : float
        Largest assigned time in s: when the last goal is reached. ``inf`` when some goal
        got an agent that cannot reach it; 0 when there are no goals.
    total : float
        Sum of the assigned times in s (``inf`` likewise; 0 when there are no goals).
    idle : tuple of int
        Agents with no goal, in increasing order.
    objective : str
        ``"makespan"`` or ``"sum"``: what the assignment minimises first.
    """

    goal_to_agent: tuple[int, ...]
    makespan: float
    total: float
    idle: tuple[int, ...]
    objective: str


def assign(times: ArrayLike, objective: str = "makespan") -> Assignment:
    """Give every goal its own agent, minimising the makespan or the sum of times.

    Parameters
    ----------
    times : array_like, shape (n_agents, n_goals)
        Predicted time in s for each agent (row) to reach each goal (column). Entries must
        be >= 0 and not NaN; ``inf`` marks a pair that cannot be reached.
    objective : {"makespan", "sum"}, optional
        ``"makespan"`` (default) minimises the largest assigned time, then the sum;
        ``"sum"`` minimises the sum, then the largest assigned time. Either way, fewer
        unreachable pairs come before both, and remaining ties go to the
        lexicographically smallest ``goal_to_agent`` (see the module docstring).

    Returns
    -------
    Assignment
        The optimal assignment; agents beyond the number of goals stay idle.

    Raises
    ------
    ValueError
        If ``times`` is not a 2-D array of real numbers >= 0 without NaN, if there are more
        goals than agents, or if ``objective`` is not one of the two names.

    Examples
    --------
    Two agents, two goals: the makespan and the sum disagree.

    >>> times = [[0.0, 6.0], [6.0, 10.0]]
    >>> assign(times).goal_to_agent, assign(times).makespan
    ((1, 0), 6.0)
    >>> assign(times, "sum").goal_to_agent, assign(times, "sum").total
    ((0, 1), 10.0)
    """
    _validate.one_of("objective", objective, OBJECTIVES)
    matrix = _times_matrix(times)
    n_agents, n_goals = matrix.shape
    if n_goals > n_agents:
        raise ValueError(
            f"times has {n_goals} {'goal' if n_goals == 1 else 'goals'} but only "
            f"{n_agents} {'agent' if n_agents == 1 else 'agents'}; every goal needs its own "
            "agent"
        )
    if n_goals == 0:
        return Assignment((), 0.0, 0.0, tuple(range(n_agents)), objective)

    # Goals are rows from here on: linear_sum_assignment then returns them in order.
    cost = np.ascontiguousarray(matrix.T)
    finite = np.isfinite(cost)
    largest = float(cost[finite].max()) if finite.any() else 0.0
    if largest * (n_goals + 2) ** 2 > 1e300:
        # Prices reach n_goals + 1 times the largest time, and sums of them more: bring
        # huge times down by a power of two, which is exact (bar times below 2^-1074 of
        # the largest) and so changes no comparison.
        cost = np.ldexp(cost, -math.frexp(largest)[1])
    n_reached = _matching_size(*np.nonzero(finite), shape=cost.shape)
    n_unreached = n_goals - n_reached
    if objective == "makespan":
        allowed = finite
        if n_reached:
            allowed = finite & (cost <= _bottleneck(cost, finite, n_reached))
        optimum = _min_sum(cost, allowed, n_unreached)
    else:
        optimum = _smallest_makespan_within(cost, _min_sum(cost, finite, n_unreached))
    goal_to_agent = _TieBreak(optimum, unreachable=~finite).run()

    assigned = matrix[goal_to_agent, np.arange(n_goals)]
    used = np.zeros(n_agents, dtype=bool)
    used[goal_to_agent] = True
    return Assignment(
        goal_to_agent=tuple(int(a) for a in goal_to_agent),
        makespan=float(assigned.max()),
        total=_exact_sum(assigned),
        idle=tuple(int(a) for a in np.flatnonzero(~used)),
        objective=objective,
    )


def _exact_sum(values: NDArray[np.float64]) -> float:
    """Correctly rounded sum; ``inf`` when it exceeds the float range."""
    try:
        return math.fsum(values.tolist())
    except OverflowError:
        return math.inf


def _times_matrix(times: ArrayLike) -> NDArray[np.float64]:
    """``times`` as a float64 2-D array, or a ValueError naming ``times``."""
    try:
        raw = np.asarray(times)
    except ValueError as error:  # ragged nested sequences
        raise ValueError(f"times must be a 2-D array of numbers: {error}") from None
    if raw.ndim != 2:
        raise ValueError(f"times must be a 2-D array (agents × goals), got shape {raw.shape}")
    # Booleans are not times, as in sdql._validate; object arrays hide anything.
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"times must hold real numbers, got dtype {raw.dtype}")
    matrix = raw.astype(np.float64)
    bad = np.isnan(matrix) | (matrix < 0.0)
    if bad.any():
        agent, goal = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"times must be >= 0 and not NaN, got {float(matrix[agent, goal])!r} "
            f"at [{agent}, {goal}]"
        )
    return matrix


# --------------------------------------------------------------------------------------
# Steps 1-2: how many goals can be reached, the bottleneck and the minimum sum
# --------------------------------------------------------------------------------------


def _matching_size(
    rows: NDArray[np.intp], cols: NDArray[np.intp], *, shape: tuple[int, int]
) -> int:
    """Size of a maximum matching in the bipartite graph with edges ``(rows[i], cols[i])``."""
    if rows.size == 0:
        return 0
    graph = csr_matrix((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=shape)
    return int(np.count_nonzero(maximum_bipartite_matching(graph, perm_type="column") >= 0))


def _bottleneck(cost: NDArray[np.float64], finite: NDArray[np.bool_], n_reached: int) -> float:
    """Smallest finite time t whose pairs with time <= t still reach ``n_reached`` goals."""

    def reaches(pairs: NDArray[np.bool_]) -> bool:
        return _matching_size(*np.nonzero(pairs), shape=cost.shape) == n_reached

    lowest = -np.inf
    if n_reached == cost.shape[0]:
        # Each goal needs one of its own pairs, so no threshold below its fastest works.
        lowest = float(np.where(finite, cost, np.inf).min(axis=1).max())
    # An upper bound first, from the k-th smallest time above the lower bound with k
    # growing: bottlenecks sit just above that bound, so only the few pairs below the
    # upper bound need sorting (a full sort would cost more than everything else).
    above = cost[finite & (cost >= lowest)]
    count = cost.shape[0]
    highest = float(above.max())
    while count < above.size:
        candidate = float(np.partition(above, count)[count])
        if reaches(finite & (cost <= candidate)):
            highest = candidate
            break
        count *= 4
    rows, cols = np.nonzero(finite & (cost <= highest))
    values = cost[rows, cols]
    order = np.argsort(values, kind="stable")
    rows, cols, values = rows[order], cols[order], values[order]
    # ends[i]: how many pairs have time <= the i-th distinct value.
    ends = np.append(np.flatnonzero(np.diff(values)) + 1, values.size)
    distinct = values[ends - 1]

    def reaches_at(i: int) -> bool:
        return _matching_size(rows[: ends[i]], cols[: ends[i]], shape=cost.shape) == n_reached

    low, high = int(np.searchsorted(distinct, lowest)), distinct.size - 1
    # Gallop up from the lower bound, where probes are cheap because few pairs pass,
    # then bisect. Invariant: every index below low fails and high reaches.
    probe, step = low, 1
    while probe < high and not reaches_at(probe):
        low = probe + 1
        probe = min(high, low + step)
        step *= 2
    high = probe
    while low < high:
        middle = (low + high) // 2
        if reaches_at(middle):
            high = middle
        else:
            low = middle + 1
    return float(distinct[low])


@dataclass(frozen=True)
class _Optimum:
    """Every optimal assignment at once, described by complementary slackness.

    The optimal assignments are exactly the matchings that give each goal either an agent
    through a ``tight`` pair or, if ``via_unreachable`` allows it, one of the ``n_extra``
    zero-cost columns (an agent it cannot reach), and that keep every ``busy`` agent
    assigned through a tight pair. ``match`` is one of them.
    """

    match: NDArray[np.intp]
    tight: NDArray[np.bool_]
    via_unreachable: NDArray[np.bool_]
    busy: NDArray[np.bool_]
    n_extra: int


def _min_sum(cost: NDArray[np.float64], allowed: NDArray[np.bool_], n_extra: int) -> _Optimum:
    """Minimum-sum assignment over the ``allowed`` pairs, plus its tight pairs and prices.

    ``n_extra`` goals must go to zero-cost extra columns (agents they cannot reach); the
    caller guarantees that exactly this many are needed, so every feasible assignment uses
    all of them and fewer finite pairs are impossible.
    """
    n_goals, n_agents = cost.shape
    priced = np.where(allowed, cost, np.inf)
    extended = np.hstack([priced, np.zeros((n_goals, n_extra))]) if n_extra else priced
    goals, columns = linear_sum_assignment(extended)
    if not np.all(np.isfinite(extended[goals, columns])):  # pragma: no cover - SciPy bug
        raise RuntimeError("linear_sum_assignment chose a forbidden pair")
    match = np.where(columns < n_agents, columns, _UNREACHABLE).astype(np.intp)

    # Prices by shortest alternating paths. d_agent[a] = -v_a (agent price v_a <= 0) and
    # u_g is the goal price; a pair is tight when cost - u_g - v_a is zero. Sources: free
    # agents at 0, and busy agents at `big`, which exceeds any alternating path's saving,
    # so that parts no free agent reaches still get valid (non-positive) prices.
    on_extra = match == _UNREACHABLE
    real = np.flatnonzero(~on_extra)
    real_agents = match[real]
    matched_cost = cost[real, real_agents]
    scale = float(priced[allowed].max()) if allowed.any() else 0.0
    big = (n_goals + 1) * scale if scale > 0.0 else 1.0
    settle = 1e-3 * RTOL * scale  # below any tie tolerance: rounding noise, not progress
    others = priced.copy()
    others[real, real_agents] = np.inf
    start = np.zeros(n_agents)
    start[real_agents] = big
    d_agent = start.copy()
    d_extra = big
    d_goal = np.full(n_goals, np.inf)
    # A shortest path visits each goal at most once, so n_goals + 2 rounds suffice.
    for _ in range(n_goals + 2):
        reach = (others + d_agent).min(axis=1)
        if n_extra:
            reach = np.where(on_extra, reach, np.minimum(reach, d_extra))
        if not np.any(reach < d_goal - settle):
            break
        d_goal = np.minimum(d_goal, reach)
        d_agent[real_agents] = np.minimum(start[real_agents], d_goal[real] - matched_cost)
        if n_extra:
            d_extra = min(big, float(d_goal[on_extra].min()))
    # Goal prices from the assigned pairs, so they are tight even for goals no path reaches.
    u_goal = np.empty(n_goals)
    u_goal[real] = d_agent[real_agents] + matched_cost
    u_goal[on_extra] = d_extra

    tol = RTOL * scale
    tight = priced - u_goal[:, None] + d_agent[None, :] <= tol
    tight[real, real_agents] = True
    if n_extra:
        via_unreachable = d_extra - u_goal <= tol
        via_unreachable[on_extra] = True
    else:
        via_unreachable = np.zeros(n_goals, dtype=bool)
    return _Optimum(
        match=match,
        tight=tight,
        via_unreachable=via_unreachable,
        busy=d_agent > tol,
        n_extra=n_extra,
    )


# --------------------------------------------------------------------------------------
# Step 3 for "sum": the smallest makespan among the minimum-sum assignments
# --------------------------------------------------------------------------------------


def _has_optimal_matching(
    tight: NDArray[np.bool_],
    via_unreachable: NDArray[np.bool_],
    n_extra: int,
    busy: NDArray[np.bool_],
) -> bool:
    """Whether some matching covers every goal and every busy agent (see ``_Optimum``).

    By the Mendelsohn-Dulmage theorem one matching covering all goals and one covering all
    busy agents imply one covering both, so two sparse matchings decide it.
    """
    n_goals, n_agents = tight.shape
    rows, cols = np.nonzero(tight)
    if n_extra:
        extra_goals = np.flatnonzero(via_unreachable)
        rows = np.concatenate([rows, np.repeat(extra_goals, n_extra)])
        cols = np.concatenate([cols, n_agents + np.tile(np.arange(n_extra), extra_goals.size)])
    if _matching_size(rows, cols, shape=(n_goals, n_agents + n_extra)) < n_goals:
        return False
    busy_agents = np.flatnonzero(busy)
    if busy_agents.size == 0:
        return True
    agent_rows, goal_cols = np.nonzero(tight[:, busy_agents].T)
    return _matching_size(agent_rows, goal_cols, shape=(busy_agents.size, n_goals)) == (
        busy_agents.size
    )


def _optimal_matching(
    tight: NDArray[np.bool_],
    via_unreachable: NDArray[np.bool_],
    n_extra: int,
    busy: NDArray[np.bool_],
) -> NDArray[np.intp]:
    """One matching covering every goal and busy agent, as agent (or extra) per goal.

    Square graph: after the goals, one filler row per agent that may stay idle, linked to
    every agent that is not busy; a perfect matching then covers all goals, all extra
    columns and all busy agents (fillers cannot take those).
    """
    n_goals, n_agents = tight.shape
    n_fill = n_agents + n_extra - n_goals
    rows, cols = np.nonzero(tight)
    extra_goals = np.flatnonzero(via_unreachable)
    idle_ok = np.flatnonzero(~busy)
    rows = np.concatenate(
        [
            rows,
            np.repeat(extra_goals, n_extra),
            n_goals + np.repeat(np.arange(n_fill), idle_ok.size),
        ]
    )
    cols = np.concatenate(
        [
            cols,
            n_agents + np.tile(np.arange(n_extra), extra_goals.size),
            np.tile(idle_ok, n_fill),
        ]
    )
    size = n_agents + n_extra
    graph = csr_matrix((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(size, size))
    columns = maximum_bipartite_matching(graph, perm_type="column")[:n_goals]
    if np.any(columns < 0):  # pragma: no cover - guarded by _has_optimal_matching
        raise RuntimeError("no optimal matching within the makespan found")
    return np.where(columns < n_agents, columns, _UNREACHABLE).astype(np.intp)


def _smallest_makespan_within(cost: NDArray[np.float64], optimum: _Optimum) -> _Optimum:
    """Restrict ``optimum`` to its assignments of smallest makespan (finite part)."""
    real = np.flatnonzero(optimum.match >= 0)
    if real.size == 0:
        return optimum  # nothing finite is assigned in any optimal assignment
    current = cost[real, optimum.match[real]].max()
    values = np.unique(cost[optimum.tight])
    values = values[values <= current]

    def feasible(threshold: float) -> bool:
        return _has_optimal_matching(
            optimum.tight & (cost <= threshold),
            optimum.via_unreachable,
            optimum.n_extra,
            optimum.busy,
        )

    low, high = 0, values.size - 1  # the current assignment is feasible at `current`
    while low < high:
        middle = (low + high) // 2
        if feasible(float(values[middle])):
            high = middle
        else:
            low = middle + 1
    threshold = values[low]
    tight = optimum.tight & (cost <= threshold)
    match = optimum.match
    if current > threshold:
        match = _optimal_matching(tight, optimum.via_unreachable, optimum.n_extra, optimum.busy)
    return _Optimum(
        match=match,
        tight=tight,
        via_unreachable=optimum.via_unreachable,
        busy=optimum.busy,
        n_extra=optimum.n_extra,
    )


# --------------------------------------------------------------------------------------
# Step 4: the lexicographically smallest optimal assignment
# --------------------------------------------------------------------------------------


class _TieBreak:
    """Fix goals in order to the lowest-numbered agent some optimal assignment allows.

    State: ``match`` is an optimal assignment consistent with the goals fixed so far (agent
    per goal, or ``_UNREACHABLE`` for an extra column), ``holder`` its inverse and
    ``taken`` the agents already handed to fixed goals through an unreachable pair. Agents
    that no goal holds form the idle pool; a goal on an extra column receives its actual
    (unreachable) agent from the pool when it is fixed.

    Alternating paths run on a directed graph whose nodes are the goals plus two pools,
    ``IDLE`` (the idle agents) and ``EXTRA`` (the extra columns). An edge x -> y means x
    can take y's resource: goal r -> the goal holding agent a for a tight pair (r, a), or
    -> IDLE if a is idle; r -> EXTRA if r may take an unreachable agent; EXTRA -> each goal
    on an extra column; IDLE -> each goal holding an agent that may stay idle. Every node
    of a cycle taking its successor's resource gives another optimal assignment, and every
    optimal assignment with the same fixed goals is reached that way, so a pair can be
    used exactly when its ends share a strongly connected component.
    """

    def __init__(self, optimum: _Optimum, *, unreachable: NDArray[np.bool_]) -> None:
        self.n_goals, self.n_agents = optimum.tight.shape
        self.idle_node = self.n_goals
        self.extra_node = self.n_goals + 1
        self.unreachable = unreachable
        self.tight = optimum.tight
        self.via_unreachable = optimum.via_unreachable
        self.busy = optimum.busy
        self.edge_goal, self.edge_agent = np.nonzero(optimum.tight)
        self.first_edge = np.searchsorted(self.edge_goal, np.arange(self.n_goals + 1))
        self.match = optimum.match.copy()
        self.holder = np.full(self.n_agents, _NOBODY, dtype=np.intp)
        real = np.flatnonzero(self.match >= 0)
        self.holder[self.match[real]] = real
        self.fixed = np.zeros(self.n_goals, dtype=bool)
        self.taken = np.zeros(self.n_agents, dtype=bool)
        # Strong components of the last graph built, until the next move (see _fix).
        self.cached: NDArray[np.int32] | None = None

    def run(self) -> NDArray[np.intp]:
        result = np.empty(self.n_goals, dtype=np.intp)
        for goal in range(self.n_goals):
            result[goal] = self._fix(goal)
        return result

    # -- state helpers -----------------------------------------------------------------

    def _idle(self) -> NDArray[np.bool_]:
        return (self.holder == _NOBODY) & ~self.taken

    def _available(self, agents: NDArray[np.intp]) -> NDArray[np.bool_]:
        """Agents not handed out and not held by a fixed goal."""
        holder = self.holder[agents]
        held_fixed = np.where(holder >= 0, self.fixed[np.maximum(holder, 0)], False)
        return ~self.taken[agents] & ~held_fixed

    def _node_of(self, agents: NDArray[np.intp]) -> NDArray[np.intp]:
        holder = self.holder[agents]
        return np.where(holder >= 0, holder, self.idle_node)

    def _graph(self, excluded: NDArray[np.bool_]) -> csr_matrix:
        """The alternating-path graph among the goals not ``excluded`` (see the class)."""
        active = np.concatenate([~excluded, [True, True]])
        goals, agents = self.edge_goal, self.edge_agent
        targets = self._node_of(agents)
        keep = active[goals] & ~self.taken[agents] & (agents != self.match[goals]) & active[targets]
        live = np.flatnonzero(~excluded)
        on_extra = self.match[live] == _UNREACHABLE
        to_extra = live[~on_extra & self.via_unreachable[live]]
        from_extra = live[on_extra]
        holding = live[~on_extra]
        from_idle = holding[~self.busy[self.match[holding]]]
        sources = np.concatenate(
            [
                goals[keep],
                to_extra,
                np.full(from_extra.size, self.extra_node),
                np.full(from_idle.size, self.idle_node),
            ]
        )
        sinks = np.concatenate(
            [targets[keep], np.full(to_extra.size, self.extra_node), from_extra, from_idle]
        )
        size = self.n_goals + 2
        return csr_matrix(
            (np.ones(sources.size, dtype=np.int8), (sources, sinks)), shape=(size, size)
        )

    @staticmethod
    def _components(graph: csr_matrix) -> NDArray[np.int32]:
        return connected_components(graph, directed=True, connection="strong")[1]

    def _path(self, graph: csr_matrix, source: int, target: int) -> list[int]:
        _, predecessors = breadth_first_order(
            graph, source, directed=True, return_predecessors=True
        )
        path = [target]
        while path[-1] != source:
            if predecessors[path[-1]] < 0:  # pragma: no cover - callers test components
                raise RuntimeError("no alternating path between the chosen nodes")
            path.append(int(predecessors[path[-1]]))
        return path[::-1]

    def _rotate(self, path: list[int], first: int) -> None:
        """Each node on ``path`` takes its successor's resource; the last takes ``first``.

        A resource is an agent index or ``_UNREACHABLE`` (an extra column). Taking from
        IDLE means taking the lowest-numbered idle agent the taker's tight pairs allow;
        IDLE or EXTRA taking something returns it to that pool.
        """
        self.cached = None
        idle = self._idle()
        received: list[tuple[int, int]] = []
        for taker, giver in itertools.pairwise(path):
            if giver == self.idle_node:
                allowed = self.edge_agent[self.first_edge[taker] : self.first_edge[taker + 1]]
                resource = int(allowed[idle[allowed]][0])
            elif giver == self.extra_node:
                resource = _UNREACHABLE
            else:
                resource = int(self.match[giver])
            received.append((taker, resource))
        received.append((path[-1], first))
        goals = [(node, resource) for node, resource in received if node < self.n_goals]
        for node, _ in goals:
            if self.match[node] >= 0:
                self.holder[self.match[node]] = _NOBODY
        for node, resource in goals:
            self.match[node] = resource
            if resource >= 0:
                self.holder[resource] = node

    def _snapshot(self) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.int32] | None]:
        return self.match.copy(), self.holder.copy(), self.cached

    def _restore(
        self, saved: tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.int32] | None]
    ) -> None:
        self.match, self.holder, self.cached = saved

    # -- one goal ----------------------------------------------------------------------

    def _fix(self, goal: int) -> int:
        """Give ``goal`` the lowest-numbered agent an optimal assignment allows; fix it."""
        on_extra = self.match[goal] == _UNREACHABLE
        if on_extra:
            # Any idle agent completes a goal on an extra column: an idle agent it could
            # reach would have made the finite part larger than its maximum.
            current = int(np.flatnonzero(self._idle() & self.unreachable[goal])[0])
        else:
            current = int(self.match[goal])
        # Lower-numbered agents through a tight pair (the goal then leaves or stays off
        # the extra columns) or through an unreachable pair (the goal takes an extra
        # column, and that agent must be freed). The two sets are disjoint.
        lower = self.edge_agent[self.first_edge[goal] : self.first_edge[goal + 1]]
        lower = lower[lower < current]
        lower = lower[self._available(lower)]
        unreached = np.empty(0, dtype=np.intp)
        if self.via_unreachable[goal]:
            head = np.arange(current)
            unreached = head[self.unreachable[goal, :current] & ~self.busy[:current]]
            unreached = unreached[self._available(unreached)]
        if lower.size == 0 and unreached.size == 0:
            return self._commit(goal, current)
        swapped = self._swap_directly(goal, lower, unreached)
        if swapped is not None:
            return self._commit(goal, swapped)

        # Components of an earlier graph, if nothing moved since, are a cheap necessary
        # test: fixing goals only removes nodes and edges, so components only split.
        if self.cached is not None:
            cached = self.cached
            lower = lower[cached[self._node_of(lower)] == cached[goal]]
            if on_extra:
                holder = self.holder[unreached]
                keep = (holder >= 0) & (cached[np.maximum(holder, 0)] == cached[self.idle_node])
                unreached = unreached[keep]
            elif cached[goal] != cached[self.extra_node]:
                unreached = unreached[:0]
            if lower.size == 0 and unreached.size == 0:
                return self._commit(goal, current)

        best = current
        graph = self._graph(self.fixed)
        components = self._components(graph)
        self.cached = components
        if lower.size:
            nodes = self._node_of(lower)
            usable = np.flatnonzero(components[nodes] == components[goal])
            if usable.size:
                best = int(lower[usable[0]])
        unreached = unreached[unreached < best]
        if unreached.size:
            chosen = self._via_unreachable(goal, unreached, graph, components)
            if chosen is not None:
                return self._commit(goal, chosen)
        if best != current:
            source = int(self._node_of(np.array([best]))[0])
            self._rotate(self._path(graph, source, goal), best)
        return self._commit(goal, best)

    def _swap_directly(
        self, goal: int, lower: NDArray[np.intp], unreached: NDArray[np.intp]
    ) -> int | None:
        """Give ``goal`` the lowest candidate by a two-goal exchange if one works, else None.

        Only the lowest candidate may be taken this way (it is then the answer); heavily
        tied inputs, where a graph search per goal would be costly, mostly end here.
        """
        via_tight = lower.size > 0 and (unreached.size == 0 or lower[0] < unreached[0])
        agent = int(lower[0] if via_tight else unreached[0])
        holder = int(self.holder[agent])
        resource = int(self.match[goal])
        if via_tight:
            if holder == _NOBODY:
                # The goal's own agent may go idle instead.
                path = [self.idle_node, goal] if resource >= 0 and not self.busy[resource] else None
            elif resource >= 0:
                path = [holder, goal] if self.tight[holder, resource] else None
            else:
                # The holder takes the goal's extra column.
                path = [holder, self.extra_node, goal] if self.via_unreachable[holder] else None
        elif resource == _UNREACHABLE and holder != _NOBODY:
            # The holder moves to an idle agent, freeing this one for the goal.
            allowed = self.edge_agent[self.first_edge[holder] : self.first_edge[holder + 1]]
            path = [holder, self.idle_node] if self._idle()[allowed].any() else None
        else:
            path = None
        if path is None:
            return None
        self._rotate(path, agent)
        return agent

    def _via_unreachable(
        self,
        goal: int,
        candidates: NDArray[np.intp],
        graph: csr_matrix,
        components: NDArray[np.int32],
    ) -> int | None:
        """Try to give ``goal`` the first freeable agent among ``candidates`` through an
        unreachable pair; on failure leave the state as it was and return None."""
        saved = self._snapshot()
        if self.match[goal] >= 0:
            if components[goal] != components[self.extra_node]:
                return None
            self._rotate(self._path(graph, self.extra_node, goal), _UNREACHABLE)
        excluded = self.fixed.copy()
        excluded[goal] = True
        graph = self._graph(excluded)
        components = self._components(graph)
        idle = self._idle()[candidates]
        holder = self.holder[candidates]
        freeable = idle | (
            (holder >= 0) & (components[np.maximum(holder, 0)] == components[self.idle_node])
        )
        usable = np.flatnonzero(freeable)
        if usable.size == 0:
            self._restore(saved)
            return None
        agent = int(candidates[usable[0]])
        if not idle[usable[0]]:
            self._rotate(self._path(graph, int(self.holder[agent]), self.idle_node), agent)
        return agent

    def _commit(self, goal: int, agent: int) -> int:
        if self.match[goal] == _UNREACHABLE:
            self.taken[agent] = True
        self.fixed[goal] = True
        return agent
