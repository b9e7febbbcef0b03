"""A hold chosen per state: ``sdql.selection = "adaptive"`` and the TempoRL port.

The corridor below is built so the right hold is known: far from cell 5 a long hold
of "step" is safe, across cell 5 it is fatal (only "jump" passes cell 5), so a
learner must hold long in one region and short in the other.
"""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest
from _refusal import assert_refused, nothing_written, run_cli

from sdql.experiments.config import build_learner, load
from sdql.learn import GymSDQL, QGrid

CELLS = 10  # the goal
SWITCH = 5  # "step" falls here; "jump" falls anywhere else


class Corridor(gym.Env):
    """Cells 0..10, goal at 10 (+1); "step" (0) and "jump" (1) both move one cell on,
    but "step" at cell 5, or "jump" anywhere but cell 5, falls (−1). One env step is
    1 s; episodes start at a uniformly drawn cell below the goal."""

    metadata: ClassVar[dict] = {"render_modes": []}
    dt = 1.0

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(0.0, float(CELLS), shape=(1,), dtype=np.float64)
        self.action_space = gym.spaces.Discrete(2)
        self.x = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = int(self.np_random.integers(0, CELLS))
        return np.array([float(self.x)]), {}

    def step(self, action):
        falls = (action == 0) == (self.x == SWITCH)
        if falls:
            return np.array([float(self.x)]), -1.0, True, False, {"success": False}
        self.x += 1
        done = self.x == CELLS
        return np.array([float(self.x)]), 1.0 if done else 0.0, done, False, {"success": done}


def corridor(**settings) -> GymSDQL:
    env = gym.wrappers.TimeLimit(Corridor(), max_episode_steps=40)
    grid = QGrid(low=(0.0,), high=(float(CELLS),), bins=(CELLS + 1,))
    values = dict(
        sample_times=[1.0, 2.0, 4.0],
        alpha=0.5,
        gamma=0.95,
        epsilon=0.3,
        epsilon_sample_time=0.0,
        seed=3,
        success="info",
    )
    values.update(settings)
    return GymSDQL(env, grid, **values)


def test_adaptive_holds_long_where_safe_and_short_where_long_is_fatal():
    learner = corridor(selection="adaptive", decision_cost=0.05).learn(3000)
    assert learner.predict_hold([0.0]) == (4.0, 0)  # 0 -> 4: four safe steps in one
    assert learner.predict_hold([6.0]) == (4.0, 0)  # 6 -> 10: past the switch, long again
    assert learner.predict_hold([4.0]) == (1.0, 0)  # any longer hold steps at 5 and falls
    assert learner.predict_hold([SWITCH]) == (1.0, 1)  # only one jump, at 5 itself
    assert learner.predict([SWITCH]) == 1 and learner.predict([0.0]) == 0
    evaluation = learner.evaluate(50)
    assert evaluation.success_rate == 1.0
    summary = evaluation.to_dict()
    # From any start: at most 4 decisions, and the histogram counts every one of them.
    assert summary["mean_steps"] <= 4.0
    assert sum(summary["hold_histogram"].values()) == evaluation.steps.sum()
    assert summary["mean_primitive_steps"] == pytest.approx(evaluation.primitive_steps.mean())


def test_without_a_decision_cost_adaptive_still_avoids_every_fatal_hold():
    learner = corridor(selection="adaptive").learn(3000)
    for x in range(CELLS):
        hold, action = learner.predict_hold([float(x)])
        steps = int(hold)
        # the hold's cells x .. x+steps-1 must each take the action that passes them
        assert all((action == 1) == (c == SWITCH) for c in range(x, min(x + steps, CELLS))), x


def test_temporl_learns_the_known_skips_of_the_corridor():
    learner = corridor(selection="temporl").learn(3000)
    q = learner.q_table_  # slice 0: action Q; slice 1 + j: skip Q of hold j
    holds = (1, 2, 4)
    for x in range(SWITCH):
        assert int(np.argmax(q[0, x])) == (1 if x == SWITCH else 0)
        for j, m in enumerate(holds):
            safe = x + m <= SWITCH  # a hold of "step" that stops at or before cell 5
            visited = q[1 + j, x, 0] != 0.0
            if visited:
                assert (q[1 + j, x, 0] > 0) == safe, (x, m, q[1 + j, x, 0])
        hold, action = learner.predict_hold([float(x)])
        assert action == 0 and x + int(hold) <= SWITCH  # the greedy skip is a safe one
    assert learner.evaluate(50).success_rate == 1.0


