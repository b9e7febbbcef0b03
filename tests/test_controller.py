"""``learner.controller()``: the policy under Stable-Baselines3's policy protocol, each
action held for its hold (``sdql.learn.controller``).

The replay tests run SB3's ``evaluate_policy`` on :func:`evaluation_pair` and find the
very rollouts of ``learner.evaluate`` with the same seed: the same successes and the
same number of environment steps in every episode.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from _network import SMALL_VALUE

import sdql  # noqa: F401 - registers the environments
from sdql.experiments import config as cfg
from sdql.learn import GymSDQL, QGrid
from sdql.learn.controller import HoldController, evaluation_pair

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")

EPISODES = 30

#: name -> (config, overrides, training episodes, sample_time of the evaluation).
REPLAYS = {
    "pendulum at T = 0.05 s": ("pendulum-constant", [], 200, 0.05),
    "pendulum, adaptive holds": ("pendulum-constant", ["sdql.selection=adaptive"], 300, None),
    "robot": ("robot-sdql", [], 300, None),
    "cartpole-v1 as shipped": ("cartpole-v1", [], 80, None),
    "cartpole-v1 at T = 0.06 s": (
        "cartpole-v1",
        ["sdql.sample_times=[0.02, 0.04, 0.06]"],
        80,
        0.06,
    ),
    "cartpole-v1, adaptive holds": (
        "cartpole-v1",
        ["sdql.sample_times=[0.02, 0.04, 0.08]", "sdql.selection=adaptive"],
        80,
        None,
    ),
}


def build(name: str):
    config, overrides, episodes, sample_time = REPLAYS[name]
    return cfg.build_learner(cfg.load(config, overrides)).learn(episodes), sample_time


def sb3_rollouts(controller, env, episodes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SB3's evaluate_policy, exploring (the evaluation breaks ties at random): per
    episode its success (info["success"] of its last step), steps and return."""
    evaluation = pytest.importorskip("stable_baselines3.common.evaluation")
    successes: list[bool] = []

    def last_step(local: dict, _: dict) -> None:
        if local["done"]:
            successes.append(bool(local["info"]["success"]))

    returns, lengths = evaluation.evaluate_policy(
        controller,
        env,
        n_eval_episodes=episodes,
        deterministic=False,
        callback=last_step,
        return_episode_rewards=True,
        warn=False,
    )
    return np.array(successes), np.array(lengths), np.array(returns)


def env_steps(learner, evaluation) -> np.ndarray:
    """Environment steps per rollout of ``learner.evaluate``: its primitive steps on a
    SampledDataEnv; CartPole-v1's return (+1 a step, no shaping) on the raw env."""
    if isinstance(learner, GymSDQL) and learner.inner_steps_ is not None:
        assert learner.shaping == "none"
        return evaluation.returns.astype(np.int64)
    return evaluation.primitive_steps


@pytest.mark.parametrize("name", list(REPLAYS))
def test_evaluate_policy_replays_evaluate_rollout_for_rollout(name):
    learner, sample_time = build(name)
    expected = learner.evaluate(EPISODES, seed=5, sample_time=sample_time)
    env, controller = evaluation_pair(learner, seed=5, sample_time=sample_time)
    successes, lengths, returns = sb3_rollouts(controller, env, EPISODES)
    assert np.array_equal(successes, expected.successes)
    assert np.array_equal(lengths, env_steps(learner, expected))
    assert len(set(lengths.tolist())) > 3  # rollouts that differ: the replay means something
    if learner.shaping == "none":
        assert np.array_equal(returns, expected.returns)


def test_the_replays_are_not_all_failures():
    # Small budgets, yet the comparison covers successes as well as failures.
    learner, _ = build("pendulum, adaptive holds")
    rate = learner.evaluate(EPISODES, seed=5).success_rate
    assert 0 < rate < 1


def test_gymsdql_on_a_sampled_data_env_replays_evaluate():
    # Its loop draws the task's uniforms from its own stream before each reset, to stay
    # aligned with SDQL's; the controller does the same.
    grid = QGrid((-50.0, -0.21, -0.35), (50.0, 0.21, 0.35), (5, 9, 9))
    learner = GymSDQL(gym.make("sdql/CartPole-v0"), grid, sample_times=(0.02, 0.04), seed=2)
    learner.learn(40)
    expected = learner.evaluate(EPISODES, seed=9)
    env, controller = evaluation_pair(learner, seed=9)
    successes, lengths, returns = sb3_rollouts(controller, env, EPISODES)
    assert np.array_equal(successes, expected.successes)
    assert np.array_equal(lengths, expected.primitive_steps)
    assert np.array_equal(returns, expected.returns)


def test_a_plain_gymnasium_loop_replays_evaluate():
    learner, _ = build("pendulum, adaptive holds")
    expected = learner.evaluate(10, seed=3)
    env, controller = evaluation_pair(learner, seed=3)
    successes, steps = [], []
    for _ in range(10):
        obs, _ = env.reset()
        state, n, done = None, 0, False
        while not done:
            action, state = controller.predict(obs, state, deterministic=False)
            assert type(action) is int
            obs, _, terminated, truncated, info = env.step(action)
            n, done = n + 1, terminated or truncated
        successes.append(info["success"])
        steps.append(n)
    assert successes == expected.successes.tolist()
    assert steps == expected.primitive_steps.tolist()


