"""A hold chosen per state on the neural Q-function (``sdql.selection = "adaptive"``
with a ``[network]`` section; :mod:`sdql.learn.network.holding`).

Covers: the transitions one hold gives the replay buffer (every shorter candidate
inside it, discounted per primitive step, and at a goal every longer one), computed by
hand; with one candidate the adaptive network is the fixed-T network bit for bit; a run
is the same in one call or in chunks and resumes from a checkpoint bit for bit with
holds in flight, for the adaptive rule and TempoRL's t-DQN alike; TempoRL's action
network learns from every primitive step and its skip network from every hold, and
acts as its greedy choice says; greedy rollouts count decisions and holds; a decision
cost makes the greedy policy hold longer on CartPole's twin; a searched cost, a cost
under TempoRL and holds that are not whole multiples are refused in one line.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")

from _network import CONFIG, SMALL, assert_same_state, small_learner

from sdql.cli import main
from sdql.learn.network.holding import HoldTraces

HOLDS = ["sdql.selection=adaptive", "sdql.sample_times=[0.02, 0.04, 0.08]"]


def learner(seed: int = 0, *extra: str):
    return small_learner(seed, *extra, base=SMALL)


def test_one_hold_gives_every_shorter_candidate_and_at_a_goal_every_longer_one():
    gamma, cost = 0.5, 0.25
    traces = HoldTraces(1, np.array([1, 2, 4]), 1, gamma)
    traces.start(np.array([0]), np.array([2]), np.array([1]), np.array([[0.0]]))
    acting, no = np.array([True]), np.array([False])
    got = []
    for n, reward in enumerate((1.0, 2.0, 3.0), start=1):
        end = np.array([n == 3])  # a goal at the third primitive step of the 4-step hold
        got.append(
            traces.after_step(acting, np.array([reward]), np.array([[float(n)]]), end, no, cost)
        )
    # Step 1: the 1-step hold from state 0.
    obs, actions, rewards, next_obs, terminal, holds, steps = got[0]
    assert obs[:, 0].tolist() == [0.0] and holds.tolist() == [0] and steps.tolist() == [1]
    assert rewards.tolist() == [1.0 - cost] and next_obs[:, 0].tolist() == [1.0]
    # Step 2: the 2-step hold from 0 (1 + 0.5 * 2) and the 1-step hold from 1.
    obs, actions, rewards, next_obs, terminal, holds, steps = got[1]
    assert list(zip(obs[:, 0], holds, steps, rewards, strict=True)) == [
        (0.0, 1, 2, 2.0 - cost),
        (1.0, 0, 1, 2.0 - cost),
    ]
    assert not terminal.any() and actions.tolist() == [1, 1]
    # Step 3, a goal: from 0 the 4-step hold ended here too; from 1 the 2- and 4-step;
    # from 2 all three.
    obs, actions, rewards, next_obs, terminal, holds, steps = got[2]
    from_0 = 1.0 + 0.5 * 2.0 + 0.25 * 3.0
    from_1 = 2.0 + 0.5 * 3.0
    assert list(zip(obs[:, 0], holds, steps, rewards, strict=True)) == [
        (0.0, 2, 3, np.float32(from_0 - cost)),
        (1.0, 1, 2, np.float32(from_1 - cost)),
        (1.0, 2, 2, np.float32(from_1 - cost)),
        (2.0, 0, 1, np.float32(3.0 - cost)),
        (2.0, 1, 1, np.float32(3.0 - cost)),
        (2.0, 2, 1, np.float32(3.0 - cost)),
    ]
    assert terminal.all() and (next_obs[:, 0] == 3.0).all()
    assert traces.deciding(acting).tolist() == [True]  # the goal ended the hold


def test_a_timeout_ends_a_hold_with_no_longer_transition():
    traces = HoldTraces(1, np.array([1, 3]), 1, 0.9)
    traces.start(np.array([0]), np.array([1]), np.array([0]), np.array([[0.0]]))
    acting, no = np.array([True]), np.array([False])
    traces.after_step(acting, np.array([1.0]), np.array([[1.0]]), no, no, 0.0)
    *_, holds, steps = traces.after_step(
        acting, np.array([1.0]), np.array([[2.0]]), no, acting, 0.0
    )
    assert holds.tolist() == [0] and steps.tolist() == [1]
    assert traces.deciding(acting).tolist() == [True]


def test_adaptive_with_one_candidate_is_the_fixed_t_network_bit_for_bit():
    fixed = learner(2, "sdql.selection=value").learn(30)
    adaptive = learner(2, "sdql.selection=adaptive").learn(30)
    one, two = fixed.state_arrays(), adaptive.state_arrays()
    for key in one:
        if key != "wall_time_s":
            assert np.array_equal(one[key], two[key]), key
    a, b = fixed.evaluate(20), adaptive.evaluate(20)
    assert np.array_equal(a.returns, b.returns) and np.array_equal(a.steps, b.steps)
    assert b.hold_counts is not None and b.hold_counts.sum() == b.steps.sum()


@pytest.mark.parametrize("rule", ["adaptive", "temporl"])
def test_chunks_and_a_checkpoint_with_holds_in_flight_resume_bit_for_bit(tmp_path, rule):
    sets = [f"sdql.selection={rule}", HOLDS[1]]
    whole = learner(5, *sets).learn(40)
    chunked = learner(5, *sets)
    for _ in range(4):
        chunked.learn(10, chunk=3)
    assert_same_state(whole, chunked)
    if rule == "temporl":  # its skip network learned, and is in the checkpoint
        assert "skip_net_0_weight" in whole.state_arrays()
        assert whole._skip.replay.size > whole._replay.size
    half = learner(5, *sets).learn(17)
    assert half._holds.taken.any()  # some copy is mid-hold at the checkpoint
    half.save(tmp_path / "half.npz")
    from sdql.learn.network import NetworkSDQL

    resumed = NetworkSDQL.load(tmp_path / "half.npz")
    resumed.learn(23)
    assert_same_state(whole, resumed)


def test_temporl_learns_its_actions_from_every_step_and_its_holds_from_every_hold():
    trained = learner(3, "sdql.selection=temporl", HOLDS[1], "network.buffer_size=100000").learn(30)
    steps = int(trained.learning_counters_[0])  # environment steps acted
    assert trained._replay.size == steps  # one primitive transition a step, to the actions
    assert (trained._replay.hold_steps[:steps] == 1).all()
    assert (trained._replay.sample_time_index[:steps] == 0).all()  # the one action head
    skips = trained._skip.replay
    assert skips.size > steps and set(np.unique(skips.hold_steps[: skips.size])) <= {1, 2, 3, 4}
    # Greedy: the action network's best action, then the skip network's best hold for it.
    obs = np.array([0.01, -0.2, 0.03, 0.1])
    hold, action = trained.predict_hold(obs)
    scaled = trained._scaled(obs[None, :])
    assert action == int(np.argmax(trained._values(obs[None, :])[0, 0]))
    best = int(np.argmax(trained._skip.values(scaled, np.array([action]))[0]))
    assert hold == pytest.approx(trained.holds()[best] * 0.02)


@pytest.mark.parametrize("rule", ["adaptive", "temporl"])
def test_greedy_rollouts_count_decisions_and_holds(rule):
    trained = learner(1, f"sdql.selection={rule}", HOLDS[1]).learn(40)
    evaluation = trained.evaluate(30)
    holds = trained.holds()
    assert (
        evaluation.hold_counts is not None
        and evaluation.hold_counts.sum() == evaluation.steps.sum()
    )
    # Each decision's hold runs whole unless the episode ends inside it.
    assert (evaluation.primitive_steps <= evaluation.steps * holds.max()).all()
    assert (evaluation.primitive_steps >= evaluation.steps).all()
    assert evaluation.holds == pytest.approx((0.02, 0.04, 0.08))
    # The kept rollouts note their decisions: each hold runs until the next decision.
    kept = trained.evaluate(10, keep=3)
    # (the kept episodes among the first 10 to end: the copies step together)
    assert kept.decisions is not None and len(kept.decisions) == len(kept.trajectories) >= 1
    for (_, actions), (steps_at, chose) in zip(kept.trajectories, kept.decisions, strict=True):
        assert steps_at[0] == 0 and len(steps_at) == len(chose)
        assert np.array_equal(np.diff(steps_at), holds[chose[:-1]])
        assert steps_at[-1] < len(actions) <= steps_at[-1] + holds[chose[-1]]
        for start, stop in zip(steps_at, [*steps_at[1:], len(actions)], strict=True):
            assert (actions[start:stop] == actions[start]).all()  # one action a hold
    hold, action = trained.predict_hold(np.zeros(4))
    assert hold in (0.02, 0.04, 0.08) and action in (0, 1)


def test_a_decision_cost_makes_the_network_hold_longer(tmp_path):
    # CartPole's twin with holds of 1, 2 and 4 steps. A step earns 1; at a cost of 2 a
    # decision costs two steps' reward, so the greedy policy holds longer per decision
    # than at cost 0 (per primitive step: a policy that fails soon also decides little).
    mean_hold = {}
    for cost in (0.0, 2.0):
        out = tmp_path / f"cost{cost:g}"
        argv = ["train", CONFIG, "--set", "sdql.selection=adaptive"]
        argv += ["--set", "sdql.sample_times=[0.02, 0.04, 0.08]"]
        argv += ["--set", f"sdql.decision_cost={cost}", "--episodes", "300", "--out", str(out)]
        assert main(argv) == 0
        best = json.loads((out / "summary.json").read_text())["evaluation"]["best"]
        mean_hold[cost] = best["mean_primitive_steps"] / best["mean_steps"]
    assert mean_hold[2.0] > mean_hold[0.0]


@pytest.mark.parametrize(
    "overrides, words",
    [
        (
            ["sdql.selection=temporl", "sdql.sample_times=[0.02, 0.04]", "sdql.decision_cost=1"],
            "sdql.decision_cost = 1 applies only to sdql.selection = 'adaptive'",
        ),
        (
            [*HOLDS, "sdql.decision_cost=auto"],
            'sdql.decision_cost = "auto" does not run on [network] yet',
        ),
        (
            ["sdql.selection=adaptive", "sdql.sample_times=[0.02, 0.03]"],
            "is not a whole multiple of the smallest candidate",
        ),
    ],
)
def test_what_holds_on_the_network_cannot_do_is_refused(tmp_path, capsys, overrides, words):
    out = tmp_path / "run"
    argv = ["train", CONFIG]
    for override in overrides:
        argv += ["--set", override]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err
    assert not out.exists()


def test_render_draws_an_adaptive_network_run_with_its_own_decisions(tmp_path):
    pytest.importorskip("pygame")  # CartPole's frames (the render extra)
    from sdql.experiments import runner
    from sdql.plots import clips

    out = tmp_path / "run"
    argv = ["train", CONFIG, *[f"--set={s}" for s in [*SMALL, *HOLDS]], "--episodes", "40"]
    assert main([*argv, "--no-eval", "--out", str(out)]) == 0
    gif = tmp_path / "clip.gif"
    assert main(["render", str(out), "--episodes", "2", "--out", str(gif)]) == 0
    assert gif.stat().st_size > 0
    learner, _ = runner.load_run(out)
    made, timeline = clips.plant_clips(learner, 2, seed=7)
    evaluation = learner.evaluate(2, keep=2, seed=7)
    assert timeline.holds == pytest.approx((0.02, 0.04, 0.08))
    for clip, (steps_at, chose) in zip(made, evaluation.decisions, strict=True):
        assert np.array_equal(clip.decisions, steps_at) and np.array_equal(clip.hold_index, chose)
