"""N copies of a compiled plant and task as one Gymnasium vector environment.

Covers: each registered environment's vector env equals N of its single environments
step for step (observations, rewards, ends, success, outcome), through resets; the
autoreset of Gymnasium 1.x (the step after an end resets, reward 0); seeds per copy;
a sample time per copy; the compiled twins, copy for copy against one-copy vector envs;
``gymnasium.make_vec`` for every registered id; bad input in one line.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sdql  # noqa: F401 - registers the environments
from sdql.envs import ENV_IDS, TWIN_VECTOR_IDS
from sdql.envs.vector import SampledDataVectorEnv
from sdql.tasks.base import OUTCOME_NAMES

STEPS = 400
N = 5


def _singles(env_id: str, n: int, seed: int) -> list[gym.Env]:
    envs = [gym.make(env_id).unwrapped for _ in range(n)]
    for i, env in enumerate(envs):
        env.reset(seed=seed + i)
    return envs


def _vector_of(env: gym.Env, n: int) -> SampledDataVectorEnv:
    return SampledDataVectorEnv(env.plant, env.task, env.sample_time, num_envs=n, h=env.h)


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_the_vector_env_is_n_single_envs_step_for_step(env_id):
    singles = _singles(env_id, N, seed=11)
    vector = _vector_of(singles[0], N)
    obs, _ = vector.reset(seed=11)
    assert np.array_equal(obs, np.array([e._obs for e in singles]))
    actions = np.random.default_rng(0).integers(0, vector.single_action_space.n, (STEPS, N))
    ended = np.zeros(N, dtype=bool)
    ends = 0
    for t in range(STEPS):
        obs, rewards, terminated, truncated, info = vector.step(actions[t])
        for i, env in enumerate(singles):
            if ended[i]:  # the step after an end resets, whatever the action
                expected, _ = env.reset()
                assert np.array_equal(obs[i], expected) and rewards[i] == 0.0
                assert not terminated[i] and not truncated[i]
                ended[i] = False
                continue
            expected, reward, term, trunc, single_info = env.step(int(actions[t, i]))
            assert np.array_equal(obs[i], expected), (t, i)
            assert (rewards[i], terminated[i], truncated[i]) == (reward, term, trunc)
            if term or trunc:
                assert info["_success"][i] and info["success"][i] == single_info["success"]
                assert OUTCOME_NAMES[int(info["outcome"][i])] == single_info["outcome"]
                ended[i] = True
                ends += 1
    assert ends > 0  # the resets were exercised


def test_a_copy_may_hold_its_own_sample_time():
    singles = _singles("sdql/HeadingRobot-v0", 2, seed=4)
    singles[1].reset(seed=5, options={"sample_time": 0.2})
    vector = _vector_of(singles[0], 2)
    vector.reset(seed=4, options={"sample_time": [0.07, 0.2]})
    for t in range(30):
        obs, *_ = vector.step(np.array([t % 3, (t + 1) % 3]))
        assert np.array_equal(obs[0], singles[0].step(t % 3)[0])
        assert np.array_equal(obs[1], singles[1].step((t + 1) % 3)[0])


def test_seeds_per_copy_repeat_and_differ():
    vector = gym.make_vec("sdql/PlanarRobot-v0", num_envs=3)
    first, _ = vector.reset(seed=[7, 8, 9])
    again, _ = vector.reset(seed=7)  # seeds 7, 8, 9
    assert np.array_equal(first, again)
    other, _ = vector.reset(seed=[9, 8, 7])
    assert np.array_equal(other[::-1], first)
    assert not np.array_equal(vector.reset(seed=100)[0], first)


@pytest.mark.parametrize("env_id", sorted(TWIN_VECTOR_IDS))
def test_a_twin_copy_for_copy_equals_a_one_copy_twin(env_id):
    vector = gym.make_vec(env_id, num_envs=N)
    obs, _ = vector.reset(seed=3)
    ones = [gym.make_vec(env_id, num_envs=1) for _ in range(N)]
    for i, one in enumerate(ones):
        assert np.array_equal(one.reset(seed=3 + i)[0][0], obs[i])
    actions = np.random.default_rng(1).integers(0, vector.single_action_space.n, (STEPS, N))
    for t in range(STEPS):
        got = vector.step(actions[t])
        for i, one in enumerate(ones):
            want = one.step(actions[t, i : i + 1])
            for g, w in zip(got[:4], want[:4], strict=True):
                assert g[i] == w[0] if g.ndim == 1 else np.array_equal(g[i], w[0])


def test_the_cartpole_twin_ends_episodes_as_gymnasium_does():
    # Random pushes: CartPole-v1's episodes last about 22 steps, each step rewarded +1.
    vector = gym.make_vec("sdql/CartPoleTwin-v1", num_envs=64)
    vector.reset(seed=0)
    rng = np.random.default_rng(0)
    returns, running, restarting = [], np.zeros(64), np.zeros(64, dtype=bool)
    for _ in range(1500):
        _, rewards, terminated, truncated, _ = vector.step(rng.integers(0, 2, 64))
        assert np.all(rewards[~restarting] == 1.0) and np.all(rewards[restarting] == 0.0)
        running += rewards
        restarting = terminated | truncated
        returns += running[restarting].tolist()
        running[restarting] = 0.0
    assert 18.0 < np.mean(returns) < 27.0


def test_spaces_and_bad_input():
    vector = gym.make_vec("sdql/HeadingRobot-v0", num_envs=4)
    with pytest.raises(RuntimeError, match="reset"):
        vector.step(np.zeros(4, dtype=np.int64))
    obs, _ = vector.reset(seed=0)
    assert vector.observation_space.contains(obs)
    assert vector.action_space.contains(vector.action_space.sample())
    assert vector.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    for bad in (np.zeros(3, dtype=np.int64), np.array([0, 1, 2, 3]), np.zeros(4)):
        with pytest.raises(ValueError) as caught:
            vector.step(bad)
        assert "\n" not in str(caught.value) and "actions must be" in str(caught.value)
    with pytest.raises(ValueError, match="sample_time"):
        vector.reset(options={"sample_time": [0.07, -1.0, 0.07, 0.07]})
    with pytest.raises(ValueError, match="unknown reset option"):
        vector.reset(options={"goal": [0, 0]})
