"""Goal assignment (sdql.multiagent.assign) against brute force and an independent solver.

Both references apply the documented rule: fewer unreachable (infinite) pairs first, then
the objective's primary and secondary criteria on the finite times, then the
lexicographically smallest ``goal_to_agent``. The random cases use integer or half-integer
times, so every sum is exact and ties are real ties, or continuous times, where ties have
probability zero.
"""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from sdql.multiagent import Assignment, assign

OBJECTIVES = ("makespan", "sum")


# --------------------------------------------------------------------------------------
# References
# --------------------------------------------------------------------------------------


@functools.cache
def _injections(n_agents: int, n_goals: int) -> np.ndarray:
    """Every injective goal -> agent map, one row each, in lexicographic order."""
    return np.array(list(itertools.permutations(range(n_agents), n_goals)), dtype=np.intp)


def brute_force(times: np.ndarray, objective: str) -> tuple[int, ...]:
    """The rule applied to every assignment (itertools.permutations over agents)."""
    n_agents, n_goals = times.shape
    if n_goals == 0:
        return ()
    maps = _injections(n_agents, n_goals)
    values = times[maps, np.arange(n_goals)]
    unreachable = ~np.isfinite(values)
    finite = np.where(unreachable, 0.0, values)  # times are >= 0, so 0 leaves max alone
    largest, total = finite.max(axis=1), finite.sum(axis=1)
    primary, secondary = (largest, total) if objective == "makespan" else (total, largest)
    # np.lexsort sorts by its last key first.
    keys = [maps[:, goal] for goal in reversed(range(n_goals))]
    keys += [secondary, primary, unreachable.sum(axis=1)]
    return tuple(int(a) for a in maps[np.lexsort(keys)[0]])


def _best_count_and_sum(times: np.ndarray, threshold: float) -> tuple[int, int] | None:
    """Fewest unreachable pairs, then least finite sum, using finite pairs <= threshold.

    For integer times only: unreachable pairs cost more than all finite times together,
    so one linear_sum_assignment solves the two-level problem exactly.
    """
    n_goals = times.shape[1]
    if n_goals == 0:
        return (0, 0)
    finite = np.isfinite(times)
    big = 1 + int(times[finite].sum()) if finite.any() else 1
    cost = np.where(finite, np.where(times <= threshold, times, np.inf), big).T
    try:
        rows, cols = linear_sum_assignment(cost)
    except ValueError:  # no complete assignment within the threshold
        return None
    total = int(cost[rows, cols].sum())
    return total // big, total % big


def greedy_reference(times: np.ndarray, objective: str) -> tuple[int, ...]:
    """The rule by re-solving: fix goals in order to the first agent that keeps the optimum.

    Independent of the module's machinery (no duals, no alternating paths); quadratic in
    the number of re-solves, so for moderate sizes only.
    """
    n_agents, n_goals = times.shape
    finite = np.isfinite(times)
    # -1 stands for "no finite pair at all", the only option when nothing is reachable.
    thresholds = [-1.0, *sorted(set(times[finite].tolist()))]
    n_unreached, best_sum = _best_count_and_sum(times, math.inf)
    if objective == "makespan":
        for limit in thresholds:
            found = _best_count_and_sum(times, limit)
            if found is not None and found[0] == n_unreached:
                best_sum = found[1]
                break
    else:
        for limit in thresholds:
            if _best_count_and_sum(times, limit) == (n_unreached, best_sum):
                break
    # Whatever the objective, the optimum is now: n_unreached unreachable pairs, finite
    # pairs <= limit, finite sum best_sum.
    used: list[int] = []
    count, total = 0, 0
    for goal in range(n_goals):
        for agent in range(n_agents):
            if agent in used:
                continue
            value = times[agent, goal]
            if math.isfinite(value) and value > limit:
                continue
            count_with = count + (0 if math.isfinite(value) else 1)
            total_with = total + (int(value) if math.isfinite(value) else 0)
            rest_agents = [a for a in range(n_agents) if a not in used and a != agent]
            rest = times[np.ix_(rest_agents, range(goal + 1, n_goals))]
            if _best_count_and_sum(rest, limit) == (
                n_unreached - count_with,
                best_sum - total_with,
            ):
                used.append(agent)
                count, total = count_with, total_with
                break
        else:  # pragma: no cover - the optimum always extends
            raise AssertionError("no agent keeps the optimum")
    return tuple(used)


