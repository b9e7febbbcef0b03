"""GymSDQL from Python on any space a table can take, with no adapter call: it adapts
``Discrete``, ``MultiDiscrete``, ``Tuple`` and ``Dict`` observations and bins ``Box``
actions itself (``action_bins``), exactly as a config does (``sdql.envs.spaces.adapt``),
and refuses a vector environment.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from sdql.experiments import config as cfg
from sdql.learn import GymSDQL, QGrid

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")


def python_twin(config_learner: Any, env: gym.Env, **extra: Any) -> GymSDQL:
    """A GymSDQL made from Python on ``env`` with the config learner's settings."""
    values = {**config_learner.shared_settings(), "inner_dt": config_learner.inner_dt, **extra}
    return GymSDQL(env, **values)


@pytest.mark.parametrize(
    ("name", "env_id", "kwargs", "cells"),
    [
        ("taxi-v4", "Taxi-v4", {}, 500),
        ("frozenlake-v1", "FrozenLake-v1", {"is_slippery": True}, 16),
    ],
)
def test_a_toy_text_env_learns_from_python_exactly_as_from_its_config(name, env_id, kwargs, cells):
    episodes = 40
    from_config = cfg.build_learner(cfg.load(name, [f"learning.episodes={episodes}"]))
    env = gym.make(env_id, **kwargs)
    learner = python_twin(from_config, env, success="terminated")  # no grid: one cell a value
    assert learner.grid.bins == (cells,) and learner.grid == from_config.grid
    assert learner.env is env  # kept as given
    from_config.learn(episodes)
    learner.learn(episodes)
    assert np.count_nonzero(learner.q_table_) > 0
    assert np.array_equal(learner.q_table_, from_config.q_table_)
    # predict takes the environment's own observations: an int, or a batch of them.
    obs, _ = env.reset(seed=1)
    assert type(obs) is int and learner.predict(obs) == from_config.predict([float(obs)])
    batch = np.arange(cells)
    assert learner.predict(batch).tolist() == [learner.predict(int(s)) for s in batch]
    with pytest.raises(ValueError, match=rf"integer in \[0, {cells - 1}\] \(Discrete\({cells}\)\)"):
        learner.predict(cells)


def test_a_tuple_observation_is_adapted_and_predicted_from_its_tuples():
    env = gym.make("Blackjack-v1")
    learner = GymSDQL(env, sample_times=(1.0,), inner_dt=1.0, success="info", seed=2).learn(30)
    assert learner.grid.bins == (32, 11, 2)
    assert learner.obs_names[1] == "obs[1] (Discrete(11))"
    obs, _ = env.reset(seed=0)
    assert isinstance(obs, tuple) and learner.predict(obs) in (0, 1)
    batch = (np.array([14, 20, 4]), np.array([3, 10, 1]), np.array([0, 1, 0]))
    singles = [learner.predict(tuple(int(p[i]) for p in batch)) for i in range(3)]
    assert learner.predict(batch).tolist() == singles
    with pytest.raises(ValueError, match=r"^observation must be a tuple of 3 parts"):
        learner.predict((14, 3))
    assert learner.evaluate(5).successes.shape == (5,)


class DictWorld(gym.Env):
    """A cell on a line of 4 and two flags; action 1 moves right, reaching 3 ends it."""

    observation_space = gym.spaces.Dict(
        {"cell": gym.spaces.Discrete(4), "flags": gym.spaces.MultiDiscrete([2, 3])}
    )
    action_space = gym.spaces.Discrete(2, start=-1)  # -1 stays, 0 moves

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.cell = 0
        return self._obs(), {}

    def _obs(self) -> dict[str, Any]:
        return {"cell": self.cell, "flags": np.array([self.cell % 2, self.cell % 3])}

    def step(self, action: int):
        self.cell = min(self.cell + (action == 0), 3)
        done = self.cell == 3
        return self._obs(), float(done), done, False, {}


def test_a_dict_observation_with_multidiscrete_parts_learns_and_predicts():
    env = gym.wrappers.TimeLimit(DictWorld(), max_episode_steps=20)
    learner = GymSDQL(env, sample_times=(1.0,), inner_dt=1.0, success="terminated", alpha=0.5)
    assert learner.grid.bins == (4, 2, 3)  # cell, then flags (the Dict's key order)
    learner.learn(200)
    obs, _ = env.reset(seed=0)
    assert learner.predict(obs) == 0  # moving on: an action of the space, start -1
    batch = {"cell": np.array([0, 1, 2]), "flags": np.array([[0, 0], [1, 1], [0, 2]])}
    assert learner.predict(batch).tolist() == [0, 0, 0]
    assert learner.evaluate(5).success_rate == 1.0
    with pytest.raises(ValueError, match=r"observation\['flags'\] must be 2 integers"):
        learner.predict({"cell": 0, "flags": np.array([0, 3])})


