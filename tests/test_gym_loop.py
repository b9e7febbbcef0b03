"""``GymSDQL``: Alg. 3.1 through the Gymnasium API with the compiled loop's own pieces.

Covers step-for-step equality with the compiled SDQL on a SampledDataEnv whose starts
are deterministic (the one draw the two loops take from different generators), the
sample time applied to a foreign environment through ``SampleTimeWrapper``, seeding and
reproducibility, the success rule, learning on a small first-order plant, and input
validation with SDQL's messages.
"""

from __future__ import annotations

import json
import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import sdql  # noqa: F401 - registers the environments
from sdql.cli import main
from sdql.distribute import PoolBackend, SerialBackend
from sdql.learn import SDQL, EpsilonSchedule, QGrid, gym_loop
from sdql.learn import sdql as sdql_module
from sdql.learn.gym_loop import GymSDQL, _episode_end
from sdql.systems import CartPoleParams
from sdql.tasks import BOUNDARY, GOAL, TIMEOUT, BalanceTask

# The compiled SDQL these tests compare with passes compiled functions as arguments.
pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")

CARTPOLE = "sdql/CartPole-v0"
# Every start at θ0 = 5°, θ̇0 = 0: the initial state does not depend on the uniforms.
FIXED_START = BalanceTask(initial_theta_deg=(5.0, 5.0))
CARTPOLE_GRID = QGrid((-50.0, -0.21, -0.35), (50.0, 0.21, 0.35), (5, 9, 9))
# CartPole-v1: x, ẋ, θ, θ̇.
V1_GRID = QGrid((-2.4, -2.0, -0.21, -2.0), (2.4, 2.0, 0.21, 2.0), (3, 3, 7, 7))


class SetPointEnv(gym.Env[np.ndarray, np.integer]):
    """A first-order plant ẋ = (u − x)/τ driven to the set point 0.5 ± 0.05.

    u is the action itself, in {−1, 0, 1} (``Discrete(3, start=-1)``). One step is
    ``dt`` = 0.05 s with exact discretization; +1 and termination on reaching the set
    point, truncation after 40 steps (2 s); ``info["success"]`` says whether it was reached.
    """

    dt = 0.05
    tau = 0.5

    def __init__(self) -> None:
        self.action_space = gym.spaces.Discrete(3, start=-1)
        self.observation_space = gym.spaces.Box(-2.0, 2.0, shape=(1,), dtype=np.float64)
        self.x = 0.0
        self.count = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-1.0, 1.0))
        self.count = 0
        return np.array([self.x]), {}

    def step(self, action: Any):
        u = int(action)
        assert u in (-1, 0, 1)
        self.x = u + (self.x - u) * math.exp(-self.dt / self.tau)
        self.count += 1
        reached = abs(self.x - 0.5) < 0.05
        return (
            np.array([self.x]),
            float(reached),
            reached,
            self.count >= 40 and not reached,
            {"success": reached},
        )