def test_adaptive_with_one_candidate_is_the_fixed_t_learner_bit_for_bit():
    sets = ["sdql.sample_times=[0.05]", "learning.episodes=300"]
    fixed = build_learner(load("pendulum-constant", sets)).learn(300)
    adaptive = build_learner(load("pendulum-constant", [*sets, "sdql.selection=adaptive"])).learn(
        300
    )
    assert np.array_equal(fixed.q_table_, adaptive.q_table_)
    assert np.array_equal(fixed.v_sample_time_, adaptive.v_sample_time_)
    for name, curve in fixed.curves_.items():
        assert np.array_equal(curve, adaptive.curves_[name]), name
    a, b = fixed.evaluate(30), adaptive.evaluate(30)
    assert np.array_equal(a.outcomes, b.outcomes) and np.array_equal(a.steps, b.steps)
    assert np.array_equal(a.steps, b.primitive_steps)


def test_adaptive_with_one_candidate_on_the_gym_path_is_the_fixed_learner_bit_for_bit():
    fixed = corridor(sample_times=[1.0]).learn(300)
    adaptive = corridor(sample_times=[1.0], selection="adaptive").learn(300)
    assert np.array_equal(fixed.q_table_, adaptive.q_table_)
    assert np.array_equal(fixed.curves_["steps"], adaptive.curves_["steps"])


@pytest.mark.parametrize("selection", ["adaptive", "temporl"])
def test_per_state_holds_are_deterministic_and_resume_bit_identically(tmp_path, selection):
    sets = [
        f"sdql.selection={selection}",
        "sdql.sample_times=[0.04,0.08,0.16,0.32]",
        "learning.gamma=0.94",
    ]
    if selection == "adaptive":
        sets.append("sdql.decision_cost=0.5")
    config = load("pendulum-constant", sets)
    whole = build_learner(config).learn(400)
    again = build_learner(config).learn(400)
    assert np.array_equal(whole.q_table_, again.q_table_)
    half = build_learner(config).learn(200)
    half.save(tmp_path / "half.npz")
    resumed = type(half).load(tmp_path / "half.npz").learn(200)
    assert np.array_equal(whole.q_table_, resumed.q_table_)
    assert np.array_equal(whole.rng_state_, resumed.rng_state_)
    assert whole.evaluate(20).to_dict() == resumed.evaluate(20).to_dict()


def test_gym_adaptive_resumes_bit_identically(tmp_path):
    whole = corridor(selection="adaptive", decision_cost=0.05).learn(200)
    half = corridor(selection="adaptive", decision_cost=0.05).learn(100)
    half.save(tmp_path / "half.npz")
    resumed = GymSDQL.load(tmp_path / "half.npz", env=gym.wrappers.TimeLimit(Corridor(), 40))
    resumed.learn(100)
    assert np.array_equal(whole.q_table_, resumed.q_table_)


@pytest.mark.parametrize(
    ("sets", "named"),
    [
        (["sdql.selection=sometimes"], "sdql.selection"),
        (["sdql.selection=adaptive", "sdql.decision_cost=-1"], "sdql.decision_cost"),
        (["sdql.selection=adaptive", "sdql.sample_times=[0.04,0.06]"], "sdql.sample_times[1]"),
        (["sdql.decision_cost=1"], "sdql.decision_cost"),
        (["sdql.selection=temporl", "sdql.decision_cost=1"], "sdql.decision_cost"),
        (
            ["sdql.selection=adaptive", "sdql.share=knn", "sdql.sample_times=[0.04,0.08]"],
            "sdql.share",
        ),
    ],
)
def test_bad_per_state_settings_exit_2_with_one_line(tmp_path, sets, named):
    out = tmp_path / "run"
    argv = ["train", "pendulum-constant", "--out", str(out)]
    for item in sets:
        argv += ["--set", item]
    with nothing_written(tmp_path):
        assert_refused(*run_cli(argv), named)


def test_gym_holds_that_are_not_multiples_are_refused():
    with pytest.raises(ValueError, match=r"sample_times\[1\] = 3 s is not a whole multiple"):
        corridor(sample_times=[2.0, 3.0], selection="adaptive")


def test_allocate_refuses_an_agent_with_a_hold_chosen_per_state():
    from sdql._io import parse_text
    from sdql.errors import ConfigError
    from sdql.multiagent.scenario import parse

    text = """
name = "one"
[goals]
G1 = [5.0, 5.0]
[agents.a]
initial = [0.0, 0.0, 0.0]
selection = "adaptive"
"""
    with pytest.raises(ConfigError, match=r"agents\.a\.selection must be 'value'.*own rollouts"):
        parse(parse_text(text, "scenario"), "scenario")


