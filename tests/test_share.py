"""T in the k-NN state (``sdql.share = "knn"``) and the return R of the V_T update.

Covers: with k = 1 sharing is the per-T table bit for bit; with k > 1 a TD update made
at one candidate moves the estimate at its neighbour; the joint lookup against brute
force; determinism, save/load and resume with sharing, in the compiled loop and the
Gymnasium loop; the three returns R of Eq. 3.1 replayed from the curves; bad values
refused with one line.
"""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
from _refusal import assert_refused, nothing_written, run_cli

import sdql  # noqa: F401 - registers the environments
from sdql.learn import SDQL, GymSDQL, QGrid
from sdql.learn.records import Curves
from sdql.systems import CartPoleParams, PlanarRobotParams
from sdql.tasks import BalanceTask, PlanarGoalTask

PLANAR = PlanarRobotParams(tau=0.01)
TASK = PlanarGoalTask(step=5.0, goal=(0.0, 0.0))
GRID = QGrid((-10.0, -10.0), (10.0, 10.0), (5, 5))
TIMES = (0.05, 0.1, 0.2)


def planar(k: int = 1, share: str = "none", **kwargs) -> SDQL:
    grid = QGrid(GRID.low, GRID.high, GRID.bins, k)
    options = {"sample_times": TIMES, "gamma": 0.99, "seed": 3, "epsilon_sample_time": 0.5}
    options.update(kwargs)
    return SDQL(PLANAR, TASK, grid, share=share, **options)


def learned(learner: SDQL) -> dict[str, np.ndarray]:
    return {k: v for k, v in learner.state_arrays().items() if k != "wall_time_s"}


def assert_same(a: SDQL, b: SDQL) -> None:
    sa, sb = learned(a), learned(b)
    assert sa.keys() == sb.keys()
    for key in sa:
        assert np.array_equal(sa[key], sb[key]), key


def test_with_k_1_sharing_is_the_per_t_table_bit_for_bit():
    assert_same(planar(1, "knn").learn(600), planar(1, "none").learn(600))
    env = gym.make("sdql/PlanarRobot-v0", params=PLANAR, task=TASK)
    a = GymSDQL(env, GRID, sample_times=TIMES, seed=3, share="knn").learn(60)
    env = gym.make("sdql/PlanarRobot-v0", params=PLANAR, task=TASK)
    b = GymSDQL(env, GRID, sample_times=TIMES, seed=3).learn(60)
    assert np.array_equal(a.q_table_, b.q_table_)


def one_episode_at(learner: SDQL, candidate: int) -> None:
    curves = Curves(*(np.zeros(1, dtype=d) for d in (np.int64, float, np.int64, np.int64)))
    learner._run_episodes(0, 1, curves, candidate)


def test_with_k_above_1_an_update_at_one_t_moves_its_neighbour():
    # w_T ten gaps wide: the same grid point at the next T is 0.1 away, nearer than most
    # other grid points at this T, so the second neighbour is often across T (and never
    # two candidates away, while the next one is nearer).
    shared = planar(2, "knn", sample_time_width=0.5)
    own = planar(2, "none")
    for learner in (shared, own):
        one_episode_at(learner, 0)
    assert np.any(own.q_table_[0] != 0) and not np.any(own.q_table_[1:] != 0)
    assert np.any(shared.q_table_[1] != 0)  # the neighbour T learned from T = 0.05's episode
    assert not np.any(shared.q_table_[2] != 0)  # two gaps away: never among the 2 nearest
    # And the estimate at T = 0.1 moved, for a state the episode visited.
    rows = shared.q_table_.reshape(-1, TASK.n_actions)
    visited = np.flatnonzero(np.any(shared.q_table_[0] != 0, axis=1))[0]
    obs = GRID.points()[visited]
    assert np.any(rows[shared.rows(obs, 1)].mean(axis=0) != 0)
    own_rows = own.q_table_.reshape(-1, TASK.n_actions)
    assert not np.any(own_rows[own.rows(obs, 1)].mean(axis=0) != 0)


@pytest.mark.parametrize(("k", "width"), [(2, 0.05), (3, 0.005), (4, 0.02), (6, 0.1)])
def test_the_joint_lookup_is_the_brute_force_k_nearest(k, width):
    learner = planar(k, "knn", sample_time_width=width)
    points = GRID.points()
    spacing = (np.asarray(GRID.high) - np.asarray(GRID.low)) / (np.asarray(GRID.bins) - 1)
    draws = np.random.default_rng(k)
    for _ in range(40):
        obs = draws.uniform(-11.0, 11.0, size=2)
        i_t = int(draws.integers(len(TIMES)))
        obs_d2 = (((np.clip(obs, -10, 10) - points) / spacing) ** 2).sum(axis=1)
        pairs = [
            ((obs_d2[g] + ((TIMES[j] - TIMES[i_t]) / width) ** 2), j * len(points) + g)
            for j, g in itertools.product(range(len(TIMES)), range(len(points)))
        ]
        want = [flat for _, flat in sorted(pairs)[:k]]
        # Positions outside the grid are looked up at its edge, as the loop does.
        got = learner.rows(np.clip(obs, -10, 10), i_t)
        assert sorted(got.tolist()) == sorted(want)


def test_sharing_is_deterministic_and_resumes_exactly(tmp_path):
    whole = planar(3, "knn").learn(500)
    part = planar(3, "knn").learn(200)
    part.save(tmp_path / "shared.npz")
    loaded = SDQL.load(tmp_path / "shared.npz")
    assert loaded.share == "knn" and loaded.sample_time_width is None
    loaded.learn(300)
    assert_same(loaded, whole)
    assert_same(planar(3, "knn").learn(500), whole)
    # Its evaluation reads the whole table (the neighbours of another T act too).
    assert whole.evaluate(50).n == 50


@pytest.mark.parametrize("kind", ["average", "total", "per_second"])
def test_the_v_t_update_uses_the_return_asked_for(kind):
    learner = SDQL(
        CartPoleParams(),
        BalanceTask(),
        QGrid((-10.0, -0.21, -0.5), (10.0, 0.21, 0.5), (3, 7, 7)),
        sample_times=(0.02, 0.05),
        seed=2,
        value_return=kind,
    ).learn(300)
    c = learner.curves_
    times = np.asarray(learner.sample_times)
    v = np.zeros(2)
    for i_t, average, steps in zip(
        c["sample_time_index"], c["average_reward"], c["steps"], strict=True
    ):
        total = average * steps
        r = {"average": average, "total": total, "per_second": total / (steps * times[i_t])}[kind]
        v[i_t] += learner.alpha * (r - v[i_t])
    assert np.allclose(v, learner.v_sample_time_, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    ("override", "needles"),
    [
        ("sdql.share=tree", ("sdql.share", "one of 'none', 'knn'")),
        ("sdql.sample_time_width=0", ("sdql.sample_time_width", "> 0")),
        ("sdql.sample_time_width=-0.01", ("sdql.sample_time_width", "> 0")),
        (
            "sdql.value_return=median",
            ("sdql.value_return", "one of 'average', 'total', 'per_second'"),
        ),
    ],
)
def test_bad_share_and_return_settings_are_refused(tmp_path, override, needles):
    argv = ["train", "planar-robot-coarse", "--set", override, "--out", str(tmp_path / "r")]
    with nothing_written(tmp_path):
        assert_refused(*run_cli(argv), *needles)