class ResetSpy(gym.Wrapper):
    """Records the ``seed`` and ``options`` of every reset."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.calls: list[tuple[Any, Any]] = []

    def reset(self, *, seed=None, options=None):
        self.calls.append((seed, options))
        return self.env.reset(seed=seed, options=options)


class NoStepEnv(SetPointEnv):
    """SetPointEnv without the ``dt`` and ``tau`` attributes."""

    dt = None  # type: ignore[assignment]
    tau = None  # type: ignore[assignment]


def assert_same_learner(a: Any, b: Any, *, counters: bool = True) -> None:
    assert np.array_equal(a.q_table_, b.q_table_)
    assert np.array_equal(a.v_sample_time_, b.v_sample_time_)
    assert np.array_equal(a.sample_time_visits_, b.sample_time_visits_)
    assert np.array_equal(a.rng_state_, b.rng_state_)
    for name in a.curves_:
        assert np.array_equal(a.curves_[name], b.curves_[name]), name
    if counters:
        assert np.array_equal(a.counters_, b.counters_)


# ----------------------------------------------------------- equivalence with SDQL
EQUIVALENCE_CASES = {
    "table": dict(sample_times=(0.02, 0.04, 0.08), alpha=0.2, gamma=0.95, seed=3),
    "knn-shaped-decay": dict(
        sample_times=(0.01, 0.03, 0.05, 0.1),
        shaping="linear",
        shaping_form="additive",
        alpha=0.3,
        gamma=0.9,
        alpha_sample_time=0.05,
        epsilon=EpsilonSchedule(0.5, 0.05, "exponential", 10.0),
        epsilon_sample_time=EpsilonSchedule(0.9, 0.1, "linear", 20.0),
        seed=11,
        k=3,
    ),
    "one-sample-time": dict(sample_times=(0.05,), alpha=0.5, gamma=0.5, seed=7),
}


@pytest.mark.parametrize("case", EQUIVALENCE_CASES)
def test_matches_compiled_sdql_step_for_step(case):
    kwargs = dict(EQUIVALENCE_CASES[case])
    k = kwargs.pop("k", 1)
    grid = QGrid(CARTPOLE_GRID.low, CARTPOLE_GRID.high, CARTPOLE_GRID.bins, k=k)
    compiled = SDQL(CartPoleParams(), FIXED_START, grid, **kwargs).learn(30)
    python = GymSDQL(gym.make(CARTPOLE, task=FIXED_START), grid, **kwargs).learn(30)
    # The run must be non-trivial for the comparison to mean something.
    assert np.count_nonzero(compiled.q_table_) > 20
    assert compiled.curves_["steps"].min() != compiled.curves_["steps"].max()
    # counters_[1] counts RK4 steps in SDQL and environment samples here.
    assert_same_learner(compiled, python, counters=False)
    assert python.counters_[0] == compiled.counters_[0] == python.counters_[1]


def test_evaluate_matches_compiled_sdql():
    kwargs = EQUIVALENCE_CASES["table"]
    compiled = SDQL(CartPoleParams(), FIXED_START, CARTPOLE_GRID, **kwargs).learn(40)
    python = GymSDQL(gym.make(CARTPOLE, task=FIXED_START), CARTPOLE_GRID, **kwargs).learn(40)
    for run in (
        {},
        {"sample_time": 0.04, "seed": 5, "keep": 2},
        {"sample_time": 0.03, "policy_sample_time": 0.08},
    ):
        assert_same_evaluation(compiled.evaluate(4, **run), python.evaluate(4, **run))


def assert_same_evaluation(a: Any, b: Any) -> None:
    assert a.sample_time == b.sample_time
    for name in ("outcomes", "successes", "steps", "returns", "primitive_steps"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.state_names == b.state_names
    assert len(a.trajectories) == len(b.trajectories)
    for (sa, aa), (sb, ab) in zip(a.trajectories, b.trajectories, strict=True):
        assert np.array_equal(sa, sb)
        assert np.array_equal(aa, ab)


def test_evaluation_blocks_match_compiled_sdqls(monkeypatch):
    """Past one block, GymSDQL draws its blocks' seeds as SDQL does."""
    monkeypatch.setattr(sdql_module, "EVALUATION_BLOCK", 3)
    monkeypatch.setattr(gym_loop, "EVALUATION_BLOCK", 3)
    kwargs = EQUIVALENCE_CASES["table"]
    compiled = SDQL(CartPoleParams(), FIXED_START, CARTPOLE_GRID, **kwargs).learn(40)
    python = GymSDQL(gym.make(CARTPOLE, task=FIXED_START), CARTPOLE_GRID, **kwargs).learn(40)
    assert_same_evaluation(compiled.evaluate(8, seed=2, keep=5), python.evaluate(8, seed=2, keep=5))


class MapSpy(SerialBackend):
    """A SerialBackend that counts its map calls."""

    maps = 0

    def map(self, fn, items, progress=None):
        self.maps += 1
        return super().map(fn, items, progress)


class PoolSpy(PoolBackend):
    """A PoolBackend that counts the tasks it shares out."""

    tasks = 0

    def map(self, fn, items, progress=None):
        self.tasks += len(items)
        return super().map(fn, items, progress)


