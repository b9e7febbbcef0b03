"""The planar quadrotor and its hover task: the model's signs and equilibrium, the task's
box, arena and tilt limit, the hover thrust the plant fills in, the Gymnasium
environment and its vector env, and a config that trains."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sdql  # noqa: F401 - registers the environments
from sdql.systems.quadrotor import QuadrotorParams, quadrotor_derivative
from sdql.tasks.base import BOUNDARY, GOAL, RUNNING
from sdql.tasks.hover import HoverTask, hover_evaluate, hover_task_for

PLANT = QuadrotorParams()


def rates(state, u):
    out = np.zeros(6)
    quadrotor_derivative(np.asarray(state, float), np.asarray(u, float), PLANT.as_array(), out)
    return out


def test_the_hover_thrust_holds_a_level_airframe_still():
    hover = PLANT.hover_thrust
    assert hover == pytest.approx(0.5 * 0.030 * 9.80665)
    assert np.allclose(rates([0.3, 1.0, 0.0, 0.0, 0.0, 0.0], [hover, hover]), 0.0)


def test_a_stronger_left_side_tilts_and_pushes_toward_plus_x():
    hover = PLANT.hover_thrust
    tilting = rates([0, 1, 0, 0, 0, 0], [1.2 * hover, 0.8 * hover])
    assert tilting[5] == pytest.approx(PLANT.arm * 0.4 * hover / PLANT.inertia)
    tilted = rates([0, 1, math.radians(10), 0, 0, 0], [hover, hover])
    assert tilted[3] > 0 and tilted[4] < 0  # thrust leans toward +x, lifts less


def test_commands_are_clipped_to_what_a_side_can_give():
    assert rates([0, 1, 0, 0, 0, 0], [-1.0, -1.0])[4] == pytest.approx(-PLANT.gravity)
    top = rates([0, 1, 0, 0, 0, 0], [10.0, 10.0])[4]
    assert top == pytest.approx(2 * PLANT.side_thrust / PLANT.mass - PLANT.gravity)


def test_an_airframe_that_cannot_lift_itself_is_refused():
    with pytest.raises(ValueError, match="side_thrust must lift the airframe"):
        QuadrotorParams(side_thrust=0.1)


def test_the_task_reads_its_box_arena_and_tilt():
    task = hover_task_for(HoverTask(), PLANT)
    tp = task.as_array()
    at_target = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    assert hover_evaluate(at_target, tp) == (100.0, GOAL)
    assert hover_evaluate(at_target + [0, 0, 0, 0.5, 0, 0], tp)[1] == RUNNING  # too fast
    assert hover_evaluate(at_target + [1.6, 0, 0, 0, 0, 0], tp) == (-100.0, BOUNDARY)
    assert hover_evaluate(at_target + [0, 0, math.radians(61), 0, 0, 0], tp)[1] == BOUNDARY
    reward, status = hover_evaluate(at_target + [0.3, 0.4, 0, 0, 0, 0], tp)
    assert status == RUNNING and reward == pytest.approx(-0.5)
    assert task.n_actions == 9 and task.hover_thrust == PLANT.hover_thrust


def test_the_environment_passes_gymnasiums_checks_and_hovers():
    env = gym.make("sdql/Quadrotor-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    steps = 0
    truncated = False
    while not truncated:  # both sides at the hover thrust: still, until the time limit
        obs2, _, terminated, truncated, _ = env.step(4)
        assert not terminated
        steps += 1
    assert steps == 500 and np.allclose(obs2, obs)  # 5 s of 0.01 s


def test_the_vector_env_steps_64_copies():
    vector = gym.make_vec("sdql/Quadrotor-v0", num_envs=64)
    obs, _ = vector.reset(seed=1)
    assert obs.shape == (64, 6)
    _, rewards, *_ = vector.step(np.full(64, 4))
    assert rewards.shape == (64,)


def test_the_shipped_config_trains(tmp_path):
    from sdql.cli import main

    out = tmp_path / "run"
    assert main(["train", "quadrotor-hover", "--episodes", "200", "--out", str(out)]) == 0