def _random_times(rng: np.random.Generator, *, max_agents: int, max_goals: int) -> np.ndarray:
    """Rectangular times with deliberate ties and infinities."""
    n_agents = int(rng.integers(1, max_agents + 1))
    n_goals = int(rng.integers(0, min(n_agents, max_goals) + 1))
    kind = rng.integers(4)
    shape = (n_agents, n_goals)
    if kind == 0:  # very few distinct values: ties everywhere
        times = rng.integers(0, 3, shape).astype(float)
    elif kind == 1:
        times = rng.integers(0, 8, shape).astype(float)
    elif kind == 2:  # halves keep sums exact
        times = rng.integers(0, 6, shape) * 0.5
    else:
        times = rng.uniform(0.0, 10.0, shape)
    times[rng.random(shape) < rng.choice([0.0, 0.0, 0.1, 0.3, 0.6, 1.0])] = np.inf
    if n_goals and rng.random() < 0.1:  # a goal nobody reaches
        times[:, rng.integers(n_goals)] = np.inf
    if rng.random() < 0.1:  # an agent that reaches nothing
        times[rng.integers(n_agents), :] = np.inf
    return times


def _check_consistent(result: Assignment, times: np.ndarray) -> None:
    n_agents, n_goals = times.shape
    agents = result.goal_to_agent
    assert len(agents) == n_goals and len(set(agents)) == n_goals
    assert all(0 <= a < n_agents for a in agents)
    assert result.idle == tuple(sorted(set(range(n_agents)) - set(agents)))
    assigned = [times[a, g] for g, a in enumerate(agents)]
    assert result.makespan == (max(assigned) if assigned else 0.0)
    assert result.total == pytest.approx(math.fsum(assigned) if assigned else 0.0, rel=1e-12)


# --------------------------------------------------------------------------------------
# Exactness
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_equals_brute_force_on_random_cases(objective: str) -> None:
    rng = np.random.default_rng(20240 + len(objective))
    for _ in range(1200):
        times = _random_times(rng, max_agents=7, max_goals=6)
        result = assign(times, objective)
        assert result.goal_to_agent == brute_force(times, objective), times.tolist()
        assert result.objective == objective
        _check_consistent(result, times)


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_equals_greedy_reference_beyond_brute_force(objective: str) -> None:
    # Longer alternating cycles, more ties: sizes brute force cannot reach.
    rng = np.random.default_rng(7 + len(objective))
    for _ in range(150):
        times = _random_times(rng, max_agents=20, max_goals=15)
        times[np.isfinite(times)] = np.round(times[np.isfinite(times)])  # integers only
        assert assign(times, objective).goal_to_agent == greedy_reference(times, objective), (
            times.tolist()
        )


def _bottleneck_by_scan(times: np.ndarray) -> float:
    for value in np.unique(times):
        graph = csr_matrix((times <= value).T)
        if np.all(maximum_bipartite_matching(graph, perm_type="column") >= 0):
            return float(value)
    raise AssertionError("unreachable")  # pragma: no cover


def test_optimal_values_at_moderate_size() -> None:
    rng = np.random.default_rng(3)
    times = rng.uniform(1.0, 50.0, (120, 80))
    rows, cols = linear_sum_assignment(times)
    best_sum = times[rows, cols].sum()
    bottleneck = _bottleneck_by_scan(times)
    restricted = np.where(times <= bottleneck, times, np.inf)
    rows, cols = linear_sum_assignment(restricted)

    by_makespan, by_sum = assign(times, "makespan"), assign(times, "sum")
    assert by_makespan.makespan == bottleneck
    assert by_makespan.total == pytest.approx(restricted[rows, cols].sum(), rel=1e-12)
    assert by_sum.total == pytest.approx(best_sum, rel=1e-12)
    assert by_sum.makespan >= bottleneck