SET_POINT_ID = "sdql-test/SetPoint-v0"


@pytest.fixture(scope="module")
def set_point_id():
    gym.register(SET_POINT_ID, entry_point=SetPointEnv, max_episode_steps=60)
    yield SET_POINT_ID
    gym.registry.pop(SET_POINT_ID)


def test_evaluate_fans_out_with_the_same_result(monkeypatch, set_point_id):
    """Same seed, same evaluation, whatever the backend; workers make the env again."""
    monkeypatch.setattr(gym_loop, "EVALUATION_BLOCK", 7)
    # max_episode_steps given to make (not the registry's 60) must reach the workers.
    env = gym.make(set_point_id, max_episode_steps=25)
    grid = QGrid((-1.0,), (1.0,), (21,))
    learner = GymSDQL(env, grid, sample_times=(0.05, 0.1), epsilon=0.3, seed=1).learn(40)
    assert gym_loop.rebuild_spec(env)["kwargs"] == {"max_episode_steps": 25}
    generator = env.unwrapped.np_random.bit_generator.state
    here = learner.evaluate(20, seed=3, keep=9)
    assert here.n == 20 and len(here.trajectories) == 9
    assert here.steps.max() <= 25  # the limit given to make, not the registry's 60
    assert len(set(here.outcomes.tolist())) > 1  # a non-trivial comparison
    spy = MapSpy()
    with PoolSpy(2) as pool:
        pooled = learner.evaluate(20, seed=3, keep=9, backend=pool)
    assert pool.tasks == 3  # blocks of 7, 7 and 6, each made again in a worker
    assert_same_evaluation(here, pooled)
    assert_same_evaluation(here, learner.evaluate(20, seed=3, keep=9, backend=spy))
    assert spy.maps == 0  # a SerialBackend: the blocks run here, on the learner's env
    # Evaluating, here or in workers, leaves the training env's generator alone.
    assert env.unwrapped.np_random.bit_generator.state == generator
    # Another seed, another evaluation.
    assert not np.array_equal(here.returns, learner.evaluate(20, seed=4).returns)


def test_cli_evaluate_shares_a_gym_run_out(monkeypatch, tmp_path, capsys):
    """``sdql evaluate --workers`` on a Gymnasium run folder: the same numbers."""
    monkeypatch.setattr(gym_loop, "EVALUATION_BLOCK", 6)
    run = str(tmp_path / "run")
    assert main(["train", "mountaincar-v0", "--episodes", "5", "--no-eval", "--out", run]) == 0
    capsys.readouterr()
    printed = []
    for workers in ("2", "1"):
        assert main(["evaluate", run, "--episodes", "14", "--workers", workers, "--json"]) == 0
        printed.append(json.loads(capsys.readouterr().out))
    assert printed[0] == printed[1]
    assert printed[0]["episodes"] == 14


def test_env_without_spec_is_evaluated_in_process(monkeypatch):
    monkeypatch.setattr(gym_loop, "EVALUATION_BLOCK", 5)
    env = gym.wrappers.TimeLimit(SetPointEnv(), 30)
    assert gym_loop.rebuild_spec(env) is None
    learner = GymSDQL(env, QGrid((-1.0,), (1.0,), (21,)), sample_times=(0.05,), seed=2).learn(20)

    class NoMap(PoolBackend):
        def map(self, fn, items, progress=None):
            raise AssertionError("an env without a spec must not be shared out")

    here = learner.evaluate(12, seed=0)
    assert_same_evaluation(here, learner.evaluate(12, seed=0, backend=NoMap(2)))


def test_wrapper_without_recorded_arguments_is_not_rebuilt(set_point_id):
    env = ResetSpy(gym.make(set_point_id))  # a plain gym.Wrapper records no arguments
    assert gym_loop.rebuild_spec(env) is None
    spec = gym_loop.rebuild_spec(gym.make(set_point_id))
    assert spec is not None and spec["id"] == set_point_id