def test_the_reproduction_section_plans_every_method_and_states_its_own_numbers(tmp_path):
    from sdql.reproduction import beyond_holds as section
    from sdql.reproduction.document import Report
    from sdql.reproduction.section import Planning

    specs = section.plan_holds(Planning([section.ADAPTIVE_HOLD], 2, True, tmp_path))
    methods = {s.extra["method"] for s in specs}
    assert len(specs) == 2 * len(methods)
    assert {"workable rule", "TempoRL", "adaptive, cost 0", "fixed 0.8"} <= methods

    def runs(success: float, decisions: float) -> list[dict]:
        return [
            dict(seed=s, successes=round(success * 100), rollouts=100, success=success,
                 decisions=decisions, primitive=40.0, episodes=1000, wall_s=1.0, folder="x")
            for s in range(2)
        ]  # fmt: skip

    results = {
        section.ADAPTIVE_HOLD: {
            "system": "robot-sdql",
            "candidates": [0.2, 0.4, 0.8],
            "target": 0.95,
            "confidence": 0.95,
            "truth": 0.8,
            "methods": {
                "fixed 0.8": runs(0.97, 12.0),
                "workable rule": runs(0.97, 12.0),
                "TempoRL": runs(0.99, 20.0),
                "adaptive, cost 0": runs(0.99, 27.0),
                "adaptive, cost 1": runs(0.96, 9.0),
                "adaptive, cost 2": runs(0.80, 6.0),  # fewer, but below the target
            },
        }
    }
    report = Report(tmp_path)
    section.render_holds(report, results)
    text = report.doc.markdown()
    assert "come from adaptive, cost 1: 9.0 per episode, 0.75 times the fixed T*'s 12.0" in text
    assert "TempoRL makes 20.0 at 99.0%" in text


def test_an_adaptive_evaluation_is_the_same_shared_out_by_a_backend():
    from sdql.distribute import SerialBackend

    sets = ["sdql.selection=adaptive", "sdql.sample_times=[0.04,0.08,0.16]", "sdql.decision_cost=1"]
    learner = build_learner(load("pendulum-constant", sets)).learn(300)
    here = learner.evaluate(2500)  # three blocks of rollouts
    shared = learner.evaluate(2500, backend=SerialBackend())
    assert here.to_dict() == shared.to_dict()
    assert here.hold_counts.sum() == here.steps.sum()


def test_a_hold_map_spans_the_dimensions_where_the_greedy_hold_varies_most():
    from sdql.plots.holds import greedy_holds, hold_map, map_dimensions

    holds = np.zeros((3, 4, 5))
    holds[:, :, :] = np.arange(5)[None, None, :]  # varies along the last dimension
    holds[1, :, :] += 10.0  # and along the first
    assert map_dimensions(["a", "b", "c"], holds) in ((2, 0), (0, 2))
    assert map_dimensions(["x", "y", "psi"], holds) == (0, 1)  # a named pair first
    learner = corridor(selection="adaptive", decision_cost=0.05).learn(300)
    greedy = greedy_holds(learner)
    assert greedy.shape == (CELLS + 1,)
    assert greedy[4] == learner.predict_hold([4.0])[0]
    hold_map(learner)  # a 1-D state draws too


def test_a_hold_map_cuts_the_other_dimensions_where_it_was_learned_most():
    from sdql.plots.holds import map_cut

    holds = np.full((4, 5, 3, 6), np.nan)  # mapped over dimensions 0 and 2
    holds[:, 1, :, 4] = 1.0  # one plane learned everywhere ...
    holds[0, 2, 0, 2] = 2.0  # ... another at a single point; the middle (2, 3) never
    assert map_cut(holds, 0, 2) == {1: 1, 3: 4}
    assert map_cut(holds[:, 0, :, 0], 0, 1) == {}  # nothing else to cut


def test_the_benchmarks_floor_finds_the_fewest_holds_a_mountaincar_plan_needs():
    """The floor the adaptive benchmark states for MountainCar-v0. From -0.45 at rest,
    32 steps of "left" then "right" reaches the goal after 93 steps (an independent
    replay of the env's equations, below), so two holds of [32, 96] suffice there; one
    hold never climbs; from -0.6 no two-hold plan of these lengths does."""
    import importlib.util
    import math
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "adaptive_hold.py"
    spec = importlib.util.spec_from_file_location("adaptive_hold", path)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    sys.modules["adaptive_hold"] = module
    try:
        spec.loader.exec_module(module)  # type: ignore[union-attr]
        floor = module.fewest_decisions([32.0, 96.0], n_starts=5, depth=2)
    finally:
        del sys.modules["adaptive_hold"]

    def replay(x: float, left: int) -> int | None:  # MountainCarEnv.step, written out
        v = 0.0
        for t in range(200):
            force = -1 if t < left else 1
            v = min(max(v + force * 0.001 - math.cos(3 * x) * 0.0025, -0.07), 0.07)
            x = min(max(x + v, -1.2), 0.6)
            v = 0.0 if x == -1.2 and v < 0 else v
            if x >= 0.5:
                return t + 1
        return None

    assert floor["starts"] == pytest.approx([-0.6, -0.55, -0.5, -0.45, -0.4])
    assert replay(-0.45, 32) == 93
    assert floor["fewest"][3] == 2
    assert floor["fewest"][0] is None  # more than two holds of 32 or 96 from -0.6
    assert not any(floor["one_decision_any_hold"])
    assert floor["two_decisions_any_hold"][3]