def test_heavy_ties_at_scale_take_the_lowest_agents() -> None:
    # Agent a needs (n - a) s for every goal: the 200 fastest agents are optimal in any
    # order, and the tie-break puts them in increasing order.
    n_agents, n_goals = 300, 200
    slowest_first = np.repeat(np.arange(n_agents, 0, -1.0)[:, None], n_goals, axis=1)
    expected = tuple(range(n_agents - n_goals, n_agents))
    for objective in OBJECTIVES:
        assert assign(slowest_first, objective).goal_to_agent == expected
        assert assign(np.zeros((n_agents, n_goals)), objective).goal_to_agent == tuple(
            range(n_goals)
        )


# --------------------------------------------------------------------------------------
# The dissertation's example and the documented rules
# --------------------------------------------------------------------------------------


def _sim1_times() -> np.ndarray:
    """Homogeneous Sim 1 (NOTES.md item 5): straight-line distances, agents × goals."""
    agents = np.array([[-5.0, -5.0], [0.0, 4.0], [4.0, -6.0]])  # A1, A2, A3
    goals = np.array([[0.0, 0.0], [3.0, 6.0], [-5.0, 8.0]])  # G1, G2, G3
    return np.linalg.norm(agents[:, None, :] - goals[None, :, :], axis=2)


def test_sim1_sum_gives_the_dissertations_assignment() -> None:
    result = assign(_sim1_times(), "sum")
    assert result.goal_to_agent == (2, 1, 0)  # G1:A3, G2:A2, G3:A1
    assert result.total == pytest.approx(math.sqrt(52) + math.sqrt(13) + 13.0)
    assert round(result.total, 1) == 23.8
    assert result.makespan == 13.0
    assert result.idle == ()


def test_sim1_makespan_gives_a_smaller_maximum() -> None:
    result = assign(_sim1_times())  # "makespan" is the default
    assert result.objective == "makespan"
    assert result.goal_to_agent == (0, 2, 1)  # G1:A1, G2:A3, G3:A2
    assert result.makespan == pytest.approx(math.sqrt(145))
    assert round(result.makespan, 1) == 12.0
    assert result.total == pytest.approx(math.sqrt(50) + math.sqrt(145) + math.sqrt(41))


def test_surplus_agents_stay_idle() -> None:
    times = np.array([[20.0, 20.0], [0.0, 6.0], [20.0, 20.0], [6.0, 10.0], [20.0, 20.0]])
    by_sum, by_makespan = assign(times, "sum"), assign(times, "makespan")
    assert by_sum.goal_to_agent == (1, 3) and (by_sum.total, by_sum.makespan) == (10.0, 10.0)
    assert by_makespan.goal_to_agent == (3, 1)
    assert (by_makespan.total, by_makespan.makespan) == (12.0, 6.0)
    assert by_sum.idle == by_makespan.idle == (0, 2, 4)
    # A tie in both criteria: (1, 4) and (4, 3) both give makespan 1 and sum 1.5.
    tied = np.array([[9.0, 9.0], [1.0, 5.0], [9.0, 9.0], [5.0, 1.0], [0.5, 0.5]])
    assert assign(tied).goal_to_agent == assign(tied, "sum").goal_to_agent == (1, 4)
    assert assign(tied).idle == (0, 2, 3)


def test_ties_go_to_the_lexicographically_smallest_assignment() -> None:
    # Every assignment costs the same: goal 0 gets agent 0, goal 1 agent 1, ...
    for objective in OBJECTIVES:
        assert assign(np.ones((4, 3)), objective).goal_to_agent == (0, 1, 2)
    # Two makespan-and-sum-optimal assignments; the smaller tuple wins.
    times = np.array([[2.0, 1.0], [1.0, 2.0], [1.0, 2.0]])
    assert assign(times).goal_to_agent == (1, 0)


def test_zero_goals_give_an_empty_assignment() -> None:
    result = assign(np.zeros((3, 0)))
    assert result == Assignment((), 0.0, 0.0, (0, 1, 2), "makespan")
    assert assign(np.zeros((0, 0)), "sum") == Assignment((), 0.0, 0.0, (), "sum")