def test_training_is_unchanged_by_chunks_and_evaluations():
    """learn(a) + evaluate + learn(b) == learn(a + b), with random starts from the env."""
    kwargs = dict(sample_times=(0.02, 0.05), seed=4)
    whole = GymSDQL(gym.make(CARTPOLE), CARTPOLE_GRID, **kwargs).learn(20)
    parts = GymSDQL(gym.make(CARTPOLE), CARTPOLE_GRID, **kwargs).learn(7, chunk=3)
    parts.evaluate(3)
    parts.evaluate(2, seed=1)
    parts.learn(13)
    assert_same_learner(whole, parts)


def test_reset_seeding_and_sample_time_option():
    spy = ResetSpy(gym.make(CARTPOLE))
    learner = GymSDQL(spy, CARTPOLE_GRID, sample_times=(0.02, 0.05), seed=9).learn(6)
    seeds = [seed for seed, _ in spy.calls]
    expected = int(
        np.random.SeedSequence(9).spawn(3)[2].spawn(1)[0].generate_state(1, np.uint32)[0]
    )
    assert seeds == [expected] + [None] * 5
    chosen = [learner.sample_times[i] for i in learner.curves_["sample_time_index"]]
    assert [opts for _, opts in spy.calls] == [{"sample_time": t} for t in chosen]
    # The xoshiro stream is SDQL's, independent of the environment's seed.
    sdql_learner = SDQL(CartPoleParams(), BalanceTask(), CARTPOLE_GRID, seed=9)
    assert np.array_equal(
        GymSDQL(gym.make(CARTPOLE), CARTPOLE_GRID, seed=9).rng_state_, sdql_learner.rng_state_
    )
    # reset_learning starts over with a seeded reset.
    learner.reset_learning()
    learner.learn(1)
    assert spy.calls[-1][0] == expected


# ---------------------------------------------------------------- foreign environments
def test_cartpole_v1_through_sample_time_wrapper():
    def run(seed):
        return GymSDQL(
            gym.make("CartPole-v1"), V1_GRID, sample_times=(0.02, 0.04, 0.06), seed=seed
        ).learn(50)

    learner = run(0)
    assert learner.inner_steps_ == (1, 2, 3)
    assert learner.sample_time_visits_.sum() == 50
    assert (learner.sample_time_visits_ > 0).all()
    # CartPole-v1 pays +1 per inner step: R = k per decision (less for an early end).
    visited = learner.v_sample_time_ != 0
    assert visited.all()
    assert (learner.v_sample_time_ > 0).all()
    assert np.count_nonzero(learner.q_table_) > 0
    decisions, env_steps = learner.counters_
    assert decisions == learner.curves_["steps"].sum()
    assert decisions < env_steps <= 3 * decisions
    ks = np.array(learner.inner_steps_)[learner.curves_["sample_time_index"]]
    # Every decision holds k inner steps except possibly the last of each episode.
    assert env_steps >= (ks * (learner.curves_["steps"] - 1)).sum() + 50
    assert set(np.unique(learner.curves_["outcome"])) <= {BOUNDARY, TIMEOUT}

    again = run(0)
    assert_same_learner(learner, again)
    other = run(1)
    assert not np.array_equal(learner.q_table_, other.q_table_)

    report = learner.evaluate(3, keep=1)
    assert report.state_names == ("obs[0]", "obs[1]", "obs[2]", "obs[3]")
    assert np.array_equal(report.successes, report.outcomes == TIMEOUT)
    states, actions = report.trajectories[0]
    assert states.shape == (report.steps[0] + 1, 4)
    assert actions.shape == (report.steps[0],)
    assert learner.predict(states[0]) in (0, 1)


