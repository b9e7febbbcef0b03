"""New queries from what a run learned (issue 38, item 2): value iteration on the Q grid
over a model of the plant (``sdql.learn.planning``) and ``sdql adapt``.

The planner is checked against an independent solution on a small grid (its own
transitions through the environment's public ``step``, solved by policy iteration
rather than value iteration), then on a run of the rotating robot that learned its
τ_ψ with FODL: a new goal it never trained for, with no real episode.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _refusal import assert_refused, nothing_written, run_cli, write_run

from sdql.cli import main
from sdql.envs.base import SampledDataEnv
from sdql.experiments import adapt as adapting
from sdql.experiments import config as cfg
from sdql.learn import planning
from sdql.tasks.shaping import form_code, shaping_code, shaping_factor

#: The rotating robot on a coarse grid, one T: small enough to solve by hand.
SMALL = [
    "learning.grid={ low = [-10.0, -10.0, -3.14159], high = [10.0, 10.0, 3.14159], "
    "bins = [6, 6, 5] }",
    "sdql.sample_times=[0.2]",
    "task.goal=[4.0, -4.0]",
    "task.goal_tolerance=2.0",
]


def _independent_q(learner):
    """Q of the table's policy class on the true plant, by policy iteration over
    transitions taken through ``SampledDataEnv.step`` (its public interface)."""
    t = learner.sample_times[0]
    factor = shaping_factor(shaping_code(learner.shaping), t)
    env = SampledDataEnv(learner.plant, learner.task, t, learner.h)
    env.reset(seed=0)
    grid, gamma = learner.grid, float(learner.gamma)
    points = grid.points()
    n, m = grid.n_cells, learner.task.n_actions

    def cell(obs):  # the nearest grid point, written out
        low, high, bins = (np.asarray(v, float) for v in (grid.low, grid.high, grid.bins))
        spacing = (high - low) / (bins - 1)
        index = np.clip(np.ceil((obs - low) / spacing - 0.5), 0, bins - 1).astype(int)
        return int(np.ravel_multi_index(index, grid.bins))

    reward, discount, nxt = np.zeros((n, m)), np.ones((n, m)), np.full((n, m), -1)
    for c, point in enumerate(points):
        for a in range(m):
            env.state[:] = point
            total, disc = 0.0, 1.0
            for _ in range(planning.MAX_SAMPLES):
                obs, r, terminated, _, _ = env.step(a)
                total += disc * (
                    r * factor if learner.shaping_form == "multiplicative" else r + factor
                )
                disc *= gamma
                if terminated:
                    break
                if cell(obs) != c:
                    nxt[c, a] = cell(obs)
                    break
            else:
                nxt[c, a] = c
            reward[c, a], discount[c, a] = total, disc
    policy = np.zeros(n, dtype=int)
    for _ in range(100):
        p = np.zeros((n, n))
        for c in range(n):
            if nxt[c, policy[c]] >= 0:
                p[c, nxt[c, policy[c]]] = discount[c, policy[c]]
        v = np.linalg.solve(np.eye(n) - p, reward[np.arange(n), policy])
        q = reward + np.where(nxt >= 0, discount * v[np.maximum(nxt, 0)], 0.0)
        better = np.argmax(q, axis=1)
        if np.array_equal(better, policy) or np.allclose(q.max(axis=1), v, atol=1e-10):
            return q
        policy = better
    raise AssertionError("policy iteration did not settle")


def test_planning_on_the_true_plant_equals_an_independent_solution_on_a_small_grid():
    learner = cfg.build_learner(cfg.load("robot-sdql", SMALL))
    t = learner.sample_times[0]
    transitions = planning.cell_transitions(
        learner.plant, learner.task, learner.grid, t, float(learner.gamma),
        shaping_factor(shaping_code(learner.shaping), t), form_code(learner.shaping_form),
        float(learner.h), samples_per_cell=1,
    )  # fmt: skip
    q, sweeps = planning.value_iteration(transitions, tolerance=1e-12)
    assert sweeps > 1
    assert np.allclose(q, _independent_q(learner), rtol=0, atol=1e-8)
    # Some transitions end at the goal (no bootstrap), the rest reach another cell.
    assert (transitions.next_cell < 0).any() and (transitions.next_cell >= 0).any()


def test_the_planned_path_goes_around_an_obstacle_between_start_and_goal():
    # One start, heading straight at the goal 12 m away, a disc of 2 m radius halfway:
    # the straight line hits it, so a policy that reaches the goal has gone around it.
    query = ["task.goal=[6.0, 0.0]", "task.obstacles=[[0.0, 0.0, 2.0]]",
             "task.initial_x=[-6.1, -5.9]", "task.initial_y=[-0.1, 0.1]",
             "task.initial_heading_deg=[0.0, 0.0]", "sdql.sample_times=[0.1]"]  # fmt: skip
    learner = cfg.build_learner(cfg.load("robot-sdql", query))
    t = learner.sample_times[0]
    transitions = planning.cell_transitions(
        learner.plant, learner.task, learner.grid, t, float(learner.gamma),
        shaping_factor(shaping_code(learner.shaping), t), form_code(learner.shaping_form),
        float(learner.h),
    )  # fmt: skip
    learner.q_table_[0] = planning.value_iteration(transitions)[0]
    evaluation = learner.evaluate(1, keep=1)
    assert evaluation.success_rate == 1.0
    path = evaluation.trajectories[0][0][:, :2]
    assert np.abs(path[0] - [-6.0, 0.0]).max() <= 0.1
    assert np.abs(path[-1] - [6.0, 0.0]).max() <= 1.0
    clearance = np.hypot(path[:, 0], path[:, 1]).min()
    assert clearance > 2.0  # never touched the disc
    assert np.abs(path[:, 1]).max() > 2.0  # went around it, off the straight line
    # Without the disc the same start flies (nearly) straight.
    open_arena = cfg.build_learner(cfg.load("robot-sdql", query[:1] + query[2:]))
    open_arena.q_table_[0] = planning.value_iteration(
        planning.cell_transitions(
            open_arena.plant, open_arena.task, open_arena.grid, t, float(open_arena.gamma),
            shaping_factor(shaping_code(open_arena.shaping), t),
            form_code(open_arena.shaping_form), float(open_arena.h),
        )
    )[0]  # fmt: skip
    straight = open_arena.evaluate(1, keep=1).trajectories[0][0][:, :2]
    assert np.abs(straight[:, 1]).max() < 1.0


def test_a_task_without_a_state_per_grid_point_is_refused():
    learner = cfg.build_learner(cfg.load("pendulum-constant"))
    with pytest.raises(ValueError, match="planning needs a task whose grid point gives a state"):
        planning.start_states(learner.task, np.zeros((1, 3)), 4, 1)


@pytest.fixture(scope="module")
def fodl_run(tmp_path_factory):
    """The rotating robot learning τ_ψ = 1 s with FODL, 2,000 episodes (its policy is
    poor: 10 candidate T share them)."""
    out = tmp_path_factory.mktemp("fodl") / "run"
    assert main(["train", "robot-fodl-tau1", "--set", "learning.episodes=2000",
                 "--set", "evaluation.episodes=50", "--out", str(out)]) == 0  # fmt: skip
    return out


def test_a_new_goal_is_flown_with_no_real_episode_from_the_learned_tau(fodl_run):
    summary = json.loads((fodl_run / "summary.json").read_text())
    tau = summary["dynamics"]["heading"]["refined"]["tau"]
    assert abs(tau - 1.0) < 0.1
    learner, config, report = adapting.adapt(
        fodl_run, ["task.goal=[5.0, 5.0]"], evaluation_episodes=200
    )
    assert report["start"]["plant"]["tau_heading"] == tau  # the learned τ, not the true one
    assert report["start"]["starts_per_cell"] == planning.SAMPLES_PER_CELL
    assert config["task"]["goal"] == [5.0, 5.0] and "dynamics" not in config
    assert list(learner.sample_times) == [summary["best_sample_time"]]
    assert report["real_episodes"] == 0 and learner.episodes_ == 0
    # The zero-shot target, 90%, on this goal and seed.
    assert report["zero_shot"]["success_rate"] >= 0.9
    warm = adapting.adapt(fodl_run, ["task.goal=[5.0, 5.0]"], method="warm",
                          evaluation_episodes=200)[2]  # fmt: skip
    assert warm["zero_shot"]["success_rate"] < report["zero_shot"]["success_rate"]


def test_adapt_is_deterministic_and_writes_its_folder(fodl_run, tmp_path, capsys):
    first = adapting.adapt(fodl_run, ["task.goal=[-5.0, 3.0]"], episodes=200, seed=3,
                           evaluation_episodes=50)  # fmt: skip
    again = adapting.adapt(fodl_run, ["task.goal=[-5.0, 3.0]"], episodes=200, seed=3,
                           evaluation_episodes=50)  # fmt: skip
    assert np.array_equal(first[0].q_table_, again[0].q_table_)
    drop = lambda r: {**r, "start": {k: v for k, v in r["start"].items() if k != "seconds"}}  # noqa: E731
    assert drop(first[2]) == drop(again[2])
    out = tmp_path / "adapted"
    argv = ["adapt", str(fodl_run), "--set", "task.goal=[-5.0, 3.0]", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "from value iteration on the learned model" in printed
    assert {p.name for p in out.iterdir()} == {"config.toml", "checkpoint.npz", "adapt.json"}
    stored = json.loads((out / "adapt.json").read_text())
    assert f"{stored['zero_shot']['success_rate']:.1%} with 0 real episodes" in printed


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--set", "task.goal=[50.0, 0.0]"], "task.goal must lie inside the arena"),
        (["--episodes", "-1"], "episodes must be a whole number >= 0"),
        (["--starts-per-cell", "0"], "starts_per_cell must be a whole number >= 1"),
        (["--set", "sdql.sample_times=[0.5]"], "--set sdql.sample_times: adapt serves"),
        (["--set", "dynamics.noise=0.1"], "--set dynamics.noise: adapt serves"),
        (["--set", "task.obstacles=[[0.5, 0.0, 1.0]]"], "task.obstacles[0] covers the goal"),
        (
            [
                "--set",
                "task.initial_x=[3.0, 4.0]",
                "--set",
                "task.initial_y=[3.0, 4.0]",
                "--set",
                "task.obstacles=[[3.5, 3.5, 1.0]]",
            ],
            "task.obstacles[0] covers every start",
        ),
    ],
)
def test_bad_adapt_input_is_refused(fodl_run, tmp_path, argv, needle):
    with nothing_written(tmp_path), nothing_written(fodl_run):
        out = tmp_path / "adapted"
        assert_refused(*run_cli(["adapt", str(fodl_run), *argv, "--out", str(out)]), needle)


def test_a_run_without_learned_dynamics_is_refused_for_the_learned_model(tmp_path):
    run = tmp_path / "run"
    write_run(run, "robot-sdql", SMALL)  # untrained: its config has no [dynamics]
    out = tmp_path / "adapted"
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["adapt", str(run), "--out", str(out)]), "learned no dynamics")
    # The true model needs none.
    assert main(["adapt", str(run), "--model", "true", "--out", str(out)]) == 0


def test_an_adapted_folder_trains_on_with_resume_bit_identically(fodl_run, tmp_path):
    # Its folder is a run folder: `sdql train --resume` continues its real episodes.
    whole, half = tmp_path / "whole", tmp_path / "half"
    query = ["--set", "task.goal=[5.0, 5.0]", "--seed", "2"]
    assert main(["adapt", str(fodl_run), *query, "--episodes", "300", "--out", str(whole)]) == 0
    assert main(["adapt", str(fodl_run), *query, "--episodes", "150", "--out", str(half)]) == 0
    argv = ["train", str(half / "config.toml"), "--set", "learning.episodes=300",
            "--out", str(half), "--resume"]  # fmt: skip
    assert main(argv) == 0
    a, b = np.load(whole / "checkpoint.npz"), np.load(half / "checkpoint.npz")
    differ = [k for k in a.files if not np.array_equal(a[k], b[k])]
    assert differ == ["wall_time_s"]


def test_the_report_section_says_what_its_numbers_show(tmp_path):
    from sdql.reproduction import beyond_reuse
    from sdql.reproduction.document import Report

    # Two seeds: planning reaches 90% on both for one query, on one for the other.
    results = {
        beyond_reuse.NEW_QUERIES: {
            "system": "robot-fodl-tau1",
            "rollouts": 100,
            "target": 0.9,
            "sources": [
                {
                    "seed": s,
                    "sample_time": 0.08,
                    "tau_hat": 1.004,
                    "success": 0.07,
                    "episodes": 1000,
                }
                for s in (0, 1)
            ],
            "queries": {
                "goal (5, 5)": {
                    "plan, learned model": [0.97, 0.95],
                    "plan, true model": [0.97, 0.96],
                },
                "goal (6, 0), 3 discs": {
                    "plan, learned model": [0.85, 0.92],
                    "plan, true model": [0.90, 0.93],
                },
            },
            "paths": {},
        }
    }
    report = Report(tmp_path)
    beyond_reuse.render_queries(report, results)
    text = report.doc.markdown()
    assert "| goal (5, 5) | plan, learned model | 97.0%, 95.0% | 96.0% | 2/2 |" in text
    assert "for 1 of the 2 new queries (goal (5, 5))" in text
    assert "the largest gap of its median to the true-model planner's is 3.0 points" in text


# ------------------------------------------------------- a plant whose grid point is no state
@pytest.fixture(scope="module")
def pitch_run(tmp_path_factory):
    """The 747 holding θ = 0.05 rad, its two modes learned (the config's 3,000 episodes)."""
    out = tmp_path_factory.mktemp("pitch") / "run"
    assert main(["train", "aircraft-pitch", "--set", "evaluation.episodes=50",
                 "--out", str(out)]) == 0  # fmt: skip
    return out


def test_the_learned_modes_give_the_747_in_its_own_coordinates(pitch_run):
    from sdql.experiments.runner import load_run

    run, config = load_run(pitch_run)
    plant = adapting.learned_plant(run.plant, run.dynamics_results())
    a, b = np.array(config["system"]["A"]), np.array(config["system"]["B"])
    assert plant.state_names == run.plant.state_names
    # Noise-free samples pin A and B: the model is the plant, to fit precision.
    assert np.linalg.norm(np.array(plant.A) - a) / np.linalg.norm(a) < 1e-3
    assert np.linalg.norm(np.array(plant.B) - b) / np.linalg.norm(b) < 1e-3
    assert plant.B[3] == (0.0,)  # θ̇ = q: the elevator does not move θ directly


def test_a_new_target_attitude_is_flown_with_no_real_episode_from_the_learned_modes(pitch_run):
    query = ["task.target=-0.1"]
    _, _, report = adapting.adapt(pitch_run, query, evaluation_episodes=200)
    assert report["start"]["model_episodes"] == 3000 and report["real_episodes"] == 0
    assert report["zero_shot"]["success_rate"] >= 0.9
    # The run's own table, trained for +0.05 rad, does not fly -0.1 rad.
    warm = adapting.adapt(pitch_run, query, method="warm", evaluation_episodes=200)[2]
    assert warm["zero_shot"]["success_rate"] < 0.5


def test_the_plan_on_the_true_747_is_real_episodes_from_the_run_s_table_bit_for_bit(pitch_run):
    planned = adapting.adapt(pitch_run, ["task.target=0.1"], model="true", model_episodes=400,
                             evaluate=False)[0]  # fmt: skip
    warm = adapting.adapt(pitch_run, ["task.target=0.1"], method="warm", episodes=400,
                          evaluate=False)[0]  # fmt: skip
    assert np.array_equal(planned.q_table_, warm.q_table_)
    assert planned.episodes_ == 0 and warm.episodes_ == 400


def test_bad_model_episodes_are_refused(pitch_run, tmp_path):
    with nothing_written(tmp_path), nothing_written(pitch_run):
        out = tmp_path / "adapted"
        argv = ["adapt", str(pitch_run), "--model-episodes", "0", "--out", str(out)]
        assert_refused(*run_cli(argv), "model_episodes must be a whole number >= 1")


def test_modes_that_do_not_cover_every_state_are_refused(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "aircraft-pitch", "--set", "dynamics.modes=1", "--episodes", "300",
                 "--no-eval", "--out", str(out)]) == 0  # fmt: skip
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["adapt", str(out), "--out", str(tmp_path / "adapted")]),
            "no model in the plant's coordinates",
        )