def test_fewer_unreachable_pairs_come_first() -> None:
    inf = math.inf
    # Goal 1 is reachable only by agent 1, slowly: reaching it beats a makespan of 1.
    times = np.array([[5.0, inf], [inf, 50.0], [1.0, inf]])
    for objective in OBJECTIVES:
        result = assign(times, objective)
        assert result.goal_to_agent == (2, 1)
        assert result.makespan == 50.0


def test_unreachable_goals_still_get_an_agent() -> None:
    inf = math.inf
    times = np.array([[inf, 3.0, inf], [inf, 1.0, inf], [inf, 2.0, inf], [inf, inf, inf]])
    for objective in OBJECTIVES:
        result = assign(times, objective)
        # Goal 1 gets its fastest agent; the unreachable goals the lowest agents left.
        assert result.goal_to_agent == (0, 1, 2)
        assert result.makespan == inf and result.total == inf
        assert result.idle == (3,)
    everything_unreachable = np.full((3, 2), inf)
    assert assign(everything_unreachable).goal_to_agent == (0, 1)


def test_same_input_same_output() -> None:
    rng = np.random.default_rng(11)
    times = rng.integers(0, 3, (40, 30)).astype(float)
    times[rng.random(times.shape) < 0.2] = np.inf
    for objective in OBJECTIVES:
        first = assign(times, objective)
        assert assign(times.tolist(), objective) == first
        assert assign(np.asfortranarray(times), objective) == first
        assert assign(times.astype(np.float32), objective) == first  # integers convert exactly
        assert assign(times * 2.0**-20, objective).goal_to_agent == first.goal_to_agent


# --------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------


def test_more_goals_than_agents_names_both_counts() -> None:
    with pytest.raises(ValueError, match="3 goals but only 2 agents"):
        assign(np.ones((2, 3)))
    with pytest.raises(ValueError, match="1 goal but only 0 agents"):
        assign(np.ones((0, 1)))


@pytest.mark.parametrize(
    "times",
    [
        [[1.0, math.nan]],
        [[1.0], [-0.5]],
        [[-math.inf]],
        [1.0, 2.0],
        [[[1.0]]],
        3.0,
        [[1.0, 2.0], [3.0]],
        [["fast"]],
        [[True, False]],
        [[None]],
    ],
    ids=["nan", "negative", "-inf", "1-D", "3-D", "scalar", "ragged", "text", "bool", "none"],
)
def test_bad_times_raise_naming_times(times: object) -> None:
    with pytest.raises(ValueError, match=r"^times "):
        assign(times)  # type: ignore[arg-type]


def test_unknown_objective_names_objective() -> None:
    with pytest.raises(ValueError, match=r"^objective must be one of 'makespan', 'sum'"):
        assign([[1.0]], "max")


# --------------------------------------------------------------------------------------
# Properties
# --------------------------------------------------------------------------------------


@st.composite
def _times_matrices(draw: st.DrawFn) -> np.ndarray:
    n_agents = draw(st.integers(1, 8))
    n_goals = draw(st.integers(0, n_agents))
    element = st.one_of(
        st.floats(0.0, 100.0, allow_nan=False, allow_infinity=False),
        st.sampled_from([0.0, 1.0, 2.0, math.inf]),
    )
    return draw(hnp.arrays(np.float64, (n_agents, n_goals), elements=element))


@settings(max_examples=300, deadline=None)
@given(_times_matrices())
def test_each_objective_wins_on_its_own_criterion(times: np.ndarray) -> None:
    by_makespan, by_sum = assign(times, "makespan"), assign(times, "sum")
    _check_consistent(by_makespan, times)
    _check_consistent(by_sum, times)
    slack = 1e-9 * max(
        1.0, times.shape[1] * float(np.max(times, initial=0.0, where=np.isfinite(times)))
    )
    assert by_makespan.makespan <= by_sum.makespan
    assert by_sum.total <= by_makespan.total + slack
