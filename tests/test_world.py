"""The multiagent world of Chapter 5: PettingZoo API, per-agent sampling, physics, task.

Covers PettingZoo's parallel API contract, that each agent acts only at its own sample
instants, that the physics are the single-agent hold (``sdql.integrate.advance``) and
the single-agent environment, the arrival/stop, idle, arena and time-limit semantics,
seeded determinism and the validation of the specs.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from sdql.envs.speed_heading_robot import SpeedHeadingRobotEnv
from sdql.integrate import advance
from sdql.multiagent.world import OBS_NAMES, AgentSpec, MultiRobotWorld
from sdql.systems.speed_heading_robot import SpeedHeadingRobotParams
from sdql.tasks import HeadingGoalTask

TICK = 0.01
# The heterogeneous agents of §5.3 (Eq. 5.10–5.21).
PLANT_1 = SpeedHeadingRobotParams(max_speed=1.0, heading_order=1, tau_heading=0.2)
PLANT_2 = SpeedHeadingRobotParams(
    max_speed=2.0, heading_order=2, omega_heading=6.0, zeta_heading=0.8
)
PLANT_3 = SpeedHeadingRobotParams(
    max_speed=0.5, heading_order=2, omega_heading=10.0, zeta_heading=1.2
)
CHANGES = tuple(math.radians(d) for d in (-45.0, 0.0, 45.0))


def heterogeneous(goals=((-5.0, 8.0), (3.0, 6.0), (0.0, 0.0)), **kwargs) -> MultiRobotWorld:
    """Heterogeneous Sim 1 (Tables 5.1, 5.13, 5.14: A1→G3, A2→G2, A3→G1), T = 0.04/0.06/0.08 s."""
    specs = [
        AgentSpec("A1", PLANT_1, 0.04, goals[0], (-6.0, -7.0, -90.0)),
        AgentSpec("A2", PLANT_2, 0.06, goals[1], (0.0, 5.0, 90.0)),
        AgentSpec("A3", PLANT_3, 0.08, goals[2], (5.0, -3.0, 0.0)),
    ]
    return MultiRobotWorld(specs, tick=TICK, **kwargs)


def pursuit_action(obs: np.ndarray) -> int:
    """The action whose commanded heading ψ + Δ points nearest the goal (a P-like rule)."""
    bearing = math.atan2(-obs[1], -obs[0])
    errors = [abs((obs[2] + d - bearing + math.pi) % (2 * math.pi) - math.pi) for d in CHANGES]
    return int(np.argmin(errors))


def pursue(world: MultiRobotWorld, seed: int | None = None):
    """Roll the world with every agent pursuing its goal; return per-tick records."""
    obs, infos = world.reset(seed=seed)
    records = []
    while world.agents:
        actions = {name: pursuit_action(obs[name]) for name in world.agents}
        obs, rewards, terms, truncs, infos = world.step(actions)
        records.append((world.time, world.state(), rewards, terms, truncs, infos))
    return records


def test_parallel_api():
    world = heterogeneous()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports problems as warnings
        parallel_api_test(world, num_cycles=1000)
    assert world.metadata["name"] == "sdql_multirobot_v0"
    assert world.render_mode is None
    for name in world.possible_agents:
        assert world.observation_space(name) is world.observation_space(name)
        assert world.action_space(name) is world.action_space(name)
        assert world.observation_space(name).shape == (len(OBS_NAMES),)
        assert world.action_space(name).n == 3


def test_agents_act_only_at_their_sample_instants():
    world = heterogeneous()
    obs, _ = world.reset()
    counts = dict.fromkeys(world.possible_agents, 0)
    commands = {name: [] for name in world.possible_agents}
    for _ in range(100):  # 1 s of 0.01 s ticks
        # Whether the next tick is a sample instant is in the observation.
        expected = {name: obs[name][4] == 0.0 for name in world.agents}
        obs, _, _, _, infos = world.step({name: 2 for name in world.agents})
        for name, info in infos.items():
            assert info["acting"] == expected[name]
            counts[name] += info["acting"]
            commands[name].append(info["command"].copy())
    assert counts == {"A1": 25, "A2": 17, "A3": 13}
    # Between sample instants the command is held.
    for name, n in (("A1", 4), ("A2", 6), ("A3", 8)):
        held = np.array(commands[name])
        for start in range(0, 100, n):
            assert np.all(held[start : start + n] == held[start])
        assert held[0][0] == world.specs[name].plant.max_speed


@pytest.mark.parametrize("name", ["A1", "A2", "A3"])
def test_physics_equal_the_single_agent_hold(name):
    world = heterogeneous()
    world.reset()
    n = world.sample_ticks(name)
    state0 = world.agent_state(name)
    for k in range(3 * n):  # three samples, with a different command each
        _, _, _, _, infos = world.step({a: (k // n) % 3 for a in world.agents})
        if k % n == 0:
            command = infos[name]["command"]
            assert command[1] == pytest.approx(state0[3] + CHANGES[(k // n) % 3], abs=1e-15)
        if (k + 1) % n == 0:
            expected = advance(
                world.specs[name].plant, state0, command, world.specs[name].sample_time, h=TICK
            )
            np.testing.assert_allclose(world.agent_state(name), expected, rtol=0, atol=1e-12)
            state0 = world.agent_state(name)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_arrival_matches_the_single_agent_env(index):
    """A mission agent and a single-agent episode with the same start and policy agree."""
    world = heterogeneous()
    spec = world.specs[world.possible_agents[index]]
    records = pursue(world)
    arrival = records[-1][5][spec.name]["arrival_time"]  # all arrive: the mission completes
    assert arrival is not None
    assert all(records[-1][3].values())
    samples = [r[1] for r in records if round(r[0] / spec.sample_time, 9) % 1 == 0]

    env = SpeedHeadingRobotEnv(
        params=spec.plant,
        task=HeadingGoalTask(goal=spec.goal),
        sample_time=spec.sample_time,
        h=TICK,
    )
    env.reset(seed=0)
    x0, y0, psi0 = spec.initial_state
    env.unwrapped.state[:] = 0.0
    env.unwrapped.state[[0, 1, 3]] = (x0, y0, math.radians(psi0))
    offset = sum(len(world.specs[a].plant.state_names) for a in world.possible_agents[:index])
    n_states = len(spec.plant.state_names)
    for k in range(10_000):
        s = env.unwrapped.state
        obs = np.array([s[0] - spec.goal[0], s[1] - spec.goal[1], s[3]])
        _, reward, terminated, truncated, info = env.step(pursuit_action(obs))
        if k < len(samples):  # the same trajectory at the sample instants
            world_state = samples[k][offset : offset + n_states]
            np.testing.assert_allclose(env.unwrapped.state, world_state, rtol=0, atol=1e-9)
        if terminated or truncated:
            break
    assert info["outcome"] == "goal" and reward == 100.0
    assert arrival == pytest.approx(info["time"], abs=1e-9)


def test_arrival_reward_then_stop():
    # A1 starts 3 m from its goal and arrives fast; A3 (0.5 m/s) has 9 m to go, so the
    # mission goes on and A1's deceleration after its arrival is simulated.
    specs = [
        AgentSpec("A1", PLANT_1, 0.04, (3.0, 0.0), (0.0, 0.0, 0.0)),
        AgentSpec("A3", PLANT_3, 0.08, (0.0, 9.0), (0.0, 0.0, 90.0)),
    ]
    world = MultiRobotWorld(specs, tick=TICK)
    records = pursue(world)
    rewards_a1 = [r[2].get("A1", 0.0) for r in records]
    assert rewards_a1.count(100.0) == 1 and set(rewards_a1) <= {0.0, 100.0}
    k_arrive = rewards_a1.index(100.0)
    info = records[k_arrive][5]["A1"]
    assert info["arrived"] and info["arrival_time"] == pytest.approx(records[k_arrive][0])
    assert round(info["arrival_time"] / 0.04, 9) % 1 == 0  # evaluated at a sample instant
    assert not records[k_arrive][3]["A1"]  # an arrival does not end the agent
    assert records[k_arrive + 1][5]["A1"]["acting"]  # the next tick commands the stop
    assert records[k_arrive + 1][5]["A1"]["command"][0] == 0.0

    speeds = np.array([r[1][2] for r in records[k_arrive + 1 :]])  # A1's V
    assert np.all(np.diff(speeds) < 0.0)  # decays monotonically toward 0 (τ_V = 1 s)
    elapsed = records[-1][0] - records[k_arrive + 1][0]
    assert elapsed > 5.0
    assert speeds[-1] == pytest.approx(speeds[0] * math.exp(-elapsed), rel=1e-3)
    # The mission ends when A3 arrives: both terminate together, none truncated.
    _, _, rewards, terms, truncs, infos = records[-1]
    assert rewards["A3"] == 100.0 and terms == {"A1": True, "A3": True}
    assert not any(truncs.values())
    assert infos["A1"]["arrival_time"] < infos["A3"]["arrival_time"] < 30.0


def test_idle_agent_stays_at_rest():
    specs = [
        AgentSpec("busy", PLANT_2, 0.06, (-5.0, 8.0), (0.0, 0.0, 0.0)),
        AgentSpec("idle", PLANT_3, 0.08, None, (4.0, -6.0, 180.0)),
    ]
    world = MultiRobotWorld(specs, tick=TICK)
    world.reset()
    start = world.agent_state("idle")
    np.testing.assert_array_equal(start, [4.0, -6.0, 0.0, math.pi, 0.0])
    obs = None
    while world.agents:
        # The idle agent's actions are accepted and ignored; the busy one goes in circles.
        obs, rewards, _, _, infos = world.step({name: 2 for name in world.agents})
        np.testing.assert_array_equal(world.agent_state("idle"), start)
        assert rewards["idle"] == 0.0 and not infos["idle"]["arrived"]
        np.testing.assert_array_equal(infos["idle"]["command"], [0.0, math.pi])
    assert obs is not None
    np.testing.assert_array_equal(obs["idle"][:2], [0.0, 0.0])  # relative to its start


def test_truncation_at_time_limit():
    world = heterogeneous(time_limit=1.0)
    world.reset()
    steps = 0
    while world.agents:
        _, _, terms, truncs, _ = world.step({name: 1 for name in world.agents})
        steps += 1
        if world.agents:
            assert not any(truncs.values()) and not any(terms.values())
    assert steps == 100
    assert all(truncs.values()) and not any(terms.values())
    assert world.time == pytest.approx(1.0)
    with pytest.raises(RuntimeError, match="reset"):
        world.step({})


def test_leaving_the_arena_terminates_only_that_agent():
    specs = [
        AgentSpec("runner", PLANT_2, 0.06, (-5.0, 0.0), (9.0, 0.0, 0.0)),
        AgentSpec("other", PLANT_1, 0.04, (0.0, 8.0), (0.0, -8.0, 90.0)),
    ]
    world = MultiRobotWorld(specs, tick=TICK)
    world.reset()
    while "runner" in world.agents:
        _, rewards, terms, _, _ = world.step({name: 1 for name in world.agents})
    assert terms == {"runner": True, "other": False} and rewards["runner"] == -10.0
    assert world.agent_state("runner")[0] > 10.0
    assert round(world.time / 0.06, 9) % 1 == 0  # found at one of its sample instants
    assert world.agents == ["other"]
    with pytest.raises(ValueError, match="not live"):
        world.step({"runner": 1, "other": 1})


def test_same_seed_same_rollout():
    def rollout(seed):
        world = heterogeneous()
        world.reset(seed=seed)
        states, rewards = [], []
        while world.agents:
            actions = {name: world.action_space(name).sample() for name in world.agents}
            _, r, _, _, _ = world.step(actions)
            states.append(world.state())
            rewards.append(r)
        return np.array(states), rewards

    states_a, rewards_a = rollout(7)
    states_b, rewards_b = rollout(7)
    states_c, _ = rollout(8)
    np.testing.assert_array_equal(states_a, states_b)
    assert rewards_a == rewards_b
    assert states_a.shape != states_c.shape or not np.array_equal(states_a, states_c)


def test_bad_actions():
    world = heterogeneous()
    world.reset()
    before = world.state()
    with pytest.raises(ValueError, match="action of agent 'A2'"):
        world.step({"A1": 0, "A2": 3, "A3": 0})
    with pytest.raises(ValueError, match="action of agent 'A1'"):
        world.step({"A1": 1.0, "A2": 0, "A3": 0})
    with pytest.raises(ValueError, match="action missing for agent 'A3'"):
        world.step({"A1": 0, "A2": 0})
    np.testing.assert_array_equal(world.state(), before)  # nothing moved
    world.step({"A1": 0, "A2": 0, "A3": 0})
    world.step({})  # no agent samples at t = 0.01 s: actions may be omitted


def spec(**changes):
    fields = {
        "name": "A",
        "plant": PLANT_1,
        "sample_time": 0.04,
        "goal": (0.0, 0.0),
        "initial_state": (5.0, 5.0, 0.0),
    }
    fields.update(changes)
    return AgentSpec(**fields)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"name": ""}, "name"),
        ({"name": 3}, "name"),
        ({"plant": HeadingGoalTask()}, "plant"),
        ({"sample_time": 0.0}, "sample_time"),
        ({"sample_time": math.nan}, "sample_time"),
        ({"goal": (1.0,)}, "goal"),
        ({"goal": (1.0, math.inf)}, "goal"),
        ({"initial_state": (1.0, 2.0)}, "initial_state"),
        ({"initial_state": (1.0, 2.0, "a")}, "initial_state"),
    ],
)
def test_bad_agent_spec(changes, field):
    with pytest.raises(ValueError, match=field):
        spec(**changes)


@pytest.mark.parametrize(
    ("specs", "kwargs", "field"),
    [
        (lambda: [spec(sample_time=0.015)], {}, "sample_time"),
        (lambda: [spec(sample_time=0.005)], {}, "sample_time"),
        (lambda: [spec(), spec()], {}, "name"),
        (lambda: [spec(goal=(0.0, 11.0))], {}, "goal"),
        (lambda: [spec(initial_state=(-10.5, 0.0, 0.0))], {}, "initial_state"),
        (lambda: [], {}, "agents"),
        (lambda: spec(), {}, "agents"),
        (lambda: ["A"], {}, "agents"),
        (lambda: [spec()], {"tick": 0.0}, "tick"),
        (lambda: [spec()], {"time_limit": -1.0}, "time_limit"),
        (lambda: [spec()], {"arena": 0.0}, "arena"),
        (lambda: [spec()], {"goal_tolerance": math.inf}, "goal_tolerance"),
        (lambda: [spec()], {"goal_tolerance": 10.0}, "goal_tolerance"),
        (lambda: [spec()], {"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_world(specs, kwargs, field):
    with pytest.raises(ValueError, match=field):
        MultiRobotWorld(specs(), **kwargs)


def test_sample_time_multiple_within_float_slack():
    world = MultiRobotWorld([spec(sample_time=0.07), spec(name="B", sample_time=0.3)], tick=0.01)
    assert world.sample_ticks("A") == 7 and world.sample_ticks("B") == 30


def test_small_arena_and_coarse_tick():
    specs = [spec(sample_time=0.1, goal=(1.0, 1.0), initial_state=(-2.0, -2.0, 45.0))]
    world = MultiRobotWorld(specs, tick=0.05, arena=3.0, goal_tolerance=0.5, time_limit=10.0)
    records = pursue(world)
    assert records[-1][2]["A"] == 100.0 and records[-1][3]["A"]
    assert records[-1][5]["A"]["arrival_time"] == pytest.approx(records[-1][0])
