"""Learners: Q-learning and SDQL (Alg. 2.1, 3.1), the k-NN Q table, ε-greedy, f(T).

Covers learning a trivial planar-robot task; SDQL's choice of T on a pendulum whose
workable sample times are measured here; seeding, chunking and save/load
reproducibility; the k-NN lookup, estimate and update against brute force; ε-greedy
and the ε schedules; the f(T) shapes and forms; the Wilson interval; and the V_T
update of Eq. 3.1 replayed from the learning curves.

The compiled training loop takes seconds to compile per (plant, task) pair, so the
file uses only two: the planar robot and the cart-pole.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sdql.learn import SDQL, EpsilonSchedule, QGrid, kernels, qtable, wilson_interval
from sdql.learn import rng as sdql_rng
from sdql.learn.evaluation import Evaluation
from sdql.systems import CartPoleParams, PlanarRobotParams
from sdql.tasks import BalanceTask, PlanarGoalTask, f_of_t
from sdql.tasks.shaping import SHAPINGS, form_code, shaped_reward, shaping_code

Z95 = 1.959963984540054

# The planar robot of §2.4 with 5 m moves to the goal (0, 0) on a 5 x 5 table, sampled
# at 0.05 s. τ = 0.01 s lets the robot settle on its commanded lattice point within one
# sample, so the (x, y) grid cell is the whole state. With the shipped τ = 0.2 s the
# robot is still travelling between lattice points for several samples and the table
# state aliases (x, y) positions with different commands: over seeds 0-9 and 3000
# episodes greedy success ranged 0.26-1.0 (seed 0: 0.365), too erratic to test on.
PLANAR_PLANT = PlanarRobotParams(tau=0.01)
PLANAR_TASK = PlanarGoalTask(step=5.0, goal=(0.0, 0.0))
PLANAR_GRID = QGrid((-10.0, -10.0), (10.0, 10.0), (5, 5))

# The pendulum of §3.4.1 (pendulum-constant config) for the choice of T.
PENDULUM_PLANT = CartPoleParams(cart_mass=5.0, pole_mass=1.0, pole_length=2.0, gravity=9.81)
PENDULUM_TASK = BalanceTask()
PENDULUM_GRID = QGrid((-10.0, -0.20944, -0.5236), (10.0, 0.20944, 0.5236), (5, 25, 31))
PENDULUM_TIMES = (0.02, 0.05, 0.2, 0.4)
PENDULUM_HYPER = {"alpha": 0.01, "gamma": 0.7, "epsilon": 0.1}

# Passing compiled plant and task functions to the loop is by design (see kernels).
pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")


def planar(seed: int = 0, **kwargs) -> SDQL:
    options = {"sample_times": (0.05,), "alpha": 0.1, "gamma": 0.99, "epsilon": 0.1}
    options.update(kwargs)
    return SDQL(PLANAR_PLANT, PLANAR_TASK, PLANAR_GRID, seed=seed, **options)


def sdql_planar(seed: int = 0, **kwargs) -> SDQL:
    """A planar learner with three candidate T, so the T choice draws from the generator."""
    options = {"sample_times": (0.05, 0.1, 0.2), "epsilon_sample_time": 0.5}
    options.update(kwargs)
    return planar(seed, **options)


def learned_state(learner: SDQL) -> dict[str, np.ndarray]:
    """Everything learned except the wall-clock time."""
    return {k: v for k, v in learner.state_arrays().items() if k != "wall_time_s"}


def assert_same_state(a: SDQL, b: SDQL) -> None:
    sa, sb = learned_state(a), learned_state(b)
    assert sa.keys() == sb.keys()
    for key in sa:
        assert sa[key].dtype == sb[key].dtype, key
        assert np.array_equal(sa[key], sb[key]), key


# ------------------------------------------------------------- Q-learning
@pytest.fixture(scope="module")
def planar_success() -> dict[int, tuple[float, float]]:
    """Greedy success over 200 rollouts, untrained and after 2000 episodes, per seed."""
    out = {}
    for seed in (0, 1, 2):
        learner = planar(seed)
        fresh = learner.evaluate(200).success_rate
        learner.learn(2000)
        out[seed] = (fresh, learner.evaluate(200).success_rate)
    return out


def test_q_learning_learns_the_planar_goal_task(planar_success):
    # Measured on seeds 0-9: untrained 0.24-0.345 (ties broken at random walk the robot
    # about), trained 1.0 on every seed after 1000, 2000 and 3000 episodes.
    for seed, (fresh, trained) in planar_success.items():
        assert trained >= 0.9, (seed, fresh, trained)
        assert fresh <= 0.5, (seed, fresh, trained)
        assert trained - fresh >= 0.4, (seed, fresh, trained)


def test_trained_policy_drives_to_the_goal():
    learner = planar(0).learn(2000)
    evaluation = learner.evaluate(50, keep=5)
    assert len(evaluation.trajectories) == 5
    for states, actions in evaluation.trajectories:
        assert states.shape == (actions.shape[0] + 1, 2)
    goal_ends = [s[-1] for s, _ in evaluation.trajectories]
    successes = evaluation.successes[:5]
    for end, ok in zip(goal_ends, successes, strict=True):
        if ok:
            assert np.all(np.abs(end) <= PLANAR_TASK.goal_tolerance)
    # predict() is the greedy action of the grid point's Q row.
    for i, point in enumerate(PLANAR_GRID.points()):
        row = learner.q_table_[0, i]
        assert row[learner.predict(point)] == row.max()
    # A lattice point next to the goal has learned the one move into it (Q = r_goal).
    assert learner.q_table_[0].max() == pytest.approx(PLANAR_TASK.reward_goal, rel=1e-3)


# ------------------------------------------------------- SDQL's choice of T
@pytest.fixture(scope="module")
def pendulum_study() -> dict[str, object]:
    """Q-learning at each T alone (the workable range), then SDQL under none and square.

    Measured on seeds 0-5 with these settings: Q-learning success 0.97-1.0 at 0.02 s,
    0.97-1.0 at 0.05 s, 0.92-1.0 at 0.2 s and 0.0-0.01 at 0.4 s; its V_T fell with T
    on every seed (e.g. seed 0: 5.76, 3.11, -1.88, -5.50). SDQL picked 0.02 s under
    ``none`` and 0.05 s under ``square`` on every seed (10000 episodes; the same with
    20000), with V_T(0.05) / V_T(0.02) between 2.4 and 4.7 under ``square``.
    """
    success, value = {}, {}
    for t in PENDULUM_TIMES:
        learner = SDQL(
            PENDULUM_PLANT,
            PENDULUM_TASK,
            PENDULUM_GRID,
            sample_times=(t,),
            seed=0,
            **PENDULUM_HYPER,
        )
        learner.learn(3000)
        success[t] = learner.evaluate(200).success_rate
        value[t] = float(learner.v_sample_time_[0])
    picks, values = {}, {}
    for shaping in ("none", "square"):
        learner = SDQL(
            PENDULUM_PLANT,
            PENDULUM_TASK,
            PENDULUM_GRID,
            sample_times=PENDULUM_TIMES,
            shaping=shaping,
            epsilon_sample_time=0.7,
            seed=0,
            **PENDULUM_HYPER,
        )
        learner.learn(10000)
        picks[shaping] = learner.best_sample_time_
        values[shaping] = learner.v_sample_time_.copy()
    return {"success": success, "value": value, "picks": picks, "values": values}


def workable(study) -> list[float]:
    return sorted(t for t, rate in study["success"].items() if rate >= 0.8)


def test_pendulum_workable_range_is_as_designed(pendulum_study):
    # Up to 0.2 s the pendulum can be balanced; at 0.4 s it falls whatever is learned.
    success = pendulum_study["success"]
    assert workable(pendulum_study) == [0.02, 0.05, 0.2], success
    assert success[0.4] <= 0.2, success
    # "Larger T only hurts": the average reward of a Q-learner falls with T.
    values = [pendulum_study["value"][t] for t in PENDULUM_TIMES]
    assert all(a > b for a, b in itertools.pairwise(values)), values


def test_sdql_without_shaping_picks_the_smallest_workable_t(pendulum_study):
    pick = pendulum_study["picks"]["none"]
    assert pick == min(workable(pendulum_study)) == 0.02, pendulum_study["values"]["none"]
    # Its V_T ranks the candidates as the separate Q-learners do.
    v = pendulum_study["values"]["none"]
    assert list(np.argsort(-v)) == [0, 1, 2, 3], v


def test_sdql_with_square_shaping_picks_a_larger_workable_t(pendulum_study):
    pick = pendulum_study["picks"]["square"]
    assert pick in workable(pendulum_study), pendulum_study["values"]["square"]
    assert pick > pendulum_study["picks"]["none"], pendulum_study["values"]["square"]


# ------------------------------------------------------- reproducibility
def test_same_seed_gives_identical_learning():
    a = sdql_planar(7).learn(200)
    b = sdql_planar(7).learn(200)
    assert np.array_equal(a.q_table_, b.q_table_)
    assert np.array_equal(a.v_sample_time_, b.v_sample_time_)
    assert_same_state(a, b)


def test_different_seed_gives_different_learning():
    a = sdql_planar(7).learn(200)
    b = sdql_planar(8).learn(200)
    assert not np.array_equal(a.q_table_, b.q_table_)
    assert not np.array_equal(a.v_sample_time_, b.v_sample_time_)
    assert not np.array_equal(a.curves_["sample_time_index"], b.curves_["sample_time_index"])


def test_learning_in_chunks_equals_one_call():
    whole = sdql_planar(3).learn(200)
    halves = sdql_planar(3).learn(100).learn(100)
    sevens = sdql_planar(3).learn(200, chunk=7)
    uneven = sdql_planar(3).learn(1).learn(0).learn(137, chunk=11).learn(62)
    for other in (halves, sevens, uneven):
        assert other.episodes_ == 200
        assert_same_state(whole, other)


def test_callback_sees_every_chunk_and_can_stop():
    seen = []

    def callback(learner: SDQL) -> bool:
        seen.append(learner.episodes_)
        return learner.episodes_ < 60

    learner = sdql_planar(3).learn(200, callback=callback, chunk=25)
    assert seen == [25, 50, 75]
    assert learner.episodes_ == 75
    assert all(len(v) == 75 for v in learner.curves_.values())
    # Stopping early leaves a learner that continues like an uninterrupted one.
    learner.learn(125)
    assert_same_state(learner, sdql_planar(3).learn(200))


def test_reset_learning_forgets_everything():
    learner = sdql_planar(5).learn(100)
    learner.reset_learning()
    assert learner.episodes_ == 0
    assert not learner.q_table_.any() and not learner.v_sample_time_.any()
    learner.learn(100)
    assert_same_state(learner, sdql_planar(5).learn(100))


def test_save_load_round_trip_continues_identically(tmp_path):
    original = SDQL(
        PLANAR_PLANT,
        PLANAR_TASK,
        QGrid((-10.0, -10.0), (10.0, 10.0), (5, 6), k=3, widths=(2.0, 5.0)),
        sample_times=(0.05, 0.1, 0.2),
        shaping="quadratic",
        shaping_form="additive",
        alpha=0.2,
        gamma=0.95,
        alpha_sample_time=0.2,
        seed=11,
        epsilon=EpsilonSchedule(0.5, 0.05, "linear", 300),
        epsilon_sample_time=EpsilonSchedule(0.9, 0.1, "exponential", 100),
    ).learn(150)
    path = tmp_path / "learner.npz"
    original.save(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["learner.npz"]  # no temporary left
    loaded = SDQL.load(path)
    assert loaded.get_params() == original.get_params()
    assert_same_state(original, loaded)
    assert loaded.wall_time_s_ == original.wall_time_s_
    assert loaded.best_sample_time_ == original.best_sample_time_
    original.learn(100)
    loaded.learn(100)
    assert_same_state(original, loaded)
    a, b = original.evaluate(30, sample_time=0.1), loaded.evaluate(30, sample_time=0.1)
    assert np.array_equal(a.outcomes, b.outcomes) and np.array_equal(a.returns, b.returns)


def test_a_learner_without_curves_learns_the_same_in_flat_memory(tmp_path):
    kept = sdql_planar(seed=4).learn(230, chunk=40)
    dropped = sdql_planar(seed=4, record_curves=False).learn(230, chunk=40)
    per_episode = ("curve_", "dynamics_history")
    same = {k: v for k, v in learned_state(kept).items() if not k.startswith(per_episode)}
    for key, value in same.items():
        assert np.array_equal(value, learned_state(dropped)[key]), key
    assert dropped.episodes_ == 230 and kept.curves_["steps"].shape == (230,)
    assert all(v.shape == (0,) for v in dropped.curves_.values())
    # A checkpoint counts its episodes without curves, and resumes identically.
    dropped.save(tmp_path / "dropped.npz")
    resumed = SDQL.load(tmp_path / "dropped.npz")
    assert resumed.episodes_ == 230 and resumed.record_curves is False
    resumed.learn(70)
    kept.learn(70, chunk=40)
    assert np.array_equal(resumed.q_table_, kept.q_table_)
    assert np.array_equal(resumed.v_sample_time_, kept.v_sample_time_)


def test_load_refuses_a_truncated_file(tmp_path):
    path = tmp_path / "learner.npz"
    sdql_planar(1).learn(10).save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="unreadable or truncated"):
        SDQL.load(path)


# ------------------------------------------------------------------ k-NN
def brute_force(grid: QGrid, obs: np.ndarray) -> np.ndarray:
    """Squared scaled distance of ``obs`` to every grid point, in flat-index order."""
    _, spacing, sigma, _, _ = grid.arrays()
    widths = spacing / sigma
    return (((grid.points() - obs) / widths) ** 2).sum(axis=1)


def random_grid(gen: np.random.Generator) -> QGrid:
    ndim = int(gen.integers(1, 5))
    bins = tuple(int(b) for b in gen.integers(2, 8, size=ndim))
    low = gen.uniform(-5.0, 5.0, size=ndim)
    high = low + gen.uniform(0.1, 10.0, size=ndim)
    k = int(gen.integers(1, min(int(np.prod(bins)), 12) + 1))
    widths = None if gen.random() < 0.4 else tuple(gen.uniform(0.05, 5.0, size=ndim))
    return QGrid(tuple(low), tuple(high), bins, k, widths)


def random_queries(gen: np.random.Generator, grid: QGrid, n: int) -> list[np.ndarray]:
    low, spacing, _, bins, _ = grid.arrays()
    high = np.asarray(grid.high)
    span = high - low
    queries = [np.asarray(grid.low), high]  # the corners themselves
    for i in range(n):
        kind = i % 4
        if kind == 0:  # inside
            queries.append(gen.uniform(low, high))
        elif kind == 1:  # anywhere, often outside
            queries.append(gen.uniform(low - span, high + span))
        else:  # on grid points and midpoints: exact ties in distance
            cell = np.array([gen.integers(0, b - 1) for b in bins])
            mid = low + (cell + 0.5) * spacing
            on = low + cell * spacing
            queries.append(np.where(gen.random(grid.ndim) < 0.5, mid, on) if kind == 2 else mid)
    return queries


def test_knn_lookup_matches_brute_force():
    gen = np.random.default_rng(20240611)
    checked_sets = 0
    for _ in range(300):
        grid = random_grid(gen)
        k, n = grid.k, grid.n_cells
        for obs in random_queries(gen, grid, 8):
            d = brute_force(grid, obs)
            order = np.argsort(d, kind="stable")
            idx = grid.lookup(obs)
            assert idx.shape == (k,)
            assert len(set(idx.tolist())) == k, (grid, obs, idx)
            assert np.all((idx >= 0) & (idx < n))
            np.testing.assert_allclose(np.sort(d[idx]), d[order[:k]], rtol=1e-9, atol=1e-12)
            if k < n:
                kth, nxt = d[order[k - 1]], d[order[k]]
                if (nxt - kth) <= 1e-9 * max(nxt, 1e-300):
                    continue  # a near-tie: either neighbour is right
            assert set(idx.tolist()) == set(order[:k].tolist()), (grid, obs)
            checked_sets += 1
    assert checked_sets > 1000


def test_knn_estimate_is_the_mean_of_the_brute_force_neighbours():
    gen = np.random.default_rng(7)
    for _ in range(200):
        grid = random_grid(gen)
        n_actions = int(gen.integers(1, 6))
        q_slice = gen.normal(size=(grid.n_cells, n_actions))
        for obs in random_queries(gen, grid, 4):
            d = brute_force(grid, obs)
            order = np.argsort(d, kind="stable")
            if grid.k < grid.n_cells:
                kth, nxt = d[order[grid.k - 1]], d[order[grid.k]]
                if (nxt - kth) <= 1e-9 * max(nxt, 1e-300):
                    continue
            out = np.zeros(n_actions)
            qtable.estimate(q_slice, grid.lookup(obs), grid.k, n_actions, out)
            np.testing.assert_allclose(
                out, q_slice[order[: grid.k]].mean(axis=0), rtol=1e-12, atol=1e-12
            )


def test_k1_lookup_is_the_nearest_grid_point_and_clips_outside():
    grid = QGrid((0.0, -1.0), (4.0, 1.0), (5, 3))  # x every 1, y every 1
    assert grid.lookup(np.array([1.2, 0.4]))[0] == 1 * 3 + 1
    assert grid.lookup(np.array([-7.0, 9.0]))[0] == 0 * 3 + 2
    assert grid.lookup(np.array([1.5, 0.0]))[0] == 1 * 3 + 1  # a half goes to the lower index
    assert grid.points().shape == (15, 2)
    assert np.array_equal(grid.points()[1 * 3 + 1], [1.0, 0.0])


@pytest.mark.parametrize("k", [1, 2, 3, 6])
def test_td_update_moves_the_knn_estimate_by_exactly_the_step(k):
    gen = np.random.default_rng(k)
    grid = QGrid((-1.0, -2.0, 0.0), (1.0, 2.0, 3.0), (4, 5, 3), k=k, widths=(0.5, 1.0, 2.0))
    n_actions = 4
    for _ in range(25):
        q_slice = gen.normal(size=(grid.n_cells, n_actions))
        before_table = q_slice.copy()
        obs = gen.uniform([-1.5, -2.5, -0.5], [1.5, 2.5, 3.5])
        idx = grid.lookup(obs)
        action = int(gen.integers(n_actions))
        step = float(gen.normal())
        before, after = np.zeros(n_actions), np.zeros(n_actions)
        qtable.estimate(q_slice, idx, k, n_actions, before)
        kernels.td_update(q_slice, idx, k, action, step)
        qtable.estimate(q_slice, idx, k, n_actions, after)
        assert after[action] - before[action] == pytest.approx(step, rel=1e-12, abs=1e-12)
        others = np.arange(n_actions) != action
        assert np.array_equal(after[others], before[others])
        changed = np.flatnonzero((q_slice != before_table).any(axis=1))
        assert set(changed.tolist()) <= set(idx.tolist())


def test_grid_rejects_bad_shapes():
    # Named by QGrid's own arguments (a config names them learning.grid.bins, ...).
    with pytest.raises(ValueError, match=r"^bins\[1\]"):
        QGrid((0.0, 0.0), (1.0, 1.0), (3, 1))
    with pytest.raises(ValueError, match=r"^high\[0\]"):
        QGrid((1.0,), (1.0,), (3,))
    with pytest.raises(ValueError, match=r"^k must"):
        QGrid((0.0,), (1.0,), (3,), k=4)
    with pytest.raises(ValueError, match=r"^widths\[0\]"):
        QGrid((0.0,), (1.0,), (3,), k=2, widths=(0.0,))
    with pytest.raises(ValueError, match="MiB budget"):
        QGrid((0.0, 0.0), (1.0, 1.0), (1000, 1000)).check_budget(10, 5, budget=1024**2)


# -------------------------------------------------------------- ε-greedy
DRAWS = 30000


def draw(values, epsilon, n=None, seed=0) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    n = values.shape[0] if n is None else n
    state = sdql_rng.new_state(seed)
    return np.array([kernels.epsilon_greedy(values, n, epsilon, state) for _ in range(DRAWS)])


def within_binomial(count: int, p: float, n: int = DRAWS, z: float = 5.0) -> bool:
    return abs(count / n - p) <= z * math.sqrt(p * (1.0 - p) / n)


def test_epsilon_zero_is_greedy():
    picks = draw([0.5, 2.0, -1.0, 1.9], 0.0)
    assert np.all(picks == 1)


def test_epsilon_zero_breaks_ties_uniformly():
    picks = draw([1.0, 3.0, 0.0, 3.0, 3.0], 0.0)
    counts = np.bincount(picks, minlength=5)
    assert counts[0] == counts[2] == 0
    for i in (1, 3, 4):
        assert within_binomial(int(counts[i]), 1 / 3), counts
    first = np.bincount(draw([2.0, 2.0], 0.0, seed=1), minlength=2)
    assert within_binomial(int(first[0]), 0.5), first


def test_epsilon_one_is_uniform():
    picks = draw([0.0, 10.0, 0.0, 0.0, 0.0], 1.0)
    counts = np.bincount(picks, minlength=5)
    for c in counts:
        assert within_binomial(int(c), 0.2), counts


def test_epsilon_fraction_of_random_choices():
    # A random choice is uniform over all 5 actions, so 0.3 * 4/5 of draws leave the argmax.
    picks = draw([0.0, 0.0, 5.0, 0.0, 0.0], 0.3)
    assert within_binomial(int((picks != 2).sum()), 0.3 * 4 / 5), np.bincount(picks)
    counts = np.bincount(picks, minlength=5)
    for i in (0, 1, 3, 4):
        assert within_binomial(int(counts[i]), 0.3 / 5), counts


def test_epsilon_greedy_uses_only_the_first_n_values():
    picks = draw([0.0, 1.0, 0.0, 99.0], 1.0, n=3)
    assert set(np.unique(picks).tolist()) == {0, 1, 2}
    assert np.all(draw([0.0, 1.0, 0.0, 99.0], 0.0, n=3) == 1)


def test_generator_state_is_the_whole_state():
    a = sdql_rng.new_state(42)
    b = a.copy()
    xs = [sdql_rng.uniform(a) for _ in range(5)]
    ys = [sdql_rng.uniform(b) for _ in range(5)]
    assert xs == ys and np.array_equal(a, b)
    assert all(0.0 <= x < 1.0 for x in xs)
    assert not np.array_equal(sdql_rng.new_state(1), sdql_rng.new_state(2))


# ------------------------------------------------------------ ε schedules
def test_constant_schedule():
    schedule = EpsilonSchedule(0.3)
    assert schedule(0) == schedule(10**6) == 0.3
    parsed = EpsilonSchedule.parse(0.2, "learning.epsilon")
    assert parsed.schedule == "constant" and parsed(0) == parsed(500) == 0.2
    assert EpsilonSchedule.parse(parsed) is parsed


def test_linear_schedule():
    schedule = EpsilonSchedule(start=1.0, end=0.1, schedule="linear", episodes=100)
    assert schedule(0) == 1.0
    assert schedule(50) == pytest.approx(0.55, abs=1e-15)
    assert schedule(100) == pytest.approx(0.1, abs=1e-15)
    assert schedule(5000) == pytest.approx(0.1, abs=1e-15)


def test_exponential_schedule():
    schedule = EpsilonSchedule.parse(
        {"schedule": "exponential", "start": 0.9, "end": 0.05, "episodes": 200}, "sdql.epsilon"
    )
    assert schedule(0) == pytest.approx(0.9, abs=1e-15)
    assert schedule(200) == pytest.approx(0.05 + 0.85 * math.exp(-1.0), abs=1e-15)
    assert schedule(600) == pytest.approx(0.05 + 0.85 * math.exp(-3.0), abs=1e-15)
    assert schedule(10**6) == pytest.approx(0.05, abs=1e-15)
    assert schedule.to_config() == {
        "schedule": "exponential",
        "start": 0.9,
        "end": 0.05,
        "episodes": 200.0,
    }


@pytest.mark.parametrize(
    ("value", "name", "key"),
    [
        ({"schedule": "cosine"}, "learning.epsilon", "learning.epsilon.schedule"),
        ({"schedule": "linear", "start": 1.5}, "learning.epsilon", "learning.epsilon.start"),
        ({"schedule": "linear", "end": -0.1}, "sdql.epsilon", "sdql.epsilon.end"),
        ({"schedule": "exponential", "episodes": 0}, "sdql.epsilon", "sdql.epsilon.episodes"),
        ({"schedule": "linear", "bogus": 1}, "learning.epsilon", "bogus"),
        (1.5, "learning.epsilon", "learning.epsilon"),
        (-0.1, "sdql.epsilon", "sdql.epsilon"),
        ("high", "learning.epsilon", "learning.epsilon"),
        (True, "learning.epsilon", "learning.epsilon"),
        (float("nan"), "learning.epsilon", "learning.epsilon"),
    ],
)
def test_bad_schedules_name_the_key(value, name, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        EpsilonSchedule.parse(value, name)


def test_bad_schedule_in_the_learner_names_the_key():
    with pytest.raises(ValueError, match=r"^epsilon_sample_time\.start"):
        planar(epsilon_sample_time={"schedule": "linear", "start": 2.0})
    with pytest.raises(ValueError, match=r"epsilon\.schedule"):
        EpsilonSchedule(schedule="step")


# ---------------------------------------------------------------- shaping
def test_shaping_values():
    t = np.array([0.04, 0.25, 0.5, 0.9999, 1.0, 1.21, 2.0])
    expected = {
        "none": np.ones_like(t),
        "linear": t,
        "square": t**2,
        "cube": t**3,
        "exp": np.exp(t),
        "quadratic": np.where(t < 1.0, np.sqrt(t), t**2),
    }
    assert set(expected) == set(SHAPINGS)
    for name, values in expected.items():
        np.testing.assert_allclose(f_of_t(name, t), values, rtol=1e-14, err_msg=name)


def test_quadratic_switches_from_sqrt_to_square_at_one():
    below, at, above = f_of_t("quadratic", np.array([0.81, 1.0, 1.21]))
    assert below == pytest.approx(0.9, rel=1e-14)  # √T, not T² = 0.6561
    assert at == 1.0
    assert above == pytest.approx(1.4641, rel=1e-14)  # T², not √T = 1.1
    just_below = f_of_t("quadratic", np.array([0.9999]))[0]
    assert just_below == pytest.approx(math.sqrt(0.9999), rel=1e-14)
    assert just_below > 0.9999 > 0.9999**2


def test_shaping_forms():
    assert form_code("multiplicative") == 0 and form_code("additive") == 1
    assert shaped_reward(100.0, 0.25, 0) == 25.0
    assert shaped_reward(100.0, 0.25, 1) == 100.25
    assert shaped_reward(-10.0, 0.04, 0) == pytest.approx(-0.4, rel=1e-15)
    assert shaped_reward(-10.0, 0.04, 1) == pytest.approx(-9.96, rel=1e-15)
    with pytest.raises(ValueError, match=r"sdql\.shaping_form"):
        form_code("divisive")
    with pytest.raises(ValueError, match=r"sdql\.shaping"):
        shaping_code("sextic")
    with pytest.raises(ValueError, match=r"sdql\.shaping"):
        f_of_t("sextic", np.array([0.1]))


def test_shaping_forms_in_the_episode_loop():
    # Untrained greedy rollouts take the same path whatever the shaping (no learning,
    # the same generator draws), so only the rewards differ, by f(T) = T or T².
    t = 0.1
    runs = {}
    for shaping, form in (
        ("none", "multiplicative"),
        ("linear", "multiplicative"),
        ("square", "additive"),
    ):
        learner = planar(4, sample_times=(t,), shaping=shaping, shaping_form=form)
        runs[shaping] = learner.evaluate(100)
    base = runs["none"]
    assert len(set(base.outcomes.tolist())) > 1  # a mix of goals, timeouts, boundaries
    for run in runs.values():
        assert np.array_equal(run.steps, base.steps)
        assert np.array_equal(run.outcomes, base.outcomes)
    np.testing.assert_allclose(runs["linear"].returns, t * base.returns, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        runs["square"].returns, base.returns + base.steps * t**2, rtol=1e-12, atol=1e-9
    )


# ---------------------------------------------------------------- Wilson
def test_wilson_interval_known_value():
    low, high = wilson_interval(85, 100)
    assert (round(low, 4), round(high, 4)) == (0.7672, 0.9069)


def test_wilson_interval_matches_scipy():
    stats = pytest.importorskip("scipy.stats")
    for k, n in [(0, 10), (3, 10), (85, 100), (499, 500), (1, 1), (17, 40)]:
        ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


@pytest.mark.parametrize("n", [1, 10, 200])
def test_wilson_interval_edges(n):
    z2 = Z95**2
    low, high = wilson_interval(0, n)
    assert low == pytest.approx(0.0, abs=1e-15)
    assert high == pytest.approx(z2 / (n + z2), rel=1e-12)
    low, high = wilson_interval(n, n)
    assert high == pytest.approx(1.0, abs=1e-15)
    assert low == pytest.approx(n / (n + z2), rel=1e-12)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_wilson_interval_contains_the_observed_extremes_exactly():
    for n in (1, 10, 200):
        assert wilson_interval(0, n)[0] == 0.0, n
        assert wilson_interval(n, n)[1] == 1.0, n


def test_evaluation_reports_the_wilson_interval():
    outcomes = np.array([1] * 85 + [3] * 15)
    ev = Evaluation(0.05, outcomes, outcomes == 1, np.ones(100, dtype=np.int64), np.zeros(100))
    summary = ev.to_dict()
    assert summary["success_rate"] == 0.85
    assert [round(v, 4) for v in summary["success_ci95"]] == [0.7672, 0.9069]
    assert summary["outcomes"] == {"goal": 85, "boundary": 0, "timeout": 15}


# ------------------------------------------------------- V_T, Eq. 3.1
@pytest.mark.parametrize("alpha_t", [0.3, None])
def test_sample_time_values_follow_eq_3_1(alpha_t):
    learner = sdql_planar(9, alpha_sample_time=alpha_t, shaping="linear").learn(300)
    a = learner.alpha if alpha_t is None else alpha_t
    index = learner.curves_["sample_time_index"]
    reward = learner.curves_["average_reward"]
    assert index.shape == reward.shape == (300,)
    assert set(np.unique(index).tolist()) == {0, 1, 2}
    v = np.zeros(len(learner.sample_times))
    for i, r in zip(index, reward, strict=True):
        v[i] = v[i] + a * (r - v[i])
    np.testing.assert_allclose(learner.v_sample_time_, v, rtol=1e-12, atol=1e-12)
    assert np.array_equal(learner.sample_time_visits_, np.bincount(index, minlength=3))
    # R is the average reward of the episode: total shaped reward over its decisions.
    assert np.all(np.isfinite(reward))
    assert learner.decisions_ == int(learner.curves_["steps"].sum())
    assert learner.best_sample_time_ == learner.sample_times[int(np.argmax(v))]


def test_sdql_rejects_bad_hyper_parameters():
    # The Python API names the argument given (a config would say learning.alpha, ...).
    for kwargs, key in [
        ({"alpha": 0.0}, r"^alpha must"),
        ({"alpha": 1.5}, r"^alpha must"),
        ({"gamma": 1.0}, r"^gamma must"),
        ({"sample_times": ()}, r"^sample_times must"),
        ({"sample_times": (0.05, -0.1)}, r"^sample_times\[1\]"),
        ({"shaping": "sextic"}, r"^shaping must"),
        ({"alpha_sample_time": 0.0}, r"^alpha_sample_time must"),
        ({"h": 0.0}, r"^h must"),
    ]:
        with pytest.raises(ValueError, match=key):
            planar(**kwargs)
    with pytest.raises(ValueError, match=r"^grid must have 2 dimensions"):
        SDQL(PLANAR_PLANT, PLANAR_TASK, QGrid((0.0,), (1.0,), (3,)))
    with pytest.raises(ValueError, match=r"^episodes must"):
        planar().learn(-1)
    with pytest.raises(ValueError, match="sample_time"):
        planar().evaluate(5, policy_sample_time=0.3)


@pytest.mark.parametrize("observation", [[0.0], [0.0, 0.0, 0.0], [[0.0, 0.0, 0.0]], 0.0])
def test_predict_refuses_an_observation_of_another_shape(observation):
    # The compiled lookup reads as many values as the grid has dimensions: a shorter
    # observation was read past its end and gave action 0.
    learner = planar()
    with pytest.raises(ValueError) as caught:
        learner.predict(observation)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith("observation must be 2 numbers (x, y), got an array of shape")
    assert learner.predict([0.0, 0.0]) in range(learner.n_actions)
