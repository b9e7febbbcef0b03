"""Scenarios, the mission simulation and the supervisor (Chapter 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdql.experiments.config import ConfigError
from sdql.integrate import advance
from sdql.multiagent import scenario as sc
from sdql.multiagent.profiles import AgentProfile, profile_from_spec
from sdql.multiagent.simulate import HEADING_CHANGES, pursuit, simulate
from sdql.systems import SpeedHeadingRobotParams

NAMES = [f"{kind}-sim{i}" for kind in ("homogeneous", "heterogeneous") for i in range(1, 5)]


def true_profiles(scenario: sc.Scenario) -> dict[str, AgentProfile]:
    """Profiles whose 'learned' dynamics are the true ones, and T = 0.05 s, no policy."""
    out = {}
    for a in scenario.agents:
        p = a.plant
        heading = (
            {"tau": p.tau_heading}
            if p.heading_order == 1
            else {"omega_n": p.omega_heading, "zeta": p.zeta_heading}
        )
        out[a.name] = AgentProfile(
            a.name,
            a.initial,
            p.max_speed,
            p.heading_order,
            p.tau_speed,
            heading,
            {g: 0.05 for g in scenario.goals},
        )
    return out


def test_every_shipped_scenario_loads():
    # The dissertation's eight, and one of layers of supervisors (tests/test_layered.py).
    assert sc.builtin_names() == sorted([*NAMES, "layered-borrow"])
    for name in NAMES:
        scenario = sc.load(name)
        assert len(scenario.goals) <= len(scenario.agents) == 3
        assert scenario.time_limit == 30.0


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[goals]\nG1 = [0, 0]\n", "agents"),
        (
            "[goals]\nG1 = [0, 0]\nG2 = [1, 1]\n[agents.A]\ninitial = [0, 0, 0]\nplant = {max_speed = 1}\n",
            "2 goals but only 1 agents",
        ),
        ("[agents.A]\ninitial = [0, 0]\nplant = {}\n", "initial"),
        ("[agents.A]\ninitial = [0, 0, 0]\nplant = {max_speed = -1}\n", "max_speed"),
        ("[agents.A]\ninitial = [0, 0, 0]\nplant = {wings = 2}\n", "wings"),
        ("[goals]\nG1 = [20, 0]\n[agents.A]\ninitial = [0, 0, 0]\nplant = {}\n", "goals.G1"),
        ("colour = 1\n", "colour"),
        ("time_limit = 0\n[agents.A]\ninitial = [0, 0, 0]\nplant = {}\n", "time_limit"),
        ("[agents\n", "not valid TOML"),
    ],
)
def test_bad_scenarios_name_the_problem(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=key):
        sc.load(str(path))


def test_unknown_scenario_name():
    with pytest.raises(ConfigError, match="unknown scenario"):
        sc.load("homogeneous-sim9")


def test_pursuit_picks_the_heading_change_nearest_the_bearing():
    control = pursuit((10.0, 0.0))
    assert HEADING_CHANGES[control(0.0, 0.0, 0.0)] == 0.0
    assert HEADING_CHANGES[control(0.0, 0.0, math.pi / 2)] < 0.0  # turn right toward +x
    assert HEADING_CHANGES[control(0.0, 0.0, -math.pi / 2)] > 0.0


def test_simulation_holds_each_command_for_the_sample_time():
    plant = SpeedHeadingRobotParams(
        max_speed=2.0, heading_order=2, omega_heading=6, zeta_heading=0.8
    )
    traj = simulate(plant, (-5.0, -5.0, 0.0), (0.0, 0.0), 0.07, pursuit((0.0, 0.0)), 3.0)
    assert np.allclose(np.diff(traj.times), 0.07)
    state = traj.states[0]
    for k in range(5):
        state = advance(plant, state, traj.commands[k], 0.07)
        np.testing.assert_allclose(traj.states[k + 1], state, rtol=0, atol=1e-12)


def test_agent_stops_after_arrival_and_idle_agents_stay_at_rest():
    plant = SpeedHeadingRobotParams(max_speed=1.0, tau_speed=1.0)
    traj = simulate(plant, (-3.0, 0.0, 0.0), (0.0, 0.0), 0.05, pursuit((0.0, 0.0)), 30.0)
    assert traj.arrival is not None and 2.0 < traj.arrival < 5.0
    after = traj.times > traj.arrival + 5.0
    assert traj.states[after, 2].max() < 0.01  # commanded to stop: V decays to ~0
    assert (traj.commands[np.searchsorted(traj.times, traj.arrival) + 1 :, 0] == 0.0).all()
    idle = simulate(plant, (4.0, 4.0, 90.0), None, 0.05, None, 30.0)
    np.testing.assert_array_equal(idle.states[-1][:3], [4.0, 4.0, 0.0])
    assert idle.arrival is None


def test_handwritten_profiles_are_read():
    scenario = sc.parse(
        {
            "goals": {"G1": [0, 0]},
            "agents": {
                "A": {
                    "initial": [1, 2, 3],
                    "plant": {"heading_order": 2},
                    "learned": {
                        "tau_speed": 0.9,
                        "omega_heading": 5,
                        "zeta_heading": 1.1,
                        "sample_times": {"G1": 0.04},
                    },
                }
            },
        },
        "inline",
    )
    profile = profile_from_spec(scenario.agents[0], ["G1"])
    assert profile is not None and profile.heading == {"omega_n": 5.0, "zeta": 1.1}
    assert profile.learned_plant().omega_heading == 5.0
    assert profile.sample_times == {"G1": 0.04}


@pytest.mark.parametrize("name", NAMES)
def test_every_mission_reaches_every_assigned_goal_within_the_limit(name):
    from sdql.multiagent.supervisor import allocate

    scenario = sc.load(name)
    allocation = allocate(scenario, true_profiles(scenario))
    result = allocation.to_dict()
    assert set(result["assignment"]) == set(scenario.goals)
    assert len(result["idle"]) == len(scenario.agents) - len(scenario.goals)
    for agent in result["assignment"].values():
        assert result["arrivals"][agent] is not None and result["arrivals"][agent] <= 30.0
    assert result["mission_time_simulated"] == max(result["arrivals"].values())


def test_fly_refuses_an_unknown_policy_mode_before_writing(tmp_path):
    from sdql.multiagent.mission import fly

    scenario = sc.load("homogeneous-sim1")
    out = tmp_path / "mission"
    with pytest.raises(ValueError, match="policy must be one of 'per-goal', 'goal-relative'"):
        fly(scenario, true_profiles(scenario), out, policy="goal_relative")
    assert not out.exists()


def test_heterogeneous_sim3_sends_the_faster_agent_although_the_slow_one_is_closer():
    from sdql.multiagent.supervisor import allocate, distances

    scenario = sc.load("heterogeneous-sim3")
    allocation = allocate(scenario, true_profiles(scenario))
    assert allocation.to_dict()["assignment"] == {"G1": "A1", "G2": "A2"}
    d = distances(scenario)
    assert d[2, 0] < d[0, 0]  # A3 is closer to G1 than A1


def test_predictions_use_the_learned_dynamics_not_the_true_ones():
    from sdql.multiagent.supervisor import predict_times

    scenario = sc.load("heterogeneous-sim3")
    right = true_profiles(scenario)
    slow = {
        k: AgentProfile(
            p.name, p.initial, p.max_speed, p.heading_order, 3.0, p.heading, p.sample_times
        )
        for k, p in right.items()
    }
    assert (predict_times(scenario, slow) > predict_times(scenario, right)).all()


def test_allocate_cli_prints_the_decision_as_json(tmp_path, capsys):
    import json

    from sdql import _io
    from sdql.cli import main

    scenario = sc.load("heterogeneous-sim3")
    profiles = tmp_path / "profiles.json"
    _io.atomic_write_json(profiles, {k: p.to_dict() for k, p in true_profiles(scenario).items()})
    out = tmp_path / "out"
    assert (
        main(
            [
                "allocate",
                "heterogeneous-sim3",
                "--profiles",
                str(profiles),
                "--json",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    for key in (
        "assignment",
        "idle",
        "predicted_times",
        "makespan_predicted",
        "mission_time_simulated",
        "arrivals",
    ):
        assert key in result
    assert result["assignment"] == {"G1": "A1", "G2": "A2"} and result["idle"] == ["A3"]
    assert set(result["predicted_times"]) == {"A1", "A2", "A3"}
    assert {p.name for p in out.iterdir()} >= {"allocation.json", "paths.png", "speeds.png"}
    assert (
        main(
            [
                "allocate",
                "heterogeneous-sim3",
                "--profiles",
                str(profiles),
                "--objective",
                "sum",
                "--out",
                str(tmp_path / "sum"),
            ]
        )
        == 0
    )
    relative = ["--policy", "goal-relative", "--out", str(tmp_path / "relative")]
    assert main(["allocate", "heterogeneous-sim3", "--profiles", str(profiles), *relative]) == 0


def test_allocate_without_profiles_exits_2_and_writes_nothing(tmp_path, capsys):
    from sdql.cli import main

    out = tmp_path / "out"
    assert main(["allocate", "homogeneous-sim1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sdql: error:") and "--train" in err[0]
    assert not out.exists()
    assert main(["allocate", "no-such-scenario", "--out", str(out)]) == 2
    with pytest.raises(SystemExit) as exited:  # argparse's own choice check
        main(["allocate", "homogeneous-sim1", "--objective", "fastest"])
    assert exited.value.code == 2


@pytest.mark.expensive
def test_trained_profiles_recover_the_dynamics_and_decide_sim3(tmp_path):
    from sdql.multiagent.supervisor import allocate
    from sdql.multiagent.training import train_profiles

    scenario = sc.load("heterogeneous-sim3")
    profiles = train_profiles(scenario, tmp_path, episodes=3000, seed=0, max_chunks=0)
    assert profiles["A1"].heading == {"tau": 0.2}
    assert profiles["A2"].heading == {"omega_n": 6.0, "zeta": 0.8}
    assert profiles["A3"].heading == {"omega_n": 10.0, "zeta": 1.2}
    assert all(p.tau_speed == 1.0 for p in profiles.values())
    assert allocate(scenario, profiles).to_dict()["assignment"] == {"G1": "A1", "G2": "A2"}
