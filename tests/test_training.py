"""Training each agent–goal pair until its policy flies its legs (sdql.multiagent.training).

One agent and one goal, 3 m from its start: with 100 episodes its greedy policy does not
reach the goal (the rows along its path are still all zero), so the supervisor flies it
on the pursuit law; trained on in chunks, it reaches it on its own policy.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from _refusal import assert_refused, nothing_written, run_cli

from sdql.distribute import SerialBackend
from sdql.errors import ConfigError
from sdql.experiments import runner
from sdql.multiagent import scenario as sc
from sdql.multiagent.supervisor import PLANNED, UNREACHABLE, allocate
from sdql.multiagent.training import STATE_FILE, train_profiles

PLANT = "{ max_speed = 1.0, tau_speed = 1.0, heading_order = 1, tau_heading = 0.2 }"
SCENARIO = f"""name = "one-leg"
[goals]
G1 = [0.0, 0.0]
[agents.A1]
initial = [-3.0, 0.0, 0.0]
plant = {PLANT}
"""
#: Too few episodes for the policy to fly the leg (measured: it times out).
FIRST = 100


@pytest.fixture(scope="module")
def one_leg(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenario") / "one-leg.toml"
    path.write_text(SCENARIO)
    return sc.load(str(path))


def train(scenario, out, **kwargs):
    return train_profiles(
        scenario, out, episodes=FIRST, seed=0, backend=SerialBackend(), figures=False, **kwargs
    )


@pytest.fixture(scope="module")
def flown(one_leg, tmp_path_factory):
    out = tmp_path_factory.mktemp("flown")
    return out, train(one_leg, out, chunk_episodes=1000, max_chunks=10)


def q_table(profile, goal="G1"):
    learner, _ = runner.load_run(Path(profile.policies[goal]))
    return learner.q_table_


def without_folders(profiles):
    return {k: {**p.to_dict(), "policies": None} for k, p in profiles.items()}


def test_an_undertrained_pair_flies_a_planned_policy_and_is_named(one_leg, tmp_path):
    profiles = train(one_leg, tmp_path, max_chunks=0)  # the fixed budget of before
    record = profiles["A1"].training["G1"]
    assert record["episodes"] == FIRST and record["extra_chunks"] == 0
    assert not record["flown"]
    assert any("did not reach the goal within 30 s" in leg for leg in record["failing_legs"])
    # Its own policy fails; one planned on its learned dynamics (value iteration on the
    # Q grid, no real episode) flies the leg, before the pursuit law is tried.
    result = allocate(one_leg, profiles, stop="entry").to_dict()
    assert result["controllers"] == {"A1": PLANNED}
    assert result["arrivals"]["A1"] is not None and result["arrivals"]["A1"] <= 30.0
    reason = result["fallbacks"]["A1-G1"]["reason"]
    assert reason.startswith("its policy, on its learned dynamics, did not reach the goal")
    assert result["training"]["A1-G1"] == record
    # Without a run to plan from (a hand-written profile), the pursuit law flies it.
    bare = {"A1": dataclasses.replace(profiles["A1"], policies={})}
    assert allocate(one_leg, bare, stop="entry").to_dict()["controllers"] == {"A1": "pursuit"}


def test_trained_on_in_chunks_the_pair_flies_its_leg_on_its_policy(one_leg, flown):
    out, profiles = flown
    record = profiles["A1"].training["G1"]
    assert record["flown"] and record["failing_legs"] == []
    assert 1 <= record["extra_chunks"] <= 10
    assert record["episodes"] == FIRST + 1000 * record["extra_chunks"]
    for stop in ("entry", "inside"):
        result = allocate(one_leg, profiles, stop=stop).to_dict()
        assert result["controllers"] == {"A1": "policy"} and result["fallbacks"] == {}
        assert result["arrivals"]["A1"] is not None and result["arrivals"]["A1"] <= 30.0
    state = json.loads((out / "training" / STATE_FILE).read_text())
    assert state["extra_chunks"] == {"A1-G1": record["extra_chunks"]}
    summary = json.loads((out / "training" / "A1-G1" / "summary.json").read_text())
    assert summary["episodes"] == record["episodes"]


def test_the_loop_stops_at_the_cap_and_the_leg_is_named(one_leg, tmp_path):
    profiles = train(one_leg, tmp_path, chunk_episodes=20, max_chunks=2)
    record = profiles["A1"].training["G1"]
    assert record["extra_chunks"] == 2 and record["episodes"] == FIRST + 40
    assert not record["flown"] and record["failing_legs"]
    result = allocate(one_leg, profiles, stop="entry").to_dict()
    assert result["controllers_by_pair"]["A1-G1"] != "policy"
    assert "A1-G1" in result["fallbacks"] and result["training"]["A1-G1"]["max_chunks"] == 2


def test_chunks_continue_bit_for_bit_and_a_seed_gives_the_same_profiles(one_leg, flown, tmp_path):
    _, profiles = flown
    episodes = profiles["A1"].training["G1"]["episodes"]
    # The same episodes in one go: the chunks resumed from checkpoints changed nothing.
    straight = train_profiles(
        one_leg,
        tmp_path / "straight",
        episodes=episodes,
        seed=0,
        max_chunks=0,
        backend=SerialBackend(),
        figures=False,
    )
    np.testing.assert_array_equal(q_table(straight["A1"]), q_table(profiles["A1"]))
    assert straight["A1"].sample_times == profiles["A1"].sample_times
    assert straight["A1"].heading == profiles["A1"].heading
    again = train(one_leg, tmp_path / "again", chunk_episodes=1000, max_chunks=10)
    assert without_folders(again) == without_folders(profiles)
    np.testing.assert_array_equal(q_table(again["A1"]), q_table(profiles["A1"]))


def test_a_larger_cap_continues_from_the_recorded_rounds(one_leg, flown, tmp_path):
    _, profiles = flown
    first = train(one_leg, tmp_path, chunk_episodes=1000, max_chunks=0)
    assert first["A1"].training["G1"]["extra_chunks"] == 0
    resumed = train(one_leg, tmp_path, chunk_episodes=1000, max_chunks=10)
    assert without_folders(resumed) == without_folders(profiles)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"chunk_episodes": 0}, "chunk_episodes must be an integer >= 1, got 0"),
        ({"chunk_episodes": 2.5}, "chunk_episodes must be an integer >= 1"),
        ({"max_chunks": -1}, "max_chunks must be an integer >= 0, got -1"),
        ({"max_chunks": True}, "max_chunks must be an integer >= 0, got True"),
        ({"episodes": 0}, "episodes must be an integer >= 1, got 0"),
        ({"stops": ["never"]}, "stops must be among entry, inside"),
    ],
)
def test_bad_chunk_settings_are_refused_before_anything_is_written(
    one_leg, tmp_path, kwargs, field
):
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match=field):
        train_profiles(one_leg, out, **kwargs)
    assert not out.exists()


def test_a_scenario_with_another_goal_point_is_refused(one_leg, tmp_path):
    moved = sc.parse(
        {"goals": {"G1": [1.0, 0.0]}, "agents": {"A1": {"initial": [-3, 0, 0], "plant": {}}}},
        "moved",
    )
    with pytest.raises(ConfigError, match=r"goal G1 at \[1.0, 0.0\] is not a goal"):
        train_profiles(one_leg, tmp_path / "out", fly_in=[moved])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("flag", "message"),
    [
        ("--chunk-episodes=0", "--chunk-episodes must be an integer >= 1, got 0"),
        ("--max-chunks=-2", "--max-chunks must be an integer >= 0, got -2"),
    ],
)
def test_allocate_refuses_bad_chunk_flags_in_one_line(tmp_path, flag, message):
    with nothing_written(tmp_path):
        result = run_cli(
            ["allocate", "homogeneous-sim1", "--train", flag, "--out", str(tmp_path / "out")]
        )
    assert_refused(*result, message)


def test_a_pair_neither_policy_nor_pursuit_reaches_is_labelled_unreachable():
    from test_supervisor import true_profiles

    # 1 s is too short to cover 5 m at 1 m/s: the pursuit law cannot make it either.
    scenario = sc.parse(
        {
            "time_limit": 1.0,
            "goals": {"G1": [0.0, 0.0]},
            "agents": {"A1": {"initial": [-5, 0, 0], "plant": {}}},
        },
        "too-far",
    )
    result = allocate(scenario, true_profiles(scenario), stop="entry").to_dict()
    assert result["controllers_by_pair"] == {"A1-G1": UNREACHABLE}
    assert result["controllers"] == {"A1": UNREACHABLE}
    assert result["fallbacks"]["A1-G1"]["reason"] == (
        "it has no learned policy for this goal; the pursuit law did not reach the goal within 1 s"
    )
    assert result["predicted_times"]["A1"]["G1"] is None
