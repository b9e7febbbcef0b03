"""The Gymnasium environments and ``SampleTimeWrapper``.

Covers the Gymnasium API contract (``check_env``, seeded determinism, pickling), the
task semantics of the dissertation (pendulum Eq. 3.40–3.43, §3.4.1; robot goal and
arena rewards, §2.4 and §3.4.2), the reset options, input validation, and that an
environment step is the same compiled integrator and task code the training uses.
"""

from __future__ import annotations

import math
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sdql  # noqa: F401 - registers the environments
from sdql.envs import ENV_IDS, SampleTimeWrapper
from sdql.integrate import advance, step_plan
from sdql.tasks import BOUNDARY, GOAL, RUNNING, BalanceTask, HeadingGoalTask, PlanarGoalTask
from sdql.tasks.balance import balance_evaluate
from sdql.tasks.navigation import START_REDRAWS, goal_evaluate

CARTPOLE = "sdql/CartPole-v0"
PLANAR = "sdql/PlanarRobot-v0"
HEADING = "sdql/HeadingRobot-v0"
SPEED_HEADING = "sdql/SpeedHeadingRobot-v0"
ROBOTS = (PLANAR, HEADING, SPEED_HEADING)
HEADING_ROBOTS = (HEADING, SPEED_HEADING)

# Every registered id with its defaults, plus the heading orders that change the state.
ENV_CASES = [
    *((env_id, {}) for env_id in ENV_IDS),
    (HEADING, {"heading_order": 2}),
    (SPEED_HEADING, {"heading_order": 2}),
    (SPEED_HEADING, {"heading_order": 1}),
]
ENV_CASE_IDS = [
    env_id.removeprefix("sdql/") + "".join(f"-{k}={v}" for k, v in kwargs.items())
    for env_id, kwargs in ENV_CASES
]
ROBOT_CASES = [case for case in ENV_CASES if case[0] in ROBOTS]
ROBOT_CASE_IDS = [i for i, case in zip(ENV_CASE_IDS, ENV_CASES, strict=True) if case[0] in ROBOTS]
HEADING_CASES = [case for case in ENV_CASES if case[0] in HEADING_ROBOTS]
HEADING_CASE_IDS = [
    i for i, case in zip(ENV_CASE_IDS, ENV_CASES, strict=True) if case[0] in HEADING_ROBOTS
]

env_cases = pytest.mark.parametrize(("env_id", "kwargs"), ENV_CASES, ids=ENV_CASE_IDS)
robot_cases = pytest.mark.parametrize(("env_id", "kwargs"), ROBOT_CASES, ids=ROBOT_CASE_IDS)
heading_cases = pytest.mark.parametrize(("env_id", "kwargs"), HEADING_CASES, ids=HEADING_CASE_IDS)


#: Checker warnings that are not about the code under test: Gymnasium warns when a
#: wrapper (not a base env) is checked, about Pendulum-v1's non-normalised actions, and
#: about unbounded Box observations (sdql's observations are physical quantities
#: without natural bounds; pyproject.toml's filterwarnings says so too).
IGNORED_CHECKER_WARNINGS = (
    "is different from the unwrapped version",
    "symmetric and normalized space",
    "Box observation space (minimum|maximum) value",
)