def test_learns_a_first_order_set_point():
    env = gym.wrappers.PassiveEnvChecker(SetPointEnv())
    grid = QGrid((-1.0,), (1.0,), (41,))
    learner = GymSDQL(
        env, grid, sample_times=(0.05, 0.1, 0.2), alpha=0.5, gamma=0.95, epsilon=0.2, seed=0
    )
    assert learner.inner_steps_ == (1, 2, 4)
    before = [learner.evaluate(100, sample_time=t).success_rate for t in learner.sample_times]
    assert max(before) < 0.7  # untrained: random tie-breaking, a random walk
    learner.learn(300)
    for t in learner.sample_times:
        after = learner.evaluate(100, sample_time=t)
        assert after.success_rate >= 0.95, (t, after.success_rate)
    assert learner.decisions_ < learner.env_steps_  # T = 0.1 and 0.2 hold several steps
    # predict is the greedy action of the best T's slice, in the env's action labels.
    best = learner.q_table_[learner.sample_time_index(None)]
    for cell, x in enumerate(grid.points()):
        assert learner.predict(x) == int(np.argmax(best[cell])) - 1


def test_success_rule():
    assert _episode_end(True, False, {"outcome": "goal", "success": True}) == (GOAL, True)
    assert _episode_end(False, True, {"outcome": "timeout", "success": False}) == (TIMEOUT, False)
    assert _episode_end(True, False, {}) == (BOUNDARY, False)
    assert _episode_end(False, True, {}) == (TIMEOUT, True)
    assert _episode_end(True, False, {"success": True}) == (GOAL, True)
    assert _episode_end(False, True, {"success": False}) == (TIMEOUT, False)


def test_callback_is_called_per_chunk_and_can_stop():
    seen = []

    def callback(learner):
        seen.append(learner.episodes_)
        return len(seen) < 3

    learner = GymSDQL(gym.make(CARTPOLE), CARTPOLE_GRID).learn(20, callback=callback, chunk=4)
    assert seen == [4, 8, 12]
    assert learner.episodes_ == 12
    assert all(arr.shape == (12,) for arr in learner.curves_.values())
    assert learner.sample_time_visits_.sum() == 12
    assert learner.wall_time_s_ > 0


def test_hyper_parameters_are_stored_as_given():
    schedule = EpsilonSchedule(0.3, 0.1, "linear", 5.0)
    learner = GymSDQL(
        gym.make(CARTPOLE),
        CARTPOLE_GRID,
        sample_times=[0.02, 0.05],
        shaping="exp",
        alpha=0.4,
        gamma=0.8,
        alpha_sample_time=0.2,
        epsilon=schedule,
        epsilon_sample_time=0.5,
        seed=12,
    )
    assert learner.sample_times == (0.02, 0.05)
    assert (learner.shaping, learner.alpha, learner.gamma) == ("exp", 0.4, 0.8)
    assert learner.alpha_sample_time == 0.2 and learner.seed == 12 and learner.inner_dt is None
    assert learner.epsilon is schedule
    assert learner.epsilon_sample_time == EpsilonSchedule(0.5, 0.5)
    assert learner.q_table_.shape == (2, CARTPOLE_GRID.n_cells, 5)
    assert learner.best_sample_time_ == 0.02


# ------------------------------------------------------------------------ validation
SDQL_MESSAGE_CASES = [
    {"sample_times": ()},
    {"sample_times": (0.02, -0.01)},
    {"shaping": "cubic"},
    {"shaping_form": "both"},
    {"alpha": 0.0},
    {"gamma": 1.0},
    {"alpha_sample_time": 1.5},
    {"epsilon": 2.0},
    {"epsilon_sample_time": {"schedule": "step"}},
]


@pytest.mark.parametrize("bad", SDQL_MESSAGE_CASES, ids=[next(iter(c)) for c in SDQL_MESSAGE_CASES])
def test_bad_hyper_parameters_raise_sdqls_messages(bad):
    with pytest.raises(ValueError) as expected:
        SDQL(CartPoleParams(), BalanceTask(), CARTPOLE_GRID, **bad)
    with pytest.raises(ValueError) as got:
        GymSDQL(gym.make(CARTPOLE), CARTPOLE_GRID, **bad)
    assert str(got.value) == str(expected.value)


