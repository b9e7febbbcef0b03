"""``learner.predict`` for every learner: one observation or a batch, checked, greedy or
exploring from a generator the caller seeds (``sdql.learn.base.SampledDataLearner.predict``).
"""

from __future__ import annotations

import numpy as np
import pytest
from _network import SMALL_VALUE

from sdql.experiments import config as cfg
from sdql.learn import EpsilonSchedule
from sdql.learn import rng as _rng
from sdql.learn.controller import final_epsilon

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")

#: name -> (config, overrides, episodes): small runs, the machinery is under test.
LEARNERS = {
    "sdql": ("pendulum-constant", [], 100),
    "sdql-adaptive": ("pendulum-constant", ["sdql.selection=adaptive"], 100),
    "gym": ("cartpole-v1", ["sdql.sample_times=[0.02, 0.04]"], 30),
    "network": (
        "cartpole-v1-network",
        SMALL_VALUE,
        10,
    ),
}


@pytest.fixture(scope="module", params=list(LEARNERS))
def learner(request):
    name, overrides, episodes = LEARNERS[request.param]
    if request.param == "network":
        pytest.importorskip("torch")
    return cfg.build_learner(cfg.load(name, overrides)).learn(episodes)


def observations(learner, n: int, seed: int = 0) -> np.ndarray:
    """``n`` observations inside the learner's grid (and a little beyond)."""
    low, high = np.asarray(learner.grid.low), np.asarray(learner.grid.high)
    span = high - low
    return np.random.default_rng(seed).uniform(low - 0.1 * span, high + 0.1 * span, (n, low.size))


def test_one_observation_gives_an_int_and_a_batch_the_same_actions_one_by_one(learner):
    batch = observations(learner, 40)
    one = learner.predict(batch[0])
    assert type(one) is int and 0 <= one < learner.n_actions
    actions = learner.predict(batch)
    assert isinstance(actions, np.ndarray) and actions.dtype == np.int64
    assert actions.shape == (40,)
    assert actions.tolist() == [learner.predict(obs) for obs in batch]
    assert learner.predict(batch[:1]).tolist() == [one]  # a batch of one is a batch
    assert learner.predict(batch.tolist()).tolist() == actions.tolist()  # lists too


def test_exploring_batches_draw_as_one_by_one_calls_on_one_generator(learner):
    batch = observations(learner, 40, seed=1)
    kwargs = {"deterministic": False, "epsilon": 0.5}
    shared, again = _rng.new_state(7), _rng.new_state(7)
    explored = learner.predict(batch, rng=shared, **kwargs)
    assert explored.tolist() == [learner.predict(o, rng=again, **kwargs) for o in batch]
    assert np.array_equal(shared, again)  # the state advanced in place, identically
    # A seed starts afresh at every call, from the state new_state(seed) starts from.
    seeded = learner.predict(batch, rng=3, **kwargs)
    assert np.array_equal(seeded, learner.predict(batch, rng=3, **kwargs))
    assert np.array_equal(seeded, learner.predict(batch, rng=_rng.new_state(3), **kwargs))
    assert not np.array_equal(seeded, learner.predict(batch))  # and it does explore


def test_epsilon_one_is_uniform_and_zero_is_greedy_where_nothing_ties(learner):
    obs = observations(learner, 1, seed=2)[0]
    drawn = learner.predict(np.tile(obs, (400, 1)), deterministic=False, rng=0, epsilon=1.0)
    counts = np.bincount(drawn, minlength=learner.n_actions)
    assert counts.min() > 400 / learner.n_actions / 2  # every action, about as often
    # ε = 0: greedy, ties broken at random; where the greedy action is unique, it is it.
    batch = observations(learner, 60, seed=3)
    greedy = learner.predict(batch)
    zero = learner.predict(batch, deterministic=False, rng=5, epsilon=0.0)
    unique = [i for i, obs in enumerate(batch) if not _ties(learner, obs)]
    assert unique and np.array_equal(zero[unique], greedy[unique])


def _ties(learner, obs) -> bool:
    """Whether the greedy choice at ``obs`` is a tie (a table's rows, a network's head)."""
    i_t = learner.sample_time_index(None) if learner.hold_rule == 0 else 0
    if not hasattr(learner, "q_table_"):
        return False  # a network's float outputs do not tie
    idx = learner.rows(obs, i_t)
    if learner.hold_rule == 0:
        values = learner.q_table_.reshape(-1, learner.n_actions)[idx].mean(axis=0)
    else:
        values = learner.q_table_[:, idx].mean(axis=1).ravel()
    return int(np.sum(values == values.max())) > 1


