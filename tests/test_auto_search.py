"""The continuous search (``sdql.sample_times = "auto"``), the climb past a slow start, the
stated confidence, what a search says about itself, and the refusals of issue 20.

The search logic is driven first by a *simulated* learner whose greedy success at each T
after n training episodes is a known function (so a threshold T*, a slow start or a true
success just below the target hold by construction, exactly), then by the real learners:
a Gymnasium environment with a workable range by construction, and the compiled loop for
determinism and resume.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from _refusal import assert_refused, nothing_written, run_cli
from scipy.stats import binom
from test_selection import GRID, PLANAR, TASK_1S, WINDOW_GRID, StopInWindowEnv, assert_same

from sdql.cli import main
from sdql.experiments import config as cfg
from sdql.learn import SDQL, GymSDQL
from sdql.learn.selection import AutoRange, Search, Workable, confidence, report


# ---------------------------------------------------------------------------------------
# A simulated learner: success p(T, episodes trained) drawn binomially per check
# ---------------------------------------------------------------------------------------
class Simulated:
    """What the search sees of a learner, with greedy success ``p(T, trained)``.

    A warm start hands the source's training on (``copy_policy``), as a copied Q table
    does: a T started from a policy trained n episodes counts as trained n already.
    """

    def __init__(self, times: tuple[float, ...], p: Callable[[float, int], float], seed: int):
        self.sample_times = times
        self.p = p
        self.seed = seed
        self.sample_time_visits_ = np.zeros(len(times), dtype=np.int64)
        self.inherited = np.zeros(len(times), dtype=np.int64)

    @property
    def episodes_(self) -> int:
        return int(self.sample_time_visits_.sum())

    def greedy_rollouts(self, i: int, episodes: int, stream: Any) -> Any:
        rng = np.random.default_rng(stream)
        trained = int(self.sample_time_visits_[i] + self.inherited[i])
        return SimpleNamespace(
            successes=rng.random(episodes) < self.p(self.sample_times[i], trained)
        )

    def copy_policy(self, source: int, target: int) -> None:
        self.inherited[target] = self.sample_time_visits_[source] + self.inherited[source]

    def keep_policy(self, i: int) -> None:
        """A simulated policy does not change once confirmed."""


def search(settings: Workable, times: tuple[float, ...], p: Any, seed: int = 0) -> dict[str, Any]:
    """Run a whole search on a simulated learner, as ``learn`` drives it; its summary."""
    learner = Simulated(times, p, seed)
    state = Search(settings, times)
    while not state.finished:
        n = state.next_segment(learner, learner.episodes_, 10**12, 10**12)
        learner.sample_time_visits_[state.current] += n
        state.after_segment(learner)
    return state.summary(learner)


AUTO = Workable(probe_episodes=2000, check_every=100, auto=True, search_episodes=100_000)
LATTICE = AutoRange(0.01, 5.0, 0.1).candidates()


@pytest.mark.parametrize("threshold", [0.013, 0.137, 0.25, 0.6, 3.3])
def test_auto_finds_a_threshold_by_construction(threshold):
    # Workable (99% success after 300 episodes) up to T*, 60% above it, whatever the training.
    def p(t: float, trained: int) -> float:
        return 0.99 if t <= threshold and trained >= 300 else 0.6

    summary = search(AUTO, LATTICE, p)
    answer = summary["largest_workable"]
    above = summary["first_unworkable_above"]
    assert summary["finished"] and summary["ended"].startswith("the last workable and")
    assert answer <= threshold < above <= answer * (1 + 0.1) + 1e-12
    # Growth by 2 then bisection: a handful of tries, not the 73-point lattice.
    assert len(summary["tried_in_order"]) <= math.log2(5.0 / 0.01) + 5
    growth = [0.01 * 2**j for j in range(9) if 0.01 * 2 ** (j - 1) <= threshold]
    assert summary["tried_in_order"][: len(growth)] == pytest.approx(growth)
    assert set(summary["candidates"]) == {f"{t:g}" for t in summary["tried_in_order"]}


def test_auto_grows_to_the_top_and_says_so():
    summary = search(AUTO, LATTICE, lambda t, n: 1.0)
    assert summary["largest_workable"] == 5.0
    assert summary["ended"] == "the largest candidate is workable"
    assert "sample_time_high = 5 s" in report.hint(summary)


SLOW = Workable(probe_episodes=3000, check_every=100)
HOLDS = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0)


def slow_start(t: float, trained: int) -> float:
    # A one-step hold needs 5000 episodes (more than its probe); 2 … 16 steps learn in
    # 500, and longer holds never reach the target.
    if t > 16:
        return 0.5
    return 0.99 if trained >= (5000 if t == 1 else 500) else 0.5


def test_a_ladder_climbs_past_a_slow_start():
    summary = search(SLOW, HOLDS, slow_start)
    status = {t: c["status"] for t, c in summary["candidates"].items()}
    assert status == {
        "1": "unworkable",
        "2": "workable",
        "4": "workable",
        "8": "workable",
        "16": "workable",
        "32": "unworkable",
    }
    assert summary["largest_workable"] == 16
    assert summary["training_episodes"] <= SLOW.total_episodes == 3 * SLOW.probe_episodes


def test_auto_climbs_past_a_slow_start_and_ends_on_its_budget():
    steps = AutoRange(1.0, 200.0, 0.1, step=1.0).candidates()
    summary = search(dataclass_replace(SLOW, auto=True), steps, slow_start)
    assert summary["candidates"]["1"]["status"] == "unworkable"
    assert summary["largest_workable"] == 16
    # 1, 32 and the first bisection point fail a full probe each: the budget of three.
    assert summary["ended"] == "the search budget is spent"
    assert summary["training_episodes"] == SLOW.total_episodes
    roomy = search(dataclass_replace(SLOW, auto=True, search_episodes=30_000), steps, slow_start)
    assert roomy["largest_workable"] == 16 and roomy["first_unworkable_above"] == 17


def dataclass_replace(settings: Workable, **changes: Any) -> Workable:
    import dataclasses

    return dataclasses.replace(settings, **changes)


def test_the_budget_stops_a_probe_and_says_so():
    settings = Workable(probe_episodes=3000, check_every=100, search_episodes=4000)
    summary = search(settings, HOLDS, slow_start)
    assert summary["candidates"]["1"]["status"] == "unworkable"
    # 2 steps warm-starts from the one-step table (3000 episodes): workable at once, and
    # so on up to 16; 32 has the 1000 episodes left and is stopped, not failed.
    assert summary["candidates"]["32"]["status"] == "stopped by the search budget"
    assert summary["ended"] == "the search budget is spent"


# ---------------------------------------------------------------------------------------
# The stated confidence
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(("n", "p"), [(100, 0.9), (500, 0.95), (500, 0.97), (200, 0.99)])
@pytest.mark.parametrize("level", [0.05, 0.01])
def test_the_lower_bound_errs_at_most_its_level(n, p, level):
    # Exactly: the probability, over Binomial(n, p) successes, that the bound reaches p.
    reach = [s for s in range(n + 1) if confidence.lower_bound(s, n, level) >= p]
    assert binom.pmf(reach, n, p).sum() <= level


def test_error_spending_sums_to_the_confidence():
    assert sum(confidence.spent_level(0.9, j) for j in range(1, 100_000)) == pytest.approx(
        0.1, rel=1e-4
    )


def test_a_success_just_below_the_target_is_rarely_confirmed():
    # True success 0.94 against a 0.95 target, checked 200 times per search: the screening
    # passes about half the time, so each search confirms ~100 times. The spent levels
    # keep the chance of ever confirming at most 1 − confidence = 5%.
    settings = Workable(
        probe_episodes=20_000, check_every=100, check_episodes=100, confirm_episodes=500
    )
    runs = 300
    confirmed = sum(
        search(settings, (1.0,), lambda t, n: 0.94, seed)["largest_workable"] is not None
        for seed in range(runs)
    )
    assert confirmed <= runs * 0.05
    # The criterion is what keeps it there: a point estimate >= 0.95 on 500 rollouts
    # happens to 0.94 with probability ~0.17 per confirmation, so ~100 confirmations
    # would accept nearly every search.
    assert binom.sf(math.ceil(0.95 * 500) - 1, 500, 0.94) > 0.1
    # And a success well above the target is confirmed at the first check.
    assert search(settings, (1.0,), lambda t, n: 0.99)["candidates"]["1"]["checks"] == 1


# ---------------------------------------------------------------------------------------
# What a search says about itself
# ---------------------------------------------------------------------------------------
def test_the_top_of_a_ladder_gives_a_hint():
    summary = search(SLOW, (2.0, 4.0), lambda t, n: 0.99)
    assert summary["ended"] == "the largest candidate is workable"
    line = report.hint(summary)
    assert "T = 4 s is workable" in line and '"auto"' in line
    assert report.hint(search(SLOW, HOLDS, slow_start)) is None


def test_a_final_evaluation_below_the_target_is_explained():
    summary = {
        "best_sample_time": 16.0,
        "selection": search(SLOW, HOLDS, slow_start),
        "evaluation": {
            "best": {"success_rate": 0.946, "success_ci95": [0.92, 0.965], "episodes": 200}
        },
    }
    answer, notes = report.lines(summary)
    assert answer.startswith("largest workable T = 16 s (confirmed ")
    assert "lower bound" in answer and "first unworkable above it 32 s" in answer
    assert len(notes) == 1 and "below the target 0.95" in notes[0] and "still holds" in notes[0]
    summary["evaluation"]["best"].update(success_rate=0.9, success_ci95=[0.85, 0.94])
    assert "lies below the target" in report.lines(summary)[1][0]
    summary["evaluation"]["best"].update(success_rate=0.97)
    assert report.lines(summary)[1] == []


# ---------------------------------------------------------------------------------------
# The real learners
# ---------------------------------------------------------------------------------------
def test_auto_finds_the_threshold_of_a_gymnasium_env_in_whole_steps():
    # StopInWindowEnv: workable for holds of at most 2 steps (0.1 s), by construction.
    times = AutoRange(0.05, 0.5, 0.1, step=StopInWindowEnv.dt).candidates()
    assert times == pytest.approx([0.05 * k for k in range(1, 11)])
    settings = Workable(probe_episodes=600, check_every=100, confirm_episodes=300, auto=True)
    learner = GymSDQL(
        StopInWindowEnv(), WINDOW_GRID, sample_times=times, gamma=0.9, seed=0, selection=settings
    ).learn(100_000)
    summary = learner.selection_summary()
    assert learner.best_sample_time_ == pytest.approx(0.1)
    assert summary["tried_in_order"][:3] == pytest.approx([0.05, 0.1, 0.2])
    assert summary["first_unworkable_above"] == pytest.approx(0.15)
    assert summary["ended"].startswith("the last workable and")


def planar_auto(seed: int = 0) -> SDQL:
    settings = Workable(probe_episodes=1000, check_every=100, confirm_episodes=300, auto=True)
    times = AutoRange(0.05, 1.0, 0.1).candidates()
    return SDQL(
        PLANAR, TASK_1S, GRID, sample_times=times, gamma=0.99, seed=seed, selection=settings
    )


@pytest.fixture(scope="module")
def planar_searched() -> SDQL:
    return planar_auto().learn(100_000)


def test_auto_is_deterministic_chunk_free_and_resumes(tmp_path, planar_searched):
    assert planar_searched.search_finished_
    assert_same(planar_auto().learn(100_000), planar_searched)
    chunked = planar_auto()
    for n in (1, 99, 100, 37, 463, 1, 2000, 100_000):
        chunked.learn(n, chunk=57)
    assert_same(chunked, planar_searched)
    part = planar_auto().learn(777)
    part.save(tmp_path / "mid.npz")
    assert_same(SDQL.load(tmp_path / "mid.npz").learn(100_000), planar_searched)


def test_an_auto_run_writes_its_tries(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "planar-robot-coarse", "--set", "sdql.sample_times=auto", "--set",
            "sdql.selection=workable", "--set", "task.max_time=1.0", "--set", "system.tau=0.01",
            "--set", "learning.gamma=0.99", "--set", "sdql.sample_time_low=0.05",
            "--set", "sdql.check_every=100", "--set", "sdql.confirm_episodes=300",
            "--episodes", "1000", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    selection = summary["selection"]
    assert selection["search"] == "auto" and selection["finished"]
    assert f"largest workable T = {selection['largest_workable']:g} s (confirmed" in printed
    assert (out / "figures" / "selection.png").read_bytes()[:4] == b"\x89PNG"
    resolved = (out / "config.toml").read_text()
    assert 'sample_times = "auto"' in resolved and "sample_time_low = 0.05" in resolved


# ---------------------------------------------------------------------------------------
# Bad input: exit 2, one line, nothing written
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("config", "overrides", "needles"),
    [
        ("pendulum-constant", ["sdql.sample_times=[10.0]"],
         ("sdql.sample_times[0] = 10 s", "task.max_time = 5 s")),
        ("pendulum-constant", ["task.max_time=1e7", "sdql.sample_times=[1e6]"],
         ("sdql.sample_times[0] = 1e+06 s", "RK4 steps", "learning.h")),
        ("pendulum-constant", ["sdql.sample_times=auto", "sdql.selection=workable",
                               "sdql.sample_time_high=6.0"],
         ("sdql.sample_time_high = 6 s", "task.max_time = 5 s")),
        ("pendulum-constant", ["sdql.sample_times=auto", "sdql.selection=workable",
                               "sdql.sample_time_low=0.5", "sdql.sample_time_high=0.2"],
         ("sdql.sample_time_low = 0.5 s", "<= sdql.sample_time_high = 0.2 s")),
        ("pendulum-constant", ["sdql.sample_times=auto", "sdql.selection=workable",
                               "sdql.sample_time_tolerance=1.0"],
         ("sdql.sample_time_tolerance", "in (0, 1)")),
        ("pendulum-constant", ["sdql.sample_times=auto", "sdql.selection=workable",
                               "sdql.sample_time_tolerance=0"],
         ("sdql.sample_time_tolerance", "in (0, 1)")),
        ("pendulum-constant", ["sdql.confidence=1.0"], ("sdql.confidence", "in (0, 1)")),
        ("pendulum-constant", ["sdql.confidence=0"], ("sdql.confidence", "in (0, 1)")),
        ("pendulum-constant", ["sdql.search_episodes=0"], ("sdql.search_episodes", ">= 1")),
        ("pendulum-constant", ["sdql.sample_times=auto"], ('"auto"', 'sdql.selection = "workable"')),
        ("pendulum-constant", ["sdql.sample_times=fast"], ("sdql.sample_times", '"auto"')),
        ("cartpole-v1", ["sdql.sample_times=[20.0]"],
         ("sdql.sample_times[0] = 20 s", "max_episode_steps × inner_dt = 10 s")),
        ("cartpole-v1", ["sdql.sample_times=auto", "sdql.selection=workable",
                         "sdql.sample_time_high=11.0"],
         ("sdql.sample_time_high = 11 s", "= 10 s")),
    ],
)  # fmt: skip
def test_bad_search_input_is_refused(tmp_path, config, overrides, needles):
    argv = ["train", config, *[a for o in overrides for a in ("--set", o)]]
    with nothing_written(tmp_path):
        assert_refused(*run_cli([*argv, "--out", str(tmp_path / "run")]), *needles)


def test_auto_defaults_come_from_the_plant_and_the_episode():
    pendulum = cfg.build_learner(
        cfg.load("pendulum-constant", ["sdql.sample_times=auto", "sdql.selection=workable"])
    )
    assert pendulum.sample_times[0] == 0.01 and pendulum.sample_times[-1] == 5.0  # h, max_time
    car = cfg.build_learner(
        cfg.load("mountaincar-v0", ["sdql.sample_times=auto", "sdql.selection=workable"])
    )
    assert car.sample_times[:3] == (1.0, 2.0, 3.0) and car.sample_times[-1] == 200.0


AUTO_RUN = [
    "--set", "sdql.sample_times=auto",
    "--set", "sdql.selection=workable",
    "--set", "sdql.sample_time_low=0.05",
    "--set", "task.max_time=1.0",
    "--set", "system.tau=0.01",
    "--set", "learning.gamma=0.99",
    "--set", "sdql.check_every=100",
    "--set", "sdql.confirm_episodes=300",
    "--set", "run.checkpoint_every=100",
    "--episodes", "1000",
    "--no-eval",
]  # fmt: skip


def test_a_killed_auto_run_resumes_bit_identical(tmp_path):
    import subprocess
    import sys

    from _process import kill_when

    killed, reference = tmp_path / "killed", tmp_path / "reference"
    argv = [sys.executable, "-m", "sdql", "train", "planar-robot-coarse", *AUTO_RUN]
    proc = subprocess.Popen([*argv, "--out", str(killed)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    kill_when(proc, (killed / "checkpoint.npz").exists, "first checkpoint")
    assert not (killed / "summary.json").exists()
    train = ["train", "planar-robot-coarse", *AUTO_RUN]
    assert main([*train, "--out", str(killed), "--resume"]) == 0
    assert main([*train, "--out", str(reference)]) == 0
    with np.load(killed / "checkpoint.npz") as got, np.load(reference / "checkpoint.npz") as want:
        for key in set(want.files) - {"wall_time_s", "meta"}:
            assert np.array_equal(got[key], want[key]), key
    summaries = [json.loads((f / "summary.json").read_text()) for f in (killed, reference)]
    assert summaries[0]["selection"] == summaries[1]["selection"]
    assert summaries[0]["selection"]["finished"] is True


def test_picks_are_scored_by_grid_cell_also_beyond_the_grid():
    from sdql.experiments.workable_study import grid_cell

    grid = [24.0, 28.0]  # a truth at 28: its cell reaches one step of 28/24 above it
    assert [grid_cell(grid, t) for t in (24.0, 27.9, 28.0, 32.0)] == [0, 0, 1, 1]
    assert grid_cell(grid, 54.0) == 5 and grid_cell(grid, 20.0) == -2


def test_a_grid_point_written_to_six_digits_holds_the_search_lattice_value_it_rounds():
    from sdql.experiments.workable_study import grid_cell

    # The auto lattice's 0.08 * 2**(5/8) is 0.12337686..., a range grid stores 0.123377.
    grid = [0.103747, 0.113137, 0.123377]
    assert grid_cell(grid, 0.08 * 2 ** (5 / 8)) == 2
    assert grid_cell(grid, 0.123377 * (1 - 1e-4)) == 1  # a real gap below stays below
    assert grid_cell(grid, 0.1233) == 1