PENDULUM_GRID = QGrid((-1.0, -1.0, -8.0), (1.0, 1.0, 8.0), (5, 5, 5))


def test_binned_box_actions_learn_as_the_config_and_predict_the_bin_centres():
    raw = {
        "name": "p",
        "system": {"kind": "gymnasium", "id": "Pendulum-v1", "action_bins": 5},
        "task": {"success_return": -400.0},
        "learning": {
            "episodes": 3,
            "grid": {"low": [-1, -1, -8], "high": [1, 1, 8], "bins": [5] * 3},
        },
        "sdql": {"sample_times": [0.05]},
        "evaluation": {"episodes": 2},
    }
    from_config = cfg.build_learner(cfg.resolve(raw)).learn(3)
    env = gym.make("Pendulum-v1")
    learner = python_twin(from_config, env, grid=PENDULUM_GRID, action_bins=5).learn(3)
    assert learner.n_actions == 5 and learner.env is env
    assert np.array_equal(learner.q_table_, from_config.q_table_)
    obs, _ = env.reset(seed=0)
    action = learner.predict(obs)
    centres = [-1.6, -0.8, 0.0, 0.8, 1.6]
    assert action.shape == (1,) and action.dtype == np.float32
    assert np.isclose(action[0], centres, atol=1e-6).any()
    assert np.isclose(action[0], centres[from_config.predict(obs)], atol=1e-6)
    batch = np.stack([obs, -obs])
    assert learner.predict(batch).shape == (2, 1)
    env.step(action)  # an action of the Box space itself
    # The controller gives Box actions too, batched for a vector environment.
    actions, _ = learner.controller().predict(batch)
    assert actions.shape == (2, 1) and actions.dtype == np.float32


def test_a_saved_python_learner_is_made_again_from_its_raw_env(tmp_path):
    env = gym.make("Pendulum-v1")
    learner = GymSDQL(env, PENDULUM_GRID, sample_times=(0.05,), action_bins=[3], seed=4).learn(2)
    learner.save(tmp_path / "p.npz")
    loaded = GymSDQL.load(tmp_path / "p.npz")
    assert loaded.action_bins == [3] and loaded.env.spec.id == "Pendulum-v1"
    assert isinstance(loaded.env.action_space, gym.spaces.Box)
    assert np.array_equal(loaded.q_table_, learner.q_table_)
    obs = np.array([1.0, 0.0, 0.5])
    assert np.array_equal(loaded.predict(obs), learner.predict(obs))


@pytest.mark.parametrize(
    "make",
    [
        lambda: gym.make_vec("CartPole-v1", num_envs=2),
        lambda: gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 2),
    ],
    ids=["make_vec", "SyncVectorEnv"],
)
def test_a_vector_env_is_refused_with_what_to_pass_instead(make):
    with pytest.raises(ValueError) as caught:
        GymSDQL(make(), QGrid((-1.0,) * 4, (1.0,) * 4, (3,) * 4), sample_times=(0.02,))
    message = str(caught.value)
    assert "\n" not in message
    assert "env is a vector env" in message and "of 2 copies" in message
    assert "pass gymnasium.make(id) instead of gymnasium.make_vec(id)" in message


@pytest.mark.parametrize(
    ("env_id", "grid", "bins", "needle"),
    [
        ("CartPole-v1", None, None, r"^grid is required: .*continuous: obs\[0\], obs\[1\]"),
        ("Taxi-v4", QGrid((0.0,), (499.0,), (100,)), None, r"^grid does not fit obs \(Discrete"),
        ("Taxi-v4", None, 4, r"^action_bins bins a Box action space"),
        ("Pendulum-v1", PENDULUM_GRID, None, r"set action_bins = N"),
        ("Pendulum-v1", PENDULUM_GRID, 1, r"^action_bins must be an int >= 2"),
    ],
)
def test_a_grid_or_bins_that_do_not_fit_are_refused_naming_the_argument(env_id, grid, bins, needle):
    with pytest.raises(ValueError, match=needle):
        GymSDQL(gym.make(env_id), grid, action_bins=bins, sample_times=(0.05,), inner_dt=0.05)
