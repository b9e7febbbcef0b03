"""The compiled pursuit prediction equals simulate's, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdql.multiagent.layers.pursuit_times import pursuit_times
from sdql.multiagent.simulate import _goal_task, pursuit, simulate
from sdql.systems import SpeedHeadingRobotParams
from sdql.tasks.navigation import _GX, _GY

PLANTS = {
    "order1": SpeedHeadingRobotParams(1.0, 1.0, 1, 0.2),
    "order2_fast": SpeedHeadingRobotParams(2.0, 1.0, 2, omega_heading=6.0, zeta_heading=0.8),
    "order2_slow": SpeedHeadingRobotParams(0.5, 1.0, 2, omega_heading=10.0, zeta_heading=1.2),
}

# Pairs that end in a particular way, appended to the random ones: a start inside the
# box (stopped or arrived at the first sample), one that leaves the arena for every
# plant (it starts at the east wall and turns out through it toward a goal to the north).
INSIDE = ((3.2, -4.5, 120.0), (3.0, -4.0))
LEAVES = ((9.9, -5.0, 0.0), (9.5, 5.0))


def random_pairs(seed: int, n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    starts = np.column_stack(
        [rng.uniform(-9.5, 9.5, n), rng.uniform(-9.5, 9.5, n), rng.uniform(-180.0, 180.0, n)]
    )
    goals = rng.uniform(-9.0, 9.0, (n, 2))
    starts = np.vstack([starts, INSIDE[0], LEAVES[0]])
    goals = np.vstack([goals, INSIDE[1], LEAVES[1]])
    return starts, goals


def simulated(plant, starts, goals, sample_time, stop, time_limit=30.0):
    out = []
    for start, goal in zip(starts, goals, strict=True):
        g = (float(goal[0]), float(goal[1]))
        trajectory = simulate(
            plant,
            (float(start[0]), float(start[1]), float(start[2])),
            g,
            sample_time,
            pursuit(g),
            time_limit,
            1.0,
            10.0,
            stop_at_arrival=True,
            stop=stop,
        )
        out.append(trajectory.time_to_goal)
    return np.array(out)


@pytest.mark.parametrize("sample_time", [0.1, 0.03])
@pytest.mark.parametrize("stop", ["entry", "inside"])
@pytest.mark.parametrize("name", sorted(PLANTS))
def test_equals_simulate_bit_for_bit(name, stop, sample_time):
    plant = PLANTS[name]
    seed = sorted(PLANTS).index(name) * 4 + ["entry", "inside"].index(stop) * 2
    starts, goals = random_pairs(seed + (sample_time == 0.03))
    expected = simulated(plant, starts, goals, sample_time, stop)
    got = pursuit_times(plant, starts, goals, sample_time, stop=stop)
    assert got.shape == (len(starts),)
    assert got.dtype == np.float64
    # == holds for inf too; the list shows the pairs that differ, if any.
    assert [i for i in range(len(got)) if not got[i] == expected[i]] == []
    assert math.isinf(got[-1])  # LEAVES
    assert got[-2] == sample_time  # INSIDE
    assert np.isfinite(got).sum() > len(got) // 2


@pytest.mark.parametrize("stop", ["entry", "inside"])
def test_leaving_the_arena_and_the_time_limit_give_inf(stop):
    plant = PLANTS["order2_fast"]
    start, goal = LEAVES
    trajectory = simulate(plant, start, goal, 0.1, pursuit(goal), stop_at_arrival=True, stop=stop)
    assert trajectory.left_arena
    # Far apart with 2 s to go: no pair arrives, and the sample count matches simulate's.
    starts = np.array([[-9.0, -9.0, 0.0], [9.0, -9.0, 90.0], [-7.5, 8.0, -45.0], LEAVES[0]])
    goals = np.array([[9.0, 9.0], [-9.0, 9.0], [7.0, -8.0], LEAVES[1]])
    expected = simulated(plant, starts, goals, 0.1, stop, time_limit=2.0)
    got = pursuit_times(plant, starts, goals, 0.1, time_limit=2.0, stop=stop)
    assert np.isinf(expected).all()
    assert np.isinf(got).all()
    # A limit just long enough for the nearest pair gives its exact time again.
    near = np.array([[0.0, 0.0, 0.0]]), np.array([[3.0, 0.0]])
    limit = float(simulated(plant, *near, 0.1, stop)[0])
    assert pursuit_times(plant, *near, 0.1, time_limit=limit, stop=stop)[0] == limit
    assert math.isinf(pursuit_times(plant, *near, 0.1, time_limit=limit - 0.1, stop=stop)[0])


def test_the_goal_entries_are_the_only_ones_a_goal_changes():
    plant = PLANTS["order1"]
    base = _goal_task(plant, (1.0, 2.0), 1.0, 10.0, 30.0).as_array()
    other = _goal_task(plant, (-7.25, 4.5), 1.0, 10.0, 30.0).as_array()
    base[_GX], base[_GY] = -7.25, 4.5
    assert np.array_equal(base, other)


def test_pairs_not_a_cross_product_and_no_pairs():
    plant = PLANTS["order1"]
    starts, goals = random_pairs(99, n=6)
    whole = pursuit_times(plant, starts, goals, 0.1)
    parts = [pursuit_times(plant, starts[i : i + 1], goals[i : i + 1], 0.1)[0] for i in range(8)]
    assert whole.tolist() == parts
    assert pursuit_times(plant, np.empty((0, 3)), np.empty((0, 2)), 0.1).shape == (0,)


def test_bad_arguments_are_refused_in_one_line():
    plant = PLANTS["order1"]
    starts, goals = random_pairs(1, n=4)
    with pytest.raises(ValueError, match="stop must be one of 'entry', 'inside', got 'rest'"):
        pursuit_times(plant, starts, goals, 0.1, stop="rest")
    with pytest.raises(ValueError, match=r"goals must have shape \(6, 2\), got \(5, 2\)"):
        pursuit_times(plant, starts, goals[:5], 0.1)
    with pytest.raises(ValueError, match=r"starts must have shape \(n, 3\), got \(6, 2\)"):
        pursuit_times(plant, starts[:, :2], goals, 0.1)
    with pytest.raises(ValueError, match=r"goals must have shape \(6, 2\), got \(12,\)"):
        pursuit_times(plant, starts, goals.ravel(), 0.1)
    with pytest.raises(ValueError, match="starts must be finite"):
        pursuit_times(plant, np.where(starts == starts[0, 0], np.nan, starts), goals, 0.1)
    with pytest.raises(ValueError, match=r"goals\[2\] must lie inside the arena"):
        pursuit_times(plant, starts, np.where(goals == goals[2, 1], 11.0, goals), 0.1)
    with pytest.raises(ValueError, match="sample_time must be > 0"):
        pursuit_times(plant, starts, goals, 0.0)
    with pytest.raises(ValueError, match=r"task\.max_time must be > 0"):
        pursuit_times(plant, starts, goals, 0.1, time_limit=-1.0)
    with pytest.raises(ValueError, match="plant must be a SpeedHeadingRobotParams"):
        pursuit_times(object(), starts, goals, 0.1)  # type: ignore[arg-type]