def test_grid_dimensions_must_match_the_observation():
    grid = QGrid((-1.0, -1.0), (1.0, 1.0), (3, 3))
    with pytest.raises(ValueError) as expected:
        SDQL(CartPoleParams(), BalanceTask(), grid)
    with pytest.raises(ValueError) as got:
        GymSDQL(gym.make(CARTPOLE), grid)
    assert str(got.value) == str(expected.value)
    with pytest.raises(ValueError, match=r"^grid must have 4 dimensions \(obs\[0\]"):
        GymSDQL(gym.make("CartPole-v1"), grid, sample_times=(0.02,))


def test_memory_budget_is_checked():
    with pytest.raises(ValueError, match=r"^grid gives a Q table"):
        GymSDQL(gym.make(CARTPOLE), CARTPOLE_GRID, memory_budget=1000)


def test_spaces_are_checked():
    # A Box action space needs its bins; a discrete observation is adapted, a 2-D one is not.
    with pytest.raises(ValueError, match=r"env\.action_space is Box.*set action_bins = N"):
        GymSDQL(
            gym.make("Pendulum-v1"), QGrid((-1.0,) * 3, (1.0,) * 3, (3,) * 3), sample_times=(0.05,)
        )
    with pytest.raises(ValueError, match=r"env\.observation_space must be a 1-D Box, Discrete"):
        GymSDQL(
            gym.wrappers.ReshapeObservation(gym.make("CartPole-v1"), (2, 2)),
            QGrid((0.0,), (15.0,), (16,)),
            sample_times=(0.02,),
        )


@pytest.mark.parametrize(
    ("sample_times", "name"),
    [
        ((0.02, 0.03), r"sample_times\[1\]"),
        ((0.01,), r"sample_times\[0\]"),
        ((0.04, 0.0400001), r"sample_times\[1\]"),
    ],
)
def test_sample_times_must_be_multiples_of_the_inner_step(sample_times, name):
    with pytest.raises(ValueError, match=name + r" must be a whole multiple \(>= 1\).*0\.02"):
        GymSDQL(gym.make("CartPole-v1"), V1_GRID, sample_times=sample_times)


def test_inner_dt():
    grid = QGrid((-1.0,), (1.0,), (5,))
    with pytest.raises(ValueError, match="inner_dt must be given"):
        GymSDQL(NoStepEnv(), grid, sample_times=(0.1,))
    learner = GymSDQL(NoStepEnv(), grid, sample_times=(0.1, 0.25), inner_dt=0.05)
    assert learner.inner_steps_ == (2, 5)
    with pytest.raises(ValueError, match=r"inner_dt must be > 0"):
        GymSDQL(NoStepEnv(), grid, sample_times=(0.1,), inner_dt=-0.05)
    with pytest.raises(ValueError, match=r"^sample_times\[0\] must be a whole multiple"):
        GymSDQL(NoStepEnv(), grid, sample_times=(0.1,), inner_dt=0.03)
    # An explicit inner_dt overrides the environment's dt.
    assert GymSDQL(SetPointEnv(), grid, sample_times=(0.1,), inner_dt=0.1).inner_steps_ == (1,)


def test_evaluate_and_predict_check_their_arguments():
    learner = GymSDQL(gym.make("CartPole-v1"), V1_GRID, sample_times=(0.02, 0.04))
    with pytest.raises(ValueError, match=r"sample_time must be a whole multiple"):
        learner.evaluate(2, sample_time=0.03)
    with pytest.raises(ValueError, match="sample_time must be one of the candidates"):
        learner.predict(np.zeros(4), sample_time=0.06)
    with pytest.raises(ValueError, match="episodes must be an integer >= 1"):
        learner.evaluate(0)
    with pytest.raises(ValueError, match=r"^episodes must be an integer >= 0"):
        learner.learn(-1)
    with pytest.raises(ValueError, match=r"4 numbers \(obs\[0\].*got an array of shape \(3,\)"):
        learner.predict(np.zeros(3))
    # A non-candidate multiple of inner_dt runs with the best T's policy.
    assert learner.evaluate(2, sample_time=0.06).sample_time == 0.06