def test_exploration_defaults_to_the_last_epsilon_of_the_schedule():
    assert final_epsilon(EpsilonSchedule.parse(0.3)) == 0.3
    assert final_epsilon(EpsilonSchedule(0.3, 0.1, "constant")) == 0.3  # constant: start
    assert final_epsilon(EpsilonSchedule(1.0, 0.04, "linear", 300)) == 0.04
    assert final_epsilon(EpsilonSchedule(0.5, 0.0, "exponential", 10)) == 0.0


def test_the_default_epsilon_is_the_learners_last(learner):
    batch = observations(learner, 50, seed=4)
    eps = final_epsilon(learner.epsilon)
    default = learner.predict(batch, deterministic=False, rng=11)
    assert np.array_equal(default, learner.predict(batch, deterministic=False, rng=11, epsilon=eps))


BAD = [
    ("short", lambda n: [0.0] * (n - 1), ValueError, "got an array of shape ({m},)"),
    ("long", lambda n: [0.0] * (n + 1), ValueError, "got an array of shape ({p},)"),
    ("scalar", lambda n: 0.0, ValueError, "got an array of shape ()"),
    ("wide batch", lambda n: [[0.0] * (n + 1)] * 2, ValueError, "got an array of shape (2, {p})"),
    ("ragged", lambda n: [[0.0] * n, [0.0]], ValueError, "got a ragged sequence"),
    ("nan", lambda n: [np.nan] + [0.0] * (n - 1), ValueError, "finite numbers"),
    ("inf in a batch", lambda n: [[0.0] * n, [0.0] * (n - 1) + [np.inf]], ValueError, "got inf"),
    ("strings", lambda n: ["a"] * n, TypeError, "got an array of dtype <U1"),
    ("objects", lambda n: [None] * n, TypeError, "got an array of dtype object"),
    ("a dict", lambda n: {"x": 0.0}, TypeError, "got an array of dtype object"),
]


@pytest.mark.parametrize(("case", "make", "error", "needle"), BAD, ids=[b[0] for b in BAD])
def test_a_bad_observation_is_refused_in_one_line(learner, case, make, error, needle):
    n = len(learner.obs_names)
    with pytest.raises(error) as caught:
        learner.predict(make(n))
    message = str(caught.value)
    assert "\n" not in message
    # What was expected (its size and the names of its parts), and what came.
    assert message.startswith("observation must be ")
    assert f"{n} " in message and ", ".join(learner.obs_names) in message
    assert needle.format(m=n - 1, p=n + 1) in message, message


def test_a_bad_argument_is_refused(learner):
    obs = observations(learner, 1)[0]
    with pytest.raises(TypeError, match=r"^rng must be a seed"):
        learner.predict(obs, deterministic=False, rng="seven")
    with pytest.raises(TypeError, match=r"^rng must be .* got an array of int64 \(3,\)"):
        learner.predict(obs, deterministic=False, rng=np.zeros(3, dtype=np.int64))
    with pytest.raises(TypeError, match=r"^deterministic must be True or False"):
        learner.predict(obs, deterministic="yes")
    with pytest.raises(ValueError, match=r"^epsilon"):
        learner.predict(obs, deterministic=False, epsilon=1.5)


def test_predict_hold_takes_one_observation_or_a_batch():
    adaptive = cfg.load("pendulum-constant", ["sdql.selection=adaptive"])
    learner = cfg.build_learner(adaptive).learn(100)
    batch = observations(learner, 30, seed=6)
    holds, actions = learner.predict_hold(batch)
    singles = [learner.predict_hold(obs) for obs in batch]
    assert holds.tolist() == [h for h, _ in singles] and actions.tolist() == [a for _, a in singles]
    assert all(type(h) is float and type(a) is int for h, a in singles)
    assert np.array_equal(actions, learner.predict(batch))
    candidates = np.asarray(learner.holds(), dtype=np.float64) * learner.best_sample_time_
    assert set(holds.tolist()) <= set(candidates.tolist())
    explored = learner.predict_hold(batch, deterministic=False, rng=1, epsilon=1.0)
    assert len(set(explored[0].tolist())) > 3  # the holds explored too
