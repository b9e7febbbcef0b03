"""Layers of supervisors over regions (sdql.multiagent.layers): the exchange, the
messages, faults, determinism and the scenario's [layers] table."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from _ray import local_ray

from sdql.errors import ConfigError
from sdql.multiagent import scenario as sc
from sdql.multiagent.assign import assign
from sdql.multiagent.layers import flight, regions
from sdql.multiagent.layers.layered import LayeredSupervisor, Places
from sdql.multiagent.layers.times import MatrixTimes, ScenarioTimes, predict
from sdql.multiagent.profiles import AgentProfile, profile_from_spec
from sdql.multiagent.supervisor import allocate, predict_times


def _profiles(scenario: sc.Scenario) -> dict[str, AgentProfile]:
    return {a.name: profile_from_spec(a, list(scenario.goals)) for a in scenario.agents}


def _random_mission(n: int, seed: int) -> tuple[Places, np.ndarray]:
    """Agents and goals uniform in the arena; time = distance / speed, speeds of the three
    Chapter 5 types (0.5, 1, 2 m/s)."""
    rng = np.random.default_rng(seed)
    starts = np.c_[rng.uniform(-10, 10, (n, 2)), np.zeros(n)]
    goals = rng.uniform(-10, 10, (n, 2))
    speed = rng.choice([0.5, 1.0, 2.0], n)
    times = np.linalg.norm(starts[:, None, :2] - goals[None], axis=2) / speed[:, None]
    return Places(starts, goals), times


def test_the_west_borrows_the_east_s_only_fast_agent():
    """By construction: G2 lies in the west, 16 m from the west's slow A2 (over 30 s at
    0.5 m/s) and 3 m from the east's fast A3. Alone the west cannot reach it; the
    exchange hands it to the east, and the layers decide as the flat supervisor does."""
    scenario = sc.load("layered-borrow")
    profiles = _profiles(scenario)
    mission = flight.fly(scenario, profiles, scenario.extra["layers"])
    flat = allocate(scenario, profiles)
    result = mission.to_dict()
    assert result["assignment"] == flat.goal_to_agent() == {"G1": "A1", "G2": "A3", "G3": "A4"}
    assert result["makespan_predicted"] == pytest.approx(flat.assignment.makespan)
    (exchange,) = result["exchanges"]
    assert exchange["score_before"][0] == 1  # the west alone leaves G2 unreached
    assert exchange["score_after"][0] == 0
    assert exchange["moves"] == [{"goal": 1, "from": "R1", "to": "R2"}]
    assert result["handovers"] == [{"goal": "G2", "agent": "A3", "from": "R1", "to": "R2"}]
    assert result["every_goal_reached_once"]
    # Each message is logged with its sender, receiver and content, and counted.
    assert len(mission.log) == result["messages"]["messages"] > 0
    assert {"sender", "receiver", "kind", "content", "fate"} <= set(mission.log[0])


def test_a_rescue_three_borders_away_is_found_by_the_widening_rings():
    """By construction, four regions in a row, an agent and a goal in each: R4's own agent
    needs 100 s to its goal, and only R1's agent, three borders away, is fast to it (2 s,
    R4's agent then taking R1's goal in 2 s). Pairs, triples and two rings hold no such
    exchange; the ring of every region does, and it is the flat optimum."""
    x = np.array([-7.5, -2.5, 2.5, 7.5])
    places = Places(np.c_[x, np.zeros(4), np.zeros(4)], np.c_[x, np.ones(4)])
    times = np.full((4, 4), np.inf)
    times[[0, 1, 2], [0, 1, 2]] = 1.0
    times[3, 3], times[0, 3], times[3, 0] = 100.0, 2.0, 2.0
    supervisor = LayeredSupervisor(regions.grid([(4, 1)]), places, MatrixTimes(times))
    answer = supervisor.decide()
    assert answer["score"] == [0, assign(times).makespan] == [0, 2.0]
    assert answer["assignment"] == {0: 3, 1: 1, 2: 2, 3: 0}
    assert [sorted(e["pool"]) for e in supervisor.exchanges] == [["R1", "R2", "R3", "R4"]]


def test_layers_nest_to_any_depth():
    scenario = sc.load("layered-borrow")
    root = regions.grid([(2, 1), (1, 2)])
    assert root.depth == 2 and [r.name for r in root.leaves()] == ["R1.1", "R1.2", "R2.1", "R2.2"]
    # A mission whose agents stand in every leaf: the layers match the flat optimum.
    places, times = _random_mission(60, 3)
    supervisor = LayeredSupervisor(root, places, MatrixTimes(times))
    answer = supervisor.decide()
    assert answer["score"][0] == 0
    assert answer["score"][1] >= assign(times).makespan - 1e-12
    assert sorted(answer["assignment"]) == list(range(60))
    assert len(set(answer["assignment"].values())) == 60
    del scenario


@pytest.mark.parametrize("seed", range(6))
def test_random_missions_are_valid_never_beat_flat_and_simulate_less(seed):
    places, times = _random_mission(80, seed)
    supervisor = LayeredSupervisor(regions.grid([(3, 3)]), places, MatrixTimes(times))
    answer = supervisor.decide()
    flat = assign(times).makespan
    assert answer["score"][0] == 0
    assert answer["score"][1] >= flat - 1e-12  # the flat optimum is a lower bound
    agents = [int(a) for a in answer["assignment"].values()]
    assert sorted(int(g) for g in answer["assignment"]) == list(range(80))
    assert len(set(agents)) == 80
    for g, a in answer["assignment"].items():
        assert answer["times"][g] == times[int(a), int(g)]
    assert answer["simulations"] < times.size


def test_the_same_seed_and_message_order_give_the_same_decision_and_log():
    places, times = _random_mission(40, 1)

    def run() -> tuple[dict, list]:
        sup = LayeredSupervisor(
            regions.grid([(2, 2)]), places, MatrixTimes(times), loss=0.3, late=0.2, seed=5
        )
        answer = sup.decide()
        return answer, [m.to_dict() for m in sup.postbox.log]

    (a, log_a), (b, log_b) = run(), run()
    assert a == b and log_a == log_b
    assert any(m["fate"] == "lost" for m in log_a) and any(m["fate"] == "late" for m in log_a)


@pytest.mark.parametrize("seed", range(4))
def test_lost_and_late_messages_neither_lose_a_goal_nor_give_one_twice(seed):
    places, times = _random_mission(50, seed)
    sup = LayeredSupervisor(
        regions.grid([(2, 2)]), places, MatrixTimes(times), loss=0.4, late=0.3, seed=seed
    )
    answer = sup.decide()
    assert sorted(int(g) for g in answer["assignment"]) == list(range(50))
    assert len(set(answer["assignment"].values())) == 50
    assert sup.postbox.fates["lost"] > 0 and sup.postbox.fates["late"] > 0


def _check_fault(mission: flight.LayeredMission, lost: str) -> None:
    result = mission.to_dict()
    assert result["fault"]["region"] == lost and result["fault"]["found_gone"] == [lost]
    assert result["every_goal_reached_once"], result["reached"]
    assert result["takeovers"] and result["takeovers"][0]["lost"] == lost
    # No leg after the fault is sent by the lost region.
    assert all(leg["region"] != lost for leg in result["legs"] if leg["depart"] > 0)


def _ring_scenario(tmp_path) -> sc.Scenario:
    """Eight agents of the three Chapter 5 types and six goals, in four regions."""
    rng = np.random.default_rng(11)
    plants = [
        "{ max_speed = 1.0, tau_speed = 1.0, heading_order = 1, tau_heading = 0.2 }",
        "{ max_speed = 2.0, tau_speed = 1.0, heading_order = 2, omega_heading = 6.0, zeta_heading = 0.8 }",
        "{ max_speed = 0.5, tau_speed = 1.0, heading_order = 2, omega_heading = 10.0, zeta_heading = 1.2 }",
    ]
    learned = [
        "{ tau_speed = 1.0, tau_heading = 0.2, sample_times = { %s } }",
        "{ tau_speed = 1.0, omega_heading = 6.0, zeta_heading = 0.8, sample_times = { %s } }",
        "{ tau_speed = 1.0, omega_heading = 10.0, zeta_heading = 1.2, sample_times = { %s } }",
    ]
    goals = {f"G{i + 1}": rng.uniform(-8, 8, 2).round(2) for i in range(6)}
    times = ", ".join(f"{g} = 0.1" for g in goals)
    lines = ['name = "ring"', "time_limit = 30.0", "[goals]"]
    lines += [f"{g} = [{x}, {y}]" for g, (x, y) in goals.items()]
    corners = [(-6, -6), (6, -6), (-6, 6), (6, 6), (-3, -7), (7, -3), (-7, 3), (3, 7)]
    for i, (x, y) in enumerate(corners):
        k = i % 3
        lines += [f"[agents.A{i + 1}]", f"initial = [{x}, {y}, 0.0]", f"plant = {plants[k]}",
                  f"learned = {learned[k] % times}"]  # fmt: skip
    lines += ["[layers]", "split = [[2, 2]]"]
    path = tmp_path / "ring.toml"
    path.write_text("\n".join(lines) + "\n")
    return sc.load(str(path))


def test_a_region_lost_mid_mission_loses_no_goal_and_serves_none_twice(tmp_path):
    scenario = _ring_scenario(tmp_path)
    profiles = _profiles(scenario)
    root = scenario.extra["layers"]
    lost = flight.fly(scenario, profiles, root, stop="entry").busiest_region()
    mission = flight.fly(scenario, profiles, root, stop="entry", kill=lost, kill_at=0.3)
    _check_fault(mission, lost)
    assert mission.to_dict()["fault"]["goals_to_reassign"]


def test_a_killed_ray_actor_is_taken_over_on_a_local_ray_instance(tmp_path):
    scenario = _ring_scenario(tmp_path)
    profiles = _profiles(scenario)
    root = scenario.extra["layers"]
    local = flight.fly(scenario, profiles, root, stop="entry")
    lost = local.busiest_region()
    with local_ray():
        on_ray = flight.fly(scenario, profiles, root, "ray", stop="entry")
        mission = flight.fly(scenario, profiles, root, "ray", stop="entry", kill=lost, kill_at=0.3)
    # The same decision on either backend, and the fault handled alike.
    assert on_ray.to_dict()["assignment"] == local.to_dict()["assignment"]
    assert on_ray.backend == "ray"
    _check_fault(mission, lost)
    again = flight.fly(scenario, profiles, root, stop="entry", kill=lost, kill_at=0.3)
    assert mission.to_dict()["assignment"] == again.to_dict()["assignment"]


def test_scenario_times_are_the_flat_supervisors_predictions():
    scenario = sc.load("layered-borrow")
    profiles = _profiles(scenario)
    flat = predict_times(scenario, profiles)
    starts = np.array([a.initial for a in scenario.agents])
    got = predict(ScenarioTimes(scenario, profiles), range(4), starts, range(3))
    np.testing.assert_array_equal(got, flat)


BASE = """
name = "bad"
[goals]
G1 = [-5.0, -5.0]
G2 = [5.0, 5.0]
[agents.A1]
initial = [-5.0, 0.0, 0.0]
plant = { max_speed = 1.0, tau_speed = 1.0, heading_order = 1, tau_heading = 0.2 }
learned = { tau_speed = 1.0, tau_heading = 0.2, sample_times = { G1 = 0.1, G2 = 0.1 } }
[agents.A2]
initial = [5.0, 0.0, 0.0]
plant = { max_speed = 1.0, tau_speed = 1.0, heading_order = 1, tau_heading = 0.2 }
learned = { tau_speed = 1.0, tau_heading = 0.2, sample_times = { G1 = 0.1, G2 = 0.1 } }
"""


@pytest.mark.parametrize(
    ("layers", "message"),
    [
        (
            '[[layers.regions]]\nname = "W"\nbounds = [-10, 1, -10, 10]\n'
            '[[layers.regions]]\nname = "E"\nbounds = [0, 10, -10, 10]\n',
            "overlap",
        ),
        (
            '[[layers.regions]]\nname = "W"\nbounds = [-10, 0, -10, 10]\n'
            '[[layers.regions]]\nname = "E"\nbounds = [0, 10, -10, 0]\n',
            "goal G2 at [5.0, 5.0] lies in no region",
        ),
        ("[layers]\nsplit = [[1, 2]]\n", "has no agent"),
        ("[layers]\nsplit = [[1, 1]]\n", "layers.split[0] must be [nx, ny]"),
        (
            '[[layers.regions]]\nname = "W"\nbounds = [-10, 0, -10, 10]\nparent = "X"\n',
            "parent 'X'",
        ),
    ],
)
def test_bad_layers_exit_2_with_one_line(tmp_path, layers, message):
    path = tmp_path / "bad.toml"
    path.write_text(BASE + layers)
    with pytest.raises(ConfigError, match=re.escape(message)):
        sc.load(str(path))
    done = subprocess.run(
        [sys.executable, "-m", "sdql", "allocate", str(path), "--out", str(tmp_path / "out")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and message.split()[0] in done.stderr
    assert not (tmp_path / "out").exists()


def test_allocate_flies_a_layered_scenario_and_writes_it(tmp_path):
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "sdql", "allocate", "layered-borrow", "--out", str(out),
         "--kill", "R2", "--kill-at", "0.5"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "every goal reached once" in done.stdout
    result = json.loads((out / "layered.json").read_text())
    assert result["layered"]["every_goal_reached_once"]
    assert result["flat"]["assignment"] == {"G1": "A1", "G2": "A3", "G3": "A4"}
    assert (out / "layered.png").stat().st_size > 0
    logged = (out / "messages.jsonl").read_text().splitlines()
    assert len(logged) == result["layered"]["messages"]["messages"]


def test_the_lower_bound_a_pool_prunes_by_is_never_above_a_prediction():
    """A pool leaves out the pairs whose straight line to the goal box, at top speed,
    is no shorter than the makespan to beat: sound only if no prediction is below it."""
    from sdql.multiagent.layers.times import PursuitTimes
    from sdql.systems import SpeedHeadingRobotParams

    rng = np.random.default_rng(4)
    plants = (
        SpeedHeadingRobotParams(1.0, 1.0, 1, 0.22),
        SpeedHeadingRobotParams(2.0, 1.0, 2, omega_heading=5.9, zeta_heading=0.9),
        SpeedHeadingRobotParams(0.5, 1.0, 2, omega_heading=10.0, zeta_heading=1.24),
    )
    n = 60
    kinds = rng.integers(0, 3, n)
    starts = np.c_[rng.uniform(-9, 9, (n, 2)), rng.uniform(-180, 180, n)]
    goals = rng.uniform(-9, 9, (n, 2))
    source = PursuitTimes(tuple(plants[k] for k in kinds), (0.1,) * n, goals, stop="entry")
    times = predict(source, range(n), starts, range(n))
    bound = source.lower_bound(range(n), starts, range(n))
    assert np.isfinite(times).sum() > n  # enough pairs arrive to test
    assert (times >= bound).all()


def test_a_killed_ray_leaf_is_lost_to_the_very_next_request():
    """ray.kill only asks; RayLeaves.kill returns once the actor is down, so no request
    after it is answered (the fault test's heartbeat had found a killed leaf alive)."""
    from sdql.multiagent.layers.backends import RayLeaves
    from sdql.multiagent.layers.messages import SupervisorLost

    with local_ray():
        leaves = RayLeaves(["R1", "R2"], None)
        leaves.kill("R1")
        answers = leaves.deliver_many([("R1", "status", {}), ("R2", "status", {})])
        leaves.close()
    assert isinstance(answers[0], SupervisorLost)
    assert not isinstance(answers[1], SupervisorLost)
