"""The compiled vector env resetting in the step a copy ends (SAME_STEP), and as a
Stable-Baselines3 VecEnv: step for step the same as SB3's DummyVecEnv over single envs,
and SB3's DQN trains on it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import sdql  # noqa: F401 - registers the environments
from sdql.envs.sb3 import SB3VecEnv

sb3 = pytest.importorskip("stable_baselines3")

N = 4
STEPS = 300


def test_same_step_is_next_step_without_the_reset_steps():
    """SAME_STEP returns, at an end, the next episode's first observation (final one in
    info), where NEXT_STEP returns the last and resets on the step after."""
    same = gym.make_vec("sdql/PlanarRobot-v0", num_envs=N, autoreset_mode="SameStep")
    nxt = gym.make_vec("sdql/PlanarRobot-v0", num_envs=N)
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    rng = np.random.default_rng(0)
    obs_s, _ = same.reset(seed=3)
    obs_n, _ = nxt.reset(seed=3)
    np.testing.assert_array_equal(obs_s, obs_n)
    ends = 0
    for _ in range(STEPS):
        actions = rng.integers(0, same.single_action_space.n, N)
        obs_s, r_s, term_s, trunc_s, info_s = same.step(actions)
        obs_n, r_n, term_n, trunc_n, info_n = nxt.step(actions)
        np.testing.assert_array_equal(r_s, r_n)
        np.testing.assert_array_equal(term_s, term_n)
        ended = term_n | trunc_n
        if ended.any():
            ends += int(ended.sum())
            for i in np.flatnonzero(ended):
                np.testing.assert_array_equal(info_s["final_obs"][i], obs_n[i])
            assert (info_s["_final_obs"] == ended).all()
            # NEXT_STEP's reset step: every other copy steps; the ended ones start.
            obs_n, *_ = nxt.step(np.where(ended, 0, rng.integers(0, 1, N)))
            # Re-synchronise: the ended copies' first observations agree.
            for i in np.flatnonzero(ended):
                np.testing.assert_array_equal(obs_s[i], obs_n[i])
            break
    assert ends > 0


def test_sb3_vecenv_equals_dummy_vec_env_over_single_envs_step_for_step():
    from stable_baselines3.common.vec_env import DummyVecEnv

    ours = SB3VecEnv(gym.make_vec("sdql/CartPoleTwin-v1", num_envs=N, autoreset_mode="SameStep"))
    theirs = DummyVecEnv([lambda: gym.make("CartPole-v1") for _ in range(N)])
    # The twin's own single env is Gymnasium's CartPole, twinned in compiled code.
    ours.seed(7)
    theirs.seed(7)
    np.testing.assert_allclose(ours.reset(), theirs.reset(), rtol=0, atol=1e-6)
    rng = np.random.default_rng(1)
    done_seen = 0
    for _ in range(STEPS):
        actions = rng.integers(0, 2, N)
        o1, r1, d1, i1 = ours.step(actions)
        o2, r2, d2, i2 = theirs.step(actions)
        np.testing.assert_array_equal(d1, d2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-4)
        for a, b, done in zip(i1, i2, d1, strict=True):
            if done:
                done_seen += 1
                np.testing.assert_allclose(a["terminal_observation"], b["terminal_observation"], rtol=0, atol=1e-4)
                assert a["TimeLimit.truncated"] == b.get("TimeLimit.truncated", False)
    assert done_seen > 0


def test_sb3_dqn_trains_on_the_compiled_vector_env():
    from stable_baselines3 import DQN
    from stable_baselines3.common.evaluation import evaluate_policy

    venv = SB3VecEnv(gym.make_vec("sdql/CartPoleTwin-v1", num_envs=N, autoreset_mode="SameStep"))
    model = DQN("MlpPolicy", venv, learning_starts=100, seed=0, device="cpu")
    model.learn(600)
    mean, _ = evaluate_policy(model, venv, n_eval_episodes=4)
    assert np.isfinite(mean) and mean >= 1.0


def test_sb3vecenv_refuses_a_next_step_vector_env():
    with pytest.raises(ValueError, match="autoreset_mode='SameStep'"):
        SB3VecEnv(gym.make_vec("sdql/CartPoleTwin-v1", num_envs=2))
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        gym.make_vec("sdql/CartPoleTwin-v1", num_envs=2, autoreset_mode="Disabled")
