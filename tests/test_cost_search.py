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
from typing import Any, ClassVar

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
#: Candidate holds in primitive steps, listed out of order (the search sorts them).
HOLDS = [1, 8, 2, 4, 16, 32]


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

    #: Primitive steps of every episode, whatever the policy (for the fixed holds).
    LENGTH = 1000
    #: The candidates' T: a primitive step of 1 s.
    sample_times: ClassVar[list[float]] = [float(h) for h in HOLDS]

    def greedy_rollouts(self, i: int, episodes: int, stream: Any) -> Any:
        rng = np.random.default_rng(stream)
        search = self.search
        assert search is not None and i == search.acting
        k = search.current
        trained = self.episodes_ - int(search.begun[k])
        c, m = search.cost, search.fixed_hold
        if m >= 0:  # one candidate held throughout: LENGTH / its hold decisions
            assert c == 0.0
            p = self.fixed_success(int(search.holds[m]), trained)
            steps = np.full(episodes, self.LENGTH // int(search.holds[m]))
        else:
            p = self.p(c, trained)
            steps = np.full(episodes, round(self.decisions(c)))
        return SimpleNamespace(
            successes=rng.random(episodes) < p,
            steps=steps,
            returns=steps * self.per_decision,
            primitive_steps=np.full(episodes, self.LENGTH),
        )

    def fixed_success(self, hold: int, trained: int) -> float:
        """Success holding ``hold`` primitive steps at every decision (none by default)."""
        return 0.0

    def policy_snapshot(self) -> np.ndarray:
        return np.array([self.search.cost if self.search is not None else 0.0])

    def restore_policy(self, snapshot: np.ndarray) -> None:
        self.policy = np.array(snapshot)
        self.restored += 1


def run(
    settings: AutoCost, learner: Simulated, chunk: int = 10**12, holds: Any = None
) -> CostSearch:
    """A whole search on a simulated learner, as ``learn`` drives it (with ``holds``,
    the candidates' holds in primitive steps, the fixed holds are tried too)."""
    state = CostSearch(settings, acting=2, holds=holds)
    learner.search = state
    while not state.finished:
        n = state.next_segment(learner, learner.episodes_, 10**12, chunk)
        learner.episodes_ += n
        state.after_segment(learner)
    return state


def resumed(state: CostSearch, learner: Simulated, holds: Any = None) -> CostSearch:
    """A fresh search restored from ``state``'s arrays, driven to its end."""
    restored = CostSearch(state.settings, acting=state.acting, holds=holds)
    restored.restore({k: np.array(v) for k, v in state.arrays().items()})
    learner.search = restored
    while not restored.finished:
        learner.episodes_ += restored.next_segment(learner, learner.episodes_, 10**12, 10**12)
        restored.after_segment(learner)
    return restored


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
    restored = resumed(state, learner)
    assert restored.summary(learner) == whole.summary(whole_learner)


class HoldsUpTo(Simulated):
    """A simulated learner whose fixed holds reach the target up to ``longest`` primitive
    steps, once trained ``ready`` episodes at the hold."""

    def __init__(self, longest: int, ready: int = 150, **kwargs: Any):
        super().__init__(**kwargs)
        self.longest, self.ready = longest, ready

    def fixed_success(self, hold: int, trained: int) -> float:
        return 0.99 if hold <= self.longest and trained >= self.ready else 0.5


def test_where_no_cost_pays_a_fixed_hold_is_the_answer_in_one_line():
    # Costs confirm up to 5 with 1000 / (1 + c) decisions: the bracket ends within 10%
    # below 5, at 167 to 180 decisions. Holding 8 of the 1000 primitive steps makes 125
    # and holds, 16 does not; 4 would make 250, not fewer, and is not tried.
    learner = HoldsUpTo(8, p=threshold(5.0), decisions=falling)
    state = run(SETTINGS, learner, holds=HOLDS)
    summary = state.summary(learner)
    assert summary["ended"] == cost_search.ENDED_NAMES[cost_search.BRACKETED]
    fixed = [r for r in summary["tried"] if r["fixed_hold"] is not None]
    assert [(r["fixed_hold"], r["status"], r["cost"]) for r in fixed] == [
        (8.0, "confirmed", 0.0),
        (16.0, "not confirmed", 0.0),
    ]
    assert summary["fixed_hold"] == 8.0 and summary["cost"] == 0.0
    assert summary["decisions"] == 125.0 and state.fixed_hold == HOLDS.index(8)
    # Tuned, not trained: checked from check_every on, at most the settling episodes.
    assert [r["episodes"] for r in fixed] == [200, SETTINGS.settle]
    assert learner.policy[0] == 0.0  # the table kept when the fixed hold was confirmed
    line = report.cost_answer(summary)
    assert line.startswith("decision cost auto: no decision cost pays for itself: holding 8 s")
    assert "makes 125.0 decisions per episode, fewer than any cost's" in line
    assert "2 fixed holds tried" in line


def test_fixed_holds_that_would_not_make_fewer_decisions_are_not_tried():
    # The best cost makes 1000 / (1 + 37) ≈ 26 to 29 decisions: only holds of 35 or more
    # would make fewer, and there are none.
    learner = HoldsUpTo(32, p=threshold(37.0), decisions=falling)
    summary = run(SETTINGS, learner, holds=HOLDS).summary(learner)
    assert all(r["fixed_hold"] is None for r in summary["tried"])
    assert summary["fixed_hold"] is None and summary["cost"] > 0


def test_the_fixed_holds_resume_from_the_arrays_and_old_checkpoints_restore():
    whole_learner = HoldsUpTo(8, p=threshold(3.0), decisions=falling)
    whole = run(SETTINGS, whole_learner, holds=HOLDS)
    learner = HoldsUpTo(8, p=threshold(3.0), decisions=falling)
    state = CostSearch(SETTINGS, acting=2, holds=HOLDS)
    learner.search = state
    while state.fixed[max(state.count - 1, 0)] < 0:  # into the fixed holds
        learner.episodes_ += state.next_segment(learner, learner.episodes_, 10**12, 100)
        state.after_segment(learner)
    restored = resumed(state, learner, holds=HOLDS)
    assert restored.summary(learner) == whole.summary(whole_learner)
    # A checkpoint written before the fixed holds lacks their arrays: it restores, with
    # no fixed hold tried.
    old = {k: v for k, v in CostSearch(SETTINGS).arrays().items()
           if not k.endswith(("fixed", "primitive", "zero_policy"))}  # fmt: skip
    fresh = CostSearch(SETTINGS, holds=HOLDS)
    fresh.restore(old)
    assert np.all(fresh.fixed == -1) and fresh.fixed_hold == -1 and fresh.zero_policy.size == 0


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


def test_a_hold_offered_alone_is_the_only_hold_the_loops_learn_choose_and_show():
    from sdql.plots.holds import greedy_holds

    learner = pendulum().learn(300)
    search = learner.cost_search_
    search.fixed[search.current] = 2  # as step 5 trains candidate 2 (0.16 s) alone
    assert learner.offered_holds().tolist() == [0, 0, 4, 0]
    before = learner.q_table_.copy()
    learner.learn(200)
    others = [0, 1, 3]
    assert np.array_equal(learner.q_table_[others], before[others])  # nothing else learns
    assert not np.array_equal(learner.q_table_[2], before[2])
    evaluation = learner.evaluate(50)
    assert evaluation.hold_counts.tolist()[:2] == [0, 0] and evaluation.hold_counts[3] == 0
    assert evaluation.hold_counts[2] == evaluation.steps.sum() > 0
    holds, _ = learner.predict_hold(np.zeros((5, 3)))
    assert np.allclose(holds, 0.16)
    shown = greedy_holds(learner)
    assert np.all(np.isclose(shown[~np.isnan(shown)], 0.16))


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