def test_a_decision_holds_its_steps_and_is_predicts_action():
    learner, _ = build("cartpole-v1 at T = 0.06 s")
    controller = learner.controller(sample_time=0.06)
    assert controller.hold_steps_.tolist() == [3, 3, 3] and controller.env_step_ == 0.02
    env = controller.make_env()
    assert env is not learner.env and env.spec.id == "CartPole-v1"
    obs, _ = env.reset(seed=0)
    state, actions, decided = None, [], []
    for step in range(30):
        if step % 3 == 0:
            decided.append(learner.predict(obs, sample_time=0.06))
        action, state = controller.predict(obs, state)
        assert state.shape == (1, 2) and state[0, 0] == 2 - step % 3  # steps left to hold
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert actions == [a for a in decided for _ in range(3)][: len(actions)]


def test_the_state_holds_per_environment_and_episode_start_resets_it():
    learner, _ = build("cartpole-v1 at T = 0.06 s")
    controller = learner.controller(sample_time=0.06)
    obs = np.zeros((2, 4))
    actions, state = controller.predict(obs)
    assert actions.shape == (2,) and state[:, 0].tolist() == [2, 2]
    _, state = controller.predict(obs, state, episode_start=np.array([False, True]))
    assert state[:, 0].tolist() == [1, 2]  # the second environment decided afresh
    _, state = controller.predict(obs, state, episode_start=np.array([False, False]))
    _, state = controller.predict(obs, state, episode_start=np.array([False, False]))
    assert state[:, 0].tolist() == [2, 0]  # the first one's hold ran out: a new decision
    with pytest.raises(ValueError, match=r"^state must be the \(n_envs, 2\) integer array"):
        controller.predict(np.zeros((3, 4)), state)
    with pytest.raises(ValueError, match=r"^episode_start must be 2 booleans"):
        controller.predict(obs, state, episode_start=[True])
    with pytest.raises(ValueError, match="observation must be 4 numbers"):
        controller.predict(np.zeros((2, 3)))


def test_vector_envs_under_evaluate_policy_run_each_env_as_it_runs_alone():
    vec_env = pytest.importorskip("stable_baselines3.common.vec_env")
    evaluation = pytest.importorskip("stable_baselines3.common.evaluation")
    learner, _ = build("cartpole-v1 at T = 0.06 s")
    controller = learner.controller(sample_time=0.06)

    def lengths(n_envs: int, seed: int, episodes: int) -> list[list[int]]:
        envs = vec_env.DummyVecEnv([controller.make_env for _ in range(n_envs)])
        envs.seed(seed)  # environment i gets seed + i
        per_env: list[list[int]] = [[] for _ in range(n_envs)]

        def last_step(local: dict, _: dict) -> None:
            if local["done"]:
                per_env[local["i"]].append(int(local["current_lengths"][local["i"]]))

        evaluation.evaluate_policy(
            controller, envs, n_eval_episodes=episodes, callback=last_step, warn=False
        )
        return per_env

    together = lengths(3, 10, 6)
    assert together == [lengths(1, 10 + i, 2)[0] for i in range(3)]


def test_an_adaptive_controller_holds_the_hold_predict_hold_chooses():
    learner, _ = build("pendulum, adaptive holds")
    controller = learner.controller()
    assert controller.sample_time_ == 0.01 and controller.hold_steps_.tolist() == list(range(1, 11))
    env = controller.make_env()
    assert env.unwrapped.sample_time == 0.01
    obs, _ = env.reset(seed=1)
    hold, action = learner.predict_hold(obs)
    got, state = controller.predict(obs)
    assert got == action and state[0, 0] == round(hold / 0.01) - 1
    with pytest.raises(ValueError, match=r"must be None or the primitive step 0\.01 s"):
        learner.controller(sample_time=0.05)


def test_a_network_controller_runs_under_evaluate_policy():
    pytest.importorskip("torch")
    evaluation = pytest.importorskip("stable_baselines3.common.evaluation")
    small = SMALL_VALUE
    learner = cfg.build_learner(cfg.load("cartpole-v1-network", small)).learn(10)
    controller = learner.controller()
    assert isinstance(controller, HoldController) and controller.hold_steps_.tolist() == [1]
    env = controller.make_env()  # the twin runs as the environment it twins
    assert env.spec.id == "CartPole-v1" and controller.env_step_ == 0.02
    obs, _ = env.reset(seed=0)
    assert controller.predict(obs)[0] == learner.predict(obs)
    _, lengths = evaluation.evaluate_policy(
        controller, env, n_eval_episodes=3, return_episode_rewards=True, warn=False
    )
    assert len(lengths) == 3
    with pytest.raises(ValueError, match="evaluation_pair replays the evaluations of SDQL"):
        evaluation_pair(learner)
