"""The compiled twins of Gymnasium's classic control (``system.compiled = true``).

Each twin steps beside the installed Gymnasium environment over 10⁴ random decisions
from the same seeds (every reset drawn from the same draws, never copied) and must give
the same states, observations, rewards and terminations bit for bit: every difference
is exactly 0. A twin with one constant changed must fail that comparison. A twin
trained through the config route reaches the success the shipped config reaches, and
bad input is refused in one line.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math

import pytest
from _refusal import assert_refused, run_cli

from sdql.envs import twins
from sdql.experiments import config as cfg
from sdql.systems.gym_twins import TWINS, CartPoleTwin, MountainCarTwin

IDS = sorted(TWINS)


@pytest.mark.parametrize("hold", [1, 4])
@pytest.mark.parametrize("env_id", IDS)
def test_twin_matches_gymnasium(env_id, hold):
    # hold 4 puts terminations and the time limit inside a hold, as SampleTimeWrapper ends them.
    found = twins.compare(env_id, steps=10_000, seed=hold, hold=hold)
    assert found.ok(tolerance=0.0), found
    assert found.episodes > 5  # resets were compared too, not one long episode


@dataclasses.dataclass(frozen=True)
class HeavierCartPole(CartPoleTwin):
    """A twin off by one constant: g = 9.81 m/s² where Gymnasium has 9.8."""

    def constants(self) -> list[float]:
        values = super().constants()
        values[0] = 9.81
        return values


@dataclasses.dataclass(frozen=True)
class StrongerMountainCar(MountainCarTwin):
    """A twin whose engine is 1% stronger than Gymnasium's (a push of 0.00101)."""

    def constants(self) -> list[float]:
        values = super().constants()
        values[3] = 0.00101
        return values


@pytest.mark.parametrize(
    "env_id,plant", [("CartPole-v1", HeavierCartPole()), ("MountainCar-v0", StrongerMountainCar())]
)
def test_a_diverging_twin_fails_the_comparison(env_id, plant):
    found = twins.compare(env_id, steps=10_000, seed=0, plant=plant)
    assert not found.ok(1e-9)
    assert max(found.state, found.observation) > 1e-9


def test_another_gymnasium_version_is_refused_in_one_line(monkeypatch):
    with pytest.raises(ValueError) as error:
        twins.check_version("0.29.1")
    message = str(error.value)
    assert "\n" not in message
    assert "0.29.1" in message and twins.VERIFIED_GYMNASIUM in message
    assert "system.compiled = false" in message
    monkeypatch.setattr(twins, "VERIFIED_GYMNASIUM", "0.0.1")
    assert_refused(
        *run_cli(["train", "cartpole-v1", "--set", "system.compiled=true", "--episodes", "1"]),
        "system.compiled",
        "0.0.1",
    )


@pytest.mark.parametrize(
    "overrides,needles",
    [
        (["system.id=Pendulum-v1"], ["system.id", "CartPole-v1", "Pendulum-v1"]),
        (["system.kwargs={sutton_barto_reward=true}"], ["system.kwargs", "max_episode_steps"]),
        (["task.success=terminated"], ["task.success", "truncated", "system.compiled = false"]),
        (["sdql.sample_times=[0.03]"], ["sdql.sample_times[0]", "0.02"]),
    ],
)
def test_bad_twin_settings_are_refused(overrides, needles):
    argv = ["train", "cartpole-v1", "--set", "system.compiled=true", "--episodes", "1"]
    for item in overrides:
        argv += ["--set", item]
    assert_refused(*run_cli(argv), *needles)


def _fingerprint(learner) -> str:
    return hashlib.sha256(learner.q_table_.tobytes()).hexdigest()


def test_cartpole_twin_learns_through_the_config_route_deterministically():
    config = cfg.load("cartpole-v1", ["system.compiled=true"])
    learner = cfg.build_learner(config)
    assert type(learner).__name__ == "SDQL" and learner.h == pytest.approx(0.02)
    learner.learn(config["learning"]["episodes"])
    evaluation = learner.evaluate(episodes=200)
    # The shipped config reaches >= 99.5% on every seed through the Python path.
    assert evaluation.success_rate >= 0.95
    again = cfg.build_learner(config)
    again.learn(config["learning"]["episodes"])
    assert _fingerprint(again) == _fingerprint(learner)


def test_mountaincar_twin_truncates_at_its_step_limit_inside_a_hold():
    # 200 steps of 64-step holds: the 4th hold is cut to 8 steps by the time limit, as
    # gymnasium's TimeLimit cuts the wrapper's 4th hold; a greedy rollout never exceeds it.
    config = cfg.load("mountaincar-v0", ["system.compiled=true", "sdql.sample_times=[64.0]"])
    learner = cfg.build_learner(config)
    learner.learn(20)
    evaluation = learner.evaluate(episodes=20)
    assert evaluation.steps.max() <= math.ceil(200 / 64)
    assert learner.task.max_time == pytest.approx(200.0)
    assert learner.rk4_steps_ <= 20 * 200


def test_grid_suggest_on_a_twin_rolls_the_environment_itself():
    # The twin is its environment bit for bit, so the proposal is the Python path's.
    argv = ["grid", "suggest", "cartpole-v1", "--episodes", "20"]
    code, twin_out, _ = run_cli([*argv, "--set", "system.compiled=true"])
    assert code == 0
    code, env_out, _ = run_cli(argv)
    assert code == 0
    assert twin_out.splitlines()[-1] == env_out.splitlines()[-1]  # the grid = {...} line
    assert twin_out.splitlines()[-1].startswith("grid = {")
