"""``sdql.decision_cost = "auto"`` (issue 40): the search for the fewest decisions that
still reach the success target.

The search's moves are driven first by a *simulated* learner whose greedy success and
decisions at each cost are known functions (so the best cost holds by construction,
exactly), then by real learners: the corridor of ``test_adaptive`` (a Gymnasium plant
whose fewest decisions and the cost that breaks success are known in closed form), and
the compiled loop on the pendulum for determinism and resume.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from _refusal import assert_refused, nothing_written, run_cli
from test_adaptive import corridor

from sdql.cli import main
from sdql.experiments import config as cfg
from sdql.learn.selection import AutoCost, CostSearch, report
from sdql.learn.selection import cost as cost_search


# ---------------------------------------------------------------------------------------
# A simulated learner: success and decisions are known functions of the cost
# ---------------------------------------------------------------------------------------
class Simulated:
    """What the search sees of a learner. At cost c, after n episodes trained at it, a
    rollout succeeds with probability ``p(c, n)`` and makes ``decisions(c)`` decisions,
    each returning ``per_decision``. Its "policy" is the cost it last trained at."""

    def __init__(
        self,
        p: Callable[[float, int], float],
        decisions: Callable[[float], float],
        per_decision: float = 1.0,
        seed: int = 0,
    ):
        self.p, self.decisions, self.per_decision = p, decisions, per_decision
        self.seed = seed
        self.episodes_ = 0
        self.search: CostSearch | None = None
        self.policy = np.zeros(1)
        self.restored = 0

    def greedy_rollouts(self, i: int, episodes: int, stream: Any) -> Any:
        rng = np.random.default_rng(stream)
        search = self.search
        assert search is not None and i == search.acting
        k = search.current
        trained = self.episodes_ - int(search.begun[k])
        c = search.cost
        steps = np.full(episodes, round(self.decisions(c)))
        return SimpleNamespace(
            successes=rng.random(episodes) < self.p(c, trained),
            steps=steps,
            returns=steps * self.per_decision,
        )

    def policy_snapshot(self) -> np.ndarray:
        return np.array([self.search.cost if self.search is not None else 0.0])

    def restore_policy(self, snapshot: np.ndarray) -> None:
        self.policy = np.array(snapshot)
        self.restored += 1


def run(settings: AutoCost, learner: Simulated, chunk: int = 10**12) -> CostSearch:
    """A whole search on a simulated learner, as ``learn`` drives it."""
    state = CostSearch(settings, acting=2)
    learner.search = state
    while not state.finished:
        n = state.next_segment(learner, learner.episodes_, 10**12, chunk)
        learner.episodes_ += n
        state.after_segment(learner)
    return state


SETTINGS = AutoCost(
    probe_episodes=2000, check_every=100, settle=300, tolerance=0.1, search_episodes=100_000
)


def threshold(c_star: float, ready: int = 200) -> Callable[[float, int], float]:
    """99% success at costs up to ``c_star`` once trained ``ready`` episodes at it, 60%
    above it, however long."""
    return lambda c, n: 0.99 if c <= c_star and n >= ready else 0.6


def falling(c: float) -> float:
    return 1000.0 / (1.0 + c)


@pytest.mark.parametrize("c_star", [0.3, 1.7, 5.0, 37.0])
def test_the_search_finds_a_known_best_cost_within_the_tolerance(c_star):
    # Decisions fall with the cost, so the best cost is the largest that still works.
    learner = Simulated(threshold(c_star), falling, per_decision=0.25)
    state = run(SETTINGS, learner)
    summary = state.summary(learner)
    assert summary["ended"] == cost_search.ENDED_NAMES[cost_search.BRACKETED]
    lo, hi = summary["last_confirmed"], summary["first_failed_above"]
    assert lo <= c_star < hi <= lo * (1 + SETTINGS.tolerance) * (1 + 1e-9)
    assert summary["cost"] == lo and summary["decisions"] == pytest.approx(round(falling(lo)))
    assert summary["cost_0_decisions"] == 1000.0
    # The first raised cost is the cost-0 policy's |return| per decision; each next one
    # doubles the last confirmed, until one fails.
    costs = [r["cost"] for r in summary["tried"]]
    assert summary["first_cost"] == 0.25 and costs[:2] == [0.0, 0.25]
    growth = [0.25 * 2**j for j in range(12) if 0.25 * 2 ** (j - 1) <= c_star]
    assert costs[1 : len(growth) + 1] == pytest.approx(growth)
    # Bisection, not a sweep: a handful of costs.
    assert len(costs) <= len(growth) + 1 + math.ceil(math.log2(math.log(2) / math.log(1.1)))
    # A raised cost is first checked after its settling episodes, not at once.
    assert all(r["episodes"] >= SETTINGS.settle for r in summary["tried"][1:])
    # The learner ends on the policy kept when the answer was confirmed.
    assert learner.policy[0] == lo


def test_a_higher_cost_that_confirms_with_more_decisions_does_not_replace_the_fewest():
    # Decisions are fewest at cost 2 and rise again above it; every cost up to 9 works.
    learner = Simulated(threshold(9.0), lambda c: 10 + 5 * abs(math.log2(c / 2)) if c else 40)
    summary = run(dataclasses.replace(SETTINGS, low=0.5), learner).summary(learner)
    assert summary["last_confirmed"] > 4  # the bracket is found above the answer
    assert summary["cost"] == 2.0 and summary["decisions"] == 10.0
    assert learner.policy[0] == 2.0


def test_a_first_cost_that_fails_halves_until_one_works():
    learner = Simulated(threshold(0.1), falling)
    summary = run(dataclasses.replace(SETTINGS, low=1.0), learner).summary(learner)
    costs = [r["cost"] for r in summary["tried"]]
    assert costs[:6] == [0.0, 1.0, 0.5, 0.25, 0.125, 0.0625]
    assert summary["last_confirmed"] <= 0.1 < summary["first_failed_above"]
    nothing = Simulated(threshold(0.001), falling)
    ended = run(dataclasses.replace(SETTINGS, low=1.0), nothing).summary(nothing)
    assert ended["ended"] == cost_search.ENDED_NAMES[cost_search.FLOOR]
    assert ended["cost"] == 0.0 and nothing.policy[0] == 0.0
    assert report.cost_answer(ended).startswith("decision cost auto = 0: no raised cost")


def test_growth_ends_when_raises_stop_saving_decisions():
    learner = Simulated(lambda c, n: 0.99, lambda c: 20.0)
    summary = run(SETTINGS, learner).summary(learner)
    assert summary["ended"] == cost_search.ENDED_NAMES[cost_search.PLATEAUED]
    assert len(summary["tried"]) == 1 + cost_search.PLATEAU
    assert summary["cost"] == 0.0  # equal decisions: the lower cost


def test_no_working_cost_0_policy_ends_the_search_in_one_line():
    learner = Simulated(lambda c, n: 0.5, falling)
    summary = run(SETTINGS, learner).summary(learner)
    assert summary["ended"] == cost_search.ENDED_NAMES[cost_search.NO_BASELINE]
    assert summary["cost"] is None and summary["training_episodes"] == SETTINGS.probe_episodes
    assert "cost 0 was not confirmed" in report.cost_answer(summary)


def test_a_budget_that_runs_out_mid_search_keeps_the_best_confirmed_cost():
    settings = dataclasses.replace(SETTINGS, search_episodes=4000)
    learner = Simulated(threshold(5.0), falling)
    summary = run(settings, learner).summary(learner)
    assert summary["ended"] == cost_search.ENDED_NAMES[cost_search.BUDGET]
    assert summary["training_episodes"] <= 4000
    assert summary["tried"][-1]["status"] in ("stopped by the search budget", "confirmed")
    confirmed = [r for r in summary["tried"] if r["status"] == "confirmed"]
    best = min(confirmed, key=lambda r: r["decisions"])
    assert summary["cost"] == best["cost"] > 0 and learner.policy[0] == best["cost"]
    (note,) = report.cost_notes(summary)
    assert note.startswith("the search budget of 4,000 episodes")
    assert f"the confirmed cost with the fewest decisions, {best['cost']:.3g}, is kept" in note


def test_the_search_does_not_depend_on_its_chunks_and_resumes_from_its_arrays():
    whole_learner = Simulated(threshold(3.0), falling)
    whole = run(SETTINGS, whole_learner)
    chunked_learner = Simulated(threshold(3.0), falling)
    assert run(SETTINGS, chunked_learner, chunk=37).summary(chunked_learner) == whole.summary(
        whole_learner
    )
    # Stop halfway, restore a fresh search from the arrays, go on.
    learner = Simulated(threshold(3.0), falling)
    state = CostSearch(SETTINGS, acting=2)
    learner.search = state
    while learner.episodes_ < 2500:
        learner.episodes_ += state.next_segment(learner, learner.episodes_, 2500, 100)
        state.after_segment(learner)
    restored = CostSearch(SETTINGS, acting=2)
    restored.restore({k: np.array(v) for k, v in state.arrays().items()})
    learner.search = restored
    while not restored.finished:
        learner.episodes_ += restored.next_segment(learner, learner.episodes_, 10**12, 10**12)
        restored.after_segment(learner)
    assert restored.summary(learner) == whole.summary(whole_learner)


# ---------------------------------------------------------------------------------------
# A real plant whose fewest decisions and breaking cost are known: the corridor
# ---------------------------------------------------------------------------------------
def corridor_break(gamma: float = 0.95) -> float:
    """The smallest cost at which a start of the corridor prefers falling at once
    (reward −1, one decision) to its fewest-decision way to the goal (+1): from cell 2,
    holds of 2, 1 (to cell 5), a jump and 4, decided at steps 0, 2, 3 and 4, the goal at
    step 8 — and one of the ten starts failing puts success at 90%, below the target."""
    go = sum(gamma**t for t in (0, 2, 3, 4))
    return (1.0 + gamma**8) / (go - 1.0)


#: The fewest decisions from each start 0 … 9 (see ``test_adaptive.Corridor``; a hold
#: ends at the goal, so from 7 one hold of 4 reaches it).
CORRIDOR_FEWEST = (4, 3, 4, 3, 3, 2, 1, 1, 1, 1)


@pytest.fixture(scope="module")
def corridor_searched():
    settings = AutoCost(probe_episodes=3000, check_every=100, check_episodes=50,
                        confirm_episodes=200)  # fmt: skip
    learner = corridor(selection="adaptive", decision_cost=settings)
    return learner.learn(learner.episodes_left(0))


def test_the_corridor_ends_at_its_fewest_decisions_below_its_known_breaking_cost(
    corridor_searched,
):
    summary = corridor_searched.selection_summary()
    search = summary["decision_cost_search"]
    c_star = corridor_break()
    assert search["finished"]
    assert search["ended"] == cost_search.ENDED_NAMES[cost_search.BRACKETED]
    # Every cost confirmed lies below the break, and the bracket locates it within the
    # tolerance (learned values near the break favour falling a little early).
    lo, hi = search["last_confirmed"], search["first_failed_above"]
    assert all(r["cost"] < c_star for r in search["tried"] if r["status"] == "confirmed")
    assert hi <= lo * (1 + search["tolerance"]) * (1 + 1e-9)
    assert lo < c_star <= hi * (1 + search["tolerance"])
    # The answer makes the fewest decisions any policy can (the rollouts draw the
    # starts, so their mean is within sampling noise of the starts' mean, 2.3).
    assert 0 < search["cost"] < c_star
    assert search["decisions"] == pytest.approx(np.mean(CORRIDOR_FEWEST), abs=0.25)
    assert search["cost_0_decisions"] > 3.5  # ties at cost 0 fall any way
    assert summary["decision_cost"] == search["cost"] == corridor_searched.decision_cost_
    evaluation = corridor_searched.evaluate(200)
    assert evaluation.success_rate == 1.0
    assert evaluation.steps.mean() == pytest.approx(np.mean(CORRIDOR_FEWEST), abs=0.25)


def test_the_corridor_search_resumes_bit_identically(tmp_path, corridor_searched):
    import gymnasium as gym
    from test_adaptive import Corridor

    from sdql.learn import GymSDQL

    settings = corridor_searched.decision_cost
    half = corridor(selection="adaptive", decision_cost=settings).learn(1234)
    half.save(tmp_path / "half.npz")
    resumed = GymSDQL.load(tmp_path / "half.npz", env=gym.wrappers.TimeLimit(Corridor(), 40))
    resumed.learn(resumed.episodes_left(0))
    assert np.array_equal(resumed.q_table_, corridor_searched.q_table_)
    assert resumed.selection_summary() == corridor_searched.selection_summary()


# ---------------------------------------------------------------------------------------
# The compiled loop: determinism, resume, what a run writes and prints
# ---------------------------------------------------------------------------------------
PENDULUM = [
    "sdql.selection=adaptive",
    "sdql.decision_cost=auto",
    "sdql.sample_times=[0.04,0.08,0.16,0.32]",
    "learning.gamma=0.94",
    "learning.episodes=3000",
    "sdql.check_every=250",
    "sdql.check_episodes=50",
    "sdql.confirm_episodes=200",
    "sdql.decision_cost_episodes=12000",
]


def pendulum():
    return cfg.build_learner(cfg.load("pendulum-constant", PENDULUM))


@pytest.fixture(scope="module")
def pendulum_searched():
    learner = pendulum()
    return learner.learn(learner.episodes_left(0))


def test_a_compiled_search_is_deterministic_chunk_free_and_resumes(tmp_path, pendulum_searched):
    search = pendulum_searched.selection_summary()["decision_cost_search"]
    assert search["finished"] and len(search["tried"]) >= 3
    again = pendulum()
    again.learn(again.episodes_left(0), chunk=77)
    assert np.array_equal(again.q_table_, pendulum_searched.q_table_)
    assert again.selection_summary() == pendulum_searched.selection_summary()
    part = pendulum().learn(4321)
    part.save(tmp_path / "mid.npz")
    resumed = type(part).load(tmp_path / "mid.npz")
    resumed.learn(resumed.episodes_left(0))
    assert np.array_equal(resumed.q_table_, pendulum_searched.q_table_)
    assert np.array_equal(resumed.rng_state_, pendulum_searched.rng_state_)
    assert resumed.selection_summary() == pendulum_searched.selection_summary()
    assert resumed.evaluate(50).to_dict() == pendulum_searched.evaluate(50).to_dict()


def test_a_run_prints_the_cost_and_writes_every_cost_tried(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "pendulum-constant", *[a for s in PENDULUM for a in ("--set", s)]]
    assert main([*argv, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    search = summary["selection"]["decision_cost_search"]
    assert report.cost_answer(search) in printed
    if search["cost"]:
        assert f"decision cost auto = {search['cost']:.3g}: " in printed
        assert f"against {search['cost_0_decisions']:.1f} at cost 0" in printed
    for record in search["tried"]:
        assert {"cost", "status", "success", "lower_bound", "decisions", "episodes"} <= set(record)
    assert search["training_episodes"] == summary["episodes"]
    assert (out / "figures" / "decision-cost.png").read_bytes()[:4] == b"\x89PNG"
    assert 'decision_cost = "auto"' in (out / "config.toml").read_text()


def test_a_killed_run_resumes_its_search_bit_identically(tmp_path):
    import subprocess
    import sys

    from _process import kill_when

    killed, reference = tmp_path / "killed", tmp_path / "reference"
    train = ["train", "pendulum-constant", *[a for s in PENDULUM for a in ("--set", s)],
             "--set", "run.checkpoint_every=500", "--no-eval"]  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-m", "sdql", *train, "--out", str(killed)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    kill_when(proc, (killed / "checkpoint.npz").exists, "first checkpoint")
    assert not (killed / "summary.json").exists()
    assert main([*train, "--out", str(killed), "--resume"]) == 0
    assert main([*train, "--out", str(reference)]) == 0
    with np.load(killed / "checkpoint.npz") as got, np.load(reference / "checkpoint.npz") as want:
        assert any(key.startswith("cost_search_") for key in want.files)
        for key in set(want.files) - {"wall_time_s", "meta"}:
            assert np.array_equal(got[key], want[key]), key
    summaries = [json.loads((f / "summary.json").read_text()) for f in (killed, reference)]
    assert summaries[0]["selection"] == summaries[1]["selection"]


# ---------------------------------------------------------------------------------------
# Bad input: exit 2, one line, nothing written
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("overrides", "needles"),
    [
        (["sdql.decision_cost=auto"], ('sdql.decision_cost = "auto"', "'adaptive'", "'value'")),
        (["sdql.selection=workable", "sdql.decision_cost=auto"],
         ('sdql.decision_cost = "auto"', "'workable'")),
        (["sdql.selection=temporl", "sdql.decision_cost=auto", "sdql.sample_times=[0.04,0.08]"],
         ('sdql.decision_cost = "auto"', "'temporl'")),
        (["sdql.selection=adaptive", "sdql.decision_cost=auto", "sdql.decision_cost_tolerance=1"],
         ("sdql.decision_cost_tolerance", "in (0, 1)")),
        (["sdql.selection=adaptive", "sdql.decision_cost=auto", "sdql.decision_cost_tolerance=0"],
         ("sdql.decision_cost_tolerance", "in (0, 1)")),
        (["sdql.selection=adaptive", "sdql.decision_cost=sometimes"],
         ("sdql.decision_cost", '"auto"')),
        (["sdql.selection=adaptive", "sdql.decision_cost=auto", "sdql.decision_cost_low=0"],
         ("sdql.decision_cost_low", "> 0")),
        (["sdql.selection=adaptive", "sdql.decision_cost=auto", "sdql.decision_cost_episodes=0"],
         ("sdql.decision_cost_episodes", ">= 1")),
    ],
)  # fmt: skip
def test_bad_cost_search_input_is_refused(tmp_path, overrides, needles):
    argv = ["train", "pendulum-constant", *[a for o in overrides for a in ("--set", o)]]
    with nothing_written(tmp_path):
        assert_refused(*run_cli([*argv, "--out", str(tmp_path / "run")]), *needles)


def test_the_python_api_refuses_auto_without_adaptive_and_a_bad_tolerance():
    with pytest.raises(ValueError, match=r"decision_cost = \"auto\" applies only to"):
        corridor(decision_cost="auto")
    with pytest.raises(ValueError, match=r"tolerance must be in \(0, 1\)"):
        AutoCost(tolerance=1.5)


def test_the_network_learner_refuses_auto_in_one_line(tmp_path):
    pytest.importorskip("torch")
    argv = ["train", "cartpole-v1-network", "--set", "sdql.selection=adaptive",
            "--set", "sdql.decision_cost=auto", "--out", str(tmp_path / "run")]  # fmt: skip
    with nothing_written(tmp_path):
        assert_refused(*run_cli(argv), 'sdql.decision_cost = "auto"', "[network]")