def checked(env) -> None:
    """``check_env`` with every warning it gives, but the ignored ones, an error.

    ``check_env`` raises on a broken contract and only warns on softer problems
    (observations outside their space, non-deterministic resets ...): a warning here
    fails the test, so the test checks both.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    problems = [
        str(w.message)
        for w in caught
        if not any(re.search(pattern, str(w.message)) for pattern in IGNORED_CHECKER_WARNINGS)
    ]
    assert problems == [], f"check_env warned: {problems}"


def make(env_id: str, **kwargs):
    """The unwrapped environment (no passive checker or order enforcing in the way)."""
    return gym.make(env_id, **kwargs).unwrapped


def rollout(env, seed: int, actions) -> list:
    """Every (obs, reward, terminated, truncated, info, state) of a fixed action sequence.

    An episode that ends is reset without a seed, so the continuation of the seeded
    generator is covered too.
    """
    obs, info = env.reset(seed=seed)
    record = [(obs, info, env.unwrapped.state.copy())]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        record.append((obs, reward, terminated, truncated, info, env.unwrapped.state.copy()))
        if terminated or truncated:
            obs, info = env.reset()
            record.append((obs, info, env.unwrapped.state.copy()))
    return record


def assert_same(a, b) -> None:
    """Exact, recursive equality of rollout records (arrays compared bit for bit)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_same(a[key], b[key])
    elif isinstance(a, tuple | list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
        assert a.dtype == b.dtype
    else:
        assert type(a) is type(b)
        assert a == b


def fixed_actions(env, n: int = 200, seed: int = 1234) -> list[int]:
    return [int(a) for a in np.random.default_rng(seed).integers(env.action_space.n, size=n)]


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


# --------------------------------------------------------------------------- API contract


def test_registered_ids():
    assert set(ENV_IDS) == {CARTPOLE, PLANAR, HEADING, SPEED_HEADING, "sdql/Quadrotor-v0"}
    for env_id in ENV_IDS:
        assert env_id in gym.registry


@env_cases
def test_check_env(env_id, kwargs):
    checked(make(env_id, **kwargs))


def test_checked_fails_on_a_warning():
    """The check above can fail: a step's observation outside its space is only a
    warning of check_env (a reset's is an error), and ``checked`` makes it a failure."""

    class Outside(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float64)
        action_space = gym.spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return np.array([0.0]), {}

        def step(self, action):
            return np.array([5.0]), 0.0, True, False, {}

    with pytest.raises(AssertionError, match="check_env warned"):
        checked(Outside())


@env_cases
def test_seeded_rollouts_are_identical(env_id, kwargs):
    first = make(env_id, **kwargs)
    actions = fixed_actions(first)
    record = rollout(first, 7, actions)
    assert_same(record, rollout(make(env_id, **kwargs), 7, actions))
    # The same environment object, reseeded, repeats itself as well.
    assert_same(record, rollout(first, 7, actions))
    # A different seed gives a different start.
    assert not np.array_equal(record[0][2], rollout(first, 8, actions[:1])[0][2])


@env_cases
def test_pickle_round_trip(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    clone = pickle.loads(pickle.dumps(env))
    assert type(clone.unwrapped) is type(env.unwrapped)
    assert clone.unwrapped.plant == env.unwrapped.plant
    assert clone.unwrapped.task == env.unwrapped.task
    obs, info = env.reset(seed=3)
    clone_obs, clone_info = clone.reset(seed=3)
    assert_same((obs, info), (clone_obs, clone_info))
    assert_same(env.step(1), clone.step(1))
    np.testing.assert_array_equal(env.unwrapped.state, clone.unwrapped.state)

    # Mid-episode: the state, the controller memory and the generator travel along.
    for action in fixed_actions(env, 10):
        env.step(action)
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(clone.unwrapped.state, env.unwrapped.state)
    assert clone.unwrapped.time == env.unwrapped.time
    actions = fixed_actions(env, 30, seed=99)
    assert_same([env.step(a) for a in actions], [clone.step(a) for a in actions])
    assert_same(env.reset(), clone.reset())


@env_cases
def test_state_layout_follows_the_plant(env_id, kwargs):
    env = make(env_id, **kwargs)
    env.reset(seed=0)
    assert env.state.shape == (len(env.plant.state_names),)
    assert env.state.dtype == np.float64
    if "heading_order" in kwargs:
        assert env.plant.heading_order == kwargs["heading_order"]
        assert ("psi_dot" in env.plant.state_names) == (kwargs["heading_order"] == 2)
    if env_id in HEADING_ROBOTS:
        assert env.plant.state_names[env.task.psi_index] == "psi"


def test_speed_heading_defaults():
    env = make(SPEED_HEADING)
    assert env.plant.heading_order == 2
    assert env.plant.max_speed == 2.0
    assert env.task.speed_index == env.plant.state_names.index("speed")
    assert env.task.speed_command == env.plant.max_speed


@env_cases
def test_env_step_is_the_compiled_integrator_and_task(env_id, kwargs):
    env = make(env_id, **kwargs)
    _, observe_fn, _, evaluate_fn = env.task.kernels
    tp = env.task.as_array()
    for sample_time in (None, 0.015):
        options = None if sample_time is None else {"sample_time": sample_time}
        env.reset(seed=5, options=options)
        T = env.sample_time
        for action in fixed_actions(env, 20, seed=5):
            before = env.state.copy()
            obs, reward, terminated, truncated, info = env.step(action)
            expected = advance(env.plant, before, info["command"], T, env.h)
            np.testing.assert_array_equal(env.state, expected)
            assert info["rk4_steps"] == step_plan(T, env.h)[0]
            r_c, status = evaluate_fn(expected, tp)
            assert reward == r_c
            assert terminated == (status != RUNNING)
            expected_obs = np.empty_like(obs)
            observe_fn(expected, before, np.zeros(env.task.n_ctrl), T, tp, expected_obs)
            np.testing.assert_array_equal(obs, expected_obs)
            if terminated or truncated:
                break


@env_cases
def test_sample_time_option(env_id, kwargs):
    env = make(env_id, **kwargs)
    _, info = env.reset(seed=0, options={"sample_time": 0.03})
    assert env.sample_time == 0.03
    assert info == {"time": 0.0, "sample_time": 0.03}
    for n in range(1, 11):
        _, _, terminated, truncated, info = env.step(0)
        assert info["time"] == pytest.approx(0.03 * n, rel=1e-12)
        assert info["rk4_steps"] == 3
        if terminated or truncated:
            break
    # The sample time stays until it is changed again.
    _, info = env.reset(seed=0)
    assert info["sample_time"] == 0.03
    _, _, _, _, info = env.step(0)
    assert info["time"] == pytest.approx(0.03)


@env_cases
@pytest.mark.parametrize("bad", [0, -1, math.nan, math.inf, "0.01", None])
def test_invalid_sample_time(env_id, kwargs, bad):
    with pytest.raises(ValueError, match="sample_time"):
        gym.make(env_id, sample_time=bad, **kwargs)
    env = make(env_id, **kwargs)
    with pytest.raises(ValueError, match="sample_time"):
        env.reset(options={"sample_time": bad})


@env_cases
def test_invalid_h(env_id, kwargs):
    with pytest.raises(ValueError, match="h must be > 0"):
        gym.make(env_id, h=0.0, **kwargs)


@env_cases
def test_unknown_reset_option(env_id, kwargs):
    env = make(env_id, **kwargs)
    with pytest.raises(ValueError, match=r"unknown reset option.*'speed'"):
        env.reset(seed=0, options={"speed": 3})


def test_goal_option_is_rejected_by_the_pendulum():
    with pytest.raises(ValueError, match="goal is not an option of BalanceTask"):
        make(CARTPOLE).reset(options={"goal": [3, 6]})


@env_cases
def test_invalid_action(env_id, kwargs):
    env = make(env_id, **kwargs)
    env.reset(seed=0)
    n = env.action_space.n
    for bad in (-1, n, n + 10):
        with pytest.raises(ValueError, match=rf"action must be an integer in \[0, {n - 1}\]"):
            env.step(bad)
    # Gymnasium's own action type is accepted.
    env.step(np.int64(n - 1))


@pytest.mark.parametrize("bad", [1.5, "1"], ids=["float", "str"])
def test_non_integer_action_is_rejected(bad):
    env = make(PLANAR)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


# --------------------------------------------------------------------------- pendulum

DEG = math.radians


@pytest.mark.parametrize(
    ("theta_deg", "rate_deg", "reward", "status"),
    [
        (0.0, 0.0, 10.0, RUNNING),
        (0.5, -1.5, 10.0, RUNNING),
        (-0.99, 1.99, 10.0, RUNNING),
        (1.0, 0.0, 0.0, RUNNING),  # the goal box is open: |θ| < 1°
        (0.0, 2.0, 0.0, RUNNING),  # and |θ̇| < 2°/s
        (0.5, 3.0, 0.0, RUNNING),
        (1.5, 1.0, 0.0, RUNNING),
        (-5.0, 0.0, 0.0, RUNNING),
        (11.9, 19.9, 0.0, RUNNING),
        (12.0, 0.0, 0.0, RUNNING),  # the limits are strict too: |θ| > 12°
        (0.0, 20.0, 0.0, RUNNING),  # and |θ̇| > 20°/s
        (12.1, 0.0, -10.0, BOUNDARY),
        (-13.0, 0.0, -10.0, BOUNDARY),
        (45.0, -50.0, -10.0, BOUNDARY),
        (5.0, 25.0, -10.0, RUNNING),  # too fast: penalised but not terminal
        (-5.0, -25.0, -10.0, RUNNING),
        (0.5, 21.0, -10.0, RUNNING),
    ],
)
def test_balance_reward(theta_deg, rate_deg, reward, status):
    tp = BalanceTask().as_array()
    # The cart's position and velocity play no part in the reward (§3.4.1).
    for x, x_dot in ((0.0, 0.0), (1e6, -50.0)):
        state = np.array([x, x_dot, DEG(theta_deg), DEG(rate_deg)])
        assert balance_evaluate(state, tp) == (reward, status)


@pytest.mark.parametrize(
    "state",
    [
        [0.0, 0.0, math.nan, 0.0],
        [0.0, 0.0, 0.0, math.nan],
        [0.0, 0.0, math.inf, 0.0],
        [0.0, 0.0, 0.0, -math.inf],
    ],
)
def test_balance_non_finite_state_is_a_boundary(state):
    assert balance_evaluate(np.array(state), BalanceTask().as_array()) == (-10.0, BOUNDARY)


def test_balance_thresholds_follow_the_task():
    task = BalanceTask(fail_theta_deg=30.0, reward_goal=1.0, reward_fail=-2.0)
    tp = task.as_array()
    assert balance_evaluate(np.array([0.0, 0.0, DEG(20.0), 0.0]), tp) == (0.0, RUNNING)
    assert balance_evaluate(np.array([0.0, 0.0, DEG(31.0), 0.0]), tp) == (-2.0, BOUNDARY)
    assert balance_evaluate(np.array([0.0, 0.0, 0.0, 0.0]), tp) == (1.0, RUNNING)


def test_balance_rewards_through_a_step():
    env = make(CARTPOLE)
    env.reset(seed=0)
    env.state[:] = [0.0, 0.0, DEG(13.0), 0.0]
    _, reward, terminated, truncated, info = env.step(2)
    assert (reward, terminated, truncated) == (-10.0, True, False)
    assert info["outcome"] == "boundary"
    assert info["success"] is False

    env.reset(seed=0)
    env.state[:] = [0.0, 0.0, DEG(5.0), DEG(25.0)]
    _, reward, terminated, truncated, info = env.step(2)
    assert (reward, terminated, truncated) == (-10.0, False, False)
    assert info["outcome"] == "running"

    env.reset(seed=0)
    env.state[:] = [0.0, 0.0, 0.0, 0.0]
    _, reward, terminated, _, _ = env.step(2)  # F = 0 at the upright equilibrium
    assert (reward, terminated) == (10.0, False)
    np.testing.assert_array_equal(env.state, 0.0)

    env.reset(seed=0)
    env.state[:] = [0.0, 0.0, math.nan, 0.0]
    _, reward, terminated, _, info = env.step(2)
    assert (reward, terminated, info["outcome"]) == (-10.0, True, "boundary")


def pd_action(env) -> int:
    """Nearest available force to a PD law on the pendulum (keeps it up from ±10°)."""
    x, x_dot, theta, theta_dot = env.state
    force = 200.0 * theta + 60.0 * theta_dot + x_dot + 0.5 * x
    return int(np.argmin(np.abs(np.array(env.forces) - force)))


@pytest.mark.parametrize(("sample_time", "n_steps"), [(0.01, 500), (0.02, 250), (0.03, 167)])
def test_balance_truncates_at_final_time(sample_time, n_steps):
    env = make(CARTPOLE, sample_time=sample_time)
    env.reset(seed=0)
    env.state[:] = [0.0, 0.0, DEG(-8.0), 0.0]
    rewards = []
    for step in range(1, n_steps + 1):
        _, reward, terminated, truncated, info = env.step(pd_action(env))
        rewards.append(reward)
        assert not terminated
        assert abs(env.state[2]) < DEG(12.0)
        if step < n_steps:
            assert not truncated, f"truncated early at step {step}"
            assert info["outcome"] == "running"
            assert info["success"] is False
    assert truncated
    assert info["outcome"] == "timeout"
    assert info["success"] is True
    assert info["time"] == pytest.approx(sample_time * n_steps, rel=1e-12)
    assert info["time"] >= 5.0 - 1e-9
    assert -10.0 not in rewards  # the controller never exceeds 12° or 20°/s


def test_balance_truncation_follows_max_time():
    env = make(CARTPOLE, task=BalanceTask(max_time=2.0))
    env.reset(seed=0)
    env.state[:] = [0.0, 0.0, DEG(1.5), 0.0]
    for step in range(1, 201):
        _, _, terminated, truncated, info = env.step(pd_action(env))
        assert not terminated
        assert truncated == (step == 200)
    assert info["outcome"] == "timeout"
    assert info["success"] is True


def test_balance_initial_state():
    env = make(CARTPOLE)
    thetas = []
    for seed in range(100):
        obs, info = env.reset(seed=seed)
        x, x_dot, theta, theta_dot = env.state
        assert (x, x_dot, theta_dot) == (0.0, 0.0, 0.0)
        assert abs(theta) <= DEG(10.0)
        np.testing.assert_array_equal(obs, [0.0, theta, theta_dot])
        assert info == {"time": 0.0, "sample_time": 0.01}
        thetas.append(theta)
    assert min(thetas) < DEG(-5.0) and max(thetas) > DEG(5.0)

    env = make(CARTPOLE, task=BalanceTask(initial_theta_deg=(-3, -2), initial_theta_dot_deg=(1, 4)))
    for seed in range(20):
        env.reset(seed=seed)
        assert DEG(-3.0) <= env.state[2] <= DEG(-2.0)
        assert DEG(1.0) <= env.state[3] <= DEG(4.0)


@pytest.mark.parametrize("sample_time", [0.01, 0.05])
def test_balance_acceleration_estimate(sample_time):
    env = make(CARTPOLE, sample_time=sample_time)
    env.reset(seed=2)
    env.state[2] = 0.0  # start upright so the random forces run for a while
    previous = env.state.copy()
    for action in fixed_actions(env, 60, seed=2):
        obs, _, terminated, truncated, _ = env.step(action)
        state = env.state.copy()
        assert obs[0] == (state[1] - previous[1]) / sample_time  # Eq. 3.40
        np.testing.assert_array_equal(obs[1:], state[2:])
        previous = state
        if terminated or truncated:
            break


def test_balance_forces():
    env = make(CARTPOLE)
    assert env.forces == (-40.0, -20.0, 0.0, 20.0, 40.0)
    assert env.action_space == gym.spaces.Discrete(5)
    for action, force in enumerate(env.forces):
        env.reset(seed=0)
        _, _, _, _, info = env.step(action)
        np.testing.assert_array_equal(info["command"], [force])
    assert make(CARTPOLE, task=BalanceTask(forces=(-1.0, 1.0))).forces == (-1.0, 1.0)


# --------------------------------------------------------------------------- robots


def toward(env, command, target) -> int:
    """Greedy action toward ``target``: the planar robot moves its command, the heading
    robots turn their commanded heading (taken from the heading, Eq. 3.55)."""
    x, y = env.state[0], env.state[1]
    if isinstance(env.task, PlanarGoalTask):
        s = env.task.step
        moves = [(0, s), (0, -s), (s, 0), (-s, 0), (0, 0)]
        dist = [
            math.hypot(command[0] + dx - target[0], command[1] + dy - target[1]) for dx, dy in moves
        ]
        return int(np.argmin(dist))
    psi = env.state[env.task.psi_index]
    desired = math.atan2(target[1] - y, target[0] - x)
    errors = [abs(wrap(psi + DEG(c) - desired)) for c in env.task.heading_changes_deg]
    return int(np.argmin(errors))


def drive(env, target, max_steps: int = 2000):
    """Steer greedily toward ``target`` until the episode ends; the last step's result."""
    command = env.state[:2].copy()
    for _ in range(max_steps):
        obs, reward, terminated, truncated, info = env.step(toward(env, command, target))
        command = info["command"]
        if terminated or truncated:
            return obs, reward, terminated, truncated, info
        assert reward == 0.0
    raise AssertionError("the episode did not end")


def in_box(x, y, goal, tol=1.0) -> bool:
    return abs(x - goal[0]) <= tol and abs(y - goal[1]) <= tol


@robot_cases
@pytest.mark.parametrize("seed", [0, 1])
def test_robot_reaches_goal(env_id, kwargs, seed):
    env = make(env_id, **kwargs)
    env.reset(seed=seed)
    _, reward, terminated, truncated, info = drive(env, env.task.goal)
    assert (reward, terminated, truncated) == (100.0, True, False)
    assert info["outcome"] == "goal"
    assert info["success"] is True
    assert in_box(env.state[0], env.state[1], env.task.goal)


@robot_cases
@pytest.mark.parametrize("seed", [0, 1])
def test_robot_leaves_arena(env_id, kwargs, seed):
    env = make(env_id, **kwargs)
    env.reset(seed=seed)
    start = env.state[:2].copy()
    away = start - np.array(env.task.goal)
    target = start + 40.0 * away / np.linalg.norm(away)
    _, reward, terminated, truncated, info = drive(env, target)
    assert (reward, terminated, truncated) == (-10.0, True, False)
    assert info["outcome"] == "boundary"
    assert info["success"] is False
    assert max(abs(env.state[0]), abs(env.state[1])) > 10.0


@robot_cases
def test_robot_goal_option(env_id, kwargs):
    env = make(env_id, **kwargs)
    obs, _ = env.reset(seed=4, options={"goal": [3, 6]})
    assert env.task.goal == (3.0, 6.0)
    assert not in_box(obs[0], obs[1], (3.0, 6.0))
    tp = env.task.as_array()
    state = np.zeros_like(env.state)
    state[:2] = [3.5, 5.2]
    assert goal_evaluate(state, tp) == (100.0, GOAL)
    state[:2] = [0.0, 0.0]  # the old goal is an ordinary place now
    assert goal_evaluate(state, tp) == (0.0, RUNNING)

    _, reward, terminated, _, info = drive(env, (3.0, 6.0))
    assert (reward, terminated, info["outcome"]) == (100.0, True, "goal")
    assert in_box(env.state[0], env.state[1], (3.0, 6.0))

    with pytest.raises(ValueError, match=r"task\.goal"):
        env.reset(options={"goal": [30, 0]})
    with pytest.raises(ValueError, match=r"task\.goal"):
        env.reset(options={"goal": [1, 2, 3]})


@robot_cases
def test_robot_goal_and_arena_rewards(env_id, kwargs):
    tp = make(env_id, **kwargs).task.as_array()
    n = len(make(env_id, **kwargs).plant.state_names)

    def evaluate(x, y):
        state = np.zeros(n)
        state[:2] = [x, y]
        return goal_evaluate(state, tp)

    assert evaluate(0.0, 0.0) == (100.0, GOAL)
    assert evaluate(1.0, -1.0) == (100.0, GOAL)  # the goal box is closed: goal ± 1 m
    assert evaluate(1.01, 0.0) == (0.0, RUNNING)
    assert evaluate(10.0, -10.0) == (0.0, RUNNING)
    assert evaluate(10.01, 0.0) == (-10.0, BOUNDARY)
    assert evaluate(0.0, -10.01) == (-10.0, BOUNDARY)
    assert evaluate(math.nan, 0.0) == (-10.0, BOUNDARY)
    assert evaluate(0.0, math.inf) == (-10.0, BOUNDARY)


@robot_cases
def test_robot_initial_state(env_id, kwargs):
    for options in (None, {"goal": [3, 6]}):
        env = make(env_id, **kwargs)
        for seed in range(60):
            obs, info = env.reset(seed=seed, options=options)
            state = env.state
            x, y = state[0], state[1]
            assert -9.0 <= x <= 9.0 and -9.0 <= y <= 9.0
            assert not in_box(x, y, env.task.goal)
            assert info == {"time": 0.0, "sample_time": env.sample_time}
            names = env.plant.state_names
            if "psi" in names:
                psi = state[names.index("psi")]
                assert -math.pi <= psi <= math.pi
                np.testing.assert_array_equal(obs, [x, y, wrap(psi)])
            else:
                np.testing.assert_array_equal(obs, [x, y])
            if "psi_dot" in names:
                assert state[names.index("psi_dot")] == 0.0
            if "speed" in names:
                assert state[names.index("speed")] == 0.0  # at rest
            options = None  # later resets draw around the goal that is set

    task_cls = PlanarGoalTask if env_id == PLANAR else HeadingGoalTask
    task = task_cls(initial_x=(-2.0, 5.0), initial_y=(4.0, 4.5))
    env = make(env_id, task=task, **kwargs)
    for seed in range(20):
        env.reset(seed=seed)
        assert -2.0 <= env.state[0] <= 5.0 and 4.0 <= env.state[1] <= 4.5


def test_robot_never_starts_in_goal_with_overlapping_ranges():
    task = PlanarGoalTask(goal=(3.0, 6.0), initial_x=(2.0, 4.0), initial_y=(5.0, 7.5))
    env = make(PLANAR, task=task)
    for seed in range(100):
        env.reset(seed=seed)
        assert not in_box(env.state[0], env.state[1], (3.0, 6.0))


@pytest.mark.parametrize("step", [1.0, 5.0])
def test_planar_command_moves(step):
    env = make(PLANAR, task=PlanarGoalTask(step=step))
    env.reset(seed=0)
    # The command starts at the lattice point of the step nearest the position.
    command = np.floor(env.state / step + 0.5) * step
    moves = {0: (0, step), 1: (0, -step), 2: (step, 0), 3: (-step, 0), 4: (0, 0)}
    for action in (0, 2, 2, 1, 3, 4, 1, 0):
        _, _, _, _, info = env.step(action)
        command = command + moves[action]
        np.testing.assert_allclose(info["command"], command, rtol=0, atol=1e-12)
    assert env.task.action_labels == ("+y", "-y", "+x", "-x", "stay")


@heading_cases
def test_heading_command_from_heading(env_id, kwargs):
    env = make(env_id, **kwargs)
    assert env.task.heading_reference == "heading"
    env.reset(seed=0)
    for action, change in ((2, 45.0), (2, 45.0), (0, -45.0), (1, 0.0), (2, 45.0)):
        psi = env.state[env.task.psi_index]
        _, _, _, _, info = env.step(action)
        assert info["command"][-1] == pytest.approx(psi + DEG(change), abs=1e-12)
        if env_id == SPEED_HEADING:
            assert info["command"][0] == env.plant.max_speed  # V_c = V_max


@heading_cases
def test_heading_command_from_last_command(env_id, kwargs):
    env = make(env_id, task=HeadingGoalTask(heading_reference="command"), **kwargs)
    env.reset(seed=0)
    command = env.state[env.task.psi_index]  # the command starts at the heading
    for action, change in ((2, 45.0), (2, 45.0), (0, -45.0), (1, 0.0), (2, 45.0)):
        _, _, _, _, info = env.step(action)
        command += DEG(change)
        assert info["command"][-1] == pytest.approx(command, abs=1e-12)


@heading_cases
def test_heading_robot_speed(env_id, kwargs):
    env = make(env_id, **kwargs)
    env.reset(seed=0)
    if env_id != SPEED_HEADING:
        start = env.state[:2].copy()
        env.step(1)
        assert np.hypot(*(env.state[:2] - start)) == pytest.approx(env.plant.speed * 0.07)
        return
    speed_index = env.plant.state_names.index("speed")
    speeds = []
    for _ in range(30):
        env.step(1)
        speeds.append(env.state[speed_index])
    assert all(np.diff(speeds) > 0)
    assert 0.0 < speeds[-1] < env.plant.max_speed


# --------------------------------------------------------------------------- SampleTimeWrapper


@pytest.mark.parametrize("inner_id", ["CartPole-v1", "Pendulum-v1"])
@pytest.mark.parametrize("k", [1, 3])
def test_wrapper_check_env(inner_id, k):
    checked(SampleTimeWrapper(gym.make(inner_id), k))


def test_wrapper_holds_and_sums():
    k = 3
    wrapped = SampleTimeWrapper(gym.make("Pendulum-v1"), k)
    inner = gym.make("Pendulum-v1")
    obs, _ = wrapped.reset(seed=11)
    inner_obs, _ = inner.reset(seed=11)
    np.testing.assert_array_equal(obs, inner_obs)
    actions = np.random.default_rng(0).uniform(-2.0, 2.0, size=(80, 1)).astype(np.float32)
    samples = total_inner = 0
    for action in actions:
        obs, reward, terminated, truncated, info = wrapped.step(action)
        samples += 1
        expected = 0.0
        held = 0
        while held < k:
            inner_obs, r, inner_term, inner_trunc, _ = inner.step(action)
            held += 1
            expected += float(r)
            if inner_term or inner_trunc:
                break
        total_inner += held
        np.testing.assert_array_equal(obs, inner_obs)
        assert reward == expected
        assert info["inner_steps"] == held
        assert (terminated, truncated) == (inner_term, inner_trunc)
        if truncated:
            break
    # Pendulum-v1 truncates after 200 inner steps: the 67th sample holds only 2 of 3.
    assert (samples, info["inner_steps"], total_inner) == (67, 2, 200)


def test_wrapper_stops_when_the_inner_env_terminates():
    wrapped = SampleTimeWrapper(gym.make("CartPole-v1"), 100)
    inner = gym.make("CartPole-v1")
    wrapped.reset(seed=0)
    inner.reset(seed=0)
    n = 0
    terminated = False
    while not terminated:
        inner_obs, _, terminated, _, inner_info = inner.step(1)
        n += 1
    assert n < 100  # a constant push topples the pole well within 100 steps
    obs, reward, terminated, truncated, info = wrapped.step(1)
    assert (terminated, truncated) == (True, False)
    assert info["inner_steps"] == n
    assert reward == float(n)  # +1 for every inner step CartPole-v1 survived
    np.testing.assert_array_equal(obs, inner_obs)
    assert info == {**inner_info, "inner_steps": n}


@pytest.mark.parametrize("bad", [0, -2, 1.0, 2.5, "3", None, True])
def test_wrapper_rejects_bad_k(bad):
    with pytest.raises(ValueError, match=r"^k must be an integer >= 1"):
        SampleTimeWrapper(gym.make("CartPole-v1"), bad)
    wrapped = SampleTimeWrapper(gym.make("CartPole-v1"), 2)
    with pytest.raises(ValueError, match=r"^k must be an integer >= 1"):
        wrapped.reset(options={"k": bad})
    assert wrapped.k == 2


def test_wrapper_reset_option_k():
    wrapped = SampleTimeWrapper(gym.make("Pendulum-v1"), 5)
    wrapped.reset(seed=0, options={"k": 2})
    assert wrapped.k == 2
    _, _, _, _, info = wrapped.step(np.zeros(1, dtype=np.float32))
    assert info["inner_steps"] == 2
    wrapped.reset(seed=0)  # k stays until changed
    assert wrapped.step(np.zeros(1, dtype=np.float32))[4]["inner_steps"] == 2

    # Other options still reach the inner environment.
    cartpole = SampleTimeWrapper(gym.make("CartPole-v1"), 4)
    obs, _ = cartpole.reset(seed=0, options={"k": 1, "low": -0.001, "high": 0.001})
    assert cartpole.k == 1
    assert np.all(np.abs(obs) <= 0.001)


def test_wrapper_on_an_sdql_env():
    """Holding a force for k samples of T is one sample of k·T of the same plant."""
    wrapped = SampleTimeWrapper(gym.make(CARTPOLE, sample_time=0.01), 5)
    direct = make(CARTPOLE, sample_time=0.05)
    wrapped.reset(seed=3)
    direct.reset(seed=3)
    for action in (3, 1, 2, 4):
        _, _, _, _, info = wrapped.step(action)
        _, _, _, _, direct_info = direct.step(action)
        np.testing.assert_allclose(wrapped.unwrapped.state, direct.state, rtol=0, atol=1e-12)
        assert info["inner_steps"] == 5
        assert info["time"] == pytest.approx(direct_info["time"], rel=1e-12)


# ---------------------------------------------------------------- obstacles in the arena
def test_touching_an_obstacle_ends_the_episode_as_a_boundary():
    task = HeadingGoalTask(goal=(6.0, 0.0), obstacles=((0.0, 0.0, 2.0), (-5.0, 5.0, 1.0)))
    tp = task.as_array()
    for point, status in [((0.0, 1.99, 0.0), BOUNDARY), ((-5.5, 5.5, 0.0), BOUNDARY),
                          ((0.0, 2.01, 0.0), RUNNING), ((6.0, 0.5, 0.0), GOAL)]:  # fmt: skip
        reward, got = goal_evaluate(np.array(point), tp)
        assert got == status, point
        assert reward == {BOUNDARY: -10.0, RUNNING: 0.0, GOAL: 100.0}[status]
    # No obstacle, the dissertation's task: the array ends with a count of 0.
    assert HeadingGoalTask().as_array()[-1] == 0.0


def test_a_start_inside_an_obstacle_is_drawn_again():
    def radii(obstacle, seeds=300):
        task = HeadingGoalTask(goal=(9.0, 9.0), obstacles=(obstacle,))
        env = gym.make("sdql/HeadingRobot-v0", task=task).unwrapped
        assert task.n_uniforms == 4 + 3 * START_REDRAWS
        return [math.hypot(*env.reset(seed=seed)[0][:2]) for seed in range(seeds)]

    # A disc over a third of the starts: every start lands outside, none on its edge.
    drawn = radii((0.0, 0.0, 6.0))
    assert min(drawn) > 6.0 + 1e-6
    # A disc over all but the corners: most starts exhaust their redraws and move out
    # to its edge, the rest lie in the corners beyond it.
    crowded = radii((0.0, 0.0, 12.6), seeds=50)
    assert min(crowded) >= 12.6 and sum(r < 12.6 + 1e-6 for r in crowded) > 25
    # No obstacle: the dissertation's four draws per episode.
    assert HeadingGoalTask().n_uniforms == 4


@pytest.mark.parametrize(
    ("obstacles", "needle"),
    [
        (((6.0, 0.0, 1.0),), "task.obstacles[0] covers the goal"),
        (((0.0, 0.0, 50.0),), "task.obstacles[0] covers"),
        (((12.0, 0.0, 1.0),), "task.obstacles[0] must have its centre inside the arena"),
        (((0.0, 0.0, -1.0),), "task.obstacles[0] radius"),
        (((0.0, 0.0),), "task.obstacles[0] must be [x, y, radius]"),
    ],
)
def test_bad_obstacles_are_refused(obstacles, needle):
    with pytest.raises(ValueError, match=re.escape(needle)):
        HeadingGoalTask(goal=(6.0, 0.0), obstacles=obstacles)


def test_an_obstacle_covering_every_start_is_refused():
    with pytest.raises(ValueError, match=re.escape("task.obstacles[0] covers every start")):
        HeadingGoalTask(
            goal=(6.0, 0.0), initial_x=(-6.0, -5.0), initial_y=(0.0, 1.0),
            obstacles=((-5.5, 0.5, 2.0),),
        )  # fmt: skip
